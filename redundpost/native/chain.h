/* The machine's serial chain: forward kinematics and world-aligned Jacobian (redundpost/machine/chain.py).
 *
 * Always inlined so that the CLIK loop (clik.c) and the batch FK (chain.c) both get it inlined. The
 * packed chain K and the maths are described in chain.py's module docstring; the products are written
 * in the order Pinocchio 3 evaluates them (bit for bit its pose and Jacobian on the built-in machines).
 * Matrices are row-major: R a 9-vector, H (4, 4) a 16-vector, J (6, nq) with J[i * nq + c].
 */
#ifndef RP_CHAIN_H
#define RP_CHAIN_H

#include "rp.h"
#include "detmath.h"

#ifndef RP_INLINE
/* Inlined wherever it is called (the CLIK loop is one flat function). */
#define RP_INLINE RP_ALWAYS_INLINE
#endif

#define RP_CHAIN_PER_JOINT 16

/* Length of the work vector of rp_chain_fk_jacobian for a chain of nj joints. */
RP_INLINE int64_t rp_chain_work_size(int64_t nj)
{
    return 12 * (nj + 1) + 36;
}

/* rp_chain_work_size of the largest chain a machine may have: the fixed size of a work array. */
#define RP_CHAIN_WORK_MAX (12 * (RP_MAX_JOINTS + 1) + 36)

/* O[oR..oR+9), O[op..op+3) = (A[iR..], A[ip..]) * (B[jR..], B[jp..]): SE3 product of row-major
 * rotations, R = R_A R_B, p = p_A + R_A p_B (the output must not overlap the inputs). */
RP_INLINE void rp_chain_compose(const double *A, const double *B, double *restrict O)
{
    for (int i = 0; i < 3; i++) {
        double a0 = A[3 * i], a1 = A[3 * i + 1], a2 = A[3 * i + 2];
        for (int j = 0; j < 3; j++)
            O[3 * i + j] = a0 * B[j] + a1 * B[3 + j] + a2 * B[6 + j];
    }
}

RP_INLINE void rp_chain_compose_p(const double *AR, const double *Ap, const double *Bp, double *restrict Op)
{
    for (int i = 0; i < 3; i++)
        Op[i] = Ap[i] + (AR[3 * i] * Bp[0] + AR[3 * i + 1] * Bp[1] + AR[3 * i + 2] * Bp[2]);
}

/* M_j(q_j) as (R 9, p 3). */
RP_INLINE void rp_chain_joint_motion(int64_t kind, double ax, double ay, double az, double qj,
                                         double *restrict R, double *restrict p)
{
    p[0] = 0.0;
    p[1] = 0.0;
    p[2] = 0.0;
    if (kind >= 4) {
        for (int i = 0; i < 9; i++)
            R[i] = 0.0;
        R[0] = 1.0;
        R[4] = 1.0;
        R[8] = 1.0;
        p[0] = qj * ax;
        p[1] = qj * ay;
        p[2] = qj * az;
        return;
    }
    double s, c;
    rp_sin_cos(qj, &s, &c);
    if (kind == 0) {
        R[0] = 1.0; R[1] = 0.0; R[2] = 0.0;
        R[3] = 0.0; R[4] = c;   R[5] = -s;
        R[6] = 0.0; R[7] = s;   R[8] = c;
    } else if (kind == 1) {
        R[0] = c;   R[1] = 0.0; R[2] = s;
        R[3] = 0.0; R[4] = 1.0; R[5] = 0.0;
        R[6] = -s;  R[7] = 0.0; R[8] = c;
    } else if (kind == 2) {
        R[0] = c;   R[1] = -s;  R[2] = 0.0;
        R[3] = s;   R[4] = c;   R[5] = 0.0;
        R[6] = 0.0; R[7] = 0.0; R[8] = 1.0;
    } else { /* Rodrigues as Pinocchio's toRotationMatrix(axis, cos, sin) */
        double c1 = 1.0 - c, t, u;
        R[0] = c1 * (ax * ax) + c;
        R[4] = c1 * (ay * ay) + c;
        R[8] = c1 * (az * az) + c;
        t = c1 * ax * ay;
        u = s * az;
        R[1] = t - u;
        R[3] = t + u;
        t = c1 * ax * az;
        u = s * ay;
        R[2] = t + u;
        R[6] = t - u;
        t = c1 * ay * az;
        u = s * ax;
        R[5] = t - u;
        R[7] = t + u;
    }
}

/* H (4, 4) = the TCP's world pose oMf and, if want_jacobian, J (6, nj) its world-aligned Jacobian at
 * q (nj = K[0]; a constant where the caller knows it, so the loops unroll). W: work vector of
 * rp_chain_work_size(nj): world R of each joint frame (9 per joint, entry 0 the
 * universe I), then their world p (3 each), then M_j (12), X_j M_j (12) and oMf (12). */
RP_INLINE void rp_chain_fk_jacobian_n(const double *K, int64_t nj, const double *q, double *restrict H,
                                      double *restrict J, int want_jacobian, double *restrict W)
{
    int64_t f = (int64_t)K[1];
    int64_t P0 = 9 * (nj + 1);
    double *M = W + 12 * (nj + 1), *L = M + 12, *F = L + 12;
    for (int i = 0; i < 9; i++)
        W[i] = 0.0;
    W[0] = 1.0;
    W[4] = 1.0;
    W[8] = 1.0;
    W[P0] = 0.0;
    W[P0 + 1] = 0.0;
    W[P0 + 2] = 0.0;
    for (int64_t j = 1; j <= f; j++) {
        const double *b = K + 2 + RP_CHAIN_PER_JOINT * (j - 1);
        rp_chain_joint_motion((int64_t)b[0], b[1], b[2], b[3], q[j - 1], M, M + 9);
        rp_chain_compose(b + 4, M, L); /* liMi = X_j M_j */
        rp_chain_compose_p(b + 4, b + 13, M + 9, L + 9);
        rp_chain_compose(W + 9 * (j - 1), L, W + 9 * j); /* oMi */
        rp_chain_compose_p(W + 9 * (j - 1), W + P0 + 3 * (j - 1), L + 9, W + P0 + 3 * j);
    }
    const double *b = K + 2 + RP_CHAIN_PER_JOINT * nj;
    rp_chain_compose(W + 9 * f, b, F);
    rp_chain_compose_p(W + 9 * f, W + P0 + 3 * f, b + 9, F + 9);
    for (int i = 0; i < 3; i++) {
        for (int c = 0; c < 3; c++)
            H[4 * i + c] = F[3 * i + c];
        H[4 * i + 3] = F[9 + i];
        H[12 + i] = 0.0;
    }
    H[15] = 1.0;
    if (!want_jacobian)
        return;
    int64_t nq = nj;
    double pfx = F[9], pfy = F[10], pfz = F[11];
    for (int64_t j = 1; j <= nj; j++) {
        int64_t c = j - 1;
        if (j > f) {
            for (int i = 0; i < 6; i++)
                J[i * nq + c] = 0.0;
            continue;
        }
        const double *bj = K + 2 + RP_CHAIN_PER_JOINT * (j - 1);
        int64_t kind = (int64_t)bj[0];
        double ax = bj[1], ay = bj[2], az = bj[3];
        const double *r = W + 9 * j; /* the joint frame after M_j (whose axis M_j leaves unchanged) */
        double wx = r[0] * ax + r[1] * ay + r[2] * az;
        double wy = r[3] * ax + r[4] * ay + r[5] * az;
        double wz = r[6] * ax + r[7] * ay + r[8] * az;
        if (kind >= 4) {
            J[0 * nq + c] = wx;
            J[1 * nq + c] = wy;
            J[2 * nq + c] = wz;
            J[3 * nq + c] = 0.0;
            J[4 * nq + c] = 0.0;
            J[5 * nq + c] = 0.0;
        } else {
            const double *o = W + P0 + 3 * j;
            double dx = pfx - o[0], dy = pfy - o[1], dz = pfz - o[2];
            J[0 * nq + c] = wy * dz - wz * dy; /* w_j x (p_f - p_j) */
            J[1 * nq + c] = wz * dx - wx * dz;
            J[2 * nq + c] = wx * dy - wy * dx;
            J[3 * nq + c] = wx;
            J[4 * nq + c] = wy;
            J[5 * nq + c] = wz;
        }
    }
}

/* As rp_chain_fk_jacobian_n with nj = K[0]. */
RP_INLINE void rp_chain_fk_jacobian(const double *K, const double *q, double *restrict H, double *restrict J,
                                    int want_jacobian, double *restrict W)
{
    rp_chain_fk_jacobian_n(K, (int64_t)K[0], q, H, J, want_jacobian, W);
}

#endif
