"""The optimal law's receding-horizon windows (redundpost/timeoptimal.py: WINDOW, HORIZON, Seam).

Expectations from outside the code: the closed-form trapezoid and double-S of a straight move along
the rail (derived by hand from the rail's limits), the same move timed whole, and finite
differences of the tracking solve's joints against each axis' limits. The windows are made small
(monkeypatched) so that a move of a few hundred samples is timed in several of them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import redundpost.timeoptimal as timeoptimal
from redundpost.machine import load_machine
from redundpost.path.timelaw import TimeLaw
from redundpost.solver.settings import ClikSettings
from redundpost.timeoptimal import ACC_SHARE, JERK_SHARE, SPEED_SHARE, convert_timed, pieces

RAIL_MOVE = "N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X3100 F180000\nN40 M30\n"
"""4 m along the rail at F180000 (3 m/s, above the rail's 2.5 m/s), the rail the tool's X + 1000 mm
(``--rail offset=0``): the rail moves with the tool, the arm stands."""

V = SPEED_SHARE * 2.5  # m/s, the rail's speed at the law's share
A = ACC_SHARE * 2.0  # m/s^2
J = JERK_SHARE * 20.0  # m/s^3


def _joints(run, m) -> tuple[np.ndarray, np.ndarray]:
    sols = [s.solution for s in run.steps if s.solution is not None]
    return (np.concatenate([x.samples.t for x in sols]),
            np.concatenate([x.q for x in sols])[:, m.output_index])


def _within_limits(t: np.ndarray, q: np.ndarray, m) -> None:
    """Every axis' speed and acceleration by finite differences (steps of at least 0.1 ms) within
    its limits, and at rest at the end (the last step's speed below what it stops from in one IPO
    cycle)."""
    vmax = np.array([a.max_speed for a in m.axes])
    amax = np.array([a.max_acc for a in m.axes])
    dt = np.diff(t)
    Vq = np.diff(q, axis=0) / dt[:, None]
    Aq = np.diff(Vq, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    ok = (dt[1:] > 1e-4) & (dt[:-1] > 1e-4)
    assert np.all(np.abs(Vq) <= vmax * (1 + 1e-6))
    assert np.all(np.abs(Aq[ok]) <= amax * (1 + 1e-6))
    assert np.all(np.abs(q[-1] - q[-2]) / (t[-1] - t[-2]) <= amax * m.ipo_s)


def _stop_samples(src: Path, m, s, law=None) -> int:
    """The most recorded samples the rail's stop from V at A (V^2 / 2A, by hand: 1.58 m) spans,
    from any sample of the move as the one solve records it."""
    rec = next(iter(pieces(src, m, s, law=law)))
    x = rec.p[:, 0]
    reach = V * V / (2 * A)
    return int(max(np.searchsorted(x, x[i] + reach) - i for i in range(len(x))))


def test_a_rail_move_in_windows_is_the_whole_stretch_and_the_closed_form_trapezoid(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The move timed whole, and in windows whose horizon holds the rail's stop: the committed
    parts are the whole stretch's optimum, so the duration is the whole's to rounding and the
    closed form ``D / v + v / a`` to the grid's step (4 ms), and the joints are the whole's."""
    m = load_machine()
    s = ClikSettings.from_machine(m, rail="offset=0")
    src = tmp_path / "rail.nc"
    src.write_text(RAIL_MOVE)
    whole = convert_timed(src, m, s)
    t0, q0 = _joints(whole, m)
    stop = _stop_samples(src, m, s)
    assert len(next(iter(pieces(src, m, s))).t) < timeoptimal.WINDOW  # whole by default
    monkeypatch.setattr(timeoptimal, "HORIZON", stop + 10)
    monkeypatch.setattr(timeoptimal, "WINDOW", stop + 10 + 140)
    windows = [p for p in pieces(src, m, s) if p.commit is not None]
    assert len(windows) >= 2
    run = convert_timed(src, m, s)
    t, q = _joints(run, m)
    assert run.duration_s == pytest.approx(whole.duration_s, abs=1e-9)
    assert run.duration_s == pytest.approx(4.0 / V + V / A, abs=0.01)
    assert len(t) == len(t0)  # the same new samples: a seam adds none
    assert np.abs(t - t0).max() < 1e-9 and np.abs(q - q0).max() < 1e-9
    _within_limits(t, q, m)


def test_with_the_jerk_limit_the_windows_are_the_whole_stretch_and_the_closed_form_double_s(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the S-curve on, the moving average goes on across the seams (each window averages the
    raw profile the window before committed, the same width): the duration is the whole
    stretch's (within 3 ms: a window's rounds measure the path jerk at the end of the rail's
    acceleration, where it is at its limit to the rounding, and may widen the average by 2 %)
    and the rest-to-rest double-S ``D / v + v / a + a / j`` to the grid's step, and the rail's
    jerk, its joints differentiated three times by hand, at its limit (or those 2 % below) and
    within it."""
    m = load_machine()
    law = TimeLaw.from_machine(m, s_curve=True)
    s = ClikSettings.from_machine(m, rail="offset=0")
    src = tmp_path / "rail.nc"
    src.write_text(RAIL_MOVE)
    whole = convert_timed(src, m, s, law=law)
    stop = _stop_samples(src, m, s, law)
    monkeypatch.setattr(timeoptimal, "HORIZON", stop + 40)
    monkeypatch.setattr(timeoptimal, "WINDOW", stop + 40 + 150)
    assert len([p for p in pieces(src, m, s, law=law) if p.commit is not None]) >= 2
    run = convert_timed(src, m, s, law=law)
    assert run.duration_s == pytest.approx(whole.duration_s, abs=3e-3)
    assert run.duration_s == pytest.approx(4.0 / V + V / A + A / J, abs=0.004)
    t, q = _joints(run, m)
    _within_limits(t, q, m)
    dt = np.diff(t)
    Vq = np.diff(q, axis=0) / dt[:, None]
    tv = 0.5 * (t[1:] + t[:-1])
    Aq = np.diff(Vq, axis=0) / np.diff(tv)[:, None]
    ta = 0.5 * (tv[1:] + tv[:-1])
    Jq = np.diff(Aq, axis=0) / np.diff(ta)[:, None]
    jmax = np.array([ax.jerk_limit for ax in m.axes])
    assert 0.97 * J <= np.abs(Jq[:, 0]).max() <= J * (1 + 2e-3)  # at the limit, or 2 % below it (wider)
    assert np.all(np.abs(Jq).max(axis=0) <= jmax)


def test_a_horizon_shorter_than_the_stop_is_slower_and_within_every_limit(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Windows whose horizon is a fraction of the rail's stop: each window's solve ends at rest
    within it, so what it commits can still stop, and the next window goes on from that speed:
    slower than the whole stretch, never over a limit, at rest at the end."""
    m = load_machine()
    s = ClikSettings.from_machine(m, rail="offset=0")
    src = tmp_path / "rail.nc"
    src.write_text(RAIL_MOVE)
    whole = convert_timed(src, m, s)
    stop = _stop_samples(src, m, s)
    monkeypatch.setattr(timeoptimal, "HORIZON", stop // 8)
    monkeypatch.setattr(timeoptimal, "WINDOW", stop // 8 + 80)
    assert len([p for p in pieces(src, m, s) if p.commit is not None]) >= 4
    run = convert_timed(src, m, s)
    assert run.duration_s > whole.duration_s + 0.1
    t, q = _joints(run, m)
    _within_limits(t, q, m)


def _spiral(path: Path, blocks: int) -> None:
    """A point cloud that never rests: 1 mm blocks along a circle of 100 mm at F3000 (the
    benchmark's kind, benchmarks/memory.py)."""
    lines = ["N1 G90 G21 G94", "N2 G0 X100 Y0 Z20 A90 B0 C180"]
    for i in range(1, blocks + 1):
        th = i * 0.01
        lines.append(f"G1 X{100 * np.cos(th):.3f} Y{100 * np.sin(th):.3f} F3000")
    lines.append("M30")
    path.write_text("\n".join(lines) + "\n")


def test_a_program_that_never_rests_is_held_a_window_at_a_time(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A point cloud with no rest but its ends, timed in windows of 1024 samples: no piece holds
    more than a window, its context and one sampler chunk (8192), however long the program; the
    duration is the one held whole's (the stop from F3000 is a few samples: every window's
    horizon holds it); every axis within its limits and at rest at the end."""
    m = load_machine()
    s = ClikSettings.from_machine(m, rail="offset=0")
    src = tmp_path / "cloud.nc"
    _spiral(src, 1500)
    monkeypatch.setattr(timeoptimal, "WINDOW", 1024)
    monkeypatch.setattr(timeoptimal, "HORIZON", 256)
    sizes = [len(p.t) for p in pieces(src, m, s)]
    assert sum(sizes) > 4 * (1024 + timeoptimal.CONTEXT + 8192) or len(sizes) >= 6
    assert max(sizes) <= 1024 + timeoptimal.CONTEXT + 8192
    run = convert_timed(src, m, s)
    t, q = _joints(run, m)
    _within_limits(t, q, m)
    monkeypatch.setattr(timeoptimal, "WINDOW", 10 ** 9)
    assert len(list(pieces(src, m, s))) == 1
    held = convert_timed(src, m, s)
    t1, q1 = _joints(held, m)
    assert run.duration_s == pytest.approx(held.duration_s, rel=1e-9)
    assert len(t) == len(t1) and np.abs(q - q1).max() < 1e-9
