"""``--rail plan``: the rail planned before the arm. Expectations from the geometry by hand.

kr500-rail (tests/unit/solver/test_rail.py's frame): the rail runs along world +x; the program frame sits at
world (1.0, -2.0, 0.6) m unrotated, so a tool at program (X, 0, 0) is 2.0 m beside the rail line
and level with rail value X + 1000 mm. The arm reaches at most 0.5 + 1.3 + sqrt(1.025^2 + 0.055^2)
= 2.8265 m from the A1 axis (the stretched arm), so with the tool 2.0 m beside the rail the wrist
can be at most sqrt(2.8265^2 - 2.0^2) = 1.997 m ahead of or behind the carriage: a tool line of
length L along the rail needs at least L - 2 * 1997 mm of rail travel, whatever the plan.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import subprocess
import sys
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


JOINT_MOVE = ("N1 G90\nN2 #MCS ON\nN3 G00 X90 Y-60 Z100 A0 B50 C0\nN4 #MCS OFF\nN5 G01 X40 Y0 Z0 F12000\n"
              "N6 G01 X6000\nN7 #MCS ON\nN8 G00 X90 Y-60 Z100 A0 B50 C0 X1=3000\nN9 #MCS OFF\n"
              "N10 G01 X1000 Y0 Z0\nN11 M30\n")
"""A KUKA.CNC program with a joint move after Cartesian motion: the tool runs 6 m along the rail
(program x from 40 to 6000 mm is rail value 1040 .. 7000, beyond the 2 x 1997 mm the arm reaches
from one rail position), then an #MCS move takes the rail to X1 = 3000 mm, and the tool goes back
5 m. E1 rises to its highest while the tool goes out, and falls while the joint move takes it back
to 3000: the joint move begins where the written E1 first falls after its highest."""


def _written(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(E1 mm, block times s) of a written rs274-named program."""
    rail, dt = [], []
    for line in path.read_text().splitlines():
        if "E1=" in line:
            rail.append(float(line.split("E1=")[1].split()[0]))
            dt.append(60.0 / float(line.rsplit("F", 1)[1]) if " F" in line else 0.0)
    return np.array(rail), np.array(dt)


def test_a_joint_move_after_cartesian_motion_is_planned_at_rest_where_it_starts(tmp_path: Path) -> None:
    res, rep, rail, dt = convert(tmp_path, JOINT_MOVE)
    assert res.exit_code == 0, res.output
    assert rep["rail"]["strategy"] == "plan"
    top = int(np.argmax(rail))
    assert rail[top] >= 7000.0 - 1997.0 - 1.0  # the reach demands the rail out there
    falls = top + int(np.flatnonzero(np.diff(rail[top:]) < -1e-3)[0])  # the joint move's first block
    assert abs(rail[-1] - 3000.0) < 3000.0  # (the tool's return keeps it inside the stroke)
    # at rest where the joint move starts: the speed into that block is one a rail stops from
    # within one 4 ms IPO cycle at its 2000 mm/s^2 (verify's last-block rule), and before it at rest
    v = np.diff(rail[:falls + 1]) / dt[1:falls + 1]
    assert np.all(np.abs(v[-5:]) <= 2000.0 * 0.004), v[-5:]
    out = tmp_path / "p.joint.nc"
    ver = CliRunner().invoke(main, ["verify", str(out), "--against", str(tmp_path / "p.nc")])
    assert ver.exit_code == 0 and "PASS" in ver.output, ver.output
    # the same program under --rail auto: its null-space motion is per unit of path length, so it
    # too is at rest where the tool stops for the joint move, and verify passes it
    auto = tmp_path / "auto.nc"
    res = CliRunner().invoke(main, ["convert", str(tmp_path / "p.nc"), "-o", str(auto), "--rail", "auto", "-q"])
    assert res.exit_code == 0, res.output
    ver = CliRunner().invoke(main, ["verify", str(auto), "--against", str(tmp_path / "p.nc")])
    assert ver.exit_code == 0 and "PASS" in ver.output, ver.output
    # and the rest check above is not vacuous: the rail came into that rest from speed
    assert np.abs(v).max() > 10 * 2000.0 * 0.004, np.abs(v).max()


def test_the_rail_rests_through_a_dwell_and_at_a_stop_junction(tmp_path: Path) -> None:
    """A 6 m line along the rail in three parts, a 0.5 s dwell after the first and a square corner
    (10 mm aside, a junction the corner rule stops at) after the second: the rail must move (6 m
    is beyond one rail position's reach), and while the tool dwells every axis stands still: the
    written dwell is one block of 0.5 s (G93 F = 60 / 0.5 = 120) whose axis words are those of
    the block before it, and the rail comes into it at rest. At the corner, the written block
    nearest program (4500, 0, 0) mm by Pinocchio's FK of its joint values, the rail is at rest
    too (its speed into and out of that block one it stops from within one 4 ms IPO cycle)."""
    text = ("N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 X2500 F12000\nN40 G4 P0.5\n"
            "N50 G1 X4500\nN60 G1 Y-10\nN70 G1 X6000\nN80 M30\n")
    res, rep, rail, dt = convert(tmp_path, text)
    assert res.exit_code == 0, res.output
    assert rep["rail"]["travel_mm"] > 1000.0
    blocks = [ln for ln in (tmp_path / "p.joint.nc").read_text().splitlines() if "E1=" in ln]
    dwell = next(i for i, ln in enumerate(blocks) if ln.endswith(" F120.00000"))

    def words(ln: str) -> str:
        return ln.split(" ", 2)[2].rsplit(" F", 1)[0]
    assert words(blocks[dwell]) == words(blocks[dwell - 1])
    v = np.diff(rail) / np.where(dt[1:] > 0, dt[1:], np.inf)
    assert np.all(np.abs(v[dwell - 5:dwell]) <= 2000.0 * 0.004), v[dwell - 5:dwell]
    m = load_machine()
    names = [a.name for a in m.axes]
    values = np.array([[float(w) for w in re.findall(r"=(-?[0-9.]+)", words(ln))] for ln in blocks])
    assert values.shape[1] == len(names)
    P, _ = m.fk_batch(m.from_output(values))
    corner = int(np.argmin(np.linalg.norm(P - [4.5, 0.0, 0.0], axis=1)))
    assert np.linalg.norm(P[corner] - [4.5, 0.0, 0.0]) < 1e-5
    assert np.all(np.abs(v[corner - 3:corner + 2]) <= 2000.0 * 0.004), v[corner - 3:corner + 2]
    ver = CliRunner().invoke(main, ["verify", str(tmp_path / "p.joint.nc"), "--against", str(tmp_path / "p.nc")])
    assert ver.exit_code == 0 and "PASS" in ver.output, ver.output


def test_the_small_arm_on_its_rail_ends_the_line_at_rest(tmp_path: Path) -> None:
    """kr10-rail on samples/line.nc: the arm reaches the whole 1.5 m line from one rail position
    (the corridor's least travel is 0), so the planned rail stands still, and the program ends at
    rest, which verify's last-block check asks (E1 within 1000 mm/s^2 x 4 ms = 4 mm/s)."""
    src = ROOT / "samples" / "line.nc"
    out, rep = tmp_path / "l.nc", tmp_path / "l.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--machine",
                                    "kr10-rail", "-q"])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["rail"]["strategy"] == "plan" and report["rail"]["corridor_travel_mm"] == 0.0
    assert report["rail"]["travel_mm"] == 0.0
    rail, _ = _written(out)
    assert np.all(rail == rail[0])
    ver = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--machine", "kr10-rail"])
    assert ver.exit_code == 0 and "PASS" in ver.output, ver.output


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


def _page_data(page: Path) -> dict:
    import re as _re

    text = page.read_text()
    blob = _re.search(r'<script id="report-data" type="application/json">(.*?)</script>', text, _re.S).group(1)
    return json.loads(blob.replace("<\\/", "</"))


def _floats(column) -> np.ndarray:
    """A plotly figure column: a list, or a typed array {"dtype", "bdata": base64}."""
    import base64

    if isinstance(column, dict):
        return np.frombuffer(base64.b64decode(column["bdata"]), dtype=np.dtype(column.get("dtype", "f8"))).astype(float)
    return np.asarray(column, dtype=float)


def test_the_html_page_draws_the_corridor_and_the_rail_through_it(tmp_path: Path) -> None:
    """samples/line.nc (the tool from program x 0 to 1500 mm, 2.0 m beside the rail, which puts
    it level with rail value x + 1000): the arm reaches at most 1997 mm ahead of or behind the
    carriage (the module docstring), so the corridor drawn at the start lies within
    1000 -+ 1997 mm (and the stroke from 0) and at the end within 2500 -+ 1997 mm; the rail's path
    drawn lies inside the corridor, and the numbers name the corridor's least travel."""
    src = ROOT / "samples" / "line.nc"
    page = tmp_path / "l.html"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "l.nc"), "--html", str(page), "-q"])
    assert res.exit_code == 0, res.output
    fig = _page_data(page)["plots"]["rail"]
    lowest, highest, path = fig["data"]
    t_c, lo, hi = _floats(lowest["x"]), _floats(lowest["y"]), _floats(highest["y"])
    t_p, r = _floats(path["x"]), _floats(path["y"])
    assert t_c[0] == 0.0 and np.all(lo <= hi)
    assert lo[0] >= 0.0 and hi[0] <= 1000.0 + 1997.0
    assert lo[-1] >= 2500.0 - 1997.0 and hi[-1] <= 2500.0 + 1997.0
    assert np.all(r >= np.interp(t_p, t_c, lo) - 0.5) and np.all(r <= np.interp(t_p, t_c, hi) + 0.5)
    assert "the corridor&#x27;s least travel 0.0 mm" in page.read_text()


def test_the_plan_s_spline_slopes_are_scipys_clamped_cubic_spline() -> None:
    """The rail plan's own clamped-spline slopes (a Thomas solve, so a plain convert does not import
    scipy) against scipy's CubicSpline(bc_type="clamped") on random knots: equal to rounding."""
    from scipy.interpolate import CubicSpline

    from redundpost.solver.railplan import _clamped_spline_slopes

    rng = np.random.default_rng(5)
    for n in (3, 4, 7, 50, 400):
        u = np.cumsum(rng.uniform(0.004, 2.0, n))
        r = rng.normal(0.0, 1.0, n)
        want = CubicSpline(u, r, bc_type="clamped")(u[1:-1], 1)
        assert np.allclose(_clamped_spline_slopes(u, r), want, rtol=1e-11, atol=1e-11 * np.abs(want).max())


# A line to program X 9450 mm at Z 50, tool down: the wrist centre (0.35 + 0.29 m above the tool)
# stands at world height 0.6 + 0.05 + 0.64 = 1.29 m, 0.245 m above the A2 axis (1.045 m), and
# 2.0 m beside the rail line; the stretched arm (1.3 + hypot(1.025, 0.055) m from A2, A2 0.5 m
# from A1) puts it at most 0.5 + sqrt(L^2 - 0.245^2) = 2.8135 m from the A1 axis, so at most
# sqrt(2.8135^2 - 2.0^2) = 1.979 m ahead of the carriage. The tool ends at world x 10.45 m: the
# rail must end at 10450 - 1979 = 8471 mm or beyond, 29 mm short of its 8500 mm stroke's end,
# the arm nearly stretched (inside the reach map's 3 % margins and erosion no rail position is).
STROKE_END_LINE = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z50 A90 B0 C180\nN30 G1 X{x:.0f} F6000\nN40 M30\n"


def _stretched_ahead_m(z_mm: float) -> float:
    """How far ahead of the A1 axis the stretched arm puts the tool-down wrist (m) at program Z."""
    arm = 1.3 + math.hypot(1.025, 0.055)
    dz = 0.6 + z_mm / 1000.0 + 0.35 + 0.29 - 1.045
    return math.sqrt((0.5 + math.sqrt(arm ** 2 - dz ** 2)) ** 2 - 2.0 ** 2)


def test_a_pose_at_the_stroke_end_the_margins_refuse_is_planned_with_them_relaxed(tmp_path: Path) -> None:
    src = tmp_path / "p.nc"
    src.write_text(STROKE_END_LINE.format(x=9450))
    res, rep, text = _default(tmp_path, src)
    assert res.exit_code == 0, res.output
    assert rep["rail"]["strategy"] == "plan"  # the plan stands: no fallback to auto
    assert any(w.startswith("p.nc:3: --rail plan:") and "relaxes the margins" in w for w in rep["warnings"])
    rail, _ = _written(tmp_path / "d.joint.nc")
    least_mm = 9450.0 + 1000.0 - 1000.0 * _stretched_ahead_m(50.0)
    assert 8470.0 < least_mm < 8500.0  # the geometry above: within 30 mm of the stroke's end
    assert least_mm <= rail[-1] <= 8500.0 and rail.max() <= 8500.0
    assert rail[-1] == rail[-2] == rail[-3]  # at rest at the end
    ver = CliRunner().invoke(main, ["verify", str(tmp_path / "d.joint.nc"), "--against", str(src), "--accelerations"])
    assert ver.exit_code == 0 and "PASS" in ver.output, ver.output


def test_a_pose_beyond_the_reach_from_the_stroke_end_is_refused_at_its_line(tmp_path: Path) -> None:
    # X 9600: the tool ends at world x 10.6 m, 10600 - 1979 = 8621 mm of rail needed, 121 mm past
    # the stroke (six reach-map cells beyond what the relaxed map may overstate)
    assert 9600.0 + 1000.0 - 1000.0 * _stretched_ahead_m(50.0) > 8500.0 + 100.0
    res, _, _, _ = convert(tmp_path, STROKE_END_LINE.format(x=9600))
    assert res.exit_code in (1, 2) and "Traceback" not in res.output
    assert ":3:" in res.output and "no rail position reaches this pose" in res.output, res.output
    # refused where the tool leaves the stretched arm's reach from the stroke's end, program X
    # 8500 + 1979 - 1000 = 9479 mm, to within a reach-map cell (20 mm) and a corridor sample (5 mm)
    found = re.search(r"position \[(\d+\.\d), 0\.0, 50\.0\] mm", res.output)
    assert found, res.output
    edge_mm = 8500.0 + 1000.0 * _stretched_ahead_m(50.0) - 1000.0
    assert edge_mm - 25.0 <= float(found.group(1)) <= edge_mm + 25.0, (found.group(1), edge_mm)
    # the default falls back to auto, which cannot reach it either: a located error, no program
    out = tmp_path / "d.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(tmp_path / "p.nc"), "-o", str(out), "-q"])
    assert res.exit_code in (1, 2) and "Traceback" not in res.output and not out.exists()
    assert ":3:" in res.output and "out of reach" in res.output, res.output


def test_compiled_corridor_is_the_numpy_reference() -> None:
    """The compiled corridor test gives the numpy reference's answer (tests/oracles/railplan.py)
    at every pose and rail position: poses of the wing's sampled path, and random tool poses
    spread over and beyond the arm's reach (so every branch is met: out of the map, out of A5,
    out of A1, near the singularities), strict and relaxed."""
    from oracles.railplan import corridor_reference
    from redundpost.pipeline import sample_file
    from redundpost.rotations import exp3

    m = load_machine("kr500-rail")
    reach = ReachMap(m)
    grid = np.arange(reach.rail.lower, reach.rail.upper + 0.01, 0.02)
    chunk = next(iter(sample_file(ROOT / "samples" / "wing-edge.nc", m)))
    rng = np.random.default_rng(7)
    n = 400
    p = np.column_stack([rng.uniform(-1.5, 9.0, n), rng.uniform(-4.5, 0.5, n), rng.uniform(-1.2, 2.5, n)])
    R = exp3(rng.normal(size=(n, 3)) * 1.5) @ chunk.R[0]
    cases = [(chunk.p[::7], chunk.R[::7]), (p, R)]
    counts = []
    for poses, rots in cases:
        for relaxed in (False, True):
            got = reach.corridor(np.ascontiguousarray(poses), np.ascontiguousarray(rots), grid, relaxed)
            want = corridor_reference(reach, poses, rots, grid, relaxed)
            assert got.dtype == bool and got.shape == want.shape
            assert np.array_equal(got, want), (relaxed, int((got != want).sum()))
            counts.append((int(want.any(axis=1).sum()), int((~want).any(axis=1).sum())))
    # the random poses are partly reachable and partly not: both answers occur
    assert all(c[0] > 0 and c[1] > 0 for c in counts), counts


def test_the_reach_map_loaded_from_the_cache_is_the_one_built(tmp_path: Path, monkeypatch) -> None:
    """The reach map is stored in the per-user cache once built: a later map of the same machine
    loads it (the same cells, forearm angles and samples, bit for bit, and the same relaxed map),
    a damaged entry is built again, and another machine frame is another entry."""
    monkeypatch.setenv("REDUNDPOST_CACHE_DIR", str(tmp_path))
    m = load_machine()
    built = ReachMap(m)
    entries = list((tmp_path / "reach").glob("*.pickle"))
    assert len(entries) == 1
    loaded = ReachMap(m)

    def same(a: ReachMap, b: ReachMap) -> None:
        assert (a.rho0, a.h0) == (b.rho0, b.h0)
        np.testing.assert_array_equal(a.reach, b.reach)
        np.testing.assert_array_equal(a.alpha, b.alpha)
        for x, y in zip(a._strict_samples, b._strict_samples):
            np.testing.assert_array_equal(x, y)
        for x, y in zip(a._relaxed(), b._relaxed()):
            np.testing.assert_array_equal(x, y)

    same(built, loaded)
    entries[0].write_bytes(b"not a pickle")
    same(built, ReachMap(m))  # built again over the damaged entry
    assert entries[0].read_bytes() != b"not a pickle"
    # the map's products are written out element by element: the same bits under every BLAS
    # kernel, so a map cached under one is the map another computes
    for kernel in ("Prescott", "Haswell"):
        code = ("import hashlib, numpy as np; from redundpost.machine.model import load_machine; "
                "from redundpost.solver.railplan import ReachMap; r = ReachMap(load_machine()); "
                "print(hashlib.sha256(b''.join(np.ascontiguousarray(a).tobytes() for a in "
                "(r.reach, r.alpha, *r._strict_samples[5:]))).hexdigest())")
        env = dict(os.environ, OPENBLAS_CORETYPE=kernel, REDUNDPOST_CACHE_DIR=str(tmp_path / kernel))
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
        assert done.returncode == 0, done.stderr
        want = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in
                                       (built.reach, built.alpha, *built._strict_samples[5:]))).hexdigest()
        assert done.stdout.strip() == want, kernel
    ReachMap(load_machine(tool="0,0,300,0,0,0"))  # another TCP: another entry, its own map
    assert len(list((tmp_path / "reach").glob("*.pickle"))) == 2
