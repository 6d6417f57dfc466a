"""The ``rs274-named`` dialect: RS274-style joint blocks with named axes ``NAME=value`` (Sinumerik style).

Format (one item per line; the writer writes exactly this, the reader accepts it)::

    (redundpost 0.1.0 joint program)          header: comment lines only
    (source: wing-edge.nc)
    G90 G93                                   once, before the first motion block
    N10 G0 E1=960.0000 A1=90.00000 ... A6=0.00000
    T1 M6 (router D10)                        pass-through: M S T words and comments
    N20 G1 E1=960.0123 ... A6=0.00000 F15000.0000
    M30                                       program end (or M2): the last line

- motion blocks: ``N<int>`` (increasing by 10), ``G0`` or ``G1``, then every output axis of the
  machine exactly once as ``NAME=value`` (controller value = sign * joint + offset; values
  continuous, A4/A6 never wrapped; 4 decimals for mm, 5 for deg; the reader takes any order and
  no blanks around ``=``); ``G1`` blocks end with ``F<inverse time>`` in 1/min (G93,
  ``F = 60 / dt`` to about 8 significant digits), the block lasts ``60 / F`` s; ``G0`` carries no F.
  The first block of a program is the G0 to the start posture.
- other lines: comments ``( ... )`` and words G M S T with a number; the only G words allowed
  are the ``G90 G93`` of the mode line (absolute, inverse time), so a motion block is never
  mistaken for a pass-through line.
- no blank lines, nothing after ``M30``/``M2``, line ends ``\\n`` or ``\\r\\n``, UTF-8.
- reserved: axis names that are G-code word letters (G M N F S T P H Q I J K R L O D).

:func:`read_joint_program` yields the motion blocks; :func:`read_joint_items` also the
pass-through lines' words (:class:`PassThrough`: the M S T words of one line, comments dropped,
the ``G90 G93`` mode line left out), in file order.

The line syntax is ``grammars/joint.lark`` (Lark LALR, shipped as ``redundpost.grammars``); the
program-level rules above are checked here. Anything else is a
:class:`~redundpost.errors.GcodeError` ``FILE:LINE:COL: message``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Literal, NamedTuple, TextIO

import numpy as np

from redundpost.cachedir import lark_cache_file
from redundpost.dialects.base import (DECIMALS, BlockWriter, Dialect, Feed, Int, JointBlock, JointRun,
                                     MotionLines, PassThrough, ProgramInfo, axis_fields, header_comments, round_written)
import redundpost.dialects.fastread as fastread
from redundpost.errors import GcodeError
from redundpost.inputs.rs274.parser import read_lines
from redundpost.machine.model import Machine
from redundpost.program import Event

if TYPE_CHECKING:  # lark is imported where a line is parsed with it (a convert that only writes never)
    from lark import Lark, Tree
    from lark.exceptions import UnexpectedInput

RESERVED_WORDS = frozenset("GMNFSTPHQIJKRLOD")
"""Single letters the reader takes for G-code words, not axis values."""
_GCODE_SUFFIXES = (".nc", ".ngc", ".mpf", ".gcode")
"""Source names a batch keeps for the joint program (the G-code suffixes batch takes)."""


def comment(text: str) -> str:
    """A ``( )`` comment on one line; parentheses inside become brackets so the comment cannot
    end early, line breaks (from a file name, say) blanks."""
    text = text.replace("(", "[").replace(")", "]").replace("\r", " ").replace("\n", " ")
    return "(" + text + ")"


def event_lines(events: list[Event], comment=comment) -> tuple[list[str], bool]:
    """Pass-through words and comments as lines (consecutive events of one source line share a
    line) and whether a program end M2/M30 was among them."""
    out: list[str] = []
    group: list[str] = []
    line = None
    ended = False
    for ev in events:
        if group and ev.line != line:
            out.append(" ".join(group))
            group = []
        line = ev.line
        group.append(comment(ev.text) if ev.kind == "comment" else ev.text)
        if ev.kind == "M" and ev.text.upper().lstrip("M").lstrip("0") in ("2", "30"):
            ended = True
    if group:
        out.append(" ".join(group))
    return out, ended


class JointWriter(BlockWriter):
    """Writes the joint program to a text stream, block by block."""

    def __init__(self, out: TextIO, machine: Machine, header: Iterable[str]) -> None:
        self.out, self.m = out, machine
        self.number = 0
        self.n_blocks = 0
        self.ended = False
        self._decimals = [DECIMALS[a.kind] for a in machine.axes]
        axes = axis_fields(machine, [f" {a.name}=" for a in machine.axes])
        self._lines = MotionLines(["N", Int(0), " G0"] + axes + ["\n"],
                                  ["N", Int(0), " G1"] + axes + [" F", Feed(len(machine.axes)), "\n"])
        for line in header:
            out.write(line + "\n")
        out.write("G90 G93\n")

    def events(self, events: list[Event]) -> None:
        lines, ended = event_lines(events)
        self.ended = self.ended or ended
        for text in lines:
            self.out.write(text + "\n")

    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        written = round_written(values, self._decimals)
        numbers = self.number + 10 * np.arange(1, len(written) + 1)
        self.out.write(self._lines.text(written, dts, self.n_blocks == 0, numbers))
        self.number += 10 * len(written)
        self.n_blocks += len(written)
        return written

    def finish(self) -> None:
        """Program end (M30) unless the program's own M2/M30 was passed through."""
        if not self.ended:
            self.out.write("M30\n")


def read_header_fields(lines: Iterable[str], pattern: str = r"\(([a-z0-9 ]+): (.*)\)",
                       is_comment=lambda text: text.startswith("(")) -> dict[str, str]:
    """The ``key: value`` comments of a header, up to the first line that is not a comment."""
    fields: dict[str, str] = {}
    for raw in lines:
        text = raw.strip()
        m = re.fullmatch(pattern, text)
        if m:
            fields.setdefault(m.group(1), m.group(2))
        elif not is_comment(text):
            break
    return fields


class Rs274Named(Dialect):
    """Today's generic format: ``NAME=value`` axes, G93 inverse time, one block per IPO sample."""

    name = "rs274-named"
    suffix = ".nc"
    reserved = RESERVED_WORDS
    chord_fraction = None  # no controller at hand runs it: the dense form, as before
    min_block_s = 0.0

    def batch_name(self, name: str, twins: bool) -> str:
        # a batch writes the program under the source's own name when that is a G-code name, as
        # before; a cutter-location source (part.apt) gets <name>.nc, so no joint program carries
        # a CL suffix (which would read as APT)
        return name if Path(name).suffix.lower() in _GCODE_SUFFIXES else name + ".nc"

    def header_lines(self, m: Machine, info: ProgramInfo) -> list[str]:
        units = ", ".join(f"{a.name} {a.unit}" for a in m.axes)
        fields = info.fields() + [("axes", f"{units}; feed G93 inverse time, F = 60 / block time in s")]
        return header_comments(fields, comment)

    def writer(self, out: TextIO, m: Machine, info: ProgramInfo, files=None) -> JointWriter:
        self.check_machine(m)
        return JointWriter(out, m, self.header_lines(m, info))

    def read_items(self, path: str | Path, m: Machine) -> Iterator[JointBlock | PassThrough]:
        return read_joint_items(path, [a.name for a in m.axes])

    def read_runs(self, path: str | Path, m: Machine) -> Iterator[JointRun | PassThrough]:
        return read_joint_runs(path, [a.name for a in m.axes])

    def read_header(self, path: str | Path) -> dict[str, str]:
        return read_header(path)

    @classmethod
    def detects(cls, head: list[str]) -> bool:
        return any(line.strip() == "G90 G93" for line in head) or bool(
            head and re.fullmatch(r"\(redundpost .* joint program\)", head[0].strip()))


@lru_cache(maxsize=1)
def _lark() -> Lark:
    from lark import Lark

    text = (resources.files("redundpost.grammars") / "joint.lark").read_text(encoding="utf-8")
    return Lark(text, parser="lalr", lexer="contextual", cache=lark_cache_file(text, "joint"))


def read_joint_program(path: str | Path, axis_names: Sequence[str]) -> Iterator[JointBlock]:
    """Motion blocks of a joint program file, lazily, in file order (see the module docstring)."""
    return read_joint_lines(read_lines(path), axis_names, str(path))


def read_joint_items(path: str | Path, axis_names: Sequence[str]) -> Iterator[JointBlock | PassThrough]:
    """Motion blocks and pass-through words of a joint program file, lazily, in file order."""
    return _read_items(read_lines(path), axis_names, str(path))


def read_header(path: str | Path) -> dict[str, str]:
    """The ``(key: value)`` comments before the ``G90 G93`` line (``source``, ``machine``, ...)."""
    return read_header_fields(read_lines(path))


def read_joint_text(text: str, axis_names: Sequence[str], file: str = "<input>") -> Iterator[JointBlock]:
    """As :func:`read_joint_program`, from a string (tests, small inputs)."""
    lines = text.split("\n")
    if lines and not lines[-1]:
        lines.pop()
    return read_joint_lines(lines, axis_names, file)


def read_joint_lines(lines: Iterator[str] | Sequence[str], axis_names: Sequence[str],
                     file: str = "<input>") -> Iterator[JointBlock]:
    """The program-level reader over lines (line ends optional)."""
    return (item for item in _read_items(lines, axis_names, file) if isinstance(item, JointBlock))


def _read_items(lines: Iterator[str] | Sequence[str], axis_names: Sequence[str],
                file: str = "<input>") -> Iterator[JointBlock | PassThrough]:
    """Blocks and pass-through words over lines, checking the program-level rules."""
    rules = _Rules(axis_names, file)
    number = 0
    for number, raw in enumerate(lines, start=1):
        item = rules.line(raw.rstrip("\r\n"), number)
        if item is not None:
            yield item
    rules.finish(number)


def read_joint_runs(path: str | Path, axis_names: Sequence[str]) -> Iterator[JointRun | PassThrough]:
    """As :func:`read_joint_items`, the motion blocks as :class:`JointRun` columns, the emitter's
    motion lines through the compiled reader (:mod:`redundpost.dialects.fastread`)."""

    return fastread.read_runs(path, axis_names, fastread.STYLE_NAMED, _Rules(axis_names, str(path)))


_COMMENT_LINE = re.compile(r"[ \t]*\([^()\r\n]*\)[ \t]*")
"""A line of one comment and spaces (the grammar's COMMENT and %ignore): no words, nothing to check."""


class _Rules(fastread.LineRules):
    """The program-level rules (module docstring), line by line."""

    def __init__(self, axis_names: Sequence[str], file: str) -> None:
        super().__init__(file)
        self.order = {name: k for k, name in enumerate(axis_names)}
        if len(self.order) != len(axis_names):
            raise ValueError(f"axis names must be distinct: {list(axis_names)}")
        self.last_number: int | None = None

    def run(self, run: JointRun) -> JointRun:
        """N increasing over a run of motion blocks read by the compiled path."""
        numbers = run.number
        prev = np.concatenate([[numbers[0] - 1 if self.last_number is None else self.last_number], numbers[:-1]])
        bad = np.flatnonzero(numbers <= prev)
        if len(bad):
            k = int(bad[0])
            raise GcodeError(f"N{int(numbers[k])} does not increase (previous N{int(prev[k])})",
                             self.file, int(run.line[k]), 1)
        self.last_number = int(numbers[-1])
        return run

    def line(self, text: str, number: int) -> JointBlock | PassThrough | None:
        file = self.file
        self.open_line(text, number)
        if _COMMENT_LINE.fullmatch(text):
            return None  # what the grammar makes of a line of one comment ("other: COMMENT", no words)
        parts = _fast_motion(text)
        words = None if parts is not None else _plain_words(text)
        tree = None if parts is not None or words is not None else _parse(text, number, file)
        if parts is not None or (tree is not None and tree.data == "motion"):
            if not self.modes_seen:
                raise GcodeError("motion block before the 'G90 G93' line", file, number, 1)
            block = _motion(parts if parts is not None else _parts(tree), text, self.order, number, file)
            if self.last_number is not None and block.number <= self.last_number:
                raise GcodeError(f"N{block.number} does not increase (previous N{self.last_number})",
                                 file, number, 1)
            self.last_number = block.number
            return block
        if words is None:
            words = [t for t in tree.children if t.type == "WORD"]
        gwords = [t for t in words if t.value[0] == "G"]
        if gwords:
            if [w.value for w in words] != ["G90", "G93"]:
                raise GcodeError("the only G words allowed outside motion blocks are 'G90 G93' "
                                 "alone on their line", file, number, gwords[0].column)
            if self.modes_seen:
                raise GcodeError("a second 'G90 G93' line", file, number, gwords[0].column)
            self.modes_seen = True
            return None
        ends = [t for t in words if t.value in ("M30", "M2", "M02")]
        if ends:
            if len(words) != 1:
                raise GcodeError("program end M30/M2 must stand alone on its line", file, number, ends[0].column)
            self.ended_at = number
        elif words and not self.modes_seen:
            raise GcodeError("only comments may come before the 'G90 G93' line", file, number, words[0].column)
        if words:
            return PassThrough(number, tuple(w.value for w in words))
        return None


class _Word(NamedTuple):
    """A word of a line of words alone, as the grammar's WORD token gives it (value, 1-based column)."""

    value: str
    column: int


_WORDS_LINE = re.compile(r"[GMST][0-9]+(?: [GMST][0-9]+)*")
"""A line of integer G/M/S/T words separated by single blanks (``G90 G93``, ``M30``): the grammar's
``other`` of WORD tokens only, no line number, so no motion; read without the grammar."""


def _plain_words(text: str) -> list[_Word] | None:
    """The words of a line of :data:`_WORDS_LINE`'s form; None for any other line (the grammar's)."""
    if _WORDS_LINE.fullmatch(text) is None:
        return None
    return [_Word(m.group(), m.start() + 1) for m in re.finditer(r"\S+", text)]


def _parse(text: str, line: int, file: str) -> Tree:
    """One line -> its parse tree; grammar failures become GcodeError with the column."""
    from lark.exceptions import UnexpectedInput

    try:
        return _lark().parse(text)
    except UnexpectedInput as err:
        column = max(int(getattr(err, "column", 1) or 1), 1)
        raise GcodeError(_explain(text, err, column), file, line, column) from None


def _explain(text: str, err: UnexpectedInput, column: int) -> str:
    from lark.exceptions import UnexpectedCharacters, UnexpectedToken

    if isinstance(err, UnexpectedToken):
        tok = err.token
        if tok.type == "$END":
            return "incomplete block: NAME=value expected"
        if tok.type == "LINE_NUMBER":
            return "N is only allowed at the start of a motion block"
        if tok.type == "MOTION" or (tok.type == "WORD" and tok.value[0] == "G"):
            return f"unexpected {tok.value!r}: a motion block is 'N<number> G0|G1 NAME=value ...'"
        if tok.type == "FEED":
            return "F must come after the last axis value"
        if tok.type == "EQUALS":
            return "'=' without an axis name"
        if "NUMBER" in err.expected:
            return "bad number: a value must follow '=' (signed decimal, like -12.34567)"
        if tok.type == "AXIS_NAME":
            return "axis values belong in motion blocks 'N<number> G0|G1 NAME=value ...'"
        return f"unexpected {tok.value!r}"
    if isinstance(err, UnexpectedCharacters):
        i = column - 1
        if i > 0 and text[i - 1] == "=" or (i < len(text) and text[i] in "+-.0123456789"):
            return "bad number (signed decimal expected, like -12.34567)"
        if i < len(text) and text[i] == "(":
            return "unclosed or nested comment"
        if i < len(text) and text[i] == "=":
            return "'=' must follow the axis name directly"
        run = re.match(r"[A-Za-z_][A-Za-z0-9_]*", text[i:])
        if run and text[i + run.end():].lstrip(" \t").startswith("="):
            return "no blanks allowed before '='"
        if run:
            return (f"unknown word {run.group()!r} (outside motion blocks only M S T words, "
                    "comments and 'G90 G93')")
        return f"unexpected character {text[i]!r}" if i < len(text) else "unexpected end of line"
    return "cannot parse this line"


@dataclass(frozen=True, slots=True)
class _Assign:
    """One ``NAME=value`` of a motion block, with 1-based columns."""

    name: str
    name_col: int
    eq_col: int
    num: str
    num_col: int


@dataclass(frozen=True, slots=True)
class _MotionParts:
    """A motion line taken apart (by the grammar, or by the fast path that matches its subset)."""

    number: int
    kind: str  # "G0" or "G1"
    assigns: list[_Assign]
    feed: str | None  # the number after F
    feed_col: int


_NUMBER = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)"  # the grammar's NUMBER; FEED is the same unsigned
_FAST_LINE = re.compile(rf"N([0-9]+) (G[01])((?: [A-Za-z_][A-Za-z0-9_]*={_NUMBER})+)(?: F({_NUMBER[5:]}))?")
_FAST_ASSIGN = re.compile(rf" ([A-Za-z_][A-Za-z0-9_]*)=({_NUMBER})")


def _fast_motion(text: str) -> _MotionParts | None:
    """Motion lines as the emitter writes them (single blanks, no comments), by one regex built
    from the grammar's terminals; anything else (None) goes to the grammar. The equivalence of the
    two is a property test (tests/unit/dialects/test_rs274_named.py)."""
    m = _FAST_LINE.fullmatch(text)
    if m is None:
        return None
    base = m.start(3)
    assigns = [_Assign(a.group(1), base + a.start(1) + 1, base + a.end(1) + 1, a.group(2), base + a.start(2) + 1)
               for a in _FAST_ASSIGN.finditer(m.group(3))]
    feed_col = m.start(4) if m.group(4) is not None else 0  # column of 'F' (1-based = index of the number)
    return _MotionParts(int(m.group(1)), m.group(2), assigns, m.group(4), feed_col)


def _parts(tree: Tree) -> _MotionParts:
    """The grammar's motion tree as :class:`_MotionParts`."""
    from lark import Tree

    tokens = [c for c in tree.children if not isinstance(c, Tree)]
    assigns = [_Assign(n.value, n.column, e.column, v.value, v.column)
               for n, e, v in (a.children for a in tree.children if isinstance(a, Tree))]
    feed = next((t for t in tokens if t.type == "FEED"), None)
    return _MotionParts(int(tokens[0].value[1:]), tokens[1].value, assigns,
                        None if feed is None else feed.value[1:], 0 if feed is None else feed.column)


def _motion(parts: _MotionParts, text: str, order: dict[str, int], line: int, file: str) -> JointBlock:
    """Check one motion block (every axis once, F on G1 only) and build its JointBlock."""
    values = np.full(len(order), np.nan)
    for a in parts.assigns:
        if a.name not in order:
            raise GcodeError(f"unknown axis {a.name!r} (this machine's axes: {' '.join(order)})",
                             file, line, a.name_col)
        k = order[a.name]
        if not np.isnan(values[k]):
            raise GcodeError(f"axis {a.name} given twice", file, line, a.name_col)
        if a.num_col != a.eq_col + 1:
            raise GcodeError("no blanks allowed after '='", file, line, a.eq_col + 1)
        value = float(a.num)
        if not np.isfinite(value):
            raise GcodeError("bad number (out of range)", file, line, a.num_col)
        values[k] = value
    missing = [n for n, k in order.items() if np.isnan(values[k])]
    if missing:
        last = parts.assigns[-1]
        raise GcodeError(f"motion block without {', '.join(missing)} (every axis is required)",
                         file, line, last.num_col + len(last.num))
    kind: Literal["G0", "G1"] = "G0" if parts.kind == "G0" else "G1"
    time_s: float | None = None
    if kind == "G0" and parts.feed is not None:
        raise GcodeError("G0 blocks carry no F", file, line, parts.feed_col)
    if kind == "G1":
        if parts.feed is None:
            raise GcodeError("G1 block without F (inverse time, 1/min)", file, line, len(text.rstrip()) + 1)
        f = float(parts.feed)
        if not (f > 0 and np.isfinite(f)):
            raise GcodeError("F must be > 0 (inverse time, 1/min)", file, line, parts.feed_col)
        time_s = 60.0 / f
    return JointBlock(line, parts.number, kind, values, time_s)
