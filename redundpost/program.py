"""Plain data handed from the G-code front end to the sampler.

The interpreter yields, in program order, a stream of :class:`Segment` (motion or dwell) and
:class:`Event` (pass-through words and comments). Everything is SI: positions in m, angles in rad,
speeds in m/s, durations in s. Poses are 6-tuples ``(x, y, z, a, b, c)``: the pose of the machine's
TCP frame in its program frame, A B C as KUKA ABC (R = Rz(A) Ry(B) Rx(C)), angles absolute as
programmed (in rad, not wrapped: 179 deg then -179 deg stay 3.124 and -3.124 rad; the sampler takes
the shortest rotation between them).

Joint moves (``kind="joint"``, and a ``"start"`` that gives a posture) also carry joint vectors
``q_start`` / ``q_end``: the machine's joint values in model order, SI (m for the rail, rad), as
:class:`JointSpace` defines them. Their ``start`` / ``end`` poses are FK of those postures, so the
Cartesian blocks after a joint move continue from the pose it reached. The sampler moves a joint
segment joint-linearly (every axis from ``q_start`` to ``q_end`` in step), timed by the joint speed
limits; the CLIK loop starts from wherever it ends.

Runs of straight moves may come as one :class:`Moves` item (columns instead of one object per
block: the rs274 reader's compiled path for plain ``G0``/``G1`` blocks). A ``Moves`` item stands
for exactly the :class:`Segment` objects :meth:`Moves.segments` yields, in order; readers yield
them only to a caller that asked (``read_program(..., runs=True)``), and :func:`expand` turns a
stream with runs into the plain Segment/Event stream for every other consumer.
"""

from __future__ import annotations

import math

from collections.abc import Iterable, Iterator
from dataclasses import MISSING, dataclass, fields
from typing import Literal, Protocol, Sequence

import numpy as np

Pose = tuple[float, float, float, float, float, float]
"""x, y, z in m; a, b, c in rad (KUKA ABC)."""

SegmentKind = Literal["start", "rapid", "line", "arc", "dwell", "joint"]

Joints = tuple[float, ...]
"""A joint vector in the machine's model order, SI (m, rad)."""

UNKNOWN_POSE: Pose = (math.nan,) * 6  # type: ignore[assignment]
"""A pose the reader cannot know (the end of a joint move from the solved posture): every
component NaN. Test with :func:`pose_known`."""


def pose_known(pose: Pose) -> bool:
    """Whether ``pose`` is a pose, not :data:`UNKNOWN_POSE`."""
    return pose[0] == pose[0]


@dataclass(frozen=True, slots=True)
class Event:
    """A word or comment passed through to the output, in order, at its place.

    ``kind`` is ``"M"``, ``"S"``, ``"T"`` or ``"comment"``; ``text`` is what the emitter writes
    (``"M3"``, ``"S12000"``, ``"T1"``, or the comment text without its delimiters).
    """

    kind: Literal["M", "S", "T", "comment"]
    text: str
    line: int


STOP_WORDS = frozenset({0.0, 1.0, 6.0, 60.0})
"""The M words at which the controller stops every axis before going on: M0 (program stop), M1
(optional stop), M6 (tool change), M60 (pallet change). The time law brings the tool to rest at
the block before one, the null space rests there with it, and verify checks every axis at rest on
both sides of it in the written program. (M2 / M30 end the program, at rest anyway.)"""


def is_stop(ev: Event) -> bool:
    """Whether ``ev`` is an M word of :data:`STOP_WORDS` (``M0``, ``M00``, ``M6``, ``m1``...)."""
    if ev.kind != "M" or ev.text[:1] not in ("M", "m"):
        return False
    try:
        return float(ev.text[1:]) in STOP_WORDS
    except ValueError:
        return False


@dataclass(frozen=True, slots=True)
class Segment:
    """One programmed move (or dwell) of the TCP, as the sampler needs it.

    - ``kind``: ``"start"`` is the first block that positions the tool: ``end`` is the start pose
      of the run and nothing is moved (``start`` equals ``end``). ``"rapid"`` (G0), ``"line"``
      (G1), ``"arc"`` (G2/G3, helical allowed), ``"dwell"`` (G4, ``start == end``).
    - ``start``, ``end``: poses (m, rad) in the program frame.
    - ``feed``: programmed path speed in m/s for G94 feed moves; None for rapid/dwell/G93.
    - ``duration``: for G93 inverse-time moves, the programmed block time in s (60 / F);
      for dwells, the dwell time in s; None otherwise.
    - arcs: ``center`` (m, program frame, the centre projected into the arc plane at the start's
      height along the normal), ``normal`` axis index (2 for G17 XY, 1 for G18 ZX, 0 for G19 YZ),
      ``clockwise`` (G2) seen looking down the positive normal, ``turns`` extra full turns (P - 1).
    - ``line``: 1-based source line of the block; ``column`` the column of its motion word.
    - ``q_start``, ``q_end``: joint vectors (model order, SI) of a ``"joint"`` move, and ``q_end``
      of a ``"start"`` that programs a posture (``#MCS``); None otherwise. A joint move from the
      solved posture has ``q_start`` None and NaN in ``q_end`` for the axes that keep their value
      (see the module docstring).
    - ``filled``: for ``"start"``, the letters of the words taken from the machine's home pose
      (``--start-from-home``), in X Y Z A B C order; empty when the block gave all six.
    """

    kind: SegmentKind
    start: Pose
    end: Pose
    line: int
    column: int = 1
    feed: float | None = None
    duration: float | None = None
    center: tuple[float, float, float] | None = None
    normal: int = 2
    clockwise: bool = False
    turns: int = 0
    q_start: Joints | None = None
    q_end: Joints | None = None
    filled: tuple[str, ...] = ()


def _straight_segment_maker():
    """A builder of straight-move Segments for :meth:`Moves.segments` (one per block of a run: on
    a dense CAM program the per-block cost of the check's segments): the frozen dataclass's
    ``__init__`` stores its 14 slots one by one through ``object.__setattr__``; this stores them
    through the slots' own descriptors, the fields after ``duration`` at their defaults, which
    builds the same object in about half the time (tests compare the expanded runs with the
    interpreter's Segments field by field)."""
    names = [f.name for f in fields(Segment)]
    if names[:7] != ["kind", "start", "end", "line", "column", "feed", "duration"]:
        raise AssertionError(f"Segment's fields changed: {names}; update _straight_segment_maker")
    kind, start, end, line, column, feed, duration, *rest = (Segment.__dict__[n].__set__ for n in names)
    if any(f.default is MISSING for f in fields(Segment)[7:]):  # a factory's value must not be shared
        raise AssertionError("a Segment field after duration has no plain default; update _straight_segment_maker")
    defaults = [(setter, f.default) for setter, f in zip(rest, fields(Segment)[7:])]
    new = object.__new__

    def make(k: str, s: tuple, e: tuple, ln: int, col: int, fd: float | None, du: float | None) -> Segment:
        seg = new(Segment)
        kind(seg, k)
        start(seg, s)
        end(seg, e)
        line(seg, ln)
        column(seg, col)
        feed(seg, fd)
        duration(seg, du)
        for setter, value in defaults:
            setter(seg, value)
        return seg

    return make


_straight_segment = _straight_segment_maker()


@dataclass(frozen=True, eq=False)
class Moves:
    """Consecutive ``"rapid"`` / ``"line"`` segments as columns (n rows, SI as :class:`Segment`).

    - ``rapid`` (n,) bool: G0 (else G1);
    - ``start``, ``end`` (n, 6): poses (m, rad); row i's end is row i + 1's start;
    - ``line``, ``column`` (n,) int64: source line and column of the motion word;
    - ``feed`` (n,) m/s and ``duration`` (n,) s: NaN where the Segment has None.
    """

    rapid: np.ndarray
    start: np.ndarray
    end: np.ndarray
    line: np.ndarray
    column: np.ndarray
    feed: np.ndarray
    duration: np.ndarray

    def __len__(self) -> int:
        return len(self.line)

    def __getitem__(self, rows: slice) -> "Moves":
        """The run of rows ``rows`` (a slice)."""
        return Moves(self.rapid[rows], self.start[rows], self.end[rows], self.line[rows], self.column[rows],
                     self.feed[rows], self.duration[rows])

    def segments(self) -> Iterator[Segment]:
        """The Segment of each row, equal to the one the interpreter builds for that block."""
        nan, make = math.isnan, _straight_segment
        for rapid, start, end, line, column, feed, duration in zip(
                self.rapid.tolist(), self.start.tolist(), self.end.tolist(), self.line.tolist(),
                self.column.tolist(), self.feed.tolist(), self.duration.tolist()):
            if rapid:
                yield make("rapid", tuple(start), tuple(end), line, column, None, None)
            else:
                yield make("line", tuple(start), tuple(end), line, column, None if nan(feed) else feed,
                           None if nan(duration) else duration)


def expand(items: Iterable[Segment | Event | Moves]) -> Iterator[Segment | Event]:
    """The stream with every :class:`Moves` run replaced by its segments."""
    for item in items:
        if isinstance(item, Moves):
            yield from item.segments()
        else:
            yield item


class JointSpace(Protocol):
    """What a reader needs of the machine to read joint moves (KUKA.CNC ``#MCS`` blocks).

    Controller values are what the pendant shows: A1..A6 in deg, the rail in mm (the machine's
    sign and offset applied); joint vectors are model order, SI.
    """

    def home(self) -> Joints:
        """The machine's home posture."""
        ...

    def arm_values(self, q: Joints) -> tuple[float, ...]:
        """Controller values (deg) of A1..A6 at posture ``q``."""
        ...

    def with_values(self, q: Joints, arm: Sequence[float | None], rail_mm: float | None) -> Joints:
        """``q`` with the arm axes set to ``arm`` (A1..A6 controller values in deg, None: keep) and
        the rail to ``rail_mm`` (None: keep)."""
        ...

    def pose(self, q: Joints) -> Pose:
        """TCP pose in the program frame at ``q`` (m, rad, KUKA ABC)."""
        ...

    def beyond_range(self, q: Joints) -> tuple[int, str] | None:
        """The first axis of ``q`` outside its range (NaN entries skipped): (0..5 for A1..A6, 6 for
        the rail; a description in controller units), or None."""
        ...
