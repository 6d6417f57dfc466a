/* Distance of TCP poses to the programmed path (redundpost/path/tracker.py, PathTracker).
 *
 * The maths is tracker.py's module docstring, written per pose and per candidate segment in the
 * order of the numpy reference (tracker.py's _pair_distances, _arc_distances, _orientation):
 * lines by the clamped projection, arcs by Newton on g'(u) = 0 from one start per turn and both
 * ends, the orientation by the slerp R(u) = R0 + sin(u theta) RK + (1 - cos(u theta)) RKK (on a
 * rotation-only point the nearest angle along the geodesic), then per pose the candidate of least
 * orientation angle among those within `tie` of the nearest, then the nearest, then the latest.
 *
 * Segment rows G (n, RP_SEG_W), the columns below (tracker.py _Segs.pack writes them).
 */
#include "rp.h"
#include "gallop.h"

#define RP_SEG_W 54
enum {
    S_P0 = 0, S_D = 3, S_DD = 6, S_R0 = 7, S_RK = 16, S_RKK = 25, S_THETA = 34, S_ARC = 35,
    S_POINT = 36, S_BASE = 37, S_EI = 40, S_EJ = 43, S_EN = 46, S_R0A = 49, S_DR = 50, S_TH0 = 51,
    S_DTH = 52, S_DH = 53
};

static const double TWO_PI = 2.0 * 3.141592653589793;
static const double PI = 3.141592653589793;

static double clip01(double u)
{
    return u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
}

static double clip(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static double sign(double x)
{
    return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : x);
}

/* numpy's float mod (the sign of the divisor), for b > 0 */
static double pymod(double a, double b)
{
    double m = fmod(a, b);
    if (m != 0.0) {
        if (m < 0.0)
            m += b;
    } else {
        m = 0.0;
    }
    return m;
}

/* Nearest point of arc row g to x: distance (return) and progress *u. */
static double arc_distance(const double *g, const double *x, double *u_out)
{
    double rel[3] = {x[0] - g[S_BASE], x[1] - g[S_BASE + 1], x[2] - g[S_BASE + 2]};
    double X = rel[0] * g[S_EI] + rel[1] * g[S_EI + 1] + rel[2] * g[S_EI + 2];
    double Y = rel[0] * g[S_EJ] + rel[1] * g[S_EJ + 1] + rel[2] * g[S_EJ + 2];
    double H = rel[0] * g[S_EN] + rel[1] * g[S_EN + 1] + rel[2] * g[S_EN + 2];
    double T0 = g[S_TH0], DT = g[S_DTH], R0 = g[S_R0A], DR = g[S_DR], DH = g[S_DH];
    double adth = fabs(DT);
    int64_t nturn = (int64_t)ceil(adth / TWO_PI) + 1;
    double phi = atan2(Y, X);
    double delta = pymod(sign(DT) * (phi - T0), TWO_PI);
    double max_step = (0.5 * PI) / adth;
    double best_d2 = INFINITY, best_u = 0.0;
    int found = 0;
    for (int64_t k = 0; k < nturn + 2; k++) {
        double u;
        if (k < nturn)
            u = (delta + TWO_PI * (double)k) / adth;
        else
            u = k == nturn ? 0.0 : 1.0;
        u = clip01(u);
        for (int it = 0; it < 8; it++) {
            double th = T0 + u * DT;
            double c = cos(th), sn = sin(th);
            double r = R0 + u * DR;
            double ex = r * c - X, ey = r * sn - Y, ez = u * DH - H;
            double px = DR * c - r * DT * sn, py = DR * sn + r * DT * c;
            double qx = -2.0 * DR * DT * sn - r * DT * DT * c;
            double qy = 2.0 * DR * DT * c - r * DT * DT * sn;
            double g1 = ex * px + ey * py + ez * DH;
            double g2 = px * px + py * py + DH * DH + ex * qx + ey * qy;
            double step = g2 > 0.0 ? -g1 / g2 : -sign(g1) * max_step;
            u = clip01(u + clip(step, -max_step, max_step));
        }
        double th = T0 + u * DT;
        double r = R0 + u * DR;
        double a = r * cos(th) - X, b = r * sin(th) - Y, h = u * DH - H;
        double d2 = a * a + b * b + h * h;
        if (!found || d2 < best_d2) { /* the first of equal minima, as numpy's argmin */
            best_d2 = d2;
            best_u = u;
            found = 1;
        }
    }
    *u_out = best_u;
    return sqrt(best_d2);
}

/* Angle (rad) between R and the orientation of row g at progress *u (updated on points). */
static double orientation(const double *g, const double *R, double *u, int axis_only)
{
    const double *R0 = g + S_R0, *RK = g + S_RK, *RKK = g + S_RKK;
    double theta = g[S_THETA];
    if (g[S_POINT] != 0.0 && theta > 0.0) {
        double M[9], K[9], KM[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                M[3 * i + j] = R0[i] * R[j] + R0[3 + i] * R[3 + j] + R0[6 + i] * R[6 + j];
                K[3 * i + j] = R0[i] * RK[j] + R0[3 + i] * RK[3 + j] + R0[6 + i] * RK[6 + j];
            }
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                KM[3 * i + j] = K[3 * i] * M[j] + K[3 * i + 1] * M[3 + j] + K[3 * i + 2] * M[6 + j];
        double alpha = KM[0] + KM[4] + KM[8];
        double beta = 0.0;
        double KKM[3];
        for (int i = 0; i < 3; i++)
            KKM[i] = K[3 * i] * KM[i] + K[3 * i + 1] * KM[3 + i] + K[3 * i + 2] * KM[6 + i];
        beta = KKM[0] + KKM[1] + KKM[2];
        double star = pymod(atan2(-alpha, -beta), TWO_PI);
        double h_th = -alpha * sin(theta) - beta * cos(theta);
        double h_0 = -alpha * sin(0.0) - beta * cos(0.0);
        double ends = h_th > h_0 ? theta : 0.0;
        double phi = star <= theta ? star : ends;
        *u = phi / theta;
    }
    double ang = *u * theta;
    double s = sin(ang), c1 = 1.0 - cos(ang);
    double Ru[9], rel[9];
    for (int k = 0; k < 9; k++)
        Ru[k] = R0[k] + s * RK[k] + c1 * RKK[k];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            rel[3 * i + j] = Ru[i] * R[j] + Ru[3 + i] * R[3 + j] + Ru[6 + i] * R[6 + j];
    if (axis_only)
        return atan2(hypot(rel[2], rel[5]), rel[8]);
    double v0 = rel[7] - rel[5], v1 = rel[2] - rel[6], v2 = rel[3] - rel[1];
    return atan2(0.5 * sqrt(v0 * v0 + v1 * v1 + v2 * v2), 0.5 * ((rel[0] + rel[4] + rel[8]) - 1.0));
}

/* Distance of x to row g (return), with the progress *u of the nearest point. */
static double distance(const double *g, const double *x, double *u)
{
    if (g[S_ARC] != 0.0)
        return arc_distance(g, x, u);
    double r0 = x[0] - g[S_P0], r1 = x[1] - g[S_P0 + 1], r2 = x[2] - g[S_P0 + 2];
    double dd = g[S_DD];
    *u = clip01((r0 * g[S_D] + r1 * g[S_D + 1] + r2 * g[S_D + 2]) / (dd > 0.0 ? dd : 1.0));
    double e0 = r0 - *u * g[S_D], e1 = r1 - *u * g[S_D + 1], e2 = r2 - *u * g[S_D + 2];
    return sqrt(e0 * e0 + e1 * e1 + e2 * e2);
}

/* For poses i < m (p (m,3) m, R (m,3,3)) and their candidate rows [first_i, last_i) of G (n, W):
 * dmin_i the distance to the nearest, amin_i the least angle among those within `tie` of it, and
 * the chosen row choice_i with its progress u_i (tracker.py locate_on_lines): least angle among
 * the tied, then the nearest, then the latest row. Only the tied candidates need their angle (the
 * others are infinity in every comparison), so the orientation is computed for those alone. */
RP_EXPORT void rp_path_locate(const double *G, int64_t n, const double *p, const double *R, int64_t m,
                              const int64_t *first, const int64_t *last, double tie, double angle_tie,
                              int64_t axis_only, double *dmin, double *amin, int64_t *choice, double *u_out)
{
    enum { CAP = 64 }; /* candidates kept per pose; beyond, the later passes compute them again */
    double dist_c[CAP], ang_c[CAP], u_c[CAP];
    for (int64_t i = 0; i < m; i++) {
        const double *x = p + 3 * i, *Ri = R + 9 * i;
        int64_t a = first[i], b = last[i];
        double best_d = INFINITY, best_a = INFINITY, best_k = INFINITY;
        for (int64_t j = a; j < b; j++) { /* the nearest distance */
            double u, d = distance(G + RP_SEG_W * j, x, &u);
            if (j - a < CAP) {
                dist_c[j - a] = d;
                u_c[j - a] = u;
            }
            if (j == a || d < best_d)
                best_d = d;
        }
        for (int pass = 0; pass < 3; pass++) {
            for (int64_t j = a; j < b; j++) {
                const double *g = G + RP_SEG_W * j;
                double d, ang, u;
                if (j - a < CAP) {
                    d = dist_c[j - a];
                    u = u_c[j - a];
                } else {
                    d = distance(g, x, &u);
                }
                if (!(d <= best_d + tie))
                    continue; /* not tied: its angle counts as infinity */
                if (pass == 0 || j - a >= CAP) {
                    ang = orientation(g, Ri, &u, (int)axis_only);
                    if (j - a < CAP) {
                        ang_c[j - a] = ang;
                        u_c[j - a] = u;
                    }
                } else {
                    ang = ang_c[j - a];
                }
                if (pass == 0) { /* the least angle among the tied */
                    if (ang < best_a)
                        best_a = ang;
                    continue;
                }
                double key = ang <= best_a + angle_tie ? d : INFINITY;
                if (pass == 1) { /* the nearest among those */
                    if (key < best_k)
                        best_k = key;
                } else if (key <= best_k + angle_tie) { /* the latest of them */
                    choice[i] = j;
                    u_out[i] = u;
                }
            }
        }
        dmin[i] = best_d;
        amin[i] = best_a;
    }
}

RP_GALLOP_SEARCH(lower, int64_t) /* the first k with lines[k] >= x (right: > x) */

/* The candidate rows of each pose (redundpost/path/tracker.py _nearest): over the n >= 1 segment
 * lines (non-decreasing), first = searchsorted(lines, lo, left), last = max(searchsorted(lines,
 * hi, right), first + 1), first = min(first, n - 1), last = min(last, n) (numpy's searchsorted:
 * the first index whose line is >= lo, resp. > hi). Returns the smallest first. */
RP_EXPORT int64_t rp_line_windows(const int64_t *lines, int64_t n, const int64_t *lo, const int64_t *hi, int64_t m,
                                  int64_t *first, int64_t *last)
{
    int64_t least = n, h[2] = {0, 0}, hx[2] = {INT64_MIN, INT64_MIN};
    for (int64_t i = 0; i < m; i++) {
        int64_t f = lower(lines, n, lo[i], 0, h, hx), l = lower(lines, n, hi[i], 1, h + 1, hx + 1);
        if (l < f + 1)
            l = f + 1;
        if (f > n - 1)
            f = n - 1;
        if (l > n)
            l = n;
        first[i] = f;
        last[i] = l;
        if (f < least)
            least = f;
    }
    return least;
}
