"""Programs converted with ``--allow-limits`` (issue 14's two leftovers): the report's
``limits.violations`` records each violation's peak (worst sample of its run) and where it
occurs, and ``verify`` checks such a program against the plan convert made.

Expected values come from outside the code under test: the written joint program itself (its
values, its block times 60 / F) or the time law by hand.

TILT (tests/test_objectives.py): B-76 C215 from the tool-down start tilts the wrist back until
A5 passes its 120 deg limit (the run stops there without --allow-limits), and the feed plan holds
the tilt back for A5's acceleration (the header's ``(feed limits: ...)`` line).
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine

TILT = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 B-76 C215 F3000\nN40 M30\n"
A5_MAX_DEG = 120.0  # kr500-rail's A5 range ends at 120 deg


def written_blocks(out: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Values (k, axes) in mm / deg of the written rs274-named blocks and each block's written
    time (s): the first block (G0 to the start) at 0, then the sum of the block times 60 / F."""
    vals, dts = [], []
    for line in out.read_text().splitlines():
        if "E1=" not in line:
            continue
        words = dict(re.findall(r"([A-Z][A-Z0-9_]*)=(-?[0-9.]+)", line))
        vals.append([float(words[n]) for n in names])
        f = re.search(r" F([0-9.]+)", line)
        dts.append(60.0 / float(f.group(1)) if f else 0.0)
    return np.array(vals), np.cumsum(dts)


def convert_tilt(tmp_path: Path, *args: str) -> tuple[Path, Path, dict, str]:
    src, out, rep = tmp_path / "tilt.nc", tmp_path / "tilt.joint.nc", tmp_path / "tilt.json"
    src.write_text(TILT)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--allow-limits",
                                    *args])
    # exit 1: the program is written, the verdict fails on the reported limit violation
    assert res.exit_code == 1 and "limit violation" in res.output, res.output
    return src, out, json.loads(rep.read_text()), res.output


def test_a_position_violation_records_the_peak_of_its_run_where_the_written_program_has_it(tmp_path: Path) -> None:
    """A5 beyond 120 deg: the written program (every IPO sample a block, 5 decimals) says where
    the run starts, where it peaks and where it ends; the report's record must say the same, the
    peak (not the first value past the limit) included. The whole tilt is line 3, so every
    sample's source line is 3."""
    m = load_machine()
    _, out, report, _ = convert_tilt(tmp_path)
    names = [a.name for a in m.axes]
    values, T = written_blocks(out, names)
    a5 = values[:, names.index("A5")]
    # no written value within its rounding of the limit: which blocks are beyond it is unambiguous
    assert np.all(np.abs(a5 - A5_MAX_DEG) > 1e-5)
    beyond = np.flatnonzero(a5 > A5_MAX_DEG)
    assert len(beyond) > 2 and np.all(np.diff(beyond) == 1)  # one run of consecutive blocks
    k_peak = beyond[np.argmax(a5[beyond])]
    assert beyond[0] < k_peak < beyond[-1]  # the peak lies inside the run: neither its start nor its end
    assert a5[k_peak] - a5[beyond[0]] > 0.1  # and well above the first value (0.22 deg here)
    (v,) = report["limits"]["violations"]
    assert (v["axis"], v["kind"], v["unit"], v["limit"]) == ("A5", "position", "deg", A5_MAX_DEG)
    assert v["peak"] == pytest.approx(a5[k_peak], abs=0.6e-5)  # half the last written digit
    assert v["at_s"] == pytest.approx(T[k_peak], abs=1e-6) and v["at_line"] == 3
    assert v["value"] == pytest.approx(a5[beyond[0]], abs=0.6e-5)  # the start, kept
    assert v["t"] == pytest.approx(T[beyond[0]], abs=1e-6) and v["line"] == 3
    assert v["end_s"] == pytest.approx(T[beyond[-1]], abs=1e-6)


LINE7 = "N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X7000 F180000\nN40 M30\n"


@pytest.mark.parametrize("chunk", [50, 333, 8192])
def test_a_speed_violation_is_one_run_with_its_peak_however_the_stream_is_chunked(tmp_path: Path, chunk: int) -> None:
    """The solver's own record, solved as programmed (no feed plan: the raw excess). With
    ``--rail offset=0`` the rail is the tool's X + 1000 mm exactly, so it moves at the path speed:
    7.9 m at F180000 (3000 mm/s) with the 2000 mm/s^2 path acceleration ramps up over 1.5 s,
    cruises 3400 mm (1.1333 s) and ramps down from t_d = 2.6333 s. The rail's limit is 2500 mm/s;
    the speed between IPO samples (4 ms grid from t = 0) is the mean over the step, the speed at
    its middle t_i - 0.002: above 2500 from t_i = 1.256 s (at 1.252 it is exactly 2500,
    2000 (1.252 - 0.002), not beyond), at 2508 mm/s there, up to 3000 mm/s in the cruise, and
    last above at t_i = 2.884 s (3000 - 2000 (t_i - 0.002 - t_d) > 2500 for t_i < 2.8853). One
    run, one violation, whether it spans 1 chunk or 30 (before, every chunk it touched gave a
    record of its own with the chunk's first value)."""
    from redundpost.pipeline import read_program, sample, solve
    from redundpost.solver.settings import ClikSettings

    src = tmp_path / "line7.nc"
    src.write_text(LINE7)
    m = load_machine()
    s = replace(ClikSettings.from_machine(m, rail="offset=0", allow_limits=True), stop_on_speed=False)
    found = []
    for step in solve(sample(read_program(src, None, m, runs=True), m, chunk_size=chunk), m, s, str(src)):
        if step.solution is not None:
            found.extend(step.solution.violations)
    (v,) = found
    assert (v.axis, v.kind, v.limit, v.line, v.peak_line) == ("E1", "speed", 2500.0, 3, 3)
    assert v.t == pytest.approx(1.256, abs=1e-9) and v.value == pytest.approx(2508.0, rel=1e-9)
    assert v.peak == pytest.approx(3000.0, rel=1e-9)
    t_d = 1.5 + 3400.0 / 3000.0
    assert 1.5 <= v.peak_t <= t_d + 0.004  # in the cruise (all its samples at 3000: any of them)
    assert v.end_t == pytest.approx(2.884, abs=1e-9)


def test_a_position_violation_across_chunk_boundaries_is_the_one_of_a_single_chunk(tmp_path: Path) -> None:
    """The tilt solved as programmed in chunks of 7 samples (its A5 run of about 20 samples
    crosses two or three boundaries) and in one chunk: the same violations, field for field, and
    the lower-side and speed limits never met (A5 only goes up past 120 deg)."""
    from dataclasses import astuple

    from redundpost.pipeline import read_program, sample, solve
    from redundpost.solver.settings import ClikSettings

    src = tmp_path / "tilt.nc"
    src.write_text(TILT)
    m = load_machine()
    s = replace(ClikSettings.from_machine(m, allow_limits=True), stop_on_speed=False)
    runs = {}
    for chunk in (7, 8192):
        found = []
        for step in solve(sample(read_program(src, None, m, runs=True), m, chunk_size=chunk), m, s, str(src)):
            if step.solution is not None:
                found.extend(step.solution.violations)
        runs[chunk] = [astuple(v) for v in found]
    assert runs[7] == runs[8192] and len(runs[7]) == 1
    (v,) = runs[7]
    assert v[:2] == ("A5", "position") and v[6] > v[2] > A5_MAX_DEG  # peak above the first value
