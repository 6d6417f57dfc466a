"""The emitted check (convert's FK of the written program against the programmed path) per sample.

    python benchmarks/check.py [program.nc]

Converts the wing sample (``samples/wing-edge.nc``) once untimed (numba's caches load), then
three times, timing in the same process (CPU time, best of 3: the shared machine is noisy):

- ``emitted check``: all calls of convert's ``_EmittedCheck.add`` (poses in path order, FK of
  every written block and midpoint, the tracker's path distance), per IPO sample of the program;
- ``FK``: the compiled batch FK (:mod:`redundpost.solver.chain`) of those same poses, and
  Pinocchio's (``Machine.fk_batch``: ``forwardKinematics`` + ``updateFramePlacement`` per pose)
  on them, with the ratio;
- ``verify``: ``redundpost.quality.verify.verify`` of the written program, per IPO sample.

Target (issue 15): emitted check <= 1 us/sample.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from redundpost.jobs import convert as conv
from redundpost.machine.model import load_machine
from redundpost.quality.verify import verify
from redundpost.solver.chain import compiled_fk

ROOT = Path(__file__).resolve().parents[1]


def main(path: str = str(ROOT / "samples" / "wing-edge.nc")) -> None:
    src = Path(path)
    spent = [0.0]
    poses: list[np.ndarray] = []
    real_add = conv._EmittedCheck.add

    def timed_add(self, values, lines, t):
        t0 = time.process_time()
        real_add(self, values, lines, t)
        spent[0] += time.process_time() - t0
        poses.append(self.m.from_output(np.asarray(values)))

    conv._EmittedCheck.add = timed_add
    best_check = best_verify = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.nc"
        samples = 0
        for k in range(4):
            spent[0] = 0.0
            poses.clear()
            r = conv.convert(src, out, conv.ConvertSettings.build(report=Path(tmp) / "r.json"))
            samples = r.report["samples"]
            if k:
                best_check = min(best_check, spent[0])
        m = load_machine()
        verify(out, src, m)  # warm-up
        for _ in range(3):
            t0 = time.process_time()
            verify(out, src, m)
            best_verify = min(best_verify, time.process_time() - t0)
    conv._EmittedCheck.add = real_add
    Q = np.concatenate(poses)
    fk = compiled_fk(m)
    fk.fk_batch(Q[:2])
    best_fk = best_pin = float("inf")
    for _ in range(3):
        t0 = time.process_time()
        fk.fk_batch(Q)
        best_fk = min(best_fk, time.process_time() - t0)
        t0 = time.process_time()
        m.fk_batch(Q)
        best_pin = min(best_pin, time.process_time() - t0)
    us = best_check / samples * 1e6
    print(f"program            {src.name}: {samples} IPO samples, {len(Q)} written blocks and midpoints")
    print(f"emitted check      {us:.2f} us/sample  (FK + path distance of the written program, CPU, best of 3)")
    print(f"compiled FK        {best_fk / len(Q) * 1e6:.3f} us/pose; Pinocchio fk_batch "
          f"{best_pin / len(Q) * 1e6:.3f} us/pose; ratio {best_fk / best_pin:.2f}")
    print(f"verify             {best_verify / samples * 1e6:.2f} us/sample  (the whole command in process)")
    print(f"target             emitted check <= 1 us/sample: {'met' if us <= 1.0 else 'MISSED'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
