"""The path distance on multi-turn arcs (G2/G3 with P): the tracker's compiled kernel per pose
against the turn count of the arc.

    python benchmarks/multiturn.py

For helices of 10, 1000, 100,000 and 10,000,000 turns (radius 20 mm, 1 m rise), 2000 poses
0.2 mm off the helix at random parameters are located on it (``PathTracker.locate_on_lines``,
the call convert's emitted check and verify make per batch of written poses). Printed per turn
count: microseconds per pose (CPU time, best of 3) and the ratio against the 10-turn arc in the
same run; flat (near 1) when the cost per pose does not depend on the turn count. The numpy
reference (``tests/oracles/tracker.py``, every turn tried) is timed beside it on the 10- and 1000-turn arcs
(beyond, its (poses, turns) arrays do not fit in memory).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from redundpost.path.tracker import PathTracker
from redundpost.program import Segment
from redundpost.rotations import abc_to_matrix

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the numpy reference
from oracles.tracker import ReferenceTracker  # noqa: E402

RADIUS_M, RISE_M, OFF_M, POSES = 0.02, 1.0, 2e-4, 2000


def _case(turns: int):
    start = (RADIUS_M, 0.0, 0.0, 0.0, math.pi, 0.0)
    end = (RADIUS_M, 0.0, RISE_M, 0.0, math.pi, 0.0)
    segs = [Segment("start", start, start, 1),
            Segment("arc", start, end, 2, center=(0.0, 0.0, 0.0), normal=2, clockwise=False, turns=turns)]
    u = np.sort(np.random.default_rng(1).random(POSES))
    th = u * 2 * math.pi * (turns + 1)
    P = np.column_stack([(RADIUS_M + OFF_M) * np.cos(th), (RADIUS_M + OFF_M) * np.sin(th), u * RISE_M])
    R = np.repeat(abc_to_matrix(0.0, math.pi, 0.0)[None], POSES, axis=0)
    return segs, P, R, np.full(POSES, 2)


def _per_pose_us(turns: int, compiled: bool) -> float:
    segs, P, R, lines = _case(turns)
    best = math.inf
    for _ in range(3):
        tracker = (PathTracker if compiled else ReferenceTracker)(segs)
        t0 = time.process_time()
        loc = tracker.locate_on_lines(P, R, lines, lines)
        best = min(best, time.process_time() - t0)
        assert np.abs(loc.position_m - OFF_M).max() < 1e-9
    return 1e6 * best / POSES


def main() -> None:
    base = _per_pose_us(10, True)
    print(f"{'turns':>12} {'compiled us/pose':>17} {'vs 10 turns':>12} {'numpy reference us/pose':>24}")
    for turns in (10, 1000, 100_000, 10_000_000):
        us = base if turns == 10 else _per_pose_us(turns, True)
        ref = f"{_per_pose_us(turns, False):24.1f}" if turns <= 1000 else f"{'-':>24}"
        print(f"{turns:>12,} {us:17.2f} {us / base:11.2f}x {ref}")


if __name__ == "__main__":
    main()
