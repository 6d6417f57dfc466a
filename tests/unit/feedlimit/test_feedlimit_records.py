"""feedlimit._Records with blocks in its temporary file: the same records, order, lookups and
over() as held in memory."""

from __future__ import annotations

from dataclasses import astuple, replace
from pathlib import Path

import numpy as np
import pytest

from redundpost import feedlimit
from redundpost.machine.model import load_machine
from redundpost.pipeline import read_program, sample, solve
from redundpost.solver.settings import ClikSettings

SAMPLES = Path(__file__).resolve().parents[3] / "samples"


@pytest.mark.parametrize("name", ["kukacnc-cell.nc", "orient.nc", "wing-edge.nc"])
@pytest.mark.parametrize("as_dict", [False, True])
def test_records_spilled_to_the_file_are_the_records_held(monkeypatch, name: str, as_dict: bool) -> None:
    m = load_machine()
    s = replace(ClikSettings.from_machine(m), stop_on_speed=False, allow_limits=True)
    sols = [step.solution for step in solve(sample(read_program(SAMPLES / name, None, m, runs=True), m,
                                                   chunk_size=500), m, s) if step.solution is not None]

    def run(block_rows: int) -> feedlimit.AxisUtilisation:
        monkeypatch.setattr(feedlimit._Records, "BLOCK_ROWS", block_rows)
        util = feedlimit.AxisUtilisation(m)
        if as_dict:
            util.lines.index = {}
        for sol in sols:
            util.add(sol)
        return util

    held, spilled = run(1 << 20), run(3)
    assert held.lines.spilled == 0 and spilled.lines.spilled >= len(spilled.lines) - 3 > 0
    assert list(spilled.lines) == list(held.lines)
    assert {k: astuple(v) for k, v in spilled.lines.items()} == {k: astuple(v) for k, v in held.lines.items()}
    assert spilled.over() == held.over()
    keys = list(held.lines)
    for line in keys[::7] + [keys[0] - 1, keys[-1] + 1, -5]:
        assert (line in spilled.lines) == (line in held.lines)
        assert spilled.lines.row(line) == held.lines.row(line)
    assert spilled.lines.last() == held.lines.last()
    np.testing.assert_array_equal(np.concatenate([b["key"] for _, b in spilled.lines.blocks()]), keys)


def test_records_held_in_memory_stay_bounded_by_the_block(monkeypatch) -> None:
    """Rows appended chunk by chunk: the rows held in memory (and the room for them) never exceed
    a block and a chunk however many rows there are, the rest being in the file; and every row is
    still there."""
    block, chunk = 64, 10
    monkeypatch.setattr(feedlimit._Records, "BLOCK_ROWS", block)
    recs = feedlimit._Records()
    for first in range(0, 5000, chunk):
        lines = np.arange(first, first + chunk, dtype=np.int64)
        f = np.column_stack([lines * 0.5] * 6).astype(float)
        recs.append(lines, f, np.zeros((chunk, 3), np.int64), np.zeros(chunk, bool))
        assert recs.n - recs.spilled < block
        assert len(recs._tail) <= max(1024, 2 * (block + chunk))  # grown from what is held, not from recs.n
    assert recs.n == 5000 and recs.spilled == 5000 - 5000 % block
    assert list(recs) == list(range(5000))
    assert recs[4321].speed == 4321 * 0.5 and recs[17].vj == 17 * 0.5
