"""One solve, the TOPP-RA time law on its joint path, one tracking solve (redundpost/timeoptimal.py).

Expectations from outside the code: the closed-form trapezoid of a straight move along the rail,
and finite differences of the tracking solve's joints against each axis' limits.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from redundpost.machine import load_machine
from redundpost.solver.settings import ClikSettings
from redundpost.path.timelaw import TimeLaw
from redundpost.timeoptimal import ACC_SHARE, JERK_SHARE, SPEED_SHARE, convert_timed

ROOT = Path(__file__).resolve().parents[3]


def _joints(run, m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sols = [s.solution for s in run.steps if s.solution is not None]
    t = np.concatenate([x.samples.t for x in sols])
    q = np.concatenate([x.q for x in sols])[:, m.output_index]
    e = np.concatenate([x.e for x in sols])
    return t, q, e


def _utilisation(t: np.ndarray, q: np.ndarray, m) -> tuple[np.ndarray, np.ndarray]:
    """Per axis the largest |speed| / max_speed and |acceleration| / max_acceleration by finite
    differences (steps of at least 0.1 ms: a block end next to a grid time makes a shorter one)."""
    vmax = np.array([a.max_speed for a in m.axes])
    amax = np.array([a.max_acc for a in m.axes])
    dt = np.diff(t)
    V = np.diff(q, axis=0) / dt[:, None]
    A = np.diff(V, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    ok = (dt[1:] > 1e-4) & (dt[:-1] > 1e-4)
    return (np.abs(V) / vmax).max(axis=0), (np.abs(A[ok]) / amax).max(axis=0)


def test_a_straight_move_along_the_rail_takes_the_closed_form_trapezoid(tmp_path: Path) -> None:
    """4 m along the rail at F180000 (3 m/s) with the rail the tool's X + 1000 mm (--rail
    offset=0): the rail moves with the tool, the arm stands. The rail's 2500 mm/s and 2000 mm/s^2
    (at the law's shares) are below the feed and the path acceleration, so the move is the
    rest-to-rest trapezoid ``D / v + v / a`` with ``v = 0.98 x 2.5 m/s``, ``a = 0.95 x 2 m/s^2``;
    the trapezoid law as programmed ran it at 3 m/s, over the rail's speed."""
    m = load_machine()
    src = tmp_path / "rail.nc"
    src.write_text("N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X3100 F180000\nN40 M30\n")
    run = convert_timed(src, m, ClikSettings.from_machine(m, rail="offset=0"))
    v, a = SPEED_SHARE * 2.5, ACC_SHARE * 2.0
    assert run.duration_s == pytest.approx(4.0 / v + v / a, abs=0.01)  # the grid's step: 4 ms
    t, q, e = _joints(run, m)
    speed, acc = _utilisation(t, q, m)
    assert speed[0] == pytest.approx(SPEED_SHARE, rel=2e-3) and acc[0] <= 1.0
    assert np.all(speed <= 1.0) and np.all(acc <= 1.0)
    assert np.abs(e[:, :3]).max() < 1e-5  # on the path (m)
    assert run.recorded_s < run.duration_s  # the programmed law was faster: over the rail's speed


def test_with_the_jerk_limit_the_straight_move_takes_the_closed_form_double_s(tmp_path: Path) -> None:
    """The same move with the S-curve on (the axes' jerk limited): the rail binds again, now with
    its 20000 mm/s^3 (at the law's share), so the move is the rest-to-rest double-S of the rail's
    limits, ``D / v + v / a + a / j`` (the trapezoid's time and one jerk ramp; the acceleration
    reached for longer than a / j and the speed cruised). Its joints differentiated three times by
    hand: the rail's jerk at its limit, within it everywhere."""
    m = load_machine()
    src = tmp_path / "rail.nc"
    src.write_text("N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X3100 F180000\nN40 M30\n")
    run = convert_timed(src, m, ClikSettings.from_machine(m, rail="offset=0"), law=TimeLaw.from_machine(m, s_curve=True))
    v, a, j = SPEED_SHARE * 2.5, ACC_SHARE * 2.0, JERK_SHARE * 20.0
    assert v / a > a / j and 4.0 > v * (v / a + a / j)  # the acceleration and the speed are reached
    assert run.duration_s == pytest.approx(4.0 / v + v / a + a / j, abs=0.004)  # the grid's step
    t, q, e = _joints(run, m)
    dt = np.diff(t)
    V = np.diff(q, axis=0) / dt[:, None]
    tv = 0.5 * (t[1:] + t[:-1])
    A = np.diff(V, axis=0) / np.diff(tv)[:, None]
    ta = 0.5 * (tv[1:] + tv[:-1])
    J = np.diff(A, axis=0) / np.diff(ta)[:, None]
    jmax = np.array([ax.jerk_limit for ax in m.axes])
    assert np.abs(J[:, 0]).max() == pytest.approx(j, rel=2e-3)
    assert np.all(np.abs(J).max(axis=0) <= jmax)
    assert np.abs(e[:, :3]).max() < 1e-5


@pytest.mark.parametrize("name", ["wing-edge.nc", "ring-chamfer.nc", "arc.nc", "orient.nc", "line.nc", "g91.nc", "kukacnc-cell.nc",
                                  "nx-contour.cls", "camworks-drill.apt"])
def test_a_timed_sample_keeps_every_axis_within_its_limits_and_ends_at_rest(name: str) -> None:
    """Every sample, the wing (its planned rail at rest at the tool's stops, so the rail replayed
    by path position does not compress there) among them, and ring-chamfer (the spin free), orient (rotation-only
    blocks timed by the orientation limits), nx-contour and kukacnc-cell (junctions that carry
    speed where the orientation rate jumps), with convert's default rail plan: the tracking solve's joints, differentiated by hand, within every axis' speed and
    acceleration, on the path, and at rest at the end (the last step's speed below what an axis
    stops from in one IPO cycle)."""
    m = load_machine()
    run = convert_timed(ROOT / "samples" / name, m, ClikSettings.from_machine(m, rail="plan"))  # convert's default
    t, q, e = _joints(run, m)
    speed, acc = _utilisation(t, q, m)
    assert np.all(speed <= 1.0 + 1e-6) and np.all(acc <= 1.0 + 1e-6), (speed, acc)  # 1e-6: rounding
    assert np.abs(e[:, :3]).max() < 1e-5
    amax = np.array([a.max_acc for a in m.axes])
    assert np.all(np.abs(q[-1] - q[-2]) / (t[-1] - t[-2]) <= amax * m.ipo_s)
    assert math.isfinite(run.duration_s) and run.duration_s > 0


def test_the_machine_toml_sets_the_time_law_and_refuses_an_unknown_one(tmp_path: Path) -> None:
    from variants import builtin_variant
    from redundpost.errors import MachineError

    spec = builtin_variant(tmp_path, {"corner_angle_deg = 3.0": 'corner_angle_deg = 3.0\ntime_law = "optimal"'})
    assert load_machine(spec).defaults.path.time_law == "optimal"
    assert load_machine().defaults.path.time_law is None  # left out: the dialect's default, chosen at conversion
    bad = builtin_variant(tmp_path, {"corner_angle_deg = 3.0": 'corner_angle_deg = 3.0\ntime_law = "fast"'}, "bad.toml")
    with pytest.raises(MachineError, match=r"\[path\] time_law: one of 'trapezoid', 'optimal', got 'fast'"):
        load_machine(bad)


def test_the_time_law_left_out_is_the_dialects_default_and_a_named_one_stands(tmp_path: Path) -> None:
    """Neither --time-law nor [path] time_law: optimal, for every dialect (krl's with its jerk
    limit); the option and the machine file's key override the dialect's default either way."""
    from variants import builtin_variant
    from redundpost.jobs.convert import ConvertSettings

    def law(**kw) -> str:
        return ConvertSettings.build(**kw).time_law

    assert law() == "optimal"
    assert law(dialect="linuxcnc") == "optimal" and law(dialect="rs274-named") == "optimal"
    assert law(dialect="krl") == "optimal"
    assert law(dialect="krl", time_law="trapezoid") == "trapezoid"
    assert law(time_law="trapezoid") == "trapezoid"
    spec = builtin_variant(tmp_path, {"corner_angle_deg = 3.0": 'corner_angle_deg = 3.0\ntime_law = "trapezoid"'})
    assert law(machine=spec, dialect="krl") == "trapezoid"
    spec = builtin_variant(tmp_path, {"corner_angle_deg = 3.0": 'corner_angle_deg = 3.0\ntime_law = "trapezoid"'},
                           "trap.toml")
    assert law(machine=spec) == "trapezoid"


def _passes(path: Path, passes: int) -> None:
    """Back-and-forth passes of 1 m along the rail, 10 mm blocks: each reversal a sharp corner, at
    rest."""
    lines = ["N1 G90 G21 G94", "N2 G0 X-500 Y0 Z0 A90 B0 C180"]
    for k in range(passes):
        xs = range(-500, 501, 10) if k % 2 == 0 else range(500, -501, -10)
        lines += [f"G1 X{x} F30000" for x in list(xs)[1:]]
    lines.append("M30")
    path.write_text("\n".join(lines) + "\n")


def test_the_one_solve_is_held_a_stretch_at_a_time_not_the_program(tmp_path: Path) -> None:
    """The one solve handed on in pieces that end at a rest (redundpost.timeoptimal.pieces): the
    largest piece of a program of 8 passes and of one of 24 is at most the buffer's floor, one
    sampler chunk (8192 samples) and one pass, however many passes; the 24 take 3 times as long as
    the 8 up to one pass (the first and last start and end at the program's rests, the others alike)."""
    from redundpost.timeoptimal import PIECE_MIN, pieces, stream_timed

    m = load_machine()
    s = ClikSettings.from_machine(m, rail="offset=0")
    sizes, totals, durations = [], [], []
    for n in (8, 24):
        src = tmp_path / f"p{n}.nc"
        _passes(src, n)
        got = [len(p.t) for p in pieces(src, m, s)]
        sizes.append(max(got))
        totals.append(sum(got))
        run = stream_timed(src, m, s)
        for _ in run.steps:
            pass
        durations.append(run.duration_s)
    one_pass = 1.0 / (SPEED_SHARE * 2.5) + SPEED_SHARE * 2.5 / (ACC_SHARE * 2.0)  # the rail's trapezoid
    bound = PIECE_MIN + 8192 + 2 * 1.0 / m.ipo_s  # a pass of the first solve: at most 1 m at 0.5 m/s
    assert max(sizes) <= bound < totals[1]
    assert durations[1] == pytest.approx(3 * durations[0], abs=one_pass)


def test_the_pieces_give_the_joints_the_whole_program_in_one_piece_gives(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """Streamed by pieces or held whole (the buffer's floor and the window beyond the program), the tracking
    solve's times and joints are the same bits: a piece's times are summed on from the last one's
    in the whole program's order, its chunks end where the whole program's do, and the rail is
    replayed over the pieces' seams."""
    import redundpost.timeoptimal as timeoptimal

    m = load_machine()
    s = ClikSettings.from_machine(m, rail="plan")
    src = tmp_path / "p24.nc"
    _passes(src, 24)
    assert len(list(timeoptimal.pieces(src, m, s))) >= 2
    t1, q1, _ = _joints(convert_timed(src, m, s), m)
    monkeypatch.setattr(timeoptimal, "PIECE_MIN", 10 ** 9)
    monkeypatch.setattr(timeoptimal, "WINDOW", 10 ** 9)  # a buffer as long as a window is cut at its last rest
    assert len(list(timeoptimal.pieces(src, m, s))) == 1
    t2, q2, _ = _joints(convert_timed(src, m, s), m)
    assert np.array_equal(t1, t2) and np.array_equal(q1, q2)


def test_the_one_solve_samples_at_the_runs_clock_not_the_machines(tmp_path: Path) -> None:
    """With a clock other than the machine's (``--ipo 0.016`` against kr500-rail's 4 ms) the one
    solve samples at that clock too: its recorded steps are the run's 16 ms (shorter only at a
    block end, which the sampler adds), as the tracking solve's are."""
    from redundpost.timeoptimal import pieces

    m = load_machine()
    assert m.ipo_s == pytest.approx(0.004)
    src = tmp_path / "line.nc"
    src.write_text("N10 G90 G21 G94\nN20 G0 X0 Y0 Z50 A90 B0 C180\nN30 G1 X500 F6000\nN40 G1 Y200\nN50 M30\n")
    s = ClikSettings.from_machine(m, ipo_s=0.016)
    steps = np.concatenate([np.diff(p.t) for p in pieces(src, m, s)])
    steps = steps[steps > 0]
    assert steps.max() <= 0.016 + 1e-12
    assert np.count_nonzero(np.abs(steps - 0.016) < 1e-9) >= 0.9 * len(steps)
