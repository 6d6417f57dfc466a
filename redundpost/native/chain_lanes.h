/* The chain's TCP pose at several configurations at once, one per lane of a vector of doubles
 * (redundpost/machine/chain.py; the maths and the order of the products are chain.h's).
 *
 * Each operation on a vector is the IEEE operation on each lane, and nothing is contracted to fused
 * multiply-adds (-ffp-contract=off, setup.py), so every lane's pose is bit for bit the one-pose FK's
 * (rp_chain_fk_jacobian_n; tests/unit/machine/test_chain.py). The 3 x 3 products, two thirds of the FK's time
 * beside sin and cos, then take a half (2 lanes, SSE2, every x86-64 and arm64) or a quarter
 * (4 lanes, AVX2 where the CPU has it, chosen at run time: rp_lanes4) of the instructions.
 *
 * Instantiated by chain_lanes_all.h: RP_LANES (1, 2 or 4), the vector type RP_LT, the suffix of
 * the function names RP_LN(name), the function attributes RP_LATTR (the target), RP_LPACK(a, i),
 * the vector of a[0][i] .. a[RP_LANES - 1][i], and RP_LGET(v, l), lane l of v.
 */

/* rp_chain_compose / rp_chain_compose_p lane by lane; the _k forms: A a constant. */
RP_LATTR static inline void RP_LN(compose)(const RP_LT *A, const RP_LT *B, RP_LT *restrict O)
{
    for (int i = 0; i < 3; i++) {
        RP_LT a0 = A[3 * i], a1 = A[3 * i + 1], a2 = A[3 * i + 2];
        for (int j = 0; j < 3; j++)
            O[3 * i + j] = a0 * B[j] + a1 * B[3 + j] + a2 * B[6 + j];
    }
}

RP_LATTR static inline void RP_LN(compose_k)(const double *A, const RP_LT *B, RP_LT *restrict O)
{
    for (int i = 0; i < 3; i++) {
        double a0 = A[3 * i], a1 = A[3 * i + 1], a2 = A[3 * i + 2];
        for (int j = 0; j < 3; j++)
            O[3 * i + j] = a0 * B[j] + a1 * B[3 + j] + a2 * B[6 + j];
    }
}

RP_LATTR static inline void RP_LN(compose_p)(const RP_LT *AR, const RP_LT *Ap, const RP_LT *Bp, RP_LT *restrict Op)
{
    for (int i = 0; i < 3; i++)
        Op[i] = Ap[i] + (AR[3 * i] * Bp[0] + AR[3 * i + 1] * Bp[1] + AR[3 * i + 2] * Bp[2]);
}

RP_LATTR static inline void RP_LN(compose_p_k)(const double *AR, const double *Ap, const RP_LT *Bp,
                                               RP_LT *restrict Op)
{
    for (int i = 0; i < 3; i++)
        Op[i] = Ap[i] + (AR[3 * i] * Bp[0] + AR[3 * i + 1] * Bp[1] + AR[3 * i + 2] * Bp[2]);
}

/* The TCP poses in the program frame at the RP_LANES configurations q[l] (nj each): oMf as
 * rp_chain_fk_jacobian_n computes it (the joint motions by its scalar rp_chain_joint_motion, lane
 * by lane), then program_T_world (Rpw 9, tpw 3); lane l's P (3) m and R (9) to P[l], R[l]. */
RP_LATTR static inline void RP_LN(program_poses)(const double *K, int64_t nj, const double *const *q,
                                                 const double *Rpw, const double *tpw, double *const *P,
                                                 double *const *R)
{
    int64_t f = (int64_t)K[1];
    RP_LT WR[9 * (RP_MAX_JOINTS + 1)], Wp[3 * (RP_MAX_JOINTS + 1)], M[12], L[12], F[12], Pp[3], Rp[9];
    const RP_LT zero = {0.0};
    for (int i = 0; i < 9; i++)
        WR[i] = zero;
    WR[0] = WR[4] = WR[8] = zero + 1.0;
    Wp[0] = Wp[1] = Wp[2] = zero;
    for (int64_t j = 1; j <= f; j++) {
        const double *b = K + 2 + RP_CHAIN_PER_JOINT * (j - 1);
        double Ms[RP_LANES][12];
        for (int l = 0; l < RP_LANES; l++)
            rp_chain_joint_motion((int64_t)b[0], b[1], b[2], b[3], q[l][j - 1], Ms[l], Ms[l] + 9);
        for (int i = 0; i < 12; i++)
            M[i] = RP_LPACK(Ms, i); /* built from the lanes' scalars (not lane by lane in memory) */
        RP_LN(compose_k)(b + 4, M, L); /* liMi = X_j M_j */
        RP_LN(compose_p_k)(b + 4, b + 13, M + 9, L + 9);
        RP_LN(compose)(WR + 9 * (j - 1), L, WR + 9 * j); /* oMi */
        RP_LN(compose_p)(WR + 9 * (j - 1), Wp + 3 * (j - 1), L + 9, Wp + 3 * j);
    }
    const double *b = K + 2 + RP_CHAIN_PER_JOINT * nj;
    RP_LT B[12];
    for (int i = 0; i < 12; i++)
        B[i] = zero + b[i];
    RP_LN(compose)(WR + 9 * f, B, F);
    RP_LN(compose_p)(WR + 9 * f, Wp + 3 * f, B + 9, F + 9);
    for (int i = 0; i < 3; i++) { /* program_T_world oMf */
        Pp[i] = (F[9] * Rpw[3 * i] + F[10] * Rpw[3 * i + 1] + F[11] * Rpw[3 * i + 2]) + tpw[i];
        for (int c = 0; c < 3; c++)
            Rp[3 * i + c] = Rpw[3 * i] * F[c] + Rpw[3 * i + 1] * F[3 + c] + Rpw[3 * i + 2] * F[6 + c];
    }
    for (int l = 0; l < RP_LANES; l++) {
        for (int i = 0; i < 3; i++)
            P[l][i] = RP_LGET(Pp[i], l);
        for (int i = 0; i < 9; i++)
            R[l][i] = RP_LGET(Rp[i], l);
    }
}
