"""The status table in memory flat in program length: rows are written as the stream moves past
their lines, not held, and the streamed CSV is the one the whole table gives.

Allocation figures from tracemalloc (deterministic, not timed): the table fed the same samples per
line for a program four times longer must not peak higher by more than a fixed allowance."""

from __future__ import annotations

import io
import math
import os
import tracemalloc
from types import SimpleNamespace

import numpy as np

from redundpost.machine.model import load_machine
from redundpost.quality.status import PlanLines, StatusTable, line_durations, write_csv

from test_status import posture

PER_LINE = 3  # samples per line
CHUNK = 64  # lines per fed chunk


def _samples(m, lines: int):
    """Chunks of a slow A1 sweep with a dwell-like still line every 50 lines: (Q, t, line)."""
    for start in range(0, lines, CHUNK):
        line_no = np.repeat(np.arange(start, min(start + CHUNK, lines)) + 10, PER_LINE)
        k = np.arange(len(line_no)) + start * PER_LINE
        # a still line (every 50th) holds A1 where the line before it ended: no motion time, its
        # row is joined to the next one
        a1 = np.where(line_no % 50 == 0, (line_no - 10) * PER_LINE - 1, k) * 1e-3
        Q = np.stack([posture(m, a1=math.degrees(v) * 0.01) for v in a1])
        yield Q, k * 0.004 + 0.004, line_no


def _plan(lines: int):
    """A programmed plan as SampleChunks: each line's pose moves, 0.004 s a sample."""
    for start in range(0, lines, CHUNK):
        line_no = np.repeat(np.arange(start, min(start + CHUNK, lines)) + 10, PER_LINE)
        k = np.arange(len(line_no)) + start * PER_LINE
        p = np.stack([k * 1e-4, np.zeros(len(k)), np.zeros(len(k))], axis=1)
        yield SimpleNamespace(t=k * 0.004 + 0.004, line=line_no, p=p, R=np.repeat(np.eye(3)[None], len(k), axis=0))


def _feed(table: StatusTable, m, lines: int) -> None:
    table.plan_alongside(_plan(lines), capped=(12,))
    for Q, t, line_no in _samples(m, lines):
        table.feed(Q, t, line_no)


def test_streamed_rows_are_the_whole_tables_rows() -> None:
    """The CSV written as the rows finish is byte for byte the table of the rows held to the end
    with the whole plan given at once (the way the table was made before it streamed)."""
    m = load_machine("kr500-rail")
    streamed = io.StringIO()
    table = StatusTable(m, out=streamed)
    _feed(table, m, 400)
    assert table.finish() == []
    held = StatusTable(m)
    held.plan(line_durations(_plan(400)), capped=(12,))
    for Q, t, line_no in _samples(m, 400):
        held.feed(Q, t, line_no)
    rows = held.finish()
    whole = io.StringIO()
    write_csv(whole, m, rows)
    assert streamed.getvalue() == whole.getvalue()
    assert len(rows) == 400 - 8  # lines 10..409, the still lines 50, 100, .., 400 joined to the next
    assert {r.line for r in rows}.isdisjoint(range(50, 401, 50))
    assert table.summary() == held.summary()


def test_the_table_holds_no_rows_for_lines_passed() -> None:
    """After many lines the table holds the open row and the last row with motion, and the plan
    none of the lines before the last one written: nothing per line passed."""
    m = load_machine("kr500-rail")
    with open(os.devnull, "w", encoding="utf-8") as sink:
        table = StatusTable(m, out=sink)
        _feed(table, m, 1000)
        held = [v for v in vars(table).values() if isinstance(v, (dict, list, set)) and len(v) > 8]
        assert not held, [type(v) for v in held]
        assert isinstance(table.plan_s, PlanLines) and len(table.plan_s.sums) <= 2 * CHUNK
        table.finish()
        assert table.summary().rows > 900


def test_status_table_peak_memory_flat_in_program_length() -> None:
    """tracemalloc peak of feeding 1000 and 4000 lines: the longer program peaks at most 64 KiB
    higher (a held row costs several hundred bytes: 3000 more lines would be about 1 MB)."""
    m = load_machine("kr500-rail")

    def peak(lines: int) -> int:
        with open(os.devnull, "w", encoding="utf-8") as sink:
            table = StatusTable(m, out=sink)
            tracemalloc.start()
            try:
                _feed(table, m, lines)
                table.finish()
                return tracemalloc.get_traced_memory()[1]
            finally:
                tracemalloc.stop()

    short, long = peak(1000), peak(4000)
    assert long - short < 64 * 1024, (short, long)
