/* The lane-parallel TCP poses of chain_lanes.h, instantiated for 2 lanes (rp_lanes2_program_poses:
 * SSE2 / NEON, every machine; one lane twice where the compiler has no vector types) and, on
 * x86-64, 4 lanes (rp_lanes4_program_poses, compiled for AVX2 and called only where rp_lanes4()
 * says the CPU has it). All give the same bits. */
#ifndef RP_CHAIN_LANES_ALL_H
#define RP_CHAIN_LANES_ALL_H

#include "chain.h"

#if RP_GNU
typedef double rp_v2 __attribute__((vector_size(16)));
#define RP_LANES 2
#define RP_LT rp_v2
#define RP_LN(name) rp_lanes2_##name
#define RP_LATTR
#define RP_LPACK(a, i) ((rp_v2){a[0][i], a[1][i]})
#define RP_LGET(v, l) ((v)[l])
#include "chain_lanes.h"
#undef RP_LANES
#undef RP_LT
#undef RP_LN
#undef RP_LATTR
#undef RP_LPACK
#undef RP_LGET
#else
/* Without the compilers' vector types: one lane, a double, and the two lanes one after the other
 * (each lane's operations are the same IEEE operations, so the same bits). */
#define RP_LANES 1
#define RP_LT double
#define RP_LN(name) rp_lanes1_##name
#define RP_LATTR
#define RP_LPACK(a, i) (a[0][i])
#define RP_LGET(v, l) (v)
#include "chain_lanes.h"
#undef RP_LANES
#undef RP_LT
#undef RP_LN
#undef RP_LATTR
#undef RP_LPACK
#undef RP_LGET
static inline void rp_lanes2_program_poses(const double *K, int64_t nj, const double *const *q, const double *Rpw,
                                           const double *tpw, double *const *P, double *const *R)
{
    rp_lanes1_program_poses(K, nj, q, Rpw, tpw, P, R);
    rp_lanes1_program_poses(K, nj, q + 1, Rpw, tpw, P + 1, R + 1);
}
#endif

#if RP_GNU && defined(__x86_64__)
typedef double rp_v4 __attribute__((vector_size(32)));
#define RP_LANES 4
#define RP_LT rp_v4
#define RP_LN(name) rp_lanes4_##name
#define RP_LATTR __attribute__((target("avx2")))
#define RP_LPACK(a, i) ((rp_v4){a[0][i], a[1][i], a[2][i], a[3][i]})
#define RP_LGET(v, l) ((v)[l])
#include "chain_lanes.h"
#undef RP_LANES
#undef RP_LT
#undef RP_LN
#undef RP_LATTR
#undef RP_LPACK
#undef RP_LGET

/* Whether this CPU runs the 4-lane (AVX2) code: its cpuid, read by the compiler's runtime. */
static inline int rp_lanes4(void)
{
    return __builtin_cpu_supports("avx2");
}
#else
static inline int rp_lanes4(void)
{
    return 0;
}
static inline void rp_lanes4_program_poses(const double *K, int64_t nj, const double *const *q, const double *Rpw,
                                           const double *tpw, double *const *P, double *const *R)
{
    (void)K; (void)nj; (void)q; (void)Rpw; (void)tpw; (void)P; (void)R;
}
#endif

#endif
