"""Sampler throughput: samples per second on a generated long program.

20,000 short G1 blocks (2 mm, feed 0.1 m/s, gentle heading and orientation changes, every 40th
block a sharp corner), sampled at 4 ms; then the same with the S-curve time law, its rate as a
ratio to the trapezoid's measured in the same process. Run: ``python benchmarks/sample.py [blocks]``.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Iterator

from redundpost.program import Event, Segment
from redundpost.machine.model import load_machine
from redundpost.path.sampler import sample_program
from redundpost.path.timelaw import TimeLaw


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


def _best(items: list, law: TimeLaw) -> tuple[int, float]:
    best, samples = math.inf, 0
    for _ in range(3):  # best of 3: the machine is shared
        t0 = time.perf_counter()
        samples = 0
        for chunk in sample_program(items, law):
            samples += len(chunk.t)
        best = min(best, time.perf_counter() - t0)
    return samples, best


def main(n: int = 20_000) -> None:
    m = load_machine("kr500-rail")
    items = list(program(n))  # generated beforehand: the figure is the sampler's alone
    samples, best = _best(items, TimeLaw.from_machine(m))
    print(f"{n} blocks -> {samples} samples in {best:.3f} s (best of 3): {samples / best:,.0f} samples/s "
          f"({n / best:,.0f} blocks/s)")
    # the S-curve time law (issue 14) on the same blocks, in the same process: its plan is longer
    # (jerk-limited ramps), so the rate per sample and per block are both given against the above
    s2, b2 = _best(items, TimeLaw.from_machine(m.with_time_law(True)))
    print(f"S-curve (path jerk {m.path_jerk * 1e3:g} mm/s^3): {s2} samples in {b2:.3f} s: {s2 / b2:,.0f} "
          f"samples/s, {(s2 / b2) / (samples / best):.2f} x the trapezoid's samples/s, "
          f"{best / b2:.2f} x its blocks/s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000)
