/* The rail's deadband strategy (redundpost/solver/rail.py). */
#include "rp.h"

/* out_i = clip(out_{i-1}, centre_i - half, centre_i + half), clipped to [lo, hi]; out_{-1} = last.
 * min/max as Python's (the first argument unless the second compares smaller / greater). */
RP_EXPORT void rp_rail_deadband(double last, const double *centre, int64_t n, double half, double lo, double hi,
                                double *out)
{
    double r = last;
    for (int64_t i = 0; i < n; i++) {
        double a = centre[i] - half, b = centre[i] + half;
        r = a > r ? a : r;
        r = b < r ? b : r;
        r = lo > r ? lo : r;
        r = hi < r ? hi : r;
        out[i] = r;
    }
}
