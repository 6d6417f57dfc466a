"""The moving average that puts the jerk limit on a TOPP profile (redundpost/path/jerk.py).

Expectations by hand: a rest-to-rest trapezoid (speed v, acceleration a) averaged over a / j is the
double-S profile of jerk j, whose duration is ``S / v + v / a + a / j`` (the standard closed form:
the trapezoid's ``S / v + v / a`` plus one jerk ramp).
"""

from __future__ import annotations

import numpy as np
import pytest

from redundpost.path.jerk import Averaged


def _trapezoid(S: float, v: float, a: float, n: int = 4000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid, s'^2 and step durations of the rest-to-rest trapezoid, written out by hand."""
    sig = np.linspace(0.0, S, n + 1)
    ramp = v * v / (2.0 * a)
    x = np.minimum(np.minimum(2.0 * a * sig, 2.0 * a * (S - sig)), v * v)
    r = np.sqrt(x)
    dt = 2.0 * np.diff(sig) / (r[:-1] + r[1:])
    assert ramp < S / 2
    return sig, x, dt


def test_a_trapezoid_averaged_over_a_over_j_is_the_double_s_of_jerk_j() -> None:
    S, v, a, j = 2.0, 0.8, 1.6, 20.0
    sig, x, dt = _trapezoid(S, v, a)
    prof = Averaged(sig, x, dt, a / j)
    # the grid's steps put the corner of the speed bound between grid points: the trapezoid
    # drawn on it is slower than the continuous one by at most a step's time
    assert prof.end_s == pytest.approx(S / v + v / a, abs=2e-3)
    assert prof.duration_s == pytest.approx(S / v + v / a + a / j, abs=2e-3)
    t = np.linspace(-0.1, prof.duration_s + 0.1, 20001)
    s, sd, sdd, sddd = prof.at(t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(S, abs=1e-12)
    assert sd.max() == pytest.approx(v, rel=1e-6) and np.abs(sdd).max() <= a * (1 + 1e-6)
    assert np.abs(sddd).max() <= j * (1 + 1e-6)
    # the derivatives are those of s (finite differences of the averaged s itself)
    h = t[1] - t[0]
    assert np.allclose(np.gradient(s, h)[5:-5], sd[5:-5], atol=1e-4)
    assert np.allclose(np.gradient(sd, h)[5:-5], sdd[5:-5], atol=j * h * 1.01)
    assert sd[0] == 0.0 and sd[-1] == 0.0 and sdd[-1] == 0.0  # at rest at both ends


def test_time_of_inverts_the_averaged_path_coordinate() -> None:
    sig, x, dt = _trapezoid(1.0, 0.5, 2.0)
    prof = Averaged(sig, x, dt, 0.1)
    tk = prof.time_of(sig)
    assert tk[0] == 0.0 and tk[-1] == pytest.approx(prof.duration_s)
    assert np.all(np.diff(tk) > 0)
    assert np.allclose(prof.at(tk)[0], sig, atol=1e-12)


def test_width_zero_is_the_profile_itself() -> None:
    sig, x, dt = _trapezoid(1.0, 0.5, 2.0)
    prof = Averaged(sig, x, dt, 0.0)
    T = np.concatenate([[0.0], np.cumsum(dt)])
    s, sd, _, sddd = prof.at(T)
    assert np.allclose(s, sig, atol=1e-12) and np.allclose(sd, np.sqrt(x), atol=1e-9)
    assert np.all(sddd == 0.0)


def test_a_short_step_before_a_block_end_does_not_turn_the_joints_noise_into_jerk() -> None:
    """A cubic q(s) = c s^3 (d3q/ds3 = 6 c everywhere, by hand) sampled on an even grid of 1 mm
    steps, but with the sample before the block's end 1 um short of it (the IPO grid point just
    before a block end's own sample), and 1e-9 of noise (the solved joints' micrometre rounding)
    alternating in sign. The jerk term d3q/ds3 must read the same beside the short step as on the
    even grid elsewhere; the three-point differences across the 1 um step would weigh the noise by
    1 / (1 mm x 1 um) there (2.6e5 instead of 6 at the block end)."""
    from redundpost.path.jerk import curvature

    c = 1.0
    sig = np.concatenate([np.arange(0.0, 0.1, 1e-3), [0.1 - 1e-6, 0.1]])
    noise = 1e-9 * np.where(np.arange(len(sig)) % 2 == 0, 1.0, -1.0)
    Q = (c * sig ** 3 + noise)[:, None]
    qss, qsss = curvature(sig, Q, [])
    inner = slice(12, len(sig) - 14)  # the smoothing window whole: exact
    assert np.max(np.abs(qsss[inner, 0] - 6.0 * c)) < 0.01
    # within a window of either end the cut-short smoothing reads less than 6 c: the end with the
    # short step no worse than the block's start, on its even grid, reads
    err_start = np.max(np.abs(qsss[:12, 0] - 6.0 * c))
    err_end = np.max(np.abs(qsss[-14:, 0] - 6.0 * c))
    assert err_end <= err_start + 0.5
    assert np.max(np.abs(qss[1:-1, 0] - 6.0 * c * sig[1:-1])) < 0.05  # d2q/ds2 = 6 c s
