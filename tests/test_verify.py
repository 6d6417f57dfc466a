"""redundpost verify: a joint program built here (independently of the emitter) passes; a
tampered one fails at the tampered block; bad input exits 2. End to end with convert."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.clik import ClikSettings
from redundpost.machine import load_machine
from redundpost.pipeline import sample_file, solve
from redundpost.verify import verify

SOURCE = "G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\nG1 X300 F3000\nM30\n"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


@pytest.fixture(scope="module")
def built(tmp_path_factory, machine):
    """Source file and a joint program for it: CLIK in exact mode (corrector to 1e-8 m), written
    in the joint format with 4 decimals (mm) / 5 decimals (deg), one block per IPO sample."""
    d = tmp_path_factory.mktemp("verify")
    src = d / "line.nc"
    src.write_text(SOURCE)
    settings = ClikSettings.from_machine(machine, tol_m=1e-8)
    out = ["(redundpost joint program built by test_verify)", "G90 G93"]
    n, t_prev = 10, None
    names = [a.name for a in machine.axes]
    for sol in solve(sample_file(src, machine), machine, settings, str(src)):
        values = machine.to_output(sol.q)
        for t, v in zip(sol.samples.t, values):
            words = " ".join(f"{name}={x:.4f}" if a.kind == "prismatic" else f"{name}={x:.5f}"
                             for name, a, x in zip(names, machine.axes, v))
            if t_prev is None:
                out.append(f"N{n} G0 {words}")
            else:
                out.append(f"N{n} G1 {words} F{60.0 / (t - t_prev):.4f}")
            t_prev, n = t, n + 10
    out.append("M30")
    good = d / "line.joint.nc"
    good.write_text("\n".join(out) + "\n")
    return src, good, out


def test_independently_built_program_passes(built, machine):
    src, good, lines = built
    r = verify(good, src, machine)
    assert r.passed
    assert r.blocks == len(lines) - 3
    assert r.midpoints == r.blocks - 1
    assert r.position_max_mm < 0.01 and r.orientation_max_deg < 0.01


def tamper(lines: list[str], index: int, axis: str, delta: float) -> list[str]:
    out = list(lines)

    def bump(m: re.Match) -> str:
        return f"{axis}={float(m.group(1)) + delta:.5f}"

    out[index] = re.sub(rf"\b{axis}=(-?[0-9.]+)", bump, out[index])
    return out


@pytest.mark.parametrize("axis", ["A2", "A6"])
def test_tampered_block_fails_at_its_line(built, tmp_path, axis):
    src, _, lines = built
    k = len(lines) // 2  # a block in the middle of the line
    bad = tmp_path / "bad.nc"
    bad.write_text("\n".join(tamper(lines, k, axis, 0.1)) + "\n")
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src)])
    assert res.exit_code == 1, res.output
    assert "FAIL" in res.output
    r = verify(bad, src, load_machine("kr500-rail"))
    # A6 turns the tool about its own axis: orientation 0.1 deg off, the worst at that block.
    # A2 (its axis along the rail while A1 = 90 deg faces the workpiece) swings the arm in the
    # y-z plane, across the line: the TCP moves by its distance from the A2 axis (> 1 m) x 0.1 deg
    # > 1.7 mm off the path, and the tool tilts by 0.1 deg.
    assert r.orientation_line == k + 1
    assert r.orientation_max_deg == pytest.approx(0.1, rel=0.05)
    if axis == "A2":
        assert r.position_line == k + 1 and r.position_max_mm > 0.05


def test_pass_exits_0_and_prints_one_line(built):
    src, good, _ = built
    res = CliRunner().invoke(main, ["verify", str(good), "--against", str(src), "--tol", "0.01"])
    assert res.exit_code == 0, res.output
    assert res.output.count("\n") == 1 and "PASS" in res.output


def test_bad_joint_file_is_a_clean_error(built, tmp_path):
    src, _, lines = built
    bad = tmp_path / "bad.nc"
    broken = list(lines)
    broken[5] = broken[5].replace("A3=", "A3=x")
    bad.write_text("\n".join(broken) + "\n")
    proc = subprocess.run([sys.executable, "-c", "from redundpost.cli import main; main()", "verify", str(bad), "--against", str(src)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    col = broken[5].index("A3=") + 4
    assert f"{bad}:6:{col}: bad number" in proc.stderr


def test_bad_tolerance_is_a_usage_error(built):
    src, good, _ = built
    res = CliRunner().invoke(main, ["verify", str(good), "--against", str(src), "--tol", "0"])
    assert res.exit_code == 2


def _convert_available() -> bool:
    return "convert" in main.commands


@pytest.mark.skipif(not _convert_available(), reason="redundpost convert not there yet")
def test_converted_sample_verifies_and_tampering_is_caught(tmp_path, machine):
    src = REPO / "samples" / "line.nc"
    out = tmp_path / "line.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--tol", "0.0001", "-q"])
    assert out.exists(), res.output
    r = verify(out, src, machine)
    assert r.blocks > 1000
    assert r.position_max_mm < 0.01 and r.orientation_max_deg < 0.01
    lines = out.read_text().split("\n")
    motion = [i for i, line in enumerate(lines) if re.match(r"N\d+ G1 ", line)]
    k = motion[len(motion) // 2]
    bad = tmp_path / "bad.nc"
    bad.write_text("\n".join(tamper(lines, k, "A6", 0.1)))
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src)])
    assert res.exit_code == 1
    assert verify(bad, src, machine).orientation_line == k + 1


def test_warns_when_the_file_was_written_for_another_machine(built, tmp_path):
    src, good, _ = built
    text = "(machine: kr1000-titan)\n" + good.read_text()
    other = tmp_path / "other.nc"
    other.write_text(text)
    seen = []
    r = verify(other, src, load_machine("kr500-rail"), warn=seen.append)
    assert r.passed
    assert any("written for machine 'kr1000-titan', checked with 'kr500-rail'" in w for w in seen)
