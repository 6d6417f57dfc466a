"""Writer throughput: microseconds per written block, for every output dialect.

    python benchmarks/emit.py [BLOCKS]

The joint values (a smooth sweep through the built-in machine's joint ranges, SI units) and the
block durations (4 ms) are generated beforehand; the figure is the writer's alone: its
``blocks()`` calls over chunks of 4,096 blocks (as convert hands them on) and ``finish()``, into
in-memory text streams, CPU time of this process (``time.process_time``, as benchmarks/clik.py: on the
shared 2-core machine wall time follows the other users' load), best of 5; the wall time of the
same runs in brackets. Target: <= 0.6 us/block.

Baseline in the same process: the rs274-named motion lines of the same blocks written one by one
with ``str.format`` and ``feed_word``, as the writers did before the compiled block writer
(redundpost/dialects/lines.py), and each writer's ratio to it.
"""

from __future__ import annotations

import io
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from redundpost import __version__, dialects
from redundpost.dialects.base import DECIMALS, ProgramInfo, SiblingFiles, feed_word, round_written
from redundpost.machine.model import load_machine

CHUNK = 4096


class _Memory(SiblingFiles):
    """Sibling files (krl's motion modules) as in-memory streams."""

    def __init__(self) -> None:
        self.target = Path("bench.src")

    def open(self, name: str) -> io.StringIO:
        return io.StringIO()


REPEATS = 5


def _best(run) -> tuple[float, float]:
    """The least CPU and the least wall time (s) of REPEATS calls of ``run``."""
    cpu = wall = math.inf
    for _ in range(REPEATS):
        c0, w0 = time.process_time(), time.perf_counter()
        run()
        cpu, wall = min(cpu, time.process_time() - c0), min(wall, time.perf_counter() - w0)
    return cpu, wall


def main(blocks: int = 100_000) -> dict[str, float]:
    """Print and return us/block per dialect name."""
    # krl's program size limit (a KRC4's memory) raised: the benchmark writes 100,000 blocks in one
    m = load_machine()
    out = m.defaults.output
    out = replace(out, dialect_options={**out.dialect_options,
                                        "krl": {**out.dialect_options.get("krl", {}), "max_program_bytes": 1 << 30}})
    m = replace(m, defaults=replace(m.defaults, output=out))
    lo, hi = m.q_lower, m.q_upper
    s = np.linspace(0.0, 1.0, blocks)[:, None]
    q = lo + (hi - lo) * (0.5 + 0.4 * np.sin(2 * math.pi * s * np.arange(1, len(lo) + 1)))
    dts = np.full(blocks, 0.004)
    # the plan at rest every 1000 blocks (a corner): where krl may end a spline block, as in a real
    # program (one spline block of the whole path would be refused as too large for a module)
    stops = np.arange(blocks) % 1000 == 999
    info = ProgramInfo(version=__version__, source="bench.nc", machine=m.name, ipo_s=0.004,
                       gains=(("K", 50.0),), mode="clik", orientation_error="quaternion",
                       nullspace_gain=0.0, density="every 1 IPO samples")
    result = {}
    axes = " ".join(f"{a.name}={{:.{DECIMALS[a.kind]}f}}" for a in m.axes)
    g1 = f"N{{}} G1 {axes} F{{}}\n"
    decimals = [DECIMALS[a.kind] for a in m.axes]

    def baseline() -> None:
        out = io.StringIO()
        number = 0
        for k in range(0, blocks, CHUNK):
            written = round_written(q[k:k + CHUNK], decimals)
            chunk = []
            for row, dt in zip(written.tolist(), dts[k:k + CHUNK].tolist()):
                number += 10
                chunk.append(g1.format(number, *row, feed_word(60.0 / dt)))
            out.write("".join(chunk))

    cpu, wall = _best(baseline)
    base = cpu / blocks * 1e6
    print(f"baseline str.format, rs274-named lines one by one  {base:.2f} us/block  (wall {wall / blocks * 1e6:.2f})")
    for name in dialects.names():
        def write() -> None:
            writer = dialects.get(name).writer(io.StringIO(), m, info, _Memory())
            for k in range(0, blocks, CHUNK):
                writer.blocks(q[k:k + CHUNK], dts[k:k + CHUNK], stops[k:k + CHUNK])
            writer.finish()

        cpu, wall = _best(write)
        result[name] = cpu / blocks * 1e6
        print(f"emit {name:<12} {result[name]:.2f} us/block  (wall {wall / blocks * 1e6:.2f}; {blocks / cpu:,.0f} "
              f"blocks/s CPU, best of {REPEATS}; {result[name] / base:.2f} x the Python baseline)")
    return result


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
