"""verify's timing checks for an optimal-law program: the tool's speed per block, the least time,
the written rounding's bound at the tool tip, the header line (redundpost/quality/verify.py,
redundpost/quality/motion.py). Expectations by hand and by FK of perturbed joints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from redundpost.dialects.base import DECIMALS, is_optimal_law, time_law_field
from redundpost.machine import load_machine
from redundpost.machine.chain import compiled_fk
from redundpost.pipeline import read_program
from redundpost.quality.motion import ToolSpeedCheck
from redundpost.quality.verify import programmed_speeds, tcp_rounding_m


def _blocks(steps_mm: list[float]) -> np.ndarray:
    """Tool positions (m) along X: a start at 0, then one block per step."""
    return np.column_stack([np.concatenate([[0.0], np.cumsum(steps_mm)]) * 1e-3, np.zeros(len(steps_mm) + 1),
                            np.zeros(len(steps_mm) + 1)])


def test_a_block_at_the_feed_passes_and_one_beyond_the_rounding_allowance_fails() -> None:
    """F6000 = 0.1 m/s over 4 ms blocks: 0.4 mm a block. The allowance is 2 eps of chord (eps = 1 um
    here) with no F rounding: 0.402 mm passes, 0.403 mm fails, at its file line."""
    check = ToolSpeedCheck({5: 0.1}, 1e-6)
    p = _blocks([0.4, 0.4, 0.402, 0.4])
    n = len(p)
    check.feed(p, np.full(n, 0.004), np.zeros(n), np.arange(10, 10 + n), np.full(n, 5), np.full(n, 5))
    assert check.finding.ok and check.max_ratio == pytest.approx(1.005)
    p = _blocks([0.4, 0.403, 0.4])
    n = len(p)
    check = ToolSpeedCheck({5: 0.1}, 1e-6)
    check.feed(p, np.full(n, 0.004), np.zeros(n), np.arange(20, 20 + n), np.full(n, 5), np.full(n, 5))
    assert check.finding.count == 1 and check.finding.first_line == 22
    assert "F6000 on source line 5" in check.finding.first_text


def test_a_block_between_two_lines_takes_the_larger_feed_and_a_joint_move_bounds_nothing() -> None:
    """Lines 5 (F6000) and 6 (F3000): a 0.4 mm block from an end of line 5 into line 6 is at line 5's
    feed (passes); deep in line 6 it is twice line 6's (fails); within a joint move's range, none."""
    bound = {5: 0.1, 6: 0.05, 7: float("inf")}
    p = _blocks([0.4, 0.4])
    check = ToolSpeedCheck(bound, 0.0)
    # block 1 moves from line 5's end (lo 5) into line 6; block 2 from there (lo 6) along line 6
    check.feed(p, np.full(3, 0.004), np.zeros(3), np.arange(3), np.array([5, 6, 6]), np.array([5, 6, 6]))
    assert check.finding.count == 1 and check.finding.first_line == 2
    check = ToolSpeedCheck(bound, 0.0)
    check.feed(_blocks([5.0]), np.full(2, 0.004), np.zeros(2), np.arange(2), np.array([6, 6]), np.array([7, 7]))
    assert check.finding.ok


def test_the_least_time_is_the_path_over_its_feeds_plus_the_dwells(tmp_path: Path) -> None:
    """100 mm at F6000 (1 s), a 0.5 s dwell, 100 mm at F3000 (2 s), 50 mm G0 at the machine's
    rapid speed: 3.5 s + 50 / rapid."""
    m = load_machine()
    src = tmp_path / "p.nc"
    src.write_text("G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\nG1 X100 F6000\nG4 P0.5\nG1 Y100 F3000\nG0 Z100\nM30\n")
    bound, least = programmed_speeds(read_program(src, None, m, None, runs=True), m)
    assert least == pytest.approx(3.5 + 0.05 / m.defaults.path.rapid_speed)
    assert bound[3] == pytest.approx(0.1) and bound[5] == pytest.approx(0.05) and bound[4] == 0.0
    assert bound[6] == pytest.approx(m.defaults.path.rapid_speed)


@pytest.mark.parametrize("name", ["kr500-rail", "kr10-rail"])
def test_the_rounding_bound_holds_for_perturbed_joints(name: str) -> None:
    """Every output value moved by half its last written digit (all sign combinations drawn at
    random, at random postures within the ranges): FK moves the tool tip by no more than the bound."""
    m = load_machine(name)
    eps = tcp_rounding_m(m)
    rng = np.random.default_rng(1)
    base = m.to_output(np.zeros((1, len(m.axes))))[0]
    vals = base[None] + rng.uniform(-60.0, 60.0, (200, len(base))) * np.array(
        [10.0 if a.kind == "prismatic" else 1.0 for a in m.axes])
    h = np.array([0.5 * 10.0 ** -DECIMALS[a.kind] for a in m.axes])
    signs = rng.choice([-1.0, 1.0], (200, len(base)))
    fk = compiled_fk(m)
    P0, _ = fk.fk_batch(m.from_output(vals))
    P1, _ = fk.fk_batch(m.from_output(vals + signs * h[None]))
    moved = np.linalg.norm(P1 - P0, axis=1).max()
    assert 0.0 < moved <= eps
    assert eps < 5.0 * moved  # and not a loose bound


def test_the_header_line() -> None:
    assert time_law_field(False, 20.0, "optimal") == "optimal, format 1"
    assert is_optimal_law("optimal, format 1") and not is_optimal_law("s-curve, path jerk 20000 mm/s^3")
    assert not is_optimal_law(None)
    with pytest.raises(ValueError, match="format 2"):
        is_optimal_law("optimal, format 2")


def test_the_speed_table_takes_each_lines_largest_speed_in_any_order() -> None:
    """Lines met out of order and more than once (a subprogram called twice, a cycle's moves):
    per line the largest speed, by hand; a line never met is not in the table."""
    from redundpost.quality.motion import SpeedTable

    table = SpeedTable.collected(np.array([7, 3, 3, 9, 3, 7]), np.array([0.05, 0.1, 0.2, 0.0, 0.15, float("inf")]))
    assert table.lines.tolist() == [3, 7, 9] and table.speeds.tolist() == [0.2, float("inf"), 0.0]
    assert table[3] == 0.2
    with pytest.raises(KeyError):
        table[4]
