/* The serial chain's FK and Jacobian called from Python, and the batch FK of the emitted check
 * (redundpost/solver/chain.py; the maths in chain.h). */
#pragma GCC optimize("O3") /* as clik.c: unrolled, the same operations (no fast-math) */
#include "chain.h"

/* H (4, 4) = oMf and (want_jacobian) J (6, nq) at q, for the packed chain K. */
RP_EXPORT void rp_fk_jacobian(const double *K, const double *q, double *H, double *J, int64_t want_jacobian)
{
    int64_t nj = (int64_t)K[0];
    double W[rp_chain_work_size(nj)];
    rp_chain_fk_jacobian(K, q, H, J, want_jacobian != 0, W);
}

/* TCP poses in the program frame for the n joint vectors Q (n, nj), nj a constant where the caller
 * knows it (the loops unroll). */
static inline __attribute__((always_inline)) void fk_program_n(const double *K, int64_t nj, const double *Q,
                                                               int64_t n, const double *Rpw, const double *tpw,
                                                               double *restrict P, double *restrict R,
                                                               double *restrict W)
{
    double H[16];
    for (int64_t k = 0; k < n; k++) {
        rp_chain_fk_jacobian_n(K, nj, Q + k * nj, H, 0, 0, W);
        double *Pk = P + 3 * k, *Rk = R + 9 * k;
        for (int i = 0; i < 3; i++) {
            Pk[i] = (H[3] * Rpw[3 * i] + H[7] * Rpw[3 * i + 1] + H[11] * Rpw[3 * i + 2]) + tpw[i];
            for (int c = 0; c < 3; c++)
                Rk[3 * i + c] = Rpw[3 * i] * H[c] + Rpw[3 * i + 1] * H[4 + c] + Rpw[3 * i + 2] * H[8 + c];
        }
    }
}

/* TCP poses in the program frame for the n joint vectors Q (n, nq): P (n, 3) m, R (n, 3, 3);
 * Rpw (3, 3), tpw (3) the program frame's pose in the world inverted (program_T_world). Compiled
 * apart for 7 joints, as the CLIK loop. */
RP_EXPORT void rp_fk_program(const double *K, const double *Q, int64_t n, const double *Rpw, const double *tpw,
                             double *P, double *R)
{
    int64_t nj = (int64_t)K[0];
    if (nj == 7) {
        double W[12 * 8 + 36];
        fk_program_n(K, 7, Q, n, Rpw, tpw, P, R, W);
    } else {
        double W[rp_chain_work_size(nj)];
        fk_program_n(K, nj, Q, n, Rpw, tpw, P, R, W);
    }
}
