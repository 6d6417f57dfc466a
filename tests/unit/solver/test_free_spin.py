"""Free spin (--free-spin, orientation error form ``axis``): the 5-D task of position + tool axis.

Expected values by hand: the program below keeps the tool pointing straight down (A B0 C180:
R = Rz(A) Rx(180), whose z column is (0, 0, -1) for every A) on the line y = 0, z = 50 mm, while
it asks the tool to turn about its own axis by 90 deg per block, two whole turns. With the spin
fixed that drives A6 past its 350 deg limit; with the spin free, the redundancy leaves it alone.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost import dialects
from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.solver import kernels as kern

SPIN = """(the tool turns about its own axis by 90 deg per block while it moves: 2 full turns)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
""" + "".join(f"N{30 + 10 * k} G1 X{100 * (k + 1)} A{a}{' F3000' if k == 0 else ''}\n"
              for k, a in enumerate([180, -90, 0, 90, 180, -90, 0, 90, 180])) + "N120 M30\n"


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


@pytest.fixture(scope="module")
def spin_program(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spin") / "spin.nc"
    path.write_text(SPIN)
    return path


def test_fixed_spin_runs_a6_into_its_limit(spin_program, tmp_path):
    res = CliRunner().invoke(main, ["convert", str(spin_program), "-o", str(tmp_path / "o.nc"), "-q"])
    assert res.exit_code == 1
    assert "A6 position" in res.output and "beyond its limit" in res.output
    assert not (tmp_path / "o.nc").exists()


def test_free_spin_converts_and_follows_position_and_tool_axis(spin_program, tmp_path, machine):
    out, rep = tmp_path / "f.nc", tmp_path / "f.json"
    res = CliRunner().invoke(main, ["convert", str(spin_program), "-o", str(out), "--report", str(rep),
                                    "--free-spin", "-q"])
    assert res.exit_code == 0, res.output
    blocks = list(dialects.get("rs274-named").read_blocks(out, machine))
    q = machine.from_output(np.stack([b.values for b in blocks]))
    p, R = machine.fk_batch(q)
    # on the programmed line, by hand: y = 0, z = 50 mm, 0 <= x <= 900 mm
    assert np.max(np.abs(p[:, 1])) < 1e-5 and np.max(np.abs(p[:, 2] - 0.05)) < 1e-5
    assert p[:, 0].min() > -1e-5 and p[:, 0].max() < 0.9 + 1e-5
    # the tool axis straight down: angle to (0, 0, -1)
    axis_err = np.degrees(np.arccos(np.clip(-R[:, 2, 2], -1.0, 1.0)))
    assert axis_err.max() < 0.01
    # and the spin did not follow the program's two turns: A6 stays well inside its range
    a6 = next(a for a in machine.axes if a.name == "A6")
    assert np.degrees(np.abs(q[:, a6.q_index])).max() < 180.0
    import json

    report = json.loads(rep.read_text())
    assert report["free_spin"]["tool_axis_deg"]["max"] < 0.01
    assert report["free_spin"]["spin_deg"]["max"] - report["free_spin"]["spin_deg"]["min"] > 90.0
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(spin_program)])
    assert res.exit_code == 0, res.output


def test_verify_of_a_free_spin_program_still_checks_the_tool_axis(spin_program, tmp_path, machine):
    out = tmp_path / "f.nc"
    assert CliRunner().invoke(main, ["convert", str(spin_program), "-o", str(out), "--free-spin", "-q"]).exit_code == 0
    lines = out.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("N") and " G1 " in line) + 500
    # tilt one block's A5 by 0.1 deg: the tool axis leaves the programmed one by about that much
    words = lines[k].split()
    words = [f"A5={float(w[3:]) + 0.1:.5f}" if w.startswith("A5=") else w for w in words]
    lines[k] = " ".join(words)
    bad = tmp_path / "bad.nc"
    bad.write_text("\n".join(lines) + "\n")
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(spin_program)])
    assert res.exit_code == 1
    assert "FAIL" in res.output


@pytest.mark.parametrize("b, a", [((0, 0, 1), (0, 0, 1)), ((0, 0, 1), (1, 0, 0)), ((1, 0, 0), (0, 0, -1)),
                                  ((0, 0, 1), (0, 0, -1))])
def test_axis_rotation_takes_b_onto_a(b, a):
    w = np.empty(3)
    kern.axis_rotation(*map(float, b), *map(float, a), w)
    angle = np.linalg.norm(w)
    b, a = np.array(b, float), np.array(a, float)
    assert angle == pytest.approx(math.acos(np.clip(a @ b, -1, 1)), abs=1e-12)
    if angle > 0:
        k = w / angle
        assert abs(k @ b) < 1e-12  # perpendicular to b: no spin about it
        rotated = b * math.cos(angle) + np.cross(k, b) * math.sin(angle) + k * (k @ b) * (1 - math.cos(angle))
        np.testing.assert_allclose(rotated, a, atol=1e-12)


def test_free_spin_and_another_form_exclude_each_other(spin_program, tmp_path):
    res = CliRunner().invoke(main, ["convert", str(spin_program), "-o", str(tmp_path / "o.nc"), "--free-spin",
                                    "--orientation-error", "rpy", "-q"])
    assert res.exit_code == 2 and "exclude" in res.output
