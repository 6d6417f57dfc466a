/* Per-sample axis utilisation of the feed plan (redundpost/feedlimit.py, AxisUtilisation.add).
 *
 * The same arithmetic as the numpy code it replaced, operation by operation (speed |dq| / dt and
 * acceleration over the mean of two steps, both over the axis' limit, the junction window apart,
 * the planned path acceleration), then the maxima per run of samples of one source line. Maxima
 * and arg-maxima follow numpy's: a NaN wins (np.maximum, np.max), argmax gives the first maximum
 * (the first NaN).
 */
#include "rp.h"
#include "npsem.h"

#define MIN_DT_S 1e-4


/* Index of the first maximum of x[0..n) (the first NaN if there is one). */
static inline int64_t argmax(const double *x, int64_t n)
{
    int64_t k = 0;
    double best = x[0];
    if (isnan(best))
        return 0;
    for (int64_t j = 1; j < n; j++) {
        if (isnan(x[j]))
            return j;
        if (x[j] > best) {
            best = x[j];
            k = j;
        }
    }
    return k;
}

/* Run r's row of args and vals (see rp_axis_utilisation) from its open maxima. */
static void close_run(int64_t r, int64_t na, const double *run_v, const double *run_a, const double *run_j,
                      double v_junction, double sd_max, double sdd_max, int rot, int64_t *args, double *vals,
                      uint8_t *rotating)
{
    args[3 * r] = argmax(run_v, na);
    args[3 * r + 1] = argmax(run_a, na);
    args[3 * r + 2] = argmax(run_j, na);
    vals[6 * r] = run_v[args[3 * r]];
    vals[6 * r + 1] = run_a[args[3 * r + 1]];
    vals[6 * r + 2] = run_j[args[3 * r + 2]];
    vals[6 * r + 3] = v_junction;
    vals[6 * r + 4] = sd_max;
    vals[6 * r + 5] = sdd_max;
    rotating[r] = (uint8_t)rot;
}

/* Q (n, na) joint values in output order; t, v, omega (n); block_end, cart (n) 0/1; line (n);
 * vmax, amax (na), na <= 64; state (6 + 2 na) in/out: [has_prev, t, dt, sd, block end carrying
 * speed, v, q (na), joint velocity (na)] of the chunk before (zeros before the first); work (4 na)
 * scratch.
 * Per run r of samples of one line (at most n): start[r]; args (runs, 3) the axis of the speed,
 * acceleration, junction maximum; vals (runs, 6): speed, acceleration, junction maxima, planned
 * path speed at the junction's sample, peak path speed, peak path acceleration; rotating[r].
 * chunk (3): the chunk's speed, acceleration and junction maxima. Returns the number of runs. */
RP_EXPORT int64_t rp_axis_utilisation(const double *Q, int64_t n, int64_t na, const double *t,
                                      const double *v, const double *omega, const uint8_t *block_end,
                                      const uint8_t *cart, const int64_t *line, const double *vmax,
                                      const double *amax, double *state, double *work, int64_t *start,
                                      int64_t *args, double *vals, uint8_t *rotating, double *chunk)
{
    int has_prev = state[0] != 0.0;
    double t_prev = has_prev ? state[1] : t[0];
    double dt_prev = state[2], sd_prev = state[3], vv_prev = state[5];
    int be_prev = state[4] != 0.0;
    const double *q_prev = has_prev ? state + 6 : Q;
    double *v_prev = state + 6 + na; /* zeros before the first chunk */
    double *V = work, *rv = work + na, *ra = work + 2 * na, *rj = work + 3 * na;
    double chunk_v = 0.0, chunk_a = 0.0, chunk_j = 0.0;
    int64_t runs = 0;
    double run_v[64], run_a[64], run_j[64]; /* per-axis maxima of the open run (na <= 64) */
    double jrow_max = 0.0, v_junction = 0.0; /* the run's largest row maximum of rj, v before its first sample */
    double sd_max = 0.0, sdd_max = 0.0;
    int rot = 0;
    double qp_row[64];
    for (int64_t j = 0; j < na; j++)
        qp_row[j] = q_prev[j];
    for (int64_t i = 0; i < n; i++) {
        const double *q = Q + i * na;
        double dt = t[i] - t_prev;
        int ok = dt > 0;
        for (int64_t j = 0; j < na; j++)
            V[j] = ok ? (q[j] - qp_row[j]) / dt : 0.0;
        double sd = v[i] > 0 ? v[i] : omega[i];
        int junction = ok && dt_prev > 0 && be_prev && vv_prev > 0 && (has_prev || i > 0);
        double mid = 0.5 * (dt + dt_prev);
        int acc_ok = ok && dt >= MIN_DT_S && dt_prev >= MIN_DT_S;
        int diff_ok = acc_ok || junction;
        double sdd = (acc_ok && !junction) ? fabs(sd - sd_prev) / dt : 0.0;
        double jrow = 0.0;
        for (int64_t j = 0; j < na; j++) {
            double A = diff_ok ? (V[j] - v_prev[j]) / mid : 0.0;
            double a = fabs(A) / amax[j];
            rv[j] = fabs(V[j]) / vmax[j];
            ra[j] = junction ? 0.0 : a;
            rj[j] = junction ? a : 0.0;
            jrow = j ? np_max(jrow, rj[j]) : rj[j];
        }
        /* the chunk's maxima (np.max: a NaN wins) */
        for (int64_t j = 0; j < na; j++) {
            chunk_v = (i || j) ? np_max(chunk_v, rv[j]) : rv[j];
            chunk_a = (i || j) ? np_max(chunk_a, ra[j]) : ra[j];
            chunk_j = (i || j) ? np_max(chunk_j, rj[j]) : rj[j];
        }
        int rotating_here = v[i] == 0 && omega[i] > 0;
        if (i == 0 || line[i] != line[i - 1]) { /* a new run: close the open one */
            if (i)
                close_run(runs - 1, na, run_v, run_a, run_j, v_junction, sd_max, sdd_max, rot, args, vals,
                          rotating);
            start[runs++] = i;
            for (int64_t j = 0; j < na; j++) {
                run_v[j] = rv[j];
                run_a[j] = ra[j];
                run_j[j] = rj[j];
            }
            jrow_max = jrow;
            v_junction = vv_prev; /* the planned speed of the sample before (the junction's) */
            sd_max = sd;
            sdd_max = sdd;
            rot = rotating_here;
        } else {
            for (int64_t j = 0; j < na; j++) {
                run_v[j] = np_max(run_v[j], rv[j]);
                run_a[j] = np_max(run_a[j], ra[j]);
                run_j[j] = np_max(run_j[j], rj[j]);
            }
            if (!isnan(jrow_max) && (jrow > jrow_max || isnan(jrow))) { /* the first maximum */
                jrow_max = jrow;
                v_junction = vv_prev;
            }
            sd_max = np_max(sd_max, sd);
            sdd_max = np_max(sdd_max, sdd);
            rot = rot || rotating_here;
        }
        /* this sample becomes the one before */
        for (int64_t j = 0; j < na; j++) {
            qp_row[j] = q[j];
            v_prev[j] = V[j];
        }
        t_prev = t[i];
        dt_prev = dt;
        sd_prev = sd;
        be_prev = block_end[i] && cart[i];
        vv_prev = v[i];
    }
    close_run(runs - 1, na, run_v, run_a, run_j, v_junction, sd_max, sdd_max, rot, args, vals, rotating);
    state[0] = 1.0;
    state[1] = t_prev;
    state[2] = dt_prev;
    state[3] = sd_prev;
    state[4] = be_prev ? 1.0 : 0.0;
    state[5] = vv_prev;
    for (int64_t j = 0; j < na; j++)
        state[6 + j] = qp_row[j];
    chunk[0] = chunk_v;
    chunk[1] = chunk_a;
    chunk[2] = chunk_j;
    return runs;
}
