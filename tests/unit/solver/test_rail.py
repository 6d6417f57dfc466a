"""Rail strategies: expected rail values from the machine's geometry by hand.

kr500-rail: the rail runs along world +x with the carriage at world x = rail value (the rail
value 0 lies at world x = 0); the program frame ``workpiece`` sits at world (1.0, -2.0, 0.6) m
without rotation, so a tool at program X (mm) is level with rail value X + 1000 mm. From the
tool-down start (A90 B0 C180) the preferred posture (A1 = 90) puts the rail exactly there
(tests/unit/solver/test_clik.py::test_start_on_path_and_rail_by_preference), so the deadband's centre is
c_i = X_i + 1000 mm.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import UsageError
from redundpost.solver.rail import RailStrategy

BACK_AND_FORTH = """N10 G90 G21 G94
N20 G0 X0 Y0 Z0 A90 B0 C180
N30 G1 X500 F6000
N40 G1 X0
N50 G1 X500
N60 M30
"""


def convert(tmp_path: Path, text: str, *args: str) -> tuple[int, str, dict | None, np.ndarray | None]:
    src = tmp_path / "p.nc"
    src.write_text(text)
    out, rep = tmp_path / "p.joint.nc", tmp_path / "p.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "-q", *args])
    if res.exit_code != 0:
        return res.exit_code, res.output, None, None
    rail = np.array([float(w.split("=")[1]) for line in out.read_text().splitlines()
                     for w in line.split() if w.startswith("E1=")])
    return 0, res.output, json.loads(rep.read_text()), rail


def program_x(tmp_path: Path) -> np.ndarray:
    """Program X (mm) of the written blocks, by FK of the written joint values (independent of the rail rule)."""
    from redundpost.machine.model import load_machine

    m = load_machine()
    values = [[float(w.split("=")[1]) for w in line.split() if "=" in w and w[0] in "EA"]
              for line in (tmp_path / "p.joint.nc").read_text().splitlines() if "E1=" in line]
    P, _ = m.fk_batch(m.from_output(np.array(values)))
    return P[:, 0] * 1000.0


@pytest.mark.parametrize("text, err", [("fixed", "fixed=MM"), ("offset=abc", "number"), ("deadband=0", "> 0"),
                                       ("sideways=3", "unknown strategy"), ("auto=3", "takes no number")])
def test_bad_rail_option(text: str, err: str) -> None:
    with pytest.raises(UsageError, match=err):
        RailStrategy.parse(text)


def test_bad_rail_option_exit_2(tmp_path: Path) -> None:
    code, output, _, _ = convert(tmp_path, BACK_AND_FORTH, "--rail", "fixed")
    assert code == 2 and "--rail" in output and "Traceback" not in output


def test_fixed_rail_holds_and_the_arm_follows(tmp_path: Path) -> None:
    code, _, report, rail = convert(tmp_path, BACK_AND_FORTH, "--rail", "fixed=1250")
    assert code == 0, _
    assert np.all(rail == 1250.0)
    assert report["rail"] == {"strategy": "fixed=1250", "travel_mm": 0.0, "reversals": 0, "moving_fraction": 0.0}
    assert report["emitted"]["position_dev_mm_max"] < 0.01 and report["verdict"]["ok"]


def test_fixed_rail_out_of_reach_is_a_located_error(tmp_path: Path) -> None:
    text = BACK_AND_FORTH.replace("N30 G1 X500", "N30 G1 X5000")
    code, output, _, _ = convert(tmp_path, text, "--rail", "fixed=1000")
    assert code == 1
    assert "p.nc:3:" in output and "with the rail at 1000.0 mm (--rail fixed=1000)" in output


def test_offset_rail_follows_the_tool(tmp_path: Path) -> None:
    code, _, report, rail = convert(tmp_path, BACK_AND_FORTH, "--rail", "offset=-150")
    assert code == 0, _
    x = program_x(tmp_path)
    np.testing.assert_allclose(rail, x + 1000.0 - 150.0, atol=2e-4)  # 4 decimals written
    assert report["rail"]["reversals"] == 2
    assert report["rail"]["travel_mm"] == pytest.approx(1500.0, abs=1e-3)


def test_deadband_stands_still_inside_the_band(tmp_path: Path) -> None:
    """Band +-300 mm around X + 1000: out to X 500 the rail stands until X 300, then follows at
    X + 700 to about 1200; back to X 0 and out again the band [X + 700, X + 1300] holds it there.
    The rail ramps with nullspace_share (0.5) of its 2000 mm/s^2: up to the tool's 100 mm/s it
    lags the band's edge by at most v^2 / (2 a) = 5 mm, and where the tool stops at X 500 (at the
    path's 2000 mm/s^2, in 2.5 mm) the rail brakes in 5 mm: it stands 2.5 mm inside the band."""
    code, _, report, rail = convert(tmp_path, BACK_AND_FORTH, "--rail", "deadband=300")
    assert code == 0, _
    x = program_x(tmp_path)
    first = np.argmax(x >= 500.0 - 1e-6)  # end of N30
    expect = np.where(np.arange(len(x)) <= first, np.clip(1000.0, x + 700.0, x + 1300.0), 1200.0)
    assert (rail >= expect - 5.0 - 2e-4).all() and (rail <= expect + 2.5 + 0.3).all()
    assert rail[-1] == pytest.approx(1202.5, abs=0.3)
    assert report["rail"]["reversals"] == 0
    assert report["rail"]["travel_mm"] == pytest.approx(202.5, abs=0.3)
    auto = convert(tmp_path, BACK_AND_FORTH, "--rail", "auto")[2]
    assert auto["rail"]["reversals"] == 2 and auto["rail"]["travel_mm"] > 1400.0
    assert report["rail"]["moving_fraction"] < 0.25 * auto["rail"]["moving_fraction"]
    assert report["emitted"]["position_dev_mm_max"] < 0.01
