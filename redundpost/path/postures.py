"""Joint moves from the solved posture: where a joint move that follows Cartesian motion starts.

A KUKA.CNC ``#MCS`` block after Cartesian motion is a joint move from wherever the CLIK left the
robot: the reader cannot know that posture, so it yields the move with ``q_start`` None (see
:mod:`redundpost.program`). The sampler resolves it when it reaches it:

- q0 = the posture after the last sample before it. If the only samples since the last known
  posture are none (a joint move right after another), that known posture; otherwise the sampler
  hands every sample before the move on first (a chunk marked ``then_posture``), and asks
  :meth:`Postures.start_of`: the solve stage has solved that chunk before it asks the sampler
  for more (:func:`redundpost.pipeline.solve`) and stored its last solved posture in
  :attr:`Postures.q`. Nothing after the joint move is sampled before that.
- q1 = the programmed ``q_end`` with its NaN entries (the rail without ``X1=``) taken from q0.
- the segment becomes an ordinary joint move from q0 to q1, ``start`` / ``end`` = FK (KUKA ABC)
  of them (:func:`resolve`); the segments after it whose ``start`` is unknown start at its ``end``
  (a dwell there also ends there): Cartesian motion continues from the pose the joint move
  reached, and the CLIK from q1 (the solver takes the joint-move samples' q as they are).

Every resolved move is recorded (:attr:`Postures.resolved`, in program order), so the other
readers of the same program in the same run (convert's emitted check, its ``--status`` plan) see
the same segments through :func:`with_resolved` and :class:`Replay`, without a solver. Where the
program is sampled without solving and no record exists (``tune``'s path sampled once, ``check``)
there is no posture: such a move is refused there with its line (:class:`NoPosture`). ``verify``
takes the posture from the written program (:mod:`redundpost.quality.verify`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace

import numpy as np

from redundpost.errors import GcodeError
from redundpost.program import Event, Moves, Pose, Segment, pose_known
from redundpost.rotations import matrix_to_abc

FkBatch = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def from_solved_posture(seg: Segment) -> bool:
    """Whether ``seg`` is a joint move whose start is the solved posture (not yet resolved)."""
    return seg.kind == "joint" and seg.q_start is None


class NoPosture(GcodeError):
    """A joint move from the solved posture where no posture is known (sampling without solving)."""


class Postures:
    """The solved posture the sampler starts such joint moves from, and the moves resolved so far.

    ``q`` (nq,) model order, SI: the posture after the last solved sample, set by the solve stage
    after every chunk the sampler marked ``then_posture``; None before any."""

    def __init__(self) -> None:
        self.q: np.ndarray | None = None
        self.resolved: list[Segment] = []

    def start_of(self, seg: Segment, t_s: float) -> np.ndarray:
        """q0 of the joint move ``seg`` that starts at planned time ``t_s`` (s)."""
        if self.q is None:
            raise NoPosture("a joint move after Cartesian motion starts from the solved posture there, and "
                            "nothing has been solved", line=seg.line, column=seg.column)
        return np.array(self.q, dtype=float)

    def record(self, seg: Segment) -> None:
        self.resolved.append(seg)


class Replay(Postures):
    """The moves another run of the same program resolved (``resolved``, in order), again.

    ``live``: ``resolved`` is the list of a run still going (its :class:`Postures`' own), read as
    it grows, for a second sampling of the program that follows behind that run."""

    def __init__(self, resolved: list[Segment], live: bool = False) -> None:
        super().__init__()
        self._given = resolved if live else list(resolved)

    def start_of(self, seg: Segment, t_s: float) -> np.ndarray:
        k = len(self.resolved)
        if k >= len(self._given) or self._given[k].line != seg.line:
            raise NoPosture("a joint move after Cartesian motion starts from the solved posture there, which "
                            "this run did not record", line=seg.line, column=seg.column)
        return np.array(self._given[k].q_start, dtype=float)


def resolve(seg: Segment, q0: np.ndarray, fk_batch: FkBatch) -> Segment:
    """The joint move ``seg`` from ``q0``: q1 = ``q_end`` with its NaN entries from q0; poses FK."""
    target = np.array(seg.q_end, dtype=float)
    q1 = np.where(np.isnan(target), q0, target)
    P, R = fk_batch(np.stack([q0, q1]))
    abc = matrix_to_abc(R)
    start = tuple(float(v) for v in (*P[0], *abc[0]))
    end = tuple(float(v) for v in (*P[1], *abc[1]))
    return replace(seg, start=start, end=end, q_start=tuple(float(v) for v in q0),
                   q_end=tuple(float(v) for v in q1))


def reached(seg: Segment, pose: Pose) -> Segment:
    """A segment after a resolved joint move with its unknown start (a dwell's end too) at ``pose``."""
    if pose_known(seg.start):
        return seg
    return replace(seg, start=pose, end=seg.end if pose_known(seg.end) else pose)


class _Pending:
    def __repr__(self) -> str:
        return "PENDING"


PENDING = _Pending()
"""Yielded by :func:`with_resolved` in place of a joint move the sampler has not resolved yet: the
reader (:class:`~redundpost.path.tracker.PathTracker`) stops reading there for now and asks again
later; the same move comes once it is resolved."""


def with_resolved(items: Iterable[Segment | Event | Moves], postures: Postures
                  ) -> Iterator[Segment | Event | Moves | _Pending]:
    """The stream with every joint move from the solved posture replaced by its resolved segment
    (the k-th by ``postures.resolved[k]``, which the sampler recorded) and the unknown starts after
    it filled in (see the module docstring). A reader running ahead of the sampler gets
    :data:`PENDING` (again on every ask) until the sampler has resolved the move."""
    k = 0
    pose: Pose | None = None
    for item in items:
        if isinstance(item, Segment):
            if from_solved_posture(item):
                while k >= len(postures.resolved):  # the sampler has not got there yet: ask again later
                    yield PENDING
                item = postures.resolved[k]
                k += 1
                pose = item.end
            elif pose is not None and not pose_known(item.start):
                item = reached(item, pose)
        yield item


__all__ = ["PENDING", "NoPosture", "Postures", "Replay", "from_solved_posture", "reached", "resolve", "with_resolved"]
