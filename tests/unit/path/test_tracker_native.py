"""The compiled path distance (redundpost/native/pathdist.c) against the numpy reference of
redundpost/path/tracker.py, and Moves runs against the Segment objects they stand for.

Both implementations are the tracker's maths written twice (per pose in C, vectorised in numpy,
whose matrix products go through BLAS): the distances and angles agree to rounding (1e-12 m,
rad), the chosen segment and its line exactly. The hand-geometry expectations are in
tests/unit/path/test_path.py (which run the compiled kernel)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from redundpost.machine.model import load_machine
from redundpost.path.tracker import PathTracker
from oracles.tracker import ReferenceTracker
from redundpost.pipeline import read_program
from redundpost.program import Moves, Segment, expand
from redundpost.rotations import abc_to_matrix

ROOT = Path(__file__).resolve().parents[3]
SAMPLES = sorted((ROOT / "samples").glob("*.nc"))


def _random_program(rng: np.random.Generator, n: int) -> list[Segment]:
    """Lines, rapids, arcs (every plane, both senses, helical, multi-turn, spirals), dwells and
    rotation-only blocks, each starting where the one before ended."""
    pose = tuple(rng.uniform(-0.5, 0.5, 3)) + tuple(rng.uniform(-math.pi, math.pi, 3))
    segs = [Segment("start", pose, pose, 1)]
    for line in range(2, n + 2):
        kind = rng.choice(["line", "rapid", "arc", "arc", "dwell", "turn"])
        p = np.array(pose[:3])
        abc = np.array(pose[3:]) + rng.normal(scale=0.2, size=3) * (kind != "dwell")
        if kind == "arc":
            normal = int(rng.integers(0, 3))
            center = p + rng.normal(scale=0.05, size=3)
            center[normal] = p[normal]
            end = center + rng.normal(scale=0.05, size=3)
            end[normal] = p[normal] + rng.normal(scale=0.02)
            seg = Segment("arc", pose, tuple(end) + tuple(abc), line, center=tuple(center), normal=normal,
                          clockwise=bool(rng.integers(0, 2)), turns=int(rng.integers(0, 3)))
        elif kind == "dwell":
            seg = Segment("dwell", pose, pose, line, duration=1.0)
        elif kind == "turn":  # rotation only: the position stays
            seg = Segment("line", pose, tuple(p) + tuple(abc), line)
        else:
            seg = Segment(kind, pose, tuple(p + rng.normal(scale=0.05, size=3)) + tuple(abc), line)
        segs.append(seg)
        pose = seg.end
    return segs


def _poses_near(rng: np.random.Generator, segs: list[Segment], per: int):
    """Poses between each segment's start and end, perturbed, with their lines."""
    P, R, lo, hi = [], [], [], []
    prev = segs[0].line
    for s in segs:
        a, b = np.array(s.start), np.array(s.end)
        for u in np.sort(rng.random(per)):
            x = a + u * (b - a) + rng.normal(scale=2e-3, size=6)
            P.append(x[:3])
            R.append(abc_to_matrix(*x[3:]))
            lo.append(prev)
            hi.append(s.line)
        prev = s.line
    return np.array(P), np.array(R), np.array(lo), np.array(hi)


def _assert_same(a, b) -> None:
    for name in ("position_m", "orientation_rad", "u", "s_m", "to_end_m"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12, err_msg=name)
    for name in ("line", "segment", "point", "repeats"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("axis_only", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_compiled_kernel_equals_the_numpy_reference_on_random_programs(seed: int, axis_only: bool) -> None:
    rng = np.random.default_rng(seed)
    segs = _random_program(rng, 60)
    P, R, lo, hi = _poses_near(rng, segs, 12)
    got = PathTracker(segs, axis_only=axis_only)
    want = ReferenceTracker(segs, axis_only=axis_only)
    for batch in np.array_split(np.arange(len(P)), 3):  # streamed in consecutive batches
        _assert_same(got.locate_on_lines(P[batch], R[batch], lo[batch], hi[batch]),
                     want.locate_on_lines(P[batch], R[batch], lo[batch], hi[batch]))


def test_many_candidates_per_pose() -> None:
    """Poses whose line window spans more segments than the kernel keeps per pose (64)."""
    rng = np.random.default_rng(7)
    segs = _random_program(rng, 150)
    P, R, _, _ = _poses_near(rng, segs, 2)
    lo, hi = np.full(len(P), 1), np.full(len(P), 151)
    _assert_same(PathTracker(segs).locate_on_lines(P, R, lo, hi),
                 ReferenceTracker(segs).locate_on_lines(P, R, lo, hi))


@pytest.mark.parametrize("src", SAMPLES, ids=[p.stem for p in SAMPLES])
def test_compiled_kernel_equals_the_numpy_reference_on_the_samples(src: Path) -> None:
    m = load_machine()
    segs = [s for s in read_program(src, None, m) if isinstance(s, Segment) and s.kind != "joint"]
    P, R, lo, hi = _poses_near(np.random.default_rng(1), segs, 20)
    _assert_same(PathTracker(segs).locate_on_lines(P, R, lo, hi),
                 ReferenceTracker(segs).locate_on_lines(P, R, lo, hi))


def test_moves_runs_give_the_results_of_their_segments() -> None:
    """A Moves run read from its columns is located exactly as the Segment objects it stands for
    (the path length to the pose to rounding: the running sum is added up in other batches)."""
    rng = np.random.default_rng(3)
    n = 300
    ends = np.cumsum(rng.normal(scale=0.01, size=(n + 1, 6)), axis=0)
    run = Moves(rng.random(n) < 0.2, ends[:-1].copy(), ends[1:].copy(), np.arange(3, n + 3, dtype=np.int64),
                np.ones(n, dtype=np.int64), np.full(n, 0.05), np.full(n, np.nan))
    start = Segment("start", tuple(ends[0]), tuple(ends[0]), 2)
    items = [start, run[:100], run[100:]]
    segs = list(expand(items))
    P, R, lo, hi = _poses_near(rng, [s for s in segs if isinstance(s, Segment)], 3)
    a = PathTracker(items).locate_on_lines(P, R, lo, hi)
    b = PathTracker(segs).locate_on_lines(P, R, lo, hi)
    for name in a.__dataclass_fields__:
        if name == "s_m":
            np.testing.assert_allclose(a.s_m, b.s_m, rtol=1e-14, atol=0)
        else:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("seed", range(5))
def test_compiled_progress_check_equals_the_numpy_one(seed: int) -> None:
    """ProgressCheck.feed_rows (native/progress.c, on the tracker's rows) against ProgressCheck.feed
    of the same poses' Location (numpy): the same failing blocks, first line and text, count and
    worst amount, streamed in batches (the state carried over), on random programs with multi-turn
    arcs, rotation-only blocks and dwells; the poses are shuffled within each segment and some
    jump back, so blocks fail both ways (position and rotation)."""
    from redundpost.quality.motion import ProgressCheck

    rng = np.random.default_rng(100 + seed)
    segs = _random_program(rng, 50)
    P, R, lo, hi = _poses_near(rng, segs, 8)
    back = rng.random(len(P)) < 0.1  # some poses moved back to an earlier one's place
    for i in np.flatnonzero(back[5:]) + 5:
        P[i], R[i] = P[i - 4], R[i - 4]
    lines = np.arange(100, 100 + len(P), dtype=np.int64)
    fast, slow = ProgressCheck(1e-5, 1e-5), ProgressCheck(1e-5, 1e-5)
    t_fast, t_slow = PathTracker(segs), PathTracker(segs)
    for batch in np.array_split(np.arange(len(P)), 4):
        _, _, located = t_fast.locate_rows(P[batch], R[batch], lo[batch], hi[batch], slice(None))
        fast.feed_rows(located, lines[batch])
        slow.feed(t_slow.locate_on_lines(P[batch], R[batch], lo[batch], hi[batch]), lines[batch])
    assert slow.finding.count > 0  # the test exercises failures
    assert fast.finding == slow.finding
