"""What the robot will do with a joint program: axis speeds, accelerations and jerks, rest at the end,
progress, timing.

These checks read parsed joint blocks only (per block: the output values in the machine's output
units mm / deg, the block time in s, the file line), never the program's text, so they hold for
every output dialect whose reader yields such blocks. Each is streamed (feed chunks of
consecutive blocks, then ``finish``) and remembers its worst case and the first failing line.

Axis speed. The controller interpolates each axis linearly in time between consecutive blocks, so
over block k (time ``dt_k``) axis j moves at ``|v_k,j - v_k-1,j| / dt_k``. It must not exceed the
axis' ``max_speed``. Allowance for the written rounding: each value is rounded to at most
``h_j`` (half the last written digit), the block time by at most ``e_k`` (the F rounding, from
the reader's bound), so a plan exactly at the limit reads back as at most
``(limit (dt_k + e_k) + 2 h_j) / dt_k``; that is the allowed speed. The first block (a rapid to
the start posture, no time) has no speed.

Axis acceleration (only where the machine gives per-axis limits). The speed of block k is the
mean speed over its interval, taken at its middle; the acceleration between blocks k-1 and k is
``(s_k - s_k-1) / ((dt_k-1 + dt_k) / 2)`` with signed speeds ``s``. Allowance: the speed
allowances of both blocks over the same interval.

Axis jerk (:class:`AxisJerkCheck`). The acceleration between blocks k-1 and k lies midway between
their middles; the jerk between two consecutive accelerations ``a_k`` and ``a_k+1`` is
``(a_k+1 - a_k) / span`` with ``span`` the time between where they lie (the mean of their two
spans: ``dt_k`` for even blocks). Allowance: the acceleration allowances of both over the same
span. Measured and reported per axis against ``max_jerk``; it fails the verdict only on request
(``verify --jerk``): the time law limits the axes' speeds and accelerations, not their jerk, so a
trapezoid's acceleration step reads as ``max_acceleration / ipo_s`` (25x a 0.1 s ramp's jerk at 4 ms).

At rest at the end (:class:`StopCheck`). The controller holds each axis' speed over a block and
stops it after the program's last block, within one IPO cycle if it is to stay within its
acceleration: the last block's speed of every axis must be at most ``max_acceleration * ipo_s``,
plus that block's speed allowance. A program that ends with an axis moving (cut off mid-motion, or
a null-space motion that does not come to rest) fails, naming the axis and the line. The same
rule holds where the program stands still (a dwell: a timed block that holds every axis where the
block before left it): the speeds over the block before it must be ones the axes stop from in one
IPO cycle, or the controller stops them there with a step beyond their acceleration. And where the
program stops between two blocks (an ``M0``, ``M1``, ``M6`` or ``M60`` word,
:func:`redundpost.program.is_stop`: the controller halts every axis there, for the operator, the
optional stop switch or the tool change): both the block before the word and the block after it
must be ones the axes stop from, or start from, in one IPO cycle.

Axis range (:class:`AxisRangeCheck`). Every written axis value lies within the axis' range
(the machine's ``min`` / ``max``), allowing for the written rounding (half the last digit): a
controller refuses a value beyond it (its software limit switch), so such a program does not run
as planned; only a program converted with ``--allow-limits`` can hold one.

Progress (:class:`ProgressCheck`). Each block's pose lies at path length ``s`` (m) from the
program's start on the programmed path (:meth:`PathTracker.locate_on_lines`; where the path passes
a place more than once, on the pass at or ahead of the block before it: the tracker's continuity
rule, so a correct program reads forward and a block that lies only behind reads as behind); ``s`` must not
decrease by more than the path tolerance from one block to the next, and on a rotation-only
block (position fixed) the rotation progress must not go back by more than the orientation
tolerance. A point at the end position of a closed arc (start = end, a full circle) is at the
arc's start when the tool arrives there and at its end when it has gone round: at the end only
when the block before already lies past the arc's middle. Arcs of more than one full turn repeat
their positions, so progress inside one of them is not checked.

Timing (:class:`PlanTiming`). The written program puts block k at time ``T_k`` (sum of the block
times, the first block at 0). The plan (the source sampled by the time law at the program's IPO
clock) has the TCP at pose ``x(t_i)`` at its samples ``t_i``. Block k passes when among the plan
samples within ``T_k +- tau`` (at most the 16 nearest in time; the nearest one always) one lies
within the position and orientation tolerance of the block's FK pose. ``tau`` is one IPO clock
plus the accumulated time rounding bound up to the block, so a block may be late or early by at
most one IPO cycle; a block sped up or slowed down further, or placed at another block's time,
fails with its line.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from redundpost import native
from redundpost.path.tracker import Located, Location

_WINDOW = 16  # plan samples compared per block at most

_plan_window = native.function("rp_plan_window", None, native.F64, native.F64, native.F64, native.F64, native.INT,
                               native.I64, native.I64, native.DOUBLE, native.DOUBLE, native.INT, native.U8,
                               native.F64)
"""_plan_window(pp, Rp, p, R, m, i0, i1, tol_m, tol_rad, axis_only, ok, best): per block whether a
plan pose of its window is within the tolerances, and the least distance (native/verifycheck.c)."""
_first_beyond = native.function("rp_first_beyond", native.INT, native.F64, native.INT, native.INT, native.F64,
                                native.F64)
"""_first_beyond(values, k, n, lo, hi) -> the first row with a value outside [lo, hi], or -1
(native/verifycheck.c)."""
_progress = native.function("rp_progress", None, native.F64, native.F64, native.F64, native.F64, native.U8, native.U8,
                            native.I64, native.F64, native.F64, native.INT, native.INT, native.DOUBLE, native.DOUBLE,
                            native.F64, native.I64, native.F64, native.F64, native.U8)
"""_progress(G, s0, length, p1, point, arc, j, u, p, k, base, tol_m, tol_rad, state, seg, back, back_rot,
bad): ProgressCheck.feed_rows' pass over k located blocks (native/progress.c)."""
_plan_bounds = native.function("rp_plan_bounds", native.INT, native.F64, native.INT, native.F64, native.F64,
                               native.INT, native.INT, native.I64, native.I64, native.I64)
"""_plan_bounds(t, nt, T, tau, k, half_w, near, i0, i1) -> min(i0): :func:`plan_bounds` in C."""
_axis_limits = native.function("rp_axis_limits", None, native.F64, native.INT, native.INT, native.F64, native.F64,
                               native.F64, native.F64, native.F64, native.F64, native.INT, native.F64, native.F64,
                               native.DOUBLE, native.INT, native.I64, native.F64, native.F64, native.F64)
"""_axis_limits(values, k, n, prev, dt, dt_err, vmax, h, amax, has_acc, prev_v, prev_slack, prev_dt, has_pv,
flags, ratio_max, v_last, s_last): AxisLimitCheck.feed's arithmetic in one pass (native/verifycheck.c)."""


@dataclass
class Finding:
    """The first failing line of one check, how many blocks failed, and the worst case."""

    what: str  # "speed", "acceleration", "progress", "timing"
    count: int = 0
    first_line: int = 0
    first_text: str = ""
    worst: float = 0.0  # ratio to the limit (speed, acceleration) or amount (progress mm, timing mm)
    worst_line: int = 0

    @property
    def ok(self) -> bool:
        return self.count == 0

    def note(self, mask: np.ndarray, lines: np.ndarray, amount: np.ndarray, text: Callable[[int], str]) -> None:
        """Record the failing blocks ``mask`` (with their ``amount``); ``text(k)`` describes block k."""
        bad = np.flatnonzero(mask)
        if not len(bad):
            return
        if self.count == 0:
            self.first_line, self.first_text = int(lines[bad[0]]), text(int(bad[0]))
        self.count += len(bad)
        k = int(bad[np.argmax(amount[bad])])
        if amount[k] > self.worst:
            self.worst, self.worst_line = float(amount[k]), int(lines[k])

    def describe(self) -> str:
        return f"{self.what} FAIL: {self.count} blocks, first line {self.first_line}: {self.first_text}"


class AxisLimitCheck:
    """Axis speeds (and accelerations, where given) between consecutive blocks (module docstring).

    ``names`` the output axes, ``max_speed`` (n,) in output units per s, ``half_digit`` (n,) the
    rounding of a written value in output units, ``max_acc`` (n,) output units per s^2 or None.
    """

    def __init__(self, names: Sequence[str], units: Sequence[str], max_speed: np.ndarray,
                 half_digit: np.ndarray, max_acc: np.ndarray | None = None) -> None:
        self.names, self.units = list(names), list(units)
        self.vmax = np.ascontiguousarray(max_speed, dtype=float)
        self.h = np.ascontiguousarray(half_digit, dtype=float)
        self.amax = None if max_acc is None else np.ascontiguousarray(max_acc, dtype=float)
        self.speed = Finding("speed")
        self.acc = Finding("acceleration")
        self._prev: np.ndarray | None = None  # values of the block before the chunk
        self._prev_v: np.ndarray | None = None  # signed speed of the block before the chunk
        self._prev_dt = 0.0
        self._prev_slack: np.ndarray | None = None
        self.max_ratio = 0.0  # largest speed / limit seen

    def feed(self, values: np.ndarray, dt: np.ndarray, dt_err: np.ndarray, lines: np.ndarray) -> None:
        """Consecutive blocks: ``values`` (k, n), ``dt`` (k,) block times s (nan: no time, the
        start rapid), ``dt_err`` (k,) their rounding bound s, ``lines`` (k,)."""
        chunk = _after_first(self, values, dt, dt_err, lines)
        if chunk is None:
            return
        values, before, dt, dt_err, lines = chunk
        if self._compiled(values, dt, dt_err):
            return
        v, slack, timed = _speeds(values, before, dt, dt_err, self.vmax, self.h)  # signed mean speeds
        allowed = self.vmax[None] + slack
        over = timed[:, None] & (np.abs(v) > allowed)
        ratio = np.where(timed[:, None], np.abs(v) / self.vmax[None], 0.0)
        if ratio.size:
            self.max_ratio = max(self.max_ratio, float(ratio.max()))
        rows = over.any(axis=1)

        def speed_text(k: int) -> str:
            j = int(np.argmax(np.where(over[k], ratio[k], -1.0)))
            return (f"{self.names[j]} at {abs(v[k, j]):.6g} {self.units[j]}/s, limit "
                    f"{self.vmax[j]:g} {self.units[j]}/s ({100 * ratio[k, j]:.0f} %)")

        self.speed.note(rows, lines, ratio.max(axis=1) if ratio.size else np.zeros(0), speed_text)
        if self.amax is not None:
            self._acceleration(v, dt, slack, timed, lines)
        self._prev = values[-1]

    def _compiled(self, values: np.ndarray, dt: np.ndarray, dt_err: np.ndarray) -> bool:
        """The chunk through the compiled kernel (the same operations); True where nothing failed,
        else False and nothing changed: the numpy code then notes the failures with their texts."""
        k, n = values.shape
        if n > 64:
            return False
        flags, rmax = np.zeros(2, np.int64), np.array([self.max_ratio])
        v_last, s_last = np.empty(n), np.empty(n)
        has_acc, has_pv = self.amax is not None, self._prev_v is not None
        _axis_limits(np.ascontiguousarray(values), k, n, np.ascontiguousarray(self._prev, dtype=float),
                     np.ascontiguousarray(dt, dtype=float), np.ascontiguousarray(dt_err, dtype=float), self.vmax,
                     self.h, self.amax if has_acc else self.vmax, int(has_acc),
                     self._prev_v if has_pv else self.vmax, self._prev_slack if has_pv else self.vmax,
                     float(self._prev_dt), int(has_pv), flags, rmax, v_last, s_last)
        if flags.any():
            return False
        self.max_ratio = float(rmax[0])
        if has_acc:
            self._prev_v, self._prev_dt, self._prev_slack = v_last, float(dt[-1]), s_last
        self._prev = values[-1]
        return True

    def _acceleration(self, v: np.ndarray, dt: np.ndarray, slack: np.ndarray, timed: np.ndarray,
                      lines: np.ndarray) -> None:
        assert self.amax is not None
        if self._prev_v is not None:
            v = np.concatenate([self._prev_v[None], v])
            dt = np.concatenate([[self._prev_dt], dt])
            slack = np.concatenate([self._prev_slack[None], slack])  # type: ignore[index]
            timed = np.concatenate([[True], timed])
            lines = np.concatenate([[0], lines])
        self._prev_v, self._prev_dt, self._prev_slack = v[-1], float(dt[-1]), slack[-1]
        if len(v) < 2:
            return
        both = timed[1:] & timed[:-1]
        span = np.where(both, 0.5 * (dt[1:] + dt[:-1]), 1.0)[:, None]
        a = (v[1:] - v[:-1]) / span
        allowed = self.amax[None] + (slack[1:] + slack[:-1]) / span
        over = both[:, None] & (np.abs(a) > allowed)
        ratio = np.where(both[:, None], np.abs(a) / self.amax[None], 0.0)

        def acc_text(k: int) -> str:
            j = int(np.argmax(np.where(over[k], ratio[k], -1.0)))
            return (f"{self.names[j]} at {abs(a[k, j]):.6g} {self.units[j]}/s^2, limit "
                    f"{self.amax[j]:g} {self.units[j]}/s^2")

        self.acc.note(over.any(axis=1), lines[1:], ratio.max(axis=1), acc_text)


def _after_first(check: AxisLimitCheck | AxisJerkCheck, values: np.ndarray, dt: np.ndarray, dt_err: np.ndarray,
                 lines: np.ndarray) -> tuple[np.ndarray, ...] | None:
    """A chunk of consecutive blocks for a check that measures each block against the one before
    (``check._prev``, the last block of the previous chunk): the program's first block (the start
    rapid, no speed) only becomes ``_prev``. Returns ``values, before, dt, dt_err, lines`` of the
    blocks to measure (``before`` (k, n) the values of the block before each), or None."""
    values = np.asarray(values, dtype=float)
    if check._prev is None:
        if not len(values):
            return None
        check._prev = values[0]
        values, dt, dt_err, lines = values[1:], dt[1:], dt_err[1:], lines[1:]
    if not len(values):
        return None
    before = np.concatenate([check._prev[None], values[:-1]])
    return values, before, np.asarray(dt, dtype=float), np.asarray(dt_err, dtype=float), np.asarray(lines)


def _speeds(values: np.ndarray, before: np.ndarray, dt: np.ndarray, dt_err: np.ndarray, vmax: np.ndarray,
            h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per block the signed mean speed ``v`` (k, n), its allowance ``slack`` (k, n) for the written
    rounding (module docstring, axis speed) and whether it is timed (k,)."""
    timed = np.isfinite(dt) & (dt > 0)
    safe_dt = np.where(timed, dt, 1.0)[:, None]
    v = (values - before) / safe_dt
    slack = (vmax[None] * dt_err[:, None] + 2.0 * h[None]) / safe_dt
    return v, slack, timed


class AxisJerkCheck:
    """Axis jerks between consecutive block accelerations (module docstring), per axis: the worst
    ``|jerk| / max_jerk`` (``ratio``, (n,)) and the blocks over their allowance (``finding``).

    ``max_speed`` (n,) output units per s (for the F rounding's share of the speed allowance, as the
    speed check), ``half_digit`` (n,) the rounding of a written value, ``max_jerk`` (n,) output units
    per s^3."""

    def __init__(self, names: Sequence[str], units: Sequence[str], max_speed: np.ndarray, half_digit: np.ndarray,
                 max_jerk: np.ndarray) -> None:
        self.names, self.units = list(names), list(units)
        self.vmax = np.asarray(max_speed, dtype=float)
        self.h = np.asarray(half_digit, dtype=float)
        self.jmax = np.asarray(max_jerk, dtype=float)
        self.finding = Finding("jerk")
        self.ratio = np.zeros(len(self.names))
        self._prev: np.ndarray | None = None  # values of the block before the chunk
        # the last two blocks before the chunk: speed, slack (2, n), time, timed, line
        self._tail: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def feed(self, values: np.ndarray, dt: np.ndarray, dt_err: np.ndarray, lines: np.ndarray) -> None:
        """Consecutive blocks, as :meth:`AxisLimitCheck.feed`."""
        chunk = _after_first(self, values, dt, dt_err, lines)
        if chunk is None:
            return
        values, before, dt, dt_err, lines = chunk
        v, slack, timed = _speeds(values, before, dt, dt_err, self.vmax, self.h)
        dt = np.where(timed, dt, 0.0)
        if self._tail is not None:
            pv, ps, pdt, pt, pl = self._tail
            v, slack = np.concatenate([pv, v]), np.concatenate([ps, slack])
            dt, timed, lines = np.concatenate([pdt, dt]), np.concatenate([pt, timed]), np.concatenate([pl, lines])
        self._prev = values[-1]
        self._tail = (v[-2:], slack[-2:], dt[-2:], timed[-2:], lines[-2:])
        if len(v) < 3:
            return
        # accelerations between blocks i-1 and i (i >= 1), then jerks between accelerations i and i+1
        both = timed[1:] & timed[:-1]
        span = np.where(both, 0.5 * (dt[1:] + dt[:-1]), 1.0)
        a = (v[1:] - v[:-1]) / span[:, None]
        a_slack = (slack[1:] + slack[:-1]) / span[:, None]
        three = both[1:] & both[:-1]
        jspan = np.where(three, 0.5 * (span[1:] + span[:-1]), 1.0)[:, None]
        j = (a[1:] - a[:-1]) / jspan
        allowed = self.jmax[None] + (a_slack[1:] + a_slack[:-1]) / jspan
        over = three[:, None] & (np.abs(j) > allowed)
        ratio = np.where(three[:, None], np.abs(j) / self.jmax[None], 0.0)
        self.ratio = np.maximum(self.ratio, ratio.max(axis=0))

        def text(k: int) -> str:
            i = int(np.argmax(np.where(over[k], ratio[k], -1.0)))
            return (f"{self.names[i]} at {abs(j[k, i]):.6g} {self.units[i]}/s^3, limit "
                    f"{self.jmax[i]:g} {self.units[i]}/s^3")

        self.finding.note(over.any(axis=1), lines[2:], ratio.max(axis=1), text)

    def utilisation(self) -> dict[str, float]:
        """Per axis name the worst ``|jerk| / max_jerk`` seen."""
        return {name: float(r) for name, r in zip(self.names, self.ratio)}


class StopCheck:
    """Every axis at rest after the program's last block and where the program stands still
    (module docstring): its speed over the last block, and over the block before a block that
    holds every axis where it was (a dwell), at most ``max_acceleration * ipo_s`` plus its
    allowance. ``max_speed``, ``half_digit``, ``max_acc`` (n,) in output units (per s, -, per s^2)."""

    def __init__(self, names: Sequence[str], units: Sequence[str], max_speed: np.ndarray, half_digit: np.ndarray,
                 max_acc: np.ndarray, ipo_s: float) -> None:
        self.names, self.units = list(names), list(units)
        self.vmax = np.asarray(max_speed, dtype=float)
        self.h = np.asarray(half_digit, dtype=float)
        self.amax = np.asarray(max_acc, dtype=float)
        self.ipo_s = float(ipo_s)
        self.finding = Finding("stop")
        self._prev: np.ndarray | None = None  # values of the block before the chunk
        self._last: tuple[np.ndarray, np.ndarray, bool, int] | None = None  # speed, slack, timed, line
        self._standing = False  # whether the last block read held every axis
        self.end_ratio = 0.0  # largest last-block speed / (max_acceleration * ipo_s)
        self._fed = 0  # blocks fed so far
        self._halts: list[tuple[int, str, int]] = []  # (blocks before it, word, line) of stops not yet judged
        self.halts = 0  # program stops seen (halt)

    def halt(self, blocks_before: int, word: str, line: int) -> None:
        """A program stop ``word`` (``M0``...) at file ``line``, after the first ``blocks_before``
        blocks of the program (the blocks fed and to be fed count alike): the block before it
        (when already fed: judged now) and the block after it (when fed) must be at rest."""
        self.halts += 1
        if blocks_before == self._fed and self._last is not None:
            v, slack, timed, _ = self._last
            self._judge_halt(v[None], slack[None], np.array([timed]), np.array([line]), word, "arriving at")
        self._halts.append((blocks_before, word, line))

    def _judge_halt(self, v: np.ndarray, slack: np.ndarray, timed: np.ndarray, lines: np.ndarray, word: str,
                    how: str) -> None:
        """Blocks (rows) beside a program stop: each timed one's speeds within one IPO cycle of rest."""
        self._judge_rest(v, slack, timed, lines, how,
                         lambda k: f"the program stops at {word} (line {int(lines[k])})")

    def _judge_rest(self, v: np.ndarray, slack: np.ndarray, judged: np.ndarray, lines: np.ndarray, how: str,
                    where: Callable[[int], str]) -> None:
        """Rows ``judged`` of the block speeds ``v`` (each with its ``slack``) must be within one IPO
        cycle of rest (``max_acceleration * ipo_s`` per axis); an axis over it is noted at its line
        as ``where(row)`` with the axis ``how`` (arriving at, leaving at) its speed."""
        rest = self.amax * self.ipo_s
        over = judged[:, None] & (np.abs(v) > rest[None] + slack)
        if not over.any():
            return
        ratio = np.abs(v) / rest[None]
        worst = np.argmax(np.where(over, ratio, -1.0), axis=1)

        def text(k: int) -> str:
            i = int(worst[k])
            return (f"{where(k)} with {self.names[i]} {how} "
                    f"{abs(v[k, i]):.6g} {self.units[i]}/s, more than it can stop from in one IPO cycle "
                    f"({rest[i]:.6g} {self.units[i]}/s = max_acceleration {self.amax[i]:g} {self.units[i]}/s^2 "
                    f"x {self.ipo_s:g} s)")
        self.finding.note(over.any(axis=1), lines, ratio[np.arange(len(worst)), worst], text)

    def _halts_in(self, v: np.ndarray, slack: np.ndarray, timed: np.ndarray, lines: np.ndarray) -> None:
        """Judge the blocks of the chunk just fed (global rows ``self._fed`` on) beside a stop."""
        g0, n = self._fed, len(v)
        keep = []
        for pos, word, line in self._halts:
            before, after = pos - 1 - g0, pos - g0
            if 0 <= before < n:
                self._judge_halt(v[before:before + 1], slack[before:before + 1], timed[before:before + 1],
                                 np.array([line]), word, "arriving at")
            if 0 <= after < n:
                self._judge_halt(v[after:after + 1], slack[after:after + 1], timed[after:after + 1],
                                 np.array([line]), word, "leaving at")
            elif after >= n:
                keep.append((pos, word, line))
        self._halts = keep

    def feed(self, values: np.ndarray, dt: np.ndarray, dt_err: np.ndarray, lines: np.ndarray) -> None:
        """Consecutive blocks, as :meth:`AxisLimitCheck.feed`: the blocks a dwell follows judged
        here, the last one kept for :meth:`finish`."""
        values = np.asarray(values, dtype=float)
        if not len(values):
            return
        first = self._prev is None  # the first block (the start rapid): no speed
        before = np.vstack([values[:1] if first else self._prev[None], values[:-1]])
        v, slack, timed = _speeds(values, before, np.asarray(dt, dtype=float), np.asarray(dt_err, dtype=float),
                                  self.vmax, self.h)
        if first:
            timed[0] = False
        lines = np.asarray(lines)
        standing = timed & np.all(values == before, axis=1)
        # the block before each standing one: the axes must arrive at rest there
        if self._last is not None:
            pv = np.vstack([self._last[0][None], v[:-1]])
            ps = np.vstack([self._last[1][None], slack[:-1]])
            pt = np.concatenate([[self._last[2]], timed[:-1]])
            pstand = np.concatenate([[self._standing], standing[:-1]])
        else:
            pv, ps, pt, pstand = np.vstack([v[:1], v[:-1]]), np.vstack([slack[:1], slack[:-1]]), \
                np.concatenate([[False], timed[:-1]]), np.concatenate([[False], standing[:-1]])
        self._judge_rest(pv, ps, standing & pt & ~pstand, lines, "arriving at",
                         lambda k: "the program stands still over this block (a dwell)")
        if self._halts:
            self._halts_in(v, slack, timed, lines)
        self._fed += len(values)
        self._last = (v[-1], slack[-1], bool(timed[-1]), int(lines[-1]))
        self._standing = bool(standing[-1])
        self._prev = values[-1]

    def finish(self) -> None:
        """Judge the last block read."""
        if self._last is None or not self._last[2]:
            return
        v, slack, _, line = self._last
        rest = self.amax * self.ipo_s
        ratio = np.abs(v) / rest
        self.end_ratio = float(ratio.max())
        over = np.abs(v) > rest + slack
        if not over.any():
            return
        i = int(np.argmax(np.where(over, ratio, -1.0)))
        self.finding.note(np.array([True]), np.array([line]), np.array([ratio[i]]),
                          lambda k: (f"the program ends with {self.names[i]} moving at {abs(v[i]):.6g} "
                                     f"{self.units[i]}/s over its last block, more than it can stop from in one "
                                     f"IPO cycle ({rest[i]:.6g} {self.units[i]}/s = max_acceleration "
                                     f"{self.amax[i]:g} {self.units[i]}/s^2 x {self.ipo_s:g} s)"))


class AxisRangeCheck:
    """Axis positions within their ranges (module docstring). ``lower``, ``upper`` (n,) the
    ranges in output units (mm, deg), ``half_digit`` (n,) the rounding of a written value."""

    def __init__(self, names: Sequence[str], units: Sequence[str], lower: np.ndarray, upper: np.ndarray,
                 half_digit: np.ndarray) -> None:
        self.names, self.units = list(names), list(units)
        self.lower, self.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self._lo = np.ascontiguousarray(self.lower - half_digit)
        self._hi = np.ascontiguousarray(self.upper + half_digit)
        self.finding = Finding("range")

    def feed(self, values: np.ndarray, lines: np.ndarray) -> None:
        """Blocks: ``values`` (k, n) in output units, their ``lines`` (k,)."""
        values = np.ascontiguousarray(values, dtype=float)
        k, n = values.shape
        if not k or _first_beyond(values, k, n, self._lo, self._hi) < 0:  # one C pass: all within
            return
        beyond = np.maximum(self.lower[None] - values, values - self.upper[None])  # > 0: past an end
        out = (values < self._lo[None]) | (values > self._hi[None])

        def text(k: int) -> str:
            j = int(np.argmax(np.where(out[k], beyond[k], -np.inf)))
            return (f"{self.names[j]} at {values[k, j]:.10g} {self.units[j]}, beyond its range "
                    f"[{self.lower[j]:g}, {self.upper[j]:g}] {self.units[j]}")

        self.finding.note(out.any(axis=1), lines, np.where(out, beyond, 0.0).max(axis=1), text)


class ProgressCheck:
    """Blocks move forward along the programmed path (module docstring): :meth:`feed_rows` where
    the tracker located the blocks (one C pass, ``redundpost/native/progress.c``), or :meth:`feed`
    of a whole :class:`Location` (the numpy formulation, which the tests hold the C to)."""

    def __init__(self, tol_m: float, tol_rad: float) -> None:
        self.tol_m, self.tol_rad = tol_m, tol_rad
        self.finding = Finding("progress")
        self._prev: tuple[float, int, float, bool] | None = None  # s, segment, rotation, repeats
        self._state = np.zeros(3)  # feed_rows' [has_prev, s, rotation] and segment
        self._seg = np.zeros(1, np.int64)

    def feed_rows(self, located: Located, lines: np.ndarray) -> None:
        """Consecutive blocks as :meth:`PathTracker.locate_rows` located them, their ``lines``
        (the same findings as :meth:`feed` of ``located.location()``; do not mix the two)."""
        k = len(lines)
        if not k:
            return
        a = located.segs.a
        back, back_rot, bad = np.empty(k), np.empty(k), np.empty(k, np.uint8)
        _progress(located.segs.G, a["s0"], a["length"], a["p1"], a["point"].view(np.uint8), a["arc"].view(np.uint8),
                  located.j, located.u, located.p, k, located.base, self.tol_m, self.tol_rad, self._state,
                  self._seg, back, back_rot, bad)
        self.finding.note(bad.view(bool), lines, np.maximum(back, 0.0) * 1000.0,
                          lambda i: self._text(float(back[i]), float(back_rot[i])))

    def _text(self, back: float, back_rot: float) -> str:
        if back > self.tol_m:
            return f"moves {1000 * back:.4g} mm backwards along the programmed path"
        return f"turns {np.degrees(back_rot):.4g} deg backwards on a rotation-only block"

    def feed(self, loc: Location, lines: np.ndarray) -> None:
        """``loc`` of consecutive blocks (:meth:`PathTracker.locate_on_lines`), their ``lines``."""
        n = len(lines)
        if not n:
            return
        s = loc.s_m.copy()
        # a pose at both end points of its segment (a closed arc's start = end) is at the end once
        # the block before is past the segment's middle (it has gone round), else at the start:
        # block by block, as each decision moves the s the next one is compared with; a pose at
        # the end point only, read before the middle, is at the end
        near_end = (loc.to_end_m <= self.tol_m) & ~loc.point
        closed = near_end & (loc.to_start_m <= self.tol_m)
        s0 = loc.s_m - loc.u * loc.length_m
        s = np.where(near_end & ~closed & (loc.u < 0.5), s0 + loc.length_m, s)
        for i in np.flatnonzero(closed):
            before = s[i - 1] if i else (self._prev[0] if self._prev is not None else None)
            gone_round = before is not None and before > s0[i] + 0.5 * loc.length_m[i]
            s[i] = s0[i] + loc.length_m[i] if gone_round else s0[i]
        rot = loc.u * loc.theta_rad
        seg, rep = loc.segment, loc.repeats
        if self._prev is not None:
            s = np.concatenate([[self._prev[0]], s])
            seg = np.concatenate([[self._prev[1]], seg])
            rot = np.concatenate([[self._prev[2]], rot])
            rep = np.concatenate([[self._prev[3]], rep])
            point = np.concatenate([[False], loc.point])
            lines_all = np.concatenate([[0], lines])
        else:
            point = loc.point
            lines_all = lines
        self._prev = (float(s[-1]), int(seg[-1]), float(rot[-1]), bool(rep[-1]))
        if len(s) < 2:
            return
        back = s[:-1] - s[1:]
        same = seg[1:] == seg[:-1]
        skip = same & rep[1:]
        back_rot = np.where(same & point[1:], rot[:-1] - rot[1:], 0.0)
        bad = ~skip & ((back > self.tol_m) | (back_rot > self.tol_rad))
        amount = np.maximum(back, 0.0) * 1000.0
        self.finding.note(bad, lines_all[1:], amount, lambda k: self._text(float(back[k]), float(back_rot[k])))


def plan_bounds(t: np.ndarray, T: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per block time ``T`` (k,) s with allowance ``tau`` (k,) s on the sorted plan times ``t``
    (nt >= 1,) s: the nearest sample ``near`` (the earlier on a tie) and the samples ``[i0, i1)``
    within ``T -+ tau``, kept within ``_WINDOW // 2`` of ``near`` and including it. One C pass
    (rp_plan_bounds; tests/oracles/verify.py has the same in numpy, which the tests compare)."""
    k = len(T)
    near, i0, i1 = np.empty(k, np.int64), np.empty(k, np.int64), np.empty(k, np.int64)
    _plan_bounds(np.ascontiguousarray(t, dtype=float), len(t), np.ascontiguousarray(T, dtype=float),
                 np.ascontiguousarray(tau, dtype=float), k, _WINDOW // 2, near, i0, i1)
    return near, i0, i1


PLAN_SPAN_CYCLES = 8192  # IPO cycles of written time per group of blocks the plan is compared with
PLAN_DROP = 4096  # plan samples behind the window dropped once at least this many


class PlanTiming:
    """Each block at its written time against the planned pose at that time (module docstring)."""

    def __init__(self, plan: Iterator, ipo_s: float, tol_m: float, tol_rad: float,
                 axis_only: bool = False) -> None:
        self._plan = plan  # iterator of SampleChunk (t, p, R)
        self.axis_only = axis_only  # free spin: the orientation is the tool axis only
        self.ipo_s = ipo_s
        self.tol_m, self.tol_rad = tol_m, tol_rad
        self.finding = Finding("timing")
        self._t = np.zeros(0)
        self._p = np.zeros((0, 3))
        self._R = np.zeros((0, 3, 3))
        self._done = False
        self.planned_end = 0.0  # last plan sample time seen, s
        self._first: float | None = None

    def _load_until(self, t_max: float) -> None:
        """Plan chunks until one reaches ``t_max`` (s), appended to the window in one copy."""
        ts, ps, Rs = [self._t], [self._p], [self._R]
        last = self._t[-1] if len(self._t) else None
        while not self._done and (last is None or last < t_max):
            chunk = next(self._plan, None)
            if chunk is None:
                self._done = True
                break
            if not len(chunk.t):
                continue
            if self._first is None:
                self._first = float(chunk.t[0])
            ts.append(chunk.t - self._first)
            ps.append(chunk.p)
            Rs.append(chunk.R)
            last = ts[-1][-1]
        if len(ts) > 1:
            self._t = np.concatenate(ts)
            self._p = np.ascontiguousarray(np.concatenate(ps), dtype=float)
            self._R = np.ascontiguousarray(np.concatenate(Rs), dtype=float)
            self.planned_end = float(self._t[-1])

    def feed(self, T: np.ndarray, tau: np.ndarray, p: np.ndarray, R: np.ndarray, lines: np.ndarray) -> None:
        """Blocks at written times ``T`` (k,) s with time allowance ``tau`` (k,) s, FK poses
        ``p`` (k, 3) m, ``R`` (k, 3, 3), file ``lines``. Taken in groups of blocks that span at most
        ``PLAN_SPAN_CYCLES`` IPO cycles (at least one block each), the plan window dropped behind
        each: the plan samples held stay bounded however many samples a block spans (decimated
        output: one block per tens of samples)."""
        span = PLAN_SPAN_CYCLES * self.ipo_s
        g0 = 0
        while g0 < len(T):
            g1 = max(g0 + 1, int(np.searchsorted(T, T[g0] + span, "right")))
            self._feed(T[g0:g1], tau[g0:g1], p[g0:g1], R[g0:g1], lines[g0:g1])
            g0 = g1

    def _feed(self, T: np.ndarray, tau: np.ndarray, p: np.ndarray, R: np.ndarray, lines: np.ndarray) -> None:
        if not len(T):
            return
        self._load_until(float(T[-1] + tau[-1]))
        if not len(self._t):
            self.finding.note(np.ones(len(T), bool), lines, np.full(len(T), np.inf),
                              lambda k: "the plan has no samples")
            return
        t = self._t
        near, i0, i1 = plan_bounds(t, T, tau)
        ok8, best = np.empty(len(T), np.uint8), np.empty(len(T))
        _plan_window(self._p, self._R, np.ascontiguousarray(p, dtype=float), np.ascontiguousarray(R, dtype=float),
                     len(T), np.ascontiguousarray(i0, dtype=np.int64), np.ascontiguousarray(i1, dtype=np.int64),
                     self.tol_m, self.tol_rad, int(self.axis_only), ok8, best)
        ok = ok8.astype(bool)

        def text(k: int) -> str:
            diff = self._p[near[k]] - p[k]
            dnear = np.sqrt(np.sum(diff * diff))  # as norm(..., axis=1) of the row
            return (f"at t = {T[k]:.6g} s the axes put the tool {1000 * best[k]:.4g} mm from the planned "
                    f"pose (nearest within +-{tau[k]:.3g} s; the plan is at t = {t[near[k]]:.6g} s there, "
                    f"{1000 * dnear:.4g} mm away)")

        self.finding.note(~ok, lines, best * 1000.0, text)
        keep = max(0, int(i0.min()) - 1)
        if keep > PLAN_DROP:
            self._t, self._p, self._R = self._t[keep:], self._p[keep:].copy(), self._R[keep:].copy()

    def finish(self) -> None:
        """Read the rest of the plan (its end time is the planned duration)."""
        self._load_until(np.inf)


@dataclass(frozen=True)
class SpeedTable:
    """Per source line its programmed tool speed (m/s): ``lines`` (n,) increasing, ``speeds`` (n,),
    16 bytes a line (a dict of floats held about 100)."""

    lines: np.ndarray
    speeds: np.ndarray

    @classmethod
    def of(cls, bound: dict[int, float]) -> "SpeedTable":
        lines = np.array(sorted(bound), dtype=np.int64)
        return cls(lines, np.array([bound[int(k)] for k in lines.tolist()], dtype=float))

    @classmethod
    def collected(cls, lines: np.ndarray, speeds: np.ndarray) -> "SpeedTable":
        """From (line, speed) pairs in any order: per line the largest of its speeds."""
        lines, speeds = np.asarray(lines, dtype=np.int64), np.asarray(speeds, dtype=float)
        if len(lines) and np.any(np.diff(lines) <= 0):  # lines met out of order or more than once
            order = np.argsort(lines, kind="stable")
            lines, speeds = lines[order], speeds[order]
            first = np.flatnonzero(np.concatenate([[True], np.diff(lines) > 0]))
            lines, speeds = lines[first], np.maximum.reduceat(speeds, first)
        return cls(lines, speeds)

    def __getitem__(self, line: int) -> float:
        i = int(np.searchsorted(self.lines, line))
        if i >= len(self.lines) or self.lines[i] != line:
            raise KeyError(line)
        return float(self.speeds[i])


class ToolSpeedCheck:
    """Tool speed (the optimal time law's timing check): the tool tip's mean speed over every timed
    block, ``|p_k - p_k-1| / dt_k`` with ``p`` the FK of the written blocks (m, program frame), at
    most the programmed speed of the source lines the move lies on (``bound``: source line -> m/s,
    the largest over the lines from the block end reached before block k-1 to the end block k moves
    towards; a line without one, a joint move, bounds nothing). The chord is at most the path's
    length between the two blocks, so a program at its programmed feed reads at or below it.
    Allowance for the written rounding: the written joint values move the tool tip by at most
    ``eps_m`` (m) each (:func:`redundpost.quality.verify.tcp_rounding_m`), the block time by at most
    ``dt_err``, so a block at the feed reads as at most ``(F (dt + dt_err) + 2 eps) / dt``; beyond it
    the block is faster than programmed and fails, naming its line."""

    def __init__(self, bound: "SpeedTable | dict[int, float]", eps_m: float) -> None:
        table = bound if isinstance(bound, SpeedTable) else SpeedTable.of(bound)
        self.lines, self.F = table.lines, table.speeds
        self.eps = float(eps_m)
        self.finding = Finding("tool speed")
        self.max_ratio = 0.0  # largest block mean speed / its programmed speed
        self._prev: tuple[np.ndarray, int] | None = None  # the block before the chunk: position, lo line

    def _bounds(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The largest programmed speed over the source lines [a_k, b_k] (inf: a line without one)."""
        i0 = np.searchsorted(self.lines, a, side="left")
        i1 = np.searchsorted(self.lines, b, side="right")
        out = np.full(len(a), math.inf)
        pairs, inverse = np.unique(np.stack([i0, i1], axis=1), axis=0, return_inverse=True)
        values = np.array([self.F[x:y].max() if y > x else math.inf for x, y in pairs.tolist()])
        if len(pairs):
            out = values[np.asarray(inverse).reshape(-1)]
        return out

    def feed(self, p: np.ndarray, dt: np.ndarray, dt_err: np.ndarray, lines: np.ndarray, lo: np.ndarray,
             hi: np.ndarray) -> None:
        """Consecutive written blocks: ``p`` (k, 3) their tool positions (m), ``dt`` (k,) block
        times s (NaN: untimed), ``dt_err`` (k,) their rounding bounds s, ``lines`` (k,) their file
        lines, ``lo`` / ``hi`` (k,) the source lines of the block ends each lies between."""
        p = np.asarray(p, dtype=float)
        dt, dt_err = np.asarray(dt, dtype=float), np.asarray(dt_err, dtype=float)
        lines, lo, hi = np.asarray(lines), np.asarray(lo, np.int64), np.asarray(hi, np.int64)
        if self._prev is None:
            if not len(p):
                return
            self._prev = (p[0], int(lo[0]))
            p, dt, dt_err, lines, lo, hi = p[1:], dt[1:], dt_err[1:], lines[1:], lo[1:], hi[1:]
        if not len(p):
            return
        before = np.concatenate([self._prev[0][None], p[:-1]])
        lo_before = np.concatenate([[self._prev[1]], lo[:-1]])
        self._prev = (p[-1], int(lo[-1]))
        chord = np.linalg.norm(p - before, axis=1)
        F = self._bounds(np.minimum(lo_before, hi), np.maximum(lo_before, hi))
        timed = np.isfinite(dt) & (dt > 0) & np.isfinite(F)
        safe_dt = np.where(timed, dt, 1.0)
        speed = chord / safe_dt
        allowed = np.where(timed, F * (dt + np.where(timed, dt_err, 0.0)) + 2.0 * self.eps, math.inf)
        over = timed & (chord > allowed)
        ratio = np.where(timed & (F > 0), speed / np.where(F > 0, F, 1.0), np.where(over, math.inf, 0.0))
        if ratio.size:
            self.max_ratio = max(self.max_ratio, float(ratio.max()))

        def text(k: int) -> str:
            return (f"the tool at {speed[k] * 60000.0:.6g} mm/min over the block, programmed "
                    f"F{F[k] * 60000.0:.6g} on source line{'s' if lo_before[k] != hi[k] else ''} "
                    f"{min(lo_before[k], hi[k])}{'' if lo_before[k] == hi[k] else f'-{max(lo_before[k], hi[k])}'} "
                    f"(faster than programmed)")

        self.finding.note(over, lines, ratio, text)
