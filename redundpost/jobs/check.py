"""``redundpost check``: parse and interpret a program without converting it, and summarise it.

Lengths in the summary are in mm (the unit users read G-code in); the front end itself is SI.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from redundpost.inputs import InputSettings, resolve_dialect, tool_vector
from redundpost.inputs.rs274.toolvector import read_lines_of as read_vectors
from redundpost.inputs.rs274.toolvector import uses_tool_vector
from redundpost.inputs.apt.reader import read_lines_of as read_apt
from redundpost.inputs.clsf.reader import read_lines_of as read_clsf
from redundpost.inputs.kukacnc.reader import read_lines_of as read_kukacnc
from redundpost.path.slowfeed import slow_feed_warnings
from redundpost.path.geometry import arc_extremes, segment_length
from redundpost.inputs.rs274.parser import read_lines
from redundpost.inputs.rs274.reader import BlockCount
from redundpost.inputs.rs274.reader import read_file as read_rs274
from redundpost.path.budget import Budget
from redundpost.path.sampler import JointTiming, Plan, plan_program
from redundpost.path.timelaw import TimeLaw
from redundpost.program import Event, JointSpace, Moves, Pose, Segment, pose_known

_MOTION = ("rapid", "line", "arc")


@dataclass(frozen=True, slots=True)
class CheckSummary:
    """What ``check`` reports for one valid program.

    - ``blocks``: non-blank lines read as blocks (``%`` lines excluded, reading stops at M2/M30).
    - ``segments``: motion segments (rapid, line, arc; not the start pose, not dwells).
    - ``path_length_mm``: TCP path length in mm over all motion segments, rapids included, arcs
      by their true (helical) length.
    - ``extents_mm``: ``((xmin, xmax), (ymin, ymax), (zmin, zmax))`` in mm of the whole path
      (arc bulges included), or None if the program never positions the tool.
    """

    file: str
    blocks: int
    segments: int
    path_length_mm: float
    extents_mm: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None
    plan: Plan | None = None  # the time law's duration (None: not planned, no time law given)
    ipo_s: float = 0.0
    unknown_starts: int = 0  # motion segments left out of the path length: they start where a joint
    # move after Cartesian motion ended, a pose only the solver knows

    def line(self) -> str:
        """The one-line summary the CLI prints."""
        text = (f"{self.file}: ok, {self.blocks} blocks, {self.segments} motion segment{'' if self.segments == 1 else 's'}, "
                f"path {self.path_length_mm:.3f} mm")
        if self.unknown_starts:
            text += (f" (without {self.unknown_starts} segment{'' if self.unknown_starts == 1 else 's'} from the "
                     f"pose a joint move after Cartesian motion reaches)")
        if self.plan is not None:
            p = self.plan
            upto = (f" up to line {p.unplanned_line} (a joint move after Cartesian motion, from the posture "
                    f"the solver reaches there: convert plans the rest)") if p.unplanned_line else ""
            text += (f", programmed time {_duration(p.duration_s)}{upto} (at the programmed feeds, before convert "
                     f"holds any back for the axes; {p.samples:,} IPO samples at {self.ipo_s:g} s; "
                     f"longest block line {p.longest_line}, {_duration(p.longest_s)})")
        if self.extents_mm is None:
            return text + ", no motion"
        spans = " ".join(f"{axis} [{lo:.3f}, {hi:.3f}]" for axis, (lo, hi) in zip("XYZ", self.extents_mm))
        return f"{text}, extents mm {spans}"


def _duration(seconds: float) -> str:
    """``97.36 s``, or with hours for long ones: ``3.6e+06 s (1000 h)``."""
    text = f"{seconds:.6g} s"
    return text if seconds < 3600 else f"{text} ({seconds / 3600:.4g} h)"


class _Extents:
    """Running min/max of x y z in m."""

    def __init__(self) -> None:
        self.lo = [math.inf] * 3
        self.hi = [-math.inf] * 3

    def add(self, point: Pose | tuple[float, float, float]) -> None:
        for i in range(3):
            value = point[i]
            if value < self.lo[i]:
                self.lo[i] = value
            if value > self.hi[i]:
                self.hi[i] = value

    def result(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None:
        if self.lo[0] > self.hi[0]:
            return None
        lo, hi = self.lo, self.hi
        return ((lo[0] * 1e3, hi[0] * 1e3), (lo[1] * 1e3, hi[1] * 1e3), (lo[2] * 1e3, hi[2] * 1e3))


def check_file(path: str | Path, initial: Pose | None = None,
               warn: Callable[[str], None] | None = None, dialect: str = "auto",
               joints: JointSpace | None = None, law: TimeLaw | None = None,
               joint_timing: JointTiming | None = None, ijk_tool_vector: bool = False,
               slow_feed: tuple[float, float] | None = None, block_delete: bool = False) -> CheckSummary:
    """Parse and interpret ``path``; raise the first RedundpostError, else summarise it.

    ``initial`` fills the first positioning block (``--start-from-home``), ``joints`` reads joint
    moves (see :class:`redundpost.inputs.InputSettings`); ``ijk_tool_vector``: I J K of G0/G1 blocks
    are the tool vector (RS274). ``blocks`` counts the non-blank lines
    read (KUKA.CNC directives and ``%`` lines included). With a time ``law`` (and the machine's
    ``joint_timing`` for joint moves) also the planned duration, in the same pass, not sampled.
    ``slow_feed``: the machine's ``[limits]`` (block_warn_s s, feed_warn m/s) for the slow-feed
    warnings (:mod:`redundpost.path.slowfeed`) given to ``warn``. ``block_delete``: the block
    delete switch (on: ``/`` blocks are skipped).

    A program that never positions the tool is refused as ``convert`` refuses it (nothing to
    convert), so both agree on what is a valid program."""
    name = str(path)
    counter = _Counter()
    state = dict(segments=0, length=0.0, positioned=False, unknown=0)
    extents = _Extents()
    resolved = resolve_dialect(path, dialect)
    if ijk_tool_vector and resolved != "rs274":
        tool_vector(path, resolved, ijk_tool_vector)  # refuses the option for the other dialects
    if resolved == "rs274" and (ijk_tool_vector or uses_tool_vector(path)):
        items = read_vectors(counter.count_lines(read_lines(path)), initial, name, warn, ijk_tool_vector,
                             block_delete)
    elif resolved == "rs274":  # convert's reader: plain blocks through the compiled scanner
        count = BlockCount()
        counter.of = count
        items = read_rs274(path, initial, warn, runs=True, block_delete=block_delete, count=count)
    elif resolved == "apt":
        items = read_apt(counter.count_lines(read_lines(path)), InputSettings(initial, joints), name, warn)
    elif resolved == "clsf":
        items = read_clsf(counter.count_lines(read_lines(path)), InputSettings(initial, joints), name, warn)
    else:
        items = read_kukacnc(counter.count_lines(read_lines(path)),
                             InputSettings(initial, joints, block_delete=block_delete), name, warn)
    if warn is not None and slow_feed is not None:
        items = slow_feed_warnings(items, name, *slow_feed, warn)

    def observed() -> Iterator[Segment | Event | Moves]:
        for item in items:
            if isinstance(item, Moves):
                state["positioned"] = True
                known = np.isfinite(item.start[:, :3]).all(axis=1)
                state["segments"] += len(item)
                state["unknown"] += int(len(item) - known.sum())
                state["length"] += float(np.linalg.norm(item.end[known, :3] - item.start[known, :3], axis=1).sum())
                extents.add(item.end[:, :3].min(axis=0).tolist())
                extents.add(item.end[:, :3].max(axis=0).tolist())
            elif isinstance(item, Segment):
                state["positioned"] = True
                extents.add(item.end)
                if item.kind in _MOTION:
                    state["segments"] += 1
                    if pose_known(item.start):
                        state["length"] += segment_length(item)
                    else:  # starts where a joint move from the solved posture ended: unknown here
                        state["unknown"] += 1
                    if item.kind == "arc":
                        for point in arc_extremes(item):
                            extents.add(point)
            yield item

    plan = None
    if law is None:
        for _ in observed():
            pass
    else:
        plan = plan_program(observed(), law, joint_timing, Budget(None, None, name))
    return CheckSummary(name, counter.total(), int(state["segments"]), float(state["length"]) * 1e3,
                        extents.result(), plan, 0.0 if law is None else law.ipo_s, int(state["unknown"]))


class _Counter:
    """Counts the blocks flowing from the parser to the interpreter."""

    def __init__(self) -> None:
        self.blocks = 0
        self.of: BlockCount | None = None  # a reader that counts its own blocks

    def total(self) -> int:
        return self.blocks + (self.of.blocks if self.of is not None else 0)

    def count_lines(self, lines: Iterator[str]) -> Iterator[str]:
        """Pass ``lines`` through, counting the non-blank ones."""
        for line in lines:
            if line.strip():
                self.blocks += 1
            yield line
