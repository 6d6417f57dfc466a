"""The ``linuxcnc`` dialect: a joint program LinuxCNC 2.9 runs as written on a trivkins machine.

Format (the writer writes exactly this, the reader accepts it)::

    (redundpost 0.1.0 joint program)
    (dialect: linuxcnc)
    (source: wing-edge.nc)                       ... the header fields of every dialect
    (axes: X=E1 mm, A=A1 deg, ..., W=A6 deg; feed G93 inverse time, F = 60 / block time in s)
    G17 G21 G90 G93 G64                          the mode line
    G0 X960.0000 A90.00000 B-52.05508 C95.94000 U0.00000 V46.11508 W0.00000
    T1 M6 (router D10)
    G1 X960.0000 A90.00000 B-52.05456 C95.94019 U0.00000 V46.11436 W0.00000 F15000.0000
    M30

- Letters: one LinuxCNC coordinate letter per output axis from the machine TOML's
  ``[output.linuxcnc] letters`` (``"XABCUVW"``: the i-th letter is the i-th axis; trivkins joint i
  = i-th letter); without it the default rule: prismatic axes take X Y Z, revolute axes A B C, in
  output order, and the axes left over take U V W. LinuxCNC has three rotary letters only, so a
  6-axis arm's wrist rides on U V W: with ``G21`` and trivkins every letter is 1:1 with its joint
  (mm or deg), and in G93 the block time does not depend on which letters move.
- Mode line: plane G17, units G21 (mm), absolute G90, inverse time G93, and the blending mode
  ``G64`` without P. What LinuxCNC 2.9's planner (tp.c) does with these blocks: a block that moves
  any of A B C U V W gets neither a tangent nor an arc blend, and its look-ahead
  (``ARC_BLEND_OPTIMIZATION_DEPTH``) walks tangent blocks only, so every block ends in a parabolic
  blend: it decelerates to rest while the next one accelerates from rest, each at half the axes'
  accelerations, and neither gives more than half of itself to the blend. ``P`` does not bound
  that blend at the tool tip nor in joint units: it only caps the blend's speed through the
  angle between the two blocks' X Y Z directions (here the rail alone), which with the rail
  moving steadily on is no cap at all, and where the rail stands slows the blends (puma_seam_weld
  ran 1.40 x its planned time with ``P0.005``, 1.36 x without). So no P; the blend is modelled
  as the largest the planner makes (:meth:`LinuxCnc.interpolation`) and measured by convert's
  check and ``verify``, and the chord decimation keeps the chords within half the path tolerance
  (:attr:`LinuxCnc.chord_fraction`). Not G61 (exact stop): it stops at every block end, so the
  program could never run in the planned time.
- No exact stops at the plan's corner stops (:data:`EXACT_STOPS` off): LinuxCNC blends every block
  end at the block's constant G93 speed, and where A B C U V W move its parabolic blend rounds
  block ends; on the wing the executed TCP stayed within 0.005 mm
  of the programmed path all the same (the blocks that end at a corner stop are short and slow),
  while writing those blocks in ``G61`` (a ``G61`` line before them, ``G64`` after) cost 1 % of
  the run time (executed / planned 1.014 -> 1.023, benchmarks/linuxcnc_run.py). The reader
  accepts such ``G61`` / ``G64`` lines (and ``G64 P<tol>``, as older output wrote).
- Motion: ``G0`` (no F) to the start posture, then ``G1`` blocks with every letter and
  ``F = 60 / dt`` (1/min, about 8 significant digits), no N words (LinuxCNC needs none, and
  older interpreters refuse N above 99999), 4 decimals for mm, 5 for deg.
- Pass-through M S T words and comments as in rs274-named; a comment LinuxCNC would act on
  (``(MSG,``, ``(DEBUG,``, ``(PRINT,``, ``(LOG...``, ``(PROBE...``, ``(ABORT,``, ``(PY...``) is
  written with a leading ``_`` so it stays a comment, and comments are cut to 200 characters
  (LinuxCNC's line limit is 255).
- Program end M30 (or the source's M2/M30) on the last line.

:func:`export_config` writes a LinuxCNC configuration for the machine that runs such a program
headless (``redundpost machine export linuxcnc DIR``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import TextIO

import numpy as np

from redundpost.dialects.base import (DECIMALS, BlockWriter, Dialect, Feed, JointBlock, JointRun, MotionLines,
                                     PassThrough, ProgramInfo, axis_fields, header_comments, round_written)
from redundpost.dialects.rs274_named import event_lines, read_header_fields
import redundpost.dialects.fastread as fastread
from redundpost.dialects.interpolation import Chord, Interpolation, ParabolicBlend
from redundpost.errors import GcodeError, MachineError, RedundpostError
from redundpost.files import PendingFile, resolve
from redundpost.inputs.rs274.parser import read_lines
from redundpost.machine.model import Machine
from redundpost.program import Event

LETTERS = "XYZABCUVW"
OPTION_KEYS = ("letters",)
ACTIVE_COMMENTS = ("msg,", "debug,", "print,", "log", "probe", "abort,", "py")
COMMENT_MAX = 200
EXACT_STOPS = False
"""Write the blocks that end where the plan stops in G61 (module docstring: measured, not worth it)."""
SERVO_PERIOD_S = 0.001
"""Servo period of the exported configuration (LinuxCNC's usual 1 ms)."""


def letters_for(m: Machine) -> str:
    """The machine's LinuxCNC letters, one per output axis (module docstring); MachineError if bad."""
    opts = m.defaults.output.dialect_options.get("linuxcnc", {})
    unknown = [k for k in opts if k not in OPTION_KEYS]
    if unknown:
        raise MachineError(f"[output.linuxcnc] unknown key{'s' if len(unknown) > 1 else ''} "
                           f"{', '.join(map(repr, unknown))} (known: {', '.join(OPTION_KEYS)})", str(m.toml_path))
    text = opts.get("letters")
    if text is None:
        linear, rotary, rest = list("XYZ"), list("ABC"), list("UVW")
        out = []
        for a in m.axes:
            pool = linear if a.kind == "prismatic" else rotary
            if not pool and not rest:
                raise MachineError(f"[output.linuxcnc] letters: {len(m.axes)} axes, LinuxCNC has 9 letters "
                                   f"{LETTERS}", str(m.toml_path))
            out.append(pool.pop(0) if pool else rest.pop(0))
        return "".join(out)
    if not isinstance(text, str) or len(text) != len(m.axes) or not all(c in LETTERS for c in text) \
            or len(set(text)) != len(text):
        raise MachineError(f"[output.linuxcnc] letters: need {len(m.axes)} distinct letters of {LETTERS}, "
                           f"one per axis in output order, got {text!r}", str(m.toml_path))
    return text


def comment(text: str) -> str:
    """A ``( )`` comment LinuxCNC neither ends early nor acts on (module docstring)."""
    text = text.replace("(", "[").replace(")", "]").replace("\r", " ").replace("\n", " ")[:COMMENT_MAX]
    if text.lstrip().lower().startswith(ACTIVE_COMMENTS):
        text = "_" + text
    return "(" + text + ")"


class LinuxCncWriter(BlockWriter):
    def __init__(self, out: TextIO, m: Machine, header: list[str], mode_line: str, blend_line: str) -> None:
        self.out = out
        self.n_blocks = 0
        self.blend_line = blend_line  # "G64": back to blending after an exact stop
        self.exact = False
        self.exact_stops = EXACT_STOPS
        self.ended = False
        letters = letters_for(m)
        self._decimals = [DECIMALS[a.kind] for a in m.axes]
        words = axis_fields(m, [f" {c}" for c in letters])
        self._lines = MotionLines(["G0"] + words + ["\n"], ["G1"] + words + [" F", Feed(len(m.axes)), "\n"])
        for line in header:
            out.write(line + "\n")
        out.write(mode_line + "\n")

    def events(self, events: list[Event]) -> None:
        lines, ended = event_lines(events, comment)
        self.ended = self.ended or ended
        for text in lines:
            self.out.write(text + "\n")

    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        """G1 blocks (with ``exact_stops``: a block whose end the plan stops at in G61, the blocks
        after it in G64 again; off by default, module docstring)."""
        written = round_written(values, self._decimals)
        n = len(written)
        first = self.n_blocks == 0
        if not self.exact_stops:
            self.out.write(self._lines.text(written, dts, first))
        else:
            stop = np.zeros(n, bool) if stops is None else np.asarray(stops, bool)
            dts = np.asarray(dts, dtype=float)
            out = []
            k = 0
            if first and n:
                out.append(self._lines.text(written[:1], dts[:1], True))
                k = 1
            while k < n:  # runs of blocks in one path mode, a mode line before each change
                if stop[k] != self.exact:
                    self.exact = bool(stop[k])
                    out.append("G61\n" if self.exact else self.blend_line + "\n")
                change = np.flatnonzero(stop[k:] != self.exact)
                end = k + int(change[0]) if len(change) else n
                out.append(self._lines.text(written[k:end], dts[k:end], False))
                k = end
            self.out.write("".join(out))
        self.n_blocks += n
        return written

    def finish(self) -> None:
        if not self.ended:
            self.out.write("M30\n")


_NUM = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)"
_WORD = re.compile(rf"\s*(?:([A-Za-z])\s*({_NUM})|(\([^()]*\)))")
_MODE_REQUIRED = ("G17", "G21", "G90", "G93")


class LinuxCnc(Dialect):
    """LinuxCNC 2.9 on a trivkins machine: single letters, G21 G90 G93 with G64 blending."""

    name = "linuxcnc"
    suffix = ".ngc"
    reserved = frozenset()  # axis names are not written; letters are checked by letters_for
    chord_fraction = 0.5  # chord tolerance = half the path tolerance; the blends within the other half
    min_block_s = 3 * SERVO_PERIOD_S  # 3 servo periods of the exported configuration
    parabolic_blends = True  # no tangent blending where A B C U V W move (module docstring)

    def check_machine(self, m: Machine) -> None:
        letters_for(m)

    def header_lines(self, m: Machine, info: ProgramInfo) -> list[str]:
        letters = letters_for(m)
        units = ", ".join(f"{c}={a.name} {a.unit}" for c, a in zip(letters, m.axes))
        fields = info.fields()
        fields.insert(1, ("dialect", self.name))
        fields.append(("axes", f"{units}; feed G93 inverse time, F = 60 / block time in s"))
        return header_comments(fields, comment)

    def blend_line(self, info: ProgramInfo) -> str:
        return "G64"

    def mode_line(self, info: ProgramInfo) -> str:
        return "G17 G21 G90 G93 " + self.blend_line(info)

    def interpolation(self, path=None, info=None) -> Interpolation:
        """How LinuxCNC blends the blocks (module docstring): the mode line's ``G64``, the largest
        blend its planner makes, half of the shorter of the two blocks on either side of each
        corner (:class:`~redundpost.dialects.interpolation.ParabolicBlend` without a P); ``G64
        P<tol>`` as older output wrote it, that P read as a bound in joint units; ``G61`` the chord.
        From ``info`` for a program being written, else from the mode line of the file at ``path``
        (its first 200 lines)."""
        if info is not None:
            return ParabolicBlend(math.inf)
        if path is not None:
            with open(path, encoding="utf-8", errors="replace") as fh:
                for _, line in zip(range(200), fh):
                    mode = re.match(r"\s*G17 G21 G90 G93 (?:G64(?: P([0-9]*\.?[0-9]+))?|(G61))\s*$", line)
                    if mode:
                        if mode.group(2):
                            return Chord()
                        return ParabolicBlend(float(mode.group(1)) if mode.group(1) else math.inf)
        return Chord()

    def writer(self, out: TextIO, m: Machine, info: ProgramInfo, files=None) -> LinuxCncWriter:
        self.check_machine(m)
        return LinuxCncWriter(out, m, self.header_lines(m, info), self.mode_line(info), self.blend_line(info))

    def read_header(self, path: str | Path) -> dict[str, str]:
        return read_header_fields(read_lines(path))

    @classmethod
    def detects(cls, head: list[str]) -> bool:
        return any(line.strip() == "(dialect: linuxcnc)" for line in head)

    def read_items(self, path: str | Path, m: Machine) -> Iterator[JointBlock | PassThrough]:
        return read_linuxcnc_lines(read_lines(path), letters_for(m), str(path))

    def read_runs(self, path: str | Path, m: Machine) -> Iterator[JointRun | PassThrough]:
        return read_linuxcnc_runs(path, letters_for(m))


def read_linuxcnc_lines(lines, letters: str, file: str = "<input>") -> Iterator[JointBlock | PassThrough]:
    """Blocks and pass-through words of a linuxcnc-dialect program (module docstring), checked."""
    rules = _Rules(letters, file)
    number = 0
    for number, raw in enumerate(lines, start=1):
        item = rules.line(raw.rstrip("\r\n"), number)
        if item is not None:
            yield item
    rules.finish(number)


def read_linuxcnc_runs(path: str | Path, letters: str) -> Iterator[JointRun | PassThrough]:
    """As :func:`read_linuxcnc_lines` over a file, the motion blocks as :class:`JointRun` columns,
    the emitter's motion lines through the compiled reader (:mod:`redundpost.dialects.fastread`)."""

    return fastread.read_runs(path, list(letters), fastread.STYLE_LETTERS, _Rules(letters, str(path)))


class _Rules(fastread.LineRules):
    """The program-level rules (module docstring), line by line."""

    def __init__(self, letters: str, file: str) -> None:
        super().__init__(file)
        self.order = {c: k for k, c in enumerate(letters)}
        self.count = 0

    def run(self, run: JointRun) -> JointRun:
        """Block numbers (the ordinals) for a run of motion blocks read by the compiled path."""
        number = np.arange(self.count + 1, self.count + 1 + len(run), dtype=np.int64)
        self.count += len(run)
        return JointRun(run.line, number, run.rapid, run.values, run.time_s)

    def line(self, text: str, number: int) -> JointBlock | PassThrough | None:
        file = self.file
        self.open_line(text, number)
        words = _words(text, number, file)
        codes = [(w.upper(), v, col) for w, v, col in words if w != "("]
        if not codes:
            return None  # comments only
        first = codes[0]
        if first[0] == "G" and first[1] in ("0", "1", "00", "01"):
            if not self.modes_seen:
                raise GcodeError("motion block before the mode line 'G17 G21 G90 G93 G64'", file, number, 1)
            self.count += 1
            return _motion(codes, self.order, number, self.count, file, len(text))
        gwords = [c for c in codes if c[0] in "GP"]
        if gwords and self.modes_seen:
            names = [f"{c}{_norm(v)}" for c, v, _ in codes if c == "G"]
            if names == ["G61"] and len(codes) == 1 or names == ["G64"] and [c for c, _, _ in codes] in (["G"], ["G", "P"]):
                return None  # path control: exact stop before a planned stop, blending again after it
            raise GcodeError("outside motion blocks only 'G61' or 'G64' (or 'G64 P<tol>') lines may follow the mode line",
                             file, number, gwords[0][2])
        if gwords:
            names = [f"{c}{_norm(v)}" for c, v, _ in codes if c == "G"]
            others = [c for c in codes if c[0] not in "GP"]
            missing = [g for g in _MODE_REQUIRED if g not in names]
            if others or missing or not ("G61" in names or "G64" in names):
                raise GcodeError("the mode line must be 'G17 G21 G90 G93' with 'G64' (or 'G64 P<tol>') or 'G61', alone"
                                 + (f" (missing {' '.join(missing)})" if missing else ""), file, number,
                                 gwords[0][2])
            self.modes_seen = True
            return None
        bad = [c for c in codes if c[0] not in "MST"]
        if bad:
            raise GcodeError(f"unexpected word {bad[0][0]}{bad[0][1]} (outside motion blocks only M S T words "
                             "and comments)", file, number, bad[0][2])
        if not self.modes_seen:
            raise GcodeError("only comments may come before the mode line", file, number, codes[0][2])
        ends = [c for c in codes if c[0] == "M" and _norm(c[1]) in ("2", "30")]
        if ends:
            if len(codes) != 1:
                raise GcodeError("program end M30/M2 must stand alone on its line", file, number, ends[0][2])
            self.ended_at = number
        return PassThrough(number, tuple(f"{c}{v}" for c, v, _ in codes))


def _words(text: str, line: int, file: str) -> list[tuple[str, str, int]]:
    """(letter, number, 1-based column) per word, ("(", text, column) per comment."""
    out = []
    i = 0
    while i < len(text):
        if text[i] in " \t":
            i += 1
            continue
        m = _WORD.match(text, i)
        if m is None:
            if text[i] == "(":
                raise GcodeError("unclosed or nested comment", file, line, i + 1)
            if text[i] == "=":
                raise GcodeError("'=' is not LinuxCNC G-code: an axis word is a letter and a number "
                                 "(X960.0), not NAME=value", file, line, i + 1)
            if text[i].isalpha():
                raise GcodeError(f"bad number after {text[i]!r} (signed decimal expected)", file, line, i + 2)
            raise GcodeError(f"unexpected character {text[i]!r}", file, line, i + 1)
        if m.group(3) is not None:
            out.append(("(", m.group(3), m.start(3) + 1))
        else:
            out.append((m.group(1), m.group(2), m.start(1) + 1))
        i = m.end()
    return out


def _norm(v: str) -> str:
    x = float(v)
    return str(int(x)) if x.is_integer() else repr(x)


def _motion(codes, order: dict[str, int], line: int, count: int, file: str, end_col: int) -> JointBlock:
    kind = "G0" if float(codes[0][1]) == 0 else "G1"
    values = np.full(len(order), np.nan)
    feed = None
    feed_col = 0
    for c, v, col in codes[1:]:
        if c == "F":
            if feed is not None:
                raise GcodeError("F given twice", file, line, col)
            feed, feed_col = float(v), col
            continue
        if feed is not None:
            raise GcodeError("F must come after the last axis value", file, line, feed_col)
        if c not in order:
            raise GcodeError(f"unexpected word {c}{v} (this machine's letters: {' '.join(order)})", file, line, col)
        k = order[c]
        if not np.isnan(values[k]):
            raise GcodeError(f"axis {c} given twice", file, line, col)
        value = float(v)
        if not math.isfinite(value):
            raise GcodeError("bad number (out of range)", file, line, col + 1)
        values[k] = value
    missing = [c for c, k in order.items() if np.isnan(values[k])]
    if missing:
        raise GcodeError(f"motion block without {', '.join(missing)} (every axis is required)", file, line, end_col + 1)
    time_s = None
    if kind == "G0" and feed is not None:
        raise GcodeError("G0 blocks carry no F", file, line, feed_col)
    if kind == "G1":
        if feed is None:
            raise GcodeError("G1 block without F (inverse time, 1/min)", file, line, end_col + 1)
        if not (feed > 0 and math.isfinite(feed)):
            raise GcodeError("F must be > 0 (inverse time, 1/min)", file, line, feed_col)
        time_s = 60.0 / feed
    return JointBlock(line, count, kind, values, time_s)


# --- the machine's LinuxCNC configuration -------------------------------------------------------

TOOLS = 99
"""Tool table entries T1..T99 (zero offsets: the robot's tool is its TCP frame; the program's T
words pass through and LinuxCNC refuses a T that is not in its table)."""


def export_config(m: Machine, folder: str | Path, sampler_depth: int = 200000) -> list[Path]:
    """Write a LinuxCNC 2.9 configuration for ``m`` into ``folder``: ``<name>.ini``, ``<name>.hal``,
    ``tool.tbl``, an empty ``<name>.var`` and ``run_headless.py`` (the INI's ``[DISPLAY]``).

    trivkins with the machine's letters (``coordinates=`` in joint order, ``kinstype=both``), one
    joint and one axis section per output axis with limits (controller units: sign * joint + offset),
    speeds and accelerations from the machine TOML; servo period 1 ms; homing immediate at the
    axis's home value (HOME_SEARCH_VEL = 0); motor position command looped back as feedback (a
    simulation); tool change and e-stop looped; a HAL ``sampler`` on the servo thread recording
    the joint position commands (``joint.N.pos-cmd``, joint coordinates = the program's values), ``motion.program-line`` and ``motion.motion-type`` (enabled by
    run_headless.py when ``RP_SAMPLES`` is set). Returns the files written (each written to a
    temporary file and renamed).
    """
    folder = Path(folder)
    resolve(folder)  # a symlink loop: an error naming it (exists() would call it missing)
    if folder.exists() and not folder.is_dir():
        raise MachineError(f"{folder} is a file, not a folder", str(folder))
    letters = letters_for(m)
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", m.name)
    files = {f"{stem}.ini": _ini(m, letters, stem), f"{stem}.hal": _hal(m, sampler_depth),
             "tool.tbl": "".join(f"T{i} P{i} Z0 D0 ;redundpost pass-through tool {i}\n" for i in range(1, TOOLS + 1)),
             f"{stem}.var": "",
             "run_headless.py": (resources.files("redundpost.dialects") / "linuxcnc_headless.py").read_text("utf-8")}
    pending: list[PendingFile] = []
    try:
        for name, text in files.items():  # one by one: a failure discards the ones already begun
            pending.append(PendingFile(folder / name))
            pending[-1].fh.write(text)
        for p in pending:
            p.commit()
        (folder / "run_headless.py").chmod(0o755)
    except OSError as err:  # a read-only folder, a full disk, a file in the way
        for p in pending:
            p.discard()
        raise RedundpostError(f"{folder}: cannot write the LinuxCNC configuration: {err.strerror or err}") from None
    except BaseException:
        for p in pending:
            p.discard()
        raise
    return [folder / name for name in files]


def _limits(a) -> tuple[float, float]:
    lo = a.sign * a.lower * a.scale + a.offset
    hi = a.sign * a.upper * a.scale + a.offset
    return min(lo, hi), max(lo, hi)


def _ini(m: Machine, letters: str, stem: str) -> str:
    lin = [a for c, a in zip(letters, m.axes) if c in "XYZUVW"]
    rot = [a for c, a in zip(letters, m.axes) if c in "ABC"]
    out = [
        f"# LinuxCNC 2.9 configuration of machine {m.name}, written by redundpost machine export linuxcnc.",
        "# Runs redundpost's linuxcnc-dialect programs headless (a simulation: commands loop back as feedback):",
        f"#   RP_PROGRAM=/abs/path/prog.ngc linuxcnc {stem}.ini      (as a non-root user: rtapi_app refuses root)",
        "# Letters (trivkins joint i = i-th letter): " + ", ".join(f"{c}={a.name}" for c, a in zip(letters, m.axes)),
        "", "[EMC]", "VERSION = 1.1", f"MACHINE = redundpost-{stem}", "DEBUG = 0",
        "", "[DISPLAY]", "DISPLAY = ./run_headless.py", "CYCLE_TIME = 0.05", f"GEOMETRY = {letters}",
        "", "[TASK]", "TASK = milltask", "CYCLE_TIME = 0.001",
        "", "[RS274NGC]", f"PARAMETER_FILE = {stem}.var",
        "", "[EMCMOT]", "EMCMOT = motmod", "COMM_TIMEOUT = 4.0", f"SERVO_PERIOD = {round(SERVO_PERIOD_S * 1e9)}",
        "", "[EMCIO]", "EMCIO = io", "CYCLE_TIME = 0.100", "TOOL_TABLE = tool.tbl",
        "", "[HAL]", f"HALFILE = {stem}.hal",
        "", "[TRAJ]", f"COORDINATES = {' '.join(letters)}", "LINEAR_UNITS = mm", "ANGULAR_UNITS = degree",
    ]
    if lin:
        vmax = max(a.max_speed * a.scale for a in lin)
        out += [f"DEFAULT_LINEAR_VELOCITY = {vmax / 10:g}", f"MAX_LINEAR_VELOCITY = {vmax:g}"]
    if rot:
        vmax = max(a.max_speed * a.scale for a in rot)
        out += [f"DEFAULT_ANGULAR_VELOCITY = {vmax / 10:g}", f"MAX_ANGULAR_VELOCITY = {vmax:g}"]
    # No [TRAJ] MAX_*_ACCELERATION: LinuxCNC applies it to the vector of all linear (X Y Z U V W)
    # or all angular letters together, which here mixes the rail with wrist joints; the per-joint
    # and per-axis limits below are the machine's (the wing ran in the same time with and without).
    out += ["NO_FORCE_HOMING = 1",
            "", "[KINS]", f"KINEMATICS = trivkins coordinates={letters} kinstype=both", f"JOINTS = {len(m.axes)}"]
    for i, (c, a) in enumerate(zip(letters, m.axes)):
        lo, hi = _limits(a)
        home = a.sign * a.home * a.scale + a.offset
        unit = a.unit
        body = [f"MIN_LIMIT = {lo:g}", f"MAX_LIMIT = {hi:g}", f"MAX_VELOCITY = {a.max_speed * a.scale:g}",
                f"MAX_ACCELERATION = {a.max_acc * a.scale:g}"]
        out += ["", f"[AXIS_{c}]", f"# {a.name} ({unit}, {unit}/s, {unit}/s^2)"] + body
        out += ["", f"[JOINT_{i}]", f"# {a.name}", f"TYPE = {'ANGULAR' if c in 'ABC' else 'LINEAR'}"] + body + [
            f"HOME_OFFSET = {home:g}", f"HOME = {home:g}", "HOME_SEARCH_VEL = 0", "HOME_LATCH_VEL = 0",
            "HOME_SEQUENCE = 0"]
    return "\n".join(out) + "\n"


def _hal(m: Machine, depth: int) -> str:
    n = len(m.axes)
    out = ["# HAL of the redundpost LinuxCNC simulation: commands loop back as feedback.",
           "loadrt [KINS]KINEMATICS",
           "loadrt [EMCMOT]EMCMOT servo_period_nsec=[EMCMOT]SERVO_PERIOD num_joints=[KINS]JOINTS",
           f"# sampler: {n} joint positions, motion.program-line, motion.motion-type (run_headless.py RP_SAMPLES)",
           f"loadrt sampler depth={depth} cfg={'f' * n}ss",
           "addf motion-command-handler servo-thread",
           "addf motion-controller servo-thread",
           "addf sampler.0 servo-thread",
           "setp sampler.0.enable 0"]
    for i in range(n):
        out.append(f"net j{i}motor joint.{i}.motor-pos-cmd => joint.{i}.motor-pos-fb")
        out.append(f"net j{i}pos joint.{i}.pos-cmd => sampler.0.pin.{i}")
    out += [f"net pline motion.program-line => sampler.0.pin.{n}",
            f"net mtype motion.motion-type => sampler.0.pin.{n + 1}",
            "net estop-loop iocontrol.0.user-enable-out => iocontrol.0.emc-enable-in",
            "net tool-prep-loop iocontrol.0.tool-prepare => iocontrol.0.tool-prepared",
            "net tool-change-loop iocontrol.0.tool-change => iocontrol.0.tool-changed"]
    return "\n".join(out) + "\n"
