"""Siemens NX CLSF reader (redundpost.inputs.clsf): hand-made NX-style files against hand geometry.

By hand: NX's CIRCLE runs clockwise about its written axis (tangent continuity in NX files); a
tool axis i j k (tip to spindle) gives the TCP z axis -(i, j, k); FEDRAT/MMPM,250 is 250 / 60 mm/s;
an MCS with origin o and axes X, Y maps its point p to o + [X Y Z] p; the cubic B-spline with
control points P0..P4 and knots 0,0,0,0, 0.5, 1,1,1,1 passes at u = 0.5 through
(P1 + 2 P2 + P3) / 4 (de Boor by hand: at the simple knot 0.5 the three non-zero basis functions
are 1/4, 1/2, 1/4).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import GcodeError
from redundpost.inputs import detect, tool_vector
from redundpost.inputs.clsf.reader import NURBS_TOL, read_text
from redundpost.path.geometry import segment_length
from redundpost.program import Event, Segment
from redundpost.rotations import abc_to_matrix

HEAD = """TOOL PATH/CONTOUR_1,TOOL,EM10
TLDATA/MILL,10.0000,0.0000,50.0000,0.0000,0.0000
MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,1.0000000,0.0000000
$$ centerline data
PAINT/PATH
PAINT/COLOR,186
"""


def _items(text: str, warn=None) -> list:
    return list(read_text(text, file="t.cls", warn=warn))


def _segments(text: str, warn=None) -> list[Segment]:
    return [i for i in _items(text, warn) if isinstance(i, Segment)]


def _mm(pose) -> np.ndarray:
    return np.array(pose[:3]) * 1e3


def _z(pose) -> np.ndarray:
    return abc_to_matrix(*pose[3:])[:, 2]


def test_detected_by_its_tool_path_header(tmp_path: Path) -> None:
    nx, commented, apt = tmp_path / "a.cls", tmp_path / "b.clsf", tmp_path / "c.cls"
    nx.write_text(HEAD + "GOTO/0,0,0\nEND-OF-PATH\n")
    commented.write_text("$$ written by NX\n" + HEAD)
    apt.write_text("$$ an APT file\nGOTO/0,0,0\n")
    assert (detect(nx), detect(commented), detect(apt)) == ("clsf", "clsf", "apt")
    assert tool_vector(nx) and tool_vector(apt, "clsf")  # the spin is free, as for APT


def test_fedrat_both_orders_rapid_and_five_axis_gotos() -> None:
    segs = _segments(HEAD + """LOAD/TOOL,2,ADJUST,2
SELECT/TOOL,2
RAPID
GOTO/0.0000,0.0000,50.0000,0.0000000,0.0000000,1.0000000
FEDRAT/MMPM,250.0000
GOTO/0.0000,0.0000,0.0000
GOTO/100.0000,0.0000,0.0000,0.5000000,0.0000000,0.8660254
FEDRAT/600.0000,MMPM
GOTO/100.0000,50.0000,0.0000,0.0000000,-0.5000000,0.8660254
RAPID
GOTO/100.0000,50.0000,80.0000
END-OF-PATH
""")
    assert [s.kind for s in segs] == ["start", "line", "line", "line", "rapid"]
    assert segs[1].feed == pytest.approx(250e-3 / 60) and segs[3].feed == pytest.approx(600e-3 / 60)
    assert _mm(segs[2].end) == pytest.approx((100, 0, 0))
    assert _z(segs[2].end) == pytest.approx((-0.5, 0.0, -math.sqrt(3) / 2), abs=1e-7)
    assert _z(segs[3].end) == pytest.approx((0.0, 0.5, -math.sqrt(3) / 2), abs=1e-7)
    assert _z(segs[4].end) == pytest.approx(_z(segs[3].end))  # kept by the 3-value GOTO


def test_events_notes_and_ignored_words() -> None:
    warnings: list[str] = []
    items = _items(HEAD + """LOAD/TOOL,2,ADJUST,2
GOTO/0,0,10
FEDRAT/MMPM,100
CUTCOM/LEFT,XYPLAN
GOTO/0,20,10
CUTCOM/OFF
PAINT/TOOL,NOMORE
END-OF-PATH
""", warn=warnings.append)
    events = [(i.kind, i.text) for i in items if isinstance(i, Event)]
    assert events == [("comment", "TOOL PATH CONTOUR_1,TOOL,EM10"), ("T", "T2"), ("M", "M6")]
    assert [w.split(": ", 1)[0] for w in warnings] == ["t.cls:2:1", "t.cls:10:1", "t.cls:12:1"]
    assert "TLDATA ignored" in warnings[0] and "no offset is applied" in warnings[1]


def test_circle_clockwise_about_its_written_axis_tangent_to_its_neighbours() -> None:
    """In along -y to (0,0), a quarter circle about (10,0) to (10,-10), out along +x: with NX's
    axis (0,0,-1) only the counter-clockwise-about-+z quarter (90 deg, 5 pi mm) is tangent to both
    moves; the other direction would be a 270 deg arc starting along +y."""
    segs = _segments(HEAD + """GOTO/0,50,0
FEDRAT/MMPM,300
GOTO/0,0,0
CIRCLE/10.0000,0.0000,0.0000,0.0000000,0.0000000,-1.0000000,10.0000,0.0600,0.5000,10.0000,0.0000
GOTO/10.0000,-10.0000,0.0000
GOTO/30.0000,-10.0000,0.0000
""")
    arc = segs[2]
    assert arc.kind == "arc" and arc.normal == 2 and arc.clockwise is False  # counter-clockwise seen down +z
    assert segment_length(arc) * 1e3 == pytest.approx(5 * math.pi)
    c = np.array(arc.center) * 1e3
    s, e = _mm(arc.start), _mm(arc.end)
    turn = -1.0 if arc.clockwise else 1.0
    t_start = turn * np.cross([0, 0, 1], s - c)
    t_end = turn * np.cross([0, 0, 1], e - c)
    d_in = _mm(segs[1].end) - _mm(segs[1].start)
    d_out = _mm(segs[3].end) - _mm(segs[3].start)
    assert t_start @ d_in / np.linalg.norm(t_start) / np.linalg.norm(d_in) == pytest.approx(1.0)
    assert t_end @ d_out / np.linalg.norm(t_end) / np.linalg.norm(d_out) == pytest.approx(1.0)


def test_circle_with_axis_plus_z_runs_clockwise_seen_down_z() -> None:
    segs = _segments(HEAD + """GOTO/20,30,0
FEDRAT/MMPM,300
GOTO/20,0,0
CIRCLE/10.0000,0.0000,0.0000,0.0000000,0.0000000,1.0000000,10.0000,0.0600,0.5000,10.0000,0.0000
GOTO/10.0000,-10.0000,0.0000
GOTO/-10.0000,-10.0000,0.0000
""")
    # in along -y at (20,0), the quarter to (10,-10) clockwise about +z, out along -x: 5 pi mm
    assert segs[2].clockwise is True and segment_length(segs[2]) * 1e3 == pytest.approx(5 * math.pi)


def test_msys_points_in_the_mcs_and_a_second_mcs_brought_into_the_first() -> None:
    warnings: list[str] = []
    segs = _segments("""TOOL PATH/OP1,TOOL,EM10
MSYS/0,0,0,0,1,0,1,0,0
GOTO/10,0,5,0,0,1
END-OF-PATH
TOOL PATH/OP2,TOOL,EM10
MSYS/0,0,0,0,1,0,1,0,0
RAPID
GOTO/20,0,5
END-OF-PATH
TOOL PATH/OP3,TOOL,EM10
MSYS/100,0,0,0,1,0,-1,0,0
RAPID
GOTO/10,0,5,1,0,0
END-OF-PATH
""", warn=warnings.append)
    # the first MCS (X = y, Y = x, Z down in NX's absolute frame) is the program frame: as written
    assert _mm(segs[0].end) == pytest.approx((10, 0, 5)) and _mm(segs[1].end) == pytest.approx((20, 0, 5))
    assert [w.split(": ", 1)[0] for w in warnings] == ["t.cls:2:1"] and "MCS z 0,0,-1" in warnings[0]
    # OP3: Z3 = X3 x Y3 = (0,1,0) x (-1,0,0) = (0,0,1); absolute o3 + R3 p = (100,0,0) + 10 X3 + 5 Z3
    # = (100,10,5); in the first MCS, R1^T (a - o1): x = a . (0,1,0) = 10, y = a . (1,0,0) = 100,
    # z = a . (0,0,-1) = -5; the axis R3 (1,0,0) = (0,1,0) absolute is (1,0,0) in the first MCS
    assert _mm(segs[2].end) == pytest.approx((10, 100, -5))
    assert _z(segs[2].end) == pytest.approx((-1.0, 0.0, 0.0), abs=1e-9)


def test_nurbs_through_the_hand_computed_point() -> None:
    from scipy.interpolate import BSpline

    segs = _segments(HEAD + """GOTO/0,0,0
FEDRAT/MMPM,600
NURBS/
KNOT/0.5000000,$
1.0000000
CNTRL/10,0,0
CNTRL/20,10,0
CNTRL/30,0,0
CNTRL/40,0,0
GOTO/40,0,20
""")
    chords = [s for s in segs if s.line == 9]
    assert all(s.kind == "line" and s.feed == pytest.approx(0.01) for s in chords) and len(chords) > 4
    ends = np.array([_mm(s.end) for s in chords])
    assert _mm(chords[0].start) == pytest.approx((0, 0, 0)) and ends[-1] == pytest.approx((40, 0, 0))
    # the knot's point (P1 + 2 P2 + P3) / 4 = (20, 5, 0) is a chord end (the spans end at the knots)
    assert np.min(np.linalg.norm(ends - (20.0, 5.0, 0.0), axis=1)) < 1e-9
    # the polyline stays within NURBS_TOL of the curve (scipy's B-spline as an independent evaluator)
    P = np.array([[0, 0, 0], [10, 0, 0], [20, 10, 0], [30, 0, 0], [40, 0, 0]], dtype=float)
    curve = BSpline(np.array([0, 0, 0, 0, 0.5, 1, 1, 1, 1.0]), P, 3)
    poly = np.vstack([[0, 0, 0], ends])
    for u in np.linspace(0, 1, 401):
        q = curve(u)
        a, b = poly[:-1], poly[1:]
        t = np.clip(np.einsum("ij,ij->i", q - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
        assert np.min(np.linalg.norm(a + t[:, None] * (b - a) - q, axis=1)) <= NURBS_TOL * 1e3 + 1e-12
    assert segs[-1].kind == "line" and _mm(segs[-1].end) == pytest.approx((40, 0, 20))


@pytest.mark.parametrize("text, where, what", [
    (HEAD + "GOTO/0,0,9\nGODLTA/0,0,5\n", "t.cls:8:1", "unsupported NX CLSF statement GODLTA/"),
    (HEAD + "GOTO/0,0,9\nCYCLE/TAP,RAPTO,3,FEDTO,-5,MMPM,250\n", "t.cls:8:7", "unsupported NX CLSF cycle"),
    (HEAD + "CSYS/1,0,0,0,0,1,0,0,0,0,1,0\n", "t.cls:7:1", "unsupported NX CLSF statement CSYS/"),
    (HEAD + "GOTO/0,0,0\nFEDRAT/MMPM,100\nNURBS/\nKNOT/0.5,0.7,1.0\nCNTRL/1,0,0\n", "t.cls:9:1", "do not make a spline"),
    (HEAD + "GOTO/0,0,0\nCNTRL/1,0,0\n", "t.cls:8:1", "CNTRL outside a NURBS"),
    ("TOOL PATH/A,TOOL,B\nMSYS/0,0,0,1,0,0,1,0,0\n", "t.cls:2:1", "orthonormal"),
])
def test_unsupported_and_bad_statements_are_located_errors(text: str, where: str, what: str) -> None:
    with pytest.raises(GcodeError) as err:
        _segments(text)
    assert str(err.value).startswith(where) and what in str(err.value), str(err.value)


def test_the_apt_reader_names_the_nx_dialect() -> None:
    from redundpost.inputs.apt.reader import read_text as read_apt

    with pytest.raises(GcodeError) as err:
        list(read_apt(HEAD, file="t.cls"))
    assert str(err.value).startswith("t.cls:1:1:") and "--input-dialect clsf" in str(err.value)


def test_input_dialect_option_and_check(tmp_path: Path) -> None:
    src = tmp_path / "part.txt"
    src.write_text("$$ no header\nGOTO/0,0,0\nFEDRAT/MMPM,600\nGOTO/10,0,0\n")
    res = CliRunner().invoke(main, ["check", str(src), "--input-dialect", "clsf"])
    assert res.exit_code == 0, res.output
    assert "path 10.000 mm" in res.output


def test_the_nx_sample_converts_and_verifies(tmp_path: Path) -> None:
    src = Path(__file__).resolve().parents[3] / "samples" / "nx-contour.cls"
    out = tmp_path / "nx.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output
