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
least angle, then the least distance along the path from the reference (every one within
``tie_m`` of it: the first place ahead where the pose lies, so a pose where the path passes twice
is on the pass it reaches first, and a pose just past a reversal point, as far behind the
reference on the way there as ahead of it on the way back, stays on the way back), then the
nearest, then the latest. Where the nearest ``u`` says nothing about the place it is read from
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
batch of poses (``redundpost/native/pathdist.c``); its numpy reference, compared within rounding,
is ``tests/oracles/tracker.py``. The C code contracts no multiply-add, so its results are the same
on every machine. The orientation is computed only for the candidates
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
from redundpost.rotations import abc_to_matrix, log3, skew

_EPS_LEN = 1e-9  # m: segments moving less than this are points (the sampler's rotation-only rule)
_LOAD_BATCH = 64  # segments prepared per numpy pass
_LOCATE_CHUNK = 4096  # poses per compiled call (signals are handled between calls)
TIE_M = 1e-4  # m: the tie band when the caller gives no path tolerance
TIE_RAD = math.radians(0.1)  # rad: the orientation's weight when the caller gives no tolerance (as TIE_M to 0.1 mm)
_ANGLE_TIE = 1e-9  # rad (and m): candidates this close in angle (then distance) count as equal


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
                 tol_rad: float | None = None) -> None:
        """``tie_m``: the path tolerance (m) within which of the nearest segment the least angle
        chooses (module docstring); None: ``TIE_M``. ``tol_rad``: the orientation tolerance (rad)
        that weighs the orientation against the position (``tie_m``) where both are measured at
        one path point (module docstring); None: ``TIE_RAD``."""
        self._items: Iterator[Segment | Event | Moves] = iter(items)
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
        first, last, least = self._windows(lines, lo, hi)
        dmin, amin, j, u = self._locate_rows(s, p, R, first, last, is_ref)
        self._base_then = self._base
        self._drop_before(self._base + int(least))
        return dmin, amin, j, u, s

    def _windows(self, lines: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Per pose the candidate rows [first, last) of the loaded segments whose line is in
        [lo, hi] (at least one), and the least first row (one C pass, rp_line_windows)."""
        lo, hi = np.ascontiguousarray(lo), np.ascontiguousarray(hi)
        first, last = np.empty(len(lo), np.int64), np.empty(len(lo), np.int64)
        least = _windows(np.ascontiguousarray(lines), len(lines), lo, hi, len(lo), first, last)
        return first, last, least

    def _locate_rows(self, s: _Segs, p: np.ndarray, R: np.ndarray, first: np.ndarray, last: np.ndarray,
                     is_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per pose among its candidate rows: the reported distance and angle, the chosen row and
        its u (module docstring; one C call per batch of poses, redundpost/native/pathdist.c)."""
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
        return dmin, amin, j, u
