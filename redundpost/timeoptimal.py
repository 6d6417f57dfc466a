"""Path first, then time: one solve, one time-optimal time law on its joint path, one tracking solve.

1. **The joint path.** The program solved once as the trapezoid law times it (read -> sample ->
   CLIK: :mod:`redundpost.pipeline`). Its null-space terms act per unit of path length
   (:mod:`redundpost.solver.clik`), so the joint path q(s) it resolves is the one every timing
   runs on. Kept per sample (:class:`Recorded`): time, desired position and rotation, joints,
   planned path speed and rotation rate, line, block end, joint-move row (about 190 bytes a
   sample), in pieces (:func:`pieces`): the time law needs each rest-to-rest stretch whole before
   its first sample, so a piece ends at the last planned rest in the buffer once it holds
   :data:`PIECE_MIN` samples; the next piece starts with that rest. :func:`stream_timed` times,
   resamples and hands on one piece while the one solve makes the next. Each piece's times are
   summed on from the last piece's in the order the whole program's would be, its chunks end at
   the whole program's chunk boundaries and the rail is replayed across the seams, so the pieces
   give the same bits as the whole program in one. A stretch longer than :data:`WINDOW` samples
   (a point cloud that never rests) is timed in receding windows: each window's TOPP-RA solve
   ends at rest at the window's last sample, so every state it commits can still come to rest
   within the window; its first ``WINDOW - HORIZON`` samples are committed, and the next window
   (:class:`Seam`) solves on from the commit's speed (with the jerk limit, from the raw profile
   the moving average still reads there, averaged with the same width), its first
   :data:`CONTEXT` samples the last window's, for the differences, caps and tangents at the seam.
   Where the stop from the speed reached fits in the :data:`HORIZON` samples, the committed part
   is the whole stretch's optimum (the backward pass's controllable sets meet the whole
   stretch's before the commit); where it does not, slower, within every limit. The resampled
   samples are the IPO grid and the block ends, wherever the windows end. So the memory is a
   window's (or a rest-to-rest stretch's up to a window and a sampler chunk), not the program's.
2. **The time law.** The path cut into rest-to-rest stretches (wherever the trapezoid law is at
   rest inside the program: sharp corners, the program's start and end, around joint moves,
   dwells, M0/M1/M6 and every other stop the law has). Per stretch the TOPP-RA problem of
   :func:`redundpost.path.topp.joint_path_problem` (the tool's speed within the block's planned
   peak speed, F wherever the block reaches it; every axis within :data:`SPEED_SHARE` of its
   ``max_speed`` and :data:`ACC_SHARE` of its ``max_acceleration``, the margin for the tracking
   solve's few-micrometre difference from the recorded path; the tool's path acceleration and
   rotation limits of ``[path]``), solved by :func:`redundpost.path.topp.parameterize`, at rest
   at both ends. Joint moves, dwells and standing samples keep their recorded durations.
3. **The tracking solve.** The new time law sampled at the IPO clock (a grid ``k ipo_s`` plus one
   sample at every block end, as the sampler's): within a TOPP step the path acceleration is
   constant, so the step's progress is exact; the desired pose between two recorded samples is
   their linear interpolation in position and the geodesic between their rotations (exact on
   lines and for the orientation law; on an arc the chord of one recorded step, at most
   ``path_acc ipo^2 / 8``: 4 um on the built-in machines). The CLIK then tracks it with the rail
   held on the recorded rail at the same path position, so the rail keeps its path too: under
   ``--rail auto`` as well, where the null space would otherwise integrate the rail again over
   the new steps of the path coordinate (its Euler steps differ from the recorded ones where the
   timing changes, and the rail by a fraction of a millimetre, which the law planned from the
   recorded joints does not see: E1 read 1.10 times its acceleration on kukacnc-cell).

``convert --time-law optimal`` writes it (:mod:`redundpost.jobs.convert`): verify cannot re-plan this
timing, so it checks such a program (its header ``time law: optimal, format 1``) by the tool's speed
against the programmed feeds and the program's least time (:mod:`redundpost.quality.verify`), and
convert runs that verify on what it wrote. What it does not do, measured by finite differences of
the tracking solve's joints (steps of 0.1 ms or more) on the samples:

- with the spin free (``--free-spin``, tool-vector programs) the spin is the null space's still,
  integrated again over the tracking solve's steps (the rail is held as above). The law is checked
  on the recorded joints by finite differences over its own steps (:func:`_within_by_differences`:
  TOPP-RA holds the accelerations at its grid points only, with q'' from three-point
  differences); with the default rail plan every sample keeps every axis within its limits
  (tests/unit/feedlimit/test_time_optimal.py), and kukacnc-cell under ``--rail auto`` passes
  verify (tests/unit/feedlimit/test_time_optimal_differences.py).
- the axis jerk (``[[axes]] max_jerk``) is limited only with the S-curve on (``--s-curve``,
  ``[path] s_curve``, the ``krl`` dialect): then each stretch's TOPP-RA profile is averaged in time
  (:func:`jerk_limited`, :mod:`redundpost.path.jerk`: every axis within :data:`JERK_SHARE` of its
  ``max_jerk`` and the tool within ``[path] jerk_mm_s3`` at every IPO cycle of the profile, the
  joint path's curvature terms included); its header says ``optimal, format 1, axis jerk
  limited, path jerk J mm/s^3``. A block end that carries speed where the joints' direction turns
  (dq/ds jumps) keeps the acceleration cap above: the joint velocity steps there, which a jerk
  finite-differenced over one IPO cycle reads as far over ``max_jerk`` (kukacnc-cell,
  nx-contour, ring-chamfer's wrist), so those programs do not pass ``verify --jerk``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from redundpost import native
from redundpost.rotations import acos, sin_cos
from redundpost.path import jerk, topp
from redundpost.path.postures import Postures
from redundpost.path.sampler import SampleChunk, concat_chunks, empty_chunk
from redundpost.path.timelaw import TimeLaw
from redundpost.pipeline import InputOptions, Solved, read_program, sample, solve, with_rail_plan
from redundpost.solver.rail import RailStrategy
from redundpost.solver.settings import ClikSettings

SPEED_SHARE = 0.98
ACC_SHARE = 0.95
"""The shares of each axis' ``max_speed`` and ``max_acceleration`` the time law plans with: the
tracking solve's joints differ from the recorded ones by the loop's discretisation (micrometres,
and a step size that changes with the timing), which finite differences of a written program see."""

PIECE_MIN = 4096
"""Samples the one solve's buffer holds at least before it hands a piece on (:func:`pieces`): a
piece ends at the last planned rest in the buffer, so the buffer is at most the longest
rest-to-rest stretch plus this, or a receding window (:data:`WINDOW`) where no rest comes."""

WINDOW = 16384
"""Recorded samples of one receding-horizon window (:func:`pieces`): a stretch that has not come
to rest within this many samples is timed a window at a time. The window's TOPP-RA solve ends at
rest at its last sample (so every state it commits can still stop within the window), its first
``WINDOW - HORIZON`` samples are committed, and the next window starts at the last committed
sample with its speed (and, with the jerk limit, the profile its moving average still reads).
A fixed constant: the output's bytes depend on the program and the machine only."""

HORIZON = 2048
"""The window's last samples that are solved but not committed (:data:`WINDOW`): the committed
part is the whole stretch's optimum wherever the stopping distance from the speed reached fits in
these samples (the backward pass's controllable sets then meet the whole stretch's before the
committed part: 2048 recorded samples are 8 s at 4 ms of the recorded law; a rail at 2.45 m/s
stopping at 1.9 m/s^2 needs 1.3 s), and slower where it does not (still within every limit)."""

CONTEXT = 64
"""Recorded samples a window keeps before the part it times (:func:`retime`): the joint path's
differences, the junction caps and the tangents at the seam are those the window before computed
there, so the speed carried over is admissible in the new window too."""

JERK_SHARE = 0.95
"""The share of each axis' ``max_jerk`` (and of the tool's ``[path] jerk_mm_s3``) the S-curve's jerk
limit plans with (the tracking solve's joints differ from the recorded ones, as for the speeds)."""

JUMP_SHARE = 0.8
"""The share of each axis' ``max_acceleration`` a junction's jump of the joint velocity may take
(the rest is for the smooth acceleration beside it, in the same finite difference)."""


@dataclass
class Recorded:
    """The one solve's samples (module docstring, item 1), whole program, in order."""

    t: np.ndarray  # (n,) s, the trapezoid law's time
    p: np.ndarray  # (n, 3) m, desired tool position, program frame
    R: np.ndarray  # (n, 3, 3) desired rotation (the program's: a free spin's solved one is not kept)
    q: np.ndarray  # (n, nq) solved joints, model order
    v: np.ndarray  # (n,) m/s planned path speed
    omega: np.ndarray  # (n,) rad/s planned rotation rate
    line: np.ndarray  # (n,) int64
    end: np.ndarray  # (n,) bool block end
    joint: np.ndarray  # (n,) bool joint-move sample (its q prescribed)
    events: list  # (global sample index, Event)
    rail_plan: object = None  # the rail plan the solve tracked (redundpost.solver.railplan.RailPlan), if any
    base: int = 0  # the one solve's index of sample 0
    lead: int = 0  # the first sample this piece times (the samples before it are a window's context)
    commit: int | None = None  # the last sample it times (None: its last; else a receding window)

    def committed(self) -> "Recorded":
        """The samples this piece times (``lead`` .. ``commit``), its events' indices in them."""
        hi = len(self.t) if self.commit is None else self.commit + 1
        if self.lead == 0 and hi == len(self.t):
            return self
        cols = {k: getattr(self, k)[self.lead:hi] for k in _COLUMNS}
        return Recorded(events=[(k - self.lead, e) for k, e in self.events], rail_plan=self.rail_plan,
                        base=self.base + self.lead, **cols)


_COLUMNS = ("t", "p", "R", "q", "v", "omega", "line", "end", "joint")


def pieces(src: str | Path, machine, settings: ClikSettings, inputs: InputOptions | None = None,
           postures: Postures | None = None, rail: list | None = None, budget=None,
           seams: list | None = None, *, law: TimeLaw | None = None) -> Iterator[Recorded]:
    """The program solved once as programmed (the conversion's first run: speeds over a limit are
    measured, not stopping), in pieces that end at a sample the law plans at rest (module
    docstring, item 1): every rest-to-rest stretch lies whole in one piece, and consecutive pieces
    share that sample (the next piece starts with it). Events carry their index in the piece.
    A stretch that does not rest within :data:`WINDOW` samples is handed on in receding windows:
    a piece of ``lead + WINDOW`` samples whose ``commit`` is :data:`HORIZON` samples before its
    end; the next piece starts :data:`CONTEXT` samples (or, given ``seams``, from the one solve's
    index the consumer appended to it after timing the window: :attr:`Seam.keep_from`) before
    that commit, its ``lead`` the commit, and carries the events after it. A window holds no
    joint-move sample (a buffer with one waits for the rest after it).
    ``postures``: where joint moves after Cartesian motion start (filled by the solve, for a
    reader of the program behind it); ``rail``: given a list, the solve's rail plan is put in it
    before the first piece; ``budget``: the conversion's (:mod:`redundpost.path.budget`: a program
    over its duration or sample count, or one whose limits cannot be sampled, is refused at its
    line, by the rail plan's sampling as by the solve's); ``law``: the time law of that solve (None:
    the machine file's)."""
    s = with_rail_plan(replace(settings, stop_on_speed=False), machine, src, inputs, ipo_s=settings.ipo_s,
                       budget=budget, law=law)
    if rail is not None:
        rail.append(s.rail_plan)
    postures = Postures() if postures is None else postures
    cols: dict[str, list] = {k: [] for k in _COLUMNS}
    events: list = []
    base = 0  # the global index of the buffer's first sample
    held = 0  # samples in the buffer
    lead = 0  # the buffer's first sample to time (those before it: a window's context)
    rests = np.zeros(0, np.int64)  # the buffer's rests after its first sample
    pending: Recorded | None = None  # a piece cut and not yet handed on (the program may end after it)

    def cut(upto: int, last: bool = False) -> Recorded:
        """The buffer's samples 0..upto as a piece (its events, and the last piece every event
        left); the buffer keeps upto.. on."""
        nonlocal base, held, events, lead, rests
        a = {k: np.concatenate(v) for k, v in cols.items()}
        mine = [(k - base, e) for k, e in events if last or k <= base + upto]
        events = [(k, e) for k, e in events if not last and k > base + upto]
        for k in _COLUMNS:
            cols[k] = [a[k][upto:]]
        piece = Recorded(events=mine, rail_plan=s.rail_plan, base=base, lead=lead,
                         **{k: a[k][:upto + 1] for k in _COLUMNS})
        base += upto
        held -= upto
        lead, rests = 0, rests[rests > upto] - upto
        return piece

    def window() -> Recorded:
        """The buffer's first ``lead + WINDOW`` samples as a receding window, committed up to
        HORIZON samples before its end (at a sample that moves, so a grid point of the law)."""
        nonlocal events
        a = {k: np.concatenate(v) for k, v in cols.items()}
        for k in _COLUMNS:
            cols[k] = [a[k]]
        end = lead + WINDOW
        c = end - 1 - HORIZON
        step = np.linalg.norm(np.diff(a["p"][lead:end], axis=0), axis=1) + _angles(a["R"][lead:end])
        while c > lead + 1 and (step[c - lead - 1] < 1e-7 or step[c - lead] < 1e-7):
            c -= 1
        mine = [(k - base, e) for k, e in events if k <= base + c]
        events = [(k, e) for k, e in events if k > base + c]
        return Recorded(events=mine, rail_plan=s.rail_plan, base=base, lead=lead, commit=c,
                        **{k: a[k][:end] for k in _COLUMNS})

    def slide(piece: Recorded, keep_from: int) -> None:
        """The buffer from the one solve's index ``keep_from`` on (within the window, at most its
        commit), the commit its new lead."""
        nonlocal base, held, lead, rests
        c = piece.commit
        k0 = min(max(keep_from - base, 0), c)
        for k in _COLUMNS:
            cols[k] = [cols[k][0][k0:]]
        base += k0
        held -= k0
        lead = c - k0
        rests = rests[rests > k0] - k0

    def long_stretch() -> bool:
        """The buffer starts a stretch longer than a window, whose window is in it (no rest nor
        joint-move sample in the window)."""
        return held >= lead + WINDOW and not (len(rests) and rests[0] < lead + WINDOW) and \
            not np.concatenate(cols["joint"])[:lead + WINDOW].any()

    for step in solve(sample(read_program(src, None, machine, inputs, runs=True), machine, settings.ipo_s,
                             budget=budget, postures=postures, file=src, law=law), machine, s, str(src), postures):
        ch = step.samples
        events.extend(ch.events)
        if step.solution is None:
            continue
        n = len(ch.t)
        cols["t"].append(ch.t)
        cols["p"].append(ch.p)
        cols["R"].append(ch.R)
        cols["q"].append(step.solution.q)
        cols["v"].append(ch.v)
        cols["omega"].append(np.broadcast_to(ch.omega, (n,)))
        cols["line"].append(ch.line)
        cols["end"].append(ch.block_end)
        joint = np.zeros(n, bool) if ch.q is None else np.isfinite(ch.q[:, 0])
        cols["joint"].append(joint)
        rest = np.flatnonzero((ch.v == 0.0) & (np.broadcast_to(ch.omega, (n,)) == 0.0) & ~joint) + held
        rests = np.concatenate([rests, rest[rest > 0]])
        held += n
        for again in (True, False):
            while long_stretch():  # a stretch longer than a window: timed a window at a time
                if pending is not None:
                    yield pending
                    pending = None
                asked = len(seams) if seams is not None else 0
                piece = window()
                yield piece
                keep = seams[-1] if seams is not None and len(seams) > asked else piece.base + piece.commit - CONTEXT
                slide(piece, keep)
            if not again or not len(rests):
                break
            if (len(rest) and rest[-1] > 0 and held > PIECE_MIN) or held >= lead + WINDOW:
                # (the second: a rest in an earlier chunk, a stretch after it as long as a window)
                if pending is not None:
                    yield pending
                pending = cut(int(rests[-1]))
            else:
                break
    if pending is not None and held <= 1:  # nothing after the last piece's end but its events
        pending.events.extend((k - base + len(pending.t) - 1, e) for k, e in events)
        yield pending
    elif held:
        if pending is not None:
            yield pending
        yield cut(held - 1, last=True)
    elif events:  # no motion at all (a program of events only): its events, in a piece of no samples
        nq = machine.model.nq
        yield Recorded(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, nq)), np.zeros(0),
                       np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool), np.zeros(0, bool),
                       [(0, e) for _, e in events], s.rail_plan)


def _angles(R: np.ndarray) -> np.ndarray:
    """Rotation angle between consecutive rotations (rad). A run of consecutive rotations of the
    same bits has one angle (each pair's is its first rotation's with itself: the rounding of
    R R^T, a few 1e-8 rad), computed once (a program of one orientation is one run)."""
    R = np.asarray(R, dtype=float)
    if len(R) < 2:
        return np.zeros(0)
    same = np.all(R[1:] == R[:-1], axis=(1, 2))
    if not same.any():
        return _pair_angles(R[1:], R[:-1])
    out = np.empty(len(R) - 1)
    moved = np.flatnonzero(~same)
    out[moved] = _pair_angles(R[1:][moved], R[:-1][moved])
    rows = np.flatnonzero(same)
    start = np.concatenate([[True], np.diff(rows) > 1])  # a run's first pair
    run = np.cumsum(start) - 1
    first = R[rows[start]]
    out[rows] = _pair_angles(first, first)[run]
    return out


def _pair_angles(Rb: np.ndarray, Ra: np.ndarray) -> np.ndarray:
    """The rotation angle from each ``Ra`` to its ``Rb`` (rad)."""
    D = np.einsum("nij,nkj->nik", Rb, Ra)
    return acos(np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


def stretches(rec: Recorded, open_start: bool = False) -> list[slice]:
    """Rest-to-rest runs of Cartesian samples that move or turn the tool: a sample the law plans at
    rest (neither moving nor turning) inside the program ends one and starts the next; joint-move
    samples are none's. ``open_start``: the first sample starts one wherever it is (a receding
    window's continuation, :class:`Seam`)."""
    n = len(rec.t)
    rest = ((rec.v == 0.0) & (rec.omega == 0.0)) | rec.joint
    out, start = [], (0 if open_start and n and not rec.joint[0] else None)
    for i in np.flatnonzero(rest).tolist():
        if rec.joint[i]:  # a joint move (at rest at its end): the Cartesian rest before it closed the
            start = i  # stretch already; the next one starts from the move's end
            continue
        if start is not None and i > start:
            out.append(slice(start, i + 1))
        start = i
    if start is not None and start < n - 1:  # a program whose last sample is not planned at rest
        out.append(slice(start, n))
    keep = []
    for sl in out:
        if sl.stop - sl.start < 3:
            continue
        moved = np.linalg.norm(np.diff(rec.p[sl], axis=0), axis=1).sum()
        if moved > 1e-9 or moved + _angles(rec.R[sl]).sum() > 1e-9:  # (the turn only where the moves are not enough)
            keep.append(sl)
    return keep


def block_feed(rec: Recorded) -> np.ndarray:
    """Per sample the largest planned path speed of its block (F where the block reaches it): the
    samples after one block end up to and with the next are that block's."""
    block = np.concatenate([[0], np.cumsum(rec.end[:-1])])
    peak = np.zeros(int(block[-1]) + 1)
    np.maximum.at(peak, block, rec.v)
    return peak[block]


@dataclass
class Timing:
    """The new time of every recorded sample, and per recorded step (i - 1 -> i) its stretch's
    index (-1 where the step keeps its recorded duration: joint moves, dwells, standing samples),
    the path coordinate of sample i in that stretch and the step's length there; per stretch its
    (averaged) profile and its start time."""

    t: np.ndarray  # (n,) s
    stretch: np.ndarray  # (n,) int, -1: copied step
    sig: np.ndarray  # (n,) path coordinate of sample i in its stretch (NaN: copied step)
    ds: np.ndarray  # (n,) path coordinate of the step into sample i (NaN: copied step)
    dl: np.ndarray  # (n,) the tool's arc length of the step (m)
    dth: np.ndarray  # (n,) its rotation (rad)
    m0: np.ndarray  # (n, 4) d(p, rail)/dsigma at the step's start, on its block's side (Hermite)
    m1: np.ndarray  # (n, 4) the same at its end
    profiles: list = field(default_factory=list)  # per stretch its jerk.Averaged
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per stretch its start time (s)
    seam: "Seam | None" = None  # a receding window's: where the next window goes on


@dataclass
class Seam:
    """Where a receding window's committed part ends (:data:`WINDOW`), for the next window: the
    raw TOPP-RA profile it continues, at the one solve's sample indices of its grid points (the
    last one is where the next window's own solve starts, at its speed; before it, with the jerk
    limit, the profile the moving average of width ``width`` still reads at the committed part's
    end, so the average goes on unchanged), their ``x = s'^2``, the steps' durations, the time of
    the first grid point (s, the stretch's profile's clock), the one solve's index from which
    the next window holds the recorded samples (:data:`CONTEXT` before the first grid point or the
    commit), and the block feed at the commit (a block longer than the next window's context:
    its peak may lie before it)."""

    grid: np.ndarray
    x: np.ndarray
    dt: np.ndarray
    width: float
    start_s: float
    keep_from: int
    feed: float = 0.0  # the planned peak speed of the block the commit is in (m/s; block_feed)


def limits(machine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The speed, acceleration and jerk each output axis is planned with (SI, the law's shares)."""
    return (SPEED_SHARE * np.array([a.max_speed for a in machine.axes]),
            ACC_SHARE * np.array([a.max_acc for a in machine.axes]),
            JERK_SHARE * np.array([a.jerk_limit for a in machine.axes]))


@dataclass
class Prefix:
    """The raw TOPP-RA profile a receding window continues over its first grid points
    (:class:`Seam`): ``x`` there, the steps' durations between them, the average's width."""

    x: np.ndarray
    dt: np.ndarray
    width: float

    @property
    def r(self) -> int:
        """The grid point the window's own solve starts at."""
        return len(self.x) - 1


SEAM_TOL = 1e-9
"""How far (of the controllable set's upper end) the speed a window carries over may lie outside
the next window's controllable set at the seam and be brought into it: the rounding of the path
coordinate summed from another sample (:func:`redundpost.path.topp.parameterize`'s ``start_tol``)."""


def _solve(sig: np.ndarray, X: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
           pre: Prefix | None, first: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """:func:`redundpost.path.topp.parameterize` of a stretch, at rest at its end; from rest at its
    start, or (``pre``) with its first grid points' profile given and solved on from the last of
    them at its speed. ``first``: a window's first solve, whose bounds are the path's own (the
    window before's at the seam): should the speed carried over still lie above what the window
    can run (it cannot, to the rounding), it is brought down to it, a step of the speed the
    tracking solve's joints and convert's verdict measure, not a refusal."""
    if pre is None:
        return topp.parameterize(sig, X, a, b, c)
    r = pre.r
    try:
        x, dt = topp.parameterize(sig[r:], X[r:], a[r:], b[r:], c[r:], x_start=float(pre.x[-1]),
                                  start_tol=SEAM_TOL)
    except topp.Infeasible:
        if not first:
            raise
        x, dt = topp.parameterize(sig[r:], X[r:], a[r:], b[r:], c[r:], x_start=float(pre.x[-1]),
                                  start_tol=np.inf)
    return np.concatenate([pre.x[:-1], x]), np.concatenate([pre.dt, dt])


def _lowered(sig: np.ndarray, X: np.ndarray, Xn: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
             pre: Prefix | None) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None:
    """The stretch solved (:func:`_solve`) with the lowered speed bound ``Xn`` (``X`` the one before
    it): ``(bound, (x, steps))``. In a window that goes on from another, the speed carried over may
    not slow down in time for the lowered bound just after the prefix: there the bound before is
    kept over 8, 16, 32, ... grid points after the prefix, the first that can be run is taken
    (None: none; what is over is then measured, not hidden)."""
    try:
        return Xn, _solve(sig, Xn, a, b, c, pre)
    except topp.Infeasible:
        if pre is None:
            raise
    k = 8
    while pre.r + k < len(sig):
        Xk = Xn.copy()
        Xk[:pre.r + 1 + k] = X[:pre.r + 1 + k]
        try:
            return Xk, _solve(sig, Xk, a, b, c, pre)
        except topp.Infeasible:
            k *= 2
    return None


def jerk_limited(sig: np.ndarray, x_max: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, Q: np.ndarray,
                 cuts: list[int], v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray,
                 step_s: float, pre: Prefix | None = None, t_from: float = 0.0, g_from: int = 0,
                 g_to: tuple[int, int] | None = None) -> jerk.Averaged:
    """The TOPP-RA profile of one stretch averaged in time so that every axis (the columns of
    ``a`` but the last: joints and the tool's virtual axes, whose values at the grid are ``Q``)
    stays within ``v_max``, ``a_max`` and ``j_max`` (:mod:`redundpost.path.jerk`'s rounds; ``cuts``
    the block ends inside). ``step_s``: where it is measured (the IPO clock). ``pre``: a receding
    window's continuation (:func:`_solve`): the average keeps the prefix's width, and only what
    comes after the committed part (times from ``t_from``, grid points from ``g_from``) is measured
    and changed. ``g_to``: in a receding window, its commit's grid point and the one after which
    nothing is measured (the stop at the window's end is never run: the next window solves on from
    the commit; its deceleration, straight from the acceleration, would widen the average for
    nothing): the time the average passes the latter, or the raw profile's time where its last
    deceleration (to the window's end) begins, if that is before it, but not before the commit."""
    qs = a[:, :-1]
    qss, qsss = jerk.curvature(sig, Q, cuts)
    X = np.array(x_max, dtype=float)
    x, steps = _solve(sig, X, a, b, c, pre, first=True)
    if pre is None:
        u = (x[1:] - x[:-1]) / (2.0 * np.diff(sig))
        with np.errstate(divide="ignore", invalid="ignore"):
            width = float(np.nanmax(np.where(np.isfinite(j_max), np.abs(qs[:-1] * u[:, None]) / j_max, 0.0),
                                    initial=0.0))
    else:
        width = pre.width
    prof = jerk.Averaged(sig, x, steps, width)
    bound = np.sqrt(np.maximum(np.asarray(x_max, dtype=float), 0.0))
    fixed = np.zeros(len(sig), bool)
    if pre is not None:
        fixed[:pre.r + 1] = True  # the prefix's bounds are the window before's (its start speed among them)
    for _ in range(jerk.MAX_ROUNDS):
        got = jerk.measure(prof, qs, qss, qsss, v_max / SPEED_SHARE, a_max / ACC_SHARE, j_max, step_s)
        over = (np.maximum(np.maximum(got.speed, got.acc), got.jerk) > 1.0) & (got.t >= t_from)
        # the speed bound of the grid (the feed, the junction caps) where the average passes each point
        at = prof.time_of(sig)
        v_at = prof.at(at)[1]
        fast = (v_at > bound * (1.0 + 1e-9) + 1e-12) & (np.arange(len(sig)) >= g_from)
        if g_to is not None:  # (the average reads the raw profile's last deceleration from its start's raw time)
            rising = np.flatnonzero(np.diff(prof.x) > 0.0)
            stop = int(rising[-1]) + 1 if len(rising) else 0  # the raw profile falls from here to the end
            # (just before that raw time: at it the raw profile's acceleration is the deceleration's)
            t_end = max(float(at[g_to[0]]), min(float(at[g_to[1]]), float(prof.T[stop]) - 1e-9))
            over &= got.t <= t_end
            fast &= at <= t_end
        if not np.any(over) and not np.any(fast):
            break
        if np.any(fast) and not np.any(over):  # the average above a grid point's own bound: lower its window
            ratio = np.where(fast, (bound / np.where(fast, v_at, 1.0)) ** 2, 1.0)
            got_x = _lowered(sig, X, np.where(fixed, X, np.minimum(X, np.maximum(x, 0.0) * _spread(
                fast, ratio * 0.99, prof, sig))), a, b, c, pre)
            if got_x is None:
                break
            X, (x, steps) = got_x
            prof = jerk.Averaged(sig, x, steps, prof.width)
            continue
        # the path jerk term alone over its limit: a wider average (not in a window that goes on
        # from another: the committed part was averaged with the width it has); else a lower speed
        # where the window of each sample over its limits averages the profile
        pj = over & (got.path_jerk > 1.0)
        if np.any(pj) and pre is None:
            prof = jerk.Averaged(sig, x, steps, prof.width * min(2.0, 1.02 * float(got.path_jerk[pj].max())))
            continue
        scale = np.ones(len(sig))
        for k in np.flatnonzero(over):
            f = min(1.0 / max(got.speed[k], 1.0) ** 2, 1.0 / max(got.acc[k], 1.0),
                    1.0 / max(got.jerk[k], 1.0) ** (2.0 / 3.0)) * 0.98
            s_lo = prof.raw(np.array([got.t[k] - prof.width]))[0][0]
            s_hi = prof.raw(np.array([got.t[k]]))[0][0]
            i0 = max(int(np.searchsorted(sig, s_lo, side="right")) - 1, 0)
            i1 = min(int(np.searchsorted(sig, s_hi, side="left")), len(sig) - 1)
            scale[i0:i1 + 1] = np.minimum(scale[i0:i1 + 1], f)
        got_x = _lowered(sig, X, np.where(fixed, X, np.minimum(X, np.maximum(x, 0.0) * scale)), a, b, c, pre)
        if got_x is None:
            break
        X, (x, steps) = got_x
        prof = jerk.Averaged(sig, x, steps, prof.width)
    return prof


def _spread(mask: np.ndarray, factor: np.ndarray, prof: jerk.Averaged, sig: np.ndarray) -> np.ndarray:
    """Per grid point the least ``factor`` of the marked grid points whose average takes its speed
    from it (those within the path the profile runs in the average's width before each); 1 elsewhere."""
    out = np.ones(len(sig))
    marked = np.flatnonzero(mask)
    t_i = prof.time_of(sig[marked])
    i0 = np.maximum(np.searchsorted(sig, prof.raw(t_i - prof.width)[0], side="right") - 1, 0)
    i1 = np.searchsorted(sig, prof.raw(t_i)[0]) + 1
    for a, b, f in zip(i0.tolist(), i1.tolist(), factor[marked].tolist()):
        out[a:b] = np.minimum(out[a:b], f)
    return out


def _junction_caps(sig: np.ndarray, q: np.ndarray, cuts: list[int], jump: np.ndarray, ipo_s: float,
                   x_max: np.ndarray) -> None:
    """In place on ``x_max``: the speed cap of each block end ``cuts`` (grid indices, the joints
    ``q`` at the grid) that carries speed where the joints turn (:func:`retime`): s' at most
    ``jump ipo / (2 |dq/dsigma+ - dq/dsigma-|)`` within one and a half IPO steps of it (path
    coordinate within ``1.5 cap ipo``) and at its grid neighbours. The caps are per block end in
    one pass over arrays, the grid points each reaches found by bisection of the grid."""
    c = np.array([j for j in cuts if 2 <= j <= len(sig) - 3], dtype=np.int64)
    if not len(c):
        return
    left = (q[c] - q[c - 1]) / (sig[c] - sig[c - 1])[:, None]
    right = (q[c + 1] - q[c]) / (sig[c + 1] - sig[c])[:, None]
    J = np.abs(right - left)
    with np.errstate(divide="ignore"):
        cap = np.min(np.where(J > 0, jump * ipo_s / (2.0 * np.where(J > 0, J, 1.0)), np.inf), axis=1)
    reach = 1.5 * cap * ipo_s
    finite = np.isfinite(cap)  # no turn: no cap
    c, cap, reach = c[finite], cap[finite], reach[finite]
    lo = np.minimum(np.searchsorted(sig, sig[c] - reach, side="left") - 1, c - 1).clip(0)
    hi = np.maximum(np.searchsorted(sig, sig[c] + reach, side="right") + 1, c + 2).clip(max=len(sig))
    # every block end's grid points lo..hi - 1 in one array (the block end each belongs to: own)
    size = hi - lo
    own = np.repeat(np.arange(len(c)), size)
    at = np.arange(int(size.sum())) - np.repeat(np.cumsum(size) - size, size) + lo[own]
    near = (np.abs(sig[at] - sig[c[own]]) <= reach[own]) | (np.abs(at - c[own]) <= 1)
    np.minimum.at(x_max, at[near], (cap * cap)[own[near]])


def retime(rec: Recorded, machine, ipo_s: float, t0: float = 0.0, seam: Seam | None = None, *,
           law: TimeLaw | None = None) -> Timing:
    """The time-optimal time law of :func:`stretches` (module docstring, item 2), with the axes'
    jerk limited where the S-curve law is on (``law.s_curve``; ``law`` None: the machine file's
    :class:`TimeLaw`, whose path limits it also takes); ``t0`` the new time
    of the first sample (a piece's: the times summed on from it in the order the whole program's are).
    For the samples ``rec.lead`` .. ``rec.commit`` (:meth:`Recorded.committed`; ``t0`` the time of
    the first of them): a receding window (``commit`` set) solves its last stretch to rest at the
    window's end and commits it up to ``commit``, its :class:`Seam` in the result; the window after
    (``seam``, the one before's) builds the first stretch's problem over its context too and solves
    it on from the seam's profile."""
    law = TimeLaw.from_machine(machine, ipo_s) if law is None else law
    n = len(rec.t)
    lo = rec.lead
    hi = n - 1 if rec.commit is None else rec.commit
    vmax, amax, jmax = limits(machine)
    jump = JUMP_SHARE * np.array([a.max_acc for a in machine.axes])
    idx = machine.output_index
    feed = block_feed(rec)
    if seam is not None and n:  # the block the last window's commit is in: its peak, wherever it was
        block = np.concatenate([[0], np.cumsum(rec.end[:-1])])
        mine = block == block[lo]
        feed[mine] = np.maximum(feed[mine], seam.feed)
    dt = np.concatenate([[0.0], np.diff(rec.t)])
    stretch = np.full(n, -1, dtype=np.int64)
    sig1, ds = np.full(n, np.nan), np.full(n, np.nan)
    dl = np.concatenate([[0.0], np.linalg.norm(np.diff(rec.p, axis=0), axis=1)])
    dth = np.concatenate([[0.0], _angles(rec.R)])
    rail = next((a.q_index for a in machine.axes if a.kind == "prismatic"), None)
    Y = np.column_stack([rec.p, rec.q[:, rail] if rail is not None else np.zeros(n)])
    m0, m1 = np.zeros((n, 4)), np.zeros((n, 4))
    profiles, first, kepts = [], [], []
    # the tool's virtual axes (arc length, rotation angle): the path jerk of [path] jerk_mm_s3, the
    # rotation none
    jv = np.concatenate([jmax, [JERK_SHARE * law.path_jerk, np.inf]]) if law.s_curve else None
    for sl in stretches(rec, open_start=seam is not None):
        sig, x_max, a, b, c, keep = topp.joint_path_problem(rec.p[sl], rec.R[sl], rec.q[sl][:, idx], feed[sl],
                                                            vmax, amax, law.path_acc, law.orient_speed,
                                                            law.orient_acc, dth=dth[sl.start + 1:sl.stop])
        if len(sig) < 2:
            continue
        kept = np.flatnonzero(keep) + sl.start
        # a junction that carries speed: the joints' dq/dsigma turns there within no length, so the
        # joint velocity jumps by s' |dq/dsigma+ - dq/dsigma-| from one sample to the next; over the
        # two steps around a block end (one IPO cycle between them, at least half of it a mean
        # step) that reads as 2 s' J / ipo: s' is held to JUMP_SHARE a_max ipo / (2 J) there and
        # within one and a half IPO steps of it
        cuts = (np.flatnonzero(rec.end[kept[1:-1]]) + 1).tolist()
        _junction_caps(sig, rec.q[kept][:, idx], cuts, jump, ipo_s, x_max)
        # the tangents of the tool's position and the rail along the path coordinate, per block (a
        # block end's own on each side: the corner the path has there stays); the resampling runs
        # the cubic Hermite through them (resample)
        # (the rail's monotone: never beyond its samples)
        m0[kept[1:]], m1[kept[1:]] = topp.block_tangents(sig, Y[kept], [0] + cuts + [len(kept) - 1], monotone=3)
        # the tool's speed as resampled: within step i the Hermite's |dp/dsigma| (its largest over
        # the step) times s', and s'^2 is linear between the step's grid points, so the feed holds
        # over the whole step when it holds at both its ends with that largest factor (the
        # three-point derivative of the grid alone reads less where |dp/dsigma| changes from one
        # step to the next: 1.003 F on the long benchmark program, beyond verify's allowance)
        fac = hermite_speed(rec.p[kept[:-1]], rec.p[kept[1:]], m0[kept[1:], :3], m1[kept[1:], :3], np.diff(sig))
        f_step = feed[kept[1:]]  # the step's block's (the step into a sample is its block's)
        # (a block without a planned tool speed, rotation only, has no feed bound: its steps' factor
        # is the rounding's, as the grid's A_ZERO)
        bounded = (fac > topp.A_ZERO) & (f_step > 0.0)
        cap = np.where(bounded, (f_step / np.where(bounded, fac, 1.0)) ** 2, np.inf)
        x_max[:-1] = np.minimum(x_max[:-1], cap)
        x_max[1:] = np.minimum(x_max[1:], cap)
        # the tool's arc length and rotation at the kept samples from the stretch's start (left-out
        # ones joined): the virtual axes' values, and their steps the steps' length and rotation
        l_k = np.concatenate([[0.0], np.cumsum(dl[sl.start + 1:sl.stop])])[kept - sl.start]
        th_k = np.concatenate([[0.0], np.cumsum(dth[sl.start + 1:sl.stop])])[kept - sl.start]
        pre, start_s, g_from, t_from = None, None, 0, 0.0
        if seam is not None and sl.start == 0:  # the window before's profile goes on: its grid points
            # here, the problem from the first of them on (the context before it only for the
            # differences, caps and tangents)
            at = np.searchsorted(kept, seam.grid - rec.base)
            if np.any(at >= len(kept)) or not np.array_equal(kept[np.minimum(at, len(kept) - 1)], seam.grid - rec.base):
                raise RuntimeError("a receding window's seam is not on the next window's grid")
            g0 = int(at[0])
            sig, x_max, a, b, c = sig[g0:], x_max[g0:], a[g0:], b[g0:], c[g0:]
            kept, l_k, th_k = kept[g0:], l_k[g0:], th_k[g0:]
            cuts = [j - g0 for j in cuts if 1 <= j - g0 <= len(kept) - 2]
            pre = Prefix(np.asarray(seam.x, dtype=float), np.asarray(seam.dt, dtype=float), seam.width)
            start_s, g_from, t_from = seam.start_s, int(np.searchsorted(kept, lo)), t0 - seam.start_s
        if law.s_curve:
            vv = np.concatenate([vmax, [np.inf, np.inf]])  # the virtual axes' speeds are x_max's already
            av = np.concatenate([amax, [law.path_acc, law.orient_acc]])
            Q = np.column_stack([rec.q[kept][:, idx], l_k, th_k])
            g_to = None
            if rec.commit is not None and kept[0] <= hi < kept[-1]:
                # measured up to half the horizon beyond the commit: the next window goes on from
                # the profile the average reads at the commit and from its speed, so what follows
                # the commit must already be within the limits there (the next window could not
                # slow down for it in time); the stop at the window's end is not run
                g_to = (int(np.searchsorted(kept, hi)), min(int(np.searchsorted(kept, hi + HORIZON // 2)),
                                                            len(kept) - 1))
            prof = jerk_limited(sig, x_max, a, b, c, Q, cuts, vv, av, jv, ipo_s, pre, t_from, g_from, g_to)
        else:
            on_rail = None
            if rail is not None:  # the rail as the resampling runs it (the Hermite through its tangents)
                col = list(idx).index(rail)
                on_rail = RailCurve(rec.q[kept, rail], m0[kept[1:], 3], m1[kept[1:], 3], float(amax[col]), ipo_s)
            x, steps = _within_by_differences(sig, x_max, a, b, c, rec.q[kept][:, idx], amax, pre, on_rail)
            prof = jerk.Averaged(sig, x, steps, 0.0)
        # the step between kept samples k0 -> k1 is the recorded step into k1 (the profile's own
        # step where it is not averaged); standing samples between them (left out: no length) take
        # no time
        dt[sl.start + 1:sl.stop] = 0.0
        dt[kept[1:]] = prof.dt if prof.width == 0.0 else np.diff(prof.time_of(sig))
        stretch[kept[1:]] = len(profiles)
        sig1[kept[1:]] = sig[1:]
        ds[kept[1:]] = np.diff(sig)
        profiles.append(prof)
        first.append((kept[0], start_s))
        kepts.append(kept)
        dl[kept[1:]], dth[kept[1:]] = np.diff(l_k), np.diff(th_k)
    dt[:lo] = 0.0  # the context's samples: the window before timed them
    dt[lo] = t0
    t = np.cumsum(dt)
    starts = np.array([t[k] if s0 is None else s0 for k, s0 in first], dtype=float)
    out = None
    if rec.commit is not None:
        out = _seam(rec, t, profiles[-1], kepts[-1], float(starts[-1]), hi, feed) if kepts and \
            kepts[-1][0] <= hi < kepts[-1][-1] else None
        if out is None:
            raise RuntimeError("a receding window's commit is not in its last stretch")
    part = slice(lo, hi + 1)
    return Timing(t[part], stretch[part], sig1[part], ds[part], dl[part], dth[part], m0[part], m1[part], profiles,
                  starts, out)


def _seam(rec: Recorded, t: np.ndarray, prof: jerk.Averaged, kept: np.ndarray, start_s: float, c: int,
          feed: np.ndarray) -> Seam:
    """A receding window's :class:`Seam` at its commit ``c`` (a grid point of its last stretch,
    whose profile ``prof`` on the samples ``kept`` started at ``start_s``): the raw profile's grid
    points from the last one the average at ``t[c]`` reads (``width`` before it) to the first at or
    after it; without the average (width 0) the commit alone."""
    gc = int(np.searchsorted(kept, c))
    if gc >= len(kept) or kept[gc] != c:
        raise RuntimeError("a receding window's commit is not a grid point")
    if prof.width == 0.0:
        g0 = g1 = gc
        t_first = float(t[c])
    else:
        tl = float(t[c]) - start_s
        g1 = max(int(np.searchsorted(prof.T, tl, side="left")), gc)
        g0 = min(max(int(np.searchsorted(prof.T, tl - prof.width, side="right")) - 1, 0), gc)
        t_first = start_s + float(prof.T[g0])
    if g1 >= len(kept) - 1:
        raise RuntimeError("a receding window's seam reaches its end")
    grid = kept[g0:g1 + 1] + rec.base
    return Seam(grid, prof.x[g0:g1 + 1].copy(), prof.dt[g0:g1].copy(), prof.width, t_first,
                int(grid[0]) - CONTEXT, float(feed[c]))


HERMITE_POINTS = 33
"""Points per step at which :func:`hermite_speed` evaluates the Hermite's speed (its derivative is
a quadratic in the step's parameter: between points 1/32 apart its norm departs from the largest
sampled by a few 1e-7 of itself on the samples, within verify's rounding allowance)."""


def hermite_speed(p0: np.ndarray, p1: np.ndarray, m0: np.ndarray, m1: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Per step the largest ``|dH/dsigma|`` of the cubic Hermite from ``p0`` to ``p1`` (k, 3) with
    tangents ``m0``, ``m1`` (k, 3, per unit of path coordinate) over a step of ``D`` (k,) (the
    curve :func:`resample` runs: ``H(lam) = h00 p0 + h10 D m0 + h01 p1 + h11 D m1``, lam = the
    step's share of the path coordinate, so ``dH/dsigma = H'(lam) / D``)."""
    p0, p1, m0, m1 = (np.ascontiguousarray(z, dtype=float).reshape(-1, 3) for z in (p0, p1, m0, m1))
    D = np.ascontiguousarray(D, dtype=float)
    out = np.empty(len(D))
    _hermite(p0, p1, m0, m1, D, len(D), *_HERMITE_COEFFS, HERMITE_POINTS, out)
    return out


_HERMITE_COEFFS = tuple(np.ascontiguousarray(z) for z in (
    6 * np.linspace(0.0, 1.0, HERMITE_POINTS) - 6 * np.linspace(0.0, 1.0, HERMITE_POINTS) ** 2,
    3 * np.linspace(0.0, 1.0, HERMITE_POINTS) ** 2 - 4 * np.linspace(0.0, 1.0, HERMITE_POINTS) + 1,
    3 * np.linspace(0.0, 1.0, HERMITE_POINTS) ** 2 - 2 * np.linspace(0.0, 1.0, HERMITE_POINTS)))
"""The coefficients of ``d = p1 - p0``, ``D m0`` and ``D m1`` in ``H'(lam)`` at the step's points."""
_hermite = native.function("rp_hermite_speed", None, native.F64, native.F64, native.F64, native.F64, native.F64,
                           native.INT, native.F64, native.F64, native.F64, native.INT, native.F64)
"""rp_hermite_speed(p0, p1, m0, m1, D, k, c0, c1, c2, points, out): :func:`hermite_speed`
(``redundpost/native/topp.c``; its reference in numpy: ``tests/oracles/hermite.py``)."""


DIFFERENCE_PASSES = 6
"""Re-solves of a stretch at most whose joints, by finite differences over the new steps, are
above their acceleration share (:func:`_within_by_differences`)."""


def _within_by_differences(sig: np.ndarray, x_max: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                           q: np.ndarray, amax: np.ndarray, pre: Prefix | None = None,
                           rail: "RailCurve | None" = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`redundpost.path.topp.parameterize`, then the joints ``q`` (N + 1, axes) read as a
    written program reads them: the speed of each step ``dq / dt``, the acceleration the change of
    that speed over the mean of two steps. TOPP-RA holds ``|q' u + q'' x| <= amax`` at the grid
    points, with q'' from three-point differences; where the joint path's curvature changes within
    a step (the null-space pull's rate limit engaging under ``--rail auto``: the rail reverses
    just after a joint move, kukacnc-cell's line 17 at 1.11 times its share), the differences read
    more. There x_max is lowered by that ratio at the grid point and its neighbours (speeds times
    lambda: accelerations times lambda^2 = x times lambda^2) and the stretch solved again, at
    most :data:`DIFFERENCE_PASSES` times. ``pre``: a receding window's continuation
    (:func:`_solve`), whose prefix is the window before's and is neither read nor lowered (the
    start speed carried over stays; where it cannot slow down for a lowered bound, the last
    admissible pass is kept). ``rail``: the rail as :func:`resample` runs it (its cubic Hermite
    between the grid points, :class:`RailCurve`), read by the second difference over one IPO cycle
    as well (a written program's), which sees the Hermite's curvature within a step where the rail
    brakes to its stroke end under ``--rail auto`` (the grid's own steps read 0.95 of E1's
    acceleration there, the IPO cycles 1.06). Returns ``(x, steps)``."""
    x_max = np.array(x_max, dtype=float)
    r = 0 if pre is None else pre.r
    x, steps = _solve(sig, x_max, a, b, c, pre, first=True)
    for _ in range(DIFFERENCE_PASSES):
        if len(steps) < 2:
            return x, steps
        V = np.diff(q, axis=0) / steps[:, None]
        A = np.diff(V, axis=0) / (0.5 * (steps[1:] + steps[:-1]))[:, None]
        ratio = np.max(np.abs(A) / amax[None, :], axis=1)  # at interior grid point j + 1
        if rail is not None:
            ratio = np.maximum(ratio, rail.ratio(sig, x, steps)[1:-1])
        over = np.flatnonzero((ratio > 1.0 + 1e-6) & (np.arange(1, len(ratio) + 1) > r))
        if not len(over):
            return x, steps
        lowered = x_max.copy()
        for j in over.tolist():
            near = slice(max(j, r + 1 if pre is not None else 0), j + 3)
            lowered[near] = np.minimum(lowered[near], x[near] / ratio[j])
        try:
            x, steps = _solve(sig, lowered, a, b, c, pre)
        except topp.Infeasible:
            if pre is None:
                raise
            return x, steps
        x_max = lowered
    return x, steps


RAIL_PHASES = 4
"""Phases per IPO cycle at which :class:`RailCurve` reads the rail's second difference (the written
program's IPO grid lies anywhere against a stretch's start)."""


@dataclass
class RailCurve:
    """The rail along one stretch as :func:`resample` runs it: its values at the grid points ``r``
    (N + 1) and per step the Hermite tangents at its start and end ``m0``, ``m1`` (N, per unit of
    path coordinate), its acceleration share ``amax`` and the IPO clock ``ipo_s``."""

    r: np.ndarray
    m0: np.ndarray
    m1: np.ndarray
    amax: float
    ipo_s: float

    def ratio(self, sig: np.ndarray, x: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Per grid point the largest |second difference over one IPO cycle| / amax of the rail
        under the profile ``(x, steps)``, the differences centred in the steps beside the point
        (read at :data:`RAIL_PHASES` phases per cycle)."""
        T = np.concatenate([[0.0], np.cumsum(steps)])
        h = self.ipo_s
        out = np.zeros(len(sig))
        if not np.isfinite(T[-1]) or T[-1] <= 2 * h:
            return out
        tc = np.arange(h, T[-1] - h, h / RAIL_PHASES)
        r = [self._at(tc + d, sig, x, T) for d in (-h, 0.0, h)]
        A = np.abs(r[0] - 2 * r[1] + r[2]) / (h * h) / self.amax
        i = np.clip(np.searchsorted(T, tc, side="right") - 1, 0, len(steps) - 1)
        np.maximum.at(out, i, A)  # the step's start and end grid points
        np.maximum.at(out, i + 1, A)
        return out

    def _at(self, t: np.ndarray, sig: np.ndarray, x: np.ndarray, T: np.ndarray) -> np.ndarray:
        """The rail at the profile's times ``t``: the step's exact progress (constant path
        acceleration), then the Hermite at that share of the step."""
        i = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2)
        D = sig[i + 1] - sig[i]
        tau = np.clip(t - T[i], 0.0, T[i + 1] - T[i])
        u = (x[i + 1] - x[i]) / (2.0 * D)
        lam = np.clip((np.sqrt(np.maximum(x[i], 0.0)) * tau + 0.5 * u * tau * tau) / D, 0.0, 1.0)
        L = lam
        return ((2 * L**3 - 3 * L**2 + 1) * self.r[i] + (L**3 - 2 * L**2 + L) * D * self.m0[i]
                + (-2 * L**3 + 3 * L**2) * self.r[i + 1] + (L**3 - L**2) * D * self.m1[i])


def _slerp(Ra: np.ndarray, Rb: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Ra exp(lam log(Ra^T Rb)) per row (the geodesic; Rodrigues). A row whose two rotations are
    the same bits is Ra (its Ra^T Ra is symmetric to the bit: no axis), so only the others are
    computed (a program of one orientation has none)."""
    turn = np.flatnonzero(np.any(Ra != Rb, axis=(1, 2)))
    out = np.array(Ra, dtype=float)
    if len(turn):
        out[turn] = _geodesic(Ra[turn], Rb[turn], np.asarray(lam)[turn])
    return out


def _geodesic(Ra: np.ndarray, Rb: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """:func:`_slerp` of every row."""
    D = np.einsum("nji,njk->nik", Ra, Rb)  # Ra^T Rb
    ang = acos(np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    w = np.stack([D[:, 2, 1] - D[:, 1, 2], D[:, 0, 2] - D[:, 2, 0], D[:, 1, 0] - D[:, 0, 1]], axis=1)
    sn = np.linalg.norm(w, axis=1)
    k = w / np.where(sn > 0, sn, 1.0)[:, None]
    th = lam * ang
    K = np.zeros((len(k), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    # products by einsum, not matmul: numpy's matmul of stacked 3 x 3 matrices calls the BLAS, whose
    # kernels (OPENBLAS_CORETYPE) sum in different orders, and the written digits would follow them
    sn, cs = sin_cos(th)
    E = np.eye(3) + sn[:, None, None] * K + (1.0 - cs)[:, None, None] * np.einsum("nij,njk->nik", K, K)
    return np.where((sn > 0)[:, None, None], np.einsum("nij,njk->nik", Ra, E), Ra)


def resample(rec: Recorded, tm: Timing, machine, ipo_s: float, chunk_size: int = 8192, first: bool = True,
             index0: int = 0, last: bool = True) -> tuple[list[SampleChunk], np.ndarray, np.ndarray | None]:
    """The new time law at the IPO clock (module docstring, item 3), in chunks; the new samples'
    times and the recorded rail at each (None: no rail). ``first`` False: a piece after the first
    (:func:`pieces`), whose first sample the piece before wrote already; ``index0`` the global
    index of the piece's first new sample; ``last`` False: a receding window's committed part,
    whose last time is a new sample only where the IPO grid or a block end has one (the samples
    do not depend on where the windows end)."""
    T = tm.t
    grid = np.arange(int(math.floor(T[0] / ipo_s + 1e-9)) + 1, int(math.floor(T[-1] / ipo_s + 1e-9)) + 1) * ipo_s
    ends = T[rec.end]
    near = np.zeros(len(grid), bool)
    if len(ends) and len(grid):  # a grid time within 1e-9 s of a block end's (the nearest end on either side)
        e = np.sort(ends)
        j = np.searchsorted(e, grid)
        near = (np.abs(grid - e[np.minimum(j, len(e) - 1)]) < 1e-9) | (np.abs(grid - e[np.maximum(j - 1, 0)]) < 1e-9)
    # a joint move keeps its recorded samples at their new times, not the grid: its steps keep their
    # recorded durations, and a grid of another phase would interpolate its trapezoid linearly
    # between them (the first step from rest then read 1.24 times the acceleration)
    joint = np.flatnonzero(rec.joint)
    if len(joint):
        run0 = joint[np.concatenate([[True], np.diff(joint) > 1])]  # each joint move's first and last sample
        run1 = joint[np.concatenate([np.diff(joint) > 1, [True]])]
        lo_t, hi_t = T[np.maximum(run0 - 1, 0)], T[run1]
        k = np.maximum(np.searchsorted(lo_t, grid, side="left") - 1, 0)
        near = near | ((grid > lo_t[k]) & (grid <= hi_t[k]))
    tau = np.unique(np.concatenate([[T[0]], grid[~near], ends, T[joint], [T[-1]] if last else []]))
    tau = tau[np.concatenate([[True], np.diff(tau) > 1e-9])]
    if not first:
        tau = tau[1:]
    # the recorded step each new sample lies in: i - 1 -> i with T[i - 1] < tau <= T[i]
    il = np.searchsorted(T, tau, side="left")
    ir = np.searchsorted(T, tau, side="right") - 1
    exact = ir >= il  # a recorded sample at this time (the last of those at it: zero-length steps)
    i = np.clip(np.where(exact, ir, il), 0, len(T) - 1)
    cend = np.cumsum(rec.end)
    at_end = exact & ((cend[ir] - np.where(il > 0, cend[np.maximum(il - 1, 0)], 0)) > 0)
    lo = np.maximum(i - 1, 0)
    span = T[i] - T[lo]
    d = tau - T[lo]
    lam = np.where(span > 0, d / np.where(span > 0, span, 1.0), 1.0)
    topp_step = np.isfinite(tm.ds[i]) & (span > 0)
    sdot = np.zeros(len(tau))
    if np.any(topp_step):  # the stretch's profile at the new time: its exact progress in the step
        k = np.where(topp_step, tm.stretch[i], -1)
        for j in np.unique(k[k >= 0]).tolist():
            sel = np.flatnonzero(k == j)
            s_at, v_at = tm.profiles[j].at(tau[sel] - tm.starts[j])[:2]
            D = tm.ds[i[sel]]
            lam[sel] = np.clip((s_at - (tm.sig[i[sel]] - D)) / D, 0.0, 1.0)
            sdot[sel] = v_at
    lam = np.where(exact, 1.0, lam)
    p = rec.p[lo] + lam[:, None] * (rec.p[i] - rec.p[lo])
    rail = next((a.q_index for a in machine.axes if a.kind == "prismatic"), None)
    rail_at = rec.q[lo, rail] + lam * (rec.q[i, rail] - rec.q[lo, rail]) if rail is not None else None
    if np.any(topp_step):  # within a TOPP step: the cubic Hermite through its ends and tangents, so the
        # path's direction turns smoothly between recorded samples (a chord polygon would turn it at
        # each sample, and the joints with it)
        L, D = lam[:, None], np.where(topp_step, tm.ds[i], 0.0)[:, None]
        h00, h10, h01, h11 = 2 * L**3 - 3 * L**2 + 1, L**3 - 2 * L**2 + L, -2 * L**3 + 3 * L**2, L**3 - L**2
        Ylo = np.column_stack([rec.p[lo], rec.q[lo, rail] if rail is not None else np.zeros(len(lo))])
        Yi = np.column_stack([rec.p[i], rec.q[i, rail] if rail is not None else np.zeros(len(i))])
        H = h00 * Ylo + h10 * D * tm.m0[i] + h01 * Yi + h11 * D * tm.m1[i]
        p = np.where(topp_step[:, None], H[:, :3], p)
        if rail is not None:
            rail_at = np.where(topp_step, H[:, 3], rail_at)
    p[exact] = rec.p[i[exact]]  # a recorded sample's pose as it was (a standing pose stays bit for bit)
    if rail is not None:
        rail_at[exact] = rec.q[i[exact], rail]
    R = _slerp(rec.R[lo], rec.R[i], lam)
    R[exact] = rec.R[i[exact]]
    q = rec.q[lo] + lam[:, None] * (rec.q[i] - rec.q[lo])
    q[exact] = rec.q[i[exact]]
    joint = rec.joint[i]
    # planned speeds: the TOPP's s' times the step's length per unit of path coordinate; copied steps
    # their recorded speeds, interpolated
    per = np.where(topp_step, 1.0 / np.where(topp_step, tm.ds[i], 1.0), 0.0)
    v = np.where(topp_step, sdot * tm.dl[i] * per, rec.v[lo] + lam * (rec.v[i] - rec.v[lo]))
    om = np.where(topp_step, sdot * tm.dth[i] * per, rec.omega[lo] + lam * (rec.omega[i] - rec.omega[lo]))
    block_end = at_end
    line = rec.line[i]
    # events: before the first new sample of the recorded step that ends at their sample
    ev_at = np.searchsorted(i, [k for k, _ in rec.events], side="left")
    events = sorted(((int(k), e) for k, (_, e) in zip(ev_at.tolist(), rec.events)), key=lambda x: x[0])
    n = len(tau)
    e_pos = 0
    chunks = []
    # chunks end at the global multiples of chunk_size, as one piece of the whole program would
    # cut them (the solve's and the writer's chunks do not depend on where the pieces end)
    cuts = [0] + list(range(chunk_size - index0 % chunk_size, n, chunk_size)) + [n]
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b <= a:
            continue
        ev = []
        while e_pos < len(events) and (events[e_pos][0] < b or b == n):
            ev.append(events[e_pos])
            e_pos += 1
        Qj = np.where(joint[a:b, None], q[a:b], np.nan) if np.any(joint[a:b]) else None
        chunks.append(SampleChunk(index0 + a, tau[a:b].copy(), p[a:b], R[a:b], line[a:b].astype(np.int64), v[a:b],
                                  block_end[a:b], [(k + index0, e) for k, e in ev], om[a:b], Qj))
    return chunks, tau, rail_at


@dataclass
class _RailReplay:
    """A prescribed rail held on the recorded rail at the same path position: the recorded rail
    values at their new times (the interface of :class:`redundpost.solver.railplan.RailPlan`), from
    the chunk before the newest handed on (the solve fetches one chunk ahead of the one it solves)."""

    t: np.ndarray
    r: np.ndarray

    def extend(self, t: np.ndarray, r: np.ndarray) -> None:
        self.t, self.r = np.concatenate([self.t, t]), np.concatenate([self.r, r])

    def forget_before(self, t: float) -> None:
        """Drops the values before ``t`` but the last of them (what is left interpolates from ``t`` on)."""
        k = max(int(np.searchsorted(self.t, t, side="left")) - 1, 0)
        self.t, self.r = self.t[k:], self.r[k:]

    def at(self, t: np.ndarray) -> np.ndarray:
        return np.interp(t, self.t, self.r)


@dataclass
class TimedRun:
    """What :func:`stream_timed` makes: the tracking solve's steps (a stream: the durations are
    the program's once it is read to its end), the recorded time law's and the new duration (s)."""

    steps: Iterable[Solved]
    recorded_s: float
    duration_s: float
    rail_plan: object = None  # the one solve's rail plan (its corridor for the report), if any


def stream_timed(src: str | Path, machine, settings: ClikSettings, inputs: InputOptions | None = None,
                 postures: Postures | None = None, budget=None, *, law: TimeLaw | None = None) -> TimedRun:
    """One solve, the time-optimal time law, the tracking solve (module docstring), streamed by the
    pieces of :func:`pieces`: the one solve runs a piece ahead of the tracking solve, so what is
    held is a piece's samples and their new ones, not the program's; ``postures``: as
    :func:`pieces`', ``budget`` too; ``law``: the run's time law (its path limits, whether the
    S-curve is on; None: the machine file's)."""
    law = TimeLaw.from_machine(machine, settings.ipo_s) if law is None else law
    run = TimedRun([], 0.0, 0.0)
    rail: list = []
    seams: list = []  # where each window's successor holds the recorded samples from (pieces)
    source = pieces(src, machine, settings, inputs, postures, rail, budget, seams, law=law)
    head = next(source, None)  # the rail plan is made before the first piece
    run.rail_plan = rail[0] if rail else None
    s = replace(settings, stop_on_speed=False)
    has_rail = any(a.kind == "prismatic" for a in machine.axes)
    replay = _RailReplay(np.zeros(0), np.zeros(0)) if has_rail else None
    if replay is not None:  # the rail on its recorded path at the new times, auto's too (module docstring)
        s = replace(s, rail=RailStrategy("plan"), rail_plan=replay)

    def chunks() -> Iterator[SampleChunk]:
        piece, k, offset, index0 = head, 0, 0.0, 0
        seam: Seam | None = None  # the last window's, for the piece after it
        partial: SampleChunk | None = None  # a piece's last chunk short of chunk_size: joined to the next
        before = 0.0  # the first time of the chunk handed on last (the solve may not have solved it)
        while piece is not None:
            if not len(piece.t):  # events only: handed on as they are, nothing to time or solve
                yield empty_chunk(index0, [(index0 + i, e) for i, e in piece.events])
                piece, k = next(source, None), k + 1
                continue
            tm = retime(piece, machine, settings.ipo_s, offset, seam, law=law)
            seam = tm.seam
            if seam is not None:
                seams.append(seam.keep_from)
            piece = piece.committed()
            out, tau, rail_at = resample(piece, tm, machine, settings.ipo_s, chunk_size=CHUNK, first=k == 0,
                                         index0=index0, last=seam is None)
            if replay is not None and rail_at is not None:
                replay.extend(tau, rail_at)
            index0 += len(tau)
            offset = float(tm.t[-1])
            run.recorded_s, run.duration_s = float(piece.t[-1]), offset
            piece, k = next(source, None), k + 1
            for ch in out:
                if partial is not None:
                    ch, partial = concat_chunks([partial, ch]), None
                if piece is not None and ch is out[-1] and (ch.index0 + len(ch)) % CHUNK:
                    partial = ch  # the whole program's chunk goes on into the next piece
                else:
                    if replay is not None:
                        replay.forget_before(before)
                    before = float(ch.t[0])
                    yield ch
        if partial is not None:
            yield partial

    run.steps = solve(chunks(), machine, s, str(src))
    return run


CHUNK = 8192
"""New samples per chunk of the tracking solve (:func:`resample`'s ``chunk_size``)."""


def convert_timed(src: str | Path, machine, settings: ClikSettings, inputs: InputOptions | None = None,
                  postures: Postures | None = None, *, law: TimeLaw | None = None) -> TimedRun:
    """:func:`stream_timed`, its steps solved to the end (a list) and so its durations known."""
    run = stream_timed(src, machine, settings, inputs, postures, law=law)
    run.steps = list(run.steps)
    return run
