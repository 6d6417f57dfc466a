"""Path first, then time: one solve, one time-optimal time law on its joint path, one tracking solve.

1. **The joint path.** The program solved once as the trapezoid law times it (read -> sample ->
   CLIK: :mod:`redundpost.pipeline`). Its null-space terms act per unit of path length
   (:mod:`redundpost.solver.clik`), so the joint path q(s) it resolves is the one every timing
   runs on. Kept per sample (:class:`Recorded`): time, desired position and rotation, joints,
   planned path speed and rotation rate, line, block end, joint-move row (about 190 bytes a
   sample), in pieces (:func:`pieces`): the time law needs each rest-to-rest stretch whole before
   its first sample, so a piece ends at the last planned rest in the buffer once it holds
   :data:`PIECE_MIN` samples; the next piece starts with that rest. :func:`stream_timed` times,
   resamples and hands on one piece while the one solve makes the next, so the memory is that of
   the longest stretch plus the buffer, not the program's (a program with no rest for its whole
   length is one piece). Each piece's times are summed on from the last piece's in the order the
   whole program's would be, its chunks end at the whole program's chunk boundaries and the rail
   is replayed across the seams, so the pieces give the same bits as the whole program in one.
   Within a stretch there is no receding window: the stretch's TOPP-RA solve is whole.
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

from redundpost.rotations import acos, sin_cos
from redundpost.path import jerk, topp
from redundpost.path.postures import Postures
from redundpost.path.sampler import SampleChunk, concat_chunks, empty_chunk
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
rest-to-rest stretch plus this."""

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


_COLUMNS = ("t", "p", "R", "q", "v", "omega", "line", "end", "joint")


def pieces(src: str | Path, machine, settings: ClikSettings, inputs: InputOptions | None = None,
           postures: Postures | None = None, rail: list | None = None, budget=None) -> Iterator[Recorded]:
    """The program solved once as programmed (the conversion's first run: speeds over a limit are
    measured, not stopping), in pieces that end at a sample the law plans at rest (module
    docstring, item 1): every rest-to-rest stretch lies whole in one piece, and consecutive pieces
    share that sample (the next piece starts with it). Events carry their index in the piece.
    ``postures``: where joint moves after Cartesian motion start (filled by the solve, for a
    reader of the program behind it); ``rail``: given a list, the solve's rail plan is put in it
    before the first piece; ``budget``: the conversion's (:mod:`redundpost.path.budget`: a program
    over its duration or sample count, or one whose limits cannot be sampled, is refused at its
    line, by the rail plan's sampling as by the solve's)."""
    s = with_rail_plan(replace(settings, stop_on_speed=False), machine, src, inputs, ipo_s=settings.ipo_s,
                       budget=budget)
    if rail is not None:
        rail.append(s.rail_plan)
    postures = Postures() if postures is None else postures
    cols: dict[str, list] = {k: [] for k in _COLUMNS}
    events: list = []
    base = 0  # the global index of the buffer's first sample
    held = 0  # samples in the buffer
    pending: Recorded | None = None  # a piece cut and not yet handed on (the program may end after it)

    def cut(upto: int, last: bool = False) -> Recorded:
        """The buffer's samples 0..upto as a piece (its events, and the last piece every event
        left); the buffer keeps upto.. on."""
        nonlocal base, held, events
        a = {k: np.concatenate(v) for k, v in cols.items()}
        mine = [(k - base, e) for k, e in events if last or k <= base + upto]
        events = [(k, e) for k, e in events if not last and k > base + upto]
        for k in _COLUMNS:
            cols[k] = [a[k][upto:]]
        base += upto
        held -= upto
        return Recorded(events=mine, rail_plan=s.rail_plan, **{k: a[k][:upto + 1] for k in _COLUMNS})

    for step in solve(sample(read_program(src, None, machine, inputs, runs=True), machine, settings.ipo_s,
                             budget=budget, postures=postures, file=src), machine, s, str(src), postures):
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
        held += n
        if len(rest) and rest[-1] > 0 and held > PIECE_MIN:
            if pending is not None:
                yield pending
            pending = cut(int(rest[-1]))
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
    """Rotation angle between consecutive rotations (rad)."""
    D = np.einsum("nij,nkj->nik", R[1:], R[:-1])
    return acos(np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


def stretches(rec: Recorded) -> list[slice]:
    """Rest-to-rest runs of Cartesian samples that move or turn the tool: a sample the law plans at
    rest (neither moving nor turning) inside the program ends one and starts the next; joint-move
    samples are none's."""
    n = len(rec.t)
    rest = ((rec.v == 0.0) & (rec.omega == 0.0)) | rec.joint
    out, start = [], None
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
        moved = np.linalg.norm(np.diff(rec.p[sl], axis=0), axis=1).sum() + _angles(rec.R[sl]).sum()
        if moved > 1e-9:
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


def limits(machine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The speed, acceleration and jerk each output axis is planned with (SI, the law's shares)."""
    return (SPEED_SHARE * np.array([a.max_speed for a in machine.axes]),
            ACC_SHARE * np.array([a.max_acc for a in machine.axes]),
            JERK_SHARE * np.array([a.jerk_limit for a in machine.axes]))


def jerk_limited(sig: np.ndarray, x_max: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, Q: np.ndarray,
                 cuts: list[int], v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray,
                 step_s: float) -> jerk.Averaged:
    """The TOPP-RA profile of one stretch averaged in time so that every axis (the columns of
    ``a`` but the last: joints and the tool's virtual axes, whose values at the grid are ``Q``)
    stays within ``v_max``, ``a_max`` and ``j_max`` (:mod:`redundpost.path.jerk`'s rounds; ``cuts``
    the block ends inside). ``step_s``: where it is measured (the IPO clock)."""
    qs = a[:, :-1]
    qss, qsss = jerk.curvature(sig, Q, cuts)
    X = np.array(x_max, dtype=float)
    x, steps = topp.parameterize(sig, X, a, b, c)
    u = (x[1:] - x[:-1]) / (2.0 * np.diff(sig))
    with np.errstate(divide="ignore", invalid="ignore"):
        width = float(np.nanmax(np.where(np.isfinite(j_max), np.abs(qs[:-1] * u[:, None]) / j_max, 0.0), initial=0.0))
    prof = jerk.Averaged(sig, x, steps, width)
    bound = np.sqrt(np.maximum(np.asarray(x_max, dtype=float), 0.0))
    for _ in range(jerk.MAX_ROUNDS):
        got = jerk.measure(prof, qs, qss, qsss, v_max / SPEED_SHARE, a_max / ACC_SHARE, j_max, step_s)
        over = np.maximum(np.maximum(got.speed, got.acc), got.jerk) > 1.0
        # the speed bound of the grid (the feed, the junction caps) where the average passes each point
        v_at = prof.at(prof.time_of(sig))[1]
        fast = v_at > bound * (1.0 + 1e-9) + 1e-12
        if not np.any(over) and not np.any(fast):
            break
        if np.any(fast) and not np.any(over):  # the average above a grid point's own bound: lower its window
            ratio = np.where(fast, (bound / np.where(fast, v_at, 1.0)) ** 2, 1.0)
            X = np.minimum(X, np.maximum(x, 0.0) * _spread(fast, ratio * 0.99, prof, sig))
            x, steps = topp.parameterize(sig, X, a, b, c)
            prof = jerk.Averaged(sig, x, steps, prof.width)
            continue
        # the path jerk term alone over its limit: a wider average; else a lower speed where the
        # window of each sample over its limits averages the profile
        pj = over & (got.path_jerk > 1.0)
        if np.any(pj):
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
        X = np.minimum(X, np.maximum(x, 0.0) * scale)
        x, steps = topp.parameterize(sig, X, a, b, c)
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


def retime(rec: Recorded, machine, ipo_s: float, t0: float = 0.0) -> Timing:
    """The time-optimal time law of :func:`stretches` (module docstring, item 2), with the axes'
    jerk limited where the machine's S-curve law is on (``machine.s_curve``); ``t0`` the new time
    of the first sample (a piece's: the times summed on from it in the order the whole program's are)."""
    n = len(rec.t)
    vmax, amax, jmax = limits(machine)
    jump = JUMP_SHARE * np.array([a.max_acc for a in machine.axes])
    idx = machine.output_index
    feed = block_feed(rec)
    dt = np.concatenate([[0.0], np.diff(rec.t)])
    stretch = np.full(n, -1, dtype=np.int64)
    sig1, ds = np.full(n, np.nan), np.full(n, np.nan)
    dl = np.concatenate([[0.0], np.linalg.norm(np.diff(rec.p, axis=0), axis=1)])
    dth = np.concatenate([[0.0], _angles(rec.R)])
    rail = next((a.q_index for a in machine.axes if a.kind == "prismatic"), None)
    Y = np.column_stack([rec.p, rec.q[:, rail] if rail is not None else np.zeros(n)])
    m0, m1 = np.zeros((n, 4)), np.zeros((n, 4))
    profiles, first = [], []
    # the tool's virtual axes (arc length, rotation angle): the path jerk of [path] jerk_mm_s3, the
    # rotation none
    jv = np.concatenate([jmax, [JERK_SHARE * machine.path_jerk, np.inf]])
    for sl in stretches(rec):
        sig, x_max, a, b, c, keep = topp.joint_path_problem(rec.p[sl], rec.R[sl], rec.q[sl][:, idx], feed[sl],
                                                            vmax, amax, machine.path_acc, machine.orient_speed,
                                                            machine.orient_acc)
        if len(sig) < 2:
            continue
        kept = np.flatnonzero(keep) + sl.start
        # a junction that carries speed: the joints' dq/dsigma turns there within no length, so the
        # joint velocity jumps by s' |dq/dsigma+ - dq/dsigma-| from one sample to the next; over the
        # two steps around a block end (one IPO cycle between them, at least half of it a mean
        # step) that reads as 2 s' J / ipo: s' is held to JUMP_SHARE a_max ipo / (2 J) there and
        # within one and a half IPO steps of it
        cuts = [j for j in range(1, len(kept) - 1) if rec.end[kept[j]]]
        for j in cuts:
            if j < 2 or j > len(kept) - 3:
                continue
            left = (rec.q[kept[j], idx] - rec.q[kept[j - 1], idx]) / (sig[j] - sig[j - 1])
            right = (rec.q[kept[j + 1], idx] - rec.q[kept[j], idx]) / (sig[j + 1] - sig[j])
            J = np.abs(right - left)
            with np.errstate(divide="ignore"):
                cap = np.min(np.where(J > 0, jump * ipo_s / (2.0 * np.where(J > 0, J, 1.0)), np.inf))
            # over the IPO steps beside the block end, not at its grid point alone (the speed of
            # those steps is what the jump is taken at)
            near = np.abs(sig - sig[j]) <= 1.5 * cap * ipo_s
            near[j - 1:j + 2] = True  # and its neighbours on the grid, however far they are
            x_max[near] = np.minimum(x_max[near], cap * cap)
        # the tangents of the tool's position and the rail along the path coordinate, per block (a
        # block end's own on each side: the corner the path has there stays); the resampling runs
        # the cubic Hermite through them (resample)
        bounds = [0] + [j for j in range(1, len(kept) - 1) if rec.end[kept[j]]] + [len(kept) - 1]
        for j0, j1 in zip(bounds[:-1], bounds[1:]):
            seg = kept[j0:j1 + 1]
            d1 = topp.tangents(sig[j0:j1 + 1], Y[seg]) if len(seg) >= 3 else \
                np.tile((Y[seg[-1]] - Y[seg[0]]) / (sig[j1] - sig[j0]), (len(seg), 1))
            d1[:, 3] = topp.monotone(sig[j0:j1 + 1], Y[seg, 3], d1[:, 3])  # the rail never beyond its samples
            m0[seg[1:]], m1[seg[1:]] = d1[:-1], d1[1:]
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
        if machine.s_curve:
            vv = np.concatenate([vmax, [np.inf, np.inf]])  # the virtual axes' speeds are x_max's already
            av = np.concatenate([amax, [machine.path_acc, machine.orient_acc]])
            Q = np.column_stack([rec.q[kept][:, idx], l_k, th_k])
            prof = jerk_limited(sig, x_max, a, b, c, Q, cuts, vv, av, jv, ipo_s)
        else:
            on_rail = None
            if rail is not None:  # the rail as the resampling runs it (the Hermite through its tangents)
                col = list(idx).index(rail)
                on_rail = RailCurve(rec.q[kept, rail], m0[kept[1:], 3], m1[kept[1:], 3], float(amax[col]), ipo_s)
            x, steps = _within_by_differences(sig, x_max, a, b, c, rec.q[kept][:, idx], amax, on_rail)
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
        first.append(kept[0])
        dl[kept[1:]], dth[kept[1:]] = np.diff(l_k), np.diff(th_k)
    dt[0] = t0
    t = np.cumsum(dt)
    return Timing(t, stretch, sig1, ds, dl, dth, m0, m1, profiles, t[np.array(first, dtype=np.int64)])


HERMITE_POINTS = 33
"""Points per step at which :func:`hermite_speed` evaluates the Hermite's speed (its derivative is
a quadratic in the step's parameter: between points 1/32 apart its norm departs from the largest
sampled by a few 1e-7 of itself on the samples, within verify's rounding allowance)."""


def hermite_speed(p0: np.ndarray, p1: np.ndarray, m0: np.ndarray, m1: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Per step the largest ``|dH/dsigma|`` of the cubic Hermite from ``p0`` to ``p1`` (k, 3) with
    tangents ``m0``, ``m1`` (k, 3, per unit of path coordinate) over a step of ``D`` (k,) (the
    curve :func:`resample` runs: ``H(lam) = h00 p0 + h10 D m0 + h01 p1 + h11 D m1``, lam = the
    step's share of the path coordinate, so ``dH/dsigma = H'(lam) / D``)."""
    lam = np.linspace(0.0, 1.0, HERMITE_POINTS)[None, :, None]
    d = (p1 - p0)[:, None, :]
    Dm0, Dm1 = (D[:, None] * m0)[:, None, :], (D[:, None] * m1)[:, None, :]
    dH = (6 * lam - 6 * lam**2) * d + (3 * lam**2 - 4 * lam + 1) * Dm0 + (3 * lam**2 - 2 * lam) * Dm1
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(D > 0, np.linalg.norm(dH, axis=2).max(axis=1) / np.where(D > 0, D, 1.0), 0.0)


DIFFERENCE_PASSES = 6
"""Re-solves of a stretch at most whose joints, by finite differences over the new steps, are
above their acceleration share (:func:`_within_by_differences`)."""


def _within_by_differences(sig: np.ndarray, x_max: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                           q: np.ndarray, amax: np.ndarray,
                           rail: "RailCurve | None" = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`redundpost.path.topp.parameterize`, then the joints ``q`` (N + 1, axes) read as a
    written program reads them: the speed of each step ``dq / dt``, the acceleration the change of
    that speed over the mean of two steps. TOPP-RA holds ``|q' u + q'' x| <= amax`` at the grid
    points, with q'' from three-point differences; where the joint path's curvature changes within
    a step (the null-space pull's rate limit engaging under ``--rail auto``: the rail reverses
    just after a joint move, kukacnc-cell's line 17 at 1.11 times its share), the differences read
    more. There x_max is lowered by that ratio at the grid point and its neighbours (speeds times
    lambda: accelerations times lambda^2 = x times lambda^2) and the stretch solved again, at
    most :data:`DIFFERENCE_PASSES` times. ``rail``: the rail as :func:`resample` runs it (its cubic
    Hermite between the grid points, :class:`RailCurve`), read by the second difference over one IPO
    cycle as well (a written program's), which sees the Hermite's curvature within a step where
    the rail brakes to its stroke end under ``--rail auto`` (the grid's own steps read 0.95 of E1's
    acceleration there, the IPO cycles 1.06). Returns ``(x, steps)``."""
    x_max = np.array(x_max, dtype=float)
    for _ in range(DIFFERENCE_PASSES):
        x, steps = topp.parameterize(sig, x_max, a, b, c)
        if len(steps) < 2:
            return x, steps
        V = np.diff(q, axis=0) / steps[:, None]
        A = np.diff(V, axis=0) / (0.5 * (steps[1:] + steps[:-1]))[:, None]
        ratio = np.max(np.abs(A) / amax[None, :], axis=1)  # at interior grid point j + 1
        if rail is not None:
            ratio = np.maximum(ratio, rail.ratio(sig, x, steps)[1:-1])
        over = np.flatnonzero(ratio > 1.0 + 1e-6)
        if not len(over):
            return x, steps
        for j in over.tolist():
            near = slice(j, j + 3)
            x_max[near] = np.minimum(x_max[near], x[near] / ratio[j])
    return topp.parameterize(sig, x_max, a, b, c)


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
    """Ra exp(lam log(Ra^T Rb)) per row (the geodesic; Rodrigues)."""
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
             index0: int = 0) -> tuple[list[SampleChunk], np.ndarray, np.ndarray | None]:
    """The new time law at the IPO clock (module docstring, item 3), in chunks; the new samples'
    times and the recorded rail at each (None: no rail). ``first`` False: a piece after the first
    (:func:`pieces`), whose first sample the piece before wrote already; ``index0`` the global
    index of the piece's first new sample."""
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
    tau = np.unique(np.concatenate([[T[0]], grid[~near], ends, T[joint], [T[-1]]]))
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
                 postures: Postures | None = None, budget=None) -> TimedRun:
    """One solve, the time-optimal time law, the tracking solve (module docstring), streamed by the
    pieces of :func:`pieces`: the one solve runs a piece ahead of the tracking solve, so what is
    held is a piece's samples and their new ones, not the program's; ``postures``: as
    :func:`pieces`', ``budget`` too."""
    run = TimedRun([], 0.0, 0.0)
    rail: list = []
    source = pieces(src, machine, settings, inputs, postures, rail, budget)
    head = next(source, None)  # the rail plan is made before the first piece
    run.rail_plan = rail[0] if rail else None
    s = replace(settings, stop_on_speed=False)
    has_rail = any(a.kind == "prismatic" for a in machine.axes)
    replay = _RailReplay(np.zeros(0), np.zeros(0)) if has_rail else None
    if replay is not None:  # the rail on its recorded path at the new times, auto's too (module docstring)
        s = replace(s, rail=RailStrategy("plan"), rail_plan=replay)

    def chunks() -> Iterator[SampleChunk]:
        piece, k, offset, index0 = head, 0, 0.0, 0
        partial: SampleChunk | None = None  # a piece's last chunk short of chunk_size: joined to the next
        before = 0.0  # the first time of the chunk handed on last (the solve may not have solved it)
        while piece is not None:
            if not len(piece.t):  # events only: handed on as they are, nothing to time or solve
                yield empty_chunk(index0, [(index0 + i, e) for i, e in piece.events])
                piece, k = next(source, None), k + 1
                continue
            tm = retime(piece, machine, settings.ipo_s, offset)
            out, tau, rail_at = resample(piece, tm, machine, settings.ipo_s, chunk_size=CHUNK, first=k == 0,
                                         index0=index0)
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
                  postures: Postures | None = None) -> TimedRun:
    """:func:`stream_timed`, its steps solved to the end (a list) and so its durations known."""
    run = stream_timed(src, machine, settings, inputs, postures)
    run.steps = list(run.steps)
    return run
