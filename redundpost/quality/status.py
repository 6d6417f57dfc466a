"""Per-line status: one row per programmed block with motion, each measure classed ok/warn/fail.

What a user reads after a conversion (``convert --status S.csv``, from the solved IPO samples) or
a verification (``verify --status S.csv``, from the written program: the FK of its blocks and
finite differences between them, the independent side, so an edited block shows up at its line).
Rows are keyed by the source line (the programmed block) in program order; every sample (convert:
the sampler's line) or block (verify: the line of the programmed segment its FK pose lies on,
:meth:`redundpost.path.tracker.PathTracker.locate_on_lines`; a block off the path by more than
the tolerance: the line whose block end it moves towards, so an edited block stays at its line) belongs to a line, and a line
without motion time (the start pose, a zero-length block) is joined to the next one. The thresholds are the machine TOML's
``[status]`` table (:class:`redundpost.machine.tables.StatusThresholds`, defaults documented in
:mod:`redundpost.machine.model`); a "low" measure warns below its warn threshold and fails below
its fail threshold, a "high" one above.

Measures, per sample (SI inside, the CSV in mm, deg, m^3, fractions):

Joint-limit margin. Per axis ``d = min(q - q_min, q_max - q)`` in mm (prismatic) or deg
(revolute): negative beyond the range. The row's worst axis is the one with the worst class,
then the smallest ``d / warn`` (warn: ``joint_margin_warn_mm`` or ``_deg`` of its kind).
Joint-linear interpolation between samples or blocks puts the extremes at them, so the minimum
over them is the minimum over the motion.

Singularities of the KUKA arm (six revolute joints A1..A6, a spherical wrist, any number of rails
before them; the model's revolute axes in chain order). From the joint placements (world-frame
joint axes ``w_k`` and joint origins ``p_k``) and the world-frame Jacobian columns ``[p_k x w_k;
w_k]`` (Pinocchio's ``computeJointJacobians``: its angular rows are the ``w_k``), of a chunk's
samples at once from the packed chain (:func:`redundpost.machine.chain.joint_frames`), with the wrist centre ``c = p_5`` (the A5 origin,
on the A4 axis for both KUKA arms: A4 to A5 is an offset along A4's own axis, and A6's axis runs
through it):

- wrist: ``s_w = det[w_4 w_5 w_6]``. A5 is perpendicular to A4 and A6, so ``|s_w| = |sin A5|``
  (A4 and A6 aligned at A5 = 0); reported as the angle ``wrist_deg = asin |s_w|``.
- elbow: ``a = p_3 - p_2`` (the lower arm), ``b = c - p_3`` (A3 to the wrist centre),
  ``s_e = w_3 . (a x b) / (|a| |b|)``, the sine of the angle between them: 0 with the arm
  stretched or folded (the wrist centre at the largest or smallest distance from A2). On the
  KR 500 (forearm (1025, -55) mm in A3's frame) that is ``|sin(A3 + atan2(55, 1025))|``: stretched
  at A3 = -3.07 deg. Reported as ``elbow_deg = asin |s_e|``.
- shoulder: ``shoulder_mm = |(c - p_1) x w_1|``, the wrist centre's distance from the A1 axis
  (A1 cannot move the wrist centre where it is 0). Its sign, for the crossing test, is that of
  ``(c - p_1) . f`` with ``f`` the forward direction of the A2 offset (``p_2 - p_1`` without its
  ``w_1`` part): the wrist centre over the A1 axis to the back.
- manipulability ``mu = |det J_arm|`` (m^3), the six revolute columns of the geometric Jacobian
  (its reference point does not change the determinant). At the wrist centre ``J_arm`` is block
  triangular, so ``mu = |det J_11| |det J_22|`` with ``|det J_22| = |sin A5|`` and
  ``|det J_11| = shoulder * |a| * |b| * |sin elbow|`` (A1's column ``w_1 x (c - p_1)`` is normal to
  the arm's plane, A2's and A3's span the plane with area ``|a x b|``): the three proximities are
  its factors.

A signed measure that changes sign between two consecutive samples (blocks) passed through zero
in between (each is continuous along the joint-linear motion): its value for the second one is
taken as 0. A program that drives A5 through 0 between two blocks therefore shows wrist 0 at that
block's line however coarse the blocks.

The line's time (``duration_s``) is its motion time: the steps that move (convert: the desired
pose; verify: the FK pose of the written blocks, by more than a tenth of the path tolerance,
:class:`TcpSteps`), so a dwell's time counts on neither side (the null space may move the axes
while the tool stands), and a line without motion time
(the start pose, a dwell, a zero-length block) is joined to the next one.

Clearance: the smallest distance of the line's samples (blocks and the poses between them in
verify) between two bodies of the machine or the machine and an obstacle of the cell (mm, the
pair named; :mod:`redundpost.quality.clearance`): fails below the cell's ``min_clearance_mm``,
warns below ``CLEARANCE_WARN_FACTOR`` (2) times it.

Speed utilisation, per axis: ``|q_i - q_i-1| / (t_i - t_i-1)`` over its ``max_speed`` (a step
with no time and a change: infinite), the row's peak per axis.

Feed: ``1 - T_plan / T`` with ``T`` the line's motion time in the run and
``T_plan`` the line's time in the programmed plan (the source sampled by the time law without
feed caps, :func:`line_durations`). Where a line starts and ends in a written program is known to
within one block (verify gives a block to the programmed end it is the first to reach within the
path tolerance; a decimated program's blocks are long), so a difference within one IPO clock plus
the step into the line's first sample and the one into the next line's first sample counts as
none: tight for a program of IPO-clock blocks, loose for a decimated one. 0.2: the line takes 25 % longer than programmed (its mean feed is 80 %);
negative: faster than programmed. Classed on its magnitude. ``feed_limited``: the line is capped
by the feed plan (:mod:`redundpost.feedlimit`).

Configuration change: the largest ``|q_i - q_i-1|`` of a revolute axis between consecutive
samples (blocks), deg: a wrist flip through a singularity moves A4 and A6 by up to 180 deg at once.

Deterministic: fixed columns and number formats (:data:`COLUMNS`, :func:`write_csv`).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, TextIO

import numpy as np
import pinocchio as pin

from redundpost import files
from redundpost.errors import UsageError
from redundpost.files import written
from redundpost.machine.cell import CLEARANCE_WARN_FACTOR
from redundpost.machine.chain import compiled_fk, joint_frames
from redundpost.machine.model import Machine
from redundpost.machine.tables import STATUS_DEFAULTS, StatusThresholds
from redundpost.rotations import orientation_angle

CLASSES = ("ok", "warn", "fail")
# the classed measures, in the order of the CSV and of a row's cause
MEASURES = ("margin", "manipulability", "wrist", "elbow", "shoulder", "speed", "feed", "jump", "clearance")


class ArmGeometry:
    """The singularity measures of a KUKA-type 6R arm (module docstring) at joint vectors: the
    joint placements of a chunk's samples all at once from the machine's packed chain
    (:func:`redundpost.machine.chain.joint_frames`), or, for a model that is not such a chain,
    from Pinocchio per sample (``computeJointJacobians``); the same measures to rounding."""

    def __init__(self, machine: Machine) -> None:
        model = machine.model
        revolute = sorted((a for a in machine.axes if a.kind == "revolute"), key=lambda a: a.q_index)
        if len(revolute) != 6:
            raise UsageError(f"--status: machine {machine.name} has {len(revolute)} revolute axes; the "
                             "singularity measures need a six-axis arm (A1..A6)")
        self.jid = [model.getJointId(a.joint) for a in revolute]
        self.vcol = [model.joints[j].idx_v for j in self.jid]
        self.model, self.data = model, model.createData()
        self.chain = compiled_fk(machine).chain
        if self.chain is not None:  # each arm joint's axis in its own frame, from the packed chain
            self._axes = [self.chain[3 + 16 * (j - 1):6 + 16 * (j - 1)] for j in self.jid]

    def measures(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Per joint vector (n, nq) model order SI: ``mu`` (m^3), signed ``wrist``, ``elbow``
        (sines), ``shoulder`` (m, >= 0) and ``shoulder_sign``."""
        Q = np.asarray(Q, dtype=float)
        if self.chain is None:
            return self._measures(*self._pinocchio(Q))
        Rj, pj = joint_frames(self.chain, Q, max(self.jid))
        n = len(Q)
        J = np.empty((n, 6, 6))
        for c, (j, a) in enumerate(zip(self.jid, self._axes)):
            r, p = Rj[:, j - 1], pj[:, j - 1]
            w = [r[:, i, 0] * a[0] + r[:, i, 1] * a[1] + r[:, i, 2] * a[2] for i in range(3)]
            # the world-frame column of a revolute joint (Pinocchio's): [p x w; w]
            J[:, 0, c] = p[:, 1] * w[2] - p[:, 2] * w[1]
            J[:, 1, c] = p[:, 2] * w[0] - p[:, 0] * w[2]
            J[:, 2, c] = p[:, 0] * w[1] - p[:, 1] * w[0]
            J[:, 3, c], J[:, 4, c], J[:, 5, c] = w
        P = pj[:, [self.jid[0] - 1, self.jid[1] - 1, self.jid[2] - 1, self.jid[4] - 1]]
        return self._measures(J, P)

    def _pinocchio(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The arm's world-frame Jacobian columns (n, 6, 6) and the origins of A1, A2, A3, A5
        (n, 4, 3), Pinocchio per sample."""
        n = len(Q)
        model, data, jid = self.model, self.data, self.jid
        J_all = np.empty((n, 6, model.nv))
        P = np.empty((n, 4, 3))  # origins of A1, A2, A3, A5
        oMi = data.oMi
        j1, j2, j3, j5 = jid[0], jid[1], jid[2], jid[4]
        jacobians = pin.computeJointJacobians
        for i, q in enumerate(Q):
            J_all[i] = jacobians(model, data, q)
            P[i, 0], P[i, 1], P[i, 2], P[i, 3] = (oMi[j1].translation, oMi[j2].translation,
                                                  oMi[j3].translation, oMi[j5].translation)
        return J_all[:, :, self.vcol], P

    @staticmethod
    def _measures(J: np.ndarray, P: np.ndarray) -> dict[str, np.ndarray]:
        """The measures of the arm's Jacobian columns J (n, 6, 6) and origins P (n, 4, 3)."""
        W = np.swapaxes(J[:, 3:, :], 1, 2)  # world axes of A1..A6
        mu = np.abs(np.linalg.det(J))
        wrist = np.einsum("ni,ni->n", W[:, 3], np.cross(W[:, 4], W[:, 5]))
        p1, p2, p3, c = P[:, 0], P[:, 1], P[:, 2], P[:, 3]
        a, b = p3 - p2, c - p3
        den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        elbow = np.einsum("ni,ni->n", W[:, 2], np.cross(a, b)) / np.where(den > 0, den, 1.0)
        r = c - p1
        shoulder = np.linalg.norm(np.cross(r, W[:, 0]), axis=1)
        f = p2 - p1
        f = f - np.einsum("ni,ni->n", f, W[:, 0])[:, None] * W[:, 0]
        side = np.einsum("ni,ni->n", r, f)
        side = np.where(np.linalg.norm(f, axis=1) > 1e-9, side, 1.0)  # no A2 offset: no side to tell
        return {"mu": mu, "wrist": wrist, "elbow": elbow, "shoulder": shoulder, "shoulder_sign": side}


class PoseSteps:
    """Which steps of a SampleChunk stream move the desired TCP pose (a dwell's samples do not)."""

    def __init__(self) -> None:
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def moving(self, ch: Any) -> np.ndarray:
        p, R = np.asarray(ch.p, dtype=float), np.asarray(ch.R, dtype=float)
        p0 = np.concatenate([p[:1] if self._last is None else self._last[0][None], p[:-1]])
        R0 = np.concatenate([R[:1] if self._last is None else self._last[1][None], R[:-1]])
        if len(p):
            self._last = (p[-1].copy(), R[-1].copy())
        return np.any(p != p0, axis=1) | np.any((R != R0).reshape(len(R), -1), axis=1)


class TcpSteps:
    """Which steps between written blocks move the TCP (FK poses) by more than ``tol_m`` or
    ``tol_rad``: a dwell's hold block does not, though the null space may move the axes."""

    def __init__(self, tol_m: float, tol_rad: float, axis_only: bool = False) -> None:
        self.tol_m, self.tol_rad, self.axis_only = tol_m, tol_rad, axis_only
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def moving(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        if not len(p):
            return np.zeros(0, bool)
        p0 = np.concatenate([p[:1] if self._last is None else self._last[0][None], p[:-1]])
        R0 = np.concatenate([R[:1] if self._last is None else self._last[1][None], R[:-1]])
        self._last = (p[-1].copy(), R[-1].copy())
        turn = orientation_angle(np.swapaxes(R0, 1, 2) @ R, self.axis_only)
        return (np.linalg.norm(p - p0, axis=1) > self.tol_m) | (turn > self.tol_rad)


def line_durations(chunks: Iterable[Any]) -> dict[int, float]:
    """Motion time per source line (s) of a SampleChunk stream: each sample's step from the one
    before it belongs to the sample's line; steps that do not move the pose (dwells) left out."""
    plan = PlanLines(chunks)
    plan.pull()
    return plan.sums


class PlanLines:
    """:func:`line_durations` as the stream goes: the chunks are read only as far as a line's
    time is asked for (:meth:`duration`), and the lines before the one asked for are dropped, so
    the programmed plan is sampled alongside the run it is compared with, in constant memory.

    The sampler's lines come in program order: a line's time is final once a chunk holds a
    later line, or the stream has ended."""

    def __init__(self, chunks: Iterable[Any]) -> None:
        self._chunks = iter(chunks)
        self.sums: dict[int, float] = {}  # the lines read and not yet dropped, in program order
        self._last = -1  # the latest line read
        self._done = False
        self._t_prev: float | None = None
        self._steps = PoseSteps()

    def pull(self, past: int | None = None) -> None:
        """Read chunks until one holds a line after ``past`` (None: to the end)."""
        while not self._done and (past is None or self._last <= past):
            ch = next(self._chunks, None)
            if ch is None:
                self._done = True
                break
            if not len(ch.t):
                continue
            t = np.asarray(ch.t, dtype=float)
            dt = np.diff(np.concatenate([[t[0] if self._t_prev is None else self._t_prev], t]))
            dt = np.where(self._steps.moving(ch), dt, 0.0)
            for line, d in _sum_by_line(np.asarray(ch.line), dt):
                self.sums[line] = self.sums.get(line, 0.0) + d
                self._last = max(self._last, line)
            self._t_prev = float(t[-1])

    def duration(self, line: int) -> float:
        """The plan's motion time of ``line`` (0: none); the lines before it are dropped."""
        self.pull(line)
        sums = self.sums
        while sums:
            first = next(iter(sums))
            if first >= line:
                break
            del sums[first]
        return sums.get(line, 0.0)


def _sum_by_line(lines: np.ndarray, values: np.ndarray) -> list[tuple[int, float]]:
    starts = np.concatenate([[0], np.flatnonzero(np.diff(lines)) + 1])
    sums = np.add.reduceat(values, starts) if len(values) else np.zeros(0)
    return [(int(lines[s]), float(v)) for s, v in zip(starts, sums)]


@dataclass
class _Row:
    line: int
    joint_line: int  # first joint-program line (verify), 0: not known (convert)
    t_start: float
    t_end: float
    samples: int = 0
    duration: float = 0.0
    first_step: float = 0.0  # s, the step into the row's first sample (its start is known to within it)
    margin: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per output axis, mm / deg
    mu: float = math.inf
    wrist: float = math.inf  # deg
    elbow: float = math.inf  # deg
    shoulder: float = math.inf  # mm
    speed: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per output axis, fraction
    jump: float = 0.0  # deg
    jump_axis: int = -1  # output axis index, -1: none
    clearance: float = math.inf  # mm, smallest distance to an obstacle or the machine itself
    clearance_pair: str = ""


@dataclass(frozen=True)
class StatusRow:
    """One finished row: the values and the class of each measure, the row's class and cause."""

    line: int
    joint_line: int
    t_start: float
    duration: float
    samples: int
    margin_axis: str
    margin: float  # mm or deg
    margin_unit: str
    mu: float
    wrist: float
    elbow: float
    shoulder: float
    speed: tuple[float, ...]  # per output axis
    speed_axis: str
    feed: float  # reduction, 1 - T_plan / T
    feed_limited: bool
    jump_axis: str
    jump: float
    classes: dict[str, str]
    clearance: float = math.inf  # mm (inf: not measured)
    clearance_pair: str = ""  # "link_3 - fixture"

    @property
    def status(self) -> str:
        return max(self.classes.values(), key=CLASSES.index)

    @property
    def cause(self) -> str:
        worst = self.status
        return "" if worst == "ok" else "+".join(k for k in MEASURES if self.classes[k] == worst)

    def value(self, measure: str) -> str:
        """``wrist 0.3 deg``: the measure's value as the summary says it."""
        if measure == "margin":
            return f"{self.margin_axis} {self.margin:.4g} {self.margin_unit} from its limit"
        if measure == "speed":
            return f"{self.speed_axis} at {100 * max(self.speed):.0f} % of its speed"
        if measure == "jump":
            return f"{self.jump_axis} jumps {self.jump:.4g} deg"
        if measure == "feed":
            return f"feed {100 * self.feed:+.1f} % off the programmed"
        if measure == "clearance":
            return f"clearance {self.clearance:.3f} mm ({self.clearance_pair})"
        return {"manipulability": f"manipulability {self.mu:.3g}", "wrist": f"wrist {self.wrist:.3g} deg",
                "elbow": f"elbow {self.elbow:.3g} deg", "shoulder": f"shoulder {self.shoulder:.4g} mm"}[measure]


class StatusTable:
    """Streams joint vectors with their times and source lines; rows per line (module docstring).

    Memory stays flat in program length: a line's row is finished once the stream has moved past
    the line (the samples of a line come in one run, in program order), joined into the next row
    with motion if it has none, and written (or, without ``out``, kept) once the row with motion
    after it has started, whose first step its feed column needs; the programmed plan's time of
    its line is read then, the plan sampled alongside (:class:`PlanLines`). Only the open row,
    the rows without motion waiting for the next one, the last row with motion, the counts per
    class and the first warn and fail row are held."""

    def __init__(self, machine: Machine, ipo_s: float | None = None, out: TextIO | None = None) -> None:
        """``out``: the CSV is written there as the rows are finished (its header at once), the
        rows are not kept; None: kept for :meth:`finish`."""
        self.m = machine
        self.th: StatusThresholds = machine.defaults.status
        self.geometry = ArmGeometry(machine)
        self.ipo_s = machine.ipo_s if ipo_s is None else ipo_s
        axes = machine.axes
        self.idx = machine.output_index
        self.scale = np.array([a.scale for a in axes])
        self.lower = np.array([a.lower for a in axes])
        self.upper = np.array([a.upper for a in axes])
        self.vmax = np.array([a.max_speed for a in axes])
        self.revolute = np.array([a.kind == "revolute" for a in axes])
        self.names = [a.name for a in axes]
        self.units = [a.unit for a in axes]
        self._open: _Row | None = None  # the row of the line the stream is on
        self._held: list[_Row] = []  # rows without motion time, for the next row with motion
        self._last: _Row | None = None  # the latest row with motion, to write once the next one is known
        self._prev: tuple[np.ndarray, float, np.ndarray] | None = None  # q (output order, SI), t, signs
        self.plan_s: dict[int, float] | PlanLines | None = None
        self.capped: set[int] = set()
        self._out = out
        self._rows: list[StatusRow] = []  # the finished rows, kept only without an ``out``
        self._count = dict.fromkeys(CLASSES, 0)
        self._first: dict[str, StatusRow | None] = {"warn": None, "fail": None}
        # per measure: its warn and fail thresholds, whether low is bad, a unit of its last printed
        # decimal and the decimals (the classing's constants, looked up once)
        self._rules = MappingProxyType({k: (self.th.warn(k), self.th.fail(k), STATUS_DEFAULTS[k][2] == "low",
                                            _UNIT[k], DECIMALS[k]) for k in DECIMALS})  # read-only: fixed per machine
        self._margin_kinds = ["joint_margin_mm" if u == "mm" else "joint_margin_deg" for u in self.units]
        if out is not None:
            out.write(",".join(columns(machine)) + "\n")

    @classmethod
    def spooled(cls, machine: Machine, ipo_s: float | None = None) -> "StatusTable":
        """A table whose rows go to an unnamed temporary file as they are finished (:func:`save`
        copies it to the target): the rows are not held in memory."""
        return cls(machine, ipo_s, tempfile.TemporaryFile("w+", encoding="utf-8", newline="\n"))

    def feed(self, Q: np.ndarray, t: np.ndarray, lines: np.ndarray, joint_lines: np.ndarray | None = None,
             moving: np.ndarray | None = None,
             clearance: dict[int, tuple[float, tuple[str, str]]] | None = None) -> None:
        """Consecutive samples: joint vectors ``Q`` (n, nq) model order SI, times ``t`` (n,) s,
        source ``lines`` (n,), the joint program's lines (verify) or None; ``moving`` (n,) the
        steps that count as motion time (convert: the desired pose moves, :class:`PoseSteps`;
        verify: the tool moves, :class:`TcpSteps`; None: some axis moves); ``clearance``: the
        smallest clearance per line of these samples, mm and pair
        (:meth:`redundpost.quality.clearance.ClearanceCheck.add`), each in the row of its line
        (a line the stream has moved past: the row it is on)."""
        Q = np.asarray(Q, dtype=float)
        n = len(Q)
        if not n:
            return
        X = Q[:, self.idx]  # output order, SI
        t = np.asarray(t, dtype=float)
        lines = np.asarray(lines, dtype=np.int64)
        # the rows only advance: a sample of a line the stream has moved past (verify: a block off
        # the path moving back towards an earlier block end) counts in the row the stream is on
        floor = self._open.line if self._open is not None else np.iinfo(np.int64).min
        lines = np.maximum.accumulate(np.concatenate([[floor], lines]))[1:]
        near: dict[int, tuple[float, tuple[str, str]]] = {}
        for line, (d_mm, pair) in (clearance or {}).items():
            key = max(int(line), int(floor))
            if key not in near or d_mm < near[key][0]:
                near[key] = (d_mm, pair)
        g = self.geometry.measures(Q)
        signs = np.stack([np.sign(g["wrist"]), np.sign(g["elbow"]), np.sign(g["shoulder_sign"])], axis=1)
        wrist, elbow, shoulder = np.abs(g["wrist"]), np.abs(g["elbow"]), g["shoulder"].copy()
        if self._prev is None:
            x_before = np.vstack([X[:1], X[:-1]])
            t_before = np.concatenate([[t[0]], t[:-1]])
            s_before = np.vstack([signs[:1], signs[:-1]])
            first = np.zeros(n, bool)
            first[0] = True
        else:
            x_before = np.vstack([self._prev[0][None], X[:-1]])
            t_before = np.concatenate([[self._prev[1]], t[:-1]])
            s_before = np.vstack([self._prev[2][None], signs[:-1]])
            first = np.zeros(n, bool)
        crossed = (signs * s_before) < 0
        wrist[crossed[:, 0]] = 0.0
        elbow[crossed[:, 1]] = 0.0
        shoulder[crossed[:, 2]] = 0.0
        dx = np.abs(X - x_before)
        dt = t - t_before
        moving = np.any(dx > 0, axis=1) if moving is None else np.asarray(moving, bool)
        dt_move = np.where(moving & np.isfinite(dt), dt, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(dt[:, None] > 0, dx / np.where(dt > 0, dt, 1.0)[:, None] / self.vmax,
                             np.where(dx > 0, np.inf, 0.0))
        speed[first] = 0.0
        jumps = np.where(self.revolute, dx, 0.0) * self.scale
        margin = np.minimum(X - self.lower, self.upper - X) * self.scale
        wrist_deg = np.degrees(np.arcsin(np.minimum(wrist, 1.0)))
        elbow_deg = np.degrees(np.arcsin(np.minimum(elbow, 1.0)))
        # each measure reduced over every run of one line at once (min and max are exact in any
        # order), the rows then updated from plain floats, one line at a time
        starts = np.concatenate([[0], np.flatnonzero(np.diff(lines)) + 1])
        ends = np.concatenate([starts[1:], [n]])
        seg_margin = np.minimum.reduceat(margin, starts, axis=0)
        seg_speed = np.maximum.reduceat(speed, starts, axis=0)
        seg_jump = np.maximum.reduceat(jumps, starts, axis=0)
        jump_max, jump_axis = seg_jump.max(axis=1).tolist(), np.argmax(seg_jump, axis=1).tolist()
        seg_mu = np.minimum.reduceat(g["mu"], starts).tolist()
        seg_wrist = np.minimum.reduceat(wrist_deg, starts).tolist()
        seg_elbow = np.minimum.reduceat(elbow_deg, starts).tolist()
        seg_shoulder = np.minimum.reduceat(shoulder, starts).tolist()
        moved = dt_move != 0.0
        first_moved = np.flatnonzero(moved)
        k_first = np.searchsorted(first_moved, starts)
        t_list, tb_list = t.tolist(), t_before.tolist()
        seg_lines = lines[starts].tolist()
        seg_joint = None if joint_lines is None else np.asarray(joint_lines)[starts].tolist()
        for s_, (a, b) in enumerate(zip(starts.tolist(), ends.tolist())):
            line = seg_lines[s_]
            row = self._open
            if row is None or row.line != line:
                if row is not None:
                    self._close(row)
                row = self._open = _Row(line, 0 if seg_joint is None else int(seg_joint[s_]),
                                        tb_list[a], t_list[a],
                                        margin=np.full(len(self.idx), np.inf), speed=np.zeros(len(self.idx)),
                                        )
            k = int(k_first[s_])
            has_motion = k < len(first_moved) and first_moved[k] < b
            if row.first_step == 0.0 and has_motion:
                row.first_step = float(dt_move[first_moved[k]])
            row.samples += b - a
            # the same sum as before, slice by slice (numpy's pairwise order for long runs)
            row.duration += float(dt_move[a:b].sum()) if has_motion else 0.0
            row.t_end = t_list[b - 1]
            row.margin = np.minimum(row.margin, seg_margin[s_])
            row.mu = min(row.mu, seg_mu[s_])
            row.wrist = min(row.wrist, seg_wrist[s_])
            row.elbow = min(row.elbow, seg_elbow[s_])
            row.shoulder = min(row.shoulder, seg_shoulder[s_] * 1000.0)
            row.speed = np.maximum(row.speed, seg_speed[s_])
            if jump_max[s_] > row.jump:
                row.jump, row.jump_axis = jump_max[s_], jump_axis[s_]
            _clear(row, near.pop(line, None))
        for value in near.values():  # lines of no sample here: the row the stream is on
            _clear(self._open, value)
        self._prev = (X[-1].copy(), float(t[-1]), signs[-1].copy())

    def plan(self, durations: dict[int, float], capped: Iterable[int] = ()) -> None:
        """The programmed plan's time per line (:func:`line_durations`) and the lines the feed plan caps."""
        self.plan_s = dict(durations)
        self.capped = set(capped)

    def plan_alongside(self, chunks: Iterable[Any], capped: Iterable[int] = ()) -> None:
        """The programmed plan as a SampleChunk stream, read as the rows are finished
        (:class:`PlanLines`), and the lines the feed plan caps; given before the samples."""
        self.plan_s = PlanLines(chunks)
        self.capped = set(capped)

    # --- classing --------------------------------------------------------------------------
    def _class(self, measure: str, value: float) -> str:
        """The class of ``value`` as the CSV prints it (:data:`DECIMALS`): a joint move or a
        held-back feed cruising at exactly an axis' speed (1.0000000000000142 by rounding) is at
        the limit, not above it, and the class never contradicts the printed number."""
        warn, fail, low, unit, digits = self._rules[measure]
        # the printed value is within half a unit of its last decimal of the value: only a value
        # that close to a threshold can class differently printed, and only it is printed here
        if (abs(value - warn) <= unit or abs(value - fail) <= unit) and math.isfinite(value):
            value = float(_num(value, digits))
        if low:
            return "fail" if value < fail else "warn" if value < warn else "ok"
        return "fail" if value > fail else "warn" if value > warn else "ok"

    def _feed(self, row: _Row, after: _Row | None) -> float:
        if self.plan_s is None or row.duration <= 0:
            return 0.0
        planned = (self.plan_s.duration(row.line) if isinstance(self.plan_s, PlanLines)
                   else self.plan_s.get(row.line, 0.0))
        slack = self.ipo_s + row.first_step + (after.first_step if after is not None else 0.0)
        if abs(row.duration - planned) <= slack * (1 + 1e-9):
            return 0.0
        return 1.0 - planned / row.duration

    # --- finishing rows ----------------------------------------------------------------------
    def _close(self, row: _Row) -> None:
        """The stream has moved past ``row``'s line: a row without motion time waits for the next
        row with motion (it is joined to it); one with motion takes the waiting ones and lets the
        row with motion before it go (its feed needs this row's first step)."""
        if row.duration <= 0:
            self._held.append(row)
            return
        for still in self._held:
            _join(row, still)
            row.t_start = min(row.t_start, still.t_start)
            row.joint_line = still.joint_line or row.joint_line
        self._held = []
        if self._last is not None:
            self._emit(self._last, row)
        self._last = row

    def _end(self) -> None:
        """The stream has ended: rows without motion at the end join the last row with motion (a
        table without motion is one row of them all), and the last row goes."""
        if self._open is not None:
            self._close(self._open)
            self._open = None
        held, self._held = self._held, []
        if self._last is None and held:
            self._last, held = held[0], held[1:]
        if self._last is not None:
            for still in held:
                _join(self._last, still)
            self._emit(self._last, None)
            self._last = None

    def _emit(self, row: _Row, after: _Row | None) -> None:
        """Class ``row`` (``after``: the row with motion after it), then write or keep it."""
        done = self._finished(row, after)
        status = done.status
        self._count[status] += 1
        if status in self._first and self._first[status] is None:
            self._first[status] = done
        if self._out is not None:
            write_rows(self._out, [done])
        else:
            self._rows.append(done)

    def finish(self) -> list[StatusRow]:
        """The rows in program order, classed (a table without ``out``; with one, the rows are
        in it and this returns none)."""
        self._end()
        rows, self._rows = self._rows, []
        return rows

    def summary(self) -> "StatusSummary":
        """Counts per class and the first warn and fail row of the rows finished (all of them
        after :meth:`finish`)."""
        return StatusSummary(sum(self._count.values()), dict(self._count), self._first["warn"], self._first["fail"])

    def _finished(self, row: _Row, after: _Row | None) -> StatusRow:
        kinds, margin = self._margin_kinds, row.margin.tolist()
        per_axis = [self._class(k, v) for k, v in zip(kinds, margin)]
        score = [v / self._rules[k][0] for k, v in zip(kinds, margin)]
        j = min(range(len(per_axis)), key=lambda i: (-CLASSES.index(per_axis[i]), score[i]))
        feed = self._feed(row, after)
        classes = {
            "margin": per_axis[j],
            "manipulability": self._class("manipulability", row.mu),
            "wrist": self._class("wrist_deg", row.wrist),
            "elbow": self._class("elbow_deg", row.elbow),
            "shoulder": self._class("shoulder_mm", row.shoulder),
            "speed": self._class("speed", float(row.speed.max())),
            "feed": self._class("feed", abs(feed)),
            "jump": self._class("jump_deg", row.jump),
            "clearance": self._clearance_class(row.clearance),
        }
        return StatusRow(row.line, row.joint_line, row.t_start, row.duration, row.samples,
                         self.names[j], margin[j], self.units[j], row.mu, row.wrist,
                         row.elbow, row.shoulder, tuple(row.speed.tolist()),
                         self.names[int(np.argmax(row.speed))], feed, row.line in self.capped,
                         self.names[row.jump_axis] if row.jump_axis >= 0 else "", row.jump, classes,
                         row.clearance, row.clearance_pair)

    def _clearance_class(self, d_mm: float) -> str:
        """Below the cell's min_clearance_mm fails, below CLEARANCE_WARN_FACTOR times it warns."""
        limit = self.m.cell.min_clearance_mm
        return "fail" if d_mm < limit else "warn" if d_mm < CLEARANCE_WARN_FACTOR * limit else "ok"


def _clear(row: "_Row | None", value: tuple[float, tuple[str, str]] | None) -> None:
    """A smaller clearance ``(mm, pair)`` into ``row``."""
    if row is not None and value is not None and value[0] < row.clearance:
        row.clearance, row.clearance_pair = value[0], f"{value[1][0]} - {value[1][1]}"


def _join(row: _Row, other: _Row) -> None:
    """``other``'s extremes into ``row`` (its line, times and steps stay ``row``'s)."""
    row.samples += other.samples
    row.margin = np.minimum(row.margin, other.margin)
    row.mu, row.wrist = min(row.mu, other.mu), min(row.wrist, other.wrist)
    row.elbow, row.shoulder = min(row.elbow, other.elbow), min(row.shoulder, other.shoulder)
    row.speed = np.maximum(row.speed, other.speed)
    if other.jump > row.jump:
        row.jump, row.jump_axis = other.jump, other.jump_axis
    if other.clearance < row.clearance:
        row.clearance, row.clearance_pair = other.clearance, other.clearance_pair


@dataclass(frozen=True)
class StatusSummary:
    """Counts per class and the first warn and first fail row."""

    rows: int
    counts: dict[str, int]
    first_warn: StatusRow | None
    first_fail: StatusRow | None

    @classmethod
    def of(cls, rows: list[StatusRow]) -> "StatusSummary":
        counts = {c: sum(1 for r in rows if r.status == c) for c in CLASSES}
        return cls(len(rows), counts, next((r for r in rows if r.status == "warn"), None),
                   next((r for r in rows if r.status == "fail"), None))

    def line(self) -> str:
        """``status: 12 lines: 10 ok, 1 warn, 1 fail; first warn: line 5 (wrist 6.2 deg); ...``"""
        c = self.counts
        text = f"status: {self.rows} lines: {c['ok']} ok, {c['warn']} warn, {c['fail']} fail"
        for what, row in (("warn", self.first_warn), ("fail", self.first_fail)):
            if row is not None:
                causes = ", ".join(row.value(k) for k in MEASURES if row.classes[k] == what)
                text += f"; first {what}: line {row.line} ({causes})"
        return text

    def as_dict(self) -> dict[str, Any]:
        def first(row: StatusRow | None) -> dict[str, Any] | None:
            return None if row is None else {"line": row.line, "cause": row.cause}
        return {"lines": self.rows, **self.counts, "first_warn": first(self.first_warn),
                "first_fail": first(self.first_fail)}


def columns(machine: Machine) -> list[str]:
    """The CSV's columns (one speed column per output axis)."""
    return (["line", "joint_line", "t_start_s", "duration_s", "samples", "status", "cause",
             "margin_axis", "margin", "margin_unit", "margin_class",
             "manipulability_m3", "manipulability_class", "wrist_deg", "wrist_class", "elbow_deg", "elbow_class",
             "shoulder_mm", "shoulder_class"]
            + [f"speed_{a.name}" for a in machine.axes]
            + ["speed_axis", "speed_class", "feed_reduction", "feed_limited", "feed_class",
               "jump_axis", "jump_deg", "jump_class", "clearance_mm", "clearance_pair", "clearance_class"])


DECIMALS = {"joint_margin_mm": 4, "joint_margin_deg": 4, "manipulability": 6, "wrist_deg": 4, "elbow_deg": 4,
            "shoulder_mm": 3, "speed": 4, "feed": 4, "jump_deg": 5}
"""Decimals each measure is written with in the CSV, by its threshold name; the classes are
taken on the printed values."""
_UNIT = {k: 10.0 ** -d for k, d in DECIMALS.items()}  # a unit of the last decimal written


def _num(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals (inf, -inf, nan as such; no negative zero)."""
    text = f"{value:.{digits}f}"
    if text[0] == "-" and text == _NEGATIVE_ZERO[digits]:
        return text[1:]
    return text


_NEGATIVE_ZERO = {d: "-0." + "0" * d for d in range(17)}


def write_csv(fh: TextIO, machine: Machine, rows: list[StatusRow]) -> None:
    """The table onto ``fh``: a header line, one line per row, fixed decimals."""
    fh.write(",".join(columns(machine)) + "\n")
    write_rows(fh, rows)


def write_rows(fh: TextIO, rows: Iterable[StatusRow]) -> None:
    """The CSV lines of ``rows`` (no header) onto ``fh``."""
    for r in rows:
        c = r.classes
        fields = [str(r.line), str(r.joint_line) if r.joint_line else "", _num(r.t_start, 6), _num(r.duration, 6),
                  str(r.samples), r.status, r.cause,
                  r.margin_axis, _num(r.margin, DECIMALS["joint_margin_" + r.margin_unit]), r.margin_unit,
                  c["margin"], _num(r.mu, DECIMALS["manipulability"]), c["manipulability"],
                  _num(r.wrist, DECIMALS["wrist_deg"]), c["wrist"], _num(r.elbow, DECIMALS["elbow_deg"]), c["elbow"],
                  _num(r.shoulder, DECIMALS["shoulder_mm"]), c["shoulder"]]
        fields += [_num(v, DECIMALS["speed"]) for v in r.speed]
        fields += [r.speed_axis, c["speed"], _num(r.feed, DECIMALS["feed"]), "1" if r.feed_limited else "0", c["feed"],
                   r.jump_axis, _num(r.jump, DECIMALS["jump_deg"]), c["jump"],
                   "" if math.isinf(r.clearance) else _num(r.clearance, 3), r.clearance_pair, c["clearance"]]
        fh.write(",".join(fields) + "\n")


def check_target(target: Path, others: list[str | Path | None]) -> None:
    """``verify --status``: a file that is none of the run's inputs or other outputs, not a folder
    (checked before the work)."""
    if str(target) == "-":
        raise UsageError("--status -: the status table is a file (only convert's joint program can go to stdout)")
    if Path(target).is_dir():
        raise UsageError(f"--status {target} is a folder, not a file")
    for other in others:
        if other is not None and files.resolve(other) == files.resolve(target):
            raise UsageError(f"--status {target} would overwrite {other}")


def save(target: Path, machine: Machine, table: StatusTable) -> str:
    """Write the table to ``target`` (a temporary file renamed when complete); the summary line.
    A :meth:`StatusTable.spooled` table is copied from its spool."""
    rows = table.finish()
    spool = table._out
    with written(target) as fh:
        if spool is None:
            write_csv(fh, machine, rows)
        else:
            spool.seek(0)
            shutil.copyfileobj(spool, fh)
            spool.close()
    return table.summary().line()
