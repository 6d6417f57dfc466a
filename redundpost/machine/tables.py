"""The machine TOML's per-stage tables, each a frozen object with its defaults and checks.

:func:`redundpost.machine.model.load_machine` reads ``[machine]``, ``[ipo]``, ``[[axes]]`` and
``[cell]`` into the kinematic :class:`~redundpost.machine.model.Machine` and every other table into
one :class:`MachineDefaults`: ``solver`` (``[clik]``), ``path`` (``[path]``), ``verdict``,
``limits``, ``status`` and ``output``. Each stage builds its settings from its own table plus the
run's overrides (``ClikSettings.from_machine`` reads ``solver``, ``TimeLaw.from_machine`` ``path``,
``Verdict.from_machine`` ``verdict``, ``Density.for_dialect`` ``output``, the status table
``status``, the slow-feed warnings ``limits``). The tables sit here, below every stage, because the
loader makes them and the stages above all read them.

Each field's default is the default of its TOML key (in SI, as the stages use it); a key that is
absent takes the field's default unchanged, so a file that gives none of them and the built-in
defaults are the same numbers bit for bit. The keys and their units are documented in the
docstring of :mod:`redundpost.machine.model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from redundpost.errors import MachineError

GAIN_NAMES = ("K_x", "K_y", "K_z", "K_phi", "K_theta", "K_psi")
ORIENTATION_ERRORS = ("rotvec", "rpy", "axis")
TIME_LAWS = ("trapezoid", "optimal")
"""The conversion's time laws: ``trapezoid`` the feed plan's trapezoid (or S-curve) blocks with feed
caps (redundpost/feedlimit.py), ``optimal`` a time-optimal law on the joint path solved once
(redundpost/timeoptimal.py)."""


class Table:
    """Typed access to one TOML table, with errors naming the file and the key."""

    def __init__(self, data: Any, where: str, file: Path, known: tuple[str, ...]) -> None:
        if not isinstance(data, dict):
            raise MachineError(f"[{where}] must be a table", str(file))
        self.data, self.where, self.file = data, where, file
        unknown = [k for k in data if k not in known]
        if unknown:
            raise MachineError(f"[{where}] unknown key{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(map(repr, unknown))} (known: {', '.join(known)})", str(file))

    def fail(self, key: str, what: str) -> MachineError:
        return MachineError(f"[{self.where}] {key}: {what}", str(self.file))

    def get(self, key: str, kind: type, default: Any = ..., ) -> Any:
        if key not in self.data:
            if default is ...:
                raise self.fail(key, "required key is missing")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            raise self.fail(key, f"must be a {kind.__name__}, got {value!r}")
        if kind is float and not math.isfinite(value):
            raise self.fail(key, f"must be a finite number, got {value!r}")
        return value

    def positive(self, key: str, default: float) -> float:
        value = self.get(key, float, default)
        if not value > 0 or not math.isfinite(value):
            raise self.fail(key, f"must be a positive number, got {value!r}")
        return value

    def non_negative(self, key: str, default: float) -> float:
        value = self.get(key, float, default)
        if not value >= 0:
            raise self.fail(key, f"must be >= 0, got {value!r}")
        return value

    def si(self, key: str, default_si: float, check: str, to_si: Callable[[float], float] | None = None) -> float:
        """A number in the file's units checked by ``check`` (``"positive"``, ``"non_negative"``)
        and converted by ``to_si``; absent: ``default_si`` as it is (no round trip through the
        file's units)."""
        if key not in self.data:
            return default_si
        value = getattr(self, check)(key, 0.0)
        return value if to_si is None else to_si(value)


def _mm(v: float) -> float:
    return v / 1000.0


def _per_min(v: float) -> float:
    return v / 60000.0


@dataclass(frozen=True)
class SolverTable:
    """``[clik]``: the CLIK loop's gains and form, its null-space terms and guards (SI)."""

    gains: tuple[float, ...] = (1.0, 1.0, 1.0, 10.0, 2.0, 2.0)  # K_x K_y K_z K_phi K_theta K_psi, 1/s
    orientation_error: str = "rotvec"  # one of ORIENTATION_ERRORS
    nullspace_gain: float = 0.0  # 1/s, posture objective
    joint_limit_gain: float = 0.0  # 1/s, joint-limit objective
    joint_limit_zone: float = 0.1  # fraction of each axis' range, in (0, 0.5]
    singularity_gain: float = 0.0  # rad^2/s, singularity objective
    singularity_zone: float = 0.1  # manipulability below which it acts
    clearance_gain: float = 20.0  # 1/s, clearance objective (acts only with a cell's obstacles)
    clearance_zone: float = 0.1  # m beyond the cell's min clearance where it acts
    nullspace_share: float = 0.5  # share of each axis' speed and acceleration limits the null space may use
    nullspace_speed: float = 0.05  # m/s: the path speed at which the per-length null-space terms act per second
    max_error_m: float = 0.001  # divergence guard on the pose error
    manipulability_threshold: float = 0.0  # damped least squares below this (0: never)
    damping_max: float = 0.05  # damping lambda at zero manipulability

    @property
    def gain_array(self) -> np.ndarray:
        """The gains as a fresh (6,) float array, 1/s."""
        return np.array(self.gains, dtype=float)

    @classmethod
    def load(cls, t: Table) -> "SolverTable":
        d = cls()
        gains = _gains(t.get("gains", list, list(d.gains)), t)
        form = t.get("orientation_error", str, d.orientation_error)
        if form not in ORIENTATION_ERRORS:
            raise t.fail("orientation_error", f"must be one of {ORIENTATION_ERRORS}, got {form!r}")
        jl_zone = t.si("joint_limit_zone", d.joint_limit_zone, "positive")
        if not jl_zone <= 0.5:
            raise t.fail("joint_limit_zone", f"must be in (0, 0.5] (a fraction of the axis range), got {jl_zone!r}")
        share = t.si("nullspace_share", d.nullspace_share, "positive")
        if not share <= 1.0:
            raise t.fail("nullspace_share", f"must be in (0, 1] (a share of each axis' limits), got {share!r}")
        return cls(
            gains=gains, orientation_error=form,
            nullspace_gain=t.si("nullspace_gain", d.nullspace_gain, "non_negative"),
            joint_limit_gain=t.si("joint_limit_gain", d.joint_limit_gain, "non_negative"),
            joint_limit_zone=jl_zone,
            singularity_gain=t.si("singularity_gain", d.singularity_gain, "non_negative"),
            singularity_zone=t.si("singularity_zone", d.singularity_zone, "positive"),
            clearance_gain=t.si("clearance_gain", d.clearance_gain, "non_negative"),
            clearance_zone=t.si("clearance_zone_mm", d.clearance_zone, "positive", _mm),
            nullspace_share=share,
            nullspace_speed=t.si("nullspace_speed_mm_s", d.nullspace_speed, "positive", _mm),
            max_error_m=t.si("max_error_mm", d.max_error_m, "positive", _mm),
            manipulability_threshold=t.si("manipulability_threshold", d.manipulability_threshold, "non_negative"),
            damping_max=t.si("damping_max", d.damping_max, "non_negative"),
        )


def _gains(values: list[Any], t: Table) -> tuple[float, ...]:
    if len(values) != 6 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise t.fail("gains", f"need 6 numbers {', '.join(GAIN_NAMES)} in 1/s, got {values!r}")
    for name, k in zip(GAIN_NAMES, values):
        if not (math.isfinite(k) and k > 0):
            raise t.fail("gains", f"{name} must be a positive finite number in 1/s, got {k!r}")
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class PathTable:
    """``[path]``: the time law's path limits (SI) and its kind."""

    path_acc: float = 2.0  # m/s^2, tangential path acceleration
    rapid_speed: float = 1.0  # m/s, G0 speed
    orient_speed: float = math.radians(60.0)  # rad/s, TCP rotation rate limit
    orient_acc: float = math.radians(300.0)  # rad/s^2
    corner_angle: float = math.radians(3.0)  # rad: tangent change below which speed carries through a block end
    path_jerk: float = 20.0  # m/s^3, the S-curve's path jerk
    s_curve: bool = False  # jerk-limited S-curve blocks instead of trapezoids (redundpost.path.scurve)
    time_law: str | None = None  # one of TIME_LAWS: the conversion's time law (None: not named, the
    # dialect's default, Dialect.default_time_law, chosen by ConvertSettings.build)

    @classmethod
    def load(cls, t: Table) -> "PathTable":
        d = cls()
        corner = t.si("corner_angle_deg", d.corner_angle, "non_negative", math.radians)
        if "corner_angle_deg" in t.data and not t.data["corner_angle_deg"] < 180.0:
            raise t.fail("corner_angle_deg", f"must be in [0, 180) deg, got {float(t.data['corner_angle_deg'])!r}")
        law = t.get("time_law", str, d.time_law)
        if law is not None and law not in TIME_LAWS:
            raise t.fail("time_law", f"one of {', '.join(map(repr, TIME_LAWS))}, got {law!r}")
        return cls(
            path_acc=t.si("acceleration_mm_s2", d.path_acc, "positive", _mm),
            rapid_speed=t.si("rapid_speed_mm_s", d.rapid_speed, "positive", _mm),
            orient_speed=t.si("orientation_speed_deg_s", d.orient_speed, "positive", math.radians),
            orient_acc=t.si("orientation_acceleration_deg_s2", d.orient_acc, "positive", math.radians),
            corner_angle=corner,
            path_jerk=t.si("jerk_mm_s3", d.path_jerk, "positive", _mm),
            s_curve=t.get("s_curve", bool, d.s_curve),
            time_law=law,
        )


@dataclass(frozen=True)
class VerdictTable:
    """``[verdict]``: the path tolerances of a written program."""

    path_tol_mm: float = 0.01  # position, mm
    path_tol_deg: float = 0.01  # orientation, deg

    @classmethod
    def load(cls, t: Table) -> "VerdictTable":
        d = cls()
        return cls(t.si("path_tol_mm", d.path_tol_mm, "positive"), t.si("path_tol_deg", d.path_tol_deg, "positive"))


@dataclass(frozen=True)
class LimitsTable:
    """``[limits]``: the warnings about a program's feeds (redundpost/inputs/slowfeed.py)."""

    block_warn_s: float = 300.0  # a feed move programmed longer than this warns (s; 0: never)
    feed_warn: float = 1.0 / 60000.0  # feed_warn_mm_min: a G94 feed below this warns (m/s; 0: never)

    @classmethod
    def load(cls, t: Table) -> "LimitsTable":
        d = cls()
        return cls(t.si("block_warn_s", d.block_warn_s, "non_negative"),
                   t.si("feed_warn_mm_min", d.feed_warn, "non_negative", _per_min))


@dataclass(frozen=True)
class OutputTable:
    """``[output]``: the default dialect, the shortest block, and the raw ``[output.NAME]`` tables
    (each checked by its dialect)."""

    dialect: str = "rs274-named"
    min_block_s: float | None = None  # s (None: the dialect's default)
    dialect_options: dict[str, dict[str, Any]] = field(default_factory=dict)

    @classmethod
    def load(cls, cfg: Any, file: Path, known: tuple[str, ...]) -> "OutputTable":
        if not isinstance(cfg, dict):
            raise MachineError("[output] must be a table", str(file))
        options = {k: v for k, v in cfg.items() if isinstance(v, dict)}
        t = Table({k: v for k, v in cfg.items() if not isinstance(v, dict)}, "output", file, known)
        min_block = t.get("min_block_s", float, None)
        if min_block is not None and not min_block >= 0:
            raise t.fail("min_block_s", f"must be >= 0 s, got {min_block!r}")
        return cls(t.get("dialect", str, cls.dialect), min_block, options)


# [status] defaults, key -> (warn, fail) in the TOML's units; "low": a value below the threshold
# is bad (margins, singularity proximities), "high": above it (utilisations, jumps).
STATUS_DEFAULTS: dict[str, tuple[float, float, str]] = {
    "joint_margin_deg": (5.0, 0.0, "low"),
    "joint_margin_mm": (50.0, 0.0, "low"),
    "manipulability": (0.1, 0.01, "low"),
    "wrist_deg": (10.0, 1.0, "low"),
    "elbow_deg": (10.0, 1.0, "low"),
    "shoulder_mm": (100.0, 10.0, "low"),
    "speed": (0.9, 1.0, "high"),
    "feed": (0.01, 0.5, "high"),
    "jump_deg": (10.0, 30.0, "high"),
}


def status_key(measure: str, which: str) -> str:
    """``joint_margin_deg``, ``warn`` -> ``joint_margin_warn_deg`` (the unit stays last)."""
    for unit in ("_deg", "_mm"):
        if measure.endswith(unit):
            return f"{measure[: -len(unit)]}_{which}{unit}"
    return f"{measure}_{which}"


@dataclass(frozen=True)
class StatusThresholds:
    """The ``[status]`` table: per measure (``STATUS_DEFAULTS``' names) the warn and fail
    thresholds in the TOML's units (mm, deg, m^3, fractions)."""

    limits: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {k: (w, f) for k, (w, f, _) in STATUS_DEFAULTS.items()})

    def warn(self, measure: str) -> float:
        return self.limits[measure][0]

    def fail(self, measure: str) -> float:
        return self.limits[measure][1]

    @classmethod
    def load(cls, t: Table) -> "StatusThresholds":
        """warn > 0; fail on the bad side of warn (<= for "low" measures, >= for "high" ones), and >= 0."""
        limits: dict[str, tuple[float, float]] = {}
        for measure, (warn_default, fail_default, side) in STATUS_DEFAULTS.items():
            wkey, fkey = status_key(measure, "warn"), status_key(measure, "fail")
            warn = t.positive(wkey, warn_default)
            fail = t.non_negative(fkey, fail_default)
            if (side == "low" and fail > warn) or (side == "high" and fail < warn):
                rel = "<=" if side == "low" else ">="
                raise t.fail(fkey, f"must be {rel} {wkey} ({warn:g}), got {fail:g}")
            limits[measure] = (warn, fail)
        return cls(limits)


@dataclass(frozen=True)
class MachineDefaults:
    """Every per-stage table of a machine TOML (module docstring); a table the file omits has its
    defaults."""

    solver: SolverTable = SolverTable()
    path: PathTable = PathTable()
    verdict: VerdictTable = VerdictTable()
    limits: LimitsTable = LimitsTable()
    status: StatusThresholds = field(default_factory=StatusThresholds)
    output: OutputTable = field(default_factory=OutputTable)
