"""APT / CLDATA reader (redundpost.inputs.apt): hand-written CL files against hand geometry.

Expected values by hand: the tool axis i j k points from the tip to the spindle, the TCP z axis is
its opposite; a frame R = Rz(A) Ry(B) Rx(C) with A=0, C=180 has z = (-sin B, 0, -cos B), so the
axis (sin 30, 0, cos 30) is A0 B30 C180 (and the vertical axis 0,0,1 is A0 B0 C180, the first
frame's x being the program's x). Feeds: 1200 mm/min = 0.02 m/s; 50 in/min = 50 * 25.4 / 60 mm/s.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost import dialects
from redundpost.cli import main
from redundpost.errors import GcodeError
from redundpost.inputs import detect, tool_vector
from redundpost.inputs.apt.reader import read_text, tool_frame
from redundpost.program import Event, Segment
from redundpost.rotations import abc_to_matrix

S30, C30 = 0.5, math.sqrt(3) / 2


def _items(text: str, warn=None) -> list:
    return list(read_text(text, file="t.apt", warn=warn))


def _segments(text: str) -> list[Segment]:
    return [i for i in _items(text) if isinstance(i, Segment)]


def _z(pose) -> np.ndarray:
    return abc_to_matrix(*pose[3:])[:, 2]


def test_positions_axes_feeds_and_rapid_one_shot() -> None:
    segs = _segments("""FROM/0,0,150,0,0,1
RAPID
GOTO/50.,20.,5.,0.5,0.,0.866025
FEDRAT/1200.,MMPM
GOTO/50,20,-2
GOTO/120,20,-2,0,0,1
""")
    assert [s.kind for s in segs] == ["start", "rapid", "line", "line"]
    assert segs[0].end[:3] == pytest.approx((0.0, 0.0, 0.15))
    assert np.degrees(segs[0].end[3:]) == pytest.approx((0.0, 0.0, 180.0), abs=1e-9)  # the first frame
    assert segs[1].end[:3] == pytest.approx((0.05, 0.02, 0.005))
    assert np.degrees(segs[1].end[3:]) == pytest.approx((0.0, 30.0, 180.0), abs=1e-4)
    assert _z(segs[1].end) == pytest.approx((-S30, 0.0, -C30), abs=1e-6)
    assert segs[1].feed is None  # RAPID is for that move only
    assert segs[2].feed == pytest.approx(0.02) and segs[3].feed == pytest.approx(0.02)
    assert _z(segs[2].end) == pytest.approx((-S30, 0.0, -C30), abs=1e-6)  # axis kept by a 3-value GOTO
    assert _z(segs[3].end) == pytest.approx((0.0, 0.0, -1.0), abs=1e-12)


def test_parallel_transport_is_the_shortest_rotation() -> None:
    # tilt about y, then about x: each frame is the previous one turned about z_prev x z_new
    r0 = tool_frame(np.array([0.0, 0.0, 1.0]), None)
    r1 = tool_frame(np.array([S30, 0.0, C30]), r0)
    # turning (0,0,-1) onto (-1/2, 0, -sqrt3/2) is 30 deg about -y: the x axis (1,0,0) goes to (cos30, 0, -sin30)
    assert r1[:, 0] == pytest.approx((C30, 0.0, -S30), abs=1e-12)
    assert r1[:, 1] == pytest.approx(r0[:, 1], abs=1e-12)  # y is the rotation axis: unchanged
    r2 = tool_frame(np.array([S30, 0.0, C30]), r1)
    assert r2 == pytest.approx(r1, abs=1e-12)  # the same axis: no spin added
    flipped = tool_frame(np.array([0.0, 0.0, -1.0]), r0)  # opposite axis: half turn about the previous x
    assert flipped[:, 2] == pytest.approx((0.0, 0.0, 1.0)) and flipped[:, 0] == pytest.approx(r0[:, 0])
    # an axis along x: the first frame's x falls back to the program's y
    rx = tool_frame(np.array([-1.0, 0.0, 0.0]), None)
    assert rx[:, 2] == pytest.approx((1.0, 0.0, 0.0)) and rx[:, 0] == pytest.approx((0.0, 1.0, 0.0))


def test_axis_normalised_and_units_inches() -> None:
    segs = _segments("""UNITS/INCHES
FROM/1,2,3,0,0,2
FEDRAT/50,IPM
GOTO/2,2,3,0,3,4
""")
    assert segs[0].end[:3] == pytest.approx((0.0254, 0.0508, 0.0762))
    assert _z(segs[0].end) == pytest.approx((0.0, 0.0, -1.0))
    assert segs[1].end[:3] == pytest.approx((0.0508, 0.0508, 0.0762))
    assert _z(segs[1].end) == pytest.approx((0.0, -0.6, -0.8), abs=1e-12)
    assert segs[1].feed == pytest.approx(50 * 0.0254 / 60)


def test_continuation_comments_case_and_events() -> None:
    warnings: list[str] = []
    items = _items("""$$ a comment line
partno/'Part $$ 1'
cutter/10,2
loadtl/3
spindl/18000,rpm,cclw
coolnt/flood
FROM/0,0,100 $$ start
FEDRAT/ $
  600 $
  ,MMPM
GOTO/10,$  $$ split over lines
 0,100
cutter/12
PPRINT/op1 Swarf, 2
PPRINT Old style
SPINDL/OFF
COOLNT/OFF
END
FINI
GOTO/this is after FINI and never read
""", warn=warnings.append)
    events = [(i.kind, i.text) for i in items if isinstance(i, Event)]
    assert events == [("comment", "PARTNO Part $$ 1"), ("T", "T3"), ("M", "M6"), ("S", "S18000"), ("M", "M4"),
                      ("M", "M8"), ("comment", "PPRINT op1 Swarf, 2"), ("comment", "PPRINT Old style"),
                      ("M", "M5"), ("M", "M9")]
    segs = [i for i in items if isinstance(i, Segment)]
    assert segs[1].end[:3] == pytest.approx((0.01, 0.0, 0.1)) and segs[1].feed == pytest.approx(0.01)
    assert segs[1].line == 11
    assert warnings == ["t.apt:3:1: CUTTER ignored (it does not change the motion)"]  # once


@pytest.mark.parametrize("text, where, what", [
    ("FROM/0,0,0\nORIGIN/0,0,5\n", "t.apt:2:1:", "unknown or unsupported APT statement ORIGIN"),
    ("FROM/0,0,0\nCYCLE/DRILL,5\n", "t.apt:2:13:", "CYCLE/DRILL: the value 5 has no keyword"),
    ("FROM/0,0,0\n  GOTO/1,2\n", "t.apt:2:3:", "expected x,y,z"),
    ("FROM/0,0,0\nFEDRAT/100,MMPM\nGOTO/1,$\n  2,x3\n", "t.apt:4:5:", "expected a number, got 'X3'"),
    ("FROM/0,0,0\nGOTO/1,2,3\n", "t.apt:2:1:", "feed move before any FEDRAT"),
    ("FROM/0,0,0,0,0,0\n", "t.apt:1:1:", "tool axis i,j,k of zero length"),
    ("FROM/0,0,0\nFEDRAT/1,MMPR\n", "t.apt:2:10:", "feed per revolution is not supported"),
    ("FROM/0,0,0\nCUTCOM/ON\n", "t.apt:2:1:", "cutter compensation is not supported"),
    ("TRNTYP/LOCAL,0,0,0\n", "t.apt:1:1:", "only TRNTYP/WORLD"),
    ("CSYS/1,0,0,0,0,1,0,0,0,0,1\n", "t.apt:1:1:", "expected 12 numbers"),
    ("CSYS/1,0,0,0,0,1,0,0,0,0,-1,0\n", "t.apt:1:1:", "not a rotation"),
    ("UNITS/FEET\n", "t.apt:1:7:", "expected MM or INCHES"),
    ("FROM/0,0,0\nFEDRAT/100\nCIRCLE/0,0,0,0.6,0,0.8,5\n", "t.apt:3:1:", "only circles about the X, Y or Z"),
    ("FROM/10,0,0\nFEDRAT/100\nCIRCLE/0,0,0,0,0,1,10\nGOTO/0,11,0\n", "t.apt:4:1:", "not on the CIRCLE"),
])
def test_located_errors(text: str, where: str, what: str) -> None:
    with pytest.raises(GcodeError) as err:
        _items(text)
    assert str(err.value).startswith(where) and what in str(err.value), str(err.value)


def test_circle_counter_clockwise_about_its_axis() -> None:
    segs = _segments("""FROM/150,35,-2
FEDRAT/100
CIRCLE/150.,60.,-2.,0.,0.,1.,25.
GOTO/175.,60.,-2.
MOVARC/150,60,-2,0,0,-1,25,ANGLE,90
GOTO/150,35,-2
GOTO/100,35,-2
""")
    arc, back, line = segs[1], segs[2], segs[3]
    assert arc.kind == "arc" and arc.center == pytest.approx((0.15, 0.06, -0.002)) and arc.normal == 2
    assert not arc.clockwise  # CCW about +z, seen down +z
    assert back.kind == "arc" and back.clockwise  # CCW about -z is clockwise seen down +z
    assert line.kind == "line"  # the circle was for one GOTO only


def test_detect_and_tool_vector(tmp_path: Path) -> None:
    apt = tmp_path / "a.cl"
    apt.write_text("$$ made by hand\nPARTNO/'X'\nGOTO/1,2,3\n")
    lower = tmp_path / "b.cl"
    lower.write_text("multax/on\n goto / 1,2,3,0,0,1\n")
    gcode = tmp_path / "c.nc"
    gcode.write_text("G0 X0 Y0 Z0 A0 B0 C0\n/G1 X1 F100\n")
    assert detect(apt) == "apt" and detect(lower) == "apt" and detect(gcode) == "rs274"
    assert tool_vector(apt) and not tool_vector(gcode) and tool_vector(gcode, "apt")


# --- end to end: a tilted-axis line in the wing sample's workpiece frame (kr500-rail) -------------

LINE = """$$ tilted-axis line in the wing sample's workpiece frame (samples/wing-edge.nc's start region)
PARTNO/'TILT_LINE'
UNITS/MM
MULTAX/ON
LOADTL/1
SPINDL/18000,RPM,CLW
FROM/-40.,0.,80.,0.,0.,1.
FEDRAT/1000.,MMPM
GOTO/0.,0.,0.
FEDRAT/4000.,MMPM
GOTO/200.,0.,0.,0.258819,0.,0.965926
GOTO/400.,20.,0.,0.,0.258819,0.965926
GOTO/600.,20.,0.,0.,0.,1.
RAPID
GOTO/600.,20.,80.
SPINDL/OFF
END
FINI
"""
# the same points and tool axes (tip to spindle) by hand, mm: the end of each move
ENDS = [((-40, 0, 80), (0, 0, 1)), ((0, 0, 0), (0, 0, 1)), ((200, 0, 0), (0.258819, 0, 0.965926)),
        ((400, 20, 0), (0, 0.258819, 0.965926)), ((600, 20, 0), (0, 0, 1)), ((600, 20, 80), (0, 0, 1))]


def test_convert_and_verify_an_apt_program(tmp_path: Path) -> None:
    from redundpost.machine.model import load_machine

    src, out, rep = tmp_path / "line.apt", tmp_path / "line.nc", tmp_path / "line.json"
    src.write_text(LINE)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "-q"])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["orientation_error"] == "axis"  # an APT program always runs with the spin free
    assert report["free_spin"]["tool_axis_deg"]["max"] < 0.01
    text = out.read_text()
    assert "orientation error axis" in text and "(PARTNO TILT_LINE)" in text and "T1 M6" in text
    m = load_machine("kr500-rail")
    blocks = list(dialects.get("rs274-named").read_blocks(out, m))
    p, R = m.fk_batch(m.from_output(np.stack([b.values for b in blocks])))
    # every block end programmed by hand is reached: the nearest written pose is on it, tool axis too
    for point, axis in ENDS:
        k = int(np.argmin(np.linalg.norm(p * 1e3 - point, axis=1)))
        assert np.linalg.norm(p[k] * 1e3 - point) < 0.01
        z = -np.array(axis) / np.linalg.norm(axis)
        assert math.degrees(math.acos(min(1.0, float(R[k][:, 2] @ z)))) < 0.01
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output


def test_camworks_words_notes_and_comments() -> None:
    """CSI_SET_* are comments with one warning, TRNTYP/WORLD and CSYS frames do not move the
    points (CAMWorks' CL data is in the part frame), CUTCOM/LEFT on centre-line data one note."""
    warnings: list[str] = []
    items = _items("""UNIT/MM
CSI_SET_FLUTE_LENGTH/19.
CSI_SET_EXTENSION_LENGTH/25.
TRNTYP/WORLD,0,0,0
CSYS/1.,0,0,0,0,1.,0,0,0,0,1.,0
FROM/10,20,30
FEDRAT/600,MMPM
CUTCOM/LEFT
GOTO/40,20,30
CUTCOM/OFF
TRNTYP/WORLD,0,0,0
CSYS/0,0,1.,0,1.,0,0,0,0,1.,0,0
GOTO/50,20,30,1,0,0
CUTCOM/RIGHT
GOTO/50,40,30,1,0,0
FINI
""", warn=warnings.append)
    comments = [i.text for i in items if isinstance(i, Event)]
    assert comments == ["CSI_SET_FLUTE_LENGTH 19.", "CSI_SET_EXTENSION_LENGTH 25."]
    segs = [i for i in items if isinstance(i, Segment)]
    assert [s.end[:3] for s in segs] == [pytest.approx(v) for v in
                                         ((0.01, 0.02, 0.03), (0.04, 0.02, 0.03), (0.05, 0.02, 0.03), (0.05, 0.04, 0.03))]
    assert _z(segs[-1].end) == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)  # the axis as written: +x, TCP z -x
    assert [w.split(": ", 1)[0] for w in warnings] == ["t.apt:2:1", "t.apt:8:1", "t.apt:10:1", "t.apt:12:1"]
    assert "no offset is applied" in warnings[1] and "CSYS work plane (z 1,0,0)" in warnings[3]
