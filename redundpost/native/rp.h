/* Shared declarations of redundpost's compiled kernels (see redundpost/native.py).
 *
 * Conventions: every array is C-contiguous float64 (double) or int64 (long long), passed as a
 * pointer with its sizes as separate arguments; row-major; nothing is allocated on the heap by a
 * kernel unless its comment says so; no kernel keeps a pointer after it returns; no global state
 * (so calls from several threads at once are safe: ctypes releases the GIL around every call).
 */
#ifndef RP_H
#define RP_H

#include <stdint.h>
#include <math.h>

#define RP_EXPORT __attribute__((visibility("default")))

#endif
