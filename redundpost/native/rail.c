/* The rail's deadband strategy (redundpost/solver/rail.py). */
#include "rp.h"

/* Rail targets of the deadband, ramped: the rail stands while it is inside the band
 * [centre_i - half, centre_i + half], and where an edge would leave it behind it follows that edge,
 * changing its speed by at most acc times the mean of the step and the one before (the finite
 * difference the feed plan and verify measure an acceleration with) per step (so it reaches the edge's speed over a ramp, not
 * in one step, and brakes onto the edge instead of overshooting it), at most vmax, and brakes in
 * time for the stroke's ends [lo, hi]. Each step's speed: the one closest to rest between the
 * lower edge's bound (edge speed - rp_braking_speed(gap to the lower edge)) and the upper edge's (edge speed
 * + rp_braking_speed(gap to the upper edge)), the stroke's braking bounds, then the acceleration and speed
 * limits; the position is clipped to the stroke (the braking curve takes the next step as long
 * as this one, so where steps vary the stop at the stroke's end can change the speed a little
 * more than the limit allows).
 *
 * state[5] (in/out): rail position, rail speed, the previous centre, the previous time (NaN:
 * none yet, so the first sample holds the rail), the previous step (0: none); t: the samples' times (s). A step with
 * dt <= 0 (a repeated time) keeps position and speed. */
RP_EXPORT void rp_rail_deadband(double *state, const double *centre, const double *t, int64_t n, double half,
                                double lo, double hi, double acc, double vmax, double *out)
{
    double r = state[0], v = state[1], c_prev = state[2], t_prev = state[3], dt_prev = state[4];
    for (int64_t i = 0; i < n; i++) {
        double dt = t[i] - t_prev;
        if (!(dt > 0.0)) {  /* also the first sample (t_prev NaN) */
            out[i] = r;
            c_prev = centre[i];
            t_prev = isnan(t_prev) ? t[i] : t_prev;
            continue;
        }
        double w = (centre[i] - c_prev) / dt;
        double vmin = w - rp_braking_speed(r - (centre[i] - half), acc, dt);
        double vup = w + rp_braking_speed(centre[i] + half - r, acc, dt);
        double target = vup < 0.0 ? vup : 0.0;
        target = vmin > target ? vmin : target;
        double stop_hi = rp_braking_speed(hi - r, acc, dt), stop_lo = -rp_braking_speed(r - lo, acc, dt);
        target = stop_hi < target ? stop_hi : target;
        target = stop_lo > target ? stop_lo : target;
        double dv = acc * (dt_prev > 0.0 ? 0.5 * (dt + dt_prev) : dt);
        double a = v - dv, b = v + dv;
        v = a > target ? a : (b < target ? b : target);
        v = v > vmax ? vmax : (v < -vmax ? -vmax : v);
        double next = r + v * dt;
        next = next < lo ? lo : (next > hi ? hi : next);
        v = (next - r) / dt;
        r = next;
        out[i] = r;
        c_prev = centre[i];
        t_prev = t[i];
        dt_prev = dt;
    }
    state[0] = r;
    state[1] = v;
    state[2] = c_prev;
    state[3] = t_prev;
    state[4] = dt_prev;
}
