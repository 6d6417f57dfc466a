/* The line formatter of the block writers (redundpost/dialects/lines.py states the contract and
 * proves the digits: Python's f"{x:.{d}f}" where they are certain, the row left to Python where
 * they are not). Op codes as in lines.py: LIT, FIXED, FEED, INT. */
#include "rp.h"

/* n bytes, n small (a literal, a number's digits): a byte loop (gcc keeps it inline), where the
 * calls of memcpy took a quarter of the formatter's time (perf). */
static inline void copy(uint8_t *dst, const char *src, int64_t n)
{
    for (int64_t t = 0; t < n; t++)
        dst[t] = (uint8_t)src[t];
}

enum { LIT = 0, FIXED = 1, FEED = 2, INT = 3 };

/* 10^0 .. 10^22: every one an exact double. */
static const double POW10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

static const double TWO52 = 4503599627370496.0;

/* "00" "01" .. "99": two digits per division (half the dependent divisions of one at a time). */
static const char DIGITS2[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

/* u / 10^d written exactly at out[pos]: the digits of u, a point before the last d of them (none
 * for d = 0), at least one digit before it (zeros where u has d digits or fewer); returns the end. */
static int64_t point_digits(uint64_t u, int64_t d, uint8_t *out, int64_t pos)
{
    char tmp[20]; /* 2^64 has 20 digits */
    int j = 20;
    while (u >= 100) {
        uint64_t q = u / 100;
        unsigned r = (unsigned)(u - q * 100);
        tmp[--j] = DIGITS2[2 * r + 1];
        tmp[--j] = DIGITS2[2 * r];
        u = q;
    }
    if (u >= 10) {
        tmp[--j] = DIGITS2[2 * u + 1];
        tmp[--j] = DIGITS2[2 * u];
    } else {
        tmp[--j] = (char)('0' + u);
    }
    int64_t n = 20 - j; /* digits of u */
    if (d == 0) {
        copy(out + pos, tmp + j, n);
        return pos + n;
    }
    if (n > d) { /* digits before the point */
        copy(out + pos, tmp + j, n - d);
        pos += n - d;
        out[pos++] = '.';
        copy(out + pos, tmp + j + (n - d), d);
        return pos + d;
    }
    out[pos++] = '0';
    out[pos++] = '.';
    for (int64_t t = 0; t < d - n; t++)
        out[pos + t] = '0';
    pos += d - n;
    copy(out + pos, tmp + j, n);
    return pos + n;
}

/* f"{x:.{d}f}" at out[pos] (0 <= d <= 22); the end, or -1 where the digits are not certain. */
static int64_t fixed(double x, int64_t d, uint8_t *out, int64_t pos)
{
    if (!isfinite(x))
        return -1;
    double y = x * POW10[d];
    double ay = fabs(y);
    if (!(ay < TWO52))
        return -1;
    double k = (ay + TWO52) - TWO52; /* rint(|y|), ties to even (0 <= |y| < 2^52) */
    if (0.5 - fabs(ay - k) <= ay * 2.220446049250313e-16) /* 2^-52: a tie within reach */
        return -1;
    if (signbit(x))
        out[pos++] = '-';
    return point_digits((uint64_t)k, d, out, pos);
}

/* feed_word's decimals for f, or -1 where Python decides (f within 1e-9 of a power of ten, f <= 0,
 * not finite). */
static int64_t feed_decimals(double f)
{
    if (!(f > 0.0 && isfinite(f)))
        return -1;
    if (f >= 1000.0)
        return 4;
    /* e = floor(log10 f) away from the powers of ten, by comparison (the check below refuses f
     * within 1e-9 of 10^e or 10^(e+1), where this e and log10's could differ) */
    int64_t e;
    if (f >= 1.0) {
        e = f >= 100.0 ? 2 : f >= 10.0 ? 1 : 0;
    } else {
        e = -1;
        while (e > -23 && f < 1.0 / POW10[-e])
            e--;
    }
    double lo, hi;
    if (e >= 0) {
        lo = POW10[e];
        hi = POW10[e + 1];
    } else {
        lo = 1.0 / POW10[-e < 22 ? -e : 22];
        hi = 1.0 / POW10[-e - 1 < 22 ? -e - 1 : 22];
    }
    if (!(lo * (1.0 + 1e-9) <= f && f <= hi * (1.0 - 1e-9)))
        return -1;
    return 7 - e < 12 ? 7 - e : 12;
}

/* Every row's line into out (room for the lines.py bound per row): rows of values (n_rows,
 * n_values) and ints (n_rows, n_ints), the template ops (n_ops, 3) = (code, a, b) with literal
 * bytes lits. ends[i] the end of row i in out, -1 for a row left to Python (written as nothing).
 * The caller checks every column an op names exists and every FIXED b is in 0..22. */
RP_EXPORT void rp_render_rows(const int64_t *ops, int64_t n_ops, const uint8_t *lits, const double *values,
                              int64_t n_values, const int64_t *ints, int64_t n_ints, int64_t n_rows,
                              uint8_t *out, int64_t *ends)
{
    int64_t pos = 0;
    for (int64_t i = 0; i < n_rows; i++) {
        const double *v = values + i * n_values;
        const int64_t *w = ints + i * n_ints;
        int64_t start = pos;
        for (int64_t o = 0; o < n_ops && pos >= 0; o++) {
            int64_t kind = ops[3 * o], a = ops[3 * o + 1], b = ops[3 * o + 2];
            if (kind == LIT) {
                copy(out + pos, (const char *)lits + a, b);
                pos += b;
            } else if (kind == INT) {
                int64_t x = w[a];
                if (b == 0) {
                    uint64_t u = (uint64_t)x;
                    if (x < 0) {
                        out[pos++] = '-';
                        u = (uint64_t)0 - u; /* |x|, also for INT64_MIN */
                    }
                    pos = point_digits(u, 0, out, pos);
                } else if (x < 0) {
                    pos = -1; /* Python's floor division and modulo: left to Python */
                } else {
                    pos = point_digits((uint64_t)x, b, out, pos);
                }
            } else {
                double x = v[a];
                int64_t d = kind == FIXED ? b : feed_decimals(x);
                pos = d < 0 ? -1 : fixed(x, d, out, pos);
            }
        }
        if (pos < 0) {
            pos = start;
            ends[i] = -1;
        } else {
            ends[i] = pos;
        }
    }
}
