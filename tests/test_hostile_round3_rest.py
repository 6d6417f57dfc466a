"""Careless and hostile input, round 3, the medium items: limits that no feed relieves, the rail
at its stroke, warnings in batch, slow-feed typos, block delete, APT number ranges and absurd
machine files. Each is a failed verdict, a warning or a clean located error, never a silent
exit 0 or a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from variants import builtin_variant
from written import written_blocks

REPO = Path(__file__).resolve().parents[1]
WING = REPO / "samples" / "wing-edge.nc"
NAMES = ["E1", "A1", "A2", "A3", "A4", "A5", "A6"]


def _run(args: list[str]):
    res = CliRunner().invoke(main, args)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output
    return res


def _program(tmp_path: Path, text: str, name: str = "p.nc") -> Path:
    src = tmp_path / name
    src.write_text(text)
    return src


def _accelerations(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Finite-difference accelerations (k - 2, axes) of written blocks, mm/s^2 or deg/s^2."""
    dt = np.diff(t)
    v = np.diff(values, axis=0) / dt[:, None]
    return np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]


# --- a limit no feed relieves; the deadband's ramp ------------------------------------------------

@pytest.mark.parametrize("extra", [[], ["--s-curve"]])
def test_deadband_ramps_the_rail_within_its_share_of_the_acceleration(tmp_path, extra):
    """The wing with --rail deadband=300: where the band's edge takes the rail along (line 20, the
    tool at 4000 mm/min along the rail), the rail used to reach the tool's speed in one IPO cycle:
    with the trapezoid the feed plan slowed the line to 881 mm/min for it, with --s-curve no feed
    relieved it (726 % of the rail's acceleration) and the verdict still said OK. Now it ramps
    within nullspace_share (0.5) x 2000 mm/s^2 = 1000 mm/s^2: the feed as programmed, no line
    above a limit, and the written rail's own finite differences within that share plus what the
    written 4 decimals' rounding (0.5e-4 mm a value) can make of each difference."""
    out, rep = tmp_path / "w.nc", tmp_path / "w.json"
    res = _run(["convert", str(WING), "-o", str(out), "--report", str(rep), "--rail", "deadband=300", "-q",
                *extra])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["feed_limited"]["stretches"] == [] and report["feed_limited"]["not_feed_driven"] == []
    assert report["verdict"]["ok"]
    values, t = written_blocks(out, NAMES)
    acc = _accelerations(values, t)
    dt = np.diff(t)
    rounding = 1e-4 * (1.0 / dt[1:] + 1.0 / dt[:-1]) / (0.5 * (dt[1:] + dt[:-1]))
    assert (np.abs(acc[:, 0]) <= 1000.0 * 1.001 + rounding).all()
    # still a deadband: the rail stands while the tool stays inside the band, and travels about
    # what the tool does less the band's width at the start (6 m edge, 300 mm: 5740 mm)
    assert report["rail"]["travel_mm"] == pytest.approx(5740.0, abs=5.0)
    assert report["rail"]["reversals"] == 0


def test_a_limit_no_feed_relieves_fails_the_verdict(tmp_path):
    """samples/ring-chamfer.nc (free spin): the feed plan leaves 19 lines above an acceleration
    limit (the rail at up to 754 % on line 157: README, Known limitations), which the report lists
    under feed_limited.not_feed_driven. A controller cannot follow that whatever the feed: the
    verdict fails (exit 1), naming the worst line, its axis and its utilisation; the program and
    the report are written for inspection."""
    src = REPO / "samples" / "ring-chamfer.nc"
    out, rep = tmp_path / "r.nc", tmp_path / "r.json"
    res = _run(["convert", str(src), "-o", str(out), "--report", str(rep)])
    assert res.exit_code == 1, res.output
    report = json.loads(rep.read_text())
    stuck = report["feed_limited"]["not_feed_driven"]
    worst = max(stuck, key=lambda r: r["utilisation"])
    assert (worst["line"], worst["axis"], worst["limit"]) == (157, "E1", "acceleration")
    assert not report["verdict"]["ok"]
    problem = (f"{len(stuck)} line(s) above an axis limit that no slower feed relieves (worst: line 157, "
               f"E1 acceleration at {100 * worst['utilisation']:.0f} % of its limit)")
    assert report["verdict"]["problems"] == [problem]
    assert problem in res.output and out.exists()
