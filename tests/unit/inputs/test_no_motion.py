"""Programs without motion and dwells: G4 X<s> (the KUKA.CNC / Fanuc dwell form) in RS274, a
dwell-only program with --start-from-home (held at the machine's home posture), a program of
events only (converts to a program of its events, no motion blocks, and verifies).

Expected values by hand: the dwell times and F = 60 / t of the written hold block, the home
posture from kr500-rail.toml's [[axes]] home values (E1 1000 mm, A1 90, A2 -60, A3 100, A4 0,
A5 50, A6 0 deg).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main

HOME = {"E1": 1000.0, "A1": 90.0, "A2": -60.0, "A3": 100.0, "A4": 0.0, "A5": 50.0, "A6": 0.0}
MOTION = re.compile(r"^N\d+ G[01] ")


def _run(*args: str):
    return CliRunner().invoke(main, list(args))


def _motion(path: Path) -> list[dict[str, float]]:
    return [{k: float(v) for k, v in re.findall(r"\b([A-Z]\d)=(-?\d+\.\d+)", ln)} | {"line": ln}
            for ln in path.read_text().splitlines() if MOTION.match(ln)]


def test_g4_x_is_a_dwell_in_seconds_in_rs274(tmp_path: Path) -> None:
    src = tmp_path / "dwell.nc"
    src.write_text("G90 G21\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G4 X1.5\nM30\n")  # no # directive: RS274
    out, rep = tmp_path / "dwell.joint.nc", tmp_path / "dwell.json"
    run = _run("convert", str(src), "-o", str(out), "--report", str(rep), "-q")
    assert run.exit_code == 0, run.output
    assert json.loads(rep.read_text())["duration_s"] == pytest.approx(1.5, abs=1e-9)
    blocks = _motion(out)
    assert blocks[-1]["line"].endswith(" F40.000000")  # 60 / 1.5 s
    assert _run("verify", str(out), "--against", str(src)).exit_code == 0


@pytest.mark.parametrize("text, words", [
    ("N10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G4 X1 P1\n", ["2:8:", "axis words in a G4 dwell"]),
    ("N10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G4 X1 Y2\n", ["2:8:", "axis words in a G4 dwell"]),
])
def test_g4_x_with_other_words_is_refused(tmp_path: Path, text: str, words: list[str]) -> None:
    src = tmp_path / "bad.nc"
    src.write_text(text)
    run = _run("check", str(src))
    assert run.exit_code == 2
    for w in words:
        assert w in run.output, run.output


@pytest.mark.parametrize("dwell", ["G4 P2", "G4 X2"])
def test_dwell_only_program_with_start_from_home_holds_the_home_posture(tmp_path: Path, dwell: str) -> None:
    src = tmp_path / "bench.nc"
    src.write_text(f"{dwell}\nM30\n")
    out, rep = tmp_path / "bench.joint.nc", tmp_path / "bench.json"
    no_home = _run("convert", str(src), "-o", str(out), "-q")
    assert no_home.exit_code == 2 and "bench.nc:1:1:" in no_home.output and "--start-from-home" in no_home.output
    run = _run("convert", str(src), "--start-from-home", "-o", str(out), "--report", str(rep), "-q")
    assert run.exit_code == 0, run.output
    blocks = _motion(out)
    assert len(blocks) == 2 and blocks[1]["line"].endswith(" F30.000000")  # 2 s held
    for b in blocks:
        assert {k: b[k] for k in HOME} == pytest.approx(HOME, abs=1e-4)
    report = json.loads(rep.read_text())
    assert report["duration_s"] == pytest.approx(2.0) and report["start_from_home"]["filled"] == list("XYZABC")
    assert _run("verify", str(out), "--against", str(src), "--start-from-home").exit_code == 0


@pytest.mark.parametrize("dialect, ext", [("rs274-named", "nc"), ("linuxcnc", "ngc"), ("krl", "src")])
def test_a_program_of_events_only_converts_to_its_events(tmp_path: Path, dialect: str, ext: str) -> None:
    src = tmp_path / "spindle.nc"
    src.write_text("(spindle test)\nS1000 M3\nM5\nM30\n")
    out, rep = tmp_path / f"spindle_joint.{ext}", tmp_path / "spindle.json"
    run = _run("convert", str(src), "--dialect", dialect, "-o", str(out), "--report", str(rep))
    assert run.exit_code == 0, run.output
    assert "no motion" in run.output
    text = out.read_text()
    assert not _motion(out) and "G0" not in text and "SPTP" not in text
    assert text.index("S1000 M3") < text.index("M5") < text.index("M30")
    report = json.loads(rep.read_text())
    assert report["samples"] == 0 and report["verdict"]["ok"] and report["rail_mm"]["travel"] == 0.0
    check = _run("check", str(src))
    assert check.exit_code == 0 and "0 motion segments" in check.output
    verify = _run("verify", str(out), "--against", str(src))
    assert verify.exit_code == 0 and ": PASS: 0 blocks" in verify.output, verify.output


def test_a_program_of_events_only_keeps_its_events_under_the_optimal_law(tmp_path: Path) -> None:
    # the one solve has no sample to time: the events are handed on alone, as the trapezoid law's
    src = tmp_path / "spindle.nc"
    src.write_text("(spindle test)\nS1000 M3\nM5\nM30\n")
    out = tmp_path / "spindle_joint.nc"
    run = _run("convert", str(src), "-o", str(out), "--time-law", "optimal")
    assert run.exit_code == 0 and "no motion" in run.output, run.output
    text = out.read_text()
    assert not _motion(out) and text.index("S1000 M3") < text.index("M5") < text.index("M30")
    verify = _run("verify", str(out), "--against", str(src))
    assert verify.exit_code == 0 and ": PASS: 0 blocks" in verify.output, verify.output
