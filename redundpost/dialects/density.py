"""Which IPO samples become blocks: the density selectors every dialect uses.

- :class:`EverySelector` keeps one sample per N (global index), every programmed block end and the
  last sample (``--every N``; N = 1 is the dense form, one block per IPO sample).
- :class:`ChordSelector` keeps only the samples needed for joint-linear interpolation between
  kept samples to stay within the tolerance of the desired path (position in m, orientation the
  same number in rad per m: 0.01 mm <-> 1e-5 rad), checked with FK at every dropped sample.
  Programmed block ends and the last sample are always kept.

- :class:`MinBlockMerger` then merges blocks shorter than a minimum duration (at least one IPO
  cycle, whatever the dialect: a block shorter than the clock that sampled it carries a feed word
  that is a ratio of two small numbers, and a controller cannot run it at that feed; a dialect can
  ask for more, a few servo periods of its controller): of two kept samples
  closer than that in time, one is dropped when joint-linear interpolation over the merged block
  stays within the tolerance at every sample it spans (FK, as above). A sample that is not a
  programmed block end is dropped first; a block end only when the remaining neighbour's pose is
  within the tolerance of it too (so the end is still reached, as ``verify`` checks). Never
  dropped: a chunk's first and last kept samples, the samples where the plan comes to rest (a
  corner stop: a controller stops exactly there), a joint move's start and end (its programmed
  joint values are written as they are), and the kept samples on either side of a
  pass-through event (an M word stays between the same motions). A short block whose merge would
  leave the tolerance stays.
- A dialect may also name a floor below which its controller cannot run a block at all (krl: one
  interpolation cycle of the KRC4, ``[output.krl] min_segment_s``). A block still shorter than
  that floor after the merge above gets a second try with the tolerance measured as ``verify``
  measures it, against the path's geometry (:func:`chord_on_path`: the distance of the merged
  chord's poses to the nearest point of the sampled path, and the rotation there) instead of
  against the pose at the same instant: in a ramp from rest, joint-linear interpolation in time
  lags the quadratic start by a T^2 / 8 (18 um for 1 m/s^2 over 12 ms) while staying on the path.
  The same samples are protected. A block that still cannot merge stays (and is counted).
- A dialect whose controller joins the targets by a spline (krl: :class:`TimeSpline`) gets a last
  stage, :class:`SplineRefiner`: the chord test says nothing about a spline, which depends on
  every target of its block (a long segment after a short one overshoots), so samples are kept
  until the spline through the kept ones stays within the tolerance at every sample. Where the
  writers may end a block with an exact stop is :func:`stop_rows`, the same rule for both.
- A dialect whose controller blends every block parabolically (linuxcnc: LinuxCNC 2.9 on blocks
  that move a rotary or U V W letter) gets :class:`BlendSpreader`: such a controller runs a
  block at its speed only if it lasts as long as its fastest axis takes to stop at half its
  acceleration, so a short block the chord selection leaves beside a programmed block end is
  evened out with its neighbour where the chord test allows.

A selector's ``keep(sol, last_chunk)`` returns the boolean mask of the kept samples of one
solution chunk. :class:`Density` is the stage's settings object (checked on construction).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from redundpost import native
from redundpost.dialects.base import TICKS_PER_S
from redundpost.dialects.interpolation import Interpolation, TimeSpline
from redundpost.errors import UsageError

from redundpost.solver.clik import SolutionChunk
from redundpost.machine.model import Machine
from redundpost.rotations import exp3, log3, rotation_angle
from redundpost.machine.chain import compiled_fk


@dataclass(frozen=True)
class Density:
    """How many blocks are written: one per ``every`` IPO samples, or by chord tolerance (mm);
    then blocks shorter than ``min_block_s`` (s, 0: none asked for) or than the IPO cycle
    ``ipo_s`` (s) merged within ``merge_tol_mm`` (the chord tolerance, or half the verdict's path
    tolerance with ``every``)."""

    every: int = 1
    chord_tol_mm: float | None = None
    min_block_s: float = 0.0
    merge_tol_mm: float = 0.005
    ipo_s: float = 0.0
    floor_s: float = 0.0  # the dialect's shortest runnable block, s (0: none); merged on the path's geometry
    model: Interpolation | None = None  # the controller's interpolation, when the blocks are chosen for it (a spline)
    spread: bool = False  # the controller blends parabolically: chord blocks evened out to their need (BlendSpreader)

    @classmethod
    def for_dialect(cls, dialect, machine: Machine, path_tol_mm: float, every: int | None = None,
                    chord_tol_mm: float | None = None, min_block_s: float | None = None,
                    ipo_s: float | None = None) -> "Density":
        """``every`` / ``chord_tol_mm`` as given, else the dialect's default (its fraction of the
        path tolerance as chord tolerance, or every sample); the minimum block duration as given,
        else the machine's ``[output] min_block_s``, else the dialect's; never below the IPO cycle
        ``ipo_s`` (s; None: the machine's)."""
        if every is not None and every != 1 and chord_tol_mm is not None:
            raise UsageError("--every and --chord-tol exclude each other")
        if min_block_s is None:
            table = machine.defaults.output.min_block_s
            min_block_s = table if table is not None else dialect.min_block_s
        if chord_tol_mm is None and every is None:
            chord_tol_mm = dialect.default_chord_tol_mm(path_tol_mm)
        return cls(1 if every is None else every, chord_tol_mm, min_block_s,
                   chord_tol_mm if chord_tol_mm else 0.5 * path_tol_mm,
                   machine.ipo_s if ipo_s is None else ipo_s, dialect.min_segment_s(machine),
                   _refined(dialect.interpolation()), dialect.parabolic_blends)

    def __post_init__(self) -> None:
        if not (isinstance(self.every, int) and self.every >= 1):
            raise UsageError(f"--every must be a whole number >= 1, got {self.every}")
        if self.chord_tol_mm is not None:
            if not (math.isfinite(self.chord_tol_mm) and self.chord_tol_mm > 0):
                raise UsageError(f"--chord-tol must be a positive length in mm, got {self.chord_tol_mm:g}")
            if self.every != 1:
                raise UsageError("--every and --chord-tol exclude each other")
        if not (isinstance(self.min_block_s, (int, float)) and math.isfinite(self.min_block_s)
                and self.min_block_s >= 0):
            raise UsageError(f"--min-block must be a duration >= 0 s, got {self.min_block_s:g}")

    def describe(self) -> str:
        base = f"chord-tol {self.chord_tol_mm:g} mm" if self.chord_tol_mm else f"every {self.every} IPO samples"
        return base + (f", min block {self.min_block_s:g} s" if self.min_block_s > 0 else "")

    def selector(self, machine: Machine) -> "EverySelector | ChordSelector | MinBlockMerger":
        inner: EverySelector | ChordSelector
        if self.chord_tol_mm:
            inner = ChordSelector(machine, self.chord_tol_mm * 1e-3)
        else:
            inner = EverySelector(self.every, ChordSelector(machine, self.merge_tol_mm * 1e-3))
        shortest_s = max(self.min_block_s, self.ipo_s, self.floor_s)
        if shortest_s > 0:
            inner = MinBlockMerger(inner, machine, shortest_s, self.merge_tol_mm * 1e-3, self.floor_s)
        if self.spread and self.chord_tol_mm:  # --every N keeps its samples where they are
            inner = BlendSpreader(inner, machine, self.merge_tol_mm * 1e-3)
        if self.model is not None:
            tol_mm = self.chord_tol_mm if self.chord_tol_mm else self.merge_tol_mm
            return SplineRefiner(inner, machine, self.model, tol_mm * 1e-3, shortest_s)
        return inner


def _refined(model: Interpolation) -> Interpolation | None:
    """The model the density refines its blocks for: a spline (the one model that is not local to
    a move and its corners, so the chord's test says nothing about it); None for the others."""
    return model if isinstance(model, TimeSpline) else None


class EverySelector:
    """Keep every N-th sample (global index), every programmed block end and the last sample.

    Samples standing still (a dwell: no path speed, no rotation) are dropped: the dwell becomes one
    block from its start to its end, not one per IPO sample. Where the axes move while the tool
    stands (the null space pulling towards the preferred posture during the dwell) that one
    joint-linear block would stray from the standing pose; ``dwells`` (a :class:`ChordSelector`
    at the merge tolerance) then keeps the dwell's samples its chord test needs, so the dwell is
    written as the blocks the robot's motion takes. Checked within a sample chunk: a dwell that
    straddles a chunk boundary keeps the boundary's sample when its part there needs any."""

    def __init__(self, every: int, dwells: "ChordSelector | None" = None) -> None:
        self.every = every
        self.dwells = dwells

    def keep(self, sol: SolutionChunk, last_chunk: bool) -> np.ndarray:
        ch = sol.samples
        idx = ch.index0 + np.arange(len(ch.t))
        still = (ch.v == 0.0) & (ch.omega == 0.0) if len(ch.omega) == len(ch.t) else np.zeros(len(ch.t), bool)
        mask = ((idx % self.every == 0) & ~still) | ch.block_end
        if last_chunk:
            mask[-1] = True
        if self.dwells is not None and (still & ~mask).any():
            self._keep_moving_dwells(sol, mask, still & ~mask)
        return mask

    def _keep_moving_dwells(self, sol: SolutionChunk, mask: np.ndarray, dropped: np.ndarray) -> None:
        """Between consecutive kept samples (the chunk's ends standing in for the kept ones beyond
        it) with a dropped still sample between them: the chord test, and where it fails the
        greedy search's samples kept (the chunk's end sample too when the dwell runs over it)."""
        n = len(mask)
        anchors = np.flatnonzero(mask | (np.arange(n) == 0) | (np.arange(n) == n - 1))
        dropped_before = np.cumsum(dropped)
        for a, b in zip(anchors[:-1].tolist(), anchors[1:].tolist()):
            if b - a < 2 or dropped_before[b - 1] == dropped_before[a]:
                continue  # nothing dropped between, or only --every's regular gaps
            if chord_ok(self.dwells.m, sol, a, b, self.dwells.tol):
                continue
            mask[a] = mask[b] = True
            mask[self.dwells._greedy(sol, a, b)] = True


class ChordSelector:
    """Greedy chord decimation: extend each block as far as joint-linear interpolation stays in tolerance.

    Works inside one sample chunk between always-kept samples: programmed block ends, the chunk's
    first and last samples (chunks are 8192 samples long, so this costs at most two blocks per
    8192 samples) and the program's last sample.
    """

    def __init__(self, machine: Machine, tol_m: float) -> None:
        self.m, self.tol = machine, tol_m

    def keep(self, sol: SolutionChunk, last_chunk: bool) -> np.ndarray:
        mask = sol.samples.block_end.copy()
        mask[0] = mask[-1] = True
        hard = np.flatnonzero(mask)
        for a, b in zip(hard[:-1].tolist(), hard[1:].tolist()):
            mask[self._greedy(sol, a, b)] = True
        return mask

    def _greedy(self, sol: SolutionChunk, a: int, b: int) -> list[int]:
        """Kept rows strictly between a and b (both kept): exponential then binary search (one
        compiled call, FK inside; the numpy :meth:`_greedy_reference` where the chain is not one
        the compiled FK takes)."""
        compiled = _compiled_args(self.m, sol)
        if compiled is None:
            return self._greedy_reference(sol, a, b)
        kept = np.empty(max(b - a - 1, 1), np.int64)
        n = int(_chord_greedy(*compiled[0], a, b, self.tol, kept))
        return kept[:n].tolist()

    def _greedy_reference(self, sol: SolutionChunk, a: int, b: int) -> list[int]:
        """:meth:`_greedy` in Python with numpy's chord test (:func:`chord_ok_reference`)."""
        kept = []
        while b - a > 1 and not self._ok(sol, a, b):
            good, step = a + 1, 1
            while good + step < b and self._ok(sol, a, good + step):
                good += step
                step *= 2
            lo, hi = good, min(good + step, b)
            while hi - lo > 1:
                mid = (lo + hi) // 2
                lo, hi = (mid, hi) if self._ok(sol, a, mid) else (lo, mid)
            kept.append(lo)
            a = lo
        return kept

    def _ok(self, sol: SolutionChunk, a: int, b: int) -> bool:
        return chord_ok_reference(self.m, sol, a, b, self.tol)


_chord_args = (native.F64, native.F64, native.F64, native.F64, native.F64, native.F64, native.F64, native.INT,
               native.INT, native.INT, native.DOUBLE)
_chord_greedy = native.function("rp_chord_greedy", native.INT, *_chord_args, native.I64)
_chord_ok_at = native.function("rp_chord_ok", native.INT, *[native.PTR] * 7, native.INT, native.INT, native.INT,
                               native.DOUBLE)
"""_chord_greedy(K, Rpw, tpw, Q, t, P, R, nq, a, b, tol, kept) -> count and _chord_ok_at(the same seven
arrays as addresses, nq, a, b, tol) -> 0/1: the greedy search and the chord test with the chain's FK
inside (redundpost/native/density.c). The test takes addresses: the merge tests a chord or two per
short block, many per chunk, so a chunk's arrays are checked once (:func:`_chunk_args`), not per call."""


def _compiled_args(m: Machine, sol: SolutionChunk) -> tuple[tuple, tuple] | None:
    """The compiled kernels' leading arguments for a chunk, as arrays and as their addresses
    (:func:`_chunk_args`), or None where the machine's chain is not one the compiled FK takes (or
    has more than 64 joints)."""
    K = compiled_fk(m).chain
    if K is None or m.model.nq > 64:
        return None
    frames = m.cache.get("chord_frames")
    if frames is None or frames[0] is not K:
        pTw = m.world_T_program.inverse()  # program_T_world, as CompiledFK's batch FK uses it
        frames = (K, np.ascontiguousarray(pTw.rotation, dtype=float).reshape(9),
                  np.ascontiguousarray(pTw.translation, dtype=float).reshape(3))
        m.cache["chord_frames"] = frames
    return _chunk_args(m, sol, K, frames)


def _chunk_args(m: Machine, sol: SolutionChunk, K: np.ndarray, frames: tuple) -> tuple[tuple, tuple]:
    """The chunk's leading kernel arguments as arrays and as their addresses (checked once: the
    arrays are held with them, one chunk at a time)."""
    held = m.cache.get("chord_chunk")
    if held is not None and held[0] is sol and held[1] is K:
        return held[2], held[3]  # the same chunk again (the merge tests many chords of one chunk)
    ch = sol.samples
    args = (K, frames[1], frames[2], np.ascontiguousarray(sol.q, dtype=float), np.ascontiguousarray(ch.t, dtype=float),
            np.ascontiguousarray(ch.p, dtype=float), np.ascontiguousarray(ch.R, dtype=float), m.model.nq)
    at = tuple(native.address(x) for x in args[:7]) + (m.model.nq,)
    m.cache["chord_chunk"] = (sol, K, args, at)  # one chunk held: its contiguous copies are made once
    return args, at


def chord_ok(m: Machine, sol: SolutionChunk, a: int, b: int, tol: float) -> bool:
    """Joint-linear interpolation a -> b stays within ``tol`` (m; rad) at every sample between
    (compiled, FK inside; :func:`chord_ok_reference` where the chain is not one it takes)."""
    return chord_test(m, sol)(a, b, tol)


def chord_test(m: Machine, sol: SolutionChunk):
    """:func:`chord_ok` bound to one chunk: ``test(a, b, tol)`` (its arrays checked once, for the
    many chords a merge tests in it)."""
    compiled = _compiled_args(m, sol)
    if compiled is None:
        return lambda a, b, tol: chord_ok_reference(m, sol, a, b, tol)
    at = compiled[1]
    return lambda a, b, tol: bool(_chord_ok_at(*at, a, b, tol))


def chord_ok_reference(m: Machine, sol: SolutionChunk, a: int, b: int, tol: float) -> bool:
    """:func:`chord_ok` with the batch FK and numpy (the reference of the compiled test)."""
    if b - a < 2:
        return True
    t, q, ch = sol.samples.t, sol.q, sol.samples
    s = ((t[a + 1:b] - t[a]) / (t[b] - t[a]))[:, None]
    p, R = compiled_fk(m).fk_batch(q[a] + s * (q[b] - q[a]))
    pos = np.linalg.norm(p - ch.p[a + 1:b], axis=1)
    rot = rotation_angle(ch.R[a + 1:b] @ np.swapaxes(R, 1, 2))
    return bool(np.all(pos <= tol) and np.all(rot <= tol))


def chord_on_path(m: Machine, sol: SolutionChunk, a: int, b: int, tol: float) -> bool:
    """Joint-linear interpolation a -> b stays within ``tol`` (m; rad) of the sampled path a..b
    as ``verify`` measures: each interpolated pose (at the instants of the samples between) to the
    nearest point of the polyline through the sampled positions, its rotation against the sampled
    orientation interpolated there (geodesic between the segment's two samples)."""
    if b - a < 2:
        return True
    t, q, ch = sol.samples.t, sol.q, sol.samples
    s = ((t[a + 1:b] - t[a]) / (t[b] - t[a]))[:, None]
    P, R = compiled_fk(m).fk_batch(q[a] + s * (q[b] - q[a]))
    p0, d = ch.p[a:b], ch.p[a + 1:b + 1] - ch.p[a:b]
    dd = np.einsum("ij,ij->i", d, d)
    for lo in range(0, len(P), 256):  # (points x segments) at a time, bounded
        w = P[lo:lo + 256, None, :] - p0[None, :, :]
        u = np.clip(np.einsum("kij,ij->ki", w, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        dist = np.linalg.norm(w - u[..., None] * d[None], axis=2)
        j = np.argmin(dist, axis=1)
        k = np.arange(len(j))
        if dist[k, j].max() > tol:
            return False
        Ra, Rb = ch.R[a + j], ch.R[a + j + 1]
        rel = log3(np.swapaxes(Ra, 1, 2) @ Rb) * u[k, j][:, None]
        Rp = Ra @ exp3(rel)
        if rotation_angle(np.swapaxes(Rp, 1, 2) @ R[lo:lo + 256]).max() > tol:
            return False
    return True


def protected_rows(ch, rows: list[int]) -> set[int]:
    """The kept rows a later stage must neither drop nor move (module docstring): the chunk's
    first and last, where the plan rests, a joint move's start and end, the rows beside an event."""
    protected = {rows[0], rows[-1]}
    end = ch.block_end
    if len(ch.omega) == len(ch.t):  # where the plan comes to rest (a corner stop): kept exactly
        protected.update(r for r in rows if ch.v[r] == 0.0 and ch.omega[r] == 0.0)
    if ch.q is not None:  # a joint move's start and end: its programmed joints are written exactly
        joint = np.append(np.isfinite(ch.q[:, 0]), False)
        protected.update(r for r in rows if end[r] and (joint[r] or joint[r + 1]))
    for k, _ in ch.events:
        r = k - ch.index0
        protected.update(rows[max(0, j)] for j in (np.searchsorted(rows, r) - 1, np.searchsorted(rows, r))
                         if 0 <= j < len(rows))
    return protected


class MinBlockMerger:
    """Wraps a selector: merges kept blocks shorter than ``min_block_s`` (module docstring)."""

    def __init__(self, inner, machine: Machine, min_block_s: float, tol_m: float, floor_s: float = 0.0) -> None:
        self.inner, self.m, self.tol = inner, machine, tol_m
        # compared on the written time grid, so a block of exactly the minimum (an IPO cycle, say)
        # is not short by the rounding of its two end times
        self.min_ticks = round(min_block_s * TICKS_PER_S)
        self.floor_ticks = round(floor_s * TICKS_PER_S)
        self.merged = 0  # samples dropped so far
        self.under_floor = 0  # blocks left shorter than the floor (their merge would leave the tolerance)

    def keep(self, sol: SolutionChunk, last_chunk: bool) -> np.ndarray:
        mask = self.inner.keep(sol, last_chunk)
        rows = np.flatnonzero(mask).tolist()
        if len(rows) < 3:
            return mask
        ch = sol.samples
        t, end = np.rint(ch.t * TICKS_PER_S), ch.block_end
        if not np.any(np.diff(t[rows]) < self.min_ticks):
            return mask
        protected = protected_rows(ch, rows)
        out = self._merge(sol, rows, t, end, protected, self.min_ticks, chord_test(self.m, sol))
        if self.floor_ticks and np.any(np.diff(t[out]) < self.floor_ticks):
            out = self._merge(sol, out, t, end, protected, self.floor_ticks,
                              lambda a, b, tol: chord_on_path(self.m, sol, a, b, tol))
            out = self._spread(sol, out, t, end, protected)
            self.under_floor += int(np.sum(np.diff(t[out]) < self.floor_ticks))
        keep = np.zeros_like(mask)
        keep[out] = True
        return keep

    def _merge(self, sol: SolutionChunk, rows: list[int], t: np.ndarray, end: np.ndarray, protected: set[int],
               min_ticks: int, ok) -> list[int]:
        """The kept rows after merging the blocks shorter than ``min_ticks`` where ``ok(a, b, tol)``
        (a chord test in this chunk) holds over the merged block (module docstring)."""
        out = [rows[0]]
        tr = t[rows]
        short = (np.flatnonzero(np.diff(tr) < min_ticks) + 1).tolist()  # i with rows[i - 1] -> rows[i] short
        i = 1
        while i < len(rows):
            r, a = rows[i], out[-1]
            if t[r] - t[a] >= min_ticks:
                # rows[i] and the rows up to the next short step are kept as they are: each is at
                # least min_ticks after the row before it, which is then the last one kept
                k = bisect.bisect_right(short, i)
                j = short[k] if k < len(short) else len(rows)
                out.extend(rows[i:j])
                i = j
                continue
            nxt = rows[i + 1] if i + 1 < len(rows) else None
            before = out[-2] if len(out) >= 2 else None
            options = [("r", r), ("a", a)]
            options.sort(key=lambda o: bool(end[o[1]]))  # a sample that is no block end goes first
            done = False
            for which, x in options:
                if x in protected:
                    continue
                lo, hi = (a, nxt) if which == "r" else (before, r)
                if lo is None or hi is None or not ok(lo, hi, self.tol):
                    continue
                if end[x] and not self._covers(sol, x, (lo, hi)):
                    continue
                if which == "r":
                    i += 1  # r dropped: nxt is measured from a next
                else:
                    out.pop()  # a dropped: r is measured from the sample before it
                self.merged += 1
                done = True
                break
            if not done:
                out.append(r)
                i += 1
        return out

    def _spread(self, sol: SolutionChunk, out: list[int], t: np.ndarray, end: np.ndarray,
                protected: set[int]) -> list[int]:
        """Blocks still shorter than the floor: one of their two kept samples (not protected, no
        block end) moved to the sample nearest the middle of its two neighbours, where both new
        blocks reach the floor and stay within the tolerance on the path (:func:`chord_on_path`)."""
        out = list(out)
        for i in (np.flatnonzero(np.diff(t[out]) < self.floor_ticks)).tolist():  # short before any move
            if t[out[i + 1]] - t[out[i]] >= self.floor_ticks:  # (a move before made it long enough)
                continue
            for k in (i, i + 1):  # move the block's start, else its end
                if k == 0 or k == len(out) - 1 or out[k] in protected or end[out[k]]:
                    continue
                lo, hi = out[k - 1], out[k + 1]
                if t[hi] - t[lo] < 2 * self.floor_ticks:
                    continue
                x = lo + 1 + int(np.argmin(np.abs(t[lo + 1:hi] - 0.5 * (t[lo] + t[hi]))))
                if (t[x] - t[lo] >= self.floor_ticks and t[hi] - t[x] >= self.floor_ticks
                        and chord_on_path(self.m, sol, lo, x, self.tol) and chord_on_path(self.m, sol, x, hi, self.tol)):
                    out[k] = x
                    break
        return out

    def _covers(self, sol: SolutionChunk, x: int, neighbours: tuple[int, int]) -> bool:
        """A kept neighbour's pose is within the tolerance of the dropped block end ``x``."""
        ch = sol.samples
        P, R = compiled_fk(self.m).fk_batch(sol.q[list(neighbours)])
        pos = np.linalg.norm(P - ch.p[x], axis=1)
        rot = rotation_angle(ch.R[x] @ np.swapaxes(R, 1, 2))
        return bool(np.any((pos <= self.tol) & (rot <= self.tol)))


def axes_at_rest(m: Machine, sol: SolutionChunk, rows: np.ndarray) -> np.ndarray:
    """Per kept row: every axis rests there, i.e. its step to each neighbouring IPO sample of the
    chunk is at most what its max acceleration covers from rest over that sample, a_max dt^2 (a
    ramp from or to rest steps a_max dt^2 / 2 at most; an axis still moving at speed v steps
    v dt, above that once v > a_max dt). A chunk's first and last samples are judged on their
    one side inside the chunk."""
    q, t = sol.q, sol.samples.t
    n = len(t)
    a_max = np.array([a.max_acc for a in m.axes])
    idx = np.array([a.q_index for a in m.axes])
    ok = np.ones(len(rows), bool)
    for side in (-1, 1):
        other = rows + side
        inside = (other >= 0) & (other < n)
        r, o = rows[inside], other[inside]
        step = np.abs(q[o][:, idx] - q[r][:, idx])
        dt = np.abs(t[o] - t[r])[:, None]
        ok[inside] &= np.all(step <= a_max * dt * dt, axis=1)
    return ok



def stop_rows(m: Machine, sol: SolutionChunk, rows: np.ndarray) -> np.ndarray:
    """Per kept row: a place for an exact stop, where every axis rests (:func:`axes_at_rest`) and
    either the plan rests (a corner stop, the end) or a programmed block ends (a joint move's end,
    whose plan speed is the joints', not the tool's). Blending controllers stop there, and only
    there: a tool stop where the null space still moves the rail is none."""
    rows = np.asarray(rows)
    ch = sol.samples
    here = ((ch.v[rows] == 0.0) & (ch.omega[rows] == 0.0) if len(ch.omega) == len(ch.t)
            else np.zeros(len(rows), bool)) | ch.block_end[rows]
    if here.any():
        here &= axes_at_rest(m, sol, rows)
    return here


class SplineRefiner:
    """Wraps a selector: adds kept samples until the controller's spline through the kept ones
    stays within ``tol_m`` (m; rad) of the desired pose at every sample (:class:`TimeSpline`).

    The spline of a piece depends on all of its targets, so a chord test on each block says
    nothing about it: where a long block follows a short one (a 12 ms ramp step, then a 14 s line)
    the spline overshoots the long one. Each round, per piece of kept samples (split where the plan
    rests and at the chunk's ends): the spline in time through the kept joints (joint units: the
    spline commutes with the affine map to output units), clamped at the joints' sampled speed at
    the piece's ends (central differences; about 0 where the plan rests, where a spline block
    ends; the spline's own speed where it runs on across a chunk's end), evaluated at every sample
    between, FK, position and rotation against the desired pose at that instant. In every move
    with a sample out of tolerance the worst sample is kept, moved if need be to keep both new
    moves at least ``shortest_s`` long (a move shorter than twice that is left as it is); until no
    sample is out, or 40 rounds. ``unresolved``: samples still out when it stopped."""

    ROUNDS = 40

    def __init__(self, inner, machine: Machine, model: TimeSpline, tol_m: float, shortest_s: float) -> None:
        self.inner, self.m, self.model, self.tol = inner, machine, model, tol_m
        self.shortest_ticks = round(shortest_s * TICKS_PER_S)
        self.added = 0  # samples kept for the spline
        self.unresolved = 0

    @property
    def merged(self) -> int:  # the merger's count, as reported without this stage
        return getattr(self.inner, "merged", 0)

    @property
    def under_floor(self) -> int:
        return getattr(self.inner, "under_floor", 0)

    def keep(self, sol: SolutionChunk, last_chunk: bool) -> np.ndarray:
        mask = self.inner.keep(sol, last_chunk)
        ch = sol.samples
        n = len(ch.t)
        if n < 3:
            return mask
        t, ticks = ch.t, np.rint(ch.t * TICKS_PER_S)
        q = sol.q
        speed = np.gradient(q, t, axis=0) if n > 1 else np.zeros_like(q)
        rest = stop_rows(self.m, sol, np.arange(n))  # where the writers end a spline block
        fk = compiled_fk(self.m)
        for _ in range(self.ROUNDS):
            rows = np.flatnonzero(mask)
            bad = self._worst(sol, rows, rest, speed, fk)
            if not bad:
                self.unresolved = 0
                break
            added = 0
            for lo, hi, x in bad:
                x = self._split(ticks, lo, hi, x)
                if x is None:  # too short to split: halve its longer neighbour (the ratio between them)
                    k = int(np.searchsorted(rows, lo))
                    sides = [(rows[k - 1], lo) if k > 0 else None, (hi, rows[k + 2]) if k + 2 < len(rows) else None]
                    sides = [sd for sd in sides if sd is not None]
                    sides.sort(key=lambda sd: ticks[sd[0]] - ticks[sd[1]])
                    for a_, b_ in sides:
                        x = self._split(ticks, int(a_), int(b_), (int(a_) + int(b_)) // 2)
                        if x is not None:
                            break
                if x is None or mask[x]:
                    continue
                mask[x] = True
                added += 1
            self.added += added
            if not added:
                self.unresolved = len(bad)
                break
        else:
            self.unresolved = len(self._worst(sol, np.flatnonzero(mask), rest, speed, fk))
        return mask

    def _split(self, ticks: np.ndarray, lo: int, hi: int, x: int) -> int | None:
        """The sample nearest ``x`` strictly between the kept ``lo`` and ``hi`` that leaves both
        new moves at least the shortest block long; None if there is none."""
        a, b = ticks[lo] + self.shortest_ticks, ticks[hi] - self.shortest_ticks
        if a > b or hi - lo < 2:
            return None
        if a <= ticks[x] <= b and lo < x < hi:
            return x
        inside = np.flatnonzero((ticks[lo + 1:hi] >= a) & (ticks[lo + 1:hi] <= b)) + lo + 1
        return int(inside[np.argmin(np.abs(inside - x))]) if len(inside) else None

    def _worst(self, sol: SolutionChunk, rows: np.ndarray, rest: np.ndarray, speed: np.ndarray,
               fk) -> list[tuple[int, int, int]]:
        """Per move with a sample out of tolerance: (its first kept row, its last, the worst row)."""
        ch, q, t = sol.samples, sol.q, sol.samples.t
        cuts = [0] + [k for k in range(1, len(rows) - 1) if rest[rows[k]]] + [len(rows) - 1]
        out: list[tuple[int, int, int]] = []
        for c0, c1 in zip(cuts[:-1], cuts[1:]):
            knots = rows[c0:c1 + 1]
            if len(knots) < 2 or knots[-1] - knots[0] < 2:
                continue
            inner = np.arange(knots[0] + 1, knots[-1])
            inner = inner[~np.isin(inner, knots)]
            if not len(inner):
                continue
            seg = np.searchsorted(knots, inner) - 1
            h = np.diff(t[knots])
            u = (t[inner] - t[knots[seg]]) / h[seg]
            y = self.model.at(q[knots], h, seg, u, speed[knots[0]], speed[knots[-1]])
            P, R = fk.fk_batch(y)
            pos = np.linalg.norm(P - ch.p[inner], axis=1)
            rot = rotation_angle(ch.R[inner] @ np.swapaxes(R, 1, 2))
            err = np.maximum(pos, rot)
            over = err > self.tol
            if not over.any():
                continue
            for s_ in np.unique(seg[over]):
                sel = seg == s_
                worst = inner[sel][int(np.argmax(err[sel]))]
                out.append((int(knots[s_]), int(knots[s_ + 1]), int(worst)))
        return out


class BlendSpreader:
    """Wraps a selector: evens out the blocks a parabolic-blending controller cannot run at speed.

    Such a controller (LinuxCNC 2.9 on any block that moves a rotary or U V W letter) ends every
    block by decelerating it to rest while the next one accelerates from rest, each at half the
    axes' accelerations, and lets a block give at most half of itself to a blend. A block keeps
    its planned speed only if it lasts at least ``2 max_j |w_j| / a_j`` (``w_j`` its axes' speeds,
    ``a_j`` their accelerations ``acc``, joint units): the time its fastest axis, relative to its
    acceleration, takes to stop at half of it. A block shorter than that, and its neighbours whose
    blends it shortens, run slower. The chord selection leaves such blocks where a programmed block
    end cuts a long chord short (a long block, a few milliseconds to the block end, a long block).
    Here each block shorter than its need gets one try: the end it shares with a neighbour (not
    protected, no programmed block end: :func:`protected_rows`) moves to the sample that splits
    the two blocks' span in the ratio of their needs, or nearer its old place, the first where
    both new blocks pass the chord test (:func:`chord_ok` at ``tol_m``) and the shorter one
    gains. The number of blocks stays the same. ``moved``: ends moved so far."""

    def __init__(self, inner, machine: Machine, tol_m: float) -> None:
        self.inner, self.m, self.tol = inner, machine, tol_m
        self.acc = np.array([a.max_acc for a in machine.axes])
        self.idx = np.array([a.q_index for a in machine.axes])
        self.moved = 0

    @property
    def merged(self) -> int:
        return getattr(self.inner, "merged", 0)

    @property
    def under_floor(self) -> int:
        return getattr(self.inner, "under_floor", 0)

    def need(self, sol: SolutionChunk, a: int, b: int) -> float:
        """The shortest time (s) the block a -> b runs at its speed (class docstring)."""
        t = sol.samples.t
        h = t[b] - t[a]
        if h <= 0:
            return 0.0
        w = np.abs(sol.q[b, self.idx] - sol.q[a, self.idx]) / h
        return float(2.0 * np.max(w / self.acc))

    def keep(self, sol: SolutionChunk, last_chunk: bool) -> np.ndarray:
        mask = self.inner.keep(sol, last_chunk)
        rows = np.flatnonzero(mask).tolist()
        if len(rows) < 3 or sol.q is None:
            return mask
        ch = sol.samples
        t = ch.t
        protected = protected_rows(ch, rows)
        free = [r not in protected and not ch.block_end[r] for r in rows]
        for k in range(1, len(rows)):
            a, b = rows[k - 1], rows[k]
            if t[b] - t[a] >= self.need(sol, a, b):
                continue
            # move b towards the next row, else a towards the row before
            for j, lo, hi in ((k, k - 1, k + 1), (k - 1, k - 2, k)):
                if not (0 <= lo and hi < len(rows)) or not free[j]:
                    continue
                if self._move(sol, rows, j, lo, hi):
                    break
        keep = np.zeros_like(mask)
        keep[rows] = True
        return keep

    def _move(self, sol: SolutionChunk, rows: list[int], j: int, lo: int, hi: int) -> bool:
        """Move ``rows[j]`` between ``rows[lo]`` and ``rows[hi]`` (class docstring); True if moved."""
        t = sol.samples.t
        a, x0, b = rows[lo], rows[j], rows[hi]
        n1, n2 = self.need(sol, a, x0), self.need(sol, x0, b)
        short = min((t[x0] - t[a]) / max(n1, 1e-9), (t[b] - t[x0]) / max(n2, 1e-9))
        f = n1 / (n1 + n2) if n1 + n2 > 0 else 0.5
        target = int(np.argmin(np.abs(t[a + 1:b] - (t[a] + f * (t[b] - t[a]))))) + a + 1
        step = 1 if target < x0 else -1
        for x in range(target, x0, step):  # from the even split back towards the old place
            gain = min((t[x] - t[a]) / max(self.need(sol, a, x), 1e-9), (t[b] - t[x]) / max(self.need(sol, x, b), 1e-9))
            if gain <= short:
                continue
            if chord_ok(self.m, sol, a, x, self.tol) and chord_ok(self.m, sol, x, b, self.tol):
                rows[j] = x
                self.moved += 1
                return True
        return False
