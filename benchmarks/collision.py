"""Cost per sample of the collision check beside the CLIK step, both built-in machines.

For each machine a program is sampled once beforehand (kr500-rail: ``samples/wing-edge.nc``, ~24,600
IPO samples; kr10-rail: a zigzag over its table written around its home TCP pose), and a cell of 10
obstacles is placed around the path (boxes under and beside it, posts beside the rail, a sphere
and a cylinder above it: near enough that the bounds do not settle every pair, none touching).
Then, interleaved 5 times in the same process (the machine is shared): one CLIK run over the
samples (``ClikSolver.run``, the compiled whole-chunk loop), and the clearance check of the
solved samples (:class:`redundpost.quality.clearance.ClearanceCheck`, as convert runs it: the
branch and bound over pairs and samples in C, coal for the bounds that are not distances),
without a cell (the machine's self-collision) and with the 10 obstacles. The medians per sample
and their ratio to the CLIK step. Last, once per machine, the CLIK run with the cell's clearance
term on (its per-sample loop: Pinocchio's Jacobian, the clearance gradient, one compiled step per
sample) over the first chunk, per sample and against the plain CLIK step.
Times are CPU time of this process (``time.process_time``).

Run: ``python benchmarks/collision.py``. Goal: the check at most 1x the CLIK step.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from redundpost.machine.cell import load_cell  # noqa: E402
from redundpost.machine.model import load_machine  # noqa: E402
from redundpost.pipeline import sample_file  # noqa: E402
from redundpost.quality.clearance import ClearanceCheck  # noqa: E402
from redundpost.solver.clik import ClikSolver  # noqa: E402
from redundpost.solver.settings import ClikSettings  # noqa: E402

RUNS = 5


def kr10_program(m) -> str:
    """A zigzag of 20 lines over 300 x 200 mm around the home TCP, tool down."""
    x, y, z, a, b, c = (round(v, 3) for v in m.tcp_abc(m.q_home))
    out = ["G90 G94 G17", f"N10 G0 X{x} Y{y} Z{z - 30} A{a} B{b} C{c}"]
    for i in range(20):
        out.append(f"N{20 + 10 * i} G1 X{x + (300 if i % 2 == 0 else 0)} Y{y - 100 + 10 * i} F3000")
    return "\n".join(out + ["M30", ""])


def cell_text(m, scale: float) -> str:
    """10 obstacles around the home TCP (program frame) and beside the rail (world), mm; ``scale``
    the arm's size against the KR 500 (the KR 10's 0.39)."""
    x, y, z = (round(v, 1) for v in m.tcp_abc(m.q_home)[:3])
    s = scale
    items = [
        ("table", "box", f"size = [{3000 * s}, {1500 * s}, 100.0]", [x, y, z - 450 * s], "program"),
        ("fixture_1", "box", f"size = [{300 * s}, {200 * s}, {150 * s}]", [x - 600 * s, y - 500 * s, z - 250 * s], "program"),
        ("fixture_2", "box", f"size = [{300 * s}, {200 * s}, {150 * s}]", [x + 900 * s, y - 500 * s, z - 250 * s], "program"),
        ("clamp_1", "box", f"size = [{100 * s}, {100 * s}, {80 * s}]", [x + 300 * s, y + 400 * s, z - 200 * s], "program"),
        ("clamp_2", "box", f"size = [{100 * s}, {100 * s}, {80 * s}]", [x + 1500 * s, y + 400 * s, z - 200 * s], "program"),
        ("lamp", "sphere", f"radius = {150 * s}", [x + 600 * s, y, z + 1500 * s], "program"),
        ("duct", "cylinder", f"radius = {100 * s}\nlength = {4000 * s}", [x + 1000 * s, y + 300 * s, z + 1800 * s], "program"),
        ("post_1", "cylinder", f"radius = {120 * s}\nlength = {2500 * s}", [-1500 * s, 1400 * s, 1250 * s], "world"),
        ("post_2", "cylinder", f"radius = {120 * s}\nlength = {2500 * s}", [6000 * s, 1400 * s, 1250 * s], "world"),
        ("fence", "box", f"size = [{9000 * s}, 50.0, {2000 * s}]", [4000 * s, 1900 * s, 1000 * s], "world"),
    ]
    text = ["min_clearance_mm = 10.0"]
    for name, shape, dims, (px, py, pz), frame in items:
        text.append(f'[[obstacles]]\nname = "{name}"\nshape = "{shape}"\n{dims}\n'
                    f"pose = [{px:.1f}, {py:.1f}, {pz:.1f}, 0.0, 90.0 , 0.0]\nframe = \"{frame}\""
                    if name == "duct" else
                    f'[[obstacles]]\nname = "{name}"\nshape = "{shape}"\n{dims}\n'
                    f'pose = [{px:.1f}, {py:.1f}, {pz:.1f}, 0.0, 0.0, 0.0]\nframe = "{frame}"')
    return "\n".join(text) + "\n"


def clik(m, chunks) -> tuple[float, list]:
    s = ClikSettings.from_machine(m)
    t0 = time.process_time()
    solver = ClikSolver(m, s)
    sols = [solver.run(c) for c in chunks]
    return time.process_time() - t0, sols


def clik_with_term(m, chunk) -> float:
    """CPU seconds of a CLIK run over one chunk with the machine's settings (with a cell: the
    clearance term on, the per-sample loop)."""
    s = ClikSettings.from_machine(m)
    t0 = time.process_time()
    ClikSolver(m, s).run(chunk)
    return time.process_time() - t0


def check(m, sols) -> tuple[float, dict]:
    t0 = time.process_time()
    c = ClearanceCheck(m)
    for sol in sols:
        c.add(sol.q, sol.samples.t, sol.samples.line)
    return time.process_time() - t0, c.as_dict()


def bench(name: str, program: Path, scale: float, tmp: Path) -> None:
    m = load_machine(name)
    cell_file = tmp / f"{name}.cell.toml"
    cell_file.write_text(cell_text(m, scale))
    with_cell = replace(m, cell=m.cell.replaced_by(load_cell(cell_file)))
    chunks = list(sample_file(program, m))
    n = sum(len(c) for c in chunks)
    _, sols = clik(m, chunks)  # warm-up
    check(m, sols)
    check(with_cell, sols)
    t_clik, t_self, t_cell = [], [], []
    for _ in range(RUNS):
        t, sols = clik(m, chunks)
        t_clik.append(t)
        t_self.append(check(m, sols)[0])
        t, rep = check(with_cell, sols)
        t_cell.append(t)
    us = lambda ts: 1e6 * statistics.median(ts) / n  # noqa: E731
    a, b, c = us(t_clik), us(t_self), us(t_cell)
    print(f"{name:11s} {program.name:15s} {n:7d} samples  CLIK {a:6.2f} us/sample  "
          f"check self {b:6.2f} us ({b / a:4.1f}x)  with 10 obstacles {c:6.2f} us ({c / a:4.1f}x)  "
          f"min {rep['min_mm']} mm {'-'.join(rep['pair'])} line {rep['line']}")
    assert ClikSettings.from_machine(with_cell).clearance_gain > 0
    t_plain, t_term = clik_with_term(m, chunks[0]), clik_with_term(with_cell, chunks[0])
    k = len(chunks[0])
    print(f"{'':11s} CLIK with the clearance term over {k} samples: {1e6 * t_term / k:6.2f} us/sample "
          f"({t_term / t_plain:4.1f}x the CLIK step without it, {1e6 * t_plain / k:.2f} us)")


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        bench("kr500-rail", ROOT / "samples" / "wing-edge.nc", 1.0, tmp)
        kr10 = tmp / "kr10-zigzag.nc"
        kr10.write_text(kr10_program(load_machine("kr10-rail")))
        bench("kr10-rail", kr10, 0.39, tmp)


if __name__ == "__main__":
    main()
