"""Feed held back where an axis cannot follow: the written program, differentiated by
finite differences, keeps every axis within its speed and acceleration limits and the path within
tolerance; expected feeds from the machine's limits by hand.

kr500-rail: rail E1 2500 mm/s, 2000 mm/s^2; with ``--rail offset=0`` the rail value is the tool's
X + 1000 mm exactly (tests/unit/solver/test_rail.py), so along X the rail moves at the path speed: a
programmed 3 m/s needs 120 % of the rail's speed, and the method (redundpost/feedlimit.py) scales
the block by 0.97 / 1.2, so the rail cruises at 0.97 x 2500 mm/s = 145,500 mm/min of feed.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from oracles.written import written_motion
from variants import builtin_variant

FAST = "N10 G90 G21 G94\nN20 G0 X-900 Y0 Z0 A90 B0 C180\nN30 G1 X7000 F180000\nN40 G1 X7100 F6000\nN50 M30\n"
# 7.9 m: long enough to reach 3 m/s at 2 m/s^2 (2 x 2.25 m of ramps)
TURN = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 X100 A180 F6000\nN40 M30\n"


def variant(tmp_path: Path, old: str, new: str) -> Path:
    return builtin_variant(tmp_path, {old: new})


def convert(tmp_path: Path, text: str, *args: str) -> tuple[dict, Path, Path, str]:
    """``text`` converted under the trapezoid law (the feed plan these tests are about)."""
    src, out, rep = tmp_path / "p.nc", tmp_path / "p.joint.nc", tmp_path / "p.json"
    src.write_text(text)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep),
                                    "--time-law", "trapezoid", *args])
    assert res.exit_code == 0, res.output
    return json.loads(rep.read_text()), src, out, res.output


def assert_within_limits(machine_spec: str | Path, out: Path) -> tuple[np.ndarray, np.ndarray]:
    """Finite differences of the written program against each axis' limits, with the allowance
    for the written rounding (half the last digit, 4 decimals mm, 5 decimals deg). Returns the
    peak utilisation of speed and acceleration per axis."""
    m = load_machine(machine_spec)
    names = [a.name for a in m.axes]
    h = np.array([0.5e-4 if a.kind == "prismatic" else 0.5e-5 for a in m.axes])
    vmax = np.array([a.max_speed * a.scale for a in m.axes])
    amax = np.array([a.max_acc * a.scale for a in m.axes])
    V, dt = written_motion(out, names)
    s = np.diff(V, axis=0) / dt[:, None]  # mean speed over each block
    s_allow = vmax * (1 + 1e-6) + 2 * h / dt[:, None]
    assert np.all(np.abs(s) <= s_allow), "speed above a limit"
    mid = 0.5 * (dt[1:] + dt[:-1])
    a = np.diff(s, axis=0) / mid[:, None]
    a_allow = amax * (1 + 1e-6) + (2 * h / dt[1:, None] + 2 * h / dt[:-1, None]) / mid[:, None]
    assert np.all(np.abs(a) <= a_allow), "acceleration above a limit"
    return np.abs(s).max(0) / vmax, np.abs(a).max(0) / amax


def test_rail_speed_holds_the_feed_back(tmp_path: Path) -> None:
    report, src, out, output = convert(tmp_path, FAST, "--rail", "offset=0")
    feed = report["feed_limited"]
    first = feed["stretches"][0]
    assert (first["line"], first["axis"], first["limit"], first["unit"]) == (3, "E1", "speed", "mm/min")
    assert first["planned"] == pytest.approx(180000.0, rel=1e-9)
    # 97 % of the rail's 2.5 m/s, rounded down onto the feed plan's grid (1/512 of a power of two)
    assert 0.97 * 2500.0 * 60.0 * (1 - 1 / 256) <= first["achieved"] <= 0.97 * 2500.0 * 60.0 * (1 + 1e-9)
    assert feed["longer_s"] > 0.5 and feed["duration_s"] == pytest.approx(report["duration_s"])
    speed, acc = assert_within_limits("kr500-rail", out)
    assert speed[0] == pytest.approx(0.97, abs=2e-3)  # the rail cruises at 97 % of its speed
    assert report["emitted"]["position_dev_mm_max"] < report["verdict"]["path_tol_mm"] and report["verdict"]["ok"]
    held = re.search(r"feed held back on 1 stretch \(first: line 3, 180000 -> (\d+) mm/min, E1 speed\)", output)
    assert held and 145500 * (1 - 1 / 256) <= int(held.group(1)) <= 145500, output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0, res.output  # verify plans the same caps from the header


def test_a_slow_wrist_holds_a_turn_back(tmp_path: Path) -> None:
    """A6 at 20 deg/s (a variant; the built-in 163): the 90 deg turn about the tool axis, planned
    at the TCP's 30 deg/s rotation limit, must slow down to what A6 can do."""
    spec = variant(tmp_path, "max_speed = 163.0", "max_speed = 20.0")
    report, src, out, _ = convert(tmp_path, TURN, "--machine", str(spec))
    first = report["feed_limited"]["stretches"][0]
    assert (first["line"], first["axis"], first["limit"]) == (3, "A6", "speed")
    assert first["achieved"] < first["planned"]
    speed, _ = assert_within_limits(spec, out)
    assert 0.9 < speed[6] <= 1.0  # A6 held near its limit, not far below
    assert report["verdict"]["ok"]
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--machine", str(spec)])
    assert res.exit_code == 0, res.output


def test_rail_acceleration_holds_the_ramp_back(tmp_path: Path) -> None:
    """Rail acceleration 1000 mm/s^2 (a variant) against the path's 2000: the ramps are the
    problem, not the cruise, and the written program stays within both limits."""
    spec = variant(tmp_path, "max_acceleration = 2000.0", "max_acceleration = 1000.0")
    report, _, out, _ = convert(tmp_path, FAST.replace("F180000", "F60000"), "--machine", str(spec),
                                "--rail", "offset=0")
    first = report["feed_limited"]["stretches"][0]
    assert first["axis"] == "E1" and first["limit"] == "acceleration"
    _, acc = assert_within_limits(spec, out)
    assert acc[0] > 0.85
    assert report["verdict"]["ok"]


def test_feed_within_limits_is_left_alone(tmp_path: Path) -> None:
    report, _, out, output = convert(tmp_path, FAST.replace("F180000", "F6000"))
    assert report["feed_limited"]["stretches"] == [] and report["feed_limited"]["longer_s"] == 0.0
    assert "feed limits" not in out.read_text()  # no header line: the program is as before
    assert "feed as programmed" in output


CORNER = ("N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 X1500 F60000\nN40 G1 X3000 Y60\n"
          "N50 G1 X4000 Y60 A100\nN60 M30\n")
# line 4 turns by atan(60 / 1500) = 2.29 deg, below the 3 deg corner angle, so 1 m/s carries
# through the junction: the tool's velocity turns by 40 mm/s within one IPO step (10 m/s^2 of
# TCP acceleration for 4 ms), the arm joints jump with it; line 5 starts turning A at full speed


def test_smooth_corners_are_slowed_for_the_joint_accelerations(tmp_path: Path) -> None:
    """The junctions the corner rule lets through at full feed, 1 m/s (20 times the null space's
    reference path speed, so its pull per unit of path length asks 400 times its per-second
    acceleration of the rail there): the feed plan holds the tool back where an axis cannot follow,
    and the written program, differentiated on every axis, stays within every acceleration limit
    and on the path, the junctions included; the null space at rest with the tool at the end."""
    report, src, out, output = convert(tmp_path, CORNER)
    first = report["feed_limited"]["stretches"][0]
    assert first["limit"] == "acceleration" and first["line"] <= 4 <= first["last_line"]
    assert report["feed_limited"]["not_feed_driven"] == []
    assert report["feed_limited"]["duration_s"] > report["feed_limited"]["programmed_s"]
    assert_within_limits("kr500-rail", out)
    assert report["emitted"]["position_dev_mm_max"] < report["verdict"]["path_tol_mm"] and report["verdict"]["ok"]
    # verify with the accelerations: within every limit and at rest at the end; the axis jerk is
    # not limited yet (a note beside the verdict)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "acceleration FAIL" not in res.output and "stop FAIL" not in res.output, res.output
    assert "at rest at the end" in res.output


GOLDEN = Path(__file__).resolve().parents[2] / "golden"


@pytest.mark.parametrize("name", ["wing-edge", "line", "arc", "g91", "orient", "kukacnc-cell"])
def test_the_samples_written_programs_keep_every_axis_acceleration(name: str) -> None:
    """The samples as converted by default (the golden programs), differentiated on every axis:
    within every acceleration limit. kukacnc-cell.nc had one step above: its first Cartesian
    sample after the #MCS joint move, where the null-space pull started at once (the rail from
    at most 4 mm/s to over 100 mm/s in one step); the pull now gathers speed within its share of
    the limits (tests/unit/feedlimit/test_nullspace_limits.py)."""
    m = load_machine("kr500-rail")
    names = [a.name for a in m.axes]
    h = np.array([0.5e-4 if a.kind == "prismatic" else 0.5e-5 for a in m.axes])
    amax = np.array([a.max_acc * a.scale for a in m.axes])
    V, dt = written_motion(GOLDEN / f"{name}.joint.nc", names)
    s = np.diff(V, axis=0) / dt[:, None]
    mid = 0.5 * (dt[1:] + dt[:-1])
    a = np.diff(s, axis=0) / mid[:, None]
    a_allow = amax * (1 + 1e-6) + (2 * h / dt[1:, None] + 2 * h / dt[:-1, None]) / mid[:, None]
    over = np.flatnonzero((np.abs(a) > a_allow).any(axis=1))
    assert len(over) == 0, f"{name}: {len(over)} steps above an acceleration limit"


def _plan_both_ways(src: Path):
    """feedlimit.plan from scratch, and continued from a run as programmed measured apart."""
    from dataclasses import replace

    from redundpost import feedlimit
    from redundpost.pipeline import read_program, sample, solve
    from redundpost.solver.settings import ClikSettings

    m = load_machine()
    s = ClikSettings.from_machine(m)
    util = feedlimit.AxisUtilisation(m)
    for step in solve(sample(read_program(src, None, m, runs=True), m), m, replace(s, stop_on_speed=False)):
        if step.solution is not None:
            util.add(step.solution)
    return feedlimit.plan(src, m, s), feedlimit.plan(src, m, s, first_run=util), util


@pytest.mark.parametrize("text", [FAST, TURN])
def test_the_plan_continued_from_a_measured_first_run_is_the_plan(tmp_path: Path, text: str) -> None:
    """convert measures its first run while converting as programmed and hands it to the plan
    (redundpost/jobs/convert.py): the caps and the report must be those of the plan's own runs."""
    src = tmp_path / "p.nc"
    src.write_text(text)
    scratch, continued, util = _plan_both_ways(src)
    assert util.over(), "the program must need its feed held back for this test"
    assert scratch.caps and continued.caps == scratch.caps
    assert continued.report.as_dict() == scratch.report.as_dict()


def test_a_program_within_the_limits_is_solved_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No feed held back: the run as programmed is the conversion (one solve, not a measuring run
    and then the conversion); with the feed held back the plan's runs and the conversion follow."""
    import redundpost.pipeline as pipeline

    made: list[int] = []

    class Counted(pipeline.ClikSolver):
        def __init__(self, *args, **kw) -> None:
            made.append(1)
            super().__init__(*args, **kw)

    monkeypatch.setattr(pipeline, "ClikSolver", Counted)
    rep, _, _, _ = convert(tmp_path, "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 X500 F6000\nN40 M30\n")
    assert rep["feed_limited"]["runs"] == 1 and not rep["feed_limited"]["stretches"]
    assert len(made) == 1
    made.clear()
    rep, _, _, _ = convert(tmp_path, FAST)
    assert rep["feed_limited"]["stretches"]
    assert len(made) == rep["feed_limited"]["runs"] + 1  # the plan's runs, then the conversion


def _reference_lines(sols: list, m) -> tuple[dict, set, float, float]:
    """The utilisation records by the numpy formulation the compiled pass replaced (the
    first implementation, kept here as the oracle): per sample by whole-array operations, per line by reductions."""
    idx, vmax = m.output_index, np.array([a.max_speed for a in m.axes])
    amax = np.array([a.max_acc for a in m.axes])
    lines: dict[int, list] = {}
    skip: set[int] = set()
    q_last = t_last = v_last = None
    dt_last = sd_last = vv_last = 0.0
    be_last = False
    speed_max = acc_max = 0.0
    for sol in sols:
        ch = sol.samples
        n = len(ch.t)
        Q = sol.q[:, idx]
        q_prev = np.vstack([Q[:1] if q_last is None else q_last[None], Q[:-1]])
        t_prev = np.concatenate([[ch.t[0] if q_last is None else t_last], ch.t[:-1]])
        dt = ch.t - t_prev
        ok = dt > 0
        V = np.zeros_like(Q)
        V[ok] = (Q[ok] - q_prev[ok]) / dt[ok, None]
        sd = np.where(ch.v > 0, ch.v, ch.omega)
        v_prev = np.vstack([np.zeros((1, Q.shape[1])) if v_last is None else v_last[None], V[:-1]])
        dt_prev = np.concatenate([[dt_last], dt[:-1]])
        sd_prev = np.concatenate([[sd_last], sd[:-1]])
        cart = np.ones(n, bool) if ch.q is None else ~np.isfinite(ch.q[:, 0])
        be_prev = np.concatenate([[be_last], ch.block_end[:-1] & cart[:-1]])
        v_carry = np.concatenate([[vv_last], ch.v[:-1]])
        junction = ok & (dt_prev > 0) & be_prev & (v_carry > 0) & (q_last is not None or np.arange(n) > 0)
        mid = 0.5 * (dt + dt_prev)
        acc_ok = ok & (dt >= 1e-4) & (dt_prev >= 1e-4)
        A = np.zeros_like(Q)
        diff_ok = acc_ok | junction
        A[diff_ok] = (V[diff_ok] - v_prev[diff_ok]) / mid[diff_ok, None]
        sdd = np.zeros(n)
        sd_ok = acc_ok & ~junction
        sdd[sd_ok] = np.abs(sd[sd_ok] - sd_prev[sd_ok]) / dt[sd_ok]
        rv, ra = np.abs(V) / vmax, np.abs(A) / amax
        rj = np.where(junction[:, None], ra, 0.0)
        ra = np.where(junction[:, None], 0.0, ra)
        speed_max = max(speed_max, float(rv.max()))
        acc_max = max(acc_max, float(ra.max()), float(rj.max()))
        if ch.q is not None:
            skip.update(int(x) for x in np.unique(ch.line[np.isfinite(ch.q[:, 0])]))
        starts = np.concatenate([[0], np.flatnonzero(np.diff(ch.line)) + 1])
        for a, b in zip(starts, np.concatenate([starts[1:], [n]])):
            rec = lines.setdefault(int(ch.line[a]), [0.0, 0, 0.0, 0, 0.0, 0.0, False, 0.0, 0, 0.0])
            sv, sa, sj = rv[a:b].max(axis=0), ra[a:b].max(axis=0), rj[a:b].max(axis=0)
            if sv.max() > rec[0]:
                rec[0:2] = float(sv.max()), int(np.argmax(sv))
            if sa.max() > rec[2]:
                rec[2:4] = float(sa.max()), int(np.argmax(sa))
            if sj.max() > rec[7]:
                k = a + int(np.argmax(rj[a:b].max(axis=1)))
                rec[7:10] = float(sj.max()), int(np.argmax(sj)), float(v_carry[k])
            rec[4] = max(rec[4], float(sd[a:b].max()))
            rec[6] = rec[6] or bool(np.any((ch.v[a:b] == 0) & (ch.omega[a:b] > 0)))
            rec[5] = max(rec[5], float(sdd[a:b].max()))
        q_last, t_last, v_last = Q[-1].copy(), float(ch.t[-1]), V[-1].copy()
        dt_last, sd_last = float(dt[-1]), float(sd[-1])
        be_last, vv_last = bool(ch.block_end[-1] and cart[-1]), float(ch.v[-1])
    return {k: [(type(x), repr(x)) for x in v] for k, v in lines.items()}, skip, speed_max, acc_max


@pytest.mark.parametrize("name", ["wing-edge.nc", "orient.nc", "kukacnc-cell.nc", "ring-chamfer.nc", "arc.nc", "FAST"])
@pytest.mark.parametrize("chunk", [500, 8192])
def test_the_compiled_utilisation_equals_the_numpy_formulation(tmp_path: Path, name: str, chunk: int) -> None:
    """Every record (values and their Python types), the joint-move lines and the run's maxima of
    AxisUtilisation (one C pass per chunk, redundpost/native/feedlimit.c) equal those of the
    whole-array numpy code it replaced, on runs with junctions, rotation-only blocks, joint moves,
    the free spin and a feed above the rail's limits, across chunk boundaries."""
    from dataclasses import astuple, replace

    from redundpost import feedlimit
    from redundpost.inputs import tool_vector
    from redundpost.pipeline import read_program, sample, solve
    from redundpost.solver.settings import ClikSettings

    src = Path(__file__).resolve().parents[3] / "samples" / name
    if name == "FAST":
        src = tmp_path / "fast.nc"
        src.write_text(FAST)
    m = load_machine()
    s = ClikSettings.from_machine(m, orientation_error="axis" if tool_vector(src, "auto", False) else None)
    s = replace(s, stop_on_speed=False, allow_limits=True)
    sols = [step.solution for step in solve(sample(read_program(src, None, m, runs=True), m, chunk_size=chunk), m, s)
            if step.solution is not None]
    util = feedlimit.AxisUtilisation(m)
    for sol in sols:
        util.add(sol)
    lines, skip, speed_max, acc_max = _reference_lines(sols, m)
    assert {k: [(type(x), repr(x)) for x in astuple(v)] for k, v in util.lines.items()} == lines
    assert list(util.lines) == list(lines) and util.skip == skip
    assert (repr(util.speed_max), repr(util.acc_max)) == (repr(speed_max), repr(acc_max))
    # over() answers from its flag when no run was above a limit: the same lines as a scan of all
    scan = {k: r for k, r in util.lines.items() if r.ratio > 1.0 + feedlimit.TOLERANCE and k not in util.skip}
    assert util.over() == scan
    assert bool(scan) == (name in ("FAST", "kukacnc-cell.nc", "orient.nc", "ring-chamfer.nc"))


@pytest.mark.parametrize("name", ["kukacnc-cell.nc", "FAST"])
def test_the_records_looked_up_by_their_dict_equal_the_numpy_formulation(tmp_path: Path, name: str) -> None:
    """AxisUtilisation keeps its records as columns (feedlimit._Records) and finds a line's row by
    binary search while lines increase, by a dict once they do not: the dict path (forced here
    from the first chunk, every run merged or appended one at a time) gives the records, their
    order and over() of the whole-array numpy code as well."""
    from dataclasses import astuple, replace

    from redundpost import feedlimit
    from redundpost.pipeline import read_program, sample, solve
    from redundpost.solver.settings import ClikSettings

    src = Path(__file__).resolve().parents[3] / "samples" / name
    if name == "FAST":
        src = tmp_path / "fast.nc"
        src.write_text(FAST)
    m = load_machine()
    s = replace(ClikSettings.from_machine(m), stop_on_speed=False, allow_limits=True)
    sols = [step.solution for step in solve(sample(read_program(src, None, m, runs=True), m, chunk_size=500), m, s)
            if step.solution is not None]
    util = feedlimit.AxisUtilisation(m)
    util.lines.index = {}
    for sol in sols:
        util.add(sol)
    lines, skip, _, _ = _reference_lines(sols, m)
    assert {k: [(type(x), repr(x)) for x in astuple(v)] for k, v in util.lines.items()} == lines
    assert list(util.lines) == list(lines) and util.skip == skip
    scan = {k: r for k, r in util.lines.items() if r.ratio > 1.0 + feedlimit.TOLERANCE and k not in util.skip}
    assert scan and util.over() == scan
    assert all(k in util.lines for k in lines) and -1 not in util.lines


def test_the_header_carries_the_caps_verify_plans_with(tmp_path: Path) -> None:
    """The caps are in the header, as the rail's limit gives them by hand (line 3 capped to about
    0.97 x 2.5 m/s); verify plans with them and solves nothing: caps changed in the header make
    the written program's times disagree with the plan, a part removed is refused, exit 2."""
    _, src, out, _ = convert(tmp_path, FAST, "--rail", "offset=0")
    text = out.read_text()
    head = re.search(r"\(feed caps: (\{.*\})\)", text)
    assert head and json.loads(head.group(1))["format"] == 1
    part = re.search(r"\(feed caps 1: (\[.*\])\)", text)
    caps = {entry[0]: entry[1:] for entry in json.loads(part.group(1))}
    assert 3 in caps and 0.97 * 2.5 * (1 - 1 / 256) <= caps[3][0] <= 0.97 * 2.5 * (1 + 1e-9)
    faster = json.dumps([[line, *(None if v is None else 1.1 * v for v in cap)] for line, cap in caps.items()],
                        separators=(",", ":"))
    tampered = tmp_path / "tampered.nc"
    tampered.write_text(text.replace(part.group(1), faster))
    res = CliRunner().invoke(main, ["verify", str(tampered), "--against", str(src)])
    assert res.exit_code == 1 and "time" in res.output.lower(), res.output
    cut = tmp_path / "cut.nc"
    cut.write_text(text.replace(part.group(0) + "\n", ""))
    res = CliRunner().invoke(main, ["verify", str(cut), "--against", str(src)])
    assert res.exit_code == 2 and "feed caps part 1 of 1 is missing" in res.output and "Traceback" not in res.output
