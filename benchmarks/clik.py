"""CLIK loop throughput on the built-in machine, against a bare Pinocchio floor.

The wing-edge sample (``samples/wing-edge.nc``, ~24,600 IPO samples at 4 ms) is sampled once
beforehand (the figure is the solver's alone). The solver runs once untimed as a warm-up (Pinocchio's
first-call costs; the kernels are C, built at install time: nothing is compiled at run time); then
5 runs interleaved with the floor's (the machine is shared): the median and the best of them, and
the ratio of the medians. The floor, in the same process and for the same number of samples, is a bare
Python loop calling ``pin.computeFrameJacobian`` (which runs forward kinematics too) and reading
``data.oMf[fid]``, the least work any Jacobian-based step has to do per sample.

The per-sample reference loop (``ClikSolver(reference=True)``: Pinocchio's FK and Jacobian, then
one compiled step per sample; the tests' oracle) is timed beside the compiled whole-chunk loop.
Times are CPU time of this process (``time.process_time``): on the shared 2-core machine wall time
is mostly waiting for a core.

Run: ``python benchmarks/clik.py [program.nc]``. Targets: <= 1.2 us/sample, ratio <= 1.0.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import ClikSettings
from redundpost.machine.model import load_machine
from redundpost.pipeline import sample_file

ROOT = Path(__file__).resolve().parents[1]


def time_clik(chunks: list, machine, settings: ClikSettings, reference: bool = False) -> float:
    """CPU seconds for one CLIK run over all chunks (a fresh solver: the start solve is included)."""
    t0 = time.process_time()
    solver = ClikSolver(machine, settings, reference=reference)
    for c in chunks:
        solver.run(c)
    return time.process_time() - t0


def time_floor(machine, qs: np.ndarray) -> float:
    """Seconds for computeFrameJacobian + reading oMf[fid] at each of the given configurations."""
    model, data, fid = machine.model, machine.model.createData(), machine.tcp_fid
    cfj, world, oMf = pin.computeFrameJacobian, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, data.oMf
    t0 = time.process_time()
    for q in qs:
        cfj(model, data, q, fid, world)
        _ = oMf[fid].homogeneous  # the loop reads the pose like the CLIK loop does
    return time.process_time() - t0


def main(path: str = str(ROOT / "samples" / "wing-edge.nc")) -> None:
    machine = load_machine()
    chunks = list(sample_file(path, machine))
    n = sum(len(c) for c in chunks)
    settings = ClikSettings.from_machine(machine)
    solver = ClikSolver(machine, settings)  # warm-up (Pinocchio's first calls), untimed
    qs = np.concatenate([solver.run(c).q for c in chunks])
    cliks, floors = [], []
    for _ in range(5):  # interleaved: a load change hits both
        cliks.append(time_clik(chunks, machine, settings))
        floors.append(time_floor(machine, qs))
    clik, floor = float(np.median(cliks)), float(np.median(floors))
    ClikSolver(machine, settings, reference=True).run(chunks[0])
    ref = min(time_clik(chunks, machine, settings, reference=True) for _ in range(2))
    us, us_floor = clik / n * 1e6, floor / n * 1e6
    print(f"program            {Path(path).name}: {n} IPO samples")
    print(f"CLIK loop          {us:.2f} us/sample  ({n / clik:,.0f} samples/s, median of 5, warm, CPU; "
          f"best {min(cliks) / n * 1e6:.2f})")
    print(f"Pinocchio floor    {us_floor:.2f} us/sample  (computeFrameJacobian + oMf, same samples; median of 5, "
          f"best {min(floors) / n * 1e6:.2f})")
    print(f"ratio              {clik / floor:.2f}  (medians; of the runs side by side: "
          f"{min(c / f for c, f in zip(cliks, floors)):.2f} .. {max(c / f for c, f in zip(cliks, floors)):.2f})")
    print(f"reference loop     {ref / n * 1e6:.2f} us/sample  (Pinocchio + one compiled step per sample; "
          f"compiled / reference {clik / ref:.2f})")
    print(f"targets            <= 1.2 us/sample: {'met' if us <= 1.2 else 'MISSED'}; "
          f"ratio <= 1.0: {'met' if clik / floor <= 1.0 else 'MISSED'}")
    free = ClikSettings.from_machine(machine, orientation_error="axis")
    ClikSolver(machine, free).run(chunks[0])  # warm-up of the axis form
    clik5 = float(np.median([time_clik(chunks, machine, free) for _ in range(5)]))
    print(f"5-D step (free spin) {clik5 / n * 1e6:.2f} us/sample beside the 6-D {us:.2f} "
          f"(ratio {clik5 / clik:.2f}; the 5-D run also turns each chunk's desired R to the solved spin)")


if __name__ == "__main__":
    main(*sys.argv[1:])
