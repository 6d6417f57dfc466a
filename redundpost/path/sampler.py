"""Time law and IPO sampling: motion segments -> desired TCP poses x_des(t_i), in chunks.

Geometry (per block, path coordinate ``s`` in [0, S], progress ``u = s / S``):

- line: ``p(u) = p0 + u (p1 - p0)``, ``S = |p1 - p0|`` (m).
- arc (:mod:`redundpost.path.geometry`, the one copy of the arc maths) in the plane (e_i, e_j)
  of normal e_n (G17: xy/z, G18: zx/y, G19: yz/x), right-handed so that counter-clockwise (G3) seen down +e_n is a positive angle:
  ``p(u) = c + r(u) (cos th(u) e_i + sin th(u) e_j) + u dh e_n``, ``th = th0 + u dth``,
  ``r(u) = r0 + u (r1 - r0)`` (equal for a proper arc; the interpolation only makes the end exact),
  ``dth`` the signed sweep including extra turns, ``dh`` the helical rise;
  ``S = sqrt((r dth)^2 + dh^2)``. Curvature ``k = r dth^2 / S^2``; the speed is capped so the normal
  acceleration ``v^2 k`` stays within ``path_acc``.
- orientation: ``R(u) = R0 exp3(u w)``, ``w = log3(R0^T R1)`` (shortest rotation, angle in [0, pi],
  so A 179 deg -> -179 deg is a 2 deg move), i.e. a constant angular rate ``|w| / S * v`` in step
  with the path length. A feed block is capped at ``v <= orient_speed * S / |w|`` and
  ``a <= orient_acc * S / |w|``. A block that moves less than 1e-9 m but rotates is
  rotation-only: its path coordinate is the angle (rad), timed by orient_speed / orient_acc.
  Blocks that neither move 1e-9 m nor rotate 1e-9 rad are dropped (their events move on).

The time law (trapezoids, look-ahead, corner rule, G93) is :mod:`redundpost.path.timelaw`.

Sampling, choice (a): a uniform global grid ``t_i = i * ipo_s`` plus one explicit sample at every
block end (and dwell end). So 0 < dt <= ipo_s, and block ends are hit exactly (the end sample is
the programmed end pose). A block end within ``_EPS_T`` = 1e-9 s of a grid time is moved onto it
(the block's time law is stretched by that much), so no dt is below 1e-9 s. Grid times are
computed as ``i * ipo_s``, so a grid step may exceed ipo_s by float rounding (~1e-15 s). A dwell repeats the
dwell pose on the grid for its duration. ``v`` is the planned path speed (m/s; 0 while rotating
only or dwelling), ``omega`` the planned TCP angular rate (rad/s).

Joint moves (``Segment(kind="joint")``, from KUKA.CNC ``#MCS`` blocks): every axis moves from
``q_start`` to ``q_end`` in step, ``q(s) = q0 + s (q1 - q0)``, s in [0, 1], with a rest-to-rest
trapezoid in s: ``sdot <= min_j vmax_j / |dq_j|`` and ``sddot <= min_j amax_j / |dq_j|`` (every
axis within its speed and acceleration limits, the machine's ``max_speed`` / ``max_acceleration``). The desired pose of each sample is FK(q(t)) and the chunk carries q(t)
(``SampleChunk.q``; NaN rows for Cartesian samples): the solver takes it as it is, and the next
Cartesian block starts from FK(q1). A joint move is a stop junction on both sides; Cartesian blocks
before it are planned to stop at its start. A ``"start"`` that gives a posture (``q_end``) puts it
into the start sample's q. A joint move from the solved posture (``q_start`` None: after Cartesian
motion) is resolved first (:mod:`redundpost.path.postures`): the samples before it go out as a
chunk marked ``then_posture`` and q0 is the posture the solve stage reports for its last sample
(or, with no sample since the last joint move, that move's end); unknown starts after it become
FK(q1).

S-curves: with ``law.path_jerk`` set the blocks' s(t) is the jerk-limited profile of
:mod:`redundpost.path.scurve`, and joint moves within their axes' ``max_jerk`` too (:func:`_joint_profile`); the geometry is the same.

Input: the stream may hold :class:`~redundpost.program.Moves` runs (the rs274 reader's plain
blocks as columns); their rows enter the block table directly, in batches of exactly the size the
same blocks as Segment objects would make (so the look-ahead windows and the samples are the same).
Speed: per-block work is one compiled call per batch of blocks (the block table of a
``Moves`` run, :func:`~redundpost.path.geometry.block_geometry`,
:func:`~redundpost.path.timelaw.block_limits`, the look-ahead, the profiles; arc geometry, numpy's,
only for arc rows); the per-sample evaluation of trapezoid blocks reads one stacked per-block table
(:class:`_PerBlock`) and runs compiled per piece of samples (:func:`_piece`, C in
``redundpost/native/sampler.c``: the numpy expressions of :func:`_sample_batch` and
:func:`_evaluate_trapezoid` operation for operation; tests compare the bytes of both). A chunk's
arrays are views of the piece they were evaluated in.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Iterable, Iterator

import numpy as np

from redundpost import native
from redundpost.errors import GcodeError
from redundpost.path import postures
from redundpost.program import Event, Moves, Pose, Segment, pose_known
from redundpost.path.budget import Budget
from redundpost.path.geometry import KIND as _KIND
from redundpost.path.geometry import block_geometry
from redundpost.path.scurve import evaluate as scurve_evaluate
from redundpost.path.scurve import profiles as scurve_profiles
from redundpost.rotations import abc_to_matrix, log3, sin_cos
from redundpost.path.timelaw import TimeLaw, _Blocks, _lookahead, _profiles, block_limits, limits_text, uncovered

_EPS_T = 1e-9  # s: block ends closer than this to a grid time are moved onto it
_PIECE = 16384  # samples evaluated per numpy pass (fixed, so results never depend on chunk_size)



@dataclass(frozen=True)
class JointTiming:
    """What the sampler needs of the machine for joint moves (SI, model order)."""

    fk_batch: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # (n, nq) -> p (n, 3), R (n, 3, 3)
    max_speed: np.ndarray  # (nq,) m/s or rad/s per joint
    max_acc: np.ndarray  # (nq,) m/s^2 or rad/s^2 per joint
    max_jerk: np.ndarray | None = None  # (nq,) m/s^3 or rad/s^3 per joint (the S-curve's; None: none)

    @classmethod
    def from_machine(cls, m) -> "JointTiming":  # m: redundpost.machine.model.Machine
        speed, acc, jerk = np.zeros(m.model.nq), np.zeros(m.model.nq), np.full(m.model.nq, np.inf)
        for axis in m.axes:
            speed[axis.q_index], acc[axis.q_index] = axis.max_speed, axis.max_acc
            if axis.max_jerk is not None:
                jerk[axis.q_index] = axis.max_jerk
        return cls(m.fk_batch, speed, acc, jerk)


@dataclass
class SampleChunk:
    """A run of consecutive IPO samples (see the module docstring for the meaning of each array)."""

    index0: int  # global index of the first sample in this chunk
    t: np.ndarray  # (n,) s, strictly increasing over the whole stream, t[0] of the run = 0
    p: np.ndarray  # (n, 3) m, desired TCP position in the program frame
    R: np.ndarray  # (n, 3, 3) desired TCP rotation in the program frame
    line: np.ndarray  # (n,) int64 source block line of each sample
    v: np.ndarray  # (n,) m/s planned path speed
    block_end: np.ndarray  # (n,) bool: this sample is exactly a programmed block end
    events: list[tuple[int, Event]]  # (global sample index k, event): the event comes before sample k
    omega: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n,) rad/s planned TCP rotation rate
    q: np.ndarray | None = None  # (n, nq) joint vectors of joint-move samples, NaN rows elsewhere; None: none
    then_posture: bool = False  # the sampler reads the solved posture after this chunk (path/postures.py)

    def __len__(self) -> int:
        return len(self.t)


_ARRAYS = ("t", "p", "R", "line", "v", "block_end", "omega")


def _check(seg: Segment) -> None:
    if seg.kind == "start":
        raise GcodeError("a second start block", line=seg.line, column=seg.column)
    if seg.kind in ("line", "arc") and seg.feed is None and seg.duration is None:
        raise GcodeError("feed move without feed rate", line=seg.line, column=seg.column)
    if seg.kind == "arc" and seg.center is None:
        raise GcodeError("arc without centre", line=seg.line, column=seg.column)
    if seg.kind == "dwell" and (seg.duration is None or seg.duration < 0):
        raise GcodeError("dwell without a duration >= 0", line=seg.line, column=seg.column)
    if seg.feed is not None and not seg.feed > 0:
        raise GcodeError("feed rate must be > 0", line=seg.line, column=seg.column)
    if seg.duration is not None and seg.kind != "dwell" and not seg.duration > 0:
        raise GcodeError("inverse-time duration must be > 0", line=seg.line, column=seg.column)


_NONE: tuple[Event, ...] = ()  # the events of a block that has none
_NO_CENTRE = (0.0, 0.0, 0.0)


def _scalars(segs: list[Segment]) -> np.ndarray:
    """One float row per segment: start(6) end(6) centre(3) kind feed duration normal cw turns line."""
    nan = float("nan")
    return np.array([(*s.start, *s.end, *(s.center or _NO_CENTRE), _KIND[s.kind],
                      nan if s.feed is None else s.feed, nan if s.duration is None else s.duration,
                      s.normal, s.clockwise, s.turns, s.line) for s in segs], dtype=float).reshape(-1, 22)


_rp_moves_table = native.function("rp_moves_table", native.INT, native.U8, *[native.F64] * 4, native.I64, native.INT,
                                  native.F64)


def _moves_table(m: Moves, out: np.ndarray | None = None) -> np.ndarray:
    """The :func:`_scalars` rows of a run of straight moves, from its columns (compiled:
    redundpost/native/sampler.c), into ``out`` (len(m), 22) where given."""
    n = len(m)
    tab = np.empty((n, 22)) if out is None else out
    if tab.shape != (n, 22) or not tab.flags.c_contiguous or tab.dtype != np.float64:
        raise ValueError("_moves_table: out must be a C-contiguous float64 (n, 22) array")
    start, end = np.ascontiguousarray(m.start, dtype=float), np.ascontiguousarray(m.end, dtype=float)
    if start.shape != (n, 6) or end.shape != (n, 6) or not len(m.feed) == len(m.duration) == len(m.rapid) == n:
        raise ValueError("_moves_table: Moves columns do not match")
    bad = _rp_moves_table(np.ascontiguousarray(m.rapid, dtype=bool).view(np.uint8), start, end,
                          np.ascontiguousarray(m.feed, dtype=float), np.ascontiguousarray(m.duration, dtype=float),
                          np.ascontiguousarray(m.line, dtype=np.int64), n, tab)
    if bad >= 0:  # the per-segment checks, for the row that fails them
        _check(next(itertools.islice(m.segments(), int(bad), None)))
    return tab


def _table(raw: list[tuple[Segment | Moves, list[Event]]]) -> np.ndarray:
    """One :func:`_scalars` row per block of ``raw`` (segments and runs of moves, in order)."""
    tab = np.empty((sum(len(item) if isinstance(item, Moves) else 1 for item, _ in raw), 22))
    row = 0
    segs: list[Segment] = []
    for item, _ in raw:
        if isinstance(item, Moves):
            if segs:
                tab[row:row + len(segs)] = _scalars(segs)
                row += len(segs)
                segs = []
            _moves_table(item, tab[row:row + len(item)])
            row += len(item)
        else:
            _check(item)
            segs.append(item)
    if segs:
        tab[row:row + len(segs)] = _scalars(segs)
    return tab


def _prepare(raw: list[tuple[Segment | Moves, list[Event]]], carry: list[Event], law: TimeLaw) -> tuple[_Blocks, list[Event]]:
    """Per-block geometry (:func:`~redundpost.path.geometry.block_geometry`) and speed limits
    (:func:`~redundpost.path.timelaw.block_limits`) of a batch, one compiled call each; returns the
    kept blocks and the events left over."""
    tab = _table(raw)
    g = block_geometry(tab)
    lim = block_limits(tab, g, law)
    keep = g.pop("keep")
    a = dict(g, **lim, line=tab[:, 21].astype(np.int64))
    del a["kappa"], a["flags"]
    # the events before each block go with the first kept block at or after it (sparse: most
    # blocks have none)
    kept = np.flatnonzero(keep)
    events: list[list[Event]] = [_NONE] * len(kept)  # type: ignore[list-item]  # shared, never changed
    pending: list[Event] = []
    rows, evs = ([0], [carry]) if carry else ([], [])
    row = 0
    for item, ev in raw:
        if ev:
            rows.append(row)
            evs.append(ev)
        row += len(item) if isinstance(item, Moves) else 1
    for slot, ev in zip(np.searchsorted(kept, rows).tolist(), evs):
        if slot < len(kept):
            events[slot] = [*events[slot], *ev]
        else:
            pending.extend(ev)
    blocks = _Blocks(a if len(kept) == len(keep) else {k: v[keep] for k, v in a.items()}, events)
    return blocks, pending


# --------------------------------------------------------------------------------------------
# time law per block and sampling


def _block_times(T: np.ndarray, t_start: float, ipo: float) -> np.ndarray:
    """Block end times (s): cumulative durations, each end moved onto the grid if within _EPS_T."""
    ends = t_start + np.cumsum(T)
    g = np.round(ends / ipo) * ipo
    return np.where(np.abs(g - ends) < _EPS_T, g, ends)


def _grid_counts(T0: np.ndarray, T1: np.ndarray, ipo: float) -> tuple[np.ndarray, np.ndarray]:
    """First grid index strictly after T0 and number of grid times strictly inside (T0, T1)."""
    lo = np.floor(T0 / ipo).astype(np.int64) + 1
    lo += (lo * ipo <= T0)
    lo -= ((lo - 1) * ipo > T0)
    hi = np.ceil(T1 / ipo).astype(np.int64) - 1
    hi -= (hi * ipo >= T1)
    hi += ((hi + 1) * ipo < T1)
    return lo, np.maximum(hi - lo + 1, 0)


def _sample_batch(b: _Blocks, prof: dict[str, np.ndarray], T0: np.ndarray, T1: np.ndarray,
                  ipo: float, lo: np.ndarray, ngrid: np.ndarray, first: np.ndarray,
                  total: int) -> Iterator[dict[str, np.ndarray]]:
    """Samples of consecutive blocks (grid times inside each block, then its end), in pieces."""
    per_block = _PerBlock(b, prof, T0, T1)
    ints = None  # first, ngrid, lo, line per block, for the compiled pieces
    for s0 in range(0, total, _PIECE):
        n = min(total, s0 + _PIECE) - s0
        if n >= COMPILED_MIN_SAMPLES:
            if ints is None:
                ints = np.stack([first, ngrid, lo, b.a["line"]]).astype(np.int64, copy=False)
            yield (_evaluate_scurve_compiled if per_block.scurve else _evaluate_compiled)(b, per_block, s0, n, ints, ipo)
            continue
        idx = np.arange(s0, s0 + n)
        bi = np.searchsorted(first, idx, side="right") - 1
        k = idx - first[bi]
        is_end = k >= ngrid[bi]
        t = np.where(is_end, T1[bi], (lo[bi] + k) * ipo)
        if per_block.scurve:
            yield _evaluate(b, prof, bi, t, is_end, T0, T1)
        else:
            yield _evaluate_trapezoid(b, per_block, bi, t, is_end)


def _evaluate(b: _Blocks, prof: dict[str, np.ndarray], bi: np.ndarray, t: np.ndarray,
              is_end: np.ndarray, T0: np.ndarray, T1: np.ndarray) -> dict[str, np.ndarray]:
    """Pose, speed of each sample of S-curve blocks (all vectorised over samples; trapezoid blocks:
    :func:`_evaluate_trapezoid`)."""
    a = b.a
    T = prof["T"][bi]
    span = T1[bi] - T0[bi]  # equals T up to the < _EPS_T grid snap of the block end
    tau = np.where(is_end, T, (t - T0[bi]) * (T / np.where(span > 0, span, 1.0)))
    s, sdot = scurve_evaluate(tau, {k: prof[k][bi] for k in ("v0", "vc", "Ta", "Tc", "ja", "ka", "jd", "kd")},
                              a["jerk"][bi], a["S"][bi])
    sdot = np.where(is_end, prof["v1"][bi], sdot)  # the planned junction speed, exactly
    S = a["S"][bi]
    u = np.where(is_end, 1.0, np.clip(s / np.where(S > 0, S, 1.0), 0.0, 1.0))
    p = _positions(a, bi, u)
    ang = u * a["theta"][bi]
    sn, cs = sin_cos(ang)
    sn, cs1 = sn[:, None, None], (1.0 - cs)[:, None, None]
    R = a["R0"][bi] + sn * a["RK"][bi] + cs1 * a["RKK"][bi]
    p[is_end] = a["p1"][bi[is_end]]
    R[is_end] = a["R1"][bi[is_end]]
    trans, rot_only = a["trans"][bi], a["rot_only"][bi]
    v = np.where(trans, sdot, 0.0)
    omega = np.where(trans, sdot * a["theta"][bi] / np.where(S > 0, S, 1.0), np.where(rot_only, sdot, 0.0))
    return dict(t=t, p=p, R=R, line=a["line"][bi], v=v, block_end=is_end, omega=omega)


class _PerBlock:
    """What :func:`_evaluate` reads of each block, stacked so one gather per kind serves all of it
    (a row per quantity), and the trapezoid terms that depend on the block alone computed once per
    block (the same operations in the same order as per sample: the same numbers)."""

    NAMES = ("T1", "T0", "T", "v0", "vc", "ta", "tc", "acc", "S", "theta", "v1", "sa", "sc", "half_acc", "S_safe")
    SCURVE_NAMES = ("T1", "T0", "T", "v0", "vc", "Ta", "Tc", "ja", "ka", "jd", "kd", "jerk", "S", "theta", "v1",
                    "S_safe")
    """The rows of ``f`` for trapezoids, and for S-curves (``scurve`` True)."""

    def __init__(self, b: _Blocks, prof: dict[str, np.ndarray], T0: np.ndarray, T1: np.ndarray) -> None:
        a = b.a
        S = a["S"]
        self.scurve = "Ta" in prof
        if self.scurve:
            self.f = np.stack([T1, T0, prof["T"], prof["v0"], prof["vc"], prof["Ta"], prof["Tc"], prof["ja"],
                               prof["ka"], prof["jd"], prof["kd"], a["jerk"], S, a["theta"], prof["v1"],
                               np.where(S > 0, S, 1.0)]).astype(float, copy=False)
        else:
            v0, vc, ta, tc, acc = prof["v0"], prof["vc"], prof["ta"], prof["tc"], a["acc"]
            sa = v0 * ta + 0.5 * acc * ta * ta
            self.f = np.stack([T1, T0, prof["T"], v0, vc, ta, tc, acc, S, a["theta"], prof["v1"], sa,
                               sa + vc * tc, 0.5 * acc, np.where(S > 0, S, 1.0)])
        self.poses = tuple(np.ascontiguousarray(a[k], dtype=float) for k in ("p0", "p1", "R0", "RK", "RKK", "R1"))
        self.flags = np.stack([a["trans"], a["rot_only"], a["is_arc"]])
        self.any_arc = bool(self.flags[2].any())

    @functools.cached_property
    def pose(self) -> np.ndarray:
        """(n, 33): p0, p1, R0, RK, RKK per block (the numpy evaluation's one gather)."""
        n = self.f.shape[1]
        p0, p1, R0, RK, RKK, _ = self.poses
        return np.concatenate([p0, p1, R0.reshape(n, 9), RK.reshape(n, 9), RKK.reshape(n, 9)], axis=1)


COMPILED_MIN_SAMPLES = 0
"""Pieces of at least this many samples are evaluated by the compiled :func:`_piece`, smaller ones
by :func:`_evaluate_trapezoid` (the same numbers). 0: always compiled (C costs no load
time); :func:`_evaluate_trapezoid` stays as the reference tests compare the
kernel with."""


def _piece_samples(b: _Blocks, per: _PerBlock, n: int, fout: np.ndarray, iout: np.ndarray,
                   is_end: np.ndarray) -> dict[str, np.ndarray]:
    """The sample arrays of a compiled piece as views of its buffers (fout (16 n): t, p, R, v,
    omega, u; iout (2, n): block, line), the arc samples' positions set from their path parameter
    u (numpy's arc code)."""
    t, p, R = fout[:n], fout[n:4 * n].reshape(n, 3), fout[4 * n:13 * n].reshape(n, 3, 3)
    v, omega, u = fout[13 * n:14 * n], fout[14 * n:15 * n], fout[15 * n:]
    bi = iout[0]
    if per.any_arc:
        arc = per.flags[2, bi] & ~is_end
        if np.any(arc):
            p[arc] = _arc_positions(b.a, bi[arc], u[arc])
    return dict(t=t, p=p, R=R, line=iout[1], v=v, block_end=is_end, omega=omega)


def _evaluate_compiled(b: _Blocks, per: _PerBlock, s0: int, n: int, ints: np.ndarray,
                       ipo: float) -> dict[str, np.ndarray]:
    """Samples ``s0 .. s0 + n - 1`` of the batch (block ``bi`` of each, its time ``t``: the
    :func:`_sample_batch` index arithmetic) and :func:`_evaluate_trapezoid` of them in one compiled
    call (:func:`_piece`; the arc positions, rare in dense programs, vectorised after it). The
    arrays are views of two buffers."""
    fout, iout, is_end = np.empty(16 * n), np.empty((2, n), np.int64), np.empty(n, bool)
    _piece(s0, n, ints, ipo, per, fout, iout, is_end)
    return _piece_samples(b, per, n, fout, iout, is_end)


def _evaluate_scurve_compiled(b: _Blocks, per: _PerBlock, s0: int, n: int, ints: np.ndarray,
                              ipo: float) -> dict[str, np.ndarray]:
    """:func:`_evaluate` of the S-curve samples ``s0 .. s0 + n - 1`` in two compiled calls
    (redundpost/native/sampler.c) around numpy's cubes of the transitions' phase times (numpy's
    power is not the C library's on every machine): the same numbers, operation for operation."""
    nb = per.f.shape[1]
    if not (per.f.shape[0] == 16 and [x.shape for x in per.poses] == [(nb, 3)] * 2 + [(nb, 3, 3)] * 4
            and per.flags.shape == (3, nb) and ints.shape == (4, nb)):
        raise ValueError("_evaluate_scurve_compiled: array shapes do not match")
    fout, iout, is_end, tt = np.empty(16 * n), np.empty((2, n), np.int64), np.empty(n, bool), np.empty((9, n))
    _scurve_times(s0, n, ints, nb, ipo, per.f, fout, iout, is_end.view(np.uint8), tt)
    np.power(tt[1:5], 3, out=tt[5:9])  # as scurve._transition_at's t ** 3
    _scurve_samples(n, iout, is_end.view(np.uint8), nb, per.f, tt, *per.poses, per.flags.view(np.uint8), fout)
    return _piece_samples(b, per, n, fout, iout, is_end)


_scurve_times = native.function("rp_scurve_times", None, native.INT, native.INT, native.I64, native.INT, native.DOUBLE,
                                native.F64, native.F64, native.I64, native.U8, native.F64)
_scurve_samples = native.function("rp_scurve_samples", None, native.INT, native.I64, native.U8, native.INT,
                                  *[native.F64] * 8, native.U8, native.F64)

_rp_piece = native.function("rp_trapezoid_piece", None, native.INT, native.INT, native.I64, native.INT, native.DOUBLE,
                            *[native.F64] * 7, native.U8, native.F64, native.I64, native.U8)


def _piece(s0: int, n: int, ints: np.ndarray, ipo: float, per: _PerBlock, fout: np.ndarray, iout: np.ndarray,
           is_end: np.ndarray) -> None:
    """Compiled (redundpost/native/sampler.c): sample i = s0 .. s0 + n - 1 lies in block b, the
    last with ``first[b] <= i`` (``ints`` rows: first, ngrid, lo, line per block), at the grid
    time ``(lo[b] + k) ipo`` (k = i - first[b] < ngrid[b]) or else at its end T1; then per sample
    (rows of ``per.f``: :attr:`_PerBlock.NAMES`) tau, the trapezoid s(tau) and ds/dtau, progress
    u = s / S, position p0 + u (p1 - p0), rotation R0 + sin(u theta) R0 K + (1 - cos(u theta)) R0 K^2
    (Rodrigues), path speed and rotation rate; a block end is exactly the block's end pose and
    planned junction speed. The numpy expressions of :func:`_sample_batch` and
    :func:`_evaluate_trapezoid`, operation for operation (``np.clip`` and ``np.maximum``'s rules for
    NaN kept), so the numbers are the same. Writes ``fout`` (16 n: t, p, R, v, omega, u), ``iout``
    (2, n: block, line) and ``is_end``."""
    nb = per.f.shape[1]
    if not (per.f.shape[0] == 15 and [x.shape for x in per.poses] == [(nb, 3)] * 2 + [(nb, 3, 3)] * 4
            and per.flags.shape == (3, nb) and ints.shape == (4, nb) and fout.shape == (16 * n,)
            and iout.shape == (2, n) and len(is_end) == n):
        raise ValueError("_piece: array shapes do not match")
    _rp_piece(s0, n, ints, nb, ipo, per.f, *per.poses, per.flags.view(np.uint8), fout, iout, is_end.view(np.uint8))


def _evaluate_trapezoid(b: _Blocks, per: _PerBlock, bi: np.ndarray, t: np.ndarray,
                        is_end: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`_evaluate` for trapezoid profiles from the :class:`_PerBlock` table: one gather per
    kind of quantity, the per-block trapezoid terms computed once (the same numbers; the reference
    the compiled :func:`_piece` is tested against)."""
    a = b.a
    T1, T0, T, v0, vc, ta, tc, acc, S, theta, v1, sa, sc, half_acc, S_safe = per.f[:, bi]
    span = T1 - T0  # equals T up to the < _EPS_T grid snap of the block end
    tau = np.where(is_end, T, (t - T0) * (T / np.where(span > 0, span, 1.0)))
    # the trapezoid: accelerate over ta, cruise over tc, then decelerate
    t1 = tau - ta
    t2 = tau - ta - tc
    s = np.where(tau < ta, v0 * tau + half_acc * tau * tau,
                 np.where(t2 < 0, sa + vc * t1, sc + vc * t2 - half_acc * t2 * t2))
    sdot = np.where(tau < ta, v0 + acc * tau, np.where(t2 < 0, vc, vc - acc * t2))
    s, sdot = np.clip(s, 0.0, S), np.maximum(sdot, 0.0)
    sdot = np.where(is_end, v1, sdot)  # the planned junction speed, exactly
    u = np.where(is_end, 1.0, np.clip(s / S_safe, 0.0, 1.0))
    g = per.pose[bi]
    p0 = g[:, 0:3]
    p = p0 + u[:, None] * (g[:, 3:6] - p0)
    trans, rot_only, arc = per.flags[:, bi]
    if np.any(arc):
        p[arc] = _arc_positions(a, bi[arc], u[arc])
    ang = u * theta
    sn, cs = sin_cos(ang)
    sn, cs1 = sn[:, None], (1.0 - cs)[:, None]
    R = (g[:, 6:15] + sn * g[:, 15:24] + cs1 * g[:, 24:33]).reshape(-1, 3, 3)
    p[is_end] = g[is_end, 3:6]
    R[is_end] = a["R1"][bi[is_end]]
    v = np.where(trans, sdot, 0.0)
    omega = np.where(trans, sdot * theta / S_safe, np.where(rot_only, sdot, 0.0))
    return dict(t=t, p=p, R=R, line=a["line"][bi], v=v, block_end=is_end, omega=omega)


def _arc_positions(a: dict[str, np.ndarray], ba: np.ndarray, ua: np.ndarray) -> np.ndarray:
    """Arc position at progress ``ua`` of the arc blocks ``ba``."""
    th = a["th0"][ba] + ua * a["dth"][ba]
    r = a["r0"][ba] + ua * (a["r1"][ba] - a["r0"][ba])
    sn, cs = sin_cos(th)
    return (a["base"][ba] + (r * cs)[:, None] * a["ei"][ba] + (r * sn)[:, None] * a["ej"][ba]
            + (ua * a["dh"][ba])[:, None] * a["en"][ba])


def _positions(a: dict[str, np.ndarray], bi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Line or arc position at progress u (arc formula only evaluated for arc samples)."""
    p0 = a["p0"][bi]
    p = p0 + u[:, None] * (a["p1"][bi] - p0)
    arc = a["is_arc"][bi]
    if np.any(arc):
        ba, ua = bi[arc], u[arc]
        th = a["th0"][ba] + ua * a["dth"][ba]
        r = a["r0"][ba] + ua * (a["r1"][ba] - a["r0"][ba])
        sn, cs = sin_cos(th)
        p[arc] = (a["base"][ba] + (r * cs)[:, None] * a["ei"][ba] + (r * sn)[:, None] * a["ej"][ba]
                  + (ua * a["dh"][ba])[:, None] * a["en"][ba])
    return p


# --------------------------------------------------------------------------------------------
# driver


class _Chunker:
    """Re-slices sample pieces into chunks of exactly chunk_size (the last one shorter)."""

    def __init__(self, size: int) -> None:
        self.size = max(1, int(size))
        self.parts: list[dict[str, np.ndarray]] = []
        self.pending = 0
        self.index0 = 0
        self.events: list[tuple[int, Event]] = []
        self.ready: list[SampleChunk] = []  # chunks cut by a joint move, yielded by the driver

    def add(self, piece: dict[str, np.ndarray]) -> Iterator[SampleChunk]:
        self.parts.append(piece)
        self.pending += len(piece["t"])
        while self.pending > self.size:  # strictly: the last chunk always holds >= 1 sample
            yield self._cut(self.size)

    def finish(self) -> Iterator[SampleChunk]:
        if self.pending or self.events:
            yield self._cut(self.pending, last=True)

    def flush(self) -> Iterator[SampleChunk]:
        """Every pending sample as a chunk marked ``then_posture`` (the solver's posture after
        them is read next; the events due later stay)."""
        if not self.pending:  # add() always leaves one: the posture is that of an unyielded sample
            raise AssertionError("no pending sample before a joint move from the solved posture")
        chunk = self._cut(self.pending)
        chunk.then_posture = True
        yield chunk

    def _cut(self, n: int, last: bool = False) -> SampleChunk:
        """The next ``n`` samples as a chunk: a view of a piece where they lie in one (most chunks),
        the pieces they span joined otherwise (the rest stays as views)."""
        taken: list[dict[str, np.ndarray]] = []
        left: list[dict[str, np.ndarray]] = []
        need = n
        for part in self.parts:
            size = len(part["t"])
            if need >= size:
                taken.append(part)
                need -= size
            elif need > 0:
                taken.append({k: v[:need] for k, v in part.items()})
                left.append({k: v[need:] for k, v in part.items()})
                need = 0
            else:
                left.append(part)
        self.parts = left
        if not taken:
            head = _empty()
        elif len(taken) == 1:
            head = dict(taken[0])
        else:
            head = {k: np.concatenate([p[k] for p in taken]) for k in _ARRAYS}
            nq = next((p["q"].shape[1] for p in taken if "q" in p), None)
            if nq is not None:
                head["q"] = np.concatenate([p["q"] if "q" in p else np.full((len(p["t"]), nq), np.nan)
                                            for p in taken])
        self.pending -= n
        end = self.index0 + n
        ev = self.events if last else [e for e in self.events if e[0] < end]
        self.events = [] if last else [e for e in self.events if e[0] >= end]
        if "q" in head and not np.isfinite(head["q"][:, 0]).any():
            del head["q"]
        chunk = SampleChunk(index0=self.index0, events=ev, **head)
        self.index0 = end
        return chunk


def _empty() -> dict[str, np.ndarray]:
    return dict(t=np.zeros(0), p=np.zeros((0, 3)), R=np.zeros((0, 3, 3)), line=np.zeros(0, np.int64),
                v=np.zeros(0), block_end=np.zeros(0, bool), omega=np.zeros(0))


def _start_sample(seg: Segment) -> dict[str, np.ndarray]:
    x, y, z, a, b, c = (float(q) for q in seg.end)
    out = dict(t=np.zeros(1), p=np.array([[x, y, z]]), R=abc_to_matrix(a, b, c)[None],
               line=np.array([seg.line], np.int64), v=np.zeros(1), block_end=np.ones(1, bool),
               omega=np.zeros(1))
    if seg.q_end is not None:
        out["q"] = np.array([seg.q_end], dtype=float)
    return out


@dataclass
class _JointMove:
    seg: Segment  # a joint move from the solved posture: replaced by the resolved one before _read goes on
    events: list[Event]


def _joint_profile(dq: np.ndarray, joints: JointTiming,
                   s_curve: bool = False) -> tuple[float, float, float, dict | None, float]:
    """Rest-to-rest profile in s in [0, 1]: (acceleration 1/s^2, cruise rate 1/s, duration s, the
    S-curve's :func:`~redundpost.path.scurve.profiles` rows or None, its jerk 1/s^3). With
    ``s_curve`` (the law's S-curve on) and the joints' ``max_jerk`` known, the jerk-limited
    profile of :mod:`redundpost.path.scurve` with jerk ``min_j max_jerk_j / |dq_j|``: every axis
    within its jerk too, so the move comes to rest with its acceleration ramped down (a controller
    that joins the targets by a C2 spline cannot follow a trapezoid's acceleration step); else the
    trapezoid."""
    with np.errstate(divide="ignore"):
        moving = np.abs(dq) > 0
        rate = float(np.min(np.where(moving, joints.max_speed / np.abs(dq), np.inf)))
        acc = float(np.min(np.where(moving, joints.max_acc / np.abs(dq), np.inf)))
        jerk = (float(np.min(np.where(moving, joints.max_jerk / np.abs(dq), np.inf)))
                if s_curve and joints.max_jerk is not None else math.inf)
    if math.isfinite(jerk):
        one = np.ones(1)
        q = scurve_profiles(0 * one, 0 * one, rate * one, one, acc * one, jerk * one, np.full(1, np.nan))
        return acc, float(q["vc"][0]), float(q["T"][0]), q, jerk
    if rate * rate / acc >= 1.0:  # never reaches the rate: a triangle
        ta = math.sqrt(1.0 / acc)
        return acc, acc * ta, 2.0 * ta, None, math.inf
    return acc, rate, 1.0 / rate + rate / acc, None, math.inf


def _sample_joint(move: _JointMove, t_end: float, law: TimeLaw, joints: JointTiming | None,
                  out: _Chunker) -> float:
    """Add the samples of one joint move to ``out``; returns its end time (s)."""
    seg = move.seg
    if joints is None:
        raise GcodeError("a joint move needs the machine's joint speeds", line=seg.line, column=seg.column)
    q0, q1 = np.array(seg.q_start, dtype=float), np.array(seg.q_end, dtype=float)
    dq = q1 - q0
    k0 = out.index0 + out.pending
    out.events.extend((k0, e) for e in move.events)
    if not np.any(np.abs(dq) > 1e-12):
        return t_end
    acc, vc, T, prof, jerk = _joint_profile(dq, joints, law.path_jerk is not None)
    T1 = float(_block_times(np.array([T]), t_end, law.ipo_s)[0])
    lo, ngrid = _grid_counts(np.array([t_end]), np.array([T1]), law.ipo_s)
    t = np.concatenate([(lo[0] + np.arange(ngrid[0])) * law.ipo_s, [T1]])
    tau = (t - t_end) * (T / (T1 - t_end))
    if prof is not None:
        n = len(tau)
        s = scurve_evaluate(tau, {k: np.repeat(v, n) for k, v in prof.items()}, np.full(n, jerk), np.ones(n))[0]
    else:
        ta = vc / acc
        s = np.where(tau < ta, 0.5 * acc * tau * tau,
                     np.where(tau < T - ta, vc * (tau - 0.5 * ta), 1.0 - 0.5 * acc * (T - tau) ** 2))
    s = np.clip(s, 0.0, 1.0)
    Q = q0 + s[:, None] * dq
    Q[-1] = q1
    P, R = joints.fk_batch(Q)
    p_prev, R_prev = joints.fk_batch(q0[None])
    dt = np.diff(np.concatenate([[t_end], t]))
    dp = np.diff(np.concatenate([p_prev, P]), axis=0)
    Rs = np.concatenate([R_prev, R])
    ang = np.linalg.norm(log3(np.einsum("nji,njk->nik", Rs[:-1], Rs[1:])), axis=1)  # not the BLAS's matmul
    n = len(t)
    block_end = np.zeros(n, bool)
    block_end[-1] = True
    piece = dict(t=t, p=P, R=R, line=np.full(n, seg.line, np.int64), v=np.linalg.norm(dp, axis=1) / dt,
                 block_end=block_end, omega=ang / dt, q=Q)
    for chunk in out.add(piece):
        out.ready.append(chunk)
    return T1


def _read(items: Iterable[Segment | Event | Moves], law: TimeLaw, out: _Chunker,
          tail: list[Event]) -> Iterator[_Blocks | _JointMove]:
    """Consume the item stream: the start sample goes to ``out``, motion blocks come out in batches.

    Events before the start attach to sample 0; events left after the last block go to ``tail``.
    """
    batch = max(1, law.lookahead // 2)
    raw: list[tuple[Segment | Moves, list[Event]]] = []
    rows = 0  # blocks in raw
    pending: list[Event] = []
    carry: list[Event] = []
    started = False
    reached: Pose | None = None  # the end pose of the last joint move from the solved posture
    for item in items:
        if isinstance(item, Segment) and reached is not None and not pose_known(item.start):
            item = postures.reached(item, reached)
        if isinstance(item, Event):
            pending.append(item)
        elif not started:
            if isinstance(item, Moves):
                raise GcodeError("motion before the start pose is known", line=int(item.line[0]),
                                 column=int(item.column[0]))
            if item.kind != "start":
                raise GcodeError("motion before the start pose is known", line=item.line, column=item.column)
            out.events.extend((0, e) for e in pending)
            pending = []
            started = True
            out.parts.append(_start_sample(item))
            out.pending += 1
        elif isinstance(item, Segment) and item.kind == "joint":
            if raw:
                blocks, carry = _prepare(raw, carry, law)
                raw, rows = [], 0
                yield blocks
            move = _JointMove(item, carry + pending)  # type: ignore[misc]
            yield move  # sample_program resolves it before it asks for more
            carry, pending = [], []
            if postures.from_solved_posture(item):
                reached = move.seg.end
        else:
            # batches of exactly ``batch`` blocks, runs of moves split where needed: the same
            # batches as the segments one by one, so the same look-ahead windows and results
            while isinstance(item, Moves) and rows + len(item) > batch:
                head, item = item[:batch - rows], item[batch - rows:]
                raw.append((head, pending))
                pending = []
                blocks, carry = _prepare(raw, carry, law)
                raw, rows = [], 0
                yield blocks
            raw.append((item, pending))
            pending = []
            rows += len(item) if isinstance(item, Moves) else 1
            if rows >= batch:
                blocks, carry = _prepare(raw, carry, law)
                raw, rows = [], 0
                yield blocks
    if raw:
        blocks, carry = _prepare(raw, carry, law)
        yield blocks
    tail.extend(carry + pending)


def sample_program(items: Iterable[Segment | Event | Moves], law: TimeLaw, chunk_size: int = 8192,
                   joints: JointTiming | None = None, budget: Budget | None = None,
                   solved: postures.Postures | None = None, file: str | None = None) -> Iterator[SampleChunk]:
    """Sample the program at the IPO clock; yields chunks of ``chunk_size`` samples (the last shorter).

    Memory is bounded by ``law.lookahead`` blocks plus one piece of samples, whatever the length of
    the program. Raises :class:`GcodeError` for motion before the start block or bad blocks.
    ``joints`` (the machine's FK and joint speeds) is needed for joint moves. ``budget`` refuses
    the first block over a duration or sample limit, before sampling it. ``solved``: where joint
    moves after Cartesian motion start (:mod:`redundpost.path.postures`; None: such a move is
    refused, :class:`~redundpost.path.postures.NoPosture`). ``file``: the program's name in the
    errors of a block the time law cannot plan (default: the budget's).
    """
    if law.path_jerk is not None and not law.path_jerk > 0:
        raise ValueError(f"path jerk must be > 0 m/s^3, got {law.path_jerk!r}")
    if not (law.ipo_s > 0 and law.path_acc > 0 and law.rapid_speed > 0 and law.orient_speed > 0 and law.orient_acc > 0):
        raise ValueError(f"time-law limits must be > 0: {law}")
    out = _Chunker(chunk_size)
    tail: list[Event] = []
    t_end = 0.0
    stream = _read(items, law, out, tail)
    known: np.ndarray | None = None  # the posture after the last sample, where the sampler knows it
    for is_joint, group in itertools.groupby(stream, key=lambda x: isinstance(x, _JointMove)):
        if is_joint:
            for move in group:
                if postures.from_solved_posture(move.seg):  # type: ignore[union-attr]
                    if known is None:
                        yield from out.flush()  # solved before the sampler goes on (pipeline.solve)
                    move.seg = _resolve(move.seg, known, t_end, joints, solved)  # type: ignore[union-attr]
                if budget is not None:
                    _joint_budget(move, t_end, law, joints, out.index0 + out.pending, budget)  # type: ignore[arg-type]
                t_end = _sample_joint(move, t_end, law, joints, out)  # type: ignore[arg-type]
                yield from out.ready
                out.ready.clear()
                known = np.array(move.seg.q_end, dtype=float)  # type: ignore[union-attr]
            continue
        known = None  # Cartesian samples (a dwell's too: the null space may move): the solver's posture
        blocks = (b for b in group if len(b))  # type: ignore[arg-type]
        for b, v0, v1 in _lookahead(blocks, law):
            prof = _profiles(b, v0, v1, law)
            _check_covered(b, prof, law, file or (budget.file if budget is not None else "<input>"))
            T1 = _block_times(prof["T"], t_end, law.ipo_s)
            if budget is not None:
                budget.check_duration(b.a["line"], T1)
            T0 = np.concatenate([[t_end], T1[:-1]])
            t_end = float(T1[-1])
            lo, ngrid = _grid_counts(T0, T1, law.ipo_s)
            count = ngrid + (T1 - T0 > 0.5 * _EPS_T)  # a block too short to time gets no end sample
            first = np.concatenate([[0], np.cumsum(count)[:-1]])
            k0 = out.index0 + out.pending  # global index of the batch's first sample
            if budget is not None:
                budget.check_samples(b.a["line"], k0 + np.cumsum(count))
            out.events.extend((k0 + int(first[i]), e) for i in itertools.compress(range(len(b)), b.events)
                              for e in b.events[i])
            for piece in _sample_batch(b, prof, T0, T1, law.ipo_s, lo, ngrid, first, int(count.sum())):
                yield from out.add(piece)
    out.events.extend((out.index0 + out.pending, e) for e in tail)
    yield from out.finish()


def _check_covered(b: _Blocks, prof: dict[str, np.ndarray], law: TimeLaw, file: str) -> None:
    """:class:`GcodeError` at the first block the time law cannot move along
    (:func:`~redundpost.path.timelaw.uncovered`): its samples would stop short of the block's end
    and the rest of the program would run from the wrong place."""
    k = uncovered(b, prof)
    if k is None:
        return
    scale, unit = (math.degrees(1.0), "deg") if bool(b.a["rot_only"][k]) else (1000.0, "mm")
    peak = max(prof["vc"][k], prof["v0"][k], prof["v1"][k]) * scale
    raise GcodeError(f"the time law cannot move along this block: {b.a['S'][k] * scale:.6g} {unit} planned in "
                     f"{prof['T'][k]:.6g} s at a peak speed of {peak:.6g} {unit}/s (degenerate time-law limits, too "
                     f"small for floating point: {limits_text(law)})",
                     file, int(b.a["line"][k]), 1)


def _resolve(seg: Segment, known: np.ndarray | None, t_s: float, joints: JointTiming | None,
             solved: postures.Postures | None) -> Segment:
    """A joint move from the solved posture, resolved (:mod:`redundpost.path.postures`): from
    ``known`` if no sample came since the last known posture, else from ``solved``."""
    if joints is None:
        raise GcodeError("a joint move needs the machine's joint speeds", line=seg.line, column=seg.column)
    if known is None:
        if solved is None:
            raise postures.NoPosture("a joint move after Cartesian motion starts from the solved posture there: "
                                     "not known where the program is sampled without solving it",
                                     line=seg.line, column=seg.column)
        known = solved.start_of(seg, t_s)
    seg = postures.resolve(seg, known, joints.fk_batch)
    if solved is not None:
        solved.record(seg)
    return seg


def _joint_budget(move: _JointMove, t_end: float, law: TimeLaw, joints: JointTiming | None, k0: int,
                  budget: Budget) -> tuple[float, int]:
    """A joint move against the budget (as :func:`_sample_joint` will time it): its end time (s)
    and the samples it adds."""
    seg = move.seg
    dq = np.array(seg.q_end, dtype=float) - np.array(seg.q_start, dtype=float)
    if joints is None or not np.any(np.abs(dq) > 1e-12):
        return t_end, 0
    T = _joint_profile(dq, joints, law.path_jerk is not None)[2]
    T1 = _block_times(np.array([T]), t_end, law.ipo_s)
    line = np.array([seg.line], np.int64)
    budget.check_duration(line, T1)
    _, ngrid = _grid_counts(np.array([t_end]), T1, law.ipo_s)
    budget.check_samples(line, k0 + ngrid + 1)
    return float(T1[0]), int(ngrid[0]) + 1


@dataclass(frozen=True)
class Plan:
    """The time law's totals for a program, without sampling it: planned motion time (s), IPO
    samples the sampler would make, and the line and duration (s) of the longest block."""

    duration_s: float
    samples: int
    longest_line: int
    longest_s: float
    unplanned_line: int = 0  # a joint move from the solved posture: planned up to it only (0: none)


def plan_program(items: Iterable[Segment | Event | Moves], law: TimeLaw, joints: JointTiming | None = None,
                 budget: Budget | None = None) -> Plan:
    """The same planning as :func:`sample_program` (look-ahead, profiles, block end times, grid
    counts, joint moves), without evaluating a sample: cost per block, not per sample, so
    ``check`` can state the duration of a program of hours. A joint move from the solved posture
    (:mod:`redundpost.path.postures`) ends the plan there (``Plan.unplanned_line``); the rest of
    ``items`` is read through. ``budget`` refuses as
    :func:`sample_program` would (by default: nothing, the hard cap only)."""
    budget = budget or Budget(None, None)
    out = _Chunker(1 << 30)
    t_end, samples = 0.0, 0
    longest = (0, 0.0)
    items = iter(items)
    stream = _read(items, law, out, [])
    for is_joint, group in itertools.groupby(stream, key=lambda x: isinstance(x, _JointMove)):
        if is_joint:
            for move in group:
                if joints is None:
                    raise GcodeError("a joint move needs the machine's joint speeds", line=move.seg.line,
                                     column=move.seg.column)
                if postures.from_solved_posture(move.seg):  # type: ignore[union-attr]
                    # its duration depends on the posture the CLIK reaches there: plan up to it, and
                    # read the rest of the program (its reader's checks) without planning it
                    for _ in items:
                        pass
                    return Plan(t_end, samples + (1 if out.pending else 0), *longest,
                                unplanned_line=move.seg.line)  # type: ignore[union-attr]
                t1, n = _joint_budget(move, t_end, law, joints, 1 + samples, budget)  # type: ignore[arg-type]
                if t1 - t_end > longest[1]:
                    longest = (move.seg.line, t1 - t_end)  # type: ignore[union-attr]
                t_end, samples = t1, samples + n
            continue
        for b, v0, v1 in _lookahead((b for b in group if len(b)), law):  # type: ignore[arg-type]
            prof = _profiles(b, v0, v1, law)
            _check_covered(b, prof, law, budget.file)
            T1 = _block_times(prof["T"], t_end, law.ipo_s)
            budget.check_duration(b.a["line"], T1)
            T0 = np.concatenate([[t_end], T1[:-1]])
            t_end = float(T1[-1])
            _, ngrid = _grid_counts(T0, T1, law.ipo_s)
            count = ngrid + (T1 - T0 > 0.5 * _EPS_T)
            budget.check_samples(b.a["line"], 1 + samples + np.cumsum(count))
            samples += int(count.sum())
            k = int(np.argmax(T1 - T0))
            if T1[k] - T0[k] > longest[1]:
                longest = (int(b.a["line"][k]), float(T1[k] - T0[k]))
    return Plan(t_end, samples + (1 if out.pending else 0), *longest)


def empty_chunk(index0: int = 0, events: list[tuple[int, Event]] | None = None) -> SampleChunk:
    """A chunk of no samples (``events`` only: a program without motion) at global index ``index0``."""
    return SampleChunk(index0=index0, events=[] if events is None else events, **_empty())


def concat_chunks(chunks: list[SampleChunk]) -> SampleChunk:
    """Consecutive chunks of one stream joined into one, from the first one's global index (an
    empty chunk for none)."""
    if not chunks:
        return empty_chunk()
    if len(chunks) == 1:
        return chunks[0]
    arrays = {k: np.concatenate([getattr(c, k) for c in chunks]) for k in _ARRAYS}
    nq = next((c.q.shape[1] for c in chunks if c.q is not None), None)
    if nq is not None:
        arrays["q"] = np.concatenate([c.q if c.q is not None else np.full((len(c.t), nq), np.nan)
                                      for c in chunks])
    return SampleChunk(index0=chunks[0].index0, events=[e for c in chunks for e in c.events], **arrays)
