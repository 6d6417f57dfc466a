"""The ``krl`` dialect: KUKA KRL for KRC4 / KSS 8.x, a timed joint-space spline with the rail as E1.

Nothing here has run on a KUKA controller yet; every statement form is one that controller-written
or controller-tested KRL uses, or two independent time-block generators write (the research notes
of issue 11 give the sources and the open points to check on a controller first). Files, with
Windows line ends (CRLF) like the controller's own::

    WING.src          main program: header, INI fold, tool/base, approach to the start posture,
                      then one call per motion module, in order
    WING_001.src      motion modules: PTP_SPLINE blocks of SPTP segments, each with a TIME_BLOCK
    WING_002.src      ...

Main program (``-o WING.src``; the module name is the file stem, an identifier of at most 20
characters so that ``_NNN`` fits KRL's 24)::

    &ACCESS RVP
    &REL 1
    &PARAM TEMPLATE = C:\\KRC\\Roboter\\Template\\vorgabe
    &PARAM EDITMASK = *
    DEF WING( )
    ;redundpost 0.1.0 joint program
    ;dialect: krl
    ;source: wing-edge.nc                       ... the header fields of every dialect
    ;FOLD INI ... BAS (#INITMOV,0 ) ... ;ENDFOLD (INI)
    BAS (#TOOL,1)
    BAS (#BASE,0)
    $ADVANCE = 3
    $VEL_AXIS[1] = 20 ... $VEL_EXTAX[1] = 20        approach at 20 % (BCO run), exact stop
    SPTP {A1 90.00000,A2 -52.05508,A3 95.94000,A4 0.00000,A5 46.11508,A6 0.00000,E1 960.0000}
    $VEL_AXIS[1] = 100 ... $ACC_EXTAX[1] = 100      timed part: limits at 100 %, the time blocks set the pace
    ;@ T1 M6
    WING_001( )
    END

Motion module::

    DEF WING_001( )
    PTP_SPLINE
      SPTP {A1 90.00000,...,E1 960.0000}            the block's start = where the robot stands
      TIME_BLOCK START
      SPTP {A1 90.00000,...,E1 960.0000}
      TIME_BLOCK PART = 0.083189                    this segment's share of the block time, %
      ...
      TIME_BLOCK END = 4.808333                     the block time, s (the wing's plunge: it ends at a stop)
    ENDSPLINE
    END

- Targets: E6AXIS aggregates, inline (no declarations, so no ``.dat``): A1..A6 in deg (5
  decimals), the rail E1 in mm (4 decimals; KRL's REAL is a 32-bit float, ~1 um at 8.5 m).
  Which machine axis is which component: ``[output.krl] components`` (one per axis in output
  order), else revolute axes A1..A6 and prismatic axes E1..E6 in output order.
- Timing: one ``TIME_BLOCK`` per PTP_SPLINE block: ``PART`` after every segment (percent of the
  block time, 6 decimals, rounded by largest remainder so they add up to exactly 100), ``END`` the
  block time in s (6 decimals). The axis limits are set to 100 % before the timed part so the time
  block, not the limits, sets the pace; the planned joint speeds and accelerations are inside the
  machine TOML's limits. The rail's speed and acceleration are ``$VEL_EXTAX[1]`` / ``$ACC_EXTAX[1]``
  (external axis n is ``$VEL_EXTAX[n]``, never ``$VEL_AXIS[6 + n]``, which the controller rejects).
- Blocks: a PTP_SPLINE block ends only where the plan and every axis rest (``stops``: the
  controller stops between spline blocks, no ``C_SPL``, so a block ending where the null space
  still moves the rail would stop it there); between such points a block is kept whole,
  ``max_segments`` does not cut it. A block never spans modules; a motion module ends before it
  would exceed ``max_module_bytes`` (default 2,000,000 bytes: KRC4 controllers refuse large
  modules), a block too large for a module of its own is refused, and so is a program (all its
  files) over ``max_program_bytes`` (default 4,000,000: a KRC4, KSS 8.3, holds about 4 MB of
  programs). A new block starts with the posture the robot stands at (the previous block's last
  target).
- Segments: the density merges those shorter than ``min_segment_s`` (default 0.012 s, the KRC4's
  interpolation cycle) where the tolerance allows (:meth:`Krl.min_segment_s`, density module).
- A dwell (a segment that does not move) ends the block and becomes ``WAIT SEC t``.
- Rail limits: ``$VEL_EXTAX`` / ``$ACC_EXTAX`` are the percent asked for times the cell's
  reduction factors ``red_vel_extax_percent`` / ``red_acc_extax_percent`` (default 100), whole
  percent rounded down, as KUKA's bas.src applies RedVelExAx / RedAccExAx.
- M, S, T words are cell-specific on a robot (spindle outputs, tool change programs): they are
  kept in place as ``;@ S18000 M3`` comment lines for the integrator to replace, between blocks
  where the axes rest. A program stop (``M0``, ``M1``, ``M6``, ``M60``: the time law brings every
  axis to rest before it) always stands between blocks: ``M0`` is followed by ``HALT`` (KRL's
  program stop: the robot waits for Start), ``M1`` (KRL has no optional stop switch) and the tool
  change ``T1 M6`` stay placeholders at the rest for the cell's own statements. Due while an axis moves (inside a block, where KRL allows no statement),
  they become a path trigger at the point reached, ``TRIGGER WHEN PATH=0 ONSTART DELAY=0 DO
  NAME_EV(n) PRIO=-1 ;@ M8`` before the next segment, calling the event module ``NAME_EV.src``
  whose ``CASE n`` holds the placeholder; comments due there follow the block. Comments
  elsewhere as ``; text``. The program ends with ``END`` (an ``M30`` is not written).
- Module names: a KRL identifier of at most 20 characters (24 with ``_001``), neither a KRL
  keyword nor a KUKA system module (:data:`KEYWORDS`, :data:`SYSTEM_MODULES`).

The reader (``verify``) follows the main program's calls into the module files beside it and
yields the approach as the ``G0`` block, every timed segment as a ``G1`` block with its time
PART / 100 * END, every ``WAIT SEC`` as a block that holds the posture; the ``;@`` words as
pass-through (a trigger's between the segments it stands between). It checks the structure above (PARTs of a block adding up to 100, a block starting
where the robot stands). Line numbers in its errors and in verify's verdict are those of the
file named. The controller joins SPTP targets by a spline in time: :meth:`Krl.interpolation`
is the model verify measures (a C2 cubic spline clamped at rest at the block's ends), the density
keeps the targets that spline needs, and krl plans with the jerk limit by default
(:attr:`Krl.smooth_time_law`: a C2 spline cannot follow a trapezoid's acceleration steps).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TextIO

import numpy as np

from redundpost.dialects.base import (DECIMALS, BlockWriter, Dialect, Fixed, Int, JointBlock, LineFormat,
                                     PassThrough, ProgramInfo, round_written)
from redundpost.dialects.interpolation import TimeSpline
from redundpost.errors import GcodeError, MachineError, UsageError
from redundpost.inputs.rs274.parser import read_lines
from redundpost.machine.model import Machine
from redundpost.program import Event, is_stop

NL = "\r\n"
OPTION_KEYS = ("components", "max_segments", "max_module_bytes", "max_program_bytes", "min_segment_s", "tool",
               "base", "approach_percent", "red_vel_extax_percent", "red_acc_extax_percent")
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,19}")
COMPONENTS = [f"A{i}" for i in range(1, 7)] + [f"E{i}" for i in range(1, 7)]
KEYWORDS = frozenset("""
    AND ANIN ANOUT AXIS B_AND B_EXOR B_NOT B_OR BOOL BRAKE CASE CAST_FROM CAST_TO CCLOSE CHANNEL CHAR CIRC
    CIRC_REL CONFIRM CONST CONST_VEL CONTINUE COPEN CREAD CWRITE DECL DEF DEFAULT DEFDAT DEFFCT DELAY DIGIN
    DISTANCE DIV DO E3AXIS E3POS E6AXIS E6POS ELSE END ENDDAT ENDFCT ENDFOR ENDIF ENDLOOP ENDSPLINE ENDSWITCH
    ENDWHILE ENUM EXIT EXOR EXT EXTFCT FALSE FOR FRAME GLOBAL GOTO HALT IF IMPORT INT INTERRUPT IS LIN LIN_REL
    LOOP MAXIMUM MINIMUM NOT ONSTART OR PATH POS PRIO PTP PTP_REL PTP_SPLINE PUBLIC PULSE REAL REPEAT RESUME
    RETURN SCIRC SEC SIGNAL SLIN SPL SPLINE SPTP STEP STRUC SWITCH THEN TIME_BLOCK TO TRIGGER TRUE UNTIL WAIT
    WHEN WHILE WITH""".split())
"""KRL's keywords and type names: no module may be called so (KRL names ignore case)."""
SYSTEM_MODULES = frozenset("BAS IR_STOPM SPS SPS2 CELL P00 MASREF_MAIN MASREF_USER TOOL_CAL".split())
"""Modules of KUKA's own R1 / System folders (KSS 8.x) a program module must not shadow; the
``$``-named data lists ($CONFIG, $MACHINE, $ROBCOR, $OPTION, $CUSTOM) cannot be met by a KRL
identifier at all."""


class KrlOptions:
    """``[output.krl]`` of the machine TOML, checked (module docstring)."""

    def __init__(self, m: Machine) -> None:
        raw = dict(m.defaults.output.dialect_options.get("krl", {}))
        where = str(m.toml_path)
        unknown = [k for k in raw if k not in OPTION_KEYS]
        if unknown:
            raise MachineError(f"[output.krl] unknown key{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(map(repr, unknown))} (known: {', '.join(OPTION_KEYS)})", where)
        comps = raw.get("components")
        if comps is None:
            rev = [f"A{i}" for i in range(1, 7)]
            ext = [f"E{i}" for i in range(1, 7)]
            comps = []
            for a in m.axes:
                pool = rev if a.kind == "revolute" else ext
                if not pool:
                    raise MachineError(f"[output.krl] components: more {a.kind} axes than KRL has "
                                       "(A1..A6, E1..E6); give components", where)
                comps.append(pool.pop(0))
        if (not isinstance(comps, list) or len(comps) != len(m.axes) or len(set(comps)) != len(comps)
                or not all(c in COMPONENTS for c in comps)):
            raise MachineError(f"[output.krl] components: need {len(m.axes)} distinct names of "
                               f"A1..A6 E1..E6, one per axis in output order, got {comps!r}", where)
        self.components: list[str] = comps

        def integer(key: str, default: int, lo: int) -> int:
            v = raw.get(key, default)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise MachineError(f"[output.krl] {key}: must be a whole number >= {lo}, got {v!r}", where)
            return v

        self.max_segments = integer("max_segments", 500, 2)
        self.max_module_bytes = integer("max_module_bytes", 2_000_000, 10_000)
        self.max_program_bytes = integer("max_program_bytes", 4_000_000, 10_000)
        seg = raw.get("min_segment_s", 0.012)
        if not isinstance(seg, (int, float)) or isinstance(seg, bool) or not (0 < seg < 1):
            raise MachineError(f"[output.krl] min_segment_s: must be a duration in (0, 1) s, got {seg!r}", where)
        self.min_segment_s = float(seg)
        self.tool = integer("tool", 1, 0)
        self.base = integer("base", 0, 0)
        self.approach_percent = integer("approach_percent", 20, 1)
        if self.approach_percent > 100:
            raise MachineError(f"[output.krl] approach_percent: must be 1..100, got {self.approach_percent}", where)
        self.red_vel_extax = integer("red_vel_extax_percent", 100, 1)
        self.red_acc_extax = integer("red_acc_extax_percent", 100, 1)
        for key, v in (("red_vel_extax_percent", self.red_vel_extax), ("red_acc_extax_percent", self.red_acc_extax)):
            if v > 100:
                raise MachineError(f"[output.krl] {key}: must be 1..100, got {v}", where)

    def extax_percent(self, pct: int, reduction: int) -> int:
        """An external axis' $VEL_EXTAX / $ACC_EXTAX value for ``pct`` % of the axis limit under
        the cell's reduction factor (percent, as KUKA's bas.src applies RedVelExAx / RedAccExAx):
        whole percent, rounded down (never above what the cell allows), at least 1."""
        return max(1, pct * reduction // 100)


def comment(text: str) -> str:
    return ";" + text.replace("\r", " ").replace("\n", " ")


PART_DECIMALS = 6
"""Decimals of TIME_BLOCK PART (percent): rounded by largest remainder, a segment's time is then
within 1e-8 of the block time of its own (1 us in a 97 s block; with 4 decimals it would be 97 us,
2 % of a 4 ms segment), the block's total exact. Seven significant digits, what KRL's 32-bit REAL
holds."""


def shares(times) -> list[str]:
    """Percent of the total per time, PART_DECIMALS decimals, adding up to exactly 100 (largest
    remainder: the floors, then +1 to the largest remainders, ties to the earlier segment).
    Vectorised; :func:`shares_python` is the same per element (the contract, and the path for
    inputs whose percentages are not finite, where it raises as Python does)."""
    base = _share_units(times)
    if base is None:
        return shares_python(np.asarray(times, dtype=np.float64).tolist())
    return _PART.render(np.zeros((len(base), 0)), base[:, None]).split("\n")[:-1]


def _share_units(times, total: float | None = None) -> np.ndarray | None:
    """:func:`shares` as integers in units of 10^-PART_DECIMALS %; None where Python must decide.
    ``total``: ``math.fsum`` of the times, where the caller has it."""
    times = np.asarray(times, dtype=np.float64)
    if total is None:
        total = math.fsum(times.tolist())
    scale = 10 ** PART_DECIMALS
    if 0.0 < total < math.inf and times.min() >= 0.0:  # (min is NaN if any is) each share in [0, 1]
        units = times / total * 100 * scale  # the same IEEE operations, in the same order
    else:
        with np.errstate(all="ignore"):
            units = times / total * 100 * scale
        if total == 0.0 or not np.all(np.isfinite(units)):
            return None
    base = np.floor(units).astype(np.int64)
    rest = 100 * scale - int(base.sum())
    order = np.argsort(base - units, kind="stable")  # by remainder, ties by position
    base[order[:rest]] += 1
    return base


def shares_python(times: list[float]) -> list[str]:
    """:func:`shares`, element by element."""
    total = math.fsum(times)
    scale = 10 ** PART_DECIMALS
    units = [t / total * 100 * scale for t in times]
    base = [math.floor(u) for u in units]
    rest = 100 * scale - sum(base)
    order = sorted(range(len(units)), key=lambda i: (base[i] - units[i], i))
    for i in order[:rest]:
        base[i] += 1
    return [f"{b // scale}.{b % scale:0{PART_DECIMALS}d}" for b in base]


_PART = LineFormat([Int(0, PART_DECIMALS), "\n"])


class KrlWriter(BlockWriter):
    """Main program to ``out``, motion modules through ``open_sibling`` (module docstring)."""

    def __init__(self, out: TextIO, m: Machine, info: ProgramInfo, name: str,
                 open_sibling: Callable[[str], TextIO], header: list[str]) -> None:
        self.out, self.m, self.name, self.open_sibling = out, m, name, open_sibling
        self.o = KrlOptions(m)
        self.n_blocks = 0
        self._decimals = [DECIMALS[a.kind] for a in m.axes]
        order = sorted(range(len(m.axes)), key=lambda k: COMPONENTS.index(self.o.components[k]))
        fields: list = ["  SPTP {"]  # targets are kept indented, as in a spline block
        for i, k in enumerate(order):
            fields += [("," if i else "") + f"{self.o.components[k]} ", Fixed(k, self._decimals[k])]
        self._target = LineFormat(fields + ["}\n"])
        # a spline segment: its target and its share of the block time (integer column 0, 10^-6 %)
        self._segment = LineFormat(fields + ["}" + NL + "  TIME_BLOCK PART = ", Int(0, PART_DECIMALS), NL])
        ext = [c for c in self.o.components if c.startswith("E")]
        rob = [c for c in self.o.components if c.startswith("A")]
        vel_ext = lambda pct: self.o.extax_percent(pct, self.o.red_vel_extax)  # noqa: E731
        acc_ext = lambda pct: self.o.extax_percent(pct, self.o.red_acc_extax)  # noqa: E731
        self._limits = lambda pct, acc: (
            [f"$VEL_AXIS[{c[1]}] = {pct}" for c in rob] + [f"$VEL_EXTAX[{c[1]}] = {vel_ext(pct)}" for c in ext]
            + ([f"$ACC_AXIS[{c[1]}] = {pct}" for c in rob] + [f"$ACC_EXTAX[{c[1]}] = {acc_ext(pct)}" for c in ext]
               if acc else []))
        self.main: list[str] = ["&ACCESS RVP", "&REL 1", r"&PARAM TEMPLATE = C:\KRC\Roboter\Template\vorgabe",
                                "&PARAM EDITMASK = *", f"DEF {name}( )"] + header + [
            ";FOLD INI", "  ;FOLD BASISTECH INI", "    GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )",
            "    INTERRUPT ON 3", "    BAS (#INITMOV,0 )", "  ;ENDFOLD (BASISTECH INI)", "  ;FOLD USER INI",
            "  ;ENDFOLD (USER INI)", ";ENDFOLD (INI)", f"BAS (#TOOL,{self.o.tool})", f"BAS (#BASE,{self.o.base})",
            "$ADVANCE = 3"]
        self.modules = 0
        self.module: list[str] | None = None  # text of the open motion module, pieces of whole lines (NL ends)
        self.module_bytes = 0
        self.block: list[tuple[str, object]] = []  # ("segs", (rows, dts)) / ("line", text) of the open spline block
        self.segments = 0
        self.last: str | None = None  # the last target written (text, indented)
        self.last_row: np.ndarray | None = None  # its values (as written)
        self.pending: list[str] = []  # event lines waiting for the next block or the main program
        # closed spline blocks and WAIT lines not yet in a module, in order (_flush writes them,
        # every block's targets in one render call)
        self.queue: list[tuple] = []
        self.event_cases: list[list[str]] = []  # per path trigger (number = index + 1): its placeholder lines
        self.program_bytes = 0  # of the files written so far (main program counted at the end)

    # --- BlockWriter --------------------------------------------------------------------------
    def events(self, events: list[Event]) -> None:
        """Per source line: its M S T words as one ``;@`` line (with ``HALT`` after it for an
        ``M0``), then its comments as ``;`` lines. A program stop among them (``M0``, ``M1``,
        ``M6``, ``M60``: the plan rests there) ends the open spline block, so its lines stand
        between blocks where the axes rest, never in a path trigger."""
        texts: list[str] = []
        line, words, notes, halt = None, [], [], False
        for ev in events + [None]:
            if ev is None or ev.line != line:
                if words:
                    texts.append(";@ " + " ".join(words))
                if halt:
                    texts.append("HALT")
                texts += notes
                if ev is None:
                    break
                line, words, notes, halt = ev.line, [], [], False
            if ev.kind == "comment":
                notes.append(comment(" " + ev.text))
            else:
                words.append(ev.text)
                halt |= is_stop(ev) and float(ev.text[1:]) == 0.0
        if self.block and any(is_stop(ev) for ev in events):
            self._close_block()
        if self.block:  # where in the block is decided when it closes (_close_block)
            self.block.append(("event", texts))
        else:
            self.pending.extend(texts)

    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        """The first block of the program is the approach in the main program; then a segment per
        block into the open spline block, which closes when full or where the plan stops; a block
        that does not move (its target written as the previous one) is a dwell, ``WAIT SEC``."""
        written = round_written(values, self._decimals)
        n = len(written)
        if n == 0:
            return written
        stop = np.zeros(n, bool) if stops is None else np.asarray(stops, bool)
        dts = np.asarray(dts, dtype=float)
        k = 0
        if self.n_blocks == 0:
            self.main += self.pending
            self.pending = []
            self.main.append(f";approach to the start posture (BCO run), {self.o.approach_percent} % axis "
                             "speed, exact stop")
            self.main += self._limits(self.o.approach_percent, False)
            self.main.append(self._text(written[0])[2:])
            self.main.append(";timed part: limits at 100 %, the time blocks set the pace")
            self.main += self._limits(100, True)
            self.last, self.last_row = self._text(written[0]), written[0]
            k = 1
        dwells = self._dwells(written, k)
        halts = np.flatnonzero(stop)
        for d in dwells + [n]:
            self._segments(written, dts, halts, k, d)
            if d < n:  # no motion: a dwell
                self._close_block()
                self.queue.append(("text", f"WAIT SEC {dts[d]:.6f}" + NL))
            k = d + 1
        self._flush()
        self.last, self.last_row = self._text(written[-1]), written[-1]
        self.n_blocks += n
        return written

    def _text(self, row: np.ndarray) -> str:
        """The target of one row, indented (``  SPTP {...}``)."""
        return self._target.render(row[None, :])[:-1]

    def _dwells(self, written: np.ndarray, k: int) -> list[int]:
        """Rows from k on whose target is written as the previous one. Compared by value, which
        for finite values of moderate size is comparing the text (each written value is the
        double nearest to its digits); otherwise by the text itself."""
        prev = np.concatenate([self.last_row[None, :], written[:-1]])
        if np.all(np.abs(written) < 1e9) and np.all(np.abs(self.last_row) < 1e9):
            same = np.all(written == prev, axis=1)
            same[:k] = False
            return np.flatnonzero(same).tolist()
        texts = self._target.render(np.concatenate([self.last_row[None, :], written])).split("\n")
        return [i for i in range(k, len(written)) if texts[i + 1] == texts[i]]

    def _segments(self, written: np.ndarray, dts: np.ndarray, halts: np.ndarray, s: int, e: int) -> None:
        """Moving blocks s..e-1 as segments of spline blocks (opened with the posture before s)."""
        while s < e:
            if not self.block:
                self.block += [("line", "PTP_SPLINE"), ("start", written[s - 1]) if s else ("line", self.last),
                               ("line", "  TIME_BLOCK START")]
            h = int(np.searchsorted(halts, s))
            halt = h < len(halts) and halts[h] < e
            end = int(halts[h]) + 1 if halt else e
            self.block.append(("segs", (written[s:end], dts[s:end])))
            self.segments += end - s
            if halt:  # every axis rests here: the one place where a block may end (an exact stop)
                self._close_block()
            s = end

    def finish(self) -> None:
        self._close_block()
        self._flush()
        self._close_module()
        if self.event_cases:
            self._write_file(self.name + "_EV.src", self._event_module())
        self.main += self.pending
        self.main.append("END")
        text = NL.join(self.main) + NL
        self._count(len(text.encode()))
        self.out.write(text)

    def _event_module(self) -> str:
        """The subprogram the path triggers call: one CASE per trigger with its placeholder lines."""
        lines = [f"DEF {self.name}_EV(N:IN)", "  INT N",
                 f";the path events of {self.name} (TRIGGER ... DO {self.name}_EV(n) in its spline blocks):",
                 ";replace each ;@ placeholder by the cell's statements (they run as the trigger's subprogram,",
                 ";while the robot moves on)", "  SWITCH N"]
        for k, words in enumerate(self.event_cases, start=1):
            lines += [f"    CASE {k}"] + [f"      {w}" for w in words]
        lines += ["  ENDSWITCH", "END"]
        return NL.join(lines) + NL

    def _count(self, size: int) -> None:
        """Add a file's bytes to the program's total; refused above ``max_program_bytes``."""
        self.program_bytes += size
        if self.program_bytes > self.o.max_program_bytes:
            raise UsageError(
                f"krl: the program needs more than {self.o.max_program_bytes:,} bytes "
                f"([output.krl] max_program_bytes; a KRC4 holds about 4 MB of programs, KSS 8.3): convert the "
                "part in pieces, or load its modules one by one (DirLoader, streaming) and raise the limit")

    def _write_file(self, name: str, text: str) -> None:
        self._count(len(text.encode()))
        fh = self.open_sibling(name)
        fh.write(text)

    # --- blocks and modules -------------------------------------------------------------------
    def _close_block(self) -> None:
        """The open spline block with its time shares, into the queue (:meth:`_flush` writes it)."""
        if not self.block:
            return
        times = np.concatenate([v[1] for kind, v in self.block if kind == "segs"])
        total = math.fsum(times.tolist())
        base = _share_units(times, total)
        if base is None:  # Python decides (and raises where it does)
            base = np.array([int(p.replace(".", "")) for p in shares_python(times.tolist())], dtype=np.int64)
        last_seg = max(i for i, (kind, _) in enumerate(self.block) if kind == "segs")
        # events after the last segment: after ENDSPLINE, where the axes rest; between segments:
        # a path trigger at the point reached (no statement may stand inside a spline block), its
        # placeholder in the event module; comments there follow the block
        after = [t for kind, v in self.block[last_seg + 1:] if kind == "event" for t in v]
        items: list[tuple[str, object]] = []
        for kind, v in self.block[:last_seg + 1]:
            if kind != "event":
                items.append((kind, v))
                continue
            words = [t for t in v if t.startswith(";@ ")]
            after += [t for t in v if not t.startswith(";@ ")]
            if words:
                self.event_cases.append(words)
                items.append(("line", f"  TRIGGER WHEN PATH=0 ONSTART DELAY=0 DO {self.name}_EV({len(self.event_cases)}) "
                                      f"PRIO=-1 {' '.join(words)}"))
        self.queue.append(("block", items, base, total, after))
        self.block, self.segments = [], 0

    def _flush(self) -> None:
        """The queued blocks and lines into the motion modules, in order: the segments of all
        blocks in one render call, their start targets in another."""
        blocks = [job for job in self.queue if job[0] == "block"]
        segs = [v[0] for job in blocks for kind, v in job[1] if kind == "segs"]
        starts = [v for job in blocks for kind, v in job[1] if kind == "start"]
        seg_texts = iter(self._segment.render_groups(np.concatenate(segs), np.concatenate([j[2] for j in blocks])[:, None],
                                                     [len(r) for r in segs]) if segs else [])
        start_texts = iter(self._target.render_groups(np.array(starts), None, [1] * len(starts)) if starts else [])
        for job in self.queue:
            if job[0] == "text":
                self._module_text(job[1])
                continue
            _, items, _, total, after = job
            pieces: list[str] = []
            for kind, v in items:
                if kind == "segs":
                    pieces.append(next(seg_texts))
                elif kind == "start":
                    pieces.append(next(start_texts)[:-1] + NL)
                else:
                    pieces.append((v if v == "PTP_SPLINE" or v.startswith("  ") else "  " + v) + NL)
            pieces.append(f"  TIME_BLOCK END = {total:.6f}{NL}ENDSPLINE{NL}")
            self._module_text("".join(pieces))
            self.pending += after
        self.queue = []

    def _module_text(self, text: str) -> None:
        """Whole lines (each ending NL) into the open motion module (a new one when this one would
        grow too large), the events waiting since the last block first."""
        text = "".join(t + NL for t in self.pending) + text
        self.pending = []
        size = len(text)
        if size + 40 > self.o.max_module_bytes:  # its own module with DEF and END would be too large
            raise UsageError(f"krl: a spline block of {size:,} bytes (between two points where every axis "
                             f"rests) does not fit a module of [output.krl] max_module_bytes = "
                             f"{self.o.max_module_bytes:,}; a block may not be cut where an axis moves")
        if self.module is not None and self.module_bytes + size + 8 > self.o.max_module_bytes:
            self._close_module()
        if self.module is None:
            self.modules += 1
            if self.modules > 999:
                raise UsageError("krl: more than 999 motion modules; raise [output.krl] max_module_bytes")
            self.module = [f"DEF {self.name}_{self.modules:03d}( )" + NL]
            self.module_bytes = len(self.module[0])
        self.module.append(text)
        self.module_bytes += size

    def _close_module(self) -> None:
        if self.module is None:
            return
        self.module.append("END" + NL)
        name = f"{self.name}_{self.modules:03d}"
        self.main.append(f"{name}( )")
        self._write_file(name + ".src", "".join(self.module))
        self.module = None


class Krl(Dialect):
    """KUKA KRC4 / KSS 8.x: SPTP segments in timed PTP_SPLINE blocks, rail as E1, split into modules."""

    name = "krl"
    suffix = ".src"
    reserved = frozenset()
    chord_fraction = 0.5  # half the path tolerance for the density's chord and spline tests
    smooth_time_law = True  # the KRC4's spline is C2: trapezoids' acceleration steps leave the path
    # the time-optimal law, with the S-curve's jerk limit (smooth_time_law); at block ends that
    # carry speed where the joints turn it keeps a joint velocity step (verify --jerk fails there)
    default_time_law = "optimal"
    writes_stops = True  # a spline block ends at each of the writer's stops
    min_block_s = 0.024  # 2 cycles of the KRC4's 12 ms interpolation clock (research notes of issue 11;
    # the 4 ms clock is the sensor / position-control cycle): shorter segments add nothing there

    def check_machine(self, m: Machine) -> None:
        KrlOptions(m)

    def interpolation(self, path=None, info=None) -> TimeSpline:
        """A KRC4 joins the timed ``SPTP`` targets of a ``PTP_SPLINE`` block by a spline in time:
        modelled as the C2 cubic spline through them, clamped at rest at the block's ends
        (:class:`~redundpost.dialects.interpolation.TimeSpline`; a KRC4 must confirm the form)."""
        return TimeSpline("clamped")

    def min_segment_s(self, m: Machine) -> float:
        return KrlOptions(m).min_segment_s

    def header_lines(self, m: Machine, info: ProgramInfo) -> list[str]:
        comps = KrlOptions(m).components
        fields = info.fields()
        fields.insert(1, ("dialect", self.name))
        units = ", ".join(f"{c}={a.name} {a.unit}" for c, a in zip(comps, m.axes))
        fields.append(("axes", f"{units}; timed by TIME_BLOCK (PART % of END s)"))
        return [comment(v if not k else f"{k}: {v}") for k, v in fields]

    def module_name(self, target: Path | None) -> str:
        if target is None:
            raise UsageError("the krl dialect writes a main program and motion modules beside it: "
                             "-o - (stdout) is not possible, name a file NAME.src")
        stem = target.name[:-4] if target.name.lower().endswith(".src") else target.name
        if not NAME.fullmatch(stem):
            raise UsageError(f"-o {target}: a KRL module name is a letter or _ then letters, digits or _, "
                             f"at most 20 characters (the motion modules add _001, KRL names have at most 24), "
                             f"got {stem!r}")
        if stem.upper() in KEYWORDS:
            raise UsageError(f"-o {target}: {stem!r} is a KRL keyword, not a module name; choose another name")
        if stem.upper() in SYSTEM_MODULES:
            raise UsageError(f"-o {target}: {stem!r} is a module of the KUKA system software (KSS); a program "
                             "of that name would shadow it: choose another name")
        return stem

    @staticmethod
    def _identifier(text: str) -> str:
        stem = re.sub(r"[^A-Za-z0-9_]", "_", text)[:20]
        if not stem or stem[0].isdigit() or stem.upper() in KEYWORDS or stem.upper() in SYSTEM_MODULES:
            return ("P" + stem)[:20]  # a keyword or system module name would be refused (module_name)
        return stem

    def default_output(self, src: Path) -> Path:
        """``<stem>.src`` next to the input, the stem made a KRL identifier (``wing-edge`` -> ``wing_edge``)."""
        return src.with_name(self._identifier(src.stem) + ".src")

    def batch_name(self, name: str, twins: bool) -> str:
        return self._identifier(name if twins else Path(name).stem) + ".src"

    def file_key(self, name: str) -> str:
        # KRL names and the controller's (Windows) file system ignore case: WING.src is wing.src
        return name.casefold()

    def sibling_of(self, name: str) -> str | None:
        # NAME_001.src is a motion module of NAME.src (KrlWriter._close_module), NAME_EV.src its event module
        mt = re.fullmatch(r"(.+)_(?:[0-9]{3}|EV)(\.src)", name, re.IGNORECASE)
        return self.file_key(mt.group(1) + mt.group(2)) if mt else None

    def writer(self, out: TextIO, m: Machine, info: ProgramInfo, files=None) -> KrlWriter:
        self.check_machine(m)
        if files is None:
            raise UsageError("the krl dialect writes several files; it needs the output's folder")
        name = self.module_name(files.target)
        return KrlWriter(out, m, info, name, files.open, self.header_lines(m, info))

    def read_header(self, path: str | Path) -> dict[str, str]:
        fields: dict[str, str] = {}
        for raw in _iter_lines(Path(path)):
            text = raw.strip()
            if text.startswith(("&", "DEF ")):
                continue
            mt = re.fullmatch(r";([a-z0-9 ]+): (.*)", text)
            if mt:
                fields.setdefault(mt.group(1), mt.group(2))
            elif not text.startswith(";"):
                break
        return fields

    @classmethod
    def detects(cls, head: list[str]) -> bool:
        return any(line.strip() == ";dialect: krl" for line in head)

    def read_items(self, path: str | Path, m: Machine) -> Iterator[JointBlock | PassThrough]:
        return _read(Path(path), m, KrlOptions(m).components)


def _lines(path: Path) -> list[str]:
    return list(_iter_lines(path))


def _iter_lines(path: Path) -> Iterator[str]:
    """The lines of a KRL file without their line ends, read as every program is (each bounded
    before it is decoded, UTF-8 checked at its line and column)."""
    for line in read_lines(path):
        line = line[:-1] if line.endswith("\n") else line
        yield line[:-1] if line.endswith("\r") else line


_NUM = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)"
_TARGET = re.compile(r"SPTP \{(.*)\}")
_LIMIT = re.compile(r"\$(VEL|ACC)_(AXIS|EXTAX)\[[1-6]\] = [0-9]+")
_CALL = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\( \)")
_TRIGGER = re.compile(r"TRIGGER WHEN PATH=0 ONSTART DELAY=0 DO ([A-Za-z_][A-Za-z0-9_]*)\(([0-9]+)\) PRIO=-1 ;@ (.+)")


class _State:
    def __init__(self, comps: list[str]) -> None:
        self.index = {c: k for k, c in enumerate(comps)}
        self.last: np.ndarray | None = None
        self.count = 0
        self.main = ""  # the main program's name (its event module is MAIN_EV)
        # the target exactly as the writer writes it (components in KRL order, one blank each):
        # one regex and the values in place; any other form through the general parse below
        written = sorted(comps, key=COMPONENTS.index)
        self.fast = re.compile(r"SPTP \{" + ",".join(f"{c} ({_NUM})" for c in written) + r"\}")
        self.fast_index = [self.index[c] for c in written]


def _target(text: str, st: _State, file: str, line: int) -> np.ndarray:
    fast = st.fast.fullmatch(text)
    if fast is not None:  # the values the general parse gives for this text (every component once)
        values = np.empty(len(st.index))
        values[st.fast_index] = [float(v) for v in fast.groups()]
        return values
    m = _TARGET.fullmatch(text)
    if m is None:
        raise GcodeError("SPTP target expected: SPTP {A1 ..,A2 ..,...,E1 ..}", file, line, 1)
    values = np.full(len(st.index), np.nan)
    col = text.index("{") + 2
    for part in m.group(1).split(","):
        mm = re.fullmatch(rf"([AE][1-6]) ({_NUM})", part)
        if mm is None or mm.group(1) not in st.index:
            raise GcodeError(f"bad aggregate component {part!r} (this machine's: {', '.join(st.index)})",
                             file, line, col)
        k = st.index[mm.group(1)]
        if not np.isnan(values[k]):
            raise GcodeError(f"component {mm.group(1)} given twice", file, line, col)
        values[k] = float(mm.group(2))
        col += len(part) + 1
    missing = [c for c, k in st.index.items() if np.isnan(values[k])]
    if missing:
        raise GcodeError(f"target without {', '.join(missing)} (every axis is required)", file, line, len(text))
    return values


def _read(main: Path, m: Machine, comps: list[str]) -> Iterator[JointBlock | PassThrough]:
    st = _State(comps)
    file = str(main)
    lines = _lines(main)
    name = main.name[:-4] if main.name.lower().endswith(".src") else main.stem
    st.main = name
    defs = [i for i, t in enumerate(lines) if t.strip().upper().startswith("DEF ")]
    if not defs or lines[defs[0]].strip() != f"DEF {name}( )":
        raise GcodeError(f"'DEF {name}( )' expected (the module name is the file name)", file,
                         (defs[0] + 1) if defs else 1, 1)
    ended = False
    for number, raw in enumerate(lines, start=1):
        text = raw.strip()
        if number <= defs[0] + 1 or not text or text.startswith(";FOLD") or text.startswith(";ENDFOLD"):
            continue
        if ended:
            raise GcodeError("text after END", file, number, 1)
        if text.startswith(";@ "):
            yield PassThrough(number, tuple(text[3:].split()))
        elif text.startswith(";") or _LIMIT.fullmatch(text) or text in (
                "GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )", "INTERRUPT ON 3",
                "BAS (#INITMOV,0 )", "$ADVANCE = 3") or re.fullmatch(r"BAS \(#(TOOL|BASE),[0-9]+\)", text):
            continue
        elif text.startswith("SPTP"):
            if st.count:
                raise GcodeError("only one SPTP (the approach) in the main program", file, number, 1)
            st.last = _target(text, st, file, number)
            st.count += 1
            yield JointBlock(number, st.count, "G0", st.last, None, True)
        elif text == "END":
            ended = True
        elif (mc := _CALL.fullmatch(text)) is not None:
            if st.last is None:
                raise GcodeError("a motion module called before the approach SPTP", file, number, 1)
            yield from _module(main.with_name(mc.group(1) + ".src"), mc.group(1), st)
        elif (mw := re.fullmatch(rf"WAIT SEC ({_NUM})", text)) is not None:
            yield _wait(mw, st, number)
        elif text == "HALT":
            continue
        else:
            raise GcodeError(f"unexpected statement {text[:40]!r}", file, number, raw.index(text[0]) + 1)
    if not ended:
        raise GcodeError("END missing", file, len(lines) + 1, 1)


def _wait(mw: re.Match, st: _State, number: int) -> JointBlock:
    st.count += 1
    return JointBlock(number, st.count, "G1", st.last.copy(), float(mw.group(1)), True)


def _module(path: Path, name: str, st: _State) -> Iterator[JointBlock | PassThrough]:
    file = str(path)
    if not path.is_file():
        raise GcodeError(f"the called module {name} has no file {path.name} beside the main program", file, 0, 0)
    lines = _lines(path)
    block: list[tuple[int, np.ndarray, float | None]] | None = None  # (line, target, part) of the open block
    triggers: list[tuple[int, PassThrough]] = []  # (segments before it, its words) of the open block
    started = False
    ended = False
    seen_def = False
    for number, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text:
            continue
        if ended:
            raise GcodeError("text after END", file, number, 1)
        if not seen_def:
            if text != f"DEF {name}( )":
                raise GcodeError(f"'DEF {name}( )' expected", file, number, 1)
            seen_def = True
            continue
        if text.startswith(";@ "):
            yield PassThrough(number, tuple(text[3:].split()))
        elif text.startswith(";"):
            continue
        elif text == "PTP_SPLINE":
            if block is not None:
                raise GcodeError("PTP_SPLINE inside a spline block", file, number, 1)
            block, started, triggers = [], False, []
        elif text.startswith("SPTP"):
            if block is None:
                raise GcodeError("SPTP outside a PTP_SPLINE block", file, number, 1)
            target = _target(text, st, file, number)
            if not started and not block:
                if not np.array_equal(target, st.last):
                    raise GcodeError("a spline block must start where the robot stands (the previous target)",
                                     file, number, 1)
                block.append((number, target, None))
            else:
                if not started:
                    raise GcodeError("TIME_BLOCK START missing after the block's first SPTP", file, number, 1)
                if len(block) >= 2 and block[-1][2] is None:
                    raise GcodeError("TIME_BLOCK PART missing after the previous SPTP", file, number, 1)
                block.append((number, target, None))
        elif text == "TIME_BLOCK START":
            if block is None or len(block) != 1 or started:
                raise GcodeError("TIME_BLOCK START belongs after the block's first SPTP", file, number, 1)
            started = True
        elif (mp := re.fullmatch(rf"TIME_BLOCK PART = ({_NUM})", text)) is not None:
            if block is None or not started or len(block) < 2 or block[-1][2] is not None:
                raise GcodeError("TIME_BLOCK PART must follow a timed SPTP", file, number, 1)
            line, target, _ = block[-1]
            block[-1] = (line, target, float(mp.group(1)))
        elif (me := re.fullmatch(rf"TIME_BLOCK END = ({_NUM})", text)) is not None:
            if block is None or not started or len(block) < 2 or block[-1][2] is None:
                raise GcodeError("TIME_BLOCK END must follow the last segment's PART", file, number, 1)
            total = float(me.group(1))
            parts = [p for _, _, p in block[1:]]
            if abs(math.fsum(parts) - 100.0) > 1e-6 or not total > 0:
                raise GcodeError(f"the PARTs of a time block must add up to 100 (got {math.fsum(parts):.6f}) "
                                 "and END must be > 0", file, number, 1)
            at = iter(triggers)
            due = next(at, None)
            for k, (line, target, part) in enumerate(block[1:]):
                while due is not None and due[0] == k:
                    yield due[1]
                    due = next(at, None)
                st.count += 1
                st.last = target
                # the block's last segment ends in an exact stop (ENDSPLINE without C_SPL)
                yield JointBlock(line, st.count, "G1", target, part / 100.0 * total, k == len(block) - 2)
            block = []
        elif (mt := _TRIGGER.fullmatch(text)) is not None:
            if block is None or not started or len(block) < 2 or block[-1][2] is None:
                raise GcodeError("a path trigger belongs between the segments of a spline block", file, number, 1)
            if mt.group(1).casefold() != f"{st.main}_EV".casefold():
                raise GcodeError(f"a path trigger calls the event module {st.main}_EV", file, number, 1)
            triggers.append((len(block) - 1, PassThrough(number, tuple(mt.group(3).split()))))
        elif text == "ENDSPLINE":
            if block is None or block:
                raise GcodeError("ENDSPLINE without a finished time block (TIME_BLOCK END)", file, number, 1)
            block = None
        elif (mw := re.fullmatch(rf"WAIT SEC ({_NUM})", text)) is not None:
            if block is not None:
                raise GcodeError("WAIT SEC inside a spline block", file, number, 1)
            yield _wait(mw, st, number)
        elif text == "HALT":
            if block is not None:
                raise GcodeError("HALT inside a spline block", file, number, 1)
        elif text == "END":
            if block is not None:
                raise GcodeError("END inside a spline block (ENDSPLINE missing)", file, number, 1)
            ended = True
        else:
            raise GcodeError(f"unexpected statement {text[:40]!r}", file, number, raw.index(text[0]) + 1)
    if not ended:
        raise GcodeError("END missing", file, len(lines) + 1, 1)
