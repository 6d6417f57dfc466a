/* Layout of the per-block geometry buffer (redundpost/native/geometry.c, path/geometry.py
 * GEOMETRY_FIELDS): n blocks, each field a contiguous run of width * n doubles starting at
 * offset * n, row-major within the field (R0 of block i at R0 * n + 9 i). Flags: 5 rows of n bytes. */
#ifndef RP_GEOMETRY_H
#define RP_GEOMETRY_H

enum {
    G_R0 = 0,        /* (n, 3, 3) start rotation */
    G_R1 = 9,        /* (n, 3, 3) end rotation */
    G_M = 18,        /* (n, 3, 3) R0^T R1 */
    G_V = 27,        /* (n, 3) vee(M - M^T) */
    G_SIN = 30,      /* (n,) |v| / 2 */
    G_COS = 31,      /* (n,) (tr M - 1) / 2 */
    G_ANG = 32,      /* (n,) arctan2(sin, cos), written by the caller */
    G_ARC_LEN = 33,  /* (n,) arc rows: length (caller) */
    G_KAPPA = 34,    /* (n,) arc rows: curvature 1/m (caller) */
    G_ARC_TIN = 35,  /* (n, 3) arc rows: entry tangent (caller) */
    G_ARC_TOUT = 38, /* (n, 3) arc rows: exit tangent (caller) */
    G_THETA = 41,    /* (n,) rotation angle rad */
    G_RK = 42,       /* (n, 3, 3) R0 K */
    G_RKK = 51,      /* (n, 3, 3) R0 K^2 */
    G_P0 = 60,       /* (n, 3) */
    G_P1 = 63,       /* (n, 3) */
    G_S = 66,        /* (n,) path length m (rad: rotation only) */
    G_T_IN = 67,     /* (n, 3) entry tangent */
    G_T_OUT = 70,    /* (n, 3) exit tangent */
    G_KW = 73,       /* (n, 3) world angular rate per metre rad/m */
    G_WIDTH = 76
};

enum { F_ARC_ROW = 0, F_TRANS = 1, F_ROT_ONLY = 2, F_IS_ARC = 3, F_KEEP = 4, F_ROWS = 5 };

#endif
