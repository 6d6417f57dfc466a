"""How the rail moved: travel, reversals, moving fraction (the report's ``rail`` table), mm and s.

- ``travel_mm``: the rail's path length, sum |r_i - r_{i-1}| (not max - min: a rail that goes back
  and forth travels more than its range), of the steps longer than ``STILL_MM`` = 1e-9 mm: a rail
  held still reads 0, not the last bits its solved values carry (1.8e-12 mm on a held rail at
  other library versions), so the written figure does not depend on them.
- ``reversals``: direction changes, each counted once the rail has gone ``HYSTERESIS_MM`` = 0.1 mm
  the other way from its last extreme (so servo-level wobble is not a reversal).
- ``moving_fraction``: share of the program time during which the rail moves faster than
  ``MOVING_MM_S`` = 0.5 mm/s (|r_i - r_{i-1}| / dt_i over each IPO step).

Streamed chunk by chunk (memory flat); the sequential reversal count is one compiled loop (C).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost import native

HYSTERESIS_MM = 0.1
MOVING_MM_S = 0.5
STILL_MM = 1e-9


_reversals = native.function("rp_rail_reversals", native.INT, native.F64, native.INT, native.F64, native.DOUBLE)
"""_reversals(r, n, state, hysteresis) -> int: the direction changes of r[:n] (float64); state =
[extreme, direction (-1, 0, 1)], updated in place (redundpost/native/railmotion.c)."""


@dataclass
class RailMotion:
    """Running figures of one rail's positions (mm) at the sample times (s)."""

    travel: float = 0.0
    reversals: int = 0
    moving_time: float = 0.0
    time: float = 0.0
    _last: float | None = None
    _t: float | None = None
    _state: np.ndarray | None = None

    def add(self, t: np.ndarray, r_mm: np.ndarray) -> None:
        if not len(t):
            return
        r = np.ascontiguousarray(r_mm, dtype=float)
        if self._last is None:
            self._last, self._t = float(r[0]), float(t[0])
            self._state = np.array([r[0], 0.0])
        prev_r = np.concatenate([[self._last], r[:-1]])
        prev_t = np.concatenate([[self._t], t[:-1]])
        dr, dt = np.abs(r - prev_r), t - prev_t
        self.travel += float(dr[dr > STILL_MM].sum())
        self.time += float(dt.sum())
        with np.errstate(divide="ignore", invalid="ignore"):
            moving = (dt > 0) & (dr > MOVING_MM_S * dt)
        self.moving_time += float(dt[moving].sum())
        self.reversals += int(_reversals(r, len(r), self._state, HYSTERESIS_MM))
        self._last, self._t = float(r[-1]), float(t[-1])

    def as_dict(self, strategy: str) -> dict:
        return {"strategy": strategy, "travel_mm": self.travel, "reversals": self.reversals,
                "moving_fraction": self.moving_time / self.time if self.time > 0 else 0.0}
