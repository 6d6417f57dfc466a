"""--start-from-home on LinuxCNC's robot sample programs (../shared/realworld; skipped when absent).

puma_seam_weld.ngc (for LinuxCNC's pumakins) never programs C and gives no A B before its first
block: the home TCP pose fills them. example.ngc (for a Mitsubishi Melfa on genserkins) states a
full first pose X0 Y0 Z0 A0 B0 C0, meant for that robot's frame (after its M429 joint-mode switch);
on these machines that pose needs the wrist beyond its range, so the run stops there, located.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from redundpost.errors import GcodeError, SolverError
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine
from redundpost.quality.verify import verify
from redundpost.pipeline import InputOptions

SHARED = Path(__file__).resolve().parents[3] / "shared" / "realworld"


def realworld(name: str) -> Path:
    path = SHARED / name
    if not path.is_file():
        pytest.skip(f"{path} not available (the shared reference material is not checked out beside this repository)")
    return path


def test_puma_seam_weld_converts_from_home(tmp_path: Path) -> None:
    src = realworld("puma_seam_weld.ngc")
    with pytest.raises(GcodeError) as err:  # without the option: the clear error stays
        convert(src, tmp_path / "x.nc", ConvertSettings.build())
    assert (err.value.line, err.value.column) == (5, 4) and "--start-from-home" in err.value.message
    out = tmp_path / "puma.joint.nc"
    result = convert(src, out, ConvertSettings.build(start_from_home=True))
    assert result.ok
    assert result.report["start_from_home"] == {"line": 5, "filled": ["A", "B", "C"]}
    m = load_machine()
    assert verify(out, src, m, inputs=InputOptions(start_from_home=True)).passed


def test_melfa_example_stops_located(tmp_path: Path) -> None:
    src = realworld("example.ngc")
    with pytest.raises(SolverError) as err:
        convert(src, tmp_path / "e.nc", ConvertSettings.build(start_from_home=True))
    assert err.value.line == 23 and "A5 position" in err.value.message  # G01 X0 Y0 Z0 A0 B0 C0 F1000


def test_cli_summary_names_the_filled_words(tmp_path: Path) -> None:
    src = realworld("puma_seam_weld.ngc")
    run = subprocess.run([sys.executable, "-m", "redundpost.cli", "convert", str(src), "-o", str(tmp_path / "p.nc"),
                          "--start-from-home"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "start from home: line 5: A B C taken from the machine's home pose" in run.stderr
