"""Timing with extreme but valid numbers: inverse-time blocks of days and of
milliseconds last what they program (G93: a block lasts 1/F min), and a dwell of 21 digits is
planned as written or refused as too long to sample, never misreported."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.path.sampler import plan_program
from redundpost.path.timelaw import TimeLaw
from redundpost.pipeline import read_program, sample_file

H = "G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\n"


@pytest.fixture(scope="module")
def law():
    return TimeLaw.from_machine(load_machine("kr500-rail"))


@pytest.mark.parametrize("f", [1e-6, 1e-4, 0.01, 0.5, 1.0, 60.0, 100.0])
def test_inverse_time_blocks_last_1_over_f_minutes(tmp_path, law, f):
    # 10 mm: the minimum-time triangle at 2 m/s^2 takes 2 sqrt(0.01 / 2) = 0.141 s, so every F
    # up to 60 / 0.141 = 424 1/min is reachable and must last exactly 60 / F s (F0.000001: 694 days)
    src = tmp_path / "g93.nc"
    src.write_text(H + f"G93 G1 X10 F{f:.10f}\nM30\n")
    plan = plan_program(read_program(src), law)
    assert plan.duration_s == pytest.approx(60.0 / f, rel=1e-9)


def test_inverse_time_faster_than_the_machine_takes_the_minimum_time(tmp_path, law):
    src = tmp_path / "g93.nc"
    src.write_text(H + "G93 G1 X10 F1000000\nM30\n")
    assert plan_program(read_program(src), law).duration_s == pytest.approx(2 * (0.01 / 2.0) ** 0.5, rel=1e-9)


def test_a_two_minute_inverse_time_block_is_sampled_as_programmed(tmp_path):
    src = tmp_path / "g93.nc"
    src.write_text(H + "G93 G1 X10 F0.5\nM30\n")  # 2 min for 10 mm
    last_t, last_x = None, None
    for chunk in sample_file(src, load_machine("kr500-rail")):
        if len(chunk):
            last_t, last_x = float(chunk.t[-1]), float(chunk.p[-1, 0])
    assert last_t == pytest.approx(120.0, abs=1e-9) and last_x == pytest.approx(0.010, abs=1e-12)


def test_g4_with_21_digits(tmp_path):
    src = tmp_path / "dwell.nc"
    src.write_text(H + "G4 P123456789012345678901\nG1 X10 F100\nM30\n")  # 1.2e20 s: no meaning left
    for args in (["check", str(src)], ["convert", str(src), "-o", str(tmp_path / "o.nc"), "--max-duration", "0"]):
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2 and f"{src}:3:4: number '12345678901234567890'... is out of range for P" in res.output
        assert "divergence" not in res.output
    src.write_text(H + "G4 P5000000000\nG1 X10 F100\nM30\n")  # 5e9 s: a number, but 158 years
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "o.nc"), "--max-duration", "0"])
    assert res.exit_code == 2 and f"{src}:3:1: the planned motion reaches 5e+09 s" in res.output
    assert "more than redundpost can sample" in res.output
    src.write_text(H + "G4 P12345.678901234567890\nG1 X10 F6000\nM30\n")
    res = CliRunner().invoke(main, ["check", str(src)])
    assert res.exit_code == 0 and "longest block line 3, 12345.7 s" in res.output
