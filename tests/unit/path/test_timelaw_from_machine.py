"""TimeLaw.from_machine: the machine file's [path] table plus the run's S-curve switches."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from variants import builtin_variant
from redundpost.errors import UsageError
from redundpost.machine.model import load_machine
from redundpost.path.timelaw import TimeLaw


def test_the_file_s_limits_and_trapezoids_unless_the_run_switches_the_s_curve_on() -> None:
    m = load_machine()  # kr500-rail: [path] 2000 mm/s^2, 1000 mm/s, 30 deg/s, 300 deg/s^2, 3 deg; no s_curve
    law = TimeLaw.from_machine(m)
    assert (law.ipo_s, law.path_acc, law.rapid_speed) == (0.004, 2.0, 1.0)
    assert law.orient_speed == pytest.approx(math.pi / 6) and law.orient_acc == pytest.approx(5 * math.pi / 3)
    assert law.corner_angle == pytest.approx(math.pi / 60)
    assert law.path_jerk is None and not law.s_curve and law.caps is None
    assert TimeLaw.from_machine(m, 0.002).ipo_s == 0.002
    on = TimeLaw.from_machine(m, s_curve=True)  # --s-curve: the file's jerk, 20000 mm/s^3
    assert on.s_curve and on.path_jerk == 20.0
    given = TimeLaw.from_machine(m, path_jerk_mm_s3=8000.0)  # --path-jerk implies the S-curve
    assert given.s_curve and given.path_jerk == 8.0
    assert m.defaults.path.s_curve is False  # the run's switch leaves the machine's table as it was
    for bad in (-5.0, 0.0, math.inf, math.nan):
        with pytest.raises(UsageError, match="--path-jerk must be a positive number of mm/s"):
            TimeLaw.from_machine(m, path_jerk_mm_s3=bad)


def test_a_file_with_s_curve_on_plans_s_curves_and_an_override_can_force_trapezoids(tmp_path: Path) -> None:
    spec = builtin_variant(tmp_path, {"corner_angle_deg = 3.0": "corner_angle_deg = 3.0\ns_curve = true\n"
                                                                "jerk_mm_s3 = 5000.0"})
    m = load_machine(spec)
    assert TimeLaw.from_machine(m).path_jerk == 5.0
    assert TimeLaw.from_machine(m, path_jerk_mm_s3=7000.0).path_jerk == 7.0
    assert TimeLaw.from_machine(m, path_jerk=None).path_jerk is None  # verify of a trapezoid program
