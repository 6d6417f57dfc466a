"""Jerk-limited (S-curve) time law: durations by the closed forms, the sampled path's
acceleration and jerk by finite differences against the limits, the converted program on the path.

Hand derivation (redundpost/path/scurve.py states the same model): a speed change by dv with zero
acceleration at both ends, acceleration limit a and jerk limit j, takes ``dv / a + a / j`` when
``dv >= a^2 / j`` and ``2 sqrt(dv / j)`` otherwise, and covers ``dv / 2`` times that time from rest.
So a rest-to-rest line of length L that reaches its feed F lasts

    T = L / F + F / a + a / j        (F >= a^2 / j)
    T = L / F + 2 sqrt(F / j)        (F <  a^2 / j)

and one too short to reach F (no constant-acceleration phase: peak speed v with
L = 2 v sqrt(v / j)) lasts ``T = 4 (L / (2 j))^(1/3)``. kr500-rail: a = 2000 mm/s^2.
"""

from __future__ import annotations

import re

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.path.timelaw import TimeLaw
from redundpost.pipeline import sample_file

from test_feedlimit import FAST, assert_within_limits, variant

REPO = Path(__file__).resolve().parents[3]
A = 2.0  # m/s^2, kr500-rail's path acceleration


def line(tmp_path: Path, length_mm: float, feed: float, name: str = "line.nc") -> Path:
    src = tmp_path / name
    src.write_text(f"G90 G21 G94\nG0 X0 Y0 Z0 A90 B0 C180\nG1 X{length_mm} F{feed}\nM30\n")
    return src


def planned(src: Path, jerk_mm_s3: float | None, machine: str | Path = "kr500-rail"):
    """Time, planned path speed and position of every sample of the S-curve plan."""
    m = load_machine(machine)
    chunks = list(sample_file(src, m, law=TimeLaw.from_machine(m, s_curve=True, path_jerk_mm_s3=jerk_mm_s3)))
    return (np.concatenate([c.t for c in chunks]), np.concatenate([c.v for c in chunks]),
            np.concatenate([c.p for c in chunks]))


def finite_differences(t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Path acceleration and jerk from the positions alone: mean speeds over each step, their
    changes over the distance of the step midpoints, and once more (non-uniform steps)."""
    dt = np.diff(t)
    keep = dt > 1e-6  # a block end a microsecond from a grid time: the step says nothing
    t, p = np.concatenate([t[:1], t[1:][keep]]), np.concatenate([p[:1], p[1:][keep]])
    dt = np.diff(t)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    tm = t[:-1] + 0.5 * dt
    acc = np.diff(speed) / np.diff(tm)
    ta = tm[:-1] + 0.5 * np.diff(tm)
    return acc, np.diff(acc) / np.diff(ta)


@pytest.mark.parametrize("jerk, feed, expected", [
    (20000.0, 15000.0, 1.0 / 0.25 + 0.25 / A + A / 20.0),  # reaches a: 4.225 s
    (5000.0, 15000.0, 1.0 / 0.25 + 2.0 * math.sqrt(0.25 / 5.0)),  # a^2 / j = 0.8 m/s > F: 4.4472 s
])
def test_a_line_of_known_length_lasts_the_closed_form(tmp_path, jerk, feed, expected):
    t, v, p = planned(line(tmp_path, 1000.0, feed), jerk)
    assert t[-1] == pytest.approx(expected, rel=1e-9)
    assert v.max() == pytest.approx(feed / 60e3, rel=1e-12)
    assert np.allclose(p[-1], [1.0, 0.0, 0.0], atol=1e-12)
    acc, jerk_fd = finite_differences(t, p)
    assert np.abs(acc).max() <= A * (1 + 1e-6)
    assert np.abs(jerk_fd).max() <= jerk * 1e-3 * (1 + 1e-6)
    # the planned speed itself: its changes per step stay within a, and their changes within j
    dt = np.diff(t)
    a_v = np.diff(v) / dt
    assert np.abs(a_v).max() <= A * (1 + 1e-9)
    assert np.abs(np.diff(a_v) / (0.5 * (dt[1:] + dt[:-1]))).max() <= jerk * 1e-3 * (1 + 1e-6)
    if jerk == 20000.0:  # the acceleration phase reaches the limit (0.1 s ramps, 0.025 s at a)
        assert np.abs(acc).max() > 0.97 * A


def test_a_short_line_never_reaches_its_feed(tmp_path):
    # 10 mm at F15000 with j = 20 m/s^3: peak v = (L sqrt(j) / 2)^(2/3) = 0.0794 m/s
    t, v, p = planned(line(tmp_path, 10.0, 15000.0), 20000.0)
    assert t[-1] == pytest.approx(4.0 * (0.01 / (2 * 20.0)) ** (1 / 3), rel=1e-9)  # 0.2520 s
    assert v.max() <= (0.01 * math.sqrt(20.0) / 2) ** (2 / 3) * (1 + 1e-9)
    assert v.max() > 0.99 * (0.01 * math.sqrt(20.0) / 2) ** (2 / 3)


def test_trapezoids_by_default(tmp_path):
    # without the switch the line keeps its trapezoid: T = L / F + F / a = 4.125 s
    chunks = list(sample_file(line(tmp_path, 1000.0, 15000.0), load_machine("kr500-rail")))
    assert chunks[-1].t[-1] == pytest.approx(1.0 / 0.25 + 0.25 / A, rel=1e-12)


def test_inverse_time_block_keeps_its_time(tmp_path):
    src = tmp_path / "g93.nc"
    src.write_text("G90 G21 G93\nG0 X0 Y0 Z0 A90 B0 C180\nG1 X100 F6\nG1 X300 F30\nM30\n")  # 10 s, then 2 s
    t, v, p = planned(src, 20000.0)
    assert t[-1] == pytest.approx(12.0, rel=1e-9)
    acc, jerk_fd = finite_differences(t, p)
    assert np.abs(acc).max() <= A * (1 + 1e-6) and np.abs(jerk_fd).max() <= 20.0 * (1 + 1e-6)


def test_the_wing_plan_stays_within_acceleration_and_jerk():
    # every block of a real program: the speed carried through smooth junctions at zero
    # acceleration, so the path speed's jerk stays within j across block ends too
    t, v, p = planned(REPO / "samples" / "wing-edge.nc", 20000.0)
    dt = np.diff(t)
    keep = dt > 1e-6
    a_v = np.diff(v)[keep] / dt[keep]
    assert np.abs(a_v).max() <= A * (1 + 1e-9)
    tm = (t[:-1] + 0.5 * dt)[keep]
    assert np.abs(np.diff(a_v) / np.diff(tm)).max() <= 20.0 * (1 + 1e-6)


def test_convert_with_s_curve_stays_on_the_path_and_verify_plans_it_again(tmp_path):
    # the trapezoid law's S-curve (the path coordinate's profile, which verify plans again); the
    # optimal law's jerk limit: tests/unit/feedlimit/test_time_optimal.py
    src = line(tmp_path, 1000.0, 15000.0)
    out, rep = tmp_path / "line.joint.nc", tmp_path / "line.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--s-curve",
                                    "--time-law", "trapezoid", "-q"])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["duration_s"] == pytest.approx(4.225, rel=1e-9)
    assert report["emitted"]["position_dev_mm_max"] < report["verdict"]["path_tol_mm"] and report["verdict"]["ok"]
    assert "(time law: s-curve, path jerk 20000 mm/s^3)" in out.read_text()
    assert_within_limits("kr500-rail", out)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--accelerations"])
    assert res.exit_code == 0 and "PASS" in res.output, res.output
    # the same program checked against trapezoids fails its timing: the header is what tells
    text = out.read_text().replace("(time law: s-curve, path jerk 20000 mm/s^3)\n", "")
    (tmp_path / "no_header.nc").write_text(text)
    res = CliRunner().invoke(main, ["verify", str(tmp_path / "no_header.nc"), "--against", str(src)])
    assert res.exit_code == 1 and "time FAIL" in res.output


def test_s_curve_with_the_feed_held_back(tmp_path):
    # tests/unit/feedlimit/test_feedlimit.py's rail at 120 % of its speed, now with S-curves: still
    # within limits (the trapezoid law's feed plan)
    src = tmp_path / "fast.nc"
    src.write_text(FAST)
    out = tmp_path / "fast.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", "offset=0",
                                    "--path-jerk", "10000", "--time-law", "trapezoid"])
    assert res.exit_code == 0, res.output
    # 97 % of the rail's speed (145500 mm/min), rounded down onto the feed plan's grid (<= 0.2 %)
    held = re.search(r"feed held back on 1 stretch \(first: line 3, 180000 -> (\d+) mm/min, E1 speed\)", res.output)
    assert held and 145500 * (1 - 1 / 256) <= int(held.group(1)) <= 145500, res.output
    speed, _ = assert_within_limits("kr500-rail", out)
    assert speed[0] == pytest.approx(0.97, abs=2e-3)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--accelerations"])
    assert res.exit_code == 0, res.output


def test_the_machine_toml_switches_it_on_and_refuses_a_bad_jerk(tmp_path):
    spec = variant(tmp_path, "corner_angle_deg = 3.0", "corner_angle_deg = 3.0\ns_curve = true\njerk_mm_s3 = 5000.0")
    m = load_machine(spec)
    assert m.defaults.path.s_curve and m.defaults.path.path_jerk == pytest.approx(5.0)
    chunks = list(sample_file(line(tmp_path, 1000.0, 15000.0), m))
    assert chunks[-1].t[-1] == pytest.approx(4.0 + 2.0 * math.sqrt(0.25 / 5.0), rel=1e-9)
    res = CliRunner().invoke(main, ["check", str(tmp_path / "line.nc"), "--machine", str(spec)])
    assert res.exit_code == 0 and "programmed time 4.44721 s" in res.output, res.output  # check plans it too
    bad = variant(tmp_path, "corner_angle_deg = 3.0", "corner_angle_deg = 3.0\njerk_mm_s3 = 0")
    res = CliRunner().invoke(main, ["machine", "show", str(bad)])
    assert res.exit_code == 2 and "jerk_mm_s3" in res.output
    src = line(tmp_path, 100.0, 6000.0)
    for value in ("-5", "0", "nan"):
        res = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "x.nc"), "--path-jerk", value])
        assert res.exit_code == 2 and "--path-jerk" in res.output and "Traceback" not in res.output
