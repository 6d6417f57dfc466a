"""The pipeline's stages chained over one program: parse -> interpret -> sample -> solve.

Each stage is a generator handing plain data on (Block, Segment | Event, SampleChunk,
SolutionChunk), so memory stays flat in program length. Emitting and reporting read the
SolutionChunk stream (:mod:`redundpost.jobs.convert`); convert, verify and tune all read
programs and sample them through here.

One value flows back up: a joint move after Cartesian motion starts from the solver's posture
there (:mod:`redundpost.path.postures`). The same :class:`~redundpost.path.postures.Postures`
goes to :func:`sample` and :func:`solve`: the sampler marks the chunk before such a move
(``then_posture``), and :func:`solve` solves that chunk and stores its last posture before it
asks the sampler for the next one (for every other chunk it reads one chunk ahead, for ``last``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from redundpost.solver.clik import ClikSolver, SolutionChunk
from redundpost.solver.railplan import RailPlan
from redundpost.solver.settings import ClikSettings
from redundpost.errors import UsageError
from redundpost.inputs import InputSettings
from redundpost.inputs import read_program as read_dialect
from redundpost.path.slowfeed import slow_feed_warnings
from redundpost.program import Event, Moves, Segment
from redundpost.machine.joints import MachineJoints
from redundpost.machine.model import Machine
from redundpost.path.budget import Budget
from redundpost.path.postures import Postures, Replay
from redundpost.path.timelaw import TimeLaw
from redundpost.path.sampler import JointTiming, SampleChunk, concat_chunks, sample_program


@dataclass(frozen=True)
class InputOptions:
    """How a program file is read: ``dialect`` (``auto``, ``rs274``, ``kukacnc``: see
    :mod:`redundpost.inputs`) and ``start_from_home`` (the words the first positioning block leaves
    out are taken from the machine's home TCP pose; a first ``#MCS`` posture's from its home posture)."""

    dialect: str = "auto"
    start_from_home: bool = False
    ijk_tool_vector: bool = False  # --ijk-tool-vector: I J K of RS274 G0/G1 blocks are the tool vector
    block_delete: bool = False  # --block-delete on: '/' blocks are skipped (the controller's switch on)


def input_settings(machine: Machine | None, opts: InputOptions) -> InputSettings:
    """What the reader takes from the machine: its joint space, and its home TCP pose if asked."""
    if machine is None:
        if opts.start_from_home:
            raise UsageError("--start-from-home needs a machine")
        return InputSettings(ijk_tool_vector=opts.ijk_tool_vector, block_delete=opts.block_delete)
    joints = MachineJoints(machine)
    initial = joints.pose(joints.home()) if opts.start_from_home else None
    return InputSettings(initial=initial, joints=joints, ijk_tool_vector=opts.ijk_tool_vector,
                         block_delete=opts.block_delete)


def read_program(path: str | Path, warn: Callable[[str], None] | None = None, machine: Machine | None = None,
                 opts: InputOptions | None = None, runs: bool = False) -> Iterator[Segment | Event | Moves]:
    """Segments and events of a program file, in program order (SI units), in the dialect of
    ``opts`` (detected by default); ``machine`` gives the home pose and the joint space.
    ``runs=True``: straight moves may come as :class:`~redundpost.program.Moves` runs (for
    :func:`sample`, which reads their columns)."""
    opts = opts or InputOptions()
    items = read_dialect(path, opts.dialect, input_settings(machine, opts), warn, runs)
    if warn is not None and machine is not None:  # the machine's [limits]: slow-feed typos
        limits = machine.defaults.limits
        items = slow_feed_warnings(items, str(path), limits.block_warn_s, limits.feed_warn, warn)
    return items


def sample(items: Iterable[Segment | Event | Moves], machine: Machine, ipo_s: float | None = None,
           chunk_size: int = 8192, budget: Budget | None = None, caps: dict | None = None,
           postures: Postures | None = None, file: str | Path | None = None, *,
           law: TimeLaw | None = None) -> Iterator[SampleChunk]:
    """Desired TCP poses of a motion stream at the IPO clock (machine's, or ``ipo_s`` in s), by the
    time law ``law`` (None: the machine file's, :meth:`TimeLaw.from_machine`; its clock ``ipo_s``
    when that is given);
    joint moves are timed by the machine's joint speed limits. ``budget`` refuses programs over
    a duration or sample count (:mod:`redundpost.path.budget`); ``caps``: feed caps per source
    line (:mod:`redundpost.feedlimit`); ``postures``: where joint moves after Cartesian motion
    start (the one given to :func:`solve`, or a :class:`~redundpost.path.postures.Replay`);
    ``file``: the program's name in the sampler's errors (default: the budget's)."""
    if law is None:
        law = TimeLaw.from_machine(machine, ipo_s)
    elif ipo_s is not None:
        law = replace(law, ipo_s=ipo_s)
    return sample_program(items, replace(law, caps=caps), chunk_size,
                          JointTiming.from_machine(machine), budget, postures, None if file is None else str(file))


def scale_feed(items: Iterable[Segment | Event | Moves], factor: float) -> Iterator[Segment | Event | Moves]:
    """A feed override: every programmed feed (G94) times ``factor``, every G93 block time divided
    by it; rapids (the machine's rapid speed), joint moves and dwells are kept."""
    for item in items:
        if isinstance(item, Moves):  # NaN (no feed, no duration; rapids have neither) stays NaN
            item = replace(item, feed=item.feed * factor, duration=item.duration / factor)
        elif isinstance(item, Segment) and item.kind in ("line", "arc"):
            if item.feed is not None:
                item = replace(item, feed=item.feed * factor)
            elif item.duration is not None:
                item = replace(item, duration=item.duration / factor)
        yield item


def sample_file(path: str | Path, machine: Machine, ipo_s: float | None = None,
                warn: Callable[[str], None] | None = None, chunk_size: int = 8192,
                opts: InputOptions | None = None, feed_scale: float = 1.0,
                caps: dict | None = None, *, law: TimeLaw | None = None) -> Iterator[SampleChunk]:
    """Desired TCP poses of a program file at the IPO clock (machine's, or ``ipo_s`` in s).

    ``feed_scale`` != 1 applies :func:`scale_feed` (tune's robustness term runs a second feed);
    ``caps``: feed caps per source line (:mod:`redundpost.feedlimit`); ``law``: the time law
    (:func:`sample`)."""
    items = read_program(path, warn, machine, opts, runs=True)
    if feed_scale != 1.0:
        items = scale_feed(items, feed_scale)
    return sample(items, machine, ipo_s, chunk_size, caps=caps, file=path, law=law)


def sample_file_all(path: str | Path, machine: Machine, ipo_s: float | None = None,
                    warn: Callable[[str], None] | None = None, max_samples: int | None = None,
                    chunk_size: int = 65536, opts: InputOptions | None = None,
                    feed_scale: float = 1.0, *, law: TimeLaw | None = None) -> SampleChunk:
    """The whole sampled path as one chunk (the tuner reuses it for every evaluation).

    The samples are streamed in chunks of ``chunk_size`` and joined at the end. ``max_samples``
    (None: no bound) caps the path held in memory: :class:`UsageError` as soon as the running count
    exceeds it, before more than one further chunk is built (a single enormous move is sampled
    piece by piece too, so the refusal comes after about ``max_samples`` samples' worth of work).
    """
    chunks: list[SampleChunk] = []
    count = 0
    for chunk in sample_file(path, machine, ipo_s, warn, chunk_size, opts, feed_scale, law=law):
        count += len(chunk)
        if max_samples is not None and count > max_samples:
            raise UsageError(f"{path}: program too long for tune: more than {max_samples:,} IPO samples "
                             f"(at t_IPO = {machine.ipo_s if ipo_s is None else ipo_s:g} s)")
        chunks.append(chunk)
    return concat_chunks(chunks)


def with_rail_plan(settings: ClikSettings, machine: Machine, src: str | Path, opts: InputOptions | None = None,
                   ipo_s: float | None = None, caps: dict | None = None, budget: Budget | None = None, *,
                   law: TimeLaw | None = None) -> ClikSettings:
    """``settings`` with the program's rail plan where ``--rail plan`` asks for one
    (:mod:`redundpost.solver.railplan`): the program sampled once more, with the same clock and
    feed caps and time law ``law`` as the run it is for (the plan is in time), ahead of that run; its joint moves after
    Cartesian motion replayed from the run's own record (:func:`solve` binds the plan to the
    run's postures). Other strategies: ``settings`` as they are."""
    if settings.rail.kind != "plan":
        return settings

    def chunks_of(postures: Postures | None) -> Iterator[SampleChunk]:
        replay = None if postures is None else Replay(postures.resolved, live=True)
        return sample(read_program(src, None, machine, opts, runs=True), machine, ipo_s, budget=budget, caps=caps,
                      postures=replay, file=src, law=law)

    plan = RailPlan(chunks_of, machine, settings.nullspace_share, settings.ipo_s if ipo_s is None else ipo_s, str(src))
    return replace(settings, rail_plan=plan)


@dataclass(frozen=True)
class Solved:
    """One chunk through the solver: its samples, the solution (None for a chunk of events only,
    a program's trailing M/S/T words say) and whether it is the program's last chunk."""

    samples: SampleChunk
    solution: SolutionChunk | None
    last: bool


def solve(chunks: Iterable[SampleChunk], machine: Machine, settings: ClikSettings,
          file: str = "<input>", postures: Postures | None = None) -> Iterator[Solved]:
    """Run the CLIK loop over a stream of sample chunks, one chunk of look-ahead (for ``last``).

    A chunk marked ``then_posture`` (the sampler reads the solved posture after it, for the joint
    move that follows) is solved as soon as it is fetched, with the chunks before it, its last
    posture stored in ``postures``, and the chunk after it fetched (the sampler resolves the move
    then), all before any of them is handed on: whoever reads the program behind the solved
    chunks (convert's emitted check) finds the move resolved. Otherwise the next chunk is fetched
    before the current one is solved, as always."""
    if isinstance(settings.rail_plan, RailPlan):  # planned ahead of this run, its joint moves from this run's
        settings.rail_plan.bind(postures)
    solver = ClikSolver(machine, settings, file)
    it = iter(chunks)
    ahead: deque[list] = deque()  # [chunk, solution or _UNSOLVED], fetched and not yet handed on

    def fetch() -> None:
        """One more chunk; a marked one solved at once (with those before it), and the next fetched."""
        while (chunk := next(it, None)) is not None:
            ahead.append([chunk, _UNSOLVED])
            if not chunk.then_posture:
                return
            for entry in ahead:
                run(entry)
            if postures is not None:
                postures.q = np.array(ahead[-1][1].q[-1], dtype=float)

    def run(entry: list) -> None:
        if entry[1] is _UNSOLVED:
            entry[1] = solver.run(entry[0]) if len(entry[0].t) else None

    fetch()
    while ahead:
        if len(ahead) == 1:
            fetch()
        head = ahead.popleft()
        run(head)
        yield Solved(head[0], head[1], not ahead)


_UNSOLVED = object()
