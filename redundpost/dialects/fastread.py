"""Reading redundpost's own joint programs fast: the emitters' motion lines compiled, the rest as before.

``verify`` reads a written program back; dense programs are one motion line per IPO sample, and
per-line Python (regex, one JointBlock object per line) cost about 30 us a block. Here the file
is read in 1 MiB pieces of bytes and the compiled scanner (``redundpost/native/jointread.c``)
takes runs of motion lines in exactly the form the dialect's emitter writes (its axis names in
output order, single blanks, ``F`` on every G1 and no G0, at most 15 significant digits) into
:class:`~redundpost.dialects.base.JointRun` columns. It stops at the first other line (a header
comment, the mode line, an M word, any variation a person or another tool wrote, anything wrong);
that line goes through the dialect's own per-line reader (:class:`LineRules`), which keeps the
program-level rules and every ``FILE:LINE:COL`` message, and the fast runs are checked against
the same rules (motion only after the mode line and before the end, N increasing). So the
blocks, values, times and errors are those of the per-line reader (tests compare both on the
written samples and on altered programs); the values equal Python's ``float()`` of the text
(see the C file for why).

Lines are read with the checks of :func:`redundpost.inputs.rs274.parser.read_lines` (UTF-8,
a byte order mark on line 1, at most ``MAX_LINE_BYTES`` a line).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from redundpost import native
from redundpost.dialects.base import RUN_ROWS, JointBlock, JointRun, PassThrough
from redundpost.errors import GcodeError, RedundpostError
from redundpost.inputs.rs274.parser import MAX_LINE_BYTES, decode_line, open_binary
from redundpost.inputs.rs274.reader import _Source, file_size

STYLE_NAMED, STYLE_LETTERS = 0, 1
"""``N<n> G1 NAME=value ... F<f>`` (rs274-named); ``G1 Xvalue ... F<f>`` (linuxcnc)."""
_BOM = b"\xef\xbb\xbf"

_scan = native.function("rp_read_joint_lines", None, native.U8, native.INT, native.INT, native.INT, native.U8,
                        native.I64, native.INT, native.INT, native.I64, native.I64, native.I64, native.F64,
                        native.F64)
"""_scan(buf, pos, end, style, names, name_len, nax, cap, io, number, rapid, values, time_s)
(redundpost/native/jointread.c)."""


class LineRules:
    """A dialect's per-line reader with its program-level state. The rules every dialect we write
    shares live here (nothing after the program end, no blank line, the end must come); a dialect
    adds its mode line and motion rules in :meth:`line` and :meth:`run`."""

    def __init__(self, file: str) -> None:
        self.file = file
        self.modes_seen = False  # a dialect's line() sets it at its mode line
        self.ended_at = 0  # the line of M30/M2, once read

    def line(self, text: str, number: int) -> JointBlock | PassThrough | None:
        """One line (without its line end) -> its item (None: nothing to yield); errors raised."""
        raise NotImplementedError

    def run(self, run: JointRun) -> JointRun:
        """Check the program-level rules on a run of fast-read motion lines (raising at the first
        line that breaks one, as :meth:`line` would) and give it its block numbers."""
        raise NotImplementedError

    def fast_ok(self) -> bool:
        """Whether a motion line here is valid by position (after the mode line, before the end)."""
        return self.modes_seen and not self.ended_at

    def open_line(self, text: str, number: int) -> None:
        """The checks before a line is read at all: not after the program end, not blank."""
        if self.ended_at:
            raise GcodeError(f"text after the program end (M30/M2 on line {self.ended_at})", self.file, number, 1)
        if not text.strip(" \t"):
            raise GcodeError("blank line", self.file, number, 1)

    def finish(self, number: int) -> None:
        """The file ended after line ``number``."""
        if not self.ended_at:
            raise GcodeError("program end M30/M2 missing", self.file, number + 1, 1)


def read_runs(path: str | Path, names: Sequence[str], style: int, rules: LineRules) -> Iterator[JointRun | PassThrough]:
    """Motion runs and pass-through words of a joint program file (module docstring)."""
    name = str(path)
    handle = open_binary(path)
    try:
        yield from _read(_Source(handle.read, file_size(handle)), name, names, style, rules)  # type: ignore[attr-defined]
    except OSError as err:
        raise RedundpostError(f"{name}: cannot read file: {err.strerror or err}") from None
    finally:
        handle.close()  # type: ignore[attr-defined]


def _read(src: _Source, name: str, names: Sequence[str], style: int, rules: LineRules) -> Iterator[JointRun | PassThrough]:
    encoded = [n.encode("ascii") for n in names]
    packed = np.frombuffer(b"".join(encoded) or b"\0", np.uint8).copy()
    lengths = np.array([len(n) for n in encoded], dtype=np.int64)
    nax = len(names)
    io = np.zeros(2, np.int64)
    numbers, rapid = np.zeros(RUN_ROWS, np.int64), np.zeros(RUN_ROWS, np.int64)
    values, times = np.zeros((RUN_ROWS, nax)), np.zeros(RUN_ROWS)
    number = 1  # the line at src.pos
    src.fill()
    while True:
        if number > 1 and rules.fast_ok():
            while True:
                limit = src.limit()
                _scan(src.array, src.pos, limit, style, packed, lengths, nax, RUN_ROWS, io, numbers, rapid,
                      values, times)
                pos, n = int(io[0]), int(io[1])
                src.pos = pos
                if n:
                    yield rules.run(JointRun(np.arange(number, number + n, dtype=np.int64), numbers[:n].copy(),
                                             rapid[:n] == 1, values[:n].copy(), times[:n].copy()))
                    number += n
                if n == RUN_ROWS:
                    continue
                if pos < limit or src.eof or len(src.buf) - pos > MAX_LINE_BYTES:
                    break  # a line not in the fast form, the end, or one too long to hold
                src.fill()
        raw = src.line(number, name)
        if raw is None:
            break
        if number == 1 and raw.startswith(_BOM):
            raw = raw[3:]
        item = rules.line(decode_line(raw, name, number).rstrip("\r\n"), number)
        if item is not None:
            yield item
        number += 1
    rules.finish(number - 1)
