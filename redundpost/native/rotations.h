/* KUKA ABC angles (rad) to a rotation matrix, R = Rz(a) Ry(b) Rx(c), row-major: the operations of
 * redundpost/rotations.py abc_to_matrix in the same order (so the same bits). One copy for the
 * sampler's block geometry (geometry.c) and verify's event matching (verifycheck.c). */
#ifndef RP_ROTATIONS_H
#define RP_ROTATIONS_H

#include <math.h>

static inline void rp_abc_matrix(double a, double b, double c, double *r)
{
    double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cc = cos(c), sc = sin(c);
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

#endif
