"""Gain tuning by simulation-based optimisation (the paper's section 3.3 and Table 1).

A metaheuristic (scipy's differential evolution) varies the six CLIK gains
K = diag(K_x, K_y, K_z, K_phi, K_theta, K_psi) in 1/s; the simulator is the CLIK run of the real
program (:class:`redundpost.solver.clik.ClikSolver`, the same code ``convert`` uses) on a path sampled once.

Criterion. For a gain vector K the simulator gives the pose error e_ij (sample i, path axis
j = x y z phi theta psi; m for position, rad for orientation, program axes). Per axis::

    S_j(K) = sum_i |e_ij|        (the paper's "error sum of each path axis over all IPO cycles")
    M_j(K) = max_i |e_ij|        (the alternative, ``criterion="max"``)

Metres and radians cannot be added, so each axis is normalised by its own value under the empiric
gains K_emp = (1, 1, 1, 10, 2, 2) 1/s on the same program and clock, and the ratios are averaged::

    J_sum(K) = mean_{j in A} S_j(K) / S_j(K_emp)        J_max(K) = mean_{j in A} M_j(K) / M_j(K_emp)

so J(K_emp) = 1 exactly and J = 0.5 means "half the empiric error on average over the axes".
A = the active axes: those whose empiric max error exceeds ``ACTIVE_FLOOR`` = 1e-9 (m or rad).
An axis the program does not excite (a straight line leaves the orientation error at ~1e-15 rad,
rounding noise) would otherwise turn noise into a huge ratio; its gain is then not determined by
this program. Such an inactive axis keeps the machine's current gain (clipped into the search box
if the machine's gain lies outside it at this clock): the search varies only the active gains, and
every search vector carries the kept inactive gains (the table still shows the inactive errors).

Search space: u_j = ln K_j with K_j in [K_MIN, kt_max / t_IPO] = [0.05, 0.5 / t_IPO] 1/s by
default (``--kt-max``, KT_MAX: inside the discrete stability region 0 < K_j t_IPO < 2 with the
margin for feedback delay of :mod:`redundpost.solver.stability`; log-scaled: the paper's gains
(1-11 1/s) and dead-beat (1/t_IPO = 250 1/s at 4 ms) are orders of magnitude apart).

Start: DE's latin-hypercube population with its first member replaced by the box's top corner,
K_j = kt_max / t_IPO on every active axis. The criterion is close to separable and falls like
c_j / K_j in each gain (docs/tuning.md), so the better vectors crowd into that corner, which a
spread start reaches only with a large budget (on the wing at K t_IPO <= 0.5 every gain must lie in
the top 3 % of its log range to beat 100 1/s). The corner is a start, not an answer: it is one
evaluated member, DE still searches the box, and the result is the best evaluated vector.
Every vector handed to the simulator is checked against 0 < K_j t_IPO < 2 before it runs and is
recorded in :attr:`TuneResult.evaluations`.

Budget: ``budget`` bounds the number of simulator runs, counted exactly: the reference runs
(empiric, paper, the machine's gains; identical vectors run once) come first, then the search,
then one final run. The optimiser's map function evaluates at most the remaining budget less one
and then stops the search. The final run re-evaluates the best evaluated vector (references
included, earliest on ties) with its inactive gains replaced by the kept ones: a reference row
(empiric, paper) carries other inactive gains, and the inactive gains do enter the simulation
(the CLIK loop is coupled through the Jacobian), so the criterion of the replaced vector is
measured, not assumed. The result is the best of the evaluations that carry the kept inactive
gains (the search vectors, the final run, the machine row if its gains are in the box), earliest
on ties; its printed criterion is that of a run with exactly the gains written by ``--write``.

Reproducibility: DE's random numbers come from ``seed``; with ``updating="deferred"`` DE hands a
whole generation to one ``map`` call, whose evaluations are spread over the executor's workers
(:mod:`redundpost.jobs.executor`: ``jobs`` local processes or a Dask cluster, ``scheduler``) and
recorded in the generation's order, so the result depends neither on ``jobs`` nor on where the
runs happen. The reference runs happen in the calling process; the machine, the sampled path and
the settings travel once to each worker.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution

from redundpost.jobs.robustness import (NOMINAL, PERTURBED, Case, ErrorStats, Outcome, Scenario, describe,
                                        error_stats, prepare, run_cases)
from redundpost.solver import stability
from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import PRESETS, ClikSettings, check_kt_max, within_stability_bound
from redundpost.errors import ClusterError, GcodeError, MachineError, RedundpostError, SolverError, UsageError
from redundpost.files import resolve, temp_beside
from redundpost.jobs.executor import open_executor
from redundpost.jobs.executor_base import Executor, TaskLost
from redundpost.machine.model import Machine, load_machine
from redundpost.machine.tables import GAIN_NAMES
from redundpost.inputs import tool_vector
from redundpost.path.timelaw import TimeLaw
from redundpost.pipeline import InputOptions, sample_file_all
from redundpost.path.postures import NoPosture
from redundpost.path.sampler import SampleChunk

K_MIN = 0.05  # 1/s: lower search bound of every gain
KT_MAX = 0.5  # default upper search bound of K_j * t_IPO (stability needs < 2; the margin: docs/tuning.md)
ACTIVE_FLOOR = 1e-9  # m or rad: axes with a smaller empiric max error are left out of the criterion
MAX_SAMPLES = 5_000_000  # IPO samples: a longer program is refused (the path is held in memory)
PENALTY = 1e6  # criterion of a run the solver refuses (divergence, joint limit): never the best
CRITERIA = ("sum", "max")
AXIS_NAMES = ("x", "y", "z", "phi", "theta", "psi")
AXIS_UNITS = ("mm", "mm", "mm", "deg", "deg", "deg")
AXIS_SCALE = np.array([1000.0, 1000.0, 1000.0, 180.0 / math.pi, 180.0 / math.pi, 180.0 / math.pi])


@dataclass(frozen=True)
class Evaluation:
    """One candidate: the gains (1/s), the nominal run's statistics (None if refused), the
    perturbed runs' (robust criterion only; None where refused) and the criterion."""

    gains: np.ndarray
    stats: ErrorStats | None
    criterion: float
    failure: str | None = None  # the first refused run's message, located (FILE:LINE: t=...: what)
    where: tuple[int, float, str] | None = None  # a refused nominal run: (line, t in s, bare message)
    cases: tuple[ErrorStats | None, ...] = ()  # the perturbed cases, in the tuner's order
    case_failures: tuple[str | None, ...] = ()  # their messages where refused


@dataclass(frozen=True)
class Criterion:
    """J(K) = mean over active axes of (statistic under K) / (statistic under the empiric gains).

    With perturbed cases (the robustness term, :mod:`redundpost.jobs.robustness`) each case is
    normalised by the empiric run of the same case, and the criterion is the worst of the nominal
    and the cases' values."""

    kind: str  # "sum" or "max"
    reference: ErrorStats  # the empiric run
    active: np.ndarray  # (6,) bool
    scenarios: tuple[Scenario, ...] = ()  # the perturbed cases in use
    case_refs: tuple[ErrorStats, ...] = ()  # the empiric run of each

    @classmethod
    def from_reference(cls, kind: str, reference: ErrorStats) -> Criterion:
        active = reference.max > ACTIVE_FLOOR
        if not active.any():
            raise UsageError("the program leaves every path axis at rounding-noise error under the empiric "
                             "gains: there is nothing to tune")
        return cls(kind, reference, active)

    def value(self, stats: ErrorStats) -> float:
        """The nominal (the paper's) criterion (dimensionless; 1.0 for the empiric gains)."""
        return self._ratio(stats, self.reference, self.kind)

    def case_value(self, i: int, stats: ErrorStats) -> float:
        """J of perturbed case i (1.0 for the empiric gains)."""
        return self._ratio(stats, self.case_refs[i], self.scenarios[i].statistic or self.kind)

    def score(self, stats: ErrorStats, cases: Sequence[ErrorStats | None]) -> float:
        """What the tuner minimises: the nominal J, or with cases the worst J (penalty if refused)."""
        values = [self.value(stats)]
        for i, c in enumerate(cases):
            values.append(PENALTY if c is None else self.case_value(i, c))
        return max(values)

    def _ratio(self, stats: ErrorStats, ref: ErrorStats, statistic: str) -> float:
        return float(np.mean(stats.get(statistic)[self.active] / ref.get(statistic)[self.active]))


def simulate(machine: Machine, chunk: SampleChunk, base: ClikSettings, gains: np.ndarray,
             file: str = "<input>") -> ErrorStats:
    """One CLIK run of the whole sampled path with these gains (fresh solver, exact start pose).

    ``file`` is the program's path, named in the solver's error messages."""
    solver = ClikSolver(machine, replace(base, gains=np.asarray(gains, dtype=float)), file)
    return error_stats(solver.run(chunk).e)


@dataclass
class TuneResult:
    """What :func:`tune` found, with every evaluation it made."""

    gains: np.ndarray  # (6,) the best gains, 1/s
    criterion: float  # J of the best gains
    best: Evaluation
    kind: str
    references: dict[str, Evaluation]  # "empiric", "paper", "machine" (as evaluated)
    evaluations: list[Evaluation]  # every simulator run, in order (references first)
    budget: int
    runs: int  # simulator runs made (<= budget)
    search_seconds: float  # wall time of the search phase (pool start included)
    search_runs: int
    ipo_s: float
    bounds: tuple[float, float]  # 1/s, for every gain
    active: np.ndarray
    kept: np.ndarray  # (6,) the gains kept for the inactive axes (the machine's, clipped into the box)
    seed: int
    jobs: int
    machine: Machine
    program: str
    population: int
    skipped: list[str] = field(default_factory=list)  # reference rows unstable at this clock
    kt_max: float = KT_MAX  # the search box's top, K t_IPO
    robust: bool = False  # the robustness term was used
    scenarios: tuple[Scenario, ...] = ()  # the perturbed cases in the criterion
    dropped: list[tuple[Scenario, str]] = field(default_factory=list)  # cases the empiric gains fail: why
    criterion_def: Criterion | None = None  # the criterion the search minimised
    where: str = ""  # where the search ran: "-j N" or "--scheduler ADDRESS (N workers)"

    @property
    def evals_per_s(self) -> float:
        return self.search_runs / self.search_seconds if self.search_seconds > 0 else float("nan")


# --- worker processes ------------------------------------------------------------------------

_Shared = tuple[list[Case], str]  # what every worker receives once: the cases (machines, paths, settings), file


def _worker_run(shared: _Shared, gains: np.ndarray) -> list[Outcome]:
    """One search candidate on a worker (the search stops a candidate at its first refused case)."""
    cases, file = shared
    return run_cases(cases, gains, file, True)


class _BudgetExhausted(Exception):
    """Raised by the map function when the evaluation budget is used up (ends the search)."""


class _Evaluator:
    """Counts, checks, runs (here or on an executor's workers, recorded in order) and records every evaluation.

    An evaluation runs every case (the nominal one first, then the perturbed ones) for one gain
    vector; the budget counts evaluations."""

    def __init__(self, cases: list[Case], budget: int, progress: Callable[[int], None] | None,
                 file: str = "<input>") -> None:
        self.cases, self.budget = cases, budget
        self.base = cases[0].base
        self.limit = budget  # evaluations allowed so far (the search stops one short: the final run)
        self.progress, self.file = progress, file
        self.active = np.ones(6, bool)  # the gains the search varies
        self.kept = np.zeros(6)  # the other gains of every search vector
        self.executor: Executor | None = None  # None: run in this process
        self.criterion: Criterion | None = None
        self.evaluations: list[Evaluation] = []
        self.bounds = (0.0, math.inf)
        self.stop_early = True  # the references run every case (see tune())
        self._shared: _Shared | None = None

    @property
    def shared(self) -> _Shared:
        """What the workers receive once: the same object while the cases stay the same (a new one
        would start a new local pool, or scatter the paths to the cluster again)."""
        if self._shared is None or self._shared[0] is not self.cases:
            self._shared = (self.cases, self.file)
        return self._shared

    @property
    def runs(self) -> int:
        return len(self.evaluations)

    def _check(self, gains: np.ndarray) -> None:
        ipo = self.base.ipo_s
        lo, hi = self.bounds
        ok = (gains.shape == (6,) and within_stability_bound(gains, ipo)
              and np.all(gains >= lo * (1 - 1e-12)) and np.all(gains <= hi * (1 + 1e-12)))
        if not ok:  # a programming error, not a user error: never hand the simulator such a vector
            raise RuntimeError(f"tuner proposed gains outside the search box / stability region: {gains}")

    def evaluation(self, gains: np.ndarray, outcomes: list[Outcome]) -> Evaluation:
        """The record of one candidate from its cases' outcomes (criterion: the score, or the penalty)."""
        (stats, failure, where), rest = outcomes[0], outcomes[1:]
        if failure is None:
            failure = next((f for _, f, _ in rest if f is not None and f != "not run"), None)
        cases = tuple(o[0] for o in rest)
        case_failures = tuple(o[1] for o in rest)
        if stats is None:
            value = PENALTY
        elif self.criterion is None:
            value = math.nan  # the empiric reference, before the criterion exists
        else:
            value = self.criterion.score(stats, cases)
        return Evaluation(gains, stats, value, failure, where, cases, case_failures)

    def run(self, gain_list: Sequence[np.ndarray]) -> list[Evaluation]:
        """Evaluate these gain vectors in order (at most the remaining budget); record them."""
        gain_list = [np.array(g, dtype=float) for g in gain_list][: max(0, self.limit - self.runs)]
        for g in gain_list:
            self._check(g)
        if self.executor is not None:
            results = self._checked(self.executor.map(_worker_run, gain_list, self.shared))
        else:
            results = (run_cases(self.cases, g, self.file, self.stop_early) for g in gain_list)
        out = []
        for g, outcomes in zip(gain_list, results):
            ev = self.evaluation(g, outcomes)
            self.evaluations.append(ev)
            out.append(ev)
            if self.progress is not None:
                self.progress(1)
        return out

    def _checked(self, results: Any) -> Any:
        for r in results:
            if isinstance(r, TaskLost):  # the search cannot skip a run without changing its result
                raise ClusterError(f"a simulator run was lost: {r.message}")
            yield r

    def gains_of(self, u: np.ndarray) -> np.ndarray:
        """The full gain vector of a DE row u = ln K of the active gains (the others kept)."""
        g = self.kept.copy()
        g[self.active] = np.clip(np.exp(u), *self.bounds)  # exp(ln hi) may round above hi
        return g

    def __call__(self, func: Any, xs: Any) -> list[float]:
        """DE's ``workers`` map: xs are rows of u = ln K_active; returns the criteria in order."""
        xs = [np.asarray(x, dtype=float) for x in xs]
        if xs and self.runs >= self.limit:
            raise _BudgetExhausted
        evs = self.run([self.gains_of(x) for x in xs])
        if len(evs) < len(xs):
            raise _BudgetExhausted
        return [ev.criterion for ev in evs]


def _objective(u: np.ndarray) -> float:  # pragma: no cover - evaluation goes through _Evaluator
    raise RuntimeError("the tuner evaluates through its map function only")


def population_size(budget: int, dims: int = 6) -> int:
    """DE population: max(5, dims * k) rows with k = clip(floor(sqrt(budget) / 4), 1, 6).

    ``dims`` = the active axes, the gains the search varies; 5 is scipy's smallest population."""
    return max(5, dims * int(min(6, max(1, math.isqrt(max(budget, 1)) // 4))))


def tune(path: str | Path, machine: str | Path | Machine = "kr500-rail", budget: int = 300, seed: int = 0,
         jobs: int = 1, criterion: str = "sum", ipo_s: float | None = None,
         progress: Callable[[int], None] | None = None, k_min: float = K_MIN, kt_max: float = KT_MAX,
         max_samples: int | None = MAX_SAMPLES, inputs: InputOptions | None = None, robust: bool = True,
         scenarios: Sequence[Scenario] = PERTURBED, executor: Executor | None = None,
         spin_start_deg: float | None = None, free_spin: bool = False, law: TimeLaw | None = None) -> TuneResult:
    """Optimise the six CLIK gains for one program; see the module docstring for the maths.

    A tool-vector program, or any program with ``free_spin`` (``tune --free-spin``, as convert's),
    runs with the spin free (``spin_start_deg``: the start posture's spin about the tool axis, deg;
    only there): the gains are tuned for the 5-D task the conversion will run.

    ``budget``: evaluations in total (references + search + the final one); an evaluation is one
    CLIK run, or with ``robust`` one run per case (nominal + ``scenarios``,
    :mod:`redundpost.jobs.robustness`). ``kt_max``: the top of the search box, K t_IPO (default
    ``KT_MAX``). ``jobs``: local worker processes of the search; or ``executor`` (e.g. a Dask
    cluster from :func:`redundpost.jobs.executor.open_executor`, left open for the caller to
    close) runs the search's evaluations instead. ``ipo_s``: IPO clock in s (default: the
    machine's). ``law``: the path's time law (None: the machine file's, :meth:`TimeLaw.from_machine`;
    sampled at ``ipo_s``). ``progress(n)`` is called after each evaluation. ``max_samples``: a program with
    more IPO samples is refused (UsageError) while it is being sampled, before the path fills the
    memory.
    """
    m = machine if isinstance(machine, Machine) else load_machine(machine)
    if criterion not in CRITERIA:
        raise UsageError(f"--criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if jobs < 1:
        raise UsageError(f"-j/--jobs must be at least 1, got {jobs}")
    ipo = m.ipo_s if ipo_s is None else float(ipo_s)
    if not (math.isfinite(ipo) and ipo > 0):
        raise UsageError(f"--ipo must be a positive number of seconds, got {ipo_s!r}")
    kt_max = check_kt_max(kt_max)
    lo, hi = float(k_min), kt_max / ipo
    if not 0 < lo < hi:
        raise UsageError(f"empty search box: K in [{lo:g}, {hi:g}] 1/s at t_IPO={ipo:g} s")

    refs: dict[str, np.ndarray] = {}
    skipped: list[str] = []
    for name, g in (("empiric", np.array(PRESETS["empiric"])), ("paper", np.array(PRESETS["paper"])),
                    ("machine", m.defaults.solver.gain_array)):
        if within_stability_bound(g, ipo) and np.all(g >= lo) and np.all(g <= hi):
            refs[name] = g
        elif name == "empiric":
            raise UsageError(f"the empiric gains (the criterion's reference) are outside the search box "
                             f"[{lo:g}, {hi:g}] 1/s at t_IPO={ipo:g} s")
        else:
            skipped.append(name)
    unique: list[np.ndarray] = []
    for g in refs.values():
        if not any(np.array_equal(g, u) for u in unique):
            unique.append(g)
    n_pop = population_size(budget)  # six active axes: the largest population the search can need
    minimum = len(unique) + n_pop + 1
    if budget < minimum:
        raise UsageError(f"--budget {budget} is too small: {len(unique)} reference evaluations, a first DE "
                         f"population of {n_pop} and the final evaluation need at least {minimum}")

    # every run sets its own gains; a tool-vector program (APT, RS274 tool vectors) runs with the spin free
    opts = inputs or InputOptions()
    free = free_spin or tool_vector(path, opts.dialect, opts.ijk_tool_vector)
    base = ClikSettings.from_machine(m, ipo_s=ipo, gains=refs["empiric"], orientation_error="axis" if free else None,
                                     spin_start=None if spin_start_deg is None else math.radians(spin_start_deg))
    base.check_spin_start()
    file = str(path)
    try:
        chunk = sample_file_all(path, m, ipo, max_samples=max_samples, opts=inputs, law=law)
    except NoPosture as err:  # the path would depend on the gains: the joint move starts where they put the robot
        raise GcodeError("tune: a joint move (#MCS) after Cartesian motion starts from the posture the CLIK "
                         "reaches there, which depends on the gains, but tune samples the path once for all "
                         "of them; tune the program without it", file, err.line, err.column) from None
    if not len(chunk.t):
        raise UsageError(f"{path}: the program has no motion: nothing to tune on")
    cases = [Case(NOMINAL, m, chunk, base)]
    if robust:
        cases += [prepare(sc, path, m, base, max_samples, chunk, inputs, law=law) for sc in scenarios]
    ev = _Evaluator(cases, budget, progress, file)
    ev.bounds = (lo, hi)
    ev.limit = budget - 1  # the last run is the final re-evaluation
    ev.stop_early = False  # the references run every case: the empiric one normalises each
    ref_evs = ev.run(unique)
    ev.stop_early = True
    emp = ref_evs[0]
    if emp.stats is None:
        line, t, what = emp.where  # type: ignore[misc]
        raise SolverError(f"the empiric gains (the criterion's reference) fail on this program: {what}",
                          line=line, t=t, file=file)
    # the perturbed cases the empiric gains survive; the others are left out (and named in the table)
    keep = [i for i, c in enumerate(emp.cases) if c is not None]
    dropped = [(cases[i + 1].scenario, emp.case_failures[i] or "refused")
               for i, c in enumerate(emp.cases) if c is None]
    if len(keep) < len(emp.cases):
        ev.cases = [cases[0]] + [cases[i + 1] for i in keep]
        ev.evaluations = [replace(e, cases=tuple(e.cases[i] for i in keep),
                                  case_failures=tuple(e.case_failures[i] for i in keep)) for e in ev.evaluations]
    nominal = Criterion.from_reference(criterion, emp.stats)
    crit = replace(nominal, scenarios=tuple(c.scenario for c in ev.cases[1:]),
                   case_refs=tuple(c for c in ev.evaluations[0].cases))  # type: ignore[misc]
    ev.criterion = crit
    ev.evaluations = [replace(e, criterion=crit.score(e.stats, e.cases) if e.stats is not None else PENALTY)
                      for e in ev.evaluations]
    references = {name: next(e for e in ev.evaluations if np.array_equal(e.gains, g)) for name, g in refs.items()}
    ev.active = crit.active.copy()
    ev.kept = np.clip(m.defaults.solver.gain_array, lo, hi)
    dims = int(ev.active.sum())
    n_pop = population_size(budget, dims)  # <= the six-axis population the budget check used
    k = population_size(budget) // 6

    t0 = time.perf_counter()
    runs_before = ev.runs
    own_executor = executor is None and jobs > 1
    where = executor.describe() if executor is not None else f"-j {jobs}"
    try:
        ev.executor = open_executor(None, jobs) if own_executor else executor
        generations = (ev.limit - ev.runs) // n_pop + 2
        differential_evolution(
            _objective, [(math.log(lo), math.log(hi))] * dims, strategy="best1bin", maxiter=generations,
            popsize=k, tol=0.0, atol=0.0, mutation=(0.5, 1.0), recombination=0.7,
            rng=np.random.default_rng(seed), polish=False, init="latinhypercube",
            x0=np.full(dims, math.log(hi)), updating="deferred", workers=ev)
    except _BudgetExhausted:
        pass
    finally:
        if own_executor and ev.executor is not None:
            ev.executor.close()
        ev.executor = None  # the final run happens here
    seconds = time.perf_counter() - t0
    search_runs = ev.runs - runs_before

    # the final run: the best vector so far with the kept inactive gains, measured (see the docstring)
    lead = min(ev.evaluations, key=lambda e: e.criterion)  # min() keeps the earliest on ties
    final = np.where(ev.active, lead.gains, ev.kept)
    ev.limit = budget
    ev.run([final])
    inactive = ~ev.active
    own = [e for e in ev.evaluations if np.array_equal(e.gains[inactive], ev.kept[inactive])]
    best = min(own, key=lambda e: e.criterion)
    return TuneResult(
        gains=best.gains.copy(), criterion=best.criterion, best=best, kind=criterion, references=references,
        evaluations=list(ev.evaluations), budget=budget, runs=ev.runs, search_seconds=seconds,
        search_runs=search_runs, ipo_s=ipo, bounds=(lo, hi), active=crit.active.copy(), kept=ev.kept.copy(),
        seed=seed, jobs=jobs, machine=m, program=file, population=n_pop, skipped=skipped, kt_max=kt_max,
        robust=robust, scenarios=crit.scenarios, dropped=dropped, criterion_def=crit, where=where)


# --- Table 1 ---------------------------------------------------------------------------------


def table(result: TuneResult) -> str:
    """Table-1 style comparison: gains, stability margins, per-axis error sum and max (mm, deg) and
    the criteria (nominal J_sum and J_max; with the robustness term each case's J and the worst)."""
    crit = result.criterion_def or Criterion.from_reference(result.kind, result.references["empiric"].stats)  # type: ignore[arg-type]
    other = Criterion(("max" if result.kind == "sum" else "sum"), crit.reference, crit.active)
    cols: list[tuple[str, Evaluation]] = [(name if name != "machine" else f"machine ({result.machine.name})", e)
                                          for name, e in result.references.items()]
    cols.append(("optimised", result.best))
    width = max(12, *(len(c[0]) + 2 for c in cols))
    lines = ["".ljust(24) + "".join(name.rjust(width) for name, _ in cols)]
    t = result.ipo_s

    def row(label: str, values: list[str]) -> None:
        lines.append(label.ljust(24) + "".join(v.rjust(width) for v in values))

    for j, g in enumerate(GAIN_NAMES):
        row(f"{g} [1/s]", [f"{e.gains[j]:.2f}" for _, e in cols])
    for j, g in enumerate(GAIN_NAMES):
        row(f"{g} t_IPO", [f"{k:.4f}" for k in (stability.kt(e.gains, t)[j] for _, e in cols)])
    for j, g in enumerate(GAIN_NAMES):
        row(f"|1 - {g} t_IPO|", [f"{r:.4f}" for r in (stability.spectral_radius(e.gains, t)[j] for _, e in cols)])
    row("max stable delay [IPO]", [str(int(stability.max_stable_delays(e.gains, t).min())) for _, e in cols])
    for label, attr in (("sum", "sum"), ("max", "max")):
        for j, (a, u) in enumerate(zip(AXIS_NAMES, AXIS_UNITS)):
            mark = "" if result.active[j] else " (n/a)"
            row(f"{label}|e_{a}| [{u}]{mark}",
                ["-" if e.stats is None else f"{getattr(e.stats, attr)[j] * AXIS_SCALE[j]:.4g}" for _, e in cols])
    star = "" if result.robust else " *"
    for c in (crit, other):
        row(f"J_{c.kind}{star if c is crit else ''}",
            ["-" if e.stats is None else f"{c.value(e.stats):.4f}" for _, e in cols])
    if result.robust:
        for i, sc in enumerate(crit.scenarios):
            row(f"J_{sc.name} ({sc.statistic or crit.kind})",
                ["unstable" if e.cases[i] is None else f"{crit.case_value(i, e.cases[i]):.4f}" for _, e in cols])
        row(f"J_robust ({crit.kind}) *",
            ["-" if e.criterion >= PENALTY else f"{e.criterion:.4f}" for _, e in cols])
    lines.append(f"(* criterion optimised; J = mean over axes {', '.join(a for a, on in zip(AXIS_NAMES, result.active) if on)} "
                 f"of the axis's error / its empiric error; t_IPO = {t:g} s, "
                 f"search K in [{result.bounds[0]:g}, {result.bounds[1]:g}] 1/s, i.e. K t_IPO <= {result.kt_max:g})")
    lines.append("(max stable delay: the most IPO cycles of feedback delay the loop e_i = e_{i-1} - K t_IPO "
                 "e_{i-1-d} survives, over all axes: K t_IPO < 2 sin(pi / (2 (2d + 1))))")
    if result.robust:
        lines.append("(J_robust = the worst of J_" + result.kind + " and the perturbed cases' J, each normalised "
                     "by the empiric gains' run of the same case: "
                     + "; ".join(describe(sc) for sc in crit.scenarios) + ")")
    else:
        lines.append("(robustness term off: the paper's plain criterion)")
    for sc, why in result.dropped:
        lines.append(f"({sc.name} case left out: the empiric gains fail there: {why})")
    lines.extend(f"({n})" for n in _kept_notes(result))
    for name in result.skipped:
        lines.append(f"({name} gains left out: outside the search box at this IPO clock)")
    return "\n".join(lines)


def _kept_notes(result: TuneResult) -> list[str]:
    """One sentence on the gains of the inactive axes, if there are any."""
    off = [j for j in range(6) if not result.active[j]]
    if not off:
        return []
    names = ", ".join(GAIN_NAMES[j] for j in off)
    clipped = [GAIN_NAMES[j] for j in off if result.kept[j] != result.machine.defaults.solver.gains[j]]
    text = (f"{names}: the program does not excite {'this axis' if len(off) == 1 else 'these axes'} (n/a), "
            f"so the optimised column keeps the machine's gain")
    if clipped:
        text += f" ({', '.join(clipped)} clipped into the search box)"
    return [text]


def summary(result: TuneResult) -> str:
    """Runs, speed and the outcome, one line each."""
    return "\n".join([
        (f"evaluations: {result.runs} of budget {result.budget} ({result.runs - result.search_runs - 1} "
         f"references, {result.search_runs} search, 1 final; {1 + len(result.scenarios)} CLIK "
         f"run{'s' if result.scenarios else ''} each; DE population {result.population}, "
         f"seed {result.seed}, {result.where or f'-j {result.jobs}'})"),
        f"search: {result.search_seconds:.2f} s, {result.evals_per_s:.1f} evaluations/s",
        "gains = [" + ", ".join(repr(float(g)) for g in result.gains) + f"]  "
        f"J_{'robust_' if result.robust else ''}{result.kind} = {result.criterion!r}",
    ])


# --- writing the tuned machine TOML ----------------------------------------------------------

_HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\-\"']+)\s*\]\]?\s*(#.*)?$")


def _toml_string(text: str) -> str:
    """A TOML basic string (JSON string escapes are valid TOML escapes)."""
    return json.dumps(text, ensure_ascii=False)


def _table_span(lines: list[str], table: str) -> tuple[int, int] | None:
    """[header line, end) of a ``[table]`` in the file's lines, or None."""
    start = None
    for i, line in enumerate(lines):
        h = _HEADER.match(line)
        if h is None:
            continue
        if start is not None:
            return start, i
        if line.strip().startswith("[") and not line.strip().startswith("[[") and h.group(1) == table:
            start = i
    return None if start is None else (start, len(lines))


def _set_key(lines: list[str], table: str, key: str, value: str, comment: str | None) -> list[str]:
    """Replace ``key = ...`` inside ``[table]`` (a value may span lines up to its closing ``]``).

    The key's own trailing comment is replaced by ``comment`` (None keeps it); every other line is
    kept. A missing key goes right under the header; a missing table is appended at the end.
    """
    new = f"{key} = {value}"
    span = _table_span(lines, table)
    if span is None:
        tail = [""] if lines and lines[-1].strip() else []
        return lines + tail + [f"[{table}]", new + (f"   # {comment}" if comment else "")]
    start, end = span
    pat = re.compile(rf"^\s*{re.escape(key)}\s*=")
    for i in range(start + 1, end):
        if not pat.match(lines[i]):
            continue
        j = i
        code = lines[i].split("#", 1)[0]
        if code.split("=", 1)[1].strip().startswith("[") and "]" not in code:
            j = i + 1
            while j < end and "]" not in lines[j].split("#", 1)[0]:
                j += 1
            if j >= end:
                raise MachineError(f"[{table}] {key}: array without its closing ']'", "<toml>")
        old_comment = lines[j].split("#", 1)[1].strip() if "#" in lines[j] else None
        keep = old_comment if comment is None else comment
        return lines[:i] + [new + (f"   # {keep}" if keep else "")] + lines[j + 1:]
    return lines[:start + 1] + [new + (f"   # {comment}" if comment else "")] + lines[start + 1:]


def _same_file(a: Path, b: Path) -> bool:
    """a and b name the same file: equal resolved paths (symlinks followed), or one inode (hard links)."""
    try:
        if a.resolve() == b.resolve():
            return True
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_write_target(out: str | Path, machine: Machine, program: str | Path | None = None) -> Path:
    """Refuse a ``--write`` target that is not a ``.toml`` file name or that names an input.

    The inputs are the G-code program, the machine TOML and the machine's URDF (compared after
    resolving symlinks, and by inode). UsageError (exit 2) otherwise; returns ``out`` as a Path.
    The CLI calls this before tuning, so a bad target costs no simulator run.
    """
    out = Path(out)
    try:
        resolve(out)
    except RedundpostError as err:
        raise UsageError(f"--write {err}") from None
    inputs = [("the program", program), ("the machine TOML", machine.toml_path), ("the machine URDF", machine.urdf_path)]
    for what, src in inputs:
        if src is not None and _same_file(out, Path(src)):
            raise UsageError(f"--write {out}: refusing to overwrite {what} ({src})")
    if out.suffix.lower() != ".toml":
        raise UsageError(f"--write {out}: the target must be a machine TOML file ending in .toml")
    _probe_writable(out)
    return out


def _probe_writable(out: Path) -> None:
    """Write and remove a 64 kB probe beside ``out`` (a read-only or full file system, a missing
    permission is refused now, not after the whole tune); the TOML written later is a few kB."""
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"--write {out}: the folder {folder} does not exist")
    try:
        fd, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".probe", dir=folder)
    except OSError as err:
        raise UsageError(f"--write {out}: cannot write into {folder}: {err.strerror or err}") from None
    try:
        os.write(fd, b"\0" * 65536)
        os.fsync(fd)
    except OSError as err:
        raise UsageError(f"--write {out}: cannot write into {folder}: {err.strerror or err}") from None
    finally:
        os.close(fd)
        os.unlink(name)


def write_toml(machine: Machine, gains: np.ndarray, out: str | Path, ipo_s: float | None = None,
               note: str = "tuned by redundpost tune", program: str | Path | None = None) -> Path:
    """Copy the machine TOML to ``out`` with ``[clik] gains`` replaced (a textual edit).

    The ``urdf`` path becomes absolute (the original is relative to the original TOML), and
    ``[ipo] clock_s`` is set when the gains were tuned at another clock. Floats are written with
    ``repr`` (shortest round-tripping form), so the gains read back bit for bit. The input is never
    touched: the text goes to a temp file next to ``out``, is loaded back and checked, then renamed.
    ``out`` must pass :func:`check_write_target` (``program``: the tuned G-code file, if any).
    """
    src = Path(machine.toml_path)
    out = check_write_target(out, machine, program)
    gains = np.asarray(gains, dtype=float)
    lines = src.read_text(encoding="utf-8").splitlines()
    lines = _set_key(lines, "clik", "gains", "[" + ", ".join(repr(float(g)) for g in gains) + "]",
                     f"{' '.join(GAIN_NAMES)} in 1/s: {note}")
    lines = _set_key(lines, "machine", "urdf", _toml_string(str(Path(machine.urdf_path).resolve())),
                     "absolute path, written by redundpost tune")
    if ipo_s is not None and float(ipo_s) != machine.ipo_s:
        lines = _set_key(lines, "ipo", "clock_s", repr(float(ipo_s)), "s: the clock the gains were tuned at")
    text = "\n".join(lines) + "\n"
    fd, tmp = temp_beside(out)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:  # open (locked, files.temp_beside) until renamed
            fh.write(text)
            fh.flush()
            back = load_machine(tmp)
            got = back.defaults.solver.gain_array
            if not np.array_equal(got, gains):
                raise MachineError(f"written gains read back as {got}, not {gains}", str(out))
            os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out
