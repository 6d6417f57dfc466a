/* verify's progress check (redundpost/quality/motion.py ProgressCheck.feed_rows): blocks move
 * forward along the programmed path, from where the tracker located them (tracker.py _Segs rows),
 * the numpy feed's operations on each block in the same order (tests/unit/quality/test_verify_kernels.py).
 *
 * Block i lies on row j_i of the segment window at progress u_i: path length
 * s_i = s0_j + u_i len_j. On a segment that moves the position, a pose within tol_m of both its
 * start and its end position (a closed arc, a full circle: the tracker's u is 0 or 1 there, either
 * being as near) is at the segment's end (s0_j + len_j) when the block before already lies past
 * the segment's middle (s_prev > s0_j + len_j / 2: the tool has gone round), else at its start
 * (s0_j: it arrives); a pose within tol_m of the end only, at u_i < 0.5, is at the end.
 * Rotation progress r_i = u_i theta_j. Against the block before:
 * back = s_prev - s_i, and on a rotation-only point of the same segment back_rot = r_prev - r_i;
 * the block fails when back > tol_m or back_rot > tol_rad, unless both lie on one arc of more
 * than a full turn (|dth| > 2 pi + 1e-9: positions repeat, u is ambiguous).
 */
#include "rp.h"

#define RP_SEG_W 54 /* tracker.py _PACKED_WIDTH; theta and dth are columns 34 and 52 */
#define RP_SEG_THETA 34
#define RP_SEG_DTH 52

/* k blocks: rows j, progress u, positions p (k, 3) m; the window's columns G (n, 54), s0, length,
 * p1 (n, 3), point and arc flags; base the window's global index of row 0. state = [has_prev,
 * s_prev m, rot_prev rad], seg_prev the global segment of the block before (both
 * updated to block k - 1). Out per block i, the comparison with the block before it (none for
 * i = 0 without has_prev: zeros): back (m), back_rot (rad), bad (0/1). */
RP_EXPORT void rp_progress(const double *G, const double *s0, const double *length, const double *p1,
                           const uint8_t *point, const uint8_t *arc, const int64_t *j, const double *u,
                           const double *p, int64_t k, int64_t base, double tol_m, double tol_rad,
                           double *state, int64_t *seg_prev, double *back, double *back_rot, uint8_t *bad)
{
    const double full_turn = 2.0 * 3.141592653589793 + 1e-9;
    int has_prev = state[0] != 0.0;
    double ps = state[1], prot = state[2];
    int64_t pseg = *seg_prev;
    for (int64_t i = 0; i < k; i++) {
        int64_t r = j[i];
        double ui = u[i], len = length[r];
        double s = s0[r] + ui * len;
        const double *x = p + 3 * i, *e = p1 + 3 * r;
        double d0 = x[0] - e[0], d1 = x[1] - e[1], d2 = x[2] - e[2];
        double to_end = sqrt(d0 * d0 + d1 * d1 + d2 * d2);
        const double *b = G + RP_SEG_W * r; /* p0: columns 0..2 */
        double c0 = x[0] - b[0], c1 = x[1] - b[1], c2 = x[2] - b[2];
        double to_start = sqrt(c0 * c0 + c1 * c1 + c2 * c2);
        if (to_end <= tol_m && !point[r]) {
            if (to_start <= tol_m)
                s = has_prev && ps > s0[r] + 0.5 * len ? s0[r] + len : s0[r];
            else if (ui < 0.5)
                s = s + (1.0 - ui) * len;
        }
        double rot = ui * G[RP_SEG_W * r + RP_SEG_THETA];
        int64_t seg = base + r;
        int rep = arc[r] && fabs(G[RP_SEG_W * r + RP_SEG_DTH]) > full_turn;
        if (has_prev) {
            double bk = ps - s;
            int same = pseg == seg;
            double br = same && point[r] ? prot - rot : 0.0;
            back[i] = bk;
            back_rot[i] = br;
            bad[i] = !(same && rep) && (bk > tol_m || br > tol_rad);
        } else {
            back[i] = 0.0;
            back_rot[i] = 0.0;
            bad[i] = 0;
        }
        has_prev = 1;
        ps = s;
        prot = rot;
        pseg = seg;
    }
    state[0] = has_prev;
    state[1] = ps;
    state[2] = prot;
    *seg_prev = pseg;
}
