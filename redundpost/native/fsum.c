/* The correctly rounded sum of an array's finite entries (verify's program time, redundpost/quality/verify.py).
 *
 * Shewchuk's exact summation with non-overlapping partials and the final half-even correction,
 * the algorithm of Python's math.fsum: the correctly rounded sum is unique, so this gives
 * math.fsum's result bit for bit on any finite input whose partial sums do not overflow (what the
 * tests compare, including cancellations and mixed magnitudes). Entries that are not finite are
 * left out (verify's NaN block times: the start rapid has none); an overflowing sum returns inf.
 */
#include "rp.h"

#define RP_FSUM_PARTIALS 128 /* non-overlapping partials of finite doubles: at most ~40 */

RP_EXPORT double rp_fsum_finite(const double *x, int64_t n)
{
    double p[RP_FSUM_PARTIALS];
    int m = 0;
    for (int64_t k = 0; k < n; k++) {
        double v = x[k];
        if (!isfinite(v))
            continue;
        int i = 0;
        for (int j = 0; j < m; j++) {
            double y = p[j];
            if (fabs(v) < fabs(y)) {
                double t = v;
                v = y;
                y = t;
            }
            double hi = v + y;
            double lo = y - (hi - v);
            if (lo != 0.0)
                p[i++] = lo;
            v = hi;
        }
        m = i;
        if (v != 0.0) {
            if (!isfinite(v))
                return v; /* the partial sums overflowed */
            if (m == RP_FSUM_PARTIALS)
                return NAN; /* cannot happen with finite doubles; never a wrong number */
            p[m++] = v;
        }
    }
    double hi = 0.0;
    if (m > 0) {
        double lo = 0.0;
        hi = p[--m];
        while (m > 0) { /* sum from the top until the result is inexact */
            double v = hi, y = p[--m];
            hi = v + y;
            lo = y - (hi - v);
            if (lo != 0.0)
                break;
        }
        /* half-even rounding across the partials: the rest has the sign of lo, so round away */
        if (m > 0 && ((lo < 0.0 && p[m - 1] < 0.0) || (lo > 0.0 && p[m - 1] > 0.0))) {
            double y = lo * 2.0, v = hi + y;
            if (y == v - hi)
                hi = v;
        }
    }
    return hi;
}
