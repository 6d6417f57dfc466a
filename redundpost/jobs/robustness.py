"""The robustness term of ``tune``: each candidate gain vector also runs on perturbed cases.

The plain criterion (the paper's) scores a gain vector on one CLIK run of the exact model with an
exact clock. Its optimum lies at the edge of the stability region (K t_IPO -> 2), where a loop
with one IPO cycle of delay is already unstable (e_i = e_{i-1} - k e_{i-2} needs k < 1, see
:mod:`redundpost.solver.stability`). The robust criterion runs every candidate on the nominal case
and on four perturbed ones, each a small, contained change of the same program and machine:

==========  ==================================================================================
``delay``   the error feedback uses the error measured one IPO cycle earlier
            (``ClikSettings.feedback_delay = 1``), and the run starts with a fault: a step error of
            ``FAULT_M`` on x, y, z and ``FAULT_RAD`` on phi, theta, psi
            (``ClikSolver.disturb`` right after the exact start). Without the fault a smooth
            path does not excite the loop at all: on the wing the delayed run's J_sum equals the
            nominal one up to K t_IPO = 1, where the delayed loop is marginally stable (measured,
            see docs/tuning.md), so it could not tell a damped loop from one that rings.
``clock``   the IPO clock ``CLOCK_FACTOR`` = 1.05 times the nominal (the path sampled at
            1.05 t_IPO, the loop stepping 1.05 t_IPO): K t_IPO is 5 % higher than planned.
``offsets`` the machine's revolute joint zeros shifted by +-``OFFSET_DEG`` = 0.03 deg (alternating
            signs A1 +, A2 -, ...; :func:`redundpost.machine.offsets.with_joint_offsets`): the
            kinematics are not known to the last digit.
``feed``    every programmed feed times ``FEED_FACTOR`` = 1.5 (G93 block times divided by it;
            rapids and dwells kept): a second feed, as a feed override gives.
==========  ==================================================================================

Each case c is normalised by the empiric gains' run of the same case, exactly as the nominal
criterion: J_c(K) = mean_{j in A} stat_j^c(K) / stat_j^c(K_emp), so J_c(K_emp) = 1 for every c.
``stat`` is the criterion's (sum or max), except in ``delay``, which always uses the sum: there the
fault itself is the largest error of every run, so the max would read 1 for any gain. The robust
criterion is the worst case::

    J_robust(K) = max(J_nominal(K), J_delay(K), J_clock(K), J_offsets(K), J_feed(K))

and a candidate whose run is refused in any case (divergence guard, joint limit, or gains outside
0 < K t_IPO < 2 at the perturbed clock) scores the penalty. A case in which the empiric gains
themselves are refused (e.g. the faster feed reaches a joint speed limit) is left out, and the
table says so. The active axes A are the nominal criterion's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from redundpost import native
from redundpost.errors import SolverError
from redundpost.machine.model import Machine
from redundpost.machine.offsets import with_joint_offsets
from redundpost.path.sampler import SampleChunk
from redundpost.pipeline import InputOptions, sample_file_all
from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import ClikSettings, within_stability_bound

FAULT_M = 1e-4  # m: the delay case's initial step error on x, y, z (0.1 mm)
FAULT_RAD = 1e-4  # rad: the same on phi, theta, psi (0.0057 deg)
CLOCK_FACTOR = 1.05  # the clock case's t_IPO / nominal t_IPO
OFFSET_DEG = 0.03  # deg: the offsets case's joint zero shift per revolute axis
FEED_FACTOR = 1.5  # the feed case's feed override


@dataclass(frozen=True)
class ErrorStats:
    """Per-axis error statistics of one CLIK run (SI: m, then rad)."""

    sum: np.ndarray  # (6,) S_j = sum_i |e_ij|
    max: np.ndarray  # (6,) M_j = max_i |e_ij|

    def get(self, statistic: str) -> np.ndarray:
        return self.sum if statistic == "sum" else self.max


_error_stats = native.function("rp_error_stats", None, native.F64, native.INT, native.F64, native.F64)
"""_error_stats(e, n, sum, max): S_j and M_j of e (n, 6) into sum and max (redundpost/native/errorstats.c)."""


def error_stats(e: np.ndarray) -> ErrorStats:
    """S_j and M_j of a pose-error array e (n, 6): one compiled pass, the values of
    ``np.abs(e).sum(axis=0)`` and ``.max(axis=0)`` bit for bit (numpy adds along axis 0 in sample
    order; tests compare), in a tenth of their time (they were 7 % of a tune evaluation)."""
    e = np.ascontiguousarray(e, dtype=float)
    if e.ndim != 2 or e.shape[1] != 6 or not len(e):
        a = np.abs(e)
        return ErrorStats(a.sum(axis=0), a.max(axis=0))
    S, M = np.empty(6), np.empty(6)
    _error_stats(e, len(e), S, M)
    return ErrorStats(S, M)


Outcome = tuple[ErrorStats | None, str | None, tuple[int, float, str] | None]
"""One case's result: statistics (None if refused), the located message, (line, t in s, message)."""


@dataclass(frozen=True)
class Scenario:
    """One case a candidate runs on (the nominal case changes nothing)."""

    name: str
    delay: int = 0  # IPO cycles of measurement delay in the error feedback
    fault: bool = False  # start with the step error (FAULT_M, FAULT_RAD) on every axis
    clock: float = 1.0  # t_IPO factor
    offset_deg: float = 0.0  # joint zero shift of every revolute axis, alternating sign
    feed: float = 1.0  # feed override factor

    @property
    def statistic(self) -> str | None:
        """The statistic this case always uses (None: the criterion's)."""
        return "sum" if self.fault else None


NOMINAL = Scenario("nominal")
PERTURBED: tuple[Scenario, ...] = (
    Scenario("delay", delay=1, fault=True),
    Scenario("clock", clock=CLOCK_FACTOR),
    Scenario("offsets", offset_deg=OFFSET_DEG),
    Scenario("feed", feed=FEED_FACTOR),
)


def describe(s: Scenario) -> str:
    """One phrase for the table's notes."""
    if s is NOMINAL or s == NOMINAL:
        return "nominal: the exact model and clock"
    parts = []
    if s.delay:
        parts.append(f"{s.delay} IPO cycle{'s' if s.delay > 1 else ''} of feedback delay")
    if s.fault:
        parts.append(f"a {FAULT_M * 1e3:g} mm / {math.degrees(FAULT_RAD):.2g} deg step error at the start")
    if s.clock != 1.0:
        parts.append(f"t_IPO x {s.clock:g}")
    if s.offset_deg:
        parts.append(f"joint zeros +-{s.offset_deg:g} deg")
    if s.feed != 1.0:
        parts.append(f"feed x {s.feed:g}")
    return f"{s.name}: " + ", ".join(parts)


def joint_offsets(machine: Machine, offset_deg: float) -> np.ndarray:
    """+-offset_deg (rad) on the revolute axes in output order, alternating from +; 0 on the others."""
    out = np.zeros(len(machine.axes))
    sign = 1.0
    for i, axis in enumerate(machine.axes):
        if axis.kind == "revolute":
            out[i] = sign * math.radians(offset_deg)
            sign = -sign
    return out


@dataclass
class Case:
    """A scenario prepared for one program: its machine, sampled path and base settings.

    The start posture (:meth:`ClikSolver.start`: Newton steps from the home posture onto the first
    pose, the null-space terms settled) depends on the machine, the first pose and the settings'
    null-space terms, not on the gains K; it was half of a tune evaluation with the C loop. So the case solves it once and starts every later run from it:
    ``start(..., q_seed=q0, max_iter=0)`` takes q0 as it is (no Newton step; the turn wrap and the
    range shift leave a posture they made alone), the same state a full start gives, bit for bit
    (tests/unit/solver/test_robust.py compares every case's statistics with runs of fresh solvers)."""

    scenario: Scenario
    machine: Machine
    chunk: SampleChunk
    base: ClikSettings
    start_q: np.ndarray | None = field(default=None, repr=False, compare=False)  # the solved start posture

    def _start(self, solver: ClikSolver) -> None:
        """Put a fresh solver at the start posture: solved the first time, taken as it is after."""
        c = self.chunk
        if self.start_q is None:
            self.start_q = solver.start(c.p[0], c.R[0], int(c.line[0])).copy()
        else:
            solver.start(c.p[0], c.R[0], int(c.line[0]), q_seed=self.start_q, max_iter=0)

    def run(self, gains: np.ndarray, file: str) -> ErrorStats:
        """Statistics of one CLIK run with these gains (SolverError if refused)."""
        gains = np.asarray(gains, dtype=float)
        if not within_stability_bound(gains, self.base.ipo_s):  # possible at the perturbed clock only
            raise SolverError(f"{self.scenario.name}: gains outside the stability bound 0 < K t_IPO < 2 at "
                              f"t_IPO = {self.base.ipo_s:g} s", line=int(self.chunk.line[0]), t=0.0, file=file)
        settings = replace(self.base, gains=gains)
        solver = ClikSolver(self.machine, settings, file)
        c = self.chunk
        if self.scenario.fault or c.q is None or not np.isfinite(c.q[0, 0]):  # the run would solve the
            self._start(solver)  # start itself (not at a joint-move start: the run starts there)
        if self.scenario.fault:
            Jt, _ = solver._task(solver.q, solver.prev_row)
            step = np.array([FAULT_M] * 3 + [FAULT_RAD] * 3)
            solver.disturb(-np.linalg.pinv(Jt) @ step)  # e = x_des - FK: moving FK by -step gives +step
        return error_stats(solver.run(self.chunk).e)


def prepare(scenario: Scenario, path: str | Path, machine: Machine, base: ClikSettings,
            max_samples: int | None, nominal: SampleChunk | None = None,
            opts: InputOptions | None = None, *, law=None) -> Case:
    """Build the case: perturbed machine, path sampled at the case's clock and feed (the program
    read as ``opts`` says, by the time law ``law``: None the machine file's), settings. ``nominal``: the nominal samples, reused where they fit."""
    m = machine
    if scenario.offset_deg:
        m = with_joint_offsets(machine, joint_offsets(machine, scenario.offset_deg))
    ipo = base.ipo_s * scenario.clock
    if nominal is not None and scenario.clock == 1.0 and scenario.feed == 1.0:
        chunk = nominal  # the path does not depend on the model: the nominal samples
    else:
        chunk = sample_file_all(path, m, ipo, max_samples=max_samples, opts=opts, feed_scale=scenario.feed, law=law)
    return Case(scenario, m, chunk, replace(base, ipo_s=ipo, feedback_delay=scenario.delay))


def run_cases(cases: list[Case], gains: np.ndarray, file: str, stop_early: bool = True) -> list[Outcome]:
    """Every case with these gains, in order.

    With ``stop_early`` the cases after a refused one are not run (the candidate is penalised
    anyway) and report ``(None, "not run", None)``; the tuner's reference rows run them all."""
    out: list[Outcome] = []
    for case in cases:
        if stop_early and out and out[-1][0] is None:
            out.append((None, "not run", None))
            continue
        try:
            out.append((case.run(gains, file), None, None))
        except SolverError as err:
            out.append((None, str(err), (err.line, err.t, err.message)))
    return out
