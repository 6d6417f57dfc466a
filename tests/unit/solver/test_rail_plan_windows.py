"""``--rail plan`` on a long stretch, planned in windows (redundpost.solver.railplan, "Windows"):
the windows made small here so the bundled wing edge (about 100 s of motion, 2056 corridor
samples) is cut several times. Expectations: the corridor and the rail's limits (the plan's own
contract), the corridor's least-travel rail as the whole stretch at once gives it (its
clip-into-each-interval recursion runs on through a cut), independence from what lies beyond a
window's look-ahead, and the knots read back from the file being the ones written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from redundpost.machine.model import load_machine
from redundpost.pipeline import InputOptions, read_program, sample
from redundpost.solver import railplan
from redundpost.solver.railplan import RailPlan, plan_rail

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def wing():
    m = load_machine()
    chunks = list(sample(read_program(ROOT / "samples" / "wing-edge.nc", None, m, InputOptions(), runs=True), m))
    return m, chunks


def _small_windows(monkeypatch, held_rows: int = 1 << 20) -> list[int]:
    """Windows of 600 corridor samples with 150 more read ahead; the cuts made, in a list."""
    monkeypatch.setattr(railplan, "WINDOW", 600)
    monkeypatch.setattr(railplan, "LOOKAHEAD", 150)
    monkeypatch.setattr(railplan, "HELD_ROWS", held_rows)
    cuts: list[int] = []
    real = railplan._cut

    def cut(*args):
        k = real(*args)
        cuts.append(k)
        return k
    monkeypatch.setattr(railplan, "_cut", cut)
    return cuts


def test_a_stretch_planned_in_windows_keeps_its_corridor_its_limits_and_the_corridors_bound(monkeypatch, wing) -> None:
    m, chunks = wing
    whole = plan_rail(iter(chunks), m, 0.5, m.ipo_s)
    cuts = _small_windows(monkeypatch)
    plan = plan_rail(iter(chunks), m, 0.5, m.ipo_s)
    assert len([k for k in cuts if k is not None]) >= 2  # cut twice at least
    tc, lo, hi = plan.corridor()
    np.testing.assert_array_equal(tc, whole.corridor()[0])  # the same corridor samples
    r = plan.at(tc)
    assert np.all(r >= lo - 1e-9) and np.all(r <= hi + 1e-9)
    v = np.diff(plan.r) / np.diff(plan.t)
    a = np.diff(v) / (0.5 * (plan.t[2:] - plan.t[:-2]))
    rail = next(ax for ax in m.axes if ax.kind == "prismatic")
    assert np.max(np.abs(v)) <= 0.5 * rail.max_speed
    assert np.max(np.abs(a)) <= 0.5 * rail.max_acc * 1.05
    # the least-travel rail's travel: the whole stretch's (2.16 m on the wing, test_rail_plan)
    assert plan.bound_travel_m == pytest.approx(whole.bound_travel_m, rel=1e-12, abs=1e-12)
    assert whole.bound_travel_m > 1.0 and plan.bound_travel_m <= plan.travel_m + 1e-9


def test_the_rail_stands_still_at_a_cut(monkeypatch, wing) -> None:
    m, chunks = wing
    cuts = _small_windows(monkeypatch)
    plan = RailPlan(lambda _: iter(chunks), m, 0.5, m.ipo_s)
    plan._extend()  # the first window
    k = next(c for c in cuts if c is not None)
    t_cut = float(plan.corridor()[0][k])
    assert float(plan._knots.last()[0]) == t_cut and float(plan._knots.last()[2]) == 0.0
    plan.finish()
    t = t_cut + np.linspace(-0.5, 0.5, 101)
    r = plan.at(t)
    assert np.max(np.abs(r - r[50])) <= 1e-12  # at rest for half a second either side


def test_what_a_window_commits_does_not_depend_on_what_lies_beyond_its_look_ahead(monkeypatch, wing) -> None:
    m, chunks = wing
    cuts = _small_windows(monkeypatch)
    first = RailPlan(lambda _: iter(chunks), m, 0.5, m.ipo_s)
    first._extend()
    t_cut = float(first._knots.last()[0])
    tc = first.corridor()[0]
    # the stream stopped at the first chunk past the window and its look-ahead: the rest differs
    past = float(first._pending[0][0][-1]) if first._pending else float(tc[-1])
    last = next(i for i, ch in enumerate(chunks) if len(ch.t) and ch.t[-1] > past + 1.0)
    for stream in (chunks[:last + 1], chunks[:last + 3]):
        other = plan_rail(iter(stream), m, 0.5, m.ipo_s)
        t = np.linspace(0.0, t_cut, 4001)
        np.testing.assert_array_equal(other.at(t), first.at(t))
    assert len(cuts) >= 3


def test_knots_the_run_has_passed_go_to_the_file_and_read_back_the_same(monkeypatch, wing) -> None:
    m, chunks = wing
    _small_windows(monkeypatch)
    held = plan_rail(iter(chunks), m, 0.5, m.ipo_s)
    _small_windows(monkeypatch, held_rows=64)
    plan = RailPlan(lambda _: iter(chunks), m, 0.5, m.ipo_s)
    most = 0
    for ch in chunks:  # as the solver asks: each chunk's times in turn
        if len(ch.t):
            np.testing.assert_array_equal(plan.at(ch.t), held.at(ch.t))
            most = max(most, plan._knots._rows)
    assert plan._knots._filed > 0 and most < len(held.t)
    np.testing.assert_array_equal(plan.t, held.t)  # every knot, the file's and memory's
    np.testing.assert_array_equal(plan.r, held.r)
    early = np.linspace(0.0, 5.0, 50)  # before the knots held: read back from the file
    np.testing.assert_array_equal(plan.at(early), held.at(early))


def test_a_stretch_within_a_window_is_planned_at_once(monkeypatch, wing) -> None:
    m, chunks = wing

    def never(*args):
        raise AssertionError("cut inside a window")
    monkeypatch.setattr(railplan, "_cut", never)
    plan = plan_rail(iter(chunks), m, 0.5, m.ipo_s)
    assert len(plan.corridor()[0]) < railplan.WINDOW + railplan.LOOKAHEAD
    assert plan.travel_m == pytest.approx(2.26, abs=0.01)  # the wing's planned travel (docs/performance.md)


def test_a_window_is_cut_in_the_middle_of_where_the_rail_can_stand_still_and_nowhere_else() -> None:
    """Corridors 0.05 s apart: from 0 to 10 s a 0.2 m wide band that moves at 0.1 m/s (the
    least-travel rail moves with it: nowhere to stand), then 4 s of a fixed band (standing still),
    then moving again. From sample 20 on and a span of 3 s, the cut is the still run's middle
    sample (t = 12 s); asking for 4.5 s, there is none; a held sample at the middle moves the cut
    to the nearest sample neither it nor next to it."""
    t = np.arange(0.0, 20.0, 0.05)
    centre = np.where(t < 10.0, 0.1 * t, np.where(t <= 14.0, 1.0, 1.0 + 0.1 * (t - 14.0)))
    lo, hi = centre - 0.1, centre + 0.1
    held, relaxed = np.zeros(len(t), bool), np.zeros(len(t), bool)
    # from t = 1 s the running intersection empties at 3 s (the band's lower edge reaching 0.2 m),
    # so the lazy rail starts at 0.2 m and is pushed by the lower edge up to 0.9 m at t = 10 s,
    # stands there while the band is fixed and is pushed on at once after 14 s: the still run is
    # 10 .. 14 s, its middle 12 s
    k = railplan._cut(t, lo, hi, held, relaxed, 20, 3.0)
    assert k is not None and t[k] == pytest.approx(12.0, abs=1e-9)
    assert railplan._cut(t, lo, hi, held, relaxed, 20, 4.5) is None
    held[k] = True
    k2 = railplan._cut(t, lo, hi, held, relaxed, 20, 3.0)
    assert k2 is not None and abs(k2 - k) == 2
