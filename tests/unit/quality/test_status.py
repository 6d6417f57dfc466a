"""Per-line status: ``convert --status`` and ``verify --status`` tables.

Expected values come from the arm's geometry by hand (the joint table of
../shared/reference/robot-kr500-rail.md and kr10.md, copied below), from the machine's limits, and
from the trapezoid time law by hand; never from the table's own output.
"""

from __future__ import annotations

import re

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import MachineError
from redundpost.machine.model import load_machine
from redundpost.quality.status import ArmGeometry, StatusTable

SAMPLES = Path(__file__).resolve().parents[3] / "samples"
MACHINES = Path(__file__).resolve().parents[3] / "redundpost" / "machine" / "builtin"

# KR 500 R2830 (robot-kr500-rail.md): A1 at z 1.045, A2 0.500 forward, lower arm 1.300,
# forearm to the wrist centre (1.025, 0, -0.055) in A3's frame.
KR500_A2_OFFSET, KR500_LOWER, KR500_FORE = 0.500, 1.300, (1.025, -0.055)
# KR 10 R1100 sixx (kr10.md): A2 0.025 forward, lower arm 0.560, forearm (0.515, 0, +0.035).
KR10_A2_OFFSET, KR10_LOWER, KR10_FORE = 0.025, 0.560, (0.515, 0.035)


def posture(machine, a1=0.0, a2=-90.0, a3=90.0, a4=0.0, a5=30.0, a6=0.0, rail_mm=1000.0) -> np.ndarray:
    q = np.zeros(machine.model.nq)
    q[0] = rail_mm / 1000.0
    q[1:7] = np.radians([a1, a2, a3, a4, a5, a6])
    return q


def rows_of(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def by_line(rows: list[dict[str, str]]) -> dict[int, dict[str, str]]:
    return {int(r["line"]): r for r in rows}


# --- the measures against the geometry by hand -------------------------------------------------


def test_kr500_shoulder_elbow_wrist_and_manipulability_by_hand() -> None:
    """A2 -90 (lower arm up), A3 90 (forearm level): the wrist centre is 500 + 1025 mm in front of
    the A1 axis; the elbow angle from stretched is A3 + atan2(55, 1025); the wrist A5 itself; and
    |det J_arm| is their product with the link lengths (block-triangular Jacobian at the wrist)."""
    m = load_machine("kr500-rail")
    g = ArmGeometry(m).measures(posture(m, a5=30.0)[None])
    shoulder = KR500_A2_OFFSET + KR500_FORE[0]
    assert g["shoulder"][0] == pytest.approx(shoulder, abs=1e-9)
    phi = math.atan2(-KR500_FORE[1], KR500_FORE[0])
    assert abs(g["elbow"][0]) == pytest.approx(abs(math.sin(math.radians(90.0) + phi)), abs=1e-12)
    assert abs(g["wrist"][0]) == pytest.approx(math.sin(math.radians(30.0)), abs=1e-12)
    fore = math.hypot(*KR500_FORE)
    mu = shoulder * KR500_LOWER * fore * abs(math.sin(math.radians(90.0) + phi)) * math.sin(math.radians(30.0))
    assert g["mu"][0] == pytest.approx(mu, rel=1e-9)


@pytest.mark.parametrize("name,fore,lower", [("kr500-rail", KR500_FORE, KR500_LOWER),
                                             ("kr10-rail", KR10_FORE, KR10_LOWER)])
def test_elbow_is_zero_stretched_and_the_sign_flips_across(name: str, fore: tuple, lower: float) -> None:
    """Stretched where the forearm lines up with the lower arm: A3 = atan2(z, x) of the forearm
    offset (x, z) in A3's frame (KR 500: -3.07 deg, its forearm is 55 mm below A3; KR 10: +3.89 deg, 35 mm above)."""
    m = load_machine(name)
    a3 = math.degrees(math.atan2(fore[1], fore[0]))
    g = ArmGeometry(m).measures(np.stack([posture(m, a3=a3 - 1), posture(m, a3=a3), posture(m, a3=a3 + 1)]))
    assert abs(g["elbow"][1]) < 1e-12
    assert g["elbow"][0] * g["elbow"][2] < 0  # the two sides of the stretched arm
    assert abs(g["elbow"][0]) == pytest.approx(math.sin(math.radians(1.0)), abs=1e-12)


def test_kr10_shoulder_by_hand() -> None:
    m = load_machine("kr10-rail")
    g = ArmGeometry(m).measures(posture(m, a5=50.0, rail_mm=500.0)[None])
    assert g["shoulder"][0] == pytest.approx(KR10_A2_OFFSET + KR10_FORE[0], abs=1e-9)
    assert abs(g["wrist"][0]) == pytest.approx(math.sin(math.radians(50.0)), abs=1e-12)


def test_joint_margin_at_a_hand_computed_value() -> None:
    """Rail at 8480 mm of its 0..8500 mm stroke, A3 at 140 of its -100..144 deg range: margins
    20 mm and 4 deg, both inside their warn zones (50 mm, 5 deg); the rail is the worse (20/50
    against 4/5 of its zone)."""
    m = load_machine("kr500-rail")
    table = StatusTable(m)
    q = np.stack([posture(m, a3=140.0, rail_mm=8480.0)] * 2)
    table.feed(q, np.array([0.0, 0.004]), np.array([7, 7]))
    (row,) = table.finish()
    assert (row.margin_axis, row.margin_unit) == ("E1", "mm")
    assert row.margin == pytest.approx(20.0, abs=1e-9)
    assert row.classes["margin"] == "warn"
    table = StatusTable(m)
    table.feed(np.stack([posture(m, a3=140.0)] * 2), np.array([0.0, 0.004]), np.array([7, 7]))
    (row,) = table.finish()
    assert (row.margin_axis, row.classes["margin"]) == ("A3", "warn")
    assert row.margin == pytest.approx(4.0, abs=1e-9)


def test_an_axis_at_exactly_its_speed_is_at_the_limit_not_above_it() -> None:
    """A1 moving 0.4 deg (1 + 1e-9) in one 4 ms step: its max_speed of 100 deg/s but for a
    rounding-sized excess (a joint move timed at max_speed gives 1.0000000000000142); the CSV
    prints 1.0000: warn (above 0.9), not fail; 1 % faster fails. The class is the printed value's."""
    m = load_machine("kr500-rail")
    a1 = next(a for a in m.axes if a.name == "A1")
    assert a1.max_speed * a1.scale == pytest.approx(100.0)
    for step_deg, want in ((0.4 * (1 + 1e-9), "warn"), (0.404, "fail")):
        table = StatusTable(m)
        q0 = posture(m)
        q1 = q0.copy()
        q1[a1.q_index] += math.radians(step_deg)
        table.feed(np.stack([q0, q1]), np.array([0.0, 0.004]), np.array([7, 7]))
        (row,) = table.finish()
        assert row.speed_axis == "A1" and row.classes["speed"] == want, (step_deg, max(row.speed))


def test_a_jump_between_samples_is_a_configuration_change() -> None:
    """A4 and A6 turning 180 deg between two samples (a wrist flip): jump 180 deg, fail (30);
    and, in 4 ms, far above their speeds."""
    m = load_machine("kr500-rail")
    table = StatusTable(m)
    q = np.stack([posture(m), posture(m, a1=0.01), posture(m, a1=0.01, a4=180.0, a6=-180.0)])
    table.feed(q, np.array([0.0, 0.004, 0.008]), np.array([5, 5, 6]))
    rows = {r.line: r for r in table.finish()}
    assert rows[5].jump == pytest.approx(0.01, abs=1e-12) and rows[5].status == "ok"
    assert rows[6].jump == pytest.approx(180.0, abs=1e-9)
    assert rows[6].jump_axis in ("A4", "A6")
    assert rows[6].classes["jump"] == "fail" and rows[6].classes["speed"] == "fail"
    assert rows[6].speed[4] == pytest.approx(180.0 / 0.004 / 90.0, rel=1e-9)  # A4: 90 deg/s


# --- through the commands ----------------------------------------------------------------------


def wrist_program(path: Path) -> Path:
    """Four poses of the arm at the home posture with A5 = 40, 20, -20, -40 deg (TCP by FK): line 4
    drives A5 through 0, lines 3 and 5 keep it at 20 deg or more."""
    m = load_machine("kr500-rail")
    lines = ["G90 G21 G94"]
    for i, a5 in enumerate((40.0, 20.0, -20.0, -40.0)):
        q = m.q_home.copy()
        q[5] = math.radians(a5)
        x, y, z, a, b, c = m.tcp_abc(q)
        lines.append(f"{'G0' if i == 0 else 'G1'} X{x:.4f} Y{y:.4f} Z{z:.4f} A{a:.4f} B{b:.4f} C{c:.4f}"
                     + ("" if i == 0 else " F3000"))
    path.write_text("\n".join(lines + ["M30"]) + "\n")
    return path


@pytest.mark.parametrize("dialect", ["rs274-named", "linuxcnc"])
def test_wrist_singularity_fails_at_exactly_its_line(tmp_path: Path, dialect: str) -> None:
    src = wrist_program(tmp_path / "wrist.nc")
    out, conv, ver = tmp_path / "wrist.out", tmp_path / "c.csv", tmp_path / "v.csv"
    # auto: the rail the poses were made for (the planned rail keeps the wrist away from A5 = 0)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--dialect", dialect, "--status", str(conv),
                                    "--rail", "auto"])
    assert res.exit_code == 0, res.output
    assert "first fail: line 4 (" in res.output and "wrist 0 deg" in res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--status", str(ver)])
    assert res.exit_code == 0, res.output
    assert "status: 3 lines: 2 ok, 0 warn, 1 fail; first fail: line 4" in res.output
    for table in (conv, ver):
        rows = by_line(rows_of(table.read_text()))
        assert sorted(rows) == [3, 4, 5]  # the start (line 2) joins its first move
        assert rows[4]["wrist_class"] == "fail" and float(rows[4]["wrist_deg"]) == 0.0
        assert rows[4]["status"] == "fail"
        for k in (3, 5):  # A5 from 40 to 20 and from -20 to -40
            assert float(rows[k]["wrist_deg"]) == pytest.approx(20.0, abs=0.01)
            assert rows[k]["status"] == "ok"


def test_hostile_written_block_fails_at_its_line_in_verify(tmp_path: Path) -> None:
    """One block of the written arc program gets A2 = -131 deg (range -130..20): verify's table,
    from the written values, fails that line (margin -1 deg exactly, a jump, the speed) and only
    that line."""
    src = SAMPLES / "arc.nc"
    out, table = tmp_path / "arc.joint.nc", tmp_path / "s.csv"
    assert CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q"]).exit_code == 0
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--status", str(table)])
    assert res.exit_code == 0, res.output
    clean = by_line(rows_of(table.read_text()))
    assert sorted(clean) == [4, 5] and all(r["status"] == "ok" for r in clean.values())
    target = int(clean[5]["joint_line"]) + 100
    text = out.read_text().splitlines()
    assert "A2=" in text[target - 1]
    words = text[target - 1].split()
    text[target - 1] = " ".join("A2=-131.00000" if w.startswith("A2=") else w for w in words)
    out.write_text("\n".join(text) + "\n")
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--status", str(table)])
    assert res.exit_code == 1  # the path check fails too
    assert "status: 2 lines: 1 ok, 0 warn, 1 fail; first fail: line 5" in res.output
    rows = by_line(rows_of(table.read_text()))
    assert rows[4]["status"] == "ok"
    bad = rows[5]
    assert bad["status"] == "fail"
    assert (bad["margin_axis"], bad["margin"], bad["margin_class"]) == ("A2", "-1.0000", "fail")
    assert bad["jump_class"] == "fail" and bad["speed_class"] == "fail"


def test_feed_held_back_by_hand(tmp_path: Path) -> None:
    """tests/unit/feedlimit/test_feedlimit.py's rail at 3 m/s against its 2.5 m/s: line 3 (7.9 m from rest to the
    next line's 0.1 m/s at 2 m/s^2) is scaled by lambda = 0.97 / 1.2, speed and acceleration.
    Programmed: 1.5 s up, 1.45 s down, 3.4025 m / 3 m/s cruise = 4.0842 s; held back: the same
    ramps' lengths at lambda^2 * 2 m/s^2 and the cruise at 2.425 m/s = 5.0385 s; reduction
    1 - 4.0842 / 5.0385 = 0.1894. Line 4 runs as programmed. The trapezoid law (its feed plan)."""
    src, out, table = tmp_path / "fast.nc", tmp_path / "fast.joint.nc", tmp_path / "s.csv"
    src.write_text("N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X7000 F180000\n"
                   "N40 G1 X7100 F6000\nN50 M30\n")
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", "offset=0", "--status", str(table),
                                    "--time-law", "trapezoid"])
    assert res.exit_code == 0, res.output
    lam, a = 0.97 / 1.2, 2.0
    plan = 3.0 / a + (3.0 - 0.1) / a + (7.9 - 9.0 / (2 * a) - (9.0 - 0.01) / (2 * a)) / 3.0
    v, a2 = 3.0 * lam, a * lam * lam
    held = v / a2 + (v - 0.1) / a2 + (7.9 - v * v / (2 * a2) - (v * v - 0.01) / (2 * a2)) / v
    rows = by_line(rows_of(table.read_text()))
    assert float(rows[3]["feed_reduction"]) == pytest.approx(1 - plan / held, abs=0.003)
    assert (rows[3]["feed_limited"], rows[3]["feed_class"]) == ("1", "warn")
    assert (rows[4]["feed_reduction"], rows[4]["feed_limited"], rows[4]["feed_class"]) == ("0.0000", "0", "ok")
    # the rail cruises at 97 % of its speed (test_feedlimit.py): above the 90 % warn threshold too
    # the held-back speed is rounded down onto the feed plan's grid (at most 0.2 % slower): 18.9-19.1 %
    warn = re.search(r"first warn: line 3 \(E1 at 97 % of its speed, feed \+(\d+\.\d) % off the programmed\)", res.output)
    assert warn and 18.9 <= float(warn.group(1)) <= 19.1, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--status", str(tmp_path / "v.csv")])
    assert res.exit_code == 0, res.output
    rows = by_line(rows_of((tmp_path / "v.csv").read_text()))
    assert float(rows[3]["feed_reduction"]) == pytest.approx(1 - plan / held, abs=0.003)
    assert rows[3]["feed_limited"] == "1"


def test_status_csv_is_deterministic_and_atomic(tmp_path: Path) -> None:
    src = SAMPLES / "orient.nc"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for target in (a, b):
        res = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "o.nc"), "--status", str(target), "-q"])
        assert res.exit_code == 0, res.output
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text().splitlines()[0].startswith("line,joint_line,t_start_s,duration_s,samples,status,cause,")
    bad = tmp_path / "bad.nc"
    bad.write_text("G90\nG1 X1 Y2 Z3 A0 B0 C0 F100 Q#1\n")
    res = CliRunner().invoke(main, ["convert", str(bad), "-o", str(tmp_path / "x.nc"), "--status", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert not (tmp_path / "x.csv").exists() and not list(tmp_path.glob(".x.csv.*"))
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "o.nc"), "--status", str(src)])
    assert res.exit_code == 2 and "would overwrite the input" in res.output
    res = CliRunner().invoke(main, ["verify", str(tmp_path / "o.nc"), "--against", str(src), "--status", str(src)])
    assert res.exit_code == 2 and "would overwrite" in res.output


# --- the [status] table of the machine TOML ----------------------------------------------------


def variant(tmp_path: Path, table: str) -> Path:
    text = (MACHINES / "kr500-rail.toml").read_text()
    text = text.replace('urdf = "kr500-rail.urdf"', f'urdf = "{(MACHINES / "kr500-rail.urdf").as_posix()}"')
    path = tmp_path / "variant.toml"
    path.write_text(text + "\n" + table)
    return path


def test_status_thresholds_from_the_toml(tmp_path: Path) -> None:
    m = load_machine(variant(tmp_path, "[status]\nwrist_warn_deg = 25.0\nwrist_fail_deg = 15\n"))
    assert m.defaults.status.limits["wrist_deg"] == (25.0, 15.0)
    assert m.defaults.status.limits["speed"] == (0.9, 1.0)  # the loader's default
    table = StatusTable(m)
    table.feed(np.stack([posture(m, a5=20.0)] * 2), np.array([0.0, 0.004]), np.array([3, 3]))
    assert table.finish()[0].classes["wrist"] == "warn"


@pytest.mark.parametrize("table,err", [
    ("[status]\nwrist_warn_deg = 5\nwrist_fail_deg = 6\n", "wrist_fail_deg: must be <= wrist_warn_deg"),
    ("[status]\nspeed_warn = 0.9\nspeed_fail = 0.8\n", "speed_fail: must be >= speed_warn"),
    ("[status]\nwrist_warn = 5\n", "unknown key 'wrist_warn'"),
    ("[status]\nfeed_warn = -1\n", "feed_warn: must be a positive number"),
])
def test_bad_status_thresholds_are_refused(tmp_path: Path, table: str, err: str) -> None:
    with pytest.raises(MachineError, match=err):
        load_machine(variant(tmp_path, table))


def test_allow_limits_run_fails_its_line_by_the_written_overshoot(tmp_path: Path) -> None:
    """tests/unit/solver/test_objectives.py's tilt (B-76 C215 from the tool-down start) runs A5 past its
    120 deg limit; with --allow-limits the program is written, and the status fails line 3 on
    A5 with the margin 120 deg minus the largest A5 of the written program."""
    src, out, table = tmp_path / "tilt.nc", tmp_path / "tilt.joint.nc", tmp_path / "s.csv"
    src.write_text("N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 B-76 C215 F3000\nN40 M30\n")
    # --rail auto: the CLIK's own rail lets A5 pass its limit (the default's planned rail stands
    # where the arm keeps A5 within its range, its margin relaxed)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--allow-limits", "--rail", "auto",
                                    "--status", str(table)])
    assert res.exit_code == 1, res.output  # the verdict reports the violation
    a5 = [float(w[3:]) for line in out.read_text().splitlines() for w in line.split() if w.startswith("A5=")]
    (row,) = rows_of(table.read_text())
    assert (row["line"], row["status"], row["margin_axis"], row["margin_class"]) == ("3", "fail", "A5", "fail")
    # the status prints 4 decimals, the program 5: within half a unit of each
    assert float(row["margin"]) == pytest.approx(120.0 - max(a5), abs=0.5e-4 + 0.5e-5)
    assert float(row["margin"]) < 0


@pytest.mark.parametrize("name", ["kr500-rail", "kr10-rail"])
def test_batch_measures_are_pinocchios_per_sample(name: str) -> None:
    """The measures from the packed chain's joint placements (all samples at once) against those
    from Pinocchio's computeJointJacobians per sample (the path a model outside the packed chain
    takes), on random postures within the ranges and on postures through the wrist and elbow
    singularities: the same to 1e-12 (sines, m, m^3)."""
    m = load_machine(name)
    geo = ArmGeometry(m)
    assert geo.chain is not None
    rng = np.random.default_rng(3)
    lo, hi = m.model.lowerPositionLimit, m.model.upperPositionLimit
    Q = np.vstack([rng.uniform(lo, hi, (200, len(lo))),
                   np.stack([posture(m, a5=a5) for a5 in (-1e-9, 0.0, 1e-9, 30.0)])])
    batch = geo.measures(Q)
    reference = geo._measures(*geo._pinocchio(Q))
    for key in ("mu", "wrist", "elbow", "shoulder", "shoulder_sign"):
        np.testing.assert_allclose(batch[key], reference[key], rtol=0, atol=1e-12, err_msg=key)
    assert np.min(np.abs(batch["wrist"][-3:-1])) < 1e-12  # at A5 = 0: through the wrist singularity
