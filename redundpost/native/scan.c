/* The byte scanner of plain RS274 blocks (redundpost/inputs/rs274/scan.py states the contract:
 * which lines are plain, the state vector, the output rows, and why the values equal Python's
 * float() of the text and the interpreter's modal arithmetic bit for bit). */
#include "rp.h"

enum { X_, Y_, Z_, A_, B_, C_, F_, G_, N_WORDS };
enum { POSE = 0, MOTION = 6, FEED = 7, UNIT = 8, INCREMENTAL = 9, INVERSE = 10 };
enum { N_F = 14, N_I = 3 };

/* The word letters of a plain line, either case: 1 + the word's slot (X Y Z A B C F G), 0 none. */
static const unsigned char WORD[256] = {
    ['X'] = 1 + X_, ['x'] = 1 + X_, ['Y'] = 1 + Y_, ['y'] = 1 + Y_, ['Z'] = 1 + Z_, ['z'] = 1 + Z_,
    ['A'] = 1 + A_, ['a'] = 1 + A_, ['B'] = 1 + B_, ['b'] = 1 + B_, ['C'] = 1 + C_, ['c'] = 1 + C_,
    ['F'] = 1 + F_, ['f'] = 1 + F_, ['G'] = 1 + G_, ['g'] = 1 + G_,
};

/* 10^0 .. 10^22: every one an exact double. */
static const double POW10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

static int blank(unsigned char c) { return c == ' ' || c == '\t'; }
static int digit(unsigned char c) { return c >= '0' && c <= '9'; }

/* Digits at buf[*j..stop) appended to the mantissa *m (*sig counts its significant digits):
 * stops after the 16th significant digit or the (most + 1)-th digit; returns the digits read. */
static int64_t digit_run(const uint8_t *buf, int64_t *j, int64_t stop, int64_t *m, int64_t *sig, int64_t most)
{
    int64_t count = 0;
    while (*j < stop && digit(buf[*j])) {
        *m = *m * 10 + (buf[*j] - '0');
        if (*m != 0)
            (*sig)++;
        count++;
        (*j)++;
        if (*sig > 15 || count > most)
            break;
    }
    return count;
}

/* One word's number at buf[*i..stop): [blanks] [+-] digits[.digits] | .digits, at most 15
 * significant and 22 fraction digits; 0 where it is not such a number (then *i is undefined). */
static int number(const uint8_t *buf, int64_t *i, int64_t stop, double *value)
{
    int64_t j = *i;
    while (j < stop && blank(buf[j]))
        j++;
    int neg = 0;
    if (j < stop && (buf[j] == '+' || buf[j] == '-')) {
        neg = buf[j] == '-';
        j++;
    }
    int64_t m = 0, sig = 0, frac = 0;
    int64_t digits = digit_run(buf, &j, stop, &m, &sig, INT64_MAX);
    if (j < stop && buf[j] == '.' && sig <= 15) {
        j++;
        frac = digit_run(buf, &j, stop, &m, &sig, 22);
        digits += frac;
    }
    if (digits == 0 || sig > 15 || frac > 22)
        return 0;
    double v = (double)m / POW10[frac]; /* at most 15 digits: m < 10^15 < 2^53, exact; one rounding */
    *value = neg ? -v : v;
    *i = j;
    return 1;
}

/* Interpret plain lines of buf[pos..end) (whole lines; at[1] the number of the line at at[0])
 * into out_f (cap, N_F) / out_i (cap, N_I), until a line that is not plain, the end, or cap rows.
 * at = [pos, number] is set to the first line not consumed; returns the rows written; st (the
 * N_STATE state vector) is updated for the consumed lines only. */
RP_EXPORT int64_t rp_scan(const uint8_t *buf, int64_t *at, int64_t end, double *st, double *out_f,
                          int64_t *out_i, int64_t cap, int64_t max_line, double deg, double lim_xyz,
                          double lim_abc, double lim_num)
{
    int64_t pos = at[0], line = at[1], n = 0;
    double vals[N_WORDS];
    int64_t cols[N_WORDS];
    while (pos < end && n < cap) {
        int64_t nl = pos;
        while (nl < end && buf[nl] != '\n')
            nl++;
        if (nl - pos + (nl < end ? 1 : 0) > max_line)
            break;
        int64_t stop = nl;
        while (stop > pos && buf[stop - 1] == '\r')
            stop--;
        int64_t i = pos;
        while (i < stop && blank(buf[i]))
            i++;
        int64_t next = nl < end ? nl + 1 : nl;
        if (i == stop) { /* blank line */
            pos = next;
            line++;
            continue;
        }
        for (int k = 0; k < N_WORDS; k++)
            cols[k] = 0;
        int ok = 1;
        int64_t first_axis = 0;
        if ((buf[i] | 32) == 'n') { /* line number */
            i++;
            while (i < stop && blank(buf[i]))
                i++;
            int64_t d0 = i;
            while (i < stop && digit(buf[i]))
                i++;
            if (i == d0 || i - d0 > 15)
                ok = 0;
        }
        while (ok) {
            while (i < stop && blank(buf[i]))
                i++;
            if (i == stop)
                break;
            int k = WORD[buf[i]] - 1;
            if (k < 0 || cols[k] != 0) { /* not a plain word, or repeated (the interpreter's error) */
                ok = 0;
                break;
            }
            int64_t col = i - pos + 1;
            i++;
            double value;
            if (!number(buf, &i, stop, &value)) {
                ok = 0;
                break;
            }
            double lim = k < 3 ? lim_xyz : k < 6 ? lim_abc : lim_num;
            if (!(fabs(value) <= lim)) {
                ok = 0;
                break;
            }
            vals[k] = value;
            cols[k] = col;
            if (k < 6 && first_axis == 0)
                first_axis = col;
        }
        if (!ok)
            break;
        double motion = st[MOTION];
        if (cols[G_] != 0) {
            if (vals[G_] == 0.0)
                motion = 0.0;
            else if (vals[G_] == 1.0)
                motion = 1.0;
            else
                break;
        }
        double feed = st[FEED];
        if (cols[F_] != 0) {
            if (vals[F_] < 0)
                break;
            if (st[INVERSE] == 0.0)
                feed = vals[F_];
        }
        if (first_axis == 0) { /* modal words only */
            st[MOTION] = motion;
            st[FEED] = feed;
            pos = next;
            line++;
            continue;
        }
        if (motion != 0.0 && motion != 1.0)
            break;
        double seg_feed = NAN, seg_dur = NAN;
        if (motion == 1.0) {
            if (st[INVERSE] != 0.0) {
                if (cols[F_] == 0 || !(vals[F_] > 0))
                    break;
                seg_dur = 60.0 / vals[F_];
            } else {
                if (!(feed > 0))
                    break;
                seg_feed = feed * st[UNIT] / 60.0;
            }
        }
        double *row = out_f + n * N_F;
        for (int a = 0; a < 6; a++) {
            double current = st[POSE + a], v = current;
            if (cols[a] != 0) {
                v = vals[a] * (a < 3 ? st[UNIT] : deg);
                if (st[INCREMENTAL] != 0.0)
                    v += current;
            }
            row[a] = current;
            row[6 + a] = v;
        }
        for (int a = 0; a < 6; a++)
            st[POSE + a] = row[6 + a];
        st[MOTION] = motion;
        st[FEED] = feed;
        row[12] = seg_feed;
        row[13] = seg_dur;
        int64_t *irow = out_i + n * N_I;
        irow[0] = (int64_t)motion;
        irow[1] = line;
        irow[2] = cols[G_] != 0 ? cols[G_] : first_axis;
        n++;
        pos = next;
        line++;
    }
    at[0] = pos;
    at[1] = line;
    return n;
}
