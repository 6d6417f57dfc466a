"""The same end-to-end checks on every built-in machine (kr500-rail, kr10-rail).

Programs are written around each machine's home TCP pose, so one text fits both; expected values
come from the program's geometry (the line the tool must stay on) and from FK of the written joint
values, not from the solver.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.jobs.check import check_file
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import builtin_machines, load_machine
from redundpost.pipeline import InputOptions
from redundpost.quality.verify import verify

MACHINES = ["kr500-rail", "kr10-rail"]
MOTION = re.compile(r"^N\d+ G[01] ")


def test_both_machines_are_built_in() -> None:
    assert set(MACHINES) <= set(builtin_machines())
    out = CliRunner().invoke(main, ["machine", "list"])
    assert out.exit_code == 0 and out.output.split() == sorted(builtin_machines())


def _home(m) -> tuple[float, ...]:
    return tuple(round(v, 4) for v in m.tcp_abc(m.q_home))


def _cartesian(m) -> str:
    x, y, z, a, b, c = _home(m)
    return (f"G90 G94 G17\nN10 G0 X{x} Y{y} Z{z} A{a} B{b} C{c}\nN20 T1 M6\nN30 G1 Z{z - 40:.4f} F3000\n"
            f"N40 G1 X{x + 400:.4f}\nN50 G3 X{x + 400:.4f} Y{y + 80:.4f} I0 J40\nN60 G1 X{x:.4f} A{a - 20:.4f}\n"
            f"N70 G4 P0.2\nN80 G0 Z{z:.4f}\nM30\n")


def _rows(path: Path, m) -> np.ndarray:
    names = [a.name for a in m.axes]
    rows = []
    for line in path.read_text().splitlines():
        if MOTION.match(line):
            words = dict(re.findall(r"\b([A-Z]\d)=(-?\d+\.\d+)", line))
            rows.append([float(words[n]) for n in names])
    return np.array(rows)


@pytest.mark.parametrize("name", MACHINES)
def test_cartesian_program_end_to_end(name: str, tmp_path: Path) -> None:
    m = load_machine(name)
    src = tmp_path / "cell.nc"
    src.write_text(_cartesian(m))
    out = tmp_path / "cell.joint.nc"
    r = convert(src, out, ConvertSettings.build(name, rail="auto"))  # auto: the weighted rail on purpose
    rep = r.report
    assert r.ok, r.problems
    assert rep["emitted"]["position_dev_mm_max"] < 0.01 and rep["lyapunov"]["stable"]
    assert rep["rail_mm"]["travel"] > 300.0  # the 400 mm line runs mostly on the rail (weight 0.1)
    lines = [ln for ln in out.read_text().splitlines() if MOTION.match(ln)]
    assert lines[0].split()[1] == "G0" and all(ln.split()[1] == "G1" for ln in lines[1:])
    assert sum(60.0 / float(ln.rsplit("F", 1)[1]) for ln in lines[1:]) == pytest.approx(rep["duration_s"], rel=1e-7)
    # FK of the written values: the N40 line (y = y0, z = z0 - 40 mm) from x0 to x0 + 400 mm, then
    # the half circle of radius 40 mm about (x0 + 400, y0 + 40) whose rightmost point is x0 + 440
    x, y, z = (v / 1000.0 for v in _home(m)[:3])
    P, _ = m.fk_batch(m.from_output(_rows(out, m)))
    on_line = (np.abs(P[:, 1] - y) < 1e-6) & (np.abs(P[:, 2] - (z - 0.04)) < 1e-6) & (P[:, 0] <= x + 0.4 + 1e-6)
    assert P[on_line, 0].min() == pytest.approx(x, abs=1e-5) and P[on_line, 0].max() == pytest.approx(x + 0.4, abs=1e-5)
    assert np.count_nonzero(on_line) > 100
    assert P[:, 0].max() == pytest.approx(x + 0.44, abs=1e-5)
    # auto's null-space motion is per unit of path length: it comes to rest with the tool, so the
    # verdict with the accelerations (and the rest at the end) passes too
    assert verify(out, src, m, accelerations=False).passed
    done = verify(out, src, m)
    assert done.passed and done.stop.ok
    again = tmp_path / "again.nc"
    convert(src, again, ConvertSettings.build(name, rail="auto"))
    assert again.read_bytes() == out.read_bytes()


@pytest.mark.parametrize("name", MACHINES)
def test_kukacnc_program_end_to_end(name: str, tmp_path: Path) -> None:
    m = load_machine(name)
    home = " ".join(f"{w}{v:.6f}" for w, v in zip("XYZABC", np.degrees(m.q_home[1:])))
    src = tmp_path / "cell.nc"
    src.write_text(f"N1 G90\n#HSC [BSPLINE PATH_DEV 0.0100 TRACK_DEV 0.0100]\nN2 #CS OFF ALL\nN3 #MCS ON\n"
                   f"N4 G00 {home}\nN5 #MCS OFF\nN6 #CS ON[1][10,-5,-30,0,0,10]\n#HSC ON\n"
                   f"N7 G01 X0 Y0 Z0 A90 B0 C180 F2400\nN8 G01 X200\nN9 G01 Y40\n#HSC OFF\nN10 #CS OFF ALL\nN11 M30\n")
    out = tmp_path / "cell.joint.nc"
    r = convert(src, out, ConvertSettings.build(name))
    assert r.ok, r.problems
    rows = _rows(out, m)
    assert rows[0] == pytest.approx(m.to_output(m.q_home), abs=1e-9)  # the #MCS posture, rail at home
    p, _ = m.fk(m.from_output(rows[-1]))
    R10 = np.array([[np.cos(np.radians(10)), -np.sin(np.radians(10))], [np.sin(np.radians(10)), np.cos(np.radians(10))]])
    xy = np.array([0.010, -0.005]) + R10 @ np.array([0.200, 0.040])
    assert p * 1000 == pytest.approx([xy[0] * 1000, xy[1] * 1000, -30.0], abs=0.01)
    assert verify(out, src, m).passed


@pytest.mark.parametrize("name", MACHINES)
def test_start_from_home_fills_the_first_block(name: str, tmp_path: Path) -> None:
    m = load_machine(name)
    x, y, z, a, b, c = _home(m)
    src = tmp_path / "sparse.nc"
    src.write_text(f"g0 x{x} y{y} z{z - 20}\ng1 x{x + 100} f2000\nm30\n")
    r = convert(src, tmp_path / "o.nc", ConvertSettings.build(name, start_from_home=True))
    assert r.ok and r.report["start_from_home"] == {"line": 1, "filled": ["A", "B", "C"]}
    assert check_file(src, initial=tuple(v * (1e-3 if i < 3 else np.pi / 180) for i, v in enumerate((x, y, z, a, b, c))),
                      ).segments == 1
    assert verify(tmp_path / "o.nc", src, m, inputs=InputOptions(start_from_home=True)).passed
