"""``redundpost tune`` throughput: wing-length evaluations per second with ``-j 2``.

    python benchmarks/tune.py [--jobs 2] [--budgets 60 160]

What is counted (:mod:`redundpost.jobs.tune`, :mod:`redundpost.jobs.robustness`): tune's budget
counts *evaluations*, one per gain vector; an evaluation is one CLIK run of the whole sampled
program with ``--no-robust``, and with the robust criterion (the default) one run per case, the
nominal one and four perturbed ones (``delay``, ``clock`` at 1.05 t_IPO, ``offsets``, ``feed`` x
1.5: the last two sampled anew, so the clock case has 1/1.05 and the feed case about 1/1.5 of the
nominal samples), a candidate refused in one case skipping the cases after it. So this prints
both: evaluations/s as tune counts them, and wing-length CLIK runs/s (the IPO samples of every
run made, from the evaluations' records, over the wing's 24,584), the rate the target
(>= 60 wing-length evaluations/s, set when an evaluation was one run) is about.

The wing (``samples/wing-edge.nc``) is tuned in this process with ``jobs`` local worker
processes (``-j``) at two budgets (seed 0, every other option tune's default), robust and plain.
The machine is shared, so the wall time says more about the others' load than about tune; the
figure is therefore taken from CPU time: the worker processes' CPU time (``RUSAGE_CHILDREN``: the
pool's workers are joined when tune returns) between the two budgets, per search evaluation,
``(cpu_2 - cpu_1) / (evals_2 - evals_1)`` (the pool's start, the reference runs and the final
run, which run in this process, subtracted), and the rate ``jobs`` free cores give is ``jobs``
over that. tune's own wall-clock figure (``search: ... evaluations/s``, the larger budget, pool
start included) is printed beside it, with the load average.

Same-run baseline: the bare Python loop of ``pin.computeFrameJacobian`` + ``oMf`` over the wing's
samples (``benchmarks/clik.py``'s floor, CPU time), timed in this process around the tunes; the
ratio printed is the CPU time of one wing-length CLIK run in tune over that floor's time for the
wing (1.0: the workers do nothing but the floor's work; the rest is the CLIK step beyond the
Jacobian, every run's start solve and limit check, the statistics and the hand-over).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from end_to_end import floor_qs  # noqa: E402  (benchmarks/ is not a package)
from clik import time_floor  # noqa: E402

WING = ROOT / "samples" / "wing-edge.nc"
TARGET = 60.0  # wing-length evaluations (CLIK runs) per second with -j 2


def case_samples(robust: bool) -> dict[str, int]:
    """IPO samples of each case's path by scenario name (nominal first)."""
    from redundpost.jobs.robustness import PERTURBED, prepare
    from redundpost.machine.model import load_machine
    from redundpost.pipeline import sample_file_all
    from redundpost.solver.settings import ClikSettings

    m = load_machine()
    base = ClikSettings.from_machine(m)
    nominal = sample_file_all(WING, m)
    sizes = {"nominal": len(nominal.t)}
    for sc in PERTURBED if robust else ():
        sizes[sc.name] = len(prepare(sc, WING, m, base, None, nominal).chunk.t)
    return sizes


def runs_made(result, sizes: dict[str, int]) -> tuple[int, int]:
    """(evaluations, IPO samples simulated) of the search phase of a TuneResult: its evaluations
    lie between the reference runs and the final run; every case but those a refused case
    skipped ("not run") was simulated."""
    search = result.evaluations[result.runs - result.search_runs - 1: result.runs - 1]
    samples = 0
    for ev in search:
        samples += sizes["nominal"]
        for sc, failure in zip(result.scenarios, ev.case_failures):
            if failure != "not run":
                samples += sizes[sc.name]
    return len(search), samples


def cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main(argv: list[str] | None = None) -> int:
    from redundpost.jobs.tune import tune

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", "-j", type=int, default=2)
    ap.add_argument("--budgets", type=int, nargs=2, default=[60, 160])
    args = ap.parse_args(argv)
    machine, qs = floor_qs()
    wing_n = len(qs)
    floors = [time_floor(machine, qs) / wing_n]
    tune(WING, budget=30, seed=0, jobs=1, robust=False)  # warm-up: kernels loaded in this process
    print(f"wing: {wing_n} IPO samples; -j {args.jobs}; budgets {args.budgets[0]} and {args.budgets[1]}; "
          f"load average {os.getloadavg()[0]:.1f}")
    for robust in (True, False):
        sizes = case_samples(robust)
        points = []
        for budget in args.budgets:
            c0 = cpu_children()
            r = tune(WING, budget=budget, seed=0, jobs=args.jobs, robust=robust)
            evals, samples = runs_made(r, sizes)
            points.append((cpu_children() - c0, evals, samples, r.evals_per_s))
            floors.append(time_floor(machine, qs) / wing_n)
        (c1, e1, s1, _), (c2, e2, s2, own) = points
        cpu_eval = (c2 - c1) / (e2 - e1)  # CPU s per search evaluation
        runs_per_eval = (s2 - s1) / wing_n / (e2 - e1)  # wing-length CLIK runs per evaluation
        cpu_run = cpu_eval / runs_per_eval
        floor = statistics.median(floors)
        eps, wing_runs = args.jobs / cpu_eval, args.jobs / cpu_run
        name = "robust (default)" if robust else "--no-robust"
        print(f"tune {name}: {1e3 * cpu_eval:.1f} ms CPU per evaluation ({runs_per_eval:.2f} wing-length CLIK "
              f"runs; cases: {', '.join(f'{k} {v}' for k, v in sizes.items())} samples): on {args.jobs} free "
              f"cores {eps:.1f} evaluations/s = {wing_runs:.1f} wing-length runs/s; "
              f"ratio to the floor {cpu_run / (floor * wing_n):.2f} ({1e3 * cpu_run:.1f} ms per wing-length run "
              f"against {1e3 * floor * wing_n:.1f} ms); tune's own wall figure {own:.1f} evaluations/s "
              f"(budget {args.budgets[1]}, pool start included, load average {os.getloadavg()[0]:.1f}); "
              f"target >= {TARGET:g} wing-length runs/s: {'met' if wing_runs >= TARGET else 'MISSED'}")
    print(f"floor: {statistics.median(floors) * 1e6:.3f} us/sample (bare computeFrameJacobian loop, CPU, "
          f"median of {len(floors)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
