"""Feed held back where an axis cannot follow: the time law within every axis' limits (SI inside).

The programmed feed F fixes the path speed; the joints then move at ``q' = dq/ds * s'`` and
``q'' = dq/ds * s'' + d2q/ds2 * s'^2``. Where that exceeds an axis' ``max_speed`` or
``max_acceleration`` (machine TOML ``[[axes]]``), the feed is reduced along that stretch and the
path is still followed exactly (the geometry is untouched; only the time law changes).

Method (an equivalent of a time-optimal parameterisation such as TOPP-RA, chosen because it keeps
the block-wise trapezoid time law, its look-ahead and its streaming, and needs no new
dependency): a block's trapezoid scaled in time by ``lambda`` <= 1 (cruise speed and junction
speeds times lambda, path acceleration times lambda^2) scales every joint speed by lambda and every
joint acceleration by lambda^2 (the joint path q(s) is the same). So a run is solved, each sample's
utilisation measured by finite differences of the solved joint values (speed ``|dq| / dt``,
acceleration the change of that speed over the mean of the two steps, both over the axis' limit),
and every block whose worst utilisation ``r = max(r_speed, sqrt(r_acc))`` exceeds 1 gets
``lambda = margin / r`` (margin 0.97): its speed cap becomes lambda times its peak planned path
speed, its acceleration cap lambda^2 times its peak planned path acceleration, each rounded down
onto a grid 0.2 % fine (:func:`snap_down`: the same caps on every machine) (the caps of
:class:`redundpost.path.timelaw.TimeLaw`). The look-ahead then slows the neighbours down into the
capped block; where that in turn overloads an axis the next run caps them too. Runs repeat until no
sample is above a limit (``MAX_RUNS`` at most). Not time-optimal within a block: the whole block
runs at the speed its worst sample allows. The null-space motion (not driven by the feed) is not
scaled and counts as it is (it keeps within its ``nullspace_share`` of each limit by itself:
:mod:`redundpost.solver.clik`).

Junctions. Where a junction carries speed (a smooth corner below ``corner_angle``), dq/ds jumps
with the tangent and the orientation rate, so the joint velocity jumps by ``v_J (q_s+ - q_s-)``
between the last step of one block and the first of the next: the finite difference of that
window (the one centred on the block-end sample) is measured apart, as the line's ``junction``
utilisation ``r_J``, and it falls with the junction speed ``v_J``, not with its square. The line
gets a junction speed cap ``margin / r_J^2`` times the planned ``v_J`` (the square because the
window also holds the smooth acceleration of both sides, which a slower junction does not
lower), the look-ahead slows down into it, and where a capped run did not relieve it by 10 % the
junction becomes a stop (no jump at all). The planned path acceleration is the change of the
planned speed over the step between two samples (over the mean of two steps it overestimated the
short steps next to a block end).

A line whose utilisation a capped run did not lower by 10 % is not driven by the feed (the end
of a joint move; the null-space motion acts per unit of path length, so it is feed-driven like
the rest): it gets its programmed feed back and is listed in ``not_feed_driven``. Judged per kind
(:func:`unrelieved`): inside the blocks against inside, the junction against the junction, so a
line whose junction cap worked but whose blocks are now over their acceleration (the tool slowing
down into the slower junction and speeding up again, times the rail's large dq/ds on a free-spin
ring) gets an acceleration cap, not its feed back (speed there still stops the run as before; acceleration fails the
conversion's verdict, :mod:`redundpost.quality.verdict`: no feed the plan could choose keeps it).

Lines of joint moves (timed by the joint limits already) and samples with dt < ``MIN_DT_S`` for
the acceleration (a block end snapped next to a grid time: the finite difference over a
microsecond step is the sampling's, not the robot's) are left out.
"""

from __future__ import annotations

import bisect
import math
import tempfile
from dataclasses import dataclass, field
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from redundpost import native

MAX_RUNS = 8
MARGIN = 0.97
MIN_DT_S = 1e-4
TOLERANCE = 1e-6  # relative: a plan exactly at a limit (the path acceleration equal to the rail's)
# measures 1 + 1e-10 by finite differences, which is rounding, not a violation


@dataclass
class _Line:
    speed: float = 0.0  # worst speed utilisation (|q'| / max_speed) over the line's samples
    speed_axis: int = 0
    acc: float = 0.0  # worst acceleration utilisation
    acc_axis: int = 0
    sdot: float = 0.0  # peak planned path speed (m/s, or rad/s for a rotation-only block)
    sddot: float = 0.0  # peak planned path acceleration (m/s^2 or rad/s^2)
    rotation: bool = False  # a rotation-only block: sdot in rad/s
    junction: float = 0.0  # worst acceleration utilisation at the junction into the line (speed carried)
    junction_axis: int = 0
    vj: float = 0.0  # planned path speed at that junction (m/s)

    @property
    def ratio(self) -> float:
        return max(self.speed, math.sqrt(self.acc), self.junction)


_utilisation = native.function(
    "rp_axis_utilisation", native.INT, native.F64, native.INT, native.INT, native.F64, native.F64, native.F64,
    native.U8, native.U8, native.I64, native.F64, native.F64, native.F64, native.F64, native.I64, native.I64,
    native.F64, native.U8, native.F64)
"""The per-sample utilisation and its maxima per run of one source line (redundpost/native/feedlimit.c)."""


class _Records(Mapping):
    """The per-line records of one measuring run as rows of a packed record type (line ->
    :class:`_Line`, program order), 60 bytes a line, where a ``_Line`` object with its floats took
    about 500. Memory stays flat in program length: the rows are held in blocks of
    :data:`BLOCK_ROWS`, and a full block goes to an unnamed temporary file (the operating system's
    page cache, not the process' memory), read back a block at a time by the feed plan's later
    passes (:meth:`blocks`) and a record at a time where a line is looked up. Reading a line
    builds its ``_Line`` (Python float, int and bool fields, as the records had); records are
    read-only. Rows are found by binary search while the lines arrive in increasing order (every
    program that reads top to bottom), by a dict built once they do not."""

    _FLOATS = ("speed", "acc", "sdot", "sddot", "junction", "vj")
    _AXES = ("speed_axis", "acc_axis", "junction_axis")
    DTYPE = np.dtype([("key", "<i8"), ("f", "<f8", (6,)), ("axis", "i1", (3,)), ("rotation", "?")])
    BLOCK_ROWS = 1 << 16  # rows held in memory before a block goes to the file (3.75 MiB)

    def __init__(self) -> None:
        self.n = 0  # rows in all
        self.spilled = 0  # rows in the file (whole blocks, before the ones in memory)
        self._tail = np.empty(0, self.DTYPE)  # the rows after the file's, grown by doubling
        self._file: Any = None
        self._last_keys: list[int] = []  # each block in the file: its last line (binary search)
        self.index: dict[int, int] | None = None  # line -> row, once the lines are not increasing

    # --- storage ------------------------------------------------------------------------------
    def _grow(self, need: int) -> None:
        """Room for ``need`` rows in memory (the rows after the file's, not all rows)."""
        cap = len(self._tail)
        if need <= cap:
            return
        new = np.empty(max(need, 2 * cap, 1024), self.DTYPE)
        new[:self.n - self.spilled] = self._tail[:self.n - self.spilled]
        self._tail = new

    def _spill(self) -> None:
        """Whole blocks of the rows in memory to the file."""
        held = self.n - self.spilled
        if held < self.BLOCK_ROWS:
            return
        if self._file is None:
            self._file = tempfile.TemporaryFile()
        whole = held - held % self.BLOCK_ROWS
        self._file.seek(self.spilled * self.DTYPE.itemsize)
        self._file.write(self._tail[:whole].tobytes())
        self._last_keys += self._tail[self.BLOCK_ROWS - 1:whole:self.BLOCK_ROWS]["key"].tolist()
        rest = self._tail[whole:held].copy()
        self._tail = np.empty(max(len(rest), 1024), self.DTYPE)
        self._tail[:len(rest)] = rest
        self.spilled += whole

    def _read(self, start: int, count: int) -> np.ndarray:
        """Rows ``start`` .. ``start + count`` of the file."""
        self._file.seek(start * self.DTYPE.itemsize)
        return np.frombuffer(self._file.read(count * self.DTYPE.itemsize), self.DTYPE).copy()

    def _at(self, i: int) -> np.void:
        return self._tail[i - self.spilled] if i >= self.spilled else self._read(i, 1)[0]

    def blocks(self) -> Iterator[tuple[int, np.ndarray]]:
        """(first row, rows) of every block in order: those of the file read one at a time."""
        for start in range(0, self.spilled, self.BLOCK_ROWS):
            yield start, self._read(start, self.BLOCK_ROWS)
        if self.n > self.spilled:
            yield self.spilled, self._tail[:self.n - self.spilled]

    # --- lookups ------------------------------------------------------------------------------
    def row(self, line: int) -> int:
        """The row of ``line``, -1 if it has none."""
        if self.index is not None:
            return self.index.get(line, -1)
        if self.n > self.spilled and line >= int(self._tail[0]["key"]):
            base, keys = self.spilled, self._tail[:self.n - self.spilled]["key"]
        else:
            b = bisect.bisect_left(self._last_keys, line)
            if b >= len(self._last_keys):
                return -1
            base = b * self.BLOCK_ROWS
            keys = self._read(base, self.BLOCK_ROWS)["key"]
        k = int(np.searchsorted(keys, line))
        return base + k if k < len(keys) and keys[k] == line else -1

    def last(self) -> int:
        return int(self._at(self.n - 1)["key"]) if self.n else -(1 << 62)

    def neighbours(self, line: int) -> list[int]:
        """The lines recorded just before and just after ``line`` (program order), where there are."""
        r = self.row(line)
        return [] if r < 0 else [int(self._at(i)["key"]) for i in (r - 1, r + 1) if 0 <= i < self.n]

    def append(self, lines: np.ndarray, f: np.ndarray, axis: np.ndarray, rotation: np.ndarray) -> None:
        """New rows for ``lines`` (none of which has a row)."""
        k = len(lines)
        if not k:
            return
        if self.index is None and (lines[0] <= self.last() or np.any(np.diff(lines) <= 0)):
            self.index = {int(x): i for i, x in enumerate(self)}
        self._grow(self.n - self.spilled + k)  # the rows held, not all rows: the file has the others
        sl = slice(self.n - self.spilled, self.n - self.spilled + k)
        tail = self._tail
        tail["key"][sl], tail["f"][sl], tail["axis"][sl], tail["rotation"][sl] = lines, f, axis, rotation
        if self.index is not None:
            self.index.update((int(x), self.n + i) for i, x in enumerate(lines.tolist()))
        self.n += k
        self._spill()

    def record(self, i: int) -> _Line:
        rec = self._at(i)
        speed, acc, sdot, sddot, junction, vj = rec["f"].tolist()
        sa, aa, ja = rec["axis"].tolist()
        return _Line(speed, sa, acc, aa, sdot, sddot, bool(rec["rotation"]), junction, ja, vj)

    def store(self, i: int, rec: _Line) -> None:
        if i >= self.spilled:
            rows, k = self._tail, i - self.spilled
        else:  # a line met again (a chunk's first run continues the line before it) in the file
            rows, k = self._read(i, 1), 0
        rows["f"][k] = (rec.speed, rec.acc, rec.sdot, rec.sddot, rec.junction, rec.vj)
        rows["axis"][k] = (rec.speed_axis, rec.acc_axis, rec.junction_axis)
        rows["rotation"][k] = rec.rotation
        if i < self.spilled:
            self._file.seek(i * self.DTYPE.itemsize)
            self._file.write(rows.tobytes())

    @staticmethod
    def ratio(rows: np.ndarray) -> np.ndarray:
        """Every row's :attr:`_Line.ratio` (the same comparisons in the same order as ``max``)."""
        f = rows["f"]
        r = f[:, 0].copy()
        for x in (np.sqrt(f[:, 1]), f[:, 4]):
            r = np.where(x > r, x, r)
        return r

    def __getitem__(self, line: int) -> _Line:
        i = self.row(line)
        if i < 0:
            raise KeyError(line)
        return self.record(i)

    def __contains__(self, line: object) -> bool:
        return isinstance(line, (int, np.integer)) and self.row(int(line)) >= 0

    def __iter__(self) -> Iterator[int]:
        for _, rows in self.blocks():
            yield from rows["key"].tolist()

    def __len__(self) -> int:
        return self.n


class AxisUtilisation:
    """Streams SolutionChunks; per source line the worst speed and acceleration utilisation.

    Per sample (one compiled pass, :data:`_utilisation`): the joint velocity ``V = (q_i - q_{i-1})
    / dt_i`` (0 where dt_i = 0), the speed utilisation ``|V| / max_speed``, the acceleration
    ``(V_i - V_{i-1}) / (0.5 (dt_i + dt_{i-1}))`` over ``max_acceleration`` (where both steps are at
    least ``MIN_DT_S``, or in the junction window: the sample after a block end that carries
    speed, kept apart), and the planned path acceleration ``|s'_i - s'_{i-1}| / dt_i``; then per run
    of samples of one source line the maxima (and their axes), merged here into the line's record
    (:class:`_Records`: columns, a chunk's new lines appended at once)."""

    def __init__(self, machine) -> None:  # machine: Machine
        self.m = machine
        self.idx = machine.output_index
        self.vmax = np.array([a.max_speed for a in machine.axes])
        self.amax = np.array([a.max_acc for a in machine.axes])
        self.lines = _Records()  # line -> _Line, program order
        self.skip: set[int] = set()  # joint-move lines
        na = len(self.idx)
        if na > 64:
            raise ValueError(f"machine {machine.name}: {na} axes; the utilisation kernel takes at most 64")
        # the sample before the chunk (feedlimit.c): [had one, t, dt, path speed, a block end that
        # carries speed, planned speed v, joint values (na), joint velocity (na)]; work: scratch
        self._state = np.zeros(6 + 2 * na)
        self._work = np.empty(4 * na)
        self.hot = False  # some run of samples had a maximum above a limit (see over())
        self.t_end = 0.0
        self.speed_max = 0.0
        self.acc_max = 0.0

    def add(self, sol) -> None:  # sol: SolutionChunk
        ch = sol.samples
        n = len(ch.t)
        if not n:
            return
        Q = np.ascontiguousarray(sol.q[:, self.idx], dtype=float)
        na = Q.shape[1]
        cart = np.ones(n, bool) if ch.q is None else ~np.isfinite(ch.q[:, 0])  # not a joint move's
        start, args, vals = np.empty(n, np.int64), np.empty((n, 3), np.int64), np.empty((n, 6))
        rotating, chunk = np.empty(n, np.uint8), np.empty(3)
        runs = _utilisation(Q, n, na, np.ascontiguousarray(ch.t, dtype=float), np.ascontiguousarray(ch.v, dtype=float),
                            np.ascontiguousarray(np.broadcast_to(ch.omega, (n,)), dtype=float),
                            np.ascontiguousarray(ch.block_end, dtype=bool).view(np.uint8), cart.view(np.uint8),
                            np.ascontiguousarray(ch.line, dtype=np.int64), self.vmax, self.amax, self._state,
                            self._work, start, args, vals, rotating, chunk)
        self.speed_max = max(self.speed_max, float(chunk[0]))
        self.acc_max = max(self.acc_max, float(chunk[1]), float(chunk[2]))
        if ch.q is not None:
            self.skip.update(int(x) for x in np.unique(ch.line[np.isfinite(ch.q[:, 0])]))
        start, args, vals, rotating = start[:runs], args[:runs], vals[:runs], rotating[:runs].astype(bool)
        v_max, a_max, j_max, v_junction, sd_max, sdd_max = vals.T
        v_arg, a_arg, j_arg = args.T
        if not self.hot:  # a record above a limit takes its value from some run's maximum above it
            lim = 1.0 + TOLERANCE
            self.hot = bool(np.any((v_max > lim) | (np.sqrt(a_max) > lim) | (j_max > lim)))
        # a line met for the first time (nearly every one: a block's samples are consecutive) gets
        # its record at once, with the values the updates below give an empty record (a NaN
        # maximum leaves a field at 0, as the comparisons do)
        v_on, a_on, j_on = v_max > 0, a_max > 0, j_max > 0
        records = self.lines
        lines = ch.line[start].astype(np.int64)
        fresh_f = np.column_stack([np.where(v_on, v_max, 0.0), np.where(a_on, a_max, 0.0),
                                   np.where(sd_max > 0, sd_max, 0.0), np.where(sdd_max > 0, sdd_max, 0.0),
                                   np.where(j_on, j_max, 0.0), np.where(j_on, v_junction, 0.0)])
        fresh_axis = np.column_stack([np.where(v_on, v_arg, 0), np.where(a_on, a_arg, 0), np.where(j_on, j_arg, 0)])
        # the usual chunk: its runs' lines increase, the first one perhaps continued from the chunk
        # before; then only that one is merged and the rest appended at once
        first = 0
        if records.index is None and (runs == 1 or bool(np.all(np.diff(lines) > 0))):
            if int(lines[0]) == records.last():
                self._merge(records.n - 1, v_max[0], a_max[0], j_max[0], v_arg[0], a_arg[0], j_arg[0], sd_max[0],
                            sdd_max[0], v_junction[0], rotating[0])
                first = 1
            if first == runs or int(lines[first]) > records.last():
                records.append(lines[first:], fresh_f[first:], fresh_axis[first:], rotating[first:])
                self.t_end = float(ch.t[-1])
                return
        for i, line in enumerate(lines.tolist()[first:], first):  # any order: one run at a time
            row = records.row(line)
            if row < 0:
                records.append(lines[i:i + 1], fresh_f[i:i + 1], fresh_axis[i:i + 1], rotating[i:i + 1])
            else:
                self._merge(row, v_max[i], a_max[i], j_max[i], v_arg[i], a_arg[i], j_arg[i], sd_max[i], sdd_max[i],
                            v_junction[i], rotating[i])
        self.t_end = float(ch.t[-1])

    def _merge(self, row: int, v_max, a_max, j_max, v_arg, a_arg, j_arg, sd_max, sdd_max, v_junction,
               rotating) -> None:
        """A further run of samples of the line in ``row``: its maxima merged into the record."""
        rec = self.lines.record(row)
        v_max, a_max, j_max, sd_max, sdd_max = float(v_max), float(a_max), float(j_max), float(sd_max), float(sdd_max)
        if v_max > rec.speed:
            rec.speed, rec.speed_axis = v_max, int(v_arg)
        if a_max > rec.acc:
            rec.acc, rec.acc_axis = a_max, int(a_arg)
        if j_max > rec.junction:
            rec.junction, rec.junction_axis, rec.vj = j_max, int(j_arg), float(v_junction)
        rec.sdot = max(rec.sdot, sd_max)
        rec.rotation = rec.rotation or bool(rotating)
        rec.sddot = max(rec.sddot, sdd_max)
        self.lines.store(row, rec)

    def over(self) -> dict[int, _Line]:
        """Lines with a sample above a limit (joint-move lines left out)."""
        if not self.hot:  # no run above a limit: no line is (not a scan of every record)
            return {}
        recs = self.lines
        out: dict[int, _Line] = {}
        for base, block in recs.blocks():
            rows = np.flatnonzero(recs.ratio(block) > 1.0 + TOLERANCE).tolist()
            for i, line in zip(rows, block["key"][rows].tolist()):
                if line not in self.skip:
                    out[line] = recs.record(base + i)
        return out


CAP_STEPS = 512
"""Caps lie on a grid of 1/CAP_STEPS of their power of two (a relative step of 0.1-0.2 %)."""


def snap_down(x: float) -> float:
    """``x`` > 0 rounded down onto the caps' grid (:data:`CAP_STEPS`). A cap comes from finite
    differences of a solved run, whose last digits differ between machines (a BLAS kernel, a C
    library's sine); on the grid, the same program gets the same caps everywhere, so the next run
    and the written program do not inherit that noise. Down: a snapped cap is never above the one
    computed (at most 0.2 % slower)."""
    mantissa, exponent = math.frexp(x)  # exact: x = mantissa * 2**exponent, 0.5 <= mantissa < 1
    return math.ldexp(math.floor(mantissa * CAP_STEPS) / CAP_STEPS, exponent)


def _inner(rec: _Line) -> float:
    """A line's utilisation inside its blocks, ``max(r_speed, sqrt(r_acc))`` (what its path speed
    and acceleration caps act on)."""
    return max(rec.speed, math.sqrt(rec.acc))


def unrelieved(rec: _Line, inner_before: float, junction_before: float) -> bool:
    """Whether a capped run left a line's worst utilisation where it was: the kind that is over now
    (inside the blocks, or at the junction into the line) was over when the line was capped and is
    within 10 % of what it was. A kind over only now, or risen by more than 10 %, is not judged:
    the caps of its neighbours put it there (a junction held slower makes the tool slow down and
    speed up inside the line, a neighbour given its feed back comes in faster), which the line's
    own caps relieve, so it is capped again, not given up."""
    inner = _inner(rec)
    now, before = (inner, inner_before) if inner >= rec.junction else (rec.junction, junction_before)
    return before > 1.0 + TOLERANCE and 0.9 * before < now <= 1.1 * before


def tighten(caps: dict[int, tuple[float, float, float]], over: dict[int, _Line],
            why: dict[int, tuple[str, int]]) -> dict[int, tuple[float, float, float]]:
    """New caps (line -> (path speed, path acceleration, junction speed)) for the lines ``over`` a
    limit; ``why`` gets the limit ("speed" or "acceleration") and output axis index of each newly
    capped line. Inside a block the time scaling lambda lowers accelerations by lambda^2; at a
    junction the jump of the joint velocity is the junction speed times the jump of dq/ds, so it
    falls with lambda only: the junction speed gets ``margin / r^2`` of its planned value (the
    square because the junction's finite difference also holds the smooth acceleration of both
    sides, which a slower junction does not lower)."""
    out = dict(caps)
    for line, rec in over.items():
        if line not in why:
            why[line] = ("speed", rec.speed_axis) if rec.speed >= max(math.sqrt(rec.acc), rec.junction) else \
                ("acceleration", rec.acc_axis if math.sqrt(rec.acc) >= rec.junction else rec.junction_axis)
        v_old, a_old, j_old = caps.get(line, (math.inf, math.inf, math.inf))
        v, a, j = v_old, a_old, j_old
        inner = max(rec.speed, math.sqrt(rec.acc))
        if inner > 1.0 + TOLERANCE:
            lam = MARGIN / inner
            v = min(v_old, snap_down(lam * rec.sdot)) if rec.sdot > 0 else v_old
            a = min(a_old, snap_down(lam * lam * rec.sddot)) if rec.sddot > 0 else a_old
        if rec.junction > 1.0 + TOLERANCE and rec.vj > 0:  # over-corrected: the window also
            # holds the smooth acceleration on both sides, which the junction speed does not lower
            j = min(j_old, snap_down(MARGIN / rec.junction ** 2 * rec.vj))
        out[line] = (v, a, j)
    return out


def shared_with_neighbours(caps: dict[int, tuple[float, float, float]], over: dict[int, _Line], records: _Records,
                           left_out: set[int], why: dict[int, tuple[str, int]]) -> dict[int, tuple[float, float, float]]:
    """The caps with each line capped for its acceleration inside its blocks sharing its path
    acceleration cap with the lines recorded either side of it (not rotation-only ones, not
    ``left_out``). The look-ahead slows the tool down into a capped line inside its neighbours, at
    their acceleration; the joint path's dq/ds there is about the line's own (on a free-spin ring
    the rail moves ten times the tool's path), so without the cap the neighbour goes over in the
    next run, and so the next one after it, a line a run."""
    out = dict(caps)
    for line, rec in over.items():
        inner_acc = math.sqrt(rec.acc)
        a = out.get(line, (math.inf, math.inf, math.inf))[1]
        if rec.rotation or not math.isfinite(a) or not (inner_acc > 1.0 + TOLERANCE and inner_acc >= rec.speed):
            continue
        for k in records.neighbours(line):
            if k in left_out or k in over or records[k].rotation:
                continue
            v0, a0, j0 = out.get(k, (math.inf, math.inf, math.inf))
            if a < a0:
                out[k] = (v0, a, j0)
                why.setdefault(k, ("acceleration", rec.acc_axis))
    return out


@dataclass
class FeedReport:
    """What the feed limiting did, for the report's ``feed_limited`` table (mm, deg, min, s)."""

    runs: int = 1
    programmed_s: float = 0.0
    duration_s: float = 0.0
    stretches: list[dict[str, Any]] = field(default_factory=list)
    speed_utilisation: float = 0.0  # of the written run, the largest |q'| / max_speed
    acc_utilisation: float = 0.0
    not_feed_driven: list[dict[str, Any]] = field(default_factory=list)  # lines a slower feed did not help

    def as_dict(self) -> dict[str, Any]:
        return {"runs": self.runs, "programmed_s": self.programmed_s, "duration_s": self.duration_s,
                "longer_s": self.duration_s - self.programmed_s,
                "speed_utilisation_max": self.speed_utilisation,
                "acceleration_utilisation_max": self.acc_utilisation, "stretches": self.stretches,
                "not_feed_driven": self.not_feed_driven}


def feed_report(machine, caps: dict[int, tuple[float, float, float]], first: AxisUtilisation,
                last: AxisUtilisation, runs: int, why: dict[int, tuple[str, int]]) -> FeedReport:
    """Stretches of consecutive capped lines: first/last line, planned and achieved feed (the
    stretch's peak planned path speed in the first and in the last run: mm/min, deg/min for
    rotation-only blocks), the limiting axis and limit of the stretch's first line; where the
    junction into that line was slowed, ``junction_planned`` / ``junction_achieved`` (mm/min: the
    planned path speed at that junction, 0 where it became a stop)."""
    rep = FeedReport(runs, first.t_end, last.t_end, [], last.speed_max, last.acc_max)
    if not caps:  # no stretch: not a list of every line (the usual run, at its end, where memory peaks)
        return rep
    keys = list(first.lines)  # program order
    stretch: dict[str, Any] | None = None
    prev = -2
    for pos, line in enumerate(keys):
        # a line with an acceleration cap alone (a capped line's neighbour, shared_with_neighbours)
        # slows no feed of its own: not a stretch, nor the bridge between two
        if line not in caps or (caps[line][0] == math.inf and caps[line][2] == math.inf):
            continue
        rec, now = first.lines[line], last.lines.get(line, first.lines[line])
        scale = 60.0 * 180.0 / math.pi if rec.rotation else 60e3
        unit = "deg/min" if rec.rotation else "mm/min"
        if stretch is not None and pos == prev + 1 and stretch["unit"] == unit:
            stretch["last_line"] = line
            stretch["planned"] = max(stretch["planned"], rec.sdot * scale)
            stretch["achieved"] = max(stretch["achieved"], now.sdot * scale)
        else:
            kind, axis = why.get(line, ("speed", 0))
            stretch = {"line": line, "last_line": line, "planned": rec.sdot * scale, "achieved": now.sdot * scale,
                       "unit": unit, "axis": machine.axes[axis].name, "limit": kind}
            if len(caps[line]) > 2 and caps[line][2] < math.inf:  # the junction into the line slowed
                stretch["junction_planned"] = rec.vj * 60e3
                stretch["junction_achieved"] = (now.vj if line in last.lines else rec.vj) * 60e3
            rep.stretches.append(stretch)
        prev = pos
    return rep


@dataclass
class FeedPlan:
    """The caps for the time law, and what they did."""

    caps: dict[int, tuple[float, float, float]]
    report: FeedReport

    def header(self) -> str:
        """The joint program's ``feed limits`` header field ("" when the feed is as programmed)."""
        if not self.caps:
            return ""
        n = len(self.caps)
        return (f"{n} block{'s' if n > 1 else ''} held back below the programmed feed where an axis cannot "
                f"follow it; the caps are in the feed caps lines")


def measured(machine, util: AxisUtilisation) -> FeedPlan:
    """The plan when the run as programmed (``util``, its measurement) has no sample above a limit:
    no caps, and the report :func:`plan` gives then (one run)."""
    return FeedPlan({}, feed_report(machine, {}, util, util, 1, {}))


def plan(src, machine, settings, inputs=None, ipo_s: float | None = None, budget=None,
         first_run: AxisUtilisation | None = None, *, law=None) -> FeedPlan:
    """Measuring runs of ``src`` (solve only, speed violations reported, not stopping) until no
    sample is above an axis' speed or acceleration limit, or ``MAX_RUNS``; the caps that got there.
    A position limit stops the run here as it would the conversion (unless ``allow_limits``), and
    ``budget`` (:mod:`redundpost.path.budget`) refuses an over-long program here as there.
    ``first_run``: the first run's measurement, made already (convert measures while it converts
    as programmed); the plan then continues from it. ``law``: the runs' time law (a
    :class:`~redundpost.path.timelaw.TimeLaw`; None: the machine file's)."""
    from dataclasses import replace

    from redundpost.path.postures import Postures
    from redundpost.pipeline import read_program, sample, solve, with_rail_plan

    s = replace(settings, stop_on_speed=False)
    ipo = s.ipo_s if ipo_s is None else ipo_s
    caps: dict[int, tuple[float, float, float]] = {}
    why: dict[int, tuple[str, int]] = {}
    first: AxisUtilisation | None = None
    before: dict[int, tuple[float, float]] = {}  # each capped line's (inner, junction) utilisation when capped
    stuck: set[int] = set()
    for run in range(1, MAX_RUNS + 1):
        if run == 1 and first_run is not None:
            util = first_run
        else:
            util = AxisUtilisation(machine)
            solved = Postures()  # joint moves after Cartesian motion start from this run's posture
            s_run = with_rail_plan(s, machine, src, inputs, ipo, caps or None, budget, law=law)
            for step in solve(sample(read_program(src, None, machine, inputs, runs=True), machine, ipo,
                                     budget=budget, caps=caps or None, postures=solved, file=src, law=law),
                              machine, s_run, str(src), solved):
                if step.solution is not None:
                    util.add(step.solution)
        first = first or util
        over = {k: r for k, r in util.over().items() if k not in stuck}
        # a line a slower feed did not relieve (by 10 %) is not driven by the feed (the end of a
        # joint move): it gets its feed back. Judged per kind (:func:`unrelieved`): a junction cap
        # that relieved its junction may leave the line over its acceleration where the tool
        # now slows down into it, which an acceleration cap relieves
        new = {k for k, r in over.items() if k in before and unrelieved(r, *before[k])}
        for k in sorted(new):  # a junction can always be relieved: a stop there has no jump
            r = over[k]
            v, a, j = caps.get(k, (math.inf, math.inf, math.inf))
            if r.junction >= _inner(r) and j > 0:
                caps[k] = (v, a, 0.0)
                before[k] = (_inner(r), r.junction)
                new.discard(k)
                why.setdefault(k, ("acceleration", r.junction_axis))
        if new:
            stuck |= new
            caps = {k: v for k, v in caps.items() if k not in stuck}
            if run < MAX_RUNS:
                continue
        if not over or run == MAX_RUNS:
            break
        before.update({k: (_inner(r), r.junction) for k, r in over.items()})
        caps = shared_with_neighbours(tighten(caps, over, why), over, first.lines, stuck | util.skip, why)
    rep = feed_report(machine, caps, first, util, run, why)
    for k in sorted(stuck, key=list(first.lines).index):
        rec = util.lines.get(k, first.lines[k])
        if rec.speed >= max(math.sqrt(rec.acc), rec.junction):
            kind, axis, amount = "speed", rec.speed_axis, rec.speed
        elif math.sqrt(rec.acc) >= rec.junction:
            kind, axis, amount = "acceleration", rec.acc_axis, rec.acc
        else:
            kind, axis, amount = "acceleration", rec.junction_axis, rec.junction
        rep.not_feed_driven.append({"line": k, "axis": machine.axes[axis].name, "limit": kind,
                                    "utilisation": amount})
    return FeedPlan(caps, rep)
