"""RS274/NGC program reader: file bytes -> the Segment/Event stream, plain blocks compiled.

Two paths, one result. Lines are read in 1 MiB pieces of bytes; once the program's start pose is
known, the compiled scanner (:mod:`redundpost.inputs.rs274.scan`) interprets runs of *plain*
lines (``N``, ``G0``/``G1``, ``X Y Z A B C``, ``F`` only, nothing that could be an error) straight
into :class:`~redundpost.program.Moves` columns. It stops at the first line that is not plain;
that line goes through the path that defines the language: :func:`~.parser.decode_line`, the
program rules of :class:`~.parser.ProgramLines` (blank lines, ``%``), the Lark grammar
(:func:`~.parser.parse_line`) and the modal interpreter (:mod:`~.interpreter`), which share the
modal state with the scanner (exported to it and read back around each run). So every comment,
M/S/T word, arc, mode change and every error message (``FILE:LINE:COL``) is today's, and the
segments of plain blocks are bit-identical to the interpreter's (tests compare both paths on
random programs).

``runs=True`` yields the ``Moves`` items themselves (the sampler reads their columns);
otherwise they are expanded into one :class:`~redundpost.program.Segment` per block.
Regular files of any size take the compiled path (the C scanner has no load time, and on a small
source it is still 10x the per-line path, which ``verify`` reads once per check); anything else (a
FIFO, a character device, a name that cannot be stat'ed) is read by the per-line path alone, which
reads line by line and reports why a file cannot be read.
"""

from __future__ import annotations

import math
import os
import re
import stat
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from redundpost.inputs.rs274.interpreter import DEG, _Interpreter, _State, _warn_after_end, interpret
from redundpost.inputs.rs274.parser import (MAX_ANGLE, MAX_COORDINATE, MAX_LINE_BYTES, MAX_NUMBER, Block,
                                            ProgramLines, decode_line, line_too_long, open_binary,
                                            parse_file)
from redundpost.program import Event, Moves, Pose, Segment, expand

CHUNK_BYTES = 1 << 20
"""Bytes read at a time."""
WHOLE_MAX_BYTES = 8 << 20
"""A file of at most this many bytes is read in one piece (one copy of its bytes, none of them
joined to the next piece's: the joint program of the wing sample, 2.6 MB, costs a third of the
time to read); a larger one CHUNK_BYTES at a time, so memory stays flat in its length."""
ROWS = 2048
"""Most blocks in one :class:`Moves` item."""
FAST_MIN_BYTES = 0
"""Regular files of at least this many bytes take the compiled path (0: all of them)."""
_BOM = b"\xef\xbb\xbf"

Warn = Callable[[str], None]


class BlockCount:
    """The blocks a reader has read so far: the non-blank lines up to the program's end (``%``
    lines excluded), counted as they pass (``check`` reports it)."""

    __slots__ = ("blocks",)

    def __init__(self) -> None:
        self.blocks = 0


_NON_BLANK = re.compile(rb"^[ \t]*[^ \t\r\n]", re.MULTILINE)


def read_file(path: str | Path, initial: Pose | None = None, warn: Warn | None = None, runs: bool = False,
              fast: bool | None = None, block_delete: bool = False,
              count: BlockCount | None = None) -> Iterator[Segment | Event | Moves]:
    """Segments and events of an RS274 file, lazily (memory flat in program length); ``block_delete``:
    the block delete switch (:func:`redundpost.inputs.rs274.interpreter.interpret`); ``count``, if
    given, counts the blocks read.

    ``fast``: None picks the compiled path for regular files of :data:`FAST_MIN_BYTES` or more
    (FIFOs and devices: the per-line path); True / False force it on / off (both give the same
    stream)."""
    name = str(path)
    if fast is None:
        try:
            info = Path(path).stat()
            fast = stat.S_ISREG(info.st_mode) and info.st_size >= FAST_MIN_BYTES
        except OSError:
            fast = False  # the per-line path reports why the file cannot be read
    if not fast:
        blocks = parse_file(path)
        return interpret(blocks if count is None else _counted(blocks, count), name, initial, warn, block_delete)
    return _maybe_expand(_from_file(path, name, initial, warn, block_delete, count), runs)


def _counted(blocks: Iterator[Block], count: BlockCount) -> Iterator[Block]:
    for block in blocks:
        count.blocks += 1
        yield block


def read_bytes(data: bytes, file: str = "<input>", initial: Pose | None = None, warn: Warn | None = None,
               runs: bool = False) -> Iterator[Segment | Event | Moves]:
    """The same for a program held in memory (bytes as in a file), through the compiled path."""
    pieces = iter([data[i:i + CHUNK_BYTES] for i in range(0, len(data), CHUNK_BYTES)])
    return _maybe_expand(_read(_Source(lambda _n: next(pieces, b"")), file, initial, warn), runs)


def _maybe_expand(items: Iterator[Segment | Event | Moves], runs: bool) -> Iterator[Segment | Event | Moves]:
    return items if runs else expand(items)


def _from_file(path: str | Path, name: str, initial: Pose | None, warn: Warn | None,
               block_delete: bool = False, count: BlockCount | None = None) -> Iterator[Segment | Event | Moves]:
    handle = open_binary(path)
    try:
        yield from _read(_Source(handle.read, file_size(handle)), name, initial, warn,  # type: ignore[attr-defined]
                         block_delete, count)
    except OSError as err:
        from redundpost.errors import RedundpostError

        raise RedundpostError(f"{name}: cannot read file: {err.strerror or err}") from None
    finally:
        handle.close()  # type: ignore[attr-defined]


def file_size(handle: object) -> int | None:
    """The size of an open regular file in bytes, None for anything else (a pipe, a device)."""
    try:
        info = os.fstat(handle.fileno())  # type: ignore[attr-defined]
    except (OSError, AttributeError, ValueError):
        return None
    return info.st_size if stat.S_ISREG(info.st_mode) else None


class _Source:
    """Bytes of the input, a piece at a time; ``pos`` is the start of the next unread line.
    ``size``: the input's size where known (a regular file): up to :data:`WHOLE_MAX_BYTES` it is
    read in one piece."""

    def __init__(self, read: Callable[[int], bytes], size: int | None = None) -> None:
        self.read = read
        self.buf = b""
        self.array = np.zeros(0, np.uint8)
        self.pos = 0
        self.eof = False
        self._whole = size is not None and size <= WHOLE_MAX_BYTES
        self._size = size or 0

    def fill(self) -> None:
        """Read the next piece (or note the end of the input)."""
        want = CHUNK_BYTES
        if self._whole:  # the whole file (and one byte more, should it have grown)
            want, self._whole = max(self._size + 1, CHUNK_BYTES), False
        more = self.read(want)
        if not more:
            self.eof = True
            return
        self.buf = self.buf[self.pos:] + more
        self.pos = 0
        self.array = np.frombuffer(self.buf, np.uint8)

    def limit(self) -> int:
        """End of the last whole line held (all of it at the end of the input)."""
        if self.eof:
            return len(self.buf)
        return max(self.buf.rfind(b"\n", self.pos) + 1, self.pos)

    def line(self, number: int, name: str) -> bytes | None:
        """The next line with its line end (None at the end), refused past MAX_LINE_BYTES as
        :func:`~.parser.read_lines` refuses it (after reading at most that much of it)."""
        while True:
            nl = self.buf.find(b"\n", self.pos, self.pos + MAX_LINE_BYTES + 1)
            if nl >= 0:
                raw = self.buf[self.pos:nl + 1]
                if len(raw) > MAX_LINE_BYTES:
                    raise line_too_long(name, number)
                self.pos = nl + 1
                return raw
            if len(self.buf) - self.pos > MAX_LINE_BYTES:
                raise line_too_long(name, number)
            if self.eof:
                if self.pos < len(self.buf):
                    raw = self.buf[self.pos:]
                    self.pos = len(self.buf)
                    return raw
                return None
            self.fill()


def _export(state: _State, st: np.ndarray) -> None:
    st[0:6] = state.pose
    st[6] = -1.0 if state.motion is None else state.motion
    st[7] = math.nan if state.feed is None else state.feed
    st[8] = state.unit
    st[9] = float(state.incremental)
    st[10] = float(state.inverse_time)


def _import(st: np.ndarray, state: _State) -> None:
    state.pose = st[0:6].tolist()
    state.motion = None if st[6] < 0 else int(st[6])
    state.feed = None if math.isnan(st[7]) else float(st[7])


def _read(src: _Source, name: str, initial: Pose | None, warn: Warn | None,
          block_delete: bool = False, count: BlockCount | None = None) -> Iterator[Segment | Event | Moves]:
    from redundpost.inputs.rs274.scan import N_F, N_I, N_STATE, scan

    interp = _Interpreter(name, initial, warn, block_delete)
    rules = ProgramLines(name)
    st = np.zeros(N_STATE)
    out_f, out_i = np.zeros((ROWS, N_F)), np.zeros((ROWS, N_I), np.int64)
    number = 1  # the line at src.pos
    src.fill()
    while True:
        if interp.state.started:
            _export(interp.state, st)
            while True:
                limit = src.limit()
                pos, number, n = scan(src.array, src.pos, limit, number, st, out_f, out_i, MAX_LINE_BYTES, DEG,
                                      MAX_COORDINATE, MAX_ANGLE, MAX_NUMBER)
                if count is not None:  # the scanner skips blank lines; every other line it took is a block
                    count.blocks += len(_NON_BLANK.findall(src.buf, src.pos, pos))
                src.pos = pos
                if n:
                    yield Moves(out_i[:n, 0] == 0, out_f[:n, 0:6].copy(), out_f[:n, 6:12].copy(),
                                out_i[:n, 1].copy(), out_i[:n, 2].copy(), out_f[:n, 12].copy(),
                                out_f[:n, 13].copy())
                if n == ROWS:
                    continue
                if pos < limit or src.eof or len(src.buf) - pos > MAX_LINE_BYTES:
                    break  # a line that is not plain, the end, or one too long to hold
                src.fill()
            _import(st, interp.state)
        raw = src.line(number, name)
        if raw is None:
            break
        if number == 1 and raw.startswith(_BOM):
            raw = raw[3:]  # a UTF-8 byte order mark, as Windows CAM posts often write
        block = rules.block(decode_line(raw, name, number), number)
        if rules.closed:
            return
        if block is not None:
            if count is not None:
                count.blocks += 1
            yield from interp.run(block)
            if interp.ended:
                _warn_after_end(_rest(src, rules, name, number + 1), number, name, warn)
                return
        number += 1
    rules.finish(number - 1)


def _rest(src: _Source, rules: ProgramLines, name: str, number: int) -> Iterator[Block]:
    """The blocks after the program end, through the per-line path (only read to warn)."""
    while True:
        raw = src.line(number, name)
        if raw is None:
            rules.finish(number - 1)
            return
        block = rules.block(decode_line(raw, name, number), number)
        if rules.closed:
            return
        if block is not None:
            yield block
        number += 1
