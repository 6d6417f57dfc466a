"""Modal interpreter: constructs and errors; expected values derived by hand (mm -> m, deg -> rad)."""

from __future__ import annotations

import math

import pytest

from redundpost.path.geometry import arc_sweep, segment_length
from redundpost.errors import GcodeError
from redundpost.inputs.rs274.interpreter import interpret
from redundpost.inputs.rs274.parser import parse_text
from redundpost.program import Event, Segment

HOME = "G0 X0 Y0 Z0 A0 B0 C0\n"


def run(text: str, **kwargs) -> list:
    return list(interpret(parse_text(text), **kwargs))


def segments(text: str, **kwargs) -> list[Segment]:
    return [s for s in run(text, **kwargs) if isinstance(s, Segment)]


def error(text: str, **kwargs) -> GcodeError:
    with pytest.raises(GcodeError) as err:
        run(text, **kwargs)
    return err.value


def test_start_segment_then_line_with_feed_in_si() -> None:
    start, line = segments(HOME + "G1 X10 Y20 A90 F600\n")
    assert start.kind == "start" and start.start == start.end == (0.0,) * 6 and start.line == 1
    assert line.kind == "line" and line.line == 2
    assert line.end == pytest.approx((0.010, 0.020, 0.0, math.pi / 2, 0.0, 0.0))
    assert line.feed == pytest.approx(0.01)  # 600 mm/min = 10 mm/s


def test_inch_units_and_incremental() -> None:
    segs = segments(HOME + "G20 G91 G1 X1 F60\nX1\n")
    assert segs[1].end[0] == pytest.approx(0.0254) and segs[2].end[0] == pytest.approx(0.0508)
    assert segs[1].feed == pytest.approx(0.0254)  # 60 in/min = 1 in/s


def test_missing_axis_at_start_is_an_error_without_initial() -> None:
    err = error("G21\nG0 X1 Y2 Z3  B0 C0\n")
    assert (err.line, err.column) == (2, 4) and "A" in err.message


def test_initial_pose_fills_missing_axes() -> None:
    start = segments("G0 X1 Y2 Z3\n", initial=(0.5, 0.5, 0.5, 0.1, 0.2, 0.3))[0]
    assert start.end == pytest.approx((0.001, 0.002, 0.003, 0.1, 0.2, 0.3))


def test_incremental_unknown_axis_is_an_error() -> None:
    err = error("G91\nG0 X1 Y2\n", initial=(0.0,) * 6)
    assert (err.line, err.column) == (2, 4)


def test_inverse_time_duration() -> None:
    seg = segments(HOME + "G93 G1 X10 F2\n")[1]
    assert seg.duration == pytest.approx(30.0) and seg.feed is None


def test_dwell_seconds() -> None:
    seg = segments(HOME + "G4 P1.5\n")[1]
    assert seg.kind == "dwell" and seg.duration == 1.5 and seg.start == seg.end


def test_events_in_order_before_the_segment() -> None:
    out = run(HOME + "G1 X1 F100 (c1) M3 S1200 T2 ;end\n")
    assert [type(o).__name__ for o in out[1:]] == ["Event"] * 5 + ["Segment"]
    assert [(e.kind, e.text) for e in out[1:6]] == [
        ("comment", "c1"), ("M", "M3"), ("S", "S1200"), ("T", "T2"), ("comment", "end")]


def test_program_end_stops_reading() -> None:
    out = run(HOME + "M30\nG1 X1 this would be an error\n")
    assert out[-1] == Event("M", "M30", 2)


def test_work_offset_warns_and_is_ignored() -> None:
    warnings: list[str] = []
    seg = segments("G54 G0 X1 Y0 Z0 A0 B0 C0\n", warn=warnings.append)[0]
    assert seg.end[0] == pytest.approx(0.001)
    assert len(warnings) == 1 and warnings[0].startswith("<input>:1:1: work offsets")


def test_accepted_modal_words() -> None:
    warnings: list[str] = []
    segs = segments("G17 G40 G49 G61 G90 G94 G21\nG64 P0.1 Q1\nG43 H1\n" + HOME, warn=warnings.append)
    assert segs[0].kind == "start" and len(warnings) == 2


# --- arcs, checked against hand geometry ---------------------------------------------------------

def test_ijk_quarter_arc_ccw_xy() -> None:
    arc = segments("G0 X10 Y0 Z0 A0 B0 C0\nG3 X0 Y10 I-10 J0 F100\n")[1]
    assert arc.center == pytest.approx((0.0, 0.0, 0.0)) and not arc.clockwise and arc.normal == 2
    assert arc_sweep(arc) == pytest.approx(math.pi / 2)
    assert segment_length(arc) == pytest.approx(0.010 * math.pi / 2)


def test_r_form_small_and_large_arc() -> None:
    small = segments("G0 X0 Y0 Z0 A0 B0 C0\nG2 X10 Y0 R5.0 F100\n")[1]
    assert small.center == pytest.approx((0.005, 0.0, 0.0)) and small.clockwise
    # R -5 with chord 6 mm: centre 4 mm off the chord midpoint (3-4-5 triangle), > 180 deg arc.
    big = segments("G0 X0 Y0 Z0 A0 B0 C0\nG3 X6 Y0 R-5 F100\n")[1]
    assert big.center == pytest.approx((0.003, -0.004, 0.0))
    assert arc_sweep(big) == pytest.approx(2 * math.pi - 2 * math.atan2(3, 4))
    positive = segments("G0 X0 Y0 Z0 A0 B0 C0\nG3 X6 Y0 R5 F100\n")[1]
    assert positive.center == pytest.approx((0.003, 0.004, 0.0))


def test_full_circle_and_turns() -> None:
    arc = segments(HOME + "G2 X0 Y0 I5 F100\n")[1]
    assert arc_sweep(arc) == pytest.approx(2 * math.pi)
    helix = segments(HOME + "G3 Z3 I5 P2 F100\n")[1]
    assert helix.turns == 1 and arc_sweep(helix) == pytest.approx(4 * math.pi)
    assert segment_length(helix) == pytest.approx(math.hypot(0.005 * 4 * math.pi, 0.003))


# G18 axes (Z, X): start rel. centre (-10, 0) at angle pi, end (0, 10) at pi/2: CW a quarter.
# G19 axes (Y, Z): start rel. centre (0, -10) at -pi/2, end (10, 0) at 0: CW three quarters.
@pytest.mark.parametrize(("plane", "words", "center", "normal", "sweep"), [
    ("G18", "X10 Z10 K10", (0.0, 0.0, 0.010), 1, math.pi / 2),
    ("G19", "Y10 Z10 K10", (0.0, 0.0, 0.010), 0, 3 * math.pi / 2),
])
def test_other_planes(plane: str, words: str, center: tuple, normal: int, sweep: float) -> None:
    arc = segments(f"{HOME}{plane} G2 {words} F100\n")[1]
    assert arc.center == pytest.approx(center) and arc.normal == normal
    assert segment_length(arc) == pytest.approx(0.010 * sweep)


def test_g18_clockwise_quarter() -> None:
    # G18 plane axes (Z, X): from Z=0 X=0 around centre Z=10 X=0 to Z=10 X=10 -- looking down +Y,
    # (Z right, X up) the point goes from angle pi to angle pi/2: clockwise, a quarter.
    arc = segments(HOME + "G18 G2 X10 Z10 K10 F100\n")[1]
    assert arc_sweep(arc) == pytest.approx(math.pi / 2)


# --- errors with line and column -----------------------------------------------------------------

ERRORS = [
    ("G0 G1 X1", 1, 4, "motion"),
    ("G90 G91", 1, 5, "distance"),
    ("G20 G21", 1, 5, "units"),
    ("G17 G18", 1, 5, "plane"),
    ("G93 G94", 1, 5, "feed mode"),
    ("G54 G55", 1, 5, "work offset"),
    ("G0 X1 X2", 1, 7, "repeated X"),
    ("F1 F2", 1, 4, "repeated F"),
    ("X1 Y2", 1, 1, "no motion mode"),
    ("G80 X1", 1, 5, "no motion mode"),
    ("G10 X1", 1, 1, "not supported"),
    ("G41", 1, 1, "not supported"),
    ("G4", 1, 1, "G4 needs P"),
    ("G1 P2", 1, 4, "P word"),
    ("G1 H2", 1, 4, "H word without G43"),
    ("G43", 1, 1, "G43 needs an H"),
    ("G0 I2", 1, 4, "I word without"),
    ("G1 F-5", 1, 4, "negative feed"),
]


@pytest.mark.parametrize(("text", "line", "column", "message"), ERRORS)
def test_errors_before_start(text: str, line: int, column: int, message: str) -> None:
    err = error(text + "\n")
    assert (err.line, err.column) == (line, column) and message in err.message


MOTION_ERRORS = [
    ("G1 X1", 1, "no feed"),
    ("G94 Y3 G1", 8, "no feed"),
    ("G2 X10 Y0 F100", 1, "centre (I J K) or a radius"),
    ("G93 G1 X1", 5, "G93"),
    ("G2 X10 Y1 I5 F100", 1, "inconsistent arc"),
    ("G2 X10 R4 F100", 8, "inconsistent arc"),
    ("G2 X0 R4 F100", 7, "distinct start and end"),
    ("G2 X5 I5 R5 F100", 10, "both R and I J K"),
    ("G17 G2 X5 K5 F100", 11, "not in the selected plane"),
    ("G2 X0 I0 J0.0001 F100", 1, "radius is zero"),
    ("G53 G91 G0 X1", 1, "G53 needs G90"),
]


@pytest.mark.parametrize(("text", "column", "message"), MOTION_ERRORS)
def test_motion_errors(text: str, column: int, message: str) -> None:
    err = error(HOME + text + "\n")
    assert (err.line, err.column) == (2, column) and message in err.message


def test_feed_forgotten_after_inverse_time() -> None:
    err = error(HOME + "G1 X1 F100\nG93 G1 X2 F2\nG94 G1 X3\n")
    assert (err.line, err.column) == (4, 5) and "no feed" in err.message


def test_arc_tolerance_boundary() -> None:
    # radius 10 mm: the tolerance is max(0.002 mm, 1e-4 * 10 mm = 0.001 mm) = 0.002 mm.
    ok = segments(HOME + "G2 X20.0019 Y0 I10 F100\n")
    assert ok[1].kind == "arc"
    assert "inconsistent" in error(HOME + "G2 X20.0021 Y0 I10 F100\n").message


def test_first_positioning_block_cannot_be_an_arc_nor_dwell() -> None:
    assert error("G2 X1 Y1 Z0 A0 B0 C0 I1 F10\n").line == 1
    assert "pose unknown" in error("G4 P1\n").message


def test_stop_codes_act_after_the_blocks_motion_the_others_before() -> None:
    # RS274/NGC order of execution: spindle/tool/coolant words before the motion, M0 M1 M2 M30 after.
    items = run(HOME + "G1 X10 F600 M3 S1000 (cut)\nG1 X20 M0\nG1 X30 M30\n")
    kinds = [(type(i).__name__, getattr(i, "text", getattr(i, "kind", ""))) for i in items]
    assert kinds == [("Segment", "start"), ("Event", "M3"), ("Event", "S1000"), ("Event", "cut"),
                     ("Segment", "line"), ("Segment", "line"), ("Event", "M0"),
                     ("Segment", "line"), ("Event", "M30")]


def test_blocks_after_the_program_end_are_not_read_and_said_so() -> None:
    seen: list[str] = []
    items = run(HOME + "G1 X10 F600 M30\nG1 X20\n", warn=seen.append)
    assert [i.kind for i in items if isinstance(i, Segment)] == ["start", "line"]
    assert seen == ["<input>:3:1: the program ended with M2/M30 on line 2; this and the following blocks are not read"]


@pytest.mark.parametrize("word", ["M98", "M99"])
def test_subprogram_calls_are_refused_by_name(word: str) -> None:
    err = error(HOME + f"{word} P100\n")
    assert (err.line, err.column) == (2, 1)
    assert f"{word} subprogram calls and returns are not supported" in err.message
