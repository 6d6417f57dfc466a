"""The feed plan where the joint path moves an axis many times faster than the tool (the free-spin
ring under --rail auto: the rail ten times the tool's path, per unit of path length, so it is
driven by the feed like every other motion). Two causes made ring-chamfer fail convert's
verdict (E1 at 947 % of its acceleration, "no slower feed relieves"), each checked here by hand:

- a capped line was given up when its worst utilisation did not fall, even when the kind now over
  was another one (a junction cap relieved the junction and left the tool slowing down inside the
  line) or had risen (a neighbour's caps put it there);
- the look-ahead slows the tool down into a capped line inside its neighbours at their full path
  acceleration, which the rail's dq/ds multiplies: a line a run went over.

Limits by hand from kr500-rail.toml (E1 2000 mm/s^2, A1..A6 300 deg/s^2).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.feedlimit import _Line, _Records, shared_with_neighbours, unrelieved
from redundpost.machine.model import load_machine
from oracles.written import written_motion

REPO = Path(__file__).resolve().parents[3]


def test_a_line_is_given_up_only_when_the_kind_capped_stayed_where_it_was():
    # capped for its junction (2.16 over, inside 0.2): the junction now 1.36 and the inside 3.1
    # (the tool slowing down inside it): the inside was not over when capped, so it is capped
    rec = _Line(speed=0.2, acc=9.6, junction=1.36)
    assert not unrelieved(rec, inner_before=0.2, junction_before=2.16)
    # the inside capped at 1.14 and now 1.50 (a neighbour given its feed back): capped again
    assert not unrelieved(_Line(speed=0.2, acc=1.5 ** 2), inner_before=1.14, junction_before=0.0)
    # the inside capped at 1.89 and still 1.83: not relieved, given up
    assert unrelieved(_Line(speed=0.1, acc=1.83 ** 2), inner_before=1.89, junction_before=2.91)
    # the junction capped at 5.23 and still 4.96: not relieved (the plan then makes it a stop)
    assert unrelieved(_Line(speed=0.2, acc=2.39 ** 2, junction=4.96), inner_before=0.29, junction_before=5.23)
    # relieved by more than 10 %
    assert not unrelieved(_Line(speed=0.1, acc=1.0), inner_before=1.2, junction_before=0.0)


class _Recs(dict):
    """Records in program order with their neighbours, as feedlimit._Records gives them."""

    def neighbours(self, line: int) -> list[int]:
        keys = list(self)
        i = keys.index(line)
        return [keys[j] for j in (i - 1, i + 1) if 0 <= j < len(keys)]


def test_the_records_name_each_lines_neighbours():
    recs = _Records()
    recs.append(np.array([3, 7, 9]), np.zeros((3, 6)), np.zeros((3, 3), np.int8), np.zeros(3, bool))
    assert recs.neighbours(7) == [3, 9] and recs.neighbours(3) == [7] and recs.neighbours(9) == [7]
    assert recs.neighbours(5) == []


def test_a_capped_lines_acceleration_cap_is_shared_with_its_neighbours():
    recs = _Recs({k: _Line() for k in (4, 5, 6, 7, 8)})
    recs[7] = _Line(rotation=True)
    over = {6: _Line(speed=0.3, acc=9.0, acc_axis=0)}  # over inside, by its acceleration
    caps = {6: (0.012, 0.2, math.inf), 5: (0.02, 0.5, 0.01)}
    why: dict = {}
    out = shared_with_neighbours(caps, over, recs, set(), why)
    assert out[6] == caps[6]  # its own caps as they were
    assert out[5] == (0.02, 0.2, 0.01)  # the lower acceleration cap, its speed and junction caps kept
    assert 7 not in out and 4 not in out and 8 not in out  # rotation-only (rad/s^2): not shared; not a neighbour
    assert why == {5: ("acceleration", 0)}
    # a neighbour left out (a joint move's, or given up) is not capped; a line over by its speed only shares nothing
    assert 5 not in shared_with_neighbours({6: caps[6]}, over, recs, {5}, {})
    assert shared_with_neighbours({6: caps[6]}, {6: _Line(speed=2.0, acc=1.2)}, recs, set(), {}) == {6: caps[6]}


def test_the_free_spin_ring_under_auto_converts_within_every_acceleration(tmp_path: Path):
    """ring-chamfer.nc with --rail auto: convert's verdict passes (no line listed as one no
    slower feed relieves), and the written program differentiated block by block keeps every axis
    within its speed and acceleration (allowing the written rounding); verify passes it."""
    m = load_machine("kr500-rail")
    src, out, rep = REPO / "samples" / "ring-chamfer.nc", tmp_path / "ring.nc", tmp_path / "ring.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--rail", "auto", "--report", str(rep)])
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["feed_limited"]["not_feed_driven"] == []
    names = [a.name for a in m.axes]
    h = np.array([0.5e-4 if a.kind == "prismatic" else 0.5e-5 for a in m.axes])
    vmax = np.array([a.max_speed * a.scale for a in m.axes])
    amax = np.array([a.max_acc * a.scale for a in m.axes])
    V, dt = written_motion(out, names)
    s = np.diff(V, axis=0) / dt[:, None]
    assert np.all(np.abs(s) <= vmax * (1 + 1e-6) + 2 * h / dt[:, None])
    mid = 0.5 * (dt[1:] + dt[:-1])
    a = np.diff(s, axis=0) / mid[:, None]
    allow = amax * (1 + 1e-6) + (2 * h / dt[1:, None] + 2 * h / dt[:-1, None]) / mid[:, None]
    assert np.all(np.abs(a) <= allow), np.max(np.abs(a) / allow, axis=0)
    assert np.ptp(V[:, names.index("E1")]) > 1000.0  # the rail did move (auto: about a metre)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0, res.output
