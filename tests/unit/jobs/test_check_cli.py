"""``redundpost check`` through click's CliRunner: summaries, errors, exit codes."""

from __future__ import annotations

import math
from pathlib import Path

from click.testing import CliRunner

from redundpost.jobs.check import check_file
from redundpost.cli import main


def write(tmp_path: Path, name: str, text: str | bytes) -> str:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(path)


SQUARE_ARC = "G0 X0 Y0 Z0 A0 B0 C0\nG1 X10 F600\nG3 X0 Y10 I-10\n"
# line 10 mm, then a quarter circle of radius 10 mm centred at the origin: 10 + 5 pi mm.


def test_check_file_summary(tmp_path: Path) -> None:
    summary = check_file(write(tmp_path, "a.ngc", SQUARE_ARC))
    assert (summary.blocks, summary.segments) == (3, 2)
    assert math.isclose(summary.path_length_mm, 10 + 5 * math.pi)
    flat = [value for span in summary.extents_mm for value in span]
    assert all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(flat, [0, 10, 0, 10, 0, 0]))


def test_arc_bulge_counts_in_extents(tmp_path: Path) -> None:
    # half circle from (0,0) to (20,0) centred (10,0), clockwise: passes through (10, 10).
    summary = check_file(write(tmp_path, "b.ngc", "G0 X0 Y0 Z0 A0 B0 C0\nG2 X20 I10 F100\n"))
    assert math.isclose(summary.extents_mm[1][1], 10.0)
    assert math.isclose(summary.path_length_mm, 10 * math.pi)


def test_valid_files_exit_0(tmp_path: Path) -> None:
    path = write(tmp_path, "a.ngc", SQUARE_ARC)
    result = CliRunner().invoke(main, ["check", path, path])
    assert result.exit_code == 0
    lines = result.output.splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"{path}: ok, 3 blocks, 2 motion segments")


def test_invalid_file_exit_2_with_one_error_line(tmp_path: Path) -> None:
    good = write(tmp_path, "a.ngc", SQUARE_ARC)
    bad = write(tmp_path, "b.ngc", "G0 X0 Y0 Z0 A0 B0 C0\nG1 X1\n")
    result = CliRunner().invoke(main, ["check", good, bad])
    assert result.exit_code == 2
    assert f"{bad}:2:1: G1 move with no feed programmed" in result.output
    assert "Traceback" not in result.output


def test_missing_unreadable_and_non_utf8(tmp_path: Path) -> None:
    missing = str(tmp_path / "nope.ngc")
    latin = write(tmp_path, "latin.ngc", b"(\xe9)\n")
    for path, expected in [(missing, "cannot read file"), (str(tmp_path), "cannot read file"),
                           (latin, f"{latin}:1:2: file is not valid UTF-8")]:
        result = CliRunner().invoke(main, ["check", path])
        assert result.exit_code == 2 and expected in result.output
        assert len(result.output.strip().splitlines()) == 1 and result.exception is None or \
            isinstance(result.exception, SystemExit)


def test_warnings_go_to_stderr(tmp_path: Path) -> None:
    path = write(tmp_path, "w.ngc", "G54\n" + SQUARE_ARC)
    result = CliRunner().invoke(main, ["check", path])
    assert result.exit_code == 0 and "warning" in result.output and "work offsets" in result.output


def test_check_reads_plain_blocks_as_convert_does(tmp_path: Path) -> None:
    """Plain G0/G1 blocks (the compiled scanner's), blank lines among them, modal-only lines, a
    comment, an arc (the per-line path) and a block after M30: counted and measured by hand.
    Blocks: lines 1-3, 5, 6, 8-10, 12 (M30); the block after the end is not read. Path: the rapid
    lines of 30, 40 and 50 mm (a 3-4-5 triangle scaled by 10) and a clockwise quarter circle of
    radius 10 (5 pi); the start pose is not a motion segment."""
    text = ("G21 G90\n(plain blocks follow)\nG0 X0 Y0 Z0 A0 B0 C0\n\nG1 X30 F600\nF300\n  \n"
            "G1 Y40\nG1 X0 Y0\nG2 X-10 Y10 I0 J10\n\nM30\nG1 X5\n")
    path = write(tmp_path, "plain.ngc", text)
    summary = check_file(path)
    assert summary.blocks == 9
    assert summary.segments == 4
    assert math.isclose(summary.path_length_mm, 30 + 40 + 50 + 5 * math.pi, rel_tol=1e-12)
    flat = [value for span in summary.extents_mm for value in span]
    # the arc from (0, 0) about (0, 10) clockwise to (-10, 10) stays within x >= -10, y >= 0
    assert all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(flat, [-10, 30, 0, 40, 0, 0]))
