/* numpy's searchsorted on a sorted array, galloping forward from a hint (pathdist.c's segment
 * windows on int64 lines, verifycheck.c's plan samples on double times): one body for both types.
 *
 * RP_GALLOP_SEARCH(name, T) defines name(v, n, x, right, hint, hint_x): the first k with v[k] >= x
 * (right: v[k] > x), i.e. the number of v < x (right: <= x). *hint is the answer already known for
 * the key *hint_x <= x (0 and the type's least value: none), from which the search gallops forward,
 * so keys that mostly increase cost O(1) each; both are updated to this call's key and answer.
 */
#ifndef RP_GALLOP_H
#define RP_GALLOP_H

#include <stdint.h>

#define RP_GALLOP_SEARCH(name, T)                                                                     \
    static int64_t name(const T *v, int64_t n, T x, int right, int64_t *hint, T *hint_x)              \
    {                                                                                                 \
        int64_t a = x >= *hint_x ? *hint : 0, b = a, step = 1;                                        \
        while (b < n && (right ? v[b] <= x : v[b] < x)) { /* holds below a, fails at b (or b == n) */ \
            a = b + 1;                                                                                \
            b = a + step;                                                                             \
            step <<= 1;                                                                               \
        }                                                                                             \
        if (b > n)                                                                                    \
            b = n;                                                                                    \
        while (a < b) {                                                                               \
            int64_t mid = a + (b - a) / 2;                                                            \
            if (right ? v[mid] <= x : v[mid] < x)                                                     \
                a = mid + 1;                                                                          \
            else                                                                                      \
                b = mid;                                                                              \
        }                                                                                             \
        *hint = a;                                                                                    \
        *hint_x = x;                                                                                  \
        return a;                                                                                     \
    }

#endif
