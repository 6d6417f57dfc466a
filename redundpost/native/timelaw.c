/* Per-block speed and acceleration limits of the time law (redundpost/path/timelaw.py,
 * block_limits): the numpy expressions it replaces, operation for operation (np.minimum keeps its
 * first argument unless the second is smaller, NaN kept), so the bits are the same.
 *
 * Inputs per block: the table row (22 doubles, geometry.TABLE: kind at 15, feed 16, duration 17),
 * the geometry's S, theta, kappa (read for arc rows only), flags (3, n): trans, rot_only, is_arc;
 * caps (2, n): the feed caps on speed and acceleration (read where has_caps). Law: orient_speed
 * (rad/s), orient_acc (rad/s^2), path_acc (m/s^2), rapid_speed (m/s). Outputs: out (4, n): vcap,
 * acc, vmax (m/s, m/s^2; rad for rotation-only blocks), dur (s; NaN unless timed or a dwell), and
 * mode (0 feed, 1 inverse time, 2 rapid, 3 rotation only, 4 dwell).
 */
#include "rp.h"
#include "npsem.h"

#include <float.h>

RP_EXPORT void rp_block_limits(const double *tab, int64_t n, const double *S, const double *theta,
                               const double *kappa, const uint8_t *flags, int64_t has_caps, const double *caps,
                               double orient_speed, double orient_acc, double path_acc, double rapid_speed,
                               double *out, int64_t *mode)
{
    const uint8_t *trans = flags, *rot_only = flags + n, *is_arc = flags + 2 * n;
    const double *cap_v = caps, *cap_a = caps + n;
    double *vcap = out, *acc = out + n, *vmax = out + 2 * n, *dur_out = out + 3 * n;
    for (int64_t i = 0; i < n; i++) {
        const double *row = tab + 22 * i;
        double kind = row[15], feed = row[16], dur = row[17], Si = S[i], th = theta[i];
        int dwell = kind == 3.0, rapid = kind == 0.0, tr = trans[i] != 0, ro = rot_only[i] != 0;
        double rot_per_s = th / (Si > 0 ? Si : 1.0);
        double o_cap_v = tr && th > 0 ? orient_speed / rot_per_s : INFINITY;
        double o_cap_a = tr && th > 0 ? orient_acc / rot_per_s : INFINITY;
        double k_cap = is_arc[i] && kappa[i] > 0 ? sqrt(path_acc / kappa[i]) : INFINITY;
        double vc = ro ? orient_speed : np_min(o_cap_v, k_cap);
        double a = ro ? orient_acc : np_min(path_acc, o_cap_a);
        int timed = !isnan(dur) && !dwell;
        double prog_v = timed ? Si / dur : (ro ? INFINITY : (rapid ? rapid_speed : feed));
        if (has_caps) {
            vc = np_min(vc, cap_v[i]);
            a = np_min(a, cap_a[i]);
        }
        vcap[i] = vc;
        acc[i] = a;
        vmax[i] = dwell ? 0.0 : np_min(prog_v, vc);
        mode[i] = dwell ? 4 : (ro ? 3 : (rapid ? 2 : (timed ? 1 : 0)));
        dur_out[i] = timed || dwell ? dur : NAN;
    }
}

/* The corner rule's cosines (timelaw._junction_limits): cosang[j] = np.clip(t_out[j] . t_in[j + 1],
 * -1, 1) for the n - 1 inner junctions of n blocks (tangents (n, 3); a sequential sum, as numpy's
 * sum over the last axis of 3). */
RP_EXPORT void rp_junction_cos(const double *t_out, const double *t_in, int64_t n, double *cosang)
{
    for (int64_t j = 0; j + 1 < n; j++) {
        const double *a = t_out + 3 * j, *b = t_in + 3 * (j + 1);
        double x = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        if (!isnan(x)) {
            x = x > -1.0 ? x : -1.0;
            x = x < 1.0 ? x : 1.0;
        }
        cosang[j] = x;
    }
}

/* The corner rule's junction limits (timelaw._junction_limits), from ang = arccos(cosang) (numpy's):
 * a junction carries speed only between equal modes below 3 (rotation only) and below corner_angle
 * (rad); then min(vmax of both blocks, orient_rate / |kw[j] - kw[j + 1]| (orient_rate =
 * orient_acc ipo_s, rad/s), vj[j + 1]), else 0. vmax, vj, mode (n), kw (n, 3); out (n - 1). */
RP_EXPORT void rp_junction_limits(const double *ang, const double *vmax, const double *vj, const double *kw,
                                  const int64_t *mode, int64_t n, double corner_angle, double orient_rate,
                                  double *out)
{
    for (int64_t j = 0; j + 1 < n; j++) {
        const double *a = kw + 3 * j, *b = kw + 3 * (j + 1);
        double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
        double dk = sqrt(d0 * d0 + d1 * d1 + d2 * d2);
        double lim_o = dk > 0 ? orient_rate / dk : INFINITY;
        double v = np_min(np_min(np_min(vmax[j], vmax[j + 1]), lim_o), vj[j + 1]);
        int carry = mode[j] == mode[j + 1] && mode[j] < 3 && ang[j] < corner_angle;
        out[j] = carry ? v : 0.0;
    }
}

/* The trapezoid of each block (timelaw._profiles and _inverse_time_speed): cruise speed
 * vc = min(vmax, sqrt((2 a S + v0^2 + v1^2) / 2)), at least max(v0, v1); a G93 block (dur not NaN,
 * S > 0) the smaller root of vc^2 - (a T + v0 + v1) vc + a S + (v0^2 + v1^2) / 2 = 0 as
 * 2 C / (B + sqrt(B^2 - 4 C)) where it is a valid profile, else the minimum-time one; phase times
 * ta = (vc - v0) / a, td = (vc - v1) / a, tc = max(S - (vc^2 - v0^2) / 2a - (vc^2 - v1^2) / 2a, 0) / vc,
 * T = ta + tc + td (a block that does not move: its dwell time). out (5, n): vc, ta, tc, td, T. */
RP_EXPORT void rp_trapezoid_profiles(const double *vmax, const double *vcap, const double *acc, const double *S,
                                     const double *dur, const double *v0, const double *v1, int64_t n, double *out)
{
    double *vc_out = out, *ta_out = out + n, *tc_out = out + 2 * n, *td_out = out + 3 * n, *T_out = out + 4 * n;
    for (int64_t i = 0; i < n; i++) {
        double a = acc[i], s = S[i], d = dur[i], w0 = v0[i], w1 = v1[i];
        double vc = np_min(vmax[i], sqrt(0.5 * (2 * a * s + w0 * w0 + w1 * w1)));
        vc = np_max(vc, np_max(w0, w1));
        if (!isnan(d) && s > 0) { /* _inverse_time_speed */
            double B = a * d + w0 + w1;
            double C = a * s + 0.5 * (w0 * w0 + w1 * w1);
            double disc = B * B - 4 * C;
            double root = sqrt(np_max(disc, 0.0));
            double den = B + root;
            double x = den > 0 ? 2.0 * C / den : 0.0;
            int ok = disc >= 0 && x <= vcap[i] * (1 + 1e-12) && x >= np_max(w0, w1) * (1 - 1e-12);
            ok = ok && (2 * x * x - w0 * w0 - w1 * w1) / (2 * a) <= s * (1 + 1e-12);
            double slowest = np_max(np_min(vcap[i], sqrt(0.5 * (2 * a * s + w0 * w0 + w1 * w1))), np_max(w0, w1));
            vc = ok ? x : slowest;
        }
        int moving = s > 0;
        double asafe = moving ? a : 1.0;
        double ta = moving ? (vc - w0) / asafe : 0.0;
        double td = moving ? (vc - w1) / asafe : 0.0;
        double dc = s - (vc * vc - w0 * w0) / (2 * asafe) - (vc * vc - w1 * w1) / (2 * asafe);
        double tc = moving ? np_max(dc, 0.0) / (vc > 0 ? vc : 1.0) : 0.0;
        vc_out[i] = vc;
        ta_out[i] = ta;
        tc_out[i] = tc;
        td_out[i] = td;
        T_out[i] = moving ? ta + tc + td : nan_to_num(d);
    }
}
