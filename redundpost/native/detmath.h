/* sin, cos, atan2 and acos in plain IEEE double arithmetic, the same operations in the same order as
 * redundpost/rotations.py sin_cos / atan2 / acos (so the same bits in C and numpy): the C library's
 * functions pick variants by the CPU (glibc's FMA ones), which round the last bit differently, and
 * the optimal time law's second differences of the path amplify a last bit some 1e5 times into the
 * written digits. fdlibm's kernels: sin and cos by a Cody-Waite reduction by pi/2 in three parts
 * (|x| up to about 1e6), atan by its reduction to four intervals; within 2 ulp. Needs
 * -ffp-contract=off (setup.py): a fused multiply-add would round differently. */
#ifndef RP_DETMATH_H
#define RP_DETMATH_H

#include <math.h>

static inline void rp_sin_cos(double x, double *sn, double *cs)
{
    double k = rint(x * 0.63661977236758134308);
    double r = ((x - k * 1.57079632673412561417e+00) - k * 6.07710050630396597660e-11) - k * 2.02226624879595063154e-21;
    double z = r * r;
    double s = r + r * z * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * (-1.98412698298579493134e-04
               + z * (2.75573137070700676789e-06 + z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))));
    double c = 1.0 - 0.5 * z + z * z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03
               + z * (2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07 + z * (2.08757232129817482790e-09
               + z * -1.13596475577881948265e-11)))));
    double q = fmod(k, 4.0);
    if (q < 0.0)
        q += 4.0;
    if (q == 0.0) {
        *sn = s;
        *cs = c;
    } else if (q == 1.0) {
        *sn = c;
        *cs = -s;
    } else if (q == 2.0) {
        *sn = -s;
        *cs = -c;
    } else {
        *sn = -c;
        *cs = s;
    }
}

static inline double rp_sin(double x)
{
    double s, c;
    rp_sin_cos(x, &s, &c);
    return s;
}

static inline double rp_cos(double x)
{
    double s, c;
    rp_sin_cos(x, &s, &c);
    return c;
}

/* atan of x >= 0 (x may be +inf). */
static inline double rp_atan_nonneg(double x)
{
    static const double hi[4] = {4.63647609000806093515e-01, 7.85398163397448278999e-01, 9.82793723247329054082e-01,
                                 1.57079632679489655800e+00};
    static const double lo[4] = {2.26987774529616870924e-17, 3.06161699786838301793e-17, 1.39033110312309984516e-17,
                                 6.12323399573676603587e-17};
    int i;
    double t;
    if (x < 0.4375) {
        i = -1;
        t = x;
    } else if (x < 0.6875) {
        i = 0;
        t = (2.0 * x - 1.0) / (2.0 + x);
    } else if (x < 1.1875) {
        i = 1;
        t = (x - 1.0) / (x + 1.0);
    } else if (x < 2.4375) {
        i = 2;
        t = (x - 1.5) / (1.0 + 1.5 * x);
    } else {
        i = 3;
        t = -1.0 / x;
    }
    double z = t * t, w = z * z;
    double s1 = z * (3.33333333333329318027e-01 + w * (1.42857142725034663711e-01 + w * (9.09088713343650656196e-02
                + w * (6.66107313738753120669e-02 + w * (4.97687799461593236017e-02 + w * 1.62858201153657823623e-02)))));
    double s2 = w * (-1.99999999998764832476e-01 + w * (-1.11111104054623557880e-01 + w * (-7.69187620504482999495e-02
                + w * (-5.83357013379057348645e-02 + w * -3.65315727442169155270e-02))));
    if (i < 0)
        return t - t * (s1 + s2);
    return hi[i] - ((t * (s1 + s2) - lo[i]) - t);
}

static inline double rp_atan2(double y, double x)
{
    double ay = fabs(y), ax = fabs(x), z;
    if (ay == 0.0)
        z = 0.0;
    else if (ax == 0.0)
        z = 0.5 * 3.1415926535897931160e+00;
    else
        z = rp_atan_nonneg(ay / ax);
    if (x < 0.0)
        z = ay == 0.0 ? 3.1415926535897931160e+00 : 3.1415926535897931160e+00 - (z - 1.2246467991473531772e-16);
    return signbit(y) ? -z : z;
}

/* acos of x in [-1, 1]: atan2(sqrt((1 - x)(1 + x)), x). */
static inline double rp_acos(double x)
{
    return rp_atan2(sqrt((1.0 - x) * (1.0 + x)), x);
}

#endif
