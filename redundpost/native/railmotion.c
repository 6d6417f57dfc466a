/* The rail's reversal count (redundpost/quality/railmotion.py). */
#include "rp.h"

/* Count direction changes of r[0..n); state = [extreme, direction (-1, 0, 1)], updated in place. */
RP_EXPORT int64_t rp_rail_reversals(const double *r, int64_t n, double *state, double hysteresis)
{
    double ext = state[0], d = state[1];
    int64_t count = 0;
    for (int64_t i = 0; i < n; i++) {
        double x = r[i];
        if (d >= 0.0 && x < ext - hysteresis) {
            if (d > 0.0)
                count++;
            d = -1.0;
            ext = x;
        } else if (d <= 0.0 && x > ext + hysteresis) {
            if (d < 0.0)
                count++;
            d = 1.0;
            ext = x;
        } else if ((d > 0.0 && x > ext) || (d < 0.0 && x < ext)) {
            ext = x; /* further the same way: the extreme moves on */
        }
    }
    state[0] = ext;
    state[1] = d;
    return count;
}
