"""Cost of the per-line status table (``--status``) per IPO sample, against the CLIK loop.

The wing-edge sample is sampled and solved once; then, best of 3 in the same process (the machine
is shared): the CLIK loop over the samples, and the status table fed the solved joint values
(the singularity measures from the packed chain's joint placements, all of a chunk's samples at
once, then the per-line rows). Prints both in us/sample and their ratio: what ``--status`` adds to
a conversion; and the singularity measures alone, from the packed chain against Pinocchio's
``computeJointJacobians`` per sample (the path of a model outside the packed chain), in us/sample
and their ratio.

Run: ``python benchmarks/status.py [program.nc]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from redundpost.machine.model import load_machine
from redundpost.pipeline import sample_file
from redundpost.quality.status import ArmGeometry, StatusTable
from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import ClikSettings

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    src = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "samples" / "wing-edge.nc")
    m = load_machine("kr500-rail")
    s = ClikSettings.from_machine(m)
    chunks = list(sample_file(src, m))
    n = sum(len(c) for c in chunks)
    solver = ClikSolver(m, s)
    solved = [solver.run(c) for c in chunks]  # warm-up and the joint values
    clik, table = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        solver = ClikSolver(m, s)
        for c in chunks:
            solver.run(c)
        clik.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        status = StatusTable(m)
        for sol in solved:
            status.feed(sol.q, sol.samples.t, sol.samples.line)
        status.finish()
        table.append(time.perf_counter() - t0)
    a, b = min(clik) / n * 1e6, min(table) / n * 1e6
    print(f"{Path(src).name}: {n} samples; CLIK {a:.2f} us/sample, status table {b:.2f} us/sample; "
          f"ratio status / CLIK {b / a:.2f}")
    geo = ArmGeometry(m)
    batch, per_sample = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        for sol in solved:
            geo.measures(sol.q)
        batch.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for sol in solved:
            geo._measures(*geo._pinocchio(sol.q))
        per_sample.append(time.perf_counter() - t0)
    c, d = min(batch) / n * 1e6, min(per_sample) / n * 1e6
    print(f"singularity measures: packed chain {c:.2f} us/sample, Pinocchio per sample {d:.2f} us/sample; "
          f"ratio chain / Pinocchio {c / d:.2f}")


if __name__ == "__main__":
    main()
