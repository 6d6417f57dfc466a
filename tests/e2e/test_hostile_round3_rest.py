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
from oracles.written import written_blocks

REPO = Path(__file__).resolve().parents[2]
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
    written 4 decimals' rounding (0.5e-4 mm a value) can make of each difference. The trapezoid
    law's feed plan (the share is the null space's in time there; the optimal law retimes the
    recorded rail within 0.95 of the axis' own acceleration, not the share)."""
    out, rep = tmp_path / "w.nc", tmp_path / "w.json"
    res = _run(["convert", str(WING), "-o", str(out), "--report", str(rep), "--rail", "deadband=300", "-q",
                "--time-law", "trapezoid", *extra])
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
    """samples/ring-chamfer.nc (free spin) under --rail auto: its feed plan converges (every line
    whose cap helped kept it, a capped line's neighbours share its acceleration cap), so no line
    is left above a limit and both the conversion's verdict and verify (axis accelerations in its
    verdict) pass. A line a slower feed does not relieve would fail the verdict, naming the worst
    line, its axis and its utilisation: the rule on that conversion's own report with such a line."""
    from redundpost.machine.model import load_machine
    from redundpost.quality.verdict import Verdict

    src = REPO / "samples" / "ring-chamfer.nc"
    out, rep = tmp_path / "r.nc", tmp_path / "r.json"
    res = _run(["convert", str(src), "-o", str(out), "--report", str(rep), "--rail", "auto"])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["feed_limited"]["not_feed_driven"] == [] and report["verdict"]["ok"]
    res = _run(["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output
    verdict = Verdict.from_machine(load_machine())
    assert verdict.judge(report) == (True, [])
    stuck = [{"line": 171, "axis": "E1", "limit": "acceleration", "utilisation": 9.47},
             {"line": 12, "axis": "A4", "limit": "speed", "utilisation": 1.2}]
    report["feed_limited"]["not_feed_driven"] = stuck
    assert verdict.judge(report) == (False, ["2 line(s) above an axis limit that no slower feed relieves (worst: "
                                             "line 171, E1 acceleration at 947 % of its limit)"])


# --- the rail's stroke under --rail auto ----------------------------------------------------------

# a line along the rail from X 1500 to X -500: the rail (home 1000 mm, stroke 0 .. 8500 mm) follows
# the tool and would need -340 mm at the end; with the rail at 0 the arm reaches the whole line
TO_RAIL_END = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 X-500 F6000\nM30\n"


def test_auto_keeps_the_rail_within_its_stroke_and_the_arm_takes_over(tmp_path):
    """--rail fixed=0 converts this line; --rail auto stopped at t = 18.78 s with `axis E1 position
    -0.3380 mm beyond its limit 0.0000 mm`. Now the step brakes the rail before the end of its
    stroke at nullspace_share (0.5) of its 2000 mm/s^2 (per unit of path length: at the null space's
    reference path speed), holds it at 0 mm while the tool goes on,
    and the arm reaches the rest: exit 0, the rail's lowest written value exactly 0, the written
    program within the rail's acceleration (verify --accelerations)."""
    src = _program(tmp_path, TO_RAIL_END)
    res = _run(["convert", str(src), "-o", str(tmp_path / "f.nc"), "-q", "--rail", "fixed=0"])
    assert res.exit_code == 0, res.output
    out, rep = tmp_path / "a.nc", tmp_path / "a.json"
    res = _run(["convert", str(src), "-o", str(out), "--report", str(rep), "-q", "--rail", "auto"])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["rail_mm"]["min"] == 0.0 and report["verdict"]["ok"]
    values, t = written_blocks(out, NAMES)
    assert values[:, 0].min() == 0.0 and values[-1, 0] == 0.0
    # the rail stands at 0 for a while before the end (the tool, at 100 mm/s, goes on without it)
    at_end = np.flatnonzero(values[:, 0] == 0.0)
    assert t[-1] - t[at_end[0]] > 0.5
    acc = np.abs(_accelerations(values, t)[:, 0])
    assert acc.max() <= 2000.0  # the feed-driven start within the rail's own limit
    near = values[1:-1, 0] < 50.0  # braking from 100 mm/s at 1000 mm/s^2 takes 5 mm
    # the braking curve is per unit of path length (1000 mm/s^2 at the null space's reference path
    # speed, 50 mm/s; four times that in time at 100 mm/s): the feed plan holds the tool back
    # there so the rail brakes within its own 2000 mm/s^2 (plus the written rounding), and it brakes
    assert acc[near].max() <= 2000.0 + 2 * 1e-4 / 0.004 ** 2 and acc[near].max() > 900.0
    res = _run(["verify", str(out), "--against", str(src), "--accelerations"])
    assert res.exit_code == 0, res.output


def test_rounding_noise_at_a_limit_is_not_beyond_it():
    """A joint at its end to the last bits of floating point (the rail at -9.8e-15 mm against its
    0 mm end) is at the end, not beyond it; a micrometre beyond still is a violation."""
    from redundpost.machine.model import load_machine
    from redundpost.solver.clik import POSITION_NOISE, ClikSolver
    from redundpost.solver.settings import ClikSettings
    from redundpost.solver import kernels as kern

    m = load_machine()
    solver = ClikSolver(m, ClikSettings.from_machine(m))
    lo, hi, vmax = solver._limits
    j = next(a for a in m.axes if a.name == "E1").q_index
    Q = np.tile(m.q_home, (3, 1))
    Q[1, j], Q[2, j] = -9.8e-18, 8.5 + 4e-16  # m: -9.8e-15 mm, the far end plus rounding
    first = np.empty((Q.shape[1], 3), dtype=np.int64)
    kern.first_limit_hits(Q, Q[0], np.full(3, 0.004), lo, hi, vmax, first)
    assert (first[j, :2] == -1).all()
    Q[1, j] = -1e-6  # 1 um beyond: a violation
    kern.first_limit_hits(Q, Q[0], np.full(3, 0.004), lo, hi, vmax, first)
    assert first[j, 0] == 1 and POSITION_NOISE < 1e-6


# --- warnings in batch; batch -q -----------------------------------------------------------------

def test_batch_shows_each_files_warnings_and_stores_them_in_its_report(tmp_path):
    """samples/kukacnc-cell.nc warns (once each) about #HSC, its G54 work offset and #PTP, which an
    operator needs; convert printed them, batch dropped them. Now batch prints them as the file
    finishes, naming the file as given, and each report (convert's too) has the ``warnings`` list,
    in the order convert prints them, the file named as the report's ``source`` (its name); a file
    without warnings has an empty list."""
    cell = REPO / "samples" / "kukacnc-cell.nc"
    rep = tmp_path / "c.json"
    res = _run(["convert", str(cell), "-o", str(tmp_path / "c.nc"), "--report", str(rep)])
    assert res.exit_code == 0, res.output
    printed = [ln[len("redundpost: warning: "):] for ln in res.stderr.splitlines()
               if ln.startswith("redundpost: warning: ")]
    assert len(printed) == 3 and any("#PTP" in w for w in printed)
    # the report names the file as its "source" does, by its name (no absolute paths)
    assert json.loads(rep.read_text())["warnings"] == [w.replace(str(cell), "kukacnc-cell.nc") for w in printed]
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    (indir / "cell.nc").write_text(cell.read_text())
    (indir / "line.nc").write_text((REPO / "samples" / "line.nc").read_text())
    res = _run(["batch", str(indir), "-o", str(outdir), "-j", "1"])
    assert res.exit_code == 0, res.output
    shown = [ln for ln in res.stderr.splitlines() if ln.startswith("redundpost: warning: ")]
    expect = [f"redundpost: warning: {w.replace(str(cell), str(indir / 'cell.nc'))}" for w in printed]
    assert shown == expect, res.stderr
    stored = json.loads((outdir / "cell.report.json").read_text())["warnings"]
    assert stored == [w.replace(str(cell), "cell.nc") for w in printed]
    assert json.loads((outdir / "line.report.json").read_text())["warnings"] == []
    assert "2 files, 2 ok, 0 failed" in res.stdout


def test_batch_quiet_prints_no_table_only_the_failures(tmp_path):
    """README: -q/--quiet is shared by convert and batch, and batch's progress says nothing with
    -q; yet the table was printed. With -q: nothing on stdout, no warnings, no progress; a failing
    file is one line on stderr (the exit code's reason), exit 1."""
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    (indir / "cell.nc").write_text((REPO / "samples" / "kukacnc-cell.nc").read_text())
    res = _run(["batch", str(indir), "-o", str(outdir), "-j", "1", "-q"])
    assert res.exit_code == 0 and res.stdout == "" and res.stderr == "", res.output
    (indir / "bad.nc").write_text("G90\nG1 X1 Q#\n")
    res = _run(["batch", str(indir), "-o", str(outdir), "-j", "1", "-q"])
    assert res.exit_code == 1 and res.stdout == "", res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"FAIL bad.nc: {indir / 'bad.nc'}:2:"), res.stderr


def test_what_follows_m30_does_not_fail_a_run_with_warnings(tmp_path):
    """A program that opens with % and ends with M30 but no closing %: with -q it converted, without
    -q (warnings on, so the lines after M30 were read to warn about them) it failed with `program
    starts with '%' but has no closing '%' line`. The lines after the end are not the program's:
    both convert."""
    src = _program(tmp_path, "%\nG90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 X1600 F6000\nM30\nG1 X1700\n")
    res = _run(["convert", str(src), "-o", str(tmp_path / "o.nc")])
    assert res.exit_code == 0 and f"{src}:6:1: the program ended with M2/M30 on line 5" in res.stderr, res.output
    res = _run(["convert", str(src), "-o", str(tmp_path / "o.nc"), "-q"])
    assert res.exit_code == 0 and res.output == "", res.output


# --- slow-feed typos -----------------------------------------------------------------------------

SLOW_F = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 X1510 F0.1\nM30\n"  # 10 mm at 0.1 mm/min: 100 min
SLOW_G93 = "G90 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG93 G1 X1510 F0.001\nM30\n"  # 1 / 0.001 min: 16.7 h


def _warnings(res) -> list[str]:
    return [ln[len("redundpost: warning: "):] for ln in res.stderr.splitlines() if ln.startswith("redundpost: warning: ")]


def test_a_slow_feed_typo_warns_at_its_block(tmp_path):
    """F0.1 over 10 mm (100 min) and G93 F0.001 (one block of 1000 min) passed without a word under
    the 24 h cap. Now: a feed move programmed longer than [limits] block_warn_s (default 300 s)
    warns at its line, with the time (10 mm / 0.1 mm/min = 100 min; 1 / 0.001 min = 16.7 h), and
    a G94 feed below [limits] feed_warn_mm_min (default 1 mm/min) warns too; check says so before
    anything is sampled."""
    slow, slow93 = _program(tmp_path, SLOW_F, "slow.nc"), _program(tmp_path, SLOW_G93, "slow93.nc")
    res = _run(["check", str(slow)])
    assert res.exit_code == 0
    assert _warnings(res) == [
        f"{slow}:3:1: feed 0.1 mm/min is far below the feeds robots mill and trim with ([limits] "
        "feed_warn_mm_min = 1): a typo?",
        f"{slow}:3:1: this move is programmed to take 100.0 min (10 mm at F0.1 mm/min), longer than [limits] "
        "block_warn_s = 300 s: a feed typo?"]
    res = _run(["check", str(slow93)])
    assert _warnings(res) == [f"{slow93}:3:5: this move is programmed to take 16.7 h (G93 F0.001), longer than "
                              "[limits] block_warn_s = 300 s: a feed typo?"]
    res = _run(["check", str(REPO / "samples" / "wing-edge.nc")])  # real feeds: no warning
    assert res.exit_code == 0 and _warnings(res) == []


def test_the_slow_feed_thresholds_are_the_machines_and_reach_convert(tmp_path):
    """[limits] block_warn_s = 10 on a 1500 mm line at F6000 (15 s): convert warns and its report
    keeps the warning; block_warn_s = 0 and feed_warn_mm_min = 0 switch both off; a negative value
    is refused naming the TOML key."""
    src = _program(tmp_path, "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 X3000 F6000\nM30\n")
    spec = builtin_variant(tmp_path, {"[path]": "[limits]\nblock_warn_s = 10.0\n\n[path]"}, "ten.toml")
    rep = tmp_path / "r.json"
    res = _run(["convert", str(src), "-o", str(tmp_path / "o.nc"), "--machine", str(spec), "--report", str(rep)])
    assert res.exit_code == 0, res.output
    expect = "3:1: this move is programmed to take 15 s (1500 mm at F6000 mm/min), longer than [limits] " \
             "block_warn_s = 10 s: a feed typo?"
    assert _warnings(res) == [f"{src}:{expect}"]
    assert json.loads(rep.read_text())["warnings"] == [f"p.nc:{expect}"]
    off = builtin_variant(tmp_path, {"[path]": "[limits]\nblock_warn_s = 0.0\nfeed_warn_mm_min = 0.0\n\n[path]"},
                          "off.toml")
    res = _run(["check", str(_program(tmp_path, SLOW_F, "slow.nc")), "--machine", str(off)])
    assert res.exit_code == 0 and _warnings(res) == []
    bad = builtin_variant(tmp_path, {"[path]": "[limits]\nblock_warn_s = -1.0\n\n[path]"}, "bad.toml")
    res = _run(["check", str(src), "--machine", str(bad)])
    assert res.exit_code == 2 and "[limits] block_warn_s" in res.output, res.output


# --- block delete --------------------------------------------------------------------------------

BLOCK_DELETE = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\n/G1 X1600 F6000\nG1 X1700 F6000\n/G1 X1800\nM30\n"


@pytest.mark.parametrize("switch, path_mm, says", [
    (None, 300.0, "this block and every later '/' block run (the block delete switch off, the default); "
                  "--block-delete on skips them, as a controller with the switch on does"),
    ("off", 300.0, "this block and every later '/' block run"),
    ("on", 200.0, "this block and every later '/' block are skipped (--block-delete on)")])
def test_block_delete_is_a_switch_and_says_which_way_it_is(tmp_path, switch, path_mm, says):
    """Two '/' blocks (lines 3 and 5) around a plain one, at 100 mm/s: they ran without a word.
    Now one warning at the first '/' block says whether they run (the default, the switch off:
    X 1500 -> 1800, 300 mm) or are skipped (--block-delete on, as a controller with the switch on:
    X 1500 -> 1700 along line 4 only, 200 mm); check reads the same."""
    src = _program(tmp_path, BLOCK_DELETE)
    option = [] if switch is None else ["--block-delete", switch]
    rep = tmp_path / "r.json"
    res = _run(["convert", str(src), "-o", str(tmp_path / "o.nc"), "--report", str(rep), *option])
    assert res.exit_code == 0, res.output
    warned = _warnings(res)
    assert len(warned) == 1 and warned[0].startswith(f"{src}:3:1: block delete '/': {says}"), warned
    report = json.loads(rep.read_text())
    # the planned time: the path at 100 mm/s plus the ramps at 2000 mm/s^2 (0.05 s)
    assert report["duration_s"] == pytest.approx(path_mm / 100.0 + 0.05, abs=0.01)
    res = _run(["check", str(src), *option])
    assert f"path {path_mm:.3f} mm" in res.stdout, res.output


# --- APT number ranges ---------------------------------------------------------------------------

@pytest.mark.parametrize("statement, column, says", [
    ("GOTO/1E300,0,0", 6, "number '1E300' is out of range (|value| <= 1e+12)"),
    ("GOTO/1500,1e999,0", 11, "number '1e999' is out of range (|value| <= 1e+12)"),
    ("GOTO/1E10,0,0", 6, "GOTO: number '1E10' is out of range for a coordinate (|value| <= 1e+09)"),
    ("FROM/1500,0,2E9", 13, "FROM: number '2E9' is out of range for a coordinate (|value| <= 1e+09)"),
    ("FEDRAT/1E13", 8, "number '1E13' is out of range (|value| <= 1e+12)"),
])
def test_apt_numbers_have_rs274s_range_limits(tmp_path, statement, column, says):
    """GOTO/1E300 leaked numpy RuntimeWarnings and planned "inf s". APT numbers now have RS274's
    limits (coordinates 1e9 in the file's unit, any number 1e12, infinities refused), each a
    located exit-2 error at the number's column, with no RuntimeWarning on the way (warnings are
    errors in this run)."""
    import subprocess
    import sys

    src = _program(tmp_path, f"PARTNO/T\nUNITS/MM\nFROM/1500,0,1000\nFEDRAT/1000\n{statement}\nFINI\n", "a.apt")
    line = 3 if statement.startswith("FROM") else 5
    if statement.startswith("FROM"):
        src.write_text(f"PARTNO/T\nUNITS/MM\n{statement}\nFEDRAT/1000\nGOTO/1600,0,1000\nFINI\n")
    for command in (["convert", str(src), "-o", str(tmp_path / "o.nc")], ["check", str(src)]):
        res = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", "redundpost.cli", *command],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2, res.stderr
        assert res.stderr == f"redundpost: error: {src}:{line}:{column}: {says}\n", res.stderr
    assert not (tmp_path / "o.nc").exists()


# --- machine files: a BOM, absurd limits ---------------------------------------------------------

def test_a_machine_toml_with_a_utf8_bom_is_read(tmp_path):
    """Windows editors write a UTF-8 byte order mark: the TOML was "malformed" at line 1, column 1.
    It is not TOML and is dropped: the machine converts the line sample as the built-in does."""
    spec = builtin_variant(tmp_path, {}, "bom.toml")
    spec.write_bytes(b"\xef\xbb\xbf" + spec.read_bytes())
    line = REPO / "samples" / "line.nc"
    with_bom, plain = tmp_path / "bom.nc", tmp_path / "plain.nc"
    res = _run(["convert", str(line), "-o", str(with_bom), "-q", "--machine", str(spec)])
    assert res.exit_code == 0, res.output
    assert _run(["convert", str(line), "-o", str(plain), "-q"]).exit_code == 0
    strip = lambda text: [ln for ln in text.splitlines() if not ln.startswith("(machine")]  # noqa: E731
    assert strip(with_bom.read_text()) == strip(plain.read_text())


@pytest.mark.parametrize("machine, edit, says", [
    ("kr500-rail", ("max_speed = 2500.0", "max_speed = 1e-300"),
     "[axes 1] E1: max_speed must be between 0.001 and 1e+09 mm/s, got 1e-300 mm/s"),
    ("kr500-rail", ("max_acceleration = 2000.0", "max_acceleration = 1e300"),
     "[axes 1] E1: max_acceleration must be between 0.001 and 1e+09 mm/s^2, got 1e+300 mm/s^2"),
    ("kr10-rail", ("tool = [0.0, 0.0, 150.0, 0.0, 0.0, 0.0]", "tool = [0.0, 0.0, 1e300, 0.0, 0.0, 0.0]"),
     "[machine] tool: Z = 1e+300 mm is out of range (|Z| <= 1e+06 mm)"),
    ("kr500-rail", ("clock_s = 0.004", "clock_s = 1e9"),
     "[ipo] clock_s: must be between 0.0001 and 0.1 s (controllers run 0.5 to 12 ms), got 1e+09"),
])
def test_absurd_machine_limits_are_refused_at_their_toml_key(tmp_path, machine, edit, says):
    """max_speed = 1e-300 planned the line in "nan s" and blamed the G-code line; a tool 1e300 mm
    long gave "nan mm"; clock_s = 1e9 was reported as --ipo. Each is now one exit-2 error naming
    the machine file and its TOML key, before any work (check too)."""
    spec = builtin_variant(tmp_path, dict([edit]), "absurd.toml", machine=machine)
    line = REPO / "samples" / "line.nc"
    for command in (["convert", str(line), "-o", str(tmp_path / "o.nc")], ["check", str(line)]):
        res = _run([*command, "--machine", str(spec)])
        assert res.exit_code == 2 and res.output == f"redundpost: error: {spec}: {says}\n", res.output
    assert not (tmp_path / "o.nc").exists()


def test_an_absurd_tool_option_is_refused_naming_the_option(tmp_path):
    res = _run(["convert", str(REPO / "samples" / "line.nc"), "-o", str(tmp_path / "o.nc"),
                "--tool", "0,0,1e300,0,0,0"])
    assert res.exit_code == 2 and res.output == "redundpost: error: --tool: Z = 1e+300 mm is out of range " \
                                                "(|Z| <= 1e+06 mm)\n", res.output
