"""``convert --time-law optimal`` and ``verify`` of the programs it writes.

Expectations from outside the code: the closed-form rest-to-rest trapezoid of a straight move
along the rail; tampered programs (a block's inverse-time F raised: the tool faster than
programmed) that verify must reject, and the same programs untampered that it must pass.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.timeoptimal import ACC_SHARE, SPEED_SHARE

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "samples").glob("*.nc")) + sorted([*(ROOT / "samples").glob("*.apt"),
                                                           *(ROOT / "samples").glob("*.cls")])
BLOCK_F = re.compile(r"^(N\d+ G1 .* F)(\d+\.\d+)$")


def _convert(src: Path, out: Path, *extra: str) -> tuple[int, dict, str]:
    rep = out.with_suffix(".json")
    r = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "-q", *extra])
    return r.exit_code, (json.loads(rep.read_text()) if rep.exists() else {}), r.output


def _verify(program: Path, src: Path) -> tuple[int, str]:
    r = CliRunner().invoke(main, ["verify", str(program), "--against", str(src)])
    return r.exit_code, r.output


def _block_time_s(program: Path) -> float:
    """The written program's duration: the sum of its G93 block times 60 / F."""
    return sum(60.0 / float(m.group(2)) for line in program.read_text().splitlines()
               if (m := BLOCK_F.match(line)))


def test_a_straight_move_along_the_rail_takes_the_closed_form_trapezoid(tmp_path: Path) -> None:
    """4 m along the rail at F180000 (3 m/s) with the rail the tool's X + 1000 mm: the arm stands
    and the rail's 2500 mm/s and 2000 mm/s^2 (at the law's shares) bound the move below the feed
    and the path acceleration, so the written program runs the rest-to-rest trapezoid
    ``D / v + v / a`` (``v = 0.98 x 2.5 m/s``, ``a = 0.95 x 2 m/s^2``), and verify passes it."""
    src = tmp_path / "rail.nc"
    src.write_text("N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X3100 F180000\nN40 M30\n")
    out = tmp_path / "rail.joint.nc"
    code, rep, text = _convert(src, out, "--time-law", "optimal", "--rail", "offset=0")
    assert code == 0, text
    v, a = SPEED_SHARE * 2.5, ACC_SHARE * 2.0
    expected = 4.0 / v + v / a
    assert _block_time_s(out) == pytest.approx(expected, abs=0.01)  # the IPO grid's step: 4 ms
    assert rep["time_law"]["law"] == "optimal" and rep["time_law"]["duration_s"] == pytest.approx(expected, abs=0.01)
    assert "(time law: optimal, format 1)" in out.read_text()
    code, text = _verify(out, src)
    assert code == 0 and "PASS" in text, text
    assert "time law optimal: at least" in text


@pytest.fixture(scope="module")
def line_program(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """samples/line.nc (X0 -> X1500 at F6000, 100 mm/s) under the optimal law."""
    folder = tmp_path_factory.mktemp("optimal")
    src, out = ROOT / "samples" / "line.nc", folder / "line.joint.nc"
    code, rep, text = _convert(src, out, "--time-law", "optimal")
    assert code == 0, text
    return src, out


def _tamper(program: Path, target: Path, pick: int, factor: float) -> int:
    """``program`` with the F word of the ``pick``-th G1 block times ``factor`` into ``target``;
    returns that block's file line."""
    lines = program.read_text().splitlines()
    blocks = [i for i, line in enumerate(lines) if BLOCK_F.match(line)]
    i = blocks[pick]
    m = BLOCK_F.match(lines[i])
    lines[i] = f"{m.group(1)}{float(m.group(2)) * factor:.4f}"
    target.write_text("\n".join(lines) + "\n")
    return i + 1


def test_the_untampered_optimal_program_passes_verify(line_program) -> None:
    src, out = line_program
    code, text = _verify(out, src)
    assert code == 0 and "PASS" in text, text
    assert "no block faster than programmed" in text


def test_a_block_whose_f_word_is_raised_fails_verify_naming_its_line(line_program, tmp_path: Path) -> None:
    """A block in the middle of the line, where the tool cruises at the programmed 100 mm/s: its F
    raised by 5 % makes the block 5 % faster than programmed (5 mm/s, ten times the rounding's
    allowance of 2 x 0.9 um / 4 ms); the axes stay far within their limits, so the tool speed check
    is what fails, at that block's file line."""
    src, out = line_program
    bad = tmp_path / "faster.joint.nc"
    n_blocks = sum(1 for line in out.read_text().splitlines() if BLOCK_F.match(line))
    line = _tamper(out, bad, n_blocks // 2, 1.05)
    code, text = _verify(bad, src)
    assert code == 1 and "FAIL" in text, text
    assert f"tool speed FAIL: 1 blocks, first line {line}:" in text, text
    assert "programmed F6000 on source line" in text, text


def test_every_f_word_raised_fails_the_least_time_as_well(line_program, tmp_path: Path) -> None:
    """All blocks 2x faster: the program takes half the 15 s the 1500 mm at F6000 needs at least."""
    src, out = line_program
    text = out.read_text()
    fast = tmp_path / "fast.joint.nc"
    fast.write_text("\n".join(f"{m.group(1)}{2 * float(m.group(2)):.4f}" if (m := BLOCK_F.match(line)) else line
                              for line in text.splitlines()) + "\n")
    code, out_text = _verify(fast, src)
    assert code == 1, out_text
    assert "time FAIL:" in out_text and "at least 15.000 s" in out_text, out_text


def test_an_optimal_law_of_an_unknown_format_is_refused(line_program, tmp_path: Path) -> None:
    src, out = line_program
    other = tmp_path / "other.joint.nc"
    other.write_text(out.read_text().replace("(time law: optimal, format 1)", "(time law: optimal, format 2)"))
    code, text = _verify(other, src)
    assert code == 2 and "format 2" in text and "Traceback" not in text, text


def test_the_time_law_from_a_run_file_and_the_s_curve_its_jerk_limit(tmp_path: Path) -> None:
    src = ROOT / "samples" / "line.nc"
    run = tmp_path / "run.toml"
    run.write_text('[path]\ntime_law = "optimal"\n')
    out = tmp_path / "line.joint.nc"
    code, rep, text = _convert(src, out, "--config", str(run))
    assert code == 0, text
    assert rep["time_law"]["law"] == "optimal"
    run.write_text('[path]\ntime_law = "fastest"\n')
    code, _, text = _convert(src, tmp_path / "x.nc", "--config", str(run))
    assert code == 2 and "fastest" in text, text
    # the S-curve is the optimal law's axis jerk limit: its program passes verify with the jerks
    # in the verdict, as krl's does (its controller's spline plans with the S-curve)
    for out, extra in ((tmp_path / "y.nc", ("--s-curve",)), (tmp_path / "z.src", ("--dialect", "krl"))):
        code, rep, text = _convert(src, out, "--time-law", "optimal", *extra)
        assert code == 0 and rep["time_law"]["verify"] == "PASS", text
        assert "time law: optimal, format 1, axis jerk limited, path jerk 20000 mm/s^3" in out.read_text()
        r = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--jerk"])
        assert r.exit_code == 0 and "jerk of max_jerk (in the verdict)" in r.output, r.output


@pytest.mark.parametrize("src", SAMPLES, ids=lambda p: p.name)
def test_every_sample_converts_under_the_optimal_law_and_passes_verify(src: Path, tmp_path: Path) -> None:
    """Each sample under the optimal law: convert's verdict and verify's (accelerations in the
    verdict, the default) agree; a sample convert cannot time within verify's checks fails convert
    (exit 1, the reason in the verdict) instead of being written as passing."""
    out = tmp_path / f"{src.stem}.joint.nc"
    code, rep, text = _convert(src, out, "--time-law", "optimal")
    vcode, vtext = _verify(out, src)
    if src.stem in KNOWN_FAILING:
        assert code == 1 and vcode == 1, (text, vtext)
        assert any("verify of the written program" in p for p in rep["verdict"]["problems"])
        return
    assert code == 0, text
    assert vcode == 0 and "PASS" in vtext, vtext
    assert rep["time_law"]["verify"] == "PASS"
    assert _block_time_s(out) == pytest.approx(rep["time_law"]["duration_s"], abs=0.02)


KNOWN_FAILING: set[str] = set()
"""Samples the optimal law cannot time within verify's checks (README, known limitations)."""


def test_a_program_verify_rejects_fails_convert_as_well(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """kukacnc-cell under ``--rail auto`` with the law planning at 1.3 times every axis'
    acceleration (its share raised here): the rail's ramps read as E1 above its acceleration in
    the written blocks. Verify rejects the program; convert, which runs that verify on what it
    wrote, fails its verdict with the same reason (exit 1)."""
    from redundpost import timeoptimal

    monkeypatch.setattr(timeoptimal, "ACC_SHARE", 1.3)
    src = ROOT / "samples" / "kukacnc-cell.nc"
    out = tmp_path / "cell.joint.nc"
    code, rep, text = _convert(src, out, "--time-law", "optimal", "--rail", "auto")
    assert code == 1, text
    assert rep["time_law"]["verify"] == "FAIL"
    problem = next(p for p in rep["verdict"]["problems"] if "verify of the written program" in p)
    assert "acceleration FAIL" in problem and "E1" in problem
    vcode, vtext = _verify(out, src)
    assert vcode == 1 and "acceleration FAIL" in vtext, vtext


def test_the_wing_with_the_jerk_limit_passes_verify_with_the_jerks(tmp_path: Path) -> None:
    """The wing (a long contour at its feeds) under the optimal law with the S-curve: verify reads
    every axis' jerk from the written blocks (second differences of their speeds) and passes it
    with the jerks in the verdict; the law is slower than without the jerk limit, by at least one
    jerk ramp per rest-to-rest stretch and by little more than that."""
    src = ROOT / "samples" / "wing-edge.nc"
    out = tmp_path / "wing.nc"
    code, rep, text = _convert(src, out, "--time-law", "optimal", "--s-curve")
    assert code == 0 and rep["time_law"]["verify"] == "PASS", text
    r = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--jerk"])
    assert r.exit_code == 0 and "jerk of max_jerk (in the verdict)" in r.output, r.output
    plain = tmp_path / "plain.nc"
    code, rep0, text = _convert(src, plain, "--time-law", "optimal")
    assert code == 0, text
    assert rep0["time_law"]["duration_s"] + 0.1 < rep["time_law"]["duration_s"] < 1.05 * rep0["time_law"]["duration_s"]
