/* verify's per-block pose comparisons (redundpost/quality/verify.py _Coverage, redundpost/quality/
 * motion.py PlanTiming): position distance |p_a - p_b| and the orientation angle of R_a^T R_b
 * (rotation angle atan2(|vee(M - M^T)| / 2, (tr M - 1) / 2), or with axis_only the tool-axis angle
 * atan2(hypot(M02, M12), M22): redundpost/rotations.py orientation_angle), against tolerances. */
#include "rp.h"
#include "rotations.h"
#include "npsem.h"
#include "gallop.h"

/* The angle of Ra^T Rb (rotation, or tool axis) within tol: the atan2 of the comment above, by
 * rotations.h rp_atan2_within (band from rp_tan_band(tol)). */
static int angle_within(const double *Ra, const double *Rb, int axis_only, double tol, const double *band)
{
    double M[9]; /* Ra^T Rb */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            M[3 * i + j] = Ra[i] * Rb[j] + Ra[3 + i] * Rb[3 + j] + Ra[6 + i] * Rb[6 + j];
    if (axis_only)
        return rp_atan2_within(hypot(M[2], M[5]), M[8], tol, band);
    double v0 = M[7] - M[5], v1 = M[2] - M[6], v2 = M[3] - M[1];
    return rp_atan2_within(0.5 * sqrt(v0 * v0 + v1 * v1 + v2 * v2), 0.5 * ((M[0] + M[4] + M[8]) - 1.0), tol, band);
}

static double distance(const double *a, const double *b)
{
    double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
    return sqrt(d0 * d0 + d1 * d1 + d2 * d2);
}

/* The first block k in [i, n) (p (n,3) m, R (n,3,3)) within tol_m of position q and tol_rad of
 * the orientation of KUKA ABC abc (rad) (the angle of R_k^T Q); -1 if none. */
RP_EXPORT int64_t rp_first_match(const double *p, const double *R, int64_t i, int64_t n, const double *q,
                                 const double *abc, double tol_m, double tol_rad, int64_t axis_only)
{
    double Q[9], band[2];
    rp_abc_matrix(abc[0], abc[1], abc[2], Q);
    rp_tan_band(tol_rad, band);
    for (int64_t k = i; k < n; k++)
        if (distance(p + 3 * k, q) <= tol_m && angle_within(R + 9 * k, Q, (int)axis_only, tol_rad, band))
            return k;
    return -1;
}

/* For blocks k < m (p (m,3), R (m,3,3)) and their plan windows [i0_k, i1_k) of plan poses
 * (pp (np,3), Rp (np,3,3)): ok_k = some plan pose is within tol_m and tol_rad (the angle of
 * Rp^T R_k), best_k = the least distance over the window. */
RP_EXPORT void rp_plan_window(const double *pp, const double *Rp, const double *p, const double *R, int64_t m,
                              const int64_t *i0, const int64_t *i1, double tol_m, double tol_rad,
                              int64_t axis_only, uint8_t *ok, double *best)
{
    double band[2];
    rp_tan_band(tol_rad, band);
    for (int64_t k = 0; k < m; k++) {
        double b = INFINITY;
        int good = 0;
        for (int64_t j = i0[k]; j < i1[k]; j++) {
            double d = distance(pp + 3 * j, p + 3 * k);
            if (j == i0[k] || d < b)
                b = d;
            if (!good && d <= tol_m && angle_within(Rp + 9 * j, R + 9 * k, (int)axis_only, tol_rad, band))
                good = 1;
        }
        ok[k] = (uint8_t)good;
        best[k] = b;
    }
}

/* Axis speeds and accelerations of consecutive blocks (redundpost/quality/motion.py AxisLimitCheck,
 * the same operations element by element): values (k, n) after the block `prev` (n), block times
 * dt (k) s (NaN: untimed) with rounding bounds dt_err (k); limits vmax, h (n), amax (n, has_acc).
 * pv (n), ps (n), pdt: the signed speed, slack and time of the block before (has_pv: there is one).
 * Out: flags = [some speed over its limit, some acceleration over], ratio_max = the largest
 * |v| / vmax, v_last, s_last (n) the last block's speed and slack. */
RP_EXPORT void rp_axis_limits(const double *values, int64_t k, int64_t n, const double *prev, const double *dt,
                              const double *dt_err, const double *vmax, const double *h, const double *amax,
                              int64_t has_acc, const double *pv, const double *ps, double pdt, int64_t has_pv,
                              int64_t *flags, double *ratio_max, double *v_last, double *s_last)
{
    double rmax = *ratio_max;
    int64_t speed_over = 0, acc_over = 0;
    double vb[64], sb[64], dtb = pdt; /* the block before: speed, slack, time */
    int tb = has_pv != 0;             /* it exists and is timed */
    for (int64_t j = 0; j < n; j++) {
        vb[j] = has_pv ? pv[j] : 0.0;
        sb[j] = has_pv ? ps[j] : 0.0;
    }
    for (int64_t r = 0; r < k; r++) {
        const double *x = values + r * n, *before = r ? values + (r - 1) * n : prev;
        int timed = isfinite(dt[r]) && dt[r] > 0.0;
        double safe = timed ? dt[r] : 1.0;
        int both = tb && timed;
        double span = both ? 0.5 * (dt[r] + dtb) : 1.0;
        for (int64_t j = 0; j < n; j++) {
            double v = (x[j] - before[j]) / safe;
            double slack = (vmax[j] * dt_err[r] + 2.0 * h[j]) / safe;
            if (timed && fabs(v) > vmax[j] + slack)
                speed_over = 1;
            double ratio = timed ? fabs(v) / vmax[j] : 0.0;
            if (ratio > rmax)
                rmax = ratio;
            if (has_acc && (r || has_pv)) {
                double a = (v - vb[j]) / span;
                if (both && fabs(a) > amax[j] + (slack + sb[j]) / span)
                    acc_over = 1;
            }
            vb[j] = v;
            sb[j] = slack;
        }
        tb = timed;
        dtb = dt[r];
    }
    for (int64_t j = 0; j < n; j++) {
        v_last[j] = vb[j];
        s_last[j] = sb[j];
    }
    flags[0] = speed_over;
    flags[1] = acc_over;
    *ratio_max = rmax;
}

/* Whether the chord from block pose (pa, Ra) to (pb, Rb) passes within tol_m of position q and
 * tol_rad of the orientation Q there: the nearest point a + t (b - a) of the straight segment
 * (t clamped to [0, 1]), the orientation at t on the geodesic Ra exp(t w), w = log(Ra^T Rb) (the
 * rotation angle atan2(|v| / 2, (tr - 1) / 2), v = vee(M - M^T); consecutive blocks turn by far
 * less than 180 deg, where the axis of v is exact). */
static int chord_passes(const double *pa, const double *Ra, const double *pb, const double *Rb, const double *q,
                        const double *Q, double tol_m, double tol_rad, int axis_only, const double *band)
{
    double d[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
    double r[3] = {q[0] - pa[0], q[1] - pa[1], q[2] - pa[2]};
    double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    double t = dd > 0.0 ? (r[0] * d[0] + r[1] * d[1] + r[2] * d[2]) / dd : 0.0;
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    double e0 = r[0] - t * d[0], e1 = r[1] - t * d[1], e2 = r[2] - t * d[2];
    if (!(sqrt(e0 * e0 + e1 * e1 + e2 * e2) <= tol_m))
        return 0;
    double M[9]; /* Ra^T Rb */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            M[3 * i + j] = Ra[i] * Rb[j] + Ra[3 + i] * Rb[3 + j] + Ra[6 + i] * Rb[6 + j];
    double v[3] = {M[7] - M[5], M[2] - M[6], M[3] - M[1]};
    double nv = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double Rt[9];
    for (int k = 0; k < 9; k++)
        Rt[k] = Ra[k];
    if (nv > 0.0) {
        double theta = atan2(0.5 * nv, 0.5 * ((M[0] + M[4] + M[8]) - 1.0));
        double k0 = v[0] / nv, k1 = v[1] / nv, k2 = v[2] / nv;
        double K[9] = {0.0, -k2, k1, k2, 0.0, -k0, -k1, k0, 0.0}, K2[9], E[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                K2[3 * i + j] = K[3 * i] * K[j] + K[3 * i + 1] * K[3 + j] + K[3 * i + 2] * K[6 + j];
        double sn = sin(t * theta), c1 = 1.0 - cos(t * theta);
        for (int k = 0; k < 9; k++)
            E[k] = (k % 4 == 0 ? 1.0 : 0.0) + sn * K[k] + c1 * K2[k];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                Rt[3 * i + j] = Ra[3 * i] * E[j] + Ra[3 * i + 1] * E[3 + j] + Ra[3 * i + 2] * E[6 + j];
    }
    return angle_within(Rt, Q, axis_only, tol_rad, band);
}

/* verify's coverage cursor (redundpost/quality/verify.py _Coverage.feed) over m pending ends
 * (end_lines (m), end_poses (m, 6): x y z m, KUKA ABC rad) and the blocks p (n,3), R (n,3,3),
 * after the block (prev_p, prev_R) of the chunk before (has_prev): io = [i, done, prev_line,
 * -, -, chord] in (the block the cursor stands at, blocks [0, done) with their lines, the line of
 * the last end reached, whether the chord into block i may still reach an end) and out,
 * io[3] = the block that reached the first of these ends, io[4] = how many of them were reached
 * in order. Each end is reached by the first block k at or after i within the tolerances of it
 * (the same block may reach several), or whose chord from the block before passes within them
 * (a chord from block i only where io[5] says so: the blocks merged where the density dropped
 * ends shorter than the IPO clock, the programmed ends lie on the chord, not at a block; the
 * start is reached by a block only, verify.py). The blocks from the cursor to a block that
 * reaches the end lie between the last end reached and it (lo, hi); a block that reaches several
 * ends lies between the end before the first of them and the last (it may stand up to the
 * tolerance before any of them: the segments between are all where it may lie); a chord that
 * reaches it places the blocks before its far block so, and the far block after it. spread (n):
 * set to 1 for a block that reaches ends at more than one place (it may stand before the later
 * ones), 0 for one that reaches ends at one place; left as it is for the rest. anchor (3, in and
 * out): the position of the first end the block at the cursor reached. end_min (m): per end the
 * path length the blocks must have travelled (the sum of their chords) since the block that
 * reached the end before it, so a segment whose path passes its own end before it ends (a full
 * circle's start = end, the turns of a multi-turn arc) is not reached on the way. travel (in and
 * out): that length at block io[0] (a chord's reach: from the end to its far block). */
RP_EXPORT void rp_cover(const double *p, const double *R, int64_t n, const int64_t *end_lines,
                        const double *end_poses, int64_t m, double tol_m, double tol_rad, int64_t axis_only,
                        int64_t *io, int64_t *lo, int64_t *hi, const double *prev_p, const double *prev_R,
                        int64_t has_prev, int64_t *spread, double *anchor, const double *end_min, double *travel)
{
    int64_t i = io[0], done = io[1], prev = io[2], matched = 0;
    int chord = io[5] != 0;
    double band[2];
    rp_tan_band(tol_rad, band);
    io[3] = -1;
    for (int64_t e = 0; e < m; e++) {
        const double *q = end_poses + 6 * e;
        double Q[9];
        rp_abc_matrix(q[3], q[4], q[5], Q);
        int64_t j = -1, by_chord = 0;
        double t = travel[0];
        for (int64_t k = i; k < n; k++) {
            if (k > i)
                t += distance(p + 3 * k, p + 3 * (k - 1));
            if (t < end_min[e])
                continue;
            if (distance(p + 3 * k, q) <= tol_m && angle_within(R + 9 * k, Q, (int)axis_only, tol_rad, band)) {
                j = k;
                break;
            }
            if ((k > i || chord) && (k > 0 || has_prev)) {
                const double *pa = k ? p + 3 * (k - 1) : prev_p, *Ra = k ? R + 9 * (k - 1) : prev_R;
                if (chord_passes(pa, Ra, p + 3 * k, R + 9 * k, q, Q, tol_m, tol_rad, (int)axis_only, band)) {
                    j = k;
                    by_chord = 1;
                    break;
                }
            }
        }
        if (j < 0)
            break;
        travel[0] = by_chord ? distance(p + 3 * j, q) : 0.0;
        if (e == 0)
            io[3] = j;
        if (!by_chord && j < done) { /* block j reaches another end: one at another place? */
            if (anchor[0] != q[0] || anchor[1] != q[1] || anchor[2] != q[2])
                spread[j] = 1;
        } else if (!by_chord) {
            anchor[0] = q[0];
            anchor[1] = q[1];
            anchor[2] = q[2];
            spread[j] = 0;
        }
        for (int64_t x = i < done ? i : done; x < j + 1 - by_chord; x++) {
            if (x >= done) /* a block reaching several ends keeps the line before the first */
                lo[x] = prev;
            hi[x] = end_lines[e];
        }
        if (j + 1 - by_chord > done)
            done = j + 1 - by_chord;
        i = j;
        chord = (int)by_chord;
        prev = end_lines[e];
        matched++;
    }
    io[0] = i;
    io[1] = done;
    io[2] = prev;
    io[4] = matched;
    io[5] = chord;
}

/* numpy's searchsorted on the sorted t (nt): the number of t < x (right: t <= x; NaN x: nt, numpy
 * sorts NaN last). *hint: a count already known for a key *hint_x <= x (0 / -inf: none): the
 * search gallops forward from it, so keys that mostly increase cost O(1) each. */
RP_GALLOP_SEARCH(gallop_f64, double)

static int64_t sorted_index(const double *t, int64_t nt, double x, int right, int64_t *hint, double *hint_x)
{
    if (isnan(x))
        return nt;
    return gallop_f64(t, nt, x, right, hint, hint_x);
}

/* The plan samples each block is compared with (redundpost/quality/motion.py PlanTiming.feed): for
 * the block times T (k) s with allowances tau (k) s on the plan times t (nt >= 1) s, near the
 * nearest sample (the earlier one on a tie), [i0, i1) the samples within T -+ tau, kept within
 * half_w of near and including it; as the numpy expressions there. Returns the smallest i0. */
RP_EXPORT int64_t rp_plan_bounds(const double *t, int64_t nt, const double *T, const double *tau, int64_t k,
                                 int64_t half_w, int64_t *near_out, int64_t *i0_out, int64_t *i1_out)
{
    int64_t least = nt, h[3] = {0, 0, 0};
    double hx[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int64_t i = 0; i < k; i++) {
        int64_t near = 0;
        if (nt > 1) {
            near = sorted_index(t, nt, T[i], 0, h, hx);
            if (near < 1)
                near = 1;
            if (near > nt - 1)
                near = nt - 1;
            if (fabs(t[near - 1] - T[i]) <= fabs(t[near] - T[i]))
                near -= 1;
        }
        int64_t i0 = sorted_index(t, nt, T[i] - tau[i], 0, h + 1, hx + 1);
        int64_t i1 = sorted_index(t, nt, T[i] + tau[i], 1, h + 2, hx + 2);
        if (i0 < near - half_w)
            i0 = near - half_w;
        if (i0 > near)
            i0 = near;
        if (i1 > near + half_w + 1)
            i1 = near + half_w + 1;
        if (i1 < near + 1)
            i1 = near + 1;
        near_out[i] = near;
        i0_out[i] = i0;
        i1_out[i] = i1;
        if (i0 < least)
            least = i0;
    }
    return least;
}

/* verify's block clock over a chunk of k blocks (verify.py _block_times and _clock, the numpy
 * expressions' operations in their order): block times dt (s; NaN: none, the start rapid);
 * err_i = (60 h) / (f_i max(f_i - h, h)) with f_i = 60 / dt_i (0 without a time), the bound of the
 * F rounding (c60h = 60 h); T_i = T0 + (d_0 + ... + d_i), d the times (0 without one), the sum
 * taken from 0 within the chunk as np.cumsum; B_i = B0 + (err_0 + ... + err_i); n_i = n0 + i + 1;
 * tau_i = ((ipo + B_i) + (4 n_i eps) T_i) + floor T_i. clock = [T0, B0, n0] updated to the last
 * block's. */
RP_EXPORT void rp_block_clock(const double *dt, int64_t k, double c60h, double h, double ipo, double eps,
                              double floor_rel, double *clock, double *err, double *T, double *tau)
{
    double T0 = clock[0], B0 = clock[1];
    int64_t n0 = (int64_t)clock[2];
    double cum_t = 0.0, cum_b = 0.0;
    for (int64_t i = 0; i < k; i++) {
        double d = dt[i], e = 0.0;
        if (isfinite(d)) {
            double f = 60.0 / d;
            e = c60h / (f * np_max(f - h, h));
        } else {
            d = 0.0;
        }
        err[i] = e;
        cum_t = i ? cum_t + d : d;
        cum_b = i ? cum_b + e : e;
        double Ti = T0 + cum_t, Bi = B0 + cum_b;
        T[i] = Ti;
        tau[i] = ((ipo + Bi) + ((double)(4 * (n0 + i + 1)) * eps) * Ti) + floor_rel * Ti;
    }
    if (k) {
        clock[0] = T[k - 1];
        clock[1] = B0 + cum_b;
        clock[2] = (double)(n0 + k);
    }
}

/* The first row r < k of values (k, n) with an entry outside [lo_j, hi_j] (NaN counts as outside),
 * or -1: verify's range check (redundpost/quality/motion.py AxisRangeCheck) in one pass, which
 * then describes the rows beyond in numpy. */
RP_EXPORT int64_t rp_first_beyond(const double *values, int64_t k, int64_t n, const double *lo, const double *hi)
{
    for (int64_t r = 0; r < k; r++) {
        const double *x = values + r * n;
        for (int64_t j = 0; j < n; j++)
            if (!(x[j] >= lo[j] && x[j] <= hi[j]))
                return r;
    }
    return -1;
}
