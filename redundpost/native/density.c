/* Chord decimation (redundpost/dialects/density.py ChordSelector, chord_ok) with the chain's FK
 * inlined (chain.h, the batch FK of chain.c pose for pose: the same bits as CompiledFK.fk_batch).
 *
 * chord_ok(a, b): joint-linear interpolation from sample a to sample b, q(s) = q_a + s (q_b - q_a)
 * with s = (t_j - t_a) / (t_b - t_a), puts the TCP within tol (m) of the desired position p_j and
 * within tol (rad) of the desired rotation R_j (the angle of R_j R^T, rotations.py rotation_angle)
 * at every sample a < j < b. The answer does not depend on the order the samples are tested in, so
 * the middle one (where a chord strays furthest on an evenly curved move) goes first and the test
 * stops at the first group of samples with one out of tolerance (2 or 4 samples per FK call:
 * chain_lanes.h, the same bits pose for pose). The angle's product is written out here (numpy's goes
 * through BLAS, fused multiply-adds): the two agree to rounding, a sample within one rounding of the
 * tolerance may come out the other way.
 */
#include "chain_lanes_all.h"
#include "rotations.h"

/* q (nq) at sample j of the chord a -> b. */
static inline void chord_q(const double *Q, const double *t, int64_t nq, int64_t a, int64_t b, int64_t j, double *q)
{
    double s = (t[j] - t[a]) / (t[b] - t[a]);
    const double *qa = Q + a * nq, *qb = Q + b * nq;
    for (int64_t c = 0; c < nq; c++)
        q[c] = qa[c] + s * (qb[c] - qa[c]);
}

/* The TCP pose P (3) m, R (9) within tol of sample j's desired pose (the angle against tol by
 * rotations.h rp_atan2_within: atan2's answer, mostly without atan2). */
static inline int pose_ok(const double *P, const double *R, const double *Pd, const double *Rd, int64_t j, double tol,
                          const double *band)
{
    const double *pd = Pd + 3 * j, *rd = Rd + 9 * j;
    double d0 = P[0] - pd[0], d1 = P[1] - pd[1], d2 = P[2] - pd[2];
    if (!(sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= tol))
        return 0;
    double M[9]; /* R_desired R^T */
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            M[3 * i + k] = rd[3 * i] * R[3 * k] + rd[3 * i + 1] * R[3 * k + 1] + rd[3 * i + 2] * R[3 * k + 2];
    double v0 = M[7] - M[5], v1 = M[2] - M[6], v2 = M[3] - M[1];
    return rp_atan2_within(0.5 * sqrt(v0 * v0 + v1 * v1 + v2 * v2), 0.5 * ((M[0] + M[4] + M[8]) - 1.0), tol, band);
}

/* The samples a < j < b in test order, the middle one first: the k-th of them. */
static inline int64_t tested(int64_t a, int64_t mid, int64_t k)
{
    if (k == 0)
        return mid;
    int64_t j = a + k; /* a + 1, a + 2, ... with mid left out */
    return j >= mid ? j + 1 : j;
}

static int chord_ok(const double *K, const double *Rpw, const double *tpw, const double *Q, const double *t,
                    const double *Pd, const double *Rd, int64_t nq, int64_t a, int64_t b, double tol,
                    const double *band)
{
    if (b - a < 2)
        return 1;
    int64_t mid = (a + b) / 2, count = b - a - 1;
    int wide = rp_lanes4() ? 4 : 2;
    double qs[4][64], Ps[4][3], Rs[4][9];
    const double *q[4] = {qs[0], qs[1], qs[2], qs[3]};
    double *P[4] = {Ps[0], Ps[1], Ps[2], Ps[3]}, *R[4] = {Rs[0], Rs[1], Rs[2], Rs[3]};
    /* the middle sample and one more first (2 lanes: most chords that fail, fail there), then the
     * rest in groups of the widest lanes; a short group repeats its last sample */
    for (int64_t k = 0; k < count;) {
        int lanes = k ? wide : 2;
        int64_t x[4];
        for (int l = 0; l < lanes; l++) {
            x[l] = tested(a, mid, k + l < count ? k + l : count - 1);
            chord_q(Q, t, nq, a, b, x[l], qs[l]);
        }
        if (lanes == 4)
            rp_lanes4_program_poses(K, nq, q, Rpw, tpw, P, R);
        else
            rp_lanes2_program_poses(K, nq, q, Rpw, tpw, P, R);
        for (int l = 0; l < lanes; l++)
            if (!pose_ok(Ps[l], Rs[l], Pd, Rd, x[l], tol, band))
                return 0;
        k += lanes;
    }
    return 1;
}

/* chord_ok for the samples of a chunk: Q (n, nq) joints, t (n) s, Pd (n, 3) m, Rd (n, 3, 3) desired. */
RP_EXPORT int64_t rp_chord_ok(const double *K, const double *Rpw, const double *tpw, const double *Q,
                              const double *t, const double *Pd, const double *Rd, int64_t nq, int64_t a,
                              int64_t b, double tol)
{
    double band[2];
    rp_tan_band(tol, band);
    return chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, b, tol, band);
}

/* ChordSelector._greedy between the kept samples a < b: the rows kept strictly between them, in
 * order, into kept (at most b - a - 1); returns their count. Exponential then binary search. */
RP_EXPORT int64_t rp_chord_greedy(const double *K, const double *Rpw, const double *tpw, const double *Q,
                                  const double *t, const double *Pd, const double *Rd, int64_t nq, int64_t a,
                                  int64_t b, double tol, int64_t *kept)
{
    int64_t n = 0;
    double band[2];
    rp_tan_band(tol, band);
    while (b - a > 1 && !chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, b, tol, band)) {
        int64_t good = a + 1, step = 1;
        while (good + step < b && chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, good + step, tol, band)) {
            good += step;
            step *= 2;
        }
        int64_t lo = good, hi = good + step < b ? good + step : b;
        while (hi - lo > 1) {
            int64_t mid = (lo + hi) / 2; /* Python's // on non-negative integers */
            if (chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, mid, tol, band))
                lo = mid;
            else
                hi = mid;
        }
        kept[n++] = lo;
        a = lo;
    }
    return n;
}
