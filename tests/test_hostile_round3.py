"""Careless and hostile input, round 3: degenerate time laws, clashing batch names, inputs that are
not regular files, lines without end, orphaned workers, and outputs that cannot be written. Each
is one clean error (the place named, no traceback) or a correct run."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main
from variants import builtin_variant

REPO = Path(__file__).resolve().parents[1]
# one 1500 mm line along the rail after the start pose (line 3 is the move)
LINE_1500 = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 X3000 F6000\nM30\n"
# a 30 deg turn of the tool in place (line 3) after the start pose
TURN_30 = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 A30 F6000\nM30\n"


def _run(args: list[str]):
    res = CliRunner().invoke(main, args)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output
    return res


def _program(tmp_path: Path, text: str = LINE_1500, name: str = "p.nc") -> Path:
    src = tmp_path / name
    src.write_text(text)
    return src


# --- degenerate time laws ------------------------------------------------------------------------

@pytest.mark.parametrize("jerk", ["1e-300", "1e-100", "1e-60", "1e-40"])
def test_a_tiny_path_jerk_is_a_located_error_not_a_lost_line(tmp_path, jerk):
    src = _program(tmp_path)
    out = tmp_path / "o.nc"
    res = _run(["convert", str(src), "-o", str(out), "--path-jerk", jerk, "-q"])
    # the move on line 3 cannot be planned (or not within what can be sampled): exit 2 there
    assert res.exit_code == 2 and f"{src}:3:1: " in res.output, res.output
    assert not out.exists()


@pytest.mark.parametrize("edits, text", [
    ({"corner_angle_deg = 3.0": "corner_angle_deg = 3.0\njerk_mm_s3 = 1e-300\ns_curve = true"}, LINE_1500),
    ({"corner_angle_deg = 3.0": "corner_angle_deg = 3.0\njerk_mm_s3 = 1e-300\ns_curve = true"}, TURN_30),
    ({"acceleration_mm_s2 = 2000.0": "acceleration_mm_s2 = 1e-300"}, LINE_1500),
    ({"acceleration_mm_s2 = 2000.0": "acceleration_mm_s2 = 1e-300",
      "corner_angle_deg = 3.0": "corner_angle_deg = 3.0\ns_curve = true"}, LINE_1500),
    ({"orientation_acceleration_deg_s2 = 300.0": "orientation_acceleration_deg_s2 = 1e-300",
      "corner_angle_deg = 3.0": "corner_angle_deg = 3.0\ns_curve = true"}, TURN_30),
    ({"orientation_speed_deg_s = 30.0": "orientation_speed_deg_s = 1e-300"}, TURN_30),
])
def test_degenerate_time_law_limits_of_a_machine_are_located_errors(tmp_path, edits, text):
    machine = builtin_variant(tmp_path, edits)
    src = _program(tmp_path, text)
    out = tmp_path / "o.nc"
    for args in (["convert", str(src), "-o", str(out), "-q"], ["check", str(src)]):
        res = _run([*args, "--machine", str(machine)])
        assert res.exit_code == 2 and f"{src}:3:1: " in res.output, (args, res.output)
    assert not out.exists()


def test_a_zero_time_profile_names_the_block_and_the_limits(tmp_path):
    src = _program(tmp_path)
    res = _run(["convert", str(src), "-o", str(tmp_path / "o.nc"), "--path-jerk", "1e-300"])
    assert res.exit_code == 2
    # the block's length as programmed (1500 mm) and the jerk given, in the user's units
    assert "1500 mm" in res.output and "path jerk 1e-300 mm/s^3" in res.output, res.output


def test_a_written_program_short_of_the_programmed_end_never_passes(tmp_path, monkeypatch):
    # the time law's own guard switched off: the 1500 mm line is sampled as no motion at all, and
    # the verdict alone must see that the written program ends where it started
    from redundpost.path import sampler

    monkeypatch.setattr(sampler, "_check_covered", lambda *args: None, raising=False)
    src = _program(tmp_path)
    out, report = tmp_path / "o.nc", tmp_path / "o.json"
    res = _run(["convert", str(src), "-o", str(out), "--report", str(report), "--path-jerk", "1e-300", "-q"])
    assert res.exit_code == 1, res.output
    verdict = json.loads(report.read_text())["verdict"]
    assert not verdict["ok"]
    missing = [p for p in verdict["problems"] if "programmed end" in p]
    assert missing and re.search(r"ends 1500(\.\d+)? mm", missing[0]), verdict["problems"]


# --- batch output names after the dialect's transformations --------------------------------------

@pytest.mark.parametrize("sources, shown", [
    # both become the KRL identifier wing_edge (and, as twins, wing_edge_nc)
    (["wing-edge.nc", "wing_edge.nc"], "wing_edge_nc.src"),
    # KRL module names are cut to 20 characters: both are a_very_long_program_
    (["a_very_long_program_name_one.nc", "a_very_long_program_name_two.nc"], "a_very_long_program_.src"),
])
def test_krl_batch_names_that_meet_after_the_dialect_fail_before_converting(tmp_path, sources, shown):
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    for name in sources:
        _program(indir, LINE_1500, name)
    res = _run(["batch", str(indir), "-o", str(outdir), "--dialect", "krl", "-j", "1"])
    assert res.exit_code == 2, res.output
    assert all(name in res.output for name in sources) and shown in res.output, res.output
    assert not outdir.exists() or not any(outdir.rglob("*")), "nothing may be converted"


def test_krl_batch_names_differ_as_the_controller_compares_them(tmp_path):
    from redundpost.jobs.batch import output_names

    indir, outdir = tmp_path / "in", tmp_path / "out"
    # Wing/wing differ only in case (KRL and the controller's file system ignore it); part_001.src
    # is the name of part.src's first motion module
    files = [indir / n for n in ("Wing.nc", "wing.ngc", "part.nc", "part_001.nc")]
    names = output_names(indir, outdir, files, "krl")
    programs = [names[f][0].name for f in files]
    keys = [p.casefold() for p in programs]
    assert len(set(keys)) == 4, programs
    stems = {k[:-len(".src")] for k in keys}
    assert not any(k[:-len(".src")].rsplit("_", 1)[0] in stems and re.fullmatch(r".+_\d{3}", k[:-len(".src")])
                   for k in keys), programs
    reports = [names[f][1] for f in files]
    assert len(set(reports)) == 4
