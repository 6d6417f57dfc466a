"""``--rail plan``: the rail planned before the arm. Expectations from the geometry by hand.

kr500-rail (tests/unit/solver/test_rail.py's frame): the rail runs along world +x; the program frame sits at
world (1.0, -2.0, 0.6) m unrotated, so a tool at program (X, 0, 0) is 2.0 m beside the rail line
and level with rail value X + 1000 mm. The arm reaches at most 0.5 + 1.3 + sqrt(1.025^2 + 0.055^2)
= 2.8265 m from the A1 axis (the stretched arm), so with the tool 2.0 m beside the rail the wrist
can be at most sqrt(2.8265^2 - 2.0^2) = 1.997 m ahead of or behind the carriage: a tool line of
length L along the rail needs at least L - 2 * 1997 mm of rail travel, whatever the plan.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.pipeline import InputOptions, read_program, sample
from redundpost.solver.railplan import ReachMap, plan_rail

ROOT = Path(__file__).resolve().parents[3]
REACH_M = 0.5 + 1.3 + math.hypot(1.025, 0.055)


def convert(tmp_path: Path, text: str, *args: str) -> tuple[object, dict | None, np.ndarray | None, np.ndarray | None]:
    """(CLI result, report, written E1 values mm, block times s) of a --rail plan conversion."""
    src = tmp_path / "p.nc"
    src.write_text(text)
    out, rep = tmp_path / "p.joint.nc", tmp_path / "p.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--rail", "plan", *args])
    if res.exit_code != 0:
        return res, None, None, None
    rail, dt = [], []
    for line in out.read_text().splitlines():
        if "E1=" not in line:
            continue
        rail.append(float(line.split("E1=")[1].split()[0]))
        dt.append(60.0 / float(line.rsplit("F", 1)[1]) if " F" in line else 0.0)
    return res, json.loads(rep.read_text()), np.array(rail), np.array(dt)


def test_a_program_one_rail_position_reaches_keeps_the_rail_still(tmp_path: Path) -> None:
    # back and forth over 500 mm beside the rail: far inside the corridor's 3.9 m
    text = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 X500 F6000\nN40 G1 X0\nN50 G1 X500\nN60 M30\n"
    res, rep, rail, _ = convert(tmp_path, text)
    assert res.exit_code == 0, res.output
    assert np.all(rail == rail[0])  # the written rail never moves
    assert rep["rail"]["strategy"] == "plan" and rep["rail"]["travel_mm"] == 0.0
    assert rep["rail"]["reversals"] == 0 and rep["rail"]["corridor_travel_mm"] == 0.0


def test_a_long_line_along_the_rail_travels_what_the_reach_demands_once_and_at_rest_at_both_ends(tmp_path: Path) -> None:
    length_mm = 7000.0
    text = f"N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 X{length_mm:.0f} F12000\nN40 M30\n"
    res, rep, rail, dt = convert(tmp_path, text)
    assert res.exit_code == 0, res.output
    travel = float(np.abs(np.diff(rail)).sum())
    bound = length_mm - 2000.0 * math.sqrt(REACH_M ** 2 - 2.0 ** 2)
    assert bound <= travel <= length_mm  # at least what the reach demands, never more than the tool travels
    assert rep["rail"]["corridor_travel_mm"] >= bound
    steps = np.diff(rail)
    assert np.all(steps >= -0.5e-4)  # one way: no reversal (to the written rounding)
    # at rest at both ends: the first and last written steps move the rail by at most the rounding
    # of a rail that accelerates at 1 m/s^2 (the plan's share of 2 m/s^2) for one 4 ms cycle
    assert abs(steps[0]) <= 0.5 * 1.0 * 0.004 ** 2 * 1e3 + 1e-4 and abs(steps[-1]) <= 0.5 * 1.0 * 0.004 ** 2 * 1e3 + 1e-4
    # speeds and accelerations by finite differences of the written file, within the rail's limits
    v = steps[1:] / dt[2:]  # mm/s between blocks (block 0 is the G0)
    a = np.diff(v) / (0.5 * (dt[2:-1] + dt[3:]))
    assert np.max(np.abs(v)) <= 2500.0 and np.max(np.abs(a)) <= 2000.0 * (1 + 1e-6) + 2 * 1e-4 / 0.004 ** 2


def test_verify_passes_the_planned_samples_with_accelerations(tmp_path: Path) -> None:
    for name in ("ring-chamfer", "kukacnc-cell"):
        src = ROOT / "samples" / f"{name}.nc"
        out = tmp_path / f"{name}.joint.nc"
        res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", "plan", "-q"])
        assert res.exit_code == 0, res.output
        res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--accelerations"])
        assert res.exit_code == 0 and "PASS" in res.output, res.output


def test_the_corridor_holds_the_home_rail_and_not_a_rail_out_of_reach() -> None:
    m = load_machine()
    reach = ReachMap(m)
    # the tool-down pose at program (0, 0, 0): level with rail value 1.0 m, 2.0 m beside it
    R = np.array([[[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]])  # A90 B0 C180
    grid = np.array([1.0, 1.0 + 1.9, 1.0 + 2.1, 1.0 - 2.1, 6.0])
    ok = reach.corridor(np.zeros((1, 3)), R, grid)[0]
    assert ok[0]  # level with the tool: reachable
    assert not ok[2] and not ok[3] and not ok[4]  # beyond sqrt(2.8265^2 - 2^2) = 1.997 m ahead or behind


def test_no_rail_position_reaches_is_an_error_at_the_line(tmp_path: Path) -> None:
    # Y = -3000 mm puts the tool 5 m from the rail line, beyond the 2.83 m reach wherever the rail is
    res, _, _, _ = convert(tmp_path, "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 Y-3000 F6000\nN40 M30\n")
    assert res.exit_code in (1, 2) and "Traceback" not in res.output
    assert ":3:" in res.output or "line 3" in res.output, res.output


def test_a_joint_move_after_cartesian_motion_is_refused_with_the_way_out(tmp_path: Path) -> None:
    text = ("N1 G90\nN2 #MCS ON\nN3 G00 X90 Y-60 Z100 A0 B50 C0\nN4 #MCS OFF\nN5 G01 X40 Y0 Z0 F6000\n"
            "N6 #MCS ON\nN7 G00 X90 Y-60 Z100 A0 B50 C0\nN8 #MCS OFF\nN9 M30\n")
    res, _, _, _ = convert(tmp_path, text)
    assert res.exit_code == 2 and "--rail auto" in res.output and "Traceback" not in res.output, res.output


def test_the_plan_lies_in_its_corridor_and_holds_its_share_of_the_rails_acceleration() -> None:
    m = load_machine()
    src = ROOT / "samples" / "wing-edge.nc"
    plan = plan_rail(sample(read_program(src, None, m, InputOptions(), runs=True), m), m, 0.5, m.ipo_s)
    v = np.diff(plan.r) / np.diff(plan.t)
    a = np.diff(v) / (0.5 * (plan.t[2:] - plan.t[:-2]))
    rail = next(ax for ax in m.axes if ax.kind == "prismatic")
    assert np.max(np.abs(v)) <= 0.5 * rail.max_speed
    assert np.max(np.abs(a)) <= 0.5 * rail.max_acc * 1.05  # the moving averages' bound, on the plan's own grid
    assert 1.0 < plan.bound_travel_m <= plan.travel_m + 1e-9  # the wing's 6 m edge needs the rail


@pytest.mark.parametrize("text", ["plan=3"])
def test_plan_takes_no_number(text: str) -> None:
    from redundpost.errors import UsageError
    from redundpost.solver.rail import RailStrategy

    with pytest.raises(UsageError, match="takes no number"):
        RailStrategy.parse(text)


def test_a_full_circle_converted_with_the_planned_rail_verifies(tmp_path: Path) -> None:
    text = ("G90 G21 G94 G17\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G1 X100 F6000\nN30 G3 X100 Y0 I0 J40\n"
            "N40 G1 X200\nM30\n")
    res, _, _, _ = convert(tmp_path, text)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(tmp_path / "p.joint.nc"), "--against", str(tmp_path / "p.nc")])
    assert res.exit_code == 0, res.output


# --- the default: plan, falling back to auto -----------------------------------------------------

def _default(tmp_path: Path, src: Path, *args: str) -> tuple[object, dict, str]:
    """(CLI result, report, written program text) of a conversion without --rail."""
    out, rep = tmp_path / "d.joint.nc", tmp_path / "d.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "-q", *args])
    return res, json.loads(rep.read_text()), out.read_text()


def test_the_default_is_the_planned_rail(tmp_path: Path) -> None:
    """The line along the rail: the arm reaches all of it from the home rail (the corridor's
    least travel is 0), so the default's planned rail stands still, and the header says plan."""
    res, rep, text = _default(tmp_path, ROOT / "samples" / "line.nc")
    assert res.exit_code == 0, res.output
    assert rep["rail"]["strategy"] == "plan" and rep["rail"]["travel_mm"] == 0.0
    assert "(rail: plan)" in text.splitlines()[:12]


def test_the_default_falls_back_to_auto_where_no_plan_can_be_made(tmp_path: Path) -> None:
    """A KUKA.CNC joint move after Cartesian motion: --rail plan refuses it (exit 2, the test
    above); the default converts it with auto, says so in the report's rail strategy, writes no
    rail line (auto's header), and the program verifies."""
    src = tmp_path / "p.nc"
    src.write_text("N1 G90\nN2 #MCS ON\nN3 G00 X90 Y-60 Z100 A0 B50 C0\nN4 #MCS OFF\nN5 G01 X40 Y0 Z0 F6000\n"
                   "N6 #MCS ON\nN7 G00 X90 Y-60 Z100 A0 B50 C0\nN8 #MCS OFF\nN9 M30\n")
    res, rep, text = _default(tmp_path, src)
    assert res.exit_code == 0, res.output
    strategy = rep["rail"]["strategy"]
    assert strategy.startswith("auto (plan fell back: p.nc: --rail plan: a joint move after Cartesian motion"), strategy
    assert "corridor_travel_mm" not in rep["rail"] and "(rail:" not in text
    res = CliRunner().invoke(main, ["verify", str(tmp_path / "d.joint.nc"), "--against", str(src)])
    assert res.exit_code == 0, res.output


def test_the_default_falls_back_to_auto_where_the_corridor_is_empty(tmp_path: Path) -> None:
    """The rail's stroke cut to 1200 mm and A1's range to 60 .. 185 deg: the line runs on to
    X 1500, and where it leaves the arm's reach from the stroke's end with A1 in range no rail
    position reaches the tool, so there is no plan; with
    --allow-limits auto converts and reports A1's violation (exit 1, as under --rail auto), the
    report saying why the plan fell back."""
    m = load_machine()
    cell = tmp_path / "cell.toml"
    cell.write_text(Path(m.toml_path).read_text().replace('urdf = "kr500-rail.urdf"', f'urdf = "{m.urdf_path}"')
                    .replace("max = 8500.0", "max = 1200.0").replace("min = -185.0", "min = 60.0"))
    res, rep, _ = _default(tmp_path, ROOT / "samples" / "line.nc", "--machine", str(cell), "--allow-limits")
    assert res.exit_code == 1, res.output
    assert rep["rail"]["strategy"].startswith("auto (plan fell back: ")
    assert "no rail position reaches this pose" in rep["rail"]["strategy"]
    assert rep["limits"]["violations"][0]["axis"] == "A1"
