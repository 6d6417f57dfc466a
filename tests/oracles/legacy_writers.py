"""The block writers as they were before the compiled writer, row by row with Python's formatting: the oracle the
compiled block writer is compared with, byte for byte (tests/unit/dialects/test_emit.py). Copied verbatim from
redundpost/dialects/{rs274_named,linuxcnc,krl}.py as they were before the compiled writer; they
subclass nothing new and use only interfaces that did not change (header lines, options, events).
The krl writer follows the dialect's contract as it changed since, row by row as before: blocks
end only at ``stops`` (where every axis rests), events due inside a block become path triggers
into the event module, the rail's limits are scaled by the cell's reduction factors."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import TextIO

import numpy as np

from redundpost.dialects.base import DECIMALS, BlockWriter, ProgramInfo, feed_word, round_written
from redundpost.dialects.krl import NL, COMPONENTS, KrlOptions, comment as krl_comment
from redundpost.dialects.linuxcnc import EXACT_STOPS, comment as linuxcnc_comment, letters_for
from redundpost.dialects.rs274_named import event_lines
from redundpost.errors import UsageError
from redundpost.machine.model import Machine
from redundpost.program import Event

PART_DECIMALS = 6


class JointWriter(BlockWriter):
    """Writes the joint program to a text stream, block by block."""

    def __init__(self, out: TextIO, machine: Machine, header: Iterable[str]) -> None:
        self.out, self.m = out, machine
        self.number = 0
        self.n_blocks = 0
        self.ended = False
        self._decimals = [DECIMALS[a.kind] for a in machine.axes]
        axes = " ".join(f"{a.name}={{:.{DECIMALS[a.kind]}f}}" for a in machine.axes)
        self._g0 = f"N{{}} G0 {axes}\n"
        self._g1 = f"N{{}} G1 {axes} F{{}}\n"
        for line in header:
            out.write(line + "\n")
        out.write("G90 G93\n")

    def events(self, events: list[Event]) -> None:
        lines, ended = event_lines(events)
        self.ended = self.ended or ended
        for text in lines:
            self.out.write(text + "\n")

    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        written = round_written(values, self._decimals)
        out = []
        for row, dt in zip(written.tolist(), np.asarray(dts, dtype=float).tolist()):
            self.number += 10
            if self.n_blocks == 0:
                out.append(self._g0.format(self.number, *row))
            else:
                out.append(self._g1.format(self.number, *row, feed_word(60.0 / dt)))
            self.n_blocks += 1
        self.out.write("".join(out))
        return written

    def finish(self) -> None:
        """Program end (M30) unless the program's own M2/M30 was passed through."""
        if not self.ended:
            self.out.write("M30\n")


class LinuxCncWriter(BlockWriter):
    def __init__(self, out: TextIO, m: Machine, header: list[str], mode_line: str, blend_line: str) -> None:
        self.out = out
        self.n_blocks = 0
        self.blend_line = blend_line  # "G64 P<tol>": back to blending after an exact stop
        self.exact = False
        self.exact_stops = EXACT_STOPS
        self.ended = False
        letters = letters_for(m)
        self._decimals = [DECIMALS[a.kind] for a in m.axes]
        words = " ".join(f"{c}{{:.{DECIMALS[a.kind]}f}}" for c, a in zip(letters, m.axes))
        self._g0 = f"G0 {words}\n"
        self._g1 = f"G1 {words} F{{}}\n"
        for line in header:
            out.write(line + "\n")
        out.write(mode_line + "\n")

    def events(self, events: list[Event]) -> None:
        lines, ended = event_lines(events, linuxcnc_comment)
        self.ended = self.ended or ended
        for text in lines:
            self.out.write(text + "\n")

    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        """G1 blocks (with ``exact_stops``: a block whose end the plan stops at in G61, the blocks
        after it in G64 P again; off by default, module docstring)."""
        written = round_written(values, self._decimals)
        stop = np.zeros(len(written), bool) if stops is None else np.asarray(stops, bool)
        out = []
        for row, dt, halt in zip(written.tolist(), np.asarray(dts, dtype=float).tolist(), stop.tolist()):
            if self.n_blocks == 0:
                out.append(self._g0.format(*row))
            else:
                if self.exact_stops and halt != self.exact:
                    out.append("G61\n" if halt else self.blend_line + "\n")
                    self.exact = halt
                out.append(self._g1.format(*row, feed_word(60.0 / dt)))
            self.n_blocks += 1
        self.out.write("".join(out))
        return written

    def finish(self) -> None:
        if not self.ended:
            self.out.write("M30\n")


def shares(times: list[float]) -> list[str]:
    """Percent of the total per time, PART_DECIMALS decimals, adding up to exactly 100 (largest remainder)."""
    total = math.fsum(times)
    scale = 10 ** PART_DECIMALS
    units = [t / total * 100 * scale for t in times]
    base = [math.floor(u) for u in units]
    rest = 100 * scale - sum(base)
    order = sorted(range(len(units)), key=lambda i: (base[i] - units[i], i))
    for i in order[:rest]:
        base[i] += 1
    return [f"{b // scale}.{b % scale:0{PART_DECIMALS}d}" for b in base]


class KrlWriter(BlockWriter):
    """Main program to ``out``, motion modules through ``open_sibling`` (module docstring)."""

    def __init__(self, out: TextIO, m: Machine, info: ProgramInfo, name: str,
                 open_sibling: Callable[[str], TextIO], header: list[str]) -> None:
        self.out, self.m, self.name, self.open_sibling = out, m, name, open_sibling
        self.o = KrlOptions(m)
        self.n_blocks = 0
        self._decimals = [DECIMALS[a.kind] for a in m.axes]
        order = sorted(range(len(m.axes)), key=lambda k: COMPONENTS.index(self.o.components[k]))
        self._target = "SPTP {{" + ",".join(f"{self.o.components[k]} {{{k}:.{self._decimals[k]}f}}"
                                            for k in order) + "}}"
        ext = [c for c in self.o.components if c.startswith("E")]
        rob = [c for c in self.o.components if c.startswith("A")]
        vel = lambda pct: self.o.extax_percent(pct, self.o.red_vel_extax)  # noqa: E731
        acc_ = lambda pct: self.o.extax_percent(pct, self.o.red_acc_extax)  # noqa: E731
        self._limits = lambda pct, acc: (
            [f"$VEL_AXIS[{c[1]}] = {pct}" for c in rob] + [f"$VEL_EXTAX[{c[1]}] = {vel(pct)}" for c in ext]
            + ([f"$ACC_AXIS[{c[1]}] = {pct}" for c in rob] + [f"$ACC_EXTAX[{c[1]}] = {acc_(pct)}" for c in ext]
               if acc else []))
        self.cases: list[list[str]] = []  # the event module's CASEs
        self.main: list[str] = ["&ACCESS RVP", "&REL 1", r"&PARAM TEMPLATE = C:\KRC\Roboter\Template\vorgabe",
                                "&PARAM EDITMASK = *", f"DEF {name}( )"] + header + [
            ";FOLD INI", "  ;FOLD BASISTECH INI", "    GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )",
            "    INTERRUPT ON 3", "    BAS (#INITMOV,0 )", "  ;ENDFOLD (BASISTECH INI)", "  ;FOLD USER INI",
            "  ;ENDFOLD (USER INI)", ";ENDFOLD (INI)", f"BAS (#TOOL,{self.o.tool})", f"BAS (#BASE,{self.o.base})",
            "$ADVANCE = 3"]
        self.modules = 0
        self.module: list[str] | None = None  # lines of the open motion module
        self.module_bytes = 0
        self.block: list[tuple[str, object]] = []  # ("seg", (line, dt)) / ("line", text) of the open spline block
        self.segments = 0
        self.last: str | None = None  # the last target written (text)
        self.pending: list[str] = []  # event lines waiting for the next block or the main program

    # --- BlockWriter --------------------------------------------------------------------------
    def events(self, events: list[Event]) -> None:
        """Per source line: its M S T words as one ``;@`` line, then its comments as ``;`` lines."""
        texts: list[str] = []
        line, words, notes = None, [], []
        for ev in events + [None]:
            if ev is None or ev.line != line:
                if words:
                    texts.append(";@ " + " ".join(words))
                texts += notes
                if ev is None:
                    break
                line, words, notes = ev.line, [], []
            if ev.kind == "comment":
                notes.append(krl_comment(" " + ev.text))
            else:
                words.append(ev.text)
        if self.block:
            self.block.append(("event", texts))
        else:
            self.pending.extend(texts)

    def blocks(self, values: np.ndarray, dts: np.ndarray, stops: np.ndarray | None = None) -> np.ndarray:
        written = round_written(values, self._decimals)
        stop = np.zeros(len(written), bool) if stops is None else np.asarray(stops, bool)
        for row, dt, halt in zip(written.tolist(), np.asarray(dts, dtype=float).tolist(), stop.tolist()):
            target = self._target.format(*row)
            if self.n_blocks == 0:
                self.main += self.pending
                self.pending = []
                self.main.append(f";approach to the start posture (BCO run), {self.o.approach_percent} % axis "
                                 "speed, exact stop")
                self.main += self._limits(self.o.approach_percent, False)
                self.main.append(target)
                self.main.append(";timed part: limits at 100 %, the time blocks set the pace")
                self.main += self._limits(100, True)
            elif target == self.last:  # no motion: a dwell
                self._close_block()
                self._module_line(f"WAIT SEC {dt:.6f}")
            else:
                if not self.block:
                    self.block.append(("line", "PTP_SPLINE"))
                    self.block.append(("line", "  " + self.last))
                    self.block.append(("line", "  TIME_BLOCK START"))
                self.block.append(("seg", (target, dt)))
                self.segments += 1
                if halt:
                    self._close_block()  # every axis rests here
            self.last = target
            self.n_blocks += 1
        return written

    def finish(self) -> None:
        self._close_block()
        self._close_module()
        if self.cases:
            lines = [f"DEF {self.name}_EV(N:IN)", "  INT N",
                     f";the path events of {self.name} (TRIGGER ... DO {self.name}_EV(n) in its spline blocks):",
                     ";replace each ;@ placeholder by the cell's statements (they run as the trigger's subprogram,",
                     ";while the robot moves on)", "  SWITCH N"]
            for k, words in enumerate(self.cases, start=1):
                lines += [f"    CASE {k}"] + [f"      {w}" for w in words]
            self.open_sibling(self.name + "_EV.src").write(NL.join(lines + ["  ENDSWITCH", "END"]) + NL)
        self.main += self.pending
        self.main.append("END")
        self.out.write(NL.join(self.main) + NL)

    # --- blocks and modules -------------------------------------------------------------------
    def _close_block(self) -> None:
        if not self.block:
            return
        segs = [v for kind, v in self.block if kind == "seg"]
        parts = iter(shares([dt for _, dt in segs]))
        last_seg = max(i for i, (kind, _) in enumerate(self.block) if kind == "seg")
        after = [t for kind, v in self.block[last_seg + 1:] if kind == "event" for t in v]  # after ENDSPLINE
        lines = []
        for kind, v in self.block[:last_seg + 1]:
            if kind == "seg":
                lines += ["  " + v[0], f"  TIME_BLOCK PART = {next(parts)}"]
            elif kind == "event":
                words = [t for t in v if t.startswith(";@ ")]
                after += [t for t in v if not t.startswith(";@ ")]
                if words:
                    self.cases.append(words)
                    lines.append(f"  TRIGGER WHEN PATH=0 ONSTART DELAY=0 DO {self.name}_EV({len(self.cases)}) "
                                 f"PRIO=-1 {' '.join(words)}")
            else:
                lines.append(v if v == "PTP_SPLINE" or v.startswith("  ") else "  " + v)
        lines += [f"  TIME_BLOCK END = {math.fsum(dt for _, dt in segs):.6f}", "ENDSPLINE"]
        self.block, self.segments = [], 0
        self._module_lines(lines)
        self.pending += after

    def _module_line(self, text: str) -> None:
        self._module_lines([text])

    def _module_lines(self, lines: list[str]) -> None:
        """Lines into the open motion module (a new one when this one would grow too large), the
        events waiting since the last block first."""
        lines = self.pending + lines
        self.pending = []
        size = sum(len(t) + 2 for t in lines)
        if self.module is not None and self.module_bytes + size + 8 > self.o.max_module_bytes:
            self._close_module()
        if self.module is None:
            self.modules += 1
            if self.modules > 999:
                raise UsageError("krl: more than 999 motion modules; raise [output.krl] max_module_bytes")
            self.module = [f"DEF {self.name}_{self.modules:03d}( )"]
            self.module_bytes = len(self.module[0]) + 2
        self.module += lines
        self.module_bytes += size

    def _close_module(self) -> None:
        if self.module is None:
            return
        self.module.append("END")
        name = f"{self.name}_{self.modules:03d}"
        self.main.append(f"{name}( )")
        fh = self.open_sibling(name + ".src")
        fh.write(NL.join(self.module) + NL)
        self.module = None
