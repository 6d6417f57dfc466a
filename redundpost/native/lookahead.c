/* The look-ahead passes of the trapezoid time law (redundpost/path/timelaw.py, _passes).
 *
 * Backward lim[j] = min(lim[j], pow(pow(lim[j + 1], 2) + reach2[j], 0.5)) for j = n-1..0, then
 * lim[0] = v_in and forward lim[j + 1] = min(lim[j + 1], pow(pow(lim[j], 2) + reach2[j], 0.5)).
 * pow, not x * x and sqrt: Python's ** calls the C library's pow, and the two differ in the last
 * bit for about 1 value in 1000; two and half are arguments so that the compiler cannot turn the
 * calls into x * x and sqrt. min keeps its first argument unless the second is smaller (NaN kept).
 */
#include "rp.h"

RP_EXPORT void rp_lookahead_passes(double *lim, const double *reach2, int64_t n, double v_in, double two,
                                   double half)
{
    for (int64_t j = n - 1; j >= 0; j--) {
        double x = pow(pow(lim[j + 1], two) + reach2[j], half);
        if (x < lim[j])
            lim[j] = x;
    }
    lim[0] = v_in;
    for (int64_t j = 0; j < n; j++) {
        double x = pow(pow(lim[j], two) + reach2[j], half);
        if (x < lim[j + 1])
            lim[j + 1] = x;
    }
}
