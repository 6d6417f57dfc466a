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

/* Compiler-specific spellings, in this one place. GCC and clang (Linux, macOS) get their attributes;
 * MSVC its own; any other C11 compiler, and a build with RP_ISO_C defined (tests/unit/core/test_native.py
 * compiles every kernel that way, with -pedantic-errors, to keep them ISO C), none: the same
 * operations, only the hints differ, so the bits do not. */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(RP_ISO_C)
#define RP_GNU 1
#define RP_EXPORT __attribute__((visibility("default")))
#define RP_ALWAYS_INLINE static inline __attribute__((always_inline))
#define RP_NOINLINE __attribute__((noinline))
#elif defined(_MSC_VER) && !defined(RP_ISO_C)
#define RP_GNU 0
#define RP_EXPORT __declspec(dllexport)
#define RP_ALWAYS_INLINE static __forceinline
#define RP_NOINLINE __declspec(noinline)
#else
#define RP_GNU 0
#define RP_EXPORT
#define RP_ALWAYS_INLINE static inline
#define RP_NOINLINE
#endif

/* The most joints a machine may have (redundpost.machine.model.MAX_JOINTS, checked when a machine is
 * loaded): every per-joint work array of a kernel has this fixed size, on the stack, so no kernel
 * needs a variable-length array (C11 makes them optional; MSVC has none). */
#define RP_MAX_JOINTS 64

/* The speed (>= 0) from which a constant deceleration acc, applied per step of dt, stops within the
 * distance g >= 0: the largest v with v dt + (v - acc dt) dt + ... <= g, i.e. the discrete braking
 * curve v = acc dt (sqrt(1/4 + 2 g / (acc dt^2)) - 1/2) (sqrt(2 acc g) for long distances). For
 * g < 0 (beyond the mark) the speed towards it, negated. Exact at the curve's own steps; a speed
 * that meets it between them brakes up to about 6 % harder for that step. */
static inline double rp_braking_speed(double g, double acc, double dt)
{
    double u = acc * dt;
    double v = u * (sqrt(0.25 + 2.0 * fabs(g) / (u * dt)) - 0.5);
    return g < 0.0 ? -v : v;
}

#endif
