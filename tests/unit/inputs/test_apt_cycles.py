"""APT drilling cycles (CYCLE/DRILL, DEEP, DEEP2, OFF) expanded into motion: hand-made CL files
against positions and times worked out by hand.

Reading (redundpost/inputs/apt/cycles.py): from the hole point P along the tool axis a (tip to
spindle), RTRCTO c is the clearance plane P + c a, RAPTO r the rapid plane P + r a, FEDTO d the
depth P - d a. Per hole: rapid to the clearance point, rapid to the rapid plane, feed to depth
(pecks: back to the rapid plane by rapid, down again by rapid to 0.254 mm above the depth reached),
rapid back to the clearance point.

Times (kr500-rail: path acceleration a = 2000 mm/s^2, rapid 1000 mm/s): every junction here is a
stop (rapid <-> feed, or a 90 deg corner), so each block is a trapezoid from rest to rest: a feed
block S at v takes S / v + v / a when S >= v^2 / a, a rapid S < v^2 / a = 500 mm is a triangle of
2 sqrt(S / a).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from redundpost.errors import GcodeError
from redundpost.inputs.apt.reader import read_text
from redundpost.machine.model import load_machine
from redundpost.path.sampler import plan_program
from redundpost.path.timelaw import TimeLaw
from redundpost.program import Segment
from redundpost.rotations import abc_to_matrix

TWO_HOLES = """UNITS/MM
$$ the tool waits at the clearance height above the first hole, as CAMWorks places it
FROM/1500,0,30
CYCLE/INIT
CYCLE/DRILL,FEDTO,10.,MMPM,300.,RAPTO,5.,RTRCTO,30.,DWELL,0
GOTO/1500,0,0
GOTO/1540,0,0
CYCLE/OFF
FINI
"""


def _segments(text: str, warn=None) -> list[Segment]:
    return [i for i in read_text(text, file="t.apt", warn=warn) if isinstance(i, Segment)]


def _moves(segs: list[Segment]) -> list[tuple]:
    """(kind, end mm rounded to 1e-6, feed mm/s or None) of every segment after the start."""
    return [(s.kind, tuple(round(v * 1e3, 6) for v in s.end[:3]),
             None if s.feed is None else round(s.feed * 1e3, 9)) for s in segs[1:]]


def test_drill_two_holes_positions() -> None:
    segs = _segments(TWO_HOLES)
    assert segs[0].kind == "start" and segs[0].end[:3] == pytest.approx((1.5, 0.0, 0.03))
    # by hand: clearance z 0 + 30, rapid plane z 0 + 5, bottom z 0 - 10; feed 300 mm/min = 5 mm/s;
    # the first hole's positioning move (already at its clearance point) is left out
    assert _moves(segs) == [
        ("rapid", (1500.0, 0.0, 5.0), None), ("line", (1500.0, 0.0, -10.0), 5.0), ("rapid", (1500.0, 0.0, 30.0), None),
        ("rapid", (1540.0, 0.0, 30.0), None), ("rapid", (1540.0, 0.0, 5.0), None),
        ("line", (1540.0, 0.0, -10.0), 5.0), ("rapid", (1540.0, 0.0, 30.0), None)]
    assert [s.line for s in segs[1:]] == [6, 6, 6, 7, 7, 7, 7]  # each move at its hole's GOTO


def test_drill_two_holes_duration_by_hand() -> None:
    law = TimeLaw.from_machine(load_machine("kr500-rail"))
    assert law.path_acc == pytest.approx(2.0) and law.rapid_speed == pytest.approx(1.0)
    a = 2000.0  # mm/s^2
    rapid = lambda s: 2.0 * math.sqrt(s / a)  # noqa: E731 (triangle, S < 500 mm)
    feed = 15.0 / 5.0 + 5.0 / a  # 15 mm at 5 mm/s, from rest to rest
    by_hand = (rapid(25) + feed + rapid(40)) + (rapid(40) + rapid(25) + feed + rapid(40))
    assert by_hand == pytest.approx(7.300742, abs=1e-6)
    plan = plan_program(iter(read_text(TWO_HOLES, file="t.apt")), law)
    assert plan.duration_s == pytest.approx(by_hand, abs=1e-9)


def test_deep_pecks_with_full_retracts_and_dwell() -> None:
    segs = _segments("""FROM/0,0,50
CYCLE/DEEP,FEDTO,10.,INCR,4.,MMPM,120.,RAPTO,2.,RTRCTO,20.,DWELL,0.5
GOTO/0,0,0
CYCLE/OFF
""")
    # pecks to 4, 8, 10 mm below z 0; each later one rapids down to 0.254 mm above the last depth
    assert [(k, e[2]) for k, e, _ in _moves(segs)] == [
        ("rapid", 20.0), ("rapid", 2.0), ("line", -4.0), ("rapid", 2.0), ("rapid", -3.746), ("line", -8.0),
        ("rapid", 2.0), ("rapid", -7.746), ("line", -10.0), ("dwell", -10.0), ("rapid", 20.0)]
    assert [s.duration for s in segs if s.kind == "dwell"] == [0.5]
    assert [s.feed for s in segs if s.kind == "line"] == [pytest.approx(0.002)] * 3  # 120 mm/min


def test_deep2_first_and_later_pecks_along_a_side_axis() -> None:
    """CAMWorks' DEEP2 (first peck, then the sub-pecks) on a hole drilled along -x: the tool axis
    (tip to spindle) +x, so the planes lie at x = P + c, the depths at x = P - d."""
    segs = _segments("""MULTAX/ON
FROM/60,10,5,1,0,0
CYCLE/DEEP2,FEDTO,9.,1STPECK,5.,SUBPECK,2.,MMPM,60.,RAPTO,3.,RTRCTO,25.
GOTO/40,10,5,1,0,0
CYCLE/OFF
""")
    got = [(k, e) for k, e, _ in _moves(segs)]
    assert got == [("rapid", (65.0, 10.0, 5.0)), ("rapid", (43.0, 10.0, 5.0)), ("line", (35.0, 10.0, 5.0)),
                   ("rapid", (43.0, 10.0, 5.0)), ("rapid", (35.254, 10.0, 5.0)), ("line", (33.0, 10.0, 5.0)),
                   ("rapid", (43.0, 10.0, 5.0)), ("rapid", (33.254, 10.0, 5.0)), ("line", (31.0, 10.0, 5.0)),
                   ("rapid", (65.0, 10.0, 5.0))]
    # the TCP z axis is the tool axis' opposite, -x, all along
    for s in segs:
        assert abc_to_matrix(*s.end[3:])[:, 2] == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)


def test_nx_keyword_order_and_rtrcto_left_out() -> None:
    """NX writes RAPTO first and no RTRCTO: the clearance is then the rapid plane."""
    segs = _segments("""FROM/0,0,3
CYCLE/DRILL,RAPTO,3.0000,FEDTO,6.0000,MMPM,250.0000
GOTO/0,0,0
CYCLE/OFF
""")
    # already at the clearance (= rapid) plane z 3: feed to -6, rapid back to 3
    assert [(k, e[2]) for k, e, _ in _moves(segs)] == [("line", -6.0), ("rapid", 3.0)]


def test_after_cycle_off_the_modal_feed_returns() -> None:
    segs = _segments("""FROM/0,0,30
FEDRAT/600,MMPM
CYCLE/DRILL,FEDTO,1.,MMPM,60.,RAPTO,2.,RTRCTO,30.
GOTO/0,0,0
CYCLE/OFF
GOTO/10,0,30
""")
    assert segs[-1].kind == "line" and segs[-1].feed == pytest.approx(0.01)
    assert segs[-3].feed == pytest.approx(0.001)


@pytest.mark.parametrize("text, where, what", [
    ("FROM/0,0,9\nCYCLE/TAP,FEDTO,1,MMPM,9,RAPTO,1\n", "t.apt:2:7", "unsupported cycle"),
    ("FROM/0,0,9\nCYCLE/DRILL,MMPM,9,RAPTO,1\n", "t.apt:2:1", "missing FEDTO"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,1,RAPTO,1\n", "t.apt:2:1", "missing MMPM"),
    ("FROM/0,0,9\nCYCLE/DEEP,FEDTO,1,MMPM,9,RAPTO,1\n", "t.apt:2:1", "missing INCR"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,1,MMPM,9,RAPTO,1,CLEAR,4\n", "t.apt:2:36", "unsupported parameter 'CLEAR'"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,1,MMPR,0.1,RAPTO,1\n", "t.apt:2:21", "feed per revolution"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,1,MMPM,9,RAPTO,1,4\n", "t.apt:2:36", "has no keyword"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,1,MMPM,9,RAPTO\n", "t.apt:2:28", "must be followed by a number"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,-1,MMPM,9,RAPTO,1\n", "t.apt:2:19", "zero or positive"),
    ("FROM/0,0,9\nCYCLE/DRILL,FEDTO,1,MMPM,9,RAPTO,1\nGODLTA/5\n", "t.apt:3:1", "GODLTA inside the CYCLE/DRILL"),
    ("CYCLE/DRILL,FEDTO,1,MMPM,9,RAPTO,1\nGOTO/0,0,0\n", "t.apt:2:1", "before the tool is positioned"),
    ("FROM/0,0,9\nCYCLE/OFF,1\n", "t.apt:2:11", "takes no parameters"),
])
def test_unsupported_forms_are_located_errors(text: str, where: str, what: str) -> None:
    with pytest.raises(GcodeError) as err:
        _segments(text)
    assert str(err.value).startswith(where) and what in str(err.value), str(err.value)


def test_hole_steps_geometry_on_a_tilted_axis() -> None:
    """The planes follow the tool axis, whatever its direction: axis (0, sin 30, cos 30)."""
    from redundpost.inputs.apt.cycles import Cycle, hole_steps

    a = np.array([0.0, 0.5, math.sqrt(3) / 2])
    P = np.array([0.1, 0.0, 0.0])
    c = Cycle("DRILL", 0.004, 0.001, 0.002, 0.01, 0.0, None, None, 1, 1)
    steps = hole_steps(c, P, a, P + 0.05 * a)
    assert [k for k, _ in steps] == ["rapid", "rapid", "feed", "rapid"]
    assert steps[0][1] == pytest.approx(P + 0.010 * a) and steps[1][1] == pytest.approx(P + 0.002 * a)
    assert steps[2][1] == pytest.approx(P - 0.004 * a) and steps[3][1] == pytest.approx(P + 0.010 * a)


def test_verify_passes_on_a_drilled_hole(tmp_path) -> None:
    from click.testing import CliRunner

    from redundpost.cli import main

    src, out = tmp_path / "hole.apt", tmp_path / "hole.nc"
    src.write_text("FROM/1500,0,25\nCYCLE/DRILL,FEDTO,5.,MMPM,300.,RAPTO,3.,RTRCTO,25.\nGOTO/1500,0,0\nCYCLE/OFF\n")
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0, res.output
