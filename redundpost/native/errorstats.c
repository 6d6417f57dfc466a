/* Per-axis error statistics of a CLIK run for tune (redundpost/jobs/robustness.py, error_stats). */
#include "rp.h"

/* e (n, 6) row-major: S_j = sum_i |e_ij| in sample order (the order numpy's sum over axis 0
 * adds in) and M_j = max_i |e_ij| (a NaN wins, as in np.max); n >= 1. */
RP_EXPORT void rp_error_stats(const double *e, int64_t n, double *sum, double *max)
{
    for (int j = 0; j < 6; j++) {
        sum[j] = fabs(e[j]);
        max[j] = fabs(e[j]);
    }
    for (int64_t i = 1; i < n; i++) {
        const double *row = e + 6 * i;
        for (int j = 0; j < 6; j++) {
            double a = fabs(row[j]);
            sum[j] = sum[j] + a;
            if (!(max[j] >= a || isnan(max[j])))
                max[j] = a;
        }
    }
}
