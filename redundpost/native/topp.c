/* The TOPP-RA passes of redundpost/path/topp.py (parameterize): the backward pass of the
 * controllable sets and the greedy forward pass, the Python loops (_backward_python,
 * _forward_python) operation for operation, so the results are the same bits.
 *
 * Per grid point i (0..n) and row k (m rows, row-major (n + 1, m)): u's bounds as lines in x,
 * u >= L0 + L1 x (L0 = -inf: no bound) and u <= H0 + H1 x (H0 = +inf: none); X the speed bound
 * (x <= X); D (n) the steps. min and max keep their first argument unless the other is smaller
 * (larger), as Python's do.
 */
#include "rp.h"

/* K_i = [klo_i, khi_i] from K_n = [x_end, x_end] (x_end already within X_n); returns -1, or the
 * grid point whose set is empty. */
RP_EXPORT int64_t rp_topp_backward(const double *D, const double *X, const double *L0, const double *L1,
                                   const double *H0, const double *H1, int64_t n, int64_t m, double x_end,
                                   double *klo, double *khi)
{
    klo[n] = x_end;
    khi[n] = x_end;
    for (int64_t i = n - 1; i >= 0; i--) {
        double lo_next = klo[i + 1], hi_next = khi[i + 1], d2 = 2.0 * D[i];
        double xl = 0.0, xh = X[i];
        const double *l0 = L0 + i * m, *l1 = L1 + i * m, *h0 = H0 + i * m, *h1 = H1 + i * m;
        for (int64_t k = 0; k < m; k++) {
            if (l0[k] == -INFINITY)
                continue;
            double A = 1.0 + d2 * l1[k], B = hi_next - d2 * l0[k];
            if (A > 0.0) {
                double r = B / A;
                if (r < xh)
                    xh = r;
            } else if (A < 0.0) {
                double r = B / A;
                if (r > xl)
                    xl = r;
            } else if (B < 0.0) {
                xh = -1.0;
            }
        }
        for (int64_t k = 0; k < m; k++) {
            if (h0[k] == INFINITY)
                continue;
            double A = 1.0 + d2 * h1[k], B = lo_next - d2 * h0[k];
            if (A > 0.0) {
                double r = B / A;
                if (r > xl)
                    xl = r;
            } else if (A < 0.0) {
                double r = B / A;
                if (r < xh)
                    xh = r;
            } else if (B > 0.0) {
                xh = -1.0;
            }
        }
        if (xh < xl)
            return i;
        klo[i] = xl;
        khi[i] = xh;
    }
    return -1;
}

/* x[1..n] from x[0] (within K_0): the largest admissible u that stays controllable. */
RP_EXPORT void rp_topp_forward(const double *D, const double *L0, const double *L1, const double *H0,
                               const double *H1, int64_t n, int64_t m, const double *klo, const double *khi,
                               double *x)
{
    double xi = x[0];
    for (int64_t i = 0; i < n; i++) {
        double d2 = 2.0 * D[i];
        const double *l0 = L0 + i * m, *l1 = L1 + i * m, *h0 = H0 + i * m, *h1 = H1 + i * m;
        double H = INFINITY, L = -INFINITY;
        for (int64_t k = 0; k < m; k++) {
            double v = h0[k] + h1[k] * xi;
            if (k == 0 || v < H)
                H = v;
        }
        for (int64_t k = 0; k < m; k++) {
            double v = l0[k] + l1[k] * xi;
            if (k == 0 || v > L)
                L = v;
        }
        double w = (khi[i + 1] - xi) / d2, u = H;
        if (w < u)
            u = w;
        double z = (klo[i + 1] - xi) / d2;
        if (L > u)
            u = L;
        if (z > u)
            u = z;
        double xn = xi + d2 * u;
        if (klo[i + 1] > xn)
            xn = klo[i + 1];
        if (0.0 > xn)
            xn = 0.0;
        if (khi[i + 1] < xn)
            xn = khi[i + 1];
        x[i + 1] = xn;
        xi = xn;
    }
}

/* u's bounds as lines in x per grid point i and row k (a, b, c row-major (n + 1, m)): a row with
 * |a| > a_zero gives u >= L0 + L1 x and u <= H0 + H1 x from -c <= a u + b x <= c; one with
 * |a| <= a_zero none (L0 = -inf, H0 = +inf, L1 = H1 = 0) and, with b != 0, x <= c / |b|, the least
 * of which per grid point is xcap (+inf: none; NaN propagates, as numpy's min does). */
RP_EXPORT void rp_topp_bounds(const double *a, const double *b, const double *c, int64_t n1, int64_t m,
                              double a_zero, double *L0, double *L1, double *H0, double *H1, double *xcap)
{
    for (int64_t i = 0; i < n1; i++) {
        double xc = INFINITY;
        for (int64_t k = 0; k < m; k++) {
            int64_t j = i * m + k;
            double ak = a[j], bk = b[j], ck = c[j];
            if (fabs(ak) > a_zero) {
                double p0 = (-ck) / ak, q0 = ck / ak, s1 = (-bk) / ak;
                L0[j] = ak > 0.0 ? p0 : q0;
                H0[j] = ak > 0.0 ? q0 : p0;
                L1[j] = s1;
                H1[j] = s1;
            } else {
                L0[j] = -INFINITY;
                H0[j] = INFINITY;
                L1[j] = 0.0;
                H1[j] = 0.0;
                if (bk != 0.0) {
                    double v = ck / fabs(bk);
                    if (isnan(v) || v < xc)
                        xc = v;
                }
            }
        }
        xcap[i] = xc;
    }
}

/* Per grid point the largest x >= 0 with L(x) <= H(x) (the maximum velocity curve of the rows):
 * the least over the row pairs (k, l) with H1_l - L1_k < 0 of (H0_l - L0_k) / (L1_k - H1_l),
 * pairs whose H0_l - L0_k is not finite bounding nothing. */
RP_EXPORT void rp_topp_static_xmax(const double *L0, const double *L1, const double *H0, const double *H1,
                                   int64_t n1, int64_t m, double *out)
{
    for (int64_t i = 0; i < n1; i++) {
        const double *l0 = L0 + i * m, *l1 = L1 + i * m, *h0 = H0 + i * m, *h1 = H1 + i * m;
        double best = INFINITY;
        for (int64_t k = 0; k < m; k++) {
            for (int64_t l = 0; l < m; l++) {
                double d0 = h0[l] - l0[k], d1 = h1[l] - l1[k];
                if (!(d1 < 0.0) || isnan(d0) || isinf(d0))
                    continue;
                double lim = d0 / (-d1);
                if (lim < best)
                    best = lim;
            }
        }
        out[i] = best >= 0.0 ? best : 0.0; /* numpy's maximum(best, 0): a -0.0 stays */
    }
}

/* Per step i (k steps) the largest |dH/dsigma| of the cubic Hermite from p0 to p1 ((k, 3)) with
 * tangents m0, m1 ((k, 3)) over a step of D (redundpost/timeoptimal.py, hermite_speed), at the
 * step's points whose coefficients of d = p1 - p0, D m0 and D m1 in H'(lam) are c0, c1, c2
 * (points each): per point the squared norm summed over the axes in order, the largest (NaN
 * propagates, as numpy's max does), its root over D (0 where D is not above 0). */
RP_EXPORT void rp_hermite_speed(const double *p0, const double *p1, const double *m0, const double *m1,
                                const double *D, int64_t k, const double *c0, const double *c1, const double *c2,
                                int64_t points, double *out)
{
    for (int64_t i = 0; i < k; i++) {
        double d[3], a0[3], a1[3];
        for (int ax = 0; ax < 3; ax++) {
            d[ax] = p1[3 * i + ax] - p0[3 * i + ax];
            a0[ax] = D[i] * m0[3 * i + ax];
            a1[ax] = D[i] * m1[3 * i + ax];
        }
        double top = -INFINITY;
        int nan = 0;
        for (int64_t p = 0; p < points; p++) {
            double h = c0[p] * d[0] + c1[p] * a0[0];
            h = h + c2[p] * a1[0];
            double sq = h * h;
            h = c0[p] * d[1] + c1[p] * a0[1];
            h = h + c2[p] * a1[1];
            sq = sq + h * h;
            h = c0[p] * d[2] + c1[p] * a0[2];
            h = h + c2[p] * a1[2];
            sq = sq + h * h;
            if (isnan(sq))
                nan = 1;
            else if (sq > top)
                top = sq;
        }
        double r = nan ? NAN : sqrt(top);
        out[i] = D[i] > 0.0 ? r / D[i] : 0.0;
    }
}
