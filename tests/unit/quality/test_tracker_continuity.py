"""The tracker's continuity rule where the programmed path comes back to a place: a 180 deg
reversal along one line, a drill's feed and retract over the same points (one source line), a
full circle whose end is its start with the line before it tangential there. A pose that lies on
two passes is placed on the first one ahead of the block before it, within the distance it can
have moved; a pose with no pass there (behind, or too far ahead) on the pass nearest along the path
(so verify's progress check reports the step).

Expected path lengths are the geometry's, by hand: on a line the distance along it, on the circle
of radius r the arc ``r * angle``; each case is run on the compiled kernel and on the numpy
reference. End-to-end: the same three paths converted and verified, and tampered copies of the
written programs (blocks reversed, swapped) still fail verify.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.path.tracker import PathTracker
from oracles.tracker import ReferenceTracker
from redundpost.program import Segment
from redundpost.quality.motion import ProgressCheck
from redundpost.rotations import abc_to_matrix

from test_verify_motion import _motion_rows, _parts, _reverse, _write

TOL = 1e-5  # m: verify's default path tolerance (0.01 mm), the tie band
POSE0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _at(x, y=0.0, z=0.0):
    return (x, y, z, 0.0, 0.0, 0.0)


def _locate(segs, p, lo, hi, compiled):
    p = np.asarray(p, dtype=float)
    R = np.repeat(abc_to_matrix(0.0, 0.0, 0.0)[None], len(p), axis=0)
    t = (PathTracker if compiled else ReferenceTracker)(segs, tie_m=TOL)
    return t.locate_on_lines(p, R, np.asarray(lo, np.int64), np.asarray(hi, np.int64))


def _progress(loc, n):
    check = ProgressCheck(TOL, math.radians(0.01))
    check.feed(loc, np.arange(10, 10 + n))
    return check.finding


@pytest.mark.parametrize("compiled", [True, False])
def test_a_reversal_along_one_line_keeps_each_pose_on_its_own_pass(compiled):
    """Line 2 from x = 0 to 0.1 m, line 3 back to 0; every pose may lie on either (window 2..3).
    Out at x: s = x; back at x: s = 0.1 + (0.1 - x). The old choice (the latest of the tied)
    put the outgoing poses on the way back, s = 0.2 - x, decreasing."""
    segs = [Segment("start", POSE0, POSE0, 1), Segment("line", POSE0, _at(0.1), 2),
            Segment("line", _at(0.1), POSE0, 3)]
    xs = [0.0, 0.02, 0.05, 0.09, 0.1, 0.09, 0.05, 0.02, 0.0]
    loc = _locate(segs, [[x, 0.0, 0.0] for x in xs], [1] * 9, [3] * 9, compiled)
    want = [0.0, 0.02, 0.05, 0.09, 0.1, 0.11, 0.15, 0.18, 0.2]
    np.testing.assert_allclose(loc.s_m, want, rtol=0, atol=1e-12)
    assert loc.line.tolist()[1:4] == [2, 2, 2] and loc.line.tolist()[5:] == [3, 3, 3, 3]
    assert _progress(loc, len(xs)).count == 0


@pytest.mark.parametrize("compiled", [True, False])
def test_a_slow_start_back_from_a_reversal_stays_on_the_way_back(compiled):
    """The same reversal, left from rest as a time law starting from it writes the blocks: 2, 5,
    10, 24 and 47 um back from x = 0.1 (a TOPP profile's first IPO steps). A pose d back from the
    reversal lies on both passes, at s = 0.1 - d on the way there and 0.1 + d on the way back (by
    hand); once a block is on the way back, the next, further back, is on it too: with the block
    before at 0.1 + 2 um, the one at 5 um back is 7 um behind it on the way there (within the
    window's tie) and 3 um ahead on the way back. The old choice (the least path length in the
    window) put the poses from 5 um on the way there, and the progress check read them going
    backwards."""
    segs = [Segment("start", POSE0, POSE0, 1), Segment("line", POSE0, _at(0.1), 2),
            Segment("line", _at(0.1), POSE0, 3)]
    back = [0.0, 2e-6, 5e-6, 10e-6, 24e-6, 47e-6, 100e-6]
    xs = [0.099, 0.0999] + [0.1 - d for d in back]
    loc = _locate(segs, [[x, 0.0, 0.0] for x in xs], [1] * len(xs), [3] * len(xs), compiled)
    want = [0.099, 0.0999] + [0.1 + d for d in back]
    np.testing.assert_allclose(loc.s_m, want, rtol=0, atol=1e-12)
    assert loc.line.tolist()[:2] == [2, 2] and loc.line.tolist()[3:] == [3] * (len(xs) - 3)
    assert _progress(loc, len(xs)).count == 0


@pytest.mark.parametrize("compiled", [True, False])
def test_a_drill_feed_and_retract_on_one_source_line(compiled):
    """A hole as an APT cycle gives it: one source line (3) for the rapid down to z = 0.003, the
    feed to z = -0.005 and the retract to z = 0.025, from z = 0.025. Lengths 0.022, 0.008, 0.030:
    a pose at height z is at s = 0.025 - z going down, at s = 0.030 + (z + 0.005) going up."""
    top, r, bottom = _at(0.0, 0.0, 0.025), _at(0.0, 0.0, 0.003), _at(0.0, 0.0, -0.005)
    segs = [Segment("start", top, top, 1), Segment("rapid", top, r, 3), Segment("line", r, bottom, 3),
            Segment("rapid", bottom, top, 3)]
    down = [0.02, 0.003, 0.0, -0.004, -0.005]
    up = [-0.004, 0.0, 0.003, 0.02, 0.025]
    p = [[0.0, 0.0, z] for z in down + up]
    loc = _locate(segs, p, [3] * 10, [3] * 10, compiled)
    want = [0.025 - z for z in down] + [0.030 + z + 0.005 for z in up]
    np.testing.assert_allclose(loc.s_m, want, rtol=0, atol=1e-12)
    assert _progress(loc, len(p)).count == 0


@pytest.mark.parametrize("compiled", [True, False])
def test_a_tangential_full_circle_closure(compiled):
    """Line 2 along x to (0.1, 0), line 3 a full counter-clockwise circle there, centre (0.1,
    0.04) (tangent +x at its start = end point), line 4 on along x. A pose on line 2 0.5 mm
    before the closure is 0.5^2 / (2 * 40) = 0.0031 mm from the circle's last stretch, inside the
    tie band: it is on line 2 (s = 0.0995), not at the circle's end. The closure on arrival is
    s = 0.1; a quarter round (0.14, 0.04), s = 0.1 + 0.04 pi / 2; the closure gone round and
    0.5 mm along line 4, s = 0.1 + 0.08 pi (+ 0.0005)."""
    a, b, e = _at(0.0), _at(0.1), _at(0.2)
    segs = [Segment("start", a, a, 1), Segment("line", a, b, 2),
            Segment("arc", b, b, 3, center=(0.1, 0.04, 0.0), normal=2, clockwise=False),
            Segment("line", b, e, 4)]
    circle = 2 * math.pi * 0.04
    p = [[0.099, 0.0, 0.0], [0.0995, 0.0, 0.0], [0.1, 0.0, 0.0], [0.14, 0.04, 0.0],
         [0.0995, 0.04 - math.sqrt(0.04 ** 2 - 0.0005 ** 2), 0.0],
         [0.1, 0.0, 0.0], [0.1005, 0.0, 0.0]]
    loc = _locate(segs, p, [2, 2, 2, 3, 3, 3, 3], [3, 3, 3, 4, 4, 4, 4], compiled)
    before_end = 0.1 + circle - 0.04 * math.asin(0.0005 / 0.04)  # the point 0.5 mm (in x) before the closure
    want = [0.099, 0.0995, 0.1, 0.1 + 0.04 * math.pi / 2, before_end, 0.1 + circle, 0.1 + circle + 0.0005]
    np.testing.assert_allclose(loc.s_m, want, rtol=0, atol=1e-9)
    assert loc.line.tolist()[:2] == [2, 2]
    assert _progress(loc, len(p)).count == 0


@pytest.mark.parametrize("compiled", [True, False])
def test_a_pose_behind_every_pass_is_placed_nearest_along_the_path(compiled):
    """The reversal of the first test, poses at x = 0.05 and 0.1 (s 0.05, 0.1), then x = 0.09
    (s 0.09 out, 0.11 back: only 0.11 is ahead), then x = 0.095 (tampered: s 0.095 out, 0.105
    back, both behind 0.11; the nearer along the path is 0.105, 5 mm back): progress reports it."""
    segs = [Segment("start", POSE0, POSE0, 1), Segment("line", POSE0, _at(0.1), 2),
            Segment("line", _at(0.1), POSE0, 3)]
    xs = [0.05, 0.1, 0.09, 0.095]
    loc = _locate(segs, [[x, 0.0, 0.0] for x in xs], [1] * 4, [3] * 4, compiled)
    np.testing.assert_allclose(loc.s_m, [0.05, 0.1, 0.11, 0.105], rtol=0, atol=1e-12)
    finding = _progress(loc, 4)
    assert finding.count == 1 and finding.first_line == 13 and finding.worst == pytest.approx(5.0, rel=1e-9)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_step_back_on_the_feed_is_not_taken_for_the_retract(compiled):
    """The hole of the drill test, blocks at z = 0 and -0.002 on the feed (s 0.025, 0.027), then
    one 0.02 mm back up (tampered): z = -0.00198 is on the feed at s = 0.02698, 0.02 mm behind, and
    on the retract at s = 0.030 + 0.00302 = 0.03302, 6.02 mm ahead of a block that moved 0.02 mm
    (beyond the window's 0.027 + 2 * 0.00002 + 4 * 0.00001 = 0.02708): it stays on the feed and
    progress reports it 0.02 mm back."""
    top, r, bottom = _at(0.0, 0.0, 0.025), _at(0.0, 0.0, 0.003), _at(0.0, 0.0, -0.005)
    segs = [Segment("start", top, top, 1), Segment("rapid", top, r, 3), Segment("line", r, bottom, 3),
            Segment("rapid", bottom, top, 3)]
    p = [[0.0, 0.0, z] for z in (0.0, -0.002, -0.00198)]
    loc = _locate(segs, p, [3] * 3, [3] * 3, compiled)
    np.testing.assert_allclose(loc.s_m, [0.025, 0.027, 0.02698], rtol=0, atol=1e-12)
    finding = _progress(loc, 3)
    assert finding.count == 1 and finding.first_line == 12 and finding.worst == pytest.approx(0.02, rel=1e-6)


# --- end to end: convert, verify, tamper ------------------------------------------------------

PROGRAMS = {
    # 180 deg reversal: out along x and back over the same points
    "reversal": "G90 G21 G94 G17\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G1 X100 F6000\nN30 G1 X0\nM30\n",
    # drill-style: down along z and back up the same line
    "drill": "G90 G21 G94 G17\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G1 Z0 F3000\nN30 G1 Z50\nM30\n",
    # a full circle from its start = end point, then on along the tangent there
    "circle": "G90 G21 G94 G17\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G3 X0 Y0 I0 J40 F6000\nN30 G1 X100\nM30\n",
    # a line into a clockwise full circle whose tangent at the junction points back (a cusp), then
    # back over the line: every place of the line passed twice, the closure three times
    "cusp": "G90 G21 G94 G17\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G1 X100 F6000\nN30 G2 X100 Y0 I0 J40\nN40 G1 X0\n"
            "M30\n",
    # a drilled hole as APT gives it: rapid down, feed, retract, all on the GOTO's one source line
    "hole.apt": "FROM/1500,0,25\nCYCLE/DRILL,FEDTO,5.,MMPM,300.,RAPTO,3.,RTRCTO,25.\nGOTO/1500,0,0\nCYCLE/OFF\n",
}


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    d = tmp_path_factory.mktemp("revisits")
    out = {}
    for name, text in PROGRAMS.items():
        src = d / (name if name.endswith(".apt") else f"{name}.nc")
        joint = d / f"{name}.joint.nc"
        src.write_text(text)
        res = CliRunner().invoke(main, ["convert", str(src), "-o", str(joint), "-q"])
        assert res.exit_code == 0, res.output
        out[name] = (src, joint.read_text().split("\n")[:-1])
    return out


def _verify(src: Path, joint: Path):
    return CliRunner().invoke(main, ["verify", str(joint), "--against", str(src)])


@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_a_path_that_comes_back_verifies(converted, tmp_path, name):
    src, lines = converted[name]
    res = _verify(src, _write(tmp_path, "ok.nc", lines))
    assert res.exit_code == 0, res.output


def _swap(lines: list[str], i: int, j: int) -> list[str]:
    """Blocks i and j exchanged (their axis values and F), N numbers kept."""
    out = list(lines)
    (ni, bi, fi), (nj, bj, fj) = _parts(lines[i]), _parts(lines[j])
    out[i], out[j] = ni + bj + fj, nj + bi + fi
    return out


@pytest.mark.parametrize("name", sorted(PROGRAMS))
@pytest.mark.parametrize("where", [0.25, 0.75])
def test_blocks_reversed_on_a_path_that_comes_back_fail_progress(converted, tmp_path, name, where):
    """16 blocks reversed a quarter and three quarters through the program (on the way out and on
    the way back, resp. in the circle and on the line after it): the first of them that steps
    back is inside the run."""
    src, lines = converted[name]
    rows = _motion_rows(lines)
    mid = int(where * len(rows))
    run = rows[mid - 8: mid + 8]
    res = _verify(src, _write(tmp_path, "rev.nc", _reverse(lines, run)))
    assert res.exit_code == 1, res.output
    m = re.search(r"progress FAIL: \d+ blocks, first line (\d+)", res.output)
    assert m and run[0] + 1 < int(m.group(1)) <= run[-1] + 1, res.output


@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_blocks_swapped_on_a_path_that_comes_back_fail_verify(converted, tmp_path, name):
    """Two blocks 40 apart exchanged a quarter through: the program jumps ahead and back."""
    src, lines = converted[name]
    rows = _motion_rows(lines)
    k = len(rows) // 4
    res = _verify(src, _write(tmp_path, "swap.nc", _swap(lines, rows[k], rows[k + 40])))
    assert res.exit_code == 1 and "FAIL" in res.output, res.output
    assert "progress FAIL" in res.output, res.output
