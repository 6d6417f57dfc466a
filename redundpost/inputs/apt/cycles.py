"""Canned drilling cycles of APT/CL files (``CYCLE/DRILL``, ``CYCLE/DEEP``, ``CYCLE/DEEP2``), expanded
into the moves a CAM post writes for them (SI: m, m/s, s).

Form (keyword and value pairs, any order, after the cycle word; CAMWorks and NX write these):
``CYCLE/DRILL,FEDTO,d,MMPM,f,RAPTO,r,RTRCTO,c[,DWELL,t]``; ``CYCLE/DEEP`` adds ``INCR,q`` (the peck
depth), ``CYCLE/DEEP2`` adds ``1STPECK,q1,SUBPECK,q`` (the first and every later peck). ``IPM``
in place of ``MMPM`` gives the feed in inch/min; lengths are in the file's unit.

Meaning, measured from the hole point P (the GOTO while the cycle is active) along the tool axis a
(tip to spindle): ``RTRCTO`` c is the clearance plane P + c a, ``RAPTO`` r the rapid plane
P + r a, ``FEDTO`` d the depth: the drill bottom is P - d a. This is what the geometry of CAMWorks
files shows: the positioning move before ``CYCLE/DRILL,FEDTO,9.675,...,RAPTO,3.,RTRCTO,25.`` is
25 mm above the hole point z 0, and before ``CYCLE/DEEP,...,RAPTO,29.,RTRCTO,49.`` 49 mm above a
hole point at z -24 (z 25 in both: the operation's clearance height). ``RTRCTO`` left out: the
clearance is the rapid plane. ``DWELL`` t in seconds at the bottom (left out or 0: none).

Moves per hole, as RS274's G81/G83 with a return to the clearance plane (G98):

- DRILL: rapid to P + c a (from wherever the tool is: between holes it is at the clearance plane
  above the previous one), rapid to P + r a, feed to P - d a, dwell t, rapid to P + c a.
- DEEP / DEEP2 (pecking with full retracts): the pecks reach depths q1, q1 + q, q1 + 2 q, ...
  below P (q1 = q for DEEP), the last one d. Each peck feeds from the rapid plane (the first) or
  from :data:`PECK_CLEARANCE` above the depth reached before (rapid down to there from the rapid
  plane: RS274's G83 "backed off a bit", LinuxCNC 2.9's 0.010 in), and is followed by a rapid back
  to the rapid plane; the last is followed by the dwell and the rapid to the clearance plane.

NX's cycles (:func:`read_nx_cycle`, the NX CLSF reader's) follow what NX's own post does when it
expands a cycle into motion: Siemens' Post Builder library ``pb_cmd_simulated_cycles.tcl``
(``PB_CMD_sim_cycle_drill_move``, ``..._drill_deep_move``, ``..._drill_break_chip_move``; public
repository Unigraphics/PostBuilder, branch PB1980s, commit bcda342). There r, f (negative: below
P) and c are signed distances along a from P; DRILL: the approach, feed to P + f a, rapid to
P + c a. The approach (``SIM_RAPID_APPROACH``) goes from the tool's position to P + r a in two
rapids, along a and across it: the move across first when the tool goes down, the move up first
when it rises. DEEP: pecks of STEP s as above with the restart r above the depth reached (NX's
``deep_rapto``); BRKCHP: the same without the returns to the rapid plane (after each peck a rapid
back by r, then the next feed).

Moves of zero length are left out (the positioning move when the tool already is above the hole).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

PECK_CLEARANCE = 0.254e-3
"""m above the depth already drilled where a peck's feed starts (LinuxCNC 2.9's G83_RAPID_DELTA)."""

KINDS = ("DRILL", "DEEP", "DEEP2")
_REQUIRED = {"DRILL": ("FEDTO", "RAPTO"), "DEEP": ("FEDTO", "RAPTO", "INCR"),
             "DEEP2": ("FEDTO", "RAPTO", "1STPECK", "SUBPECK")}
_ALLOWED = {"DRILL": {"FEDTO", "RAPTO", "RTRCTO", "DWELL", "MMPM", "IPM"},
            "DEEP": {"FEDTO", "RAPTO", "RTRCTO", "DWELL", "MMPM", "IPM", "INCR"},
            "DEEP2": {"FEDTO", "RAPTO", "RTRCTO", "DWELL", "MMPM", "IPM", "1STPECK", "SUBPECK"}}

NX_KINDS = ("DRILL", "DRILL,DEEP", "DRILL,BRKCHP")
"""NX's cycles read (``CYCLE/DRILL[,DEEP|,BRKCHP],...``)."""
_NX_ALLOWED = {"DRILL": {"RAPTO", "FEDTO", "RTRCTO", "MMPM", "IPM"},
               "DRILL,DEEP": {"RAPTO", "FEDTO", "RTRCTO", "MMPM", "IPM", "STEP"},
               "DRILL,BRKCHP": {"RAPTO", "FEDTO", "RTRCTO", "MMPM", "IPM", "STEP"}}
NX_MIN_STEP = 1e-6
"""m: a STEP below this (or none) makes NX's peck cycles a plain drill, with a warning, as NX's post
does below its machine resolution (0.001 mm)."""

Error = Callable[[str, int, int], Exception]


@dataclass(frozen=True)
class Cycle:
    """An active drilling cycle (SI). ``first_peck``/``peck`` None for DRILL.

    How a post moves through it: ``approach`` ``"clearance"`` (CAMWorks: rapid to the clearance
    point, then down to the rapid plane) or ``"split"`` (NX: along the tool axis and across it in
    two rapids, the one that leaves the part's side first); a later peck's feed starts ``restart`` m
    above the depth reached; ``full_retract`` False: no return to the rapid plane between pecks
    (chip breaking)."""

    kind: str
    depth: float
    feed: float
    rapto: float
    rtrcto: float
    dwell: float
    first_peck: float | None
    peck: float | None
    line: int
    column: int
    restart: float = PECK_CLEARANCE
    full_retract: bool = True
    approach: str = "clearance"


def _pairs(label: str, args: list, allowed: set[str], unit: float, signed: frozenset[str], error: Error
           ) -> dict[str, float]:
    """The keyword/value pairs of a cycle's arguments (``FEED`` m/s for MMPM/IPM, ``DWELL`` s, the
    lengths m); values of the keywords not in ``signed`` must not be negative, feeds and pecks
    positive. Unknown keywords, values without a keyword, repeated keywords raise ``error``."""
    values: dict[str, float] = {}
    i = 0
    while i < len(args):
        tok = args[i]
        if tok.number() is not None:
            raise error(f"CYCLE/{label}: the value {tok.text} has no keyword before it", tok.line, tok.column)
        if tok.text in ("MMPR", "IPR"):
            raise error(f"CYCLE/{label}: feed per revolution ({tok.text}) is not supported (give MMPM or IPM)",
                        tok.line, tok.column)
        if tok.text not in allowed:
            raise error(f"CYCLE/{label}: unsupported parameter {tok.text!r} (read: {', '.join(sorted(allowed))})",
                        tok.line, tok.column)
        key = "FEED" if tok.text in ("MMPM", "IPM") else tok.text
        if key in values:
            raise error(f"CYCLE/{label}: {tok.text} given twice", tok.line, tok.column)
        value = args[i + 1].number() if i + 1 < len(args) else None
        if value is None:
            raise error(f"CYCLE/{label}: {tok.text} must be followed by a number", tok.line, tok.column)
        positive = key in ("FEED", "INCR", "1STPECK", "SUBPECK")
        if (value < 0 and key not in signed) or (positive and not value > 0):
            raise error(f"CYCLE/{label}: {tok.text} {args[i + 1].text} must be "
                        f"{'positive' if positive else 'zero or positive'}", args[i + 1].line, args[i + 1].column)
        if key == "FEED":  # per minute in mm or inch, whatever the file's unit
            values[key] = value * (1e-3 if tok.text == "MMPM" else 25.4e-3) / 60.0
        else:  # DWELL in s, the lengths in the file's unit
            values[key] = value if key == "DWELL" else value * unit
        i += 2
    return values


def read_cycle(kind_token, args: list, unit: float, line: int, column: int, error: Error) -> Cycle:
    """The cycle of ``CYCLE/<kind>,args...``: ``kind_token`` and ``args`` have ``text``, ``line``,
    ``column`` and ``number()`` (the APT reader's tokens); ``unit`` m per file length unit.
    Unknown keywords, values without a keyword, repeated or missing keywords raise ``error`` at
    their place."""
    kind = kind_token.text
    values = _pairs(kind, args, _ALLOWED[kind], unit, frozenset(), error)
    missing = [k for k in _REQUIRED[kind] if k not in values]
    if "FEED" not in values:
        missing.append("MMPM")
    if missing:
        raise error(f"CYCLE/{kind}: missing {', '.join(missing)}", line, column)
    rapto = values["RAPTO"]
    peck = values.get("INCR", values.get("SUBPECK"))
    first = values.get("1STPECK", peck)
    return Cycle(kind, values["FEDTO"], values["FEED"], rapto, values.get("RTRCTO", rapto), values.get("DWELL", 0.0),
                 first, peck, line, column)


def read_nx_cycle(args: list, unit: float, line: int, column: int, error: Error,
                  warn: Callable[[str, int, int], None]) -> Cycle:
    """NX's ``CYCLE/DRILL[,DEEP|,BRKCHP],RAPTO,r,FEDTO,f[,RTRCTO,c][,STEP,s],MMPM,v`` (``args``
    the tokens after ``CYCLE/``, as :func:`read_cycle` takes them). NX gives r, f and c as signed
    distances from the hole point along the tool axis (f below it: negative, as its post's
    ``mom_cycle_feed_to_pos = mom_pos + mom_cycle_feed_to * axis``), s the peck depth. RTRCTO left
    out: the rapid plane. DEEP or BRKCHP without a STEP drill in one feed, with a ``warn`` at the
    statement (NX's post does the same). Every other form raises ``error`` at its place."""
    variant = "DRILL"
    rest = args[1:]
    if rest and rest[0].number() is None and rest[0].text in ("DEEP", "BRKCHP"):
        variant, rest = f"DRILL,{rest[0].text}", rest[1:]
    elif rest and rest[0].number() is None and rest[0].text not in _NX_ALLOWED["DRILL,DEEP"] | {"MMPR", "IPR"}:
        raise error(f"CYCLE/DRILL,{rest[0].text}: unsupported NX cycle (read: {', '.join(NX_KINDS)}, OFF)",
                    rest[0].line, rest[0].column)
    for tok in rest:
        if tok.text == "AUTO":
            raise error(f"CYCLE/{variant}: RTRCTO,AUTO is not supported (NX's automatic retract height is not in "
                        "the CL data: give RTRCTO a distance)", tok.line, tok.column)
    values = _pairs(variant, rest, _NX_ALLOWED[variant], unit, frozenset({"RAPTO", "FEDTO", "RTRCTO"}), error)
    missing = [k for k in ("RAPTO", "FEDTO") if k not in values] + ([] if "FEED" in values else ["MMPM"])
    if missing:
        raise error(f"CYCLE/{variant}: missing {', '.join(missing)}", line, column)
    rapto, bottom = values["RAPTO"], values["FEDTO"]
    rtrcto = values.get("RTRCTO", rapto)
    if bottom > 0:
        raise error(f"CYCLE/{variant}: FEDTO is above the hole point (NX gives the depth as a distance along the "
                    "tool axis: zero or negative)", line, column)
    if not rapto > bottom or not rtrcto > bottom:
        raise error(f"CYCLE/{variant}: RAPTO and RTRCTO must be above FEDTO", line, column)
    step = values.get("STEP", 0.0)
    kind, peck = ("DEEP", step) if variant != "DRILL" else ("DRILL", None)
    if variant != "DRILL" and step < NX_MIN_STEP:
        warn(f"CYCLE/{variant} without a STEP: drilled in one feed, as NX's post does", line, column)
        kind, peck = "DRILL", None
    return Cycle(kind, -bottom, values["FEED"], rapto, rtrcto, 0.0, peck, peck, line, column,
                 restart=rapto, full_retract=variant != "DRILL,BRKCHP", approach="split")


def hole_steps(cycle: Cycle, point: np.ndarray, axis: np.ndarray, current: np.ndarray
               ) -> list[tuple[str, np.ndarray | float]]:
    """The moves of one hole at ``point`` (m) with the tool axis ``axis`` (unit, tip to spindle),
    the tool at ``current`` (m): ``("rapid", p)``, ``("feed", p)``, ``("dwell", s)`` in order
    (module docstring), zero-length moves left out."""
    clear = point + cycle.rtrcto * axis
    rapid_plane = point + cycle.rapto * axis
    steps: list[tuple[str, np.ndarray | float]] = []
    at = current

    def go(kind: str, p: np.ndarray) -> None:
        nonlocal at
        if float(np.linalg.norm(p - at)) > 1e-12:
            steps.append((kind, p))
            at = p

    if cycle.approach == "split":
        # along the tool axis and across it: down into the part's side last, up out of it first
        v = rapid_plane - at
        along = float(v @ axis) * axis
        go("rapid", at + (v - along if float(v @ axis) < 0 else along))
    else:
        go("rapid", clear)
    go("rapid", rapid_plane)
    if cycle.kind == "DRILL":
        go("feed", point - cycle.depth * axis)
    else:
        assert cycle.first_peck is not None and cycle.peck is not None
        reached = None
        depth = min(cycle.first_peck, cycle.depth)
        while True:
            if reached is not None:
                if cycle.full_retract:
                    go("rapid", rapid_plane)
                restart = reached - cycle.restart
                if restart > -cycle.rapto:  # not above the rapid plane
                    go("rapid", point - restart * axis)
            go("feed", point - depth * axis)
            if depth >= cycle.depth:
                break
            reached, depth = depth, min(depth + cycle.peck, cycle.depth)
    if cycle.dwell > 0:
        steps.append(("dwell", cycle.dwell))
    go("rapid", clear)
    return steps
