"""Verify a written joint program against its source: path, coverage, timing, events, motion.

Five checks, all streamed (memory flat in program length); the verdict passes only if all do.

Path. For every motion block ``k`` of the joint program: ``q_k = Machine.from_output(values_k)``,
the TCP pose ``(p_k, R_k) = FK(q_k)`` in the program frame; and between consecutive blocks the
joint-linear midpoint ``q = (q_{k-1} + q_k) / 2`` (the controller interpolates joints linearly;
the midpoint is where a chord strays furthest for a short, evenly curved move). The first block
(G0 to the start) is checked as a block; there is no midpoint before it. Each pose is measured
against the source's programmed path with :class:`~redundpost.path.tracker.PathTracker` (distance
and angle, m and rad, at one path point: the nearest in position, moved along the path to the
least ``(d / tol_mm)^2 + (angle / tol_deg)^2``, so a tool axis that turns quickly over a short
move is not measured where micrometres of lag put it), in path order:
block 0, midpoint 0-1, block 1, midpoint 1-2, ... A midpoint is reported at the line of the block
that ends its move. Over tolerance (``tol_mm``, ``tol_deg``) anywhere fails. That is the chord
model (``interpolation="chord"``); by default the poses between two blocks are the dialect's
interpolation model's (:meth:`Dialect.interpolation`, :mod:`redundpost.dialects.interpolation`:
krl's spline at 8 points per segment, linuxcnc's blend at 4), in path order before the block that
ends their move, measured the same way.

Coverage. The emitter writes a block exactly at every programmed block end (the ``end`` pose of
every :class:`~redundpost.program.Segment`: start, rapid, line, arc, dwell). A cursor walks
the programmed block ends in order while the joint blocks are read in order: a block whose FK pose
lies within ``tol_mm`` (position) and ``tol_deg`` (rotation angle of ``R_end^T R``, R of the ends
from KUKA ABC) of the next expected end moves the cursor on, and the same block may match several
consecutive ends that coincide (a dwell, a block too short to move). An end also counts as reached
where the chord from one block to the next passes within those tolerances of it (position on the
straight segment between their FK poses, orientation on the geodesic between them there): the
density merges blocks shorter than the IPO clock where the tolerance allows, so a point cloud of
0.1 um blocks has no block at most of its ends. An arc that passes its own end point before it
ends (a full circle, start = end; the turns of a multi-turn arc) is reached only once the blocks
have travelled (the sum of their chords) its length less half a turn less 4 tolerances since the
end before it: else a lead-in arc's end would also reach the circle's end, the cursor would go on
to the lead-out arc whose end the circle passes 4 deg in, and the rest of the circle be measured
against the moves after it (CAMWorks' boss part: 59.99 mm). The start must be reached by the first block
itself: where it is not, the verdict says how far the first block is from the start pose and
nothing else is measured (every later block would be measured from the wrong place). Fails
unless every end was reached, the first block is at the start pose and the last block at the
final pose; the verdict names the source line of the first end never reached. A path with parts
cut out (truncated, a gap) fails here even though each remaining block lies on the path.

The path check measures each block against the segments from the last end reached before it to
the end it moves towards; after a block that reached ends at more than one place (ends closer
than the tolerance: it may stand before the later ones), from the segment that block lies on
(the end before the first it reached).

Timing. The sum of the block times ``60 / F`` of the G1 blocks is compared with the planned
duration: the source re-sampled (:func:`redundpost.pipeline.sample_file`) at the IPO clock of the
file's ``(ipo: ... s)`` header (else the machine's), with the feed caps its ``feed caps`` header
lines give where convert held the feed back (verify plans with them, it does not solve the
program again), last sample time minus first. Tolerance:
F is written with at least 4 decimals, so the written ``F_w`` differs from the exact ``60 / dt`` by at most
``h = 0.5e-4`` 1/min and the block time ``60 / F_w`` from ``dt`` by at most
``60 h / (F_w (F_w - h))`` s (``|60/F_w - 60/F| = 60 |F - F_w| / (F F_w)`` with ``F >= F_w - h``;
``F_w >= 1e-4 > h``); these bounds are summed over the blocks, plus float rounding of the two sums
(``4 n eps`` times the duration, n blocks). Allowed difference: the larger of that sum and
``1e-6`` of the planned duration (covers an IPO clock that the header prints to 6 digits). A
program written with other feeds (scaled F, blocks dropped) fails here.

Timing of a program whose header says ``time law: optimal, format 1`` (``convert --time-law
optimal``: a time law verify cannot re-plan, it does not solve): the sum of the block times must be
at least the least time the source takes at its programmed speeds (:func:`programmed_speeds`: the
path's length over the feeds plus the dwells), less the same F rounding bound; and every block's
tool-tip mean speed (:class:`redundpost.quality.motion.ToolSpeedCheck`, FK of the written blocks)
at most the programmed speed of its source lines plus the written rounding's allowance
(:func:`tcp_rounding_m`), in place of the plan timing of the motion checks below. The axis
checks are the same for both laws.

Joint moves after Cartesian motion (KUKA.CNC ``#MCS``) start from the posture the conversion's
solver reached there (:mod:`redundpost.path.postures`), which verify does not compute (it does
not solve). It takes that posture from the written program: the block whose written time (the
sum of ``60 / F`` before it) is nearest the move's planned start time, within half an IPO cycle
(else an error at the move's source line, exit 2); the source is sampled once more beforehand to
find those times (with the feed caps of the header). The path, coverage and timing checks then
measure against the move from that posture to its programmed joint values (the rail kept
without ``X1=``). This trusts the written block as the start, and checks everything after it: a
posture that is not where the program runs to makes the path check fail (the move's path is FK
of the joint line from it), and the move's blocks run faster or slower than its trapezoid from
there fail the timing checks. The written values are rounded (1e-4 mm, 1e-5 deg): the planned
move from them differs from convert's by about that rounding over the travel of its duration
(2e-7 for a 60 deg move), far inside the timing tolerances. A program of the optimal law (its
header) retimes the Cartesian motion before the move, so no planned time finds its start: there
the start is the written block where the move's straight joint-space line to its programmed
joints begins (:class:`WrittenJointPostures`).

Events. The M, S, T words of the joint program's pass-through lines (comments ignored), in order,
must equal the M/S/T :class:`~redundpost.program.Event` of the source, in order, compared
case-insensitively with numbers normalised (``M03`` == ``M3``, ``S18000.0`` == ``S18000``); the
joint program may end with an added ``M30`` when the source has no M2/M30. The verdict names the
first mismatch (joint line and source line; 0 where a side has none).

Motion: what the robot will do with the blocks (:mod:`redundpost.quality.motion`, on the parsed
blocks only, so for every dialect): every axis value within the axis' range (a program converted
with ``--allow-limits`` may have one beyond: it fails here, as the controller would refuse it),
every axis' speed between consecutive blocks within its limit, progress along the programmed
path never backwards beyond the tolerance, and every block at its written time within the
tolerance of the planned pose at that time, +- one IPO cycle. Each
names its first failing line. Axis accelerations against the machine's ``max_acceleration``, and
every axis at rest after the last block (its speed there at most ``max_acceleration * ipo_s``),
are in the verdict too unless ``accelerations=False`` (``verify --no-accelerations``: then measured
and reported only), as convert's verdict fails an acceleration no slower feed relieves. Axis jerks
against ``max_jerk`` are measured and reported per axis, in the verdict only with ``jerks=True``
(``verify --jerk``): only the optimal law with the S-curve limits the axes' jerk.

Frames. A program converted with ``--tool`` / ``--base`` records them in its header (``tool:
--tool X,Y,Z,A,B,C``, ``base: --base ...``, every dialect); the FK above needs the same TCP and
program frame. ``redundpost verify`` takes them from the header when its own option is not given
(:func:`header_setup`); an option that places the frame elsewhere than the header says is an
error (exit 2, both named), never a silent choice, since a verify with another tool measures
another TCP. A header without the line (the machine's own frame, or a program written before
headers recorded them) leaves the option, if any, in force.

Speed (issue 15): the joint program is read through the dialect's ``read_runs`` (the emitter's own
motion lines compiled into columns, every other line through its per-line reader:
:mod:`redundpost.dialects.fastread`); a source under :data:`SHARED_MAX_BYTES` is read once for the
path, coverage, event and timing checks (:func:`_source`); the per-pose comparisons of the path
check (:mod:`redundpost.path.tracker`), the coverage cursor, the plan timing and the axis limits
are C (``redundpost/native/pathdist.c``, ``verifycheck.c``), the same tests as written above (the
3x3 products written out instead of numpy's BLAS ones: a pose within one rounding of a tolerance
may come out the other way, nothing else changes).
"""

from __future__ import annotations

import math
import os
import stat
from array import array
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from redundpost.errors import GcodeError
from redundpost.inputs import resolve_dialect
from redundpost.inputs.source import MAX_LINE_BYTES, bounded_lines
from redundpost.program import Event, Moves, Segment, expand, is_stop
from redundpost.path.geometry import segment_length
from redundpost import dialects, native
from redundpost.dialects.base import (DECIMALS, Dialect, JointRun, PassThrough, parse_feed_caps, parse_frame,
                                      is_optimal_law, parse_ipo, parse_time_law)
from redundpost.dialects.interpolation import MODELS, Chord, modelled
from redundpost.errors import UsageError
from redundpost.machine.chain import compiled_fk
from redundpost.machine.model import Machine
from redundpost.path.tracker import PathTracker
from redundpost.quality.motion import (AxisJerkCheck, AxisLimitCheck, AxisRangeCheck, Finding, PlanTiming,
                                       ProgressCheck, SpeedTable, StopCheck, ToolSpeedCheck)
from redundpost.quality.clearance import ClearanceCheck
from redundpost.quality.status import StatusTable, TcpSteps
from redundpost.quality.trace import Recording
from redundpost.quality.verdict import Verdict, clearance_problem
from redundpost.path.joint_path import expand_joint_moves
from redundpost.path.postures import Postures, Replay, from_solved_posture, with_resolved
from redundpost.path.timelaw import TimeLaw
from redundpost.pipeline import InputOptions, read_program, sample
from redundpost.rotations import abc_to_matrix, orientation_angle

_CHUNK = 4096  # blocks per FK + deviation pass
SHARED_MAX_BYTES = 1 << 20  # sources smaller than this are read once for all the checks

_first_match = native.function("rp_first_match", native.INT, native.F64, native.F64, native.INT, native.INT,
                               native.F64, native.F64, native.DOUBLE, native.DOUBLE, native.INT)
_cover = native.function("rp_cover", None, native.F64, native.F64, native.INT, native.I64, native.F64, native.INT,
                         native.DOUBLE, native.DOUBLE, native.INT, native.I64, native.I64, native.I64, native.F64,
                         native.F64, native.INT, native.I64, native.F64, native.F64, native.F64)
"""_cover(p, R, n, end_lines, end_poses, m, tol_m, tol_rad, axis_only, io, lo, hi, prev_p, prev_R, has_prev,
spread, anchor, end_min, travel): the coverage cursor over m pending ends after the block (prev_p, prev_R);
io = [i, done, prev_line, first match (out), ends reached (out), chord into block i allowed]; spread: 1 for
a block that reached ends at more than one place; anchor (3,): where the first end reached by the block at
the cursor is (kept across calls); end_min (m,): per end the path length (m) the blocks must have travelled
since the end before it (:func:`_end_min`); travel (1,): that length at block i (in and out)."""
"""_first_match(p, R, i, n, q, abc, tol_m, tol_rad, axis_only) -> the first block k >= i within the
tolerances of the pose (q m, KUKA ABC abc rad), else -1 (redundpost/native/verifycheck.c)."""
_block_clock = native.function("rp_block_clock", None, native.F64, native.INT, native.DOUBLE, native.DOUBLE,
                               native.DOUBLE, native.DOUBLE, native.DOUBLE, native.F64, native.F64, native.F64,
                               native.F64)
"""_block_clock(dt, k, 60 h, h, ipo_s, eps, floor, clock, err, T, tau): :func:`_block_times` and
:func:`_clock` in one pass (native/verifycheck.c)."""
_fsum_finite = native.function("rp_fsum_finite", native.DOUBLE, native.F64, native.INT)
"""_fsum_finite(x, n): math.fsum of the finite entries of x (redundpost/native/fsum.c)."""
F_HALF_DIGIT = 0.5e-4  # 1/min: F is written with at least 4 decimals
TIME_REL_FLOOR = 1e-6  # smallest allowed relative difference of program time and planned time
_EPS = float(np.finfo(float).eps)


@dataclass
class VerifyResult:
    """Worst deviations of a joint program from its source path (mm, deg) and where they occur;
    coverage of the programmed block ends, program time against planned time, pass-through events."""

    joint_file: str
    source_file: str
    blocks: int
    midpoints: int
    position_max_mm: float
    position_line: int  # joint-program line of the worst position deviation (0: no poses)
    position_source_line: int  # source line of the segment it was measured against
    orientation_max_deg: float
    orientation_line: int
    orientation_source_line: int
    tol_mm: float
    tol_deg: float
    position_over: int  # poses (blocks + midpoints) above tol_mm
    orientation_over: int  # poses above tol_deg
    # coverage of the programmed block ends (Segment.end poses)
    block_ends: int = 0  # programmed block ends in the source
    ends_reached: int = 0  # reached in order by the cursor
    unreached_line: int = 0  # source line of the first end never reached (0: all reached)
    start_ok: bool = True  # the first block is at the start pose
    start_line: int = 0  # source line of the start block
    final_ok: bool = True  # the last block is at the final pose
    final_line: int = 0  # source line of the last programmed block end
    # timing
    time_s: float = 0.0  # sum of the G1 block times 60 / F, s
    planned_s: float = 0.0  # planned duration of the source at the file's IPO clock, s
    time_tol_s: float = 0.0  # allowed |time_s - planned_s|, s
    ipo_s: float = 0.0  # IPO clock used to re-sample the source, s
    # events (M S T words)
    events: int = 0  # words of the joint program matched against source events
    source_events: int = 0  # M/S/T events of the source
    event_mismatch: str = ""  # first mismatch, described ("": none)
    event_line: int = 0  # joint line of the first mismatch (0: the joint program has none there)
    event_source_line: int = 0  # source line of the first mismatch (0: the source has none there)
    # what the robot does (redundpost.quality.motion): first failing line and counts of each
    speed: Finding = field(default_factory=lambda: Finding("speed"))
    acceleration: Finding | None = None  # None: the machine gives no per-axis accelerations
    acceleration_enforced: bool = True  # acceleration and stop failures fail the verdict (not --no-accelerations)
    stop: Finding = field(default_factory=lambda: Finding("stop"))  # axes at rest after the last block
    halts: int = 0  # program stops (M0 M1 M6 M60) in the written program, each checked at rest on both sides
    jerk: Finding | None = None  # None: not measured
    jerk_enforced: bool = False  # jerk failures fail the verdict (verify --jerk)
    jerk_utilisation: dict[str, float] = field(default_factory=dict)  # per axis: max |jerk| / max_jerk
    progress: Finding = field(default_factory=lambda: Finding("progress"))
    block_timing: Finding = field(default_factory=lambda: Finding("timing"))
    axis_range: Finding = field(default_factory=lambda: Finding("range"))
    speed_ratio_max: float = 0.0  # largest axis speed / its limit over all blocks
    interpolation: str = "chord"  # the interpolation model the path was measured with (Interpolation.describe)
    time_law: str = "planned"  # "planned": the timing re-planned and compared; "optimal": the program's
    # header says the optimal law: planned_s is the least time (path over feed), block_timing the tool speed
    tool_speed_ratio_max: float = 0.0  # optimal: the largest block mean tool speed / its programmed speed
    clearance: dict[str, Any] | None = None  # the report's clearance object (redundpost.quality.clearance)
    start_miss: tuple[float, float] | None = None  # the first block off the start pose: (mm, deg) from it; then
    # nothing else is measured (the checks would measure every block from the wrong place)

    @property
    def clearance_ok(self) -> bool:
        return not (self.clearance and self.clearance["lines_below"])

    @property
    def path_ok(self) -> bool:
        # a program without motion (no block) is right for a source without motion (no block end)
        return self.position_over == 0 and self.orientation_over == 0 and (self.blocks > 0 or self.block_ends == 0)

    @property
    def coverage_ok(self) -> bool:
        if self.block_ends == 0 and self.blocks == 0:  # no motion on either side: nothing to reach
            return True
        return self.unreached_line == 0 and self.start_ok and self.final_ok and self.block_ends > 0

    @property
    def timing_ok(self) -> bool:
        if self.time_law == "optimal":  # no shorter than the programmed path at its feeds
            return self.time_s >= self.planned_s - self.time_tol_s
        return abs(self.time_s - self.planned_s) <= self.time_tol_s

    @property
    def events_ok(self) -> bool:
        return not self.event_mismatch

    @property
    def motion_ok(self) -> bool:
        """Axis speeds (accelerations), progress and block-by-block timing all hold."""
        return all(f.ok for f in self._motion_findings())

    def _motion_findings(self) -> list[Finding]:
        found = [self.axis_range, self.speed, self.progress, self.block_timing]
        if self.acceleration_enforced:
            found += ([] if self.acceleration is None else [self.acceleration]) + [self.stop]
        return found + ([self.jerk] if self.jerk is not None and self.jerk_enforced else [])

    @property
    def passed(self) -> bool:
        if self.start_miss is not None:
            return False
        return (self.path_ok and self.coverage_ok and self.timing_ok and self.events_ok and self.motion_ok
                and self.clearance_ok)

    @property
    def between(self) -> str:
        """What the poses between the blocks are: the chord's midpoints or the model's poses."""
        return "midpoints" if self.interpolation == "chord" else f"poses of the {self.interpolation}"

    def line(self) -> str:
        """The one-line verdict the CLI prints."""
        if self.start_miss is not None:
            d_mm, a_deg = self.start_miss
            return (f"{self.joint_file}: FAIL: its first block is {d_mm:.6f} mm / {a_deg:.6f} deg from the start pose "
                    f"of {self.source_file} (source line {self.start_line}; tolerance {self.tol_mm:g} mm / "
                    f"{self.tol_deg:g} deg): it does not start where the source does (another source, a cut or "
                    f"tampered program, other --tool/--base, or a tolerance tighter than the conversion's), so "
                    f"nothing else was measured")
        verdict = "PASS" if self.passed else "FAIL"
        return (f"{self.joint_file}: {verdict}: {self.blocks} blocks + {self.midpoints} {self.between} vs "
                f"{self.source_file}; max position deviation {self.position_max_mm:.4f} mm "
                f"(line {self.position_line}, source line {self.position_source_line}), "
                f"max orientation deviation {self.orientation_max_deg:.5f} deg "
                f"(line {self.orientation_line}, source line {self.orientation_source_line}); "
                f"over tolerance ({self.tol_mm:g} mm / {self.tol_deg:g} deg): "
                f"{self.position_over} position, {self.orientation_over} orientation; "
                f"{self._coverage_text()}; {self._timing_text()}; {self._events_text()}; "
                f"{self._motion_text()}{self._clearance_text()}")

    def _clearance_text(self) -> str:
        c = self.clearance
        if not c or c["min_mm"] is None:
            return ""
        if not self.clearance_ok:
            return "; clearance FAIL: " + clearance_problem(c)
        return f"; clearance {c['min_mm']:.3f} mm (line {c['line']}: {c['pair'][0]} - {c['pair'][1]})"

    def _motion_text(self) -> str:
        parts = [f.describe() for f in self._motion_findings() if not f.ok]
        acc = self.acceleration
        if not parts:
            also = "" if acc is None or not self.acceleration_enforced else " and accelerations"
            stops = "" if not self.halts else f" and at its {self.halts} program stop{'s' * (self.halts > 1)}"
            rest = f", at rest at the end{stops}" if self.acceleration_enforced else ""
            parts.append(f"axes within their ranges, axis speeds{also} within limits "
                         f"(max {100 * self.speed_ratio_max:.0f} % of a limit), progress forward, "
                         + (f"no block faster than programmed (the tool at most {100 * self.tool_speed_ratio_max:.1f} % "
                            f"of F)" if self.time_law == "optimal" else "every block on time")
                         + rest)
        for f, enforced, option in ((acc, self.acceleration_enforced, "--no-accelerations"),
                                    (self.stop, self.acceleration_enforced, "--no-accelerations"),
                                    (self.jerk, self.jerk_enforced, "no --jerk")):
            if f is not None and not f.ok and not enforced:
                parts.append(f"note, not in the verdict ({option}): {f.describe()}")
        if self.jerk_utilisation:
            per_axis = ", ".join(f"{name} {100 * r:.0f} %" for name, r in self.jerk_utilisation.items())
            where = "in the verdict" if self.jerk_enforced else "not in the verdict"
            parts.append(f"jerk of max_jerk ({where}): {per_axis}")
        return "; ".join(parts)

    def _coverage_text(self) -> str:
        problems = []
        if self.block_ends == 0 and self.blocks:
            problems.append("the source programs no block end")
        if not self.start_ok and self.block_ends:
            problems.append(f"first block not at the start pose (source line {self.start_line})")
        if self.unreached_line:
            problems.append(f"{self.ends_reached} of {self.block_ends} block ends reached, first not "
                            f"reached: source line {self.unreached_line}")
        if not self.final_ok and self.block_ends:
            problems.append(f"last block not at the final pose (source line {self.final_line})")
        if not problems:
            return f"coverage: all {self.block_ends} block ends reached"
        return "coverage FAIL: " + ", ".join(problems)

    def _timing_text(self) -> str:
        head = "time" if self.timing_ok else "time FAIL:"
        if self.time_law == "optimal":
            return (f"{head} {self.time_s:.3f} s (time law optimal: at least {self.planned_s:.3f} s, the programmed "
                    f"path over its feeds, allowed {self.time_tol_s:.2g} s less)")
        return (f"{head} {self.time_s:.3f} s (planned {self.planned_s:.3f} s at ipo {self.ipo_s:g} s, "
                f"difference {self.time_s - self.planned_s:.3g} s, allowed {self.time_tol_s:.2g} s)")

    def _events_text(self) -> str:
        if self.events_ok:
            return f"events: {self.events} match"
        return f"events FAIL: {self.event_mismatch}"


def verify(joint_path: str | Path, source_path: str | Path, machine: Machine, verdict: Verdict | None = None,
           warn: Callable[[str], None] | None = None, dialect: str | Dialect | None = None,
           inputs: InputOptions | None = None, record: Recording | None = None,
           accelerations: bool = True, status: StatusTable | None = None,
           interpolation: str = "model", jerks: bool = False) -> VerifyResult:
    """Check the joint program at ``joint_path`` against the program in ``source_path``: path,
    coverage of the block ends, program time and pass-through events (see the module docstring).

    ``verdict``: the path tolerances (default: the machine's). ``dialect``: the joint program's
    dialect (a name or a Dialect); None detects it from the file's header
    (:func:`redundpost.dialects.detect`), falling back to the default dialect. ``record``: keeps
    the header, a decimated trace of every pose and the poses over tolerance for ``--html``.
    ``status``: fed the written blocks (FK side) and the programmed plan for ``--status``
    (:mod:`redundpost.quality.status`). ``interpolation``: ``"model"`` measures the motion the
    dialect's controller makes between the blocks (:meth:`Dialect.interpolation`: krl's spline,
    linuxcnc's blend), ``"chord"`` the joint-linear midpoints. ``accelerations`` / ``jerks``: those
    findings (the acceleration one with the rest at the end) fail the verdict, else they are
    reported only."""
    if interpolation not in MODELS:
        raise UsageError(f"--interpolation: one of {', '.join(MODELS)}, not {interpolation!r}")
    v = Verdict.from_machine(machine) if verdict is None else verdict
    tol_mm, tol_deg = v.path_tol_mm, v.path_tol_deg
    if isinstance(dialect, str):
        dialect = dialects.get(dialect)
    if dialect is None:
        dialect = dialects.detect(joint_path) or _not_a_joint_program(joint_path, source_path)
    header = dialect.read_header(joint_path)
    model = dialect.interpolation(joint_path) if interpolation == "model" else Chord()
    if record is not None:
        record.header = [value if not key else f"{key}: {value}" for key, value in header.items()]
    written_for = header.get("machine")
    if warn is not None and written_for is not None and written_for != machine.name:
        warn(f"{joint_path}: written for machine {written_for!r}, checked with {machine.name!r}")
    _check_frames(header, machine, joint_path)
    ipo_s = _header_ipo(header, joint_path, warn)
    # the time law the program was planned with: the optimal law (its timing checked by the tool's
    # speed, not re-planned), else its header's S-curve jerk, else trapezoids
    try:
        optimal = is_optimal_law(header.get("time law"))
    except ValueError as err:
        raise UsageError(f"{joint_path}: {err}") from None
    jerk = None if optimal else parse_time_law(header.get("time law"))
    if header.get("time law") and jerk is None and not optimal and warn is not None:
        warn(f"{joint_path}: unreadable time law {header.get('time law')!r} in the header; trapezoids assumed")
    law = TimeLaw.from_machine(machine, path_jerk=None) if jerk is None else \
        TimeLaw.from_machine(machine, path_jerk_mm_s3=jerk)
    prismatic = np.array([a.kind == "prismatic" for a in sorted(machine.axes, key=lambda a: a.q_index)])
    # a free-spin program (its header says orientation error axis) is checked on position + tool axis
    axis_only = "orientation error axis" in header.get("mode", "")
    inputs = inputs or InputOptions()  # the source's dialect detected once, for every read below
    inputs = replace(inputs, dialect=resolve_dialect(source_path, inputs.dialect))
    source = _source(source_path, warn, machine, inputs)
    # joint moves after Cartesian motion: from the written program's posture where each starts
    # (resolved below, before any check reads that far)
    resolved = Postures()
    tracker = PathTracker(expand_joint_moves(with_resolved(source(True), resolved), compiled_fk(machine).fk_batch,
                                             prismatic), tie_m=tol_mm * 1e-3, axis_only=axis_only,
                          tol_rad=math.radians(tol_deg))
    coverage = _Coverage(with_resolved(source(False), resolved), tol_mm * 1e-3, math.radians(tol_deg), axis_only)
    events = _Events(source(False))
    timer = _Timer()
    limits = _axis_limits(machine)
    ranges = _axis_ranges(machine)
    progress = ProgressCheck(tol_mm * 1e-3, math.radians(tol_deg))
    ipo_used = machine.ipo_s if ipo_s is None else ipo_s
    jerk_check, stop_check = _axis_dynamics(machine, ipo_used)
    caps = _feed_caps(header, joint_path)
    if inputs.dialect == "kukacnc" and any(
            isinstance(item, Segment) and from_solved_posture(item) for item in source(False)):
        # the optimal law retimes the motion before a move: its start found by the written joints, not the time
        written = (WrittenJointPostures if optimal else WrittenPostures)(dialect.read_runs(joint_path, machine),
                                                                         machine, ipo_used, str(source_path))
        for _ in sample(source(False), machine, ipo_s, caps=caps, postures=written, file=source_path, law=law):
            pass
        resolved.resolved.extend(written.resolved)
    plan, tool_speed, least_s = None, None, 0.0
    if optimal:  # the tool's speed against the programmed feeds, the program no shorter than the path over them
        bound, least_s = programmed_speeds(source(False), machine)
        tool_speed = ToolSpeedCheck(bound, tcp_rounding_m(machine))
    else:
        plan = PlanTiming(sample(source(False), machine, ipo_s, caps=caps, postures=Replay(resolved.resolved),
                                 file=source_path, law=law),
                          ipo_used, tol_mm * 1e-3, math.radians(tol_deg), axis_only)
    if status is not None:  # the programmed plan (no feed caps), sampled alongside: what the written line times are measured against
        status.ipo_s = ipo_used
        status.plan_alongside(sample(read_program(source_path, None, machine, inputs, runs=True), machine, ipo_s,
                                     postures=Replay(resolved.resolved, live=True), file=source_path, law=law),
                              caps or ())
    clock = np.zeros(3)  # the written time of the last block (s), its summed F rounding bound (s), blocks
    tcp_steps = TcpSteps(0.1 * tol_mm * 1e-3, 0.1 * math.radians(tol_deg), axis_only)
    worst = dict(pos=-1.0, pos_line=0, pos_src=0, ori=-1.0, ori_line=0, ori_src=0)
    counts = dict(blocks=0, mid=0, pos_over=0, ori_over=0)
    prev: tuple[np.ndarray, int] | None = None  # the last block before the chunk: values, line
    fk = compiled_fk(machine)
    prev_lo: int | None = None  # lo line of the previous chunk's last block
    clearance = ClearanceCheck(machine)  # the written poses' distances, the same model as convert's
    clock_prev = 0.0  # the written time of the previous chunk's last block, s
    runs = dialect.read_runs(joint_path, machine)
    chord = isinstance(model, Chord)
    S = 1 if chord else len(model.fractions)  # poses per move before its block
    for chunk in _chunks(runs if chord else modelled(runs, model), events, stop_check):
        dt = chunk.time_s
        dt_err, T, tau = _timed(dt, clock, ipo_used)
        timer.add(dt, dt_err)
        block_lines = chunk.line
        limits.feed(chunk.values, dt, dt_err, block_lines)
        jerk_check.feed(chunk.values, dt, dt_err, block_lines)
        stop_check.feed(chunk.values, dt, dt_err, block_lines)
        ranges.feed(chunk.values, block_lines)
        first_block = 0 if prev is None else S  # q: [S poses,] b0, S poses, b1, ...
        t_poses = None
        if chord:  # poses_in_path_order, from_output and the FK in one C call
            q, lines, p, R = fk.path_poses(chunk.values, block_lines, prev)
        else:  # the model's poses inside each move, then its block
            v = np.concatenate([chunk.between, chunk.values[:, None, :]], axis=1)
            lines = np.repeat(block_lines, S + 1)
            T0 = np.concatenate([[clock_prev], T[:-1]])
            t_poses = T0[:, None] + np.append(model.fractions, 1.0)[None, :] * (T - T0)[:, None]
            v, lines, t_poses = v.reshape(-1, v.shape[2])[S - first_block:], lines[S - first_block:], \
                t_poses.reshape(-1)[S - first_block:]
            q = machine.from_output(v)
            p, R = fk.fk_batch(q)
            clock_prev = float(T[-1])
        counts["blocks"] += len(chunk)
        counts["mid"] += len(q) - len(chunk)
        prev = (chunk.values[-1], int(block_lines[-1]))
        p_blocks = np.ascontiguousarray(p[first_block::S + 1])
        R_blocks = np.ascontiguousarray(R[first_block::S + 1])
        b_lo, b_hi = coverage.feed(p_blocks, R_blocks, block_lines)
        if coverage.start_miss is not None:  # every distance would be measured from the wrong place: stop
            break
        # per pose the segments it lies between: a block those of its own move, a pose inside a
        # move from the start of the move before it to the end of the move after it
        lo = np.repeat(np.concatenate([[b_lo[0] if prev_lo is None else prev_lo], b_lo[:-1]]), S + 1)
        hi = np.repeat(b_hi, S + 1)
        lo[S::S + 1] = b_lo
        if prev_lo is None:
            lo, hi = lo[S:], hi[S:]
        prev_lo = int(b_lo[-1])
        dpos, drot, loc = tracker.locate_rows(p, R, lo, hi, slice(first_block, None, S + 1))  # loc: the blocks'
        progress.feed_rows(loc, block_lines)
        if plan is not None:
            plan.feed(T, tau, p_blocks, R_blocks, block_lines)
        else:
            tool_speed.feed(p_blocks, dt, dt_err, block_lines, b_lo, b_hi)
        pos_mm = dpos * 1000.0
        ori_deg = np.degrees(drot)
        counts["pos_over"] += int(np.count_nonzero(pos_mm > tol_mm))
        counts["ori_over"] += int(np.count_nonzero(ori_deg > tol_deg))
        # blocks and the poses between them, each at the time of the block it moves to, by its source line
        per_line = clearance.add(q, np.repeat(T, S + 1)[S - first_block:], hi)
        if record is not None:
            record.add_clearance(hi, per_line)
        if status is not None:  # per source line: the segment a block lies on, off the path the one it moves to
            rows = slice(first_block, None, S + 1)
            on_path = (pos_mm[rows] <= tol_mm) & (ori_deg[rows] <= tol_deg)
            status.feed(q[rows], T, np.where(on_path, loc.line, b_hi), block_lines,
                        moving=tcp_steps.moving(p[rows], R[rows]), clearance=per_line)
        if record is not None:
            record.add_poses(T, q, p, lines, hi, pos_mm, ori_deg, tol_mm, tol_deg, t_poses)
        k = int(np.argmax(pos_mm))
        if pos_mm[k] > worst["pos"]:
            worst.update(pos=float(pos_mm[k]), pos_line=int(lines[k]), pos_src=int(hi[k]))
        k = int(np.argmax(ori_deg))
        if ori_deg[k] > worst["ori"]:
            worst.update(ori=float(ori_deg[k]), ori_line=int(lines[k]), ori_src=int(hi[k]))
    if status is not None:
        status.finish()
    coverage.finish()
    stop_check.finish()
    events.finish()
    if plan is not None:
        plan.finish()
    planned = plan.planned_end if plan is not None else least_s
    time_tol = max(TIME_REL_FLOOR * planned, timer.bound_s + 4 * timer.n * _EPS * max(planned, timer.total_s))
    return VerifyResult(str(joint_path), str(source_path), counts["blocks"], counts["mid"],
                        max(worst["pos"], 0.0), worst["pos_line"], worst["pos_src"],
                        max(worst["ori"], 0.0), worst["ori_line"], worst["ori_src"], tol_mm, tol_deg,
                        counts["pos_over"], counts["ori_over"],
                        block_ends=coverage.total, ends_reached=coverage.reached,
                        unreached_line=coverage.unreached_line, start_ok=coverage.start_ok,
                        start_line=coverage.start_line, final_ok=coverage.final_ok,
                        final_line=coverage.final_line,
                        time_s=timer.total_s, planned_s=planned, time_tol_s=time_tol,
                        ipo_s=machine.ipo_s if ipo_s is None else ipo_s,
                        events=events.matched, source_events=events.source_count,
                        event_mismatch=events.mismatch, event_line=events.joint_line,
                        event_source_line=events.source_line,
                        speed=limits.speed, acceleration=limits.acc if limits.amax is not None else None,
                        acceleration_enforced=accelerations, stop=stop_check.finding, halts=stop_check.halts,
                        jerk=jerk_check.finding,
                        jerk_enforced=jerks, jerk_utilisation=jerk_check.utilisation(),
                        progress=progress.finding,
                        block_timing=plan.finding if plan is not None else tool_speed.finding,
                        axis_range=ranges.finding, time_law="optimal" if optimal else "planned",
                        tool_speed_ratio_max=tool_speed.max_ratio if tool_speed is not None else 0.0,
                        speed_ratio_max=limits.max_ratio, interpolation=model.describe(),
                        clearance=clearance.as_dict(),
                        start_miss=None if coverage.start_miss is None else
                        (coverage.start_miss[0] * 1000.0, math.degrees(coverage.start_miss[1])))


class WrittenPostures(Postures):
    """Where a joint move after Cartesian motion starts, for verify (which does not solve): the
    written program's own block at the planned start time of the move (see the module docstring).

    ``runs``: the joint program's items (:meth:`Dialect.read_runs`), read once, forward, as the
    moves come in program order."""

    def __init__(self, runs: Iterator[JointRun | PassThrough], machine: Machine, ipo_s: float,
                 file: str = "<input>") -> None:
        super().__init__()
        self._file = file
        self._runs = (r for r in runs if isinstance(r, JointRun) and len(r))
        self._m = machine
        self._ipo = ipo_s
        self._clock = 0.0  # written time (s) of the last block read
        self._last: tuple[float, np.ndarray] | None = None  # that block: its time and values
        self._run: JointRun | None = None
        self._times = np.zeros(0)
        self._row = 0

    def start_of(self, seg: Segment, t_s: float) -> np.ndarray:
        best: tuple[float, np.ndarray] | None = None
        while True:
            if self._last is not None:
                t, values = self._last
                if best is None or abs(t - t_s) < abs(best[0] - t_s):
                    best = (t, values)
                if t > t_s + self._ipo:
                    break
            if not self._next():
                break
        if best is None or abs(best[0] - t_s) > 0.5 * self._ipo:
            raise GcodeError(f"the joint move (#MCS) after Cartesian motion starts from the posture the conversion "
                             f"reached at t = {t_s:.6f} s, and the joint program has no block within half an "
                             f"IPO cycle of that time (verify takes that posture from the written program)",
                             self._file, seg.line, seg.column)
        return self._m.from_output(best[1])

    def _next(self) -> bool:
        """Read the next written block into ``_last``; False at the end of the program."""
        while self._run is None or self._row >= len(self._run):
            self._run = next(self._runs, None)
            if self._run is None:
                return False
            dt = np.where(np.isfinite(self._run.time_s), self._run.time_s, 0.0)
            self._times = self._clock + np.cumsum(dt)
            self._row = 0
        self._last = (float(self._times[self._row]), self._run.values[self._row].copy())
        self._clock = self._last[0]
        self._row += 1
        return True


class WrittenJointPostures(WrittenPostures):
    """Where a joint move after Cartesian motion starts in a program of the optimal law, whose
    block times verify cannot plan (the law retimes the Cartesian motion before the move): the
    written program's own block where the straight joint-space line of the move begins. Forward
    to the first block at the move's programmed joints q1 (its named axes within the written
    rounding of their values), then back while each block before lies on the line from the block
    before it to q1 (every axis within three times its last written digit, :data:`DECIMALS`: the
    three blocks' rounding and that of the share along the line): the Cartesian motion before the
    move leaves that line, by more than that at its last step (a step shorter than that is the
    posture within the written rounding). The
    blocks since the last move's arrival are held (at most :data:`HELD_BLOCKS`)."""

    HELD_BLOCKS = 1 << 18

    def __init__(self, runs: Iterator[JointRun | PassThrough], machine: Machine, ipo_s: float,
                 file: str = "<input>") -> None:
        super().__init__(runs, machine, ipo_s, file)
        self._held: deque[np.ndarray] = deque(maxlen=self.HELD_BLOCKS)
        self._tol = np.array([10.0 ** -DECIMALS[a.kind] for a in machine.axes])  # output units

    def start_of(self, seg: Segment, t_s: float) -> np.ndarray:
        target = np.asarray(seg.q_end, dtype=float)
        named = np.isfinite(target)[self._m.output_index]  # the move's programmed axes, output order
        want = self._m.to_output(np.where(np.isnan(target), 0.0, target))
        while True:
            if self._last is not None and (not self._held or self._held[-1] is not self._last[1]):
                self._held.append(self._last[1])
            if self._held and np.all(np.abs(self._held[-1][named] - want[named]) <= 0.5 * self._tol[named]):
                break
            if not self._next():
                raise GcodeError("the joint move (#MCS) after Cartesian motion starts from the posture the "
                                 "conversion reached, and the joint program never reaches the move's programmed "
                                 "joints (verify takes that posture from the written program)",
                                 self._file, seg.line, seg.column)
        held = list(self._held)
        q1 = held[-1]
        k = len(held) - 1
        while k > 0:  # is block k on the line from block k - 1 to q1?
            r0, r1 = held[k - 1] - q1, held[k] - q1
            a = int(np.argmax(np.abs(r0) / self._tol))
            f = r1[a] / r0[a] if r0[a] != 0.0 else 0.0
            if not (-1e-9 <= f <= 1.0 + 1e-9) or np.any(np.abs(r1 - f * r0) > 3.0 * self._tol):
                break
            k -= 1
        self._held.clear()
        self._held.append(q1)  # the next move may start where this one arrives
        return self._m.from_output(held[k])


def _source(path: str | Path, warn: Callable[[str], None] | None, machine: Machine,
            inputs: InputOptions | None) -> Callable[[bool], Iterator[Segment | Event | Moves]]:
    """``source(first)``: an iterator over the source's items for one check (``first``: the one
    whose read warns). A source under :data:`SHARED_MAX_BYTES` is read once, lazily, as the first
    check asks for each item, and its items kept for the others (the checks move along the source
    together; an error surfaces where the first of them reaches it, as with one read each); a
    larger one is read by each check on its own, so memory stays flat in program length."""
    try:
        shared = Path(path).stat().st_size < SHARED_MAX_BYTES
    except OSError:
        shared = False  # the reader says why it cannot be read
    if not shared:
        return lambda first: read_program(path, warn if first else None, machine, inputs, runs=True)
    items = _Shared(read_program(path, warn, machine, inputs, runs=True))
    return lambda first: iter(items)


class _Shared:
    """The items of one iterator, read on demand and kept, for any number of readers."""

    def __init__(self, items: Iterator) -> None:
        self._source = iter(items)
        self._items: list = []
        self._error: BaseException | None = None
        self._done = False

    def __iter__(self) -> Iterator:
        i = 0
        while True:
            if i < len(self._items):
                yield self._items[i]
                i += 1
                continue
            if self._error is not None:
                raise self._error
            if self._done:
                return
            try:
                self._items.append(next(self._source))
            except StopIteration:
                self._done = True
            except BaseException as err:  # every reader that gets this far meets the same error
                self._error = err
                raise


def programmed_speeds(items: Iterator[Segment | Event | Moves], machine: Machine) -> tuple[SpeedTable, float]:
    """Per source line the tool's programmed speed (m/s: a feed move's F, a G93 move's length over
    its time, a rapid's ``[path] rapid_speed_mm_s``, 0 for a dwell or the start; the largest of a
    line's moves; a joint move's line infinity: not bounded), and the least time the program takes at them (s): its
    path's length over those speeds plus its dwells (a move whose start only the solver knows,
    after a joint move from the solved posture, adds no length). The speeds are kept in arrays
    (16 bytes a line), a line's moves in a row merged as they come."""
    lines, speeds = array("q"), array("d")

    def bound(line: int, v: float) -> None:
        if lines and lines[-1] == line:
            speeds[-1] = max(speeds[-1], v)
        else:
            lines.append(line)
            speeds.append(max(0.0, v))

    least = 0.0
    for seg in expand(items):
        if not isinstance(seg, Segment):
            continue
        if seg.kind == "joint":  # joint-interpolated: no tool speed programmed
            bound(seg.line, math.inf)
            continue
        length = segment_length(seg) if seg.kind in ("line", "arc", "rapid") else 0.0
        if not math.isfinite(length):  # its start only the solver knows (after a joint move from the
            length = 0.0  # solved posture): it adds nothing to the least time
        if seg.kind == "dwell":
            v, t = 0.0, seg.duration or 0.0
        elif seg.kind == "start":
            v, t = 0.0, 0.0
        elif seg.kind == "rapid":
            v = machine.defaults.path.rapid_speed
            t = length / v
        elif seg.duration is not None:  # G93: the block's programmed time
            v, t = (length / seg.duration if seg.duration > 0 else math.inf), seg.duration
        elif seg.feed is not None and seg.feed > 0:
            v, t = seg.feed, length / seg.feed
        else:
            v, t = math.inf, 0.0
        bound(seg.line, v)
        least += t
    return SpeedTable.collected(np.frombuffer(lines, dtype=np.int64), np.frombuffer(speeds, dtype=float)), least


def tcp_rounding_m(machine: Machine) -> float:
    """An upper bound (m) of how far the written rounding of the joint values (half the last
    written digit: :data:`DECIMALS`) moves the tool tip: per axis its rounding in SI times the
    longest the tip can be from that axis (a prismatic axis: 1), bounded along the chain by the
    triangle inequality: the joint placements after it, the TCP frame's placement and the ranges of
    the prismatic axes after it."""
    model = machine.model
    frame = model.frames[machine.tcp_fid]
    parent = int(frame.parentJoint if hasattr(type(frame), "parentJoint") else frame.parent)
    chain = []
    j = parent
    while j > 0:
        chain.append(j)
        j = int(model.parents[j])
    chain.reverse()  # root to tip
    reach = {}
    tail = float(np.linalg.norm(frame.placement.translation))
    for j in reversed(chain):
        reach[j] = tail
        tail += float(np.linalg.norm(model.jointPlacements[j].translation))
        iq = model.joints[j].idx_q
        if iq >= 0 and model.joints[j].shortname().startswith("JointModelP"):
            tail += float(max(abs(model.lowerPositionLimit[iq]), abs(model.upperPositionLimit[iq])))
    by_q = {int(model.joints[j].idx_q): j for j in chain}
    eps = 0.0
    for a in machine.axes:
        h = 0.5 * 10.0 ** -DECIMALS[a.kind] / abs(a.scale)  # SI: m or rad
        j = by_q.get(int(a.q_index))
        if j is None:
            continue
        eps += h * (1.0 if a.kind == "prismatic" else reach[j])
    return eps


def _axis_limits(machine: Machine) -> AxisLimitCheck:
    """Speed (and, where the machine has them, acceleration) limits of the output axes in output
    units (the machine's ``max_speed``, ``max_acceleration``); the rounding of a written value from
    the dialect contract's decimals."""
    axes = machine.axes
    max_acc = np.array([a.max_acc * a.scale for a in axes])
    return AxisLimitCheck([a.name for a in axes], [a.unit for a in axes],
                          np.array([a.max_speed * a.scale for a in axes]),
                          np.array([0.5 * 10.0 ** -DECIMALS[a.kind] for a in axes]), max_acc)


def _axis_dynamics(machine: Machine, ipo_s: float) -> tuple[AxisJerkCheck, StopCheck]:
    """The jerk check (the machine's ``max_jerk``) and the rest-at-the-end check (its
    ``max_acceleration`` over one IPO cycle ``ipo_s``) of the output axes, in output units."""
    axes = machine.axes
    names, units = [a.name for a in axes], [a.unit for a in axes]
    vmax = np.array([a.max_speed * a.scale for a in axes])
    h = np.array([0.5 * 10.0 ** -DECIMALS[a.kind] for a in axes])
    return (AxisJerkCheck(names, units, vmax, h, np.array([a.jerk_limit * a.scale for a in axes])),
            StopCheck(names, units, vmax, h, np.array([a.max_acc * a.scale for a in axes]), ipo_s))


def _timed(dt: np.ndarray, clock: np.ndarray, ipo_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rounding bounds ``dt_err`` (s) of a chunk's block times ``dt`` (s; NaN: none), and
    their written times ``T`` and allowances ``tau`` (s) after the blocks ``clock`` =
    [T, bound, count] (updated): :func:`_block_times` and :func:`_clock`, in one C pass."""
    k = len(dt)
    err, T, tau = np.empty(k), np.empty(k), np.empty(k)
    _block_clock(np.ascontiguousarray(dt, dtype=float), k, 60.0 * F_HALF_DIGIT, F_HALF_DIGIT, ipo_s, _EPS,
                 TIME_REL_FLOOR, clock, err, T, tau)
    return err, T, tau


def _axis_ranges(machine: Machine) -> AxisRangeCheck:
    """The output axes' ranges in output units (``Machine.to_output`` of the joints' lower and
    upper limits: offset + sign * scale * q) with the rounding of a written value."""
    axes = machine.axes
    ends = np.array([[a.offset + a.sign * a.scale * a.lower, a.offset + a.sign * a.scale * a.upper] for a in axes])
    return AxisRangeCheck([a.name for a in axes], [a.unit for a in axes], ends.min(axis=1), ends.max(axis=1),
                          np.array([0.5 * 10.0 ** -DECIMALS[a.kind] for a in axes]))


def _block_times(chunk: JointRun) -> tuple[np.ndarray, np.ndarray]:
    """Block times (s; nan for a block without time, the start rapid) and their rounding bounds
    (s) from the F rounding (module docstring, timing); the numpy statement of :func:`_timed`'s."""
    dt = chunk.time_s
    f = 60.0 / np.where(np.isfinite(dt), dt, 1.0)
    h = F_HALF_DIGIT
    err = np.where(np.isfinite(dt), 60.0 * h / (f * np.maximum(f - h, h)), 0.0)
    return dt, err


def _clock(clock: dict, dt: np.ndarray, dt_err: np.ndarray, ipo_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Written times of the blocks (s, the first block at 0) and their allowances ``tau`` (s): one
    IPO cycle, the summed F rounding bounds, float rounding of the sum and TIME_REL_FLOOR. The
    numpy statement of what :func:`_timed` computes (``clock``: dict T, bound, n; the tests)."""
    d = np.where(np.isfinite(dt), dt, 0.0)
    T = clock["T"] + np.cumsum(d)
    bound = clock["bound"] + np.cumsum(dt_err)
    n = clock["n"] + np.arange(1, len(d) + 1)
    clock.update(T=float(T[-1]), bound=float(bound[-1]), n=int(n[-1]))
    tau = ipo_s + bound + 4 * n * _EPS * T + TIME_REL_FLOOR * T
    return T, tau


_FRAME_OPTIONS = (("tool", "--tool"), ("base", "--base"))


def _not_a_joint_program(joint_path: str | Path, source_path: str | Path) -> Dialect:
    """The default dialect for a file no dialect's header detects, when the reader will say what
    is wrong with it (it cannot be read, is no regular file, is empty or starts with a line over
    the limit); any other such file is no joint program redundpost wrote: refused, saying which
    argument is which (a Cartesian program given as OUT is the likely mistake)."""
    try:
        regular = stat.S_ISREG(os.stat(joint_path).st_mode)
        head = list(bounded_lines(joint_path, 2)) if regular else []
    except OSError:
        return dialects.get(dialects.DEFAULT)
    if not head or any(len(line) > MAX_LINE_BYTES for line in head):  # empty, or a line the reader refuses
        return dialects.get(dialects.DEFAULT)
    raise UsageError(f"{joint_path}: not a joint program written by redundpost (no dialect's header in its first "
                     f"lines): verify takes the written joint program as OUT and its source with --against "
                     f"(here {source_path}); --dialect NAME reads a file whose header was removed")


def header_setup(joint_path: str | Path, dialect: str | Dialect | None = None) -> dict[str, str]:
    """What the header of the joint program at ``joint_path`` records of the run's setup: the
    ``--tool`` / ``--base`` values (``"X,Y,Z,A,B,C"``) by key ``"tool"`` / ``"base"``, the
    machine's name by ``"machine"`` and the ``cell`` field as written by ``"cell"`` (absent: not recorded; an unreadable file gives none, its
    error is verify's). ``dialect`` as for :func:`verify`."""
    if isinstance(dialect, str):
        dialect = dialects.get(dialect)
    if dialect is None:
        dialect = dialects.detect(joint_path) or dialects.get(dialects.DEFAULT)
    try:
        header = dialect.read_header(joint_path)
    except (OSError, GcodeError, UnicodeDecodeError):
        return {}
    found = {key: parse_frame(header.get(key), option) for key, option in _FRAME_OPTIONS}
    found["machine"] = header.get("machine")
    found["cell"] = header.get("cell")  # --cell: "sha256 DIGEST --cell PATH" (dialects.base.parse_cell_field)
    return {key: value for key, value in found.items() if value is not None}


def _check_frames(header: dict[str, str], machine: Machine, joint_path: str | Path) -> None:
    """The machine's TCP and program frame where the header's ``tool`` / ``base`` put them
    (module docstring, Frames); UsageError naming both otherwise."""
    from redundpost.machine.model import parse_xyzabc, xyzabc_text

    for key, option in _FRAME_OPTIONS:
        text = header.get(key)
        if text is None:
            continue
        value = parse_frame(text, option)
        if value is None:
            raise UsageError(f"{joint_path}: unreadable {key} in the header '({key}: {text})'")
        if not machine.same_frame(key, parse_xyzabc(value, f"the header's {key}")):
            have = getattr(machine, key)
            raise UsageError(f"{joint_path}: converted with {option} {value} (its header), checked with {key} "
                             f"{'none' if have is None else xyzabc_text(tuple(round(v, 6) for v in have))}: "
                             f"give the same {option} or none (verify then takes the header's)")


def _feed_caps(header: dict[str, str], joint_path: str | Path) -> dict[int, tuple[float, float, float]] | None:
    """The feed caps convert planned with (its header's ``feed caps``), None where it held nothing
    back; the program is planned with the same caps, not solved again."""
    try:
        caps = parse_feed_caps(header)
    except ValueError as err:
        raise UsageError(f"{joint_path}: {err}") from None
    if caps is None and header.get("feed limits"):
        raise UsageError(f"{joint_path}: the header says the feed was held back ({header['feed limits']}) but "
                         "gives no feed caps (a program written by an older redundpost): convert it again")
    return caps


def _header_ipo(header: dict[str, str], joint_path: str | Path, warn: Callable[[str], None] | None) -> float | None:
    """The IPO clock of the header's ``ipo`` field, s; None without one (or unreadable)."""
    text = header.get("ipo")
    value = parse_ipo(text)
    if text is not None and value is None and warn is not None:
        warn(f"{joint_path}: cannot read the IPO clock from the header '(ipo: {text})'; "
             "timing checked at the machine's")
    return value


class _Timer:
    """Sum of the G1 block times and of their bounds from the F rounding (module docstring)."""

    def __init__(self) -> None:
        self.total_s = 0.0
        self.bound_s = 0.0
        self.n = 0

    def add(self, dt: np.ndarray, dt_err: np.ndarray) -> None:
        """A chunk's block times and their bounds (:func:`_block_times`; NaN: no time): the
        times summed exactly rounded (math.fsum, in C), the bounds of the timed blocks by numpy."""
        timed = np.isfinite(dt)
        n = int(np.count_nonzero(timed))
        if not n:
            return
        self.total_s += float(_fsum_finite(np.ascontiguousarray(dt, dtype=float), len(dt)))
        self.bound_s += float(np.sum(dt_err[timed]))
        self.n += n


def _end_min(seg: Segment, tol_m: float) -> float:
    """The path length (m) the blocks must travel from the end before ``seg`` before they reach
    its end: an arc passes its own end point before it ends when it is closed (start = end) or
    turns more than once, at most one turn (at least 2 pi r) before; half a turn less its length,
    less 4 tolerances (the blocks may stand a tolerance before or after either end), leaves the
    chords of a written arc room to be shorter than the arc. Other segments: 0 (a line reaches its
    end only at its end)."""
    if seg.kind != "arc" or seg.center is None:
        return 0.0
    n = seg.normal
    u, v = [k for k in range(3) if k != n]
    c = seg.center
    r = min(math.hypot(seg.start[u] - c[u], seg.start[v] - c[v]), math.hypot(seg.end[u] - c[u], seg.end[v] - c[v]))
    return max(0.0, segment_length(seg) - math.pi * r - 4.0 * tol_m)


class _Coverage:
    """The cursor over the programmed block ends (module docstring); holds the pending ends of the
    source item it last read (one for a Segment, a whole run for a Moves item: the source is read
    item by item exactly when the cursor needs the next end, as with one end at a time)."""

    def __init__(self, items: Iterator[Segment | Event | Moves], tol_m: float, tol_rad: float,
                 axis_only: bool = False) -> None:
        self.items = iter(items)
        self.axis_only = axis_only
        self.tol_m, self.tol_rad = tol_m, tol_rad
        self._lines = np.zeros(0, np.int64)  # pending ends: source lines and poses (m, rad)
        self._poses = np.zeros((0, 6))
        self._min = np.zeros(0)  # per pending end the travel (m) before it can be reached (_end_min)
        self._travel = np.zeros(1)  # the blocks' travel since the last end reached, at the cursor block
        self._carry = 0.0  # that travel at the last block fed (m)
        self._k = 0  # the next end is row _k of the pending ones
        self.total = 0  # ends pulled from the source so far
        self.last_end: tuple[int, np.ndarray] | None = None  # the last end pulled: line, pose
        self._pull()
        self.reached = 0
        self.blocks = 0  # joint blocks seen
        self.start_ok = False
        self.start_line = self.next_line if self.has_next else 0
        self.final_ok = False
        self.final_line = 0
        self.unreached_line = 0
        self.last_block: tuple[np.ndarray, np.ndarray] | None = None
        self.prev_line = self.start_line  # source line of the last block end reached
        self._io = np.zeros(6, np.int64)
        self.start_miss: tuple[float, float] | None = None  # the first block off the start: (m, rad) from it
        self._own_before = self.start_line  # the last block's own lo (the end before the first it reached)
        self._spread_before = 0  # whether it reached ends at more than one place
        self._anchor = np.zeros(3)  # the first end the block at the cursor reached: its position, m

    @property
    def has_next(self) -> bool:
        return self._k < len(self._lines)

    @property
    def next_line(self) -> int:
        return int(self._lines[self._k])

    def _pull(self) -> None:
        """The ends of the next source item that has any (none left: no next end)."""
        for item in self.items:
            if isinstance(item, Moves):
                if not len(item):
                    continue
                lines, poses = np.asarray(item.line, np.int64), np.asarray(item.end, dtype=float)
                least = np.zeros(len(lines))  # straight moves: a line passes its end only at its end
            elif isinstance(item, Segment):
                lines, poses = np.array([item.line], np.int64), np.array([item.end], dtype=float)
                least = np.array([_end_min(item, self.tol_m)])
            else:
                continue
            self._lines, self._poses, self._k = lines, np.ascontiguousarray(poses), 0
            self._min = least
            self.total += len(lines)
            self.last_end = (int(lines[-1]), poses[-1])
            return
        self._lines, self._poses, self._k = np.zeros(0, np.int64), np.zeros((0, 6)), 0
        self._min = np.zeros(0)

    def _match(self, p: np.ndarray, R: np.ndarray, end: tuple[int, np.ndarray]) -> np.ndarray:
        return ((np.linalg.norm(p - end[1][:3], axis=1) <= self.tol_m)
                & (orientation_angle(np.swapaxes(R, 1, 2) @ abc_to_matrix(*end[1][3:]), self.axis_only)
                   <= self.tol_rad))

    def feed(self, p: np.ndarray, R: np.ndarray, lines: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Block poses (k, 3) m, (k, 3, 3), in file order. Returns, per block, the source lines
        (lo, hi) of the programmed segments it lies between: from the last block end reached
        before it to the end it moves towards (the path check measures it against those). The
        cursor runs over the pending ends in C (rp_cover: the first block at or after the cursor
        within tolerance of the next end, or whose chord from the block before passes within it,
        where the density merged blocks shorter than the IPO clock; the same block may reach
        several ends). A first block not at the start pose sets ``start_miss``."""
        n = len(p)
        lo, hi = np.empty(n, np.int64), np.empty(n, np.int64)
        io = self._io
        start = self._poses[self._k].copy() if n and self.blocks == 0 and self.has_next else None
        # i: the block the cursor stands at; done: blocks with lines; the chord from the block
        # before the chunk into its first block may reach an end
        io[0], io[1], io[2], io[5] = 0, 0, self.prev_line, int(self.last_block is not None)
        prev_p, prev_R = self.last_block if self.last_block is not None else (np.zeros(3), np.eye(3))
        prev_p, prev_R = np.ascontiguousarray(prev_p, dtype=float), np.ascontiguousarray(prev_R, dtype=float)
        spread = np.zeros(n, np.int64)
        if n:  # the travel since the last end reached, at the chunk's first block
            self._travel[0] = self._carry + (float(np.linalg.norm(p[0] - prev_p)) if self.last_block is not None else 0.0)
        while self.has_next and io[0] < n:
            k0 = self._k
            pending = len(self._lines) - k0
            _cover(p, R, n, self._lines[k0:], self._poses[k0:], pending, self.tol_m, self.tol_rad,
                   int(self.axis_only), io, lo, hi, prev_p, prev_R, int(self.last_block is not None), spread, self._anchor,
                   np.ascontiguousarray(self._min[k0:]), self._travel)
            matched = int(io[4])
            if matched and self.reached == 0:
                self.start_ok = self.blocks + int(io[3]) == 0
            self.reached += matched
            self._k += matched
            if matched < pending:
                break  # the next end is not reached in these blocks
            self._pull()  # the next end, as soon as the last pending one is reached
        if start is not None and not self.start_ok:  # the first block is not at the start pose: how far
            self.start_miss = (float(np.linalg.norm(p[0] - start[:3])),
                               float(orientation_angle((R[0].T @ abc_to_matrix(*start[3:]))[None], self.axis_only)[0]))
        done = int(io[1])
        self.prev_line = int(io[2])
        # blocks still on the way to the next end (or past the last one)
        lo[done:] = self.prev_line
        hi[done:] = self.next_line if self.has_next else self.prev_line
        # lo so far: per block the last end reached before the first it reaches. A block that
        # reaches ends at several places may stand up to the tolerance before the later ones, so
        # the block after it may still lie on a segment before them: that one is measured from
        # the segment the block before it lies on
        if n:
            own = lo.copy()
            before = np.concatenate([[self._own_before], own[:-1]])
            wide = np.concatenate([[self._spread_before], spread[:-1]]).astype(bool)
            lo = np.where(wide, np.minimum(before, own), own)
            self._own_before, self._spread_before = int(own[-1]), int(spread[-1])
        self.blocks += n
        if n:
            self.last_block = (p[-1].copy(), R[-1].copy())
            i = min(int(io[0]), n - 1)
            self._carry = float(self._travel[0] + np.linalg.norm(np.diff(p[i:], axis=0), axis=1).sum())
        return lo, hi

    def finish(self) -> None:
        """Count the ends never reached (keeping only the first and the last)."""
        if self.has_next:
            self.unreached_line = self.next_line
            while True:
                self._k = len(self._lines)
                self._pull()
                if not self.has_next:
                    break
        if self.last_end is not None:
            self.final_line = self.last_end[0]
            if self.last_block is not None:
                self.final_ok = bool(self._match(self.last_block[0][None], self.last_block[1][None],
                                                 self.last_end)[0])


def _norm_word(word: str) -> str:
    """``M03`` -> ``M3``, ``s18000.0`` -> ``S18000``, ``M6.10`` -> ``M6.1``."""
    letter, number = word[0].upper(), word[1:]
    try:
        value = float(number)
    except ValueError:
        return word.upper()
    return letter + (str(int(value)) if value.is_integer() else repr(value))


class _Events:
    """The joint program's M S T words against the source's M/S/T events, in order, streamed."""

    def __init__(self, items: Iterator[Segment | Event]) -> None:
        self.source = (e for e in items if isinstance(e, Event) and e.kind in ("M", "S", "T"))
        self.matched = 0
        self.source_count = 0
        self.source_ended = False  # the source has its own M2/M30
        self.mismatch = ""
        self.joint_line = 0
        self.source_line = 0

    def _pull(self) -> Event | None:
        ev = next(self.source, None)
        if ev is not None:
            self.source_count += 1
            if _norm_word(ev.text) in ("M2", "M30"):
                self.source_ended = True
        return ev

    def feed(self, item: PassThrough) -> None:
        for word in item.words:
            if self.mismatch:
                return
            ev = self._pull()
            w = _norm_word(word)
            if ev is None:
                if w == "M30" and not self.source_ended:
                    continue  # the program end the emitter adds (always the last line)
                self._fail(f"joint line {item.line} {word!r} is not in the source", item.line, 0)
            elif _norm_word(ev.text) != w:
                self._fail(f"joint line {item.line} {word!r} where source line {ev.line} has {ev.text!r}",
                           item.line, ev.line)
            else:
                self.matched += 1

    def _fail(self, text: str, joint_line: int, source_line: int) -> None:
        self.mismatch, self.joint_line, self.source_line = text, joint_line, source_line

    def finish(self) -> None:
        """Source events left over are missing from the joint program; count the rest."""
        ev = self._pull()
        if ev is not None and not self.mismatch:
            self._fail(f"source line {ev.line} {ev.text!r} missing from the joint program", 0, ev.line)
        while self._pull() is not None:
            pass


def _chunks(items: Iterator[JointRun | PassThrough], events: _Events,
            stops: StopCheck | None = None) -> Iterator[JointRun]:
    """Motion blocks in chunks of exactly _CHUNK (the last one shorter; the sums of block times
    are summed chunk by chunk, so the chunks do not depend on how the reader cut its runs);
    pass-through words go to ``events`` as they come, and a program stop among them
    (:func:`redundpost.program.is_stop`) to ``stops`` with the number of blocks before it."""
    held: list[JointRun] = []
    count = 0
    blocks = 0  # read so far
    for item in items:
        if isinstance(item, PassThrough):
            events.feed(item)
            if stops is not None:
                for word in map(_norm_word, item.words):
                    if is_stop(Event("M", word, item.line)):
                        stops.halt(blocks, word, item.line)
            continue
        blocks += len(item)
        while len(item):
            take = item[:_CHUNK - count]
            held.append(take)
            count += len(take)
            item = item[len(take):]
            if count == _CHUNK:
                yield JointRun.join(held)
                held, count = [], 0
    if held:
        yield JointRun.join(held)
