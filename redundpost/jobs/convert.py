"""The main job: a 6-axis Cartesian program in, a 7-axis joint program and its error report out.

parse -> interpret -> sample -> CLIK -> emit / report, streamed chunk by chunk. Outputs (program,
report, CSV) are written to temporary files beside their targets and renamed only when the whole
run succeeded, so a failure leaves nothing behind; the input is only read.

The emitted check (``report.emitted``) measures the written program itself: FK of the written,
rounded joint values at every block and at the joint-linear midpoint between consecutive blocks,
as distance to the programmed path of the source (:class:`redundpost.path.tracker.PathTracker`, the same
helper ``redundpost verify`` uses).
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from redundpost import __version__, signals
from redundpost import dialects, feedlimit, timeoptimal
from redundpost.dialects.base import (BlockWriter, Dialect, ProgramInfo, SiblingFiles, block_times, cell_field,
                                     limits_field, new_ticks, time_law_field)
from redundpost.dialects.density import Density, stop_rows
from redundpost.dialects.base import JointRun
from redundpost.dialects.interpolation import Chord, Interpolation, ModelStream
from redundpost.errors import MachineError, RedundpostError, SolverError, StdoutClosed, UsageError
from redundpost import files
from redundpost.files import PendingFile
from redundpost.inputs import tool_vector
from redundpost.machine.cell import load_cell
from redundpost.machine.model import Machine, load_machine, parse_xyzabc, xyzabc_text
from redundpost.machine.tables import GAIN_NAMES, TIME_LAWS
from redundpost.path.budget import Budget
from redundpost.path.tracker import PathTracker
from redundpost.path.joint_path import expand_joint_moves
from redundpost.path.postures import Postures, Replay, with_resolved
from redundpost.path.timelaw import TimeLaw
from redundpost.pipeline import InputOptions, read_program, sample, solve, with_rail_plan
from redundpost.program import Event, Moves, Segment
from redundpost.quality.trace import Recording
from redundpost.quality.status import PoseSteps, StatusSummary, StatusTable
from redundpost.quality.report import CsvWriter, ReportBuilder, write_json, write_plots
from redundpost.quality.clearance import ClearanceCheck
from redundpost.quality.verdict import Verdict
from redundpost.rotations import abc_to_matrix, orientation_angle
from redundpost.solver.clik import SolutionChunk
from redundpost.machine.chain import compiled_fk
from redundpost.solver.rail import RailStrategy
from redundpost.solver.railplan import RailPlan
from redundpost.solver.settings import ClikSettings


@dataclass(frozen=True)
class Outputs:
    """Files written beside the joint program (None: not written)."""

    report: Path | None = None  # JSON error report
    csv: Path | None = None  # per-sample time series
    plot: Path | None = None  # folder for the PNG plots
    html: Path | None = None  # the visual report (redundpost.quality.html)
    status: Path | None = None  # the per-line status table (redundpost.quality.status)


@dataclass(frozen=True)
class RunFrames:
    """The ``--tool``, ``--base`` and ``--cell`` a run was given (None: the machine file's), as the
    program's header records them for ``verify``."""

    tool: tuple[float, ...] | None = None  # X Y Z mm, A B C deg
    base: tuple[float, ...] | None = None  # the same
    cell: str | None = None  # the cell file's absolute path


@dataclass(frozen=True)
class ConvertSettings:
    """Everything a conversion needs, one settings object per stage (each checked when built)."""

    machine: Machine
    solver: ClikSettings
    density: Density
    verdict: Verdict
    law: TimeLaw  # the path's time law at the solver's IPO clock (trapezoid or S-curve blocks; no caps)
    time_law: str  # one of TIME_LAWS: the feed plan's blocks, or the time-optimal law on the joint path
    dialect: str = dialects.DEFAULT  # output dialect name
    outputs: Outputs = Outputs()
    inputs: InputOptions = InputOptions()  # input dialect, --start-from-home
    budget: Budget = Budget()  # longest planned motion and most IPO samples (path/budget.py)
    frames: RunFrames = RunFrames()  # --tool, --base, --cell as given, for the header

    @classmethod
    def build(cls, machine: str | Path | Machine = "kr500-rail", *, ipo_s: float | None = None,
              gains: str | np.ndarray | None = None, orientation_error: str | None = None,
              exact_tol_mm: float | None = None, allow_limits: bool = False, every: int | None = None,
              chord_tol_mm: float | None = None, min_block_s: float | None = None, dialect: str | None = None,
              path_tol_mm: float | None = None, path_tol_deg: float | None = None, report: Path | None = None,
              csv: Path | None = None, plot: Path | None = None, html: Path | None = None,
              status: Path | None = None, input_dialect: str = "auto",
              start_from_home: bool = False, tool: str | None = None, base: str | None = None,
              max_duration_s: float | None = None, max_blocks: int | None = None,
              rail: str | None = None, free_spin: bool = False, s_curve: bool = False,
              path_jerk_mm_s3: float | None = None, ijk_tool_vector: bool = False,
              spin_start_deg: float | None = None, block_delete: bool = False,
              cell: str | Path | None = None, time_law: str | None = None) -> "ConvertSettings":
        """The stages' settings from the machine's defaults and the CLI's flat options (units in
        the names; None: the machine's value; the density: the dialect's default, see
        :meth:`Density.for_dialect`). ``tool`` / ``base``: ``"X,Y,Z,A,B,C"`` (mm, deg) replacing
        the machine's tool and base frames, recorded in the program's header (given a loaded
        ``Machine``: the frames it was loaded with, checked against it); ``input_dialect``, ``start_from_home``: how the program
        is read (:class:`redundpost.pipeline.InputOptions`), with ``ijk_tool_vector`` and ``block_delete``. ``free_spin``:
        the orientation error form ``axis`` (the 5-D task of position and tool axis);
        ``spin_start_deg``: the start posture's spin about the tool axis (needs the spin free).
        ``s_curve`` / ``path_jerk_mm_s3``: the jerk-limited time law (:meth:`TimeLaw.from_machine`).
        ``cell``: a cell file (``--cell``) in place of the machine's ``[cell]`` obstacles.
        ``time_law``: ``trapezoid`` or ``optimal`` (:data:`redundpost.machine.tables.TIME_LAWS`; None: the
        machine file's ``[path] time_law``, or where that is left out the dialect's
        :attr:`~redundpost.dialects.base.Dialect.default_time_law`)."""
        if free_spin:
            if orientation_error not in (None, "axis"):
                raise UsageError(f"--free-spin and --orientation-error {orientation_error} exclude each other")
            orientation_error = "axis"
        m = machine if isinstance(machine, Machine) else load_machine(machine, tool, base, cell)
        if isinstance(machine, Machine) and cell is not None:
            m = replace(m, cell=m.cell.replaced_by(load_cell(cell)))
        d = dialect_for(m, dialect)  # an unknown name is refused here, before any work
        if time_law is not None and time_law not in TIME_LAWS:
            raise UsageError(f"--time-law: one of {', '.join(TIME_LAWS)}, not {time_law!r}")
        # a dialect whose controller joins the targets by a C2 spline needs a plan it can follow:
        # a trapezoid's acceleration steps leave the spline's path at the 12 ms floor
        # (under the optimal law the S-curve is its axis jerk limit: redundpost.path.jerk)
        law = TimeLaw.from_machine(m, ipo_s, s_curve=s_curve or d.smooth_time_law, path_jerk_mm_s3=path_jerk_mm_s3)
        verdict = Verdict.from_machine(m, path_tol_mm, path_tol_deg)
        frames = _run_frames(m, tool, base, None if isinstance(machine, Machine) or cell is None else cell)
        return cls(m,
                   ClikSettings.from_machine(m, gains=gains, exact_tol_mm=exact_tol_mm, ipo_s=ipo_s,
                                             orientation_error=orientation_error, allow_limits=allow_limits,
                                             rail=RailStrategy.default() if rail is None else rail,
                                             spin_start=None if spin_start_deg is None else math.radians(spin_start_deg)),
                   Density.for_dialect(d, m, verdict.path_tol_mm, every, chord_tol_mm, min_block_s, ipo_s),
                   verdict,
                   law,
                   time_law or m.defaults.path.time_law or d.default_time_law,
                   d.name,
                   Outputs(report, csv, plot, html, status),
                   InputOptions(input_dialect, start_from_home, ijk_tool_vector, block_delete),
                   Budget.from_options(max_duration_s, max_blocks),
                   frames)

    def with_outputs(self, **paths: Path | None) -> "ConvertSettings":
        return replace(self, outputs=replace(self.outputs, **paths))


def _run_frames(m: Machine, tool: str | None, base: str | None, cell: str | Path | None) -> RunFrames:
    """The ``--tool`` / ``--base`` / ``--cell`` of a run for its header; a tool or base that is not
    where the machine ``m`` has it (a machine loaded without it) is refused (UsageError): the header
    would name frames the program was not converted with."""
    given = {}
    for which, text, option in (("tool", tool, "--tool"), ("base", base, "--base")):
        if text is not None:
            given[which] = parse_xyzabc(text, option)
            if not m.same_frame(which, given[which]):
                raise UsageError(f"{option} {text}: machine {m.name} has another {which}; load it with that "
                                 f"{which} (load_machine(..., {which}=...)) or give the machine's name")
    return RunFrames(given.get("tool"), given.get("base"), None if cell is None else str(Path(cell).resolve()))


@dataclass
class ConvertResult:
    source: Path
    output: Path | None  # None when written to stdout
    report: dict[str, Any]
    ok: bool  # the verdict: within tolerance, stable, no limit reported
    problems: list[str] = field(default_factory=list)
    status: StatusSummary | None = None  # with --status: counts and the first warn / fail line


def default_output(src: Path, dialect: str = dialects.DEFAULT) -> Path:
    """The dialect's output name next to the input (``<stem>.joint.nc`` for rs274-named)."""
    return dialects.get(dialect).default_output(src)


class _Siblings(SiblingFiles):
    """More output files beside the program (krl's motion modules), pending with the others."""

    def __init__(self, src: Path, target: Path | None, outputs: "_Outputs", taken: list[Path]) -> None:
        self.src, self.target, self.outputs, self.taken = src, target, outputs, [p.resolve() for p in taken]

    def open(self, name: str) -> TextIO:
        assert self.target is not None
        path = self.target.parent / name
        if path.resolve() in self.taken or path.resolve() == self.src.resolve():
            raise UsageError(f"{path}: a file of the program would overwrite the input or another output")
        self.taken.append(path.resolve())
        return self.outputs.open(path)


def dialect_for(m: Machine, name: str | None) -> Dialect:
    """The output dialect ``name``, else the machine's ``[output] dialect``; checked against the
    machine (its axes, its ``[output.NAME]`` tables)."""
    known = dialects.names()
    output = m.defaults.output  # the machine file's [output] table
    unknown = [k for k in output.dialect_options if k not in known]
    if unknown:
        raise MachineError(f"[output.{unknown[0]}]: no such dialect (known: {', '.join(known)})", str(m.toml_path))
    if name is None and output.dialect not in known:
        raise MachineError(f"[output] dialect: unknown dialect {output.dialect!r} (known: {', '.join(known)})",
                           str(m.toml_path))
    d = dialects.get(name or output.dialect)
    d.check_machine(m)
    return d


def program_info(src: Path, m: Machine, s: ClikSettings, density: Density, path_tol_mm: float,
                 law: TimeLaw | None = None, time_law: str = "trapezoid",
                 frames: RunFrames = RunFrames()) -> ProgramInfo:
    """The run's facts for the dialect's header: tool version, source, machine, IPO clock, gains,
    mode, density, path tolerance, --allow-limits, the time law (``law``, ``time_law``; None: the
    machine file's trapezoids), --tool and --base when given (``frames``)."""
    law = TimeLaw.from_machine(m, s.ipo_s) if law is None else law
    mode = "clik" if s.tol_m is None else f"exact, tol {s.tol_m * 1e3:g} mm"
    return ProgramInfo(version=__version__, source=src.name, machine=m.name, ipo_s=s.ipo_s,
                       gains=tuple(zip(GAIN_NAMES, (float(k) for k in s.gains))), mode=mode,
                       orientation_error=_form_text(s), nullspace_gain=s.nullspace_gain,
                       density=density.describe(), path_tol_mm=path_tol_mm, limits=limits_field(s.allow_limits),
                       time_law=time_law_field(law.s_curve, m.defaults.path.path_jerk if law.path_jerk is None
                                               else law.path_jerk, time_law),
                       tool="" if frames.tool is None else xyzabc_text(frames.tool),
                       base="" if frames.base is None else xyzabc_text(frames.base))


def _form_text(s: ClikSettings) -> str:
    """The header's orientation error form; with --spin-start ``axis (spin start 30 deg)``, which
    ``verify`` reads back to plan the same feed caps."""
    if s.orientation_error == "axis" and s.spin_start is not None:
        return f"axis (spin start {math.degrees(s.spin_start):.10g} deg)"
    return s.orientation_error


class _EmittedCheck:
    """FK of the written blocks and of the motion between them (the dialect's interpolation
    model; the chord: the midpoints), against the programmed path."""

    def __init__(self, m: Machine, items: Iterator[Segment | Event | Moves], record: Recording | None = None,
                 verdict: Verdict | None = None, axis_only: bool = False, model: Interpolation | None = None,
                 stops_written: bool = False) -> None:
        self.m = m
        self.stops_written = stops_written  # the writer's stops are exact stops in the file (else blended)
        # a model other than the chord: the blocks go through its stream, measured as it completes them
        self.stream = None if model is None or isinstance(model, Chord) else ModelStream(model)
        self.t_last = 0.0  # the time of the last block measured, s
        self.record, self.verdict = record, verdict  # --html: the written poses for the page
        tie_m = None if verdict is None else verdict.path_tol_mm * 1e-3  # as verify's tracker
        self.ends = _LastPose(items)
        self.axis_only = axis_only
        tol_rad = None if verdict is None else math.radians(verdict.path_tol_deg)
        self.tracker = PathTracker(self.ends, tie_m=tie_m, axis_only=axis_only, tol_rad=tol_rad)
        self.prev: tuple[np.ndarray, int] | None = None  # the last block written: values, line
        self.pos_max = 0.0
        self.rot_max = 0.0
        self.pos_line = 0
        self.blocks = 0
        self.last_written: np.ndarray | None = None  # the last block given (dwells: a block written as it)

    def add(self, values: np.ndarray, lines: np.ndarray, t: np.ndarray, dts: np.ndarray | None = None,
            stops: np.ndarray | None = None) -> None:
        """Written blocks (k, axes) in output units, with their source lines, times (s), block
        times (s, as written) and the writer's stops (k,) bool."""
        if not len(values):
            return
        if self.stream is not None:
            k = len(values)
            first = self.prev is None and self.blocks == 0 and not self.stream.held
            rapid = np.zeros(k, bool)
            rapid[0] = first  # the approach: no modelled move into it
            stop = np.asarray(stops, bool).copy() if stops is not None and self.stops_written else np.zeros(k, bool)
            if self.stops_written:  # a block that does not move is a dwell (krl: WAIT SEC), at rest on both sides
                before = np.concatenate([values[:1] if self.last_written is None else self.last_written[None],
                                         values[:-1]])
                still = np.all(values == before, axis=1)
                stop |= still | np.append(still[1:], False)
            self.last_written = values[-1].copy()
            run = JointRun(np.asarray(lines, np.int64), np.zeros(k, np.int64), rapid, values,
                           np.asarray(t if dts is None else dts, dtype=float), stop)
            self._between(self.stream.feed(run), np.asarray(t, dtype=float))
            return
        # blocks and midpoints in path order, their joints and TCP poses: one compiled call
        # (poses_in_path_order, from_output and fk_batch, the same values)
        q, src, P, R = compiled_fk(self.m).path_poses(values, lines, self.prev)
        lines = np.asarray(lines, dtype=np.int64)
        before = np.concatenate([[lines[0] if self.prev is None else self.prev[1]], lines[:-1]])
        lo = np.repeat(before, 2)[1:] if self.prev is None else np.repeat(before, 2)  # aligned with src
        # each written pose is measured against the segments of the blocks it lies between
        dpos, drot = self.tracker.deviation_on_lines(P, R, lo, src)
        if self.record is not None and self.verdict is not None:
            self.record.add_poses(t, q, P, src, src, dpos * 1e3, np.degrees(drot), self.verdict.path_tol_mm,
                                  self.verdict.path_tol_deg)
        i = int(np.argmax(dpos))
        if dpos[i] > self.pos_max:
            self.pos_max, self.pos_line = float(dpos[i]), int(src[i])
        self.rot_max = max(self.rot_max, float(np.max(drot)))
        self.blocks += len(values)
        self.prev = (values[-1].copy(), int(lines[-1]))

    def _between(self, runs: list[JointRun], t: np.ndarray) -> None:
        """Measure the runs the model completed: per block its modelled poses, then the block."""
        for run in runs:
            k, S = len(run), run.between.shape[1]
            v = np.concatenate([run.between, run.values[:, None, :]], axis=1).reshape(-1, run.values.shape[1])
            src = np.repeat(run.line, S + 1)
            before = np.concatenate([[run.line[0] if self.prev is None else self.prev[1]], run.line[:-1]])
            lo = np.repeat(before, S + 1)
            lo[S::S + 1] = run.line
            T = self.t_last + np.cumsum(np.where(np.isfinite(run.time_s), run.time_s, 0.0))
            T0 = np.concatenate([[self.t_last], T[:-1]])
            tp = (T0[:, None] + np.append(self.stream.model.fractions, 1.0)[None, :] * (T - T0)[:, None]).reshape(-1)
            if self.prev is None:  # the program's first block has no move before it
                v, src, lo, tp = v[S:], src[S:], lo[S:], tp[S:]
            self.t_last = float(T[-1])
            self._measure(v, src, lo, T, tp)
            self.blocks += k
            self.prev = (run.values[-1].copy(), int(run.line[-1]))

    def _measure(self, poses: np.ndarray, src: np.ndarray, lo: np.ndarray, t: np.ndarray,
                 t_poses: np.ndarray | None) -> None:
        q = self.m.from_output(poses)
        P, R = compiled_fk(self.m).fk_batch(q)
        dpos, drot = self.tracker.deviation_on_lines(P, R, lo, src)
        if self.record is not None and self.verdict is not None:
            self.record.add_poses(t, q, P, src, src, dpos * 1e3, np.degrees(drot), self.verdict.path_tol_mm,
                                  self.verdict.path_tol_deg, t_poses)
        i = int(np.argmax(dpos))
        if dpos[i] > self.pos_max:
            self.pos_max, self.pos_line = float(dpos[i]), int(src[i])
        self.rot_max = max(self.rot_max, float(np.max(drot)))

    def finish(self) -> None:
        """The blocks the model still holds (the program's end is a rest)."""
        if self.stream is not None:
            self._between(self.stream.finish(), np.zeros(0))

    def end_deviation(self) -> tuple[float, float, int]:
        """Where the written program ends against the programmed end pose: (mm, deg, the last
        motion block's line), read independently of the time law (the program read through to its
        end, FK of the last written block), so motion the sampler lost cannot pass the verdict."""
        for _ in self.ends:  # the rest of the program, not needed by the path check so far
            pass
        if self.prev is None or self.ends.pose is None:
            return 0.0, 0.0, 0
        P, R = compiled_fk(self.m).fk_batch(self.m.from_output(self.prev[0][None, :]))
        p_end, R_end = self.ends.pose
        rel = np.swapaxes(R[0], -1, -2) @ R_end
        return (float(np.linalg.norm(P[0] - p_end)) * 1e3,
                math.degrees(float(orientation_angle(rel, self.axis_only))), self.ends.line)

    def as_dict(self) -> dict[str, Any]:
        return {"blocks": self.blocks, "position_dev_mm_max": self.pos_max * 1e3,
                "orientation_dev_deg_max": math.degrees(self.rot_max), "position_dev_max_line": self.pos_line}


class _LastPose:
    """Pass a segment stream on; keep the end pose (program frame: m, rotation matrix) of its last
    motion with a known pose, and its line."""

    def __init__(self, items: Iterator[Segment | Event | Moves]) -> None:
        self.items = iter(items)
        self.pose: tuple[np.ndarray, np.ndarray] | None = None
        self.line = 0

    def __iter__(self) -> "_LastPose":
        return self

    def __next__(self) -> Segment | Event | Moves:
        item = next(self.items)
        if isinstance(item, Moves) and len(item):
            self._keep(item.end[-1], int(item.line[-1]))
        elif isinstance(item, Segment):
            self._keep(np.asarray(item.end, dtype=float), item.line)
        return item

    def _keep(self, pose: np.ndarray, line: int) -> None:
        if np.all(np.isfinite(pose)):
            self.pose, self.line = (np.array(pose[:3]), abc_to_matrix(*pose[3:6])), line


class _Outputs:
    """The run's outputs, pending until :meth:`commit` (all of them) or :meth:`discard` (none)."""

    def __init__(self) -> None:
        self.files: list[PendingFile] = []
        self.moves: list[tuple[Path, Path]] = []  # finished files (plots) to rename on commit
        self.staging: list[Path] = []

    def open(self, target: Path) -> TextIO:
        with signals.deferred():  # the temp file is created and registered for discard at once
            self.files.append(PendingFile(Path(target)))
        return self.files[-1].fh

    def target_of(self, filename: str | None) -> Path | str | None:
        """The target a temporary file stands for (errors name the target, not ``.x.nc.abc.tmp``)."""
        if filename is None:
            return None
        for f in self.files:
            if f.tmp is not None and str(f.tmp) == str(filename):
                return f.target
        return filename

    def stage_dir(self, folder: Path) -> None:
        """A temporary folder (for the plots) removed at the end either way."""
        self.staging.append(folder)

    def commit(self) -> None:
        """All renames with SIGINT/SIGTERM/SIGHUP held back (delivered right after), so a signal
        never leaves a program without its report."""
        with signals.deferred(), files.folder_locks([f.real for f in self.files] + [t for _, t in self.moves]):
            # devices and pipes first: a write into one can fail, and then no file is renamed
            for f in sorted(self.files, key=lambda f: not f.stream):
                f.commit()
            for tmp, target in self.moves:
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp, target)
            self.files, self.moves = [], []
        self._clean()

    def discard(self) -> None:
        signals.unwinding()  # a signal's SIGALRM re-arm must not interrupt the cleanup
        self.drop()

    def drop(self) -> None:
        """Remove every pending output (none written); new ones may be opened after it."""
        for f in self.files:
            f.discard()
        self.files, self.moves = [], []
        self._clean()

    def _clean(self) -> None:
        for folder in self.staging:
            shutil.rmtree(folder, ignore_errors=True)
        self.staging = []


def _folder_of(target: Path) -> Path:
    """The existing folder a new file or folder ``target`` will be created in (made if missing)."""
    parent = target.parent if str(target.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    return parent


def convert(src: str | Path, out: str | Path | None, settings: ConvertSettings,
            progress: Callable[[int], None] | None = None,
            warn: Callable[[str], None] | None = None, stdout: TextIO | None = None) -> ConvertResult:
    """Convert ``src`` into a joint program at ``out`` (``"-"``: ``stdout``; None: next to the input).

    ``progress`` receives the source line reached after each chunk. Raises RedundpostError on bad
    input or a failed run; then no output file exists.
    """
    src = Path(src)
    target = None if out == "-" else Path(out) if out is not None else default_output(src, settings.dialect)
    _check_targets(src, target, settings.outputs)
    outputs = _Outputs()
    try:
        result = _run(src, target, settings, outputs, progress, warn, stdout or sys.stdout)
        outputs.commit()
        return result
    except OSError as err:  # an output that cannot be written (permissions, full disk, ...)
        name = outputs.target_of(err.filename) or target or "stdout"
        outputs.discard()
        if name == "stdout" and isinstance(err, BrokenPipeError):  # -o - read by `| head`: a quiet end
            raise StdoutClosed() from None
        raise RedundpostError(f"{name}: cannot write: {err.strerror or err}") from None
    except BaseException:
        outputs.discard()
        raise


def _check_targets(src: Path, target: Path | None, o: Outputs) -> None:
    """Distinct output files, none of them the input or a folder; only the program may go to stdout."""
    named = [(label, path) for label, path in (("-o", target), ("--report", o.report), ("--csv", o.csv),
                                               ("--html", o.html), ("--status", o.status)) if path is not None]
    for label, path in named[1:]:
        if str(path) == "-":
            raise UsageError(f"{label} -: only the joint program (-o -) can go to stdout")
    seen: dict[Path, str] = {}
    for label, path in named:
        real = files.resolve(path)
        if real in seen:
            raise UsageError(f"{label} and {seen[real]} name the same file {path}")
        seen[real] = label
    for label, path in named:
        if files.resolve(path) == files.resolve(src):
            raise UsageError(f"{label} {path} would overwrite the input")
        if Path(path).is_dir():
            raise UsageError(f"{label} {path} is a folder, not a file")
    if o.plot is not None and Path(o.plot).exists() and not Path(o.plot).is_dir():
        raise UsageError(f"--plot {o.plot} is a file, not a folder")
    if o.html is not None:
        from redundpost.quality import html  # only for --html (plotly, the page's templates)

        html.require_plotly()


def _run(src: Path, target: Path | None, cs: ConvertSettings, outputs: _Outputs,
         progress: Callable[[int], None] | None, warn: Callable[[str], None] | None,
         stdout: TextIO) -> ConvertResult:
    """The conversion (:func:`_run_strategy`), with the default rail strategy's fallback.

    The default (no ``--rail``: plan, falling back) converts with the planned rail first. Where the
    plan cannot be made (no rail position reaches a pose, a joint move after Cartesian motion, a
    machine the plan does not model: its UsageError or SolverError) or its run fails the verdict,
    that run's outputs are dropped and the program is converted with ``auto``, the report's
    ``rail.strategy`` saying ``auto (plan fell back: REASON)``. The planned run's warnings are held
    until it stands (the auto run gives its own). An explicit ``--rail`` runs as it is."""
    if not cs.solver.rail.fallback:
        result, buffer = _run_strategy(src, target, cs, outputs, progress, warn, None)
        _to_stdout(buffer, stdout)
        return result
    held: list[str] = []
    try:
        result, buffer = _run_strategy(src, target, cs, outputs, progress, held.append, None)
    except (UsageError, SolverError) as err:
        reason = str(err).splitlines()[0].replace(str(src), src.name)
    else:
        if result.ok:
            for text in held:
                if warn is not None:
                    warn(text)
            _to_stdout(buffer, stdout)
            return result
        reason = "its run fails the verdict: " + (result.problems[0] if result.problems else "")
        if buffer is not None:
            buffer.close()
    outputs.drop()
    auto = replace(cs, solver=replace(cs.solver, rail=RailStrategy()))
    result, buffer = _run_strategy(src, target, auto, outputs, progress, warn, reason)
    _to_stdout(buffer, stdout)
    return result


def _to_stdout(buffer: TextIO | None, stdout: TextIO) -> None:
    """stdout gets the program only once the whole run succeeded."""
    if buffer is not None:
        buffer.seek(0)
        shutil.copyfileobj(buffer, stdout)
        stdout.flush()
        buffer.close()


def _run_strategy(src: Path, target: Path | None, cs: ConvertSettings, outputs: _Outputs,
                  progress: Callable[[int], None] | None, warn: Callable[[str], None] | None,
                  fallback: str | None) -> tuple[ConvertResult, TextIO | None]:
    """The conversion, with the feed held back where an axis cannot follow (:mod:`redundpost.feedlimit`).

    The feed plan measures a run as programmed first; most programs need no feed held back, and
    then that run *is* the conversion. So the program is converted as programmed once, every
    axis' utilisation measured on the way (speed limits reported, not stopping, as in the plan's
    measuring runs); when no sample is above a limit the outputs stand as they are (the same bytes
    the plan-then-convert order gave: the same solve, caps none, stop_on_speed irrelevant). Else
    they are dropped, the plan continues from that measurement as its first run, and the program
    is converted again with the caps (its warnings were given by the first run already). Every
    warning goes to ``warn`` once and into the report's ``warnings`` list, in order. ``fallback``:
    why the default plan fell back to this (auto) run, for the report; the program in a buffer
    for stdout is returned with the result."""
    if tool_vector(src, cs.inputs.dialect, cs.inputs.ijk_tool_vector) and cs.solver.orientation_error != "axis":
        cs = replace(cs, solver=replace(cs.solver, orientation_error="axis"))  # tool vectors: the spin is free
    cs.solver.check_spin_start()
    util = feedlimit.AxisUtilisation(cs.machine)
    warnings: list[str] = []

    def noted(text: str) -> None:
        warnings.append(text)
        if warn is not None:
            warn(text)

    if cs.time_law == "optimal":  # one solve, the time-optimal law on its joint path, one tracking solve
        solved = Postures()
        timed = timeoptimal.stream_timed(src, cs.machine, cs.solver, cs.inputs, solved,
                                         budget=replace(cs.budget, file=str(src)), law=cs.law)
        result, buffer, _ = _attempt(src, target, cs, outputs, progress, noted, None, util, warnings, fallback,
                                     (timed, solved))
        return result, buffer
    result, buffer, speed_hit = _attempt(src, target, cs, outputs, progress, noted, None, util, warnings, fallback)
    if util.over() or speed_hit:
        outputs.drop()
        if buffer is not None:
            buffer.close()
        feed = feedlimit.plan(src, cs.machine, cs.solver, cs.inputs, budget=replace(cs.budget, file=str(src)),
                              first_run=util, law=cs.law)
        result, buffer, _ = _attempt(src, target, cs, outputs, progress, None, feed, None, warnings, fallback)
    return result, buffer


def _attempt(src: Path, target: Path | None, cs: ConvertSettings, outputs: _Outputs,
             progress: Callable[[int], None] | None, warn: Callable[[str], None] | None,
             feed: feedlimit.FeedPlan | None, util: feedlimit.AxisUtilisation | None,
             warnings: list[str], fallback: str | None = None,
             timed: tuple[timeoptimal.TimedRun, Postures] | None = None) -> tuple[ConvertResult, TextIO | None, bool]:
    """One conversion into ``outputs`` (the program into a temporary buffer for stdout, returned).

    ``timed``: the optimal time law's tracking solve (:func:`redundpost.timeoptimal.stream_timed`)
    and the postures its solve resolved: its steps are written instead of a solve of their own.

    ``feed`` None: as programmed, measuring into ``util``, speed limits not stopping the run; then
    the third value says whether a speed limit was reached (one that would stop the run without
    ``--allow-limits``). Else with the plan's caps, as the conversion always ran. ``warnings``: the
    run's warnings so far (``warn`` adds to it), the report's ``warnings``."""
    m, s, o = cs.machine, cs.solver, cs.outputs
    budget = replace(cs.budget, file=str(src))
    solving = s if feed is not None else replace(s, stop_on_speed=False)
    header_feed = feed.header() if feed is not None else ""  # as programmed: no header line
    buffer = tempfile.TemporaryFile("w+", encoding="utf-8", newline="\n") if target is None else None
    out = buffer if buffer is not None else outputs.open(target)
    csv_writer = CsvWriter(outputs.open(o.csv), m) if o.csv else None
    info = replace(program_info(src, m, s, cs.density, cs.verdict.path_tol_mm, cs.law, cs.time_law, cs.frames),
                   rail=s.rail.describe(), feed_limits=header_feed,
                   cell="" if cs.frames.cell is None else cell_field(cs.frames.cell, m.cell.digest, target),
                   feed_caps=tuple((line, *cap) for line, cap in feed.caps.items()) if feed is not None else ())
    dialect = dialects.get(cs.dialect)
    taken = [p for p in (target, o.report, o.csv, o.html, o.status) if p is not None]
    writer = dialect.writer(out, m, info, _Siblings(src, target, outputs, taken))
    builder = ReportBuilder(m, s, keep_series=o.plot is not None)
    record = None
    if o.html is not None:
        from redundpost.quality import html

        record = Recording(html.convert_trace(m), dialect.header_lines(m, info), poses=html.verify_trace(m))
        builder.trace = record.trace
    selector = cs.density.selector(m)
    table = StatusTable(m, s.ipo_s, outputs.open(o.status)) if o.status is not None else None
    steps = PoseSteps()
    clearance = ClearanceCheck(m)  # self-collision always, the cell's obstacles when given
    # One parse feeds both the sampler and the emitted-path check (itertools.tee keeps only the
    # segments between the two: the sampler's look-ahead ahead of the check, memory stays flat).
    start: dict[str, Any] = {}
    if timed is None:
        to_sampler, to_check = itertools.tee(_note_start(read_program(src, warn, m, cs.inputs, runs=True), start))
    else:  # solved already: the check reads the program alone
        to_check = _note_start(read_program(src, warn, m, cs.inputs, runs=True), start)
    prismatic = np.array([a.kind == "prismatic" for a in sorted(m.axes, key=lambda a: a.q_index)])
    # joint moves after Cartesian motion start from the solved posture: the sampler resolves them
    # as the solver gets there, the check (behind it) reads the resolved ones
    solved = Postures() if timed is None else timed[1]
    if table is not None:  # against the programmed plan: the source sampled without the feed caps, alongside
        table.plan_alongside(sample(read_program(src, None, m, cs.inputs), m, s.ipo_s,
                                    postures=Replay(solved.resolved, live=True), file=src, law=cs.law),
                             feed.caps if feed is not None else ())
    check = _EmittedCheck(m, expand_joint_moves(with_resolved(to_check, solved), compiled_fk(m).fk_batch, prismatic),
                          record, cs.verdict, s.orientation_error == "axis", dialect.interpolation(info=info),
                          dialect.writes_stops)
    pending: list = []  # events not yet written: (global sample index, Event)
    t_prev: float | None = None
    caps = (feed.caps or None) if feed is not None else None
    if timed is None:
        solving = with_rail_plan(solving, m, src, cs.inputs, s.ipo_s, caps, budget, law=cs.law)
        rail_plan = solving.rail_plan
        stream = solve(sample(to_sampler, m, s.ipo_s, budget=budget, caps=caps, postures=solved, law=cs.law), m, solving,
                       str(src), solved)
    else:
        rail_plan = timed[0].rail_plan
        stream = iter(timed[0].steps)
    for step in stream:
        pending.extend(step.samples.events)
        sol = step.solution
        if sol is None:  # a chunk of events only (a program without motion)
            continue
        if util is not None:
            util.add(sol)
        lyapunov = builder.add(sol)
        if csv_writer is not None:
            csv_writer.add(sol, *lyapunov)
        per_line = clearance.add(sol.q, sol.samples.t, sol.samples.line)
        if table is not None:
            table.feed(sol.q, sol.samples.t, sol.samples.line, moving=steps.moving(sol.samples),
                       clearance=per_line)
        if record is not None:
            record.add_clearance(sol.samples.line, per_line)
        t_prev = _emit_chunk(writer, check, sol, selector.keep(sol, step.last), pending, t_prev, m)
        if progress is not None:
            progress(int(step.samples.line[-1]))
    # the run's rail plan (the optimal law's one solve's: its tracking solve replays the rail)
    note = rail_plan.relaxed_note() if isinstance(rail_plan, RailPlan) else None
    if note is not None and warn is not None:  # the corridor held poses only with the margins relaxed
        warn(note)
    speed_hit = not s.allow_limits and any(v.kind == "speed" for v in builder.violations)
    if feed is None:
        assert util is not None
        feed = feedlimit.measured(m, util)
    writer.events([ev for _, ev in pending])
    writer.finish()
    check.finish()
    builder.emitted = check.as_dict()
    report = builder.as_dict({"source": src.name, "machine": m.name, "tool_version": __version__})
    if fallback is not None:  # the default plan could not stand: this is its auto run
        report["rail"]["strategy"] = f"{s.rail.describe()} (plan fell back: {fallback})"
    if cs.inputs.start_from_home:  # which words of the first positioning block came from the home pose
        report["start_from_home"] = {"line": start.get("line", 0), "filled": start.get("filled_from_home", [])}
    report["feed_limited"] = feed.report.as_dict()
    if timed is not None:  # the law and its duration beside the trapezoid law's as programmed
        report["time_law"] = {"law": "optimal", "duration_s": timed[0].duration_s,
                              "trapezoid_as_programmed_s": timed[0].recorded_s}
    if rail_plan is not None:  # the corridor's own lower bound on the rail's travel
        report["rail"]["corridor_travel_mm"] = rail_plan.bound_travel_m * 1000.0
    report["clearance"] = clearance.as_dict()
    ok, problems = cs.verdict.judge(report, check.end_deviation())
    if timed is not None and ok:  # what verify says of the program as written
        passed, problem = _verify_written(buffer if buffer is not None else out, target, src, cs, outputs)
        report["time_law"]["verify"] = "PASS" if passed else "FAIL"
        if not passed:
            ok, problems = False, problems + [problem]
    report["verdict"] = cs.verdict.as_dict(ok, problems)
    # named by the source's file name, as "source" is: no absolute path in the report
    report["warnings"] = [src.name + w[len(str(src)):] if w.startswith(str(src) + ":") else w for w in warnings]
    summary = None
    if table is not None:  # its rows are written as the run went
        table.finish()
        summary = table.summary()
        report["status"] = summary.as_dict()
    if o.report is not None:
        write_json(outputs.open(o.report), report)
    if record is not None:
        feeds = html.programmed_feeds(read_program(src, None, m, cs.inputs),
                                      np.unique(record.trace.arrays()["line"]))
        html.write_html(outputs.open(o.html), m, html.convert_page(report, src.name), record, "convert",
                        cs.verdict.path_tol_mm, cs.verdict.path_tol_deg, feeds,
                        rail_plan.corridor() if rail_plan is not None else None)
    if o.plot is not None:
        staging = Path(tempfile.mkdtemp(prefix=".redundpost-plots.", dir=_folder_of(Path(o.plot))))
        outputs.stage_dir(staging)
        for png in write_plots(staging, builder, src.stem):
            outputs.moves.append((png, Path(o.plot) / png.name))
    return ConvertResult(src, target, report, ok, problems, summary), buffer, speed_hit


def _verify_written(fh: TextIO, target: Path | None, src: Path, cs: ConvertSettings,
                    outputs: _Outputs) -> tuple[bool, str]:
    """An optimal-law program checked by ``verify`` as written (its timing by the tool's speed
    against the programmed feeds, the axes' speeds, accelerations and rest at the end) before it
    stands, so that a program verify would reject fails convert's verdict: (passed, what failed)."""
    from redundpost.quality.verify import verify  # the check of a written program, run on this one

    pending = next((f for f in outputs.files if target is not None and f.target == target), None)
    fh.flush()
    folder = None
    if pending is not None and pending.tmp is not None and pending.tmp.name == target.name:
        path = pending.tmp
    else:  # stdout, a device, or a staged file whose name is not the program's (a KRL module's name
        # is its file's): the text so far into a temporary folder under the program's name
        folder = Path(tempfile.mkdtemp(prefix=".redundpost-verify."))
        path = folder / (target.name if target is not None else "program.nc")
        if pending is not None and pending.tmp is not None:  # with its siblings (a KRL program's modules)
            for f in outputs.files:
                if f.tmp is not None and f.target is not None and f.target.parent == target.parent:
                    f.fh.flush()
                    shutil.copyfile(f.tmp, folder / f.target.name)
        else:
            fh.seek(0)
            with open(path, "w", encoding="utf-8", newline="\n") as copy:
                shutil.copyfileobj(fh, copy)
            fh.seek(0, os.SEEK_END)
    try:
        check = verify(path, src, cs.machine, cs.verdict, dialect=cs.dialect, inputs=cs.inputs)
    except RedundpostError as err:  # what verify refuses to check (a joint move's start it cannot find)
        return False, f"verify of the written program (time law optimal) refuses it: {str(err).splitlines()[0]}"
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
    if check.passed:
        return True, ""
    failed = [text for ok, text in ((check.path_ok and check.coverage_ok, "path or coverage"),
                                    (check.timing_ok, check._timing_text()), (check.events_ok, check._events_text()),
                                    (check.motion_ok, check._motion_text()), (check.clearance_ok, "clearance"))
              if not ok]
    return False, "verify of the written program (time law optimal) fails: " + "; ".join(failed)


def _note_start(items: Iterator[Segment | Event], start: dict[str, Any]) -> Iterator[Segment | Event]:
    """Pass the stream on; record the start block: its line, the words filled in from the home
    pose (``--start-from-home``) and whether it gave a posture (a KUKA.CNC ``#MCS`` start)."""
    for item in items:
        if isinstance(item, Segment) and item.kind == "start":
            start.update(line=item.line, filled_from_home=list(item.filled), posture=item.q_end is not None)
        yield item


def _emit_chunk(writer: BlockWriter, check: _EmittedCheck, sol: SolutionChunk, keep: np.ndarray,
                pending: list, t_prev: float | None, m: Machine) -> float | None:
    """Write the kept samples of a chunk, each run of blocks preceded by the events due before it."""
    ch = sol.samples
    rows = np.flatnonzero(keep)
    rows = rows[new_ticks(ch.t[rows], t_prev)]
    if not len(rows):
        return t_prev
    t = ch.t[rows]
    dts = block_times(t, t_prev)  # on the written time grid: feeds from whole microseconds
    values = m.to_output(sol.q[rows])
    # where the controller may stop exactly (density.stop_rows: every axis at rest)
    stops = stop_rows(m, sol, rows)
    g = ch.index0 + rows
    # Split the kept rows where events fall due: an event at sample k goes before the first kept
    # row with global index >= k.
    cuts = sorted({int(np.searchsorted(g, k)) for k, _ in pending if k <= g[-1]})
    start = 0
    written = []
    for cut in cuts + [len(rows)]:
        due = [ev for k, ev in pending if k <= (g[cut] if cut < len(rows) else g[-1])]
        if cut < len(rows) and due:
            if cut > start:
                written.append(writer.blocks(values[start:cut], dts[start:cut], stops[start:cut]))
            writer.events(due)
            pending[:] = [(k, ev) for k, ev in pending if k > g[cut]]
            start = cut
    written.append(writer.blocks(values[start:], dts[start:], stops[start:]))
    check.add(np.vstack(written), ch.line[rows], t, dts, stops)
    return float(t[-1])
