"""verify's compiled comparisons (redundpost/native/verifycheck.c) against the numpy formulations
they replace: the axis limit check chunk by chunk (its numpy path, which still writes the texts of
failures), the coverage cursor's first match and the plan-timing window."""

from __future__ import annotations

import numpy as np
import pytest

from redundpost.quality import motion, verify
from redundpost.quality.motion import AxisLimitCheck
from redundpost.rotations import abc_to_matrix, orientation_angle


def _chunks(rng: np.random.Generator, n_chunks: int, k: int, n: int):
    """Random walks of block values with block times (NaN for the first G0, some zero times)."""
    values = np.cumsum(rng.normal(scale=0.5, size=(n_chunks * k, n)), axis=0)
    dt = rng.uniform(0.002, 0.006, n_chunks * k)
    dt[0] = np.nan
    dt[rng.integers(1, len(dt), 3)] = 0.0
    err = rng.uniform(0.0, 1e-7, n_chunks * k)
    lines = np.arange(10, 10 + len(dt), dtype=np.int64)
    for c in range(n_chunks):
        sl = slice(c * k, (c + 1) * k)
        yield values[sl], dt[sl], err[sl], lines[sl]


@pytest.mark.parametrize("vmax", [1e9, 400.0, 150.0])  # nothing fails; some blocks fail; many fail
@pytest.mark.parametrize("with_acc", [True, False])
def test_axis_limits_compiled_equal_the_numpy_path(vmax: float, with_acc: bool, monkeypatch) -> None:
    rng = np.random.default_rng(int(vmax) % 97)
    n = 7
    args = (list("EABCDFG"), ["mm"] * n, np.full(n, vmax), np.full(n, 5e-5), np.full(n, 60 * vmax) if with_acc else None)
    fast = AxisLimitCheck(*args)
    slow = AxisLimitCheck(*args)
    monkeypatch.setattr(slow, "_compiled", lambda *a: False)
    for chunk in _chunks(rng, 5, 300, n):
        fast.feed(*chunk)
        slow.feed(*chunk)
        assert fast.max_ratio == slow.max_ratio
        for a, b in ((fast.speed, slow.speed), (fast.acc, slow.acc)):
            assert vars(a) == vars(b)
        assert np.array_equal(fast._prev, slow._prev)
        if with_acc:
            assert np.array_equal(fast._prev_v, slow._prev_v) and np.array_equal(fast._prev_slack, slow._prev_slack)
            assert fast._prev_dt == slow._prev_dt or (np.isnan(fast._prev_dt) and np.isnan(slow._prev_dt))
    if vmax < 1e9:
        assert slow.speed.count > 0


def _poses(rng: np.random.Generator, n: int, spread: float):
    p = rng.normal(scale=spread, size=(n, 3))
    R = abc_to_matrix(*rng.normal(scale=spread * 1e3, size=(3, n)))
    return np.ascontiguousarray(p), np.ascontiguousarray(R)


@pytest.mark.parametrize("axis_only", [False, True])
def test_first_match_is_the_first_block_within_both_tolerances(axis_only: bool) -> None:
    rng = np.random.default_rng(2)
    p, R = _poses(rng, 400, 2e-5)
    found = 0
    for trial in range(50):
        q, abc = rng.normal(scale=2e-5, size=3), rng.normal(scale=2e-2, size=3)
        i = int(rng.integers(0, 400))
        ok = ((np.linalg.norm(p - q, axis=1) <= 2e-5)
              & (orientation_angle(np.swapaxes(R, 1, 2) @ abc_to_matrix(*abc), axis_only) <= 2e-2))
        want = next((k for k in range(i, 400) if ok[k]), -1)
        got = int(verify._first_match(p, R, i, 400, q, abc, 2e-5, 2e-2, int(axis_only)))
        assert got == want
        found += got >= 0
    assert 0 < found < 50


def test_plan_window_against_numpy() -> None:
    rng = np.random.default_rng(4)
    pp, Rp = _poses(rng, 500, 1e-5)
    p, R = _poses(rng, 200, 1e-5)
    i0 = rng.integers(0, 490, 200)
    i1 = i0 + rng.integers(1, 10, 200)
    ok, best = np.empty(200, np.uint8), np.empty(200)
    motion._plan_window(pp, Rp, p, R, 200, i0.astype(np.int64), i1.astype(np.int64), 1e-5, 1e-2, 0, ok, best)
    for k in range(200):
        d = np.linalg.norm(pp[i0[k]:i1[k]] - p[k], axis=1)
        a = orientation_angle(np.swapaxes(Rp[i0[k]:i1[k]], 1, 2) @ R[k])
        assert bool(ok[k]) == bool(np.any((d <= 1e-5) & (a <= 1e-2)))
        assert best[k] == d.min()
    assert 0 < ok.sum() < 200


def _dense_program(path, n: int = 3000) -> None:
    """0.5 mm blocks (over 64 KiB: the rs274 reader yields Moves runs), orientation varying."""
    import math

    lines = ["G90 G21 G94", "G0 X0 Y0 Z20 A90 B0 C180", "G1 Z0 F6000"]
    for i in range(n):
        x = 0.5 * i
        lines.append(f"G1 X{x:g} Y{5 * math.sin(x / 200):.3f} Z0 A{90 + 3 * math.sin(x / 300):.3f} B0 C180")
    path.write_text("\n".join(lines + ["M30", ""]))


def test_verify_with_moves_runs_equals_verify_with_segments(tmp_path, monkeypatch) -> None:
    """The coverage cursor and the path check take the source's Moves runs as columns: the verdict
    equals the one from the same source expanded into Segment objects, intact and tampered."""
    from redundpost.jobs.convert import ConvertSettings, convert
    from redundpost.machine.model import load_machine
    from redundpost.program import expand

    src = tmp_path / "dense.nc"
    _dense_program(src)
    assert src.stat().st_size > 1 << 16
    out = tmp_path / "dense.joint.nc"
    convert(src, out, ConvertSettings.build())
    lines = out.read_text().split("\n")
    gap, cut = tmp_path / "gap.nc", tmp_path / "cut.nc"
    gap.write_text("\n".join(lines[:2000] + lines[2200:]))
    cut.write_text("\n".join(lines[:3000] + ["M30", ""]))
    m = load_machine()
    got = [verify.verify(p, src, m) for p in (out, gap, cut)]
    real = verify.read_program
    monkeypatch.setattr(verify, "read_program", lambda *a, **k: expand(real(*a, **k)))
    want = [verify.verify(p, src, m) for p in (out, gap, cut)]
    assert got == want
    assert got[0].passed and got[0].block_ends > 3000
    assert not got[1].coverage_ok and not got[2].coverage_ok


def _fsum_cases() -> list[np.ndarray]:
    rng = np.random.default_rng(465)
    big_small = np.array([1e16, 1.0, -1e16, 1e-16, 3.0, -2.0 ** -60] * 50)
    cancel = np.concatenate([rng.normal(scale=1e12, size=500), -rng.normal(scale=1e12, size=500)])
    cancel = np.concatenate([cancel, -cancel[:700], rng.uniform(0, 1e-9, 30)])
    half_even = np.array([1.0, 2.0 ** -53, 2.0 ** -106, -2.0 ** -106 + 2.0 ** -159])  # rounding at a tie
    times = rng.uniform(0.0039, 0.0041, 24584)
    with_nan = times.copy()
    with_nan[[0, 17, 4000]] = np.nan
    return [np.zeros(0), np.array([np.nan]), times, with_nan, big_small, rng.permutation(cancel), half_even,
            np.array([2.0 ** 1000, 2.0 ** 1000, -2.0 ** 1000]), rng.uniform(-1, 1, 9) * 10.0 ** rng.integers(-300, 300, 9)]


@pytest.mark.parametrize("case", range(len(_fsum_cases())))
def test_compiled_fsum_equals_pythons_math_fsum(case: int) -> None:
    """verify's exact sum of the block times (native/fsum.c) against Python's math.fsum of the
    finite entries, bit for bit: the correctly rounded sum is unique."""
    import math

    x = _fsum_cases()[case]
    want = math.fsum(v for v in x.tolist() if math.isfinite(v))
    got = verify._fsum_finite(np.ascontiguousarray(x), len(x))
    assert np.float64(got).tobytes() == np.float64(want).tobytes(), (got, want)


def test_compiled_block_clock_equals_the_numpy_expressions() -> None:
    """verify's block times in one C pass (_timed) against its numpy statement (_block_times, then
    _clock), bit for bit, chunk after chunk (the clock carried over), NaN rapids included."""
    from redundpost.dialects.base import JointRun

    rng = np.random.default_rng(31)
    clock_c, clock_np = np.zeros(3), dict(T=0.0, bound=0.0, n=0)
    for k in (1, 700, 4096, 3):
        dt = rng.uniform(1e-3, 0.03, k)
        dt[rng.random(k) < 0.05] = np.nan
        err_c, T_c, tau_c = verify._timed(dt, clock_c, 0.004)
        run = JointRun(np.arange(k), np.arange(k), np.zeros(k, bool), np.zeros((k, 7)), dt)
        d, err = verify._block_times(run)
        T, tau = verify._clock(clock_np, d, err, 0.004)
        assert err_c.tobytes() == err.tobytes() and T_c.tobytes() == T.tobytes() and tau_c.tobytes() == tau.tobytes()
        assert clock_c.tolist() == [clock_np["T"], clock_np["bound"], float(clock_np["n"])]
