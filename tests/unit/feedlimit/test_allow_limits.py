"""Programs converted with ``--allow-limits``: the report's
``limits.violations`` records each violation's peak (worst sample of its run) and where it
occurs, and ``verify`` checks such a program against the plan convert made.

Expected values come from outside the code under test: the written joint program itself (its
values, its block times 60 / F) or the time law by hand.

TILT (tests/unit/solver/test_objectives.py): B-76 C215 from the tool-down start tilts the wrist back until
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
from variants import builtin_variant
from oracles.written import written_blocks

TILT = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 B-76 C215 F3000\nN40 M30\n"
A5_MAX_DEG = 120.0  # kr500-rail's A5 range ends at 120 deg


def convert_tilt(tmp_path: Path, *args: str) -> tuple[Path, Path, dict, str]:
    src, out, rep = tmp_path / "tilt.nc", tmp_path / "tilt.joint.nc", tmp_path / "tilt.json"
    src.write_text(TILT)
    # --rail auto: the CLIK's own rail, which lets A5 pass its limit (the default's planned rail
    # stands where the arm keeps A5 within its range, its margin relaxed); the trapezoid law, whose
    # feed plan holds the tilt back (the header's feed caps, which verify plans with)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--allow-limits",
                                    "--rail", "auto", "--time-law", "trapezoid", *args])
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
    # the peak is not the run's start (the null space rests where the path does, per unit of path
    # length: the run may peak at its last sample, where the tilt ends)
    assert beyond[0] < k_peak <= beyond[-1]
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


# --- verify of an --allow-limits program whose feed was held back ----------------------------

OUT_NAMES = {"rs274-named": "tilt.joint.nc", "linuxcnc": "tilt.ngc", "krl": "TILT.src"}


def finite_differences(values: np.ndarray, T: np.ndarray, m) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per written block its mean axis speeds over the block and the accelerations between
    consecutive blocks (output units), each beside its allowance for the written rounding (half
    the last digit: 4 decimals mm, 5 decimals deg; as tests/unit/feedlimit/test_feedlimit.py)."""
    h = np.array([0.5e-4 if a.kind == "prismatic" else 0.5e-5 for a in m.axes])
    vmax = np.array([a.max_speed * a.scale for a in m.axes])
    amax = np.array([a.max_acc * a.scale for a in m.axes])
    dt = np.diff(T)
    s = np.diff(values, axis=0) / dt[:, None]
    s_allow = vmax * (1 + 1e-6) + 2 * h / dt[:, None]
    mid = 0.5 * (dt[1:] + dt[:-1])
    a = np.diff(s, axis=0) / mid[:, None]
    a_allow = amax * (1 + 1e-6) + (2 * h / dt[1:, None] + 2 * h / dt[:-1, None]) / mid[:, None]
    return np.abs(s), s_allow, np.abs(a), a_allow


@pytest.mark.parametrize("dialect", sorted(OUT_NAMES))
def test_verify_checks_an_allow_limits_program_against_the_plan_convert_made(tmp_path: Path, dialect: str) -> None:
    """The tilt converted with --allow-limits: A5 beyond its range (reported, the program
    written) and the feed held back for A5's acceleration. verify re-plans the feed caps from
    the header; it used to plan them with positions beyond a range stopping the run, so it ended
    with convert's own stop message ("axis A5 position ... beyond its limit") instead of a verdict.

    What verify must say, from what the program does: it is on the path and reaches every block
    end; its time is the held-back plan's (0.44 s longer than programmed: a verify planning other
    caps, or none, fails the time check); the written blocks, differentiated by hand below, keep
    every axis' speed and acceleration within its limit; but A5's written values pass its range
    (+-120 deg) on a run of blocks, which a controller refuses: the range check fails the verdict
    (exit 1) at the first written block beyond, with the value the written program has there, and
    nothing else fails, with --accelerations as well. The header says the program was made with
    --allow-limits, in every dialect."""
    m = load_machine()
    out = tmp_path / OUT_NAMES[dialect]
    src, _, report, _ = convert_tilt(tmp_path, "--dialect", dialect, "-o", str(out))
    limits_line = [ln for ln in out.read_text().splitlines() if re.fullmatch(r"[(;]limits: --allow-limits: .*", ln)]
    assert len(limits_line) == 1, out.read_text()[:2000]
    assert any(ln.startswith(("(feed limits: ", ";feed limits: ")) for ln in out.read_text().splitlines())
    feed = report["feed_limited"]
    assert feed["stretches"][0]["axis"] == "A5" and feed["duration_s"] > feed["programmed_s"] + 0.4
    dense = dialect == "rs274-named"  # every IPO sample a block, read by hand below
    if dense:
        a5 = [a.name for a in m.axes].index("A5")
        values, T = written_blocks(out, [a.name for a in m.axes])
        beyond = np.flatnonzero(np.abs(values[:, a5]) > 120.0 + 0.5e-5)  # the range and the written rounding
        assert len(beyond) > 0
        motion = [i for i, ln in enumerate(out.read_text().splitlines(), 1) if "E1=" in ln]
    for extra in ([], ["--accelerations"]):
        res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), *extra])
        assert res.exit_code == 1, res.output
        assert f"{out}: FAIL" in res.output and "Traceback" not in res.output and "error" not in res.output
        assert "0 position, 0 orientation" in res.output and "coverage: all" in res.output
        time = re.search(r"time ([0-9.]+) s \(planned ([0-9.]+) s", res.output)
        assert time is not None and time.group(1) == time.group(2) == f"{feed['duration_s']:.3f}"
        found = re.search(r"range FAIL: (\d+) blocks, first line (\d+): A5 at ([0-9.]+) deg, beyond its range "
                          r"\[-120, 120\] deg", res.output)
        assert found is not None and float(found.group(3)) > 120.0, res.output
        if dense:
            assert (int(found.group(1)), int(found.group(2))) == (len(beyond), motion[beyond[0]])
            assert found.group(3) == f"{values[beyond[0], a5]:.10g}"
        assert "speed FAIL" not in res.output and "acceleration FAIL" not in res.output
        assert "progress FAIL" not in res.output and "timing FAIL" not in res.output
    if dense:  # the finite differences by hand
        assert T[-1] == pytest.approx(feed["duration_s"], abs=1e-6)
        s, s_allow, a, a_allow = finite_differences(values, T, m)
        assert np.all(s <= s_allow) and np.all(a <= a_allow)


def convert_cell_allowing_limits(tmp_path: Path, spec: Path, src: Path | None = None):
    """samples/kukacnc-cell.nc (or ``src``) converted with --allow-limits on the machine ``spec``:
    (source, joint program, report, CLI result), the run's limit violations reported (exit 1). The
    trapezoid law: its feed plan (the planned rail fails the verdict by the CLIK lag there and
    falls back to auto, whose rail lets A1 pass its range; the optimal law on the planned rail
    keeps A1 within it)."""
    src = src or Path(__file__).resolve().parents[3] / "samples" / "kukacnc-cell.nc"
    out, rep = tmp_path / "cell.joint.nc", tmp_path / "cell.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--machine", str(spec),
                                    "--allow-limits", "--time-law", "trapezoid"])
    assert res.exit_code == 1 and "limit violation" in res.output, res.output
    return src, out, rep, res


# A1's range cut to 90 deg: the cell's #MCS start puts A1 at 90 and 85 deg, within it, and its
# Cartesian part takes A1 to 91.56 deg (the rail, kept within its stroke by the solver, cannot be
# the axis beyond its range: tests/e2e/test_hostile_round3_rest.py)
A1_CUT = {"\nnullspace_share = 0.5 ": "\nnullspace_share = 1.0 ", "max = 185.0": "max = 90.0"}


def test_verify_reports_the_acceleration_excess_of_an_allow_limits_program_as_its_finding(tmp_path: Path) -> None:
    """samples/kukacnc-cell.nc with A1's range cut to 90 deg and nullspace_share 1.0 (a variant;
    position limits change no joint value), with --allow-limits: A1 beyond its range on two runs
    (reported), the feed held back at line 17 (the first Cartesian step after the #MCS joint
    move: the null-space pull at its full share of the limit per unit of path length, the feed's
    ramp on top, both slowed by a slower feed) and at line 20. verify must
    give its verdict, not stop: path, coverage and time pass; A1's written values beyond 90 deg
    fail the range check (exit 1, with and without --accelerations: a controller refuses them), at
    the first block and in the number of blocks the written values give; the acceleration excess
    is the acceleration finding, a note beside the verdict without --accelerations and one of its
    failures with it, at the block and in the number of blocks the written program's own finite
    differences give."""
    m = load_machine()
    # the null space given the whole of each axis' limits (the default 0.5 leaves the feed room and
    # then no acceleration is above a limit: tests/unit/feedlimit/test_nullspace_limits.py)
    spec = builtin_variant(tmp_path, A1_CUT, "short-a1.toml")
    src, out, rep, res = convert_cell_allowing_limits(tmp_path, spec)
    # the null-space pull is per unit of path length, so a slower feed slows it too: the feed plan
    # relieves the rail's acceleration at line 17 (it used to be announced as one no feed relieves)
    assert "a slower feed does not relieve" not in res.output
    assert "feed held back on" in res.output and "(first: line 17, 6000 -> " in res.output
    report = json.loads(rep.read_text())
    names = [a.name for a in m.axes]
    values, T = written_blocks(out, names)
    # A1's position violations: their peaks are the written A1's maxima on either side of its
    # return below 90 deg
    a1 = values[:, 1]
    beyond = np.flatnonzero(a1 > 90.0)
    runs = np.split(beyond, np.flatnonzero(np.diff(beyond) > 1) + 1)
    viol = report["limits"]["violations"]
    assert [(v["axis"], v["kind"]) for v in viol] == [("A1", "position")] * len(runs) and len(runs) == 2
    for v, run in zip(viol, runs):
        assert v["peak"] == pytest.approx(a1[run].max(), abs=0.6e-5)
        ties = run[np.abs(a1[run] - a1[run].max()) <= 1e-5]  # the axes standing at the peak: any of them
        assert np.abs(T[ties] - v["at_s"]).min() <= 1e-6
    # the acceleration excess by hand: which written blocks, and the file line of the first
    s, s_allow, a, a_allow = finite_differences(values, T, m)
    assert np.all(s <= s_allow)
    over = np.flatnonzero((a > a_allow).any(axis=1))
    # E1 within 1.25 times its limit at most: the feed's start ramp on top of the null-space pull,
    # which is held within its share (nullspace_share 1.0) of the rail's acceleration (the samples
    # show 1.12 times the limit at line 17; the written blocks, none shorter than an IPO cycle,
    # may straddle that step)
    assert np.all(a[:, 0] <= 1.25 * m.axes[0].max_acc * 1e3)
    lines = [i for i, ln in enumerate(out.read_text().splitlines(), 1) if "E1=" in ln]
    a1_beyond = np.flatnonzero(a1 > 90.0 + 0.5e-5)  # the written A1 past the cut range
    for extra, enforced in (([], False), (["--accelerations"], True)):
        res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--machine", str(spec), *extra])
        assert res.exit_code == 1, res.output  # A1 beyond its range fails the verdict either way
        assert "Traceback" not in res.output and "error" not in res.output
        assert "coverage: all 8 block ends reached" in res.output and "time FAIL" not in res.output
        assert "0 position, 0 orientation" in res.output
        assert f"range FAIL: {len(a1_beyond)} blocks, first line {lines[a1_beyond[0]]}: A1 at" in res.output
        if len(over):  # a[k] lies between blocks k + 1 and k + 2: it is the later block's
            acc = f"acceleration FAIL: {len(over)} blocks, first line {lines[over[0] + 2]}: E1 at"
            assert (acc in res.output) and (("note, not in the verdict" in res.output) != enforced), res.output
        else:  # the written program's finite differences are within the limits: no finding
            assert "acceleration FAIL" not in res.output, res.output


def test_violations_are_in_the_controllers_values_with_an_axis_sign_and_offset(tmp_path: Path) -> None:
    """The cut A1 of the test above (range to 90 deg), its A1 now written with sign -1 and offset
    180 deg (controller value = 180 - A1 deg; the program's #MCS values are controller values, so
    its X85 becomes X95 here for the same joint posture, and the run is the same): a position
    violation's value, peak and limit are what the controller reads, as the written program has
    them (verify's range check's convention): limit 180 - 90 = 90 deg, now the lower end (beyond:
    below it), the peak the least written A1 of each run, read from the written file here."""
    spec = builtin_variant(tmp_path, {**A1_CUT, 'name = "A1"\njoint = "a1"\nsign = 1\noffset = 0.0':
                                      'name = "A1"\njoint = "a1"\nsign = -1\noffset = 180.0'}, "signed-a1.toml")
    cell = (Path(__file__).resolve().parents[3] / "samples" / "kukacnc-cell.nc").read_text()
    assert cell.count("N10 G00 X85.000000 ") == 1 and cell.count("N9 G00 X90.000000 ") == 1
    src = tmp_path / "kukacnc-cell.nc"
    src.write_text(cell.replace("N10 G00 X85.000000 ", "N10 G00 X95.000000 "))
    _, out, rep, _ = convert_cell_allowing_limits(tmp_path, spec, src)
    names = [a.name for a in load_machine(str(spec)).axes]
    values, T = written_blocks(out, names)
    a1 = values[:, 1]
    beyond = np.flatnonzero(a1 < 90.0)
    runs = np.split(beyond, np.flatnonzero(np.diff(beyond) > 1) + 1)
    viol = [v for v in json.loads(rep.read_text())["limits"]["violations"] if v["kind"] == "position"]
    assert len(viol) == len(runs) >= 1
    for v, run in zip(viol, runs):
        assert v["axis"] == "A1" and v["limit"] == pytest.approx(90.0, abs=1e-9)
        assert v["value"] < 90.0 and v["peak"] <= v["value"]
        assert v["peak"] == pytest.approx(a1[run].min(), abs=0.6e-5)
        # where the axes stand at the peak (the path at rest, so the null space too), every block
        # written there has the peak's value: the record's time is one of theirs
        ties = run[np.abs(a1[run] - a1[run].min()) <= 1e-5]
        assert np.abs(T[ties] - v["at_s"]).min() <= 1e-6
