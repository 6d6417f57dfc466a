"""verify's coverage cursor on arcs that pass their own end point before they end: a full circle
(start = end) between two tiny arcs of the same circle, the shape of CAMWorks' boss part (a lead
into the circle's lowest point, the full circle, a lead out), and a planar arc of three turns.

By hand: the blocks are points on the programmed path (no deviation), so every block must be
measured at 0 and the cursor must reach each end only when the path gets there: the full circle's
end after the tool has gone round (not at its start, where the tiny arc before ends), the next
tiny arc's end 4 deg after that (not 4 deg into the full circle, where the path first passes it).
Before the cursor required the travel, a CAMWorks program of this shape failed verify with
59.99 mm (the circle's diameter) and "moves backwards" where convert measured 0.0056 mm.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.path.tracker import PathTracker
from redundpost.program import Segment
from redundpost.quality.verify import _Coverage, _end_min

D = math.radians
R_M = 0.030  # circle radius, m; centre at the origin, normal z, the arcs clockwise seen down +z


def _on(deg: float) -> tuple[float, ...]:
    a = D(deg)
    return (R_M * math.cos(a), R_M * math.sin(a), 0.0, 0.0, 0.0, 0.0)


def _arc(a0: float, a1: float, line: int, turns: int = 0) -> Segment:
    return Segment("arc", _on(a0), _on(a1), line, feed=0.01, center=(0.0, 0.0, 0.0), normal=2, clockwise=True,
                   turns=turns)


def test_end_min_by_hand() -> None:
    tol = 1e-5
    full = _arc(-90, -90, 2)  # 2 pi r of path; half a turn is pi r
    assert _end_min(full, tol) == pytest.approx(2 * math.pi * R_M - math.pi * R_M - 4 * tol, rel=1e-12)
    assert _end_min(_arc(-86, -90, 2), tol) == 0.0  # 4 deg: the arc cannot pass its end before it
    assert _end_min(_arc(0, 0, 2, turns=2), tol) == pytest.approx(3 * 2 * math.pi * R_M - math.pi * R_M - 4 * tol)
    line = Segment("line", _on(0), _on(90), 2, feed=0.01)
    assert _end_min(line, tol) == 0.0


def _blocks(path: list[tuple[float, float]]) -> np.ndarray:
    """Block positions every 1 deg along the clockwise angle ranges ``path`` (start, end deg)."""
    pts = []
    for a0, a1 in path:
        n = int(round(abs(a1 - a0)))
        for k in range(1, n + 1):
            pts.append(_on(a0 + (a1 - a0) * k / n)[:3])
    return np.array(pts)


def test_a_full_circle_between_two_tiny_arcs_is_covered_in_order() -> None:
    tol_m, tol_rad = 1e-5, D(0.01)
    segs = [Segment("start", _on(-86), _on(-86), 1), _arc(-86, -90, 2), _arc(-90, -90, 3), _arc(-90, -94, 4)]
    # blocks: the start, 4 deg to -90, 360 deg round to -90 again (-450), 4 deg on to -94 (-454)
    p = np.vstack([np.array([_on(-86)[:3]]), _blocks([(-86, -90), (-90, -450), (-450, -454)])])
    R = np.repeat(np.eye(3)[None], len(p), axis=0)
    cov = _Coverage(iter(segs), tol_m, tol_rad)
    lo, hi = cov.feed(p, R, list(range(10, 10 + len(p))))
    cov.finish()
    assert cov.start_ok and cov.final_ok and cov.unreached_line == 0 and cov.reached == 4
    # by hand: block 4 is at -90 (the tiny arc's end), blocks 5..364 on the full circle (block 364
    # back at -90, its end), blocks 365..368 on the last tiny arc
    assert len(p) == 369
    assert all(lo[k] <= 3 <= hi[k] for k in range(5, 365)), (lo[5:365], hi[5:365])
    assert all(lo[k] <= 4 <= hi[k] for k in range(365, 369))
    d, a = PathTracker(iter(segs), tie_m=tol_m, tol_rad=tol_rad).deviation_on_lines(p, R, lo, hi)
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    # fed in chunks that split the circle, the cursor carries the travel across: the circle's
    # blocks still lie between lines that hold it, every end reached once
    cov = _Coverage(iter(segs), tol_m, tol_rad)
    parts = [cov.feed(p[a:b], R[a:b], list(range(10 + a, 10 + b))) for a, b in ((0, 3), (3, 200), (200, 369))]
    cov.finish()
    lo2, hi2 = np.concatenate([x[0] for x in parts]), np.concatenate([x[1] for x in parts])
    assert cov.final_ok and cov.reached == 4
    assert all(lo2[k] <= 3 <= hi2[k] for k in range(5, 365)) and all(lo2[k] <= 4 <= hi2[k] for k in range(365, 369))


def test_a_three_turn_arc_reaches_its_end_after_the_third_turn() -> None:
    tol_m, tol_rad = 1e-5, D(0.01)
    segs = [Segment("start", _on(0), _on(0), 1), _arc(0, 0, 2, turns=2),
            Segment("line", _on(0), (R_M + 0.01, 0.0, 0.0, 0.0, 0.0, 0.0), 3, feed=0.01)]
    p = np.vstack([np.array([_on(0)[:3]]), _blocks([(0, -1080)]), [[R_M + 0.005, 0.0, 0.0], [R_M + 0.01, 0.0, 0.0]]])
    R = np.repeat(np.eye(3)[None], len(p), axis=0)
    cov = _Coverage(iter(segs), tol_m, tol_rad)
    lo, hi = cov.feed(p, R, list(range(10, 10 + len(p))))
    cov.finish()
    assert cov.final_ok and cov.reached == 3
    # the blocks at angle 0 after one and two turns (360, 720) pass the arc's end point: the blocks
    # after them are still on their way to it (hi: line 2); the one after three turns (1080)
    # reaches it, and the ones after it lie on the line (between the arc's end and the line's)
    assert hi[361] == 2 and hi[721] == 2 and hi[1079] == 2
    assert lo[1081] == 2 and hi[1081] == 3 and lo[-1] == 2 and hi[-1] == 3


REPRO = """$$ a tiny arc into P (1500, -30), a full circle from P, a tiny arc out of P, a line away
UNITS/MM
FROM/1502.092694,-29.926922,25.
RAPID/
GOTO/1502.092694,-29.926922,3.
FEDRAT/300.,MMPM
GOTO/1502.092694,-29.926922,0
FEDRAT/900.,MMPM
CIRCLE/1500.,0,0,0,0,-1.
GOTO/1500.,-30.,0
CIRCLE/1500.,0,0,0,0,-1.
GOTO/1500.,-30.,0
CIRCLE/1500.,0,0,0,0,-1.
GOTO/1497.907306,-29.926922,0
GOTO/1490.,-40.,0
RAPID/
GOTO/1490.,-40.,25.
FINI
"""


def test_the_camworks_shape_converts_and_verifies(tmp_path: Path) -> None:
    """CAMWorks' CIRCLE runs counter-clockwise about (0, 0, -1): from -86 deg (30 cos, 30 sin) to
    -90, round, on to -94; the path stays on the circle, so verify's deviation is convert's."""
    src, out = tmp_path / "ring.apt", tmp_path / "ring.nc"
    src.write_text(REPRO)
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output and "progress forward" in res.output, res.output
    assert "over tolerance (0.01 mm / 0.01 deg): 0 position, 0 orientation" in res.output
