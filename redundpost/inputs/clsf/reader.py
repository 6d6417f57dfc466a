"""Siemens NX CLSF reader (``.cls``, ``.clsf``): NX's text cutter-location files -> the Segment/Event
stream of :mod:`redundpost.program`.

Facts and sources: ``/work/shared/reference/cl_dialects.md`` (NX CLSF samples read in public
repositories, their geometry checked). The syntax is APT's (:mod:`redundpost.inputs.apt.reader`:
``WORD/arguments``, ``$`` continuation, ``$$`` comments) with NX's major word ``TOOL PATH``; the
statements APT shares mean what they mean there (``GOTO/x,y,z[,i,j,k]`` with the tool axis from
the tip to the spindle, ``RAPID`` one-shot, ``FROM``, ``LOAD/TOOL,n[,ADJUST,m]``, ``SELECT/TOOL``
ignored, ``SPINDL``, ``COOLNT``, ``DELAY``, ``UNITS``, ``MULTAX``, ``TLAXIS``, ``PPRINT``...).
A program read here runs with the spin free, as an APT one does.

NX's own statements:

- ``TOOL PATH/operation,TOOL,tool`` ... ``END-OF-PATH``: one operation; a comment event with the
  operation and tool names. ``TLDATA/`` (tool dimensions): ignored with one warning (the TCP is the
  machine's tool). ``PAINT/`` (display colours, speed): ignored.
- ``FEDRAT/MMPM,f`` (NX writes the unit first) and ``FEDRAT/f,MMPM``; ``IPM`` likewise.
- ``MSYS/x,y,z,xi,xj,xk,yi,yj,yk``: the machine coordinate system (MCS) of the operation: origin,
  X and Y axes in NX's absolute frame (Z = X x Y). The CL points are in the MCS: the program frame
  of the robot is the MCS (``--base`` places it in the cell). Geometry shows it: in NX's planar
  operations (``CUTCOM/LEFT,XYPLAN`` contours, face milling) whose MSYS has Z pointing down in the
  absolute frame (X = (0,1,0), Y = (1,0,0)), the tool axis is written (0,0,1): NX's default tool
  axis is the MCS's +ZM, so the GOTO axes (and the points with them) are MCS values; read in the
  absolute frame they would put the spindle under the part. A later ``MSYS`` that differs from the
  first is another operation's MCS: its points are brought into the first one's frame
  (p = R1^T (o2 + R2 p2 - o1)); a tilted first MSYS gives one note.
- ``CIRCLE/xc,yc,zc,i,j,k,r,tol,thick,dia,corner`` (11 numbers; the 7-number APT form too): the
  next GOTO runs on the circle *clockwise* about i j k. NX's direction is the opposite of
  NCL/Fusion's: in NX contour files the arcs are tangent to the moves before and after them only
  that way round (all of several hundred arcs checked). ``...,TIMES,n`` after the 11 numbers: the
  move runs n - 1 full turns before the arc from its start to the GOTO (a closed circle: n turns).
  Geometry shows it: NX's helical entries of one tool (``TIMES,2`` on radius 56.25 mm with 77.7 deg
  from start to end, ``TIMES,3`` on radius 25 mm with 264.8 deg, both falling 3 mm) then have the
  same length, 429.7 mm, the ramp NX keeps per tool; with n turns they would be 783 and 587 mm. The
  other limits are APT's: circles about the program's X, Y or Z axis only.
- ``CYCLE/DRILL[,DEEP|,BRKCHP],RAPTO,r,FEDTO,f[,RTRCTO,c][,STEP,s],MMPM,v`` ... ``CYCLE/OFF``: the
  GOTOs between are hole points, expanded as NX's own post expands them
  (:func:`redundpost.inputs.apt.cycles.read_nx_cycle`, :func:`~redundpost.inputs.apt.cycles.hole_steps`,
  the APT reader's expansion with NX's approach and peck restart); a hole as the first positioning
  starts at its rapid plane (NX's initial move). ``RTRCTO,AUTO``, dwells and every other cycle
  (``TAP``, ``BORE``, ...) are refused: their motion is not in the CL data or not confirmed.
- ``GOHOME/x,y,z[,i,j,k]``: a rapid to that point of the MCS (NX's post moves to the gohome point
  as a rapid: ``MOM_gohome_move`` calls ``MOM_rapid_move`` in its Post Builder templates); as the
  first positioning, the start pose.
- ``NURBS/``, ``KNOT/``..., ``CNTRL/x,y,z``...: a B-spline feed move from the current point
  (:mod:`redundpost.inputs.clsf.nurbs`: the knots NX leaves out, the degree from the counts, de
  Boor's evaluation), written as chords within :data:`NURBS_TOL` of the curve; the tool axis is
  kept. It ends at the first statement that is neither ``KNOT`` nor ``CNTRL``.
- ``CUTCOM/LEFT|RIGHT[,XYPLAN]`` on NX's "centerline data": the points are the tool centre's, no
  offset (one note); ``CUTCOM/OFF``.

Every other statement (``GODLTA/``, CAMWorks' ``CSYS/`` ...) is an error ``FILE:LINE:COL`` naming
the dialect and the statement: a statement skipped could change the motion.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from redundpost.inputs.settings import InputSettings
from redundpost.inputs.apt.cycles import NX_KINDS, read_nx_cycle
from redundpost.inputs.apt.reader import COORDINATES, HARMLESS, _Reader, _Statement
from redundpost.inputs.clsf import nurbs
from redundpost.inputs.rs274.parser import read_lines
from redundpost.program import Event, Segment

NURBS_TOL = 1e-6
"""m: the largest distance of a NURBS move from its chords (a tenth of the verdict's default
0.01 mm, so the chords use little of the path tolerance)."""

DIALECT = "NX CLSF"

_FROM_APT = frozenset({"GOTO", "FROM", "RAPID", "UNITS", "UNIT", "MULTAX", "TLAXIS", "DELAY", "LOAD", "LOADTL",
                       "SPINDL", "COOLNT", "PARTNO", "PPRINT", "INSERT", "END", "CUTCOM", "STOP", "OPSTOP"}
                      | {w for w in HARMLESS if "/" not in w and w != "END-OF-PATH"})
"""APT statements read here as the APT reader reads them."""


def read_file(path: str | Path, settings: InputSettings, warn: Callable[[str], None] | None = None
              ) -> Iterator[Segment | Event]:
    """Read an NX CLSF file lazily (memory flat in program length)."""
    return _ClsfReader(str(path), warn).run(read_lines(path))


def read_lines_of(lines: Iterable[str], settings: InputSettings | None = None, file: str = "<input>",
                  warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Read an NX CLSF program from its lines (line ends optional)."""
    return _ClsfReader(file, warn).run(lines)


def read_text(text: str, settings: InputSettings | None = None, file: str = "<input>",
              warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Read an NX CLSF program held in a string (tests, small inputs)."""
    lines = text.split("\n")
    if lines and not lines[-1]:
        lines.pop()
    return _ClsfReader(file, warn).run(lines)


class _ClsfReader(_Reader):
    SPACED_WORDS = frozenset({"TOOL PATH"})

    def __init__(self, file: str, warn: Callable[[str], None] | None) -> None:
        super().__init__(file, warn)
        self.mcs: tuple[np.ndarray, np.ndarray] | None = None  # the first MSYS: origin (m), rotation
        self.xform: tuple[np.ndarray, np.ndarray] | None = None  # R, t (m): this MCS into the first one
        self.spline: dict | None = None  # a NURBS being read: statement, knots, controls
        self.circle_turns = 0  # extra full turns of the pending CIRCLE (TIMES n: n - 1)

    def run(self, lines: Iterable[str]) -> Iterator[Segment | Event]:
        for st in self.statements(lines):
            if st.word == "FINI":
                break
            yield from self.statement(st)
        yield from self.end_spline()
        if self.circle is not None:
            c = self.circle[3]
            raise self.error(f"{c.word} without the GOTO that runs on it", c.line, c.column)

    def statement(self, st: _Statement) -> Iterator[Segment | Event]:
        w = st.word
        if self.spline is not None:
            if w == "KNOT":
                self.spline["knots"].extend(self.numbers(st, None))
                return
            if w == "CNTRL":
                if self.spline["knots"] == []:
                    raise self.error("CNTRL before the KNOT list of the NURBS", st.line, st.column)
                values = self.numbers(st, (3,))
                self.spline["controls"].append(self.to_program(values)[0])
                return
            yield from self.end_spline()
        if w == "PAINT":
            return  # display colours and speed of NX's tool path replay
        if self.circle is not None and w in ("CYCLE", "GOHOME", "MSYS", "CIRCLE"):
            c = self.circle[3]
            raise self.error(f"{c.word} must be followed by the GOTO that runs on it, got {w}", st.line, st.column)
        if self.cycle is not None and w in ("GOHOME", "CIRCLE", "NURBS", "MSYS", "END-OF-PATH"):
            c = self.cycle
            raise self.error(f"{w} inside the CYCLE/{c.kind} of line {c.line} (only GOTO hole points until CYCLE/OFF)",
                             st.line, st.column)
        if w == "TOOL PATH":
            names = ",".join(t.text for t in st.args)
            yield Event("comment", f"TOOL PATH {names}".strip(), st.line)
        elif w == "END-OF-PATH":
            self.no_args(st, allow_empty_slash=True)
            if self.circle is not None:
                c = self.circle[3]
                raise self.error(f"END-OF-PATH before the GOTO that runs on the CIRCLE of line {c.line}",
                                 st.line, st.column)
        elif w == "TLDATA":
            self.warn_once(w, "TLDATA ignored (the TCP is the machine's tool: give --tool for another length)",
                           st.line, st.column)
        elif w == "MSYS":
            self.msys(st)
        elif w == "CYCLE":
            self.nx_cycle(st)
        elif w == "GOHOME":
            # NX's post moves to the gohome point as a rapid (MOM_gohome_move calls MOM_rapid_move)
            values = self.numbers(st, (3, 6), COORDINATES)
            yield self.move(st, values, kind="rapid" if self.pose is not None else None)
        elif w == "FEDRAT":
            self.fedrat(st)
        elif w == "CIRCLE":
            self.nx_circle(st)
        elif w == "NURBS":
            self.no_args(st, allow_empty_slash=True)
            if self.circle is not None:
                raise self.error("NURBS after a CIRCLE: the CIRCLE needs its GOTO first", st.line, st.column)
            self.require_pose(st)
            if self.rapid:
                raise self.error("NURBS after RAPID: a spline is a feed move", st.line, st.column)
            if self.feed is None:
                raise self.error("NURBS: feed move before any FEDRAT", st.line, st.column)
            self.spline = {"st": st, "knots": [], "controls": []}
        elif w in ("KNOT", "CNTRL"):
            raise self.error(f"{w} outside a NURBS", st.line, st.column)
        elif w in _FROM_APT:
            yield from super().statement(st)
        else:
            shown = f"{w}/" if st.slash else w
            raise self.error(f"unsupported {DIALECT} statement {shown} (detected as {DIALECT} by its TOOL PATH/ "
                             "header)", st.line, st.column)

    # --- frames ---------------------------------------------------------------------------------

    def msys(self, st: _Statement) -> None:
        v = self.numbers(st, (9,))
        o = np.array(v[:3]) * self.unit
        x, y = np.array(v[3:6]), np.array(v[6:9])
        if not (abs(np.linalg.norm(x) - 1) < 1e-5 and abs(np.linalg.norm(y) - 1) < 1e-5 and abs(x @ y) < 1e-5):
            raise self.error("MSYS: the X and Y axes must be orthonormal (x,y,z, xi,xj,xk, yi,yj,yk)",
                             st.line, st.column)
        R = np.column_stack([x, y, np.cross(x, y)])
        if self.mcs is None:
            self.mcs = (o, R)
            if not np.allclose(R, np.eye(3), atol=1e-9):
                z = R[:, 2]
                self.warn_once("MSYS", f"MSYS (MCS z {z[0]:g},{z[1]:g},{z[2]:g} in NX's absolute frame): the CL "
                               "points are in the MCS, which is the program frame (--base places it)",
                               st.line, st.column)
            return
        o1, R1 = self.mcs
        if np.allclose(R, R1, atol=1e-9) and np.allclose(o, o1, atol=1e-9):
            self.xform = None
        else:
            self.xform = (R1.T @ R, R1.T @ (o - o1))

    def to_program(self, values: list[float]) -> tuple[np.ndarray, np.ndarray | None]:
        """x y z [i j k] of the current MCS (file units) as point (m) and axis in the program frame."""
        p = np.array(values[:3]) * self.unit
        axis = np.array(values[3:6]) if len(values) >= 6 else None
        if self.xform is not None:
            R, t = self.xform
            p = R @ p + t
            axis = None if axis is None else R @ axis
        return p, axis

    def move(self, st: _Statement, values: list[float], kind: str | None) -> Segment:
        if self.xform is None:
            return super().move(st, values, kind)
        p, axis = self.to_program(values)
        if axis is not None:
            self.axis = self.unit_axis(list(axis), st)
        return self.move_to(st, p, kind)

    # --- feeds, circles, splines ----------------------------------------------------------------

    def fedrat(self, st: _Statement) -> None:
        args = st.args
        if len(args) == 2 and args[0].number() is None and args[1].number() is not None:
            args = [args[1], args[0]]  # NX's FEDRAT/MMPM,f: the unit first
        super().fedrat(_Statement(st.word, st.line, st.column, args, st.slash, st.raw))

    def nx_cycle(self, st: _Statement) -> None:
        """``CYCLE/OFF`` ends the active cycle; ``CYCLE/DRILL[,DEEP|,BRKCHP],...`` starts one
        (:func:`redundpost.inputs.apt.cycles.read_nx_cycle`); any other cycle is refused."""
        kind = st.args[0] if st.args else None
        if kind is None or kind.quoted or kind.number() is not None:
            raise self.error("CYCLE: expected CYCLE/DRILL[,DEEP|,BRKCHP],... or CYCLE/OFF", st.line, st.column)
        if kind.text == "OFF":
            if len(st.args) > 1:
                raise self.error("CYCLE/OFF takes no parameters", st.args[1].line, st.args[1].column)
            self.cycle = None
        elif kind.text == "DRILL":
            self.cycle = read_nx_cycle(st.args, self.unit, st.line, st.column, self.error,
                                       lambda m, line, col: self.warn_once("CYCLE-STEP", m, line, col))
        else:
            raise self.error(f"CYCLE/{kind.text}: unsupported {DIALECT} cycle (read: {', '.join(NX_KINDS)}, OFF)",
                             kind.line, kind.column)

    def hole_point(self, st: _Statement, values: list[float]) -> np.ndarray:
        p, axis = self.to_program(values)
        if axis is not None:
            self.axis = self.unit_axis(list(axis), st)
        return p

    def hole(self, st: _Statement, values: list[float]) -> Iterator[Segment]:
        assert self.cycle is not None
        if self.pose is None:
            # a cycle's hole as the first positioning: NX's post makes the initial move to the
            # hole's rapid plane (mom_pos + mom_cycle_rapid_to * axis), the start pose here
            p = self.hole_point(st, values)
            yield self.move_to(st, p + self.cycle.rapto * self.axis, None)
        yield from super().hole(st, values)

    def nx_circle(self, st: _Statement) -> None:
        args = st.args
        self.circle_turns = 0
        for k, tok in enumerate(args):
            if tok.text == "TIMES":
                n = args[k + 1].number() if k + 1 < len(args) else None
                if n is None or n != int(n) or n < 1 or len(args) != k + 2:
                    raise self.error("CIRCLE: TIMES must be followed by a whole number n >= 1, last", tok.line,
                                     tok.column)
                if k != 11:
                    raise self.error("CIRCLE: TIMES,n follows NX's 11 numbers", tok.line, tok.column)
                self.circle_turns = int(n) - 1
                args = args[:k]
                break
        values = self.numbers(_Statement(st.word, st.line, st.column, args, st.slash, st.raw), (7, 11))
        centre, axis = self.to_program(values[:6])
        assert axis is not None
        # NX runs its circles clockwise about the written axis: counter-clockwise about its opposite
        normal = -self.unit_axis(list(axis), st)
        if np.max(np.abs(normal)) < 1.0 - 1e-9:
            raise self.error(f"CIRCLE: only circles about the X, Y or Z axis are supported "
                             f"(axis {values[3]:g},{values[4]:g},{values[5]:g})", st.line, st.column)
        self.circle = (centre, normal, values[6] * self.unit, st)

    def arc(self, st: _Statement, start, end) -> Segment:
        seg = super().arc(st, start, end)
        turns, self.circle_turns = self.circle_turns, 0
        return dataclasses.replace(seg, turns=turns) if turns else seg

    def end_spline(self) -> Iterator[Segment]:
        """The chords of the NURBS just read (module docstring), if any."""
        if self.spline is None:
            return
        sp, self.spline = self.spline, None
        st: _Statement = sp["st"]
        knots, controls = sp["knots"], sp["controls"]
        assert self.point is not None
        points = np.array([self.point, *controls])
        p = nurbs.degree(len(points), len(knots))
        if not controls or p < 1:
            raise self.error(f"NURBS: {len(controls)} CNTRL points and {len(knots)} knots do not make a spline "
                             "(NX lists n - p knots for n control points, the start included, of degree p >= 1)",
                             st.line, st.column)
        if any(b < a for a, b in zip(knots, knots[1:])) or knots[0] < 0 or knots[-1] <= 0:
            raise self.error("NURBS: the knots must be non-decreasing, from above 0 to the end knot", st.line,
                             st.column)
        full = nurbs.knot_vector(knots, p)
        for q in nurbs.chords(full, points, p, NURBS_TOL):
            yield self.move_to(st, q, "line")


__all__ = ["DIALECT", "NURBS_TOL", "read_file", "read_lines_of", "read_text"]
