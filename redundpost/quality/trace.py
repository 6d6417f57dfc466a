"""A decimated per-sample record of a run, for display (``--html``): memory bounded, deterministic.

A :class:`Trace` takes rows (samples of convert, blocks of verify) chunk by chunk and keeps at most
``budget`` *buckets*. A bucket stands for ``stride`` consecutive rows; every column says how a
bucket is made from its rows:

- ``"first"``: the bucket's first row (time, source line, joint values, desired position: the
  pose shown at that bucket is a real sample, not an average that no sample had);
- ``"max"``: the largest value (error norms: a peak is never decimated away);
- ``"absmax"``: the value of largest magnitude, with its sign (signed error components, V-dot:
  the curve keeps its extremes);
- ``"at:<column>"``: the row where ``<column>`` is largest (the position of the worst sample).

Rows come in at stride 1; when the budget is full, neighbouring buckets merge pairwise with the
same rules (first of the pair; max; larger magnitude; the row of the larger reference) and the
stride doubles, so every bucket always stands for exactly ``stride`` rows (the last, partial one
for fewer), the record stays between ``budget / 2`` and ``budget`` buckets, and memory is
``budget`` x columns however long the run is. The program's very last row is kept as a bucket of
its own, so a display ends at the final pose. The same rows give the same buckets (no randomness,
no dependence on the chunk sizes).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

MODES = ("first", "max", "absmax")
FAILING_SHOWN = 100  # verify: poses over tolerance listed at most


def _check(mode: str, columns: Mapping[str, tuple[int, str]]) -> None:
    if mode in MODES:
        return
    if mode.startswith("at:") and mode[3:] in columns and columns[mode[3:]][1] == "max":
        return
    raise ValueError(f"unknown trace mode {mode!r} (first, max, absmax, at:<a max column>)")


class Trace:
    """Decimated record of named columns; ``columns`` maps name -> (width, mode) (width 0: scalar)."""

    def __init__(self, columns: Mapping[str, tuple[int, str]], budget: int = 8192) -> None:
        if budget < 2 or budget % 2:
            raise ValueError(f"trace budget must be an even number >= 2, got {budget}")
        for _name, (_width, mode) in columns.items():
            _check(mode, columns)
        self.columns = dict(columns)
        self.budget = budget
        self.stride = 1  # rows per bucket
        self.rows = 0  # rows taken in
        self.count = 0  # full buckets held
        self._buf = {k: np.empty((budget,) + ((w,) if w else ())) for k, (w, _m) in self.columns.items()}
        self._pending: dict[str, np.ndarray] | None = None  # rows of the bucket being filled (< stride)
        self._last: dict[str, np.ndarray] | None = None  # the last row taken in

    # --- reduction ------------------------------------------------------------------------------
    def _reduce(self, rows: dict[str, np.ndarray], size: int) -> dict[str, np.ndarray]:
        """Groups of ``size`` consecutive rows -> one bucket each (the rows' count a multiple of size)."""
        out: dict[str, np.ndarray] = {}
        n = len(next(iter(rows.values()))) // size
        for k, (_w, mode) in self.columns.items():
            x = rows[k][: n * size]
            g = x.reshape((n, size) + x.shape[1:])
            if mode == "first":
                out[k] = g[:, 0]
            elif mode == "max":
                out[k] = g.max(axis=1)
            elif mode == "absmax":
                pick = np.argmax(np.abs(g), axis=1)
                out[k] = np.take_along_axis(g, pick[:, None, ...], axis=1)[:, 0]
            else:  # at:<ref>
                ref = rows[mode[3:]][: n * size].reshape(n, size)
                pick = np.argmax(ref, axis=1)
                out[k] = g[np.arange(n), pick]
        return out

    def _append(self, buckets: dict[str, np.ndarray]) -> None:
        n = len(next(iter(buckets.values())))
        for k, v in buckets.items():
            self._buf[k][self.count:self.count + n] = v
        self.count += n

    def _merge(self) -> None:
        """Full budget: merge bucket pairs (2i, 2i+1), double the stride."""
        held = {k: v[:self.count] for k, v in self._buf.items()}
        merged = self._reduce(held, 2)
        self.count = 0
        self._append(merged)
        self.stride *= 2

    # --- input ----------------------------------------------------------------------------------
    def add(self, **cols: np.ndarray) -> None:
        """Rows of every column (same length; (n,) for scalars, (n, width) for vectors)."""
        if set(cols) != set(self.columns):
            raise ValueError(f"trace columns {sorted(cols)} != {sorted(self.columns)}")
        rows = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
        n = len(next(iter(rows.values())))
        if n == 0:
            return
        self.rows += n
        self._last = {k: v[-1:].copy() for k, v in rows.items()}
        if self._pending is not None:
            rows = {k: np.concatenate([self._pending[k], v]) for k, v in rows.items()}
            self._pending = None
        while True:
            groups = len(next(iter(rows.values()))) // self.stride
            take = min(groups, self.budget - self.count)
            if take:
                self._append(self._reduce({k: v[:take * self.stride] for k, v in rows.items()}, self.stride))
                rows = {k: v[take * self.stride:] for k, v in rows.items()}
            if self.count < self.budget:
                break
            self._merge()
        if len(next(iter(rows.values()))):
            self._pending = {k: v.copy() for k, v in rows.items()}

    # --- output ---------------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """The buckets (full ones, the partial one, then the last row on its own), per column."""
        parts = [{k: v[:self.count] for k, v in self._buf.items()}]
        if self._pending is not None:
            size = len(next(iter(self._pending.values())))
            if size > 1:  # the partial bucket without its last row, then that row (below)
                parts.append(self._reduce({k: v[:-1] for k, v in self._pending.items()}, size - 1))
            parts.append(self._last)
        elif self._last is not None and self.stride > 1:  # the last row sits inside the last bucket
            parts.append(self._last)
        return {k: np.concatenate([p[k] for p in parts]) for k in self.columns}

    def describe(self) -> str:
        """What was decimated, for the page."""
        shown = len(next(iter(self.arrays().values()))) if self.rows else 0
        if self.stride == 1:
            return f"all {self.rows:,} shown"
        return f"{self.rows:,} decimated to {shown:,} (one per {self.stride}; peaks kept)"


@dataclass
class Recording:
    """What a run keeps for its page: ``trace``, the rows the animation plays (convert: the IPO
    samples; verify: the written poses); ``poses``, the written program's poses (blocks and the
    joint-linear midpoints between them) with their deviation from the programmed path (convert:
    its emitted check; verify: None, the poses are ``trace``); the joint program's header lines;
    the poses over tolerance (the first :data:`FAILING_SHOWN`) and their count."""

    trace: Trace
    header: list[str] = field(default_factory=list)  # as the joint program states it
    poses: Trace | None = None
    failing: list[dict[str, Any]] = field(default_factory=list)
    failing_total: int = 0
    _t_last: float | None = None  # time of the last written block taken in, s
    clearance: dict[int, float] = field(default_factory=dict)  # source line -> smallest clearance, mm

    def add_clearance(self, lines: np.ndarray, per_line: dict[int, tuple[float, tuple[str, str]]]) -> None:
        """A chunk's smallest clearance per source line (mm, pair: :class:`redundpost.quality.clearance.ClearanceCheck`)."""
        for line, (d_mm, _pair) in per_line.items():
            self.clearance[line] = min(d_mm, self.clearance.get(line, d_mm))

    @property
    def path(self) -> Trace:
        """The trace of the written poses."""
        return self.trace if self.poses is None else self.poses

    def add_poses(self, T: np.ndarray, q: np.ndarray, p: np.ndarray, lines: np.ndarray, src: np.ndarray,
                  pos_mm: np.ndarray, ori_deg: np.ndarray, tol_mm: float, tol_deg: float,
                  t_poses: np.ndarray | None = None) -> None:
        """Written poses of consecutive blocks in path order ([mid(prev, b0),] b0, mid(b0, b1), b1,
        ...: the previous call's last block is ``prev``), ``T`` the blocks' times (s): a block is
        shown at its time, a midpoint halfway between its two blocks. ``q`` joint values (model
        order, SI), ``p`` FK positions (m, program frame), ``lines`` the poses' lines (verify: of
        the joint program; convert: of the source), ``src`` their source lines, deviations in mm
        and deg; those over ``tol_mm`` or ``tol_deg`` are listed. ``t_poses``: each pose's own
        time (s) where the poses are an interpolation model's samples, not block and midpoint."""
        T = np.asarray(T, dtype=float)
        if t_poses is not None:
            t = np.asarray(t_poses, dtype=float)
        else:
            tb = T if self._t_last is None else np.concatenate([[self._t_last], T])
            t = np.empty(2 * len(tb) - 1)
            t[0::2], t[1::2] = tb, 0.5 * (tb[:-1] + tb[1:])
            if self._t_last is not None:
                t = t[1:]
        self._t_last = float(T[-1])
        self.path.add(t=t, line=lines, src=src, q=q, p=p, err=pos_mm, ang=ori_deg, pw=p, lw=lines, sw=src, tw=t)
        over = np.flatnonzero((pos_mm > tol_mm) | (ori_deg > tol_deg))
        self.failing_total += len(over)
        for i in over[:max(0, FAILING_SHOWN - len(self.failing))]:
            self.failing.append({"line": int(lines[i]), "source_line": int(src[i]), "t": float(t[i]),
                                 "position_mm": float(pos_mm[i]), "orientation_deg": float(ori_deg[i]),
                                 "p": [float(x) for x in p[i]]})
