"""The pass/fail statement of a conversion, and its settings (the path tolerances).

A conversion passes when the written program stays within the path tolerance (position in mm,
orientation in deg: ``report.emitted``) and ends at the programmed end pose, exact mode converged everywhere, the Lyapunov check holds,
no limit violation was reported (``--allow-limits``), and no axis is above a speed or acceleration
limit that a slower feed does not relieve (``feed_limited.not_feed_driven``: the controller would
have to exceed the limit or refuse the program, whatever feed the plan chose), and no sample comes
closer than the cell's ``min_clearance_mm`` to an obstacle or to the machine itself (``report.clearance``,
:mod:`redundpost.quality.clearance`). The tolerances default to the machine
TOML's ``[verdict]`` table; ``verify`` uses the same settings object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from redundpost.errors import UsageError
from redundpost.machine.model import Machine


MAX_PATH_TOL_MM = 100.0
"""The largest position tolerance taken (mm): beyond it a program that misses the part is within it."""
MAX_PATH_TOL_DEG = 45.0
"""The largest orientation tolerance taken (deg)."""


@dataclass(frozen=True)
class Verdict:
    """Path tolerances of the verdict: position (mm, in (0, :data:`MAX_PATH_TOL_MM`]) and
    orientation (deg, in (0, :data:`MAX_PATH_TOL_DEG`])."""

    path_tol_mm: float
    path_tol_deg: float

    def __post_init__(self) -> None:
        for name, value, most, unit in (("--path-tol", self.path_tol_mm, MAX_PATH_TOL_MM, "mm"),
                                        ("--path-tol-deg", self.path_tol_deg, MAX_PATH_TOL_DEG, "deg")):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise UsageError(f"{name} must be a positive number, got {value!r}")
            if value > most:
                raise UsageError(f"{name} {value:g} {unit} is no path check (at most {most:g} {unit}): "
                                 "a program that misses the part would pass it")

    @classmethod
    def from_machine(cls, m: Machine, path_tol_mm: float | None = None,
                     path_tol_deg: float | None = None) -> "Verdict":
        t = m.defaults.verdict  # the machine file's [verdict] table
        return cls(t.path_tol_mm if path_tol_mm is None else path_tol_mm,
                   t.path_tol_deg if path_tol_deg is None else path_tol_deg)

    def judge(self, report: dict[str, Any], end: tuple[float, float, int] | None = None) -> tuple[bool, list[str]]:
        """(ok, problems) of a conversion report; ``end``: how far the written program ends from
        the programmed end pose (mm, deg, the line of the last motion block): a program that stops
        short of the programmed path fails whatever its deviation from the samples it has."""
        problems = []
        if end is not None and (not end[0] <= self.path_tol_mm or not end[1] <= self.path_tol_deg):
            problems.append(f"the written program ends {end[0]:.4g} mm / {end[1]:.4g} deg from the programmed end "
                            f"pose (line {end[2]}): motion is missing")
        em = report["emitted"]
        if em["position_dev_mm_max"] > self.path_tol_mm:
            hint = ""
            clik_mm = report["error"]["position_mm"]["max"]
            if report["mode"] == "clik" and clik_mm > 0.5 * max(self.path_tol_mm, em["position_dev_mm_max"]):
                hint = " (the CLIK lag: exact mode --exact-tol 0.0001 or higher --gains remove it)"
            problems.append(f"emitted position deviation {em['position_dev_mm_max']:.4g} mm > "
                            f"{self.path_tol_mm:g} mm" + hint)
        if em["orientation_dev_deg_max"] > self.path_tol_deg:
            problems.append(f"emitted orientation deviation {em['orientation_dev_deg_max']:.4g} deg "
                            f"> {self.path_tol_deg:g} deg")
        if report["corrector"]["not_converged"]:
            problems.append(f"exact mode: {report['corrector']['not_converged']} sample(s) above the tolerance "
                            f"after {report['corrector']['iterations_max']} corrector iterations")
        if not report["lyapunov"]["stable"]:
            problems.append("Lyapunov check failed")
        if report["limits"]["violations"]:
            problems.append(f"{len(report['limits']['violations'])} limit violation(s) reported")
        stuck = (report.get("feed_limited") or {}).get("not_feed_driven") or []
        if stuck:
            worst = max(stuck, key=lambda r: r["utilisation"])
            problems.append(f"{len(stuck)} line(s) above an axis limit that no slower feed relieves (worst: line "
                            f"{worst['line']}, {worst['axis']} {worst['limit']} at {100 * worst['utilisation']:.0f} % "
                            f"of its limit)")
        clear = report.get("clearance")
        if clear and clear["lines_below"]:
            problems.append(clearance_problem(clear))
        return not problems, problems

    def as_dict(self, ok: bool, problems: list[str]) -> dict[str, Any]:
        return {"ok": ok, "problems": problems, "path_tol_mm": self.path_tol_mm, "path_tol_deg": self.path_tol_deg}


def clearance_problem(clear: dict[str, Any]) -> str:
    """The verdict's words for a report's ``clearance`` below the minimum: line, time, pair."""
    d, line, t = clear["min_mm"], clear["line"], clear["time_s"]
    what = "contact" if d <= 0 else f"clearance {d:.3f} mm < {clear['min_clearance_mm']:g} mm"
    below = clear["lines_below"]
    more = f" ({len(below)} lines below, the first line {below[0]})" if len(below) > 1 else ""
    return f"{what} at line {line}, t={t:.3f} s: {clear['pair'][0]} - {clear['pair'][1]}{more}"
