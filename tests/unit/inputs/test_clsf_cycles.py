"""NX CLSF drilling cycles, GOHOME and CIRCLE/...,TIMES: hand-made NX-style files against
positions worked out by hand.

By hand, from what NX's own post does when it expands a cycle (Post Builder's
pb_cmd_simulated_cycles.tcl, redundpost/inputs/apt/cycles.py): RAPTO r, FEDTO f (negative: below)
and RTRCTO c are distances from the hole point P along the tool axis a; the approach to P + r a
moves across a first when it goes down and up along a first when it rises; DRILL feeds to P + f a
and rapids to P + c a (c = r when left out); DEEP pecks by STEP s, back to P + r a after each peck,
then rapid down to r above the depth reached; BRKCHP rapids back by r after each peck instead.
GOHOME is a rapid to its point (NX's MOM_gohome_move calls MOM_rapid_move). CIRCLE TIMES n:
n - 1 full turns before the arc to the GOTO (see the reader's docstring for the geometry).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import GcodeError
from redundpost.inputs.clsf.reader import read_text
from redundpost.path.geometry import segment_length
from redundpost.program import Segment
from redundpost.rotations import abc_to_matrix

HEAD = """TOOL PATH/DRILLING,TOOL,D8
TLDATA/DRILL,8.0000,0.0000,50.0000,0.0000,118.0000
MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,1.0000000,0.0000000
$$ centerline data
PAINT/PATH
"""


def _segments(text: str, warn=None) -> list[Segment]:
    return [i for i in read_text(text, file="t.cls", warn=warn) if isinstance(i, Segment)]


def _moves(segs: list[Segment]) -> list[tuple]:
    """(kind, end mm rounded to 1e-6, feed mm/min or None) of every segment after the start."""
    return [(s.kind, tuple(round(v * 1e3, 6) + 0.0 for v in s.end[:3]),
             None if s.feed is None else round(s.feed * 6e4, 6)) for s in segs[1:]]


def test_deep_pecks_and_the_split_approach_between_holes() -> None:
    segs = _segments(HEAD + """CYCLE/DRILL,DEEP,RAPTO,3.0000,FEDTO,-10.0000,RTRCTO,20.0000,STEP,4.0000,MMPM,120.0000
GOTO/10.0000,0.0000,0.0000,0.0000000,0.0000000,1.0000000
GOTO/30.0000,0.0000,5.0000
CYCLE/OFF
END-OF-PATH
""")
    # the first hole is the first positioning: the start pose is its rapid plane, z 0 + 3
    assert segs[0].kind == "start" and segs[0].end[:3] == pytest.approx((0.010, 0.0, 0.003))
    f = 120.0
    assert _moves(segs) == [
        # hole 1 (P z 0): pecks to -4, -8, -10; restarts 3 above the depth reached: -1, -5
        ("line", (10.0, 0.0, -4.0), f), ("rapid", (10.0, 0.0, 3.0), None),
        ("rapid", (10.0, 0.0, -1.0), None), ("line", (10.0, 0.0, -8.0), f), ("rapid", (10.0, 0.0, 3.0), None),
        ("rapid", (10.0, 0.0, -5.0), None), ("line", (10.0, 0.0, -10.0), f), ("rapid", (10.0, 0.0, 20.0), None),
        # to hole 2 (P z 5): its rapid plane z 8 is below the tool (z 20): across first, then down
        ("rapid", (30.0, 0.0, 20.0), None), ("rapid", (30.0, 0.0, 8.0), None),
        ("line", (30.0, 0.0, 1.0), f), ("rapid", (30.0, 0.0, 8.0), None),
        ("rapid", (30.0, 0.0, 4.0), None), ("line", (30.0, 0.0, -3.0), f), ("rapid", (30.0, 0.0, 8.0), None),
        ("rapid", (30.0, 0.0, 0.0), None), ("line", (30.0, 0.0, -5.0), f), ("rapid", (30.0, 0.0, 25.0), None)]
    assert {s.line for s in segs[1:9]} == {7} and {s.line for s in segs[9:]} == {8}


def test_drill_rising_approach_goes_up_first_and_rtrcto_left_out() -> None:
    segs = _segments(HEAD + """FROM/0.0000,0.0000,2.0000,0.0000000,0.0000000,1.0000000
CYCLE/DRILL,RAPTO,3.0000,FEDTO,0.0000,MMPM,250.0000
GOTO/40.0000,0.0000,10.0000
CYCLE/OFF
GOHOME/40.0000,0.0000,100.0000
END-OF-PATH
""")
    # from z 2 up to the rapid plane z 13: along the axis first, then across; FEDTO 0 feeds to P
    # itself; no RTRCTO: back to the rapid plane; GOHOME: a rapid to its point
    assert _moves(segs) == [("rapid", (0.0, 0.0, 13.0), None), ("rapid", (40.0, 0.0, 13.0), None),
                            ("line", (40.0, 0.0, 10.0), 250.0), ("rapid", (40.0, 0.0, 13.0), None),
                            ("rapid", (40.0, 0.0, 100.0), None)]
    assert segs[-1].line == 10


def test_break_chip_backs_off_by_rapto_and_a_side_axis() -> None:
    """Tool axis +x (a side hole): the planes lie along x; BRKCHP stays in the hole."""
    segs = _segments(HEAD + """FROM/50.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000
CYCLE/DRILL,BRKCHP,RAPTO,2.0000,FEDTO,-7.0000,RTRCTO,10.0000,STEP,3.0000,MMPM,60.0000
GOTO/0.0000,0.0000,0.0000
CYCLE/OFF
""")
    # approach from x 50 down the axis to x 2; pecks to -3, -6, -7, each restart 2 above the depth
    # reached (x -1, x -4); the retract to x 10
    assert _moves(segs) == [
        ("rapid", (2.0, 0.0, 0.0), None), ("line", (-3.0, 0.0, 0.0), 60.0),
        ("rapid", (-1.0, 0.0, 0.0), None), ("line", (-6.0, 0.0, 0.0), 60.0),
        ("rapid", (-4.0, 0.0, 0.0), None), ("line", (-7.0, 0.0, 0.0), 60.0), ("rapid", (10.0, 0.0, 0.0), None)]
    for s in segs:  # the TCP z axis is -(1, 0, 0) all along
        assert abc_to_matrix(*s.end[3:])[:, 2] == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)


def test_deep_without_a_step_drills_once_with_a_warning() -> None:
    warnings: list[str] = []
    segs = _segments(HEAD + """CYCLE/DRILL,DEEP,RAPTO,3.0000,FEDTO,-6.0000,MMPM,250.0000
GOTO/0.0000,0.0000,0.0000,0.0000000,0.0000000,1.0000000
CYCLE/OFF
""", warnings.append)
    assert _moves(segs) == [("line", (0.0, 0.0, -6.0), 250.0), ("rapid", (0.0, 0.0, 3.0), None)]
    assert any(w.startswith("t.cls:6:1:") and "without a STEP" in w for w in warnings), warnings


def test_cycle_points_follow_a_second_msys() -> None:
    """A later MSYS shifted by (100, 0, 0) and turned a half turn about z: its hole point (5, 0, 0)
    and axis (0, 0, 1) are (95, 0, 0) and (0, 0, 1) in the first MCS."""
    segs = _segments(HEAD + """GOTO/95.0000,0.0000,50.0000,0.0000000,0.0000000,1.0000000
END-OF-PATH
TOOL PATH/DRILLING_2,TOOL,D8
MSYS/100.0000,0.0000,0.0000,-1.0000000,0.0000000,0.0000000,0.0000000,-1.0000000,0.0000000
CYCLE/DRILL,RAPTO,2.0000,FEDTO,-4.0000,MMPM,100.0000
GOTO/5.0000,0.0000,0.0000
CYCLE/OFF
END-OF-PATH
""")
    assert _moves(segs) == [("rapid", (95.0, 0.0, 2.0), None), ("line", (95.0, 0.0, -4.0), 100.0),
                            ("rapid", (95.0, 0.0, 2.0), None)]


def test_circle_times_adds_full_turns_before_the_arc() -> None:
    segs = _segments(HEAD + """GOTO/10.0000,0.0000,3.0000,0.0000000,0.0000000,1.0000000
FEDRAT/MMPM,600.0000
CIRCLE/0.0000,0.0000,0.0000,0.0000000,0.0000000,-1.0000000,10.0000,0.0600,0.5000,10.0000,0.0000,TIMES,2
GOTO/0.0000,-10.0000,0.0000
END-OF-PATH
""")
    arc = segs[-1]
    assert arc.kind == "arc" and arc.turns == 1 and not arc.clockwise  # clockwise about -z
    # by hand: from angle 0 counter-clockwise about +z to 270 deg, plus one full turn: 630 deg of
    # radius 10 while z falls by 3, a helix of length hypot(10 * 630 deg, 3)
    assert segment_length(arc) * 1e3 == pytest.approx(math.hypot(10 * math.radians(630), 3), rel=1e-9)


def test_circle_times_on_a_closed_circle_is_n_turns() -> None:
    segs = _segments(HEAD + """GOTO/10.0000,0.0000,0.0000,0.0000000,0.0000000,1.0000000
FEDRAT/MMPM,600.0000
CIRCLE/0.0000,0.0000,0.0000,0.0000000,0.0000000,-1.0000000,10.0000,0.0600,0.5000,10.0000,0.0000,TIMES,3
GOTO/10.0000,0.0000,0.0000
""")
    assert segs[-1].turns == 2
    assert segment_length(segs[-1]) * 1e3 == pytest.approx(3 * 2 * math.pi * 10, rel=1e-9)


@pytest.mark.parametrize("text, where, what", [
    ("CYCLE/TAP,RAPTO,3,FEDTO,-5,MMPM,100\n", "t.cls:6:7", "unsupported NX CLSF cycle"),
    ("CYCLE/DRILL,DWELL,RAPTO,3,FEDTO,-5,MMPM,100\n", "t.cls:6:13", "unsupported NX cycle"),
    ("CYCLE/DRILL,RAPTO,3,FEDTO,-5,RTRCTO,AUTO,MMPM,100\n", "t.cls:6:37", "RTRCTO,AUTO"),
    ("CYCLE/DRILL,RAPTO,3,FEDTO,5,MMPM,100\n", "t.cls:6:1", "above the hole point"),
    ("CYCLE/DRILL,FEDTO,-5,MMPM,100\n", "t.cls:6:1", "missing RAPTO"),
    ("CYCLE/DRILL,RAPTO,3,FEDTO,-5\n", "t.cls:6:1", "missing MMPM"),
    ("CYCLE/DRILL,RAPTO,3,FEDTO,-5,STEP,2,MMPM,100\n", "t.cls:6:30", "unsupported parameter 'STEP'"),
    ("CYCLE/DRILL,RAPTO,-6,FEDTO,-5,MMPM,100\n", "t.cls:6:1", "above FEDTO"),
    ("CYCLE/DRILL,RAPTO,3,FEDTO,-5,MMPM,100\nGOHOME/0,0,50\n", "t.cls:7:1", "GOHOME inside the CYCLE/DRILL"),
    ("CYCLE/DRILL,RAPTO,3,FEDTO,-5,MMPM,100\nGOTO/0,0,0\nEND-OF-PATH\n", "t.cls:8:1", "END-OF-PATH inside"),
    ("CYCLE/OFF,1\n", "t.cls:6:11", "takes no parameters"),
    ("GOHOME/0,0\n", "t.cls:6:1", "expected 3 or 6 numbers"),
    ("GOTO/1,0,0\nFEDRAT/MMPM,100\nCIRCLE/0,0,0,0,0,1,1,0.06,0.5,10,0,TIMES,0\nGOTO/1,0,0\n", "t.cls:8:36",
     "whole number"),
    ("GOTO/1,0,0\nFEDRAT/MMPM,100\nCIRCLE/0,0,0,0,0,1,1,TIMES,2\nGOTO/1,0,0\n", "t.cls:8:22", "11 numbers"),
])
def test_unsupported_and_bad_forms_are_located_errors(text: str, where: str, what: str) -> None:
    with pytest.raises(GcodeError) as err:
        _segments(HEAD + text)
    assert str(err.value).startswith(where) and what in str(err.value), str(err.value)


PART = """TOOL PATH/DRILLING,TOOL,D8
TLDATA/DRILL,8.0000,0.0000,50.0000,0.0000,118.0000
MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,1.0000000,0.0000000
FROM/1500.0000,0.0000,50.0000,0.0000000,0.0000000,1.0000000
CYCLE/DRILL,DEEP,RAPTO,3.0000,FEDTO,-8.0000,RTRCTO,25.0000,STEP,3.0000,MMPM,180.0000
GOTO/1500.0000,0.0000,0.0000
GOTO/1530.0000,0.0000,0.0000
CYCLE/OFF
END-OF-PATH
TOOL PATH/HELIX,TOOL,D8
FEDRAT/MMPM,600.0000
GOTO/1560.0000,0.0000,3.0000
CIRCLE/1550.0000,0.0000,0.0000,0.0000000,0.0000000,-1.0000000,10.0000,0.0600,0.5000,8.0000,0.0000,TIMES,2
GOTO/1550.0000,-10.0000,0.0000
GOHOME/1550.0000,-10.0000,50.0000
END-OF-PATH
"""


def test_cycles_times_and_gohome_convert_and_verify(tmp_path: Path) -> None:
    src, out = tmp_path / "holes.cls", tmp_path / "holes.nc"
    src.write_text(PART)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output
    # block ends by hand: the start (FROM); hole 1: down the axis to z 3, pecks to -3, -6, -8 with
    # the rapids back to 3 and down to 0 and -3, the retract to 25 (9); hole 2: across at z 25 and
    # down to 3, then the same 8 (10); the feed to the helix start, the helix, GOHOME (3): 23
    assert "all 23 block ends reached" in res.output, res.output
    ends = [s for s in _segments(PART) if s.kind != "start"]
    assert len(ends) == 22 and np.min([s.end[2] for s in ends]) == pytest.approx(-0.008)
