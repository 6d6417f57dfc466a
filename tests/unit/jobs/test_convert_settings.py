"""ConvertSettings.build: the run's time law and frames are settings of the run, not of the machine."""

from __future__ import annotations

from pathlib import Path

import pytest

from redundpost.errors import UsageError
from redundpost.jobs.convert import ConvertSettings, RunFrames, program_info
from redundpost.machine.model import load_machine


def header(cs: ConvertSettings):
    return program_info(Path("part.nc"), cs.machine, cs.solver, cs.density, cs.verdict.path_tol_mm, cs.law,
                        cs.time_law, cs.frames)


def test_the_time_law_switches_go_into_the_law_not_the_machine() -> None:
    plain = ConvertSettings.build()
    assert plain.law.path_jerk is None and header(plain).time_law == "optimal, format 1"
    trapezoid = ConvertSettings.build(time_law="trapezoid")
    assert trapezoid.law.path_jerk is None and header(trapezoid).time_law == ""  # no header line
    assert plain.machine.defaults.path.time_law is None and plain.time_law == "optimal"  # none named: the dialect's
    jerk = ConvertSettings.build(path_jerk_mm_s3=8000.0, time_law="trapezoid")
    assert jerk.law.path_jerk == 8.0 and header(jerk).time_law == "s-curve, path jerk 8000 mm/s^3"
    spline = ConvertSettings.build(dialect="krl")  # a C2 spline controller: S-curves, the file's 20000 mm/s^3
    assert spline.law.path_jerk == 20.0 and spline.machine.defaults.path.s_curve is False
    optimal = ConvertSettings.build(time_law="optimal", s_curve=True)
    assert optimal.time_law == "optimal"
    text = header(optimal).time_law
    assert text.startswith("optimal, ") and text.endswith(", axis jerk limited, path jerk 20000 mm/s^3")
    with pytest.raises(UsageError, match="--time-law: one of trapezoid, optimal, not 'fast'"):
        ConvertSettings.build(time_law="fast")


def test_tool_and_base_are_recorded_for_the_header_and_checked_against_a_loaded_machine() -> None:
    cs = ConvertSettings.build("kr10-rail", tool="0,0,160,0,0,0", base="510,-700,650,0,0,2")
    assert cs.frames == RunFrames((0.0, 0.0, 160.0, 0.0, 0.0, 0.0), (510.0, -700.0, 650.0, 0.0, 0.0, 2.0))
    info = header(cs)
    assert (info.tool, info.base) == ("0,0,160,0,0,0", "510,-700,650,0,0,2")
    assert header(ConvertSettings.build("kr10-rail")).base == ""  # the file's base: no header line
    loaded = load_machine("kr10-rail", base="510,-700,650,0,0,2")
    assert ConvertSettings.build(loaded, base="510,-700,650,0,0,2").frames.base == (510.0, -700.0, 650.0, 0.0, 0.0, 2.0)
    assert ConvertSettings.build(loaded).frames == RunFrames()
    with pytest.raises(UsageError, match="--base 0,0,0,0,0,0: machine kr10-rail has another base"):
        ConvertSettings.build(loaded, base="0,0,0,0,0,0")
