"""Modal G-code interpreter: :class:`~redundpost.inputs.rs274.parser.Block` stream -> Segment/Event stream.

Input units: lengths in mm (G21, default) or inch (G20); angles A B C in degrees; F in length units
per minute (G94, default) or inverse time 1/min (G93); G4 P in seconds. Output is SI (m, rad, m/s,
s) as :mod:`redundpost.program` defines.

What is implemented (everything else is refused with ``FILE:LINE:COL``):

- motion G0 G1 G2 G3, G80 (cancel motion mode); G4 P (or X) dwell; planes G17 G18 G19; G90/G91 for
  X Y Z A B C (arc centres I J K are always incremental from the start); G20/G21; G93/G94.
- accepted as the state this post-processor already implements: G40 (no cutter compensation),
  G49 (no tool length offset), G61 (exact path).
- accepted but ignored, with one warning per kind through ``warn``: G54-G59.3 work offsets (the
  program is taken as written in the machine's program frame), G43 H tool length offset (the
  machine's TCP frame is what is programmed), G64 P Q blending (the path is followed exactly),
  G53 (machine coordinates: equal to program coordinates here since offsets are ignored; needs
  G90 and G0/G1).
- M, S, T words and comments become :class:`Event` objects in source order, before the block's
  segment. M2/M30 end the program: the blocks after them are not read.
- ``/`` block delete: the controller's block delete switch. Off (the default, as controllers
  start): the block runs, with one warning at the first such block that runs (a ``/`` block is
  the CAM's optional one: the operator must know which way the switch was). On
  (``--block-delete on``): every ``/`` block is skipped whole, as a controller with the switch on
  skips it, with one warning at the first.

Start of the program: the first block with axis words yields ``Segment(kind="start")`` at the pose
it programs, no motion is invented from an unknown position. Axes it leaves unknown are taken from
``initial`` (the machine's home TCP pose, SI) when given, otherwise that block is an error naming
the missing axes. G91 increments of a still unknown axis are always an error. The first
positioning block cannot be an arc, and G4 before it is an error (the pose is unknown) unless
``initial`` is given: the program then starts there (all six words from it) and dwells.
``G4 X<s>`` (no P, X the only axis word) is a dwell of s seconds, the KUKA.CNC (ISG) and Fanuc
form, so a RoboDK program without any ``#`` directive (read as RS274) dwells as written.

Feeds: in G94 the feed of G1/G2/G3 is the last F programmed in G94 (switching G93 -> G94 forgets
it, since G93 F values are times); a move with no or zero feed is an error. In G93 every G1/G2/G3
block needs its own F > 0, ``duration = 60 / F`` s.

Arcs: I J K centre form or R form (R < 0 selects the arc longer than 180 degrees); P n gives n - 1
extra full turns. The start and end radius may differ by at most ``max(0.002 mm, 1e-4 * radius)``
(:data:`ARC_ABS_TOL`, :data:`ARC_REL_TOL`), else the block is refused as inconsistent; an R-form
chord longer than 2|R| by less than that tolerance is taken as a half circle. In I J K form a start
equal to the end (in the plane) is a full circle.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from redundpost.errors import GcodeError, RedundpostError
from redundpost.inputs.rs274.parser import Block, Word
from redundpost.program import Event, Pose, Segment

MM = 1e-3
"""m per mm."""
INCH = 25.4e-3
"""m per inch."""
DEG = math.pi / 180.0
"""rad per degree."""
ARC_ABS_TOL = 0.002 * MM
"""Absolute arc radius tolerance in m (0.002 mm)."""
ARC_REL_TOL = 1e-4
"""Relative arc radius tolerance (fraction of the start radius)."""

AXES = "XYZABC"
_AXIS_INDEX = {letter: i for i, letter in enumerate(AXES)}
_PLANES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}
"""plane G code -> (first in-plane axis, second in-plane axis, normal axis) indices."""
_OFFSET_LETTER = "IJK"
"""centre offset letter of each linear axis index (I for X, J for Y, K for Z)."""

_G_CODES: dict[float, tuple[str, str]] = {
    0.0: ("motion", "G0"), 1.0: ("motion", "G1"), 2.0: ("motion", "G2"), 3.0: ("motion", "G3"),
    80.0: ("motion", "G80"), 4.0: ("non-modal", "G4"), 53.0: ("non-modal", "G53"),
    17.0: ("plane", "G17"), 18.0: ("plane", "G18"), 19.0: ("plane", "G19"),
    20.0: ("units", "G20"), 21.0: ("units", "G21"), 90.0: ("distance", "G90"),
    91.0: ("distance", "G91"), 93.0: ("feed mode", "G93"), 94.0: ("feed mode", "G94"),
    40.0: ("cutter compensation", "G40"), 43.0: ("tool length", "G43"),
    49.0: ("tool length", "G49"), 61.0: ("path control", "G61"), 64.0: ("path control", "G64"),
    54.0: ("work offset", "G54"), 55.0: ("work offset", "G55"), 56.0: ("work offset", "G56"),
    57.0: ("work offset", "G57"), 58.0: ("work offset", "G58"), 59.0: ("work offset", "G59"),
    59.1: ("work offset", "G59.1"), 59.2: ("work offset", "G59.2"),
    59.3: ("work offset", "G59.3"),
}
"""Every G code accepted: value -> (modal group, name). Anything else is refused."""

_WARNINGS = {
    "work offset": "work offsets are ignored: coordinates are used as written",
    "G43": "tool length offset G43 is ignored: the machine's TCP frame is what is programmed",
    "G64": "G64 path blending is ignored: the path is followed exactly",
    "G53": "G53 machine coordinates: equal to program coordinates, work offsets are ignored",
    "block_delete_off": "block delete '/': this block and every later '/' block run (the block delete switch "
                        "off, the default); --block-delete on skips them, as a controller with the switch on does",
    "block_delete_on": "block delete '/': this block and every later '/' block are skipped (--block-delete on)",
}


@dataclass(slots=True)
class _Gs:
    """The G words of one block, by meaning (each None when absent)."""

    motion: Word | None = None
    motion_code: int | None = None
    dwell: Word | None = None
    machine: Word | None = None
    plane: int | None = None
    units: float | None = None
    distance: bool | None = None
    inverse_time: bool | None = None
    tool_length: Word | None = None
    blending: Word | None = None
    offset: Word | None = None


@dataclass(slots=True)
class _State:
    """Modal state between blocks (positions in m / rad, None while unknown)."""

    pose: list[float | None] = field(default_factory=lambda: [None] * 6)
    started: bool = False
    motion: int | None = None
    plane: int = 17
    incremental: bool = False
    unit: float = MM
    inverse_time: bool = False
    feed: float | None = None
    warned: set[str] = field(default_factory=set)


def interpret(
    blocks: Iterable[Block],
    file: str = "<input>",
    initial: Pose | None = None,
    warn: Callable[[str], None] | None = None,
    block_delete: bool = False,
) -> Iterator[Segment | Event]:
    """Interpret blocks lazily, yielding segments and events in program order.

    ``initial`` (m, rad) fills the axes the first positioning block leaves unknown. ``warn``
    receives ``FILE:LINE:COL: message`` strings (once per kind). ``block_delete``: the block
    delete switch (on: ``/`` blocks are skipped). Raises GcodeError.
    """
    machine = _Interpreter(file, initial, warn, block_delete)
    blocks = iter(blocks)
    for block in blocks:
        yield from machine.run(block)
        if machine.ended:
            _warn_after_end(blocks, block.line, file, warn)
            return


def _is_stop(word: Word) -> bool:
    """M0 M1 M2 M30 M60: act after the block's motion."""
    return word.letter == "M" and word.value in (0.0, 1.0, 2.0, 30.0, 60.0)


def _warn_after_end(blocks: Iterator[Block], end_line: int, file: str,
                    warn: Callable[[str], None] | None) -> None:
    """Say so when words follow the program end (they are not read, as RS274/NGC says). Those
    lines are not part of the program: what would be an error in it (a missing closing ``%``, a
    line that does not parse) only ends this look, so a run with warnings accepts what one without
    them (``-q``, which does not look) accepts."""
    if warn is None:
        return
    try:
        for block in blocks:
            if block.words:
                warn(f"{file}:{block.line}:1: the program ended with M2/M30 on line {end_line}; "
                     f"this and the following blocks are not read")
                return
    except RedundpostError:
        return


class _Interpreter:
    """One program run: the modal state and the per-block rules."""

    def __init__(self, file: str, initial: Pose | None, warn: Callable[[str], None] | None,
                 block_delete: bool = False):
        self.file = file
        self.initial = initial
        self.warn = warn
        self.block_delete = block_delete  # the block delete switch: on skips the '/' blocks
        self.state = _State()
        self.ended = False

    def error(self, message: str, line: int, column: int) -> GcodeError:
        """A GcodeError at this program's file."""
        return GcodeError(message, self.file, line, column)

    def warn_once(self, kind: str, line: int, column: int) -> None:
        """Report an ignored construct once per kind."""
        if self.warn is not None and kind not in self.state.warned:
            self.state.warned.add(kind)
            self.warn(f"{self.file}:{line}:{column}: {_WARNINGS[kind]}")

    def run(self, block: Block) -> list[Segment | Event]:
        """All the output of one block: its events, its segment (if any), then its stop codes.

        RS274/NGC order of execution: M0 M1 M2 M30 M60 (program stop and end) act after the
        block's motion; the other M words (spindle, tool change, coolant), S and T before it.
        A ``/`` block with the block delete switch on is nothing.
        """
        if block.block_delete:
            self.warn_once("block_delete_on" if self.block_delete else "block_delete_off", block.line, 1)
            if self.block_delete:
                return []
        gwords, events, words = self.split(block)
        before = self.events(block, [w for w in events if not _is_stop(w)])
        after = self.events(block, [w for w in events if _is_stop(w)], comments=False)
        out: list[Segment | Event] = before
        self.ended = any(w.letter == "M" and w.value in (2.0, 30.0) for w in events)
        gs = self.g_codes(gwords, block.line)
        self.apply_modes(gs, words, block.line)
        axis_words = [w for w in words.values() if w.letter in _AXIS_INDEX]
        if len(words) > len(axis_words) + ("F" in words) or gs.machine or gs.tool_length:
            self.check_unused(gs, words, axis_words, block.line)
        if gs.dwell is not None:
            out.extend(self.dwell(gs.dwell, words, axis_words, block.line))
        elif axis_words:
            out.append(self.move(gs, words, axis_words, block.line))
        return out + after

    def split(self, block: Block) -> tuple[list[Word], list[Word], dict[str, Word]]:
        """G words, pass-through words (M S T) and the other words by letter (no repeats)."""
        gwords: list[Word] = []
        events: list[Word] = []
        words: dict[str, Word] = {}
        for word in block.words:
            letter = word.letter
            if letter == "G":
                gwords.append(word)
                continue
            if letter in words:
                first = words[letter].column
                raise self.error(f"repeated {letter} word (first at column {first})", block.line, word.column)
            if letter == "M" and word.value in (98.0, 99.0):
                raise self.error(f"M{word.text.lstrip('+')} subprogram calls and returns are not supported "
                                 "(write the program out flat)", block.line, word.column)
            if letter in "MST":
                events.append(word)
            if letter != "M":
                words[letter] = word
        return gwords, events, words

    def events(self, block: Block, words: list[Word], comments: bool = True) -> list[Segment | Event]:
        """M S T words (and the block's comments) as events, in source order."""
        if not block.comments or not comments:
            return [Event(w.letter, w.letter + _number(w.value), block.line) for w in words]  # type: ignore[arg-type]
        items = sorted([*words, *block.comments], key=lambda item: item.column)
        return [
            Event(item.letter, item.letter + _number(item.value), block.line)  # type: ignore[arg-type]
            if isinstance(item, Word) else Event("comment", item.text, block.line)
            for item in items
        ]

    def g_codes(self, gwords: list[Word], line: int) -> _Gs:
        """Classify the block's G words; two of one modal group or an unknown G is an error."""
        gs = _Gs()
        seen: dict[str, Word] = {}
        for word in gwords:
            entry = _G_CODES.get(word.value)
            if entry is None:
                raise self.error(f"G{word.text} is not supported", line, word.column)
            group, name = entry
            if group in seen:
                other = seen[group]
                raise self.error(
                    f"{name} and G{other.text} (column {other.column}) are both in the {group} group",
                    line, word.column)
            seen[group] = word
            _set_g(gs, name, word)
        return gs

    def apply_modes(self, gs: _Gs, words: dict[str, Word], line: int) -> None:
        """Update the modal state from the block's G words and F (before its motion)."""
        st = self.state
        if gs.inverse_time is not None:
            if st.inverse_time and not gs.inverse_time:
                st.feed = None
            st.inverse_time = gs.inverse_time
        feed = words.get("F")
        if feed is not None and feed.value < 0:
            raise self.error("negative feed", line, feed.column)
        if feed is not None and not st.inverse_time:
            st.feed = feed.value
        if gs.plane is not None:
            st.plane = gs.plane
        if gs.units is not None:
            st.unit = gs.units
        if gs.distance is not None:
            st.incremental = gs.distance
        if gs.motion_code is not None:
            st.motion = None if gs.motion_code == 80 else gs.motion_code
        self.warn_ignored(gs, line)

    def warn_ignored(self, gs: _Gs, line: int) -> None:
        """One warning per kind of ignored G code."""
        if gs.offset is not None:
            self.warn_once("work offset", line, gs.offset.column)
        if gs.tool_length is not None and gs.tool_length.value == 43.0:
            self.warn_once("G43", line, gs.tool_length.column)
        if gs.blending is not None and gs.blending.value == 64.0:
            self.warn_once("G64", line, gs.blending.column)
        if gs.machine is not None:
            self.warn_once("G53", line, gs.machine.column)

    def check_unused(self, gs: _Gs, words: dict[str, Word], axis_words: list[Word], line: int) -> None:
        """Refuse words that no G code of the block uses (never silently dropped)."""
        arc = bool(axis_words) and self.state.motion in (2, 3) and gs.dwell is None
        for letter in "IJKR":
            if letter in words and not arc:
                raise self.error(f"{letter} word without a G2/G3 arc move", line, words[letter].column)
        tool_length = gs.tool_length is not None and gs.tool_length.value == 43.0
        blending = gs.blending is not None and gs.blending.value == 64.0
        _require(self, words, "H", tool_length, "H word without G43", line)
        _require(self, words, "Q", blending, "Q word without G64", line)
        users = (gs.dwell is not None) + blending + arc
        _require(self, words, "P", users == 1, "P word needs exactly one of G4, G64, G2/G3", line)
        if tool_length and "H" not in words:
            raise self.error("G43 needs an H word", line, gs.tool_length.column)  # type: ignore[union-attr]
        if gs.machine is not None:
            self.check_g53(gs.machine, axis_words, line)

    def check_g53(self, word: Word, axis_words: list[Word], line: int) -> None:
        """G53 is only meaningful as an absolute G0/G1 move."""
        if self.state.incremental:
            raise self.error("G53 needs G90 (absolute distance mode)", line, word.column)
        if not axis_words or self.state.motion not in (0, 1):
            raise self.error("G53 needs a G0 or G1 move with axis words", line, word.column)

    def dwell(self, word: Word, words: dict[str, Word], axis_words: list[Word], line: int) -> list[Segment]:
        """G4 P seconds (or G4 X seconds, KUKA.CNC's and Fanuc's form, when X is the block's only
        axis word and there is no P) at the current pose. Before the first positioning block the
        pose is the ``initial`` one (--start-from-home): a start segment there comes first."""
        seconds = words.get("P")
        if seconds is None and [w.letter for w in axis_words] == ["X"]:
            seconds, axis_words = words["X"], []
        if axis_words:
            raise self.error("axis words in a G4 dwell block are not supported (G4 X<s> is a dwell "
                             "of s seconds only without P and other axis words)", line, axis_words[0].column)
        if seconds is None or seconds.value < 0:
            raise self.error("G4 needs P (or X) with the dwell time in seconds (>= 0)", line, word.column)
        out: list[Segment] = []
        if not self.state.started:
            if self.initial is None:
                raise self.error("G4 dwell before the first positioning block (pose unknown; "
                                 "--start-from-home holds it at the machine's home TCP pose)", line, word.column)
            self.state.pose = list(self.initial)
            self.state.started = True
            out.append(Segment("start", self.pose(), self.pose(), line, word.column, filled=tuple(AXES)))
        pose = self.pose()
        return out + [Segment("dwell", pose, pose, line, word.column, duration=seconds.value)]

    def move(self, gs: _Gs, words: dict[str, Word], axis_words: list[Word], line: int) -> Segment:
        """The segment of a block with axis words (or the start segment)."""
        st = self.state
        column = gs.motion.column if gs.motion is not None else axis_words[0].column
        if st.motion is None:
            raise self.error("axis words with no motion mode (G0 G1 G2 G3) active", line, axis_words[0].column)
        feed, duration = self.feed_of(words, line, column)
        target = self.target(axis_words, line)
        if not st.started:
            return self.start(target, line, column, axis_words)
        start = self.pose()
        st.pose = target
        end: Pose = tuple(target)  # type: ignore[assignment]
        if st.motion == 0:
            return Segment("rapid", start, end, line, column)
        if st.motion == 1:
            return Segment("line", start, end, line, column, feed=feed, duration=duration)
        return self.arc(start, end, words, line, column, feed, duration)

    def feed_of(self, words: dict[str, Word], line: int, column: int) -> tuple[float | None, float | None]:
        """(feed m/s, duration s) of the current motion mode; refuses a missing feed."""
        st = self.state
        if st.motion == 0:
            return None, None
        if st.inverse_time:
            word = words.get("F")
            if word is None or word.value <= 0:
                raise self.error("G93 inverse time move needs its own F > 0", line, column)
            return None, 60.0 / word.value
        if st.feed is None or st.feed <= 0:
            raise self.error(f"G{st.motion} move with no feed programmed (F)", line, column)
        return st.feed * st.unit / 60.0, None

    def target(self, axis_words: list[Word], line: int) -> list[float | None]:
        """The programmed end pose (m, rad); unknown axes stay None."""
        st = self.state
        pose = list(st.pose)
        for word in axis_words:
            index = _AXIS_INDEX[word.letter]
            value = word.value * (st.unit if index < 3 else DEG)
            if st.incremental:
                current = pose[index]
                if current is None:
                    raise self.error(f"G91 increment of {word.letter} whose position is unknown", line, word.column)
                value += current
            pose[index] = value
        return pose

    def start(self, target: list[float | None], line: int, column: int, axis_words: list[Word]) -> Segment:
        """The first positioning block: the start pose, missing axes from ``initial``."""
        st = self.state
        if st.motion in (2, 3):
            raise self.error("the first positioning block cannot be an arc (start unknown)", line, column)
        filled = tuple(AXES[i] for i, v in enumerate(target) if v is None) if self.initial is not None else ()
        if self.initial is not None:
            target = [self.initial[i] if v is None else v for i, v in enumerate(target)]
        missing = [AXES[i] for i, v in enumerate(target) if v is None]
        if missing:
            raise self.error(
                f"first positioning block leaves {' '.join(missing)} unknown "
                "(the start pose needs all of X Y Z A B C; --start-from-home takes the missing ones from "
                "the machine's home TCP pose)", line, axis_words[0].column)
        st.pose = target
        st.started = True
        pose = self.pose()
        return Segment("start", pose, pose, line, column, filled=filled)

    def pose(self) -> Pose:
        """The current pose (only called once it is fully known)."""
        return tuple(self.state.pose)  # type: ignore[return-value]

    def arc(self, start: Pose, end: Pose, words: dict[str, Word], line: int,
            column: int, feed: float | None, duration: float | None) -> Segment:
        """A G2/G3 segment; refuses missing or inconsistent centre data."""
        st = self.state
        u, v, n = _PLANES[st.plane]
        clockwise = st.motion == 2
        centre = self.arc_centre(start, end, words, (u, v), clockwise, line, column)
        center3 = [0.0, 0.0, 0.0]
        center3[u], center3[v], center3[n] = centre[0], centre[1], start[n]
        turns = self.arc_turns(words, line)
        return Segment("arc", start, end, line, column, feed=feed, duration=duration,
                       center=tuple(center3), normal=n, clockwise=clockwise, turns=turns)  # type: ignore[arg-type]

    def arc_turns(self, words: dict[str, Word], line: int) -> int:
        """Extra full turns from P (P1 = none)."""
        word = words.get("P")
        if word is None:
            return 0
        if word.value < 1 or not word.value.is_integer():
            raise self.error("arc P (number of turns) must be a positive integer", line, word.column)
        return int(word.value) - 1

    def arc_centre(self, start: Pose, end: Pose, words: dict[str, Word],
                   plane: tuple[int, int], clockwise: bool, line: int, column: int) -> tuple[float, float]:
        """The centre (in-plane coordinates, m) from I J K or R."""
        u, v = plane
        s = (start[u], start[v])
        e = (end[u], end[v])
        offsets = [words.get(_OFFSET_LETTER[i]) for i in (u, v)]
        for letter in "IJK":
            if letter in words and _OFFSET_LETTER.index(letter) not in (u, v):
                raise self.error(f"{letter} word is not in the selected plane", line, words[letter].column)
        radius = words.get("R")
        if radius is not None and any(offsets):
            raise self.error("arc with both R and I J K", line, radius.column)
        if radius is not None:
            return self.r_centre(s, e, radius, clockwise, line)  # type: ignore[arg-type]
        if not any(offsets):
            raise self.error("G2/G3 needs a centre (I J K) or a radius (R)", line, column)
        scale = self.state.unit
        c = (s[0] + (offsets[0].value * scale if offsets[0] else 0.0),  # type: ignore[operator]
             s[1] + (offsets[1].value * scale if offsets[1] else 0.0))  # type: ignore[operator]
        self.check_radii(s, e, c, line, column)  # type: ignore[arg-type]
        return c

    def check_radii(self, s: tuple[float, float], e: tuple[float, float], c: tuple[float, float],
                    line: int, column: int) -> None:
        """Start and end radius must agree within the tolerance."""
        r1 = math.hypot(s[0] - c[0], s[1] - c[1])
        r2 = math.hypot(e[0] - c[0], e[1] - c[1])
        if r1 <= ARC_ABS_TOL:
            raise self.error("arc radius is zero (centre at the start point)", line, column)
        if abs(r1 - r2) > max(ARC_ABS_TOL, ARC_REL_TOL * r1):
            raise self.error(
                f"inconsistent arc: start radius {r1 / MM:.4f} mm, end radius {r2 / MM:.4f} mm",
                line, column)

    def r_centre(self, s: tuple[float, float], e: tuple[float, float], word: Word,
                 clockwise: bool, line: int) -> tuple[float, float]:
        """Centre of an R-form arc: left of the chord for G3, right for G2; R < 0 flips it."""
        r = word.value * self.state.unit
        dx, dy = e[0] - s[0], e[1] - s[1]
        chord = math.hypot(dx, dy)
        if chord <= ARC_ABS_TOL:
            raise self.error("R-form arc needs distinct start and end (use I J K for a full circle)",
                             line, word.column)
        half = chord / 2.0
        if abs(r) < half - max(ARC_ABS_TOL, ARC_REL_TOL * half):
            raise self.error(
                f"inconsistent arc: radius {abs(r) / MM:.4f} mm is shorter than half the chord "
                f"{half / MM:.4f} mm", line, word.column)
        h = math.sqrt(max(r * r - half * half, 0.0))
        side = (-1.0 if clockwise else 1.0) * (1.0 if r > 0 else -1.0)
        mx, my = s[0] + dx / 2.0, s[1] + dy / 2.0
        return (mx - side * h * dy / chord, my + side * h * dx / chord)


def _set_g(gs: _Gs, name: str, word: Word) -> None:
    """Record one classified G word in ``gs``."""
    code = int(word.value)
    if name in ("G0", "G1", "G2", "G3", "G80"):
        gs.motion, gs.motion_code = (word if code != 80 else None), code
    elif name == "G4":
        gs.dwell = word
    elif name == "G53":
        gs.machine = word
    elif code in _PLANES:
        gs.plane = code
    elif code in (20, 21):
        gs.units = INCH if code == 20 else MM
    elif code in (90, 91):
        gs.distance = code == 91
    elif code in (93, 94):
        gs.inverse_time = code == 93
    elif code in (43, 49):
        gs.tool_length = word
    elif code in (61, 64):
        gs.blending = word
    elif 54 <= code <= 59:
        gs.offset = word


def _require(machine: _Interpreter, words: dict[str, Word], letter: str, ok: bool, message: str,
             line: int) -> None:
    """Refuse ``letter`` when present and not ``ok``."""
    if letter in words and not ok:
        raise machine.error(message, line, words[letter].column)


def _number(value: float) -> str:
    """A word value as the emitter writes it: ``3`` for 3.0, ``12000.5`` otherwise."""
    return str(int(value)) if value.is_integer() else repr(value)
