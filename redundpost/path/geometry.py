"""Path geometry of the programmed segments: the one copy of the arc maths (the sampler and
``check`` use it; :mod:`redundpost.path.tracker` re-derives its own on purpose, as the independent
check).

Arc in the plane (e_i, e_j) of normal e_n (G17: xy/z, G18: zx/y, G19: yz/x), right-handed so that
counter-clockwise (G3) seen down +e_n is a positive angle, centre ``c`` moved to the start's height:
``p(u) = c + r(u) (cos th(u) e_i + sin th(u) e_j) + u dh e_n``, ``th = th0 + u dth``,
``r(u) = r0 + u (r1 - r0)``, ``dth`` the signed sweep (a full circle where start and end angle
coincide) plus ``2 pi turns``, ``dh`` the helical rise; length ``S = sqrt((r dth)^2 + dh^2)`` with
r the mean radius; curvature ``k = r dth^2 / S^2``. SI units (m, rad).

Blocks (:func:`block_geometry`, per batch of the sampler's block table :data:`TABLE`): start and
end rotation ``R0``, ``R1`` (KUKA ABC), the rotation ``w = log3(R0^T R1)`` of angle ``theta``
(:mod:`redundpost.rotations`), the Rodrigues terms ``R0 K``, ``R0 K^2`` (``K`` the skew matrix of
``w / theta``), ``p0``, ``p1`` (a dwell stays at its start), the path length ``S`` (line or arc
length; the angle for a block that rotates only), entry and exit tangents, the world angular rate
per metre ``kw = R0 w / S`` (rad/m) and which blocks translate, rotate only, are arcs, are kept.
No time law here: speeds and accelerations are :mod:`redundpost.path.timelaw`'s. Computed in C
(``redundpost/native/geometry.c``) except numpy's ``arctan2`` of log3 and the arc rows'
:func:`arc_geometry` (numpy's transcendental functions are not the C library's on every machine:
the C code takes their values from numpy, so the bits are those of the numpy code it replaced).
"""

from __future__ import annotations

import math

import numpy as np

from redundpost.rotations import atan2, sin_cos
from redundpost import native
from redundpost.program import Segment

TABLE = ("start(6)", "end(6)", "centre(3)", "kind", "feed", "duration", "normal", "cw", "turns", "line")
"""Columns of a block table row (22 floats): poses X Y Z (m) A B C (rad), arc centre (m), kind
(:data:`KIND`), feed (m/s, NaN: none), G93 duration (s, NaN: none), arc normal 0/1/2 (G19/G18/G17),
clockwise 0/1, extra full turns, source line."""
KIND = {"rapid": 0, "line": 1, "arc": 2, "dwell": 3}
EPS_LEN = 1e-9  # m: blocks shorter than this do not translate (geometry.c)
EPS_ANG = 1e-9  # rad: rotations smaller than this are none (geometry.c)

GEOMETRY_FIELDS = (("R0", (3, 3)), ("R1", (3, 3)), ("M", (3, 3)), ("v", (3,)), ("sin", ()), ("cos", ()),
                   ("ang", ()), ("arc_len", ()), ("kappa", ()), ("arc_tin", (3,)), ("arc_tout", (3,)),
                   ("theta", ()), ("RK", (3, 3)), ("RKK", (3, 3)), ("p0", (3,)), ("p1", (3,)), ("S", ()),
                   ("t_in", (3,)), ("t_out", (3,)), ("kw", (3,)))
"""The per-block fields of :func:`block_geometry`'s buffer, in the order of
``redundpost/native/geometry.h`` (each a contiguous (n, *shape) float64 run)."""
FLAG_ROWS = ("arc_row", "trans", "rot_only", "is_arc", "keep")
"""Its flag rows (n bytes each), in the order of geometry.h."""

_width = native.function("rp_geometry_width", native.INT)
_rotations = native.function("rp_block_rotations", None, native.F64, native.INT, native.F64, native.U8)
_geometry = native.function("rp_block_geometry", None, native.F64, native.INT, native.F64, native.U8)


def arc_geometry(p0: np.ndarray, p1: np.ndarray, center: np.ndarray, normal: np.ndarray, cw: np.ndarray,
                  turns: np.ndarray) -> dict[str, np.ndarray]:
    """Arc parameters per row (vectorised; also computed, unused, for rows that are not arcs:
    cheap and branch-free). ``normal`` 0/1/2 (G19/G18/G17), ``cw`` bool, ``turns`` extra full turns."""
    eye = np.eye(3)
    ei, ej, en = eye[(normal + 1) % 3], eye[(normal + 2) % 3], eye[normal]
    base = center + ((p0 - center) * en).sum(1, keepdims=True) * en  # centre at the start's height
    d0, d1 = p0 - base, p1 - base
    x0, y0 = (d0 * ei).sum(1), (d0 * ej).sum(1)
    x1, y1 = (d1 * ei).sum(1), (d1 * ej).sum(1)
    r0, r1 = np.hypot(x0, y0), np.hypot(x1, y1)
    th0, th1 = atan2(y0, x0), atan2(y1, x1)
    ccw = np.mod(th1 - th0, 2 * np.pi)
    cwd = np.mod(th0 - th1, 2 * np.pi)
    sweep = np.where(cw, cwd, ccw)
    sweep = np.where(sweep < 1e-12, sweep + 2 * np.pi, sweep) + 2 * np.pi * turns
    dth = np.where(cw, -sweep, sweep)
    dh = ((p1 - p0) * en).sum(1)
    rm = 0.5 * (r0 + r1)
    length = np.hypot(rm * dth, dh)
    kappa = rm * dth * dth / np.maximum(length * length, 1e-300)

    def tangent(th: np.ndarray, r: np.ndarray) -> np.ndarray:
        st, ct = sin_cos(th)
        st, ct = st[:, None], ct[:, None]
        d = (r * dth)[:, None] * (-st * ei + ct * ej) + (r1 - r0)[:, None] * (ct * ei + st * ej)
        d = d + dh[:, None] * en
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)

    return dict(base=base, ei=ei, ej=ej, en=en, r0=r0, r1=r1, th0=th0, dth=dth, dh=dh,
                arc_len=length, kappa=kappa, arc_tin=tangent(th0, r0), arc_tout=tangent(th0 + dth, r1))


def segment_arc(segment: Segment) -> dict[str, float | np.ndarray]:
    """:func:`arc_geometry` of one arc segment, as scalars (vectors for the frame axes)."""
    assert segment.kind == "arc" and segment.center is not None
    a = arc_geometry(np.array([segment.start[:3]]), np.array([segment.end[:3]]), np.array([segment.center]),
                     np.array([segment.normal]), np.array([segment.clockwise]), np.array([float(segment.turns)]))
    return {k: (v[0] if v.ndim == 1 else v[0]) for k, v in a.items()}


def arc_sweep(segment: Segment) -> float:
    """Swept angle in rad (> 0) of an arc segment about its normal, full turns included."""
    return abs(float(segment_arc(segment)["dth"]))


def segment_length(segment: Segment) -> float:
    """TCP path length of a segment in m (helical arc length for arcs, 0 for start/dwell)."""
    if segment.kind in ("line", "rapid"):
        return math.dist(segment.start[:3], segment.end[:3])
    if segment.kind != "arc":
        return 0.0
    return float(segment_arc(segment)["arc_len"])


def arc_extremes(segment: Segment) -> list[tuple[float, float, float]]:
    """The points (m) where an arc reaches the extreme directions of its plane axes, within its sweep."""
    a = segment_arc(segment)
    r, th0, dth = float(a["r0"]), float(a["th0"]), float(a["dth"])
    ei, ej, en, base = a["ei"], a["ej"], a["en"], a["base"]
    sweep, sign = abs(dth), math.copysign(1.0, dth)
    points = []
    for k in range(4):
        quadrant = k * math.pi / 2.0
        along = ((quadrant - th0) * sign) % (2.0 * math.pi)
        if along <= sweep:
            p = base + r * (math.cos(quadrant) * ei + math.sin(quadrant) * ej) + float(a["dh"]) * min(along / sweep, 1.0) * en
            points.append((float(p[0]), float(p[1]), float(p[2])))
    return points



def _arc_rows(tab: np.ndarray, is_arc: np.ndarray) -> dict[str, np.ndarray] | None:
    """:func:`arc_geometry` of the arc rows of ``tab`` (row by row the same numbers), zeros in the
    others (their values are never read: every use is masked by the arc flag); None without arcs."""
    n = len(tab)
    rows = np.flatnonzero(is_arc)
    if not len(rows):
        return None
    if len(rows) == n:
        return arc_geometry(tab[:, 0:3], tab[:, 6:9], tab[:, 12:15], tab[:, 18].astype(np.int64), tab[:, 19] != 0,
                            tab[:, 20])
    sub = arc_geometry(tab[rows, 0:3], tab[rows, 6:9], tab[rows, 12:15], tab[rows, 18].astype(np.int64),
                       tab[rows, 19] != 0, tab[rows, 20])
    out = {}
    for key, v in sub.items():
        full = np.zeros((n, *v.shape[1:]))
        full[rows] = v
        out[key] = full
    return out


def block_geometry(tab: np.ndarray) -> dict[str, np.ndarray]:
    """The geometry of each row of a block table (:data:`TABLE`; module docstring): arrays ``p0``,
    ``p1`` (n, 3) m, ``R0``, ``R1``, ``RK``, ``RKK`` (n, 3, 3), ``theta`` (n,) rad, ``S`` (n,) m
    (rad when rotation only), ``t_in``, ``t_out`` (n, 3) unit tangents, ``kw`` (n, 3) rad/m,
    ``kappa`` (n,) 1/m (arcs), flags ``trans``, ``rot_only``, ``is_arc``, ``keep`` (n,) bool (rows
    of ``flags``, (5, n): :data:`FLAG_ROWS`), and
    the arc parameters of :func:`arc_geometry` (zeros in rows that are not arcs). The float arrays
    are views of one buffer (:data:`GEOMETRY_FIELDS`), filled by two compiled calls."""
    tab = np.ascontiguousarray(tab, dtype=float)
    n = len(tab)
    width = sum(math.prod(shape) for _, shape in GEOMETRY_FIELDS)
    if width != _width():
        raise RuntimeError(f"geometry buffer: {width} fields here, {_width()} in geometry.h")
    buf, flags = np.empty(width * n), np.empty((len(FLAG_ROWS), n), bool)
    g, at = {}, 0
    for name, shape in GEOMETRY_FIELDS:
        size = math.prod(shape) * n
        g[name] = buf[at:at + size].reshape(n, *shape)
        at += size
    f8 = flags.view(np.uint8)
    _rotations(tab, n, buf, f8)
    g["ang"][...] = atan2(g["sin"], g["cos"])  # as rotations.log3 (module docstring)
    arc = _arc_rows(tab, flags[0])
    if arc is None:
        arc = _NO_ARCS(n)
    else:
        rows = flags[0]
        for key in ("arc_len", "kappa", "arc_tin", "arc_tout"):
            g[key][rows] = arc[key][rows]
    _geometry(tab, n, buf, f8)
    out = {k: g[k] for k in ("R0", "R1", "theta", "RK", "RKK", "p0", "p1", "S", "t_in", "t_out", "kw", "kappa")}
    out.update((k, flags[i]) for i, k in enumerate(FLAG_ROWS) if k != "arc_row")
    out["flags"] = flags
    out.update((k, arc[k]) for k in ("base", "ei", "ej", "en", "r0", "r1", "th0", "dth", "dh"))
    return out


def _NO_ARCS(n: int) -> dict[str, np.ndarray]:
    """The arc parameters of a batch without arcs: zeros (never read)."""
    z3, z = np.zeros((n, 3)), np.zeros(n)
    return dict(base=z3, ei=z3, ej=z3, en=z3, r0=z, r1=z, th0=z, dth=z, dh=z)
