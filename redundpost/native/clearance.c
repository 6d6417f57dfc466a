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
 * a-b in the joint's frame and a radius, 10 numbers: joint, a (3), b (3), radius, 1 where the
 * segment's mid point lies inside the shape (a primitive's) else 0, and its kind (rp_clearance_scan:
 * 0 the shape itself, a sphere or capsule; 1 a cylinder's axis, the shape where the closest point
 * is not on an end cap; 2 a cover only); the capsule pairs
 * cpairs (m, 2) each belonging to the shape pair owner[k]), segment to segment minus both radii:
 * a lower bound of the shapes' distance (shape pair k's capsule pairs: cpairs[cstart[k] ..
 * cstart[k + 1])). Per sample an upper bound of its smallest distance comes first (the closest
 * mid points of two capsules of primitives, which lie inside their shapes); capsule pairs whose
 * boxes are at least that far apart are not computed and count as that bound (no more than their
 * distance, and never below the sample's smallest).
 */
#include "rp.h"
#include "detmath.h"
#include <stddef.h>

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

/* One sample's joint poses X (nj, 12) at joint vector q (rp_joint_poses). */
static void rp_pose_one(const double *J, int64_t nj, const double *q, double *X)
{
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
            double s, c;
            rp_sin_cos(qj, &s, &c);
            c = 1.0 - c;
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

RP_EXPORT void rp_joint_poses(const double *J, int64_t nj, const double *Q, int64_t n, int64_t nq, double *out)
{
    for (int64_t i = 0; i < n; i++)
        rp_pose_one(J, nj, Q + i * nq, out + i * nj * 12);
}

static double rp_dot3(const double *u, const double *v)
{
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
}

static double rp_clamp01(double x)
{
    return x < 0.0 ? 0.0 : x > 1.0 ? 1.0 : x;
}

/* Distance between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection, 5.1.9), and
 * the parameters s, t in [0, 1] of its closest points on the first and the second. */
static double rp_segment_distance_st(const double *p1, const double *q1, const double *p2, const double *q2,
                                     double *s_out, double *t_out)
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
    *s_out = s;
    *t_out = t;
    return sqrt(rp_dot3(w, w));
}

static double rp_segment_distance(const double *p1, const double *q1, const double *p2, const double *q2)
{
    double s, t;
    return rp_segment_distance_st(p1, q1, p2, q2, &s, &t);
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
                                 const int64_t *cpairs, const int64_t *cstart, double *LB, double *work)
{
    /* work (12 nc + 15 nb), the caller's: */
    double *W = work;             /* one sample's capsule end points in the world (6 nc) */
    double *Bx = work + 6 * nc;   /* their boxes: lo (3), hi (3), the radius included (6 nc) */
    double *Bw = work + 12 * nc;  /* the boxes' world poses: rotation (9), centre (3), world half extents (3) (15 nb) */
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
            const double *sh = C + 10 * s;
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
            if (C[10 * u + 8] == 0.0 || C[10 * v + 8] == 0.0)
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
                    double ru = C[10 * u + 7], rv = C[10 * v + 7];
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
                        d = rp_segment_box(la, lb, h) - C[10 * cap + 7];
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

/* Distance from segment a-b to the box [-h, h] (a, b in the box's frame), exact, and the parameter
 * t in [0, 1] of the segment's closest point: the squared distance along the segment is convex
 * and, between the parameters where a coordinate crosses a face's plane (at most 6), a quadratic;
 * each piece's minimum is its stationary point clamped to the piece. */
static double rp_segment_box_t(const double *a, const double *b, const double *h, double *t_out)
{
    double d[3], ts[8];
    int nt = 0;
    ts[nt++] = 0.0;
    ts[nt++] = 1.0;
    for (int k = 0; k < 3; k++) {
        d[k] = b[k] - a[k];
        if (d[k] != 0.0)
            for (int e = -1; e <= 1; e += 2) {
                double t = (e * h[k] - a[k]) / d[k];
                if (t > 0.0 && t < 1.0)
                    ts[nt++] = t;
            }
    }
    for (int i = 1; i < nt; i++) /* insertion sort of the breaks */
        for (int j = i; j > 0 && ts[j - 1] > ts[j]; j--) {
            double x = ts[j];
            ts[j] = ts[j - 1];
            ts[j - 1] = x;
        }
    double best = INFINITY, best_t = 0.0;
    for (int p = 0; p + 1 < nt; p++) {
        double t0 = ts[p], t1 = ts[p + 1], tm = 0.5 * (t0 + t1), A = 0.0, B = 0.0;
        for (int k = 0; k < 3; k++) { /* the piece's quadratic: the faces its mid point is beyond */
            double x = a[k] + tm * d[k], c;
            if (x > h[k])
                c = a[k] - h[k];
            else if (x < -h[k])
                c = a[k] + h[k];
            else
                continue;
            A += d[k] * d[k];
            B += c * d[k];
        }
        double t = A > 0.0 ? -B / A : t0;
        t = t < t0 ? t0 : t > t1 ? t1 : t;
        double f = 0.0;
        for (int k = 0; k < 3; k++) {
            double g = fabs(a[k] + t * d[k]) - h[k];
            if (g > 0.0)
                f += g * g;
        }
        if (f < best) {
            best = f;
            best_t = t;
        }
    }
    *t_out = best_t;
    return sqrt(best);
}

/* A lower bound of the distance of two boxes (world rotations, row-major, the columns their axes;
 * centres; half extents): the largest gap of their projections on the 15 separating axes (a
 * projection's gap is never more than the distance). */
static double rp_box_box_bound(const double *Ra, const double *ca, const double *ha, const double *Rb,
                               const double *cb, const double *hb)
{
    double axes[15][3], dc[3], best = -INFINITY;
    int na = 0;
    for (int i = 0; i < 3; i++) {
        for (int k = 0; k < 3; k++) {
            axes[na][k] = Ra[3 * k + i];
            axes[na + 1][k] = Rb[3 * k + i];
        }
        na += 2;
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double u[3] = {Ra[i], Ra[3 + i], Ra[6 + i]}, v[3] = {Rb[j], Rb[3 + j], Rb[6 + j]};
            double c[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
            double l = sqrt(rp_dot3(c, c));
            if (l < 1e-9) /* parallel edges: the face axes cover them */
                continue;
            for (int k = 0; k < 3; k++)
                axes[na][k] = c[k] / l;
            na++;
        }
    for (int k = 0; k < 3; k++)
        dc[k] = cb[k] - ca[k];
    for (int x = 0; x < na; x++) {
        const double *L = axes[x];
        double ra = 0.0, rb = 0.0;
        for (int i = 0; i < 3; i++) {
            ra += ha[i] * fabs(Ra[i] * L[0] + Ra[3 + i] * L[1] + Ra[6 + i] * L[2]);
            rb += hb[i] * fabs(Rb[i] * L[0] + Rb[3 + i] * L[1] + Rb[6 + i] * L[2]);
        }
        double g = fabs(rp_dot3(dc, L)) - ra - rb;
        if (g > best)
            best = g;
    }
    return best;
}

/* rp_clearance_scan's state: the model (as rp_capsule_bounds), the samples, and per pair its lever
 * vector L (nq: how far any point of its two shapes moves per unit of each joint, m/rad or m/m)
 * and the best anchor of its bound so far. */
typedef struct {
    const double *J, *Q, *C, *Bo, *L, *TV;
    const int64_t *pairs, *cpairs, *cstart;
    int64_t nj, nq, np, leaf, run, cap, count;
    double *X, *P, tol, best;
    int64_t *have, *cand, best_pair, best_sample;
    double *cand_v;
} rp_scan;

static const double *rp_scan_pose(rp_scan *S, int64_t i)
{
    double *Xi = S->X + i * S->nj * 12;
    if (!S->have[i]) {
        rp_pose_one(S->J, S->nj, S->Q + i * S->nq, Xi);
        S->have[i] = 1;
    }
    return Xi;
}

/* A capsule's end points in the world. */
static void rp_capsule_world(const double *c, const double *Xi, double *w)
{
    const double *T = Xi + (int64_t)c[0] * 12;
    for (int e = 0; e < 2; e++) {
        double v[3];
        rp_matvec3(T, c + 1 + 3 * e, v);
        for (int k = 0; k < 3; k++)
            w[3 * e + k] = v[k] + T[9 + k];
    }
}

/* A box's world rotation (9) and centre (3). */
static void rp_box_world(const double *bo, const double *Xi, double *R, double *c)
{
    const double *T = Xi + (int64_t)bo[0] * 12;
    double t[3];
    rp_matmul3(T, bo + 1, R);
    rp_matvec3(T, bo + 10, t);
    for (int k = 0; k < 3; k++)
        c[k] = T[9 + k] + t[k];
}

/* Witness points from the cores' closest points wit (first, second): each moved towards the other
 * by its radius (where they coincide, in contact, they stay). */
static void rp_witness_out(double *wit, double r1, double r2)
{
    double n[3];
    for (int k = 0; k < 3; k++)
        n[k] = wit[k] - wit[3 + k];
    double l = sqrt(rp_dot3(n, n));
    if (l <= 0.0)
        return;
    for (int k = 0; k < 3; k++) {
        wit[k] -= r1 * n[k] / l;
        wit[3 + k] += r2 * n[k] / l;
    }
}

/* A capsule of kind 'kind' is its shape at the closest point of parameter x (module comment). */
static int rp_capsule_is_shape(double kind, double x)
{
    return kind == 0.0 || (kind == 1.0 && x > 1e-9 && x < 1.0 - 1e-9);
}

/* Shape pair k's distance bound at sample pose Xi; *exact: it is the shapes' distance (apart).
 * wit (NULL: not wanted): the closest capsule or box pair's witness points in the world, on the
 * pair's first shape (3) then its second (3). */
static double rp_pair_value(const rp_scan *S, int64_t k, const double *Xi, int *exact, double *wit)
{
    double best = INFINITY;
    int best_exact = 0;
    for (int64_t c = S->cstart[k]; c < S->cstart[k + 1]; c++) {
        const double *cu = S->C + 10 * S->cpairs[2 * c], *cv = S->C + 10 * S->cpairs[2 * c + 1];
        double ru = cu[7], rv = cv[7], d;
        int ex = 0;
        if (ru >= 0.0 && rv >= 0.0) {
            double wu[6], wv[6], s, t;
            rp_capsule_world(cu, Xi, wu);
            rp_capsule_world(cv, Xi, wv);
            d = rp_segment_distance_st(wu, wu + 3, wv, wv + 3, &s, &t) - ru - rv;
            ex = rp_capsule_is_shape(cu[9], s) && rp_capsule_is_shape(cv[9], t);
            if (wit != NULL && d < best)
                for (int k2 = 0; k2 < 3; k2++) { /* the cores' closest points, then out by the radii */
                    wit[k2] = wu[k2] + s * (wu[3 + k2] - wu[k2]);
                    wit[3 + k2] = wv[k2] + t * (wv[3 + k2] - wv[k2]);
                }
            if (wit != NULL && d < best)
                rp_witness_out(wit, ru, rv);
        } else if (ru < 0.0 && rv < 0.0) {
            const double *bu = S->Bo + 16 * (int64_t)(-ru - 1.0), *bv = S->Bo + 16 * (int64_t)(-rv - 1.0);
            double Ru[9], pu[3], Rv[9], pv[3];
            rp_box_world(bu, Xi, Ru, pu);
            rp_box_world(bv, Xi, Rv, pv);
            d = rp_box_box_bound(Ru, pu, bu + 13, Rv, pv, bv + 13);
        } else { /* a capsule and a box: the segment in the box's frame */
            const double *cap = ru >= 0.0 ? cu : cv;
            const double *bo = S->Bo + 16 * (int64_t)(-(ru >= 0.0 ? rv : ru) - 1.0);
            double R[9], p[3], w[6], l[6], t;
            rp_box_world(bo, Xi, R, p);
            rp_capsule_world(cap, Xi, w);
            for (int e = 0; e < 2; e++) {
                double r3[3];
                for (int k2 = 0; k2 < 3; k2++)
                    r3[k2] = w[3 * e + k2] - p[k2];
                for (int k2 = 0; k2 < 3; k2++) /* R^T (x - centre) */
                    l[3 * e + k2] = R[k2] * r3[0] + R[3 + k2] * r3[1] + R[6 + k2] * r3[2];
            }
            double g = rp_segment_box_t(l, l + 3, bo + 13, &t);
            d = g - cap[7];
            ex = g > 0.0 && rp_capsule_is_shape(cap[9], t);
            if (wit != NULL && d < best) {
                double x[3], y[3], yl[3];
                for (int k2 = 0; k2 < 3; k2++) {
                    x[k2] = w[k2] + t * (w[3 + k2] - w[k2]);
                    double lt = l[k2] + t * (l[3 + k2] - l[k2]), h = bo[13 + k2];
                    yl[k2] = lt > h ? h : lt < -h ? -h : lt;
                }
                rp_matvec3(R, yl, y);
                double *wc = wit + (ru >= 0.0 ? 0 : 3), *wb = wit + (ru >= 0.0 ? 3 : 0);
                for (int k2 = 0; k2 < 3; k2++) {
                    wc[k2] = x[k2];
                    wb[k2] = y[k2] + p[k2];
                }
                rp_witness_out(wit, ru >= 0.0 ? cap[7] : 0.0, ru >= 0.0 ? 0.0 : cap[7]);
            }
        }
        if (d < best) {
            best = d;
            best_exact = ex;
        }
    }
    *exact = best_exact && best > 0.0;
    return best;
}

/* The most pair k's distance can fall from sample i to sample j >= i. */
static double rp_scan_fall(const rp_scan *S, int64_t k, int64_t i, int64_t j)
{
    const double *a = S->TV + i * S->nq, *b = S->TV + j * S->nq, *L = S->L + k * S->nq;
    double f = 0.0;
    for (int64_t q = 0; q < S->nq; q++)
        f += (b[q] - a[q]) * L[q];
    return f;
}

static double rp_scan_visit(rp_scan *S, int64_t k, int64_t i)
{
    int exact;
    double v = rp_pair_value(S, k, rp_scan_pose(S, i), &exact, NULL);
    const double *tv = S->TV + i * S->nq, *L = S->L + k * S->nq;
    double anchor = v;
    for (int64_t q = 0; q < S->nq; q++)
        anchor += tv[q] * L[q];
    if (anchor > S->P[k])
        S->P[k] = anchor;
    if (exact) {
        if (v < S->best) {
            S->best = v;
            S->best_pair = k;
            S->best_sample = i;
        }
    } else if (v < S->best - S->tol) { /* a bound only: its exact distance is the caller's (coal) */
        if (S->count < S->cap) {
            int64_t *c = S->cand + 3 * S->count;
            c[0] = S->run;
            c[1] = i;
            c[2] = k;
            S->cand_v[S->count] = v;
        }
        S->count++;
    }
    return v;
}

/* Pair k over samples lo .. hi - 1: its bound at the middle one, and each half whose bound (the
 * middle's less the most the distance can fall to the half's far end) is under the best so far,
 * in turn; a range of at most leaf samples sample by sample. */
static void rp_scan_range(rp_scan *S, int64_t k, int64_t lo, int64_t hi)
{
    if (hi - lo <= S->leaf) {
        for (int64_t i = lo; i < hi; i++)
            rp_scan_visit(S, k, i);
        return;
    }
    int64_t m = lo + (hi - lo) / 2;
    double v = rp_scan_visit(S, k, m);
    double left = v - rp_scan_fall(S, k, lo, m), right = v - rp_scan_fall(S, k, m, hi - 1);
    if (left <= right) {
        if (left < S->best - S->tol)
            rp_scan_range(S, k, lo, m);
        if (right < S->best - S->tol)
            rp_scan_range(S, k, m + 1, hi);
    } else {
        if (right < S->best - S->tol)
            rp_scan_range(S, k, m + 1, hi);
        if (left < S->best - S->tol)
            rp_scan_range(S, k, lo, m);
    }
}

/* rp_clearance_scan: the smallest distance of every run of samples (runs: starts, nr + 1 of them,
 * the last n), exact where the pairs' bounds are their distances, by branch and bound over pairs
 * and samples. Distances are 1-Lipschitz in the joints' path: no point of a shape moves further
 * from sample i to j than sum_q |dq| L_q (L the pair's lever vector, TV the joints' cumulative
 * travel |dq| from the first sample), so a pair's bound v at sample a bounds it at j > a by
 * v - (TV_j - TV_a) . L: a pair is measured in a run only where that is under the run's best so
 * far (the run's previous best pair first), bisecting the run down to leaf samples. Bounds that
 * are not the distance (rp_pair_value's exact 0: contact, covers of cylinders' end caps, discs,
 * meshes, box pairs) under the best so far go to cand (run, sample, pair; at most cap written, the
 * count returned) and cand_v, for the caller's exact distance. Out: per run its best exact
 * distance (inf: none), pair, sample; X (n, nj, 12) the joint poses where have[i] = 1 (work
 * arrays: have zeroed by the caller); P (np) work. */
RP_EXPORT int64_t rp_clearance_scan(const double *J, int64_t nj, const double *Q, int64_t n, int64_t nq,
                                    const double *C, const double *Bo, const int64_t *pairs, int64_t np,
                                    const int64_t *cpairs, const int64_t *cstart, const double *L,
                                    const int64_t *starts, int64_t nr, double tol, int64_t leaf,
                                    double *X, int64_t *have, double *TV, double *P,
                                    double *best, int64_t *best_pair, int64_t *best_sample,
                                    int64_t *cand, double *cand_v, int64_t cap)
{
    rp_scan S = {J, Q, C, Bo, L, TV, pairs, cpairs, cstart, nj, nq, np, leaf < 1 ? 1 : leaf, 0, cap, 0,
                 X, P, tol, INFINITY, have, cand, -1, -1, cand_v};
    for (int64_t q = 0; q < nq; q++)
        TV[q] = 0.0;
    for (int64_t i = 1; i < n; i++)
        for (int64_t q = 0; q < nq; q++)
            TV[i * nq + q] = TV[(i - 1) * nq + q] + fabs(Q[i * nq + q] - Q[(i - 1) * nq + q]);
    for (int64_t k = 0; k < np; k++)
        P[k] = -INFINITY;
    int64_t prev = 0;
    for (int64_t r = 0; r < nr; r++) {
        int64_t s0 = starts[r], s1 = starts[r + 1];
        S.run = r;
        S.best = INFINITY;
        S.best_pair = S.best_sample = -1;
        if (np > 0 && s1 > s0) {
            rp_scan_range(&S, prev, s0, s1);
            const double *tv = TV + (s1 - 1) * nq;
            for (int64_t k = 0; k < np; k++) {
                if (k == prev)
                    continue;
                const double *Lk = L + k * nq;
                double bound = P[k];
                for (int64_t q = 0; q < nq; q++)
                    bound -= tv[q] * Lk[q];
                if (bound < S.best - tol)
                    rp_scan_range(&S, k, s0, s1);
            }
        }
        best[r] = S.best;
        best_pair[r] = S.best_pair;
        best_sample[r] = S.best_sample;
        if (S.best_pair >= 0)
            prev = S.best_pair;
    }
    return S.count;
}

/* rp_clearance_gradient: the clearance term's gradient (redundpost/solver/objectives/clearance.py)
 * at joint vector q from the pairs ks (m of them; the link-obstacle pairs) whose distance is
 * exact here (rp_pair_value): for each under zone, with witness points w1, w2 (on its first and
 * second shape) and n = (w1 - w2) / |w1 - w2|, g += (zone - d) n^T (J_1(w1) - J_2(w2)), J the
 * linear Jacobian of a point on its shape's joint (revolute j: a_j x (w - o_j); prismatic: a_j;
 * a_j the joint's axis in the world; an obstacle's 0). Pairs whose capsules' bounding spheres
 * (Sp, per capsule row: centre (3) in the joint's frame, radius) are all zone or more apart (from
 * each other, or from a box) are skipped. Out: g (nq, zeroed here), X (nj, 12) the joint poses,
 * Cw (nc, 3) work, dmin[0] the smallest exact distance under zone (inf: none), dmin[1] a lower
 * bound of every pair's distance, and the pairs under zone whose bound is not their distance
 * (count returned, in rest) for the caller's coal. */
RP_EXPORT int64_t rp_clearance_gradient(const double *J, int64_t nj, const double *q, int64_t nq,
                                        const double *C, int64_t nc, const double *Bo, const int64_t *pairs,
                                        const int64_t *cpairs, const int64_t *cstart, const double *shape_joint,
                                        const double *Sp, const int64_t *ks, int64_t m, double zone, double *X,
                                        double *Cw, double *g, double *dmin, int64_t *rest)
{
    rp_scan S = {.J = J, .Q = q, .C = C, .Bo = Bo, .pairs = pairs, .cpairs = cpairs, .cstart = cstart,
                 .nj = nj, .nq = nq, .leaf = 1, .X = X, .best = INFINITY, .best_pair = -1, .best_sample = -1};
    rp_pose_one(J, nj, q, X);
    for (int64_t u = 0; u < nc; u++) {
        const double *T = X + (int64_t)C[10 * u] * 12;
        rp_matvec3(T, Sp + 4 * u, Cw + 3 * u);
        for (int e = 0; e < 3; e++)
            Cw[3 * u + e] += T[9 + e];
    }
    for (int64_t k = 0; k < nq; k++)
        g[k] = 0.0;
    int64_t count = 0;
    dmin[0] = dmin[1] = INFINITY;
    for (int64_t c = 0; c < m; c++) {
        int64_t k = ks[c];
        int near = 0;
        double low = INFINITY; /* the pair's bound: its capsule pairs' spheres' */
        for (int64_t cc = cstart[k]; cc < cstart[k + 1] && !near; cc++) {
            int64_t u = cpairs[2 * cc], v = cpairs[2 * cc + 1];
            double dc[3];
            for (int e = 0; e < 3; e++)
                dc[e] = Cw[3 * u + e] - Cw[3 * v + e];
            double ru = C[10 * u + 7], rv = C[10 * v + 7];
            if ((ru < 0.0) != (rv < 0.0)) { /* a box and a capsule: the sphere's centre to the box */
                int64_t o = ru < 0.0 ? v : u;
                const double *bo = Bo + 16 * (int64_t)(-(ru < 0.0 ? ru : rv) - 1.0);
                double R[9], p[3], r3[3], l[3];
                rp_box_world(bo, X, R, p);
                for (int e = 0; e < 3; e++)
                    r3[e] = Cw[3 * o + e] - p[e];
                for (int e = 0; e < 3; e++)
                    l[e] = R[e] * r3[0] + R[3 + e] * r3[1] + R[6 + e] * r3[2];
                double b = rp_point_box(l, bo + 13) - Sp[4 * o + 3];
                low = b < low ? b : low;
                near = b < zone;
            } else {
                double b = sqrt(rp_dot3(dc, dc)) - Sp[4 * u + 3] - Sp[4 * v + 3];
                low = b < low ? b : low;
                near = b < zone;
            }
        }
        if (!near) {
            dmin[1] = low < dmin[1] ? low : dmin[1];
            continue;
        }
        int exact;
        double wit[6];
        double d = rp_pair_value(&S, k, X, &exact, wit);
        dmin[1] = d < dmin[1] ? d : dmin[1];
        if (d >= zone)
            continue;
        if (!exact) {
            rest[count++] = k;
            continue;
        }
        if (d < *dmin)
            *dmin = d;
        double n[3];
        for (int e = 0; e < 3; e++)
            n[e] = wit[e] - wit[3 + e];
        double l = sqrt(rp_dot3(n, n));
        for (int e = 0; e < 3; e++)
            n[e] /= l;
        for (int side = 0; side < 2; side++) {
            const double *w = wit + 3 * side;
            double sign = side == 0 ? 1.0 : -1.0;
            int64_t j = (int64_t)shape_joint[pairs[2 * k + side]];
            while (j > 0) {
                const double *P = J + j * 18, *T = X + j * 12;
                double a[3], r[3], rn[3];
                rp_matvec3(T, P + 2, a);
                int64_t iq = (int64_t)P[17];
                if (P[1] == 0.0) { /* n . (a x r) = a . (r x n) */
                    for (int e = 0; e < 3; e++)
                        r[e] = w[e] - T[9 + e];
                    rn[0] = r[1] * n[2] - r[2] * n[1];
                    rn[1] = r[2] * n[0] - r[0] * n[2];
                    rn[2] = r[0] * n[1] - r[1] * n[0];
                    g[iq] += (zone - d) * sign * rp_dot3(a, rn);
                } else {
                    g[iq] += (zone - d) * sign * rp_dot3(a, n);
                }
                j = (int64_t)P[0];
            }
        }
    }
    return count;
}
