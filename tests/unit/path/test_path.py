"""PathTracker: distances and angles against hand geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from redundpost.program import Event, Segment
from redundpost.path.tracker import TIE_M, TIE_RAD, PathTracker
from redundpost.quality.motion import ProgressCheck
from redundpost.rotations import abc_to_matrix

D = math.radians


def start(x=0.0, y=0.0, z=0.0, a=0.0, b=0.0, c=0.0):
    pose = (x, y, z, a, b, c)
    return Segment("start", pose, pose, 1)


def anywhere(t: PathTracker, p, R):
    """Deviation from the whole path: every pose measured against every segment."""
    n = len(p)
    return t.deviation_on_lines(p, R, np.ones(n, np.int64), np.full(n, 10**9, np.int64))


def rot(a=0.0, b=0.0, c=0.0, n=1):
    return np.repeat(abc_to_matrix(a, b, c)[None], n, axis=0)


def test_point_off_a_line_is_the_perpendicular_distance():
    # line along x at z = 0.05; offset (0, 0.003, 0.004) from its interior: a 3-4-5 triangle
    s = (0.0, 0.0, 0.05, 0.0, 0.0, 0.0)
    e = (0.3, 0.0, 0.05, 0.0, 0.0, 0.0)
    t = PathTracker([start(*s), Event("comment", "x", 1), Segment("line", s, e, 2)])
    d, ang = anywhere(t, np.array([[0.1, 0.003, 0.054]]), rot())
    assert d[0] == pytest.approx(0.005, abs=1e-15)
    assert ang[0] == pytest.approx(0.0, abs=1e-15)


def test_clamping_at_both_ends_of_a_line():
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    e = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = PathTracker([start(*s), Segment("rapid", s, e, 2)])
    d, _ = anywhere(t, np.array([[-0.1, 0.03, 0.04], [0.4, 0.0, 0.0]]), rot(n=2))
    assert d[0] == pytest.approx(math.sqrt(0.1**2 + 0.03**2 + 0.04**2), abs=1e-15)
    assert d[1] == pytest.approx(0.1, abs=1e-15)


@pytest.mark.parametrize("normal", [2, 1, 0])
def test_point_off_a_quarter_arc_in_each_plane(normal):
    # plane axes (e_i, e_j) = (x, y) for G17, (z, x) for G18, (y, z) for G19; ccw quarter circle
    # of r = 0.1 from +e_i to +e_j about the origin.
    ei, ej = np.eye(3)[(normal + 1) % 3], np.eye(3)[(normal + 2) % 3]
    en = np.eye(3)[normal]
    p0, p1 = 0.1 * ei, 0.1 * ej
    s = (*p0, 0.0, 0.0, 0.0)
    e = (*p1, 0.0, 0.0, 0.0)
    arc = Segment("arc", s, e, 2, center=(0.0, 0.0, 0.0), normal=normal, clockwise=False)
    t = PathTracker([start(*s), arc])
    c45, s45 = math.cos(D(45)), math.sin(D(45))
    pts = np.array([
        0.13 * (c45 * ei + s45 * ej) + 0.02 * en,  # radially 0.03 out, 0.02 up: hypot(0.03, 0.02)
        0.1 * (c45 * ei - s45 * ej),  # at -45 deg, outside the sweep: nearest is the start point
        np.zeros(3),  # the centre: every arc point is r away
    ])
    d, _ = anywhere(t, pts, rot(n=3))
    assert d[0] == pytest.approx(math.hypot(0.03, 0.02), abs=1e-13)
    assert d[1] == pytest.approx(2 * 0.1 * math.sin(D(22.5)), abs=1e-13)
    assert d[2] == pytest.approx(0.1, abs=1e-13)


def test_clockwise_arc_sweeps_the_other_way():
    # G2 from (0.1, 0) to (0, 0.1) about the origin sweeps 270 deg through -y: the point at
    # -90 deg (0, -0.1) lies on it, the point at +45 deg is nearest to the ends
    s, e = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    t = PathTracker([start(*s), Segment("arc", s, e, 2, center=(0.0, 0.0, 0.0), normal=2, clockwise=True)])
    c45 = math.cos(D(45))
    d, _ = anywhere(t, np.array([[0.0, -0.1, 0.0], [0.1 * c45, 0.1 * c45, 0.0]]), rot(n=2))
    assert d[0] == pytest.approx(0.0, abs=1e-13)
    assert d[1] == pytest.approx(2 * 0.1 * math.sin(D(22.5)), abs=1e-13)


def test_helix_with_two_turns():
    # G3 from (0.1, 0, 0) with P2 (one extra turn) to (0.1, 0, 0.04): two turns, rise 0.02 per
    # turn. A point 0.02 radially outside the helix point at angle a (height 0.02 a / 2 pi): the
    # radial direction is normal to the helix tangent, so the distance is 0.02 (the other turn is
    # 0.02 away in height and 0.02 radially: further).
    s, e = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0), (0.1, 0.0, 0.04, 0.0, 0.0, 0.0)
    t = PathTracker([start(*s), Segment("arc", s, e, 2, center=(0.0, 0.0, 0.0), normal=2, turns=1)])
    a = np.array([0.3, 2.0, 4.0, 7.0, 11.0])
    pts = np.stack([0.12 * np.cos(a), 0.12 * np.sin(a), 0.02 * a / (2 * np.pi)], 1)
    axis_pt = np.array([[0.0, 0.0, 0.013]])  # on the axis within the rise: r away
    d, _ = anywhere(t, np.vstack([pts, axis_pt]), rot(n=6))
    np.testing.assert_allclose(d, [0.02] * 5 + [0.1], atol=1e-12)


def test_orientation_deviation_is_the_rotation_angle():
    # C goes 180 -> 190 deg along the line (innermost Rx): at the middle the programmed C is 185;
    # a pose with C = 187 deviates by Rx(2 deg), a pose rotated 0.01 rad about the tool y axis by 0.01
    s = (0.0, 0.0, 0.0, D(90), 0.0, D(180))
    e = (0.2, 0.0, 0.0, D(90), 0.0, D(190))
    t = PathTracker([start(*s), Segment("line", s, e, 2)])
    R_mid = abc_to_matrix(D(90), 0.0, D(185))
    Ry = abc_to_matrix(0.0, 0.01, 0.0)
    R = np.stack([abc_to_matrix(D(90), 0.0, D(187)), R_mid @ Ry, R_mid])
    p = np.array([[0.1, 0.0, 0.0]] * 3)
    d, ang = anywhere(t, p, R)
    # position and orientation at one path point, the least (d / tie)^2 + (angle / tol)^2 (the
    # defaults TIE_M, TIE_RAD): for C = 187 the path turns about the same axis, k = 10 deg / 0.2 m,
    # so at s along the line d = s and the angle 2 deg - k s: least at s = k a0 wr / (wt + k^2 wr);
    # the tilt about y is least at s = 0 (the trace of Rx(-k s) Ry(0.01) is even in s)
    k, a0 = D(10) / 0.2, D(2)
    wt, wr = 1.0 / TIE_M ** 2, 1.0 / TIE_RAD ** 2
    s_star = k * a0 * wr / (wt + k * k * wr)
    np.testing.assert_allclose(d, [s_star, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ang, [a0 - k * s_star, 0.01, 0.0], atol=1e-12)


def test_rotation_only_segment_takes_the_nearest_orientation_on_its_geodesic():
    # at a fixed point, C turns 0 -> 90 deg (R = Rx(c)). Rx(30) lies on it; Rx(120) is 30 past the
    # end; Rx(-20) 20 before the start; Rx(50) Ry(0.2): tr(Rx(-f) Rx(50) Ry(.2)) =
    # cos .2 + cos(50-f) (1 + cos .2) is largest at f = 50, leaving the angle 0.2.
    p = (0.5, 0.1, 0.2)
    s, e = (*p, 0.0, 0.0, 0.0), (*p, 0.0, 0.0, D(90))
    t = PathTracker([start(*s), Segment("line", s, e, 2)])
    R = np.stack([abc_to_matrix(0, 0, D(30)), abc_to_matrix(0, 0, D(120)), abc_to_matrix(0, 0, D(-20)),
                  abc_to_matrix(0, 0, D(50)) @ abc_to_matrix(0, 0.2, 0)])
    d, ang = anywhere(t, np.array([p] * 4), R)
    np.testing.assert_allclose(ang, [0.0, D(30), D(20), 0.2], atol=1e-12)
    np.testing.assert_allclose(d, 0.0, atol=1e-15)


def test_turning_at_a_corner_is_measured_against_the_rotation_only_block():
    # line x 0 -> 0.1, then C 0 -> 90 deg on the spot, then line y 0 -> 0.1. A pose 1 um past the
    # corner along x, turned 45 deg: nearest in position is the line end (1 um) but it is the
    # rotation block (1 um too, within tie) that matches the orientation: angle 0.
    a = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    b = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    c = (0.1, 0.0, 0.0, 0.0, 0.0, D(90))
    d_ = (0.1, 0.1, 0.0, 0.0, 0.0, D(90))
    t = PathTracker([start(*a), Segment("line", a, b, 2), Segment("line", b, c, 3), Segment("line", c, d_, 4)])
    d, ang = anywhere(t, np.array([[0.1 + 1e-6, 0.0, 0.0]]), abc_to_matrix(0, 0, D(45))[None])
    assert d[0] == pytest.approx(1e-6, abs=1e-15)
    assert ang[0] == pytest.approx(0.0, abs=1e-12)


def test_dwell_and_start_are_points():
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = PathTracker([start(*s), Segment("dwell", s, s, 2, duration=1.0)])
    d, ang = anywhere(t, np.array([[0.0, 0.003, 0.004]]), abc_to_matrix(0, 0, 0.1)[None])
    assert d[0] == pytest.approx(0.005, abs=1e-15)
    assert ang[0] == pytest.approx(0.1, abs=1e-12)


def test_pose_just_after_the_start_is_on_the_line_not_at_the_start_point():
    # regression: the start point (16 um away) and the line (0 away) have the same orientation;
    # the position deviation must be the nearest distance, 0, not the start point's 16 um
    s = (0.0, 0.0, 0.05, D(90), 0.0, D(180))
    e = (0.3, 0.0, 0.05, D(90), 0.0, D(180))
    t = PathTracker([start(*s), Segment("line", s, e, 3)])
    d, _ = anywhere(t, np.array([[1.6e-5, 0.0, 0.05]]), rot(D(90), 0.0, D(180)))
    assert d[0] == pytest.approx(0.0, abs=1e-15)


def retracing_path(passes: int) -> list[Segment]:
    """Back and forth over x 0..0.040 m in 1 mm segments, then a 10 mm rise at x = 0.040 or 0:
    every pass lies on the same line y = z = 0, source line = segment number + 1."""
    segs = [start()]
    x, line = 0.0, 2
    for k in range(passes):
        for _ in range(40):
            nx = x + (0.001 if k % 2 == 0 else -0.001)
            segs.append(Segment("line", (x, 0, 0, 0, 0, 0), (nx, 0, 0, 0, 0, 0), line))
            x, line = nx, line + 1
    segs.append(Segment("line", (x, 0, 0, 0, 0, 0), (x, 0, 0.010, 0, 0, 0), line))
    return segs


def test_known_lines_make_a_retracing_path_exact():
    # Poses 0.5 mm off the rise (x offset) and 0.2 mm off the line in y during the last pass:
    # by hand, distances 0.0005 and 0.0002 m, measured against the segments of their lines.
    segs = retracing_path(6)
    rise = segs[-1]
    last_pass = segs[-41:-1]
    x_end = rise.start[0]
    p = np.array([[last_pass[10].start[0], 0.0002, 0.0], [x_end + 0.0005, 0.0, 0.005]])
    lines = np.array([last_pass[10].line, rise.line])
    t = PathTracker(segs)
    d, ang = t.deviation_on_lines(p, rot(n=2), lines, lines)
    np.testing.assert_allclose(d, [0.0002, 0.0005], atol=1e-15)
    np.testing.assert_allclose(ang, [0.0, 0.0], atol=1e-15)


def test_known_lines_on_a_line_then_an_arc():
    # a line then an arc (XY, centre (0.1, 0.05)): poses on and off both, in path order
    s0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s1 = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    s2 = (0.15, 0.05, 0.0, 0.0, 0.0, 0.0)
    segs = [start(*s0), Segment("line", s0, s1, 2),
            Segment("arc", s1, s2, 3, center=(0.1, 0.05, 0.0), normal=2, clockwise=False)]
    p = np.array([[0.05, 0.001, 0.0], [0.1, 0.0, 0.0], [0.1 + 0.06 * math.sin(0.5), 0.05 - 0.06 * math.cos(0.5), 0.0]])
    lines = np.array([2, 2, 3])
    d_lines, _ = PathTracker(segs).deviation_on_lines(p, rot(n=3), np.array([2, 2, 2]), lines)
    np.testing.assert_allclose(d_lines, [0.001, 0.0, 0.01], atol=1e-12)  # radius 0.06 vs 0.05: 0.01 m


def test_the_tie_band_is_the_path_tolerance_so_a_block_past_a_corner_stays_on_its_line():
    """The puma seam weld's corner: a line along x to b, a rotation-only block at b (C 0 -> 30 deg),
    then a line along y. Two consecutive blocks on that last line, 0.0451 and 0.0684 mm past b,
    on it to the nanometre; the second's orientation 1 urad short of C 30 along the rotation, so
    the rotation-only block (which holds every C from 0 to 30 at b) matches it by 1 urad better
    than the line (C 30 throughout). Within a tie band of 0.1 mm, the least angle places the block
    on the rotation-only point (path length that of b) and the progress check sees it 0.0451 mm
    behind the block before it; within the 0.01 mm path tolerance the point (0.0684 mm away) is
    no candidate, the block lies on the line at b + 0.0684 mm, and progress is forward."""
    a = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    b = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    c = (0.1, 0.0, 0.0, 0.0, 0.0, D(30))
    d_ = (0.1, 0.1, 0.0, 0.0, 0.0, D(30))
    segs = [start(*a), Segment("line", a, b, 2), Segment("line", b, c, 3), Segment("line", c, d_, 4)]
    p = np.array([[0.1, 0.0451e-3, 0.0], [0.1, 0.0684e-3, 0.0]])
    R = np.stack([abc_to_matrix(0, 0, D(30)), abc_to_matrix(0, 0, D(30) - 1e-6)])
    lines = np.array([4, 4])
    lo, hi = np.array([2, 2]), np.array([4, 4])
    found = {}
    for tie in (1e-4, 1e-5):
        loc = PathTracker(segs, tie_m=tie).locate_on_lines(p, R, lo, hi)
        check = ProgressCheck(1e-5, D(0.01))
        check.feed(loc, lines)
        found[tie] = (loc, check.finding)
    loc, finding = found[1e-4]
    assert loc.line.tolist() == [4, 3] and loc.s_m[1] == pytest.approx(0.1, abs=1e-12)
    assert finding.count == 1 and finding.worst == pytest.approx(0.0451e-3 * 1000, rel=1e-6)
    loc, finding = found[1e-5]
    assert loc.line.tolist() == [4, 4]
    assert loc.s_m == pytest.approx([0.1 + 0.0451e-3, 0.1 + 0.0684e-3], abs=1e-12)
    assert finding.count == 0
