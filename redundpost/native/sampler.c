/* Per-sample evaluation of trapezoid blocks (redundpost/path/sampler.py, _samples).
 *
 * Sample i of block b = bi[i]; f is the per-block table (15 rows of nb: T1 T0 T v0 vc ta tc acc S
 * theta v1 sa sc half_acc S_safe, sampler._PerBlock.NAMES), pose (nb, 33): p0 p1 R0 RK RKK,
 * flags (3, nb) bytes: trans, rot_only, is_arc; R1 (nb, 9). Writes p (n, 3), R (n, 9), v, omega and
 * the progress u (n) (arc positions are done by the caller from u).
 * tau = T for a block end, else (t - T0) * (T / span) (span = T1 - T0, 1 where not > 0); the
 * trapezoid s(tau), ds/dtau; s clipped to [0, S], ds/dtau to >= 0 (NaN kept, as numpy's clip and
 * maximum); u = s / S_safe clipped to [0, 1]; position p0 + u (p1 - p0); rotation
 * R0 + sin(u theta) R0 K + (1 - cos(u theta)) R0 K^2 (Rodrigues); a block end is exactly the
 * block's end pose and planned junction speed v1. The numpy expressions of
 * sampler._evaluate_trapezoid, operation for operation, so the bits are the same.
 */
#include "rp.h"

RP_EXPORT void rp_trapezoid_samples(const int64_t *bi, const double *t, const uint8_t *is_end, int64_t n,
                                    const double *f, int64_t nb, const double *pose, const uint8_t *flags,
                                    const double *R1, double *p, double *R, double *v, double *omega,
                                    double *u_out)
{
    for (int64_t i = 0; i < n; i++) {
        int64_t b = bi[i];
        double T1 = f[0 * nb + b], T0 = f[1 * nb + b], T = f[2 * nb + b];
        double v0 = f[3 * nb + b], vc = f[4 * nb + b], ta = f[5 * nb + b], tc = f[6 * nb + b];
        double acc = f[7 * nb + b], S = f[8 * nb + b], theta = f[9 * nb + b], v1 = f[10 * nb + b];
        double sa = f[11 * nb + b], sc = f[12 * nb + b], half_acc = f[13 * nb + b], S_safe = f[14 * nb + b];
        int end = is_end[i] != 0;
        double tau, s, sdot, u;
        if (end) {
            tau = T;
        } else {
            double span = T1 - T0;
            tau = (t[i] - T0) * (T / (span > 0 ? span : 1.0));
        }
        double t1 = tau - ta;
        double t2 = tau - ta - tc;
        if (tau < ta) {
            s = v0 * tau + half_acc * tau * tau;
            sdot = v0 + acc * tau;
        } else if (t2 < 0) {
            s = sa + vc * t1;
            sdot = vc;
        } else {
            s = sc + vc * t2 - half_acc * t2 * t2;
            sdot = vc - acc * t2;
        }
        if (!isnan(s)) { /* np.clip(s, 0, S) */
            s = s > 0.0 ? s : 0.0;
            s = s < S ? s : S;
        }
        if (!(sdot >= 0.0 || isnan(sdot))) /* np.maximum(sdot, 0) */
            sdot = 0.0;
        if (end) {
            sdot = v1;
            u = 1.0;
        } else {
            u = s / S_safe;
            if (!isnan(u)) { /* np.clip(u, 0, 1) */
                u = u > 0.0 ? u : 0.0;
                u = u < 1.0 ? u : 1.0;
            }
        }
        u_out[i] = u;
        const double *g = pose + 33 * b;
        double *pi = p + 3 * i, *Ri = R + 9 * i;
        if (end) {
            for (int k = 0; k < 3; k++)
                pi[k] = g[3 + k];
            for (int k = 0; k < 9; k++)
                Ri[k] = R1[9 * b + k];
        } else {
            for (int k = 0; k < 3; k++) {
                double p0 = g[k];
                pi[k] = p0 + u * (g[3 + k] - p0);
            }
            double ang = u * theta;
            double sn = sin(ang);
            double cs1 = 1.0 - cos(ang);
            for (int k = 0; k < 9; k++)
                Ri[k] = g[6 + k] + sn * g[15 + k] + cs1 * g[24 + k];
        }
        if (flags[b]) {
            v[i] = sdot;
            omega[i] = sdot * theta / S_safe;
        } else {
            v[i] = 0.0;
            omega[i] = flags[nb + b] ? sdot : 0.0;
        }
    }
}
