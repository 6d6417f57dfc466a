"""Sampler throughput: samples and blocks per second on a generated long program.

20,000 short G1 blocks (2 mm, feed 0.1 m/s, gentle heading and orientation changes, every 40th
block a sharp corner), sampled at 4 ms, fed to the sampler twice in the same process:

- as the rs274 reader hands plain blocks to it: :class:`~redundpost.program.Moves` runs of 2,048
  blocks (columns), with the comments between them as events;
- the baseline: the same blocks as one :class:`~redundpost.program.Segment` object each (the stream
  readers without runs give).

Both give the same samples (checked here). Prints samples/s, us per block (target <= 2; wall, and
the process's CPU time, which the machine's load moves less) and the ratios; then the S-curve time law on the runs, its rate as a ratio to the trapezoid's
measured in the same process. Run: ``python benchmarks/sample.py [blocks]``.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Iterator

import numpy as np

from redundpost.program import Event, Moves, Segment
from redundpost.machine.model import load_machine
from redundpost.path.sampler import concat_chunks, sample_program
from redundpost.path.timelaw import TimeLaw

RUN = 2048


def program(n: int) -> Iterator[Segment | Event]:
    pose = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    yield Segment("start", pose, pose, line=1)
    heading = 0.0
    for k in range(n):
        heading += math.pi / 2 if k % 40 == 39 else 0.01
        step = (0.002 * math.cos(heading), 0.002 * math.sin(heading), 0.0001 * math.sin(k / 50),
                0.002 * math.sin(k / 30), 0.001 * math.cos(k / 70), 0.0)
        end = tuple(p + d for p, d in zip(pose, step))
        yield Segment("line", pose, end, line=k + 2, feed=0.1)
        if k % 500 == 0:
            yield Event("comment", f"block {k}", k + 2)
        pose = end


def as_runs(items: list[Segment | Event]) -> list[Segment | Event | Moves]:
    """The same stream with each stretch of line segments (up to RUN) as one Moves item."""
    out: list[Segment | Event | Moves] = []
    group: list[Segment] = []

    def flush() -> None:
        if group:
            n = len(group)
            out.append(Moves(np.zeros(n, bool), np.array([s.start for s in group]), np.array([s.end for s in group]),
                             np.array([s.line for s in group]), np.array([s.column for s in group]),
                             np.array([s.feed for s in group], float), np.full(n, np.nan)))
            group.clear()

    for item in items:
        if isinstance(item, Segment) and item.kind == "line":
            group.append(item)
            if len(group) == RUN:
                flush()
        else:
            flush()
            out.append(item)
    flush()
    return out


def timed(items: list, law: TimeLaw) -> tuple[float, int, float]:
    """Best of 3 (the machine is shared): wall time (s), samples, CPU time of the process (s)."""
    best = cpu = math.inf
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        samples = 0
        for chunk in sample_program(items, law):
            samples += len(chunk.t)
        best, cpu = min(best, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return best, samples, cpu


def main(n: int = 20_000) -> None:
    m = load_machine("kr500-rail")
    law = TimeLaw.from_machine(m)
    items = list(program(n))  # generated beforehand: the figure is the sampler's alone
    runs = as_runs(items)
    a, b = concat_chunks(list(sample_program(runs, law))), concat_chunks(list(sample_program(items, law)))
    assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("t", "p", "R", "v", "line")), "not the same samples"
    base, samples, base_cpu = timed(items, law)
    best, samples, cpu = timed(runs, law)
    print(f"baseline (one Segment per block): {n} blocks -> {samples} samples in {base:.3f} s: "
          f"{samples / base:,.0f} samples/s ({n / base:,.0f} blocks/s, {base / n * 1e6:.2f} us/block; "
          f"CPU {base_cpu / n * 1e6:.2f} us/block)")
    print(f"{n} blocks -> {samples} samples in {best:.3f} s (best of 3): {samples / best:,.0f} samples/s "
          f"({n / best:,.0f} blocks/s, {best / n * 1e6:.2f} us/block; ratio to the baseline {base / best:.2f}; "
          f"CPU {cpu / n * 1e6:.2f} us/block, ratio {base_cpu / cpu:.2f})")
    # the S-curve time law on the same blocks, in the same process: its plan is longer
    # (jerk-limited ramps), so the rate per sample and per block are both given against the above
    b2, s2, _ = timed(runs, TimeLaw.from_machine(m, s_curve=True))
    print(f"S-curve (path jerk {m.defaults.path.path_jerk * 1e3:g} mm/s^3): {s2} samples in {b2:.3f} s: {s2 / b2:,.0f} "
          f"samples/s, {(s2 / b2) / (samples / best):.2f} x the trapezoid's samples/s, "
          f"{best / b2:.2f} x its blocks/s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000)
