"""redundpost verify: a joint program built here (independently of the emitter) passes; a
tampered one fails at the tampered block; bad input exits 2. End to end with convert."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.program import Segment
from redundpost.solver.settings import ClikSettings
from redundpost.machine.model import load_machine
from redundpost.path.tracker import PathTracker
from redundpost.pipeline import read_program, sample_file, solve
from redundpost.quality.verify import verify

SOURCE = "G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\nG1 X300 F3000\nM30\n"
REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


@pytest.fixture(scope="module")
def built(tmp_path_factory, machine):
    """Source file and a joint program for it: CLIK in exact mode (corrector to 1e-8 m), written
    in the joint format with 4 decimals (mm) / 5 decimals (deg), one block per IPO sample."""
    d = tmp_path_factory.mktemp("verify")
    src = d / "line.nc"
    src.write_text(SOURCE)
    settings = ClikSettings.from_machine(machine, tol_m=1e-8)
    out = ["(redundpost joint program built by test_verify)", "G90 G93"]
    n, t_prev = 10, None
    names = [a.name for a in machine.axes]
    for step in solve(sample_file(src, machine), machine, settings, str(src)):
        sol = step.solution
        values = machine.to_output(sol.q)
        for t, v in zip(sol.samples.t, values):
            words = " ".join(f"{name}={x:.4f}" if a.kind == "prismatic" else f"{name}={x:.5f}"
                             for name, a, x in zip(names, machine.axes, v))
            if t_prev is None:
                out.append(f"N{n} G0 {words}")
            else:
                out.append(f"N{n} G1 {words} F{60.0 / (t - t_prev):.4f}")
            t_prev, n = t, n + 10
    out.append("M30")
    good = d / "line.joint.nc"
    good.write_text("\n".join(out) + "\n")
    return src, good, out


# The fixture's program is the plain CLIK solve with the posture pull of the machine's null space,
# per unit of path length: its rail comes to rest where the tool does. The checks of this file are
# of the path, coverage, timing and events, and are run without the accelerations
# (accelerations=False, --no-accelerations) so they do not depend on the timing of the solve.
NO_ACC = dict(accelerations=False)


def test_independently_built_program_passes(built, machine):
    src, good, lines = built
    r = verify(good, src, machine, **NO_ACC)
    assert r.passed
    # with the accelerations in the verdict it passes too: the null space rests where the path does,
    # so by the file's last two blocks E1 moves slower than the 2000 mm/s^2 x 4 ms = 8 mm/s it
    # stops from in one IPO cycle (plus 2 x 0.5e-4 mm rounding)
    last, before = (dict(re.findall(r"([A-Z][A-Z0-9]*)=(-?[0-9.]+)", ln)) for ln in (lines[-2], lines[-3]))
    dt = 60.0 / float(lines[-2].rsplit(" F", 1)[1])
    e1 = abs(float(last["E1"]) - float(before["E1"])) / dt
    assert e1 <= 2000.0 * 0.004 + 1e-4 / dt
    r = verify(good, src, machine)
    assert r.passed and r.stop.ok
    assert r.acceleration is not None and r.acceleration.ok and r.path_ok and r.coverage_ok and r.timing_ok
    assert r.blocks == len(lines) - 3
    assert r.midpoints == r.blocks - 1
    assert r.position_max_mm < 0.01 and r.orientation_max_deg < 0.01


def tamper(lines: list[str], index: int, axis: str, delta: float) -> list[str]:
    out = list(lines)

    def bump(m: re.Match) -> str:
        return f"{axis}={float(m.group(1)) + delta:.5f}"

    out[index] = re.sub(rf"\b{axis}=(-?[0-9.]+)", bump, out[index])
    return out


@pytest.mark.parametrize("axis", ["A2", "A6"])
def test_tampered_block_fails_at_its_line(built, tmp_path, axis):
    src, _, lines = built
    k = len(lines) // 2  # a block in the middle of the line
    bad = tmp_path / "bad.nc"
    bad.write_text("\n".join(tamper(lines, k, axis, 0.1)) + "\n")
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src)])
    assert res.exit_code == 1, res.output
    assert "FAIL" in res.output
    r = verify(bad, src, load_machine("kr500-rail"))
    # A6 turns the tool about its own axis: orientation 0.1 deg off, the worst at that block.
    # A2 (its axis along the rail while A1 = 90 deg faces the workpiece) swings the arm in the
    # y-z plane, across the line: the TCP moves by its distance from the A2 axis (> 1 m) x 0.1 deg
    # > 1.7 mm off the path, and the tool tilts by 0.1 deg.
    assert r.orientation_line == k + 1
    assert r.orientation_max_deg == pytest.approx(0.1, rel=0.05)
    if axis == "A2":
        assert r.position_line == k + 1 and r.position_max_mm > 0.05


def test_pass_exits_0_and_prints_one_line(built):
    src, good, _ = built
    res = CliRunner().invoke(main, ["verify", str(good), "--against", str(src), "--path-tol", "0.01",
                                    "--no-accelerations"])  # NO_ACC: the fixture's rail at the end
    assert res.exit_code == 0, res.output
    assert res.output.count("\n") == 1 and "PASS" in res.output


def test_bad_joint_file_is_a_clean_error(built, tmp_path):
    src, _, lines = built
    bad = tmp_path / "bad.nc"
    broken = list(lines)
    broken[5] = broken[5].replace("A3=", "A3=x")
    bad.write_text("\n".join(broken) + "\n")
    proc = subprocess.run([sys.executable, "-c", "from redundpost.cli import main; main()", "verify", str(bad), "--against", str(src)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    col = broken[5].index("A3=") + 4
    assert f"{bad}:6:{col}: bad number" in proc.stderr


def test_bad_tolerance_is_a_usage_error(built):
    src, good, _ = built
    res = CliRunner().invoke(main, ["verify", str(good), "--against", str(src), "--path-tol", "0"])
    assert res.exit_code == 2


def _convert_available() -> bool:
    return "convert" in main.commands


@pytest.mark.skipif(not _convert_available(), reason="redundpost convert not there yet")
def test_converted_sample_verifies_and_tampering_is_caught(tmp_path, machine):
    src = REPO / "samples" / "line.nc"
    out = tmp_path / "line.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--exact-tol", "0.0001", "-q"])
    assert out.exists(), res.output
    r = verify(out, src, machine)
    assert r.blocks > 1000
    assert r.position_max_mm < 0.01 and r.orientation_max_deg < 0.01
    lines = out.read_text().split("\n")
    motion = [i for i, line in enumerate(lines) if re.match(r"N\d+ G1 ", line)]
    k = motion[len(motion) // 2]
    bad = tmp_path / "bad.nc"
    bad.write_text("\n".join(tamper(lines, k, "A6", 0.1)))
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src)])
    assert res.exit_code == 1
    assert verify(bad, src, machine).orientation_line == k + 1


def test_warns_when_the_file_was_written_for_another_machine(built, tmp_path):
    src, good, _ = built
    text = "(machine: kr1000-titan)\n" + good.read_text()
    other = tmp_path / "other.nc"
    other.write_text(text)
    seen = []
    r = verify(other, src, load_machine("kr500-rail"), warn=seen.append, **NO_ACC)
    assert r.passed
    assert any("written for machine 'kr1000-titan', checked with 'kr500-rail'" in w for w in seen)


# --- coverage, timing and events (a whole converted program, then damaged copies of it) --------

WING = REPO / "samples" / "wing-edge.nc"
MOTION_LINE = re.compile(r"N\d+ G[01] ")


def _source_facts(path: Path) -> tuple[list[int], list[tuple[int, str]]]:
    """From the source text alone: the lines that program a block end (a motion block with an axis
    word, or a G4 dwell) and the M/S/T words with their lines (comments removed)."""
    ends, events = [], []
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        text = re.sub(r"\([^)]*\)", "", raw).upper()
        if re.search(r"\b[XYZABC][-+.0-9]", text) or re.search(r"\bG0?4\b", text):
            ends.append(number)
        events += [(number, w) for w in re.findall(r"\b[MST]\d+", text)]
    return ends, events


def _f_times(lines: list[str]) -> float:
    """Sum of 60 / F over the G1 lines of a joint program text."""
    return sum(60.0 / float(m.group(1)) for line in lines if (m := re.search(r" F([0-9.]+)$", line)))


@pytest.fixture(scope="module")
def wing(tmp_path_factory):
    # the trapezoid law: verify re-plans its block times (the timing tests below scale them)
    from redundpost.jobs.convert import ConvertSettings, convert
    out = tmp_path_factory.mktemp("wing") / "wing.joint.nc"
    convert(WING, out, ConvertSettings.build(time_law="trapezoid"))
    return out, out.read_text().split("\n")[:-1]


def _write(tmp_path: Path, name: str, lines: list[str]) -> Path:
    f = tmp_path / name
    f.write_text("\n".join(lines) + "\n")
    return f


def test_converted_wing_passes_with_every_block_end_reached(wing, machine):
    out, lines = wing
    ends, events = _source_facts(WING)
    assert len(ends) == 244 and [w for _, w in events] == ["T1", "M6", "S18000", "M3", "M5", "M30"]
    r = verify(out, WING, machine)
    assert r.passed, r.line()
    assert (r.block_ends, r.ends_reached, r.unreached_line) == (len(ends), len(ends), 0)
    assert r.start_ok and r.final_ok and (r.start_line, r.final_line) == (ends[0], ends[-1])
    assert r.events == r.source_events == len(events)
    assert r.time_s == pytest.approx(_f_times(lines), rel=1e-12)
    assert abs(r.time_s - r.planned_s) <= r.time_tol_s
    assert r.ipo_s == 0.004  # from the header
    assert f"coverage: all {len(ends)} block ends reached" in r.line()
    assert f"events: {len(events)} match" in r.line() and r.line().count("\n") == 0


def test_truncated_program_fails_coverage_at_the_next_block_end(wing, machine, tmp_path):
    _, lines = wing
    bad = _write(tmp_path, "trm.nc", lines[:12000] + ["M30"])
    # The last kept block: on which programmed segment does it lie (PathTracker, not the cursor)?
    last = next(line for line in reversed(lines[:12000]) if MOTION_LINE.match(line))
    values = np.array([float(v) for v in re.findall(r"=(-?[0-9.]+)", last)])
    p, R = machine.fk_batch(machine.from_output(values[None]))
    seg_lines = sorted({it.line for it in read_program(WING) if isinstance(it, Segment) and it.kind != "start"})
    tracker = PathTracker(read_program(WING))
    dist = [tracker.deviation_on_lines(p, R, np.array([n]), np.array([n]))[0][0] for n in seg_lines]
    seg_line = seg_lines[int(np.argmin(dist))]
    ends, _ = _source_facts(WING)
    assert seg_line in ends
    r = verify(bad, WING, machine)
    assert not r.passed and not r.coverage_ok
    # the block lies inside its segment (not at its end), so that segment's end is the first missed
    assert r.unreached_line == seg_line
    assert r.ends_reached == ends.index(seg_line)
    assert r.start_ok and not r.final_ok
    assert f"first not reached: source line {seg_line}" in r.line()
    assert r.path_ok  # every block left is still on the path
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(WING)])
    assert res.exit_code == 1 and "FAIL" in res.output


def test_tail_only_program_fails_start_not_reached(wing, machine, tmp_path):
    _, lines = wing
    motion = [i for i, line in enumerate(lines) if MOTION_LINE.match(line)]
    keep = motion[len(motion) // 2]
    tail = lines[:motion[0]] + [lines[keep].replace(" G1 ", " G0 ").rsplit(" F", 1)[0]] + lines[keep + 1:]
    bad = _write(tmp_path, "tail.nc", tail)
    r = verify(bad, WING, machine)
    ends, _ = _source_facts(WING)
    assert not r.passed and not r.start_ok
    assert r.start_line == ends[0] == 7
    assert r.unreached_line == ends[0] and r.ends_reached == 0
    # said so, and nothing measured from the wrong place
    assert r.start_miss is not None and r.start_miss[0] > 10.0
    assert f"from the start pose of {WING} (source line {ends[0]};" in r.line()
    assert "nothing else was measured" in r.line() and "deviation" not in r.line()


def test_removed_event_line_fails_events(wing, machine, tmp_path):
    _, lines = wing
    k = lines.index("S18000 M3")
    cut = lines[:k] + lines[k + 1:]
    bad = _write(tmp_path, "noev.nc", cut)
    r = verify(bad, WING, machine)
    assert not r.passed and not r.events_ok
    assert r.coverage_ok and r.timing_ok and r.path_ok
    s_line = next(n for n, w in _source_facts(WING)[1] if w == "S18000")
    m5_line = cut.index("M5") + 1  # the next word of the joint file, 1-based
    assert (r.event_line, r.event_source_line) == (m5_line, s_line)
    assert f"joint line {m5_line} 'M5' where source line {s_line} has 'S18000'" in r.line()


def test_feeds_divided_by_ten_fail_timing(wing, machine, tmp_path):
    _, lines = wing
    slow = [re.sub(r" F([0-9.]+)$", lambda m: f" F{float(m.group(1)) / 10:.4f}", line) for line in lines]
    bad = _write(tmp_path, "slow.nc", slow)
    r = verify(bad, WING, machine)
    assert not r.passed and not r.timing_ok
    assert r.coverage_ok and r.events_ok and r.path_ok
    assert r.time_s == pytest.approx(10 * _f_times(lines), rel=1e-5)
    assert r.planned_s == pytest.approx(_f_times(lines), rel=1e-6)
    assert "time FAIL:" in r.line()


def test_timing_tolerance_is_the_relative_floor_for_dense_programs(built, machine, tmp_path):
    """line.nc at 15000 1/min: the F rounding bound is 60 h / F^2 = 1.3e-11 s a block, ~5e-8 s in
    all, so the 1e-6 relative floor decides: F scaled by 1 + 3e-7 passes, by 1 + 3e-6 fails."""
    src, _, lines = built
    for scale, ok in ((1 + 3e-7, True), (1 + 3e-6, False)):
        def bump(m: re.Match, scale: float = scale) -> str:
            return f" F{float(m.group(1)) * scale:.4f}"
        scaled = [re.sub(r" F([0-9.]+)$", bump, line) for line in lines]
        r = verify(_write(tmp_path, "scaled.nc", scaled), src, machine, **NO_ACC)
        assert r.time_tol_s == pytest.approx(1e-6 * r.planned_s)
        assert r.timing_ok is ok and r.passed is ok


def test_events_normalised_and_added_program_end(built, machine, tmp_path):
    src, good, lines = built
    # numbers normalised: the joint program's "M03 S1000.0" is the source's "M3 S1000"
    source = src.read_text().replace("M30\n", "M3 S1000\nM30\n")
    s2 = _write(tmp_path, "ev.nc", source.rstrip("\n").split("\n"))
    joint = lines[:-1] + ["M03 S1000.0", "M30"]
    r = verify(_write(tmp_path, "ev.joint.nc", joint), s2, machine)
    assert r.events_ok and r.events == 3, r.line()
    # a source without program end: the joint program's M30 is the one the emitter adds
    s3 = _write(tmp_path, "noend.nc", src.read_text().replace("M30\n", "").rstrip("\n").split("\n"))
    r = verify(good, s3, machine, **NO_ACC)
    assert r.events_ok and r.events == 0 and r.passed, r.line()
    # a source ending with M2: the joint's M30 is a mismatch
    s4 = _write(tmp_path, "m2.nc", src.read_text().replace("M30\n", "M2\n").rstrip("\n").split("\n"))
    r = verify(good, s4, machine)
    assert not r.events_ok and r.event_source_line == 4 and r.event_line == len(lines)


def test_a_path_that_retraces_itself_is_checked_exactly(tmp_path):
    from redundpost.jobs.convert import ConvertSettings, convert

    # six passes back and forth over the same 40 mm in 1 mm blocks, then a rise: every pass lies
    # on one line, so only the order of the block ends tells the passes apart
    moves = []
    for k in range(6):
        xs = range(1, 41) if k % 2 == 0 else range(39, -1, -1)
        moves += [f"X{1000 + x}" for x in xs]
    src = tmp_path / "retrace.nc"
    src.write_text("G0 X1000 Y0 Z50 A90 B0 C180\nG1 F3000\n" + "\n".join(moves) + "\nZ60\nM30\n")
    out = tmp_path / "retrace.joint.nc"
    convert(src, out, ConvertSettings.build())
    m = load_machine("kr500-rail")
    good = verify(out, src, m)
    assert good.passed and good.position_max_mm < 0.01, good.line()
    lines = out.read_text().splitlines()
    # a block inside a programmed block in the 5th-6th pass (it and its neighbours one IPO cycle
    # long, F = 60 / 0.004 s): a block at a block end moved off the path also leaves that end
    # unreached, and the path check then measures the blocks after it from the end before
    cycle = "F15000.0000"
    k = next(i for i, ln in enumerate(lines) if ln.startswith("N") and i > 0.8 * len(lines)
             and all(cycle in lines[j] for j in (i - 1, i, i + 1)))
    out.write_text("\n".join(tamper(lines, k, "A2", 0.1)) + "\n")
    bad = verify(out, src, m)
    assert not bad.passed and bad.position_line == k + 1 and bad.position_max_mm > 1.0


def test_verify_replans_the_feed_caps_of_an_exact_mode_program(tmp_path):
    """orient.nc's rotations are held back for an axis' limit (its header says so); in exact mode
    the corrector's joint values give slightly different utilisations, so verify must replan the
    caps in exact mode too (it replanned in CLIK mode: the block times differed by 3e-5 s). The
    trapezoid law, whose feed plan writes the caps."""
    src = Path(__file__).resolve().parents[3] / "samples" / "orient.nc"
    out = tmp_path / "o.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--exact-tol", "0.0001", "--time-law",
                                    "trapezoid", "-q"])
    assert res.exit_code == 0, res.output
    header = out.read_text()
    assert "(feed limits:" in header and "exact, tol 0.0001 mm" in header
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output
