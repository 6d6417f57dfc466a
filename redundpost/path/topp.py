"""Time-optimal path parameterisation by reachability analysis (TOPP-RA), SI inside.

Pham & Pham, "A New Approach to Time-Optimal Path Parameterization Based on Reachability Analysis",
IEEE T-RO 34(3), 2018. The path is fixed (here: the joint path q(s) the CLIK resolved, with its
derivatives ``q_s = dq/ds`` and ``q_ss = d2q/ds2`` per grid point); only the timing s(t) is chosen.
With ``x = s'^2`` and ``u = s''`` every constraint is linear in (u, x) at each grid point:

- speed bounds, ``x <= x_max`` (the tool tip's ``|p_s| s' <= F``, each axis' ``|q_s| s' <= v_max``:
  ``x_max = min((F / |p_s|)^2, min_j (v_max_j / |q_s_j|)^2)``, given by the caller);
- acceleration bounds, ``|a_k u + b_k x| <= c_k`` per row k (each axis: ``a = q_s``, ``b = q_ss``,
  ``c = max_acceleration``; the tool's tangential acceleration, if wanted, the same way).

Grid ``s_0 < ... < s_N``, steps ``D_i = s_{i+1} - s_i``; u is constant over a step, so
``x_{i+1} = x_i + 2 D_i u_i`` (the paper's first-order scheme: exact for a constant path
acceleration, e.g. every trapezoid). Backward pass: the controllable sets ``K_i = [lo_i, hi_i]``
(the x at grid point i from which some admissible u reaches K_{i+1}), from ``K_N = [x_end,
x_end]``; with u's admissible interval ``[L(x), H(x)]`` (the largest lower and smallest upper bound
of the rows, each linear in x) eliminating u (Fourier-Motzkin) leaves linear inequalities in x, so
K_i is an interval found in closed form. Forward pass: from ``x_0``, at each grid point the largest
admissible u whose next x stays in K_{i+1} (greedy: time-optimal, Theorem 3 of the paper). The
duration of a step is ``2 D_i / (sqrt(x_i) + sqrt(x_{i+1}))``.

A grid point where the path must stop (rest at a stop, the program's start and end) gets
``x_max = 0``. Rows with ``a_k = 0`` bound x alone (``|b_k| x <= c_k``).

Memory: the grid's arrays (per point: s, x_max, the rows' a, b, c, K and the result x).

Both passes are compiled (``redundpost/native/topp.c``, one call each), and so are u's bounds and
the maximum velocity curve before them; their reference, the same operations in Python and numpy,
is ``tests/oracles/topp.py``.
"""

from __future__ import annotations

import numpy as np

from redundpost.rotations import acos
from redundpost import native


class Infeasible(ValueError):
    """No admissible timing: the start speed is outside the controllable set (a constraint no speed
    satisfies, such as an acceleration row with ``|b| x > c`` at x = 0, cannot happen with c >= 0)."""


A_ZERO = 1e-12
"""A row's ``|a|`` at most this is taken as 0 (an axis that moves 1e-12 of its unit per unit of
path: its bound on u would overflow, and is no bound at any speed the path can have)."""


def _u_bounds(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                     np.ndarray, np.ndarray]:
    """Per grid point and row, u's bounds as lines in x: ``u >= lo0 + lo1 x`` and
    ``u <= hi0 + hi1 x`` (rows with |a| <= :data:`A_ZERO`: no bound on u, infinite), and the
    largest x the rows with a = 0 allow (``|b| x <= c``). Compiled (``rp_topp_bounds``; its
    reference in numpy: ``tests/oracles/topp.py``)."""
    a, b, c = (np.ascontiguousarray(z, dtype=float) for z in (a, b, c))
    n1, m = a.shape
    lo0, lo1, hi0, hi1 = (np.empty((n1, m)) for _ in range(4))
    xcap = np.empty(n1)
    _bounds(a, b, c, n1, m, A_ZERO, lo0, lo1, hi0, hi1, xcap)
    return lo0, lo1, hi0, hi1, xcap


def _static_xmax(lo0, lo1, hi0, hi1) -> np.ndarray:
    """Per grid point the largest x >= 0 with L(x) <= H(x): every pair lower <= upper bound,
    ``lo0_k + lo1_k x <= hi0_l + hi1_l x`` (the maximum velocity curve of the acceleration rows).
    Compiled (``rp_topp_static_xmax``; its reference in numpy: ``tests/oracles/topp.py``)."""
    rows = [np.ascontiguousarray(z, dtype=float) for z in (lo0, lo1, hi0, hi1)]
    n1, m = rows[0].shape
    out = np.empty(n1)
    _static(*rows, n1, m, out)
    return out


def parameterize(s: np.ndarray, x_max: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                 x_start: float = 0.0, x_end: float = 0.0, start_tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """The time-optimal ``x = s'^2`` at each grid point ``s`` (N + 1) and the duration of each
    step (N), for speed bounds ``x_max`` (N + 1) and acceleration rows ``a, b, c`` ((N + 1, m):
    ``|a u + b x| <= c``, the constraint of grid point i on the step from it; ``c >= 0``), from
    ``x_start`` to ``x_end``. Raises :class:`Infeasible` if ``x_start`` is not controllable; one
    outside the controllable set ``K_0`` by at most ``start_tol`` of its upper end (the rounding of
    a grid rebuilt around the same point: a receding window's seam) is brought into it."""
    s = np.asarray(s, dtype=float)
    n = len(s) - 1
    if n < 1:
        raise ValueError("parameterize: a grid of at least two points")
    D = np.diff(s)
    if not np.all(D > 0):
        raise ValueError("parameterize: the grid must increase strictly")
    a, b, c = (np.asarray(z, dtype=float).reshape(n + 1, -1) for z in (a, b, c))
    lo0, lo1, hi0, hi1, xcap = _u_bounds(a, b, c)
    X = np.minimum(np.minimum(np.asarray(x_max, dtype=float), xcap), _static_xmax(lo0, lo1, hi0, hi1))
    X = np.maximum(X, 0.0)
    klo, khi = np.empty(n + 1), np.empty(n + 1)
    rows = [np.ascontiguousarray(z, dtype=float) for z in (lo0, lo1, hi0, hi1)]
    m = rows[0].shape[1]
    D = np.ascontiguousarray(D, dtype=float)
    X = np.ascontiguousarray(X, dtype=float)
    empty = int(_backward(D, X, *rows, n, m, float(min(x_end, X[n])), klo, khi))
    if empty >= 0:  # no x there reaches K_{i+1}: the path cannot be run
        raise Infeasible(f"no admissible speed at grid point {empty} (s = {s[empty]:.6g})")
    if not (klo[0] - start_tol * max(1.0, khi[0]) <= x_start <= khi[0] + start_tol * max(1.0, khi[0])):
        raise Infeasible(f"the start speed^2 {x_start:g} is outside the controllable set [{klo[0]:g}, {khi[0]:g}]")
    x = np.empty(n + 1)
    x[0] = min(max(x_start, klo[0]), khi[0])
    _forward(D, *rows, n, m, klo, khi, x)
    r = np.sqrt(x)
    den = r[:-1] + r[1:]
    with np.errstate(divide="ignore"):
        dt = np.where(den > 0.0, 2.0 * D / np.where(den > 0.0, den, 1.0), np.inf)
    return x, dt


_bounds = native.function("rp_topp_bounds", None, native.F64, native.F64, native.F64, native.INT, native.INT,
                          native.DOUBLE, native.F64, native.F64, native.F64, native.F64, native.F64)
"""rp_topp_bounds(a, b, c, n + 1, m, a_zero, L0, L1, H0, H1, xcap): :func:`_u_bounds`."""
_static = native.function("rp_topp_static_xmax", None, native.F64, native.F64, native.F64, native.F64, native.INT,
                          native.INT, native.F64)
"""rp_topp_static_xmax(L0, L1, H0, H1, n + 1, m, out): :func:`_static_xmax`."""
_backward = native.function("rp_topp_backward", native.INT, native.F64, native.F64, native.F64, native.F64,
                            native.F64, native.F64, native.INT, native.INT, native.DOUBLE, native.F64, native.F64)
"""rp_topp_backward(D, X, L0, L1, H0, H1, n, m, x_end, klo, khi): the backward pass (module
docstring); -1, or the grid point whose controllable set is empty."""
_forward = native.function("rp_topp_forward", None, native.F64, native.F64, native.F64, native.F64, native.F64,
                           native.INT, native.INT, native.F64, native.F64, native.F64)
"""rp_topp_forward(D, L0, L1, H0, H1, n, m, klo, khi, x): the greedy forward pass, in place on x
(x[0] given)."""


def times(x: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """The time at each grid point (0 at the first)."""
    return np.concatenate([[0.0], np.cumsum(dt)])


def position_at(t: np.ndarray, s: np.ndarray, x: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """s(t) of the profile at the times ``t`` (within [0, total]): within a step the path
    acceleration is constant, ``s = s_i + sqrt(x_i) tau + u_i tau^2 / 2``."""
    T = times(x, dt)
    i = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(dt) - 1)
    tau = np.clip(t - T[i], 0.0, dt[i])
    D = s[i + 1] - s[i]
    u = (x[i + 1] - x[i]) / (2.0 * D)
    return np.minimum(s[i] + np.sqrt(x[i]) * tau + 0.5 * u * tau * tau, s[i + 1])


def derivatives(s: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``dq/ds`` and ``d2q/ds2`` at the grid points ``s`` of the samples ``q`` ((N + 1, nq)), by the
    three-point differences of a non-uniform grid (second order inside, first order at the two
    ends, whose second derivative is its neighbour's)."""
    s = np.asarray(s, dtype=float)
    q = np.asarray(q, dtype=float).reshape(len(s), -1)
    if len(s) < 3:
        d = (q[-1] - q[0]) / (s[-1] - s[0])
        return np.tile(d, (len(s), 1)), np.zeros_like(q)
    h0, h1 = (s[1:-1] - s[:-2])[:, None], (s[2:] - s[1:-1])[:, None]
    qm, q0, qp = q[:-2], q[1:-1], q[2:]
    d1 = np.empty_like(q)
    d2 = np.empty_like(q)
    d1[1:-1] = (-h1 / (h0 * (h0 + h1))) * qm + ((h1 - h0) / (h0 * h1)) * q0 + (h0 / (h1 * (h0 + h1))) * qp
    d2[1:-1] = 2.0 * (qm / (h0 * (h0 + h1)) - q0 / (h0 * h1) + qp / (h1 * (h0 + h1)))
    d1[0] = (q[1] - q[0]) / (s[1] - s[0])
    d1[-1] = (q[-1] - q[-2]) / (s[-1] - s[-2])
    d2[0], d2[-1] = d2[1], d2[-2]
    return d1, d2


def block_tangents(s: np.ndarray, q: np.ndarray, bounds, monotone: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per grid step k (k - 1 -> k) the tangents ``dq/ds`` at its start and at its end within its
    block, for a C1 interpolation through the samples ``q`` ((N + 1, nq)) at the grid points ``s``,
    all blocks in one pass; ``bounds``: the grid indices of the blocks' ends (the first and the last
    grid point among them); each block's tangents depend on its own samples only.

    Within a block of grid points a..b: at a and b the one-sided chord (a block of two points: its
    chord); inside, the centred parabola through the point and its two neighbours (the three-point
    difference of :func:`derivatives`); from a + 2 to b - 2 the median of that and the two one-sided
    parabolas, through the two points before and through the two after. On smooth samples the
    three agree to second order; where the second derivative steps at a sample (a rail that starts
    to brake, or stops, at its stroke end) the centred parabola straddles the step and is off by a
    share of it, while both one-sided ones lie on one side of it and are exact.

    ``monotone``: a column whose tangents are then limited so that the cubic Hermite through them
    stays monotone wherever the samples are (Fritsch & Carlson, SIAM J. Numer. Anal. 17(2), 1980):
    zero at a sample whose two chords within the block differ in sign or either is flat (a rail that
    stands at its stroke end stays there, and is not carried a micrometre beyond it; a block's end
    takes its one chord for both), and at most three times each adjacent chord's slope."""
    s = np.asarray(s, dtype=float)
    q = np.asarray(q, dtype=float).reshape(len(s), -1)
    n = len(s)
    if n < 2:
        return np.zeros((0, q.shape[1])), np.zeros((0, q.shape[1]))
    D = (q[1:] - q[:-1]) / (s[1:] - s[:-1])[:, None]  # chord of step j -> j + 1, at index j
    C = np.zeros_like(q)
    lo = np.zeros_like(q)  # the parabola through i - 2, i - 1, i at its right end
    hi = np.zeros_like(q)  # the parabola through i, i + 1, i + 2 at its left end
    if n >= 3:
        h0, h1 = (s[1:-1] - s[:-2])[:, None], (s[2:] - s[1:-1])[:, None]
        qm, q0, qp = q[:-2], q[1:-1], q[2:]
        C[1:-1] = (-h1 / (h0 * (h0 + h1))) * qm + ((h1 - h0) / (h0 * h1)) * q0 + (h0 / (h1 * (h0 + h1))) * qp
        lo[2:] = (h1 / (h0 * (h0 + h1))) * qm - ((h0 + h1) / (h0 * h1)) * q0 + ((2 * h1 + h0) / (h1 * (h0 + h1))) * qp
        hi[:-2] = -((2 * h0 + h1) / (h0 * (h0 + h1))) * qm + ((h0 + h1) / (h0 * h1)) * q0 - (h0 / (h1 * (h0 + h1))) * qp
    k = np.arange(1, n)
    b = np.asarray(bounds, dtype=np.int64)
    blk = np.searchsorted(b, k, side="left") - 1
    start, end = b[blk], b[blk + 1]  # the block of each step

    def at(i: np.ndarray) -> np.ndarray:
        # the chords within the block before and after each point (a block end: its one chord)
        left, right = D[np.maximum(i - 1, start)], D[np.minimum(i, end - 1)]
        inner = ((i >= start + 2) & (i <= end - 2))[:, None]
        med = np.maximum(np.minimum(lo[i], C[i]), np.minimum(np.maximum(lo[i], C[i]), hi[i]))
        out = np.where(inner, med, C[i])
        out = np.where((i == start)[:, None], right, out)
        out = np.where((i == end)[:, None], left, out)
        if monotone is not None:
            j = monotone
            m = np.where((left[:, j] * right[:, j] <= 0.0) | (out[:, j] * right[:, j] < 0.0), 0.0, out[:, j])
            bound = 3.0 * np.minimum(np.abs(left[:, j]), np.abs(right[:, j]))
            out[:, j] = np.clip(m, -bound, bound)
        return out

    return at(k - 1), at(k)


def joint_path_problem(p: np.ndarray, R: np.ndarray, q: np.ndarray, feed: np.ndarray, v_max: np.ndarray,
                       a_max: np.ndarray, path_acc: float, orient_speed: float, orient_acc: float,
                       min_step: float = 1e-9, dth: np.ndarray | None = None):
    """The TOPP-RA problem of one rest-to-rest stretch of a resolved joint path, with the limits
    of the time law it replaces: the tool tip's positions ``p`` (n, 3) and rotations ``R`` (n, 3,
    3), the joints ``q`` (n, nq) at the same samples, the tool speed bound ``feed`` (n,) (the
    programmed F, m/s), the axes' ``v_max`` and ``a_max`` (nq,), the tool's ``path_acc`` (m/s^2,
    along the path and across it on arcs), ``orient_speed`` and ``orient_acc`` (rad/s, rad/s^2, the
    tool's rotation).

    The path coordinate is ``sigma``, the cumulative ``hypot(|dp|, |dtheta| 1 m)`` (dtheta the
    rotation angle between samples, or ``dth`` (n - 1) where the caller has those angles), so
    rotation-only blocks have one too; samples closer than ``min_step`` to the last one kept are
    left out. Two virtual axes ride along with the joints:
    the tool's arc length l(sigma) (speed bound ``feed``, acceleration bound ``path_acc``) and its
    rotation angle theta(sigma) (``orient_speed``, ``orient_acc``); the tool's acceleration across
    the path is a row with a = 0, ``|p_ss - (p_ss . t) t| x <= path_acc``. Returns ``(sigma,
    x_max, a, b, c, keep)`` for :func:`parameterize` and the samples kept."""
    p = np.asarray(p, dtype=float)
    R = np.asarray(R, dtype=float)
    dl = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if dth is None:
        D = np.einsum("nij,nkj->nik", R[1:], R[:-1])  # R_{i+1} R_i^T
        cos = np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        dth = acos(cos)
    step = np.hypot(dl, dth)
    keep = np.concatenate([[True], step >= min_step])
    idx = np.flatnonzero(keep)
    # the steps between kept samples (a left-out sample's step joins the next kept one's)
    sig_all = np.concatenate([[0.0], np.cumsum(step)])
    l_all = np.concatenate([[0.0], np.cumsum(dl)])
    th_all = np.concatenate([[0.0], np.cumsum(dth)])
    sig = sig_all[idx]
    virt = np.column_stack([l_all[idx], th_all[idx]])
    Q = np.column_stack([np.asarray(q, dtype=float)[idx], virt])
    qs, qss = derivatives(sig, Q)
    P = p[idx]
    ps, pss = derivatives(sig, P)
    tn = np.linalg.norm(ps, axis=1)
    t = ps / np.where(tn > 0, tn, 1.0)[:, None]
    normal = np.linalg.norm(pss - np.einsum("ij,ij->i", pss, t)[:, None] * t, axis=1)
    vmax = np.concatenate([np.asarray(v_max, dtype=float), [0.0, orient_speed]])
    vmax = np.broadcast_to(vmax, qs.shape).copy()
    vmax[:, -2] = np.asarray(feed, dtype=float)[idx]
    with np.errstate(divide="ignore", over="ignore"):
        x_max = np.min(np.where(qs != 0.0, (vmax / np.where(qs != 0.0, np.abs(qs), 1.0)) ** 2, np.inf), axis=1)
    amax = np.concatenate([np.asarray(a_max, dtype=float), [path_acc, orient_acc]])
    a = np.column_stack([qs, np.zeros(len(sig))])
    b = np.column_stack([qss, normal])
    c = np.column_stack([np.broadcast_to(amax, qs.shape), np.full(len(sig), path_acc)])
    return sig, x_max, a, b, c, keep
