/* Jerk-limited block profiles (redundpost/path/scurve.py, profiles and _timed_speed): the numpy
 * expressions, element by element and operation for operation (np.minimum / np.maximum keep NaN in
 * their first argument, np.where is a choice), so the bits are the same.
 *
 * transition(dv, a, j): a speed change by |dv| at acceleration a, jerk j: jerk phase tj = a / j and
 * constant-acceleration phase tk = |dv| / a - a / j where |dv| j >= a^2, else tj = sqrt(|dv| / j),
 * tk = 0. A block: transitions v0 -> vc and vc -> v1, the cruise in between; vc the largest speed
 * (64 bisection steps) whose transitions fit in S, or for a G93 block (dur not NaN) the one making
 * it last dur. out (9, n): vc, Ta, Tc, Td, T, ja, ka, jd, kd (s, m/s).
 */
#include "rp.h"
#include "npsem.h"

#include <float.h>

#define ITER 64 /* scurve._ITER */

static void transition(double dv, double a, double j, double *tj, double *tk)
{
    dv = fabs(dv);
    int full = dv * j >= a * a;
    *tj = full ? a / j : sqrt(dv / j);
    *tk = np_max(full ? dv / a - a / j : 0.0, 0.0);
}

/* scurve._block_time: Ta, Td and the distance left for the cruise. */
static double block_time(double v0, double v1, double vc, double S, double a, double j, double *Ta, double *Td)
{
    double ja, ka, jd, kd;
    transition(vc - v0, a, j, &ja, &ka);
    transition(vc - v1, a, j, &jd, &kd);
    *Ta = 2 * ja + ka;
    *Td = 2 * jd + kd;
    return S - 0.5 * (v0 + vc) * *Ta - 0.5 * (vc + v1) * *Td;
}

static double total(double v0, double v1, double vc, double S, double a, double j)
{
    double Ta, Td, rest = block_time(v0, v1, vc, S, a, j, &Ta, &Td);
    return Ta + Td + np_max(rest, 0.0) / (vc > 0 ? vc : INFINITY);
}

/* scurve._timed_speed */
static double timed_speed(double v0, double v1, double fastest, double S, double a, double j, double dur)
{
    double lo = np_min(np_max(v0, v1), fastest), hi = fastest;
    double lo_b = lo, hi_b = hi;
    for (int k = 0; k < ITER; k++) {
        double mid = 0.5 * (lo_b + hi_b);
        int slow = total(v0, v1, mid, S, a, j) > dur;
        if (slow)
            lo_b = mid;
        else
            hi_b = mid;
    }
    double vc = 0.5 * (lo_b + hi_b);
    vc = total(v0, v1, fastest, S, a, j) >= dur ? fastest : vc;
    return lo > 0 && total(v0, v1, lo, S, a, j) <= dur ? lo : vc;
}

RP_EXPORT void rp_scurve_profiles(const double *V0, const double *V1, const double *vmax, const double *Sv,
                                  const double *av, const double *jv, const double *dur, int64_t n, double *out)
{
    for (int64_t i = 0; i < n; i++) {
        double v0 = V0[i], v1 = V1[i], S = Sv[i], d = dur[i], Ta, Td;
        int moving = S > 0;
        double a = moving ? av[i] : 1.0, j = moving ? jv[i] : 1.0;
        double lo = np_max(v0, v1);
        double hi = np_max(lo, np_min(vmax[i], sqrt(a * S + 0.5 * (v0 * v0 + v1 * v1))));
        int fits = block_time(v0, v1, hi, S, a, j, &Ta, &Td) >= 0;
        double lo_b = lo, hi_b = hi;
        for (int k = 0; k < ITER; k++) {
            double mid = 0.5 * (lo_b + hi_b);
            int ok = block_time(v0, v1, mid, S, a, j, &Ta, &Td) >= 0;
            if (ok)
                lo_b = mid;
            else
                hi_b = mid;
        }
        double vc = fits ? hi : lo_b;
        if (!isnan(d) && moving)
            vc = timed_speed(v0, v1, vc, S, a, j, d);
        double rest = block_time(v0, v1, vc, S, a, j, &Ta, &Td);
        double Tc = vc > 0 ? np_max(rest, 0.0) / (vc > 0 ? vc : 1.0) : 0.0;
        double ja, ka, jd, kd;
        transition(vc - v0, a, j, &ja, &ka);
        transition(vc - v1, a, j, &jd, &kd);
        out[i] = vc;
        out[n + i] = moving ? Ta : 0.0;
        out[2 * n + i] = moving ? Tc : 0.0;
        out[3 * n + i] = moving ? Td : 0.0;
        out[4 * n + i] = moving ? Ta + Tc + Td : nan_to_num(d);
        out[5 * n + i] = ja;
        out[6 * n + i] = ka;
        out[7 * n + i] = jd;
        out[8 * n + i] = kd;
    }
}
