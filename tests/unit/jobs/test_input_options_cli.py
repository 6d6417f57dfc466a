"""--input-dialect, --start-from-home, --tool and --base on every command that reads a program."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from redundpost.cli import main

ROOT = Path(__file__).resolve().parents[3]
CELL = ROOT / "samples" / "kukacnc-cell.nc"


def run(*args: str):
    return CliRunner().invoke(main, list(args))


def test_check_reads_kukacnc_by_content_and_rs274_on_request() -> None:
    ok = run("check", str(CELL))
    assert ok.exit_code == 0 and ": ok," in ok.output
    forced = run("check", "--input-dialect", "rs274", str(CELL))
    # RS274 stops at RoboDK's '% program: ...' header line (a KUKA.CNC comment)
    assert forced.exit_code == 2 and f"{CELL}:1:3: unsupported statement 'program'" in forced.output
    bad = run("check", "--input-dialect", "krl", str(CELL))
    assert bad.exit_code == 2


def test_convert_verify_batch_tune_take_the_options(tmp_path: Path) -> None:
    sparse = tmp_path / "in" / "sparse.nc"
    sparse.parent.mkdir()
    sparse.write_text("g0 x0 y100 z200\ng1 x150 f3000\nm30\n")  # no A B C: the home pose gives them
    out = tmp_path / "o.nc"
    assert run("convert", str(sparse), "-o", str(out)).exit_code == 2
    r = run("convert", str(sparse), "-o", str(out), "--start-from-home", "--tool", "0,0,340,0,0,0",
            "--input-dialect", "rs274")
    assert r.exit_code == 0, r.output
    v = run("verify", str(out), "--against", str(sparse), "--start-from-home", "--tool", "0,0,340,0,0,0")
    assert v.exit_code == 0, v.output
    from_header = run("verify", str(out), "--against", str(sparse), "--start-from-home")
    assert from_header.exit_code == 0, from_header.output  # the header records --tool
    wrong_tool = run("verify", str(out), "--against", str(sparse), "--start-from-home", "--tool", "0,0,350,0,0,0")
    assert wrong_tool.exit_code == 2 and "converted with --tool 0,0,340,0,0,0" in wrong_tool.output
    b = run("batch", str(sparse.parent), "-o", str(tmp_path / "b"), "--start-from-home", "-j", "1", "-q")
    assert b.exit_code == 0, b.output
    t = run("tune", str(sparse), "--start-from-home", "--budget", "12", "--base", "1000,-2000,600,0,0,0")
    assert t.exit_code == 0, t.output
