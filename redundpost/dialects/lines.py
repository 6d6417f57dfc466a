"""Block lines by template: one compiled call writes a chunk's lines as bytes, equal to Python's formatting.

A dialect describes its motion line once as a :class:`LineFormat`: literal text and numeric
fields (:class:`Fixed`: a value column with ``d`` decimals, ``f"{x:.{d}f}"``; :class:`Feed`: the
inverse-time feed word :func:`redundpost.dialects.base.feed_word`; :class:`Int`: an integer
column, ``str(n)``). :meth:`LineFormat.render` writes the lines of ``n`` rows in one call of the
C formatter (``rp_render_rows``, redundpost/native/lines.c, loaded with the package's library)
into a byte buffer, where Python's ``str.format`` takes about 2.4 us per 7-axis block;
:meth:`LineFormat.python_line` is the same line by Python's formatting, the contract the compiled
path is held to byte for byte (tests/unit/dialects/test_emit.py).

Exactness. Python's ``f"{x:.{d}f}"`` is the exact binary value ``x`` correctly rounded to ``d``
decimals, ties to even: the digits are the integer nearest to the exact product ``P = x * 10^d``.
The compiled path computes ``y = fl(x * 10^d)`` (one rounding: ``|y - P| <= ulp(y) / 2 <=
|y| 2^-53``; 10^d is exact for d <= 22) and ``k = rint(y)``; for ``|y| < 2^52`` the distance
``r = |y - k|`` is computed exactly. When ``0.5 - r > |y| 2^-52`` the half-way point between two
integers lies farther from ``y`` than ``P`` does, so ``P`` rounds to the same ``k``: the digits are
``k``'s. Otherwise (``P`` within reach of a tie such as 0.00005, whose binary value lies just above
or below it), or when ``x`` is not finite or ``|y| >= 2^52``, the row is written by
:meth:`LineFormat.python_line` instead: never guessed. The sign is ``x``'s sign bit, as Python
writes it (``-0.0`` and ``-0.00001`` give ``-0.0000``; the writers round values and add ``0.0``
before, so they write no negative zeros).

The feed word's decimals, ``4`` from ``F >= 1000``, else ``min(12, 7 - floor(log10 F))``, need
``floor(log10 F)``: the compiled path takes ``e`` with ``10^e <= F < 10^(e+1)`` and hands rows with
``F`` within a relative 1e-9 of a power of ten (where a last-bit difference of ``log10`` could
matter) or ``F <= 0`` to Python; anywhere else ``floor(math.log10(F))`` is ``e``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from redundpost import native

_render_rows = native.function("rp_render_rows", None, native.I64, native.INT, native.U8, native.F64, native.INT,
                               native.I64, native.INT, native.INT, native.U8, native.I64)
"""_render_rows(ops, n_ops, lits, values, n_values, ints, n_ints, n_rows, out, ends): every row's
line into ``out``, ``ends[i]`` the end of row i, -1 for a row left to Python (native/lines.c)."""

_LIT, _FIXED, _FEED, _INT = 0, 1, 2, 3  # the kernel's op codes (native/lines.c)
PYTHON_ROWS = 0
"""Lines a process writes by ``str.format`` before the compiled formatter takes over. 0: the C
library is loaded with the package (no compile, no cache), so nothing is gained by waiting. Tests set it to
run every writer both ways; both write the same bytes (tests/unit/dialects/test_emit.py)."""
_python_rows = 0  # lines written by str.format in this process (render with compiled=None)


def feed_word(f: float) -> str:
    """Inverse-time feed F (1/min) to about 8 significant digits: 4 decimals from F 1000 up (a
    block of 60 ms or less), more below, so a long block or dwell keeps its time too
    (F0.048602673 for 1234.5 s)."""
    decimals = 4 if f >= 1000.0 else min(12, 7 - math.floor(math.log10(f)))
    return f"{f:.{decimals}f}"


def feeds_per_min(dts: np.ndarray) -> np.ndarray:
    """Inverse-time feeds ``60 / dt`` (1/min) of block times ``dt`` (s), as Python divides:
    ZeroDivisionError for a zero time."""
    dts = np.asarray(dts, dtype=np.float64)
    if np.any(dts == 0.0):
        raise ZeroDivisionError("float division by zero")
    return 60.0 / dts


@dataclass(frozen=True)
class Fixed:
    """Value column ``column`` with ``decimals`` decimals (``f"{x:.{decimals}f}"``)."""

    column: int
    decimals: int


@dataclass(frozen=True)
class Feed:
    """Value column ``column`` as the inverse-time feed word (:func:`feed_word`)."""

    column: int


@dataclass(frozen=True)
class Int:
    """Integer column ``column``: ``str(n)``, or with ``decimals`` d > 0 the fixed-point number
    n / 10^d written exactly, ``f"{n // 10**d}.{n % 10**d:0{d}d}"`` (n >= 0 in the compiled path)."""

    column: int
    decimals: int = 0


Part = str | Fixed | Feed | Int


def _rows(a, dtype) -> np.ndarray:
    """``a`` as C-contiguous rows (n, columns) of ``dtype`` (a 1-D array: one column per row)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    if a.ndim == 2:
        return a
    return a.reshape(len(a), -1) if a.size else a.reshape(len(a), 0)


class LineFormat:
    """One line template: literal strings and fields, rendered for many rows at once."""

    def __init__(self, parts: list[Part]) -> None:
        self.parts = [p for p in parts if not (isinstance(p, str) and not p)]
        lits = bytearray()
        ops = []
        bound = 0
        for p in self.parts:
            if isinstance(p, str):
                raw = p.encode("ascii")
                ops.append((_LIT, len(lits), len(raw)))
                lits += raw
                bound += len(raw)
            elif isinstance(p, Fixed):
                if not 0 <= p.decimals <= 15:
                    raise ValueError(f"decimals {p.decimals} outside 0..15")
                ops.append((_FIXED, p.column, p.decimals))
                bound += 19 + p.decimals  # sign, <= 16 digits (|k| < 2^52), point
            elif isinstance(p, Feed):
                ops.append((_FEED, p.column, 0))
                bound += 31
            else:
                if p.decimals < 0:
                    raise ValueError(f"decimals {p.decimals} below 0")
                ops.append((_INT, p.column, p.decimals))
                bound += 21 + p.decimals  # sign, <= 20 digits or d + 1 of them, point
        self._ops = np.array(ops, dtype=np.int64).reshape(-1, 3)
        self._lits = np.frombuffer(bytes(lits) or b"\0", dtype=np.uint8)
        self._bound = bound
        self._n_values = 1 + max([p.column for p in self.parts if isinstance(p, (Fixed, Feed))], default=-1)
        self._n_ints = 1 + max([p.column for p in self.parts if isinstance(p, Int)], default=-1)
        # the same line as one str.format template: {0[c]:.df} a value, {1[c]} an integer, {2[i]}
        # the i-th preformatted word (feed words, integers with decimals), in python_line's way
        text, self._words = [], []
        for p in self.parts:
            if isinstance(p, str):
                text.append(p.replace("{", "{{").replace("}", "}}"))
            elif isinstance(p, Fixed):
                text.append(f"{{0[{p.column}]:.{p.decimals}f}}")
            elif isinstance(p, Int) and not p.decimals:
                text.append(f"{{1[{p.column}]}}")
            else:
                text.append(f"{{2[{len(self._words)}]}}")
                self._words.append(p)
        self._format = "".join(text).format

    def _python(self, values: np.ndarray, ints: np.ndarray) -> str:
        """:meth:`render` by ``str.format`` (the lines :meth:`python_line` writes)."""
        fmt, words, out = self._format, self._words, []
        for v, i in zip(values.tolist(), ints.tolist()):
            extra = [feed_word(v[w.column]) if isinstance(w, Feed) else
                     f"{i[w.column] // 10 ** w.decimals}.{i[w.column] % 10 ** w.decimals:0{w.decimals}d}"
                     for w in words]
            out.append(fmt(v, i, extra))
        return "".join(out)

    def python_line(self, values, ints=()) -> str:
        """One line by Python's formatting (the contract; the fallback of :meth:`render`)."""
        out = []
        for p in self.parts:
            if isinstance(p, str):
                out.append(p)
            elif isinstance(p, Fixed):
                out.append(f"{float(values[p.column]):.{p.decimals}f}")
            elif isinstance(p, Feed):
                out.append(feed_word(float(values[p.column])))
            elif p.decimals:
                n, scale = int(ints[p.column]), 10 ** p.decimals
                out.append(f"{n // scale}.{n % scale:0{p.decimals}d}")
            else:
                out.append(str(int(ints[p.column])))
        return "".join(out)

    def _columns(self, values: np.ndarray, ints: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``values`` and ``ints`` as the kernel takes them (C-contiguous float64 / int64 rows),
        checked against the columns the template names."""
        values = _rows(values, np.float64)
        n = len(values)
        ints = np.zeros((n, 0), dtype=np.int64) if ints is None else _rows(ints, np.int64)
        if len(ints) != n:
            raise ValueError(f"{n} value rows but {len(ints)} integer rows")
        if values.shape[1] < self._n_values or ints.shape[1] < self._n_ints:
            raise ValueError(f"need {self._n_values} value and {self._n_ints} integer columns")
        return values, ints

    @staticmethod
    def _compiled(compiled: bool | None, n: int) -> bool:
        """Whether ``n`` rows go through the kernel (``compiled=None``: after :data:`PYTHON_ROWS`)."""
        global _python_rows
        if compiled is None:
            compiled = _python_rows >= PYTHON_ROWS
        if not compiled:
            _python_rows += n
        return compiled

    def _kernel(self, values: np.ndarray, ints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's bytes and row ends (-1: a row left to Python) for checked columns."""
        n = len(values)
        buf = np.empty(n * self._bound, dtype=np.uint8)
        ends = np.empty(n, dtype=np.int64)
        _render_rows(self._ops, len(self._ops), self._lits, values, values.shape[1], ints, ints.shape[1], n, buf,
                     ends)
        return buf, ends

    def render(self, values: np.ndarray, ints: np.ndarray | None = None, compiled: bool | None = None) -> str:
        """The lines of every row, concatenated: ``values`` (n, columns) float, ``ints`` (n, int
        columns) integer. Equal to ``"".join(python_line(...) for each row)``. ``compiled``: by
        the compiled kernel (True), by ``str.format`` (False), or (None) by ``str.format`` for the
        first :data:`PYTHON_ROWS` lines of the process and compiled after them."""
        values, ints = self._columns(values, ints)
        n = len(values)
        if n == 0:
            return ""
        if not self._compiled(compiled, n):
            return self._python(values, ints)
        buf, ends = self._kernel(values, ints)
        if ends.min() >= 0:
            return str(buf[:ends[-1]], "ascii")
        done = np.maximum.accumulate(np.where(ends < 0, 0, ends))  # end of the text written up to row i
        text = str(buf[:done[-1]], "ascii")
        bad = np.flatnonzero(ends < 0)
        # rows the compiled path refused (module docstring): Python writes them, in place
        out, pos = [], 0
        for i in bad.tolist():
            upto = int(done[i])
            out.append(text[pos:upto])
            out.append(self.python_line(values[i], ints[i]))
            pos = upto
        out.append(text[pos:])
        return "".join(out)

    def render_groups(self, values: np.ndarray, ints: np.ndarray | None, counts: list[int],
                      compiled: bool | None = None) -> list[str]:
        """The lines of consecutive groups of rows (``counts[j]`` rows in group j, adding up to
        the rows), one string per group: ``[render(group j) for each j]``, in one kernel call
        (a writer that cuts its lines into pieces pays the call's fixed cost once)."""
        values, ints = self._columns(values, ints)
        bounds = np.cumsum([0, *counts])
        if bounds[-1] != len(values) or np.any(np.diff(bounds) < 0):
            raise ValueError(f"group sizes {counts} do not add up to {len(values)} rows")
        pairs = list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))
        if not len(values):
            return ["" for _ in pairs]
        if not self._compiled(compiled, len(values)):
            return [self._python(values[a:b], ints[a:b]) for a, b in pairs]
        buf, ends = self._kernel(values, ints)
        if ends.min() < 0:  # a row for Python (a tie): each group through render, which puts it in place
            return [self.render(values[a:b], ints[a:b], True) for a, b in pairs]
        # each group decoded from the buffer (slicing one decoded text instead grew and trimmed the
        # heap on every call: 350 page faults per 4,096 krl lines, 1.2 us each on the test machine)
        cuts = np.concatenate([[0], ends])[bounds].tolist()
        return [str(buf[a:b], "ascii") for a, b in zip(cuts, cuts[1:])]
