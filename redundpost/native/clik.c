/* The CLIK step and the whole loop over a chunk (redundpost/solver/kernels.py says the maths and the
 * layouts of S, C, O, st, P, G; redundpost/solver/clik.py the loop around it).
 *
 * Every function here computes exactly what its Python reference in redundpost/solver computes,
 * with the floating-point operations in the same order (Python's float % and min/max included),
 * so the results are the same bits. The loop rp_clik_loop has the chain's FK + Jacobian (chain.h) and the
 * null-space sum (objectives.h) inlined into it. Matrices row-major: R a 9-vector, H (4, 4), J and
 * Jt (6, nq), A and L (6, 6).
 */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3") /* unrolled and paired by the vectoriser; no fast-math, so the same bits (15 % faster) */
#endif
#include "chain.h"
#include "objectives.h"

#define FORM_ROTVEC 0
#define FORM_RPY 1
#define FORM_AXIS 2

static const double PI = 3.141592653589793;

/* Python's max(a, b) / min(a, b) on floats (the first argument unless the second compares greater /
 * smaller). */
RP_INLINE double py_max(double a, double b)
{
    return b > a ? b : a;
}

RP_INLINE double py_min(double a, double b)
{
    return b < a ? b : a;
}

/* Python's float a % b (result with the sign of b). */
RP_INLINE double py_mod(double a, double b)
{
    double mod = fmod(a, b);
    if (mod != 0.0 || isnan(mod)) {
        if ((b < 0.0) != (mod < 0.0))
            mod += b;
    } else {
        mod = mod * mod;
        if (b < 0.0)
            mod = -mod;
    }
    return mod;
}

/* Rotation vector w with exp(skew(w)) = R. */
RP_INLINE void log3(const double *R, double *out)
{
    double r00 = R[0], r01 = R[1], r02 = R[2];
    double r10 = R[3], r11 = R[4], r12 = R[5];
    double r20 = R[6], r21 = R[7], r22 = R[8];
    double c = 0.5 * (r00 + r11 + r22 - 1.0);
    double wx = r21 - r12, wy = r02 - r20, wz = r10 - r01;
    double s2 = sqrt(wx * wx + wy * wy + wz * wz); /* 2 sin theta */
    /* atan2, not acos(c): acos loses ~1e-16 / sin(theta) near pi (kernels.py) */
    double theta = rp_atan2(0.5 * s2, c);
    c = py_min(1.0, py_max(-1.0, c));
    if (theta < 1e-4) {
        double t2 = theta * theta;
        double f = 0.5 * (1.0 + theta * theta / 6.0 + 7.0 * (t2 * t2) / 360.0); /* theta / (2 sin theta) */
        out[0] = f * wx;
        out[1] = f * wy;
        out[2] = f * wz;
    } else if (theta < PI - 1e-4) {
        double f = theta / s2;
        out[0] = f * wx;
        out[1] = f * wy;
        out[2] = f * wz;
    } else { /* near pi: axis from the symmetric part, c I + (1 - c) a a^T */
        double d = 1.0 - c;
        double a0 = sqrt(py_max(0.0, (r00 - c) / d));
        double a1 = sqrt(py_max(0.0, (r11 - c) / d));
        double a2 = sqrt(py_max(0.0, (r22 - c) / d));
        if (a0 >= a1 && a0 >= a2) {
            a1 = 0.5 * (r01 + r10) / (d * a0);
            a2 = 0.5 * (r02 + r20) / (d * a0);
        } else if (a1 >= a2) {
            a0 = 0.5 * (r01 + r10) / (d * a1);
            a2 = 0.5 * (r12 + r21) / (d * a1);
        } else {
            a0 = 0.5 * (r02 + r20) / (d * a2);
            a1 = 0.5 * (r12 + r21) / (d * a2);
        }
        if (a0 * wx + a1 * wy + a2 * wz < 0.0) {
            a0 = -a0;
            a1 = -a1;
            a2 = -a2;
        }
        out[0] = theta * a0;
        out[1] = theta * a1;
        out[2] = theta * a2;
    }
}

/* Roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll), as Pinocchio. */
RP_INLINE void rpy(const double *R, double *out)
{
    double m = sqrt(R[7] * R[7] + R[8] * R[8]);
    double p = rp_atan2(-R[6], m);
    if (fabs(fabs(p) - 0.5 * PI) < 1e-3) {
        out[0] = 0.0;
        out[2] = rp_atan2(-R[1], R[4]);
    } else {
        out[2] = rp_atan2(R[3], R[0]);
        out[0] = rp_atan2(R[7], R[8]);
    }
    out[1] = p;
}

/* Angle to (-pi, pi]. */
RP_INLINE double wrap(double a)
{
    return PI - py_mod(PI - a, 2.0 * PI);
}

/* out = A B^T. */
RP_INLINE void matmul3t(const double *A, const double *B, double *restrict out)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] = A[3 * i] * B[3 * j] + A[3 * i + 1] * B[3 * j + 1] + A[3 * i + 2] * B[3 * j + 2];
}

/* Rotation vector (rad) of the shortest rotation taking unit vector b onto unit vector a. */
RP_INLINE void axis_rotation(double bx, double by, double bz, double ax, double ay, double az, double *out)
{
    double cx = by * az - bz * ay, cy = bz * ax - bx * az, cz = bx * ay - by * ax;
    double sn = sqrt(cx * cx + cy * cy + cz * cz);
    double cs = bx * ax + by * ay + bz * az;
    double ang = rp_atan2(sn, cs);
    if (sn > 1e-300) {
        double f = ang / sn;
        out[0] = cx * f;
        out[1] = cy * f;
        out[2] = cz * f;
    } else if (cs > 0.0) {
        out[0] = 0.0;
        out[1] = 0.0;
        out[2] = 0.0;
    } else { /* opposite: any perpendicular axis */
        double px, py, pz;
        if (fabs(bx) < 0.9) {
            px = 0.0;
            py = -bz;
            pz = by;
        } else {
            px = -bz;
            py = 0.0;
            pz = bx;
        }
        double n = sqrt(px * px + py * py + pz * pz);
        out[0] = PI * px / n;
        out[1] = PI * py / n;
        out[2] = PI * pz / n;
    }
}

/* Rows u, v, a of an orthonormal basis whose third vector is the tool axis a = R[:, 2]. */
RP_INLINE void axis_basis(const double *R, double *restrict B)
{
    double ax = R[2], ay = R[5], az = R[8];
    double ux, uy, uz;
    if (fabs(ax) < 0.9) {
        ux = 1.0;
        uy = 0.0;
        uz = 0.0;
    } else {
        ux = 0.0;
        uy = 1.0;
        uz = 0.0;
    }
    double d = ux * ax + uy * ay + uz * az;
    ux = ux - d * ax;
    uy = uy - d * ay;
    uz = uz - d * az;
    double n = sqrt(ux * ux + uy * uy + uz * uz);
    ux = ux / n;
    uy = uy / n;
    uz = uz / n;
    B[0] = ux;
    B[1] = uy;
    B[2] = uz;
    B[3] = ay * uz - az * uy;
    B[4] = az * ux - ax * uz;
    B[5] = ax * uy - ay * ux;
    B[6] = ax;
    B[7] = ay;
    B[8] = az;
}

/* x[3..6) (program axes) -> its components on the rows of B, in place. */
RP_INLINE void to_basis(const double *B, double *x)
{
    double x0 = x[3], x1 = x[4], x2 = x[5];
    for (int i = 0; i < 3; i++)
        x[3 + i] = B[3 * i] * x0 + B[3 * i + 1] * x1 + B[3 * i + 2] * x2;
}

/* out (6) = x_a - x_b: position, then the form's orientation difference. */
RP_INLINE void pose_difference(const double *pa, const double *Ra, const double *pb, const double *Rb,
                                   int64_t form, double *out)
{
    out[0] = pa[0] - pb[0];
    out[1] = pa[1] - pb[1];
    out[2] = pa[2] - pb[2];
    if (form == FORM_ROTVEC) {
        double D[9];
        matmul3t(Ra, Rb, D);
        log3(D, out + 3);
    } else if (form == FORM_AXIS) {
        axis_rotation(Rb[2], Rb[5], Rb[8], Ra[2], Ra[5], Ra[8], out + 3);
    } else {
        double a[3], b[3];
        rpy(Ra, a);
        rpy(Rb, b);
        for (int j = 0; j < 3; j++)
            out[3 + j] = wrap(a[j] - b[j]);
    }
}

/* Angle (rad) of R_des R^T, des a desired row (its R at des[3..12)). */
RP_INLINE double rotation_angle(const double *des, const double *R)
{
    double D[9], w[3];
    matmul3t(des + 3, R, D);
    log3(D, w);
    return sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
}

/* Jacobian Jt (6, nq) and TCP pose p, R in program axes from the world-aligned J (6, nq) and world
 * pose H (4, 4). */
RP_INLINE void task_jacobian(const double *J, int64_t nq, const double *H, const double *C, int64_t form,
                                 double *restrict Jt, double *restrict p, double *restrict R)
{
    const double *Rpw = C + 6;
    for (int i = 0; i < 3; i++) {
        p[i] = Rpw[3 * i] * H[3] + Rpw[3 * i + 1] * H[7] + Rpw[3 * i + 2] * H[11] + C[15 + i];
        for (int j = 0; j < 3; j++)
            R[3 * i + j] = Rpw[3 * i] * H[j] + Rpw[3 * i + 1] * H[4 + j] + Rpw[3 * i + 2] * H[8 + j];
    }
    for (int64_t c = 0; c < nq; c++)
        for (int i = 0; i < 3; i++) {
            Jt[i * nq + c] = Rpw[3 * i] * J[c] + Rpw[3 * i + 1] * J[nq + c] + Rpw[3 * i + 2] * J[2 * nq + c];
            Jt[(3 + i) * nq + c] = Rpw[3 * i] * J[3 * nq + c] + Rpw[3 * i + 1] * J[4 * nq + c]
                                   + Rpw[3 * i + 2] * J[5 * nq + c];
        }
    if (form == FORM_AXIS) {
        double B[9], w[6];
        axis_basis(R, B);
        for (int64_t c = 0; c < nq; c++) {
            w[3] = Jt[3 * nq + c];
            w[4] = Jt[4 * nq + c];
            w[5] = Jt[5 * nq + c];
            to_basis(B, w);
            Jt[3 * nq + c] = w[3];
            Jt[4 * nq + c] = w[4];
            Jt[5 * nq + c] = w[5];
        }
    }
    if (form == FORM_RPY) {
        double a[3];
        rpy(R, a);
        double sy, cy, sp, cp;
        rp_sin_cos(a[2], &sy, &cy);
        rp_sin_cos(a[1], &sp, &cp);
        for (int64_t c = 0; c < nq; c++) {
            double wx = Jt[3 * nq + c], wy = Jt[4 * nq + c], wz = Jt[5 * nq + c];
            double rr = (cy * wx + sy * wy) / cp;
            Jt[3 * nq + c] = rr;
            Jt[4 * nq + c] = -sy * wx + cy * wy;
            Jt[5 * nq + c] = wz + sp * rr;
        }
    }
}

/* Lower Cholesky factor of the leading m x m block of A (6, 6); 0 if not positive definite. */
RP_INLINE int cholesky(const double *A, double *restrict L, int64_t m)
{
    for (int64_t j = 0; j < m; j++) {
        double s = A[6 * j + j];
        for (int64_t k = 0; k < j; k++)
            s -= L[6 * j + k] * L[6 * j + k];
        if (!(s > 0.0))
            return 0;
        L[6 * j + j] = sqrt(s);
        for (int64_t i = j + 1; i < m; i++) {
            double t = A[6 * i + j];
            for (int64_t k = 0; k < j; k++)
                t -= L[6 * i + k] * L[6 * j + k];
            L[6 * i + j] = t / L[6 * j + j];
        }
    }
    return 1;
}

/* The factor L of J W^-1 J^T (+ lambda^2 I where the manipulability is below threshold) on the first
 * m task rows; returns the manipulability, *damped whether damping was used, *ok 0 where even the
 * damped matrix has no factor. dq (nq) is scratch. */
RP_INLINE double normal_factor(const double *Jt, int64_t nq, const double *winv, double threshold,
                               double damping_max, int64_t m, double *restrict L, double *restrict dq,
                               int *damped, int *ok)
{
    double A[36];
    for (int64_t i = 0; i < m; i++) {
        const double *Ji = Jt + i * nq;
        double *JW = dq; /* scratch: row i of J W^-1 (the same products (J_ic w_c) J_jc as before) */
        for (int64_t c = 0; c < nq; c++)
            JW[c] = Ji[c] * winv[c];
        for (int64_t j = 0; j <= i; j++) {
            double s = 0.0;
            for (int64_t c = 0; c < nq; c++)
                s += JW[c] * Jt[j * nq + c];
            A[6 * i + j] = s;
            A[6 * j + i] = s;
        }
    }
    *ok = cholesky(A, L, m);
    double mu = 1.0;
    if (*ok) {
        for (int64_t i = 0; i < m; i++)
            mu *= L[6 * i + i];
    } else {
        mu = 0.0;
    }
    *damped = 0;
    if (mu < threshold || !*ok) {
        double lam;
        if (threshold > 0.0) {
            double r = mu / threshold;
            lam = damping_max * (1.0 - r * r);
        } else {
            lam = damping_max;
        }
        for (int64_t i = 0; i < m; i++)
            A[6 * i + i] += lam * lam;
        *damped = 1;
        *ok = cholesky(A, L, m);
    }
    return mu;
}

/* dq = W^-1 J^T (L L^T)^-1 v with normal_factor's L (NaN where it had none). */
RP_INLINE void normal_solve(const double *L, int ok, const double *Jt, int64_t nq, const double *v,
                            const double *winv, int64_t m, double *restrict dq)
{
    double y[6];
    if (!ok) {
        for (int64_t c = 0; c < nq; c++)
            dq[c] = NAN;
        return;
    }
    for (int64_t i = 0; i < m; i++) { /* forward: L y' = v */
        double s = v[i];
        for (int64_t k = 0; k < i; k++)
            s -= L[6 * i + k] * y[k];
        y[i] = s / L[6 * i + i];
    }
    for (int64_t i = m - 1; i >= 0; i--) { /* backward: L^T y = y' */
        double s = y[i];
        for (int64_t k = i + 1; k < m; k++)
            s -= L[6 * k + i] * y[k];
        y[i] = s / L[6 * i + i];
    }
    for (int64_t c = 0; c < nq; c++) {
        double s = 0.0;
        for (int64_t i = 0; i < m; i++)
            s += Jt[i * nq + c] * y[i];
        dq[c] = winv[c] * s;
    }
}

/* dq = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 v on the first m task rows; returns the manipulability,
 * *damped whether damping was used. */
RP_INLINE double min_norm_step(const double *Jt, int64_t nq, const double *v, const double *winv,
                                   double threshold, double damping_max, double *restrict dq, int64_t m,
                                   int *damped)
{
    double L[36];
    int ok;
    double mu = normal_factor(Jt, nq, winv, threshold, damping_max, m, L, dq, damped, &ok);
    normal_solve(L, ok, Jt, nq, v, winv, m, dq);
    return mu;
}

/* The null-space motion within its share of every axis' speed and acceleration (clik.py's docstring):
 * z (the objectives' sum for a step of h s) becomes its null-space part N = z - J# J z (J# through
 * normal_factor's L), N scaled so no axis moves faster than vmax_c (m/s or rad/s), then moved from
 * the last step's null-space rate (h rate) towards N by the largest fraction s <= 1 that changes no
 * axis' rate by more than amax_c h. The result is the new rate (times h) and the z the step projects. */
RP_INLINE void nullspace_within_limits(double h, const double *Jt, int64_t nq, int64_t m, const double *winv,
                                       const double *L, int ok, const double *amax, const double *vmax,
                                       double *restrict rate, double *restrict z, double *restrict dq)
{
    double w[6];
    for (int64_t j = 0; j < m; j++) {
        double s = 0.0;
        for (int64_t c = 0; c < nq; c++)
            s += Jt[j * nq + c] * z[c];
        w[j] = s;
    }
    normal_solve(L, ok, Jt, nq, w, winv, m, dq);
    double fv = 1.0;
    for (int64_t c = 0; c < nq; c++) {
        z[c] -= dq[c];
        double lim = vmax[c] * h, a = fabs(z[c]);
        if (a > lim)
            fv = py_min(fv, lim / a);
    }
    double fa = 1.0;
    for (int64_t c = 0; c < nq; c++) {
        double d = fabs(fv * z[c] - h * rate[c]), lim = amax[c] * h * h;
        if (d > lim)
            fa = py_min(fa, lim / d);
    }
    for (int64_t c = 0; c < nq; c++) {
        double prev = h * rate[c];
        z[c] = prev + fa * (fv * z[c] - prev);
        rate[c] = z[c] / h;
    }
}

/* One visit of the loop (kernels.clik_iteration's docstring); J, H the world-aligned Jacobian and
 * TCP pose at q. S (n + 1, 13), O (n, nq + 10). Returns 1 to advance, 0 after a corrector step, -1
 * on divergence. */
RP_INLINE int64_t clik_visit(int64_t k, const double *J, const double *H, double *restrict q, int64_t nq,
                             const double *S, int64_t n, const double *C, double *restrict O, double *restrict st,
                             const double *P, const double *G, double *restrict Jt, double *restrict dq,
                             double *restrict z)
{
    double p[3], R[9], B[9] = {0}, e[6], ec[6], v[6]; /* B: the axis form's basis (set there) */
    int64_t no = nq + 10;
    double thr = C[18], damp = C[19], tol = C[20];
    int64_t max_it = (int64_t)C[21], form = (int64_t)C[22];
    double max_err = C[23];
    const double *winv = C + 25;
    int64_t delay = (int64_t)C[25 + nq];
    const double *amax = C + 26 + nq, *vmax = C + 26 + 2 * nq; /* the null space's share of the limits */
    double *rate = st + (delay > 0 ? 6 * (delay + 2) : 6); /* the last step's null-space rate */
    int damped;
    task_jacobian(J, nq, H, C, form, Jt, p, R);
    int64_t m = form == FORM_AXIS ? 5 : 6;
    if (form == FORM_AXIS)
        axis_basis(R, B);
    if (k >= 1) {
        const double *Sk = S + 13 * k;
        pose_difference(Sk, Sk + 3, p, R, form, e);
        double ep = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
        double er = e[3] * e[3] + e[4] * e[4] + e[5] * e[5];
        if (!(ep <= max_err * max_err && er <= max_err * max_err))
            return -1;
        double *row = O + no * (k - 1);
        if (tol >= 0.0 && (ep > tol * tol || er > tol * tol) && row[nq + 8] < (double)max_it) {
            for (int j = 0; j < 6; j++)
                ec[j] = e[j];
            if (form == FORM_AXIS)
                to_basis(B, ec);
            min_norm_step(Jt, nq, ec, winv, thr, damp, dq, m, &damped);
            for (int64_t c = 0; c < nq; c++)
                q[c] += dq[c];
            row[nq + 8] += 1.0;
            return 0;
        }
        for (int64_t c = 0; c < nq; c++)
            row[c] = q[c];
        for (int j = 0; j < 6; j++) {
            row[nq + j] = e[j];
            st[j] = e[j];
        }
        row[nq + 9] = form == FORM_RPY ? rotation_angle(Sk, R) : sqrt(er);
    } else {
        for (int j = 0; j < 6; j++)
            e[j] = st[j];
    }
    if (k == n)
        return 1;
    if (delay > 0) { /* the error measured D cycles earlier: this chunk's output, or the history in st */
        int64_t j = k - 1 - delay;
        for (int c = 0; c < 6; c++)
            e[c] = j >= 0 ? O[no * j + nq + c] : st[6 + 6 * (-j - 1) + c];
    }
    const double *Sk = S + 13 * k, *Sn = S + 13 * (k + 1);
    double h = Sn[12];
    double mu;
    if (h > 0.0) {
        pose_difference(Sn, Sn + 3, Sk, Sk + 3, form, v);
        double L[36];
        int ok;
        mu = normal_factor(Jt, nq, winv, thr, damp, m, L, dq, &damped, &ok); /* one factor for both solves */
        /* the null-space step's length hn: per second (h) without path speeds, else the step's
         * length along the programmed path over those speeds, hypot(|dp| / v_ref, |dtheta| /
         * w_ref) (s at the reference speeds): the same for the same geometry whatever the feed, 0
         * where the path stands still (a dwell), where the null space then does not move */
        double v_ref = C[30 + 3 * nq], w_ref = C[31 + 3 * nq], hn = h;
        if (v_ref > 0.0) {
            double dp = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            double dr = sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]);
            /* a change below 1e-12 m and 1e-12 rad is rounding of a pose that stands (a dwell
             * written by arithmetic), not motion: the null space stands too */
            hn = dp <= 1e-12 && dr <= 1e-12 ? 0.0 : hypot(dp / v_ref, dr / w_ref);
        }
        if (P[0] >= 0.0 || hn > 0.0) /* a held joint's target is a position, not a rate */
            rp_obj_nullspace_step(hn, q, nq, J, P, G[k + 1], z);
        else
            for (int64_t c = 0; c < nq; c++)
                z[c] = 0.0;
        if (P[0] < 0.0 && P[1] > 0.0 && hn > 0.0) /* terms, no held joint */
            nullspace_within_limits(hn, Jt, nq, m, winv, L, ok, amax, vmax, rate, z, dq);
        for (int j = 0; j < 6; j++)
            v[j] += h * C[j] * e[j];
        if (form == FORM_AXIS)
            to_basis(B, v);
        double v0[6];
        for (int j = 0; j < 6; j++) {
            double s = v[j];
            v0[j] = s;
            for (int64_t c = 0; c < nq; c++)
                s -= Jt[j * nq + c] * z[c];
            v[j] = s;
        }
        normal_solve(L, ok, Jt, nq, v, winv, m, dq);
        int64_t cj = (int64_t)C[26 + 3 * nq]; /* the joint kept within its stroke (-1: none) */
        if (cj >= 0 && hn > 0.0) { /* braking over the null-space step: the same geometry at any feed */
            /* the largest step towards each end from which the joint still stops before it at its
             * braking deceleration; a step beyond: the joint is held at that step instead (weight 0,
             * the step as its null-space part, as a prescribed rail is) and the others take the task;
             * after a hold the joint's step ramps back to the free one by at most acc hn^2 a step */
            double lo = C[27 + 3 * nq], hi = C[28 + 3 * nq], acc = C[29 + 3 * nq];
            double up = rp_braking_speed(hi - q[cj], acc, hn) * hn, down = -rp_braking_speed(q[cj] - lo, acc, hn) * hn;
            up = up < hi - q[cj] ? up : hi - q[cj]; /* the curve's first step can exceed a distance below acc hn^2 */
            down = down > lo - q[cj] ? down : lo - q[cj];
            double *hold = rate + nq; /* held at the last step (1/0), the joint's last step */
            double step = z[cj] + dq[cj], target = step;
            if (hold[0] != 0.0) { /* after a hold the step changes by at most acc hn^2, then the braking bound */
                double lo_step = hold[1] - acc * hn * hn, hi_step = hold[1] + acc * hn * hn;
                target = target < lo_step ? lo_step : (target > hi_step ? hi_step : target);
            }
            target = target > up ? up : (target < down ? down : target);
            hold[0] = target != step ? 1.0 : 0.0;
            hold[1] = target;
            if (target != step) {
                double w2[RP_MAX_JOINTS], L2[36];
                int ok2, damped2;
                for (int64_t c = 0; c < nq; c++) {
                    w2[c] = winv[c];
                    z[c] = 0.0;
                }
                w2[cj] = 0.0;
                z[cj] = target;
                normal_factor(Jt, nq, w2, thr, damp, m, L2, dq, &damped2, &ok2);
                for (int j = 0; j < 6; j++)
                    v[j] = v0[j] - Jt[j * nq + cj] * z[cj];
                normal_solve(L2, ok2, Jt, nq, v, w2, m, dq);
                damped = damped || damped2;
            }
        }
        for (int64_t c = 0; c < nq; c++)
            q[c] += z[c] + dq[c];
        O[no * k + nq + 7] = damped ? 1.0 : 0.0;
    } else {
        for (int j = 0; j < 6; j++)
            v[j] = 0.0;
        mu = min_norm_step(Jt, nq, v, winv, thr, damp, dq, m, &damped);
    }
    O[no * k + nq + 6] = mu;
    return 1;
}

/* The visit compiled once for any nq (the per-sample reference loop's step, and the loop for chains
 * other than 7 axes); the 7-axis loop has its own inlined copy. */
static RP_NOINLINE int64_t clik_visit_any(int64_t k, const double *J, const double *H, double *q,
                                                        int64_t nq, const double *S, int64_t n, const double *C,
                                                        double *O, double *st, const double *P, const double *G,
                                                        double *Jt, double *dq, double *z)
{
    return clik_visit(k, J, H, q, nq, S, n, C, O, st, P, G, Jt, dq, z);
}

/* --- exported ------------------------------------------------------------------------------- */

RP_EXPORT void rp_log3(const double *R, double *out)
{
    log3(R, out);
}

RP_EXPORT void rp_rpy(const double *R, double *out)
{
    rpy(R, out);
}

RP_EXPORT void rp_axis_rotation(double bx, double by, double bz, double ax, double ay, double az, double *out)
{
    axis_rotation(bx, by, bz, ax, ay, az, out);
}

RP_EXPORT void rp_axis_basis(const double *R, double *B)
{
    axis_basis(R, B);
}

RP_EXPORT void rp_to_basis(const double *B, double *x)
{
    to_basis(B, x);
}

RP_EXPORT void rp_pose_difference(const double *pa, const double *Ra, const double *pb, const double *Rb,
                                  int64_t form, double *out)
{
    pose_difference(pa, Ra, pb, Rb, form, out);
}

RP_EXPORT double rp_rotation_angle(const double *des, const double *R)
{
    return rotation_angle(des, R);
}

RP_EXPORT void rp_task_jacobian(const double *J, int64_t nq, const double *H, const double *C, int64_t form,
                                double *Jt, double *p, double *R)
{
    task_jacobian(J, nq, H, C, form, Jt, p, R);
}

/* Returns mu; damped[0] = 1 if damping was used, else 0. */
RP_EXPORT double rp_min_norm_step(const double *Jt, int64_t nq, const double *v, const double *winv,
                                  double threshold, double damping_max, double *dq, int64_t m, int64_t *damped)
{
    int d;
    double mu = min_norm_step(Jt, nq, v, winv, threshold, damping_max, dq, m, &d);
    damped[0] = d;
    return mu;
}

RP_EXPORT int64_t rp_clik_iteration(int64_t k, const double *J, const double *H, double *q, int64_t nq,
                                    const double *S, int64_t n, const double *C, double *O, double *st,
                                    const double *P, const double *G)
{
    double Jt[6 * RP_MAX_JOINTS], dq[RP_MAX_JOINTS], z[RP_MAX_JOINTS];
    return clik_visit_any(k, J, H, q, nq, S, n, C, O, st, P, G, Jt, dq, z);
}

/* The loop over n samples with the chain's FK + Jacobian at each visit, everything inlined: nq is a
 * constant where the caller passes one (the loops unroll), the scratch arrays are the caller's. */
RP_INLINE int64_t clik_loop_n(const double *K, double *restrict q, int64_t nq, const double *S, int64_t n,
                              const double *C, double *restrict O, double *restrict st, const double *P,
                              const double *G, double *restrict J, double *restrict W, double *restrict Jt,
                              double *restrict dq, double *restrict z)
{
    double H[16];
    int64_t k = 0;
    while (k <= n) {
        rp_chain_fk_jacobian_n(K, nq, q, H, J, 1, W);
        int64_t r = clik_visit(k, J, H, q, nq, S, n, C, O, st, P, G, Jt, dq, z);
        if (r < 0)
            return k - 1;
        k += r;
    }
    return -1;
}

#define RP_LOOP_FIXED(N)                                                                                  \
    if (nq == N) {                                                                                        \
        double J[6 * N], W[12 * (N + 1) + 36], Jt[6 * N], dq[N], z[N];                                    \
        return clik_loop_n(K, q, N, S, n, C, O, st, P, G, J, W, Jt, dq, z);                               \
    }

/* The whole loop over n samples (kernels.clik_loop): the chain K's FK and Jacobian at each visit,
 * then the visit. Returns -1 when every sample was taken, else the index of the diverged sample.
 * Compiled apart for 7 axes (the built-in machines: a rail + a 6-axis arm; the loops unroll), generic
 * otherwise; the same operations in each (tests/unit/solver/test_solver_native.py compares them bit for bit). */
RP_EXPORT int64_t rp_clik_loop(const double *K, double *q, int64_t nq, const double *S, int64_t n,
                               const double *C, double *O, double *st, const double *P, const double *G)
{
    RP_LOOP_FIXED(7)
    double J[6 * RP_MAX_JOINTS], W[RP_CHAIN_WORK_MAX], Jt[6 * RP_MAX_JOINTS], dq[RP_MAX_JOINTS], z[RP_MAX_JOINTS], H[16];
    int64_t k = 0;
    while (k <= n) {
        rp_chain_fk_jacobian_n(K, nq, q, H, J, 1, W);
        int64_t r = clik_visit_any(k, J, H, q, nq, S, n, C, O, st, P, G, Jt, dq, z);
        if (r < 0)
            return k - 1;
        k += r;
    }
    return -1;
}

/* first (nq, 3): per joint the first row of Q (n, nq) below lo, above hi, faster than vmax. */
RP_EXPORT void rp_first_limit_hits(const double *Q, int64_t n, int64_t nq, const double *prev0, const double *dt,
                                   const double *lo, const double *hi, const double *vmax, int64_t *first)
{
    for (int64_t j = 0; j < nq; j++) {
        int64_t *f = first + 3 * j;
        f[0] = -1;
        f[1] = -1;
        f[2] = -1;
        for (int64_t i = 0; i < n; i++) {
            double x = Q[i * nq + j];
            if (f[0] < 0 && x < lo[j])
                f[0] = i;
            if (f[1] < 0 && x > hi[j])
                f[1] = i;
            if (f[2] < 0 && dt[i] > 0.0) {
                double before = i > 0 ? Q[(i - 1) * nq + j] : prev0[j];
                if (fabs(x - before) / dt[i] > vmax[j])
                    f[2] = i;
            }
        }
    }
}
