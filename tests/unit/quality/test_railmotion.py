"""The report's rail figures (redundpost/quality/railmotion.py), by hand."""

from __future__ import annotations

import numpy as np

from redundpost.quality.railmotion import RailMotion


def test_a_held_rail_travels_nothing_whatever_its_last_bits() -> None:
    """A rail held at 1000 mm whose solved values carry last-bit noise (1e-12 mm steps, as another
    library version's solve gives them) travels 0 mm; a real move of 0.25 mm there and back, 0.5 mm,
    split into chunks (the figure is summed per chunk)."""
    t = np.arange(6) * 0.004
    held = RailMotion()
    held.add(t, 1000.0 + np.array([0.0, 1e-12, 0.0, 2e-12, 1e-12, 0.0]))
    assert held.as_dict("plan")["travel_mm"] == 0.0
    moved = RailMotion()
    r = np.array([1000.0, 1000.125, 1000.25, 1000.125, 1000.0, 1000.0])
    moved.add(t[:3], r[:3])
    moved.add(t[3:], r[3:])
    assert moved.as_dict("plan")["travel_mm"] == 0.5
