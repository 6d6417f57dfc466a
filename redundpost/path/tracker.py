"""The programmed path of a program and the deviation of TCP poses from it.

Used by ``redundpost verify`` and by the report's check of the emitted program: both ask, for
poses in path order, how far each lies from the path the G-code programs, in position (m) and in
orientation (rad). The geometry is re-derived here from the :class:`Segment` data (not taken from
the sampler), so a check through this module is independent of the sampler's code.

Path pieces (per segment, progress ``u`` in [0, 1]; ``p0``, ``p1`` start/end position, m):

- line and rapid (G1, G0): ``p(u) = p0 + u (p1 - p0)``. Rapid moves are part of the path: the
  sampler moves G0 blocks along the straight Cartesian line too, and the emitted program follows
  them. Nearest point: ``u = clamp((x - p0).d / |d|^2, 0, 1)``, ``d = p1 - p0``.
- arc (G2/G3 in G17 XY / G18 ZX / G19 YZ, helical, multi-turn): in the right-handed frame
  ``(e_i, e_j, e_n)`` of the plane (e_n the normal axis; counter-clockwise seen down +e_n is
  positive), centre ``c`` moved to the start's height along e_n,
  ``p(u) = c + r(u) (cos th(u) e_i + sin th(u) e_j) + u dh e_n``, ``th = th0 + u dth``,
  ``r(u) = r0 + u (r1 - r0)``, ``dth`` the signed sweep (a full circle when start and end angle
  coincide) plus ``2 pi turns``, ``dh`` the rise along e_n. Nearest point: ``g(u) = |p(u) - x|^2``
  is minimised by Newton steps on ``g'(u) = 0`` (step at most a quarter turn, ``u`` clamped to
  [0, 1]) from one start per turn where ``th(u)`` equals the point's polar angle (the exact answer
  for a planar arc), and from both ends; the smallest distance wins. The compiled kernel tries only
  the turns that can hold it: ``g(u) >= (r(u) - rho)^2 + (u dh - H)^2`` (``rho``, ``H`` the point's
  distance from the axis and height), a convex quadratic, so the turns are tried outward from the
  one holding its minimum until one's least bound is no nearer than the best found (a few turns
  per pose whatever the turn count; the numpy reference tries them all).
- point (start block, dwell, rotation-only block of less than 1e-9 m): ``p(u) = p0``.

Orientation at progress ``u``: ``R(u) = R0 exp(u [w]x)``, ``w = log3(R0^T R1)`` (the slerp on the
shortest rotation, the rotation fraction equal to the path-length fraction, as the sampler does).
The orientation deviation of a pose ``R`` from segment point ``u`` is the angle of ``R(u)^T R``.
On a point segment the position is constant, so ``u`` is the nearest orientation along the
geodesic: with ``M = R0^T R``, ``K = [w/|w|]x``, ``tr(exp(-phi K) M) = tr M - a sin phi +
b (1 - cos phi)`` (``a = tr(K M)``, ``b = tr(K^2 M)``) is largest at ``phi = atan2(-a, -b)``,
else at the nearer end of ``[0, |w|]``.

Position and orientation at one path point: on a segment that moves and turns, the point nearest
in position is not where the pose is when the tool axis turns quickly over a short move (NX
5-axis: 5.7 deg over 0.047 mm, where 3 um of allowed lag along the path reads as 0.36 deg at the
nearest point). From the nearest ``u0`` the point is moved to the least of
``f(u) = (|p(u) - x| / tie_m)^2 + (angle(u) / tol_rad)^2`` (the caller's position and
orientation tolerances weigh the two): up to six Newton steps on ``f'(u) = 0`` within
``|u - u0| len <= tie_m sqrt(f(u0))`` (farther, the position term alone exceeds ``f(u0)``), with
``h = 4 sin^2(angle / 2)`` the squared distance of the orientations (``|R(u) - R|^2 / 2``, the
tool axis ``|z(u) - z|^2``: no cancellation near 0), ``angle = 2 asin(sqrt(h) / 2)`` and
``(angle^2)' = (angle / sin angle) h'``; the point is kept only where ``f`` is less than at
``u0``. Both deviations are then read there: a pose within both tolerances of one path point
passes, and no pose passes on a position from one point and an orientation from another. Where
``u`` is read from the reference instead (the continuity rule below: a closed segment's start =
end point, near a segment's end), the nearest distance stays and ``u`` is not moved.

Which segments a pose is measured against: the caller says, per pose, the source lines
``[lo, hi]`` it lies between (convert's check knows the block each written pose comes from; verify
places the blocks with its coverage cursor). That is exact where the path retraces itself and needs
no search. Several of those segments may be about as near (a corner, a rotation-only block between
two lines): the reported deviations are the pair of the segment (among those within ``tie_m`` of
the nearest) with the least ``f``, so a pose turning on the spot at a corner is measured against
the rotation-only block, not the end of the line before it. ``tie_m`` is the
caller's path tolerance (verify's and convert's check pass theirs; 0.1 mm when none is given): a
segment farther than that beyond the nearest is not where the pose is. With 0.1 mm, a block
0.068 mm into the line after a rotation-only block at a corner, on the line within 1 um, was
placed on the rotation-only block by a hair's smaller angle, and verify's progress check saw it
0.045 mm behind the block before it (the puma seam weld, tests/e2e/test_start_from_home.py).

Continuity: where the path comes back to a place (a 180 deg reversal along a line, a drill's feed
and retract over the same points, the line before a tangential full circle running 3 um beside
the circle's last stretch), a pose lies within ``tie_m`` of several passes, and the nearest or the
latest of them is not where the program is. The choice among the tied segments is continuous along
the path from the reference: the path length ``s_ref`` where the last located block was placed
and its position ``x_ref`` (verify's blocks; every pose where the caller does not say which are
blocks). First the tied segments in the window ``s_ref - tie_m <= s <= s_ref + 2 |x - x_ref| +
4 tie_m`` (``s = s0 + u len``): the emitter writes a block at every programmed end, so the path
between two consecutive blocks lies within one segment and is about as long as their distance (at
most twice it on an arc of up to 217 deg; at a block within ``tie_m`` of a reversal point, the way
there and back is within the ``4 tie_m``). When none lies in the window, all tied segments (a block
out of place: behind, or further ahead than it can have moved), and among them the one nearest
the reference along the path, so the progress check reports the step it makes. Among those the
least angle, then the least path length (every one within ``tie_m`` of it: the first place ahead
where the pose lies, so a pose where the path passes twice is on the pass it reaches first), then
the nearest, then the latest. Where the nearest ``u`` says nothing about the place it is read from
the reference, as the progress check reads it: at a closed segment's start = end point (within
``tie_m`` of both) ``u = 1`` once the reference is past the segment's middle, else 0; within
``tie_m`` of the end only, a ``u < 0.5`` is 1; on an arc of more than one turn, behind the
reference, ``s`` is the reference itself as far as the arc reaches (its positions repeat). Before
the first block there is no reference and every tied segment is in the window. The reported
deviations do not depend on the choice: the pair of least ``f`` among all tied segments.

Streaming: lines never decrease from call to call, so segments before the lowest line asked for
are dropped and memory stays flat in program length. The program may come with
:class:`~redundpost.program.Moves` runs (the front end's columns of straight moves): their rows are
prepared from the columns, never as Segment objects.

Compiled: the per-segment geometry above is prepared with numpy (once per segment), the per-pose
work (distance, Newton on arcs, orientation, the choice among the candidates) is one C call per
batch of poses (``redundpost/native/pathdist.c``), in the order of the numpy functions at the end
of this module, which stay as its reference (``PathTracker(..., compiled=False)``, the tests'
oracle). The two agree to rounding, not bit for bit: numpy's stacked 3x3 products go through BLAS
(fused multiply-adds, the kernel picked for the CPU at run time), the C code does not, so its
results are also the same on every machine. The orientation is computed only for the candidates
within ``tie_m`` of the nearest: the others count as infinity in every comparison.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from redundpost import native
from redundpost.errors import UsageError
from redundpost.path.postures import PENDING
from redundpost.program import Event, Moves, Segment
from redundpost.rotations import abc_to_matrix, log3, orientation_angle, skew

_EPS_LEN = 1e-9  # m: segments moving less than this are points (the sampler's rotation-only rule)
_NEWTON_STEPS = 8
_LOAD_BATCH = 64  # segments prepared per numpy pass
_LOCATE_CHUNK = 4096  # poses per compiled call (signals are handled between calls)
TIE_M = 1e-4  # m: the tie band when the caller gives no path tolerance
TIE_RAD = math.radians(0.1)  # rad: the orientation's weight when the caller gives no tolerance (as TIE_M to 0.1 mm)
_ANGLE_TIE = 1e-9  # rad (and m): candidates this close in angle (then distance) count as equal
_REFINE_STOP = 1e-10  # the combined Newton stops once a step moves the point by this many tolerances,
_REFINE_FIRST = 1e-5  # or its first step from an angle below 1e-4 rad by this many (pathdist.c REFINE_FIRST)


@dataclass(frozen=True)
class Location:
    """Where poses lie on the programmed path (arrays aligned with the poses)."""

    position_m: np.ndarray  # (m,) distance to the nearest path point, m
    orientation_rad: np.ndarray  # (m,) angle to the programmed orientation there, rad
    line: np.ndarray  # (m,) source line of the segment the pose lies on
    u: np.ndarray  # (m,) progress in [0, 1] along it (on a rotation-only point: the rotation fraction)
    segment: np.ndarray  # (m,) index of that segment in the program's motion segments, 0-based
    s_m: np.ndarray  # (m,) path length from the program start to the pose's nearest point, m
    point: np.ndarray  # (m,) bool: the segment does not move the position (start, dwell, rotation only)
    theta_rad: np.ndarray  # (m,) the segment's rotation angle, rad
    repeats: np.ndarray  # (m,) bool: an arc of more than one turn (positions repeat, u is ambiguous)
    length_m: np.ndarray  # (m,) length of that segment, m
    to_end_m: np.ndarray  # (m,) distance of the pose to that segment's end position, m
    to_start_m: np.ndarray  # (m,) distance of the pose to that segment's start position, m


@dataclass(frozen=True)
class Located:
    """Poses located on the programmed path, as the tracker found them: row ``j`` (m,) of the
    segment window ``segs`` (whose row 0 is the program's segment ``base``) at progress ``u``
    (m,), positions ``p`` (m, 3) m, deviations ``position_m`` / ``orientation_rad`` (m,). What
    the compiled progress check reads (:meth:`redundpost.quality.motion.ProgressCheck.feed_rows`);
    :meth:`location` gives the full :class:`Location`."""

    tracker: "PathTracker"
    p: np.ndarray
    position_m: np.ndarray
    orientation_rad: np.ndarray
    j: np.ndarray
    u: np.ndarray
    segs: "_Segs"
    base: int

    @property
    def line(self) -> np.ndarray:
        """(m,) source line of the segment each pose lies on."""
        return self.segs.a["line"][self.j]

    def location(self) -> Location:
        return self.tracker._location(self.p, self.position_m, self.orientation_rad, self.j, self.u,
                                      self.segs, self.base)


_COLUMNS = {"p0": (0, 3), "d": (3, 6), "dd": (6, None), "R0": (7, 16), "RK": (16, 25), "RKK": (25, 34),
            "theta": (34, None), "arc_f": (35, None), "point_f": (36, None), "base": (37, 40), "ei": (40, 43),
            "ej": (43, 46), "en": (46, 49), "r0": (49, None), "dr": (50, None), "th0": (51, None),
            "dth": (52, None), "dh": (53, None)}
"""The columns of a row as the compiled kernel reads them (redundpost/native/pathdist.c): name ->
(first, end) of a vector / matrix (3x3 row-major), (column, None) of a number."""
_PACKED_WIDTH = 54
_EXTRA = ("line", "length", "s0", "p1", "arc", "point")
"""Per-segment arrays kept beside the packed rows (lines, lengths, path length before, end point,
the flags as booleans)."""


_locate = native.function("rp_path_locate", None, native.F64, native.INT, native.F64, native.F64, native.INT,
                          native.I64, native.I64, native.DOUBLE, native.DOUBLE, native.DOUBLE, native.INT, native.F64,
                          native.F64, native.F64, native.U8, native.F64, native.F64, native.F64, native.I64,
                          native.F64)
"""_locate(G, n, p, R, m, first, last, tie, ori_tol, angle_tie, axis_only, s0, length, p1, is_ref, ref, dmin, amin,
choice, u): per pose the nearest distance, least tied angle, chosen row and its progress, the choice
continuous from the reference ``ref`` = [has_ref, s, x (3)] (redundpost/native/pathdist.c)."""
_windows = native.function("rp_line_windows", native.INT, native.I64, native.INT, native.I64, native.I64,
                           native.INT, native.I64, native.I64)
"""_windows(lines, n, lo, hi, m, first, last) -> min(first): each pose's candidate rows [first, last)
(the searchsorted expressions of :meth:`PathTracker._nearest`, redundpost/native/pathdist.c)."""


class _Segs:
    """Geometry of consecutive segments: the packed rows ``G`` (n, 54) the kernel reads and the
    arrays of :data:`_EXTRA`; ``a`` names every field (the packed ones as views of ``G``)."""

    def __init__(self, G: np.ndarray, extra: dict[str, np.ndarray]) -> None:
        self.G, self.extra = G, extra
        n = len(G)
        a = dict(extra)
        for name, (lo, hi) in _COLUMNS.items():
            if hi is None:
                a[name] = G[:, lo]
            elif hi - lo == 9:
                a[name] = G[:, lo:hi].reshape(n, 3, 3)
            else:
                a[name] = G[:, lo:hi]
        self.a = a

    def __len__(self) -> int:
        return len(self.G)

    @classmethod
    def prepare(cls, segs: list[Segment]) -> "_Segs":
        """The rows of Segment objects."""
        kinds = [s.kind for s in segs]
        return cls.from_columns(
            np.array([s.start for s in segs], dtype=float).reshape(-1, 6),
            np.array([s.end for s in segs], dtype=float).reshape(-1, 6),
            np.array([k in ("start", "dwell") for k in kinds], dtype=bool),
            np.array([k == "arc" for k in kinds], dtype=bool),
            np.array([s.normal for s in segs], dtype=np.int64),
            np.array([s.center if s.center is not None else (0.0, 0.0, 0.0) for s in segs], dtype=float).reshape(-1, 3),
            np.array([s.clockwise for s in segs], dtype=bool),
            np.array([s.turns for s in segs], dtype=float),
            np.array([s.line for s in segs], dtype=np.int64))

    @classmethod
    def from_moves(cls, mv: Moves) -> "_Segs":
        """The rows of a run of straight moves, straight from its columns (no Segment objects;
        the values those Segments would carry: normal z, no centre, no turns)."""
        n = len(mv)
        no = np.zeros(n, dtype=bool)
        return cls.from_columns(np.asarray(mv.start, dtype=float).reshape(-1, 6),
                                np.asarray(mv.end, dtype=float).reshape(-1, 6), no, no,
                                np.full(n, 2, dtype=np.int64), np.zeros((n, 3)), no, np.zeros(n),
                                np.asarray(mv.line, dtype=np.int64).reshape(n))

    @classmethod
    def from_columns(cls, start: np.ndarray, end: np.ndarray, fixed: np.ndarray, is_arc: np.ndarray,
                     normal: np.ndarray, center: np.ndarray, cw: np.ndarray, turns: np.ndarray,
                     line: np.ndarray) -> "_Segs":
        """Rows from per-segment columns: poses (n, 6), ``fixed`` (start, dwell: the end is the
        start), ``is_arc``, the arc's ``normal`` axis, ``center`` (n, 3), ``cw``, ``turns``, ``line``."""
        end = np.where(fixed[:, None], start, end)
        p0, p1 = start[:, :3], end[:, :3]
        R0 = abc_to_matrix(start[:, 3], start[:, 4], start[:, 5])
        R1 = abc_to_matrix(end[:, 3], end[:, 4], end[:, 5])
        w = log3(np.swapaxes(R0, 1, 2) @ R1)
        theta = np.linalg.norm(w, axis=1)
        K = skew(w / np.where(theta > 0, theta, 1.0)[:, None])
        RK = R0 @ K
        d = p1 - p0
        n = len(line)
        eye = np.eye(3)
        ei, ej, en = eye[(normal + 1) % 3], eye[(normal + 2) % 3], eye[normal]
        base = center + ((p0 - center) * en).sum(1, keepdims=True) * en
        v0, v1 = p0 - base, p1 - base
        x0, y0 = (v0 * ei).sum(1), (v0 * ej).sum(1)
        x1, y1 = (v1 * ei).sum(1), (v1 * ej).sum(1)
        r0, r1 = np.hypot(x0, y0), np.hypot(x1, y1)
        th0, th1 = np.arctan2(y0, x0), np.arctan2(y1, x1)
        sweep = np.mod(np.where(cw, th0 - th1, th1 - th0), 2 * np.pi)
        sweep = np.where(sweep < 1e-12, 2 * np.pi, sweep) + 2 * np.pi * turns
        dth = np.where(cw, -sweep, sweep)
        dh = (d * en).sum(1)
        length = np.where(is_arc, np.hypot(0.5 * (r0 + r1) * dth, dh), np.linalg.norm(d, axis=1))
        point = length <= _EPS_LEN
        arc = is_arc & ~point
        d = np.where(point[:, None], 0.0, d)
        G = np.empty((n, _PACKED_WIDTH))
        values = dict(p0=p0, d=d, dd=(d * d).sum(1), R0=R0, RK=RK, RKK=RK @ K, theta=theta, arc_f=arc,
                      point_f=point, base=base, ei=ei, ej=ej, en=en, r0=r0, dr=r1 - r0, th0=th0, dth=dth, dh=dh)
        for name, (lo, hi) in _COLUMNS.items():
            G[:, lo if hi is None else slice(lo, hi)] = values[name] if hi is None else values[name].reshape(n, -1)
        length = np.where(point, 0.0, length)
        extra = dict(line=line.reshape(n), length=length, p1=np.ascontiguousarray(p1), arc=arc, point=point,
                     s0=np.cumsum(length) - length)  # s0: path length before each segment, m (shifted by the tracker)
        return cls(G, extra)

    @classmethod
    def join(cls, first: "_Segs | None", second: "_Segs") -> "_Segs":
        if first is None or not len(first):
            return second
        return cls(np.concatenate([first.G, second.G]),
                   {k: np.concatenate([first.extra[k], second.extra[k]]) for k in _EXTRA})

    def take(self, sl: slice) -> "_Segs":
        return _Segs(np.ascontiguousarray(self.G[sl]), {k: v[sl] for k, v in self.extra.items()})


class PathTracker:
    """Programmed path of a program (its motion segments, in order) and deviation of poses from it.

    ``items`` is the interpreter's stream (events are skipped; Moves runs taken as columns), read
    lazily as the lines asked for grow. Call :meth:`deviation_on_lines` repeatedly with consecutive batches of poses.
    """

    def __init__(self, items: Iterable[Segment | Event | Moves], tie_m: float | None = None, axis_only: bool = False,
                 compiled: bool = True, tol_rad: float | None = None) -> None:
        """``tie_m``: the path tolerance (m) within which of the nearest segment the least angle
        chooses (module docstring); None: ``TIE_M``. ``tol_rad``: the orientation tolerance (rad)
        that weighs the orientation against the position (``tie_m``) where both are measured at
        one path point (module docstring); None: ``TIE_RAD``."""
        self._items: Iterator[Segment | Event | Moves] = iter(items)
        self._compiled = compiled  # False: the numpy reference (the tests' oracle for the C kernel)
        self._axis_only = axis_only  # orientation deviation of the tool axis only (free spin)
        self._tie = TIE_M if tie_m is None else float(tie_m)
        self._ori_tol = TIE_RAD if tol_rad is None else float(tol_rad)
        if not (self._tie > 0 and self._ori_tol > 0):
            raise UsageError(f"the path tracker's tolerances must be positive (got {self._tie} m, {self._ori_tol} rad)")
        self._segs: _Segs | None = None
        self._base = 0  # global index of self._segs row 0
        self._base_then = 0  # the same before the last call's drop
        self._loaded = 0  # global index one past the last loaded segment
        self._done = False
        self._length = 0.0  # path length of the segments loaded so far, m
        self._ref = np.zeros(5)  # [has_ref, s, x (3)]: path length (m) where the last reference pose was
        # placed, and its position (m)

    # --- segment window ---------------------------------------------------------------------
    def _load_until(self, end: int) -> None:
        """Read segments until ``end`` (global index) are loaded or the program ends."""
        while self._loaded < end and not self._done:
            raw: list[Segment] = []
            run: Moves | None = None
            pending = False
            for item in self._items:
                if item is PENDING:  # a joint move from the solved posture, not resolved yet: later
                    pending = True
                    break
                if isinstance(item, Moves):
                    if len(item):
                        run = item
                        break
                elif isinstance(item, Segment):
                    raw.append(item)
                    if len(raw) >= _LOAD_BATCH:
                        break
            else:
                self._done = True
            for new in ([_Segs.prepare(raw)] if raw else []) + ([_Segs.from_moves(run)] if run is not None else []):
                new.a["s0"] += self._length
                self._length += float(new.a["length"].sum())
                self._segs = _Segs.join(self._segs, new)
                self._loaded += len(new)
            if pending:
                return

    def _drop_before(self, index: int) -> None:
        """Forget segments before global ``index`` (done in steps, so arrays are not copied often)."""
        if self._segs is not None and index - self._base >= 4 * _LOAD_BATCH:
            self._segs = self._segs.take(slice(index - self._base, None))
            self._base = index

    # --- public API ---------------------------------------------------------------------------
    def deviation_on_lines(self, p: np.ndarray, R: np.ndarray, lo: np.ndarray,
                           hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For poses (p (m,3) m, R (m,3,3)) and their source lines: distance (m) to the nearest
        point of the segments with source lines in ``[lo_i, hi_i]`` (at least the first segment at
        or after ``lo_i``), and the rotation angle (rad) between R and the programmed orientation
        there. Lines must not decrease from call to call."""
        dmin, amin, _, _, _ = self._nearest(p, R, lo, hi, slice(None))
        return dmin, amin

    def locate_on_lines(self, p: np.ndarray, R: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> "Location":
        """As :meth:`deviation_on_lines`, with where on the path each pose lies (:class:`Location`:
        the segment of least orientation angle among those within ``tie_m`` of the nearest, its
        progress, and the path length up to that point)."""
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        dmin, amin, j, u, s = self._nearest(p, R, lo, hi, slice(None))
        return self._location(p, dmin, amin, j, u, s)

    def locate_rows(self, p: np.ndarray, R: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    rows: slice) -> tuple[np.ndarray, np.ndarray, "Located"]:
        """:meth:`deviation_on_lines` of every pose, with where the poses ``rows`` lie
        (:class:`Located`: verify locates its blocks, the midpoints between them need only their
        deviations). The blocks ``rows`` alone are the references of the continuity rule (a
        midpoint, off the path by its chord, is placed from the block before it but places
        nothing after it)."""
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        dmin, amin, j, u, s = self._nearest(p, R, lo, hi, rows)
        return dmin, amin, Located(self, np.ascontiguousarray(p[rows]), dmin[rows], amin[rows],
                                   np.ascontiguousarray(j[rows]), np.ascontiguousarray(u[rows]), s, self._base_then)

    def _location(self, p: np.ndarray, dmin: np.ndarray, amin: np.ndarray, j: np.ndarray, u: np.ndarray,
                  s: "_Segs", base: int | None = None) -> "Location":
        lines = s.a["line"]
        return Location(dmin, amin, lines[j], u, (self._base_then if base is None else base) + j,
                        s.a["s0"][j] + u * s.a["length"][j], s.a["point"][j], s.a["theta"][j],
                        s.a["arc"][j] & (np.abs(s.a["dth"][j]) > 2 * np.pi + 1e-9), s.a["length"][j],
                        np.linalg.norm(p - s.a["p1"][j], axis=1), np.linalg.norm(p - s.a["p0"][j], axis=1))

    def _nearest(self, p: np.ndarray, R: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 refs: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, "_Segs"]:
        """dmin, amin, the chosen row j of the window s and its progress u, and s (the window
        before the rows that are no longer needed are dropped; its row 0 is ``_base_then``).
        The poses ``refs`` are the references of the continuity rule (module docstring)."""
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        is_ref = np.zeros(len(p), dtype=np.uint8)
        is_ref[refs] = 1
        R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
        lo, hi = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
        top = int(hi.max())
        # every segment of line ``top`` (a joint move is many pieces of one line): until one of a
        # later line is loaded, or the end
        while not self._done and (self._segs is None or not len(self._segs) or self._segs.a["line"][-1] <= top):
            loaded = self._loaded
            self._load_until(self._loaded + _LOAD_BATCH)
            if self._loaded == loaded and not self._done:  # PENDING: a joint move not resolved yet comes next
                if self._segs is not None and len(self._segs) and self._segs.a["line"][-1] >= top:
                    break  # it belongs to a later line: line ``top`` is complete
                raise AssertionError(f"the programmed path up to line {top} is not known yet (a joint move "
                                     f"from the solved posture before it is not resolved)")
        if self._segs is None or not len(self._segs):
            raise UsageError("the source program has no motion segments to measure against")
        s = self._segs
        lines = s.a["line"]
        if self._compiled:  # the same windows in one C pass (rp_line_windows)
            lo, hi = np.ascontiguousarray(lo), np.ascontiguousarray(hi)
            first, last = np.empty(len(lo), np.int64), np.empty(len(lo), np.int64)
            least = _windows(np.ascontiguousarray(lines), len(lines), lo, hi, len(lo), first, last)
        else:
            first = np.searchsorted(lines, lo, "left")
            last = np.maximum(np.searchsorted(lines, hi, "right"), first + 1)  # at least one candidate
            first = np.minimum(first, len(lines) - 1)
            last = np.minimum(last, len(lines))
            least = int(first.min())
        if self._compiled:
            P, Rc = np.ascontiguousarray(p), np.ascontiguousarray(R)
            m = len(P)
            dmin, amin, u = np.empty(m), np.empty(m), np.empty(m)
            j = np.empty(m, dtype=np.int64)
            first, last = np.ascontiguousarray(first, dtype=np.int64), np.ascontiguousarray(last, dtype=np.int64)
            # in chunks of poses, so a signal is handled between calls (the reference ``_ref`` carries
            # over from chunk to chunk as from pose to pose)
            for c in range(0, m, _LOCATE_CHUNK):
                k = slice(c, min(c + _LOCATE_CHUNK, m))
                _locate(s.G, len(s), P[k], Rc[k], k.stop - k.start, first[k], last[k], self._tie, self._ori_tol, _ANGLE_TIE,
                        int(self._axis_only), s.a["s0"], s.a["length"], s.a["p1"], is_ref[k], self._ref,
                        dmin[k], amin[k], j[k], u[k])
        else:
            dmin, amin, j, u = self._reference(s, p, R, first, last, is_ref)
        self._base_then = self._base
        self._drop_before(self._base + int(least))
        return dmin, amin, j, u, s

    def _reference(self, s: _Segs, p: np.ndarray, R: np.ndarray, first: np.ndarray, last: np.ndarray,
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
            key_s = np.where(ok, np.abs(sc - s_ref) if has_ref and not ahead else sc, np.inf)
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


# --------------------------------------------------------------------------------------------
# geometry, vectorised over (poses, segments): the numpy reference of redundpost/native/pathdist.c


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
