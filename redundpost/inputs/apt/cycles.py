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

Error = Callable[[str, int, int], Exception]


@dataclass(frozen=True)
class Cycle:
    """An active drilling cycle (SI). ``first_peck``/``peck`` None for DRILL."""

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


def read_cycle(kind_token, args: list, unit: float, line: int, column: int, error: Error) -> Cycle:
    """The cycle of ``CYCLE/<kind>,args...``: ``kind_token`` and ``args`` have ``text``, ``line``,
    ``column`` and ``number()`` (the APT reader's tokens); ``unit`` m per file length unit.
    Unknown keywords, values without a keyword, repeated or missing keywords raise ``error`` at
    their place."""
    kind = kind_token.text
    allowed = _ALLOWED[kind]
    values: dict[str, float] = {}
    i = 0
    while i < len(args):
        tok = args[i]
        if tok.number() is not None:
            raise error(f"CYCLE/{kind}: the value {tok.text} has no keyword before it", tok.line, tok.column)
        if tok.text in ("MMPR", "IPR"):
            raise error(f"CYCLE/{kind}: feed per revolution ({tok.text}) is not supported (give MMPM or IPM)",
                        tok.line, tok.column)
        if tok.text not in allowed:
            raise error(f"CYCLE/{kind}: unsupported parameter {tok.text!r} (read: {', '.join(sorted(allowed))})",
                        tok.line, tok.column)
        key = "FEED" if tok.text in ("MMPM", "IPM") else tok.text
        if key in values:
            raise error(f"CYCLE/{kind}: {tok.text} given twice", tok.line, tok.column)
        value = args[i + 1].number() if i + 1 < len(args) else None
        if value is None:
            raise error(f"CYCLE/{kind}: {tok.text} must be followed by a number", tok.line, tok.column)
        if value < 0 or (key in ("FEED", "INCR", "1STPECK", "SUBPECK") and not value > 0):
            raise error(f"CYCLE/{kind}: {tok.text} {args[i + 1].text} must be "
                        f"{'positive' if key in ('FEED', 'INCR', '1STPECK', 'SUBPECK') else 'zero or positive'}",
                        args[i + 1].line, args[i + 1].column)
        if key == "FEED":  # per minute in mm or inch, whatever the file's unit
            values[key] = value * (1e-3 if tok.text == "MMPM" else 25.4e-3) / 60.0
        else:  # DWELL in s, the lengths in the file's unit
            values[key] = value if key == "DWELL" else value * unit
        i += 2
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
                go("rapid", rapid_plane)
                restart = reached - PECK_CLEARANCE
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
