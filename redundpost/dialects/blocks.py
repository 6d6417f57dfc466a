"""The blocks a joint-program reader yields: :class:`JointBlock`, its column form :class:`JointRun`
and the M/S/T words of non-motion lines (:class:`PassThrough`). Data types below the dialect
interface (:mod:`redundpost.dialects.base`) and the interpolation models
(:mod:`redundpost.dialects.interpolation`), which both use them."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

import numpy as np

RUN_ROWS = 4096
"""Most blocks in one :class:`JointRun` a reader yields."""

@dataclass(frozen=True, slots=True)
class JointBlock:
    """One motion block of a joint program.

    ``line`` the 1-based file line, ``number`` its N value (the block's ordinal where the dialect
    writes no N), ``kind`` ``"G0"`` (the rapid to the start posture) or ``"G1"`` (a timed move),
    ``values`` (n_axes,) in the machine's output order and units (mm, deg), ``time_s`` the block
    time in s for G1, None for G0; ``stop``: the controller comes to rest at this block's end (an
    exact stop: the end of a KRL spline block, a ``WAIT``, the approach), which the dialect's
    interpolation model (:mod:`redundpost.dialects.interpolation`) does not blend through.
    """

    line: int
    number: int
    kind: Literal["G0", "G1"]
    values: np.ndarray
    time_s: float | None
    stop: bool = False


@dataclass(frozen=True, eq=False)
class JointRun:
    """Consecutive motion blocks as columns (k rows), standing for exactly the :class:`JointBlock`
    objects :meth:`blocks` yields, in order: ``line``, ``number`` (k,) int64, ``rapid`` (k,) bool
    (G0, else G1), ``values`` (k, n_axes) float64, ``time_s`` (k,) s (NaN for G0); ``stop`` (k,)
    bool the blocks' :attr:`JointBlock.stop` (None: none is a stop); ``between`` (k, S, n_axes)
    the interpolation model's joint values inside the move that ends at each block (None: not
    modelled; :func:`redundpost.dialects.interpolation.modelled`)."""

    line: np.ndarray
    number: np.ndarray
    rapid: np.ndarray
    values: np.ndarray
    time_s: np.ndarray
    stop: np.ndarray | None = None
    between: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.line)

    def __getitem__(self, rows: slice) -> "JointRun":
        return JointRun(self.line[rows], self.number[rows], self.rapid[rows], self.values[rows], self.time_s[rows],
                        None if self.stop is None else self.stop[rows],
                        None if self.between is None else self.between[rows])

    def stops(self) -> np.ndarray:
        """The ``stop`` column, all False where the reader gave none."""
        return np.zeros(len(self), bool) if self.stop is None else self.stop

    def blocks(self) -> Iterator[JointBlock]:
        stop = self.stops()
        for k in range(len(self)):
            t = float(self.time_s[k])
            yield JointBlock(int(self.line[k]), int(self.number[k]), "G0" if self.rapid[k] else "G1",
                             self.values[k].copy(), None if math.isnan(t) else t, bool(stop[k]))

    @classmethod
    def of(cls, blocks: list[JointBlock], n_axes: int) -> "JointRun":
        """The run of ``blocks`` (JointBlock objects)."""
        stop = np.array([b.stop for b in blocks], dtype=bool)
        return cls(np.array([b.line for b in blocks], dtype=np.int64),
                   np.array([b.number for b in blocks], dtype=np.int64),
                   np.array([b.kind == "G0" for b in blocks], dtype=bool),
                   np.array([b.values for b in blocks], dtype=float).reshape(len(blocks), n_axes),
                   np.array([np.nan if b.time_s is None else b.time_s for b in blocks], dtype=float),
                   stop if stop.any() else None)

    @classmethod
    def join(cls, runs: list["JointRun"]) -> "JointRun":
        if len(runs) == 1:
            return runs[0]
        cols = [np.concatenate([getattr(r, f) for r in runs]) for f in ("line", "number", "rapid", "values", "time_s")]
        stop = None if all(r.stop is None for r in runs) else np.concatenate([r.stops() for r in runs])
        between = None
        if all(r.between is not None for r in runs) and len({r.between.shape[1:] for r in runs}) == 1:
            between = np.concatenate([r.between for r in runs])
        return cls(*cols, stop, between)


@dataclass(frozen=True, slots=True)
class PassThrough:
    """The M, S, T words of one non-motion line (``line`` 1-based), as written (``"M03"``, ``"S18000"``);
    comments are dropped, lines holding only comments and the dialect's mode lines are not yielded."""

    line: int
    words: tuple[str, ...]
