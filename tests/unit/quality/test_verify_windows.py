"""verify's per-chunk C passes against the numpy expressions they replace.

``rp_line_windows`` (the tracker's candidate rows), ``rp_plan_bounds`` (the plan samples a block is
compared with) and ``CompiledFK.path_poses`` (blocks and midpoints in path order, from_output and
the FK in one call) must give exactly what the numpy code gives: the same integers, the same bits.
"""

from __future__ import annotations

import numpy as np
import pytest

from redundpost.machine.model import load_machine
from redundpost.path import tracker
from redundpost.quality import motion
from redundpost.quality.motion import plan_bounds
from redundpost.machine.chain import poses_in_path_order
from redundpost.machine.chain import compiled_fk

from oracles import verify as oracle


def test_line_windows_equal_searchsorted() -> None:
    rng = np.random.default_rng(7)
    for trial in range(500):
        n = int(rng.integers(1, 40))
        lines = np.sort(rng.integers(0, 50, n)).astype(np.int64)
        m = int(rng.integers(1, 60))
        lo = rng.integers(-5, 60, m).astype(np.int64)
        hi = lo + rng.integers(0, 10, m)
        if trial % 2:  # mostly increasing, as verify's
            lo.sort()
            hi = lo + rng.integers(0, 10, m)
        first = np.searchsorted(lines, lo, "left")
        last = np.maximum(np.searchsorted(lines, hi, "right"), first + 1)
        first, last = np.minimum(first, n - 1), np.minimum(last, n)
        f, l = np.empty(m, np.int64), np.empty(m, np.int64)
        least = tracker._windows(lines, n, lo, hi, m, f, l)
        assert np.array_equal(f, first) and np.array_equal(l, last) and least == first.min()


def test_plan_bounds_equal_numpy() -> None:
    rng = np.random.default_rng(11)
    for trial in range(500):
        nt = int(rng.integers(1, 80))
        t = np.cumsum(rng.choice([0.0, 0.004, 0.002, 0.01], nt))  # repeats and uneven steps
        k = int(rng.integers(1, 40))
        T = rng.uniform(-0.05, t[-1] + 0.05, k)
        T[: k // 3] = rng.choice(t, k // 3)  # exactly on samples, and midway between two
        T[k // 3: k // 2] = 0.5 * (t[rng.integers(0, nt, k // 2 - k // 3)] + t[-1])
        tau = rng.uniform(0.0, 0.05, k)
        if trial % 2:  # increasing, as verify's block times (the kernel gallops from the last key)
            T.sort()
        c, r = plan_bounds(t, T, tau), oracle.plan_bounds(t, T, tau, motion._WINDOW)
        for a, b in zip(c, r):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("name", ["kr500-rail", "kr10-rail"])
def test_path_poses_equal_the_numpy_steps(name: str) -> None:
    m = load_machine(name)
    fk = compiled_fk(m)
    rng = np.random.default_rng(3)
    for k in (1, 2, 57):
        values = rng.uniform(-170.0, 170.0, (k, len(m.axes)))
        lines = np.arange(k, dtype=np.int64) * 2 + 10
        for prev in (None, (rng.uniform(-170.0, 170.0, len(m.axes)), 9)):
            v, want_lines = poses_in_path_order(values, lines, prev)
            want_q = m.from_output(v)
            want_p, want_R = fk.fk_batch(want_q)
            q, got_lines, p, R = fk.path_poses(values, lines, prev)
            assert len(q) == 2 * k - 1 + (prev is not None)
            assert np.array_equal(q, want_q) and np.array_equal(got_lines, want_lines)
            assert np.array_equal(p, want_p) and np.array_equal(R, want_R)
