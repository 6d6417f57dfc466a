"""Warnings about slow feeds: a program's feed moves checked against the machine's ``[limits]``.

A slow-feed typo (``F0.1`` for ``F1000``: 10 mm take 100 min; ``G93 F0.001``: one block of 16.7 h)
passes every hard limit up to the 24 h duration cap (:mod:`redundpost.path.budget`) and then runs,
or ties up the converter, for hours. Two warnings catch it as the program is read, before the
work (one line each, ``FILE:LINE:COL: what``, the column of the block's motion word):

- a feed move (G1, G2/G3; G94 or G93) whose programmed time, its length over its feed (G94, the
  time law's acceleration left out: a lower bound) or its block time (G93), is longer than
  ``block_warn_s`` (machine TOML ``[limits]``, default 300 s; 0: never), once per feed value (a
  modal F typo warns at its first long block, not at every one);
- a G94 feed below ``feed_warn`` (``[limits] feed_warn_mm_min``, default 1 mm/min; 0: never),
  far below the feeds robots mill and trim with (100-20000 mm/min), once per feed value.

Rapids, dwells, joint moves and rotation-only blocks (timed by the machine's speeds, not by F)
are not checked. The stream passes through unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from redundpost.path.geometry import segment_length
from redundpost.program import Event, Moves, Segment


def slow_feed_warnings(items: Iterable[Segment | Event | Moves], file: str, block_warn_s: float, feed_warn: float,
                       warn: Callable[[str], None]) -> Iterator[Segment | Event | Moves]:
    """``items`` unchanged, with the warnings of the module docstring given to ``warn``
    (``block_warn_s`` s, ``feed_warn`` m/s; 0 switches either off)."""
    warned_long: set[float] = set()  # feed values (m/s; G93: -block time) whose long block warned
    warned_slow: set[float] = set()

    def check(line: int, column: int, length: float, feed: float, duration: float) -> None:
        if math.isfinite(feed) and feed > 0:  # G94
            if 0 < feed < feed_warn and feed not in warned_slow:
                warned_slow.add(feed)
                warn(f"{file}:{line}:{column}: feed {feed * 60000.0:g} mm/min is far below the feeds robots mill "
                     f"and trim with ([limits] feed_warn_mm_min = {feed_warn * 60000.0:g}): a typo?")
            t, key, what = length / feed, feed, f"{length * 1000.0:.4g} mm at F{feed * 60000.0:g} mm/min"
        elif math.isfinite(duration):  # G93: the block time itself
            t, key, what = duration, -duration, f"G93 F{60.0 / duration:g}" if duration > 0 else "G93"
        else:
            return
        if block_warn_s > 0 and t > block_warn_s and key not in warned_long:
            warned_long.add(key)
            warn(f"{file}:{line}:{column}: this move is programmed to take {_span(t)} ({what}), longer than "
                 f"[limits] block_warn_s = {block_warn_s:g} s: a feed typo?")

    for item in items:
        if isinstance(item, Moves):
            feed_moves = ~item.rapid
            if feed_moves.any():
                length = np.linalg.norm(item.end[:, :3] - item.start[:, :3], axis=1)
                suspect = item.feed < feed_warn  # NaN (G93, rapids) compares False
                if block_warn_s > 0:
                    suspect |= (length > block_warn_s * item.feed) | (item.duration > block_warn_s)
                slow = feed_moves & (length > 0) & suspect
                for i in np.flatnonzero(slow).tolist():  # the rare rows: one Python visit each
                    check(int(item.line[i]), int(item.column[i]), float(length[i]), float(item.feed[i]),
                          float(item.duration[i]))
        elif isinstance(item, Segment) and item.kind in ("line", "arc"):
            length = segment_length(item)
            if length > 0:
                check(item.line, item.column, length, math.nan if item.feed is None else item.feed,
                      math.nan if item.duration is None else item.duration)
        yield item


def _span(t: float) -> str:
    """A duration for a message: s, min or h."""
    return f"{t:.0f} s" if t < 120 else f"{t / 60:.1f} min" if t < 7200 else f"{t / 3600:.1f} h"
