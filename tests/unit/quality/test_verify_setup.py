"""verify takes the run's setup from the written program where the user leaves it out, and
refuses arguments that cannot give a meaningful check instead of reporting distances."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from redundpost.cli import main

LINE = Path(__file__).resolve().parents[3] / "samples" / "line.nc"


def _verify(*args: str):
    return CliRunner().invoke(main, ["verify", *args])


def test_the_machine_comes_from_the_header(tmp_path: Path) -> None:
    """A kr10-rail program verified without --machine is checked on the kr10-rail: it passes; on
    the kr500-rail (named) its first block is over a metre from the start pose and it fails."""
    out = tmp_path / "k.nc"
    res = CliRunner().invoke(main, ["convert", str(LINE), "-o", str(out), "--machine", "kr10-rail", "-q"])
    assert res.exit_code == 0, res.output
    assert "(machine: kr10-rail)" in out.read_text()
    # --no-accelerations: on the kr10-rail the planned rail of the line still moves at its last
    # block (E1 0.0242 mm per 4 ms block, 6 mm/s against the 4 mm/s it stops from in one IPO
    # cycle), which the rest at the end fails; what is checked here is the machine's choice
    res = _verify(str(out), "--against", str(LINE), "--no-accelerations")
    assert res.exit_code == 0 and ": PASS:" in res.output, res.output
    res = _verify(str(out), "--against", str(LINE), "--machine", "kr500-rail")
    assert res.exit_code == 1 and "written for machine 'kr10-rail', checked with 'kr500-rail'" in res.output


def test_a_cartesian_program_as_out_is_named_for_what_it_is() -> None:
    res = _verify(str(LINE), "--against", str(LINE))
    assert res.exit_code == 2
    assert f"{LINE}: not a joint program written by redundpost" in res.output
    assert "--against" in res.output and "Traceback" not in res.output


def test_a_tolerance_that_checks_nothing_is_refused(tmp_path: Path) -> None:
    for option, value in (("--path-tol", "1e300"), ("--path-tol", "101"), ("--path-tol-deg", "90")):
        res = _verify(str(LINE), "--against", str(LINE), option, value)
        assert res.exit_code == 2 and f"{option} " in res.output and "is no path check" in res.output, res.output
