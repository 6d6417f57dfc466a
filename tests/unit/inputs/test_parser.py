"""Parser: syntax accepted and refused, with line and column; fast path equals the LALR path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from redundpost.errors import GcodeError
from redundpost.inputs.rs274 import parser as p
from redundpost.inputs.rs274.interpreter import interpret
from redundpost.inputs.rs274.parser import Block, parse_line, parse_text


def lalr(text: str, line: int = 1) -> Block:
    """The block from the Lark LALR path alone (no fast path)."""
    p._transformer().line = line
    return p._lark().parse(text)


def letters(block: Block) -> list[tuple[str, float, int]]:
    return [(w.letter, w.value, w.column) for w in block.words]


def test_words_without_spaces_lower_case_and_trailing_dots() -> None:
    block = parse_line("n10g01x1.y.5F+100.")
    assert block.line_number == 10
    assert letters(block) == [("G", 1.0, 4), ("X", 1.0, 7), ("Y", 0.5, 10), ("F", 100.0, 13)]


def test_spaces_between_letter_and_value_and_signs() -> None:
    block = parse_line("G0  X  16.339  A -71.841\tC-399.81")
    assert letters(block) == [("G", 0.0, 1), ("X", 16.339, 5), ("A", -71.841, 16), ("C", -399.81, 26)]


def test_comments_between_words_and_semicolon_comment() -> None:
    block = parse_line("G1 (first; not a ; comment) X2 ;rest (of) line")
    assert [w.letter for w in block.words] == ["G", "X"]
    assert block.comments == (p.Comment("first; not a ; comment", 4), p.Comment("rest (of) line", 32))


def test_block_delete_and_line_number() -> None:
    block = parse_line("/N20 M3")
    assert block.block_delete and block.line_number == 20
    assert letters(block) == [("M", 3.0, 6)]


def test_blank_lines_skipped_and_percent_program() -> None:
    blocks = list(parse_text("%\n\nG0 X1\n   \nM30\n%\nthis is ignored ###\n"))
    assert [b.line for b in blocks] == [3, 5]


def test_percent_without_closing_is_an_error() -> None:
    with pytest.raises(GcodeError) as err:
        list(parse_text("%\nG0 X1\n"))
    assert err.value.line == 3 and err.value.column == 1


def test_percent_in_the_middle_is_an_error() -> None:
    with pytest.raises(GcodeError) as err:
        list(parse_text("G0 X1\n  %\n"))
    assert (err.value.line, err.value.column) == (2, 3)


REFUSED = [
    ("G1 X#<x>", 5, "parameters"),
    ("#1 = 5", 1, "parameters"),
    ("G1 X[1+2]", 5, "expressions"),
    ("o100 while [#1 lt 3]", 1, "o-words"),
    ("DEF REAL X", 1, "unsupported statement 'DEF'"),
    ("TRAORI", 1, "unsupported statement 'TRAORI'"),
    ("CYCLE832(0.1)", 1, "unsupported statement 'CYCLE832'"),
    ("G1 X=IC(2)", 4, "assignments"),
    ("G1 X1e3", 6, "exponent"),
    ("G1 X1.5E-2", 8, "exponent"),
    ("G1 (a (b) c) X1", 4, "nested"),
    ("G1 (open X1", 4, "unclosed"),
    ("G1 X1 )", 7, "')' without"),
    ("G1 L2", 4, "unknown word letter 'L'"),
    ("G1 E5", 4, "unknown word letter 'E'"),
    ("G1 X", 4, "must be followed by a number"),
    ("G1 X.", 4, "must be followed by a number"),
    ("G1 X(c)1", 4, "must be followed by a number"),
    ("G1 X1 2", 7, "number without a word letter"),
    ("G1 N10 X1", 4, "N line number"),
    ("G1 / X1", 4, "block delete"),
]


@pytest.mark.parametrize(("text", "column", "message"), REFUSED)
def test_refused_with_line_and_column(text: str, column: int, message: str) -> None:
    with pytest.raises(GcodeError) as err:
        list(parse_text("G21\n" + text))
    assert (err.value.file, err.value.line, err.value.column) == ("<input>", 2, column)
    assert message in err.value.message
    assert str(err.value).startswith(f"<input>:2:{column}: ")


def test_huge_number_is_refused_not_infinite() -> None:
    with pytest.raises(GcodeError) as err:
        parse_line("G1 X" + "9" * 400, line=7)
    assert (err.value.line, err.value.column) == (7, 4)


def test_crlf_line_ends() -> None:
    blocks = list(p.parse_lines(["G0 X1\r\n", "G1 Y2 F3\r\n"]))
    assert [letters(b)[-1] for b in blocks] == [("X", 1.0, 4), ("F", 3.0, 7)]


def test_utf8_error_has_line_and_column(tmp_path) -> None:
    path = tmp_path / "bad.ngc"
    path.write_bytes(b"G0 X1\n(caf\xe9)\n")
    with pytest.raises(GcodeError) as err:
        list(p.parse_file(path))
    assert (err.value.line, err.value.column) == (2, 5)


def test_grammar_file_is_the_parser_source() -> None:
    grammar = (p.resources.files("redundpost.grammars") / "gcode.lark").read_text()
    assert "WORD:" in grammar and "COMMENT:" in grammar
    assert p._lark().get_terminal("WORD").pattern.to_regexp() in p._fast().items.pattern
    # the patterns the cache holds are the parser's own
    assert p._fast().patterns == p._FastPath.of(p._lark()).patterns


CAM_TEXT = st.text(alphabet="GXYZABCFMNn(); /%.+-0123456789 \tgxe#[]=L", max_size=40)


@pytest.mark.parametrize("text", ["; ", "G1 ;x  ", "?;  ", "G1 X1 \t", "  /  N 7 G1"])
def test_fast_path_regressions(text: str) -> None:
    """Cases where a regex shortcut could differ from the grammar (trailing blanks, skipped chars)."""
    fast = p._parse_fast(text, 1, "<input>")
    if text.startswith("?"):
        assert fast is None
    else:
        assert fast == lalr(text)


@settings(max_examples=400, deadline=None)
@given(CAM_TEXT)
def test_fast_path_equals_lalr_path(text: str) -> None:
    """Where the fast path accepts a line, Lark's LALR parser gives the identical block."""
    fast = p._parse_fast(text, 1, "<input>")
    if fast is None:
        return
    assert lalr(text) == fast


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60))
def test_arbitrary_text_only_raises_gcode_error(text: str) -> None:
    try:
        for _ in interpret(parse_text(text)):
            pass
    except GcodeError as err:
        assert err.line >= 1 and err.column >= 1


@settings(max_examples=300, deadline=None)
@given(st.lists(CAM_TEXT, max_size=6))
def test_cam_like_lines_only_raise_gcode_error(lines: list[str]) -> None:
    try:
        for _ in interpret(parse_text("\n".join(lines))):
            pass
    except GcodeError as err:
        assert err.line >= 1 and err.column >= 1


def test_a_utf8_byte_order_mark_is_skipped(tmp_path) -> None:
    from redundpost.inputs.rs274.parser import parse_file

    path = tmp_path / "bom.nc"
    path.write_bytes(b"\xef\xbb\xbfG0 X1\r\nG1 X2 F100\r\n")
    blocks = list(parse_file(path))
    assert [(b.words[0].letter, b.words[0].value) for b in blocks] == [("G", 0.0), ("G", 1.0)]
    assert blocks[0].words[1].column == 4  # columns count from after the mark


# --- the compiled reader (inputs/rs274/reader.py + scan.py) against the per-line Lark path -----

from redundpost.inputs.rs274 import reader as fast_reader  # noqa: E402
from redundpost.inputs.rs274.parser import parse_file  # noqa: E402
from redundpost.program import Moves, expand  # noqa: E402

_BLANK = st.sampled_from(["", " ", "\t", "  ", " \t"])
_EDGE_NUMBER = st.sampled_from(["1.", ".5", "+.5", "-0", "-0.0", "00012.500", "007", "0.000", "+10", "-.001", "5.",
                                "123456789012345", "1234567890123456", "0.1234567890123456789", "999999.999999",
                                "0.000000000000000000001", "99999999.9", "1000000.0"])
_PLAIN_NUMBER = st.integers(0, 9).flatmap(lambda k: _EDGE_NUMBER if k == 0 else st.one_of(
    st.integers(-9999, 9999).map(str),
    st.decimals(-5000, 5000, places=3, allow_nan=False, allow_infinity=False).map(str),
    st.floats(-1e4, 1e4, allow_nan=False).map(lambda v: f"{v:.{abs(hash(v)) % 9}f}")))
_BAD_NUMBER = st.sampled_from(["1e3", "1.5E-2", "1.2.3", "+ 1", ".", "-", "9" * 20, "1" + "0" * 12, "1000000.5",
                               "0.00000000000000000000001", "5" * 13, "1000000000.5"])
_NUMBER = st.integers(0, 30).flatmap(lambda k: _BAD_NUMBER if k == 0 else _PLAIN_NUMBER)
_LETTER = st.one_of(st.sampled_from(list("GXYZABCFgxyzabcfXXYYZ")), st.sampled_from(list("XYZGF")),
                    st.sampled_from(list("MSTIRPen")))


@st.composite
def _word(draw: st.DrawFn, letter: str) -> str:
    if letter in "Gg":
        usual = draw(st.integers(0, 7))
        return letter + draw(st.sampled_from(["0", "1", "00", "01", "1.0", "0.0", "-0", "+1"] if usual else
                                             ["2", "91", "90", "1.5", "20", "21", "93", "94", "4", "3"]))
    number = draw(_NUMBER)
    if letter in "Ff" and draw(st.integers(0, 7)):
        number = number.lstrip("+-") or "1"  # feeds mostly >= 0
    return letter + draw(_BLANK) + number


@st.composite
def _words(draw: st.DrawFn) -> list[str]:
    """Mostly distinct plain letters in any order and case, now and then a repeated or other one."""
    letters = draw(st.lists(st.sampled_from("GXYZABCF"), unique=True, max_size=8))
    letters = [c.lower() if draw(st.integers(0, 5)) == 0 else c for c in draw(st.permutations(letters))]
    if draw(st.integers(0, 6)) == 0:
        letters.insert(draw(st.integers(0, len(letters))), draw(_LETTER))
    return [draw(_word(c)) for c in letters]


@st.composite
def _line(draw: st.DrawFn) -> str:
    kind = draw(st.integers(0, 30))
    if kind == 0:  # anything the grammar may or may not accept
        return draw(CAM_TEXT)
    if kind in (1, 2):
        return draw(st.sampled_from(["", "  \t", "%", "(comment)", "; note", "M3 S1000", "G91", "G90", "G20",
                                     "G21", "G93", "G94", "G2 X1 Y1 R5", "G3 X0 Y0 I-1 J0", "G4 P0.5",
                                     "/G1 X1", "G1 X1 X2", "G0 G1 X1", "N12345678901234567 G1", "N1.5 X1",
                                     "X1 (c) Y2", "G1 X1 ; end", "\u00e9 G1", "G1 X\u00e91", "#1=2", "M30", "M2",
                                     "G1 F-5", "G1 F0 X1", "F0", "G80", "G1 X1\r", "G1 X1\r\r", "G1\rX1",
                                     "G53 G1 X1", "O100 sub", "G1 X[1]", "x1y2z3", "G01X1Y1", "N 7 X1",
                                     "G1 F-0.5", "F-1", "G0 X1 F-2", "G1 X1 F0.0", "G93 G1 X1", "G94"]))
    words = draw(_words())
    head = draw(st.sampled_from(["", "", "", "N10 ", "n 20", "N0007", "/", " "]))
    seps = [draw(_BLANK) for _ in words]
    return head + "".join(s + w for s, w in zip(seps, words)) + draw(_BLANK)


_START = st.sampled_from(["G0 X0 Y0 Z0 A0 B0 C0 F100", "G1 X1 Y2 Z3 A4 B5 C6 F600", "N1 G21 G90 G94 F1000\nG0 X1 Y2 Z3 A0 B90 C0",
                          "G20 F10\nG0 X0 Y0 Z0 A0 B0 C0\nG91", "G93\nG1 X0 Y0 Z0 A0 B0 C0 F2", "%\nG0 X0 Y0 Z0 A0 B0 C0 F50",
                          "G1 X1 F300", ""])


def _outcome(make) -> tuple[list, list[str], tuple[str, int, int] | None]:
    """Items, warnings and the error (message, line, column) of reading through ``make(warn)``."""
    items: list = []
    warnings: list[str] = []
    try:
        for item in make(warnings.append):
            items.append(item)
    except GcodeError as err:
        return items, warnings, (str(err), err.line, err.column)
    return items, warnings, None


def _both(tmp_path_factory, data: bytes, initial=None):
    path = tmp_path_factory.mktemp("prog") / "p.nc"
    path.write_bytes(data)
    lark = _outcome(lambda warn: interpret(parse_file(path), str(path), initial, warn))
    fast = _outcome(lambda warn: fast_reader.read_file(path, initial, warn, fast=True))
    return lark, fast


@settings(max_examples=300, deadline=None)
@given(_START, st.lists(_line(), max_size=14), st.sampled_from(["\n", "\r\n"]), st.booleans(), st.booleans())
def test_compiled_reader_equals_the_lark_path(tmp_path_factory, start: str, lines: list[str], end: str,
                                              home: bool, final_newline: bool) -> None:
    """Random programs (plain blocks, comments, N numbers, lower case, blanks, signs, leading and
    trailing dots, exponents, long numbers, block delete, %, bad lines): the compiled reader gives
    the per-line Lark path's segments and events, warnings and error text, line and column."""
    text = end.join([*start.split("\n"), *lines]) + (end if final_newline else "")
    initial = (0.5, 0.0, 1.0, 0.0, math.pi / 2, 0.0) if home else None
    lark, fast = _both(tmp_path_factory, text.encode("utf-8"), initial)
    assert fast == lark


@st.composite
def _plain_line(draw: st.DrawFn) -> str:
    """A line the compiled path reads (or, now and then, a mode change it hands over)."""
    if draw(st.integers(0, 12)) == 0:
        return draw(st.sampled_from(["G91", "G90", "G20", "G21", "G93 G1 X1 F3", "G94", "M3 (spindle)", "", "G2 X0 Y1 R1"]))
    letters = draw(st.permutations(draw(st.lists(st.sampled_from("XYZABCGF"), unique=True, max_size=8))))
    words = []
    for c in letters:
        if c == "G":
            number = draw(st.sampled_from(["0", "1", "01", "00", "1.", "+1", "-0"]))
        elif c == "F":
            number = draw(_PLAIN_NUMBER).lstrip("+-") or "1"
        else:
            number = draw(_PLAIN_NUMBER)
        words.append((c.lower() if draw(st.integers(0, 4)) == 0 else c) + draw(_BLANK) + number)
    head = draw(st.sampled_from(["", "", "N5 ", "n0012", "N 3"]))
    return head + "".join(draw(_BLANK) + w for w in words) + draw(_BLANK)


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(["G0 X0 Y0 Z0 A0 B0 C0 F100", "G1 X1 Y2 Z3 A4 B5 C6 F600", "N1 G21 G90 G94 F1000\nG0 X1 Y2 Z3 A0 B90 C0",
                        "G20 F10\nG0 X0 Y0 Z0 A0 B0 C0\nG91", "G93\nG1 X0 Y0 Z0 A0 B0 C0 F2\nG94 F100", "G1 X1 F300"]),
       st.lists(_plain_line(), min_size=5, max_size=40), st.booleans())
def test_compiled_reader_equals_the_lark_path_on_plain_programs(tmp_path_factory, start: str, lines: list[str],
                                                                home: bool) -> None:
    """Long runs of plain blocks (the compiled path's own input) with mode changes among them."""
    initial = (0.5, 0.0, 1.0, 0.0, math.pi / 2, 0.0) if home else None
    lark, fast = _both(tmp_path_factory, "\n".join([start, *lines]).encode(), initial)
    assert fast == lark


@pytest.mark.parametrize("data", [
    b"G0 X0 Y0 Z0 A0 B0 C0 F100\nG1 X1\n\xff G1 X2\nG1 X3\n",  # not UTF-8 after plain lines
    b"\xef\xbb\xbfG0 X0 Y0 Z0 A0 B0 C0\nG1 X1 F10\n",  # byte order mark
    b"%\nG0 X0 Y0 Z0 A0 B0 C0\nG1 X1 F10\n%\nG1 X(bad\n",  # after the closing %: not read
    b"%\nG0 X0 Y0 Z0 A0 B0 C0\nG1 X1 F10\nG1 X2\n",  # no closing %
    b"G0 X0 Y0 Z0 A0 B0 C0\nG1 X1 F10\nM30\nG1 X2\nG1 X(\n",  # after the end: warned, the bad line too
    b"G0 X0 Y0 Z0 A0 B0 C0\nG1 X1 F10\nG1 X1e3\n",  # exponent: the grammar's message
    b"G0 X0 Y0 Z0 A0 B0 C0\nG1 X1\n",  # G1 with no feed
    b"G0 X0 Y0 Z0 A0 B0 C0\nG1 F10 X1\nG1 X10000000000\n",  # out of range
    b"G0 X0 Y0 Z0 A0 B0 C0\nG1 F10 X1\nG54 X2\nG1 X3\n",  # a warning between plain runs
    b"G0 X0 Y0 Z0 A0 B0 C0 F1\nG1 X1" + b" " * (1 << 20) + b"\nG1 X2\n",  # a line over the limit
    b"G0 X0 Y0 Z0 A0 B0 C0 F1\nN123456789012345 G1 X1\nN1234567890123456 G1 X2\n",  # N digits limit
    b"G0 X0 Y0 Z0 A0 B0 C0 F1\nG1 X1\nG1 X2 Y1.0000000000000002 Z99999999999999999\n",  # > 2^53 digits
])
def test_compiled_reader_edge_cases(tmp_path_factory, data: bytes) -> None:
    lark, fast = _both(tmp_path_factory, data)
    assert fast == lark


def test_compiled_reader_word_letter_table_on_every_byte(tmp_path_factory) -> None:
    """The scanner's letter table (native/scan.c) against the grammar for every byte as a word's
    letter, alone and after plain words: the same segments, warnings and error (or the same
    hand-over) for the plain letters in either case, their neighbours in ASCII (@ [ ` {), digits,
    signs, punctuation and bytes over 127."""
    for byte in range(1, 256):
        if byte in (10, 13):
            continue
        letter = bytes([byte])
        for line in (b"G1 X1 " + letter + b"2", letter + b"3"):
            data = b"G0 X0 Y0 Z0 A0 B0 C0 F100\n" + line + b"\nG1 X4\n"
            lark, fast = _both(tmp_path_factory, data)
            assert fast == lark, data


def test_scan_refuses_a_range_outside_its_buffer() -> None:
    """The C scanner reads buf[pos:end]: a range past the buffer is a ValueError, never a wild read."""
    from redundpost.inputs.rs274 import scan

    buf = np.frombuffer(b"G1 X1\n", np.uint8)
    st_ = np.zeros(scan.N_STATE)
    out_f, out_i = np.zeros((4, scan.N_F)), np.zeros((4, scan.N_I), np.int64)
    for pos, end in ((0, 7), (-1, 3), (4, 2)):
        with pytest.raises(ValueError):
            scan.scan(buf, pos, end, 1, st_, out_f, out_i, 1 << 20, 1.0, 1e9, 1e9, 1e12)
    with pytest.raises(ValueError):
        scan.scan(buf, 0, 6, 1, st_, out_f, out_i[:3], 1 << 20, 1.0, 1e9, 1e9, 1e12)


@pytest.mark.parametrize("whole", [False, True], ids=["in-pieces", "whole-file"])
def test_compiled_reader_across_pieces_and_runs(tmp_path_factory, monkeypatch, whole: bool) -> None:
    """A program over several 1 MiB pieces and many Moves runs, with non-plain lines here and there:
    the same stream; with ``runs=True`` the plain blocks come as Moves that expand to it. Read in
    1 MiB pieces (a file over WHOLE_MAX_BYTES) and in one piece (a file up to it)."""
    monkeypatch.setattr(fast_reader, "WHOLE_MAX_BYTES", 64 << 20 if whole else 0)
    lines = ["N1 G21 G90 G94 (start)", "G0 X500 Y0 Z800 A0 B90 C0"]
    for i in range(3, 60000):
        lines.append(f"N{i} G1 X{500 + math.cos(i / 500) * 200:.3f} Y{math.sin(i / 500) * 200:.3f} "
                     f"Z{800 + (i % 50) * 0.01:.3f} A{(i % 7) * 0.5:.2f} B90 C{-180 + i % 3600 / 10:.1f} F{1200 + i % 7}")
        if i % 9973 == 0:
            lines.append("G91 G1 X0.1 (incremental)\nG90")
        if i % 12345 == 0:
            lines.append("M8")
    data = ("\r\n".join(lines) + "\r\n").encode()
    assert len(data) > 3 * fast_reader.CHUNK_BYTES
    lark, fast = _both(tmp_path_factory, data)
    assert fast == lark and lark[2] is None
    path = tmp_path_factory.mktemp("prog") / "p.nc"
    path.write_bytes(data)
    items = list(fast_reader.read_file(path, runs=True))
    moves = [it for it in items if isinstance(it, Moves)]
    assert sum(len(m) for m in moves) > 59000 and max(len(m) for m in moves) == fast_reader.ROWS
    assert list(expand(items)) == lark[0]
