/* The rail plan's corridor test (redundpost/solver/railplan.py, ReachMap.corridor). */
#include "rp.h"
#include "detmath.h"

/* For n wrist-centre poses and g candidate rail positions: whether the rail at grid[k] lets the
 * arm reach pose i (ok[i * g + k] = 1). Per pose, in the A1 axis' frame at the rail's zero:
 * along[i] (m) the wrist centre along the rail, across[3 i ..] its horizontal part square to the
 * rail (constant in the rail position), jj[i] its height's reach-map column, a6[3 i ..] the A6 axis.
 * Per rail position: rho = sqrt(rel^2 + |across|^2) with rel = along - grid[k], the map's row
 * floor((rho - rho0) / cell_m); in reach where that cell of reach (ni x nj, uint8) is set. Then the
 * forearm f = cos(alpha) e + sin(alpha) u1 (cos_al, sin_al: the cell's forearm angle), e the unit
 * radial direction (rel d + across) / rho; A5 = acos(f . a6) at most a5_lim; the A1 turn
 * atan2((e_home x e) . u1, e . e_home) from a1_home within [a1_lo, a1_hi] on some wind. Away from
 * the singularities (A5 >= wrist_clear, rho >= shoulder_clear) where any rail position of the pose
 * is: then only those count. The operations and their order are numpy's in the reference
 * (tests/oracles/railplan.py): products and sums left to right, no contraction. */
RP_EXPORT void rp_rail_corridor(const double *along, const double *across, const int64_t *jj, const double *a6,
                                int64_t n, const double *grid, int64_t g, double rho0, double cell_m,
                                const uint8_t *reach, const double *cos_al, const double *sin_al, int64_t ni,
                                int64_t nj, const double *d, const double *u1, const double *e_home,
                                double a5_lim, double wrist_clear, double shoulder_clear, double a1_home,
                                double a1_lo, double a1_hi, uint8_t *ok)
{
    const double two_pi = 2.0 * 3.14159265358979323846;
    for (int64_t i = 0; i < n; i++) {
        const double *c = across + 3 * i, *w = a6 + 3 * i;
        double c2 = c[0] * c[0] + c[1] * c[1];
        c2 = c2 + c[2] * c[2];
        int64_t j = jj[i];
        uint8_t *row = ok + i * g;
        int any_clear = 0;
        for (int64_t k = 0; k < g; k++) {
            row[k] = 0;
            if (j < 0 || j >= nj)
                continue;
            double rel = along[i] - grid[k];
            double rho = sqrt(rel * rel + c2);
            double fi = floor((rho - rho0) / cell_m);
            if (!(fi >= 0.0 && fi < (double)ni))
                continue;
            int64_t cell = (int64_t)fi * nj + j;
            if (!reach[cell])
                continue;
            double e[3], f[3];
            for (int m = 0; m < 3; m++)
                e[m] = (rel * d[m] + c[m]) / rho;
            for (int m = 0; m < 3; m++)
                f[m] = cos_al[cell] * e[m] + sin_al[cell] * u1[m];
            double cos5 = f[0] * w[0] + f[1] * w[1];
            cos5 = cos5 + f[2] * w[2];
            cos5 = cos5 < -1.0 ? -1.0 : (cos5 > 1.0 ? 1.0 : cos5);
            double a5 = rp_acos(cos5);
            if (!(a5 <= a5_lim))
                continue;
            /* clear of the singularities decides before the A1 test which positions count */
            int clear = a5 >= wrist_clear && rho >= shoulder_clear;
            any_clear |= clear;
            /* numpy's cross: each component a product minus a product */
            double x0 = e_home[1] * e[2] - e_home[2] * e[1];
            double x1 = e_home[2] * e[0] - e_home[0] * e[2];
            double x2 = e_home[0] * e[1] - e_home[1] * e[0];
            double y = x0 * u1[0] + x1 * u1[1];
            y = y + x2 * u1[2];
            double x = e[0] * e_home[0] + e[1] * e_home[1];
            x = x + e[2] * e_home[2];
            double a1 = a1_home + rp_atan2(y, x);
            double wind = ceil((a1_lo - a1) / two_pi);
            int turn_ok = a1 + wind * two_pi <= a1_hi;
            /* bit 0: within A5 and A1; bit 1: clear of the singularities */
            row[k] = (uint8_t)((turn_ok ? 1 : 0) | (clear ? 2 : 0));
        }
        for (int64_t k = 0; k < g; k++)
            row[k] = (uint8_t)((row[k] & 1) && (!any_clear || (row[k] & 2)));
    }
}
