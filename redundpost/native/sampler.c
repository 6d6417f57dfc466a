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
        double sn = sin(ang);
        double cs1 = 1.0 - cos(ang);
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

RP_EXPORT void rp_trapezoid_piece(int64_t s0, int64_t n, const int64_t *ints, int64_t nb, double ipo,
                                  const double *f, const double *P0, const double *P1, const double *R0,
                                  const double *RK, const double *RKK, const double *R1, const uint8_t *flags,
                                  double *fout, int64_t *iout, uint8_t *is_end)
{
    const double *pose[6] = {P0, P1, R0, RK, RKK, R1};
    const int64_t *first = ints, *ngrid = ints + nb, *lo = ints + 2 * nb, *line = ints + 3 * nb;
    double *t = fout, *p = fout + n, *R = fout + 4 * n, *v = fout + 13 * n, *omega = fout + 14 * n;
    double *u_out = fout + 15 * n;
    int64_t *bi = iout, *line_out = iout + n;
    if (n <= 0 || nb <= 0)
        return;
    int64_t lo_b = 0, hi_b = nb; /* the last b with first[b] <= s0 (np.searchsorted 'right' - 1) */
    while (hi_b - lo_b > 1) {
        int64_t mid = lo_b + (hi_b - lo_b) / 2;
        if (first[mid] <= s0)
            lo_b = mid;
        else
            hi_b = mid;
    }
    int64_t b = lo_b;
    for (int64_t i = 0; i < n; i++) {
        int64_t idx = s0 + i;
        while (b + 1 < nb && first[b + 1] <= idx)
            b++;
        int64_t k = idx - first[b];
        int end = k >= ngrid[b];
        double ti = end ? f[b] : (double)(lo[b] + k) * ipo;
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
