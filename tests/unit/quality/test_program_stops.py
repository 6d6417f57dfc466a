"""Every axis at rest at a program stop (M0, M1, M6, M60): the time law stops the tool at the block
before it, the null space (--rail auto) and the rail plan rest with it, the writers put the stop
between blocks where the axes rest (krl: ``HALT`` after ``;@ M0``), and verify checks both sides.

Expected values are derived here: the rest-to-rest trapezoid's closed form for the time law, the
written file read by regular expressions (tests/oracles/written.py) and Pinocchio's FK of its
joints directly for the tool's speed, the limits written by hand from kr500-rail.toml (E1 2000
mm/s^2, A1..A6 300 deg/s^2, IPO 4 ms, path acceleration 2000 mm/s^2).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.inputs.apt.reader import read_text
from redundpost.machine.model import load_machine
from redundpost.path.sampler import concat_chunks, sample_program
from redundpost.path.timelaw import TimeLaw
from redundpost.program import Event, Segment, is_stop
from redundpost.quality.motion import StopCheck
from redundpost.quality.verify import verify
from oracles.fk import tip_mm
from oracles.written import written_motion

AXES = ["E1", "A1", "A2", "A3", "A4", "A5", "A6"]
MAX_ACC = np.array([2000.0] + [300.0] * 6)  # kr500-rail.toml, mm/s^2 and deg/s^2
IPO_S = 0.004
HALF = np.array([0.5e-4] + [0.5e-5] * 6)  # half the last written digit: mm to 4, deg to 5 decimals

PROGRAM = """(two lines along the rail with a program stop between them)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
N30 G1 X600 F6000
{stop}
N50 G1 X1200 F6000
N60 M30
"""


def test_the_stop_words():
    assert [is_stop(Event("M", w, 1)) for w in ("M0", "M00", "M1", "M6", "M60", "m6")] == [True] * 6
    assert not any(is_stop(Event("M", w, 1)) for w in ("M3", "M5", "M2", "M30", "M8", "M6.1"))
    assert not is_stop(Event("T", "T0", 1)) and not is_stop(Event("comment", "M0", 1))
    assert not is_stop(Event("M", "T1", 1)) and not is_stop(Event("M", "S0", 1))  # a word of another letter


@pytest.mark.parametrize("word", ["M0", "M1", "M6", "M60"])
def test_the_time_law_stops_the_tool_before_a_program_stop(word: str):
    # two collinear lines at F 0.1 m/s carry their speed through the junction; with a stop word
    # between them each is a rest-to-rest trapezoid, T = L / F + F / a (L >= F^2 / a), and the
    # sample at the junction is at rest
    law = TimeLaw(ipo_s=0.004, path_acc=2.0, rapid_speed=1.0, orient_speed=1.0, orient_acc=5.0, corner_angle=0.05)
    L, F, a = 0.3, 0.1, 2.0
    p0, p1, p2 = (0.0,) * 6, (L, 0.0, 0.0, 0.0, 0.0, 0.0), (2 * L, 0.0, 0.0, 0.0, 0.0, 0.0)
    items = [Segment("start", p0, p0, line=1), Segment("line", p0, p1, line=2, feed=F)]
    tail = [Segment("line", p1, p2, line=4, feed=F)]
    through = concat_chunks(list(sample_program(items + tail, law)))
    assert through.t[-1] == pytest.approx(2 * L / F + F / a, abs=1e-9)
    halted = concat_chunks(list(sample_program(items + [Event("M", word, 3)] + tail, law)))
    assert halted.t[-1] == pytest.approx(2 * (L / F + F / a), abs=1e-9)
    k = int(np.flatnonzero(halted.block_end & (halted.line == 2))[0])
    assert halted.v[k] == 0.0 and halted.p[k][0] == pytest.approx(L, abs=1e-12)
    assert [(i, e.text) for i, e in halted.events] == [(k + 1, word)]
    # not a stop: a spindle word leaves the junction at speed
    spindle = concat_chunks(list(sample_program(items + [Event("M", "M8", 3)] + tail, law)))
    assert spindle.t[-1] == pytest.approx(through.t[-1], abs=1e-12)


def test_a_program_stop_by_hand_must_be_arrived_at_and_left_at_rest():
    """A stop word after block 3 of 5 (1000 mm/s^2 x 4 ms = 4 mm/s plus 2 x 0.5e-4 mm / 4 ms of
    rounding = 4.025 mm/s): the block before it and the block after it each at most that; 4.05
    mm/s fails naming the word's line, arriving or leaving, in one chunk or split at the word."""
    for side in ("arriving at", "leaving at"):
        for step, fails in ((0.0161, False), (0.0162, True)):
            for split in (False, True):
                # 0.001 mm in 4 ms on the other side (0.25 mm/s: moving, so no dwell)
                x = [0.0, 1.0, 1.2, 1.2 + (step if side == "arriving at" else 0.001)]
                x += [x[-1] + (step if side == "leaving at" else 0.001)]
                x.append(x[-1] + 0.3)  # 3 mm/s: the program ends at rest
                x = np.array(x)
                dt = np.array([np.nan, 0.1, 0.1, 0.004, 0.004, 0.1])
                check = StopCheck(["X"], ["mm"], np.array([100.0]), np.array([0.5e-4]), np.array([1000.0]), 0.004)
                rows = (slice(0, 4), slice(4, 6)) if split else (slice(0, 6),)
                if not split:
                    check.halt(4, "M0", 40)
                for r in rows:
                    check.feed(x[r, None], dt[r], np.zeros(len(x[r])), np.arange(1, 7)[r])
                    if split and r.stop == 4:
                        check.halt(4, "M0", 40)
                check.finish()
                assert check.halts == 1
                assert (check.finding.count == 1) == fails, (side, step, split)
                if fails:
                    assert check.finding.first_line == 40
                    assert check.finding.first_text.startswith(f"the program stops at M0 (line 40) with X {side} "
                                                               "4.05 mm/s")


@pytest.mark.parametrize("rail", ["plan", "auto"])
def test_every_axis_and_the_tool_rest_at_an_m0(tmp_path: Path, rail: str):
    m = load_machine("kr500-rail")
    src = tmp_path / "m0.nc"
    src.write_text(PROGRAM.format(stop="N40 M0"))
    out = tmp_path / "m0.out"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", rail])
    assert res.exit_code == 0, res.output
    text = out.read_text().splitlines()
    motion = [i for i, t in enumerate(text) if "E1=" in t]
    at = text.index("M0")
    before = sum(1 for i in motion if i < at)  # blocks written before the M0
    values, dts = written_motion(out, AXES)
    speed = np.abs(np.diff(values, axis=0)) / dts[:, None]  # per block after the first, mm/s, deg/s
    tool = np.linalg.norm(np.diff(tip_mm(m, values, AXES), axis=0), axis=1) / dts  # mm/s
    rest = MAX_ACC * IPO_S + 2 * HALF / dts[:, None]
    for k in (before - 2, before - 1):  # the block into the M0, the block out of it
        assert (speed[k] <= rest[k]).all(), (k, speed[k])
        assert tool[k] <= 2000.0 * IPO_S + 0.01, tool[k]  # the path acceleration over one cycle
    # F6000 between: the tool did move (the default optimal law plans at F itself, so the written
    # rounding and the tracking solve's micrometres read up to 0.2 % above it: verify's allowance)
    assert tool.max() == pytest.approx(100.0, rel=2e-3)
    if rail == "auto":  # the null space moved the rail with the tool and stopped it there
        assert speed[:, 0].max() > 10 * MAX_ACC[0] * IPO_S
    r = verify(out, src, m)
    assert r.passed and r.stop.ok and r.halts == 1, r.line()
    assert "at rest at the end and at its 1 program stop" in r.line()


def test_verify_fails_a_program_whose_rail_moves_through_the_stop(tmp_path: Path):
    """The program converted without its M0 (the tool and, under --rail auto, the rail at speed
    through the junction), the M0 written back in at the junction: verify fails it, naming the
    stop, the rail and its speed into the stop as the file gives it."""
    m = load_machine("kr500-rail")
    src = tmp_path / "m0.nc"
    src.write_text(PROGRAM.format(stop="N40 M0"))
    plain = tmp_path / "nostop.nc"
    plain.write_text(PROGRAM.format(stop=""))
    out = tmp_path / "nostop.out"
    res = CliRunner().invoke(main, ["convert", str(plain), "-o", str(out), "--rail", "auto"])
    assert res.exit_code == 0, res.output
    text = out.read_text().splitlines()
    values, dts = written_motion(out, AXES)
    tool = tip_mm(m, values, AXES)
    motion = [i for i, t in enumerate(text) if "E1=" in t]
    k = int(np.argmin(np.abs(tool[:, 0] - 600.0)))  # the block nearest the junction
    edited = tmp_path / "edited.out"
    edited.write_text("\n".join(text[:motion[k] + 1] + ["M0"] + text[motion[k] + 1:]) + "\n")
    rail_in = abs(values[k, 0] - values[k - 1, 0]) / dts[k - 1]  # mm/s over the block into the stop
    assert rail_in > 10 * MAX_ACC[0] * IPO_S
    r = verify(edited, src, m)
    assert not r.passed and not r.stop.ok
    assert re.match(rf"the program stops at M0 \(line {motion[k] + 2}\) with E1 arriving at ([0-9.]+) mm/s",
                    r.stop.first_text), r.stop.first_text
    got = float(re.search(r"arriving at ([0-9.]+) mm/s", r.stop.first_text).group(1))
    assert got == pytest.approx(rail_in, rel=1e-4)


def test_krl_halts_between_spline_blocks_at_an_m0(tmp_path: Path):
    m = load_machine("kr500-rail")
    src = tmp_path / "m0.nc"
    src.write_text(PROGRAM.format(stop="N40 M0\nN45 M1"))
    out = tmp_path / "STOPS.src"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--dialect", "krl", "--rail", "auto"])
    assert res.exit_code == 0, res.output
    lines = (tmp_path / "STOPS_001.src").read_bytes().decode().split("\r\n")
    at = lines.index(";@ M0")
    assert lines[at - 1] == "ENDSPLINE" and lines[at + 1] == "HALT" and lines[at + 2] == ";@ M1"
    assert lines[at + 3] == "PTP_SPLINE" and not any("TRIGGER" in t for t in lines)
    r = verify(out, src, m)
    assert r.passed and r.halts == 2, r.line()


APT = """FROM/1000,0,100,0,0,1
FEDRAT/6000,MMPM
GOTO/1300,0,100
STOP
GOTO/1600,0,100
OPSTOP
GOTO/1600,200,100
FINI
"""


def test_apt_stop_and_opstop_are_program_stops():
    events = [(e.kind, e.text, e.line) for e in read_text(APT, file="t.apt") if isinstance(e, Event)]
    assert events == [("M", "M0", 4), ("M", "M1", 6)]
    with pytest.raises(Exception, match="STOP takes no arguments"):
        list(read_text("FROM/0,0,0\nSTOP/1\n", file="t.apt"))


def test_an_apt_stop_converts_to_a_rest_and_its_word(tmp_path: Path):
    """The two stops of APT, converted: the written program has M0 and M1 at their places, the
    tool and every axis at rest beside each (verify's check of both sides), and verify passes."""
    m = load_machine("kr500-rail")
    src = tmp_path / "stops.apt"
    src.write_text(APT)
    out = tmp_path / "stops.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", "auto"])
    assert res.exit_code == 0, res.output
    lines = out.read_text().splitlines()
    assert [t for t in lines if t in ("M0", "M1")] == ["M0", "M1"]
    r = verify(out, src, m)
    assert r.passed and r.stop.ok and r.halts == 2, r.line()
