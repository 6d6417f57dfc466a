"""KUKA.CNC input: every directive read, located refusals, #CS and #MCS against FK computed here.

Expected poses come from rotation matrices built in this file (elementary Rz Ry Rx) and from
Pinocchio's FK of the written joint values, not from the reader's own transform code.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from redundpost.errors import GcodeError
from redundpost.inputs import InputSettings, detect, read_program
from redundpost.inputs.kukacnc.reader import read_text
from redundpost.jobs.check import check_file
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.joints import MachineJoints
from redundpost.machine.model import load_machine
from redundpost.program import Event, Segment

ROOT = Path(__file__).resolve().parents[3]
HOME = "X90.000000 Y-60.000000 Z100.000000 A0.000000 B50.000000 C0.000000"  # kr500-rail home A1..A6


@pytest.fixture(scope="module")
def m():
    return load_machine("kr500-rail")


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _abc(a: float, b: float, c: float) -> np.ndarray:
    """KUKA ABC (deg): Rz(A) Ry(B) Rx(C)."""
    return _rz(math.radians(a)) @ _ry(math.radians(b)) @ _rx(math.radians(c))


def _items(text: str, m, **kw) -> list:
    return list(read_text(text, InputSettings(joints=MachineJoints(m), **kw), "t.nc"))


def _joint_rows(path: Path) -> list[list[float]]:
    rows = []
    for line in path.read_text().splitlines():
        if " E1=" in line:
            rows.append([float(w.split("=")[1]) for w in line.split() if "=" in w and not w.startswith("F")])
    return rows


# --- detection and the dialect interface ---------------------------------------------------------

def test_detect_by_content(tmp_path: Path) -> None:
    cnc = tmp_path / "a.nc"
    cnc.write_text("N1 G90\nN2 #CS OFF ALL\nG1 X1 Y2 Z3 A0 B0 C0 F100\n")
    ngc = tmp_path / "b.nc"
    ngc.write_text("#1 = 5\n#<r> = 2\nG1 X1 F100\n")  # RS274 parameters: '#' then a digit or '<'
    assert detect(cnc) == "kukacnc"
    assert detect(ngc) == "rs274"
    with pytest.raises(GcodeError) as err:  # read as RS274 on request: the '#' is refused there
        list(read_program(cnc, "rs274"))
    assert (err.value.line, err.value.column) == (2, 4)


# --- every directive ---------------------------------------------------------------------------

def test_mcs_start_is_the_programmed_posture(m) -> None:
    items = _items(f"#MCS ON\nG0 {HOME}\n#MCS OFF\nG1 Z0 F1000\n", m)
    start = items[0]
    assert start.kind == "start" and start.q_end is not None
    q = np.array(start.q_end)
    assert np.degrees(q[1:]) == pytest.approx([90, -60, 100, 0, 50, 0], abs=1e-12)
    assert q[0] == pytest.approx(1.0)  # the rail keeps its home value, 1000 mm
    p, R = m.fk(q)
    assert start.end[:3] == pytest.approx(tuple(p), abs=1e-12)
    line = items[1]
    assert line.start == start.end  # Cartesian motion continues from the pose the joint move reached
    assert line.end[:2] == pytest.approx(start.end[:2]) and line.end[2] == 0.0


def test_joint_move_keeps_the_rail_unless_given(m) -> None:
    items = _items(f"#MCS ON\nG0 {HOME}\nG0 X80\nG0 X1=1500.0\n#MCS OFF\n", m)
    a, b = items[1], items[2]
    assert a.kind == b.kind == "joint"
    assert a.q_end[0] == pytest.approx(1.0) and math.degrees(a.q_end[1]) == pytest.approx(80.0)
    assert b.q_end[0] == pytest.approx(1.5) and b.q_end[1:] == a.q_end[1:]


def test_mcs_first_posture_incomplete(m) -> None:
    with pytest.raises(GcodeError) as err:
        _items("#MCS ON\nN5 G0 X90 Y-60\n", m)
    assert (err.value.line, err.value.column) == (2, 4)
    assert "A3 A4 A5 A6 unknown" in err.value.message
    items = _items("#MCS ON\nN5 G0 X90 Y-60\n", m, initial=(0.0,) * 6)  # --start-from-home
    assert items[0].filled == ("A3", "A4", "A5", "A6")
    assert np.degrees(items[0].q_end[3:]) == pytest.approx([100, 0, 50, 0])


def test_cs_stack_on_the_program_frame(m) -> None:
    text = ("G90\nG1 X0 Y0 Z0 A0 B0 C0 F1000\n"
            "#CS DEF[1][100,0,0,0,0,90]\n#CS ON[1]\nG1 X10 Y0 Z0 A0\n"
            "#CS ON[2][0,5,0,0,0,0]\nG1 X10 Y0 Z0\n#CS OFF\nG1 X10 Y0 Z0\n#CS OFF ALL\nG1 X10 Y0 Z0\n")
    segs = [s for s in _items(text, m) if isinstance(s, Segment)]
    ends = [s.end[:3] for s in segs[1:]]
    # CS 1: x_prog = (0.1, 0, 0) + Rz(90) x; CS 1 . CS 2: (0.1, 0, 0) + Rz(90) ((0, 0.005, 0) + x)
    assert ends[0] == pytest.approx((0.1, 0.01, 0.0), abs=1e-15)
    assert ends[1] == pytest.approx((0.1 - 0.005, 0.01, 0.0), abs=1e-15)
    assert ends[2] == pytest.approx((0.1, 0.01, 0.0), abs=1e-15)
    assert ends[3] == pytest.approx((0.01, 0.0, 0.0), abs=1e-15)
    assert segs[1].end[3] == pytest.approx(math.pi / 2)  # A0 in CS 1 is A 90 deg in the program frame


def test_cs_change_keeps_the_tool_where_it_is(m) -> None:
    # after #CS ON the unprogrammed words keep the tool's coordinates in the new CS: G1 Z5 only
    # moves along the CS's z, which is the program's z (a rotation about z), to 3 + 5 mm
    text = "G1 X10 Y20 Z0 A0 B0 C0 F1000\n#CS ON[1][1,2,3,0,0,30]\nG1 Z5\n"
    seg = [s for s in _items(text, m) if isinstance(s, Segment)][-1]
    assert seg.end[:3] == pytest.approx((0.010, 0.020, 0.008), abs=1e-15)
    assert seg.end[3:] == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


def test_hsc_trafo_ptp_percent_g4_and_dynamics(m) -> None:
    warnings: list[str] = []
    text = ("% program: Main()\n#HSC [BSPLINE PATH_DEV 0.2 TRACK_DEV=0.5]\nN2 G01 X0 Y0 Z0 A0 B0 C0 F1000\n"
            "#HSC ON [BSPLINE PATH_DEV 0.5000 TRACK_DEV 0.5000]\nG1 X5\n#HSC OFF\n#HSC ON\n"
            "G04 X0.5\nG131 100\nG133 150\n#PTP ON\nG0 Z10\n#PTP OFF\n"
            f"M5\n#TRAFO OFF\nG0 {HOME}\n#TRAFO ON\nM30\n")
    # #TRAFO OFF blocks are joint moves; after Cartesian motion one starts from the solved posture
    items = list(read_text(text, InputSettings(joints=MachineJoints(m)), "t.nc", warnings.append))
    move = next(s for s in items if isinstance(s, Segment) and s.kind == "joint")
    assert (move.line, move.column) == (16, 1) and move.q_start is None and math.isnan(move.start[0])
    assert np.degrees(move.q_end[1:]) == pytest.approx([90, -60, 100, 0, 50, 0], abs=1e-12)
    assert math.isnan(move.q_end[0])  # no X1=: the rail keeps the value the CLIK gave it
    text = text.replace(f"G0 {HOME}\n", "")
    warnings.clear()
    items = list(read_text(text, InputSettings(joints=MachineJoints(m)), "t.nc", warnings.append))
    assert items[0] == Event("comment", "program: Main()", 1)
    dwell = next(s for s in items if isinstance(s, Segment) and s.kind == "dwell")
    assert dwell.duration == 0.5 and dwell.line == 8
    kinds = sorted({w.split(": ", 1)[1].split()[0] for w in warnings})
    assert kinds == ["#HSC", "#PTP:", "G131/G133/G134"]  # one warning each
    assert len(warnings) == 3


@pytest.mark.parametrize(("text", "line", "column", "message"), [
    ("G90\nN20 #FOO ON\n", 2, 5, "unsupported KUKA.CNC directive #FOO"),
    ("#CS ON[3]\n", 1, 7, "CS 3 is not defined"),
    ("#CS DEF[1][1,x,3]\n", 1, 14, "component 'x' is not a number"),
    ("#CS DEF[1][1,2,3,4,5,6,7]\n", 1, 11, "at most 6 components"),
    ("#CS OFF\n", 1, 1, "no #CS active"),
    ("#CS OFF [1]\n", 1, 9, "takes no id"),
    ("#CS\n", 1, 1, "needs DEF, ON or OFF"),
    ("#HSC [BSPLINE FOO 1]\n", 1, 15, "unknown #HSC parameter 'FOO'"),
    ("#MCS ON\n#MCS ON\n", 2, 1, "already on"),
    ("#MCS OFF\n", 1, 1, "without #MCS ON"),
    ("#MCS ON [EX TOOL]\n", 1, 9, "ON or OFF"),
    ("#TRAFO\n", 1, 1, "ON or OFF"),
    ("G1 X0 Y0 Z0 A0 B0 C0 F100 Y1=5\n", 1, 27, "Y1= is not an axis"),
    ("G1 X0 Y0 Z0 A0 B0 C0 F100\n#MCS ON\nG0 X1\n", 3, 1,
     "after Cartesian motion needs all of X Y Z A B C (A1..A6): Y (A2), Z (A3), A (A4), B (A5), C (A6) missing"),
    ("#MCS ON\nG2 X1 Y2 Z3 A0 B0 C0\n", 2, 1, "arcs"),
    ("#CS ON[1][0,0,0,0,30,0]\nG1 X0 Y0 Z0 A0 B0 C0 F100\nG2 X10 Y0 I5 J0\n", 3, 1, "tilts the arc plane"),
    ("# CS ON\n", 1, 1, "directive name"),
    ("N7 #TIME 2\n", 1, 4, "unsupported KUKA.CNC directive #TIME"),
    ("#ACS ON [1][0,0,0]\n", 1, 1, "unsupported KUKA.CNC directive #ACS"),
    ("WAIT FOR IN[1]==TRUE\n", 1, 1, "unsupported statement 'WAIT'"),
    ("OUT[1]=TRUE\n", 1, 1, "unsupported statement 'OUT'"),
])
def test_refused_with_line_and_column(m, text: str, line: int, column: int, message: str) -> None:
    with pytest.raises(GcodeError) as err:
        _items(text, m)
    assert (err.value.file, err.value.line, err.value.column) == ("t.nc", line, column)
    assert message in err.value.message


def test_check_command_reads_kukacnc() -> None:
    summary = check_file(ROOT / "samples" / "kukacnc-cell.nc", joints=MachineJoints(load_machine()))
    assert summary.segments == 5  # 3 lines + 1 arc + 1 rapid; the joint move is not a Cartesian segment


# --- conversions against FK computed here -----------------------------------------------------

def test_cs_offsets_reach_the_pose_fk_says(m, tmp_path: Path) -> None:
    """#MCS start, then a Cartesian pose in a #CS: the written joints' FK is T_cs x (matrices here)."""
    v, phi = (40.0, -25.0, 15.0), (5.0, -8.0, 20.0)  # #CS [v1 v2 v3 phi1 phi2 phi3], mm / deg
    x, abc = (30.0, 10.0, -20.0), (70.0, 5.0, -175.0)
    src = tmp_path / "cs.nc"
    src.write_text(f"#MCS ON\nG0 {HOME}\n#MCS OFF\n#CS ON[1][{','.join(map(str, v + phi))}]\n"
                   f"G1 X{x[0]} Y{x[1]} Z{x[2]} A{abc[0]} B{abc[1]} C{abc[2]} F3000\nM30\n")
    out = tmp_path / "cs.joint.nc"
    convert(src, out, ConvertSettings.build(m, exact_tol_mm=1e-6))
    rows = _joint_rows(out)
    assert rows[0] == pytest.approx([1000.0, 90, -60, 100, 0, 50, 0], abs=1e-9)  # the #MCS posture as written
    R_cs = _rz(math.radians(phi[2])) @ _ry(math.radians(phi[1])) @ _rx(math.radians(phi[0]))  # ISG ZYX
    p_want = np.array(v) + R_cs @ np.array(x)
    R_want = R_cs @ _abc(*abc)
    p, R = m.fk(m.from_output(np.array(rows[-1])))
    assert p * 1000 == pytest.approx(p_want, abs=2e-4)
    assert np.degrees(np.linalg.norm(pin.log3(R_want.T @ R))) < 2e-4


CS = st.tuples(st.floats(-60, 60), st.floats(-60, 60), st.floats(-30, 30),
               st.floats(-15, 15), st.floats(-15, 15), st.floats(-180, 180))


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cs=CS)
def test_cs_program_equals_the_same_path_in_the_base_frame(m, tmp_path_factory, cs) -> None:
    """A path written in a #CS converts to the joint program of the same path written in the base.
    Under the trapezoid law: the two sources differ in the 12th digit (the base frame's coordinates
    written out), which the optimal law's re-timing can carry into its sample grid (1742 against
    1744 samples for one frame), a property of that law, not of the frame."""
    tmp = tmp_path_factory.mktemp("cs")
    path = [((0, 0, 0), (90, 0, 180)), ((50, 0, 0), (90, 0, 180)), ((50, 40, 10), (80, 5, 175))]
    R_cs = _rz(math.radians(cs[5])) @ _ry(math.radians(cs[4])) @ _rx(math.radians(cs[3]))
    t_cs = np.array(cs[:3])
    lines_cs, lines_base = [], []
    for p, abc in path:
        lines_cs.append(f"G1 X{p[0]} Y{p[1]} Z{p[2]} A{abc[0]} B{abc[1]} C{abc[2]}")
        pb = t_cs + R_cs @ np.array(p, float)
        c, b, a = np.degrees(pin.rpy.matrixToRpy(R_cs @ _abc(*abc)))
        lines_base.append(f"G1 X{pb[0]:.12f} Y{pb[1]:.12f} Z{pb[2]:.12f} A{a:.12f} B{b:.12f} C{c:.12f}")
    head = f"#MCS ON\nG0 {HOME}\n#MCS OFF\nF3000\n"
    a_src, b_src = tmp / "a.nc", tmp / "b.nc"
    a_src.write_text(head + f"#CS ON[1][{','.join(f'{v:.12f}' for v in cs)}]\n" + "\n".join(lines_cs) + "\nM30\n")
    b_src.write_text(head + "\n".join(lines_base) + "\nM30\n")
    rows = []
    for src in (a_src, b_src):
        out = tmp / (src.stem + ".joint.nc")
        convert(src, out, ConvertSettings.build(m, time_law="trapezoid"))
        rows.append(np.array(_joint_rows(out)))
    assert rows[0].shape == rows[1].shape
    assert np.max(np.abs(rows[0] - rows[1])) <= 2e-4  # one unit in the last written digit


# --- programs in the shapes RoboDK's posts write (tests/data/kukacnc, from the team's KUKA.CNC notes;
# expected values there computed by hand / with Pinocchio, independent of the reader) -----------------

DATA = ROOT / "tests" / "data" / "kukacnc"


@pytest.fixture(scope="module")
def kr10():
    return load_machine("kr10-rail", base="0,0,0,0,0,0")  # the examples are written in the rail's world frame


def test_robodk_2017_shape(kr10, tmp_path: Path) -> None:
    src = DATA / "ex1_robodk2017_square.nc"
    items = list(read_program(src, settings=InputSettings(joints=MachineJoints(kr10))))
    segs = [s for s in items if isinstance(s, Segment)]
    assert segs[0].kind == "start" and segs[0].line == 25  # N15 under #MCS ON
    # N18 (#PTP ON) targets the FK of the N15 posture: 500, -722.0105, 706.7502 mm, A 90 B 0 C 180
    assert np.array(segs[1].end[:3]) * 1000 == pytest.approx([500.0, -722.0105, 706.7502], abs=1e-4)
    assert np.array(segs[0].end[:3]) * 1000 == pytest.approx([500.0, -722.0105, 706.7502], abs=1e-4)
    lines = [s for s in segs if s.kind == "line"]
    assert len(lines) == 6 and all(s.feed == pytest.approx(0.02) for s in lines)  # F1200 mm/min, modal
    r = convert(src, tmp_path / "ex1.nc", ConvertSettings.build(kr10))
    assert r.ok


def test_robodk_2020_shape_via_point_circle(kr10) -> None:
    items = list(read_program(DATA / "ex2_robodk2020_isg.nc", settings=InputSettings(joints=MachineJoints(kr10))))
    arc = next(s for s in items if isinstance(s, Segment) and s.kind == "arc")
    # N17: from (700, -922, 650) through the via point (600, -1022, 650) to (500, -922, 650):
    # clockwise in G17 about (600, -922, 650), radius 100 mm, the orientation held
    assert arc.clockwise and arc.normal == 2
    assert np.array(arc.center) * 1000 == pytest.approx([600.0, -922.0, 650.0], abs=1e-9)
    assert np.array(arc.end[:3]) * 1000 == pytest.approx([500.0, -922.0, 650.0], abs=1e-9)
    assert arc.end[3:] == arc.start[3:]
    dwell = next(s for s in items if isinstance(s, Segment) and s.kind == "dwell")
    assert dwell.duration == 0.5


def test_nested_cs_against_the_hand_computed_table(kr10, tmp_path: Path) -> None:
    text = (DATA / "ex3_nested_cs.nc").read_text()
    src = tmp_path / "ex3.nc"
    src.write_text(text.split("N150")[0] + "N180 M30\n")  # without its final joint move (after Cartesian motion)
    segs = [s for s in read_program(src, settings=InputSettings(joints=MachineJoints(kr10))) if isinstance(s, Segment)]
    want = {60: (600, -650, 670, 120, 0, 180), 70: (686.6025, -600, 650, 120, 0, 180),
            90: (600, -650, 650, 120, 0, 160), 110: (600, -650, 670, 120, 0, 180), 130: (500, -700, 700, 90, 0, 180)}
    by_n = {int(text.splitlines()[s.line - 1].split()[0][1:]): s for s in segs}
    for n, (x, y, z, a, b, c) in want.items():
        s = by_n[n]
        assert np.array(s.end[:3]) * 1000 == pytest.approx([x, y, z], abs=1e-4), n
        R = np.array(_abc(*np.degrees(s.end[3:])))
        assert np.degrees(np.linalg.norm(pin.log3(_abc(a, b, c).T @ R))) < 1e-6, n


@pytest.mark.parametrize(("text", "column", "message"), [
    ("G1 X0 Y0 Z0 A0 B0 C0 F100\nG2 X10 Y0 Z0 I1=5 J1=0\n", 14, "needs I1= J1= K1= (missing K1)"),
    ("G1 X0 Y0 Z0 A0 B0 C0 F100\nG2 X10 Y0 Z0 I1=5 J1=0 K1=0\n", 14, "on one line"),
    ("G1 X0 Y0 Z0 A0 B0 C0 F100\nG2 X10 Y0 Z10 I1=5 J1=3 K1=1\n", 15, "does not lie in the XY, ZX or YZ plane"),
    ("G1 X0 Y0 Z0 A0 B0 C0 F100\nG2 X10 Y0 Z10 I1=5 J1=0 K1=1\n", 15, "lies in the G18 plane, G17 is active"),
    ("G1 X0 Y0 Z0 A0 B0 C0 F100\nG1 X10 Y0 Z0 I1=5 J1=5 K1=0\n", 14, "need G2 or G3"),
])
def test_via_point_refusals(m, text: str, column: int, message: str) -> None:
    with pytest.raises(GcodeError) as err:
        _items(text, m)
    assert (err.value.line, err.value.column) == (2, column) and message in err.value.message


def test_dynamics_weightings_with_equals_sign(m) -> None:
    warnings: list[str] = []
    list(read_text("G131=100\nG133 = 150\nG1 X0 Y0 Z0 A0 B0 C0 F100\n", InputSettings(), "t.nc", warnings.append))
    assert len(warnings) == 1 and "G131/G133/G134" in warnings[0]
