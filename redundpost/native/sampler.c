/* Per-sample evaluation of trapezoid blocks (redundpost/path/sampler.py, _evaluate_compiled).
 *
 * rp_trapezoid_piece: the samples s0 .. s0 + n - 1 of a batch of nb blocks. ints (4, nb): first
 * sample, grid samples, first grid index lo, source line of each block; sample i lies in block b,
 * the last with first[b] <= i (blocks without samples are passed over); with k = i - first[b] its
 * time is the grid time t = (lo[b] + k) ipo if k < ngrid[b], else the block end t = T1[b].
 * f (15, nb): T1 T0 T v0 vc ta tc acc S theta v1 sa sc half_acc S_safe (sampler._PerBlock.NAMES);
 * P0, P1 (nb, 3), R0, RK (R0 K), RKK (R0 K^2), R1 (nb, 3, 3); flags (3, nb) bytes: trans,
 * rot_only, is_arc.
 * Writes fout (16 n: t, p (n, 3), R (n, 3, 3), v, omega, progress u), iout (2, n: block, line) and
 * is_end (n bytes); arc positions are done by the caller from u.
 * Per sample: tau = T for a block end, else (t - T0) * (T / span) (span = T1 - T0, 1 where not
 * > 0); the trapezoid s(tau), ds/dtau; s clipped to [0, S], ds/dtau to >= 0 (NaN kept, as numpy's
 * clip and maximum); u = s / S_safe clipped to [0, 1]; position p0 + u (p1 - p0); rotation
 * R0 + sin(u theta) R0 K + (1 - cos(u theta)) R0 K^2 (Rodrigues); a block end is exactly the
 * block's end pose and planned junction speed v1. The numpy expressions of sampler._sample_batch
 * and _evaluate_trapezoid, operation for operation, so the bits are the same.
 */
#include "rp.h"
#include "npsem.h"
#include "detmath.h"

/* A sample's pose and rates from its progress u and path speed sdot (the shared tail of both
 * profiles): the block end is exactly its end pose; else p0 + u (p1 - p0) and
 * R0 + sin(u theta) R0 K + (1 - cos(u theta)) R0 K^2; v = sdot where the block translates, omega
 * sdot theta / S (sdot for a rotation-only block). */
static void place(int64_t i, int64_t b, int end, double u, double sdot, double theta, double S_safe, int64_t nb,
                  const double *const *pose, const uint8_t *flags, double *p, double *R, double *v,
                  double *omega, double *u_out)
{
    u_out[i] = u;
    const double *p0 = pose[0] + 3 * b, *p1 = pose[1] + 3 * b, *r0 = pose[2] + 9 * b, *rk = pose[3] + 9 * b;
    const double *rkk = pose[4] + 9 * b, *r1 = pose[5] + 9 * b;
    double *pi = p + 3 * i, *Ri = R + 9 * i;
    if (end) {
        for (int k = 0; k < 3; k++)
            pi[k] = p1[k];
        for (int k = 0; k < 9; k++)
            Ri[k] = r1[k];
    } else {
        for (int k = 0; k < 3; k++)
            pi[k] = p0[k] + u * (p1[k] - p0[k]);
        double ang = u * theta;
        double sn, cs;
        rp_sin_cos(ang, &sn, &cs);
        double cs1 = 1.0 - cs;
        for (int k = 0; k < 9; k++)
            Ri[k] = r0[k] + sn * rk[k] + cs1 * rkk[k];
    }
    if (flags[b]) {
        v[i] = sdot;
        omega[i] = sdot * theta / S_safe;
    } else {
        v[i] = 0.0;
        omega[i] = flags[nb + b] ? sdot : 0.0;
    }
}

static void evaluate(int64_t i, int64_t b, double ti, int end, const double *f, int64_t nb,
                     const double *const *pose, const uint8_t *flags, double *p, double *R, double *v,
                     double *omega, double *u_out)
{
    double T1 = f[0 * nb + b], T0 = f[1 * nb + b], T = f[2 * nb + b];
    double v0 = f[3 * nb + b], vc = f[4 * nb + b], ta = f[5 * nb + b], tc = f[6 * nb + b];
    double acc = f[7 * nb + b], S = f[8 * nb + b], theta = f[9 * nb + b], v1 = f[10 * nb + b];
    double sa = f[11 * nb + b], sc = f[12 * nb + b], half_acc = f[13 * nb + b], S_safe = f[14 * nb + b];
    double tau, s, sdot, u;
    if (end) {
        tau = T;
    } else {
        double span = T1 - T0;
        tau = (ti - T0) * (T / (span > 0 ? span : 1.0));
    }
    double t1 = tau - ta;
    double t2 = tau - ta - tc;
    if (tau < ta) {
        s = v0 * tau + half_acc * tau * tau;
        sdot = v0 + acc * tau;
    } else if (t2 < 0) {
        s = sa + vc * t1;
        sdot = vc;
    } else {
        s = sc + vc * t2 - half_acc * t2 * t2;
        sdot = vc - acc * t2;
    }
    if (!isnan(s)) { /* np.clip(s, 0, S) */
        s = s > 0.0 ? s : 0.0;
        s = s < S ? s : S;
    }
    if (!(sdot >= 0.0 || isnan(sdot))) /* np.maximum(sdot, 0) */
        sdot = 0.0;
    if (end) {
        sdot = v1;
        u = 1.0;
    } else {
        u = s / S_safe;
        if (!isnan(u)) { /* np.clip(u, 0, 1) */
            u = u > 0.0 ? u : 0.0;
            u = u < 1.0 ? u : 1.0;
        }
    }
    place(i, b, end, u, sdot, theta, S_safe, nb, pose, flags, p, R, v, omega, u_out);
}

/* The last block b with first[b] <= s0 (np.searchsorted(first, s0, 'right') - 1). */
static int64_t first_block(const int64_t *first, int64_t nb, int64_t s0)
{
    int64_t lo_b = 0, hi_b = nb;
    while (hi_b - lo_b > 1) {
        int64_t mid = lo_b + (hi_b - lo_b) / 2;
        if (first[mid] <= s0)
            lo_b = mid;
        else
            hi_b = mid;
    }
    return lo_b;
}

/* Sample idx of the grid: its block (*b, advanced from its value for the previous sample), whether
 * it is the block's end sample (*end: past the block's ngrid grid points) and its time (s): the
 * block's end time f[b] (row 0 of f, T1) or (lo + k) ipo. ints (4, nb): first sample, ngrid, lo, line. */
static inline double grid_step(const int64_t *ints, int64_t nb, double ipo, const double *f, int64_t idx,
                               int64_t *b, int *end)
{
    const int64_t *first = ints, *ngrid = ints + nb, *lo = ints + 2 * nb;
    while (*b + 1 < nb && first[*b + 1] <= idx)
        (*b)++;
    int64_t k = idx - first[*b];
    *end = k >= ngrid[*b];
    return *end ? f[*b] : (double)(lo[*b] + k) * ipo;
}

RP_EXPORT void rp_trapezoid_piece(int64_t s0, int64_t n, const int64_t *ints, int64_t nb, double ipo,
                                  const double *f, const double *P0, const double *P1, const double *R0,
                                  const double *RK, const double *RKK, const double *R1, const uint8_t *flags,
                                  double *fout, int64_t *iout, uint8_t *is_end)
{
    const double *pose[6] = {P0, P1, R0, RK, RKK, R1};
    const int64_t *first = ints, *line = ints + 3 * nb;
    double *t = fout, *p = fout + n, *R = fout + 4 * n, *v = fout + 13 * n, *omega = fout + 14 * n;
    double *u_out = fout + 15 * n;
    int64_t *bi = iout, *line_out = iout + n;
    if (n <= 0 || nb <= 0)
        return;
    int64_t b = first_block(first, nb, s0);
    for (int64_t i = 0; i < n; i++) {
        int end;
        double ti = grid_step(ints, nb, ipo, f, s0 + i, &b, &end);
        t[i] = ti;
        bi[i] = b;
        is_end[i] = (uint8_t)end;
        line_out[i] = line[b];
        evaluate(i, b, ti, end, f, nb, pose, flags, p, R, v, omega, u_out);
    }
}

/* Block table rows (geometry.TABLE, 22 doubles) of a run of straight moves (program.Moves columns:
 * rapid bytes, start and end (n, 6), feed, duration (NaN: none), line): start, end, centre 0, kind
 * (0 rapid, 1 line), feed, duration, normal 2 (G17), clockwise 0, turns 0, line. Returns the first
 * row that is a feed move with neither a feed > 0 nor a duration > 0 (the caller raises its
 * located error), or -1. */
RP_EXPORT int64_t rp_moves_table(const uint8_t *rapid, const double *start, const double *end, const double *feed,
                                 const double *duration, const int64_t *line, int64_t n, double *tab)
{
    int64_t bad = -1;
    for (int64_t i = 0; i < n; i++) {
        double *row = tab + 22 * i;
        for (int k = 0; k < 6; k++) {
            row[k] = start[6 * i + k];
            row[6 + k] = end[6 * i + k];
        }
        row[12] = row[13] = row[14] = 0.0;
        row[15] = rapid[i] ? 0.0 : 1.0;
        row[16] = feed[i];
        row[17] = duration[i];
        row[18] = 2.0;
        row[19] = row[20] = 0.0;
        row[21] = (double)line[i];
        if (bad < 0 && !rapid[i] && !(feed[i] > 0) && !(duration[i] > 0))
            bad = i;
    }
    return bad;
}

/* S-curve pieces (sampler._evaluate with scurve.evaluate), in two calls around numpy's cubes
 * (numpy's power is not the C library's pow on every machine):
 * rp_scurve_times: per sample (found as in rp_trapezoid_piece; ints (4, nb), f (16, nb): T1 T0 T v0
 * vc Ta Tc ja ka jd kd jerk S theta v1 S_safe) its time t, block, line, is_end and in tt (9, n):
 * tau, then the clipped phase times t1, t3 of the accelerating and t1, t3 of the decelerating
 * transition (rows 1-4); the caller writes their cubes into rows 5-8. */
RP_EXPORT void rp_scurve_times(int64_t s0, int64_t n, const int64_t *ints, int64_t nb, double ipo, const double *f,
                               double *t, int64_t *iout, uint8_t *is_end, double *tt)
{
    const int64_t *first = ints, *line = ints + 3 * nb;
    int64_t *bi = iout, *line_out = iout + n;
    if (n <= 0 || nb <= 0)
        return;
    int64_t b = first_block(first, nb, s0);
    for (int64_t i = 0; i < n; i++) {
        int end;
        double ti = grid_step(ints, nb, ipo, f, s0 + i, &b, &end);
        double T1 = f[b], T0 = f[nb + b], T = f[2 * nb + b], Ta = f[5 * nb + b], Tc = f[6 * nb + b];
        double ja = f[7 * nb + b], ka = f[8 * nb + b], jd = f[9 * nb + b], kd = f[10 * nb + b];
        t[i] = ti;
        bi[i] = b;
        is_end[i] = (uint8_t)end;
        line_out[i] = line[b];
        double span = T1 - T0;
        double tau = end ? T : (ti - T0) * (T / (span > 0 ? span : 1.0));
        double td = tau - Ta - Tc;
        tt[i] = tau;
        tt[n + i] = np_clip(tau, 0.0, ja);
        tt[2 * n + i] = np_clip(tau - ja - ka, 0.0, ja);
        tt[3 * n + i] = np_clip(td, 0.0, jd);
        tt[4 * n + i] = np_clip(td - jd - kd, 0.0, jd);
    }
}

/* scurve._transition_at for one sample: s and s' after tau of a transition from speed vs (sign +1
 * accelerating, -1 decelerating), phases tj, tk, jerk j; t1, t3 clipped as above, c1, c3 their
 * cubes (numpy's). */
static void transition_at(double tau, double vs, double sign, double tj, double tk, double j, double t1,
                          double t3, double c1, double c3, double *s, double *v)
{
    double ap = j * tj;
    double t2 = np_clip(tau - tj, 0.0, tk);
    double v1 = vs + sign * 0.5 * j * tj * tj;
    double v2 = v1 + sign * ap * tk;
    *s = (vs * t1 + sign * j * c1 / 6.0 + v1 * t2 + sign * 0.5 * ap * t2 * t2
          + v2 * t3 + sign * (0.5 * ap * t3 * t3 - j * c3 / 6.0));
    *v = vs + sign * (0.5 * j * t1 * t1 + ap * t2 + ap * t3 - 0.5 * j * t3 * t3);
}

/* rp_scurve_samples: from rp_scurve_times' rows and the cubes, s(tau) and s'(tau) of the S-curve
 * (scurve.evaluate: the two transitions and the cruise between), the sample's progress, pose and
 * rates (place). Writes fout as rp_trapezoid_piece (16 n: t is already there, p, R, v, omega, u). */
RP_EXPORT void rp_scurve_samples(int64_t n, const int64_t *iout, const uint8_t *is_end, int64_t nb,
                                 const double *f, const double *tt, const double *P0, const double *P1,
                                 const double *R0, const double *RK, const double *RKK, const double *R1,
                                 const uint8_t *flags, double *fout)
{
    const double *pose[6] = {P0, P1, R0, RK, RKK, R1};
    double *p = fout + n, *R = fout + 4 * n, *v = fout + 13 * n, *omega = fout + 14 * n, *u_out = fout + 15 * n;
    for (int64_t i = 0; i < n; i++) {
        int64_t b = iout[i];
        int end = is_end[i] != 0;
        double v0 = f[3 * nb + b], vc = f[4 * nb + b], Ta = f[5 * nb + b], Tc = f[6 * nb + b];
        double ja = f[7 * nb + b], ka = f[8 * nb + b], jd = f[9 * nb + b], kd = f[10 * nb + b];
        double j = f[11 * nb + b], S = f[12 * nb + b], theta = f[13 * nb + b], v1 = f[14 * nb + b];
        double S_safe = f[15 * nb + b];
        double tau = tt[i], sa, va, sd, vd;
        transition_at(tau, v0, 1.0, ja, ka, j, tt[n + i], tt[2 * n + i], tt[5 * n + i], tt[6 * n + i], &sa, &va);
        transition_at(tau - Ta - Tc, vc, -1.0, jd, kd, j, tt[3 * n + i], tt[4 * n + i], tt[7 * n + i],
                      tt[8 * n + i], &sd, &vd);
        double cruise = np_clip(tau - Ta, 0.0, Tc);
        double s = tau > Ta + Tc ? sa + vc * Tc + sd : sa + vc * cruise;
        double sdot = tau < Ta ? va : (tau <= Ta + Tc ? vc : vd);
        s = np_clip(s, 0.0, S);
        if (!(sdot >= 0.0 || isnan(sdot))) /* np.maximum(v, 0) */
            sdot = 0.0;
        double u;
        if (end) {
            sdot = v1;
            u = 1.0;
        } else {
            u = np_clip(s / S_safe, 0.0, 1.0);
        }
        place(i, b, end, u, sdot, theta, S_safe, nb, pose, flags, p, R, v, omega, u_out);
    }
}
