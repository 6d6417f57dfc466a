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
