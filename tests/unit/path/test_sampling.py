"""IPO sampler: expected values from the trapezoid formulas and circle geometry, derived by hand.

Trapezoid from rest to rest over L at cruise F, acceleration a: if L >= F^2 / a it cruises,
T = L / F + F / a; otherwise it is a triangle, T = 2 sqrt(L / a).
"""

from __future__ import annotations

import math

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from redundpost.errors import GcodeError
from redundpost.program import Event, Segment
from redundpost.rotations import abc_to_matrix, log3
from redundpost.path.sampler import SampleChunk, concat_chunks, sample_program
from redundpost.path.timelaw import TimeLaw

def sample_all(items, law) -> SampleChunk:
    return concat_chunks(list(sample_program(items, law)))


# the limits the expected values below are derived with (not a machine's)
LAW = TimeLaw(ipo_s=0.004, path_acc=2.0, rapid_speed=1.0, orient_speed=1.0, orient_acc=5.0, corner_angle=0.05)
IPO, A = LAW.ipo_s, LAW.path_acc
DT_TOL = 1e-12  # float rounding of i * ipo_s


def start(pose: tuple[float, ...] = (0, 0, 0, 0, 0, 0)) -> Segment:
    return Segment("start", tuple(pose), tuple(pose), line=1)


def line(p0: tuple, p1: tuple, feed: float | None = 0.1, n: int = 2, **kw: object) -> Segment:
    return Segment("line", tuple(map(float, p0)), tuple(map(float, p1)), line=n, feed=feed, **kw)


def rest_to_rest(L: float, F: float, a: float) -> float:
    return L / F + F / a if L >= F * F / a else 2 * math.sqrt(L / a)


def check_clock(c: SampleChunk, ipo: float = IPO) -> None:
    dt = np.diff(c.t)
    assert c.t[0] == 0.0
    assert dt.min() > 1e-9
    assert dt.max() <= ipo + DT_TOL


# ----------------------------------------------------------------------------- time law

def test_single_line_trapezoid_total_time_and_cruise_spacing() -> None:
    L, F = 0.5, 0.1  # F^2/a = 0.005 m < L: trapezoid, T = 5 + 0.05 s
    c = sample_all([start(), line((0, 0, 0, 0, 0, 0), (L, 0, 0, 0, 0, 0), F)], LAW)
    assert c.t[-1] == pytest.approx(5.05, abs=1e-9)
    check_clock(c)
    cruise = np.flatnonzero(c.v == F)  # exact cruise samples
    inner = cruise[(cruise > 0) & ~c.block_end[cruise]]
    steps = np.linalg.norm(np.diff(c.p[inner], axis=0), axis=1)
    assert len(steps) > 1000
    assert np.allclose(steps, F * IPO, atol=1e-12)  # 0.4 mm per IPO cycle
    assert c.v.max() <= F
    assert c.v[0] == 0 and c.v[-1] == 0


def test_single_line_triangle_total_time() -> None:
    L, F = 0.004, 0.1  # F^2/a = 0.005 m > L: triangle, T = 2 sqrt(0.002) s, peak sqrt(a L)
    c = sample_all([start(), line((0, 0, 0, 0, 0, 0), (0, L, 0, 0, 0, 0), F)], LAW)
    assert c.t[-1] == pytest.approx(2 * math.sqrt(L / A), abs=1e-9)
    assert c.v.max() <= math.sqrt(A * L) + 1e-12
    check_clock(c)


def test_samples_on_the_line_and_block_end_exact() -> None:
    p0, p1 = (0.1, -0.2, 0.3), (0.4, 0.05, -0.1)
    segs = [start((*p0, 0, 0, 0)), line((*p0, 0, 0, 0), (*p1, 0, 0, 0), 0.2)]
    c = sample_all(segs, LAW)
    d = np.subtract(p1, p0)
    u = (c.p - p0) @ d / (d @ d)
    off = c.p - (np.array(p0) + u[:, None] * d)
    assert np.linalg.norm(off, axis=1).max() < 1e-9
    assert u.min() >= -1e-15 and u.max() <= 1 + 1e-15
    assert np.all(np.diff(u) > 0)
    assert np.array_equal(np.flatnonzero(c.block_end), [0, len(c.t) - 1])
    assert np.abs(c.p[-1] - p1).max() < 1e-12


def test_collinear_blocks_carry_speed() -> None:
    F = 0.1
    segs = [start(), line((0, 0, 0, 0, 0, 0), (0.2, 0, 0, 0, 0, 0), F, n=2),
            line((0.2, 0, 0, 0, 0, 0), (0.5, 0, 0, 0, 0, 0), F, n=3)]
    c = sample_all(segs, LAW)
    joint = np.flatnonzero(c.block_end)[1]
    assert np.allclose(c.p[joint], [0.2, 0, 0], atol=1e-12)
    assert c.v[joint] == pytest.approx(F, abs=1e-12)
    assert c.t[-1] == pytest.approx(rest_to_rest(0.5, F, A), abs=1e-9)  # as one 0.5 m line
    assert set(c.line.tolist()) == {1, 2, 3}


def test_right_angle_corner_stops() -> None:
    F = 0.1
    segs = [start(), line((0, 0, 0, 0, 0, 0), (0.2, 0, 0, 0, 0, 0), F),
            line((0.2, 0, 0, 0, 0, 0), (0.2, 0.3, 0, 0, 0, 0), F, n=3)]
    c = sample_all(segs, LAW)
    corner = np.flatnonzero(c.block_end)[1]
    assert c.v[corner] == 0.0
    assert c.t[-1] == pytest.approx(rest_to_rest(0.2, F, A) + rest_to_rest(0.3, F, A), abs=1e-9)


def test_small_corner_carries_speed_sharp_one_below_threshold_does_not() -> None:
    F = 0.1
    for angle, carries in [(0.03, True), (0.08, False)]:
        q = (0.2 + 0.2 * math.cos(angle), 0.2 * math.sin(angle), 0, 0, 0, 0)
        segs = [start(), line((0, 0, 0, 0, 0, 0), (0.2, 0, 0, 0, 0, 0), F), line((0.2, 0, 0, 0, 0, 0), q, F, n=3)]
        c = sample_all(segs, LAW)
        v = c.v[np.flatnonzero(c.block_end)[1]]
        assert (v == pytest.approx(F)) if carries else (v == 0.0)


def test_feed_change_decelerates_to_lower_feed_before_the_slow_block() -> None:
    segs = [start(), line((0, 0, 0, 0, 0, 0), (0.2, 0, 0, 0, 0, 0), 0.2),
            line((0.2, 0, 0, 0, 0, 0), (0.4, 0, 0, 0, 0, 0), 0.05, n=3)]
    c = sample_all(segs, LAW)
    joint = np.flatnonzero(c.block_end)[1]
    assert c.v[joint] == pytest.approx(0.05)
    assert c.v[c.line == 3].max() <= 0.05
    assert c.v[c.line == 2].max() == pytest.approx(0.2)
    # hand: block 1 0 -> 0.2 -> 0.05 over 0.2 m; block 2 cruises 0.05, stops
    t1 = 0.2 / A + 0.15 / A + (0.2 - 0.2**2 / (2 * A) - (0.2**2 - 0.05**2) / (2 * A)) / 0.2
    t2 = (0.2 - 0.05**2 / (2 * A)) / 0.05 + 0.05 / A
    assert c.t[-1] == pytest.approx(t1 + t2, abs=1e-9)


def test_rapid_runs_at_rapid_speed_and_stops_at_g0_g1_boundary() -> None:
    law = replace(LAW, rapid_speed=0.5)
    segs = [start(), Segment("rapid", (0, 0, 0, 0, 0, 0), (1, 0, 0, 0, 0, 0), line=2),
            line((1, 0, 0, 0, 0, 0), (1.2, 0, 0, 0, 0, 0), 0.1, n=3)]
    c = sample_all(segs, law)
    assert c.v[c.line == 2].max() == pytest.approx(0.5)
    assert c.v[np.flatnonzero(c.block_end)[1]] == 0.0  # collinear, but G0 -> G1 stops
    assert c.t[-1] == pytest.approx(rest_to_rest(1, 0.5, A) + rest_to_rest(0.2, 0.1, A), abs=1e-9)


# ----------------------------------------------------------------------------- arcs

ARC_CASES = {
    # normal, start, end, centre, clockwise, turns, expected sweep (rad), radius
    "G17 ccw quarter": (2, (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0), False, 0, math.pi / 2, 0.1),
    "G17 cw three-quarter": (2, (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0), True, 0, 3 * math.pi / 2, 0.1),
    "G18 ccw quarter z->x": (1, (0, 0, 0.1), (0.1, 0, 0), (0, 0, 0), False, 0, math.pi / 2, 0.1),
    "G19 ccw quarter y->z": (0, (0, 0.1, 0), (0, 0, 0.1), (0, 0, 0), False, 0, math.pi / 2, 0.1),
    "G17 full circle": (2, (0.15, 0.05, 0), (0.15, 0.05, 0), (0.1, 0.05, 0), False, 0, 2 * math.pi, 0.05),
}


@pytest.mark.parametrize("name", list(ARC_CASES))
def test_arc_samples_on_circle_and_time(name: str) -> None:
    normal, p0, p1, ctr, cw, turns, sweep, r = ARC_CASES[name]
    F = 0.1  # F^2 / r = 0.1 or 0.2 m/s^2 < a: no curvature cap
    arc = Segment("arc", (*p0, 0, 0, 0), (*p1, 0, 0, 0), line=2, feed=F, center=ctr, normal=normal,
                  clockwise=cw, turns=turns)
    c = sample_all([start((*p0, 0, 0, 0)), arc], LAW)
    plane = [i for i in range(3) if i != normal]
    rad = np.linalg.norm(c.p[:, plane] - np.array(ctr)[plane], axis=1)
    assert np.abs(rad - r).max() < 1e-9
    assert np.abs(c.p[:, normal] - ctr[normal]).max() < 1e-12
    assert c.t[-1] == pytest.approx(rest_to_rest(r * sweep, F, A), abs=1e-9)
    assert np.abs(c.p[-1] - p1).max() < 1e-12
    # direction: the rotation from one sample to the next about +normal has the programmed sign
    i, j = (normal + 1) % 3, (normal + 2) % 3
    x, y = c.p[:, i] - ctr[i], c.p[:, j] - ctr[j]
    cross = x[:-1] * y[1:] - y[:-1] * x[1:]
    assert np.all(cross < 0) if cw else np.all(cross > 0)


def test_helix_with_extra_turn() -> None:
    r, rise, F = 0.05, 0.02, 0.1
    sweep = 2 * math.pi * 1 + math.pi / 2  # G3 quarter + one extra turn (P2)
    arc = Segment("arc", (r, 0, 0, 0, 0, 0), (0, r, rise, 0, 0, 0), line=2, feed=F, center=(0, 0, 0),
                  normal=2, turns=1)
    c = sample_all([start((r, 0, 0, 0, 0, 0)), arc], LAW)
    assert np.abs(np.hypot(c.p[:, 0], c.p[:, 1]) - r).max() < 1e-9
    phi = np.unwrap(np.arctan2(c.p[:, 1], c.p[:, 0]))
    assert phi[-1] == pytest.approx(sweep, abs=1e-12)
    assert np.abs(c.p[:, 2] - rise * phi / sweep).max() < 1e-9  # rise linear in arc progress
    L = math.hypot(r * sweep, rise)
    assert c.t[-1] == pytest.approx(rest_to_rest(L, F, A), abs=1e-9)


def test_small_arc_speed_capped_by_normal_acceleration() -> None:
    r, F = 0.002, 0.1  # F^2 / r = 5 m/s^2 > a: capped at sqrt(a r) = 0.0632 m/s
    arc = Segment("arc", (r, 0, 0, 0, 0, 0), (r, 0, 0, 0, 0, 0), line=2, feed=F, center=(0, 0, 0))
    c = sample_all([start((r, 0, 0, 0, 0, 0)), arc], LAW)
    assert c.v.max() == pytest.approx(math.sqrt(A * r), rel=1e-12)


# ----------------------------------------------------------------------------- orientation

def angle_between(r0: np.ndarray, r: np.ndarray) -> np.ndarray:
    return np.linalg.norm(log3(np.swapaxes(r0, -1, -2) @ r), axis=-1)


def test_rotation_only_block_timed_by_orient_limits_at_constant_rate() -> None:
    th, w, al = math.pi / 2, LAW.orient_speed, LAW.orient_acc  # w^2/al = 0.2 rad < th: trapezoid
    seg = Segment("line", (0.1, 0, 0, 0, 0, 0), (0.1, 0, 0, th, 0, 0), line=2, feed=0.1)
    c = sample_all([start((0.1, 0, 0, 0, 0, 0)), seg], LAW)
    assert c.t[-1] == pytest.approx(th / w + w / al, abs=1e-9)
    assert np.all(c.v == 0.0)
    assert np.abs(c.p - [0.1, 0, 0]).max() == 0.0
    ang = angle_between(c.R[:-1], c.R[1:])
    cruise = (c.omega[1:] == w) & (c.omega[:-1] == w) & ~c.block_end[1:]
    assert cruise.sum() > 100
    assert np.allclose(ang[cruise], w * IPO, atol=1e-12)  # constant angular rate
    axes = log3(c.R[1:])  # rotation stays about z
    assert np.abs(axes[:, :2]).max() < 1e-12
    assert np.allclose(c.R[-1], abc_to_matrix(th, 0, 0), atol=1e-12)


def test_rotation_fraction_equals_path_fraction_on_a_feed_move() -> None:
    th, L = math.pi / 2, 0.4  # 90 deg about y over 0.4 m at 0.1 m/s: 0.39 rad/s, under the cap
    a_eff = min(A, LAW.orient_acc * L / th)  # angular acceleration cap: 5 rad/s^2 -> 1.27 m/s^2
    seg = line((0, 0, 0, 0, 0, 0), (L, 0, 0, 0, th, 0), 0.1)
    c = sample_all([start(), seg], LAW)
    frac_path = np.linalg.norm(c.p, axis=1) / L
    frac_rot = angle_between(np.eye(3), c.R) / th
    assert np.abs(frac_rot - frac_path).max() < 1e-12
    assert c.t[-1] == pytest.approx(rest_to_rest(L, 0.1, a_eff), abs=1e-9)


def test_fast_rotation_slows_the_feed() -> None:
    th, L = math.pi / 2, 0.01  # at F = 0.1 the rotation would run at 15.7 rad/s > 1 rad/s
    c = sample_all([start(), line((0, 0, 0, 0, 0, 0), (L, 0, 0, 0, 0, th), 0.1)], LAW)
    assert c.omega.max() == pytest.approx(LAW.orient_speed, rel=1e-12)
    assert c.v.max() == pytest.approx(LAW.orient_speed * L / th, rel=1e-12)
    # the same time as the rotation alone: th / w + w / alpha
    assert c.t[-1] == pytest.approx(th / 1.0 + 1.0 / 5.0, abs=1e-9)


def test_abc_unwrap_179_to_minus_179_is_two_degrees() -> None:
    a0, a1 = math.radians(179), math.radians(-179)
    seg = Segment("line", (0, 0, 0, a0, 0, 0), (0, 0, 0, a1, 0, 0), line=2, feed=0.1)
    c = sample_all([start((0, 0, 0, a0, 0, 0)), seg], LAW)
    total = angle_between(c.R[:-1], c.R[1:]).sum()
    assert total == pytest.approx(math.radians(2), abs=1e-12)
    th = math.radians(2)  # w^2/alpha = 0.2 rad > th: triangle
    assert c.t[-1] == pytest.approx(2 * math.sqrt(th / LAW.orient_acc), abs=1e-9)


# ----------------------------------------------------------------------------- G93, dwell, events

def test_g93_duration_honoured() -> None:
    seg = line((0, 0, 0, 0, 0, 0), (0.1, 0, 0, 0, 0, 0), None, duration=2.0)
    c = sample_all([start(), seg], LAW)
    assert c.t[-1] == pytest.approx(2.0, abs=1e-9)
    assert c.v[0] == 0 and c.v[-1] == 0
    assert np.all(np.abs(np.diff(c.v)) <= A * np.diff(c.t) + 1e-12)


def test_g93_too_short_runs_in_minimum_time() -> None:
    seg = line((0, 0, 0, 0, 0, 0), (0.1, 0, 0, 0, 0, 0), None, duration=0.1)  # needs > 2 sqrt(L/a)
    c = sample_all([start(), seg], LAW)
    assert c.t[-1] == pytest.approx(2 * math.sqrt(0.1 / A), abs=1e-9)


def test_dwell_holds_pose_for_its_time() -> None:
    p = (0.2, 0, 0, 0, 0, 0)
    segs = [start(), line((0, 0, 0, 0, 0, 0), p, 0.1), Segment("dwell", p, p, line=3, duration=0.5),
            line(p, (0.4, 0, 0, 0, 0, 0), 0.1, n=4)]
    c = sample_all(segs, LAW)
    dw = c.line == 3
    assert np.all(c.v[dw] == 0) and np.abs(c.p[dw] - p[:3]).max() == 0
    ends = np.flatnonzero(c.block_end)
    assert c.t[ends[2]] - c.t[ends[1]] == pytest.approx(0.5, abs=1e-9)
    assert c.t[-1] == pytest.approx(2 * rest_to_rest(0.2, 0.1, A) + 0.5, abs=1e-9)
    check_clock(c)


def test_events_placement() -> None:
    e0, e1, e2 = Event("T", "T1", 1), Event("M", "M3", 3), Event("M", "M30", 5)
    segs = [e0, start(), line((0, 0, 0, 0, 0, 0), (0.01, 0, 0, 0, 0, 0)), e1,
            line((0.01, 0, 0, 0, 0, 0), (0.01, 0.01, 0, 0, 0, 0), n=4), e2]
    c = sample_all(segs, LAW)
    first_end = np.flatnonzero(c.block_end)[1]
    assert c.events == [(0, e0), (first_end + 1, e1), (len(c.t), e2)]
    assert c.line[first_end + 1] == 4


def test_zero_length_block_dropped_events_move_on() -> None:
    ev = Event("M", "M8", 3)
    segs = [start(), line((0, 0, 0, 0, 0, 0), (0, 0, 0, 0, 0, 0)), ev, line((0, 0, 0, 0, 0, 0), (0.01, 0, 0, 0, 0, 0), n=4)]
    c = sample_all(segs, LAW)
    assert c.events == [(1, ev)] and 3 not in c.line and c.line[1] == 4


def test_block_end_near_grid_time_is_merged() -> None:
    # G93 rest-to-rest block of 0.1 s + 1e-10 s ends 1e-10 s after grid time 25 * 4 ms
    seg = line((0, 0, 0, 0, 0, 0), (0.001, 0, 0, 0, 0, 0), None, duration=0.1 + 1e-10)
    c = sample_all([start(), seg], LAW)
    assert c.t[-1] == pytest.approx(0.1, abs=2e-10)
    assert len(c.t) == 26  # 0, 24 grid times, the end on the 25th
    check_clock(c)


def test_motion_before_start_is_an_error() -> None:
    with pytest.raises(GcodeError):
        sample_all([line((0, 0, 0, 0, 0, 0), (1, 0, 0, 0, 0, 0))], LAW)


# ----------------------------------------------------------------------------- streams

def zigzag(n: int) -> list[Segment | Event]:
    """n short blocks, some collinear, some corners, with small orientation changes and events."""
    rng = np.random.default_rng(3)
    pose = np.zeros(6)
    out: list[Segment | Event] = [start(tuple(pose))]
    for k in range(n):
        d = np.array([0.003, 0.001 * (k % 7 == 0), 0.0005 * math.sin(k)])
        q = pose + np.concatenate([d, rng.normal(scale=0.002, size=3)])
        out.append(line(tuple(pose), tuple(q), 0.05 + 0.05 * (k % 3 == 0), n=k + 2))
        if k % 50 == 0:
            out.append(Event("comment", f"c{k}", k + 2))
        pose = q
    return out


def test_chunking_invariance() -> None:
    items = zigzag(600)
    whole = sample_all(items, LAW)
    chunks = list(sample_program(items, LAW, chunk_size=7))
    assert all(len(ch.t) == 7 for ch in chunks[:-1]) and 1 <= len(chunks[-1].t) <= 7
    assert [ch.index0 for ch in chunks] == list(range(0, 7 * len(chunks), 7))
    for name in ("t", "p", "R", "line", "v", "block_end", "omega"):
        assert np.array_equal(np.concatenate([getattr(ch, name) for ch in chunks]), getattr(whole, name))
    assert [e for ch in chunks for e in ch.events] == whole.events
    for ch in chunks:
        assert all(ch.index0 <= k < ch.index0 + len(ch.t) for k, _ in ch.events if k < len(whole.t))
    big = list(sample_program(items, LAW, chunk_size=8192))
    assert np.array_equal(np.concatenate([ch.p for ch in big]), whole.p)


def test_same_path_from_two_segment_lists_gives_identical_samples() -> None:
    # absolute list vs one built by adding increments (dyadic steps, so the sums are exact)
    absolute = [start(), line((0, 0, 0, 0, 0, 0), (0.25, 0, 0, 0, 0, 0)),
                line((0.25, 0, 0, 0, 0, 0), (0.25, 0.125, 0.0625, 0, 0, 0.5), n=3)]
    pose, incremental = (0.0,) * 6, [start()]
    for n, inc in ((2, (0.25, 0, 0, 0, 0, 0)), (3, (0, 0.125, 0.0625, 0, 0, 0.5))):
        new = tuple(p + d for p, d in zip(pose, inc))
        incremental.append(line(pose, new, n=n))
        pose = new
    x, y = sample_all(absolute, LAW), sample_all(incremental, LAW)
    for name in ("t", "p", "R", "line", "v", "block_end"):
        assert np.array_equal(getattr(x, name), getattr(y, name))


def test_lookahead_window_boundaries_respect_acceleration() -> None:
    law = replace(LAW, lookahead=8)  # force many window commits
    items = zigzag(300)
    c = sample_all(items, law)
    dv = np.abs(np.diff(c.v))
    assert np.all(dv <= A * np.diff(c.t) * (1 + 1e-9) + 1e-12)
    check_clock(c)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0005, 0.3), st.floats(0.005, 0.5), st.floats(-0.6, 0.6),
                          st.floats(-0.3, 0.3)), min_size=1, max_size=12))
def test_property_speed_never_exceeds_feed(blocks: list[tuple[float, float, float, float]]) -> None:
    pose = np.zeros(6)
    items: list[Segment | Event] = [start(tuple(pose))]
    feeds = {}
    heading = 0.0
    for n, (L, F, turn, da) in enumerate(blocks, start=2):
        heading += turn * (abs(turn) > 0.3)  # half the junctions are collinear
        q = pose + [L * math.cos(heading), L * math.sin(heading), 0, da, 0, 0]
        items.append(line(tuple(pose), tuple(q), F, n=n))
        feeds[n] = F
        pose = q
    c = sample_all(items, LAW)
    fmax = np.array([feeds.get(int(k), 0.0) for k in c.line])
    assert np.all(c.v <= fmax * (1 + 1e-12))
    assert np.all(c.omega <= LAW.orient_speed * (1 + 1e-12))
    assert np.all(np.abs(np.diff(c.v)) <= A * np.diff(c.t) * (1 + 1e-9) + 1e-12)
    check_clock(c)
    ends = c.p[c.block_end]
    expected = np.array([items[0].end[:3]] + [s.end[:3] for s in items[1:]])
    assert np.abs(ends - expected).max() < 1e-12
    assert c.v[-1] == 0.0


def test_stream_is_lazy_and_buffer_bounded() -> None:
    law = replace(LAW, lookahead=32)
    consumed = 0

    def source():  # noqa: ANN202
        nonlocal consumed
        for item in zigzag(5000):
            consumed += 1
            yield item

    it = sample_program(source(), law, chunk_size=64)
    first = next(it)
    assert first.index0 == 0 and len(first.t) == 64
    assert consumed < 3 * law.lookahead  # a window of blocks, not the whole program
    rest = sum(len(ch.t) for ch in it)
    assert consumed > 5000 and rest > 0


# --- runs of moves (program.Moves, the rs274 reader's compiled path) ---------------------------


def _program_bytes(blocks: int) -> bytes:
    """A dense program with everything the runs have to carry through: feeds changing, rapids,
    G93 blocks, repeated (zero-length) blocks, rotation-only blocks, comments and M words inside."""
    out = ["G21 G90 G94 F600", "G0 X0 Y0 Z0 A0 B0 C0"]
    for i in range(blocks):
        x, y = 20 * math.cos(i / 40), 20 * math.sin(i / 40)
        if i % 97 == 0:
            out.append(f"G0 X{x:.3f} Y{y:.3f} Z5")
        elif i % 131 == 0:
            out.append(f"G1 X{x:.3f} Y{y:.3f} Z0 F{300 + i % 500}")
        elif i % 53 == 0:
            out.append(f"X{x:.3f} Y{y:.3f}" if i % 2 else f"A{i % 30}")  # repeat of the pose / rotation only
        elif i % 211 == 0:
            out.append(f"G93 G1 X{x:.3f} Y{y:.3f} F{50 + i % 7}\nG94 F700")
        else:
            out.append(f"G1 X{x:.3f} Y{y:.3f} Z{(i % 10) * 0.01:.2f} C{(i % 90) * 0.1:.1f}")
        if i % 401 == 0:
            out.append(f"(comment {i})\nM8")
    return ("\n".join(out) + "\n").encode()


@pytest.mark.parametrize("lookahead", [4096, 64, 7])
def test_moves_runs_sample_exactly_like_their_segments(lookahead: int) -> None:
    """The sampler reads a Moves run's columns: the samples and events are bit-identical to those of
    the same blocks as Segment objects (batches split where runs cross them, so the same windows)."""
    from redundpost.inputs.rs274.reader import read_bytes
    from redundpost.program import Moves

    data = _program_bytes(5000)
    runs = list(read_bytes(data, runs=True))
    assert sum(isinstance(item, Moves) for item in runs) >= 10
    law = replace(LAW, lookahead=lookahead)
    a = sample_all(runs, law)
    b = sample_all(list(read_bytes(data)), law)
    for key in ("t", "p", "R", "line", "v", "block_end", "omega"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert a.events == b.events and len(a.events) == 26


def test_lookahead_passes_equal_the_python_loops() -> None:
    """The compiled look-ahead passes against the two loops written out in Python (their
    definition, tests/oracles/timelaw.py): within a relative 1e-12 on random limits, stops (0)
    and infinite caps exact, including tiny reaches."""
    from oracles.timelaw import lookahead_passes
    from redundpost.path.timelaw import _passes

    rng = np.random.default_rng(15)
    for _ in range(50):
        n = 1000
        lim = np.concatenate([[0.3], rng.random(n - 1) * rng.choice([1e-3, 1.0, 10.0, np.inf], n - 1), [0.0]])
        lim[rng.random(n + 1) < 0.2] = 0.0
        reach = rng.random(n) * rng.choice([1e-12, 1e-5, 1e-2, 1.0], n)
        expected = np.array(lookahead_passes(lim.tolist(), reach.tolist(), 0.3))
        _passes(lim, reach, 0.3, 2.0, 0.5)
        np.testing.assert_allclose(lim, expected, rtol=1e-12, atol=0.0)
        assert np.array_equal(lim == 0.0, expected == 0.0) and np.array_equal(np.isinf(lim), np.isinf(expected))


def test_feed_scale_of_runs_equals_that_of_their_segments() -> None:
    from redundpost.inputs.rs274.reader import read_bytes
    from redundpost.pipeline import scale_feed
    from redundpost.program import expand

    data = _program_bytes(800)
    assert list(expand(scale_feed(read_bytes(data, runs=True), 1.3))) == list(scale_feed(read_bytes(data), 1.3))


def _mixed_program() -> list:
    """Arcs (three planes, helical, full turns), dwells, rotation-only and G93 blocks, rapids and
    dense short lines: every branch of the per-sample evaluation."""
    from redundpost.inputs.rs274.interpreter import interpret
    from redundpost.inputs.rs274.parser import parse_text

    lines = ["G21 G90 G94 F1200", "G0 X0 Y0 Z0 A0 B0 C0", "G1 X10 F600", "G3 X10 Y10 I0 J5 Z2",
             "G18 G2 X20 Z2 I5 K0", "G19 G3 Y0 Z2 J-5 K0 P2", "G17", "G4 P0.2", "G1 A10", "G1 C-5 B3",
             "G93 G1 X30 Y5 F20", "G94 F900"]
    lines += [f"G1 X{30 + 0.3 * k:.2f} Y{5 + math.sin(k / 9):.4f} A{10 + k % 5}" for k in range(3000)]
    lines += ["G0 Z50", "G1 X0 Y0 Z0 F3000", "G2 X0 Y0 I10 J0"]
    return list(interpret(parse_text("\n".join(lines))))


def test_compiled_samples_equal_the_numpy_evaluation(monkeypatch) -> None:
    """The compiled per-sample kernel against the vectorised numpy evaluation it replaces: the same
    bytes for every array, on a program with every kind of block."""
    from redundpost.path import sampler

    items = _mixed_program()
    law = replace(LAW, lookahead=512)
    monkeypatch.setattr(sampler, "COMPILED_MIN_SAMPLES", 0)
    compiled = sample_all(items, law)
    monkeypatch.setattr(sampler, "COMPILED_MIN_SAMPLES", 1 << 60)
    reference = sample_all(items, law)
    assert len(compiled) > 20000
    for key in ("t", "p", "R", "line", "v", "block_end", "omega"):
        assert getattr(compiled, key).tobytes() == getattr(reference, key).tobytes(), key
