"""What verify measures: position and orientation at one path point, the segment a block lies on
where blocks are shorter than the IPO clock, the start that does not match, and memory.

Expected values by hand geometry (closed forms written in each test) or by Pinocchio's FK
directly, never from the tracker's or verify's own output."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.path.tracker import PathTracker
from oracles.tracker import ReferenceTracker
from redundpost.program import Segment
from redundpost.rotations import abc_to_matrix

D = math.radians


def _start(*pose: float) -> Segment:
    return Segment("start", pose, pose, 1)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("axis_only", [False, True])
def test_quick_turn_over_a_tiny_move_is_measured_at_one_path_point(compiled: bool, axis_only: bool) -> None:
    """NX 5-axis: the tool axis turns 5.7 deg over 0.047 mm. A pose exactly on the path at u = 0.5
    but 3 um further along it (a lag the position tolerance allows) lies, in position, nearest the
    path point 3 um ahead, where the programmed orientation is k * 3 um = 0.36 deg away (k the
    turn per metre): measured there, a correct program fails. At one path point, the least
    (d / tol_m)^2 + (angle / tol_rad)^2: the path turns about y (B), so sigma behind the nearest
    point d = sigma and the angle is k (delta - sigma) exactly, least at
    sigma* = k^2 delta wr / (wt + k^2 wr); the tool axis turns by the same angle (axis_only)."""
    L, turn, delta = 47e-6, D(5.7), 3e-6
    s = (0.5, 0.0, 0.2, 0.0, 0.0, 0.0)
    e = (0.5 + L, 0.0, 0.2, 0.0, turn, 0.0)
    tol_m, tol_rad = 1e-5, D(0.01)
    t = (PathTracker if compiled else ReferenceTracker)([_start(*s), Segment("line", s, e, 2)], tie_m=tol_m,
                                                        tol_rad=tol_rad, axis_only=axis_only)
    p = np.array([[0.5 + 0.5 * L + delta, 0.0, 0.2]])
    R = abc_to_matrix(0.0, 0.5 * turn, 0.0)[None]
    loc = t.locate_on_lines(p, R, np.array([1]), np.array([2]))
    k = turn / L
    wt, wr = 1.0 / tol_m ** 2, 1.0 / tol_rad ** 2
    sigma = k * k * delta * wr / (wt + k * k * wr)
    np.testing.assert_allclose(loc.position_m, [sigma], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(loc.orientation_rad, [k * (delta - sigma)], rtol=1e-6, atol=1e-12)
    assert k * delta > 30 * tol_rad  # nearest in position alone: 0.36 deg, 36 times the tolerance
    assert loc.position_m[0] <= tol_m and loc.orientation_rad[0] <= tol_rad
    np.testing.assert_allclose(loc.u, [0.5 + (delta - sigma) / L], rtol=0, atol=1e-9)


def test_a_misoriented_pose_on_a_quick_turn_still_fails() -> None:
    """The joint measure cannot buy orientation with position beyond the tolerances: a pose on
    the path in position whose orientation is 0.05 deg off about x (across the turn about y) has,
    at every path point, an angle of at least 0.05 deg (the x rotation is orthogonal to the path's
    y geodesic: the trace of Ry(-phi) Rx(0.05 deg) is cos phi + cos b + cos phi cos b, largest
    at phi = 0)."""
    L, turn = 47e-6, D(5.7)
    s = (0.5, 0.0, 0.2, 0.0, 0.0, 0.0)
    e = (0.5 + L, 0.0, 0.2, 0.0, turn, 0.0)
    t = PathTracker([_start(*s), Segment("line", s, e, 2)], tie_m=1e-5, tol_rad=D(0.01))
    p = np.array([[0.5 + 0.5 * L, 0.0, 0.2]])
    R = (abc_to_matrix(0.0, 0.5 * turn, 0.0) @ abc_to_matrix(0.0, 0.0, D(0.05)))[None]
    loc = t.locate_on_lines(p, R, np.array([1]), np.array([2]))
    assert loc.orientation_rad[0] == pytest.approx(D(0.05), rel=1e-9)
    assert loc.position_m[0] == pytest.approx(0.0, abs=1e-15)


QUICK_TURN = """N10 G90 G21 G17 G94
N40 G0 X1650.0 Y0.0 Z20.0 A3=0 B3=0 C3=1
N50 G1 X1660.0 Y0.0 Z20.0 F2000.
N60 G1 X1660.047 Y0.0 Z20.0 A3=0.0993 B3=0 C3=0.99506
N70 G1 X1670.047 Y0.0 Z20.0
N80 M30
"""


def _verify_line(res) -> str:
    return [ln for ln in res.output.splitlines() if ": PASS" in ln or ": FAIL" in ln][-1]


def test_a_tool_vector_program_with_a_quick_turn_verifies_and_a_tilted_block_fails(tmp_path: Path) -> None:
    """The program of a 5.7 deg turn over 0.047 mm (tool vectors): convert's own check and verify
    agree that it follows the path (before: both failed it at 0.03 deg, the CLIK error being
    0.00024 deg); A5 of one block moved by 0.05 deg tilts the tool axis by that much there (A5
    is a wrist axis across the tool axis): verify fails it."""
    src = tmp_path / "turn.nc"
    src.write_text(QUICK_TURN)
    out = tmp_path / "turn.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert re.search(r"emitted program deviation max [0-9.]+ mm / [0-9.e-]+ deg .*: OK", res.output), res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0, res.output
    assert "over tolerance (0.01 mm / 0.01 deg): 0 position, 0 orientation" in _verify_line(res)
    lines = out.read_text().splitlines()
    motion = [i for i, ln in enumerate(lines) if " G1 " in ln and " A5=" in ln]
    k = motion[len(motion) // 2]
    value = float(re.search(r" A5=(-?[0-9.]+)", lines[k]).group(1))
    lines[k] = re.sub(r" A5=-?[0-9.]+", f" A5={value + 0.05:.5f}", lines[k])
    bad = tmp_path / "tilted.nc"
    bad.write_text("\n".join(lines) + "\n")
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src)])
    assert res.exit_code == 1, res.output
    verdict = _verify_line(res)
    assert re.search(r"over tolerance \(0.01 mm / 0.01 deg\): \d+ position, [1-9]\d* orientation", verdict), verdict


def _written(path: Path, machine) -> np.ndarray:
    """The joint values of the motion blocks of an rs274-named program, in output order."""
    names = [a.name for a in machine.axes]
    rows = []
    for line in path.read_text().splitlines():
        if re.match(r"N\d+ G[01] ", line):
            words = dict(re.findall(r"(\w+)=(-?[0-9.]+)", line))
            rows.append([float(words[n]) for n in names])
    return np.array(rows)


def _line_program(lines: list[str]) -> str:
    return "\n".join(["N1 G90 G21 G94", "N2 G0 X1500 Y0 Z400 A0 B90 C0", *lines, "M30"]) + "\n"


def test_blocks_far_shorter_than_the_ipo_clock_are_measured_on_their_own_segment(tmp_path: Path) -> None:
    """2000 blocks of 0.1 um along X, then a 10 mm line: the density merges the tiny blocks (58
    written for 2002 programmed ends), so no block stands at most of those ends. Before, the
    coverage cursor waited at the first end no block reached (coverage FAIL, 260 of 2002) and
    measured every later block against it (9.97 mm). Now an end on the chord between two blocks
    is reached there, and a block that reaches several ends is measured from the segment before
    the first. Expected: the programmed path is the segment y = 0, z = 400 mm, x from 1500 to
    1510 mm, so a pose's deviation is its distance to that segment; every block and chord
    midpoint by Pinocchio's FK of the written joint values (Machine.fk_batch)."""
    from redundpost.machine.model import load_machine

    body = [f"N{3 + i} G1 X{1500 + 0.0001 * (i + 1):.4f} F3000" for i in range(2000)] + ["N2003 G1 X1510 F3000"]
    src = tmp_path / "tiny.nc"
    src.write_text(_line_program(body))
    out = tmp_path / "tiny.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out)])
    assert res.exit_code == 0, res.output
    m = load_machine()
    v = _written(out, m)
    q = m.from_output(v)
    qm = 0.5 * (q[1:] + q[:-1])
    p, _ = m.fk_batch(np.vstack([q, qm]))
    dx = np.maximum(np.maximum(1.5 - p[:, 0], p[:, 0] - 1.51), 0.0)  # beyond the line's ends: to the end
    expected_mm = 1000.0 * float(np.max(np.sqrt(dx * dx + p[:, 1] ** 2 + (p[:, 2] - 0.4) ** 2)))
    assert expected_mm < 1e-3
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--interpolation", "chord"])
    assert res.exit_code == 0, res.output
    verdict = _verify_line(res)
    assert "coverage: all 2002 block ends reached" in verdict
    got = float(re.search(r"max position deviation ([0-9.]+) mm", verdict).group(1))
    assert got == pytest.approx(expected_mm, abs=0.00006)  # printed to 4 decimals


def test_blocks_shorter_than_a_coarse_ipo_clock_verify(tmp_path: Path) -> None:
    """0.2 mm blocks at F3000 under --ipo 0.016 (0.8 mm per IPO cycle), along an arc of 20 mm
    radius: convert and verify agree. (Passed before this change too; kept as the repro's test.)
    Expected: every block and midpoint within the printed maximum of its distance to the circle
    |hypot(x - 1500 mm, y - 20 mm) - 20 mm| (the chords of 0.2 mm on r = 20 mm sag 0.25 um),
    by Pinocchio's FK."""
    from redundpost.machine.model import load_machine

    body = []
    for i in range(1, 300):
        th = i * 0.2 / 20.0
        body.append(f"N{2 + i} G1 X{1500 + 20 * math.sin(th):.4f} Y{20 * (1 - math.cos(th)):.4f} F3000")
    src = tmp_path / "cloud.nc"
    src.write_text(_line_program(body))
    out = tmp_path / "cloud.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--ipo", "0.016"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--interpolation", "chord"])
    assert res.exit_code == 0, res.output
    verdict = _verify_line(res)
    assert "coverage: all 300 block ends reached" in verdict
    m = load_machine()
    q = m.from_output(_written(out, m))
    p, _ = m.fk_batch(np.vstack([q, 0.5 * (q[1:] + q[:-1])]))
    radial_mm = 1000.0 * np.abs(np.hypot(p[:, 0] - 1.5, p[:, 1] - 0.02) - 0.02)
    got = float(re.search(r"max position deviation ([0-9.]+) mm", verdict).group(1))
    # the polygon of 0.2 mm chords lies within 0.25 um inside the circle: the distance to the
    # programmed chords is the radial one within that
    assert got <= float(radial_mm.max()) + 0.00025 + 0.00005


def test_a_first_block_off_the_start_is_said_and_nothing_else_is_measured(tmp_path: Path) -> None:
    """verify at a tolerance tighter than the conversion's: the first block lies 0.25 um from the
    start pose, beyond 0.1 um. Before: 115 poses 'over tolerance' by up to 10 mm, every block
    measured against the start point the cursor never left. Now one FAIL naming the start line and
    the first block's distance from the start pose (Pinocchio's FK of its joint values against
    X1500 Y0 Z400), exit 1, and no deviations."""
    from redundpost.machine.model import load_machine

    body = [f"N{3 + i} G1 X{1500 + 0.0001 * (i + 1):.4f} F3000" for i in range(20)] + ["N23 G1 X1510 F3000"]
    src = tmp_path / "p.nc"
    src.write_text(_line_program(body))
    out = tmp_path / "p.joint.nc"
    assert CliRunner().invoke(main, ["convert", str(src), "-o", str(out)]).exit_code == 0
    m = load_machine()
    p, _ = m.fk_batch(m.from_output(_written(out, m)[:1]))
    off_mm = 1000.0 * float(np.linalg.norm(p[0] - [1.5, 0.0, 0.4]))
    tol = off_mm / 2
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--path-tol", f"{tol:.6f}"])
    assert res.exit_code == 1, res.output
    verdict = _verify_line(res)
    got = float(re.search(r"its first block is ([0-9.]+) mm", verdict).group(1))
    assert got == pytest.approx(off_mm, abs=1e-6)
    assert "(source line 2;" in verdict and "nothing else was measured" in verdict
    assert "deviation" not in verdict


def test_a_block_that_reaches_ends_ahead_of_it_is_measured_where_it_lies() -> None:
    """Ends 1 um apart along x (CAM output with moves shorter than the tolerance), the tolerance
    10 um: the block at the start reaches every end up to x = 10 um, the next block, at
    x = 3 um, the ends up to 13 um (each within 10 um of it). It lies on the segment 2 -> 3 um,
    before all of them. Before, verify measured it against the segment before the last end it
    reached (12 -> 13 um): 9 um, at the wrong source line, toward the tolerance (CamBam's
    enclosure: 0.0096 mm where convert measured 0.0010 mm). Now the block after one that
    reached ends at several places is measured from the segment that one lies on; every block
    here lies on the line: 0 by hand."""
    from redundpost.quality.verify import _Coverage

    pose = lambda x: (x, 0.0, 0.0, 0.0, 0.0, 0.0)  # noqa: E731
    segs = [_start(*pose(0.0))]
    for k in range(1, 41):
        segs.append(Segment("line", pose((k - 1) * 1e-6), pose(k * 1e-6), 1 + k))
    segs.append(Segment("line", pose(40e-6), pose(0.01), 42))
    tol_m, tol_rad = 1e-5, D(0.01)
    cov = _Coverage(iter(segs), tol_m, tol_rad)
    p = np.array([[0.0, 0.0, 0.0], [3e-6, 0.0, 0.0], [20e-6, 0.0, 0.0], [33e-6, 0.0, 0.0], [0.005, 0.0, 0.0],
                  [0.01, 0.0, 0.0]])
    R = np.repeat(np.eye(3)[None], len(p), axis=0)
    lo, hi = cov.feed(p, R, list(range(10, 16)))
    cov.finish()
    assert cov.start_ok and cov.final_ok and cov.unreached_line == 0 and cov.reached == 42
    d, a = PathTracker(iter(segs), tie_m=tol_m, tol_rad=tol_rad).deviation_on_lines(p, R, lo, hi)
    np.testing.assert_allclose(d, 0.0, atol=1e-15)
    np.testing.assert_allclose(a, 0.0, atol=1e-12)
