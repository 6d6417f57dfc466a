/* Motion lines of redundpost's own joint programs, bytes -> columns (redundpost/dialects/fastread.py).
 *
 * Only the exact form the emitters write is taken (anything else stops the scan at the start of
 * that line, and the dialect's own reader reads it, errors and all):
 *
 *   style 0, rs274-named:  N<digits> G0|G1 { " " NAME "=" NUMBER } [" F" NUMBER] ["\r"] "\n"
 *   style 1, linuxcnc:     G0|G1 { " " LETTER NUMBER } [" F" NUMBER] ["\r"] "\n"
 *
 * with the machine's axis names in output order, each once; F on every G1 and on no G0, F > 0;
 * NUMBER [+-] digits [. digits] or [+-] . digits (F unsigned), at most 15 significant digits and
 * 22 fraction digits: then the mantissa m < 10^15 < 2^53 and 10^k are exact doubles and m / 10^k
 * is the correctly rounded value of the text, equal to Python's float() of it (Clinger's fast
 * path); the block time is 60 / F as in Python. N at most 18 digits.
 */
#include "rp.h"

static const double POW10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* A number at *p (< end); 0 if not one the fast path takes. The digits go into m as one run
 * (the fraction's start remembered); only a number of more than 15 digits counts its significant
 * ones (leading zeros do not count), so the usual short one costs one test per digit. */
static int number(const uint8_t **p, const uint8_t *end, int allow_sign, double *out)
{
    const uint8_t *s = *p;
    int neg = 0;
    if (allow_sign && s < end && (*s == '+' || *s == '-')) {
        neg = *s == '-';
        s++;
    }
    const uint8_t *first = s;
    uint64_t m = 0;
    while (s < end && (unsigned)(*s - '0') < 10u)
        m = m * 10 + (uint64_t)(*s++ - '0');
    int int_digits = (int)(s - first), frac = 0;
    if (s < end && *s == '.') {
        const uint8_t *f = ++s;
        while (s < end && (unsigned)(*s - '0') < 10u)
            m = m * 10 + (uint64_t)(*s++ - '0');
        frac = (int)(s - f);
    }
    int digits = int_digits + frac;
    if (!digits || frac > 22)
        return 0;
    if (digits > 15) { /* count the significant digits: at most 15, else m may not be exact */
        const uint8_t *d = first;
        int lead = 0;
        for (; d < s && (*d == '0' || *d == '.'); d++)
            lead += *d == '0';
        if (digits - lead > 15)
            return 0;
    }
    double v = (double)(int64_t)m / POW10[frac];
    *out = neg ? -v : v;
    *p = s;
    return 1;
}

/* Lines of buf[pos..end) (end: after a line end) into the columns, until a line not in the fast
 * form, the end, or cap rows. io = [pos, rows] on return: the start of the first line not taken
 * and the rows written. names: the axis names concatenated, name_len[i] each one's length.
 * Rows: number (the N value; style 1: 0), rapid (1 for G0), values (cap, nax), time_s (NaN for G0). */
RP_EXPORT void rp_read_joint_lines(const uint8_t *buf, int64_t pos, int64_t end, int64_t style,
                                   const uint8_t *names, const int64_t *name_len, int64_t nax, int64_t cap,
                                   int64_t *io, int64_t *num_out, int64_t *rapid_out, double *values_out,
                                   double *time_out)
{
    int64_t rows = 0;
    const uint8_t *stop = buf + end;
    while (pos < end && rows < cap) {
        const uint8_t *s = buf + pos, *e = stop; /* the line is parsed up to its end, found at its end */
        int64_t n = 0;
        if (style == 0) {
            if (s >= e || *s != 'N')
                break;
            s++;
            int nd = 0;
            while (s < e && *s >= '0' && *s <= '9' && nd <= 18) {
                n = n * 10 + (*s - '0');
                s++;
                nd++;
            }
            if (!nd || nd > 18 || s >= e || *s != ' ')
                break;
            s++;
        }
        if (e - s < 2 || s[0] != 'G' || (s[1] != '0' && s[1] != '1'))
            break;
        int rapid = s[1] == '0';
        s += 2;
        double *v = values_out + rows * nax;
        const uint8_t *name = names;
        int ok = 1;
        for (int64_t k = 0; k < nax && ok; k++) {
            int64_t len = name_len[k];
            if (e - s < len + 2 || *s != ' ') {
                ok = 0;
                break;
            }
            s++;
            for (int64_t c = 0; c < len; c++)
                if (s[c] != name[c])
                    ok = 0;
            if (!ok)
                break;
            s += len;
            if (style == 0) {
                if (*s != '=') {
                    ok = 0;
                    break;
                }
                s++;
            }
            ok = number(&s, e, 1, v + k);
            name += len;
        }
        if (!ok)
            break;
        double t = NAN;
        if (!rapid) {
            double f;
            if (e - s < 3 || s[0] != ' ' || s[1] != 'F')
                break;
            s += 2;
            if (!number(&s, e, 0, &f) || !(f > 0.0))
                break;
            t = 60.0 / f;
        }
        if (s < e && *s == '\r')
            s++;
        if (s >= e || *s != '\n')
            break; /* more on the line, or its end not in the buffer */
        num_out[rows] = n;
        rapid_out[rows] = rapid;
        time_out[rows] = t;
        rows++;
        pos = (s - buf) + 1;
    }
    io[0] = pos;
    io[1] = rows;
}
