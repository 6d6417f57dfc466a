"""The axis jerk limit on a TOPP-RA profile: a moving average of the path coordinate in time.

A TOPP-RA profile (:mod:`redundpost.path.topp`) holds the path acceleration ``u = s''`` constant
over each grid step and switches it from bound to bound (bang-bang), so its path jerk ``s'''`` is a
sum of Dirac pulses: every axis' jerk

    q''' = q_sss s'^3 + 3 q_ss s' s'' + q_s s'''

(``q_s, q_ss, q_sss`` its derivatives along the path) is unbounded at each switch. TOPP-RA has no
jerk row (a jerk bound is not linear in ``(u, x = s'^2)``: it couples consecutive grid points), so
the jerk is put on the profile afterwards, by the moving average of width ``W`` in time
(Biagiotti & Melchiorri, "FIR filters for online trajectory planning with time- and
frequency-domain specifications", Control Eng. Practice 20, 2012):

    s_W(t) = (1 / W) integral_{t - W}^{t} s(tau) dtau,            s = 0 before the start, S after the end
    s_W'   = (s(t) - s(t - W)) / W,     s_W'' = (s'(t) - s'(t - W)) / W,     s_W''' = (u(t) - u(t - W)) / W.

It keeps the path (only s(t) is averaged, never the geometry), keeps the stretch at rest at both
ends (it starts at rest at t = 0 and is at rest at S from ``t_end + W`` on), takes exactly ``W``
longer than the profile it averages, and bounds the path jerk by ``(u_max - u_min) / W``: the
acceleration becomes continuous. Speed and acceleration become window means of the profile's, so
they stay within the largest of the window's values. For a profile that reaches its acceleration
``a`` and cruises, ``W = a / j`` gives the time-optimal jerk-limited (double-S) profile
``S / v + v / a + a / j`` exactly.

Per stretch: ``W`` starts at ``max_{i,j} |q_s_j u_i| / J_j`` (the ramp of the largest axis
acceleration the profile uses at the axis' jerk budget ``J_j``); then the averaged profile is
measured at every IPO cycle (:func:`measure`: each axis' speed ``|q_s s'|``, acceleration
``|q_s s'' + q_ss s'^2|`` and jerk by the formula above, ``q_s, q_ss, q_sss`` interpolated
along the path) and where an axis is over its budget the caller lowers TOPP-RA's speed bound
``x_max`` on the grid points the window there averages (the speed's share squared, the
acceleration's share, the jerk's to the power 2/3: the curvature terms scale as ``s'^2`` and
``s'^3``) or, where the path jerk term ``q_s s'''`` alone is over, widens ``W`` by the ratio, and
solves again (:data:`MAX_ROUNDS` at most; what is still over is measured, not hidden).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from redundpost.path.topp import derivatives

MAX_ROUNDS = 12
"""Rounds of (TOPP-RA, average, measure) per stretch at most."""


@dataclass
class Averaged:
    """A rest-to-rest TOPP profile (grid ``sig`` (N + 1), ``x = s'^2`` there, step durations ``dt``
    (N)) averaged over ``width`` seconds (0: the profile itself); times from the stretch's start."""

    sig: np.ndarray
    x: np.ndarray
    dt: np.ndarray
    width: float
    T: np.ndarray = field(init=False)  # (N + 1) the grid points' times in the profile
    r: np.ndarray = field(init=False)  # s' at the grid points
    u: np.ndarray = field(init=False)  # (N) the steps' path accelerations
    I: np.ndarray = field(init=False)  # (N + 1) integral of s up to T

    def __post_init__(self) -> None:
        self.sig = np.asarray(self.sig, dtype=float)
        self.T = np.concatenate([[0.0], np.cumsum(self.dt)])
        self.r = np.sqrt(np.maximum(self.x, 0.0))
        D = np.diff(self.sig)
        self.u = (self.x[1:] - self.x[:-1]) / (2.0 * D)
        d = self.dt
        self.I = np.concatenate([[0.0], np.cumsum(self.sig[:-1] * d + self.r[:-1] * d * d / 2.0
                                                  + self.u * d * d * d / 6.0)])

    @property
    def end_s(self) -> float:
        """The profile's own duration (s), before the average."""
        return float(self.T[-1])

    @property
    def duration_s(self) -> float:
        return float(self.T[-1]) + self.width

    def raw(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """s, s', s'' and the integral of s at the times ``t`` of the profile (before its start:
        at rest at sig[0] = 0 contributes nothing; after its end: at rest at S)."""
        t = np.asarray(t, dtype=float)
        n = len(self.dt)
        i = np.clip(np.searchsorted(self.T, t, side="right") - 1, 0, n - 1)
        tau = np.clip(t - self.T[i], 0.0, self.dt[i])
        s = self.sig[i] + self.r[i] * tau + 0.5 * self.u[i] * tau * tau
        v = self.r[i] + self.u[i] * tau
        a = self.u[i].copy()
        integ = self.I[i] + self.sig[i] * tau + self.r[i] * tau * tau / 2.0 + self.u[i] * tau ** 3 / 6.0
        before, after = t <= 0.0, t >= self.T[-1]
        S = self.sig[-1]
        s = np.where(before, self.sig[0], np.where(after, S, np.minimum(s, self.sig[i + 1])))
        v = np.where(before | after, 0.0, np.maximum(v, 0.0))
        a = np.where(before | after, 0.0, a)
        integ = np.where(before, self.sig[0] * t, np.where(after, self.I[-1] + S * (t - self.T[-1]), integ))
        return s, v, a, integ

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The averaged profile's s, s', s'', s''' at the times ``t`` (module docstring)."""
        s1, v1, a1, i1 = self.raw(t)
        if self.width <= 0.0:
            return s1, v1, a1, np.zeros_like(s1)
        s0, v0, a0, i0 = self.raw(np.asarray(t, dtype=float) - self.width)
        W = self.width
        s = np.clip((i1 - i0) / W, self.sig[0], self.sig[-1])
        return s, (s1 - s0) / W, (v1 - v0) / W, (a1 - a0) / W

    def time_of(self, s: np.ndarray) -> np.ndarray:
        """The times at which the averaged profile passes the path coordinates ``s``: bracketed on a
        grid of times (its s(t) increases), then Newton's steps on s(t) - s with s' (a bisection of
        the bracket where a step would leave it); the start for sig[0], the end for S."""
        s = np.asarray(s, dtype=float)
        tg = np.linspace(0.0, self.duration_s, max(2 * len(self.sig), 64))
        sg = self.at(tg)[0]
        k = np.clip(np.searchsorted(sg, s, side="right") - 1, 0, len(tg) - 2)
        lo, hi = tg[k], tg[k + 1]
        gap = sg[k + 1] - sg[k]
        t = np.where(gap > 0, lo + (s - sg[k]) / np.where(gap > 0, gap, 1.0) * (hi - lo), lo)
        tol = 1e-14 * max(1.0, abs(float(self.sig[-1])))
        for _ in range(16):
            st, vt = self.at(t)[:2]
            if np.all(np.abs(st - s) <= tol):
                break
            below = st < s
            lo, hi = np.where(below, t, lo), np.where(below, hi, t)
            with np.errstate(divide="ignore", invalid="ignore"):
                tn = t + (s - st) / vt
            bad = ~np.isfinite(tn) | (tn <= lo) | (tn >= hi)
            t = np.where(st == s, t, np.where(bad, 0.5 * (lo + hi), tn))
        t[s <= self.sig[0]] = 0.0
        t[s >= self.sig[-1]] = self.duration_s
        return t


SMOOTH_POINTS = 9
"""Grid points of the moving average of ``q_ss`` before its derivative ``q_sss`` (the solved joint
path's micrometre noise, differenced three times over steps of one IPO cycle, would read as jerk)."""


SHORT_STEP = 0.5
"""A grid point whose step on one side is shorter than this share of its step on the other (the
IPO grid point a fraction of a cycle before a block end's own sample) is left out of the three-point
second differences: their weights grow as ``1 / (h0 h1)``, so the solved joints' micrometre noise
across such a step reads as a curvature, and its derivative as a jerk, hundreds of times the axis'
(the rail under ``--rail auto`` at the wing's block ends: 320 x ``max_jerk``, where the written
program's finite differences read 96 %). Its ``d2q/ds2`` is interpolated along the path from its
neighbours'."""


def _even_points(s: np.ndarray) -> np.ndarray:
    """The grid points of one block kept for its second differences (:data:`SHORT_STEP`): its two
    ends, and every inner point whose shorter step is at least that share of its longer one."""
    keep = np.ones(len(s), dtype=bool)
    if len(s) > 3:
        h = np.diff(s)
        lo, hi = np.minimum(h[:-1], h[1:]), np.maximum(h[:-1], h[1:])
        keep[1:-1] = lo >= SHORT_STEP * hi
    return keep if keep.sum() >= 3 else np.ones(len(s), dtype=bool)


def curvature(sig: np.ndarray, Q: np.ndarray, cuts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """``d2q/ds2`` and ``d3q/ds3`` at the grid points of the axes ``Q`` ((N + 1, nq)), per block
    (``cuts``: the grid indices of the block ends inside, where ``dq/ds`` turns within no length: a
    corner's jump is the junction cap's, not a curvature), ``d2q/ds2`` smoothed over
    :data:`SMOOTH_POINTS` before its derivative, both differences taken over the points of even
    steps (:func:`_even_points`) and interpolated along the path at the others."""
    qss, qsss = np.zeros_like(Q), np.zeros_like(Q)
    edges = [0] + sorted(cuts) + [len(sig) - 1]
    for j0, j1 in zip(edges[:-1], edges[1:]):
        if j1 - j0 < 2:
            continue
        s, q = sig[j0:j1 + 1], Q[j0:j1 + 1]
        keep = _even_points(s)
        d2 = derivatives(s[keep], q[keep])[1]
        if not keep.all():
            d2 = np.column_stack([np.interp(s, s[keep], d2[:, c]) for c in range(d2.shape[1])])
        k = min(SMOOTH_POINTS, len(d2))
        ker = np.ones(k)
        norm = np.convolve(np.ones(len(d2)), ker, mode="same")
        sm = np.column_stack([np.convolve(d2[:, c], ker, mode="same") / norm for c in range(d2.shape[1])])
        d3 = derivatives(s[keep], sm[keep])[0]
        if not keep.all():
            d3 = np.column_stack([np.interp(s, s[keep], d3[:, c]) for c in range(d3.shape[1])])
        qss[j0:j1 + 1] = d2
        qsss[j0:j1 + 1] = d3
    return qss, qsss


@dataclass
class Measured:
    """The averaged profile measured at the times ``t``: per time the largest share of each limit
    over the axes, which share the path jerk term takes of the jerk limit, and where (``s``)."""

    t: np.ndarray
    s: np.ndarray
    speed: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    path_jerk: np.ndarray


def measure(prof: Averaged, qs: np.ndarray, qss: np.ndarray, qsss: np.ndarray, v_max: np.ndarray,
            a_max: np.ndarray, j_max: np.ndarray, step_s: float) -> Measured:
    """Each axis (columns of ``qs, qss, qsss`` at the grid) over the averaged profile at every
    ``step_s`` and at its end, against ``v_max, a_max, j_max`` (module docstring)."""
    t = np.concatenate([np.arange(0.0, prof.duration_s, step_s), [prof.duration_s]])
    s, v, a, j = prof.at(t)
    cols = qs.shape[1]
    Qs = np.column_stack([np.interp(s, prof.sig, qs[:, k]) for k in range(cols)])
    Qss = np.column_stack([np.interp(s, prof.sig, qss[:, k]) for k in range(cols)])
    Qsss = np.column_stack([np.interp(s, prof.sig, qsss[:, k]) for k in range(cols)])
    V, A, J = v[:, None], a[:, None], j[:, None]
    speed = np.abs(Qs * V) / v_max
    acc = np.abs(Qs * A + Qss * V * V) / a_max
    pj = np.abs(Qs * J) / j_max
    jerk = np.abs(Qs * J + 3.0 * Qss * V * A + Qsss * V ** 3) / j_max
    return Measured(t, s, speed.max(axis=1), acc.max(axis=1), jerk.max(axis=1),
                    pj[np.arange(len(t)), jerk.argmax(axis=1)])
