"""Compiled byte scanner for plain G-code blocks: lines of bytes -> columns of straight moves.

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
"""

from __future__ import annotations

import math

import numpy as np

from redundpost.jit import kernel

POSE, MOTION, FEED, UNIT, INCREMENTAL, INVERSE = 0, 6, 7, 8, 9, 10
N_STATE = 11
N_F, N_I = 14, 3
POW10 = np.array([10.0 ** k for k in range(23)])
"""10^0 .. 10^22, all exact doubles."""


@kernel
def scan(buf, pos, end, number, st, out_f, out_i, max_line, deg, lim_xyz, lim_abc, lim_num, pow10):  # noqa: C901
    """Interpret plain lines of ``buf[pos:end]`` (whole lines; ``number`` is the line at ``pos``)
    into ``out_f`` / ``out_i`` until a line that is not plain, the end, or a full output.

    Returns (pos, number, rows): the start and line number of the first line not consumed, rows
    written. ``st`` is updated for the consumed lines only."""
    cap = out_f.shape[0]
    n = 0
    vals = np.zeros(8)  # X Y Z A B C F G
    cols = np.zeros(8, np.int64)
    while pos < end and n < cap:
        nl = pos
        while nl < end and buf[nl] != 10:
            nl += 1
        raw_len = nl - pos + (1 if nl < end else 0)
        if raw_len > max_line:
            break
        stop = nl
        while stop > pos and buf[stop - 1] == 13:
            stop -= 1
        i = pos
        while i < stop and (buf[i] == 32 or buf[i] == 9):
            i += 1
        nxt = nl + 1 if nl < end else nl
        if i == stop:  # blank line
            pos = nxt
            number += 1
            continue
        for k in range(8):
            cols[k] = 0
        ok = True
        first_axis = 0
        if (buf[i] | 32) == 110:  # n: line number
            i += 1
            while i < stop and (buf[i] == 32 or buf[i] == 9):
                i += 1
            d0 = i
            while i < stop and 48 <= buf[i] <= 57:
                i += 1
            if i == d0 or i - d0 > 15:
                ok = False
        while ok:
            while i < stop and (buf[i] == 32 or buf[i] == 9):
                i += 1
            if i == stop:
                break
            c = buf[i] | 32
            if c == 120:
                k = 0
            elif c == 121:
                k = 1
            elif c == 122:
                k = 2
            elif c == 97:
                k = 3
            elif c == 98:
                k = 4
            elif c == 99:
                k = 5
            elif c == 102:
                k = 6
            elif c == 103:
                k = 7
            else:
                ok = False
                break
            if cols[k] != 0:  # repeated word: the interpreter's error
                ok = False
                break
            col = i - pos + 1
            i += 1
            while i < stop and (buf[i] == 32 or buf[i] == 9):
                i += 1
            neg = False
            if i < stop and (buf[i] == 43 or buf[i] == 45):
                neg = buf[i] == 45
                i += 1
            m = 0
            sig = 0
            frac = 0
            digits = 0
            while i < stop and 48 <= buf[i] <= 57:
                m = m * 10 + (buf[i] - 48)
                if m != 0:
                    sig += 1
                digits += 1
                i += 1
                if sig > 15:
                    break
            if i < stop and buf[i] == 46 and sig <= 15:
                i += 1
                while i < stop and 48 <= buf[i] <= 57:
                    m = m * 10 + (buf[i] - 48)
                    if m != 0:
                        sig += 1
                    digits += 1
                    frac += 1
                    i += 1
                    if sig > 15 or frac > 22:
                        break
            if digits == 0 or sig > 15 or frac > 22:
                ok = False
                break
            value = m / pow10[frac]
            if neg:
                value = -value
            lim = lim_xyz if k < 3 else lim_abc if k < 6 else lim_num
            if not abs(value) <= lim:
                ok = False
                break
            vals[k] = value
            cols[k] = col
            if k < 6 and first_axis == 0:
                first_axis = col
        if not ok:
            break
        motion = st[6]
        if cols[7] != 0:
            if vals[7] == 0.0:
                motion = 0.0
            elif vals[7] == 1.0:
                motion = 1.0
            else:
                break
        feed = st[7]
        if cols[6] != 0:
            if vals[6] < 0:
                break
            if st[10] == 0.0:
                feed = vals[6]
        if first_axis == 0:  # modal words only
            st[6] = motion
            st[7] = feed
            pos = nxt
            number += 1
            continue
        if motion != 0.0 and motion != 1.0:
            break
        seg_feed = math.nan
        seg_dur = math.nan
        if motion == 1.0:
            if st[10] != 0.0:
                if cols[6] == 0 or not vals[6] > 0:
                    break
                seg_dur = 60.0 / vals[6]
            else:
                if not feed > 0:
                    break
                seg_feed = feed * st[8] / 60.0
        for a in range(6):
            current = st[a]
            out_f[n, a] = current
            v = current
            if cols[a] != 0:
                v = vals[a] * (st[8] if a < 3 else deg)
                if st[9] != 0.0:
                    v += current
            out_f[n, 6 + a] = v
        for a in range(6):
            st[a] = out_f[n, 6 + a]
        st[6] = motion
        st[7] = feed
        out_f[n, 12] = seg_feed
        out_f[n, 13] = seg_dur
        out_i[n, 0] = int(motion)
        out_i[n, 1] = number
        out_i[n, 2] = cols[7] if cols[7] != 0 else first_axis
        n += 1
        pos = nxt
        number += 1
    return pos, number, n
