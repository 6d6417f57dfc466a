/* Distance of TCP poses to the programmed path (redundpost/path/tracker.py, PathTracker).
 *
 * The maths is tracker.py's module docstring, written per pose and per candidate segment in the
 * order of the numpy reference (tracker.py's _pair_distances, _arc_distances, _orientation):
 * lines by the clamped projection, arcs by Newton on g'(u) = 0 from both ends and from the starts
 * of the turns that can hold the nearest point (arc_distance), the orientation by the slerp
 * R(u) = R0 + sin(u theta) RK + (1 - cos(u theta)) RKK (on a rotation-only point the nearest angle along the geodesic), then per pose the candidate among
 * those within `tie` of the nearest: in the window just ahead of the block before on the path
 * where one is, then the least orientation angle, the least path length, the nearest, the latest.
 *
 * Segment rows G (n, RP_SEG_W), the columns below (tracker.py _Segs.pack writes them).
 */
#include "rp.h"
#include "gallop.h"
#include <stddef.h>

#define RP_SEG_W 54
enum {
    S_P0 = 0, S_D = 3, S_DD = 6, S_R0 = 7, S_RK = 16, S_RKK = 25, S_THETA = 34, S_ARC = 35,
    S_POINT = 36, S_BASE = 37, S_EI = 40, S_EJ = 43, S_EN = 46, S_R0A = 49, S_DR = 50, S_TH0 = 51,
    S_DTH = 52, S_DH = 53
};

static const double TWO_PI = 2.0 * 3.141592653589793;
static const double PI = 3.141592653589793;

static double clip01(double u)
{
    return u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
}

static double clip(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static double sign(double x)
{
    return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : x);
}

/* numpy's float mod (the sign of the divisor), for b > 0 */
static double pymod(double a, double b)
{
    double m = fmod(a, b);
    if (m != 0.0) {
        if (m < 0.0)
            m += b;
    } else {
        m = 0.0;
    }
    return m;
}

/* The arc (start angle T0, sweep DT, radius R0 + u DR, rise u DH) at progress u against the point
 * (X, Y, H) in the arc's frame: half the derivatives of the squared distance g(u), g1 = (p - x).p'
 * and g2 = |p'|^2 + (p - x).p'', and the squared distance (return). */
static inline double arc_terms(double T0, double DT, double R0, double DR, double DH, double X, double Y, double H,
                               double u, double *g1, double *g2)
{
    double th = T0 + u * DT;
    double c = cos(th), sn = sin(th);
    double r = R0 + u * DR;
    double ex = r * c - X, ey = r * sn - Y, ez = u * DH - H;
    double px = DR * c - r * DT * sn, py = DR * sn + r * DT * c;
    double qx = -2.0 * DR * DT * sn - r * DT * DT * c;
    double qy = 2.0 * DR * DT * c - r * DT * DT * sn;
    *g1 = ex * px + ey * py + ez * DH;
    *g2 = px * px + py * py + DH * DH + ex * qx + ey * qy;
    return ex * ex + ey * ey + ez * ez;
}

/* Newton on g'(u) = 0 from u (steps of at most max_step, u in [0, 1]): the squared distance at the
 * u it ends on (*u updated). */
static double arc_newton(double T0, double DT, double R0, double DR, double DH, double X, double Y, double H,
                         double max_step, double *u_io)
{
    double u = clip01(*u_io);
    for (int it = 0; it < 8; it++) {
        double g1, g2;
        arc_terms(T0, DT, R0, DR, DH, X, Y, H, u, &g1, &g2);
        double step = g2 > 0.0 ? -g1 / g2 : -sign(g1) * max_step;
        u = clip01(u + clip(step, -max_step, max_step));
    }
    double th = T0 + u * DT;
    double r = R0 + u * DR;
    double a = r * cos(th) - X, b = r * sin(th) - Y, h = u * DH - H;
    *u_io = u;
    return a * a + b * b + h * h;
}

/* Nearest point of arc row g to x: distance (return) and progress *u.
 *
 * Newton starts from both ends and from the start of each turn where th(u) equals x's polar angle
 * (turn k: u_k = (delta + 2 pi k) / |dth|, its stretch u_k +- half a turn). The turns are not all
 * tried: with rho = |(X, Y)|, g(u) = q(u) + 2 r(u) rho (1 - cos(th(u) - phi)) >= q(u) =
 * (r(u) - rho)^2 + (u dh - H)^2, a convex quadratic. So the turn holding q's minimum is tried
 * first (always), then the turns on either side outward, each side until a turn's least q is no
 * nearer than the best found (less `slack`, 1e-12 of the arc's size, so turns that repeat the same
 * positions on a flat multi-turn arc are not all tried): the cost per pose is a few turns whatever
 * the turn count, and the result is the nearest point to within `slack` (of equal distances the
 * start of the smallest turn index, then u = 0, then u = 1, as in the numpy reference). */
static double arc_distance(const double *g, const double *x, double *u_out)
{
    double rel[3] = {x[0] - g[S_BASE], x[1] - g[S_BASE + 1], x[2] - g[S_BASE + 2]};
    double X = rel[0] * g[S_EI] + rel[1] * g[S_EI + 1] + rel[2] * g[S_EI + 2];
    double Y = rel[0] * g[S_EJ] + rel[1] * g[S_EJ + 1] + rel[2] * g[S_EJ + 2];
    double H = rel[0] * g[S_EN] + rel[1] * g[S_EN + 1] + rel[2] * g[S_EN + 2];
    double T0 = g[S_TH0], DT = g[S_DTH], R0 = g[S_R0A], DR = g[S_DR], DH = g[S_DH];
    double adth = fabs(DT);
    int64_t nturn = (int64_t)ceil(adth / TWO_PI) + 1;
    double phi = atan2(Y, X);
    double delta = pymod(sign(DT) * (phi - T0), TWO_PI);
    double max_step = (0.5 * PI) / adth;
    double rho = hypot(X, Y);
    double slack = 1e-12 * (fabs(R0) + fabs(DR) + fabs(DH) + rho + fabs(H));
    /* q(u) = (R0 - rho + u DR)^2 + (u DH - H)^2, least at uq */
    double qa = DR * DR + DH * DH;
    double uq = qa > 0.0 ? clip01((DR * (rho - R0) + DH * H) / qa) : 0.0;
    double best_d2 = INFINITY, best_u = 0.0;
    int64_t best_k = -1;
    /* the ends (indices nturn, nturn + 1) */
    for (int64_t k = nturn; k < nturn + 2; k++) {
        double u = k == nturn ? 0.0 : 1.0;
        double d2 = arc_newton(T0, DT, R0, DR, DH, X, Y, H, max_step, &u);
        if (best_k < 0 || d2 < best_d2) {
            best_d2 = d2;
            best_u = u;
            best_k = k;
        }
    }
    double k_q = floor((uq * adth - delta) / TWO_PI + 0.5);
    int64_t k0 = k_q < 0.0 ? 0 : (k_q > (double)(nturn - 1) ? nturn - 1 : (int64_t)k_q);
    for (int side = 0; side < 2; side++) {
        for (int64_t k = side == 0 ? k0 : k0 + 1; k >= 0 && k < nturn; k += side == 0 ? -1 : 1) {
            double mid = (delta + TWO_PI * (double)k) / adth;
            double lo = clip01(mid - PI / adth), hi = clip01(mid + PI / adth);
            double ul = clip(uq, lo, hi);
            double a = R0 - rho + ul * DR, b = ul * DH - H;
            double bound = sqrt(a * a + b * b);
            if (k != k0 && bound >= sqrt(best_d2) - slack)
                break; /* this turn and those beyond it on this side are no nearer */
            double u = mid;
            double d2 = arc_newton(T0, DT, R0, DR, DH, X, Y, H, max_step, &u);
            if (d2 < best_d2 || (d2 == best_d2 && k < best_k)) {
                best_d2 = d2;
                best_u = u;
                best_k = k;
            }
        }
    }
    *u_out = best_u;
    return sqrt(best_d2);
}

/* Angle (rad) between R and the orientation of row g at progress *u (updated on points); sc (or
 * NULL) receives the sine and cosine of the rotation angle *u theta there. */
static double orientation(const double *g, const double *R, double *u, int axis_only, double *sc)
{
    const double *R0 = g + S_R0, *RK = g + S_RK, *RKK = g + S_RKK;
    double theta = g[S_THETA];
    if (g[S_POINT] != 0.0 && theta > 0.0) {
        double M[9], K[9], KM[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                M[3 * i + j] = R0[i] * R[j] + R0[3 + i] * R[3 + j] + R0[6 + i] * R[6 + j];
                K[3 * i + j] = R0[i] * RK[j] + R0[3 + i] * RK[3 + j] + R0[6 + i] * RK[6 + j];
            }
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                KM[3 * i + j] = K[3 * i] * M[j] + K[3 * i + 1] * M[3 + j] + K[3 * i + 2] * M[6 + j];
        double alpha = KM[0] + KM[4] + KM[8];
        double beta = 0.0;
        double KKM[3];
        for (int i = 0; i < 3; i++)
            KKM[i] = K[3 * i] * KM[i] + K[3 * i + 1] * KM[3 + i] + K[3 * i + 2] * KM[6 + i];
        beta = KKM[0] + KKM[1] + KKM[2];
        double star = pymod(atan2(-alpha, -beta), TWO_PI);
        double h_th = -alpha * sin(theta) - beta * cos(theta);
        double h_0 = -alpha * sin(0.0) - beta * cos(0.0);
        double ends = h_th > h_0 ? theta : 0.0;
        double phi = star <= theta ? star : ends;
        *u = phi / theta;
    }
    double ang = *u * theta;
    double s = sin(ang), cs = cos(ang), c1 = 1.0 - cs;
    if (sc != NULL) {
        sc[0] = s;
        sc[1] = cs;
    }
    double Ru[9], rel[9];
    for (int k = 0; k < 9; k++)
        Ru[k] = R0[k] + s * RK[k] + c1 * RKK[k];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            rel[3 * i + j] = Ru[i] * R[j] + Ru[3 + i] * R[3 + j] + Ru[6 + i] * R[6 + j];
    if (axis_only)
        return atan2(hypot(rel[2], rel[5]), rel[8]);
    double v0 = rel[7] - rel[5], v1 = rel[2] - rel[6], v2 = rel[3] - rel[1];
    return atan2(0.5 * sqrt(v0 * v0 + v1 * v1 + v2 * v2), 0.5 * ((rel[0] + rel[4] + rel[8]) - 1.0));
}

/* Position derivatives of row g at progress u for the pose position x: half the derivatives of
 * |p(u) - x|^2, g1 = (p - x).p' and g2 = |p'|^2 + (p - x).p'' (a line: p'' = 0), and the
 * distance |p(u) - x| (return); an arc's by arc_terms, as arc_distance's Newton step. */
static double position_at(const double *g, const double *x, double u, double *g1, double *g2)
{
    if (g[S_ARC] != 0.0) {
        double rel[3] = {x[0] - g[S_BASE], x[1] - g[S_BASE + 1], x[2] - g[S_BASE + 2]};
        double X = rel[0] * g[S_EI] + rel[1] * g[S_EI + 1] + rel[2] * g[S_EI + 2];
        double Y = rel[0] * g[S_EJ] + rel[1] * g[S_EJ + 1] + rel[2] * g[S_EJ + 2];
        double H = rel[0] * g[S_EN] + rel[1] * g[S_EN + 1] + rel[2] * g[S_EN + 2];
        return sqrt(arc_terms(g[S_TH0], g[S_DTH], g[S_R0A], g[S_DR], g[S_DH], X, Y, H, u, g1, g2));
    }
    double e0 = g[S_P0] + u * g[S_D] - x[0], e1 = g[S_P0 + 1] + u * g[S_D + 1] - x[1];
    double e2 = g[S_P0 + 2] + u * g[S_D + 2] - x[2];
    *g1 = e0 * g[S_D] + e1 * g[S_D + 1] + e2 * g[S_D + 2];
    *g2 = g[S_DD];
    return sqrt(e0 * e0 + e1 * e1 + e2 * e2);
}

/* h = 2 (1 - cos a) for the angle a between R and R(phi) = R0 + sin phi RK + (1 - cos phi) RKK
 * (phi = u theta), and its derivatives h1, h2 in phi: h = |E|^2 / 2 with E = R(phi) - R (the
 * Frobenius norm: 3 - tr(R(phi)^T R)); axis_only: h = |e|^2 with e = z(phi) - z, their z axes. No
 * cancellation: E is small where the angle is. Returns h. */
static double angle_terms(const double *g, const double *R, int axis_only, double phi, const double *sc,
                          double *h1, double *h2)
{
    const double *R0 = g + S_R0, *RK = g + S_RK, *RKK = g + S_RKK;
    double s = sc != NULL ? sc[0] : sin(phi), c = sc != NULL ? sc[1] : cos(phi), c1 = 1.0 - c;
    double h = 0.0, d1 = 0.0, d2 = 0.0;
    for (int k = axis_only ? 2 : 0; k < 9; k += axis_only ? 3 : 1) {
        double e = R0[k] + s * RK[k] + c1 * RKK[k] - R[k];
        double e1 = c * RK[k] + s * RKK[k], e2 = c * RKK[k] - s * RK[k];
        h += e * e;
        d1 += e * e1;
        d2 += e1 * e1 + e * e2;
    }
    double sigma = axis_only ? 1.0 : 0.5;
    *h1 = 2.0 * sigma * d1;
    *h2 = 2.0 * sigma * d2;
    return sigma * h;
}

/* a / sin a for the angle a = 2 asin(sqrt(h) / 2) (h = 4 sin^2(a / 2)): below h = 1e-8 (a < 1e-4 rad)
 * its series in h, 1 + h / 6 + h^2 / 30 (the next term is below 1e-25), without asin and sin. */
static inline double angle_ratio(double h)
{
    if (h < 1e-8)
        return 1.0 + h * (1.0 / 6.0 + h * (1.0 / 30.0));
    double half = 0.5 * sqrt(h);
    double a = 2.0 * asin(half < 1.0 ? half : 1.0);
    return a / sin(a);
}

/* Newton on the combined deviation stops once a step moves the point by no more than 1e-10
 * tolerances (|du| (len / tie + theta / ori_tol)): near the least f the steps shrink quadratically,
 * so the steps after it are smaller still (the six steps ran on in rounding noise), and the
 * deviations read there are within about 1e-10 of the tolerances of those after six steps. */
#define REFINE_STOP 1e-10
/* ... and after a first step of no more than 1e-5 tolerances from an angle below 1e-4 rad: the
 * position term is quadratic in u on a line (on an arc its cubic term is the tie over the radius
 * per tolerance), the angle term's the orientation tolerance in rad, and (a^2)'' is exact to a^2 / 3
 * < 1e-8, so the step after it is below 1e-10 tolerances too. */
#define REFINE_FIRST 1e-5

/* The progress u of row g (moving and rotating) where position and orientation deviations of the
 * pose (x, R) are least together: f(u) = (|p(u) - x| / tie)^2 + (a(u) / ori_tol)^2, from the
 * nearest-position u0 with deviations d, ang (in: the candidate's; out: at the returned u, when f
 * is less there). Up to six Newton steps on f'(u) = 0 (until one moves less than REFINE_STOP), u
 * within w = tie sqrt(f(u0)) / len of u0 (beyond, the position term alone exceeds f(u0) on a
 * line): with h = 4 sin^2(a / 2) (angle_terms),
 * a = 2 asin(sqrt(h) / 2) and (a^2)' = (a / sin a) h' exactly, (a^2)'' ~ (a / sin a) h''. sc0: the
 * sine and cosine of u0 theta (orientation's, so the first step computes them not again). */
static double joint_refine(const double *g, const double *x, const double *R, int axis_only, double tie,
                           double ori_tol, double len, double u0, const double *sc0, double *d, double *ang)
{
    double theta = g[S_THETA];
    double wt = 1.0 / (tie * tie), wr = 1.0 / (ori_tol * ori_tol);
    double f0 = *d * *d * wt + *ang * *ang * wr;
    double w = len > 0.0 ? tie * sqrt(f0) / len : 1.0;
    double lo = u0 - w < 0.0 ? 0.0 : u0 - w, hi = u0 + w > 1.0 ? 1.0 : u0 + w;
    double u = u0;
    double scale = len / tie + theta / ori_tol; /* a change of u in tolerance units (position + angle) */
    int small = 0; /* the angle below 1e-4 rad where the last step started */
    for (int it = 0; it < 6; it++) {
        double g1, g2, h1, h2;
        position_at(g, x, u, &g1, &g2);
        double h = angle_terms(g, R, axis_only, u * theta, it == 0 ? sc0 : NULL, &h1, &h2);
        double r = angle_ratio(h); /* (a^2)' = r h' */
        small = h < 1e-8;
        double f1 = 2.0 * g1 * wt + r * theta * h1 * wr;
        double f2 = 2.0 * g2 * wt + r * theta * theta * h2 * wr;
        double step = f2 > 0.0 ? -f1 / f2 : -sign(f1) * w;
        double next = clip(u + clip(step, -w, w), lo, hi);
        double moved = fabs(next - u);
        u = next;
        if (moved * scale <= (it == 0 && small ? REFINE_FIRST : REFINE_STOP))
            break; /* converged: Newton's next steps are smaller still (quadratically) */
    }
    double g1, g2, ur = u;
    double dr = position_at(g, x, u, &g1, &g2);
    double ar = orientation(g, R, &ur, axis_only, NULL);
    if (dr * dr * wt + ar * ar * wr < f0) {
        *d = dr;
        *ang = ar;
        return u;
    }
    return u0;
}

/* Distance of x to row g (return), with the progress *u of the nearest point. */
static double distance(const double *g, const double *x, double *u)
{
    if (g[S_ARC] != 0.0)
        return arc_distance(g, x, u);
    double r0 = x[0] - g[S_P0], r1 = x[1] - g[S_P0 + 1], r2 = x[2] - g[S_P0 + 2];
    double dd = g[S_DD];
    *u = clip01((r0 * g[S_D] + r1 * g[S_D + 1] + r2 * g[S_D + 2]) / (dd > 0.0 ? dd : 1.0));
    double e0 = r0 - *u * g[S_D], e1 = r1 - *u * g[S_D + 1], e2 = r2 - *u * g[S_D + 2];
    return sqrt(e0 * e0 + e1 * e1 + e2 * e2);
}

/* One candidate row of a pose: its distance d, progress u (on a point: the rotation fraction),
 * whether it is within the tie band of the nearest, its angle at u (tied rows only) and path
 * length s = s0 + u len. Where the nearest u says nothing about the place, u is read from the
 * reference: at a closed segment's start = end point (a full circle; within `tie` of both, u 0
 * and 1 are as near) u = 1 once the reference is past the segment's middle (gone round), else 0
 * (arriving), and within `tie` of the end only, a u < 0.5 is 1 (the progress check's reading,
 * progress.c); on an arc of more than one turn, behind the reference, s is the reference itself
 * as far as the arc reaches, since its positions repeat and the turn Newton found says nothing. */
typedef struct {
    double d, u, ang, s, dj, f;
    int tied;
} candidate;

static void candidate_eval(const double *g, const double *x, const double *Ri, int axis_only, double best_d,
                           double tie, double ori_tol, double s0, double len, const double *p1, int has_ref,
                           double s_ref, int known, candidate *c)
{
    if (!known) /* else c->d, c->u hold distance()'s results already */
        c->d = distance(g, x, &c->u);
    c->tied = c->d <= best_d + tie;
    c->ang = INFINITY;
    c->s = INFINITY;
    c->dj = INFINITY;
    c->f = INFINITY;
    if (!c->tied)
        return; /* not tied: its angle counts as infinity */
    double u_near = c->u;
    if (g[S_POINT] == 0.0) {
        double e0 = x[0] - p1[0], e1 = x[1] - p1[1], e2 = x[2] - p1[2];
        double b0 = x[0] - g[S_P0], b1 = x[1] - g[S_P0 + 1], b2 = x[2] - g[S_P0 + 2];
        if (sqrt(e0 * e0 + e1 * e1 + e2 * e2) <= tie) {
            if (sqrt(b0 * b0 + b1 * b1 + b2 * b2) <= tie)
                c->u = has_ref && s_ref > s0 + 0.5 * len ? 1.0 : 0.0;
            else if (c->u < 0.5)
                c->u = 1.0;
        }
    }
    double sc[2];
    c->ang = orientation(g, Ri, &c->u, axis_only, sc);
    c->dj = c->d;
    /* position and orientation at one u; not where u was read from the reference (a closed
     * segment's start = end point, near the end: the place, the nearest distance stays) */
    if (g[S_POINT] == 0.0 && c->u == u_near && g[S_THETA] > 0.0 && c->ang > 0.0)
        c->u = joint_refine(g, x, Ri, axis_only, tie, ori_tol, len, c->u, sc, &c->dj, &c->ang);
    c->f = c->dj * c->dj / (tie * tie) + c->ang * c->ang / (ori_tol * ori_tol);
    c->s = s0 + c->u * len;
    if (has_ref && g[S_ARC] != 0.0 && fabs(g[S_DTH]) > TWO_PI + 1e-9 && c->s < s_ref)
        c->s = s_ref < s0 + len ? s_ref : s0 + len;
}

/* For poses i < m (p (m,3) m, R (m,3,3)) and their candidate rows [first_i, last_i) of G (n, W)
 * (s0, len, p1: each row's path length before it, its length, m, its end position (n, 3) m): dmin_i the distance to the
 * nearest, amin_i the least angle among those within `tie` of it, and the chosen row choice_i with
 * its progress u_i (tracker.py locate_on_lines). The choice is continuous along the path: among
 * the tied rows in the window ahead of the reference, s_ref - tie <= s <= s_ref + 2 |x - x_ref| +
 * 4 tie (s_ref, x_ref: path length and position of the last pose with is_ref set; the path
 * between two consecutive blocks lies within one segment, the emitter writing a block at every
 * programmed end, so it is about as long as their distance, at most twice it on an arc of up
 * to 217 deg, and at a block within `tie` of a reversal point the way there and back is within
 * 4 tie) when there is one; else all tied rows (a pose that lies only behind or far ahead: a
 * block out of place, which the progress check reports). Among those the least angle, then the
 * least distance along the path from s_ref (without a reference the least path length), every
 * row within `tie` of it: the first place ahead where the pose lies, so a pose where the path
 * passes twice is on the pass it reaches first, and a pose just past a reversal point, behind it
 * on the way there by as much as ahead of it on the way back, is on the way back once the
 * reference is; then the nearest, then the latest row.
 * ref = [has_ref, s_ref, x_ref (3)], updated by each pose with is_ref set. Only the tied
 * candidates need their angle, so the orientation is computed for those alone. */
RP_EXPORT void rp_path_locate(const double *G, int64_t n, const double *p, const double *R, int64_t m,
                              const int64_t *first, const int64_t *last, double tie, double ori_tol,
                              double angle_tie,
                              int64_t axis_only, const double *s0, const double *len, const double *p1,
                              const uint8_t *is_ref,
                              double *ref, double *dmin, double *amin, int64_t *choice, double *u_out)
{
    enum { CAP = 64 }; /* candidates kept per pose; beyond, the later passes compute them again */
    candidate cache[CAP];
    int has_ref = ref[0] != 0.0;
    double s_ref = ref[1], x_ref[3] = {ref[2], ref[3], ref[4]};
    (void)n;
    for (int64_t i = 0; i < m; i++) {
        const double *x = p + 3 * i, *Ri = R + 9 * i;
        int64_t a = first[i], b = last[i];
        double best_d = INFINITY;
        for (int64_t j = a; j < b; j++) { /* the nearest distance (kept for pass 0 where cached) */
            double u, d = distance(G + RP_SEG_W * j, x, &u);
            if (j - a < CAP) {
                cache[j - a].d = d;
                cache[j - a].u = u;
            }
            if (j == a || d < best_d)
                best_d = d;
        }
        /* pass 0: angles and path lengths of the tied, the least angle of all tied, whether one
         * lies ahead; 1: the least angle of the eligible; 2: their least path length; 3: the
         * nearest of those; 4: the latest of them */
        double all_a = INFINITY, all_d = best_d, best_f = INFINITY, best_a = INFINITY, best_s = INFINITY, best_k = INFINITY, chosen_s = s_ref;
        double r0 = x[0] - x_ref[0], r1 = x[1] - x_ref[1], r2 = x[2] - x_ref[2];
        double reach = s_ref + 2.0 * sqrt(r0 * r0 + r1 * r1 + r2 * r2) + 4.0 * tie; /* the window's end */
        int ahead = 0;
        for (int pass = 0; pass < 5; pass++) {
            for (int64_t j = a; j < b; j++) {
                candidate cj, *c = j - a < CAP ? cache + (j - a) : &cj;
                if (pass == 0 || j - a >= CAP)
                    candidate_eval(G + RP_SEG_W * j, x, Ri, (int)axis_only, best_d, tie, ori_tol, s0[j], len[j],
                                   p1 + 3 * j, has_ref, s_ref, pass == 0 && j - a < CAP, c);
                if (!c->tied)
                    continue;
                if (pass == 0) {
                    if (c->f < best_f) { /* the reported pair: the least f, the first of equal ones */
                        best_f = c->f;
                        all_a = c->ang;
                        all_d = c->dj;
                    }
                    if (has_ref && c->s >= s_ref - tie && c->s <= reach)
                        ahead = 1;
                    continue;
                }
                /* the distance along the path from the reference (in the window the window's
                 * tie allows a row behind it: a pass just behind it loses to one just ahead) */
                double key_s = has_ref ? fabs(c->s - s_ref) : c->s;
                if (ahead && !(c->s >= s_ref - tie && c->s <= reach))
                    continue; /* outside the window while another lies in it */
                if (pass == 1) {
                    if (c->ang < best_a)
                        best_a = c->ang;
                    continue;
                }
                if (!(c->ang <= best_a + angle_tie))
                    continue;
                if (pass == 2) {
                    if (key_s < best_s)
                        best_s = key_s;
                    continue;
                }
                if (!(key_s <= best_s + tie))
                    continue;
                if (pass == 3) {
                    if (c->d < best_k)
                        best_k = c->d;
                } else if (c->d <= best_k + angle_tie) {
                    choice[i] = j;
                    u_out[i] = c->u;
                    chosen_s = c->s;
                }
            }
        }
        if (is_ref[i]) {
            has_ref = 1;
            s_ref = chosen_s;
            x_ref[0] = x[0];
            x_ref[1] = x[1];
            x_ref[2] = x[2];
        }
        dmin[i] = all_d;
        amin[i] = all_a;
    }
    ref[0] = has_ref;
    ref[1] = s_ref;
    ref[2] = x_ref[0];
    ref[3] = x_ref[1];
    ref[4] = x_ref[2];
}

RP_GALLOP_SEARCH(lower, int64_t) /* the first k with lines[k] >= x (right: > x) */

/* The candidate rows of each pose (redundpost/path/tracker.py _nearest): over the n >= 1 segment
 * lines (non-decreasing), first = searchsorted(lines, lo, left), last = max(searchsorted(lines,
 * hi, right), first + 1), first = min(first, n - 1), last = min(last, n) (numpy's searchsorted:
 * the first index whose line is >= lo, resp. > hi). Returns the smallest first. */
RP_EXPORT int64_t rp_line_windows(const int64_t *lines, int64_t n, const int64_t *lo, const int64_t *hi, int64_t m,
                                  int64_t *first, int64_t *last)
{
    int64_t least = n, h[2] = {0, 0}, hx[2] = {INT64_MIN, INT64_MIN};
    for (int64_t i = 0; i < m; i++) {
        int64_t f = lower(lines, n, lo[i], 0, h, hx), l = lower(lines, n, hi[i], 1, h + 1, hx + 1);
        if (l < f + 1)
            l = f + 1;
        if (f > n - 1)
            f = n - 1;
        if (l > n)
            l = n;
        first[i] = f;
        last[i] = l;
        if (f < least)
            least = f;
    }
    return least;
}
