/* Rotation helpers shared by the kernels. KUKA ABC angles (rad) to a rotation matrix, R = Rz(a)
 * Ry(b) Rx(c), row-major: the operations of redundpost/rotations.py abc_to_matrix in the same order
 * (so the same bits; the sampler's block geometry, geometry.c, and verify's end matching,
 * verifycheck.c); an angle against a tolerance without atan2 (verifycheck.c, density.c). */
#ifndef RP_ROTATIONS_H
#define RP_ROTATIONS_H

#include <math.h>

#include "detmath.h"

static inline void rp_abc_matrix(double a, double b, double c, double *r)
{
    double ca, sa, cb, sb, cc, sc;
    rp_sin_cos(a, &sa, &ca);
    rp_sin_cos(b, &sb, &cb);
    rp_sin_cos(c, &sc, &cc);
    r[0] = ca * cb;
    r[1] = ca * sb * sc - sa * cc;
    r[2] = ca * sb * cc + sa * sc;
    r[3] = sa * cb;
    r[4] = sa * sb * sc + ca * cc;
    r[5] = sa * sb * cc - ca * sc;
    r[6] = -sb;
    r[7] = cb * sc;
    r[8] = cb * cc;
}

/* The multipliers of tan(tol) between which rp_atan2_within asks atan2 (band[0] < 0: always). */
static inline void rp_tan_band(double tol, double *band)
{
    if (tol >= 0.0 && tol < 1.0) {
        band[0] = tan(tol) * (1.0 - 1e-9);
        band[1] = tan(tol) * (1.0 + 1e-9);
    } else {
        band[0] = band[1] = -1.0;
    }
}

/* atan2(y, x) <= tol for y >= 0 (an angle from a rotation matrix: |vee| / 2 against (tr - 1) / 2, or
 * the tool axis' hypot against its cosine), band from rp_tan_band(tol). For x > 0 the angle is
 * atan(y / x), increasing in y / x: y against x tan(tol) decides; within 1e-9 of the boundary, far
 * beyond the rounding of atan2, tan and the product, atan2 does. The same answer as atan2 always,
 * without its cost on most poses. */
static inline int rp_atan2_within(double y, double x, double tol, const double *band)
{
    if (x > 0.0 && band[0] >= 0.0) {
        if (y < x * band[0])
            return 1;
        if (y > x * band[1])
            return 0;
    }
    return atan2(y, x) <= tol;
}

#endif
