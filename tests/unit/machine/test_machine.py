"""Machine description: the built-in kr500-rail against hand geometry, and bad machine files.

Expected values come from the joint table in shared/reference/robot-kr500-rail.md worked by hand
(not from running the code): links 0.5 / 1.3 / (1.025, -0.055) / 0.29 m, A1 axis at z 1.045 m.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import MachineError
from redundpost.machine.model import load_machine, resolve_machine_path

HOME = [0.0, -90.0, 90.0, 0.0, 0.0, 0.0]  # KUKA HOME, deg


@pytest.fixture(scope="module")
def m():
    return load_machine("kr500-rail")


def frame_pose(m, q: np.ndarray, frame: str) -> tuple[np.ndarray, tuple[float, float, float]]:
    """World pose of a URDF frame: position in mm and KUKA (A, B, C) in deg."""
    data = m.model.createData()
    pin.framesForwardKinematics(m.model, data, q)
    M = data.oMf[m.model.getFrameId(frame)]
    r, p, y = pin.rpy.matrixToRpy(M.rotation)
    return M.translation * 1000.0, (math.degrees(y), math.degrees(p), math.degrees(r))


def q_of(m, rail_mm: float, arm_deg: list[float]) -> np.ndarray:
    return m.from_output(np.array([rail_mm] + arm_deg))


def test_flange_at_home_is_the_kuka_check_value(m) -> None:
    # $FLANGE at HOME: X 1815, Y 0, Z 2290 mm, A 0, B 90, C 0 relative to the robot base (rail at 0).
    p, (a, b, c) = frame_pose(m, q_of(m, 0.0, HOME), "flange")
    np.testing.assert_allclose(p, [1815.0, 0.0, 2290.0], atol=1e-9)
    assert b == pytest.approx(90.0, abs=1e-6)
    # At the gimbal lock only A - C is defined; A = C = 0 means the frame is exactly Ry(90 deg).
    data = m.model.createData()
    pin.framesForwardKinematics(m.model, data, q_of(m, 0.0, HOME))
    R = data.oMf[m.model.getFrameId("flange")].rotation
    np.testing.assert_allclose(R, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-12)


def test_flange_with_a1_turned_90_deg(m) -> None:
    # A1 turns about -z: +90 deg maps the HOME flange point (1815, 0, 2290) to (0, -1815, 2290).
    p, _ = frame_pose(m, q_of(m, 0.0, [90.0, -90.0, 90.0, 0.0, 0.0, 0.0]), "flange")
    np.testing.assert_allclose(p, [0.0, -1815.0, 2290.0], atol=1e-9)


def test_flange_with_the_arm_stretched_up(m) -> None:
    # A2 = -90, A3 = 0: upper arm and forearm point up. Elbow (500, 0, 1045 + 1300); the forearm
    # offset (1025, 0, -55) turned by Ry(-90) is (55, 0, 1025); then 290 up to the flange:
    # (555, 0, 3660) mm, and the flange frame is Ry(-90) Ry(+90) = identity: A 0 B 0 C 0.
    p, abc = frame_pose(m, q_of(m, 0.0, [0.0, -90.0, 0.0, 0.0, 0.0, 0.0]), "flange")
    np.testing.assert_allclose(p, [555.0, 0.0, 3660.0], atol=1e-9)
    np.testing.assert_allclose(abc, [0.0, 0.0, 0.0], atol=1e-9)


def test_tcp_is_350_mm_out_of_the_flange_along_its_z(m) -> None:
    # At HOME the flange z points along +x: TCP at (1815 + 350, 0, 2290) in world.
    p, _ = frame_pose(m, q_of(m, 0.0, HOME), "tcp")
    np.testing.assert_allclose(p, [2165.0, 0.0, 2290.0], atol=1e-9)


def test_tcp_in_the_program_frame_at_home(m) -> None:
    # workpiece frame at world (1.0, -2.0, 0.6): the HOME TCP (2165, 0, 2290) mm is (1165, 2000, 1690).
    x, y, z, a, b, c = m.tcp_abc(q_of(m, 0.0, HOME))
    np.testing.assert_allclose([x, y, z], [1165.0, 2000.0, 1690.0], atol=1e-9)


@pytest.mark.parametrize("rail_mm", [0.0, 1234.5, 8000.0])
def test_rail_moves_the_tcp_by_exactly_its_displacement_along_x(m, rail_mm: float) -> None:
    arm = [31.0, -70.0, 110.0, 15.0, 40.0, -25.0]
    p0, R0 = m.fk(q_of(m, 0.0, arm))
    p1, R1 = m.fk(q_of(m, rail_mm, arm))
    np.testing.assert_allclose(p1 - p0, [rail_mm / 1000.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(R1, R0, atol=1e-15)


def test_axes_limits_and_speeds_from_the_reference(m) -> None:
    by = {a.name: a for a in m.axes}
    assert [a.name for a in m.axes] == ["E1", "A1", "A2", "A3", "A4", "A5", "A6"]
    assert by["E1"].kind == "prismatic" and by["E1"].upper - by["E1"].lower >= 8.0
    ranges = {"A1": (-185, 185), "A2": (-130, 20), "A3": (-100, 144), "A4": (-350, 350), "A5": (-120, 120),
              "A6": (-350, 350)}
    speeds = {"A1": 100, "A2": 79.5, "A3": 90, "A4": 90, "A5": 100, "A6": 163}
    for name, (lo, hi) in ranges.items():
        assert math.degrees(by[name].lower) == pytest.approx(lo)
        assert math.degrees(by[name].upper) == pytest.approx(hi)
        assert math.degrees(by[name].max_speed) == pytest.approx(speeds[name])
    assert m.ipo_s == 0.004


def test_output_mapping_applies_sign_and_offset(tmp_path: Path) -> None:
    folder = _copy_builtin(tmp_path)
    toml = folder / "kr500-rail.toml"
    text = toml.read_text().replace('name = "A6"\njoint = "a6"\nsign = 1\noffset = 0.0',
                                    'name = "A6"\njoint = "a6"\nsign = -1\noffset = 10.0')
    toml.write_text(text)
    m = load_machine(toml)
    q = np.zeros(7)
    q[6] = math.radians(5.0)
    assert m.to_output(q)[6] == pytest.approx(-5.0 + 10.0)
    np.testing.assert_allclose(m.from_output(m.to_output(q)), q, atol=1e-15)


def test_show_prints_axes_gains_ipo_and_home_pose() -> None:
    result = CliRunner().invoke(main, ["machine", "show", "kr500-rail"])
    assert result.exit_code == 0, result.output
    out = result.output
    for word in ("E1", "A6", "prismatic", "revolute", "4 ms", "K_phi=10", "tcp at home"):
        assert word in out
    # the jerk column: kr500-rail.toml gives E1 max_jerk = 20000 mm/s^3 and A1 3000 deg/s^3
    head = next(line for line in out.splitlines() if line.startswith("axis"))
    col = head.split().index("jerk")
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line[:2] in ("E1", "A1")}
    assert float(rows["E1"][col]) == 20000.0 and float(rows["A1"][col]) == 3000.0


def test_every_command_has_help_and_the_tool_a_version() -> None:
    runner = CliRunner()
    assert "0.1.0" in runner.invoke(main, ["--version"]).output
    for cmd in (["convert"], ["verify"], ["batch"], ["check"], ["tune"], ["machine", "show"], ["machine", "list"]):
        result = runner.invoke(main, cmd + ["--help"])
        assert result.exit_code == 0 and "Usage" in result.output, (cmd, result.output)


# --- bad machine files ---------------------------------------------------------------------


def _copy_builtin(tmp_path: Path) -> Path:
    src = resolve_machine_path("kr500-rail").parent
    folder = tmp_path / "cell"
    folder.mkdir()
    for name in ("kr500-rail.toml", "kr500-rail.urdf"):
        shutil.copy(src / name, folder / name)
    return folder


def _refused(path: Path, *words: str) -> None:
    result = CliRunner().invoke(main, ["machine", "show", str(path)])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output
    assert str(path) in lines[0] or path.name in lines[0]
    for w in words:
        assert w in lines[0], lines[0]


def test_missing_toml(tmp_path: Path) -> None:
    _refused(tmp_path / "nope.toml", "no such machine file")


def test_malformed_toml(tmp_path: Path) -> None:
    _refused(_edit(tmp_path, '[machine]\nname = "kr500-rail"', '[machine\nname = "kr500-rail"'), "malformed TOML")


def test_toml_missing_urdf(tmp_path: Path) -> None:
    _refused(_edit(tmp_path, 'urdf = "kr500-rail.urdf"', ""), "urdf", "required key is missing")


def test_urdf_file_missing(tmp_path: Path) -> None:
    folder = _copy_builtin(tmp_path)
    (folder / "kr500-rail.urdf").unlink()
    _refused(folder / "kr500-rail.toml", "cannot read URDF")


def test_malformed_urdf(tmp_path: Path) -> None:
    folder = _copy_builtin(tmp_path)
    (folder / "kr500-rail.urdf").write_text("<robot name='x'><link name='a'></robot")
    result = CliRunner().invoke(main, ["machine", "show", str(folder / "kr500-rail.toml")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "malformed URDF" in result.output and "kr500-rail.urdf" in result.output


def test_axis_naming_a_joint_that_does_not_exist(tmp_path: Path) -> None:
    _refused(_edit(tmp_path, 'joint = "a3"', 'joint = "a33"'), "a33", "no movable joint")


def test_unknown_tcp_frame(tmp_path: Path) -> None:
    with pytest.raises(MachineError, match="no link 'spindle'"):
        load_machine(_edit(tmp_path, 'tcp_frame = "tcp"', 'tcp_frame = "spindle"'))


def _edit(tmp_path: Path, old: str, new: str) -> Path:
    """The built-in machine copied to tmp_path with the first ``old`` replaced by ``new``."""
    toml = _copy_builtin(tmp_path) / "kr500-rail.toml"
    text = toml.read_text()
    assert old in text, old
    toml.write_text(text.replace(old, new, 1))
    return toml


@pytest.mark.parametrize("old, new, words", [
    ("nullspace_gain = 2.0", "nullspace_gain = nan", ["nullspace_gain", "finite", "nan"]),
    ("damping_max = 0.05", "damping_max = inf", ["damping_max", "finite", "inf"]),
    ("clock_s = 0.004", "clock_s = -inf", ["clock_s", "finite"]),
    ("acceleration_mm_s2 = 2000.0", "acceleration_mm_s2 = nan", ["acceleration_mm_s2", "finite"]),
    ("offset = 0.0", "offset = nan", ["offset", "finite"]),
    ("home = 1000.0", "home = nan", ["home", "finite"]),
    ("max = 8500.0", "max = inf", ["max", "finite"]),
    ("nullspace_gain = 2.0", "nullspace_gain = -0.5", ["nullspace_gain", ">= 0", "-0.5"]),
    ("damping_max = 0.05", "damping_max = -1", ["damping_max", ">= 0"]),
    ("manipulability_threshold = 0.02", "manipulability_threshold = -0.02", ["manipulability_threshold", ">= 0"]),
    ("corner_angle_deg = 3.0", "corner_angle_deg = 180", ["corner_angle_deg", "[0, 180)", "180"]),
    ("corner_angle_deg = 3.0", "corner_angle_deg = -1", ["corner_angle_deg", ">= 0"]),
    ("max_error_mm = 1.0", "max_error_mm = 0", ["max_error_mm", "positive"]),
    ("gains = [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]", "gains = [100.0, 100.0, 100.0, nan, 100.0, 100.0]",
     ["gains", "K_phi", "positive finite", "nan"]),
    ("gains = [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]", "gains = [100.0, 0, 100.0, 100.0, 100.0, 100.0]",
     ["gains", "K_y", "positive finite"]),
    ("gains = [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]", "gains = [100.0, 100.0, -3, 100.0, 100.0, 100.0]",
     ["gains", "K_z"]),
    ("weight = 0.1", "weight = 0", ["weight", "positive"]),
    ("max_speed = 2500.0", "max_speed = 0", ["E1", "max_speed", "positive"]),
    ("max_speed = 2500.0", "max_speed = -5", ["E1", "max_speed", "-5 mm/s"]),
    ("max = 8500.0", "max = -10.0", ["E1", "min < max", "mm"]),
])
def test_numbers_must_be_finite_and_in_range(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    _refused(_edit(tmp_path, old, new), *words)


def test_range_edges_are_accepted(tmp_path: Path) -> None:
    toml = _edit(tmp_path, "nullspace_gain = 2.0", "nullspace_gain = 0.0\ndamping_max = 0\nmanipulability_threshold = 0")
    text = toml.read_text().replace("manipulability_threshold = 0.02", "").replace("damping_max = 0.05", "")
    text = text.replace("corner_angle_deg = 3.0", "corner_angle_deg = 0.0").replace("home = 1000.0", "home = 8500")
    text = text.replace("home = 90.0", "home = -185.0")
    toml.write_text(text)
    m = load_machine(toml)
    assert m.defaults.solver.nullspace_gain == 0.0 and m.defaults.solver.damping_max == 0.0 and m.defaults.path.corner_angle == 0.0
    assert m.axes[0].home == pytest.approx(8.5) and math.degrees(m.axes[1].home) == pytest.approx(-185.0)


@pytest.mark.parametrize("old, new, words", [
    ("clock_s = 0.004", "clok = 0.004", ["[ipo]", "unknown key", "'clok'", "known: clock_s"]),
    ("[ipo]", "[ipoo]", ["unknown table", "'ipoo'", "[machine]", "[ipo]", "[[axes]]"]),
    ("[machine]\n", "speed = 3\n[machine]\n", ["unknown table", "'speed'"]),
    ("damping_max = 0.05", "damping_max = 0.05\ndampnig = 1", ["[clik]", "'dampnig'", "nullspace_gain"]),
    ("corner_angle_deg = 3.0", "corner_angle = 3.0", ["[path]", "'corner_angle'", "corner_angle_deg"]),
    ('tcp_frame = "tcp"', 'tcp_frame = "tcp"\ntcp = "tcp"', ["[machine]", "'tcp'", "tcp_frame"]),
    ("home = 90.0", "home = 90.0\nprefered = 90.0", ["[axes 2]", "unknown key", "'prefered'", "known:",
                                                    "preferred", "max_speed"]),
])
def test_unknown_keys_and_tables_are_refused(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    _refused(_edit(tmp_path, old, new), *words)


@pytest.mark.parametrize("old, new, words", [
    ("home = 1000.0", "home = 99999", ["E1", "home = 99999 mm", "outside", "[0, 8500] mm"]),
    ("home = 1000.0", "home = -0.5", ["E1", "home = -0.5 mm", "[0, 8500] mm"]),
    ("home = 90.0", "home = 185.5", ["A1", "home = 185.5 deg", "[-185, 185] deg"]),
    ("preferred = -60.0", "preferred = 30.0", ["A2", "preferred = 30 deg", "outside", "[-130, 20] deg"]),
])
def test_home_and_preferred_outside_the_axis_range(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    _refused(_edit(tmp_path, old, new), *words)


@pytest.mark.parametrize("name, words", [
    ("E 1", ["'E 1'", "upper-case word"]),
    ("e1", ["'e1'", "upper-case word"]),
    ("1E", ["'1E'", "upper-case word"]),
    ("", ["''", "upper-case word"]),
    ("E-1", ["'E-1'", "upper-case word"]),
    ("E1=", ["'E1='", "upper-case word"]),
])
def test_axis_names_must_be_upper_case_words(tmp_path: Path, name: str, words: list[str]) -> None:
    _refused(_edit(tmp_path, 'name = "E1"', f'name = "{name}"'), "[axes 1] name", *words)


@pytest.mark.parametrize("name", ["G", "F", "N", "D"])
def test_rs274_named_refuses_gcode_letters_as_axis_names(tmp_path: Path, name: str) -> None:
    """The reservation belongs to the dialect: the machine loads, converting to rs274-named is refused."""
    toml = _edit(tmp_path, 'name = "E1"', f'name = "{name}"')
    assert load_machine(toml).axes[0].name == name
    src = tmp_path / "p.nc"
    src.write_text("G90 G94\nG1 X0 Y0 Z0 A0 B90 C0 F1000\nM30\n")
    result = CliRunner().invoke(main, ["convert", str(src), "--machine", str(toml), "-o", str(tmp_path / "o.nc")])
    assert result.exit_code == 2, result.output
    line = result.output.strip().splitlines()[-1]
    for w in ("[axes 1] name", f"'{name}'", "G-code word", "rs274-named", "reader"):
        assert w in line, line
    assert not (tmp_path / "o.nc").exists()


def test_good_axis_names_are_accepted(tmp_path: Path) -> None:
    toml = _edit(tmp_path, 'name = "E1"', 'name = "RAIL_E1"')
    toml.write_text(toml.read_text().replace('name = "A6"', 'name = "X"'))
    assert [a.name for a in load_machine(toml).axes] == ["RAIL_E1", "A1", "A2", "A3", "A4", "A5", "X"]


def test_axis_names_must_be_unique(tmp_path: Path) -> None:
    _refused(_edit(tmp_path, 'name = "A2"', 'name = "A1"'), "name used twice", "A1")


def test_machine_path_is_a_folder(tmp_path: Path) -> None:
    _refused(tmp_path, "is a folder", "not a machine TOML file")
    result = CliRunner().invoke(main, ["convert", "x.nc", "--machine", str(tmp_path)])
    assert "is a folder" in result.output and "no such machine file" not in result.output


def test_malformed_urdf_prints_no_parser_noise_on_stderr(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    folder = _copy_builtin(tmp_path)
    (folder / "kr500-rail.urdf").write_text("<robot name='x'><link name='a'></robot")
    print("before", file=sys.stderr, flush=True)
    with pytest.raises(MachineError, match="malformed URDF"):
        load_machine(folder / "kr500-rail.toml")
    print("after", file=sys.stderr, flush=True)
    err = capfd.readouterr().err
    assert "urdfdom" not in err and "at line" not in err and "XML_ERROR" not in err
    assert err.split() == ["before", "after"]  # fd 2 is restored after the parse


@pytest.mark.parametrize("old, new, words", [
    ("max_acceleration = 2000.0", "max_acceleration = -5.0", ["E1", "max_acceleration", "positive"]),
    ('dialect = "rs274-named"', 'dialect = "rs274-named"\nmin_block_s = -0.001', ["[output] min_block_s", ">= 0"]),
    ('dialect = "rs274-named"', 'dialect = "rs274-named"\nmin_block = 0.003', ["[output]", "'min_block'",
                                                                              "min_block_s"]),
])
def test_output_and_acceleration_keys_are_checked(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    _refused(_edit(tmp_path, old, new), *words)


def test_acceleration_defaults_to_full_speed_in_half_a_second(tmp_path: Path) -> None:
    m = load_machine(_edit(tmp_path, "max_acceleration = 2000.0", ""))
    assert m.axes[0].max_acc == pytest.approx(2 * 2.5)  # 2 * 2500 mm/s per s, in m/s^2
    assert m.axes[1].max_acc == pytest.approx(math.radians(300.0))


def test_jerk_defaults_to_the_acceleration_over_a_tenth_of_a_second(tmp_path: Path) -> None:
    # without max_jerk: max_acceleration / 0.1 s; E1's 2000 mm/s^2 -> 20000 mm/s^3 = 20 m/s^3, A1's
    # 300 deg/s^2 -> 3000 deg/s^3; a given value is taken as written (E1 5000 mm/s^3 = 5 m/s^3)
    m = load_machine(_edit(tmp_path, "max_jerk = 20000.0", ""))
    assert m.axes[0].jerk_limit == pytest.approx(20.0)
    (tmp_path / "given").mkdir()
    toml = _edit(tmp_path / "given", "max_jerk = 20000.0", "max_jerk = 5000.0")
    toml.write_text(toml.read_text().replace("max_jerk = 3000.0", "", 1))
    m = load_machine(toml)
    assert m.axes[0].jerk_limit == pytest.approx(5.0) and m.axes[1].jerk_limit == pytest.approx(math.radians(3000.0))


@pytest.mark.parametrize("new, words", [("max_jerk = -1.0", ["E1", "max_jerk", "positive"]),
                                        ("max_jerk = 1e13", ["E1", "max_jerk", "between", "mm/s^3"]),
                                        ("max_jerk = 0.0", ["E1", "max_jerk", "positive"])])
def test_jerk_key_is_checked(tmp_path: Path, new: str, words: list[str]) -> None:
    _refused(_edit(tmp_path, "max_jerk = 20000.0", new), *words)


@pytest.mark.parametrize("old, new, words", [
    ('dialect = "rs274-named"', 'dialect = "sinumerik"', ["[output] dialect", "'sinumerik'", "known:"]),
    ("[output.linuxcnc]", "[output.linuxcnc]\nletter = 3", ["[output.linuxcnc]", "'letter'", "letters"]),
    ('letters = "XABCUVW"', 'letters = "XABCUVX"', ["[output.linuxcnc] letters", "distinct"]),
    ("[output.linuxcnc]", "[output.haas]\n[output.linuxcnc]", ["[output.haas]", "no such dialect"]),
])
def test_dialect_settings_are_checked_when_converting(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    toml = _edit(tmp_path, old, new)
    src = tmp_path / "p.nc"
    src.write_text("G90 G94\nG1 X0 Y0 Z0 A90 B0 C180 F1000\nG1 X10\nM30\n")
    result = CliRunner().invoke(main, ["convert", str(src), "--machine", str(toml), "--dialect", "linuxcnc",
                                       "-o", str(tmp_path / "o.ngc")] if "letter" in old + new else
                                ["convert", str(src), "--machine", str(toml), "-o", str(tmp_path / "o.nc")])
    assert result.exit_code == 2, result.output
    line = result.output.strip().splitlines()[-1]
    for w in words:
        assert w in line, line


def test_more_joints_than_the_kernels_take_is_refused_by_name(tmp_path: Path) -> None:
    """A URDF chain of 65 revolute joints: one more than the compiled kernels' fixed work arrays
    (RP_MAX_JOINTS in native/rp.h, the same number as MAX_JOINTS) hold: refused when loaded."""
    from redundpost.machine.model import MAX_JOINTS

    rp_h = (Path(__file__).resolve().parents[3] / "redundpost" / "native" / "rp.h").read_text()
    assert f"#define RP_MAX_JOINTS {MAX_JOINTS}\n" in rp_h
    n = MAX_JOINTS + 1
    links = "".join(f'<link name="l{i}"/>' for i in range(n + 1))
    joints = "".join(f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
                     f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" '
                     f'velocity="1"/></joint>' for i in range(n))
    (tmp_path / "long.urdf").write_text(f'<robot name="long">{links}{joints}</robot>')
    axes = "".join(f'[[axes]]\nname = "J{i}"\njoint = "j{i}"\n' for i in range(n))
    toml = tmp_path / "long.toml"
    toml.write_text(f'[machine]\nname = "long"\nurdf = "long.urdf"\ntcp_frame = "l{n}"\n{axes}')
    _refused(toml, "65 joint coordinates", "at most 64")
