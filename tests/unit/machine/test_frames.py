"""Tool and base frames: machine TOML keys flange_frame / tool / base, --tool / --base overrides.

Expected poses are composed here from the flange frame's FK (Pinocchio) and elementary rotations.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from redundpost.errors import MachineError, UsageError
from redundpost.machine.model import load_machine
from test_machine import _edit


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _flange_world(m, q: np.ndarray) -> pin.SE3:
    data = m.model.createData()
    pin.framesForwardKinematics(m.model, data, q)
    return data.oMf[m.model.getFrameId("flange")]


def test_builtin_tool_and_base_are_the_urdf_frames() -> None:
    m = load_machine()
    assert m.tool == pytest.approx((0, 0, 350, 0, 0, 0), abs=1e-9)  # the spindle link, 350 mm out of the flange
    assert m.base == pytest.approx((1000, -2000, 600, 0, 0, 0), abs=1e-9)  # the workpiece link


def test_tool_override_places_the_tcp_on_the_flange() -> None:
    m = load_machine(tool="10,-20,300,90,0,0")
    q = m.q_home
    F = _flange_world(m, q)
    p_want = F.rotation @ np.array([0.010, -0.020, 0.300]) + F.translation  # world
    R_want = F.rotation @ _rz(math.pi / 2)
    p, R = m.fk(q)  # program frame = world shifted by the base (no rotation)
    assert p + np.array([1.0, -2.0, 0.6]) == pytest.approx(p_want, abs=1e-12)
    assert np.allclose(R, R_want, atol=1e-12)
    assert m.tool == pytest.approx((10, -20, 300, 90, 0, 0), abs=1e-9)


def test_base_override_moves_the_program_frame() -> None:
    a, b = load_machine(), load_machine(base="1000,-2000,600,30,0,0")
    q = a.q_home
    pa, Ra = a.fk(q)
    pb, Rb = b.fk(q)
    R = _rz(math.radians(30))
    assert pb == pytest.approx(R.T @ pa, abs=1e-12)  # same world point seen from a frame turned by A 30
    assert np.allclose(Rb, R.T @ Ra, atol=1e-12)


@pytest.mark.parametrize("value", ["1,2,3", "0,0,nan,0,0,0", "0,0,inf,0,0,0", "a,b,c,d,e,f", "1,2,3,4,5,6,7"])
def test_bad_override_values(value: str) -> None:
    with pytest.raises(UsageError) as err:
        load_machine(tool=value)
    assert "--tool" in str(err.value) and "six finite numbers" in str(err.value)


@pytest.mark.parametrize("old, new, words", [
    ('program_frame = "workpiece"', 'program_frame = "workpiece"\nbase = [0, 0, 0, 0, 0, 0]', ["base", "program_frame"]),
    ('tcp_frame = "tcp"', 'tcp_frame = "tcp"\ntool = [0, 0, 350, 0, 0, 0]', ["tool", "tcp_frame", "exclude"]),
    ('flange_frame = "flange"', 'flange_frame = "flange"\ntool = [0, 0, 350]', None),
    ('program_frame = "workpiece"', 'base = [1, 2, nan, 0, 0, 0]', ["base", "six finite numbers"]),
    ('flange_frame = "flange"', '# no flange_frame:', None),
])
def test_toml_frame_errors(tmp_path: Path, old: str, new: str, words: list[str] | None) -> None:
    path = _edit(tmp_path, old, new)
    if words is None and "tool = [0, 0, 350]" not in new:  # dropping flange_frame keeps the old tcp_frame form
        m = load_machine(path)
        assert m.tool is None
        with pytest.raises(UsageError):
            load_machine(path, tool="0,0,300,0,0,0")
        return
    with pytest.raises(MachineError) as err:
        load_machine(path)
    for word in words or ["tool"]:
        assert word in str(err.value)


def test_new_keys_replace_the_old(tmp_path: Path) -> None:
    path = _edit(tmp_path, 'tcp_frame = "tcp"', 'tool = [0, 0, 350, 0, 0, 0]')
    path.write_text(path.read_text().replace('program_frame = "workpiece"', 'base = [1000, -2000, 600, 0, 0, 0]'))
    new, old = load_machine(path), load_machine()
    assert np.allclose(new.fk(old.q_home)[0], old.fk(old.q_home)[0], atol=1e-15)


def test_cli_show_and_bad_value_exit_2() -> None:
    show = subprocess.run([sys.executable, "-m", "redundpost.cli", "machine", "show", "--help"], capture_output=True)
    assert show.returncode == 0
    out = subprocess.run([sys.executable, "-m", "redundpost.cli", "machine", "show"], capture_output=True, text=True)
    assert "tool      X 0.0000 Y 0.0000 Z 350.0000 mm" in out.stdout
    assert "base      X 1000.0000 Y -2000.0000 Z 600.0000 mm" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "redundpost.cli", "convert", "x.nc", "--tool", "1,2"],
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == ["redundpost: error: --tool: expected six finite numbers X,Y,Z,A,B,C "
                                                "(mm, deg), got '1,2'"]


def _joint_rows(path: Path, m) -> np.ndarray:
    import re
    rows = []
    for line in path.read_text().splitlines():
        words = dict(re.findall(r"\b([A-Z]\d)=(-?\d+\.\d+)", line))
        if line.startswith("N") and len(words) == len(m.axes):
            rows.append(m.from_output(np.array([float(words[a.name]) for a in m.axes])))
    return np.array(rows)


def test_tool_override_takes_effect_on_a_machine_with_its_own_tool(tmp_path: Path) -> None:
    """kr10-rail's TOML has a tool (150 mm); --tool must replace it, not return the frame made from it."""
    from click.testing import CliRunner
    from redundpost.cli import main
    src = tmp_path / "line.nc"
    src.write_text("G90 G21 G94\nN10 G0 X0 Y0 Z20 A90 B0 C180\nN20 G1 X100 F3000\nM30\n")
    outs = {}
    for tool in ("0,0,200,0,0,0", "30,0,180,0,0,0"):
        out = tmp_path / f"{tool.replace(',', '_')}.nc"
        run = CliRunner().invoke(main, ["convert", str(src), "--machine", "kr10-rail", "--tool", tool,
                                        "-o", str(out), "-q"])
        assert run.exit_code == 0, run.output
        outs[tool] = out
    texts = [o.read_text().split("\n", 2)[2] for o in outs.values()]  # past the version and source lines
    assert texts[0] != texts[1]
    # Independent FK: the URDF's flange from Pinocchio, the tool composed here by hand, the base
    # of kr10-rail.toml (X 500 Y -700 Z 650, no rotation) subtracted.
    plain = load_machine("kr10-rail")
    R_prog = _rz(math.pi / 2) @ np.diag([1.0, -1.0, -1.0])  # A 90 B 0 C 180: Rz(90) Rx(180)
    for tool, out in outs.items():
        t = np.array([float(v) for v in tool.split(",")[:3]]) / 1000.0
        rows = _joint_rows(out, plain)
        assert len(rows) > 10
        for q, x_mm in ((rows[0], 0.0), (rows[-1], 100.0)):
            F = _flange_world(plain, q)
            p = F.rotation @ t + F.translation - np.array([0.5, -0.7, 0.65])
            assert p * 1000.0 == pytest.approx([x_mm, 0.0, 20.0], abs=0.01)
            assert np.allclose(F.rotation, R_prog, atol=1e-6)


def test_a_frame_the_machine_adds_must_be_new(tmp_path: Path) -> None:
    """A URDF that already has a link named like the TCP frame redundpost adds is refused, not reused."""
    toml = Path(load_machine("kr10-rail").toml_path)
    urdf = toml.with_suffix(".urdf").read_text()
    link = '<link name="flange+tool"/><joint name="extra" type="fixed"><parent link="flange"/>' \
           '<child link="flange+tool"/><origin xyz="0 0 0.5"/></joint></robot>'
    (tmp_path / "cell.urdf").write_text(urdf.replace("</robot>", link))
    (tmp_path / "cell.toml").write_text(toml.read_text().replace('urdf = "kr10-rail.urdf"', 'urdf = "cell.urdf"'))
    with pytest.raises(MachineError) as err:
        load_machine(tmp_path / "cell.toml")
    assert "flange+tool" in str(err.value) and "new" in str(err.value)


@pytest.mark.parametrize("dialect, ext, comment", [("rs274-named", "nc", "({})"), ("linuxcnc", "ngc", "({})"),
                                                   ("krl", "src", ";{}")])
def test_header_records_tool_and_base_and_verify_reads_them(tmp_path: Path, dialect: str, ext: str,
                                                            comment: str) -> None:
    from click.testing import CliRunner
    from redundpost.cli import main
    src = tmp_path / "line.nc"
    src.write_text("G90 G21 G94\nN10 G0 X0 Y0 Z20 A90 B0 C180\nN20 G1 X100 F3000\nM30\n")
    out = tmp_path / f"line_joint.{ext}"
    frames = ["--tool", "0,0,200,0,0,0", "--base", "400,-700,650,0,0,10"]
    run = CliRunner().invoke(main, ["convert", str(src), "--machine", "kr10-rail", "--dialect", dialect,
                                    "-o", str(out), "-q"] + frames)
    assert run.exit_code == 0, run.output
    head = out.read_text().splitlines()[:20]
    assert comment.format("tool: --tool 0,0,200,0,0,0") in head
    assert comment.format("base: --base 400,-700,650,0,0,10") in head
    base = ["verify", str(out), "--against", str(src), "--machine", "kr10-rail"]
    ok = CliRunner().invoke(main, base)  # the frames from the header
    assert ok.exit_code == 0 and ": PASS:" in ok.output, ok.output
    # the same poses written otherwise (A 360 is A 0) are the same frames
    same = CliRunner().invoke(main, base + ["--tool", "0,0,200.0,360,0,0", "--base", "400,-700,650,0,0,10"])
    assert same.exit_code == 0, same.output
    other = CliRunner().invoke(main, base + ["--tool", "0,0,150,0,0,0"])
    assert other.exit_code == 2
    assert "converted with --tool 0,0,200,0,0,0 (its header), checked with tool 0,0,150,0,0,0" in other.output


def test_no_frame_lines_without_the_options(tmp_path: Path) -> None:
    """The header has tool and base lines only for a run given --tool / --base (the goldens keep
    their bytes); verify's own option then stays in force."""
    from click.testing import CliRunner
    from redundpost.cli import main
    src = tmp_path / "line.nc"
    src.write_text("G90 G21 G94\nN10 G0 X0 Y0 Z20 A90 B0 C180\nN20 G1 X100 F3000\nM30\n")
    out = tmp_path / "line.joint.nc"
    assert CliRunner().invoke(main, ["convert", str(src), "--machine", "kr10-rail", "-o", str(out), "-q"]).exit_code == 0
    assert not [ln for ln in out.read_text().splitlines() if ln.startswith(("(tool:", "(base:"))]
    moved = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--machine", "kr10-rail",
                                      "--tool", "0,0,170,0,0,0"])
    assert moved.exit_code == 1 and ": FAIL:" in moved.output  # measured with another TCP, 20 mm off
