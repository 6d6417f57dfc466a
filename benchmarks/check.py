"""The emitted check (convert's FK of the written program against the programmed path) per sample.

    python benchmarks/check.py [program.nc]

Converts the wing sample (``samples/wing-edge.nc``) once untimed (the Lark parsers and the library load), then
three times, timing in the same process (CPU time, best of 3: the shared machine is noisy):

- ``emitted check``: all calls of convert's ``_EmittedCheck.add`` (poses in path order, FK of
  every written block and midpoint, the tracker's path distance), per IPO sample of the program;
- ``FK``: the compiled batch FK (:mod:`redundpost.machine.chain`) of those same poses, and
  Pinocchio's (``Machine.fk_batch``: ``forwardKinematics`` + ``updateFramePlacement`` per pose)
  on them, with the ratio;
- ``path distance``: the tracker's compiled kernel on those poses against its numpy reference
  (``tests/oracles/tracker.py``'s ``ReferenceTracker``) in the same run, with the ratio;
- ``verify``: ``redundpost.quality.verify.verify`` of the written program, per IPO sample, beside
  the same verify reading the program line by line (the dialect's per-line reader, as before the
  compiled one) in the same run, with the ratio, and beside Pinocchio's FK of the poses verify
  measures (blocks and midpoints).

- ``--chord-tol``: the chord decimation (``ChordSelector.keep``: the greedy search with the FK
  of every sample a candidate block spans) in a convert of the same program with
  ``--chord-tol 0.005`` (the linuxcnc and krl dialects' default: half the 0.01 mm path
  tolerance), per IPO sample.

Targets: emitted check, ``--chord-tol`` and verify <= 1 us/sample.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from redundpost.dialects import density
from redundpost.dialects.base import Dialect
from redundpost.dialects.rs274_named import Rs274Named
from redundpost.jobs import convert as conv
from redundpost.machine.model import load_machine
from redundpost.path import tracker as tracker_module
from redundpost.quality.verify import verify
from redundpost.machine.chain import compiled_fk

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the numpy reference of the tracker's kernel
from oracles.tracker import ReferenceTracker  # noqa: E402


def main(path: str = str(ROOT / "samples" / "wing-edge.nc")) -> None:
    src = Path(path)
    spent = [0.0]
    poses: list[np.ndarray] = []
    real_add = conv._EmittedCheck.add

    def timed_add(self, values, lines, t, *rest):
        t0 = time.process_time()
        real_add(self, values, lines, t, *rest)
        spent[0] += time.process_time() - t0
        poses.append(self.m.from_output(np.asarray(values)))

    located: list[tuple] = []  # every call of the tracker: poses and lines, for the path distance figure
    real_dev = tracker_module.PathTracker.deviation_on_lines

    def recorded_dev(self, p, R, lo, hi):
        located.append((p, R, lo, hi))
        return real_dev(self, p, R, lo, hi)

    conv._EmittedCheck.add = timed_add
    best_check = best_verify = best_lines = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.nc"
        samples = 0
        for k in range(4):
            spent[0] = 0.0
            poses.clear()
            located.clear()
            tracker_module.PathTracker.deviation_on_lines = recorded_dev
            r = conv.convert(src, out, conv.ConvertSettings.build(report=Path(tmp) / "r.json"))
            tracker_module.PathTracker.deviation_on_lines = real_dev
            samples = r.report["samples"]
            if k:
                best_check = min(best_check, spent[0])
        m = load_machine()
        verify(out, src, m)  # warm-up
        for _ in range(3):
            t0 = time.process_time()
            verify(out, src, m)
            best_verify = min(best_verify, time.process_time() - t0)
        # the same verify with the per-line reader (what verify read with before the compiled one)
        Rs274Named.read_runs = Dialect.read_runs  # type: ignore[method-assign]
        for _ in range(2):
            t0 = time.process_time()
            verify(out, src, m)
            best_lines = min(best_lines, time.process_time() - t0)
        del Rs274Named.read_runs
        blocks = sum(1 for line in out.read_text().splitlines() if line.startswith("N"))
    conv._EmittedCheck.add = real_add
    best_chord = _chord_time(src)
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
    best_c = best_np = float("inf")
    n_located = sum(len(c[0]) for c in located)
    items = list(_source_items(src, m))  # read once: the figure is the tracker's own work
    for compiled in (True, False, True, False, True):
        t = (tracker_module.PathTracker if compiled else ReferenceTracker)(items, axis_only=False)
        t0 = time.process_time()
        for p, R, lo, hi in located:
            t.deviation_on_lines(p, R, lo, hi)
        spent_t = time.process_time() - t0
        if compiled:
            best_c = min(best_c, spent_t)
        else:
            best_np = min(best_np, spent_t)
    us = best_check / samples * 1e6
    v_us = best_verify / samples * 1e6
    pin_pose = best_pin / len(Q)
    verify_poses = 2 * blocks - 1
    print(f"program            {src.name}: {samples} IPO samples, {len(Q)} written blocks")
    print(f"emitted check      {us:.2f} us/sample  (FK + path distance of the written program, CPU, best of 3)")
    print(f"compiled FK        {best_fk / len(Q) * 1e6:.3f} us/pose; Pinocchio fk_batch "
          f"{pin_pose * 1e6:.3f} us/pose; ratio {best_fk / best_pin:.2f}")
    print(f"path distance      {best_c / n_located * 1e6:.3f} us/pose compiled; numpy reference "
          f"{best_np / n_located * 1e6:.3f} us/pose; ratio {best_c / best_np:.2f}  ({n_located} poses)")
    print(f"verify             {v_us:.2f} us/sample  (the whole command in process); per-line reader "
          f"{best_lines / samples * 1e6:.2f} us/sample, ratio {best_verify / best_lines:.2f}; "
          f"{best_verify / (verify_poses * pin_pose):.2f} x Pinocchio's FK of its {verify_poses} poses")
    c_us = best_chord / samples * 1e6
    print(f"--chord-tol        {c_us:.2f} us/sample  (the chord decimation at 0.005 mm, CPU, best of 5)")
    print(f"target             emitted check <= 1 us/sample: {'met' if us <= 1.0 else 'MISSED'}; "
          f"--chord-tol <= 1 us/sample: {'met' if c_us <= 1.0 else 'MISSED'}; "
          f"verify <= 1 us/sample: {'met' if v_us <= 1.0 else 'MISSED'}")


def _chord_time(src: Path) -> float:
    """CPU seconds (best of 5 after one untimed run) of ChordSelector.keep over a convert of
    ``src`` with --chord-tol 0.005."""
    spent = [0.0]
    real = density.ChordSelector.keep

    def timed(self, sol, last_chunk):
        t0 = time.process_time()
        mask = real(self, sol, last_chunk)
        spent[0] += time.process_time() - t0
        return mask

    density.ChordSelector.keep = timed
    best = float("inf")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(6):  # best of 5: a convert's garbage collections land in some of them
                spent[0] = 0.0
                conv.convert(src, Path(tmp) / "chord.nc",
                             conv.ConvertSettings.build(report=Path(tmp) / "chord.json", chord_tol_mm=0.005))
                if k:
                    best = min(best, spent[0])
    finally:
        density.ChordSelector.keep = real
    return best


def _source_items(src: Path, m):
    from redundpost.path.joint_path import expand_joint_moves
    from redundpost.pipeline import read_program

    prismatic = np.array([a.kind == "prismatic" for a in sorted(m.axes, key=lambda a: a.q_index)])
    return expand_joint_moves(read_program(src, None, m, None, runs=True), compiled_fk(m).fk_batch, prismatic)


if __name__ == "__main__":
    main(*sys.argv[1:])
