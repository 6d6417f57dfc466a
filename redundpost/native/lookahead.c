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

/* scurve.reach: the largest speed w >= u a jerk-limited transition from u reaches within S (a: the
 * acceleration, j: the jerk limit), the Python function operation for operation (Python's ** is the
 * C library's pow, so pow with the exponents as arguments: two, three, third = 2, 3, 1/3). */
static double reach(double u, double S, double a, double j, double two, double three, double third)
{
    if (!(S > 0))
        return u;
    double d_star = (2.0 * u + a * a / j) * a / j; /* distance of the change by a^2 / j */
    if (S <= d_star) {
        double p = 2.0 * u, q = -S * sqrt(j);
        double disc = sqrt(0.25 * q * q + pow(p, three) / 27.0);
        double y1 = -0.5 * q + disc, y2 = -0.5 * q - disc;
        double x = copysign(pow(fabs(y1), third), y1) + copysign(pow(fabs(y2), third), y2);
        for (int k = 0; k < 3; k++) { /* Newton on x^3 + p x + q */
            double df = 3.0 * x * x + p;
            if (df > 0)
                x -= (pow(x, three) + p * x + q) / df;
        }
        double m = 0.0 > x ? 0.0 : x; /* Python's max(x, 0.0) */
        return u + pow(m, two);
    }
    double B = 2.0 * u + a * a / j;
    double C = 2.0 * u * a * a / j - 2.0 * S * a;
    return u + (-2.0 * C) / (B + sqrt(B * B - 4.0 * C));
}

/* The S-curve look-ahead (timelaw._plan with path_jerk): backward, where lim[j] > lim[j + 1],
 * lim[j] = min(lim[j], reach(lim[j + 1], S[j], acc[j], jerk[j])); then lim[0] = v_in and forward,
 * where lim[j + 1] > lim[j], lim[j + 1] = min(lim[j + 1], reach(lim[j], ...)); lim (n + 1). */
RP_EXPORT void rp_scurve_passes(double *lim, const double *S, const double *acc, const double *jerk, int64_t n,
                                double v_in, double two, double three, double third)
{
    for (int64_t j = n - 1; j >= 0; j--) {
        if (lim[j] > lim[j + 1]) {
            double x = reach(lim[j + 1], S[j], acc[j], jerk[j], two, three, third);
            if (x < lim[j])
                lim[j] = x;
        }
    }
    lim[0] = v_in;
    for (int64_t j = 0; j < n; j++) {
        if (lim[j + 1] > lim[j]) {
            double x = reach(lim[j], S[j], acc[j], jerk[j], two, three, third);
            if (x < lim[j + 1])
                lim[j + 1] = x;
        }
    }
}
