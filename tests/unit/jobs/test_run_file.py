"""Run files (``convert --config run.toml``): every key reaches its stage's settings, the command
line overrides the file, and a bad file is refused with its file, line and key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.jobs.convert import ConvertSettings
from redundpost.jobs.options import OPTIONS, read_run_file

SAMPLES = Path(__file__).resolve().parents[3] / "samples"

RUN = """\
[machine]
name = "kr10-rail"
tool = [0, 0, 120, 0, 0, 0]

[ipo]
clock_s = 0.012

[clik]
gains = [50, 50, 50, 40, 40, 40]
rail = "fixed=1500"

[output]
dialect = "linuxcnc"
chord_tol_mm = 0.004

[verdict]
path_tol_mm = 0.02

[input]
start_from_home = true
"""


def test_every_key_reaches_its_stage(tmp_path: Path) -> None:
    run = tmp_path / "run.toml"
    run.write_text(RUN, encoding="utf-8")
    values = read_run_file(run)
    machine = values.pop("machine_spec")
    s = ConvertSettings.build(machine, **values)
    assert s.machine.name == "kr10-rail"
    assert np.allclose(_flange_to_tcp_mm(s.machine), [0, 0, 120], atol=1e-9)
    assert s.solver.ipo_s == 0.012
    assert np.allclose(s.solver.gains, [50, 50, 50, 40, 40, 40])
    assert s.dialect == "linuxcnc"
    assert s.density.chord_tol_mm == 0.004
    assert s.verdict.path_tol_mm == 0.02
    assert s.inputs.start_from_home is True


def _flange_to_tcp_mm(machine) -> list[float]:
    """The TCP's offset from the flange frame in mm, by Pinocchio's own frame placements."""
    model = machine.model
    tcp, flange = model.frames[machine.tcp_fid], model.frames[model.getFrameId(machine.flange_frame)]
    assert tcp.parentJoint == flange.parentJoint
    offset = flange.placement.inverse() * tcp.placement
    return list(offset.translation * 1e3)


def test_each_option_has_one_place() -> None:
    places = [(o.table, o.key) for o in OPTIONS]
    names = [o.name for o in OPTIONS]
    assert len(set(places)) == len(places) and len(set(names)) == len(names)


def test_command_line_overrides_the_run_file(tmp_path: Path) -> None:
    run = tmp_path / "run.toml"
    run.write_text('[output]\ndialect = "linuxcnc"\n', encoding="utf-8")
    out_file, out_cli = tmp_path / "file.ngc", tmp_path / "cli.nc"
    r1 = CliRunner().invoke(main, ["convert", str(SAMPLES / "line.nc"), "-o", str(out_file), "--config", str(run), "-q"])
    r2 = CliRunner().invoke(main, ["convert", str(SAMPLES / "line.nc"), "-o", str(out_cli), "--config", str(run),
                                   "--dialect", "rs274-named", "-q"])
    assert r1.exit_code == 0, r1.output
    assert r2.exit_code == 0, r2.output
    # LinuxCNC's dialect writes inverse-time blocks (G93) in its letters; rs274-named its E1/A1.. words
    assert "G93" in out_file.read_text() and "E1=" not in out_file.read_text()
    assert "E1=" in out_cli.read_text() or "E1 =" in out_cli.read_text()


def _refused(tmp_path: Path, text: str) -> str:
    run = tmp_path / "bad.toml"
    run.write_text(text, encoding="utf-8")
    r = CliRunner().invoke(main, ["convert", str(SAMPLES / "line.nc"), "-o", str(tmp_path / "o.nc"),
                                  "--config", str(run), "-q"])
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "o.nc").exists()
    return r.output


def test_unknown_key_named_with_its_line(tmp_path: Path) -> None:
    out = _refused(tmp_path, "[output]\ndialect = \"krl\"\n\nchord_tol = 0.01\n")
    assert "bad.toml:4: [output] chord_tol: unknown key" in out
    assert "chord_tol_mm" in out  # the known keys are listed


def test_unknown_table_and_wrong_types(tmp_path: Path) -> None:
    assert "bad.toml:2: unknown table [outputs]" in _refused(tmp_path, "\n[outputs]\ndialect = \"krl\"\n")
    assert "bad.toml:2: [ipo] clock_s: must be a number, got 'fast'" in _refused(tmp_path, "[ipo]\nclock_s = \"fast\"\n")
    assert "[output] every: must be a whole number, got 2.5" in _refused(tmp_path, "[output]\nevery = 2.5\n")
    assert "[machine] tool: must be six numbers" in _refused(tmp_path, "[machine]\ntool = [0, 0, 120]\n")


def test_not_toml(tmp_path: Path) -> None:
    out = _refused(tmp_path, "[output\ndialect = 'krl'\n")
    assert "bad.toml: not a TOML file" in out and "line 1" in out


def test_values_pass_the_options_checks(tmp_path: Path) -> None:
    out = _refused(tmp_path, "[ipo]\nclock_s = -0.004\n")
    assert "0.004" in out  # the IPO clock check of the settings, as for --ipo -0.004
