"""How the rail moved: travel, reversals, moving fraction (the report's ``rail`` table), mm and s.

- ``travel_mm``: the rail's path length, sum |r_i - r_{i-1}| (not max - min: a rail that goes back
  and forth travels more than its range).
- ``reversals``: direction changes, each counted once the rail has gone ``HYSTERESIS_MM`` = 0.1 mm
  the other way from its last extreme (so servo-level wobble is not a reversal).
- ``moving_fraction``: share of the program time during which the rail moves faster than
  ``MOVING_MM_S`` = 0.5 mm/s (|r_i - r_{i-1}| / dt_i over each IPO step).

Streamed chunk by chunk (memory flat); the sequential reversal count is one compiled loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost.jit import kernel

HYSTERESIS_MM = 0.1
MOVING_MM_S = 0.5


@kernel
def _reversals(r: np.ndarray, state: np.ndarray, hysteresis: float) -> int:
    """Count direction changes of r; state = [extreme, direction (-1, 0, 1)], updated in place."""
    ext, d = state[0], state[1]
    count = 0
    for x in r:
        if d >= 0.0 and x < ext - hysteresis:
            if d > 0.0:
                count += 1
            d, ext = -1.0, x
        elif d <= 0.0 and x > ext + hysteresis:
            if d < 0.0:
                count += 1
            d, ext = 1.0, x
        elif (d > 0.0 and x > ext) or (d < 0.0 and x < ext):
            ext = x  # further the same way: the extreme moves on
    state[0], state[1] = ext, d
    return count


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
        r = np.asarray(r_mm, dtype=float)
        if self._last is None:
            self._last, self._t = float(r[0]), float(t[0])
            self._state = np.array([r[0], 0.0])
        prev_r = np.concatenate([[self._last], r[:-1]])
        prev_t = np.concatenate([[self._t], t[:-1]])
        dr, dt = np.abs(r - prev_r), t - prev_t
        self.travel += float(dr.sum())
        self.time += float(dt.sum())
        with np.errstate(divide="ignore", invalid="ignore"):
            moving = (dt > 0) & (dr > MOVING_MM_S * dt)
        self.moving_time += float(dt[moving].sum())
        self.reversals += int(_reversals(r, self._state, HYSTERESIS_MM))
        self._last, self._t = float(r[-1]), float(t[-1])

    def as_dict(self, strategy: str) -> dict:
        return {"strategy": strategy, "travel_mm": self.travel, "reversals": self.reversals,
                "moving_fraction": self.moving_time / self.time if self.time > 0 else 0.0}
