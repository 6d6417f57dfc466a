"""The Dialect interface: everything a joint-program format knows, behind one small abstract base.

A dialect turns the solved joint path into text a controller runs and reads that text back
(``redundpost verify``). It owns, and nothing else in redundpost knows:

- the header: the run's facts (:class:`ProgramInfo`: tool version, source, machine, IPO clock,
  gains, mode, density) written as the dialect's comments, and read back as ``key: value`` fields
  (:meth:`Dialect.read_header`; ``machine`` and ``ipo`` are what verify uses);
- the block writer (:class:`BlockWriter`): motion blocks, pass-through events, program end;
- the reader (:meth:`Dialect.read_items`): motion blocks (:class:`JointBlock`) and pass-through
  words (:class:`PassThrough`), in file order, errors as ``FILE:LINE:COL: message``;
- the reserved words: axis names the dialect cannot write (:meth:`Dialect.check_machine`);
- its default density: the chord tolerance as a fraction of the verdict's path tolerance
  (``None``: one block per IPO sample) and the minimum block duration of its target controller.

Contract of every dialect (the round-trip tests hold each to it): the reader returns the values
the writer wrote (rounded as written: 4 decimals for mm, 5 for deg) in the machine's output order
and units, and G1 block times ``60 / F`` in s; the writer is deterministic (no timestamps, no
absolute paths).

Written numbers are well-conditioned, so the same input gives the same bytes on every machine (a
BLAS kernel or C library that differs in the last bit of a product or a sine changes no digit):
axis values are rounded far above the solver's rounding noise, and block times are taken on a
grid of 1 / :data:`TICKS_PER_S` s (:func:`block_times`) before any feed word is computed from them,
so a feed ``60 / dt`` is a function of whole microseconds, not of the difference of two times
that each carry noise (a 69 us block's F would otherwise differ in its fifth digit).
"""

from __future__ import annotations

import json
import math
import os
import re
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, TextIO

import numpy as np

from redundpost.dialects.blocks import RUN_ROWS, JointBlock, JointRun, PassThrough  # noqa: F401  (every dialect's)
from redundpost.dialects.lines import Feed, Fixed, Int, LineFormat, Part, feed_word, feeds_per_min  # noqa: F401
from redundpost.errors import MachineError
from redundpost.machine.model import Machine
from redundpost.program import Event

if TYPE_CHECKING:
    from redundpost.dialects.interpolation import Interpolation

DECIMALS = {"prismatic": 4, "revolute": 5}
"""Decimals written per axis kind: mm to 0.1 um, deg to 1e-5 deg."""


@dataclass(frozen=True)
class ProgramInfo:
    """The run's facts for the header (units in the names), independent of any format."""

    version: str
    source: str  # file name of the source, no folder
    machine: str
    ipo_s: float
    gains: tuple[tuple[str, float], ...]  # (name, 1/s)
    mode: str  # "clik" or "exact, tol 0.0001 mm"
    orientation_error: str
    nullspace_gain: float  # 1/s
    density: str  # "every 1 IPO samples", "chord-tol 0.005 mm", ...
    path_tol_mm: float = 0.01  # the verdict's path tolerance (a dialect may give part of it to blending)
    rail: str = "auto"  # the --rail strategy (a header line only when not auto)
    limits: str = ""  # --allow-limits: :func:`limits_field` (a header line only when set)
    feed_limits: str = ""  # where the feed was held back (redundpost.feedlimit; a header line only when set)
    feed_caps: tuple[tuple[int, float, float, float], ...] = ()  # the time law's caps by source line
    # (line, path speed m/s, path acceleration m/s^2, junction speed m/s): :func:`feed_caps_fields`
    time_law: str = ""  # "s-curve, path jerk J mm/s^3" (a header line only for the S-curve; verify reads it)
    tool: str = ""  # --tool as given to the run, "X,Y,Z,A,B,C" (a header line only when given; verify reads it)
    base: str = ""  # --base, the same
    cell: str = ""  # --cell: :func:`cell_field` (a header line only when given; verify reads it)

    def fields(self) -> list[tuple[str, str]]:
        """The header as ``(key, value)`` pairs, the same in every dialect (the first one is the
        title line, key ``""``)."""
        gains = " ".join(f"{n}={k:g}" for n, k in self.gains)
        return [
            ("", f"redundpost {self.version} joint program"),
            ("source", self.source),
            ("machine", self.machine),
            ("ipo", f"{self.ipo_s:g} s"),
            ("gains", f"{gains} 1/s"),
            ("mode", f"{self.mode}, orientation error {self.orientation_error}, "
                     f"nullspace gain {self.nullspace_gain:g} 1/s"),
            ("density", self.density),
        ] + ([("rail", self.rail)] if self.rail != "auto" else []) + (
            [("limits", self.limits)] if self.limits else []) + (
            [("feed limits", self.feed_limits)] if self.feed_limits else []) + (
            feed_caps_fields(self.feed_caps)) + (
            [("time law", self.time_law)] if self.time_law else []) + (
            [("tool", f"--tool {self.tool}")] if self.tool else []) + (
            [("base", f"--base {self.base}")] if self.base else []) + (
            [("cell", self.cell)] if self.cell else [])


ALLOW_LIMITS = "--allow-limits: joint positions beyond an axis' range are reported, not refused"


def limits_field(allow_limits: bool) -> str:
    """The header's ``limits`` value: :data:`ALLOW_LIMITS` for a run with ``--allow-limits`` (its
    positions may lie beyond the axes' ranges), "" (no line) otherwise."""
    return ALLOW_LIMITS if allow_limits else ""


def time_law_field(s_curve: bool, path_jerk: float, law: str = "trapezoid") -> str:
    """The header's ``time law`` value for a machine's time law ("" for trapezoids; path_jerk m/s^3;
    ``law`` "optimal": :data:`OPTIMAL_LAW_FORMAT`'s ``optimal, format N``, followed by the jerk
    limit's ``, axis jerk limited, path jerk J mm/s^3`` where ``s_curve``)."""
    if law == "optimal":
        jerk = f", axis jerk limited, path jerk {path_jerk * 1000.0:.12g} mm/s^3" if s_curve else ""
        return f"optimal, format {OPTIMAL_LAW_FORMAT}{jerk}"
    return f"s-curve, path jerk {path_jerk * 1000.0:.12g} mm/s^3" if s_curve else ""


OPTIMAL_LAW_FORMAT = 1
"""The version of the ``time law: optimal, format N`` header line: the program timed by the
time-optimal law (redundpost/timeoptimal.py), which verify checks by the tool's speed against the
programmed feed instead of re-planning its timing."""


def is_optimal_law(text: str | None) -> bool:
    """Whether a header's ``time law`` field says the optimal law; ValueError for an optimal law of
    a format this version does not read."""
    m = re.fullmatch(r"\s*optimal, format ([^,\s]+)(?:, axis jerk limited, path jerk \S+ mm/s\^3)?\s*", text or "")
    if m is None:
        return False
    if m.group(1) != str(OPTIMAL_LAW_FORMAT):
        raise ValueError(f"time law {text.strip()!r}: a format this version does not read (it reads format "
                         f"{OPTIMAL_LAW_FORMAT})")
    return True


FEED_CAPS_FORMAT = 1
"""The version of the ``feed caps`` header lines' layout."""
FEED_CAPS_PER_LINE = 3
"""Caps per ``feed caps N`` header line: at most about 150 characters, within LinuxCNC's 255-character
line limit and every controller editor's width."""


def feed_caps_fields(caps: Iterable[tuple[int, float, float, float]]) -> list[tuple[str, str]]:
    """The header's ``feed caps`` fields: what the time law was capped to, by source line, so that
    ``verify`` plans the program with the caps convert used instead of solving it again.

    ``feed caps``: ``{"format": 1, "lines": N, "parts": P}``; then ``feed caps 1`` .. ``feed caps P``,
    each a JSON array of up to :data:`FEED_CAPS_PER_LINE` entries ``[line, path speed m/s, path
    acceleration m/s^2, junction speed m/s]`` (``null``: not capped), in line order. The numbers
    are the caps' own floats written exactly (shortest repr; the feed plan puts them on a coarse
    grid, so they are the same on every machine)."""
    rows = [[int(line), *(float(v) if math.isfinite(v) else None for v in cap)] for line, *cap in sorted(caps)]
    if not rows:
        return []
    parts = [rows[i:i + FEED_CAPS_PER_LINE] for i in range(0, len(rows), FEED_CAPS_PER_LINE)]
    head = json.dumps({"format": FEED_CAPS_FORMAT, "lines": len(rows), "parts": len(parts)}, separators=(", ", ": "))
    return [("feed caps", head)] + [(f"feed caps {i}", json.dumps(part, separators=(",", ":")))
                                    for i, part in enumerate(parts, 1)]


def parse_feed_caps(header: dict[str, str]) -> dict[int, tuple[float, float, float]] | None:
    """The caps of a header's ``feed caps`` fields (:func:`feed_caps_fields`), None when it has none;
    ValueError saying what is wrong when they are malformed, incomplete or of another format."""
    head = header.get("feed caps")
    if head is None:
        return None
    try:
        meta = json.loads(head)
        ok = isinstance(meta, dict) and meta.get("format") == FEED_CAPS_FORMAT
        if not ok:
            raise ValueError(f"feed caps of an unknown format: {head!r}")
        caps: dict[int, tuple[float, float, float]] = {}
        for i in range(1, int(meta["parts"]) + 1):
            text = header.get(f"feed caps {i}")
            if text is None:
                raise ValueError(f"feed caps part {i} of {meta['parts']} is missing")
            for entry in json.loads(text):
                line, *cap = entry
                if not isinstance(line, int) or len(cap) != 3 or not all(
                        v is None or isinstance(v, (int, float)) and v >= 0 for v in cap):
                    raise ValueError(f"feed caps part {i}: not [line, speed, acceleration, junction]: {entry!r}")
                caps[line] = tuple(math.inf if v is None else float(v) for v in cap)  # type: ignore[assignment]
        if len(caps) != int(meta["lines"]):
            raise ValueError(f"feed caps: {len(caps)} lines, the header says {meta['lines']}")
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"unreadable feed caps: {err}") from None
    return caps


def parse_time_law(text: str | None) -> float | None:
    """The path jerk (mm/s^3) of a header's ``time law`` field; None if absent (trapezoids) or unreadable."""
    if not text:
        return None
    m = re.fullmatch(r"\s*s-curve, path jerk ([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?) mm/s\^3\s*", text)
    value = float(m.group(1)) if m else float("nan")
    return value if value > 0 and math.isfinite(value) else None


def parse_frame(text: str | None, option: str) -> str | None:
    """The ``X,Y,Z,A,B,C`` of a header's ``tool`` / ``base`` field (``"--tool 0,0,200,0,0,0"``,
    ``option`` the option's name); None if absent or not of that form."""
    if text is None:
        return None
    m = re.fullmatch(rf"\s*{re.escape(option)} (\S+)\s*", text)
    return m.group(1) if m else None


def cell_field(cell_path: str, digest: str, program: str | Path | None) -> str:
    """The header's ``cell`` value: ``sha256 DIGEST --cell PATH``, PATH the cell file relative to
    the program's folder (``program`` None, written to stdout: absolute), with ``/``; the digest
    first, so a comment cut short loses the path's end, not the digest."""
    folder = Path(program).resolve().parent if program is not None else None
    where = Path(cell_path)
    if folder is not None:
        try:
            where = Path(os.path.relpath(cell_path, folder))
        except ValueError:  # another drive
            pass
    return f"sha256 {digest} --cell {where.as_posix()}"


def parse_cell_field(text: str | None) -> tuple[str, str] | None:
    """(digest, path as written) of a header's ``cell`` field; None if absent or not of that form."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*sha256 ([0-9a-f]+) --cell (.+?)\s*", text)
    return (m.group(1), m.group(2)) if m else None


def parse_ipo(text: str | None) -> float | None:
    """The IPO clock of a header's ``ipo`` field (``"0.004 s"``) in s; None if absent or unreadable."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*s\s*", text)
    value = float(m.group(1)) if m else float("nan")
    return value if value > 0 and math.isfinite(value) else None


TICKS_PER_S = 1_000_000
"""The grid the written block times lie on, 1/s: each block's end time is rounded to a whole
microsecond, so block times are whole microseconds (a block ends at most 0.5 us off its planned
end, never cumulatively)."""


def block_times(t: np.ndarray, t_prev: float | None) -> np.ndarray:
    """The times (s) of the blocks ending at ``t`` (s, increasing), the first one measured from
    ``t_prev`` (s; None: the first block starts the program, its time is 0): differences of the end
    times rounded to whole microseconds (:data:`TICKS_PER_S`), divided once (deterministic bits)."""
    ticks = np.rint(np.asarray(t, dtype=np.float64) * TICKS_PER_S)
    start = ticks[:1] if t_prev is None else np.rint(np.array([t_prev], dtype=np.float64) * TICKS_PER_S)
    return np.diff(np.concatenate([start, ticks])) / TICKS_PER_S


def new_ticks(t: np.ndarray, t_prev: float | None) -> np.ndarray:
    """Per time of ``t`` (s, increasing): it lies on a later tick of the written time grid
    (:data:`TICKS_PER_S`) than ``t_prev`` (s; None: every one does). A block that ends on the tick
    its start is written at has no time (``60 / 0`` as its feed): a chunk's first kept sample
    within half a microsecond of the last one written before it, which the short-block merge of
    either chunk cannot see, is left out (its pose is the one written within that half
    microsecond of motion)."""
    t = np.asarray(t, dtype=np.float64)
    if t_prev is None:
        return np.ones(len(t), bool)
    return np.rint(t * TICKS_PER_S) > np.rint(np.float64(t_prev) * TICKS_PER_S)


def round_written(values: np.ndarray, decimals: list[int]) -> np.ndarray:
    """Values rounded to the written decimals per column; -0.0 becomes 0.0."""
    written = np.empty_like(values, dtype=float)
    for j, d in enumerate(decimals):
        written[:, j] = np.round(values[:, j], d)
    return written + 0.0


class BlockWriter(ABC):
    """Writes one joint program, block by block (the header is written by the constructor)."""

    n_blocks: int = 0

    @abstractmethod
    def events(self, events: list[Event]) -> None:
        """Pass-through words and comments, in order, before the next block."""

    @abstractmethod
    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        """Motion blocks: ``values`` (k, axes) in output units (mm, deg), ``dts`` (k,) s since the
        previous block (the program's first block is the rapid to the start posture); ``stops``
        (k,) bool: the plan comes to rest at the end of this block (a corner, the end), where a
        blending controller must stop too. Returns the values as written (rounded to the written
        decimals)."""

    @abstractmethod
    def finish(self) -> None:
        """Program end (and whatever the format needs after the last block)."""


def axis_fields(m: Machine, words: list[str]) -> list[Part]:
    """The axis words of a motion line template: ``words[i]`` (``" E1="``, ``" X"``) then the i-th
    output axis's value with its written decimals (:data:`DECIMALS`), value column i."""
    out: list[Part] = []
    for i, (word, axis) in enumerate(zip(words, m.axes)):
        out += [word, Fixed(i, DECIMALS[axis.kind])]
    return out


class MotionLines:
    """The vectorised block-writer path of the line-per-block dialects (rs274-named, linuxcnc):
    the program's first block by the ``g0`` template, every other one by ``g1``, each chunk of
    blocks in one compiled call (:mod:`redundpost.dialects.lines`, byte-identical to Python's
    ``str.format`` of the same template). Templates: value columns 0..n-1 the written axis values,
    column n the feed F = 60 / dt (1/min); integer column 0 the block number."""

    def __init__(self, g0: list[Part], g1: list[Part]) -> None:
        self.g0, self.g1 = LineFormat(g0), LineFormat(g1)

    def text(self, written: np.ndarray, dts: np.ndarray, first: bool, numbers: np.ndarray | None = None) -> str:
        """The lines of ``written`` (k, axes) with block times ``dts`` (k,) s; ``first``: the
        chunk starts the program (its first block is the G0); ``numbers`` (k,) the N values."""
        n = len(written)
        ints = np.zeros((n, 1), np.int64) if numbers is None else np.asarray(numbers, np.int64).reshape(n, 1)
        head = 1 if first and n else 0
        text = self.g0.render(written[:head], ints[:head]) if head else ""
        if n > head:
            feeds = feeds_per_min(np.asarray(dts, dtype=float)[head:])
            text += self.g1.render(np.column_stack([written[head:], feeds]), ints[head:])
        return text


class SiblingFiles(ABC):
    """The program's target path (None: stdout) and more output files beside it."""

    target: Path | None

    @abstractmethod
    def open(self, name: str) -> TextIO:
        """A new output file ``name`` in the target's folder, committed with the program."""


class Dialect(ABC):
    """One output format: header, writer, reader, reserved words, default density."""

    name: ClassVar[str]
    suffix: ClassVar[str] = ".nc"  # file name ending of its programs
    reserved: ClassVar[frozenset[str]] = frozenset()  # axis names this dialect cannot write
    chord_fraction: ClassVar[float | None] = None  # default chord tolerance / path tolerance (None: dense)
    min_block_s: ClassVar[float] = 0.0  # default minimum block duration of the target controller, s
    parabolic_blends: ClassVar[bool] = False  # the controller stops each block in a blend (density's BlendSpreader)
    # the jerk-limited (S-curve) time law by default: the controller's interpolation is C2 (a
    # spline), so it cannot follow the acceleration steps of trapezoids within the tolerance
    smooth_time_law: ClassVar[bool] = False
    # the time law when neither --time-law nor the machine's [path] time_law names one (one of
    # redundpost.machine.model.TIME_LAWS): the time-optimal law on the joint path solved once
    default_time_law: ClassVar[str] = "optimal"
    # the writer's ``stops`` become exact stops in the file (krl: ENDSPLINE), which its reader
    # marks (JointBlock.stop) and its interpolation model does not blend through
    writes_stops: ClassVar[bool] = False

    # --- writing ---------------------------------------------------------------------------
    def check_machine(self, m: Machine) -> None:
        """Refuse a machine whose axes this dialect cannot write (MachineError naming the axis)."""
        for i, axis in enumerate(m.axes):
            if axis.name in self.reserved:
                raise MachineError(
                    f"[axes {i + 1}] name: {axis.name!r} is a G-code word letter (reserved: "
                    f"{' '.join(sorted(self.reserved))}) the {self.name} joint program reader would misread; "
                    f"use another name, e.g. E1", str(m.toml_path))

    @abstractmethod
    def header_lines(self, m: Machine, info: ProgramInfo) -> list[str]:
        """The header as written (comment lines, without line ends)."""

    @abstractmethod
    def writer(self, out: TextIO, m: Machine, info: ProgramInfo, files: "SiblingFiles | None" = None) -> BlockWriter:
        """A writer of one program onto ``out``; writes the header and mode lines at once.
        ``files``: the output's name and a way to write more files beside it (a dialect that
        splits its programs, krl), pending like ``out`` until the whole run succeeded."""

    def batch_name(self, name: str, twins: bool) -> str:
        """The program's file name in a batch's output folder for the source file ``name``
        (``twins``: another source in its folder has the same stem): ``<stem><suffix>``, or
        ``<name><suffix>`` for twins."""
        return (name if twins else Path(name).stem) + self.suffix

    def file_key(self, name: str) -> str:
        """What tells two of this dialect's program file names apart on its controller: two names
        with the same key are the same file there (default: the name itself)."""
        return name

    def sibling_of(self, name: str) -> str | None:
        """The :meth:`file_key` of the program that would write a file called ``name`` beside
        itself (a dialect that splits its programs), or None (default: no siblings)."""
        return None

    def default_output(self, src: Path) -> Path:
        """The output next to the input when no ``-o`` is given: ``<stem>.joint<suffix>``."""
        return src.with_name(src.stem + ".joint" + self.suffix)

    # --- reading ---------------------------------------------------------------------------
    @abstractmethod
    def read_items(self, path: str | Path, m: Machine) -> Iterator[JointBlock | PassThrough]:
        """Motion blocks and pass-through words of a program file, lazily, in file order."""

    def read_blocks(self, path: str | Path, m: Machine) -> Iterator[JointBlock]:
        """The motion blocks only."""
        return (b for b in self.read_items(path, m) if isinstance(b, JointBlock))

    def read_runs(self, path: str | Path, m: Machine) -> Iterator["JointRun | PassThrough"]:
        """As :meth:`read_items` with the motion blocks as :class:`JointRun` columns (the same
        blocks, values and errors; a dialect with a compiled reader of its own lines overrides
        this, the default groups :meth:`read_items`)."""
        run: list[JointBlock] = []
        for item in self.read_items(path, m):
            if isinstance(item, JointBlock):
                run.append(item)
                if len(run) < RUN_ROWS:
                    continue
            if run:
                yield JointRun.of(run, len(m.axes))
                run = []
            if isinstance(item, PassThrough):
                yield item
        if run:
            yield JointRun.of(run, len(m.axes))

    @abstractmethod
    def read_header(self, path: str | Path) -> dict[str, str]:
        """The header's ``key: value`` fields (``source``, ``machine``, ``ipo``, ...)."""

    @classmethod
    @abstractmethod
    def detects(cls, head: list[str]) -> bool:
        """True when the first lines of a file (without line ends) are a program of this dialect."""

    # --- motion between the targets -----------------------------------------------------------
    def interpolation(self, path: str | Path | None = None, info: ProgramInfo | None = None) -> "Interpolation":
        """How the target controller moves between the written targets
        (:mod:`redundpost.dialects.interpolation`) for the program at ``path`` or the one being
        written with ``info``; default: the chord (joint-linear moves)."""
        from redundpost.dialects.interpolation import Chord  # the models build on this module's JointRun

        return Chord()

    # --- density ---------------------------------------------------------------------------
    def min_segment_s(self, m: Machine) -> float:
        """The shortest block the controller can run at all, s (0: no floor): blocks below it are
        merged on the path's geometry too (:mod:`redundpost.dialects.density`)."""
        return 0.0

    def default_chord_tol_mm(self, path_tol_mm: float) -> float | None:
        """Default chord tolerance in mm for the verdict's path tolerance (None: every IPO sample)."""
        return None if self.chord_fraction is None else self.chord_fraction * path_tol_mm


def header_comments(fields: Iterable[tuple[str, str]], comment) -> list[str]:
    """``(key, value)`` pairs as comment lines ``key: value`` (the title without a key)."""
    return [comment(value if not key else f"{key}: {value}") for key, value in fields]
