"""Careless and hostile input, round 4: multi-turn arcs at a cost per pose independent of the turn
count, the rail at its stroke under --rail auto, the rail after an initial #MCS joint move."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from redundpost.path.tracker import PathTracker
from oracles.tracker import ReferenceTracker
from redundpost.program import Segment
from redundpost.rotations import abc_to_matrix
from oracles.written import written_blocks

REPO = Path(__file__).resolve().parents[2]


# --- multi-turn arcs ------------------------------------------------------------------------------

def _helix(turns: int, radius_m: float, rise_m: float, radius_end_m: float | None = None) -> list[Segment]:
    """A start at (r, 0, 0) and one counter-clockwise G17 arc of ``turns`` extra turns about the
    origin, rising ``rise_m``, ending at (radius_end_m, 0, rise_m) (a spiral when it differs)."""
    r1 = radius_m if radius_end_m is None else radius_end_m
    start = (radius_m, 0.0, 0.0, 0.0, math.pi, 0.0)
    end = (r1, 0.0, rise_m, 0.0, math.pi, 0.0)
    return [Segment("start", start, start, 1),
            Segment("arc", start, end, 2, center=(0.0, 0.0, 0.0), normal=2, clockwise=False, turns=turns)]


def test_the_nearest_point_of_a_helix_of_ten_million_turns_is_found_on_its_own_turn() -> None:
    """Poses 0.2 mm off a 10-million-turn helix (radius 20 mm, 1 m rise: a pitch of 0.1 um) at
    known parameters u, radially outward: the nearest point is the helix point of the same u, at
    0.2 mm (the radial direction is normal to a helix's tangent; the next turn lies a pitch away
    along the axis, so farther). Newton used to start from every turn: 10^7 starts x 8 steps per
    pose, minutes for these 40 poses, in one C call that no signal could end; now a few turns per
    pose (the convex lower bound of tracker.py's arc distance), so the call is instant."""
    turns, r, rise, off = 10_000_000, 0.02, 1.0, 2e-4
    segs = _helix(turns, r, rise)
    dth = 2 * math.pi * (turns + 1)  # a full circle (start = end angle) plus the extra turns
    u = np.sort(np.random.default_rng(5).random(40))
    th = u * dth
    P = np.column_stack([(r + off) * np.cos(th), (r + off) * np.sin(th), u * rise])
    R = np.repeat(abc_to_matrix(0.0, math.pi, 0.0)[None], len(u), axis=0)
    lines = np.full(len(u), 2)
    t0 = time.perf_counter()
    loc = PathTracker(segs).locate_on_lines(P, R, lines, lines)
    took_s = time.perf_counter() - t0
    np.testing.assert_allclose(loc.position_m, off, rtol=0, atol=1e-9)
    np.testing.assert_allclose(loc.u, u, rtol=0, atol=1e-9)
    assert took_s < 5.0, f"{took_s:.1f} s for {len(u)} poses"  # before: minutes


@pytest.mark.parametrize("shape", ["helix", "spiral", "flat", "spiral-helix"])
def test_the_pruned_turns_give_the_exhaustive_nearest_point(shape: str) -> None:
    """On arcs of 40 turns (a helix, a flat spiral, a flat multi-turn circle, a rising spiral),
    poses near the path, inside the radius, beyond it and far off: the compiled kernel (which tries
    a few turns per pose) gives the distance of the numpy reference (which tries every turn) to
    1e-10 m, and on the helices and spirals, where the turns are apart, the same progress."""
    rng = np.random.default_rng(11)
    turns = 40
    rise, r1 = {"helix": (0.2, None), "spiral": (0.0, 0.06), "flat": (0.0, None),
                "spiral-helix": (0.1, 0.005)}[shape]
    segs = _helix(turns, 0.03, rise, r1)
    u = np.sort(rng.random(300))
    dth = 2 * math.pi * (turns + 1)
    rr = 0.03 + u * ((r1 if r1 is not None else 0.03) - 0.03)
    P = np.column_stack([rr * np.cos(u * dth), rr * np.sin(u * dth), u * rise])
    P += rng.normal(scale=[2e-3] * 3, size=P.shape) * rng.choice([0.01, 1.0, 30.0], size=(len(u), 1))
    R = np.repeat(abc_to_matrix(0.0, math.pi, 0.0)[None], len(u), axis=0)
    lines = np.full(len(u), 2)
    got = PathTracker(segs).locate_on_lines(P, R, lines, lines)
    want = ReferenceTracker(segs).locate_on_lines(P, R, lines, lines)
    np.testing.assert_allclose(got.position_m, want.position_m, rtol=0, atol=1e-10)
    if shape != "flat":
        np.testing.assert_allclose(got.u, want.u, rtol=0, atol=1e-9)


def test_a_thousand_turn_helix_converts_and_a_sigterm_ends_it_at_once(tmp_path: Path) -> None:
    """The repro: G2 with P20000 (a 0.05 mm radius helix, 125 s of motion, 31,000 IPO samples).
    Convert's check of the emitted program measured every pose against every turn (6 x 10^8
    Newton starts, minutes, not interruptible); now it converts in seconds, and a SIGTERM during a
    longer one (P1000 at radius 20 mm, 42 min of motion) ends it with 143 within a second or two.
    The first under the trapezoid law: the optimal law's convert verifies what it wrote, and
    verify's coverage does not reach this helix's end (README, known limitations)."""
    src = tmp_path / "helix.nc"
    src.write_text("G90 G21 G17 G94\nG0 X0 Y0 Z20 A90 B0 C180\nG2 X0 Y0 Z10 I0.05 J0 P20000 F3000\nM30\n")
    out = tmp_path / "helix.src"
    res = subprocess.run([sys.executable, "-m", "redundpost.cli", "convert", str(src), "-o", str(out), "-q",
                          "--time-law", "trapezoid"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    assert out.stat().st_size > 0

    src.write_text("G90 G21 G17 G94\nG0 X0 Y0 Z20 A90 B0 C180\nG2 X0 Y0 Z10 I20 J0 P1000 F3000\nM30\n")
    proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", "convert", str(src), "-o", str(out), "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # into the sampling and the check
    assert proc.poll() is None, "finished before the signal"
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    waited_s = time.perf_counter() - t0
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    assert waited_s < 3.0, f"the signal took {waited_s:.1f} s"
    assert not out.exists() or out.stat().st_size > 0  # the first run's output, never a partial one
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".") or p.endswith(".tmp")]


# --- the rail after an initial #MCS joint move (KUKA.CNC) -----------------------------------------

# two joint moves (#MCS) leave the rail at X1=1100 mm, then Cartesian lines 800 mm along the rail
AFTER_MCS = ("N1 G90\nN8 #MCS ON\n"
             "N9 G00 X90.0 Y-60.0 Z100.0 A0.0 B50.0 C0.0\n"
             "N10 G00 X85.0 Y-58.0 Z98.0 A0.0 B52.0 C0.0 X1=1100.0\n"
             "N11 #MCS OFF\nN14 G01 X1900 Y0 Z1000 A0 B90 C0 F6000\nN15 G01 X2000\nN25 M30\n")
NAMES = ["E1", "A1", "A2", "A3", "A4", "A5", "A6"]


def _accelerations(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    dt = np.diff(t)
    v = np.diff(values, axis=0) / dt[:, None]
    return np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]


def test_fixed_ramps_the_rail_from_where_a_joint_move_left_it(tmp_path):
    """--rail fixed=800 after the #MCS moves that leave the rail at 1100 mm: the target jumped to
    800 mm in one IPO cycle and the run stopped with `path error 23.88 mm ... out of reach of the
    arm with the rail at 800.0 mm`, a symptom. Now the rail ramps from 1100 mm within
    nullspace_share (0.5) of its 2000 mm/s^2 onto 800 mm: exit 0, the written rail starts the
    Cartesian part at 1100 mm, its finite-difference acceleration from there stays within 1000
    mm/s^2 (plus what the written 4 decimals' rounding, 0.5e-4 mm a value, makes of a second
    difference at 4 ms), it ends at 800 mm, and verify passes the program. The trapezoid law (the
    share is the null space's in time there; the optimal law retimes the recorded rail within 0.95
    of the axis' own acceleration, not the share)."""
    from click.testing import CliRunner

    from redundpost.cli import main

    src = tmp_path / "mcs.nc"
    src.write_text(AFTER_MCS)
    out = tmp_path / "mcs.out.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q", "--rail", "fixed=800",
                                    "--time-law", "trapezoid"])
    assert res.exit_code == 0, res.output
    values, t = written_blocks(out, NAMES)
    rail_mm = values[:, 0]
    at_1100 = np.flatnonzero(np.abs(rail_mm - 1100.0) < 1e-3)  # the joint move's end, at rest
    assert len(at_1100) and abs(rail_mm.max() - 1100.0) < 1e-3
    acc = np.abs(_accelerations(values, t)[:, 0])
    assert acc[at_1100[0]:].max() <= 1000.0 + 4 * 0.5e-4 / 0.004 ** 2
    assert abs(rail_mm[-1] - 800.0) < 0.01
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0, res.output


def test_offset_after_a_joint_move_names_the_gap_and_the_offset_that_has_none(tmp_path):
    """--rail offset=0 after the same joint moves: the rail was made to jump onto the tool's rail
    value and the run failed with a path error (7.355 mm at line 6). An offset moves the rail with
    the tool (its acceleration is the tool's, up to the rail's limit), so no gap can close on top
    of it within the limit: refused at line 6 naming the rail the joint moves left, the target and
    the offset they leave. With that offset the refusal is gone, and the written rail then differs
    from offset=0's on a program without the joint moves by exactly that offset at the end (both
    end with the tool at X2000, where the rail is the tool's rail value plus the offset)."""
    import re

    from click.testing import CliRunner

    from redundpost.cli import main

    src = tmp_path / "mcs.nc"
    src.write_text(AFTER_MCS)
    out = tmp_path / "mcs.out.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q", "--rail", "offset=0"])
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "mcs.nc:6:" in res.output and "leave the rail at 1100.000 mm" in res.output
    offset = re.search(r"use --rail offset=(-?[0-9.]+)", res.output)
    assert offset, res.output
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q", "--rail", f"offset={offset[1]}"])
    assert "joint moves before" not in res.output and out.exists()
    plain = tmp_path / "plain.nc"
    plain.write_text("N1 G90\nN14 G01 X1900 Y0 Z1000 A0 B90 C0 F6000\nN15 G01 X2000\nN25 M30\n")
    res = CliRunner().invoke(main, ["convert", str(plain), "-o", str(tmp_path / "plain.out.nc"), "-q",
                                    "--rail", "offset=0"])
    assert res.exit_code == 0, res.output
    values, _ = written_blocks(out, NAMES)
    alone, _ = written_blocks(tmp_path / "plain.out.nc", NAMES)
    assert abs(values[-1, 0] - (alone[-1, 0] + float(offset[1]))) < 0.002


def test_a_pose_lost_during_the_ramp_is_blamed_on_the_ramp(tmp_path):
    """--rail fixed=8500 after the joint moves: the rail ramps from 1100 mm toward 8500 mm and the
    tool near X 2000 falls out of the arm's reach on the way. The error says so (the ramp from
    1100 mm the joint moves left, what to do), not only a rail value the strategy never asked for."""
    from click.testing import CliRunner

    from redundpost.cli import main

    src = tmp_path / "mcs.nc"
    src.write_text(AFTER_MCS)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "o.nc"), "-q", "--rail", "fixed=8500"])
    assert res.exit_code == 1
    assert "mcs.nc:6:" in res.output
    assert "ramping from 1100.0 mm, where the joint moves before left it" in res.output
    assert "X1=" in res.output and "Traceback" not in res.output


# --- the clearance check's memory -----------------------------------------------------------------

def _clearance_samples(m, lines: int, per_line: int = 2, seed: int = 0):
    """Joint vectors about home (the arm swung a little), per_line samples per line, in order."""
    rng = np.random.default_rng(seed)
    n = lines * per_line
    Q = np.tile(m.q_home, (n, 1))
    Q[:, 1:] += rng.normal(scale=0.2, size=(n, Q.shape[1] - 1))
    return Q, np.arange(n) * 0.004, np.repeat(np.arange(10, 10 + lines), per_line)


def test_the_clearance_check_holds_only_the_open_lines() -> None:
    """ClearanceCheck kept every line's smallest clearance (a tuple, a pair, a Clearance: about
    250 bytes a line, the most of convert's remaining memory per block on a point cloud). Now it
    holds the lines a later chunk can still reach and folds the rest: tracemalloc's peak over 4000
    lines is within 64 KiB of 1000 lines' (before: about 750 KB more)."""
    import tracemalloc

    from redundpost.machine.model import load_machine
    from redundpost.quality.clearance import ClearanceCheck

    m = load_machine("kr500-rail")

    def peak(lines: int) -> int:
        Q, t, ln = _clearance_samples(m, lines)
        check = ClearanceCheck(m)
        check.add(Q[:50], t[:50], ln[:50])  # the model's own set-up outside the measurement
        tracemalloc.start()
        try:
            for a in range(50, len(t), 200):
                check.add(Q[a:a + 200], t[a:a + 200], ln[a:a + 200])
            check.worst()
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    short, long = peak(1000), peak(4000)
    assert long - short < 64 * 1024, (short, long)


def test_the_folded_clearance_is_the_smallest_over_all_samples() -> None:
    """The worst line, its distance and the lines below the minimum, streamed in chunks that cut
    lines and revisit earlier ones (a line reached again later), against the per-sample distances
    of the same collision model reduced here by line with numpy (minimum over every sample of a
    line; the worst line the first of equal written minima)."""
    from redundpost.machine.collision import CollisionModel
    from redundpost.machine.model import load_machine
    from redundpost.quality.clearance import ClearanceCheck, mm

    m = load_machine("kr500-rail")
    Q, t, ln = _clearance_samples(m, 300, per_line=3, seed=4)
    ln = ln.copy()
    ln[600:620] = ln[100]  # a later stretch back on an earlier line
    model = CollisionModel(m)
    per_sample = np.array([model.minima(Q[i:i + 1], ln[i:i + 1])[int(ln[i])].distance_m for i in range(len(t))])
    want = {}
    for k, d in zip(ln.tolist(), per_sample.tolist()):
        want[k] = min(want.get(k, np.inf), d)
    worst_line = min(want, key=lambda k: (mm(want[k]), k))
    check = ClearanceCheck(m)
    check.min_clearance_mm = float(np.median([mm(d) for d in want.values()]))  # about half the lines below
    for a in range(0, len(t), 37):
        check.add(Q[a:a + 37], t[a:a + 37], ln[a:a + 37])
    line, d, _, _ = check.worst()
    assert line == worst_line and d == pytest.approx(want[worst_line], abs=1e-12)
    assert check.failing() == sorted(k for k, v in want.items() if mm(v) < check.min_clearance_mm)
    assert len(check.failing()) > 50
