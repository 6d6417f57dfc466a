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
from redundpost.errors import SolverError, UsageError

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
        self.share = share
        # deadband: rail position (m), speed (m/s), previous centre (m), previous time (s; NaN: none),
        # previous step (s; 0: none)
        self.state = np.array([np.nan, 0.0, np.nan, np.nan, 0.0])
        # fixed/offset after a joint move: the ramp (None: none; see _from_joint_moves)
        self.ramp: tuple[float, float, float] | None = None
        # the last ramp: its first sample's time (s), the time it reached its target (s; inf: not
        # yet), the rail value it started from (m)
        self.ramped = (np.inf, np.inf, 0.0)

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

    def targets(self, p: np.ndarray, t: np.ndarray, q: np.ndarray | None = None, lines: np.ndarray | None = None,
                file: str = "<input>") -> np.ndarray:
        """Targets (n,) m of the chunk's samples (positions p (n, 3) m at times t (n,) s), in order.
        ``q`` (n, nq): the chunk's joint-move rows (rows of NaN: the CLIK samples), None: none;
        ``lines``, ``file``: the samples' source lines and the program, for an error.

        A joint move (KUKA.CNC ``#MCS``) puts the rail where its program says, not where ``fixed``
        or ``offset`` holds it: with ``fixed``, from the end of a joint run (at rest) the target
        ramps from there to the strategy's value within ``share`` of the rail's acceleration and
        speed (:meth:`_from_joint_moves`), then is the strategy's value; ``offset`` moves with the
        tool from the first sample on (its own acceleration up to the rail's limit, which the feed
        plan keeps), so a gap closing on top of it would exceed the limit, and a rail a joint
        run leaves elsewhere is refused (SolverError at that line, with the offset to use)."""
        if self.s.kind == "plan":
            out = self._clip(self.plan.at(t))
        elif self.s.kind == "fixed":
            out = self._from_joint_moves(np.full(len(p), self._clip(np.array([self.mm]))[0]), t, q, lines, file)
        elif self.s.kind == "offset":
            out = self._from_joint_moves(self._clip(self.along(p) + self.mm), t, q, lines, file)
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

    def _from_joint_moves(self, exact: np.ndarray, t: np.ndarray, q: np.ndarray | None,
                          lines: np.ndarray | None = None, file: str = "<input>") -> np.ndarray:
        """``exact`` (the held targets, m) where no joint move came before; after one, for
        ``fixed``, ``exact`` plus a gap that closes from what the joint run left (the rail where
        the run ended, at rest, less the first target after it) to 0 by the minimum-time
        rest-to-rest profile within ``share`` of the rail's acceleration and speed
        (:func:`_closing`), then ``exact`` alone; for ``offset`` ``exact`` where the gap is within
        ``_CAUGHT_M``, else the refusal (:meth:`targets`).
        The ramp carries over from chunk to chunk (``self.ramp``: the joint run's last time (s), its
        rail value (m), the gap (m; NaN until the first target after the run is known))."""
        joint = None if q is None else np.isfinite(q[:, 0])
        if self.ramp is None and (joint is None or not joint.any()):
            return exact
        out = exact.copy()
        if joint is None:
            joint = np.zeros(len(exact), dtype=bool)
        cuts = np.flatnonzero(np.diff(joint.astype(np.int8))) + 1
        for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(joint)]])):
            if joint[a]:  # the rail where the run ends, at rest; the ramp starts at its last sample
                self.ramp = (float(t[b - 1]), float(q[b - 1, self.j]), np.nan)
                continue
            if self.ramp is None:
                continue
            t0, rail0, gap = self.ramp
            if np.isnan(gap):
                gap = rail0 - float(exact[a])
                self.ramp = (t0, rail0, gap)
                self.ramped = (float(t[a]), np.inf, rail0)
            if self.s.kind == "offset":
                if abs(gap) > _CAUGHT_M:
                    line = int(lines[a]) if lines is not None else 0
                    raise SolverError(
                        f"--rail {self.s.describe()} puts the rail at {exact[a] * 1000:.3f} mm here (the tool's "
                        f"rail value {'+' if self.mm >= 0 else '-'} {abs(self.mm) * 1000:g} mm), but the joint moves "
                        f"before it (#MCS) leave the rail at {rail0 * 1000:.3f} mm, {abs(gap) * 1000:.3f} mm away; "
                        "the offset moves the rail with the tool, so that gap cannot close within the rail's "
                        f"acceleration: use --rail offset={(rail0 - exact[a] + self.mm) * 1000:.3f} (the offset "
                        "the joint moves leave), --rail fixed= (which ramps from there) or --rail auto",
                        line=line, t=float(t[a]), file=file)
                self.ramp = None
                continue
            d, done_s = _closing(gap, np.asarray(t[a:b], dtype=np.float64) - t0, self.acc,
                                 self.share * self.axis.max_speed)
            out[a:b] = np.clip(exact[a:b] + d, self.axis.lower, self.axis.upper)
            if t[b - 1] - t0 >= done_s:
                self.ramp = None
                self.ramped = (self.ramped[0], t0 + done_s, self.ramped[2])
        return out

    def ramp_text(self, t: float) -> str:
        """At time t (s) during a ramp after a joint move, what the rail is doing (for a message:
        the pose may be out of reach on the way, not at the strategy's value); else ''."""
        t0, t1, start = self.ramped
        if not t0 <= t < t1:
            return ""
        return (f", ramping from {start * 1000:.1f} mm, where the joint moves before left it, at "
                f"{self.acc * 1000:g} mm/s^2 and {self.share * self.axis.max_speed * 1000:g} mm/s: program "
                "the rail's value on the joint move (X1=), or use --rail auto")


_CAUGHT_M = 1e-6  # m: a rail this close to the offset's target after a joint move is at it


def _closing(gap: float, tau: np.ndarray, acc: float, vmax: float) -> tuple[np.ndarray, float]:
    """What is left (m) at times tau (s, from rest at tau = 0) of a gap (m) closed in minimum time
    at acceleration acc (m/s^2) and speed vmax (m/s), at rest at both ends (the trapezoid, or the
    triangle where vmax is not reached), and the time (s) it is closed."""
    D = abs(gap)
    if D == 0.0:
        return np.zeros(len(tau)), 0.0
    t1 = min(vmax / acc, math.sqrt(D / acc))  # the ramp up (and down)
    v1 = acc * t1
    cruise = (D - acc * t1 * t1) / v1
    T = 2 * t1 + cruise
    x = np.clip(tau, 0.0, T)
    up = 0.5 * acc * np.minimum(x, t1) ** 2
    flat = v1 * np.clip(x - t1, 0.0, cruise)
    y = np.clip(x - t1 - cruise, 0.0, t1)
    down = v1 * y - 0.5 * acc * y * y
    return math.copysign(1.0, gap) * np.maximum(D - (up + flat + down), 0.0), T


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
