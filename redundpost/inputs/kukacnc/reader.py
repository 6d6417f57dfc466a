"""KUKA.CNC reader: ISG-kernel lines -> the Segment/Event stream of :mod:`redundpost.program`.

The word syntax is RS274's (the line lexer and grammar of :mod:`redundpost.inputs.rs274.parser`,
and its modal interpreter for G0 G1 G2 G3 G4 G90 G91 G17-G19 G20/G21 G93/G94 F M S T): ``N``
numbers, ``G00``/``G01`` with leading zeros, ``X Y Z A B C`` (KUKA ABC, deg), modal ``F`` (mm/min),
``;`` and ``( )`` comments, ``T.. M6``, ``M3 S..``. What this module adds (ISG syntax from the
Beckhoff TF5200 programming manual, which documents the same kernel; RoboDK's forms from its
KUKA_CNC post, ros-industrial-attic/robodk_postprocessors):

- ``%`` lines (RoboDK writes ``% program: Main()``, ``% End of program``): comments, passed through.
- ``G4 X<s>`` / ``G04 X<s>``: ISG's dwell in seconds (RS274's ``G4 P<s>``).
- ``G131 n``, ``G133 n``, ``G134 n`` (acceleration / ramp-time weightings, RoboDK's tool-change
  block): accepted with one warning; the time law uses the machine's limits.
- ``X1=value``: RoboDK's name of the first external axis, the rail (mm). In ``#MCS`` blocks it
  sets the rail of the joint move; in Cartesian blocks it is ignored with one warning (the rail is
  resolved by CLIK). ``G131=n`` etc. as ``G131 n``. Any other ``NAME=`` is an error.
- ``G2``/``G3`` with ``I1= J1= K1=``: RoboDK's MoveC writes the circle's via point there (absolute,
  in the active CS; its KUKA_CNC post), not ISG's centre offsets: read, with one warning, as the
  circle through the start, the via point and the end (G90 only, in the active plane); G2 or G3
  as the via point makes it (RoboDK's direction), A B C held unless programmed.
- ``#CS DEF [id] [v1,v2,v3,phi1,phi2,phi3]`` defines (stores) a machining coordinate system;
  ``#CS ON [id] [v...]`` defines and activates it, ``#CS ON [id]`` activates a stored one,
  ``#CS ON`` the last defined, ``#CS OFF`` deactivates the last activated, ``#CS OFF ALL`` all.
  v in mm (inch under G20) along X Y Z, phi in deg; empty and missing components are 0
  (``[,,10]``). Active systems stack: T = T_1 T_2 ... (each relative to the one before), and while
  any is active the programmed pose x is T x in the program frame: ``p = t + R_T p_cs``,
  ``R = R_T R_cs``, with ``T = Trans(v) Rz(phi3) Ry(phi2) Rx(phi1)`` (ISG's default rotation
  sequence ZYX, intrinsic, the first rotation by phi3 about Z: TF5200 "#CS", P-CHAN-00394). At
  a change the current position is re-expressed in the new system (the tool does not move), so
  axis words left out of the next block keep the tool's coordinates in it. At most 5 stored
  systems; one defined without an id gets the next free id and is forgotten at its ``#CS OFF``.
  Arcs are allowed in a system whose rotation keeps the arc plane's normal.
- ``#MCS ON`` ... ``#MCS OFF``: blocks in machine coordinates: X Y Z A B C are the axis values
  A1..A6 (deg, as on the pendant; G91 adds to them), optional ``X1=`` the rail (mm). Each such
  block is a joint move (``Segment(kind="joint")``) at the joint speed limits (G0 and G1 alike; F
  does not time it). The first positioning block of a program may be one: the run then starts
  in that posture (``Segment(kind="start", q_end=...)``). After ``#MCS OFF`` Cartesian motion
  continues from the pose the joint move reached. Joint values beyond an axis' range are an error
  at their word.
- A joint move after Cartesian motion starts from the CLIK's posture there, not known while
  reading: it must give all six arm values, absolute (G90; nothing can be taken from a posture
  unknown here but the rail, which keeps its value without ``X1=``), and comes as a joint segment
  with ``q_start`` None (:mod:`redundpost.path.postures` resolves it when the solver gets there).
  Without ``X1=`` the pose it reaches is unknown here too: the next motion block must then be a
  G0/G1 with all of X Y Z A B C (its start: the pose reached; a dwell before it holds that pose).
- ``#TRAFO OFF`` / ``#TRAFO ON``: kinematic transformation off (axis programming: blocks read as
  under ``#MCS``) / on (Cartesian, the normal state).
- ``#HSC ON|OFF [BSPLINE PATH_DEV d TRACK_DEV d ...]`` and the parameter form ``#HSC [...]``:
  B-spline smoothing on the controller; accepted with one warning, since this tool follows the
  programmed path exactly (within the path tolerance, tighter than any PATH_DEV).
- ``#PTP ON`` / ``#PTP OFF`` (RoboDK's MoveJ to a Cartesian target): accepted with one warning;
  the moves to Cartesian targets follow the straight Cartesian line here, not the controller's
  joint-interpolated path.

Every other ``#`` directive is an error at its line and column (never skipped).
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from redundpost.errors import GcodeError
from redundpost.inputs.settings import InputSettings
from redundpost.inputs.rs274 import assign
from redundpost.inputs.rs274.interpreter import DEG, _Interpreter
from redundpost.inputs.rs274.parser import Block, Word, parse_line, read_lines
from redundpost.program import UNKNOWN_POSE, Event, Joints, Pose, Segment, pose_known
from redundpost.rotations import abc_to_matrix, atan2, sin_cos

RAIL_WORD = "X1"
"""RoboDK's name of the first external axis (the rail) in ``X1=value`` words, mm."""
MAX_CS = 5
"""Machining coordinate systems stored at once (TF5200)."""

_HEAD = re.compile(r"[ \t]*(?:[Nn][ \t]*[0-9]+[ \t]*)?")
_DIRECTIVE = re.compile(r"#([A-Za-z_]+)")
_DYNAMICS = re.compile(r"\b[Gg]0*(131|133|134)[ \t]+[+-]?[0-9]+\.?[0-9]*")
_NUMBER = re.compile(r"[ \t]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[ \t]*\Z")
_HSC_KEYS = frozenset({"BSPLINE", "PATH_DEV", "TRACK_DEV", "MERGE", "AUTO_OFF_PATH", "AUTO_OFF_TRACK",
                       "AUTO_OFF_G00", "AUTO_OFF_G60", "MAX_PATH_LENGTH", "MAX_ANGLE", "SURFACE",
                       "PTP_SMOOTHING"})
_STOPS = frozenset({"M0", "M1", "M2", "M30", "M60"})
_VIA = ("I1", "J1", "K1")
_ARM = "XYZABC"

_WARNINGS = {
    "HSC": "#HSC B-spline smoothing is not applied: this tool follows the programmed path exactly",
    "PTP": "#PTP: moves to Cartesian targets follow the straight Cartesian line here, not the "
           "controller's joint-interpolated path",
    "G13x": "G131/G133/G134 dynamics weightings are ignored: the time law uses the machine's limits",
    "rail": f"{RAIL_WORD}= rail positions in Cartesian blocks are ignored: the rail is resolved by CLIK",
    "mcs-feed": "F in #MCS blocks does not time joint moves: they run at the joint speed limits",
    "via": "I1= J1= K1= (RoboDK's circle via point) read as the circle through start, via point and end; "
           "its direction follows from the via point",
}

Transform = tuple[np.ndarray, np.ndarray]
"""(R (3, 3), t (3,) in m): x_program = R x_cs + t."""
_IDENTITY: Transform = (np.eye(3), np.zeros(3))


def read_file(path: str | Path, settings: InputSettings, warn: Callable[[str], None] | None = None
              ) -> Iterator[Segment | Event]:
    """Read a KUKA.CNC program lazily (memory flat in program length)."""
    return _Reader(str(path), settings, warn).run(read_lines(path))


def read_lines_of(lines: Iterable[str], settings: InputSettings, file: str = "<input>",
                  warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Read a KUKA.CNC program from its lines (line ends optional)."""
    return _Reader(file, settings, warn).run(lines)


def read_text(text: str, settings: InputSettings | None = None, file: str = "<input>",
              warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Read a KUKA.CNC program held in a string (tests, small inputs)."""
    lines = text.split("\n")
    if lines and not lines[-1]:
        lines.pop()
    return _Reader(file, settings or InputSettings(), warn).run(lines)


def cs_transform(values: list[float], unit: float) -> Transform:
    """``#CS`` components [v1, v2, v3, phi1, phi2, phi3] (length units, deg) -> (R, t in m).

    ``R = Rz(phi3) Ry(phi2) Rx(phi1)`` (ISG default ZYX, intrinsic); ``t = v * unit``.
    """
    v = list(values) + [0.0] * (6 - len(values))
    R = abc_to_matrix(v[5] * DEG, v[4] * DEG, v[3] * DEG)
    return R, np.array(v[:3], dtype=float) * unit


# the products by einsum, not matmul: numpy's matmul calls the BLAS, whose kernels (OPENBLAS_CORETYPE)
# round differently, and the optimal time law's second differences of the path would follow them
def _compose(a: Transform, b: Transform) -> Transform:
    return np.einsum("ij,jk->ik", a[0], b[0]), np.einsum("ij,j->i", a[0], b[1]) + a[1]


def _inverse(a: Transform) -> Transform:
    return a[0].T, -np.einsum("ji,j->i", a[0], a[1])


def _apply(T: Transform, pose: Pose) -> Pose:
    """The pose ``T x`` (m, rad), in plain floats (a 3x3 product per pose: numpy's per-call cost
    would dominate). Same formulas as :func:`redundpost.rotations.abc_to_matrix` /
    :func:`~redundpost.rotations.matrix_to_abc`."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = T[0].tolist()
    t0, t1, t2 = T[1].tolist()
    x, y, z, a, b, c = pose
    (sa, sb, sc), (ca, cb, cc) = (v.tolist() for v in sin_cos(np.array([a, b, c])))  # not math's (CPU variants)
    m = ((ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc),
         (sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc),
         (-sb, cb * sc, cb * cc))
    n00, n10, n20 = (r00 * m[0][0] + r01 * m[1][0] + r02 * m[2][0], r10 * m[0][0] + r11 * m[1][0] + r12 * m[2][0],
                     r20 * m[0][0] + r21 * m[1][0] + r22 * m[2][0])
    n01, n11 = r00 * m[0][1] + r01 * m[1][1] + r02 * m[2][1], r10 * m[0][1] + r11 * m[1][1] + r12 * m[2][1]
    n21 = r20 * m[0][1] + r21 * m[1][1] + r22 * m[2][1]
    n22 = r20 * m[0][2] + r21 * m[1][2] + r22 * m[2][2]
    cbn = math.hypot(n00, n10)
    bn = float(atan2(-n20, cbn))
    if cbn < 1e-12:
        an, cn = float(atan2(-n01, n11)), 0.0
    else:
        an, cn = float(atan2(n10, n00)), float(atan2(n21, n22))
    return (r00 * x + r01 * y + r02 * z + t0, r10 * x + r11 * y + r12 * z + t1, r20 * x + r21 * y + r22 * z + t2,
            an, bn, cn)


def _is_identity(T: Transform) -> bool:
    return bool(np.array_equal(T[0], np.eye(3)) and not np.any(T[1]))


class _Reader:
    """One program read: the rs274 modal interpreter plus the ISG state (CS stack, MCS, ...)."""

    def __init__(self, file: str, settings: InputSettings, warn: Callable[[str], None] | None) -> None:
        self.file = file
        self.settings = settings
        self.warn = warn
        self.interp = _Interpreter(file, settings.initial, warn, settings.block_delete)
        self.warned: set[str] = set()
        self.defined: dict[int, tuple[Transform, bool]] = {}  # id -> (transform, has an explicit id)
        self.last_defined: int | None = None
        self.active: list[int] = []
        self.T: Transform = _IDENTITY  # product of the active systems
        self.identity = True
        self._last: tuple[Pose | None, Pose | None] = (None, None)  # last pose mapped: (in CS, in program frame)
        self.mcs = False
        self.trafo_off = False
        self.q: Joints | None = None  # known posture (None: unknown or set by CLIK)
        self.cartesian_moved = False
        self.pose_from = 0  # line of the joint move whose end pose is unknown here (0: the pose is known)
        self.ended = False

    # --- helpers ----------------------------------------------------------------------------
    def error(self, message: str, line: int, column: int) -> GcodeError:
        return GcodeError(message, self.file, line, column)

    def warn_once(self, kind: str, line: int, column: int) -> None:
        if self.warn is not None and kind not in self.warned:
            self.warned.add(kind)
            self.warn(f"{self.file}:{line}:{column}: {_WARNINGS[kind]}")

    # --- main loop ---------------------------------------------------------------------------
    def run(self, lines: Iterable[str]) -> Iterator[Segment | Event]:
        end_line = 0
        for number, raw in enumerate(lines, start=1):
            text = raw.rstrip("\r\n")
            if not text.strip(" \t"):
                continue
            if self.ended:
                if self.warn is not None and not text.lstrip(" \t").startswith((";", "%", "(")):
                    self.warn(f"{self.file}:{number}:1: the program ended with M2/M30 on line {end_line}; "
                              f"this and the following blocks are not read")
                return
            yield from self.line(text, number)
            if self.ended:
                end_line = number

    def line(self, text: str, number: int) -> list[Segment | Event]:
        stripped = text.lstrip(" \t")
        if stripped.startswith("%"):
            return [Event("comment", stripped[1:].strip(), number)]
        head = _HEAD.match(text).end()  # type: ignore[union-attr]  # always matches
        if text.startswith("#", head):
            return self.directive(text, head, number)
        block, rail, via = self.block(text, number)
        if self.mcs or self.trafo_off:
            if via:
                raise self.error("circle via points (I1= J1= K1=) in machine coordinates (#MCS)", number,
                                 min(c for _, c in via.values()))
            return self.joint_block(block, rail, number)
        if rail is not None:
            self.warn_once("rail", number, rail[1])
        if via:
            block = self.via_arc(block, via, number)
        return self.cartesian_block(block)

    # --- blocks ------------------------------------------------------------------------------
    def block(self, text: str, number: int) -> tuple[Block, tuple[float, int] | None, dict[str, tuple[float, int]]]:
        """The rs274 Block of a line; ``X1=``, ``I1= J1= K1=`` and G131/G133/G134 taken out first
        (columns kept). Returns the block, the rail word (mm, column) and the via-point words."""
        code = _code_part(text)
        rail: tuple[float, int] | None = None
        via: dict[str, tuple[float, int]] = {}
        text, words_ = assign.split(text)
        for name, value, _, column in words_:
            if name in ("G131", "G133", "G134"):
                self.warn_once("G13x", number, column)
            elif name in _VIA:
                if name in via:
                    raise self.error(f"repeated {name}= word", number, column)
                via[name] = (value, column)
            elif name == RAIL_WORD:
                if rail is not None:
                    raise self.error(f"repeated {RAIL_WORD}= word", number, column)
                rail = (value, column)
            else:
                raise self.error(f"{code[column - 1:code.index('=', column - 1)].strip()}= is not an axis of this "
                                 f"machine (read: {RAIL_WORD}= the rail, I1= J1= K1= a circle's via point)",
                                 number, column)
        for m in _DYNAMICS.finditer(_code_part(text)) if "13" in code else ():
            self.warn_once("G13x", number, m.start() + 1)
            text = text[:m.start()] + " " * (m.end() - m.start()) + text[m.end():]
        block = parse_line(text, number, self.file)
        words = block.words
        if any(w.letter == "G" and w.value == 4.0 for w in words) and not any(w.letter == "P" for w in words):
            words = tuple(Word("P", w.value, w.text, w.column) if w.letter == "X" else w for w in words)
            block = Block(block.line, words, block.comments, block.block_delete, block.line_number)
        return block, rail, via

    def via_arc(self, block: Block, via: dict[str, tuple[float, int]], number: int) -> Block:
        """G2/G3 with RoboDK's via point I1= J1= K1= (absolute) -> the same block with the centre
        offsets I J K of the circle through start, via point and end, and G2 or G3 as the via
        point says (see the module docstring)."""
        column = min(c for _, c in via.values())
        st = self.interp.state
        gs = [w for w in block.words if w.letter == "G" and w.value in (0.0, 1.0, 2.0, 3.0)]
        motion = int(gs[-1].value) if gs else st.motion
        if motion not in (2, 3):
            raise self.error("I1= J1= K1= (a circle's via point) need G2 or G3", number, column)
        if len(via) != 3:
            missing = [n for n in _VIA if n not in via]
            raise self.error(f"circle via point needs I1= J1= K1= (missing {' '.join(missing)})", number, column)
        if st.incremental or not st.started or any(v is None for v in st.pose):
            raise self.error("a circle via point needs G90 and a known start position", number, column)
        if any(w.letter in "IJKR" for w in block.words):
            raise self.error("circle with both a via point (I1= J1= K1=) and I J K / R", number, column)
        unit = st.unit
        start = np.array(st.pose[:3], dtype=float)
        end = start.copy()
        for w in block.words:
            if w.letter in "XYZ":
                end["XYZ".index(w.letter)] = w.value * unit
        mid = np.array([via[n][0] for n in _VIA]) * unit
        normal = np.cross(mid - start, end - mid)
        size = np.linalg.norm(normal)
        scale = max(np.linalg.norm(mid - start), np.linalg.norm(end - mid), 1e-12)
        if size <= 1e-9 * scale * scale:
            raise self.error("circle via point: start, via point and end lie on one line", number, column)
        n = int(np.argmax(np.abs(normal)))
        if np.abs(normal[n]) < size * (1.0 - 1e-9):
            raise self.error("circle via point: the circle does not lie in the XY, ZX or YZ plane", number, column)
        plane = {2: 17, 1: 18, 0: 19}[n]
        if plane != st.plane:
            raise self.error(f"circle via point: the circle lies in the G{plane} plane, G{st.plane} is active",
                             number, column)
        u, v = [(1, 2), (2, 0), (0, 1)][n]  # in-plane axes, right-handed about +e_n
        centre = _circumcentre((start[u], start[v]), (mid[u], mid[v]), (end[u], end[v]))
        ccw = normal[n] > 0
        self.warn_once("via", number, column)
        words = [w for w in block.words if not (w.letter == "G" and w.value in (2.0, 3.0))]
        g_column = gs[-1].column if gs else column
        words.append(Word("G", 3.0 if ccw else 2.0, "3" if ccw else "2", g_column))
        for axis, value in ((u, centre[0] - start[u]), (v, centre[1] - start[v])):
            words.append(Word("IJK"[axis], value / unit, repr(value / unit), column))
        return Block(block.line, tuple(words), block.comments, block.block_delete, block.line_number)

    def cartesian_block(self, block: Block) -> list[Segment | Event]:
        """A block through the rs274 interpreter, its poses mapped from the active CS.

        After a joint move whose end pose is unknown here (it kept the rail where the CLIK put
        it) the interpreter's pose is unknown: the next motion block must give all of X Y Z A B
        C absolute (a line or rapid), its start is :data:`~redundpost.program.UNKNOWN_POSE` (the
        pose the joint move reached, resolved where the posture is known); a dwell there has that
        pose as start and end."""
        if self.pose_from:
            return self.after_unknown_pose(block)
        out = self.interp.run(block)
        self.ended = self.interp.ended
        identity = self.identity
        result: list[Segment | Event] = []
        for item in out:
            if isinstance(item, Segment):
                if item.kind != "dwell":  # the posture is now the CLIK's
                    self.cartesian_moved = True
                    self.q = None
                if not identity:
                    item = self.map_segment(item)
            result.append(item)
        return result

    def after_unknown_pose(self, block: Block) -> list[Segment | Event]:
        """:meth:`cartesian_block` while the pose is unknown (see there)."""
        line = self.pose_from
        why = (f"the pose after the joint move on line {line} is unknown while reading (it keeps the rail "
               f"where the CLIK put it; X1= there gives it)")
        motion = [w for w in block.words if w.letter == "G" and w.value in (2.0, 3.0)]
        if motion or (self.interp.state.motion in (2, 3) and any(w.letter in "XYZABC" for w in block.words)):
            raise self.error(f"an arc right after a joint move: {why}; move there with G0/G1 first",
                             block.line, (motion[0] if motion else block.words[0]).column)
        try:
            out = self.interp.run(block)
        except GcodeError as err:
            if "unknown" in err.message and "G91" in err.message:
                raise self.error(f"{err.message}: {why}", err.line, err.column) from None
            raise
        self.ended = self.interp.ended
        result: list[Segment | Event] = []
        for item in out:
            if isinstance(item, Segment):
                if item.kind == "dwell":
                    item = replace(item, start=UNKNOWN_POSE, end=UNKNOWN_POSE)
                else:
                    missing = [a for a, v in zip(_ARM, item.end) if v is None]
                    if missing:
                        raise self.error(f"{' '.join(missing)} unknown: {why}; give all of X Y Z A B C in the "
                                         f"first block after it", item.line, item.column)
                    item = replace(item, start=UNKNOWN_POSE)
                    if not self.identity:
                        item = self.map_segment(item)
                    self.pose_from = 0
                    self.cartesian_moved = True
                    self.q = None
            result.append(item)
        return result

    def map_segment(self, seg: Segment) -> Segment:
        """A segment programmed in the active CS, in the program frame."""
        start = self._last[1] if seg.start == self._last[0] else \
            _apply(self.T, seg.start) if pose_known(seg.start) else UNKNOWN_POSE
        end = _apply(self.T, seg.end)
        self._last = (seg.end, end)  # the next segment starts where this one ends
        if seg.kind != "arc":
            return Segment(seg.kind, start, end, seg.line, seg.column, seg.feed, seg.duration,
                           filled=seg.filled)
        R, t = self.T
        n = seg.normal
        if not np.allclose(R[:, n], np.eye(3)[n], atol=1e-12):
            raise self.error("arc in a #CS whose rotation tilts the arc plane: not supported "
                             "(only rotations about the plane's normal keep it)", seg.line, seg.column)
        c = np.einsum("ij,j->i", R, np.array(seg.center)) + t  # type: ignore[arg-type]
        return Segment("arc", start, end, seg.line, seg.column, seg.feed, seg.duration,
                       center=(float(c[0]), float(c[1]), float(c[2])), normal=n,
                       clockwise=seg.clockwise, turns=seg.turns)

    def joint_block(self, block: Block, rail: tuple[float, int] | None, number: int) -> list[Segment | Event]:
        """A block in machine coordinates (#MCS, #TRAFO OFF): a joint move."""
        axis = [w for w in block.words if w.letter in _ARM]
        for w in block.words:
            if w.letter == "G" and w.value in (2.0, 3.0):
                raise self.error("arcs (G2/G3) are not allowed in machine coordinates (#MCS)", number, w.column)
            if w.letter in "IJKR":
                raise self.error(f"{w.letter} word in machine coordinates (#MCS)", number, w.column)
            if w.letter == "F":
                self.warn_once("mcs-feed", number, w.column)
        rest = Block(block.line, tuple(w for w in block.words if w.letter not in _ARM), block.comments,
                     block.block_delete, block.line_number)
        items = self.interp.run(rest)  # modes, F, M S T and comments (no axis words: no motion)
        self.ended = self.interp.ended
        before = [e for e in items if not (isinstance(e, Event) and e.text in _STOPS)]
        after = [e for e in items if isinstance(e, Event) and e.text in _STOPS]
        if not axis and rail is None:
            return items
        column = next((w.column for w in block.words if w.letter == "G"), (axis[0].column if axis else rail[1]))  # type: ignore[index]
        joints = self.settings.joints
        if joints is None:
            raise self.error("a joint move (#MCS) needs the machine's joint space", number, column)
        if self.interp.state.motion not in (0, 1):
            raise self.error("joint move with no G0/G1 motion mode active", number, column)
        values: list[float | None] = [None] * 6
        for w in axis:
            values[_ARM.index(w.letter)] = w.value
        rail_mm = None if rail is None else rail[0]
        if self.q is None and self.cartesian_moved:
            return [*before, self.solved_joint_move(values, rail_mm, axis, rail, number, column), *after]
        if self.interp.state.incremental:
            if self.q is None:
                raise self.error("G91 joint increments before the posture is known", number, column)
            current = joints.arm_values(self.q)
            values = [None if v is None else v + c for v, c in zip(values, current)]
        first = self.q is None
        filled: tuple[str, ...] = ()
        if first:
            missing = [f"A{i + 1}" for i, v in enumerate(values) if v is None]
            if missing and self.settings.initial is None:
                raise self.error(f"first posture leaves {' '.join(missing)} unknown (a start posture "
                                 f"needs X Y Z A B C = A1..A6; --start-from-home takes the missing ones "
                                 f"from the machine's home posture)", number, column)
            filled = tuple(missing)
            base = joints.home()
        else:
            base = self.q  # type: ignore[assignment]
        q = joints.with_values(base, values, rail_mm)
        self.check_range(q, axis, rail, number, column)
        pose = joints.pose(q)
        self.set_pose(pose)
        if first:
            seg = Segment("start", pose, pose, number, column, q_end=q, filled=filled)
        else:
            seg = Segment("joint", joints.pose(self.q), pose, number, column,  # type: ignore[arg-type]
                          q_start=self.q, q_end=q)
        self.q = q
        return [*before, seg, *after]

    def solved_joint_move(self, values: list[float | None], rail_mm: float | None, axis: list[Word],
                          rail: tuple[float, int] | None, number: int, column: int) -> Segment:
        """A joint move after Cartesian motion: it starts from the CLIK's posture there, unknown
        here (``q_start`` None, :data:`~redundpost.program.UNKNOWN_POSE`); the arm goes to the six
        programmed values, the rail to ``X1=`` or, without it, stays where it is (NaN in ``q_end``;
        the pose reached is then unknown here too, see :meth:`cartesian_block`)."""
        joints = self.settings.joints
        assert joints is not None
        if self.interp.state.incremental:
            raise self.error("G91 joint increments after Cartesian motion: the posture there is the CLIK "
                             "solution, unknown while reading; program the joint values absolute (G90)",
                             number, column)
        missing = [f"{_ARM[i]} (A{i + 1})" for i, v in enumerate(values) if v is None]
        if missing:
            raise self.error(f"a joint move after Cartesian motion needs all of X Y Z A B C (A1..A6): "
                             f"{', '.join(missing)} missing (the posture there is the CLIK's, so no axis "
                             f"value can be taken from it but the rail's)", number, column)
        q = joints.with_values(tuple(math.nan for _ in joints.home()), values, rail_mm)
        self.check_range(q, axis, rail, number, column)
        known = not any(v != v for v in q)
        pose = joints.pose(q) if known else UNKNOWN_POSE
        self.set_pose(pose)
        self.q = q if known else None
        self.pose_from = 0 if known else number
        return Segment("joint", UNKNOWN_POSE, pose, number, column, q_end=q)

    def check_range(self, q: Joints, axis: list[Word], rail: tuple[float, int] | None, number: int,
                    column: int) -> None:
        """Programmed joint values beyond an axis' range: an error at the word."""
        bad = self.settings.joints.beyond_range(q)  # type: ignore[union-attr]
        if bad is None:
            return
        where, text = bad
        word = rail[1] if where == 6 and rail is not None else next(
            (w.column for w in axis if _ARM.index(w.letter) == where), column)
        raise self.error(f"joint move: {text}", number, word)

    def set_pose(self, pose: Pose) -> None:
        """The interpreter's current pose after a joint move (in the active CS; unknown: None)."""
        st = self.interp.state
        st.pose = list(_apply(_inverse(self.T), pose)) if pose_known(pose) else [None] * 6
        st.started = True

    # --- directives ----------------------------------------------------------------------------
    def directive(self, text: str, at: int, number: int) -> list[Segment | Event]:
        code = _code_part(text)
        m = _DIRECTIVE.match(code, at)
        column = at + 1
        if m is None:
            raise self.error("'#' must be followed by a directive name (#CS, #MCS, #HSC, #TRAFO, #PTP)",
                             number, column)
        name = m.group(1).upper()
        rest = code[m.end():]
        offset = m.end()
        comments = _comments(text, len(code))
        events: list[Segment | Event] = [Event("comment", c, number) for c in comments]
        handler = {"CS": self.cs, "MCS": self.mcs_switch, "TRAFO": self.trafo, "HSC": self.hsc,
                   "PTP": self.ptp}.get(name)
        if handler is None:
            raise self.error(f"unsupported KUKA.CNC directive #{m.group(1)} (read: #CS, #MCS, #TRAFO, "
                             f"#HSC, #PTP)", number, column)
        handler(rest, offset, number, column)
        return events

    def _words(self, rest: str, offset: int) -> list[tuple[str, int]]:
        """Keywords and [..] groups of a directive, with their 1-based columns."""
        out = []
        for m in re.finditer(r"\[[^\]]*\]?|[^\s\[]+", rest):
            out.append((m.group(0), offset + m.start() + 1))
        return out

    def on_off(self, name: str, rest: str, offset: int, number: int, column: int) -> bool:
        words = self._words(rest, offset)
        if len(words) != 1 or words[0][0].upper() not in ("ON", "OFF"):
            where = words[1][1] if len(words) > 1 else (words[0][1] if words else column)
            raise self.error(f"#{name} needs ON or OFF (and nothing else)", number, where)
        return words[0][0].upper() == "ON"

    def mcs_switch(self, rest: str, offset: int, number: int, column: int) -> None:
        on = self.on_off("MCS", rest, offset, number, column)
        if on and self.mcs:
            raise self.error("#MCS ON while #MCS is already on", number, column)
        if not on and not self.mcs:
            raise self.error("#MCS OFF without #MCS ON", number, column)
        self.mcs = on

    def trafo(self, rest: str, offset: int, number: int, column: int) -> None:
        self.trafo_off = not self.on_off("TRAFO", rest, offset, number, column)

    def ptp(self, rest: str, offset: int, number: int, column: int) -> None:
        if self.on_off("PTP", rest, offset, number, column):
            self.warn_once("PTP", number, column)

    def hsc(self, rest: str, offset: int, number: int, column: int) -> None:
        words = self._words(rest, offset)
        if words and words[0][0].upper() in ("ON", "OFF"):
            words = words[1:]
        if len(words) > 1:
            raise self.error("#HSC takes ON/OFF and one [..] parameter list", number, words[1][1])
        if words:
            group, col = words[0]
            if not (group.startswith("[") and group.endswith("]")):
                raise self.error("#HSC parameters must be in [ ]", number, col)
            self.hsc_params(group, col, number)
        self.warn_once("HSC", number, column)

    def hsc_params(self, group: str, col: int, number: int) -> None:
        inner = group[1:-1]
        tokens = list(re.finditer(r"[A-Za-z_][A-Za-z0-9_]*|[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)|=|\S", inner))
        expect_value = False
        for i, t in enumerate(tokens):
            word = t.group(0)
            where = col + 1 + t.start()
            if word == "=":
                continue
            if word[0].isalpha() or word[0] == "_":
                if word.upper() not in _HSC_KEYS:
                    raise self.error(f"unknown #HSC parameter {word!r}", number, where)
                expect_value = word.upper() not in ("BSPLINE", "SURFACE", "PTP_SMOOTHING")
            elif _NUMBER.match(word):
                if not expect_value:
                    raise self.error("#HSC value without a parameter name", number, where)
                expect_value = False
            else:
                raise self.error(f"unexpected {word!r} in #HSC parameters", number, where)

    def cs(self, rest: str, offset: int, number: int, column: int) -> None:
        words = self._words(rest, offset)
        if not words or words[0][0].upper() not in ("DEF", "ON", "OFF"):
            raise self.error("#CS needs DEF, ON or OFF", number, words[0][1] if words else column)
        verb = words[0][0].upper()
        args = words[1:]
        if self.mcs:
            raise self.error("#CS cannot be programmed under #MCS", number, column)
        if verb == "OFF":
            if args and (args[0][0].upper() != "ALL" or len(args) > 1):
                raise self.error("#CS OFF takes no id (it deselects the last activated CS) or ALL",
                                 number, args[0][1] if args[0][0].upper() != "ALL" else args[1][1])
            if args:
                self.set_active([], number)
                return
            if not self.active:
                raise self.error("#CS OFF with no #CS active", number, column)
            last = self.active[-1]
            if not self.defined[last][1]:
                del self.defined[last]
            self.set_active(self.active[:-1], number)
            return
        groups = []
        for text, col in args:
            if not (text.startswith("[") and text.endswith("]")):
                raise self.error(f"#CS {verb}: unexpected {text!r} (expected [id] and [x,y,z,a,b,c])", number, col)
            groups.append((text[1:-1], col))
        if len(groups) > 2:
            raise self.error(f"#CS {verb}: at most [id] and [x,y,z,a,b,c]", number, groups[2][1])
        if verb == "ON" and not groups:
            if self.last_defined is None:
                raise self.error("#CS ON with no CS defined", number, column)
            self.activate(self.last_defined, number, column)
            return
        if verb == "ON" and len(groups) == 1 and "," not in groups[0][0] and groups[0][0].strip():
            ident = self.cs_id(groups[0], number)
            if ident not in self.defined:
                raise self.error(f"#CS ON [{ident}]: CS {ident} is not defined", number, groups[0][1])
            self.activate(ident, number, column)
            return
        if verb == "DEF" and not groups:
            raise self.error("#CS DEF needs [x,y,z,a,b,c]", number, column)
        ident = self.cs_id(groups[0], number) if len(groups) == 2 else None
        vector = self.cs_vector(groups[-1], number)
        explicit = ident is not None
        if ident is None:
            ident = next(i for i in range(1, 1000) if i not in self.defined)
        if ident not in self.defined and len(self.defined) >= MAX_CS:
            raise self.error(f"more than {MAX_CS} CS defined at once", number, column)
        if ident in self.active:
            raise self.error(f"CS {ident} is active: it cannot be redefined", number, column)
        self.defined[ident] = (cs_transform(vector, self.interp.state.unit), explicit)
        self.last_defined = ident
        if verb == "ON":
            self.activate(ident, number, column)

    def cs_id(self, group: tuple[str, int], number: int) -> int:
        text, col = group
        try:
            value = float(text)
        except ValueError:
            raise self.error(f"CS id must be a whole number, got {text.strip()!r}", number, col + 1) from None
        if not value.is_integer() or value < 1:
            raise self.error(f"CS id must be a whole number >= 1, got {text.strip()!r}", number, col + 1)
        return int(value)

    def cs_vector(self, group: tuple[str, int], number: int) -> list[float]:
        text, col = group
        parts = text.split(",")
        if len(parts) > 6:
            raise self.error("#CS takes at most 6 components [x,y,z,a,b,c]", number, col)
        values = []
        pos = col + 1
        for part in parts:
            if not part.strip(" \t"):
                values.append(0.0)
            elif _NUMBER.match(part):
                values.append(float(part))
            else:
                raise self.error(f"#CS component {part.strip()!r} is not a number", number, pos)
            pos += len(part) + 1
        return values

    def activate(self, ident: int, number: int, column: int) -> None:
        if ident in self.active:
            raise self.error(f"CS {ident} is already active", number, column)
        self.set_active(self.active + [ident], number)

    def set_active(self, active: list[int], number: int) -> None:
        """Change the active stack; the current position is re-expressed in the new system."""
        old = self.T
        T = _IDENTITY
        for ident in active:
            T = _compose(T, self.defined[ident][0])
        self.active = active
        self.T = T
        self.identity = _is_identity(T)
        self._last = (None, None)
        st = self.interp.state
        if st.started and all(v is not None for v in st.pose):
            st.pose = list(_apply(_compose(_inverse(T), old), tuple(st.pose)))  # type: ignore[arg-type]
        if self.settings.initial is not None:
            self.interp.initial = _apply(_inverse(T), self.settings.initial)


def _circumcentre(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> tuple[float, float]:
    """Centre of the circle through three points of a plane."""
    ax, ay = a
    bx, by = b[0] - ax, b[1] - ay
    cx, cy = c[0] - ax, c[1] - ay
    d = 2.0 * (bx * cy - by * cx)
    ux = (cy * (bx * bx + by * by) - by * (cx * cx + cy * cy)) / d
    uy = (bx * (cx * cx + cy * cy) - cx * (bx * bx + by * by)) / d
    return ax + ux, ay + uy


_code_part = assign.code_part


def _comments(text: str, code_end: int) -> list[str]:
    """Comments of a directive line: '( )' groups and the ';' tail."""
    found = [m.group(1) for m in re.finditer(r"\(([^()]*)\)", text[:code_end])]
    if code_end < len(text) and text[code_end] == ";":
        found.append(text[code_end + 1:])
    return found


__all__ = ["RAIL_WORD", "cs_transform", "read_file", "read_lines_of", "read_text"]
