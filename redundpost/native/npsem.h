/* numpy's semantics for the scalar helpers the ported numpy code used (so the C gives its bits):
 * np.minimum / np.maximum propagate a NaN of either side (here: of the first argument, or the
 * comparison fails and the second is returned, which is NaN when it is the NaN one); np.nan_to_num
 * maps NaN to 0 and +-inf to +-DBL_MAX; np.clip keeps a NaN. */
#ifndef RP_NPSEM_H
#define RP_NPSEM_H

#include <float.h>
#include <math.h>

static inline double np_min(double a, double b)
{
    return (a <= b || isnan(a)) ? a : b;
}

static inline double np_max(double a, double b)
{
    return (a >= b || isnan(a)) ? a : b;
}

static inline double nan_to_num(double x)
{
    if (isnan(x))
        return 0.0;
    if (isinf(x))
        return x > 0 ? DBL_MAX : -DBL_MAX;
    return x;
}

static inline double np_clip(double x, double lo, double hi) /* np.clip: NaN kept, else max then min */
{
    if (isnan(x))
        return x;
    x = x > lo ? x : lo;
    return isnan(x) ? x : (x < hi ? x : hi);
}

#endif
