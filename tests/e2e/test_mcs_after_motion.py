"""KUKA.CNC ``#MCS`` joint moves after Cartesian motion: from the solver's posture there.

Expected values are derived here, not taken from the code under test: the joint move's duration
from the rest-to-rest trapezoid of its dominant axis (travel D, speed v, acceleration a from the
machine table: T = D / v + v / a when D >= v^2 / a), its start posture from the written program's
own block before it, its end from the programmed joint values; the program's path from FK of the
written blocks (verify). Bad input must give ``FILE:LINE:COL`` and exit 2.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.joints import MachineJoints
from redundpost.machine.model import load_machine
from redundpost.path.postures import Postures
from redundpost.pipeline import read_program, sample, solve
from redundpost.quality.verify import verify
from redundpost.solver.settings import ClikSettings

ROOT = Path(__file__).resolve().parents[2]
HOME = [90.0, -60.0, 100.0, 0.0, 50.0, 0.0]  # kr500-rail's home A1..A6, deg (its preferred posture too)
# where the joint move goes: A4 60 deg from home. A1..A3 stay at the preferred posture, so the
# null-space pull does not move the robot in the dwell after it (a dwell is one written block)
PARK = [90.0, -60.0, 100.0, 60.0, 50.0, 0.0]
NEXT = PARK[:3] + [65.0] + PARK[4:]  # the second joint move, right after it


@pytest.fixture(scope="module")
def m():
    return load_machine("kr500-rail")


def _words(values: list[float]) -> str:
    return " ".join(f"{k}{v:.6f}" for k, v in zip("XYZABC", values))


def _pose_words(pose) -> str:
    x, y, z, a, b, c = pose
    return (f"X{x * 1e3:.4f} Y{y * 1e3:.4f} Z{z * 1e3:.4f} "
            f"A{math.degrees(a):.5f} B{math.degrees(b):.5f} C{math.degrees(c):.5f}")


def _program(m) -> str:
    """#MCS start at home, a Cartesian line of 200 mm along the rail (the CLIK moves the rail, the
    posture pull keeps the arm near home), #MCS to PARK (the rail kept), a second joint move to
    NEXT, #MCS OFF, a dwell, a Cartesian line to a full pose and one more."""
    j = MachineJoints(m)
    x, y, z, a, b, c = j.pose(j.home())
    tx, ty, tz, ta, tb, tc = j.pose(j.with_values(j.home(), NEXT, 1200.0))
    return (f"N1 G90\nN2 #MCS ON\nN3 G0 {_words(HOME)}\nN4 #MCS OFF\n"
            f"N5 G1 {_pose_words((x + 0.2, y, z, a, b, c))} F6000\n"
            f"N6 #MCS ON\nN7 G0 {_words(PARK)}\nN8 G0 {_words(NEXT)}\nN9 #MCS OFF\nN10 G04 X0.2\n"
            f"N11 G1 {_pose_words((tx + 0.05, ty, tz - 0.05, ta, tb, tc))} F6000\n"
            f"N12 G1 X{(tx - 0.05) * 1e3:.4f}\nN13 M30\n")


def _rows(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(values (n, 7): E1 mm, A1..A6 deg; block times (n,) s: 60 / F, 0 for the G0) of an
    rs274-named program, read with a regular expression here."""
    values, dt = [], []
    for line in path.read_text().splitlines():
        if " E1=" not in line:
            continue
        values.append([float(v) for v in re.findall(r"\b(?:E1|A[1-6])=(-?[0-9.]+)", line)])
        f = re.search(r"\bF([0-9.]+)", line)
        dt.append(60.0 / float(f.group(1)) if f else 0.0)
    return np.array(values), np.array(dt)


def _joint_move(values: np.ndarray) -> tuple[int, int]:
    """(k0, k1): the written blocks where the joint move to PARK starts and where it first reaches
    PARK (5 decimals): back from k1 along the joint-space line through PARK while the blocks stay
    on it (the Cartesian motion before it leaves that line)."""
    parked = np.flatnonzero(np.all(np.abs(values[:, 1:] - PARK) < 0.5e-5, axis=1))
    assert len(parked)  # the written program reaches exactly the programmed joints
    k1 = int(parked[0])
    far = int(np.flatnonzero(np.linalg.norm(values[:k1] - values[k1], axis=1) < 1.0)[0]) - 1
    d = values[far] - values[k1]  # the line's direction, from a block over 1 deg away
    d /= np.linalg.norm(d)
    k0 = k1 - 1
    while k0 > 0:
        r = values[k0 - 1] - values[k1]
        if np.linalg.norm(r - (r @ d) * d) > 1e-3 + 1e-5 * np.linalg.norm(r):  # off the line
            break
        k0 -= 1
    return k0, k1


def _trapezoid_s(travel: float, v: float, a: float) -> float:
    """Rest-to-rest time of one axis (travel, max speed, max acceleration in one unit)."""
    if travel >= v * v / a:
        return travel / v + v / a
    return 2.0 * math.sqrt(travel / a)


@pytest.fixture(scope="module")
def converted(m, tmp_path_factory):
    folder = tmp_path_factory.mktemp("mcs")
    src = folder / "cell.nc"
    src.write_text(_program(m))
    out = folder / "cell.joint.nc"
    result = convert(src, out, ConvertSettings.build(m, report=folder / "cell.json", rail="auto"))
    return src, out, result


@pytest.fixture(scope="module")
def converted_trapezoid(m, converted):
    """The same program under the trapezoid law (verify re-plans its block times, and takes the
    joint move's start posture at the move's planned start time)."""
    src = converted[0]
    out = src.parent / "cell.trapezoid.nc"
    result = convert(src, out, ConvertSettings.build(m, rail="auto", time_law="trapezoid"))
    assert result.ok, result.problems
    return src, out, result


def test_the_joint_move_starts_from_the_written_posture_and_reaches_its_joints(m, converted) -> None:
    src, out, result = converted
    assert result.ok, result.problems
    values, dt = _rows(out)
    t = np.cumsum(dt)
    k0, k1 = _joint_move(values)
    q0 = values[k0]
    assert values[k1, 0] == pytest.approx(q0[0], abs=1e-4)  # no X1=: the rail keeps its value
    assert q0[0] > 1100.0  # where the CLIK put it after 200 mm along the rail (home rail 1000 mm)
    speeds = np.array([a.max_speed * a.scale for a in m.axes])  # E1 mm/s, A1..A6 deg/s (table order)
    accs = np.array([a.max_acc * a.scale for a in m.axes])
    travel = np.abs(values[k1] - q0)
    A4 = 4
    assert np.argmax(travel / speeds) == A4 and np.argmax(travel / accs) == A4  # A4 sets the pace
    expected = _trapezoid_s(travel[A4], speeds[A4], accs[A4])
    assert 0.95 < expected < 0.99  # about 60 deg at 90 deg/s, 300 deg/s^2: 0.667 + 0.3 s
    assert t[k1] - t[k0] == pytest.approx(expected, abs=2e-5)
    # the second joint move, from PARK: NEXT, the rail still kept
    nxt = np.flatnonzero(np.all(np.abs(values[:, 1:] - NEXT) < 0.5e-5, axis=1))
    assert len(nxt) and values[nxt[0], 0] == pytest.approx(q0[0], abs=1e-4)
    assert result.report["emitted"]["position_dev_mm_max"] <= 0.01


# The program converted with --rail auto (the fixture): the CLIK moves the rail (the tests of the
# joint move's mechanics read where it put it). Its null-space motion is per unit of path length,
# so it is at rest where the path is: where the joint move (which holds the rail) starts and at the
# program's end. The tests of the joint move below check the path and timing without the
# accelerations (NO_ACC); the first checks them too. The default, the planned rail, rests there
# as well (test_the_planned_rail_rests_where_the_joint_moves_start).
NO_ACC = dict(accelerations=False)


def test_the_planned_rail_rests_where_the_joint_moves_start(m, tmp_path: Path) -> None:
    """The same program with the default rail (plan): the 200 mm line is within one rail
    position's reach, so the rail stands at its home 1000 mm throughout, the joint moves keep it,
    and verify passes with the axes' accelerations and the rest at the end in its verdict."""
    src = tmp_path / "cell.nc"
    src.write_text(_program(m))
    out = tmp_path / "cell.joint.nc"
    result = convert(src, out, ConvertSettings.build(m))
    assert result.ok and result.report["rail"]["strategy"] == "plan", result.report["rail"]
    values, _ = _rows(out)
    assert np.all(values[:, 0] == 1000.0)
    r = verify(out, src, m)
    assert r.passed and r.acceleration is not None and r.acceleration.ok and r.stop.ok, r.line()


def test_verify_passes_and_fails_a_joint_move_run_faster(m, converted_trapezoid, tmp_path: Path) -> None:
    """The trapezoid law's program (verify re-plans its block times: a joint move run faster fails
    the timing; the optimal law's timing is checked by the tool's speed, not the joint move's)."""
    src, out, _ = converted_trapezoid
    r = verify(out, src, m)
    values, dt = _rows(out)
    assert r.passed and r.acceleration is not None and r.acceleration.ok and r.stop.ok, r.line()
    # by the file: E1's speeds per block and their changes over the mean block time, within 2000
    # mm/s^2 (plus the written rounding, 0.5e-4 mm a value), and the last block's speed below the
    # 2000 mm/s^2 x 4 ms it stops from in one IPO cycle
    keep = dt[1:] > 1e-4
    v = np.diff(values[:, 0])[keep] / dt[1:][keep]
    mid = 0.5 * (dt[1:][keep][1:] + dt[1:][keep][:-1])
    acc = np.abs(np.diff(v)) / mid
    allow = 2000.0 * (1 + 1e-6) + 2e-4 / (dt[1:][keep][1:] * mid)
    assert np.all(acc <= allow + 2e-4 / (dt[1:][keep][:-1] * mid)) and abs(v[-1]) <= 2000.0 * 0.004 + 1e-4 / dt[-1]
    assert np.ptp(values[:, 0]) > 50.0  # the rail did move (not a vacuous bound)
    r = verify(out, src, m, **NO_ACC)
    assert r.passed, r.line()
    assert r.path_ok and r.timing_ok and r.coverage_ok and r.motion_ok
    # the blocks of the joint move to PARK with F x 1.25: the same joint path, run faster than the
    # move planned from the written start posture
    values, _ = _rows(out)
    k0, k1 = _joint_move(values)
    lines = out.read_text().splitlines()
    motion = [i for i, line in enumerate(lines) if " E1=" in line]
    for k in range(k0 + 1, k1 + 1):
        i = motion[k]
        lines[i] = re.sub(r"\bF([0-9.]+)", lambda mt: f"F{float(mt.group(1)) * 1.25:.4f}", lines[i])
    fast = tmp_path / "fast.nc"
    fast.write_text("\n".join(lines) + "\n")
    r = verify(fast, src, m, **NO_ACC)
    assert not r.passed and not r.timing_ok and not r.block_timing.ok, r.line()


@pytest.mark.parametrize("dialect", ["linuxcnc", "krl"])
def test_other_dialects_convert_and_verify(m, converted, tmp_path: Path, dialect: str) -> None:
    src, _, _ = converted
    out = tmp_path / ("cell.ngc" if dialect == "linuxcnc" else "mcs_cell.src")  # CELL is a KSS module
    result = convert(src, out, ConvertSettings.build(m, dialect=dialect))
    assert result.ok, result.problems
    r = verify(out, src, m, **NO_ACC)
    assert r.passed, r.line()


def test_the_posture_is_the_last_solved_sample_whatever_the_chunks(m, converted) -> None:
    """Nothing is read ahead of the solver: chunks of 7 samples give the same solution bit for
    bit, and the joint move starts at the solved posture of the sample before it."""
    src, _, _ = converted
    settings = ClikSettings.from_machine(m)
    runs = []
    for size in (7, 8192):
        postures = Postures()
        steps = list(solve(sample(read_program(src, None, m, runs=True), m, chunk_size=size, postures=postures),
                           m, settings, str(src), postures))
        q = np.concatenate([s.solution.q for s in steps if s.solution is not None])
        lines = np.concatenate([s.samples.line for s in steps])
        runs.append((q, lines, postures.resolved))
    (q7, lines7, moves7), (q8, lines8, moves8) = runs
    assert np.array_equal(q7, q8) and np.array_equal(lines7, lines8)
    assert [s.q_start for s in moves7] == [s.q_start for s in moves8] and len(moves7) == 2
    first = np.flatnonzero(lines8 == moves8[0].line)[0]  # the joint move's first sample
    assert tuple(q8[first - 1]) == moves8[0].q_start  # the last solved sample before it, exactly
    assert moves8[1].q_start == moves8[0].q_end  # the second starts where the first ended
    assert math.degrees(moves8[0].q_end[4]) == pytest.approx(60.0, abs=1e-12)
    assert moves8[0].q_end[0] == moves8[0].q_start[0]  # the rail kept


def test_robodk_program_ending_with_the_home_movej(tmp_path: Path) -> None:
    """ex3 (hand-written in the ISG form; RoboDK's KUKA.CNC post ends with such a MoveJ): its
    final #MCS block after the Cartesian lines converts and verifies, ending at N160's joints."""
    kr10 = load_machine("kr10-rail", base="0,0,0,0,0,0")
    src = ROOT / "tests" / "data" / "kukacnc" / "ex3_nested_cs.nc"
    out = tmp_path / "ex3.joint.nc"
    result = convert(src, out, ConvertSettings.build(kr10))
    assert result.ok, result.problems
    values, _ = _rows(out)
    assert values[-1] == pytest.approx([500.0, 90, -60, 100, 0, 50, 0], abs=0.5e-5)  # N160, X1=500
    r = verify(out, src, kr10, **NO_ACC)  # its rail stops within a block into the home MoveJ (auto)
    assert r.passed, r.line()


def _cli(args: list[str]):
    return CliRunner().invoke(main, args)


@pytest.mark.parametrize(("tail", "line", "column", "message"), [
    ("#MCS ON\nG0 X90 Y-60 Z100\n", 4, 1, "needs all of X Y Z A B C (A1..A6): A (A4), B (A5), C (A6) missing"),
    ("#MCS ON\nG0 X90 Y-60 Z100 A0 B150 C0\n", 4, 21, "A5 150.0000 deg is beyond its range -120.0000..120.0000 deg"),
    ("#MCS ON\nG0 X90 Y-60 Z100 A0 B50 C0 X1=9000\n", 4, 28, "E1 9000.0000 mm is beyond its range 0.0000..8500.0000"),
    ("#MCS ON\nG91 G0 X1 Y0 Z0 A0 B0 C0\n", 4, 1, "G91 joint increments after Cartesian motion"),
    ("#MCS ON\nG0 X90 Y-60 Z100 A0 B50 C0\n#MCS OFF\nG1 X100 F1000\n", 6, 1,
     "Y Z A B C unknown: the pose after the joint move on line 4 is unknown while reading"),
    ("#MCS ON\nG0 X90 Y-60 Z100 A0 B50 C0\n#MCS OFF\nG2 X10 Y10 Z10 A0 B0 C0 I5 J0 F1000\n", 6, 1,
     "an arc right after a joint move"),
])
def test_bad_joint_moves_after_motion_are_located(tmp_path: Path, tail: str, line: int, column: int,
                                                  message: str) -> None:
    src = tmp_path / "bad.nc"
    src.write_text("G1 X0 Y100 Z229.8433 A90 B0 C180 F1000\n#CS OFF ALL\n" + tail)
    res = _cli(["convert", str(src), "-o", str(tmp_path / "out.nc"), "-q"])
    assert res.exit_code == 2, res.output
    assert f"{src}:{line}:{column}: " in res.output and message in res.output, res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "out.nc").exists()


def test_check_plans_up_to_the_move_and_tune_refuses_it(m, converted) -> None:
    src, _, _ = converted
    res = _cli(["check", str(src)])
    assert res.exit_code == 0, res.output
    assert "up to line 7 (a joint move after Cartesian motion" in res.output
    res = _cli(["tune", str(src), "--budget", "10"])
    assert res.exit_code == 2 and f"{src}:7:4: tune: a joint move (#MCS) after Cartesian motion" in res.output, \
        res.output


def test_status_and_html_of_the_joint_moves(m, converted, tmp_path: Path) -> None:
    """--status has a row per joint move (convert from the solved samples, verify from the written
    blocks, the same lines), --html writes its page."""
    pytest.importorskip("plotly")
    src, _, _ = converted
    out = tmp_path / "cell.nc"
    res = _cli(["convert", str(src), "-o", str(out), "--status", str(tmp_path / "c.csv"),
                "--html", str(tmp_path / "c.html"), "-q"])
    assert res.exit_code == 0, res.output
    res = _cli(["verify", str(out), "--against", str(src), "--status", str(tmp_path / "v.csv"),
                "--no-accelerations"])  # NO_ACC: auto's rail into the joint move
    assert res.exit_code == 0, res.output
    rows = {}
    for name in ("c", "v"):
        text = (tmp_path / f"{name}.csv").read_text().splitlines()
        head = text[0].split(",")
        rows[name] = {int(r.split(",")[0]): dict(zip(head, r.split(","))) for r in text[1:]}
    assert {5, 7, 8, 11, 12} <= set(rows["c"]) & set(rows["v"])  # the motion lines (the dwell: convert only)
    # the joint moves, A4's peak speed as a fraction of its 90 deg/s: line 7 (60 deg) cruises at
    # the limit (the status classes that as reaching it); line 8 (5 deg < v^2 / a = 27 deg) is a
    # triangle peaking at sqrt(a D) = sqrt(300 * 5) deg/s
    for name in ("c", "v"):
        assert float(rows[name][7]["speed_A4"]) == pytest.approx(1.0, abs=1e-3)
        assert float(rows[name][8]["speed_A4"]) == pytest.approx(math.sqrt(300 * 5) / 90, abs=0.01)
        assert rows[name][8]["status"] == "ok"
        assert float(rows[name][7]["duration_s"]) == pytest.approx(0.9667, abs=5e-3)
    assert (tmp_path / "c.html").stat().st_size > 1_000_000


def test_verify_refuses_without_a_written_block_at_the_move_start(m, converted_trapezoid, tmp_path: Path) -> None:
    """The blocks around the joint move's start merged into one (the same total time): verify has no
    written posture at the move's planned start and says so at the move's source line (exit 2; the
    trapezoid law's program, whose block times verify plans)."""
    src, out, _ = converted_trapezoid
    values, dt = _rows(out)
    k0, _ = _joint_move(values)
    lines = out.read_text().splitlines()
    motion = [i for i, line in enumerate(lines) if " E1=" in line]
    gone = range(k0 - 2, k0 + 3)
    keep = motion[k0 + 3]
    total = sum(dt[k] for k in gone) + dt[k0 + 3]
    lines[keep] = re.sub(r"\bF[0-9.]+", f"F{60.0 / total:.8f}", lines[keep])
    merged = tmp_path / "merged.nc"
    merged.write_text("\n".join(line for i, line in enumerate(lines) if i not in {motion[k] for k in gone}) + "\n")
    res = _cli(["verify", str(merged), "--against", str(src)])
    assert res.exit_code == 2, res.output
    assert f"{src}:7:4: the joint move (#MCS) after Cartesian motion starts from the posture" in res.output
    assert "no block within half an IPO cycle" in res.output and "Traceback" not in res.output


def test_a_dwell_after_a_joint_move_away_from_the_preferred_posture_leaves_the_axes_standing(m, tmp_path: Path) -> None:
    """A joint move to A1 35 deg (away from the preferred 90), then a dwell: the tool stands, and
    the null-space pull, per unit of path length, stands with it (it used to turn A1 back and move
    the rail during the dwell). By Pinocchio's FK of the written values: wherever two consecutive
    blocks have the same TCP position, no axis moves between them (beyond the written rounding);
    the pull does its work once the path moves again, and the emitted check and verify pass."""
    src = tmp_path / "dwell.nc"
    src.write_text("N1 G90\nN2 #MCS ON\nN3 G00 X90.0 Y-60.0 Z100.0 A0.0 B50.0 C0.0\nN4 #MCS OFF\n"
                   "N5 G01 X1400.0 Y0.0 Z900.0 A0.0 B90.0 C0.0 F6000\nN6 G01 X1500.0 F6000\n"
                   "N7 #MCS ON\nN8 G00 X35.0 Y-60.0 Z100.0 A0.0 B50.0 C0.0\nN9 #MCS OFF\n"
                   "N10 G04 X0.5\nN11 G01 X1500.0 Y0.0 Z900.0 A0.0 B90.0 C0.0 F6000\nN12 M30\n")
    out = tmp_path / "dwell.joint.nc"
    r = convert(src, out, ConvertSettings.build(report=tmp_path / "r.json", rail="auto"))  # the null space moves
    assert r.report["emitted"]["position_dev_mm_max"] <= 0.01, r.report["emitted"]
    v = verify(out, src, m)
    assert v.path_ok and v.coverage_ok, v.line()
    names = [a.name for a in m.axes]
    values = np.array([[float(w[n]) for n in names] for w in
                       (dict(re.findall(r"([A-Z][A-Z0-9_]*)=(-?[0-9.]+)", ln))
                        for ln in out.read_text().splitlines() if ln.startswith("N"))])
    P, _ = m.fk_batch(m.from_output(values))
    standing = np.linalg.norm(np.diff(P, axis=0), axis=1) < 1e-6  # the TCP the same at both blocks
    moves = np.abs(np.diff(values, axis=0)).max(axis=1) > 2e-5  # beyond 2 x the last written digit
    assert standing.sum() >= 1 and not np.any(standing & moves)


DWELL_PROGRAM = ("N1 G90\nN2 #MCS ON\nN3 G00 X90.0 Y-60.0 Z100.0 A0.0 B50.0 C0.0\nN4 #MCS OFF\n"
                 "N5 G01 X1400.0 Y0.0 Z900.0 A0.0 B90.0 C0.0 F6000\nN6 G01 X1500.0 F6000\n"
                 "N7 #MCS ON\nN8 G00 X35.0 Y-60.0 Z100.0 A0.0 B50.0 C0.0\nN9 #MCS OFF\n"
                 "N10 G04 X0.5\nN11 G01 X1500.0 Y0.0 Z900.0 A0.0 B90.0 C0.0 F6000\nN12 M30\n")


def test_verify_finds_the_joint_move_start_of_an_optimal_law_program_by_its_joints(m, tmp_path: Path) -> None:
    """The optimal law retimes the Cartesian motion before the joint move N8 (--rail auto: the
    written program reaches the move's start 0.1 s away from the trapezoid law's time), so verify
    cannot take the move's start posture at its planned time: it takes the block where the written
    joint-space line to the programmed joints begins (_joint_move's rule here, by the file). The
    program passes verify; the same program with one block in the middle of the move pushed 0.5 deg
    off that line in A2 fails the path check."""
    src = tmp_path / "dwell.nc"
    src.write_text(DWELL_PROGRAM)
    out = tmp_path / "dwell.joint.nc"
    assert convert(src, out, ConvertSettings.build(m, rail="auto", time_law="optimal")).ok
    trap = tmp_path / "dwell.trapezoid.nc"
    assert convert(src, trap, ConvertSettings.build(m, rail="auto", time_law="trapezoid")).ok
    target = [35.0, -60.0, 100.0, 0.0, 50.0, 0.0]
    starts = []
    for path in (out, trap):
        values, dt = _rows(path)
        k1 = int(np.flatnonzero(np.all(np.abs(values[:, 1:] - target) < 0.5e-5, axis=1))[0])
        k0 = k1 - 1
        d = values[k1 - 1] - values[k1]
        d /= np.linalg.norm(d)
        while k0 > 0:
            r = values[k0 - 1] - values[k1]
            if np.linalg.norm(r - (r @ d) * d) > 1e-3 + 1e-5 * np.linalg.norm(r):
                break
            d = r / np.linalg.norm(r)
            k0 -= 1
        starts.append(float(np.cumsum(dt)[k0]))
    assert abs(starts[0] - starts[1]) > 0.05  # the written times of the move's start differ
    r = verify(out, src, m)
    assert r.passed and r.coverage_ok and r.position_max_mm <= 0.01, r.line()
    values, _ = _rows(out)
    k1 = int(np.flatnonzero(np.all(np.abs(values[:, 1:] - target) < 0.5e-5, axis=1))[0])
    lines = out.read_text().splitlines()
    motion = [i for i, line in enumerate(lines) if " E1=" in line]
    i = motion[k1 - 100]  # within the move (its 55 deg of A1 take over a second)
    lines[i] = re.sub(r"A2=(-?[0-9.]+)", lambda mt: f"A2={float(mt.group(1)) + 0.5:.5f}", lines[i])
    bent = tmp_path / "bent.nc"
    bent.write_text("\n".join(lines) + "\n")
    r = verify(bent, src, m)
    assert not r.path_ok and r.position_max_mm > 1.0, r.line()


@pytest.mark.parametrize("law", ["trapezoid", "optimal"])
def test_krl_joint_moves_come_to_rest_before_the_dwell(m, converted, tmp_path: Path, law: str) -> None:
    """krl (its S-curve on): the joint move NEXT (A4 alone, 60 -> 65 deg, right before the dwell)
    is jerk-limited as its Cartesian blocks are, so the spline block ends with the acceleration
    ramped down and the last target arrives slowly enough to stop in one IPO cycle (verify's rest
    check, accelerations in the verdict). Its duration from the closed form: a rest-to-rest move
    of D = 5 deg that reaches neither A4's acceleration nor its speed is four jerk phases,
    D = 2 J tj^3, T = 4 (D / (2 J))^(1/3), with J = A4's max_jerk read from the machine TOML here
    (a trapezoid in time lasts 2 sqrt(D / a) = 0.258 s instead)."""
    import tomllib

    src, _, _ = converted
    out = tmp_path / "mcs_cell.src"
    result = convert(src, out, ConvertSettings.build(m, dialect="krl", time_law=law))
    assert result.ok, result.problems
    r = verify(out, src, m)
    assert r.passed and r.stop.ok, r.line()
    axes = {a["name"]: a for a in tomllib.loads(m.toml_path.read_text())["axes"]}
    jerk = float(axes["A4"].get("max_jerk", axes["A4"]["max_acceleration"] / 0.1))
    acc, speed = float(axes["A4"]["max_acceleration"]), float(axes["A4"]["max_speed"])
    D = NEXT[3] - PARK[3]
    tj = (D / (2.0 * jerk)) ** (1.0 / 3.0)
    assert jerk * tj < acc and jerk * tj * tj < speed  # neither limit reached: the four-phase form holds
    text = "".join(p.read_text() for p in sorted(tmp_path.glob("*_0*.src")))  # the motion modules
    block = re.search(r"A4 60\.00000[^\n]*\n  TIME_BLOCK START\n(.*?)TIME_BLOCK END = ([0-9.]+)", text, re.S)
    assert block is not None
    assert float(block.group(2)) == pytest.approx(4.0 * tj, abs=2e-6)
