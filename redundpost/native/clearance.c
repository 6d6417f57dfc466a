/* The collision model's joint poses and distance bounds (redundpost/machine/collision.py).
 *
 * rp_joint_poses: every joint's world pose for n joint vectors, from the Pinocchio model's joint
 * placements and axes (packed by collision.py: per joint j >= 1, 18 numbers: parent, kind (0
 * revolute, 1 prismatic), axis (3), placement rotation (9, row-major), placement translation (3),
 * q index; row 0 unused): oMi_j = oMi_parent * X_j * M_j(q), M_j the rotation about the axis
 * (Rodrigues) or the translation along it. Out: (n, nj, 12), rotation (9, row-major) then position.
 *
 * rp_capsule_bounds: for each sample and pair of shapes, the smallest distance between a capsule
 * (or box) of the one and a capsule (or box) of the other (boxes: Bo, 16 numbers each: joint,
 * rotation (9), centre (3), half extents (3) in the joint's frame, given as a capsule row whose
 * radius is -1 - the box's index; each other shape covered by one or more capsules: a segment
 * a-b in the joint's frame and a radius, 9 numbers: joint, a (3), b (3), radius, 1 where the
 * segment lies inside the shape (a primitive's) else 0; the capsule pairs
 * cpairs (m, 2) each belonging to the shape pair owner[k]), segment to segment minus both radii:
 * a lower bound of the shapes' distance (shape pair k's capsule pairs: cpairs[cstart[k] ..
 * cstart[k + 1])). Per sample an upper bound of its smallest distance comes first (the closest
 * mid points of two capsules of primitives, which lie inside their shapes); capsule pairs whose
 * boxes are at least that far apart are not computed and count as that bound (no more than their
 * distance, and never below the sample's smallest).
 */
#include "rp.h"

static void rp_matmul3(const double *A, const double *B, double *C)
{
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
}

static void rp_matvec3(const double *A, const double *v, double *out)
{
    for (int r = 0; r < 3; r++)
        out[r] = A[3 * r] * v[0] + A[3 * r + 1] * v[1] + A[3 * r + 2] * v[2];
}

RP_EXPORT void rp_joint_poses(const double *J, int64_t nj, const double *Q, int64_t n, int64_t nq, double *out)
{
    for (int64_t i = 0; i < n; i++) {
        const double *q = Q + i * nq;
        double *X = out + i * nj * 12;
        for (int k = 0; k < 12; k++)
            X[k] = (k == 0 || k == 4 || k == 8) ? 1.0 : 0.0;
        for (int64_t j = 1; j < nj; j++) {
            const double *P = J + j * 18;
            const double *par = X + (int64_t)P[0] * 12;
            double *me = X + j * 12;
            const double *a = P + 2;
            double RX[9], pX[3], t[3];
            rp_matmul3(par, P + 5, RX);
            rp_matvec3(par, P + 14, t);
            for (int k = 0; k < 3; k++)
                pX[k] = par[9 + k] + t[k];
            double qj = q[(int64_t)P[17]];
            if (P[1] == 0.0) { /* revolute: R = RX (I + s K + (1 - c) K K) */
                double s = sin(qj), c = 1.0 - cos(qj);
                double K[9] = {0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0};
                double K2[9], M[9];
                rp_matmul3(K, K, K2);
                for (int k = 0; k < 9; k++)
                    M[k] = ((k == 0 || k == 4 || k == 8) ? 1.0 : 0.0) + s * K[k] + c * K2[k];
                rp_matmul3(RX, M, me);
                for (int k = 0; k < 3; k++)
                    me[9 + k] = pX[k];
            } else { /* prismatic: p = pX + RX a q */
                double d[3];
                rp_matvec3(RX, a, d);
                for (int k = 0; k < 9; k++)
                    me[k] = RX[k];
                for (int k = 0; k < 3; k++)
                    me[9 + k] = pX[k] + d[k] * qj;
            }
        }
    }
}

static double rp_dot3(const double *u, const double *v)
{
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
}

static double rp_clamp01(double x)
{
    return x < 0.0 ? 0.0 : x > 1.0 ? 1.0 : x;
}

/* Distance between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection, 5.1.9). */
static double rp_segment_distance(const double *p1, const double *q1, const double *p2, const double *q2)
{
    const double tiny = 1e-18;
    double d1[3], d2[3], r[3];
    for (int k = 0; k < 3; k++) {
        d1[k] = q1[k] - p1[k];
        d2[k] = q2[k] - p2[k];
        r[k] = p1[k] - p2[k];
    }
    double a = rp_dot3(d1, d1), e = rp_dot3(d2, d2), f = rp_dot3(d2, r);
    double s, t;
    if (a <= tiny && e <= tiny) {
        s = t = 0.0;
    } else if (a <= tiny) {
        s = 0.0;
        t = rp_clamp01(f / e);
    } else {
        double c = rp_dot3(d1, r);
        if (e <= tiny) {
            t = 0.0;
            s = rp_clamp01(-c / a);
        } else {
            double b = rp_dot3(d1, d2), denom = a * e - b * b;
            s = denom > tiny ? rp_clamp01((b * f - c * e) / denom) : 0.0;
            t = (b * s + f) / e;
            if (t < 0.0) {
                t = 0.0;
                s = rp_clamp01(-c / a);
            } else if (t > 1.0) {
                t = 1.0;
                s = rp_clamp01((b - c) / a);
            }
        }
    }
    double w[3];
    for (int k = 0; k < 3; k++)
        w[k] = r[k] + d1[k] * s - d2[k] * t;
    return sqrt(rp_dot3(w, w));
}

/* Distance from point x to the box [-h, h] (its own frame). */
static double rp_point_box(const double *x, const double *h)
{
    double s = 0.0;
    for (int k = 0; k < 3; k++) {
        double d = fabs(x[k]) - h[k];
        if (d > 0.0)
            s += d * d;
    }
    return sqrt(s);
}

/* A lower bound of the distance from segment a-b to the box [-h, h] (a, b in the box's frame):
 * the distance along the segment is convex, so golden-section search brackets its minimum; the
 * bracket's end value less the most the function can fall over the final bracket (it is
 * 1-Lipschitz in the point) bounds it from below. */
static double rp_segment_box(const double *a, const double *b, const double *h)
{
    const double g = 0.6180339887498949;
    double d[3], lo = 0.0, hi = 1.0, x[3];
    for (int k = 0; k < 3; k++)
        d[k] = b[k] - a[k];
    double len = sqrt(rp_dot3(d, d));
    if (len < 1e-12)
        return rp_point_box(a, h);
    double t1 = hi - g * (hi - lo), t2 = lo + g * (hi - lo), f1, f2;
    for (int k = 0; k < 3; k++)
        x[k] = a[k] + t1 * d[k];
    f1 = rp_point_box(x, h);
    for (int k = 0; k < 3; k++)
        x[k] = a[k] + t2 * d[k];
    f2 = rp_point_box(x, h);
    for (int it = 0; it < 40; it++) {
        if (f1 <= f2) {
            hi = t2;
            t2 = t1;
            f2 = f1;
            t1 = hi - g * (hi - lo);
            for (int k = 0; k < 3; k++)
                x[k] = a[k] + t1 * d[k];
            f1 = rp_point_box(x, h);
        } else {
            lo = t1;
            t1 = t2;
            f1 = f2;
            t2 = lo + g * (hi - lo);
            for (int k = 0; k < 3; k++)
                x[k] = a[k] + t2 * d[k];
            f2 = rp_point_box(x, h);
        }
    }
    double f = f1 < f2 ? f1 : f2;
    return f - (hi - lo) * len;
}

RP_EXPORT void rp_capsule_bounds(const double *X, int64_t n, int64_t nj, const double *C, int64_t nc,
                                 const double *Bo, int64_t nb, const int64_t *pairs, int64_t np,
                                 const int64_t *cpairs, const int64_t *cstart, double *LB)
{
    double W[nc > 0 ? 6 * nc : 1];   /* one sample's capsule end points in the world */
    double Bx[nc > 0 ? 6 * nc : 1];  /* their boxes: lo (3), hi (3), the radius included */
    double Bw[nb > 0 ? 15 * nb : 1]; /* the boxes' world poses: rotation (9), centre (3), world half extents (3) */
    for (int64_t i = 0; i < n; i++) {
        const double *Xi = X + i * nj * 12;
        for (int64_t b = 0; b < nb; b++) {
            const double *bo = Bo + 16 * b;
            const double *T = Xi + (int64_t)bo[0] * 12;
            double *w = Bw + 15 * b, t3[3];
            rp_matmul3(T, bo + 1, w);
            rp_matvec3(T, bo + 10, t3);
            for (int k = 0; k < 3; k++) {
                w[9 + k] = T[9 + k] + t3[k];
                w[12 + k] = fabs(w[3 * k]) * bo[13] + fabs(w[3 * k + 1]) * bo[14] + fabs(w[3 * k + 2]) * bo[15];
            }
        }
        for (int64_t s = 0; s < nc; s++) {
            const double *sh = C + 9 * s;
            const double *T = Xi + (int64_t)sh[0] * 12;
            for (int e = 0; e < 2; e++) {
                double v[3];
                rp_matvec3(T, sh + 1 + 3 * e, v);
                for (int k = 0; k < 3; k++)
                    W[6 * s + 3 * e + k] = v[k] + T[9 + k];
            }
            for (int k = 0; k < 3; k++) {
                double a = W[6 * s + k], b = W[6 * s + 3 + k];
                double r = sh[7] >= 0.0 ? sh[7] : Bw[15 * (int64_t)(-sh[7] - 1.0) + 12 + k];
                Bx[6 * s + k] = (a < b ? a : b) - r;
                Bx[6 * s + 3 + k] = (a > b ? a : b) + r;
            }
        }
        /* an upper bound of the sample's smallest distance: the mid points of two capsules lie
         * inside their shapes (C[8] = 1: a primitive's capsule, a box's centre), so the shapes are
         * no farther apart */
        double top2 = INFINITY;
        for (int64_t c = 0; c < cstart[np]; c++) {
            int64_t u = cpairs[2 * c], v = cpairs[2 * c + 1];
            if (C[9 * u + 8] == 0.0 || C[9 * v + 8] == 0.0)
                continue;
            double dc[3];
            for (int e = 0; e < 3; e++)
                dc[e] = 0.5 * (W[6 * u + e] + W[6 * u + 3 + e] - W[6 * v + e] - W[6 * v + 3 + e]);
            double d2 = rp_dot3(dc, dc);
            if (d2 < top2)
                top2 = d2;
        }
        double top = sqrt(top2);
        double *row = LB + i * np;
        for (int64_t k = 0; k < np; k++) {
            double best = INFINITY;
            for (int64_t c = cstart[k]; c < cstart[k + 1]; c++) {
                int64_t u = cpairs[2 * c], v = cpairs[2 * c + 1];
                /* the boxes' gap first: capsules at least top apart cannot hold the sample's
                 * nearest pair, and count as top (no more than their distance) */
                double g2 = 0.0;
                for (int e = 0; e < 3; e++) {
                    double g = Bx[6 * v + e] - Bx[6 * u + 3 + e];
                    double h = Bx[6 * u + e] - Bx[6 * v + 3 + e];
                    g = g > h ? g : h;
                    if (g > 0.0)
                        g2 += g * g;
                }
                double d = top;
                if (g2 < top2) {
                    double ru = C[9 * u + 7], rv = C[9 * v + 7];
                    if (ru >= 0.0 && rv >= 0.0) {
                        d = rp_segment_distance(W + 6 * u, W + 6 * u + 3, W + 6 * v, W + 6 * v + 3) - ru - rv;
                    } else if (ru < 0.0 && rv < 0.0) { /* two boxes: their spheres */
                        const double *hu = Bo + 16 * (int64_t)(-ru - 1.0) + 13, *hv = Bo + 16 * (int64_t)(-rv - 1.0) + 13;
                        double dc[3];
                        for (int e = 0; e < 3; e++)
                            dc[e] = W[6 * u + e] - W[6 * v + e];
                        d = sqrt(rp_dot3(dc, dc)) - sqrt(rp_dot3(hu, hu)) - sqrt(rp_dot3(hv, hv));
                    } else { /* a capsule and a box: the segment in the box's frame */
                        int64_t cap = ru >= 0.0 ? u : v;
                        double rb = ru >= 0.0 ? rv : ru;
                        const double *w = Bw + 15 * (int64_t)(-rb - 1.0);
                        const double *h = Bo + 16 * (int64_t)(-rb - 1.0) + 13;
                        double la[3], lb[3], ra[3], rbv[3];
                        for (int e = 0; e < 3; e++) {
                            ra[e] = W[6 * cap + e] - w[9 + e];
                            rbv[e] = W[6 * cap + 3 + e] - w[9 + e];
                        }
                        for (int e = 0; e < 3; e++) { /* R^T (x - centre) */
                            la[e] = w[e] * ra[0] + w[3 + e] * ra[1] + w[6 + e] * ra[2];
                            lb[e] = w[e] * rbv[0] + w[3 + e] * rbv[1] + w[6 + e] * rbv[2];
                        }
                        d = rp_segment_box(la, lb, h) - C[9 * cap + 7];
                    }
                }
                if (d < best)
                    best = d;
            }
            row[k] = best;
        }
    }
}

/* The world pose of every shape at one sample's joint poses Xi (nj, 12): per shape 13 numbers P
 * (joint, rotation (9), translation (3): its placement in the joint's frame); out (ns, 12). */
RP_EXPORT void rp_shape_poses(const double *Xi, int64_t nj, const double *P, int64_t ns, double *out)
{
    for (int64_t s = 0; s < ns; s++) {
        const double *sh = P + 13 * s;
        const double *T = Xi + (int64_t)sh[0] * 12;
        double *o = out + 12 * s;
        double t[3];
        rp_matmul3(T, sh + 1, o);
        rp_matvec3(T, sh + 10, t);
        for (int k = 0; k < 3; k++)
            o[9 + k] = T[9 + k] + t[k];
    }
}
