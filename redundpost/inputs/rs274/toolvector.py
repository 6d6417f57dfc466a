"""RS274 programs that program the tool axis as a vector: Sinumerik ``A3= B3= C3=`` or ``I J K``.

Five-axis CAM posts write the tool position X Y Z and the tool *direction*, not a full
orientation; the spin about the tool axis is free, so such a program runs with the orientation
error form ``axis`` (:data:`redundpost.inputs.TOOL_VECTOR`, as APT does). Two forms:

- ``A3= B3= C3=`` (Sinumerik's direction vector components, the ORIVECT programming): any
  length, normalised. A program is a tool-vector program when any code part of a line (not a
  comment) has one of these words (:func:`uses_tool_vector`; the registry routes it here).
  The words are taken out of the line by :mod:`redundpost.inputs.rs274.assign` (the mechanism the
  KUKA.CNC reader uses for ``X1=``); the rest is an ordinary RS274 block.
- ``I J K`` in G0/G1 blocks, with the explicit option ``--ijk-tool-vector`` (``InputSettings``):
  RS274 reads I J K as arc centre offsets, so only the option makes them a vector. G2/G3 keep
  their meaning only in R form (the tool axis is then held along the arc); a G2/G3 block with
  I J K under the option is an error at the word (the centre and the vector cannot share them).
  ``A3=`` words are refused under the option (one form per program).

Meaning, as APT's ``GOTO/x,y,z,i,j,k``: the vector points from the tool tip to the spindle
(vertical tool: ``A3=0 B3=0 C3=1``, ``I0 J0 K1``), so the TCP frame's z axis is ``-v / |v|``. A
block that gives any component gives the vector: components it leaves out are 0. A block that
gives none keeps the axis; a block with only a vector (no X Y Z) turns the tool in place (timed as
a rotation-only block). The vector is absolute under G91 too.

Each pose still carries a full A B C: a representative frame with that z axis, carried along the
program by parallel transport (:func:`redundpost.inputs.apt.reader.tool_frame`: the shortest
rotation from the previous z onto the new one; the first frame's x is the program's x made
perpendicular to z). With ``--start-from-home`` a first block without a vector starts from the
home TCP frame. The report's ``free_spin.spin_deg`` is measured from these frames. The frames go
to the RS274 interpreter as A B C words of the block (so the start rule, G90/G91, G93/G94 and
the segment kinds are the interpreter's), which is why programmed A B C angles cannot be mixed in:
an ``A``, ``B`` or ``C`` word in a tool-vector program is an error at the word.

Located errors (``FILE:LINE:COL``): a zero vector (every component 0); a repeated component; A B C
angle words; other ``NAME=`` words (``X1=``: not an axis of an RS274 program); the first
positioning block without a vector (and without ``--start-from-home``); I J K in G2/G3 under the
option.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from redundpost.errors import GcodeError, RedundpostError
from redundpost.inputs.apt.reader import tool_frame
from redundpost.inputs.rs274 import assign
from redundpost.inputs.rs274.interpreter import _Interpreter, _warn_after_end
from redundpost.inputs.source import known, open_source
from redundpost.inputs.rs274.parser import MAX_COORDINATE, Block, Word, parse_lines, read_lines
from redundpost.program import Event, Pose, Segment
from redundpost.rotations import abc_to_matrix, matrix_to_abc

ORIVECT = ("A3", "B3", "C3")
"""Sinumerik's tool direction vector components (x, y, z)."""
IJK = "IJK"

Warn = Callable[[str], None]


def uses_tool_vector(path: str | Path) -> bool:
    """Whether any line's code part has an ``A3=``, ``B3=`` or ``C3=`` word (a whole-file scan;
    an unreadable file is False: the reader then reports it). A file without any ``=`` (every
    plain RS274 program: its grammar has none) is answered from a byte search, without decoding
    lines. Scanned once per content (:func:`redundpost.inputs.source.known`)."""
    return known("tool vector", path, _scan)


def _scan(path: str | Path) -> bool:
    try:
        with open_source(path) as fh:
            while True:
                block = fh.read(1 << 22)
                if not block:
                    return False
                if b"=" in block:
                    break
    except OSError:
        return False
    try:
        for line in read_lines(path):
            if "=" in line and "3" in line and any(a.name in ORIVECT for a in assign.split(line)[1]):
                return True
    except RedundpostError:
        return False
    return False


def read_file(path: str | Path, initial: Pose | None, warn: Warn | None = None, ijk: bool = False,
              block_delete: bool = False) -> Iterator[Segment | Event]:
    """Read a tool-vector RS274 program lazily (memory flat in program length); ``block_delete``:
    the block delete switch."""
    return _Reader(str(path), initial, warn, ijk, block_delete).run(read_lines(path))


def read_text(text: str, initial: Pose | None = None, file: str = "<input>", warn: Warn | None = None,
              ijk: bool = False) -> Iterator[Segment | Event]:
    """Read a tool-vector RS274 program held in a string (tests, small inputs)."""
    lines = text.split("\n")
    if lines and not lines[-1]:
        lines.pop()
    return _Reader(file, initial, warn, ijk).run(lines)


def read_lines_of(lines: Iterable[str], initial: Pose | None = None, file: str = "<input>",
                  warn: Warn | None = None, ijk: bool = False, block_delete: bool = False
                  ) -> Iterator[Segment | Event]:
    """Read a tool-vector RS274 program from its lines (line ends optional)."""
    return _Reader(file, initial, warn, ijk, block_delete).run(lines)


class _Reader:
    """The RS274 interpreter fed with blocks whose tool vector became A B C words."""

    def __init__(self, file: str, initial: Pose | None, warn: Warn | None, ijk: bool,
                 block_delete: bool = False) -> None:
        self.file, self.warn, self.ijk = file, warn, ijk
        self.interp = _Interpreter(file, initial, warn, block_delete)
        self.initial = initial
        self.frame: np.ndarray | None = None  # the representative TCP frame at the current pose

    def error(self, message: str, line: int, column: int) -> GcodeError:
        return GcodeError(message, self.file, line, column)

    def run(self, lines: Iterable[str]) -> Iterator[Segment | Event]:
        pending: dict[int, list[assign.Assignment]] = {}

        def blanked() -> Iterator[str]:
            for number, raw in enumerate(lines, start=1):
                text, words = assign.split(raw)
                if words:
                    pending[number] = words
                yield text

        blocks = iter(parse_lines(blanked(), self.file))
        for block in blocks:
            # lines that held only NAME= words are blank to the parser: their blocks come first
            for number in sorted(n for n in pending if n < block.line):
                yield from self.block(Block(number), pending.pop(number))
                if self.interp.ended:
                    return self._after_end(blocks, number)
            yield from self.block(block, pending.pop(block.line, []))
            if self.interp.ended:
                return self._after_end(blocks, block.line)
        for number in sorted(pending):
            yield from self.block(Block(number), pending.pop(number))
            if self.interp.ended:
                return None
        return None

    def _after_end(self, blocks: Iterator[Block], line: int) -> None:
        _warn_after_end(blocks, line, self.file, self.warn)

    def block(self, block: Block, named: list[assign.Assignment]) -> list[Segment | Event]:
        line = block.line
        vector: dict[str, tuple[float, int]] = {}
        for a in named:
            if a.name in ORIVECT and not self.ijk:
                if "XYZ"[ORIVECT.index(a.name)] in vector:
                    raise self.error(f"repeated {a.name}= word", line, a.column)
                if not abs(a.value) <= MAX_COORDINATE:
                    raise self.error(f"number {a.text[:20]!r} is out of range for {a.name}= "
                                     f"(|value| <= {MAX_COORDINATE:g})", line, a.column)
                vector["XYZ"[ORIVECT.index(a.name)]] = (a.value, a.column)
            elif a.name in ORIVECT:
                raise self.error(f"{a.name}= with --ijk-tool-vector: the tool vector is I J K here "
                                 "(one form per program)", line, a.column)
            else:
                raise self.error(f"{a.name}= is not a word of an RS274 program (read: A3= B3= C3=, the tool "
                                 "direction vector)", line, a.column)
        words = list(block.words)
        for w in words:
            if w.letter in "ABC":
                form = "I J K (--ijk-tool-vector)" if self.ijk else "A3= B3= C3="
                raise self.error(f"{w.letter} angle word in a tool-vector program: the tool axis comes from "
                                 f"{form} and the spin is free; A B C angles and tool vectors cannot be mixed",
                                 line, w.column)
        if self.ijk:
            words = self.take_ijk(words, vector, line)
        st = self.interp.state
        gs = [w for w in words if w.letter == "G" and w.value in (0.0, 1.0, 2.0, 3.0, 80.0)]
        motion = (None if gs[-1].value == 80.0 else int(gs[-1].value)) if gs else st.motion
        dwell = any(w.letter == "G" and w.value == 4.0 for w in words)
        positions = any(w.letter in "XYZ" for w in words)
        if not vector:
            if not st.started and positions and not dwell and self.initial is None and motion is not None:
                raise self.error("the first positioning block needs the tool vector (A3= B3= C3=, or I J K with "
                                 "--ijk-tool-vector; --start-from-home takes the machine's home tool axis)",
                                 line, next(w.column for w in words if w.letter in "XYZ"))
            out = self.interp.run(Block(line, tuple(words), block.comments, block.block_delete,
                                        block.line_number))
            self._track(out)
            return out
        column = min(c for _, c in vector.values())
        if dwell:
            raise self.error("a tool vector in a G4 dwell block", line, column)
        v = np.array([vector.get(k, (0.0, 0))[0] for k in "XYZ"], dtype=float)
        size = float(np.max(np.abs(v)))
        if size == 0.0:
            raise self.error("zero tool vector: every component is 0 (the tool axis needs a direction)",
                             line, column)
        v = v / size
        v /= math.sqrt(float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))  # not the BLAS's norm (kernel-dependent)
        if self.frame is None and st.started:  # started from home without a vector: its frame
            self.frame = abc_to_matrix(*st.pose[3:6])  # type: ignore[misc]
        frame = tool_frame(v, self.frame)
        new = tuple(float(x) for x in matrix_to_abc(frame))
        modes = [w.value for w in words if w.letter == "G" and w.value in (90.0, 91.0)]
        incremental = modes[-1] == 91.0 if modes else st.incremental  # as the block will set it
        if incremental and st.started:
            values = [math.degrees(n - o) for n, o in zip(new, st.pose[3:6])]  # type: ignore[operator]
        elif incremental:  # the first positioning block under G91: the angles are not increments
            st.pose[3:6] = list(new)
            values = [0.0, 0.0, 0.0]
        else:
            values = [math.degrees(x) for x in new]
        words += [Word(letter, value, repr(value), column) for letter, value in zip("ABC", values)]
        out = self.interp.run(Block(line, tuple(words), block.comments, block.block_delete, block.line_number))
        if not any(isinstance(item, Segment) for item in out) and motion is None:
            raise self.error("a tool vector with no motion mode (G0 G1 G2 G3) active", line, column)
        self.frame = frame
        return out

    def take_ijk(self, words: list[Word], vector: dict[str, tuple[float, int]], line: int) -> list[Word]:
        """``--ijk-tool-vector``: I J K of a G0/G1 block out of the words, into ``vector``."""
        ijk = [w for w in words if w.letter in IJK]
        if not ijk:
            return words
        gs = [w for w in words if w.letter == "G" and w.value in (0.0, 1.0, 2.0, 3.0, 80.0)]
        motion = int(gs[-1].value) if gs else self.interp.state.motion
        if any(w.letter == "G" and w.value == 4.0 for w in words):
            return words  # the interpreter refuses I J K in a dwell
        if motion in (2, 3):
            raise self.error(f"{ijk[0].letter} word in a G{motion} arc with --ijk-tool-vector: I J K are the tool "
                             "vector, so an arc needs the R form (the tool axis is held along it)",
                             line, ijk[0].column)
        for w in ijk:
            vector["XYZ"[IJK.index(w.letter)]] = (w.value, w.column)
        return [w for w in words if w.letter not in IJK]

    def _track(self, out: list[Segment | Event]) -> None:
        """The frame of a start that came from the home pose (no vector in the first block)."""
        if self.frame is None:
            for item in out:
                if isinstance(item, Segment):
                    self.frame = abc_to_matrix(item.end[3], item.end[4], item.end[5])
                    return


__all__ = ["ORIVECT", "read_file", "read_lines_of", "read_text", "uses_tool_vector"]
