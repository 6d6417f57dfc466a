/* The null-space objectives' terms and their packed sum (redundpost/solver/objectives/).
 *
 * Inlined into the CLIK step (clik.c; the singularity term is a call: see below); objectives.c exports them to Python.
 * Each add(h, q, nq, J, P, out) adds h w g(q) to out (J the world-aligned Jacobian (6, nq), P the
 * term's parameters, weight first); the maths is in each objective module's docstring. The
 * packed vector: held, count, then per term kind, length, params(length).
 */
#ifndef RP_OBJECTIVES_H
#define RP_OBJECTIVES_H

#include "rp.h"

#ifndef RP_INLINE
/* Inlined wherever it is called (the CLIK loop is one flat function). */
#define RP_INLINE RP_ALWAYS_INLINE
#endif

/* posture: out += h w M (q_pref - q); P = w, w M (nq), q_pref (nq). */
RP_INLINE void rp_obj_posture_add(double h, const double *q, int64_t nq, const double *J, const double *P,
                                      double *out)
{
    for (int64_t c = 0; c < nq; c++)
        out[c] += h * P[1 + c] * (P[1 + nq + c] - q[c]);
}

/* joint limits: out += h w g(q), g the signed depth in the zones; P = w, lower, upper, rho (nq each). */
RP_INLINE void rp_obj_joint_limits_add(double h, const double *q, int64_t nq, const double *J,
                                           const double *P, double *out)
{
    double w = P[0];
    for (int64_t c = 0; c < nq; c++) {
        double lo = P[1 + c], hi = P[1 + nq + c], rho = P[1 + 2 * nq + c];
        double g = 0.0;
        double d = q[c] - lo;
        if (d < rho)
            g += rho - d;
        d = hi - q[c];
        if (d < rho)
            g -= rho - d;
        out[c] += h * w * g;
    }
}

/* grad = d ln(mu)/dq (singularity.py's docstring); returns mu (0 and grad = 0 where A is singular). */
static double rp_obj_log_manipulability_gradient(const double *J, int64_t nq, const double *winv,
                                                        double *grad)
{
    double A[36] = {0}, L[36] = {0}, X[6 * RP_MAX_JOINTS], y[6];
    for (int i = 0; i < 6; i++)
        for (int j = 0; j <= i; j++) {
            double s = 0.0;
            for (int64_t c = 0; c < nq; c++)
                s += J[i * nq + c] * winv[c] * J[j * nq + c];
            A[6 * i + j] = s;
            A[6 * j + i] = s;
        }
    for (int j = 0; j < 6; j++) { /* Cholesky */
        double s = A[6 * j + j];
        for (int k = 0; k < j; k++)
            s -= L[6 * j + k] * L[6 * j + k];
        if (!(s > 0.0)) {
            for (int64_t c = 0; c < nq; c++)
                grad[c] = 0.0;
            return 0.0;
        }
        L[6 * j + j] = sqrt(s);
        for (int i = j + 1; i < 6; i++) {
            double t = A[6 * i + j];
            for (int k = 0; k < j; k++)
                t -= L[6 * i + k] * L[6 * j + k];
            L[6 * i + j] = t / L[6 * j + j];
        }
    }
    double mu = 1.0;
    for (int i = 0; i < 6; i++)
        mu *= L[6 * i + i];
    for (int64_t c = 0; c < nq; c++) { /* X = A^-1 J, so J#[c, i] = winv[c] X[i, c] */
        for (int i = 0; i < 6; i++) {
            double s = J[i * nq + c];
            for (int k = 0; k < i; k++)
                s -= L[6 * i + k] * y[k];
            y[i] = s / L[6 * i + i];
        }
        for (int i = 5; i >= 0; i--) {
            double s = y[i];
            for (int k = i + 1; k < 6; k++)
                s -= L[6 * k + i] * y[k];
            y[i] = s / L[6 * i + i];
        }
        for (int i = 0; i < 6; i++)
            X[i * nq + c] = y[i];
    }
    for (int64_t k = 0; k < nq; k++) {
        double wx = J[3 * nq + k], wy = J[4 * nq + k], wz = J[5 * nq + k];
        double vx = J[0 * nq + k], vy = J[1 * nq + k], vz = J[2 * nq + k];
        double g = 0.0;
        for (int64_t c = 0; c < nq; c++) {
            double s = winv[c];
            if (c >= k) {
                double ax = J[0 * nq + c], ay = J[1 * nq + c], az = J[2 * nq + c];
                double bx = J[3 * nq + c], by = J[4 * nq + c], bz = J[5 * nq + c];
                g += s * ((wy * az - wz * ay) * X[0 * nq + c] + (wz * ax - wx * az) * X[1 * nq + c]
                          + (wx * ay - wy * ax) * X[2 * nq + c] + (wy * bz - wz * by) * X[3 * nq + c]
                          + (wz * bx - wx * bz) * X[4 * nq + c] + (wx * by - wy * bx) * X[5 * nq + c]);
            } else {
                double cx = J[3 * nq + c], cy = J[4 * nq + c], cz = J[5 * nq + c];
                g += s * ((cy * vz - cz * vy) * X[0 * nq + c] + (cz * vx - cx * vz) * X[1 * nq + c]
                          + (cx * vy - cy * vx) * X[2 * nq + c]);
            }
        }
        grad[k] = g;
    }
    return mu;
}

/* singularity: out += h w g(q) where mu < mu_0; P = w, mu_0, D (nq). */
/* Not inlined: its scratch arrays are sized by nq, and the term is off unless configured. */
static RP_NOINLINE void rp_obj_singularity_add(double h, const double *q, int64_t nq, const double *J,
                                          const double *P, double *out)
{
    double grad[RP_MAX_JOINTS];
    double mu = rp_obj_log_manipulability_gradient(J, nq, P + 2, grad);
    if (mu >= P[1] || mu <= 0.0)
        return;
    double r = mu / P[1];
    double f = h * P[0] * (1.0 - r) * r;
    for (int64_t c = 0; c < nq; c++)
        out[c] += f * grad[c];
}

/* clearance: out += h w g, g the clearance gradient the solver wrote into P for this sample (it
 * needs the collision model's distances, which are Python's); P = w, g (nq). */
RP_INLINE void rp_obj_clearance_add(double h, const double *q, int64_t nq, const double *J, const double *P,
                                        double *out)
{
    for (int64_t c = 0; c < nq; c++)
        out[c] += h * P[0] * P[1 + c];
}

/* out = z for one step of length h (s): the sum of the packed terms, or the held joint's move to
 * target (NaN: none). */
RP_INLINE void rp_obj_nullspace_step(double h, const double *q, int64_t nq, const double *J, const double *P,
                                         double target, double *out)
{
    for (int64_t c = 0; c < nq; c++)
        out[c] = 0.0;
    int64_t held = (int64_t)P[0];
    if (held >= 0) {
        if (!isnan(target))
            out[held] = target - q[held];
        return;
    }
    int64_t a = 2, count = (int64_t)P[1];
    for (int64_t t = 0; t < count; t++) {
        int64_t kind = (int64_t)P[a], n = (int64_t)P[a + 1];
        const double *p = P + a + 2;
        if (kind == 0)
            rp_obj_posture_add(h, q, nq, J, p, out);
        else if (kind == 1)
            rp_obj_joint_limits_add(h, q, nq, J, p, out);
        else if (kind == 2)
            rp_obj_singularity_add(h, q, nq, J, p, out);
        else if (kind == 3)
            rp_obj_clearance_add(h, q, nq, J, p, out);
        a += 2 + n;
    }
}

#endif
