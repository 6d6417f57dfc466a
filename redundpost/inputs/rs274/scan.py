"""Compiled byte scanner for plain G-code blocks (C: redundpost/native/scan.c): lines of bytes -> columns of straight moves.

A *plain* line is one the grammar (``grammars/gcode.lark``) accepts and the interpreter turns into
nothing but a rapid or line segment (or a modal F/G0/G1 change) without a warning:

    [blanks] [N digits] { [blanks] LETTER [blanks] [+-] NUMBER } [blanks] ["\\r"...]

with LETTER one of ``G X Y Z A B C F`` (either case), each at most once, G only with the value 0
or 1, NUMBER ``digits[.digits]`` / ``.digits`` with at most 15 significant and 22 fraction
digits, every value inside the parser's range limits, and, for a move, a state that needs no
error: motion mode G0 or G1, a G94 feed > 0 (G93: the block's own F > 0), F >= 0. Anything else
(comments, M S T words, other G codes, arcs, block delete, ``%``, exponents, non-ASCII bytes,
a line over the length limit, the program's first positioning block, any error) stops the scan
at the start of that line; the caller reads it through the Lark parser and the modal
interpreter as before, so their results and their ``FILE:LINE:COL`` messages stay the only
definition of the syntax. This module never refuses anything.

Values equal Python's ``float()`` of the text exactly: with at most 15 significant digits the
mantissa m < 10^15 < 2^53 and 10^k (k <= 22) are exact doubles, so ``m / 10^k`` is one
correctly rounded division, the correctly rounded decimal value (Clinger's fast path). The
modal arithmetic is the interpreter's, operation for operation (``value * unit``, then
``+ current`` under G91; feed ``F * unit / 60``; G93 duration ``60 / F``), so the segments are
bit-identical.

State vector (float64, :data:`N_STATE`): pose x y z a b c (m, rad), motion (-1 none, 0..3), feed
(last G94 F as written, NaN for none), unit (m per program length unit), G91 (0/1), G93 (0/1).
Output rows: ``out_f`` start(6) end(6) feed (m/s, NaN none) duration (s, NaN none); ``out_i``
motion (0 rapid, 1 line), source line, column of the motion word (else of the first axis word).

The letter dispatch is one 256-entry table (byte -> word slot, either case), so a letter the
scanner does not take and a repeated word stop it alike. The C keeps every floating-point
operation of the interpreter's and its order.
"""

from __future__ import annotations

import numpy as np

from redundpost import native

POSE, MOTION, FEED, UNIT, INCREMENTAL, INVERSE = 0, 6, 7, 8, 9, 10
N_STATE = 11
N_F, N_I = 14, 3
POW10 = np.array([10.0 ** k for k in range(23)])
"""10^0 .. 10^22, all exact doubles (the C scanner holds the same table)."""

_scan = native.function("rp_scan", native.INT, native.U8, native.I64, native.INT, native.F64, native.F64,
                        native.I64, native.INT, native.INT, native.DOUBLE, native.DOUBLE, native.DOUBLE,
                        native.DOUBLE)


def scan(buf: np.ndarray, pos: int, end: int, number: int, st: np.ndarray, out_f: np.ndarray,
         out_i: np.ndarray, max_line: int, deg: float, lim_xyz: float, lim_abc: float,
         lim_num: float) -> tuple[int, int, int]:
    """Interpret plain lines of ``buf[pos:end]`` (uint8; whole lines; ``number`` is the line at
    ``pos``) into ``out_f`` (rows, N_F) float64 / ``out_i`` (rows, N_I) int64 until a line that is
    not plain, the end, or a full output; ``st`` (N_STATE,) float64.

    Returns (pos, number, rows): the start and line number of the first line not consumed, rows
    written. ``st`` is updated for the consumed lines only."""
    if not 0 <= pos <= end <= len(buf):
        raise ValueError(f"scan range {pos}..{end} outside the buffer of {len(buf)} bytes")
    if st.shape != (N_STATE,) or out_f.ndim != 2 or out_f.shape[1] != N_F or out_i.shape != (len(out_f), N_I):
        raise ValueError("scan: state (N_STATE,), out_f (rows, N_F), out_i (rows, N_I) expected")
    at = np.array([pos, number], np.int64)
    rows = _scan(buf, at, end, st, out_f, out_i, len(out_f), max_line, deg, lim_xyz, lim_abc, lim_num)
    return int(at[0]), int(at[1]), int(rows)
