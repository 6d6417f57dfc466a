"""The compiled half of :mod:`redundpost.dialects.lines`: the kernels that write a chunk's lines
as bytes (the maths and the contract are in that module's docstring). Imported on the first
compiled render only, so a command that writes few lines never imports numba for it."""

from __future__ import annotations

import math

import numpy as np

from redundpost.jit import kernel


@kernel
def _fixed(x: float, d: int, pow10: np.ndarray, out: np.ndarray, pos: int) -> int:
    """``f"{x:.{d}f}"`` at ``out[pos]``; the end, or -1 where the digits are not certain (module docstring)."""
    if not math.isfinite(x):
        return -1
    p = pow10[d]
    y = x * p
    ay = abs(y)
    if not ay < 4503599627370496.0:  # 2^52
        return -1
    k = (ay + 4503599627370496.0) - 4503599627370496.0  # rint(|y|), ties to even (0 <= |y| < 2^52)
    if 0.5 - abs(ay - k) <= ay * 2.220446049250313e-16:  # 2^-52: a tie within reach
        return -1
    if math.copysign(1.0, x) < 0.0:
        out[pos] = 45  # '-'
        pos += 1
    return _point_digits(np.uint64(k), d, out, pos)


@kernel
def _point_digits(u: int, d: int, out: np.ndarray, pos: int) -> int:
    """u / 10^d written exactly at ``out[pos]`` (``u >= 0``): the digits of u, a point before the
    last d of them (none for d = 0), at least one digit before it; returns the end."""
    u = np.uint64(u)
    ten = np.uint64(10)
    n = 1
    t = u // ten
    while t > np.uint64(0):
        n += 1
        t = t // ten
    if n < d + 1:
        n = d + 1
    end = pos + n + (1 if d > 0 else 0)
    j = end - 1
    for c in range(n):
        if c == d and d > 0:
            out[j] = 46  # '.'
            j -= 1
        q = u // ten
        out[j] = np.uint8(np.uint64(48) + (u - q * ten))
        u = q
        j -= 1
    return end


@kernel
def _feed_decimals(f: float, pow10: np.ndarray) -> int:
    """feed_word's decimals for ``f``, or -1 where Python decides (module docstring)."""
    if not (f > 0.0 and math.isfinite(f)):
        return -1
    if f >= 1000.0:
        return 4
    e = math.floor(math.log10(f))
    if e >= 0:
        lo = pow10[e]
        hi = pow10[e + 1]
    else:
        lo = 1.0 / pow10[min(-e, 22)]
        hi = 1.0 / pow10[min(-e - 1, 22)]
    if not (lo * (1.0 + 1e-9) <= f and f <= hi * (1.0 - 1e-9)):
        return -1
    return min(12, 7 - e)


@kernel
def render_rows(ops: np.ndarray, lits: np.ndarray, values: np.ndarray, ints: np.ndarray, pow10: np.ndarray,
            out: np.ndarray, ends: np.ndarray) -> None:
    """Every row's line into ``out``; ``ends[i]`` the end of row i, -1 for a row left to Python
    (written as nothing)."""
    pos = 0
    for i in range(values.shape[0]):
        start = pos
        for o in range(ops.shape[0]):
            kind = ops[o, 0]
            a = ops[o, 1]
            b = ops[o, 2]
            if kind == 0:
                for t in range(b):
                    out[pos + t] = lits[a + t]
                pos += b
            elif kind == 3:
                v = ints[i, a]
                if b == 0:
                    if v < 0:
                        out[pos] = 45
                        pos += 1
                        v = -v
                    pos = _point_digits(v, 0, out, pos)
                elif v < 0:
                    pos = -1
                    break
                else:
                    pos = _point_digits(v, b, out, pos)
            else:
                x = values[i, a]
                d = b if kind == 1 else _feed_decimals(x, pow10)
                if d < 0:
                    pos = -1
                else:
                    pos = _fixed(x, d, pow10, out, pos)
                if pos < 0:
                    break
        if pos < 0:
            pos = start
            ends[i] = -1
        else:
            ends[i] = pos
