"""batch and tune on a Dask cluster against the local process pool, in the same process.

    python benchmarks/cluster.py [WORKERS]

WORKERS (default 2) processes each way, timed from the call to its return:

- ``-j WORKERS``: the local pool (forked from this process, which has imported redundpost);
- ``--scheduler local:WORKERS``: a Dask cluster started and stopped by the run (spawned worker
  processes that import redundpost and load its C library: the cold start a user pays
  on ``local:N``);
- ``--scheduler tcp://...`` of a cluster already running (started here, one thread per worker),
  twice: the first run on fresh workers, the second on workers that have imported everything
  (the steady state of a cluster that serves many runs).

Cases: batch of 8 copies of the wing sample (24,584 IPO samples each) and tune of the wing with
budget 60. Prints seconds, the ratio against the local pool, and whether the outputs are
byte-identical. Needs the extra ``redundpost[dask]``.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def main() -> None:
    import logging

    import dask
    import distributed

    from redundpost.jobs.batch import batch
    from redundpost.jobs.convert import ConvertSettings
    from redundpost.jobs.executor import open_executor
    from redundpost.jobs.tune import tune

    workers = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    wing = ROOT / "samples" / "wing-edge.nc"
    settings = ConvertSettings.build()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        (base / "in").mkdir()
        for i in range(8):
            shutil.copy(wing, base / "in" / f"wing{i}.nc")
        # the local runs first: the local pool forks, which is not safe once Dask's threads exist
        t0 = time.perf_counter()
        batch(base / "in", base / "local", settings, jobs=workers)
        t_local = time.perf_counter() - t0
        t0 = time.perf_counter()
        a = tune(wing, budget=60, seed=0, jobs=workers)
        t_tune = time.perf_counter() - t0

        def line(label: str, t: float, same: bool) -> None:
            print(f"batch, 8 x wing ({8 * 24584} IPO samples): -j {workers} {t_local:.2f} s, {label} {t:.2f} s, "
                  f"ratio {t / t_local:.2f}; outputs identical: {same}")

        t0 = time.perf_counter()
        batch(base / "in", base / "cold", settings, scheduler=f"local:{workers}")
        line(f"local:{workers} (cold start)", time.perf_counter() - t0, snapshot(base / "local") == snapshot(base / "cold"))
        with dask.config.set({"distributed.worker.profile.enabled": False}):  # as the README advises
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=logging.ERROR)
        try:
            for k in (1, 2):
                t0 = time.perf_counter()
                batch(base / "in", base / f"run{k}", settings, scheduler=cluster.scheduler_address)
                line(f"running cluster, run {k}", time.perf_counter() - t0,
                     snapshot(base / "local") == snapshot(base / f"run{k}"))
            t0 = time.perf_counter()
            with open_executor(cluster.scheduler_address) as ex:
                b = tune(wing, budget=60, seed=0, executor=ex)
            t = time.perf_counter() - t0
            print(f"tune, wing, budget 60: -j {workers} {t_tune:.2f} s ({a.evals_per_s:.1f} evaluations/s in "
                  f"the search), running cluster {t:.2f} s ({b.evals_per_s:.1f}/s), ratio {t / t_tune:.2f}; "
                  f"same gains: {bool((a.gains == b.gains).all())}")
        finally:
            cluster.close()


if __name__ == "__main__":
    main()
