"""The TOPP-RA passes of redundpost/path/topp.py in Python, operation for operation as
redundpost/native/topp.c computes them, and u's bounds and the maximum velocity curve before them
in numpy, row pair by row pair: the reference tests/unit/path/test_topp.py compares the compiled
kernels with, bit for bit."""

from __future__ import annotations

import math

import numpy as np


def backward(D, X, L0, L1, H0, H1, x_end):
    """The backward pass (redundpost/path/topp.py's docstring): the controllable sets (klo, khi),
    or the grid point whose set is empty."""
    n = len(D)
    klo, khi = [0.0] * (n + 1), [0.0] * (n + 1)
    klo[n] = khi[n] = x_end
    L0, L1, H0, H1, X, D = (z.tolist() for z in (L0, L1, H0, H1, X, D))
    for i in range(n - 1, -1, -1):
        lo_next, hi_next, d2 = klo[i + 1], khi[i + 1], 2.0 * D[i]
        xl, xh = 0.0, X[i]
        # x + d2 L(x) <= hi_next: each lower bound line k, x (1 + d2 lo1_k) <= hi_next - d2 lo0_k
        for k0, k1 in zip(L0[i], L1[i]):
            if k0 == -math.inf:
                continue
            A, B = 1.0 + d2 * k1, hi_next - d2 * k0
            if A > 0.0:
                xh = min(xh, B / A)
            elif A < 0.0:
                xl = max(xl, B / A)
            elif B < 0.0:
                xh = -1.0
        # x + d2 H(x) >= lo_next: each upper bound line l, x (1 + d2 hi1_l) >= lo_next - d2 hi0_l
        for l0, l1 in zip(H0[i], H1[i]):
            if l0 == math.inf:
                continue
            A, B = 1.0 + d2 * l1, lo_next - d2 * l0
            if A > 0.0:
                xl = max(xl, B / A)
            elif A < 0.0:
                xh = min(xh, B / A)
            elif B > 0.0:
                xh = -1.0
        if xh < xl:
            return i, None, None
        klo[i], khi[i] = xl, xh
    return -1, np.array(klo), np.array(khi)


def forward(D, L0, L1, H0, H1, klo, khi, x0):
    """The greedy forward pass from x0."""
    n = len(D)
    x = [x0] + [0.0] * n
    xi = x0
    L0, L1, H0, H1, D, klo, khi = (z.tolist() for z in (L0, L1, H0, H1, D, klo, khi))
    for i in range(n):
        d2 = 2.0 * D[i]
        H = min((h0 + h1 * xi for h0, h1 in zip(H0[i], H1[i])), default=math.inf)
        L = max((l0 + l1 * xi for l0, l1 in zip(L0[i], L1[i])), default=-math.inf)
        u = min(H, (khi[i + 1] - xi) / d2)
        u = max(u, L, (klo[i + 1] - xi) / d2)  # rounding only: K_i guarantees L <= H and a u in reach
        xn = xi + d2 * u
        xn = min(max(xn, klo[i + 1], 0.0), khi[i + 1])
        x[i + 1] = xn
        xi = xn
    return np.array(x)


def u_bounds(a: np.ndarray, b: np.ndarray, c: np.ndarray,
             a_zero: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per grid point and row, u's bounds as lines in x: ``u >= lo0 + lo1 x`` and
    ``u <= hi0 + hi1 x`` (rows with a = 0: no bound on u, infinite), and the largest x the rows
    with a = 0 allow (``|b| x <= c``)."""
    moving = np.abs(a) > a_zero
    safe = np.where(moving, a, 1.0)
    # -c <= a u + b x <= c  ->  (-c - b x) / a <= u <= (c - b x) / a for a > 0, swapped for a < 0
    with np.errstate(over="ignore"):  # a bound beyond the floats: none (inf)
        p0, p1 = -c / safe, -b / safe  # the bound from -c
        q0, q1 = c / safe, -b / safe  # the bound from +c
    pos = a > 0.0
    lo0 = np.where(moving, np.where(pos, p0, q0), -np.inf)
    lo1 = np.where(moving, p1, 0.0)
    hi0 = np.where(moving, np.where(pos, q0, p0), np.inf)
    hi1 = np.where(moving, q1, 0.0)
    still = ~moving & (b != 0.0)  # |a| <= A_ZERO: the row bounds x alone
    with np.errstate(over="ignore"):  # a tiny curvature: no bound (inf)
        xcap = np.where(still, c / np.where(still, np.abs(b), 1.0), np.inf).min(axis=1) if a.shape[1] else \
            np.full(a.shape[0], np.inf)
    return lo0, lo1, hi0, hi1, xcap


def static_xmax(lo0, lo1, hi0, hi1) -> np.ndarray:
    """Per grid point the largest x >= 0 with L(x) <= H(x): every pair lower <= upper bound,
    ``lo0_k + lo1_k x <= hi0_l + hi1_l x`` (the maximum velocity curve of the acceleration rows)."""
    n, m = lo0.shape
    out = np.full(n, np.inf)
    for k in range(m):
        for l in range(m):
            d0 = hi0[:, l] - lo0[:, k]  # need d0 + d1 x >= 0
            d1 = hi1[:, l] - lo1[:, k]
            with np.errstate(invalid="ignore", divide="ignore"):
                lim = np.where(d1 < 0.0, d0 / np.where(d1 < 0.0, -d1, 1.0), np.inf)
            lim = np.where(np.isnan(d0) | np.isinf(d0), np.inf, lim)
            out = np.minimum(out, lim)
    return np.maximum(out, 0.0)


def tangents(s, q):
    """The per-block definition :func:`redundpost.path.topp.block_tangents` computes for all blocks
    at once: ``dq/ds`` of one block's samples, the median of the centred and the two one-sided
    parabolas from the third point to the third last, the centred one (``topp.derivatives``) elsewhere."""
    from redundpost.path.topp import derivatives
    s = np.asarray(s, dtype=float)
    q = np.asarray(q, dtype=float).reshape(len(s), -1)
    d1 = derivatives(s, q)[0]
    if len(s) < 4:
        return d1
    h0, h1 = (s[1:-1] - s[:-2])[:, None], (s[2:] - s[1:-1])[:, None]
    left = ((h1 / (h0 * (h0 + h1))) * q[:-2] - ((h0 + h1) / (h0 * h1)) * q[1:-1]
            + ((2 * h1 + h0) / (h1 * (h0 + h1))) * q[2:])
    right = (-((2 * h0 + h1) / (h0 * (h0 + h1))) * q[:-2] + ((h0 + h1) / (h0 * h1)) * q[1:-1]
             - (h0 / (h1 * (h0 + h1))) * q[2:])
    lo = np.full_like(q, np.nan)
    hi = np.full_like(q, np.nan)
    lo[2:] = left
    hi[:-2] = right
    out = d1.copy()
    inner = slice(2, len(s) - 2)
    out[inner] = np.median(np.stack([lo[inner], d1[inner], hi[inner]]), axis=0)
    return out


def monotone(s, y, m):
    """Fritsch-Carlson limits of one block's tangents ``m`` of samples ``y`` at ``s``."""
    s = np.asarray(s, dtype=float)
    y = np.asarray(y, dtype=float)
    out = np.array(m, dtype=float)
    if len(s) < 2:
        return out
    d = np.diff(y) / np.diff(s)
    left = np.concatenate([[d[0]], d])
    right = np.concatenate([d, [d[-1]]])
    flat = (left * right <= 0.0) | (out * right < 0.0)
    out = np.where(flat, 0.0, out)
    bound = 3.0 * np.minimum(np.abs(left), np.abs(right))
    return np.clip(out, -bound, bound)


def block_tangents(s, Y, bounds, col=None):
    """Per block the tangents of :func:`tangents` (a block of two points: its chord) and, in column
    ``col``, :func:`monotone`'s limits; per step (start, end) as ``topp.block_tangents`` returns them."""
    n = len(s)
    m0 = np.zeros((n - 1, Y.shape[1]))
    m1 = np.zeros((n - 1, Y.shape[1]))
    for j0, j1 in zip(bounds[:-1], bounds[1:]):
        seg = np.arange(j0, j1 + 1)
        d1 = tangents(s[seg], Y[seg]) if len(seg) >= 3 else \
            np.tile((Y[j1] - Y[j0]) / (s[j1] - s[j0]), (len(seg), 1))
        if col is not None:
            d1[:, col] = monotone(s[seg], Y[seg, col], d1[:, col])
        m0[j0:j1], m1[j0:j1] = d1[:-1], d1[1:]
    return m0, m1
