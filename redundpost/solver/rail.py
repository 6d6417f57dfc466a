"""Rail strategies: who decides where the rail stands (``--rail``), SI inside, mm in the option.

- ``auto``: the weighted CLIK with the null-space objectives (:mod:`redundpost.solver.objectives`)
  places the rail; the default.
- ``fixed=MM``: the rail holds MM (joint value, mm) the whole program; the arm alone follows the
  tool (a 6-axis problem). Where the arm cannot reach, the run stops with an error naming the
  line and the rail position.
- ``offset=MM``: the rail follows the tool along the rail axis at a constant offset,
  ``rail(t) = a(t) + MM``, with ``a(t)`` the TCP's desired position projected on the rail axis, in
  the rail's own coordinate (the rail value that puts the carriage level with the tool).
- ``plan``: the rail planned before the arm for the whole program (:mod:`redundpost.solver.railplan`:
  the corridor of rail positions the arm reaches from, the least-travel rail through it, shaped
  to the rail's speed and acceleration), then held on that plan.
- ``deadband=MM``: the rail stands still while the arm stays within a band of +-MM around the
  preferred posture, and is dragged along at the band's edge otherwise:
  the band is ``[c_i - MM, c_i + MM]``, ``c_i = a_i + c_0``, where ``c_0`` is the offset the
  preferred posture gives at the start (the ``auto`` start solve). So long stretches have the rail
  standing still. Where an edge takes over, the rail ramps up to the edge's speed with at most
  ``nullspace_share`` times its ``max_acceleration`` (no feed slows it, so it keeps within its
  share by itself, as the null-space motion does) and at most its ``max_speed``, brakes onto the
  edge rather than overshooting it, and comes to rest again inside the band the same way (and
  before the stroke's ends). Meanwhile the arm reaches a little beyond the band (the ramp's lag,
  ``v^2 / (2 a)``: 2.2 mm at 4000 mm/min on the KR 500's rail).

For every strategy but ``auto`` the rail's position is prescribed per sample: the step moves it
to its target (``z[rail] = target - q[rail]``) and gives it weight 0 in the pseudoinverse, so the
arm takes the remaining 6-axis problem (no null space left: the objectives are off). Targets
outside the rail's stroke are clipped to it (the arm then has to reach further, or cannot).

The report's ``rail`` table (:mod:`redundpost.quality.report`) gives ``travel_mm``,
``reversals`` and ``moving_fraction`` for every strategy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from redundpost import native
from redundpost.errors import UsageError

KINDS = ("auto", "plan", "fixed", "offset", "deadband")
UNNUMBERED = ("auto", "plan")


@dataclass(frozen=True)
class RailStrategy:
    """``kind`` one of KINDS; ``mm`` its number (None for auto and plan), mm. ``fallback``: the
    default ``plan`` (no ``--rail`` given), which convert replaces by ``auto`` where the plan cannot
    be made or its run fails the verdict (:func:`redundpost.jobs.convert.convert`); an explicit
    ``--rail plan`` stands or fails as it is."""

    kind: str = "auto"
    mm: float | None = None
    fallback: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise UsageError(f"--rail: unknown strategy {self.kind!r} (auto, plan, fixed=MM, offset=MM, deadband=MM)")
        if (self.kind in UNNUMBERED) != (self.mm is None):
            raise UsageError(f"--rail {self.kind}: " + ("takes no number" if self.kind in UNNUMBERED
                                                        else f"needs a number: {self.kind}=MM"))
        if self.mm is not None and not math.isfinite(self.mm):
            raise UsageError(f"--rail {self.kind}: MM must be a finite number, got {self.mm!r}")
        if self.fallback and self.kind != "plan":
            raise UsageError(f"--rail {self.kind}: only the default plan falls back to auto")
        if self.kind == "deadband" and not self.mm > 0:
            raise UsageError(f"--rail deadband=MM: the band's half-width must be > 0 mm, got {self.mm:g}")

    @classmethod
    def default(cls) -> "RailStrategy":
        """Convert's strategy when no ``--rail`` is given: ``plan``, falling back to ``auto``."""
        return cls("plan", fallback=True)

    @classmethod
    def parse(cls, text: str | None) -> "RailStrategy":
        """``auto``, ``plan``, ``fixed=MM``, ``offset=MM``, ``deadband=MM`` (None: auto)."""
        if text is None or text.strip() == "auto":
            return cls()
        if text.strip() == "plan":
            return cls("plan")
        kind, sep, value = text.strip().partition("=")
        if not sep:
            raise UsageError(f"--rail: expected auto, plan, fixed=MM, offset=MM or deadband=MM, got {text!r}")
        try:
            mm = float(value)
        except ValueError:
            raise UsageError(f"--rail {kind}: MM must be a number in mm, got {value!r}") from None
        return cls(kind.strip(), mm)

    @property
    def held(self) -> bool:
        """True when the rail's position is prescribed (every strategy but auto)."""
        return self.kind != "auto"

    def describe(self) -> str:
        return self.kind if self.mm is None else f"{self.kind}={self.mm:g}"


class RailPlanner:
    """Per-sample rail targets (m) of a prescribed strategy, carried from chunk to chunk."""

    def __init__(self, strategy: RailStrategy, machine, plan=None, share: float = 0.5) -> None:  # Machine, RailPlan
        if strategy.kind == "plan" and plan is None:
            raise UsageError("--rail plan: the solver was given no plan (redundpost.pipeline.with_rail_plan makes it)")
        self.s, self.m, self.plan = strategy, machine, plan
        axis = next((a for a in machine.axes if a.kind == "prismatic"), None)
        if axis is None:
            raise UsageError(f"--rail {strategy.describe()}: machine {machine.name} has no prismatic (rail) axis")
        self.axis = axis
        self.j = axis.q_index
        self.origin, self.direction = rail_line(machine, axis.q_index)
        pTw = machine.world_T_program
        self.R_wp, self.t_wp = pTw.rotation, pTw.translation
        self.mm = None if strategy.mm is None else strategy.mm / 1000.0
        self.c0: float | None = None  # deadband: rail minus a(t) at the start
        self.last: float | None = None
        self.acc = share * axis.max_acc  # deadband: the ramp's acceleration (m/s^2)
        # deadband: rail position (m), speed (m/s), previous centre (m), previous time (s; NaN: none),
        # previous step (s; 0: none)
        self.state = np.array([np.nan, 0.0, np.nan, np.nan, 0.0])

    def along(self, p: np.ndarray) -> np.ndarray:
        """a(t): program-frame positions (n, 3) m -> the rail value level with each (m)."""
        world = p @ self.R_wp.T + self.t_wp
        return (world - self.origin) @ self.direction

    def start_target(self, p0: np.ndarray) -> float | None:
        """The rail value to hold in the start solve (None: let the auto start place it)."""
        if self.s.kind == "fixed":
            return self._clip(np.array([self.mm]))[0]
        if self.s.kind == "offset":
            return self._clip(self.along(np.asarray(p0)[None]) + self.mm)[0]
        if self.s.kind == "plan":
            return float(self._clip(self.plan.r[:1])[0])
        return None

    def started(self, p0: np.ndarray, rail0: float) -> None:
        """The rail stands at rail0 (m) with the tool at p0: the deadband's centre offset, the ramp at rest."""
        self.last = rail0
        self.c0 = rail0 - float(self.along(np.asarray(p0)[None])[0])
        self.state[:] = (rail0, 0.0, np.nan, np.nan, 0.0)

    def targets(self, p: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Targets (n,) m of the chunk's samples (positions p (n, 3) m at times t (n,) s), in order."""
        if self.s.kind == "plan":
            out = self._clip(self.plan.at(t))
        elif self.s.kind == "fixed":
            out = np.full(len(p), self._clip(np.array([self.mm]))[0])
        elif self.s.kind == "offset":
            out = self._clip(self.along(p) + self.mm)
        else:
            centre = self.along(p) + self.c0
            out = np.empty(len(p))
            _deadband(self.state, centre, np.asarray(t, dtype=np.float64), self.mm, self.axis.lower,
                      self.axis.upper, self.acc, self.axis.max_speed, out)
        if len(out):
            self.last = float(out[-1])
        return out

    def _clip(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x, self.axis.lower, self.axis.upper)


_deadband_c = native.function("rp_rail_deadband", None, native.F64, native.F64, native.F64, native.INT,
                              native.DOUBLE, native.DOUBLE, native.DOUBLE, native.DOUBLE, native.DOUBLE, native.F64)


def _deadband(state: np.ndarray, centre: np.ndarray, t: np.ndarray, half: float, lo: float, hi: float,
              acc: float, vmax: float, out: np.ndarray) -> None:
    """The ramped deadband's targets out (n,) m for the centres (n,) m at times t (n,) s: the rail
    stays inside [centre - half, centre + half] where its acceleration acc (m/s^2) and speed vmax
    (m/s) allow, within the stroke [lo, hi]; ``state`` (5,) carries position, speed, previous
    centre, time and step from chunk to chunk (C, ``redundpost/native/rail.c``; one call per chunk)."""
    centre = np.ascontiguousarray(centre, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    if out.shape != centre.shape or centre.ndim != 1 or t.shape != centre.shape or state.shape != (5,):
        raise ValueError("_deadband: state (5), centre, t, out (n)")
    if not (acc > 0 and vmax > 0):
        raise ValueError("_deadband: acc and vmax must be > 0")
    _deadband_c(state, centre, t, len(centre), half, lo, hi, acc, vmax, out)


def rail_line(machine, j: int) -> tuple[np.ndarray, np.ndarray]:
    """World origin (rail value 0) and unit direction of the carriage of prismatic joint q index j,
    from the placement of the joint's frame at two rail values (home posture elsewhere)."""
    model, data = machine.model, machine.model.createData()
    jid = next(i for i in range(1, model.njoints) if model.joints[i].idx_q == j)
    q = machine.q_home.copy()
    pts = []
    for value in (0.0, 1.0):
        q[j] = value
        pin.forwardKinematics(model, data, q)
        pts.append(data.oMi[jid].translation.copy())
    d = pts[1] - pts[0]
    return pts[0], d / np.linalg.norm(d)
