"""The rules that keep written numbers well-conditioned (the same bytes on every machine), each
checked against values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from redundpost.dialects.base import TICKS_PER_S, block_times, new_ticks
from redundpost.feedlimit import CAP_STEPS, snap_down
from redundpost.quality.report import _rounded


def test_block_times_are_whole_microseconds_of_the_rounded_end_times() -> None:
    # end times 1.0000004 s, 1.0040004999 s, 1.004069 s after a block ending at 0.9960003 s:
    # rounded to 996000, 1000000, 1004000, 1004069 us, so 4000, 4000 and 69 us
    dts = block_times(np.array([1.0000004, 1.0040004999, 1.004069]), 0.9960003)
    assert dts.tolist() == [0.004, 0.004, 0.000069]
    # the program's first block (the rapid to the start) lasts 0
    assert block_times(np.array([0.25, 0.254]), None).tolist() == [0.0, 0.004]


def test_block_times_do_not_see_noise_in_the_last_bits() -> None:
    t = np.cumsum(np.full(1000, 0.004))  # 4 ms steps, each sum carrying its own rounding
    noisy = t * (1 + 1e-15)
    assert np.array_equal(block_times(t, 0.0), block_times(noisy, 0.0))
    assert np.all(block_times(t, 0.0) == 0.004)


def test_caps_are_rounded_down_onto_a_grid_of_1_512_of_their_power_of_two() -> None:
    # 2.425 m/s = 0.60625 * 2**2; 0.60625 * 512 = 310.4 -> 310: 310 / 512 * 4 = 2.421875
    assert snap_down(2.425) == 2.421875
    assert snap_down(0.75) == 0.75  # on the grid already: 384 / 512
    rng = np.random.default_rng(3)
    for x in rng.uniform(1e-4, 1e4, 200):
        y = snap_down(float(x))
        assert x * (1 - 2.0 / CAP_STEPS) <= y <= x
        assert snap_down(float(x) * (1 + 1e-13)) == y  # noise in the last digits: the same cap


@pytest.mark.parametrize("value, written", [
    (1145.39412349, 1145.394123),  # from 1 up: six decimals
    (41.415327796, 41.415328),
    (0.000566527350, 0.000566527),  # below 1: six significant digits
    (8.657945757e-09, 8.65795e-09),
    (4.9e-13, 0.0),  # below the floor: rounding noise, written as 0
    (-1.17e-27, 0.0),
])
def test_report_floats(value: float, written: float) -> None:
    assert _rounded(value) == written


def test_a_sample_on_the_tick_written_last_is_left_out_and_no_block_has_no_time() -> None:
    """Two chunks whose boundary falls 0.08 us after the last block written (a block end and the
    next chunk's first sample: neither chunk's short-block merge sees the pair): on the written
    microsecond grid that block would take 0 us and its feed 60 / 0. By hand: t_prev = 6479.4800004 s
    is tick 6479480000; 6479.48000048 s rounds to the same tick (left out); 6479.4800006 s is the
    next tick (kept, a block of 1 us) and 6479.484 s is 4000 ticks on."""
    t_prev = 6479.4800004
    t = np.array([6479.48000048, 6479.4800006, 6479.484])
    keep = new_ticks(t, t_prev)
    assert keep.tolist() == [False, True, True]
    assert np.array_equal(block_times(t[keep], t_prev) * TICKS_PER_S, [1.0, 3999.0])
    assert new_ticks(t, None).all()  # the program's first block: nothing written before it
