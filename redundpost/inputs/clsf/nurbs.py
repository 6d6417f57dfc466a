"""B-splines of NX's ``NURBS/`` moves: the knot vector NX leaves implicit, de Boor's evaluation, and
chords within a tolerance (SI: m).

NX writes ``NURBS/``, then ``KNOT/`` lines (one list of k knots, possibly over several lines), then
m ``CNTRL/x,y,z`` lines; the move's start (the point before it) is the first control point, so
there are n = m + 1 control points. The knots listed are those after the start's: the interior
knots and the end knot once, the list ending at 1.0. With both ends clamped (the curve starts at
the point before and ends at the last ``CNTRL``) the full knot vector is
``[0] * (p + 1) + listed + [listed[-1]] * p``, whose length n + p + 1 gives the degree
p = n - k = m + 1 - k. NX's own files have m = k + 2 throughout (cubics).
"""

from __future__ import annotations

import numpy as np


def degree(controls: int, knots: int) -> int:
    """The degree of a spline with ``controls`` points (the start included) and ``knots`` listed."""
    return controls - knots


def knot_vector(listed: list[float], p: int) -> np.ndarray:
    """The full clamped knot vector from NX's list (module docstring)."""
    return np.array([0.0] * (p + 1) + list(listed) + [listed[-1]] * p)


def de_boor(u: float, knots: np.ndarray, points: np.ndarray, p: int) -> np.ndarray:
    """The point of the B-spline of degree ``p`` at parameter ``u`` (de Boor's algorithm)."""
    n = len(points)
    # the span k with knots[k] <= u < knots[k + 1], the last non-empty span at the end
    k = int(np.searchsorted(knots, u, side="right")) - 1
    k = min(max(k, p), n - 1)
    d = [points[j + k - p].astype(float).copy() for j in range(p + 1)]
    for r in range(1, p + 1):
        for j in range(p, r - 1, -1):
            left, right = knots[j + k - p], knots[j + 1 + k - r]
            alpha = 0.0 if right == left else (u - left) / (right - left)
            d[j] = (1.0 - alpha) * d[j - 1] + alpha * d[j]
    return d[p]


def chords(knots: np.ndarray, points: np.ndarray, p: int, tol: float, max_depth: int = 30) -> list[np.ndarray]:
    """Points along the spline after its start, its end last, such that the curve stays within
    ``tol`` of the polyline: each knot span is halved until the curve at the quarter, middle and
    three-quarter parameters of a piece lies within ``tol`` of its chord."""
    spans = sorted(set(float(u) for u in knots[p:len(points) + 1]))
    out: list[np.ndarray] = []

    def split(u0: float, p0: np.ndarray, u1: float, p1: np.ndarray, depth: int) -> None:
        probes = [(u0 + f * (u1 - u0)) for f in (0.25, 0.5, 0.75)]
        worst = max(_distance_to_chord(de_boor(u, knots, points, p), p0, p1) for u in probes)
        if worst <= tol or depth >= max_depth:
            out.append(p1)
            return
        um = 0.5 * (u0 + u1)
        pm = de_boor(um, knots, points, p)
        split(u0, p0, um, pm, depth + 1)
        split(um, pm, u1, p1, depth + 1)

    previous = de_boor(spans[0], knots, points, p)
    for u0, u1 in zip(spans, spans[1:]):
        end = de_boor(u1, knots, points, p)
        split(u0, previous, u1, end, 0)
        previous = end
    return out


def _distance_to_chord(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    L2 = float(ab @ ab)
    t = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((q - a) @ ab) / L2))
    return float(np.linalg.norm(q - (a + t * ab)))
