"""Joint program reader: the accepted format and errors with line and column."""

from __future__ import annotations

import pytest

from redundpost.errors import GcodeError
from redundpost.dialects.rs274_named import (
    JointBlock,
    PassThrough,
    read_joint_items,
    read_joint_program,
    read_joint_text,
)

NAMES = ["E1", "A1", "A2", "A3", "A4", "A5", "A6"]
G1 = "N20 G1 E1=960.0123 A1=90.00001 A2=-49.36941 A3=96.75820 A4=0.00000 A5=42.61110 A6=0.00000 F15000.0000"
GOOD = "\n".join([
    "(redundpost 0.1.0 joint program)",
    "(source: wing-edge.nc)",
    "G90 G93",
    "N10 G0 E1=960.0000 A1=90.00000 A2=-49.36940 A3=96.75826 A4=0.00000 A5=42.61114 A6=0.00000",
    "T1 M6 (router D10)",
    "S18000 M3",
    G1,
    "M30",
]) + "\n"


def test_reads_blocks_in_output_order_with_block_times():
    blocks = list(read_joint_text(GOOD, NAMES))
    assert [(b.line, b.number, b.kind) for b in blocks] == [(4, 10, "G0"), (7, 20, "G1")]
    assert list(blocks[1].values) == [960.0123, 90.00001, -49.36941, 96.75820, 0.0, 42.61110, 0.0]
    assert blocks[0].time_s is None
    assert blocks[1].time_s == pytest.approx(60.0 / 15000.0)


def test_items_give_the_pass_through_words_in_file_order(tmp_path):
    f = tmp_path / "j.nc"
    f.write_text(GOOD.replace("S18000 M3", "S18000 (spindle) M03\n(only a comment)"))
    items = list(read_joint_items(f, NAMES))
    kinds = [(type(i).__name__, i.line) for i in items]
    # the header comments, the G90 G93 line and the comment-only line are not items
    assert kinds == [("JointBlock", 4), ("PassThrough", 5), ("PassThrough", 6), ("JointBlock", 8),
                     ("PassThrough", 9)]
    words = [i.words for i in items if isinstance(i, PassThrough)]
    assert words == [("T1", "M6"), ("S18000", "M03"), ("M30",)]
    assert [b.line for b in items if isinstance(b, JointBlock)] == [b.line for b in read_joint_program(f, NAMES)]


def test_axis_order_in_the_line_does_not_matter(tmp_path):
    text = GOOD.replace("E1=960.0123 A1=90.00001", "A1=90.00001 E1=960.0123")
    f = tmp_path / "j.nc"
    f.write_text(text.replace("\n", "\r\n"))
    assert list(read_joint_program(f, NAMES))[1].values[0] == 960.0123


def col(line: str, needle: str) -> int:
    return line.index(needle) + 1


@pytest.mark.parametrize("old, new, line, column_of, message", [
    ("A1=90.00001", "A1=9x0", 7, "A1=", "bad number"),
    ("A1=90.00001", "A1=1e3", 7, "A1=", "bad number"),
    (" A6=0.00000 F", " F", 7, " F15000", "without A6"),  # just after the last axis value
    ("A6=0.00000 F", "A7=0.00000 F", 7, "A7", "unknown axis 'A7'"),
    ("A6=0.00000 F", "A1=0.00000 F", 7, "A1=0.00000 F", "A1 given twice"),
    (" F15000.0000", "", 7, None, "without F"),
    ("F15000.0000", "F0", 7, "F0", "F must be > 0"),
    ("N20 G1", "N20 G2", 7, "G2", "unexpected 'G2'"),
    ("S18000 M3", "X10", 6, "X10", "unknown word 'X10'"),
    ("N20", "N5", 7, "N5", "does not increase"),
])
def test_errors_name_line_and_column(old, new, line, column_of, message):
    text = GOOD.replace(old, new, 1)
    with pytest.raises(GcodeError) as info:
        list(read_joint_text(text, NAMES, "j.nc"))
    err = info.value
    assert (err.file, err.line) == ("j.nc", line)
    assert message in err.message
    bad_line = text.split("\n")[line - 1]
    if column_of is not None:
        expected = bad_line.rindex(column_of) + 1 if column_of == "A1=0.00000 F" else col(bad_line, column_of)
        if message == "bad number":
            expected += 3  # after "A1="
        assert err.column == expected
    else:  # just after the end of the line (where the missing F should be)
        assert err.column == len(bad_line) + 1
    assert str(err).startswith(f"j.nc:{line}:{err.column}: ")


@pytest.mark.parametrize("text, line, message", [
    (GOOD.replace("M30\n", ""), 8, "M30/M2 missing"),
    (GOOD + "M5\n", 9, "after the program end"),
    (GOOD.replace("S18000 M3\n", "S18000 M3\n\n"), 7, "blank line"),
    (GOOD.replace("G90 G93\n", ""), 3, "before the 'G90 G93' line"),
    (GOOD.replace("T1 M6", "G90 G93"), 5, "second 'G90 G93'"),
])
def test_program_level_errors(text, line, message):
    with pytest.raises(GcodeError) as info:
        list(read_joint_text(text, NAMES, "j.nc"))
    assert info.value.line == line
    assert message in info.value.message


def test_g0_with_f_is_refused():
    bad = GOOD.replace("A6=0.00000\nT1", "A6=0.00000 F100\nT1")
    with pytest.raises(GcodeError, match="G0 blocks carry no F") as info:
        list(read_joint_text(bad, NAMES, "j.nc"))
    assert (info.value.line, info.value.column) == (4, bad.split("\n")[3].index("F100") + 1)


# --- the fast path reads exactly what the grammar reads ---------------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from redundpost.dialects.rs274_named import _fast_motion, _parse, _parts  # noqa: E402

_numbers = st.from_regex(r"\A[+-]?(?:[0-9]{1,5}\.?[0-9]{0,6}|\.[0-9]{1,6})\Z")
_names = st.sampled_from(NAMES + ["X1", "E", "a_b", "Q9"])
_blank = st.sampled_from([" "] * 30 + ["  ", "\t"])  # mostly the fast path's single blank


@st.composite
def motion_lines(draw: st.DrawFn) -> str:
    parts = [f"N{draw(st.integers(0, 10**6))}", draw(st.sampled_from(["G0", "G1"]))]
    for _ in range(draw(st.integers(1, 9))):
        parts.append(f"{draw(_names)}={draw(_numbers)}")
    if draw(st.booleans()):
        parts.append("F" + draw(_numbers).lstrip("+-"))
    if draw(st.integers(0, 9)) == 0:
        parts.append("(note)")
    text = parts[0]
    for p in parts[1:]:
        text += draw(_blank) + p
    return text


@settings(max_examples=400, deadline=None)
@given(motion_lines())
def test_fast_path_agrees_with_the_grammar(text: str) -> None:
    fast = _fast_motion(text)
    if fast is None:
        return  # not in the fast path's subset: the grammar alone reads it
    assert fast == _parts(_parse(text, 1, "<t>"))


def test_fast_path_takes_the_emitters_lines() -> None:
    assert _fast_motion(G1) is not None
    assert _fast_motion(G1 + " (comment)") is None and _fast_motion(G1 + " ") is None


@pytest.mark.parametrize("text", ["G90 G93", "M30", "M2", "M3 S1000 T4", "M0", "G90 G93 M8"])
def test_a_line_of_words_reads_as_the_grammar_reads_it(text: str) -> None:
    """The lines of words alone are read without the grammar: the same words and 1-based columns
    as the grammar's WORD tokens (the reference); a line the grammar reads otherwise is not taken."""
    from redundpost.dialects.rs274_named import _plain_words

    tree = _parse(text, 1, "x.nc")
    assert tree.data == "other"
    want = [(t.value, t.column) for t in tree.children if t.type == "WORD"]
    assert [(w.value, w.column) for w in _plain_words(text)] == want


@pytest.mark.parametrize("text", ["N1 G1 E1=0", "G1.5", "M30 (end)", "G90  G93", " M30", "X1"])
def test_other_lines_go_to_the_grammar(text: str) -> None:
    from redundpost.dialects.rs274_named import _plain_words

    assert _plain_words(text) is None
