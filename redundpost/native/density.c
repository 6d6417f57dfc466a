/* Chord decimation (redundpost/dialects/density.py ChordSelector, chord_ok) with the chain's FK
 * inlined (chain.h, the batch FK of chain.c pose for pose: the same bits as CompiledFK.fk_batch).
 *
 * chord_ok(a, b): joint-linear interpolation from sample a to sample b, q(s) = q_a + s (q_b - q_a)
 * with s = (t_j - t_a) / (t_b - t_a), puts the TCP within tol (m) of the desired position p_j and
 * within tol (rad) of the desired rotation R_j (the angle of R_j R^T, rotations.py rotation_angle)
 * at every sample a < j < b. The answer does not depend on the order the samples are tested in, so
 * the middle one (where a chord strays furthest on an evenly curved move) goes first and the test
 * stops at the first sample out of tolerance. The angle's product is written out here (numpy's goes
 * through BLAS, fused multiply-adds): the two agree to rounding, a sample within one rounding of the
 * tolerance may come out the other way.
 */
#include "chain.h"

/* The TCP pose in the program frame at q (chain.c rp_fk_program for one pose). */
static void fk_pose(const double *K, const double *q, const double *Rpw, const double *tpw, double *W,
                    double *P, double *R)
{
    double H[16];
    rp_chain_fk_jacobian(K, q, H, 0, 0, W);
    for (int i = 0; i < 3; i++) {
        P[i] = (H[3] * Rpw[3 * i] + H[7] * Rpw[3 * i + 1] + H[11] * Rpw[3 * i + 2]) + tpw[i];
        for (int c = 0; c < 3; c++)
            R[3 * i + c] = Rpw[3 * i] * H[c] + Rpw[3 * i + 1] * H[4 + c] + Rpw[3 * i + 2] * H[8 + c];
    }
}

static int sample_ok(const double *K, const double *Rpw, const double *tpw, const double *Q, const double *t,
                     const double *Pd, const double *Rd, int64_t nq, int64_t a, int64_t b, int64_t j, double tol,
                     double *W)
{
    double q[64], P[3], R[9];
    double s = (t[j] - t[a]) / (t[b] - t[a]);
    const double *qa = Q + a * nq, *qb = Q + b * nq;
    for (int64_t c = 0; c < nq; c++)
        q[c] = qa[c] + s * (qb[c] - qa[c]);
    fk_pose(K, q, Rpw, tpw, W, P, R);
    const double *pd = Pd + 3 * j, *rd = Rd + 9 * j;
    double d0 = P[0] - pd[0], d1 = P[1] - pd[1], d2 = P[2] - pd[2];
    if (!(sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= tol))
        return 0;
    double M[9]; /* R_desired R^T */
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            M[3 * i + k] = rd[3 * i] * R[3 * k] + rd[3 * i + 1] * R[3 * k + 1] + rd[3 * i + 2] * R[3 * k + 2];
    double v0 = M[7] - M[5], v1 = M[2] - M[6], v2 = M[3] - M[1];
    double angle = atan2(0.5 * sqrt(v0 * v0 + v1 * v1 + v2 * v2), 0.5 * ((M[0] + M[4] + M[8]) - 1.0));
    return angle <= tol;
}

static int chord_ok(const double *K, const double *Rpw, const double *tpw, const double *Q, const double *t,
                    const double *Pd, const double *Rd, int64_t nq, int64_t a, int64_t b, double tol, double *W)
{
    if (b - a < 2)
        return 1;
    int64_t mid = (a + b) / 2;
    if (!sample_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, b, mid, tol, W))
        return 0;
    for (int64_t j = a + 1; j < b; j++)
        if (j != mid && !sample_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, b, j, tol, W))
            return 0;
    return 1;
}

/* chord_ok for the samples of a chunk: Q (n, nq) joints, t (n) s, Pd (n, 3) m, Rd (n, 3, 3) desired. */
RP_EXPORT int64_t rp_chord_ok(const double *K, const double *Rpw, const double *tpw, const double *Q,
                              const double *t, const double *Pd, const double *Rd, int64_t nq, int64_t a,
                              int64_t b, double tol)
{
    double W[rp_chain_work_size((int64_t)K[0])];
    return chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, b, tol, W);
}

/* ChordSelector._greedy between the kept samples a < b: the rows kept strictly between them, in
 * order, into kept (at most b - a - 1); returns their count. Exponential then binary search. */
RP_EXPORT int64_t rp_chord_greedy(const double *K, const double *Rpw, const double *tpw, const double *Q,
                                  const double *t, const double *Pd, const double *Rd, int64_t nq, int64_t a,
                                  int64_t b, double tol, int64_t *kept)
{
    double W[rp_chain_work_size((int64_t)K[0])];
    int64_t n = 0;
    while (b - a > 1 && !chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, b, tol, W)) {
        int64_t good = a + 1, step = 1;
        while (good + step < b && chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, good + step, tol, W)) {
            good += step;
            step *= 2;
        }
        int64_t lo = good, hi = good + step < b ? good + step : b;
        while (hi - lo > 1) {
            int64_t mid = (lo + hi) / 2; /* Python's // on non-negative integers */
            if (chord_ok(K, Rpw, tpw, Q, t, Pd, Rd, nq, a, mid, tol, W))
                lo = mid;
            else
                hi = mid;
        }
        kept[n++] = lo;
        a = lo;
    }
    return n;
}
