/* Per-block path geometry of lines, rotations and dwells (redundpost/path/geometry.py,
 * block_geometry): the numpy expressions it replaces, operation for operation, so the bits are the
 * same (see the comments for numpy's and OpenBLAS's orders).
 *
 * Block table rows (22 doubles, geometry.TABLE): start(6) end(6) centre(3) kind feed duration
 * normal cw turns line; kind 0 rapid, 1 line, 2 arc, 3 dwell. Poses are X Y Z (m) A B C (rad,
 * KUKA ABC: R = Rz(A) Ry(B) Rx(C)).
 *
 * Two calls around numpy's arctan2 (it is not the C library's on every machine: numpy may use its
 * own vectorised one, and a bit of difference in the angle would change every sample), on one
 * buffer of fields (geometry.h): rp_block_rotations gives R0, R1, M = R0^T R1 and log3's
 * v = vee(M - M^T), s = |v| / 2 (sin), c = (tr M - 1) / 2 (cos); the caller writes
 * t = arctan2(s, c) (and the arc rows' fields); rp_block_geometry finishes log3
 * (redundpost/rotations.py), the Rodrigues terms R0 K, R0 K^2, the line directions, lengths, the
 * kept/translating/rotation-only flags and the world angular rate per metre kw = R0 w / S. Arc rows
 * take their length and tangents from the caller (geometry.arc_geometry, numpy).
 */
#include "rp.h"
#include "rotations.h"
#include "geometry.h"

#include <string.h>

/* The exported functions are built twice (target_clones): for processors with the FMA instruction,
 * where fma() is that one instruction, and for the others, where it is the C library's (a call,
 * about 40 per block). fma is correctly rounded either way, and nothing else may be contracted
 * (-ffp-contract=off), so both give the same bits. */
#if RP_GNU && defined(__x86_64__) && !defined(__clang__)
#define RP_FMA_CLONES __attribute__((target_clones("fma", "default")))
#else
#define RP_FMA_CLONES
#endif

/* np.matmul of 3x3 matrices as OpenBLAS computes it (dgemm: each entry an FMA chain over k from
 * k = 0, added to the zeroed output: a -0 comes out +0); fma() is correctly rounded on every
 * machine. ta: A transposed. */
static inline void matmul3(const double *A, int ta, const double *B, double *C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double a0 = ta ? A[i] : A[3 * i], a1 = ta ? A[3 + i] : A[3 * i + 1], a2 = ta ? A[6 + i] : A[3 * i + 2];
            C[3 * i + j] = 0.0 + fma(a2, B[6 + j], fma(a1, B[3 + j], a0 * B[j]));
        }
}

/* np.matmul of a 3x3 matrix and a 3-vector as OpenBLAS's dgemv computes it (its 3-row tail, added
 * to the zeroed output). */
static inline void matvec3(const double *A, const double *x, double *y)
{
    for (int i = 0; i < 3; i++)
        y[i] = 0.0 + fma(A[3 * i + 2], x[2], fma(A[3 * i], x[0], A[3 * i + 1] * x[1]));
}

static double norm3(const double *v) /* np.linalg.norm over the last axis: a sequential sum */
{
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

RP_EXPORT int64_t rp_geometry_width(void)
{
    return G_WIDTH;
}

/* Stage 1: R0, R1, M, v, sin, cos into g (geometry.h), the arc-row flags. */
RP_EXPORT RP_FMA_CLONES void rp_block_rotations(const double *tab, int64_t n, double *g, uint8_t *flags)
{
    for (int64_t i = 0; i < n; i++) {
        const double *row = tab + 22 * i;
        double *r0 = g + G_R0 * n + 9 * i, *r1 = g + G_R1 * n + 9 * i, *m = g + G_M * n + 9 * i;
        double *vi = g + G_V * n + 3 * i;
        flags[F_ARC_ROW * n + i] = row[15] == 2.0;
        if (i > 0 && row[15 - 22] != 3.0 && memcmp(row + 3, row - 22 + 9, 3 * sizeof(double)) == 0) {
            const double *prev_r1 = g + G_R1 * n + 9 * (i - 1); /* the previous end angles, bit for bit */
            for (int k = 0; k < 9; k++)
                r0[k] = prev_r1[k];
        } else {
            rp_abc_matrix(row[3], row[4], row[5], r0);
        }
        if (row[15] == 3.0) { /* dwell: the start pose */
            for (int k = 0; k < 9; k++)
                r1[k] = r0[k];
        } else {
            rp_abc_matrix(row[9], row[10], row[11], r1);
        }
        matmul3(r0, 1, r1, m);
        vi[0] = m[7] - m[5];
        vi[1] = m[2] - m[6];
        vi[2] = m[3] - m[1];
        g[G_SIN * n + i] = 0.5 * norm3(vi);
        g[G_COS * n + i] = 0.5 * (m[0] + m[4] + m[8] - 1.0);
    }
}

/* rotations._log3_near_pi for one matrix: the axis from the symmetric part. */
static void log3_near_pi(const double *m, const double *v, double t, double c, double *w)
{
    double aat[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            aat[3 * i + j] = (0.5 * (m[3 * i + j] + m[3 * j + i]) - c * (i == j ? 1.0 : 0.0)) / (1.0 - c);
    int col = 0; /* np.argmax of the diagonal: the first maximum */
    for (int k = 1; k < 3; k++)
        if (aat[4 * k] > aat[4 * col])
            col = k;
    double axis[3] = {aat[col], aat[3 + col], aat[6 + col]};
    double nrm = norm3(axis);
    for (int k = 0; k < 3; k++)
        axis[k] /= nrm;
    double sign = axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2] < 0 ? -1.0 : 1.0;
    for (int k = 0; k < 3; k++)
        w[k] = axis[k] * (sign * t);
}

/* Stage 2 (after the caller wrote G_ANG and, for arc rows, G_ARC_LEN, G_KAPPA, G_ARC_TIN,
 * G_ARC_TOUT): log3, the Rodrigues terms, lines, lengths, flags, tangents, kw. */
RP_EXPORT RP_FMA_CLONES void rp_block_geometry(const double *tab, int64_t n, double *g, uint8_t *flags)
{
    for (int64_t i = 0; i < n; i++) {
        const double *row = tab + 22 * i, *r0 = g + G_R0 * n + 9 * i, *vi = g + G_V * n + 3 * i;
        int dwell = row[15] == 3.0, arc = flags[F_ARC_ROW * n + i] != 0;
        double *theta = g + G_THETA * n, *S = g + G_S * n, *RK = g + G_RK * n, *RKK = g + G_RKK * n;
        double *p0 = g + G_P0 * n, *p1 = g + G_P1 * n, *t_in = g + G_T_IN * n, *t_out = g + G_T_OUT * n;
        double *kw = g + G_KW * n;
        const double *arc_len = g + G_ARC_LEN * n, *arc_tin = g + G_ARC_TIN * n, *arc_tout = g + G_ARC_TOUT * n;
        const double *s = g + G_SIN * n, *c = g + G_COS * n, *t = g + G_ANG * n, *M = g + G_M * n;
        uint8_t *trans = flags + F_TRANS * n, *rot_only = flags + F_ROT_ONLY * n, *is_arc = flags + F_IS_ARC * n;
        uint8_t *keep = flags + F_KEEP * n;
        /* log3 (rotations.log3) */
        double w[3], si = s[i], ci = c[i], ti = t[i];
        int small = si < 1e-6;
        double fac = small && ci > 0 ? 0.5 * (1.0 + ti * ti / 6.0) : 0.5 * ti / (small ? 1.0 : si);
        for (int k = 0; k < 3; k++)
            w[k] = vi[k] * fac;
        if (ci < 0 && si < 1e-3)
            log3_near_pi(M + 9 * i, vi, ti, ci, w);
        double th = norm3(w);
        theta[i] = th;
        double th_safe = th > 0 ? th : 1.0;
        double ax[3] = {w[0] / th_safe, w[1] / th_safe, w[2] / th_safe};
        double K[9] = {0.0, -ax[2], ax[1], ax[2], 0.0, -ax[0], -ax[1], ax[0], 0.0}; /* rotations.skew */
        matmul3(r0, 0, K, RK + 9 * i);
        matmul3(RK + 9 * i, 0, K, RKK + 9 * i);
        /* lines and lengths */
        double *a = p0 + 3 * i, *b = p1 + 3 * i, d[3], dir[3];
        for (int k = 0; k < 3; k++) {
            a[k] = row[k];
            b[k] = dwell ? row[k] : row[6 + k];
            d[k] = b[k] - a[k];
        }
        double line_len = norm3(d);
        double ll_safe = line_len > 0 ? line_len : 1.0;
        for (int k = 0; k < 3; k++)
            dir[k] = d[k] / ll_safe;
        double length = arc ? arc_len[i] : line_len;
        int tr = length > 1e-9 && !dwell;
        int ro = !tr && th > 1e-9 && !dwell;
        arc = arc && tr;
        trans[i] = (uint8_t)tr;
        rot_only[i] = (uint8_t)ro;
        is_arc[i] = (uint8_t)arc;
        keep[i] = (uint8_t)(tr || ro || (dwell && row[17] > 0));
        double Si = tr ? length : (ro ? th : 0.0);
        S[i] = Si;
        double S_safe = Si > 0 ? Si : 1.0;
        for (int k = 0; k < 3; k++) {
            t_in[3 * i + k] = arc ? arc_tin[3 * i + k] : dir[k];
            t_out[3 * i + k] = arc ? arc_tout[3 * i + k] : dir[k];
        }
        double rw[3];
        matvec3(r0, w, rw);
        for (int k = 0; k < 3; k++)
            kw[3 * i + k] = tr ? rw[k] / S_safe : 0.0;
    }
}
