"""The real LinuxCNC programs in ../shared/realworld (GPL-2.0 test data, read in place, not copied).

Accepted: example.ngc (6-axis Melfa program), boat-xyzbc.ngc and impeller-7bl-xyzac.ngc (5-axis CAM
output; they never program A resp. B, so they need the machine's ``initial`` pose for the start).
Refused at their first unsupported construct: 5axisgui.ngc (``#<r>`` parameter on line 1) and
xyzab-tdr-demo.ngc (``g10 l2`` on line 6: the parser stops at the unknown word letter ``l``).
Expected counts are derived here from the file text, independently of the parser.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.jobs.check import check_file
from redundpost.errors import GcodeError

SHARED = Path(__file__).resolve().parents[3] / "shared" / "realworld"
INITIAL = (0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
AXIS_WORD = re.compile(r"[XYZABC]\s*[-+]?[.\d]", re.IGNORECASE)


def realworld(name: str) -> Path:
    path = SHARED / name
    if not path.is_file():
        pytest.skip(f"{path} not available")
    return path


def program_lines(path: Path) -> list[str]:
    """Non-blank lines, without the % marker lines (none of these files has text after '%')."""
    lines = path.read_text(encoding="utf-8").splitlines()
    return [line for line in lines if line.strip() and line.strip() != "%"]


def motion_lines(lines: list[str]) -> int:
    """Lines with an axis word once comments are removed."""
    bare = (re.sub(r"\([^)]*\)|;.*", "", line) for line in lines)
    return sum(1 for line in bare if AXIS_WORD.search(line))


@pytest.mark.parametrize(("name", "initial"), [
    ("example.ngc", None),
    ("boat-xyzbc.ngc", INITIAL),
    ("impeller-7bl-xyzac.ngc", INITIAL),
])
def test_accepted_programs(name: str, initial) -> None:
    path = realworld(name)
    lines = program_lines(path)
    summary = check_file(path, initial=initial)
    assert summary.blocks == len(lines)
    # every line with axis words is a move, except the first one, which is the start pose
    assert summary.segments == motion_lines(lines) - 1


def test_example_extents_from_the_cube() -> None:
    # G0 X450 Y200 Z350, then G91 cubes of 150 mm: X 450..600, Y 200..350, Z 350..500;
    # the start (line 23) and the later G90 X90 / X0 moves at Y0 Z0 widen that to X0, Y0, Z0;
    # the second cube starts at X90 Y0 Z0 with Z-150 first: Z down to -150.
    summary = check_file(realworld("example.ngc"))
    assert summary.extents_mm is not None
    flat = [value for span in summary.extents_mm for value in span]
    assert flat == pytest.approx([0.0, 600.0, 0.0, 350.0, -150.0, 500.0])


@pytest.mark.parametrize(("name", "line", "column", "missing"), [
    ("boat-xyzbc.ngc", 11, 5, "Z A"),   # G54 Y-2.436 B-5.546 C64.398: no Z, no A
    ("impeller-7bl-xyzac.ngc", 8, 5, "B"),  # G0  X  16.339 ... A -71.841  C -35.930: no B
])
def test_start_block_missing_axes_without_initial(name: str, line: int, column: int, missing: str) -> None:
    with pytest.raises(GcodeError) as err:
        check_file(realworld(name))
    assert (err.value.line, err.value.column) == (line, column)
    assert f"leaves {missing} unknown" in err.value.message


@pytest.mark.parametrize(("name", "line", "column", "message"), [
    ("5axisgui.ngc", 1, 9, "parameters"),     # "        #<r>  =   60": '#' after 8 spaces
    ("xyzab-tdr-demo.ngc", 6, 5, "unknown word letter 'l'"),  # "g10 l2 p0 ...": 'l' at 5
])
def test_refused_dialects(name: str, line: int, column: int, message: str) -> None:
    path = realworld(name)
    with pytest.raises(GcodeError) as err:
        check_file(path)
    assert (err.value.file, err.value.line, err.value.column) == (str(path), line, column)
    assert message in err.value.message


def test_camworks_full_circles_convert_and_verify(tmp_path: Path) -> None:
    """CAMWorks' boss part (camworks_boss.apt, GPL-3.0 test data read in place): its header (lines
    1-12) and its fourth operation (lines 5395-5541), five depths of a lead-in arc onto a circle's
    lowest point, the full circle from there and a lead-out arc 4 deg on. verify reached the full
    circle's end at its start and the lead-out's end 4 deg into the circle, then measured the rest
    of the circle against the moves after it: 59.99 mm (the circle's diameter) and "moves
    backwards" where convert measured 0.0056 mm. The operation must pass, its deviation within
    the tolerance, as convert's."""
    lines = realworld("camworks_boss.apt").read_text(encoding="utf-8").splitlines()
    assert lines[5394].startswith("CSYS/") and lines[5540].startswith("GOTO/")  # the operation as cited
    src, out = tmp_path / "boss-op4.apt", tmp_path / "boss-op4.nc"
    src.write_text("\n".join(lines[:12] + lines[5394:5541] + ["FINI"]) + "\n", encoding="utf-8")
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q", "--base", "2000,-60,0,0,0,0"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output and "progress forward" in res.output, res.output
    assert "over tolerance (0.01 mm / 0.01 deg): 0 position, 0 orientation" in res.output
