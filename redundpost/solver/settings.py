"""Solver settings: the one place where CLIK options are defaulted and checked.

Every setting has its default in the machine TOML (:mod:`redundpost.machine.model`);
:meth:`ClikSettings.from_machine` takes those and applies the caller's overrides. Construction
checks everything, so a ``ClikSettings`` that exists is valid:

- the IPO clock in ``IPO_RANGE_S`` (s);
- the discrete stability bound of the error dynamics e_i = (I - t_IPO K) e_{i-1} + d_i:
  ``0 < K_j t_IPO < 2`` for every gain (:func:`within_stability_bound`, used by the report and the
  tuner too; K_j t_IPO = 1 is dead-beat);
- the orientation error form, the exact-mode tolerance (> 0, m), the feedback delay (cycles >= 0);
- and, for the tuner, a cap on K_j t_IPO inside the region (:func:`check_kt_max`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from redundpost.errors import UsageError
from redundpost.machine.model import IPO_RANGE_S, Machine
from redundpost.machine.tables import GAIN_NAMES, ORIENTATION_ERRORS
from redundpost.solver.rail import RailStrategy

PRESETS: dict[str, tuple[float, ...]] = {
    "empiric": (1.0, 1.0, 1.0, 10.0, 2.0, 2.0),  # paper, Table 1, empirical setting
    "paper": (1.92, 1.84, 1.87, 11.09, 5.98, 2.27),  # paper, Table 1, simulation-based optimisation
}
"""The paper's Table 1 gain sets (1/s)."""


KT_BOUND = 2.0
"""Upper end of the discrete stability region of K_j t_IPO (dimensionless)."""


def parse_gains(text: str) -> np.ndarray:
    """``empiric``, ``paper`` or ``KX,KY,KZ,KPHI,KTHETA,KPSI`` (1/s) -> (6,) array."""
    if text in PRESETS:
        return np.array(PRESETS[text])
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 6:
        raise UsageError(f"--gains: expected a preset ({', '.join(PRESETS)}) or six numbers "
                         f"{','.join(GAIN_NAMES)} in 1/s, got {text!r}")
    return np.array(values)


def within_stability_bound(gains: np.ndarray, ipo_s: float) -> bool:
    """True when every K_j t_IPO lies in (0, 2): the discrete loop's error decays."""
    kt = np.asarray(gains, dtype=float) * ipo_s
    return bool(np.all(np.isfinite(kt)) and np.all((kt > 0.0) & (kt < KT_BOUND)))


def check_kt_max(kt_max: float) -> float:
    """A cap on K_j t_IPO (``tune --kt-max``) must lie inside the stability region (0, 2); returns it.

    The cap leaves a margin below the bound: see :mod:`redundpost.solver.stability` for what a
    given K t_IPO survives (feedback delay, clock error) and docs/tuning.md for the default."""
    if not (math.isfinite(kt_max) and 0.0 < kt_max < KT_BOUND):
        raise UsageError(f"--kt-max must lie in the discrete stability region 0 < K*t_IPO < {KT_BOUND:g}, "
                         f"got {kt_max:g}")
    return float(kt_max)


def check_gains(gains: np.ndarray, ipo_s: float) -> None:
    """UsageError naming the first gain outside the discrete stability bound 0 < K_j t_IPO < 2."""
    for name, k in zip(GAIN_NAMES, gains):
        if not within_stability_bound(np.array([k]), ipo_s):
            raise UsageError(f"gain {name}={k:g} 1/s is outside the discrete stability bound "
                             f"0 < K*t_IPO < 2 (t_IPO={ipo_s:g} s: need 0 < K < {KT_BOUND / ipo_s:g} 1/s)")


def check_ipo(ipo_s: float) -> None:
    if not (math.isfinite(ipo_s) and IPO_RANGE_S[0] <= ipo_s <= IPO_RANGE_S[1]):
        raise UsageError(f"--ipo must be between {IPO_RANGE_S[0]:g} and {IPO_RANGE_S[1]:g} s "
                         f"(controllers run 0.5 to 12 ms), got {ipo_s:g}")


@dataclass(frozen=True)
class ClikSettings:
    """Solver settings (SI); built by :meth:`from_machine`, checked on construction."""

    gains: np.ndarray  # (6,) 1/s
    orientation_error: str  # rotvec | rpy
    nullspace_gain: float  # 1/s, posture objective (redundpost.solver.objectives.posture)
    max_error_m: float  # divergence guard (m, and rad for orientation)
    manipulability_threshold: float
    damping_max: float
    ipo_s: float  # s
    tol_m: float | None = None  # exact mode: corrector until below this (m; rad for orientation)
    max_corrector_iters: int = 50
    allow_limits: bool = False
    # Perturbation for robustness studies (``tune``'s robustness term), never set by ``convert``:
    # the step feeds back the error measured this many IPO cycles earlier, e_{i-1-d} instead of
    # e_{i-1} (errors before the start are the start pose's). With J J# = I the loop is then
    # e_i = e_{i-1} - t_IPO K e_{i-1-d}: stable only for K t_IPO < 2 sin(pi / (2 (2d + 1)))
    # (:mod:`redundpost.solver.stability`), e.g. < 1 for one cycle.
    feedback_delay: int = 0  # IPO cycles
    joint_limit_gain: float = 0.0  # 1/s (objectives.joint_limits)
    joint_limit_zone: float = 0.1  # fraction of each axis' range
    singularity_gain: float = 0.0  # rad^2/s (objectives.singularity)
    singularity_zone: float = 0.1  # manipulability below which it acts
    clearance_gain: float = 0.0  # 1/s (objectives.clearance); 0 without a cell
    clearance_zone: float = 0.1  # m beyond the cell's min_clearance where the push starts
    nullspace_share: float = 0.5  # in (0, 1]: share of each axis' max_speed and max_acceleration the
    # null-space motion may use (redundpost.solver.clik); the feed limiter fits the feed into the rest
    nullspace_speed: float | None = None  # m/s: the null-space terms per unit of path length, acting
    # at this path speed as their per-second weights say (redundpost.solver.clik); None: per second
    rail: RailStrategy = RailStrategy()  # who places the rail (redundpost.solver.rail)
    rail_plan: Any = None  # --rail plan: the program's RailPlan (redundpost.solver.railplan), made per run
    stop_on_speed: bool = True  # False: speed violations are reported, never stop the run (the
    # feed limiter's measuring runs, redundpost.feedlimit)
    spin_start: float | None = None  # rad, axis form only (--spin-start): the start posture's spin about
    # the tool axis relative to the program's start orientation; None: where the start solve puts it

    def __post_init__(self) -> None:
        object.__setattr__(self, "gains", np.asarray(self.gains, dtype=float).reshape(-1))
        if self.gains.shape != (6,):
            raise UsageError(f"gains: expected six values {','.join(GAIN_NAMES)} in 1/s, got {len(self.gains)}")
        check_ipo(self.ipo_s)
        check_gains(self.gains, self.ipo_s)
        if self.orientation_error not in ORIENTATION_ERRORS:
            raise UsageError(f"orientation error form must be one of {', '.join(ORIENTATION_ERRORS)}, "
                             f"got {self.orientation_error!r}")
        if not (isinstance(self.feedback_delay, int) and not isinstance(self.feedback_delay, bool)
                and self.feedback_delay >= 0):
            raise UsageError(f"feedback delay must be a whole number of IPO cycles >= 0, got {self.feedback_delay!r}")
        if self.tol_m is not None and not (math.isfinite(self.tol_m) and self.tol_m > 0):
            raise UsageError(f"--exact-tol must be a positive length in mm, got {self.tol_m * 1e3:g}")
        for key in ("nullspace_gain", "joint_limit_gain", "singularity_gain", "clearance_gain"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise UsageError(f"{key} must be a finite number >= 0, got {value:g}")
        if self.spin_start is not None and not math.isfinite(self.spin_start):
            raise UsageError(f"--spin-start must be a finite angle in deg, got {math.degrees(self.spin_start):g}")
        if not (math.isfinite(self.nullspace_share) and 0 < self.nullspace_share <= 1):
            raise UsageError(f"nullspace_share must be in (0, 1] (a share of each axis' speed and acceleration), "
                             f"got {self.nullspace_share:g}")
        if self.nullspace_speed is not None and not (math.isfinite(self.nullspace_speed) and self.nullspace_speed > 0):
            raise UsageError(f"nullspace_speed must be a positive path speed (mm/s in the machine file), "
                             f"got {self.nullspace_speed * 1000:g} mm/s")
        if not (0 < self.joint_limit_zone <= 0.5 and self.singularity_zone > 0):
            raise UsageError(f"joint_limit_zone must be in (0, 0.5] and singularity_zone > 0, got "
                             f"{self.joint_limit_zone:g} and {self.singularity_zone:g}")

    @classmethod
    def from_machine(cls, m: Machine, *, gains: str | np.ndarray | None = None,
                     exact_tol_mm: float | None = None, **overrides: Any) -> "ClikSettings":
        """The machine's defaults; keyword arguments that are not None override them.

        ``gains``: a preset name, ``"KX,...,KPSI"`` (1/s) or an array; ``exact_tol_mm``: exact
        mode's corrector tolerance in mm; ``rail``: a :class:`RailStrategy` or its ``--rail`` text.
        Other keywords are field names (``ipo_s``,
        ``orientation_error``, ``allow_limits``, ...).
        """
        t = m.defaults.solver  # the machine file's [clik] table
        base: dict[str, Any] = dict(gains=t.gain_array, orientation_error=t.orientation_error,
                                    nullspace_gain=t.nullspace_gain, max_error_m=t.max_error_m,
                                    manipulability_threshold=t.manipulability_threshold,
                                    damping_max=t.damping_max, ipo_s=m.ipo_s,
                                    joint_limit_gain=t.joint_limit_gain, joint_limit_zone=t.joint_limit_zone,
                                    singularity_gain=t.singularity_gain, singularity_zone=t.singularity_zone,
                                    nullspace_share=t.nullspace_share, nullspace_speed=t.nullspace_speed,
                                    # the clearance push needs obstacles: only with a cell
                                    clearance_gain=t.clearance_gain if m.cell.given else 0.0,
                                    clearance_zone=t.clearance_zone)
        if gains is not None:
            base["gains"] = parse_gains(gains) if isinstance(gains, str) else np.asarray(gains, dtype=float)
        if exact_tol_mm is not None:
            if not (math.isfinite(exact_tol_mm) and exact_tol_mm > 0):
                raise UsageError(f"--exact-tol must be a positive length in mm, got {exact_tol_mm:g}")
            base["tol_m"] = exact_tol_mm * 1e-3
        if isinstance(overrides.get("rail"), str):
            overrides["rail"] = RailStrategy.parse(overrides["rail"])
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)

    def check_spin_start(self) -> None:
        """``--spin-start`` needs the spin free (the axis form); called once the form is known (a
        tool-vector program switches to it after the settings are built)."""
        if self.spin_start is not None and self.orientation_error != "axis":
            raise UsageError("--spin-start needs the spin free: --free-spin, or a tool-vector program "
                             "(APT, A3= B3= C3=, --ijk-tool-vector)")

    def objectives(self) -> tuple:
        """The null-space terms with these weights (:mod:`redundpost.solver.objectives`)."""
        from redundpost.solver.objectives import Clearance, JointLimits, Posture, Singularity

        return (Posture(self.nullspace_gain), JointLimits(self.joint_limit_gain, self.joint_limit_zone),
                Singularity(self.singularity_gain, self.singularity_zone),
                Clearance(self.clearance_gain, self.clearance_zone))

    @property
    def mode(self) -> str:
        return "clik" if self.tol_m is None else f"exact (tol {self.tol_m * 1e3:g} mm)"
