"""The optimal time law read as a written program reads it: finite differences of the joints over
the law's own steps within every axis' acceleration share, where TOPP-RA holds them at its grid
points only (q'' there from three-point differences).

Expected values computed here from the joints and the step times (speed per step, acceleration as
the change of speed over the mean of two steps), not from the code under test; the kr500-rail
limits by hand (E1 2000 mm/s^2).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.path import topp
from redundpost.timeoptimal import _within_by_differences
from oracles.written import written_motion

ROOT = Path(__file__).resolve().parents[3]


def _differences(q: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Per axis the largest |acceleration| by finite differences over the steps."""
    V = np.diff(q, axis=0) / steps[:, None]
    return np.abs(np.diff(V, axis=0) / (0.5 * (steps[1:] + steps[:-1]))[:, None]).max(axis=0)


def test_a_curvature_switching_on_inside_a_step_is_held_within_the_limit():
    """A rail whose curvature switches on between two grid points (q = 20 (s - 0.1025)^2 after
    s = 0.1025, the grid 5 mm apart) beside the tool's arc length, both at 2 m/s^2: TOPP-RA alone
    plans the rail at 2.37 m/s^2 by finite differences (its q'' at the grid points misses part of
    the switch); the checked law keeps both axes within 2 m/s^2, a little longer."""
    sig = np.linspace(0.0, 0.2, 41)
    q = np.column_stack([np.where(sig > 0.1025, 20.0 * (sig - 0.1025) ** 2, 0.0), sig])
    qs, qss = topp.derivatives(sig, q)
    amax = np.array([2.0, 2.0])
    c = np.broadcast_to(amax, qs.shape)
    x_max = np.ones(len(sig))
    _, plain = topp.parameterize(sig, x_max, qs, qss, c)
    assert _differences(q, plain)[0] > 1.15 * amax[0]  # the case the check is for
    x, steps = _within_by_differences(sig, x_max, qs, qss, c, q, amax)
    assert np.all(_differences(q, steps) <= amax * (1 + 1e-6))
    assert plain.sum() < steps.sum() < 1.1 * plain.sum()
    assert x[0] == 0.0 and x[-1] == 0.0  # still rest to rest


def test_kukacnc_cell_under_auto_runs_the_optimal_law_within_its_accelerations(tmp_path: Path):
    """samples/kukacnc-cell.nc with --rail auto --time-law optimal: convert's verdict passes (its
    verify of the written program), and the written blocks by finite differences keep E1 within
    2000 mm/s^2 (allowing the written rounding), where they read 2194 mm/s^2 before."""
    m = load_machine("kr500-rail")
    src, out = ROOT / "samples" / "kukacnc-cell.nc", tmp_path / "cell.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", "auto", "--time-law", "optimal"])
    assert res.exit_code == 0, res.output
    assert re.search(r"verify of the written program: PASS", res.output), res.output
    names = [a.name for a in m.axes]
    V, dt = written_motion(out, names)
    s = np.diff(V, axis=0) / dt[:, None]
    mid = 0.5 * (dt[1:] + dt[:-1])
    a = np.diff(s, axis=0) / mid[:, None]
    e1 = names.index("E1")
    allow = 2000.0 * (1 + 1e-6) + (2 * 0.5e-4 / dt[1:] + 2 * 0.5e-4 / dt[:-1]) / mid
    assert np.all(np.abs(a[:, e1]) <= allow), np.max(np.abs(a[:, e1]) / allow)
    assert np.ptp(V[:, e1]) > 100.0  # the null space moved the rail


def test_the_rail_braking_to_its_stroke_end_under_auto_stays_within_its_acceleration(tmp_path: Path):
    """samples/line.nc on kr500-rail with the rail's stroke cut to 1200 mm, --rail auto: the null
    space brakes the rail to its stroke end (per unit of path length) and the arm reaches on. The
    written blocks by finite differences keep E1 within 2000 mm/s^2 (allowing the written
    rounding), where the resampled rail's Hermite read 2112 mm/s^2 over the IPO cycles while the
    law's own grid steps read 1900, and the rail is never written beyond 1200 mm."""
    m = load_machine("kr500-rail")
    toml = Path(m.toml_path).read_text().replace("max = 8500.0", "max = 1200.0")
    spec = tmp_path / "cell.toml"
    spec.write_text(toml.replace('urdf = "kr500-rail.urdf"', f'urdf = "{m.urdf_path}"'))
    src, out = ROOT / "samples" / "line.nc", tmp_path / "line.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--machine", str(spec), "--rail", "auto",
                                    "--time-law", "optimal"])
    assert res.exit_code == 0, res.output
    names = [a.name for a in m.axes]
    V, dt = written_motion(out, names)
    e1 = names.index("E1")
    assert V[:, e1].max() <= 1200.0 and V[:, e1].max() > 1199.99  # it reaches the stroke end
    s = np.diff(V, axis=0) / dt[:, None]
    mid = 0.5 * (dt[1:] + dt[:-1])
    a = np.diff(s, axis=0) / mid[:, None]
    allow = 2000.0 * (1 + 1e-6) + (2 * 0.5e-4 / dt[1:] + 2 * 0.5e-4 / dt[:-1]) / mid
    assert np.all(np.abs(a[:, e1]) <= allow), np.max(np.abs(a[:, e1]) / allow)
    assert np.abs(a[:, e1]).max() > 1500.0  # it brakes near its limit
