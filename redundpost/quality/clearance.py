"""The clearance check: the machine's distance to itself and to the cell's obstacles, per line.

Fed the joint vectors of every IPO sample (convert) or of every written block and the midpoints
between them (verify: the written program's FK, the independent side), with their times and
source lines; keeps each line's smallest distance, its pair and when it occurs
(:class:`redundpost.machine.collision.CollisionModel`, exact by branch and bound). A distance
below the cell's ``min_clearance_mm`` (a contact: <= 0) fails the verdict, named by line, time
and pair. Without a cell the machine's self-collision is checked all the same, at the machine's
``[cell] min_clearance_mm``.

Written figures: mm to :data:`CLEARANCE_DECIMALS` decimals (1 um), times to 6 (1 us), so libm
and BLAS variants give the same report bytes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from redundpost.machine.cell import CLEARANCE_WARN_FACTOR
from redundpost.machine.collision import CollisionModel
from redundpost.machine.model import Machine

CLEARANCE_DECIMALS = 3
"""Decimals of a written clearance in mm."""


def mm(distance_m: float) -> float:
    """A distance in m as the report writes it: mm, :data:`CLEARANCE_DECIMALS` decimals, no -0."""
    return round(distance_m * 1000.0, CLEARANCE_DECIMALS) + 0.0


class ClearanceCheck:
    """Per-line smallest clearance over a stream of samples (module docstring)."""

    def __init__(self, machine: Machine) -> None:
        self.m = machine
        self.model = CollisionModel(machine)
        self.min_clearance_mm = machine.cell.min_clearance_mm
        # held: the smallest clearance so far (its line, m, pair, t) and the lines below the minimum,
        # not every line's (memory flat in program length)
        self._worst: tuple[int, float, tuple[str, str], float] | None = None
        self._worst_mm = math.inf  # the held least as written (mm(self._worst[1]))
        self._below: set[int] = set()

    def add(self, Q: np.ndarray, t: np.ndarray, lines: np.ndarray) -> dict[int, tuple[float, tuple[str, str]]]:
        """Samples Q (n, nq) model order SI, times t (n,) s, source lines (n,); returns this
        chunk's smallest clearance per line, (mm as written, pair)."""
        lines = np.asarray(lines, dtype=np.int64)
        out = {}
        for line, c in self.model.minima(Q, lines).items():
            d = c.distance_m
            if not math.isfinite(d):
                continue
            d_mm = mm(d)
            out[line] = (d_mm, c.pair)
            if d_mm < self.min_clearance_mm:
                self._below.add(line)
            # the least (mm as written, line), and of one line its least distance: a line's
            # smallest clearance only decreases, so the running least is the least of every line's
            w = self._worst
            key = (d_mm, line)
            if w is None or key < (self._worst_mm, w[0]) or (key == (self._worst_mm, w[0]) and d < w[1]):
                self._worst, self._worst_mm = (line, d, c.pair, float(t[c.index])), d_mm
        return out

    def worst(self) -> tuple[int, float, tuple[str, str], float] | None:
        """(line, m, pair, t) of the smallest clearance (the first line of those equal as written), None: none."""
        return self._worst

    def failing(self) -> list[int]:
        """The lines below the minimum clearance, in program order."""
        return sorted(self._below)

    def problems(self) -> list[str]:
        """The verdict's problem, naming the worst line, its time and pair (empty: clear)."""
        w = self.worst()
        bad = self.failing()
        if w is None or not bad:
            return []
        line, d, pair, t = w
        what = "contact" if d <= 0 else f"clearance {mm(d):.3f} mm < {self.min_clearance_mm:g} mm"
        more = f" ({len(bad)} line(s) below, first line {bad[0]})" if len(bad) > 1 else ""
        return [f"{what} at line {line}, t={t:.3f} s: {pair[0]} - {pair[1]}{more}"]

    def as_dict(self) -> dict[str, Any]:
        """The report's ``clearance`` object."""
        w = self.worst()
        cell = self.m.cell
        out: dict[str, Any] = {"min_mm": None, "pair": None, "line": None, "time_s": None}
        if w is not None:
            line, d, pair, t = w
            out = {"min_mm": mm(d), "pair": list(pair), "line": line, "time_s": round(t, 6) + 0.0}
        out.update({"min_clearance_mm": self.min_clearance_mm,
                    "cell": Path(cell.file).name if cell.given and cell.file else None,
                    "obstacles": len(cell.obstacles), "pairs_checked": int(len(self.model.pairs)),
                    "lines_below": self.failing()})
        return out


def warn_mm(min_clearance_mm: float) -> float:
    """The per-line status warns below this clearance (mm)."""
    return CLEARANCE_WARN_FACTOR * min_clearance_mm
