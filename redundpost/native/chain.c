/* The serial chain's FK and Jacobian called from Python, and the batch FK of the emitted check and
 * verify (redundpost/machine/chain.py; the maths in chain.h, the batch FK's lanes in chain_lanes.h). */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3") /* as clik.c: unrolled, the same operations (no fast-math) */
#endif
#include "chain_lanes_all.h"

/* H (4, 4) = oMf and (want_jacobian) J (6, nq) at q, for the packed chain K. */
RP_EXPORT void rp_fk_jacobian(const double *K, const double *q, double *H, double *J, int64_t want_jacobian)
{
    double W[RP_CHAIN_WORK_MAX];
    rp_chain_fk_jacobian(K, q, H, J, want_jacobian != 0, W);
}

/* TCP poses in the program frame for the n joint vectors Q (n, nj), nj a constant where the caller
 * knows it (the loops unroll); lanes (2, or 4 with AVX2) poses at a time (chain_lanes.h), the
 * lanes past the end of a last short group given the last pose, their results dropped. */
RP_ALWAYS_INLINE void fk_program_n(const double *K, int64_t nj, const double *Q,
                                                               int64_t n, const double *Rpw, const double *tpw,
                                                               double *restrict P, double *restrict R, int lanes)
{
    double Ps[4][3], Rs[4][9]; /* the outputs of lanes past the end */
    for (int64_t k = 0; k < n; k += lanes) {
        const double *q[4];
        double *Pl[4], *Rl[4];
        for (int l = 0; l < lanes; l++) {
            int64_t r = k + l < n ? k + l : n - 1;
            q[l] = Q + r * nj;
            Pl[l] = k + l < n ? P + 3 * (k + l) : Ps[l];
            Rl[l] = k + l < n ? R + 9 * (k + l) : Rs[l];
        }
        if (lanes == 4)
            rp_lanes4_program_poses(K, nj, q, Rpw, tpw, Pl, Rl);
        else
            rp_lanes2_program_poses(K, nj, q, Rpw, tpw, Pl, Rl);
    }
}

/* TCP poses in the program frame for the n joint vectors Q (n, nq): P (n, 3) m, R (n, 3, 3);
 * Rpw (3, 3), tpw (3) the program frame's pose in the world inverted (program_T_world). Compiled
 * apart for 7 joints, as the CLIK loop; lanes 4 (where rp_lanes4 says the CPU can) or 2. */
static void fk_program(const double *K, const double *Q, int64_t n, const double *Rpw, const double *tpw,
                       double *P, double *R, int lanes)
{
    int64_t nj = (int64_t)K[0];
    if (nj == 7)
        fk_program_n(K, 7, Q, n, Rpw, tpw, P, R, lanes);
    else
        fk_program_n(K, nj, Q, n, Rpw, tpw, P, R, lanes);
}

RP_EXPORT void rp_fk_program(const double *K, const double *Q, int64_t n, const double *Rpw, const double *tpw,
                             double *P, double *R)
{
    fk_program(K, Q, n, Rpw, tpw, P, R, rp_lanes4() ? 4 : 2);
}

/* rp_fk_program with the lanes chosen by the caller (the tests: both widths give the same bits);
 * returns 0 (nothing computed) for 4 lanes on a CPU without AVX2. */
RP_EXPORT int64_t rp_fk_program_lanes(const double *K, const double *Q, int64_t n, const double *Rpw,
                                      const double *tpw, double *P, double *R, int64_t lanes)
{
    if (lanes != 2 && !(lanes == 4 && rp_lanes4()))
        return 0;
    fk_program(K, Q, n, Rpw, tpw, P, R, (int)lanes);
    return 1;
}

/* Verify's poses in path order from written values (redundpost/quality/verify.py path_poses): the
 * k blocks V (k, na <= 64) in output units (mm, deg) and their lines L, after the block pv when
 * has_prev, give mid(prev, b0), b0, mid(b0, b1), b1, ... (without prev: b0, mid(b0, b1), b1,
 * ...), a midpoint 0.5 * (a + b) carrying the line of the block that ends its move; each value
 * row to joints q[idx[i]] = (v_i - off_i) / scale_i (Machine.from_output; q entries no axis
 * writes are 0); then their TCP poses as rp_fk_program. Qo (m, nj), Lo (m), P (m, 3), R (m, 3, 3),
 * m = 2 k - 1 + has_prev. The same operations in the same order as the numpy code. */
RP_EXPORT void rp_fk_output_path(const double *K, const double *V, const int64_t *L, int64_t k, int64_t na,
                                 const double *pv, int64_t has_prev, const int64_t *idx,
                                 const double *off, const double *scale, const double *Rpw, const double *tpw,
                                 double *restrict Qo, int64_t *restrict Lo, double *restrict P, double *restrict R)
{
    int64_t nj = (int64_t)K[0];
    int64_t m = 0;
    double row[64];
    for (int64_t b = 0; b < k; b++) {
        for (int pass = 0; pass < 2; pass++) {
            const double *cur = V + b * na;
            if (pass == 0) { /* the midpoint before block b */
                const double *before = b ? V + (b - 1) * na : (has_prev ? pv : 0);
                if (!before)
                    continue;
                for (int64_t i = 0; i < na; i++)
                    row[i] = 0.5 * (before[i] + cur[i]);
            } else {
                for (int64_t i = 0; i < na; i++)
                    row[i] = cur[i];
            }
            double *q = Qo + m * nj;
            for (int64_t j = 0; j < nj; j++)
                q[j] = 0.0;
            for (int64_t i = 0; i < na; i++)
                q[idx[i]] = (row[i] - off[i]) / scale[i];
            Lo[m] = L[b];
            m++;
        }
    }
    fk_program(K, Qo, m, Rpw, tpw, P, R, rp_lanes4() ? 4 : 2);
}
