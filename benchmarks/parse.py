"""Front-end throughput: parse + interpret a generated 200,000-block CAM-like program.

The program is held in memory as the bytes of its file (reading the file is not timed) and read
twice in the same process:

- the reader as the pipeline uses it (``redundpost.inputs.rs274.reader``, ``runs=True``): plain
  blocks through the compiled scanner into :class:`~redundpost.program.Moves` columns;
- the baseline, the per-line path alone (Lark grammar + modal interpreter, one Segment per
  block), on the first ``BLOCKS / 10`` lines (it is linear);
- ``redundpost check`` (:func:`redundpost.jobs.check.check_file`) on the same program as a file.

Prints both rates (wall time) and their ratio (target >= 400,000 blocks/s), and the reader's rate
in CPU time of this process (on the shared machine wall time follows the other users' load). The compiled kernel is loaded (or
compiled, the first time) before timing. Run: ``python benchmarks/parse.py [BLOCKS]``.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from redundpost.inputs.rs274.interpreter import interpret
from redundpost.jobs.check import check_file
from redundpost.inputs.rs274.parser import parse_lines
from redundpost.inputs.rs274.reader import read_bytes
from redundpost.program import Moves


def program(blocks: int) -> Iterator[str]:
    """A 6-axis program like CAM output: N numbers, G1 X Y Z A B C F on every line (mm, deg)."""
    yield "N1 G21 G90 G17 G94 (generated)"
    yield "N2 G0 X500. Y0. Z800. A0. B90. C0."
    for i in range(3, blocks + 1):
        t = i * 1e-3
        x, y, z = 500.0 + 200.0 * math.cos(t), 200.0 * math.sin(t), 800.0 + 0.01 * i % 50
        a, b, c = 10.0 * math.sin(3 * t), 90.0 - 5.0 * math.cos(t), -180.0 + (i % 3600) / 10.0
        yield f"N{i} G1 X{x:.3f} Y{y:.3f} Z{z:.3f} A{a:.3f} B{b:.3f} C{c:.3f} F{1200 + i % 7}"


def main(blocks: int = 200_000) -> float:
    """Time parse + interpret of ``blocks`` blocks; return and print blocks/s."""
    lines = list(program(blocks))
    data = ("\n".join(lines) + "\n").encode()
    sum(1 for _ in read_bytes(data[:4096], runs=True))  # load the compiled kernel
    best = cpu = math.inf
    for _ in range(3):  # best of 3: the machine is shared
        started, c0 = time.perf_counter(), time.process_time()
        rows = sum(len(item) if isinstance(item, Moves) else 1 for item in read_bytes(data, runs=True))
        best, cpu = min(best, time.perf_counter() - started), min(cpu, time.process_time() - c0)
    rate = blocks / best
    started = time.perf_counter()
    n_seg = sum(1 for _ in read_bytes(data))
    expanded = blocks / (time.perf_counter() - started)
    few = lines[: max(2, blocks // 10)]
    sum(1 for _ in interpret(parse_lines(few[:100])))  # build the Lark parser before timing
    started = time.perf_counter()
    n_base = sum(1 for _ in interpret(parse_lines(few)))
    base = len(few) / (time.perf_counter() - started)
    print(f"baseline (Lark + interpreter per line): {len(few)} blocks, {n_base} segments/events: {base:,.0f} blocks/s")
    print(f"{blocks} blocks, {rows} segments/events in {best:.2f} s (best of 3): {rate:,.0f} blocks/s "
          f"(ratio to the baseline {rate / base:.1f}; CPU time {blocks / cpu:,.0f} blocks/s)")
    print(f"the same expanded to one Segment object per block ({n_seg} items, what readers that do not take "
          f"runs get): {expanded:,.0f} blocks/s (ratio {expanded / base:.1f})")
    with tempfile.TemporaryDirectory() as folder:  # redundpost check on the same program, as a file
        path = Path(folder) / "bench.ngc"
        path.write_bytes(data)
        started = time.perf_counter()
        summary = check_file(path)
        checked = blocks / (time.perf_counter() - started)
    print(f"redundpost check (the same reader, plus length and extents): {summary.blocks} blocks: "
          f"{checked:,.0f} blocks/s (ratio {checked / base:.1f})")
    return rate


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
