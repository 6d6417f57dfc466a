"""APT / CLDATA reader: cutter-location statements -> the Segment/Event stream of :mod:`redundpost.program`.

Facts and sources: ``/work/shared/reference/apt.md`` (Vericut's APT-CLS record list, Autodesk's
"Common ISO 4343 APT" post, CAMWorks samples, NCL's clfile reader).

Syntax. A statement is a major word, ``/`` and a comma-separated list of numbers, minor words and
quoted texts (``FEDRAT/250,MMPM``, ``PPRINT/'text'``), or a major word alone (``RAPID``, ``FINI``).
A ``$`` at the end of a line (outside quotes) continues the statement on the next line; ``$$``
starts a comment to the end of the line. Words are case-insensitive outside quotes. Spaces may
appear anywhere between tokens.

Statements read (lengths in the file's unit, ``UNITS/MM`` by default):

- ``GOTO/x,y,z[,i,j,k]``: a straight feed move of the tool tip to x y z, the tool axis i j k
  (normalised; any length but zero). Without i j k the axis is kept (initially 0,0,1). A GOTO with
  more values is split into points of 6 values under ``MULTAX/ON``, of 3 under ``MULTAX/OFF``
  (NCL's multi-point records). ``MULTAX/ON|OFF`` only chooses that grouping: a 6-value GOTO
  always carries an axis.
- ``FROM/x,y,z[,i,j,k]``: the start point: the first positioning statement (FROM or GOTO) is the
  run's start pose (nothing moved there); a later FROM is a rapid move.
- ``GODLTA/dx,dy,dz`` (incremental feed move) and ``GODLTA/d`` (d along the tool axis, toward the
  spindle); ``TLAXIS/i,j,k`` sets the axis for the next 3-value moves.
- ``RAPID`` (also ``RAPID/``): the next move only is a rapid (one-shot); later moves feed again.
- ``FEDRAT/f[,MMPM|IPM]``: feed per minute (modal); without a unit word in the file's unit per
  minute. ``MMPR``/``IPR`` (per revolution) are refused.
- ``UNITS/MM|INCHES`` (also ``UNIT/``, ``INCH``): the length unit of every later value.
- ``CIRCLE/xc,yc,zc,i,j,k[,r]`` (NCL's XYZIJKR; CAMWorks' 6 values) and
  ``MOVARC/xc,yc,zc,i,j,k,r[,ANGLE,sweep]`` (Fusion's): the next GOTO runs on that circle,
  counter-clockwise about i j k (right-hand rule). Only circles whose axis is the program's X, Y
  or Z axis (either sign) are read; the end must lie on the circle (radius tolerance of the RS274
  reader); its height along the axis may differ (a helix). Any other circle is an error.
- ``DELAY/s``: a dwell of s seconds.
- ``LOADTL/t[,...]`` and ``LOAD/TOOL,t``: events ``T<t>`` ``M6``. ``SPINDL/[n,]RPM,CLW|CCLW``
  (parsed by keyword, in any order): ``S<n>`` then ``M3`` (CLW, ON, the default) or ``M4`` (CCLW);
  ``SPINDL/OFF``: ``M5``. ``COOLNT/ON|FLOOD|THRU``: ``M8``, ``MIST``: ``M7``, ``OFF``: ``M9``.
- ``PARTNO``, ``PPRINT``, ``INSERT`` (with or without ``/``): comment events carrying their text.
- ``STOP``: event ``M0`` (program stop); ``OPSTOP``: ``M1`` (optional stop); the axes rest there.
- ``END``: nothing; ``FINI``: end of the CL data (later lines are not read).
- :data:`HARMLESS` words (tool description, tolerances, listing control): ignored with one
  warning per word. ``CUTCOM/OFF`` is harmless; ``CUTCOM/LEFT|RIGHT`` on CAM output is centre-line
  data (the points are the tool centre's): read with one note, no offset; ``CUTCOM/ON`` is refused.
- CAMWorks: ``CSI_SET_*/...`` vendor words (tool flute and extension lengths): comment events,
  one warning (the TCP stays the machine's tool); ``TRNTYP/WORLD,0,0,0``: the data in the part
  frame (any other TRNTYP is refused); ``CSYS/`` (Work planes, below).

Work planes. CAMWorks writes ``CSYS/r11,r12,r13,tx,r21,r22,r23,ty,r31,r32,r33,tz`` before an
operation: the rows of a 3x4 frame whose rotation columns are the work plane's axes in the part
frame. The CL points after it are in the part frame already: in CAMWorks' own boss part, a
``CSYS`` with z = (1,0,0) is followed by ``GOTO/...,1,0,0`` tool axes along x and ``CIRCLE`` axes
along x, at x = 92 next to the top operations' x = 83..94, while applying the frame either way
would put that face 60 mm or more off the part. The frame is checked (a rotation) and not applied
again; a tilted one gives one note.

Drilling cycles (:mod:`redundpost.inputs.apt.cycles`): ``CYCLE/DRILL|DEEP|DEEP2,...`` makes every
GOTO until ``CYCLE/OFF`` a hole point, expanded into the rapid, feed (pecks) and retract moves a
post writes for it (all at the GOTO's line); ``CYCLE/INIT`` and ``CYCLE/CLEAR`` move nothing. FROM,
GODLTA, CIRCLE and MOVARC inside a cycle, other cycles (``TAP``, ``BORE``, ...) and parameters
other than the ones read are errors at their place.

Every other major word (``ORIGIN``, CATIA matrices, ...) is an error ``FILE:LINE:COL``
at the word: it may change the frame or the motion, so it is never skipped.

Orientation. The tool axis (i, j, k) points from the tip to the spindle (apt.md section 2); the
machines' TCP frames have z along the tool, holder to tip (A90 B0 C180 is the tool straight down),
so the TCP z axis is ``-(i, j, k) / |(i, j, k)|``. The spin about it is free: a program read here
always runs with the orientation error form ``axis`` (:data:`TOOL_VECTOR`). Each pose still
carries a full A B C, a representative frame with that z axis, continuous along the program by
parallel transport: the next frame is the previous one turned by the shortest rotation taking the
previous z onto the new z (:func:`tool_frame`); the first frame's x is the program's x made
perpendicular to z (the program's y when z is within 1e-6 of +-x). A B C are KUKA ABC of that
frame (:func:`redundpost.rotations.matrix_to_abc`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from redundpost.errors import GcodeError
from redundpost.inputs.settings import InputSettings
from redundpost.inputs.apt.cycles import KINDS as CYCLE_KINDS
from redundpost.inputs.apt.cycles import Cycle, hole_steps, read_cycle
from redundpost.inputs.rs274.interpreter import ARC_ABS_TOL, ARC_REL_TOL
from redundpost.inputs.rs274.parser import MAX_COORDINATE, MAX_NUMBER, read_lines
from redundpost.program import Event, Pose, Segment
from redundpost.rotations import matrix_to_abc

MM = 1e-3
INCH = 25.4e-3

HARMLESS = ("CUTTER", "SELECT", "CUTCOM/OFF", "MACHIN", "MODE", "CLPRNT", "ISN", "SEQNO", "TOLER", "INTOL",
            "OUTTOL", "PPLOT", "DISPLY", "PLABEL", "REMARK", "HEADER", "LEADER", "SELCTL", "TOOLNO", "OFSTNO",
            "INDIRV", "OPNAME", "END-OF-PATH")
"""Statements ignored with one warning each: they describe the tool or the listing, not the motion."""

_HARMLESS_WORDS = frozenset(w for w in HARMLESS if "/" not in w)
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_WORD = re.compile(r"[A-Z][A-Z0-9_-]*\Z")
_TEXT_WORDS = frozenset({"PARTNO", "PPRINT", "INSERT"})
_COOLANT = {"ON": "M8", "FLOOD": "M8", "THRU": "M8", "MIST": "M7", "OFF": "M9"}
_STOP_WORDS = {"STOP": "M0", "OPSTOP": "M1"}
DOWN = (0.0, 0.0, 1.0)
"""The tool axis (tip to spindle) before any is programmed: vertical, the tool pointing down."""


def read_file(path: str | Path, settings: InputSettings, warn: Callable[[str], None] | None = None
              ) -> Iterator[Segment | Event]:
    """Read an APT/CL file lazily (memory flat in program length)."""
    return _Reader(str(path), warn).run(read_lines(path))


def read_lines_of(lines: Iterable[str], settings: InputSettings | None = None, file: str = "<input>",
                  warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Read an APT/CL program from its lines (line ends optional)."""
    return _Reader(file, warn).run(lines)


def read_text(text: str, settings: InputSettings | None = None, file: str = "<input>",
              warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Read an APT/CL program held in a string (tests, small inputs)."""
    lines = text.split("\n")
    if lines and not lines[-1]:
        lines.pop()
    return _Reader(file, warn).run(lines)


def _dot3(a: np.ndarray, b: np.ndarray) -> float:
    """a . b of two 3-vectors, summed in this order (numpy's dot and norm call the BLAS, whose
    kernels, OPENBLAS_CORETYPE, round differently: the frames, and the written digits, would follow)."""
    return float(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])


def _mul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 3x3 product ``a b`` without the BLAS (einsum), as :func:`_dot3`."""
    return np.einsum("ij,jk->ik", a, b)


POLAR_STEPS = 3
"""Newton-Schulz steps ``X (3 I - X^T X) / 2`` that keep a turned frame orthonormal (quadratic
from a frame a few ulps off: one step leaves it at the rounding)."""


def tool_frame(axis: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """The representative TCP frame (3x3) whose z is ``-axis`` (``axis`` unit, tip to spindle).

    ``previous`` None: x is the program's x made perpendicular to z (y when z is along x).
    Otherwise ``previous`` turned by the shortest rotation taking its z onto the new z (parallel
    transport; for opposite z axes, a half turn about the previous x), then made orthonormal
    again (its polar factor, by :data:`POLAR_STEPS` Newton-Schulz steps) along long programs.
    Computed without the BLAS, so the frames are the same bits under every BLAS kernel."""
    z = -np.asarray(axis, dtype=float)
    if previous is None:
        ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 1.0 - 1e-6 else np.array([0.0, 1.0, 0.0])
        x = ref - _dot3(ref, z) * z
        x /= math.sqrt(_dot3(x, x))
        return np.column_stack([x, np.cross(z, x), z])
    z0 = previous[:, 2]
    v = np.cross(z0, z)
    s, c = math.sqrt(_dot3(v, v)), _dot3(z0, z)
    if s < 1e-12:
        if c > 0:
            return previous.copy()
        k = previous[:, 0]
        rot = 2.0 * np.multiply.outer(k, k) - np.eye(3)  # half turn about the previous x
    else:
        k = v / s
        kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        rot = np.eye(3) + s * kx + (1.0 - c) * _mul3(kx, kx)
    out = _mul3(rot, previous)
    for _ in range(POLAR_STEPS):
        out = _mul3(out, 1.5 * np.eye(3) - 0.5 * _mul3(out.T, out))
    return out


COORDINATES = MAX_COORDINATE
"""Largest coordinate of a point, a tool axis component, a circle's centre or radius (GOTO, FROM,
GODLTA, CIRCLE): RS274's limit for X Y Z I J K R; any other number is within RS274's MAX_NUMBER
(checked as the statement is read, at its column)."""

@dataclass
class _Token:
    text: str  # upper case outside quotes; a quoted text without its quotes
    column: int
    line: int
    quoted: bool = False

    def number(self) -> float | None:
        return float(self.text) if not self.quoted and _NUMBER.match(self.text) else None


@dataclass
class _Statement:
    word: str
    line: int
    column: int
    args: list[_Token]
    slash: bool
    raw: str  # the argument text as written (comments of PARTNO/PPRINT)


class _Reader:
    SPACED_WORDS: frozenset[str] = frozenset()
    """Major words with a space in them (NX's ``TOOL PATH``); none in APT."""

    def __init__(self, file: str, warn: Callable[[str], None] | None) -> None:
        self.file, self.warn = file, warn
        self.warned: set[str] = set()
        self.unit = MM
        self.multax = False
        self.axis = np.array(DOWN)
        self.frame: np.ndarray | None = None
        self.pose: Pose | None = None  # current pose (m, rad)
        self.point: np.ndarray | None = None  # current tip (m)
        self.feed: float | None = None  # m/s
        self.rapid = False  # one-shot
        self.circle: tuple[np.ndarray, np.ndarray, float | None, _Statement] | None = None
        self.cycle: Cycle | None = None  # an active CYCLE/DRILL|DEEP|DEEP2: GOTOs are hole points

    def error(self, message: str, line: int, column: int) -> GcodeError:
        return GcodeError(message, self.file, line, column)

    def warn_once(self, key: str, message: str, line: int, column: int) -> None:
        if self.warn is not None and key not in self.warned:
            self.warned.add(key)
            self.warn(f"{self.file}:{line}:{column}: {message}")

    # --- lexing ---------------------------------------------------------------------------------

    def statements(self, lines: Iterable[str]) -> Iterator[_Statement]:
        """Logical statements: continuation lines joined, comments removed; per character its
        (line, column) so errors point into the right source line."""
        chars: list[str] = []
        where: list[tuple[int, int]] = []
        for number, raw in enumerate(lines, start=1):
            text = raw.rstrip("\r\n")
            code, more = _strip(text)
            for col, ch in enumerate(code, start=1):
                chars.append(ch)
                where.append((number, col))
            if more:
                chars.append(" ")
                where.append((number, len(code) + 1))
                continue
            if "".join(chars).strip():
                yield self.parse("".join(chars), where)
            chars, where = [], []
        if "".join(chars).strip():
            yield self.parse("".join(chars), where)

    def parse(self, text: str, where: list[tuple[int, int]]) -> _Statement:
        start = len(text) - len(text.lstrip())
        line, column = where[start]
        slash = _find_outside_quotes(text, "/", start)
        head = text[start:slash] if slash >= 0 else text[start:]
        word = head.strip().upper()
        if slash < 0 and " " in word:  # PARTNO NAME, PPRINT text (classic APT, no slash)
            word, _, rest = head.strip().partition(" ")
            word = word.upper()
            if word in _TEXT_WORDS:
                return _Statement(word, line, column, [], False, rest.strip())
            raise self.error(f"cannot read statement {head.strip()!r}: expected WORD/arguments", line, column)
        spaced = " ".join(word.split())
        if slash >= 0 and spaced in self.SPACED_WORDS:
            word = spaced
        elif not _WORD.match(word):
            if spaced == "TOOL PATH":  # NX's operation header: another dialect, say which
                raise self.error("TOOL PATH/ starts a Siemens NX CLSF operation, which the APT reader does not "
                                 "read: use --input-dialect clsf (or auto)", line, column)
            raise self.error(f"cannot read statement {head.strip()!r}: expected WORD/arguments", line, column)
        args: list[_Token] = []
        raw = ""
        if slash >= 0:
            raw = text[slash + 1:].strip()
            pos = slash + 1
            for piece_start, piece in _split_commas(text, slash + 1):
                stripped = piece.strip()
                offset = piece_start + (len(piece) - len(piece.lstrip()))
                at = where[min(offset, len(where) - 1)]
                if not stripped:
                    raise self.error("empty argument", *where[min(piece_start, len(where) - 1)])
                if stripped.startswith("'"):
                    if not stripped.endswith("'") or len(stripped) < 2:
                        raise self.error("unterminated quoted text", *at)
                    args.append(_Token(stripped[1:-1], at[1], at[0], quoted=True))
                else:
                    token = _Token(stripped.upper().replace(" ", ""), at[1], at[0])
                    value = token.number()
                    if value is not None and not abs(value) <= MAX_NUMBER:  # RS274's limit, inf and NaN too
                        raise self.error(f"number {stripped[:20]!r}{'...' if len(stripped) > 20 else ''} is out "
                                         f"of range (|value| <= {MAX_NUMBER:g})", *at)
                    args.append(token)
                pos = piece_start + len(piece) + 1
            del pos
        return _Statement(word, line, column, args, slash >= 0, raw)

    # --- statements -----------------------------------------------------------------------------

    def run(self, lines: Iterable[str]) -> Iterator[Segment | Event]:
        for st in self.statements(lines):
            if st.word == "FINI":
                return
            yield from self.statement(st)
        if self.circle is not None:
            c = self.circle[3]
            raise self.error(f"{c.word} without the GOTO that runs on it", c.line, c.column)

    def statement(self, st: _Statement) -> Iterator[Segment | Event]:
        w = st.word
        if self.circle is not None and w not in ("GOTO", "FEDRAT", "RAPID", "PPRINT"):
            c = self.circle[3]
            raise self.error(f"{c.word} must be followed by the GOTO that runs on it, got {w}", st.line, st.column)
        if self.cycle is not None and w in ("FROM", "GODLTA", "CIRCLE", "MOVARC"):
            c = self.cycle
            raise self.error(f"{w} inside the CYCLE/{c.kind} of line {c.line} (only GOTO hole points until CYCLE/OFF)",
                             st.line, st.column)
        if w == "GOTO":
            yield from self.goto(st)
        elif w == "CYCLE":
            self.cycle_statement(st)
        elif w == "FROM":
            values = self.numbers(st, (3, 6), COORDINATES)
            yield self.move(st, values, kind="rapid" if self.pose is not None else None)
        elif w == "GODLTA":
            yield from self.godlta(st)
        elif w == "RAPID":
            self.no_args(st, allow_empty_slash=True)
            self.rapid = True
        elif w == "FEDRAT":
            self.fedrat(st)
        elif w in ("UNITS", "UNIT"):
            unit = self.words(st, 1)[0]
            if unit.text in ("MM", "MILLIMETERS", "MILLIMETRES"):
                self.unit = MM
            elif unit.text in ("INCHES", "INCH", "IN"):
                self.unit = INCH
            else:
                raise self.error(f"{w}/{unit.text}: expected MM or INCHES", unit.line, unit.column)
        elif w == "MULTAX":
            mode = self.words(st, 1)[0] if st.args else None
            if mode is None or mode.text == "ON":
                self.multax = True
            elif mode.text == "OFF":
                self.multax = False
            else:
                raise self.error(f"MULTAX/{mode.text}: expected ON or OFF", mode.line, mode.column)
        elif w == "TLAXIS":
            self.axis = self.unit_axis(self.numbers(st, (3,)), st)
        elif w in ("CIRCLE", "MOVARC"):
            self.circle_statement(st)
        elif w == "DELAY":
            seconds = self.numbers(st, (1,))[0]
            if seconds < 0:
                raise self.error("DELAY: negative dwell time", st.line, st.column)
            pose = self.require_pose(st)
            yield Segment("dwell", pose, pose, st.line, st.column, duration=seconds)
        elif w == "LOADTL":
            yield from self.tool(st, st.args[:1])
        elif w == "LOAD":
            if len(st.args) >= 2 and st.args[0].text == "TOOL":
                yield from self.tool(st, st.args[1:2])
            else:
                raise self.error("LOAD: expected LOAD/TOOL,n", st.line, st.column)
        elif w == "SPINDL":
            yield from self.spindle(st)
        elif w == "COOLNT":
            codes = []
            for tok in self.words(st, None):
                if tok.text not in _COOLANT:
                    raise self.error(f"COOLNT/{tok.text}: expected ON, FLOOD, MIST, THRU or OFF", tok.line, tok.column)
                codes.append(_COOLANT[tok.text])
            code = next((c for c in codes if c != "M8"), codes[-1]) if codes else "M8"
            yield Event("M", code, st.line)
        elif w in _TEXT_WORDS:
            # quoted texts without their quotes; unquoted text as written (PPRINT/OP1 SWARF, PARTNO NAME)
            text = " ".join(t.text for t in st.args) if st.args and all(t.quoted for t in st.args) else st.raw
            yield Event("comment", f"{w} {text}".strip(), st.line)
        elif w in _STOP_WORDS:  # the program stop and the optional stop: M0 and M1, where the axes rest
            self.no_args(st, allow_empty_slash=True)
            yield Event("M", _STOP_WORDS[w], st.line)
        elif w == "END":
            self.no_args(st, allow_empty_slash=True)
        elif w == "CUTCOM":
            modes = [t.text for t in st.args]
            if modes[:1] in (["LEFT"], ["RIGHT"]):
                # CAM output is centre-line data: the points already are the tool centre's
                self.warn_once("CUTCOM/SIDE", f"CUTCOM/{modes[0]} on centre-line data: the points are the "
                               "tool centre's already, no offset is applied", st.line, st.column)
            elif modes[:1] != ["OFF"]:
                raise self.error(f"CUTCOM/{','.join(modes)}: cutter compensation is not supported "
                                 "(the CL points must be the tool tip's)", st.line, st.column)
            else:
                self.warn_once("CUTCOM/OFF", "CUTCOM/OFF ignored (no compensation is applied)", st.line, st.column)
        elif w.startswith("CSI_SET_"):
            # CAMWorks' tool data (flute, extension length, ...): kept in the program as a comment;
            # the TCP is the machine's tool (--tool), which these words do not change
            values = ",".join(t.text for t in st.args)
            self.warn_once("CSI_SET", f"{w} and the other CSI_SET_* words are passed on as comments (the TCP "
                           "stays the machine's tool: give --tool for another length)", st.line, st.column)
            yield Event("comment", f"{w} {values}".strip(), st.line)
        elif w == "TRNTYP":
            kind = st.args[0].text if st.args else ""
            rest = self.numbers(_Statement(w, st.line, st.column, st.args[1:], True, ""), (0, 3))
            if kind != "WORLD" or any(rest):
                raise self.error(f"TRNTYP/{','.join(t.text for t in st.args)}: only TRNTYP/WORLD[,0,0,0] is "
                                 "supported (the CL data in the part frame)", st.line, st.column)
        elif w == "CSYS":
            self.csys(st)
        elif w in _HARMLESS_WORDS:
            self.warn_once(w, f"{w} ignored (it does not change the motion)", st.line, st.column)
        else:
            raise self.error(f"unknown or unsupported APT statement {w}", st.line, st.column)

    def csys(self, st: _Statement) -> None:
        """CAMWorks' work plane: 12 numbers, rows of a 3x4 frame (rotation columns = the plane's
        axes, 4th column its origin, in the part frame). The CL points that follow are in the part
        frame already (module docstring, Work planes), so the frame does not move them; it must be
        a rotation (orthonormal, det +1) and, tilted, it is kept as a note."""
        v = self.numbers(st, (12,))
        M = np.array(v, dtype=float).reshape(3, 4)
        R = M[:, :3]
        if not (np.allclose(R @ R.T, np.eye(3), atol=1e-5) and np.linalg.det(R) > 0):
            raise self.error("CSYS: the 3x3 part of the frame is not a rotation (orthonormal rows, det +1)",
                             st.line, st.column)
        if not np.allclose(M, np.hstack([np.eye(3), np.zeros((3, 1))]), atol=1e-9):
            z = R[:, 2]
            self.warn_once("CSYS", f"CSYS work plane (z {z[0]:g},{z[1]:g},{z[2]:g}): the CL data is in the part "
                           "frame already (its tool axes give the plane), the frame is not applied again",
                           st.line, st.column)

    def no_args(self, st: _Statement, allow_empty_slash: bool) -> None:
        if st.args:
            raise self.error(f"{st.word} takes no arguments", st.args[0].line, st.args[0].column)

    def numbers(self, st: _Statement, counts: tuple[int, ...] | None, limit: float = MAX_NUMBER) -> list[float]:
        """The arguments of ``st`` as numbers (``counts``: how many there may be), each within
        ``limit`` (:data:`COORDINATES`: RS274's X Y Z I J K R limit, in the file's unit)."""
        values = []
        for tok in st.args:
            v = tok.number()
            if v is None or not math.isfinite(v):
                raise self.error(f"{st.word}: expected a number, got {tok.text!r}", tok.line, tok.column)
            if not abs(v) <= limit:
                raise self.error(f"{st.word}: number {tok.text[:20]!r} is out of range for a coordinate "
                                 f"(|value| <= {limit:g})", tok.line, tok.column)
            values.append(v)
        if counts is not None and len(values) not in counts:
            want = " or ".join(str(c) for c in counts)
            raise self.error(f"{st.word}: expected {want} numbers, got {len(values)}", st.line, st.column)
        return values

    def words(self, st: _Statement, count: int | None) -> list[_Token]:
        for tok in st.args:
            if tok.quoted or not _WORD.match(tok.text):
                raise self.error(f"{st.word}: expected a word, got {tok.text!r}", tok.line, tok.column)
        if count is not None and len(st.args) != count:
            raise self.error(f"{st.word}: expected {count} word(s), got {len(st.args)}", st.line, st.column)
        return st.args

    def unit_axis(self, ijk: list[float], st: _Statement) -> np.ndarray:
        v = np.array(ijk, dtype=float)
        n = float(np.linalg.norm(v))
        if not n > 1e-9:
            raise self.error(f"{st.word}: tool axis i,j,k of zero length", st.line, st.column)
        return v / n

    def require_pose(self, st: _Statement) -> Pose:
        if self.pose is None:
            raise self.error(f"{st.word} before the first positioning statement (FROM or GOTO)", st.line, st.column)
        return self.pose

    def fedrat(self, st: _Statement) -> None:
        if not st.args or st.args[0].number() is None:
            raise self.error("FEDRAT: expected FEDRAT/f[,MMPM|IPM]", st.line, st.column)
        f = st.args[0].number()
        per_minute = self.unit
        for tok in st.args[1:]:
            if tok.text == "MMPM":
                per_minute = MM
            elif tok.text == "IPM":
                per_minute = INCH
            elif tok.text in ("MMPR", "IPR"):
                raise self.error(f"FEDRAT/{tok.text}: feed per revolution is not supported (give MMPM or IPM)",
                                 tok.line, tok.column)
            else:
                raise self.error(f"FEDRAT: unexpected {tok.text!r} (expected MMPM or IPM)", tok.line, tok.column)
        if not f > 0:  # type: ignore[operator]
            raise self.error("FEDRAT: the feed must be positive", st.args[0].line, st.args[0].column)
        self.feed = f * per_minute / 60.0  # type: ignore[operator]

    def tool(self, st: _Statement, args: list[_Token]) -> Iterator[Event]:
        n = args[0].number() if args else None
        if n is None or n < 0 or n != int(n):
            raise self.error(f"{st.word}: expected a tool number", st.line, st.column)
        yield Event("T", f"T{int(n)}", st.line)
        yield Event("M", "M6", st.line)

    def spindle(self, st: _Statement) -> Iterator[Event]:
        speed, direction, off = None, "M3", False
        for tok in st.args:
            v = tok.number()
            if v is not None:
                if v < 0:
                    raise self.error("SPINDL: negative speed", tok.line, tok.column)
                speed = v
            elif tok.text in ("RPM", "ON"):
                pass
            elif tok.text == "CLW":
                direction = "M3"
            elif tok.text == "CCLW":
                direction = "M4"
            elif tok.text == "OFF":
                off = True
            else:
                raise self.error(f"SPINDL: unexpected {tok.text!r} (expected n, RPM, CLW, CCLW, ON or OFF; "
                                 "SFM/SMM surface speeds are not supported)", tok.line, tok.column)
        if off:
            yield Event("M", "M5", st.line)
            return
        if speed is not None:
            yield Event("S", f"S{speed:g}", st.line)
        yield Event("M", direction, st.line)

    # --- motion ---------------------------------------------------------------------------------

    def goto(self, st: _Statement) -> Iterator[Segment]:
        values = self.numbers(st, None, COORDINATES)
        group = 6 if len(values) == 6 or (self.multax and len(values) % 6 == 0) else 3
        if not values or len(values) % group:
            raise self.error(f"GOTO: expected x,y,z or x,y,z,i,j,k, got {len(values)} numbers", st.line, st.column)
        for k in range(0, len(values), group):
            if self.cycle is not None:
                yield from self.hole(st, values[k:k + group])
            else:
                yield self.move(st, values[k:k + group], kind=None if self.pose is None else "line")

    def cycle_statement(self, st: _Statement) -> None:
        """``CYCLE/OFF`` ends the active cycle; ``INIT`` and ``CLEAR`` (CAMWorks writes them before
        each cycle) move nothing; ``DRILL``, ``DEEP``, ``DEEP2`` start one (:mod:`.cycles`)."""
        kind = st.args[0] if st.args else None
        if kind is None or kind.quoted or kind.number() is not None:
            raise self.error("CYCLE: expected CYCLE/DRILL, DEEP, DEEP2, OFF, INIT or CLEAR", st.line, st.column)
        if kind.text in ("OFF", "INIT", "CLEAR"):
            if len(st.args) > 1:
                raise self.error(f"CYCLE/{kind.text} takes no parameters", st.args[1].line, st.args[1].column)
            if kind.text == "OFF":
                self.cycle = None
        elif kind.text in CYCLE_KINDS:
            self.cycle = read_cycle(kind, st.args[1:], self.unit, st.line, st.column, self.error)
        else:
            raise self.error(f"CYCLE/{kind.text}: unsupported cycle (read: {', '.join(CYCLE_KINDS)}, OFF)",
                             kind.line, kind.column)

    def hole(self, st: _Statement, values: list[float]) -> Iterator[Segment]:
        """The moves of the active cycle at the hole point ``values`` (x y z [i j k], file units)."""
        assert self.cycle is not None
        if self.pose is None or self.point is None:
            raise self.error(f"GOTO: a hole of the CYCLE/{self.cycle.kind} of line {self.cycle.line} before the tool "
                             "is positioned (FROM or GOTO before the cycle)", st.line, st.column)
        point = self.hole_point(st, values)
        self.rapid = False  # a RAPID before a hole point: the cycle's own positioning is rapid anyway
        for kind, target in hole_steps(self.cycle, point, self.axis, self.point):
            if kind == "dwell":
                yield Segment("dwell", self.pose, self.pose, st.line, st.column, duration=float(target))  # type: ignore[arg-type]
            else:
                yield self.move_to(st, target, "rapid" if kind == "rapid" else "line",  # type: ignore[arg-type]
                                   feed=self.cycle.feed)

    def hole_point(self, st: _Statement, values: list[float]) -> np.ndarray:
        """The hole point (m) of a GOTO's x y z [i j k] (file units); i j k set the tool axis."""
        if len(values) == 6:
            self.axis = self.unit_axis(values[3:], st)
        return np.array(values[:3]) * self.unit

    def godlta(self, st: _Statement) -> Iterator[Segment]:
        values = self.numbers(st, (1, 3), COORDINATES)
        self.require_pose(st)
        assert self.point is not None
        d = self.axis * values[0] if len(values) == 1 else np.array(values)
        target = self.point / self.unit + d
        yield self.move(st, [*target.tolist()], kind="line")

    def move(self, st: _Statement, values: list[float], kind: str | None) -> Segment:
        """A move to ``values`` (x y z [i j k] in file units); kind None: the start pose."""
        p = np.array(values[:3]) * self.unit
        if len(values) == 6:
            self.axis = self.unit_axis(values[3:], st)
        return self.move_to(st, p, kind)

    def move_to(self, st: _Statement, p: np.ndarray, kind: str | None, feed: float | None = None) -> Segment:
        """A move of the tip to ``p`` (m) with the current axis; ``feed`` (m/s) in place of the
        modal FEDRAT (a cycle's own feed)."""
        self.frame = tool_frame(self.axis, self.frame)
        a, b, c = matrix_to_abc(self.frame).tolist()
        end: Pose = (float(p[0]), float(p[1]), float(p[2]), a, b, c)
        if kind is None:
            seg = Segment("start", end, end, st.line, st.column)
            self.rapid = False
        else:
            assert self.pose is not None
            if self.rapid or kind == "rapid":
                if self.circle is not None:
                    raise self.error("a rapid move cannot run on a circle", st.line, st.column)
                seg = Segment("rapid", self.pose, end, st.line, st.column)
            else:
                if feed is None and self.feed is None:
                    raise self.error(f"{st.word}: feed move before any FEDRAT", st.line, st.column)
                if self.circle is not None:
                    seg = self.arc(st, self.pose, end)
                else:
                    seg = Segment("line", self.pose, end, st.line, st.column, feed=self.feed if feed is None else feed)
            self.rapid = False
        self.pose, self.point = end, p
        return seg

    def circle_statement(self, st: _Statement) -> None:
        if st.word == "CIRCLE":
            values = self.numbers(st, (6, 7), COORDINATES)
        else:
            values = []
            for tok in st.args:
                if tok.text == "ANGLE":
                    break
                v = tok.number()
                if v is None:
                    raise self.error(f"MOVARC: expected a number, got {tok.text!r}", tok.line, tok.column)
                values.append(v)
            if len(values) != 7:
                raise self.error("MOVARC: expected cx,cy,cz,nx,ny,nz,r[,ANGLE,sweep]", st.line, st.column)
        centre = np.array(values[:3]) * self.unit
        normal = self.unit_axis(values[3:6], st)
        radius = values[6] * self.unit if len(values) == 7 else None
        if np.max(np.abs(normal)) < 1.0 - 1e-9:
            raise self.error(f"{st.word}: only circles about the X, Y or Z axis are supported "
                             f"(axis {values[3]:g},{values[4]:g},{values[5]:g})", st.line, st.column)
        self.circle = (centre, normal, radius, st)

    def arc(self, st: _Statement, start: Pose, end: Pose) -> Segment:
        assert self.circle is not None
        centre, normal, radius, cst = self.circle
        self.circle = None
        n = int(np.argmax(np.abs(normal)))
        uv = [i for i in range(3) if i != n]
        s, e = np.array(start[:3]), np.array(end[:3])
        r0 = math.hypot(*(s[uv] - centre[uv]))
        r1 = math.hypot(*(e[uv] - centre[uv]))
        tol = max(ARC_ABS_TOL, ARC_REL_TOL * r0)
        r = radius if radius is not None else r0
        if r0 < tol or abs(r0 - r) > tol or abs(r1 - r) > tol:
            raise self.error(f"GOTO: the move's start and end are not on the {cst.word} of line {cst.line} "
                             f"(radius {r * 1e3 / (self.unit / MM):g}, start at "
                             f"{r0 * 1e3 / (self.unit / MM):g}, end at {r1 * 1e3 / (self.unit / MM):g})",
                             st.line, st.column)
        c3 = centre.copy()
        c3[n] = s[n]  # the centre at the start's height along the axis (Segment's convention)
        # counter-clockwise about the axis: seen down the positive axis, clockwise when it points negative
        return Segment("arc", start, end, st.line, st.column, feed=self.feed,
                       center=(float(c3[0]), float(c3[1]), float(c3[2])), normal=n,
                       clockwise=bool(normal[n] < 0))


def _strip(text: str) -> tuple[str, bool]:
    """The code part of a line (``$$`` comment removed) and whether a ``$`` continues it."""
    quoted = False
    for i, ch in enumerate(text):
        if ch == "'":
            quoted = not quoted
        elif ch == "$" and not quoted:
            if text[i + 1:i + 2] == "$":
                return text[:i], False
            rest = text[i + 1:]
            if rest.strip() and not rest.lstrip().startswith("$$"):
                continue  # a $ inside a statement is not a continuation mark
            return text[:i], True
    return text, False


def _find_outside_quotes(text: str, ch: str, start: int) -> int:
    quoted = False
    for i in range(start, len(text)):
        if text[i] == "'":
            quoted = not quoted
        elif text[i] == ch and not quoted:
            return i
    return -1


def _split_commas(text: str, start: int) -> Iterator[tuple[int, str]]:
    """(start index, piece) of the comma-separated pieces of ``text[start:]`` (quotes kept)."""
    if not text[start:].strip():
        return
    quoted, begin = False, start
    for i in range(start, len(text)):
        if text[i] == "'":
            quoted = not quoted
        elif text[i] == "," and not quoted:
            yield begin, text[begin:i]
            begin = i + 1
    yield begin, text[begin:]
