"""The numpy reference of the path tracker's compiled kernels (redundpost/native/pathdist.c):
:class:`ReferenceTracker` is :class:`redundpost.path.tracker.PathTracker` with the candidate
windows and the per-pose choice computed in numpy, in the order of the C code (every turn of a
multi-turn arc tried), the oracle tests/unit/path/test_tracker_native.py compares the kernels
with. The two agree to rounding, not bit for bit: numpy's stacked 3x3 products go through BLAS
(fused multiply-adds, the kernel picked for the CPU at run time), the C code does not.
"""

from __future__ import annotations

import numpy as np

from redundpost.path.tracker import _ANGLE_TIE, PathTracker, _Segs
from redundpost.rotations import orientation_angle

_NEWTON_STEPS = 8  # Newton steps on g'(u) = 0 per start on an arc (pathdist.c's 8)
_REFINE_STOP = 1e-10  # the combined Newton stops once a step moves the point by this many tolerances,
_REFINE_FIRST = 1e-5  # or its first step from an angle below 1e-4 rad by this many (pathdist.c REFINE_FIRST)


class ReferenceTracker(PathTracker):
    """:class:`~redundpost.path.tracker.PathTracker` with its per-pose work in numpy."""

    def _windows(self, lines: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        first = np.searchsorted(lines, lo, "left")
        last = np.maximum(np.searchsorted(lines, hi, "right"), first + 1)  # at least one candidate
        first = np.minimum(first, len(lines) - 1)
        last = np.minimum(last, len(lines))
        return first, last, int(first.min())

    def _locate_rows(self, s: _Segs, p: np.ndarray, R: np.ndarray, first: np.ndarray, last: np.ndarray,
                     is_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The numpy reference of the compiled kernel: per pose dmin, amin, the chosen row, its u."""
        count = last - first
        starts = np.cumsum(count) - count
        pose = np.repeat(np.arange(len(p)), count)
        seg = first[pose] + np.arange(len(pose)) - starts[pose]
        dist, u = _pair_distances(s, seg, p[pose])
        ang, u = _orientation(s, seg, u, R[pose], self._axis_only)
        dmin = np.minimum.reduceat(dist, starts)
        tied = dist <= dmin[pose] + self._tie
        amin = np.empty(len(p))
        a = s.a
        s0, length = a["s0"][seg], a["length"][seg]
        x = p[pose]
        e, b = x - a["p1"][seg], x - a["p0"][seg]
        to_end = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
        to_start = np.sqrt(b[:, 0] * b[:, 0] + b[:, 1] * b[:, 1] + b[:, 2] * b[:, 2])
        moves = ~a["point"][seg]
        repeats = a["arc"][seg] & (np.abs(a["dth"][seg]) > 2 * np.pi + 1e-9)
        choice = np.empty(len(p), dtype=np.int64)
        chosen_u = np.empty(len(p))
        has_ref, s_ref, x_ref = bool(self._ref[0]), float(self._ref[1]), self._ref[2:].copy()
        tie = self._tie
        # pose by pose, since each reference pose's choice moves the reference of the next
        for i in range(len(p)):
            k = slice(starts[i], starts[i] + count[i])
            ok, uk, ak = tied[k].copy(), u[k].copy(), ang[k].copy()
            # where u says nothing about the place, from the reference: a closed segment's start =
            # end point is its end once the reference is past the middle, else its start; near
            # the end only, a u < 0.5 is the end (progress.c's reading); the angle there again
            near_end = ok & moves[k] & (to_end[k] <= tie)
            closed = near_end & (to_start[k] <= tie)
            round_ = has_ref & (s_ref > s0[k] + 0.5 * length[k])
            new_u = np.where(closed, np.where(round_, 1.0, 0.0), np.where(near_end & (uk < 0.5), 1.0, uk))
            moved = np.flatnonzero(new_u != uk)
            dj = dist[k].copy()
            if len(moved):
                rows = starts[i] + moved
                ak[moved], uk[moved] = _orientation(s, seg[rows], new_u[moved], R[pose[rows]], self._axis_only)
            # position and orientation at one u, not where u was read from the reference
            both = np.flatnonzero(ok & moves[k] & (a["theta"][seg[k]] > 0) & (ak > 0) & (new_u == u[k]))
            if len(both):  # position and orientation at one u
                rows = starts[i] + both
                uk[both], dj[both], ak[both] = _joint_refine(s, seg[rows], p[i], R[i], uk[both], dj[both], ak[both],
                                                             tie, self._ori_tol, self._axis_only)
            fk = np.where(ok, dj * dj / (tie * tie) + ak * ak / (self._ori_tol * self._ori_tol), np.inf)
            sc = s0[k] + uk * length[k]
            if has_ref:  # a multi-turn arc behind the reference: at it, as far as the arc reaches
                wrap = repeats[k] & (sc < s_ref)
                sc[wrap] = np.minimum(s_ref, s0[k][wrap] + length[k][wrap])
            r = p[i] - x_ref
            reach = s_ref + 2.0 * np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) + 4.0 * tie
            window = (sc >= s_ref - tie) & (sc <= reach)
            ahead = has_ref and bool(np.any(ok & window))
            if ahead:
                ok &= window
            best = int(np.argmin(fk))  # the reported pair: the least f, the first of equal ones
            amin[i], dmin[i] = ak[best], dj[best]
            angle = np.where(ok, ak, np.inf)
            ok &= angle <= angle.min() + _ANGLE_TIE
            key_s = np.where(ok, np.abs(sc - s_ref) if has_ref else sc, np.inf)
            ok &= key_s <= key_s.min() + tie
            key = np.where(ok, dist[k], np.inf)
            ok &= key <= key.min() + _ANGLE_TIE
            c = int(np.flatnonzero(ok)[-1])
            choice[i] = starts[i] + c
            chosen_u[i] = uk[c]
            if is_ref[i]:
                has_ref, s_ref, x_ref = True, float(sc[c]), p[i].copy()
        self._ref[:] = (float(has_ref), s_ref, *x_ref)
        return dmin, amin, seg[choice], chosen_u


# geometry, vectorised over (poses, segments)


def _pair_distances(s: _Segs, j: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (k,) of pose position x[i] to segment j[i], and the progress u of the nearest point."""
    a = s.a
    rel = x - a["p0"][j]
    d, dd = a["d"][j], a["dd"][j]
    u = np.clip(np.einsum("ik,ik->i", rel, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    diff = rel - u[:, None] * d
    dist = np.sqrt(np.einsum("ik,ik->i", diff, diff))
    arcs = a["arc"][j]
    for k in np.unique(j[arcs]):  # arcs: the (poses x 1 segment) solver per arc
        rows = np.flatnonzero(arcs & (j == k))
        fields = {f: a[f][k:k + 1] for f in ("base", "ei", "ej", "en", "r0", "dr", "th0", "dth", "dh")}
        da, ua = _arc_distances(fields, x[rows])
        dist[rows], u[rows] = da[:, 0], ua[:, 0]
    return dist, u


def _arc_distances(a: dict[str, np.ndarray], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point on each (helical) arc: Newton on g'(u) = 0 from one start per turn and the ends."""
    rel = x[:, None, :] - a["base"][None]  # (n, w, 3)
    xi = np.einsum("nwk,wk->nw", rel, a["ei"])
    yj = np.einsum("nwk,wk->nw", rel, a["ej"])
    h = np.einsum("nwk,wk->nw", rel, a["en"])
    th0, dth, r0, dr, dh = a["th0"], a["dth"], a["r0"], a["dr"], a["dh"]
    adth = np.abs(dth)
    nturn = int(np.ceil(adth.max() / (2 * np.pi))) + 1
    phi = np.arctan2(yj, xi)
    delta = np.mod(np.sign(dth) * (phi - th0), 2 * np.pi)  # (n, w)
    k = np.arange(nturn)
    starts = (delta[..., None] + 2 * np.pi * k) / adth[None, :, None]  # (n, w, nturn)
    u = np.concatenate([starts, np.zeros(delta.shape + (1,)), np.ones(delta.shape + (1,))], axis=-1)
    u = np.clip(u, 0.0, 1.0)
    X, Y, H = xi[..., None], yj[..., None], h[..., None]
    T0, DT, R0, DR, DH = (v[None, :, None] for v in (th0, dth, r0, dr, dh))
    max_step = (0.5 * np.pi) / adth[None, :, None]
    for _ in range(_NEWTON_STEPS):
        th = T0 + u * DT
        c, sn = np.cos(th), np.sin(th)
        r = R0 + u * DR
        ex, ey, ez = r * c - X, r * sn - Y, u * DH - H
        px, py = DR * c - r * DT * sn, DR * sn + r * DT * c  # p'(u), z part DH
        qx = -2 * DR * DT * sn - r * DT * DT * c  # p''(u), z part 0
        qy = 2 * DR * DT * c - r * DT * DT * sn
        g1 = ex * px + ey * py + ez * DH
        g2 = px * px + py * py + DH * DH + ex * qx + ey * qy
        step = np.where(g2 > 0, -g1 / np.where(g2 > 0, g2, 1.0), -np.sign(g1) * max_step)
        u = np.clip(u + np.clip(step, -max_step, max_step), 0.0, 1.0)
    th = T0 + u * DT
    r = R0 + u * DR
    d2 = (r * np.cos(th) - X) ** 2 + (r * np.sin(th) - Y) ** 2 + (u * DH - H) ** 2
    best = np.argmin(d2, axis=-1)[..., None]
    return np.sqrt(np.take_along_axis(d2, best, -1)[..., 0]), np.take_along_axis(u, best, -1)[..., 0]


def _orientation(s: _Segs, j: np.ndarray, u: np.ndarray, R: np.ndarray,
                 axis_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Angle (rad) between R and the orientation of segment j at u (``axis_only``: between their
    z axes); on points, the nearest u (of the whole rotation: for the axis an upper bound)."""
    a = s.a
    theta = a["theta"][j]
    R0, RK, RKK = a["R0"][j], a["RK"][j], a["RKK"][j]
    point = a["point"][j] & (theta > 0)
    if np.any(point):
        M = np.swapaxes(R0[point], 1, 2) @ R[point]  # R0^T R
        K = np.swapaxes(R0[point], 1, 2) @ RK[point]  # R0^T R0 K
        KM = K @ M
        alpha = np.trace(KM, axis1=1, axis2=2)
        beta = np.trace(K @ KM, axis1=1, axis2=2)
        th = theta[point]
        star = np.mod(np.arctan2(-alpha, -beta), 2 * np.pi)
        h = lambda f: -alpha * np.sin(f) - beta * np.cos(f)  # noqa: E731
        ends = np.where(h(th) > h(0.0), th, 0.0)
        phi = np.where(star <= th, star, ends)
        u = u.copy()
        u[point] = phi / th
    ang = u * theta
    Ru = R0 + np.sin(ang)[:, None, None] * RK + (1.0 - np.cos(ang))[:, None, None] * RKK
    rel = np.swapaxes(Ru, 1, 2) @ R
    return orientation_angle(rel, axis_only), u


def _position_at(s: _Segs, j: np.ndarray, u: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance (k,) of the pose position x (3,) to segment j[i] at progress u[i], and half the
    derivatives of its square, g1 = (p - x).p', g2 = |p'|^2 + (p - x).p'' (pathdist.c position_at)."""
    a = s.a
    e = a["p0"][j] + u[:, None] * a["d"][j] - x
    d = a["d"][j]
    g1 = e[:, 0] * d[:, 0] + e[:, 1] * d[:, 1] + e[:, 2] * d[:, 2]
    g2 = a["dd"][j].copy()
    dist = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
    arcs = a["arc"][j]
    if np.any(arcs):
        k = j[arcs]
        rel = x - a["base"][k]
        X, Y, H = ((rel * a[f][k]).sum(1) for f in ("ei", "ej", "en"))
        T0, DT, R0, DR, DH = (a[f][k] for f in ("th0", "dth", "r0", "dr", "dh"))
        ua = u[arcs]
        th = T0 + ua * DT
        c, sn = np.cos(th), np.sin(th)
        r = R0 + ua * DR
        ex, ey, ez = r * c - X, r * sn - Y, ua * DH - H
        px, py = DR * c - r * DT * sn, DR * sn + r * DT * c
        qx = -2.0 * DR * DT * sn - r * DT * DT * c
        qy = 2.0 * DR * DT * c - r * DT * DT * sn
        g1[arcs] = ex * px + ey * py + ez * DH
        g2[arcs] = px * px + py * py + DH * DH + ex * qx + ey * qy
        dist[arcs] = np.sqrt(ex * ex + ey * ey + ez * ez)
    return dist, g1, g2


def _angle_terms(s: _Segs, j: np.ndarray, R: np.ndarray, phi: np.ndarray,
                 axis_only: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``h = 2 (1 - cos a)`` for the angle a between R (3, 3) and segment j[i]'s orientation at
    rotation phi[i], and its first and second derivatives in phi (pathdist.c angle_terms:
    ``|R(phi) - R|^2 / 2``, the axis: ``|z(phi) - z|^2``)."""
    a = s.a
    R0, RK, RKK = (a[f][j].reshape(-1, 9) for f in ("R0", "RK", "RKK"))
    Rf = R.reshape(9)
    if axis_only:
        R0, RK, RKK, Rf = R0[:, 2::3], RK[:, 2::3], RKK[:, 2::3], Rf[2::3]
    sn, c = np.sin(phi)[:, None], np.cos(phi)[:, None]
    e = R0 + sn * RK + (1.0 - c) * RKK - Rf
    e1, e2 = c * RK + sn * RKK, c * RKK - sn * RK
    sigma = 1.0 if axis_only else 0.5
    return sigma * (e * e).sum(1), 2.0 * sigma * (e * e1).sum(1), 2.0 * sigma * (e1 * e1 + e * e2).sum(1)


def _joint_refine(s: _Segs, j: np.ndarray, x: np.ndarray, R: np.ndarray, u0: np.ndarray, d: np.ndarray,
                  ang: np.ndarray, tie: float, ori_tol: float,
                  axis_only: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where on segments j (moving and rotating) the pose (x, R) has its least
    ``f = (|p(u) - x| / tie)^2 + (a(u) / ori_tol)^2`` from u0 with deviations d, ang there: u, and
    the deviations at u (kept at u0 unless f is less): pathdist.c joint_refine's Newton steps
    (``h = 4 sin^2(a / 2)``, ``(a^2)' = (a / sin a) h'``), each stopping once a step moves it by
    no more than ``_REFINE_STOP`` tolerances (``|du| (len / tie + theta / ori_tol)``), or its
    first step from an angle below 1e-4 rad by no more than ``_REFINE_FIRST``."""
    theta = s.a["theta"][j]
    wt, wr = 1.0 / (tie * tie), 1.0 / (ori_tol * ori_tol)
    f0 = d * d * wt + ang * ang * wr
    length = s.a["length"][j]
    w = np.where(length > 0, tie * np.sqrt(f0) / np.where(length > 0, length, 1.0), 1.0)
    lo, hi = np.maximum(u0 - w, 0.0), np.minimum(u0 + w, 1.0)
    u = u0.copy()
    scale = length / tie + theta / ori_tol  # a change of u in tolerance units
    active = np.ones(len(u), dtype=bool)
    for it in range(6):
        _, g1, g2 = _position_at(s, j, u, x)
        h, h1, h2 = _angle_terms(s, j, R, u * theta, axis_only)
        ang_u = 2.0 * np.arcsin(np.minimum(0.5 * np.sqrt(h), 1.0))
        r = np.where(ang_u > 1e-8, ang_u / np.sin(np.where(ang_u > 1e-8, ang_u, 1.0)), 1.0)  # (a^2)' = r h'
        f1 = 2.0 * g1 * wt + r * theta * h1 * wr
        f2 = 2.0 * g2 * wt + r * theta * theta * h2 * wr
        step = np.where(f2 > 0, -f1 / np.where(f2 > 0, f2, 1.0), -np.sign(f1) * w)
        nxt = np.clip(u + np.clip(step, -w, w), lo, hi)
        moved = np.abs(nxt - u)
        u = np.where(active, nxt, u)
        stop = np.where((h < 1e-8) & (it == 0), _REFINE_FIRST, _REFINE_STOP)
        active &= moved * scale > stop  # converged: stopped, as the kernel's Newton stops
        if not active.any():
            break
    dr = _position_at(s, j, u, x)[0]
    ar, _ = _orientation(s, j, u, np.broadcast_to(R, (len(j), 3, 3)), axis_only)
    better = dr * dr * wt + ar * ar * wr < f0
    return np.where(better, u, u0), np.where(better, dr, d), np.where(better, ar, ang)
