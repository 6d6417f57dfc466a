"""The machine TOML's per-stage tables (redundpost/machine/tables.py): what the loader puts in
``machine.defaults`` and that the Machine itself holds only the kinematics.

Expected values are the TOML's numbers converted by hand (mm -> m: / 1000, deg -> rad: * pi / 180,
mm/min -> m/s: / 60000), not read back from the code."""

from __future__ import annotations

import dataclasses
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from redundpost.machine.model import Machine, load_machine
from redundpost.machine.tables import MachineDefaults

BUILTIN = Path(__file__).resolve().parents[3] / "redundpost" / "machine" / "builtin"
AXES = [("E1", "rail_e1"), ("A1", "a1"), ("A2", "a2"), ("A3", "a3"), ("A4", "a4"), ("A5", "a5"), ("A6", "a6")]


def minimal(tmp_path: Path, tables: str = "") -> Path:
    """A machine TOML on the built-in KR 500 URDF with no stage table but ``tables``."""
    axes = "".join(f'[[axes]]\nname = "{n}"\njoint = "{j}"\n' for n, j in AXES)
    text = (f'[machine]\nurdf = "{(BUILTIN / "kr500-rail.urdf").as_posix()}"\nflange_frame = "flange"\n'
            f'tool = [0.0, 0.0, 350.0, 0.0, 0.0, 0.0]\n{tables}\n{axes}')
    path = tmp_path / "minimal.toml"
    path.write_text(text)
    return path


def test_a_file_without_stage_tables_has_the_documented_defaults(tmp_path: Path) -> None:
    """The defaults the model's docstring documents, in SI."""
    d = load_machine(minimal(tmp_path)).defaults
    s, p = d.solver, d.path
    assert s.gains == (1.0, 1.0, 1.0, 10.0, 2.0, 2.0) and s.orientation_error == "rotvec"
    assert (s.nullspace_gain, s.joint_limit_gain, s.singularity_gain, s.manipulability_threshold) == (0, 0, 0, 0)
    assert (s.joint_limit_zone, s.singularity_zone, s.clearance_gain, s.nullspace_share) == (0.1, 0.1, 20.0, 0.5)
    assert s.clearance_zone == pytest.approx(0.1) and s.nullspace_speed == pytest.approx(0.05)
    assert s.max_error_m == pytest.approx(0.001) and s.damping_max == 0.05
    assert p.path_acc == 2.0 and p.rapid_speed == 1.0 and p.path_jerk == 20.0
    assert p.orient_speed == pytest.approx(math.pi / 3, rel=1e-15)
    assert p.orient_acc == pytest.approx(5 * math.pi / 3, rel=1e-15)
    assert p.corner_angle == pytest.approx(math.pi / 60, rel=1e-15)
    assert p.s_curve is False and p.time_law is None  # left out: the dialect's default
    assert (d.verdict.path_tol_mm, d.verdict.path_tol_deg) == (0.01, 0.01)
    assert d.limits.block_warn_s == 300.0 and d.limits.feed_warn == pytest.approx(1.0 / 60000.0, rel=1e-15)
    assert d.output.dialect == "rs274-named" and d.output.min_block_s is None and d.output.dialect_options == {}
    assert d.status.limits["wrist_deg"] == (10.0, 1.0) and d.status.limits["speed"] == (0.9, 1.0)
    assert d == MachineDefaults()  # the tables' own defaults are the loader's


def test_every_key_given_lands_in_its_table_in_si(tmp_path: Path) -> None:
    tables = """
[clik]
gains = [3, 4.5, 6, 7, 8, 9]
orientation_error = "axis"
nullspace_gain = 1.5
joint_limit_gain = 2.5
joint_limit_zone = 0.25
singularity_gain = 0.75
singularity_zone = 0.3
clearance_gain = 12.0
clearance_zone_mm = 40.0
nullspace_share = 0.8
nullspace_speed_mm_s = 25.0
max_error_mm = 2.5
manipulability_threshold = 0.02
damping_max = 0.1
[path]
acceleration_mm_s2 = 1500.0
rapid_speed_mm_s = 750.0
orientation_speed_deg_s = 90.0
orientation_acceleration_deg_s2 = 180.0
corner_angle_deg = 45.0
jerk_mm_s3 = 8000.0
s_curve = true
time_law = "optimal"
[verdict]
path_tol_mm = 0.05
path_tol_deg = 0.2
[limits]
block_warn_s = 60.0
feed_warn_mm_min = 6.0
[status]
wrist_warn_deg = 20.0
wrist_fail_deg = 5.0
[output]
dialect = "linuxcnc"
min_block_s = 0.008
[output.linuxcnc]
letters = "XABCUVW"
"""
    d = load_machine(minimal(tmp_path, tables)).defaults
    s, p = d.solver, d.path
    assert s.gains == (3.0, 4.5, 6.0, 7.0, 8.0, 9.0) and all(type(k) is float for k in s.gains)
    assert np.array_equal(s.gain_array, [3.0, 4.5, 6.0, 7.0, 8.0, 9.0]) and s.orientation_error == "axis"
    assert (s.nullspace_gain, s.joint_limit_gain, s.joint_limit_zone) == (1.5, 2.5, 0.25)
    assert (s.singularity_gain, s.singularity_zone, s.clearance_gain) == (0.75, 0.3, 12.0)
    assert s.clearance_zone == pytest.approx(0.04) and s.nullspace_share == 0.8
    assert s.nullspace_speed == pytest.approx(0.025) and s.max_error_m == pytest.approx(0.0025)
    assert (s.manipulability_threshold, s.damping_max) == (0.02, 0.1)
    assert p.path_acc == pytest.approx(1.5) and p.rapid_speed == pytest.approx(0.75)
    assert p.orient_speed == pytest.approx(math.pi / 2) and p.orient_acc == pytest.approx(math.pi)
    assert p.corner_angle == pytest.approx(math.pi / 4) and p.path_jerk == pytest.approx(8.0)
    assert p.s_curve is True and p.time_law == "optimal"
    assert (d.verdict.path_tol_mm, d.verdict.path_tol_deg) == (0.05, 0.2)
    assert d.limits.block_warn_s == 60.0 and d.limits.feed_warn == pytest.approx(1e-4)
    assert d.status.limits["wrist_deg"] == (20.0, 5.0) and d.status.limits["elbow_deg"] == (10.0, 1.0)
    assert d.output.dialect == "linuxcnc" and d.output.min_block_s == 0.008
    assert d.output.dialect_options == {"linuxcnc": {"letters": "XABCUVW"}}


def test_the_machine_holds_the_kinematics_and_one_frozen_defaults_object() -> None:
    """No stage setting or run switch on the Machine: what a stage may tune is in its table."""
    names = {f.name for f in dataclasses.fields(Machine)}
    assert names == {"name", "toml_path", "urdf_path", "model", "tcp_frame", "program_frame", "tcp_fid",
                     "world_T_program", "axes", "ipo_s", "flange_frame", "cell", "defaults", "data", "cache"}
    m = load_machine()
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.defaults.solver.nullspace_gain = 1.0  # type: ignore[misc]
    copy = pickle.loads(pickle.dumps(m))  # a worker's copy carries the tables
    assert copy.defaults == m.defaults and copy.defaults.solver.gains == (100.0,) * 6
