"""Machine description: a URDF (kinematics) plus a TOML file (everything else), loaded with Pinocchio.

The TOML (units: mm, deg, s) has these tables; keys marked * are required, the rest default as shown.
Any other table or key is refused (a typo would otherwise be silently ignored). ``[machine]``,
``[ipo]``, ``[[axes]]`` and ``[cell]`` make the kinematic :class:`Machine`; every other table loads
into its stage's frozen table in ``machine.defaults`` (:mod:`redundpost.machine.tables`, where the
defaults below are the fields' defaults), which that stage's settings read::

    [machine]
    name = "my-cell"                 # default: the TOML file stem
    urdf* = "cell.urdf"              # path relative to the TOML file
    flange_frame = "flange"          # URDF link the tool is mounted on (KUKA $FLANGE)
    tool = [0.0, 0.0, 350.0, 0.0, 0.0, 0.0]   # TCP in flange_frame: X Y Z mm, A B C deg (KUKA $TOOL)
    base = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]     # program frame in the URDF's root link (KUKA $BASE), mm, deg
    tcp_frame = "tcp"                # older form of the TCP: a URDF link whose pose the program describes
    program_frame = "world"          # older form of base: a URDF link fixed to the world
    orientation = "kuka-abc"         # A B C: R = Rz(A) Ry(B) Rx(C) (the only convention so far)
    [ipo]
    clock_s = 0.004                  # IPO clock t_IPO in s, in [0.0001, 0.1] (controllers: 0.5 to 12 ms)
    [clik]
    gains = [1, 1, 1, 10, 2, 2]      # K_x K_y K_z K_phi K_theta K_psi in 1/s (paper Table 1, empiric), each > 0
                                     # (the stability bound K t_IPO < 2 is checked when the solver starts)
    orientation_error = "rotvec"     # "rotvec", "rpy" or "axis" (free spin about the tool axis: 5-D task)
    nullspace_gain = 0.0             # 1/s, >= 0, null-space pull to the preferred posture
    joint_limit_gain = 0.0           # 1/s, >= 0, null-space push out of the zones near the joint limits
    joint_limit_zone = 0.1           # in (0, 0.5]: width of those zones, a fraction of each axis' range
    singularity_gain = 0.0           # rad^2/s, >= 0, null-space climb of ln(manipulability) where it is low
    singularity_zone = 0.1           # > 0: manipulability sqrt(det(J W^-1 J^T)) below which that acts
                                     # (all three gains 0 = the paper's plain pseudoinverse;
                                     # redundpost/solver/objectives/ has the maths of each term)
    clearance_gain = 20.0            # 1/s, >= 0, null-space push away from obstacles (only with a cell's obstacles)
    clearance_zone_mm = 100.0        # > 0: beyond [cell] min_clearance_mm, the distance where that push starts
    nullspace_share = 0.5            # in (0, 1]: share of each axis' max_speed and max_acceleration the
                                     # null-space motion may use (redundpost/solver/clik.py); the feed gets the rest
    nullspace_speed_mm_s = 50.0      # > 0: the null-space terms act per unit of path length, at this path
                                     # speed as their per-second gains say (the joint path does not depend on the feed)
    max_error_mm = 1.0               # > 0, divergence guard on the pose error
    manipulability_threshold = 0.0   # >= 0, damped least squares below this (0 = never damp)
    damping_max = 0.05               # >= 0, damping lambda at zero manipulability
    [path]
    acceleration_mm_s2 = 2000.0      # > 0, tangential path acceleration
    rapid_speed_mm_s = 1000.0        # > 0, G0 speed
    orientation_speed_deg_s = 60.0   # > 0, TCP rotation rate limit
    orientation_acceleration_deg_s2 = 300.0   # > 0
    corner_angle_deg = 3.0           # in [0, 180): tangent change below which speed carries through a block end
    jerk_mm_s3 = 20000.0             # > 0, path jerk of the S-curve time law (a 0.1 s ramp to 2000 mm/s^2)
    s_curve = false                  # true: jerk-limited S-curve blocks instead of trapezoids (also --s-curve,
                                     # --path-jerk MM/S3 on convert, batch, tune; verify reads it from the header)
    time_law = "optimal"             # "optimal": the joint path first, then a time-optimal law on it
                                     # (redundpost/timeoptimal.py); "trapezoid": the feed plan
                                     # (redundpost/feedlimit.py); also convert --time-law; left out: the
                                     # dialect's default (optimal); verify reads the header
    [limits]                         # warnings about a program's feeds (a typo like F0.1 for F1000; convert,
                                     # batch, check, tune: redundpost/inputs/slowfeed.py)
    block_warn_s = 300.0             # >= 0, s: a feed move programmed to take longer than this warns (0: never)
    feed_warn_mm_min = 1.0           # >= 0: a G94 feed below this (mm/min) warns (0: never); robot
                                     # milling and trimming feeds are 100-20000 mm/min
    [verdict]
    path_tol_mm = 0.01               # > 0, largest deviation of a written program from the programmed path
    path_tol_deg = 0.01              # > 0, the same for the orientation
    [status]                         # per-line status table (convert/verify --status; redundpost/quality/status.py)
    joint_margin_warn_deg = 5.0      # > 0: a revolute axis closer than this to an end of its range warns
    joint_margin_fail_deg = 0.0      # <= warn: closer than this (0: beyond the range) fails
    joint_margin_warn_mm = 50.0      # > 0: the same for prismatic axes (the rail)
    joint_margin_fail_mm = 0.0       # <= warn
    manipulability_warn = 0.1        # > 0: arm manipulability |det J_arm| (m^3) below this warns
    manipulability_fail = 0.01       # <= warn
    wrist_warn_deg = 10.0            # > 0: wrist within this of A4 || A6 (asin|sin A5|) warns
    wrist_fail_deg = 1.0             # <= warn
    elbow_warn_deg = 10.0            # > 0: elbow within this of stretched / folded warns
    elbow_fail_deg = 1.0             # <= warn
    shoulder_warn_mm = 100.0         # > 0: wrist centre within this of the A1 axis warns
    shoulder_fail_mm = 10.0          # <= warn
    speed_warn = 0.9                 # > 0: an axis above this fraction of its max_speed warns
    speed_fail = 1.0                 # >= warn: above this fails
    feed_warn = 0.01                 # > 0: a line whose feed differs from the programmed by more than
    feed_fail = 0.5                  # >= warn: this fraction (time law's line duration) warns / fails
    jump_warn_deg = 10.0             # > 0: a revolute axis moving more than this between consecutive
    jump_fail_deg = 30.0             # >= warn: samples (blocks in verify) warns / fails: a configuration change
    [cell]                           # obstacles and clearance (redundpost/machine/cell.py has its keys;
                                     # --cell FILE replaces its obstacles and min_clearance_mm)
    [output]
    dialect = "rs274-named"          # default output dialect (redundpost.dialects.names(); --dialect overrides)
    min_block_s                      # >= 0, s: shortest block written (default: the dialect's, a few servo
                                     # periods of its controller: linuxcnc 0.003, rs274-named 0 = no merging)
    [output.NAME]                    # settings of dialect NAME, checked by that dialect (e.g. [output.linuxcnc])
    [[axes]]                         # output axes, in output order; one per URDF joint
    name* = "E1"                     # axis name: upper-case word ^[A-Z][A-Z0-9_]*$, unique (a dialect may
                                     # reserve more: rs274-named refuses the G-code letters G M N F S T P H Q I J K R L O D)
    joint* = "rail_e1"               # URDF joint it drives (prismatic or revolute, 1 DoF)
    sign = 1                         # controller value = sign * joint value + offset
    offset = 0.0                     # output units: mm (prismatic) or deg (revolute)
    min, max                         # joint range in mm / deg, min < max (default: the URDF limits)
    max_speed                        # in [0.001, 1e9], mm/s or deg/s (default: the URDF velocity limit)
    max_acceleration                 # in [0.001, 1e9], mm/s^2 or deg/s^2 (default: 2 * max_speed per s, i.e. full
                                     # speed in 0.5 s: a guess; give the real value)
    max_jerk                         # in [0.001, 1e12], mm/s^3 or deg/s^3 (default: max_acceleration / 0.1 s, i.e.
                                     # full acceleration in 0.1 s, as [path] jerk_mm_s3: a guess; give the real
                                     # value). verify measures and reports it; the time law does not limit it yet
    weight = 1.0                     # > 0, weighted pseudoinverse: larger = this axis moves less
    home = 0.0                       # in [min, max]: seed posture of the start solve, mm / deg (joint value)
    preferred                        # in [min, max]: posture the null-space term pulls to (omit: no preference)

The TCP is ``tool`` in ``flange_frame`` (``flange_frame`` alone: the flange itself) or the link
``tcp_frame``; one of the two is required, ``tool`` and ``tcp_frame`` exclude each other. Given
both, ``flange_frame`` and ``tcp_frame`` (the older built-in files) mean the tool is the pose of
``tcp_frame`` in ``flange_frame``, which ``--tool`` can then replace. ``base`` and
``program_frame`` exclude each other; neither: the program frame is the root link. A B C are
KUKA ABC (R = Rz(A) Ry(B) Rx(C)), as on the teach pendant.

Files: the TOML and the URDF must be regular files (a FIFO, ``/dev/zero`` or a folder is refused
before reading), UTF-8, the TOML at most 1 MiB and the URDF at most 64 MiB (``MAX_TOML_BYTES``,
``MAX_URDF_BYTES``). Every number must be finite (TOML's ``nan`` and ``inf`` are refused). Internally everything is SI
(m, rad). ``home``, ``preferred``, ``min`` and ``max`` are joint values (before sign/offset), in mm or deg.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin

from redundpost.errors import MachineError, UsageError
from redundpost.machine.cell import Cell, load_cell, parse_cell
from redundpost.machine.reading import read_regular_file, stderr_silenced
from redundpost.machine.tables import (LimitsTable, MachineDefaults, OutputTable, PathTable, SolverTable,
                                       StatusThresholds, Table, VerdictTable)
from redundpost.rotations import matrix_to_abc

AxisKind = Literal["prismatic", "revolute"]
IPO_RANGE_S = (1e-4, 0.1)
MAX_JOINTS = 64
"""The most joints (URDF degrees of freedom) a machine may have: the compiled kernels' per-joint
work arrays have this fixed size (``RP_MAX_JOINTS`` in redundpost/native/rp.h, the same number)."""
"""IPO clocks accepted (s; ``[ipo] clock_s`` and ``--ipo``): real controllers run 0.5 to 12 ms."""
AXIS_LIMIT_RANGE = (1e-3, 1e9)
"""``max_speed`` (mm/s, deg/s) and ``max_acceleration`` (mm/s^2, deg/s^2) accepted: beyond either end
no axis moves that way, and the time law's squares and quotients of such limits leave floating point
(``1e-300`` made the plan ``nan s``)."""
JERK_LIMIT_RANGE = (1e-3, 1e12)
"""``max_jerk`` accepted (mm/s^3, deg/s^3): a jerk reached in one 0.1 ms IPO cycle from 1e9 is 1e13."""
JERK_RAMP_S = 0.1
"""Default ``max_jerk`` = ``max_acceleration / JERK_RAMP_S``: full acceleration in 0.1 s, the ramp of
the path's default S-curve jerk ([path] jerk_mm_s3 = 20000 against 2000 mm/s^2). No data sheet found
gives an axis jerk (KUKA publishes none; the ROS descriptions of the built-in arms say ``has_jerk: false``)."""
MAX_FRAME_MM, MAX_FRAME_DEG = 1e6, 1e6
"""Largest ``tool`` / ``base`` components: X Y Z mm (1 km: no cell is larger), A B C deg."""
_BOM = "\ufeff"

# Known keys of every table; anything else is a typo and refused.
TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "machine": ("name", "urdf", "flange_frame", "tool", "base", "tcp_frame", "program_frame", "orientation"),
    "ipo": ("clock_s",),
    "clik": ("gains", "orientation_error", "nullspace_gain", "joint_limit_gain", "joint_limit_zone",
             "singularity_gain", "singularity_zone", "clearance_gain", "clearance_zone_mm", "nullspace_share", "nullspace_speed_mm_s", "max_error_mm", "manipulability_threshold",
             "damping_max"),
    "path": ("acceleration_mm_s2", "rapid_speed_mm_s", "orientation_speed_deg_s",
             "orientation_acceleration_deg_s2", "corner_angle_deg", "jerk_mm_s3", "s_curve", "time_law"),
    "verdict": ("path_tol_mm", "path_tol_deg"),
    "limits": ("block_warn_s", "feed_warn_mm_min"),
    "status": ("joint_margin_warn_deg", "joint_margin_fail_deg", "joint_margin_warn_mm", "joint_margin_fail_mm",
               "manipulability_warn", "manipulability_fail", "wrist_warn_deg", "wrist_fail_deg",
               "elbow_warn_deg", "elbow_fail_deg", "shoulder_warn_mm", "shoulder_fail_mm",
               "speed_warn", "speed_fail", "feed_warn", "feed_fail", "jump_warn_deg", "jump_fail_deg"),
    "output": ("dialect", "min_block_s"),  # plus one sub-table per dialect, [output.NAME]
    "cell": ("min_clearance_mm", "exclude_pairs", "obstacles"),  # checked by redundpost/machine/cell.py
    "axes": ("name", "joint", "sign", "offset", "min", "max", "max_speed", "max_acceleration", "max_jerk", "weight",
             "home", "preferred"),
}
AXIS_NAME = re.compile(r"[A-Z][A-Z0-9_]*")


@dataclass(frozen=True)
class Axis:
    """One output axis: an URDF joint, its output word and its limits (SI: m or rad)."""

    name: str
    joint: str
    kind: AxisKind
    q_index: int
    sign: float
    offset: float  # output units (mm or deg)
    lower: float  # m or rad
    upper: float  # m or rad
    max_speed: float  # m/s or rad/s
    max_acc: float  # m/s^2 or rad/s^2
    weight: float
    home: float  # m or rad
    preferred: float | None  # m or rad
    max_jerk: float | None = None  # m/s^3 or rad/s^3; None: max_acc / JERK_RAMP_S (the loader always sets it)

    @property
    def jerk_limit(self) -> float:
        """The axis' jerk limit, m/s^3 or rad/s^3 (``max_jerk``, else the default ramp's)."""
        return self.max_acc / JERK_RAMP_S if self.max_jerk is None else self.max_jerk

    @property
    def scale(self) -> float:
        """Output units per SI unit: 1000 mm/m or 180/pi deg/rad."""
        return 1000.0 if self.kind == "prismatic" else 180.0 / math.pi

    @property
    def unit(self) -> str:
        return "mm" if self.kind == "prismatic" else "deg"


@dataclass(frozen=True)
class Machine:
    """A loaded machine: the Pinocchio model, frames, axes with their limits, IPO clock and cell:
    the kinematics every stage shares.

    Frozen: a stage that needs another machine (a tool, a cell) makes one with
    :func:`dataclasses.replace`. ``defaults`` holds the TOML's per-stage tables
    (:class:`redundpost.machine.tables.MachineDefaults`), each read only by its stage's settings
    (``ClikSettings.from_machine``, ``TimeLaw.from_machine``, ...); a run's options never change
    them, they go into those settings. ``data`` is the Pinocchio workspace of ``model`` and
    ``cache`` holds what other modules derive from this machine once (the compiled chain, the chord
    test's frames), each under its own key and checked by its owner against what it was derived
    from; neither is configuration, and a replaced machine starts with both fresh.
    """

    name: str
    toml_path: Path
    urdf_path: Path
    model: pin.Model
    tcp_frame: str
    program_frame: str
    tcp_fid: int
    world_T_program: pin.SE3
    axes: tuple[Axis, ...]
    ipo_s: float
    flange_frame: str | None = None  # URDF link the tool is mounted on (None: TCP given as tcp_frame only)
    cell: Cell = field(default_factory=Cell)  # [cell] table or --cell: obstacles, clearance (redundpost/machine/cell.py)
    defaults: MachineDefaults = field(default_factory=MachineDefaults)  # the per-stage tables of the TOML
    data: pin.Data = field(init=False, repr=False, compare=False)
    cache: dict[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", self.model.createData())
        object.__setattr__(self, "cache", {})

    def __getstate__(self) -> dict[str, Any]:
        """What a pickled machine carries (a Dask or process-pool worker's copy): its configuration
        and model, not the workspace or the cache, which the copy derives afresh as it needs them."""
        return {k: v for k, v in self.__dict__.items() if k not in ("data", "cache")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.__post_init__()

    # --- joint vectors, model order (SI) ---------------------------------------------------
    def _by_q(self, values: list[float]) -> np.ndarray:
        q = np.zeros(self.model.nq)
        for axis, value in zip(self.axes, values):
            q[axis.q_index] = value
        return q

    @property
    def q_home(self) -> np.ndarray:
        return self._by_q([a.home for a in self.axes])

    @property
    def q_preferred(self) -> np.ndarray:
        """Preferred posture (model order); axes without a preference hold 0 there."""
        return self._by_q([a.preferred if a.preferred is not None else 0.0 for a in self.axes])

    @property
    def preferred_mask(self) -> np.ndarray:
        """1.0 where an axis has a preferred value, 0.0 where it is free."""
        return self._by_q([0.0 if a.preferred is None else 1.0 for a in self.axes])

    @property
    def weights(self) -> np.ndarray:
        return self._by_q([a.weight for a in self.axes])

    @property
    def q_lower(self) -> np.ndarray:
        return self._by_q([a.lower for a in self.axes])

    @property
    def q_upper(self) -> np.ndarray:
        return self._by_q([a.upper for a in self.axes])

    @property
    def output_index(self) -> np.ndarray:
        """Model q index of each output axis, in output order."""
        return np.array([a.q_index for a in self.axes], dtype=np.int64)

    @property
    def output_scale(self) -> np.ndarray:
        """sign * (mm/m or deg/rad) per output axis."""
        return np.array([a.sign * a.scale for a in self.axes])

    @property
    def output_offset(self) -> np.ndarray:
        return np.array([a.offset for a in self.axes])

    def to_output(self, q: np.ndarray) -> np.ndarray:
        """Joint vectors (..., nq) in model order, SI -> controller values in output order (mm, deg)."""
        q = np.asarray(q, dtype=float)
        return q[..., self.output_index] * self.output_scale + self.output_offset

    def from_output(self, values: np.ndarray) -> np.ndarray:
        """Controller values in output order (mm, deg) -> joint vectors in model order (SI)."""
        values = np.asarray(values, dtype=float)
        q = np.empty(values.shape[:-1] + (self.model.nq,))
        q[..., self.output_index] = (values - self.output_offset) / self.output_scale
        return q

    # --- kinematics --------------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP pose in the program frame: position (3,) in m, rotation (3, 3)."""
        P, R = self.fk_batch(np.asarray(q, dtype=float)[None])
        return P[0], R[0]

    def fk_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP poses in the program frame for joint vectors Q (n, nq): positions (n, 3) m, rotations (n, 3, 3)."""
        model, data, fid = self.model, self.data, self.tcp_fid
        H = np.empty((len(Q), 4, 4))
        fk, frame = pin.forwardKinematics, pin.updateFramePlacement  # the TCP frame only, not all frames
        for i, q in enumerate(np.asarray(Q, dtype=float)):
            fk(model, data, q)
            H[i] = frame(model, data, fid).homogeneous
        pTw = self.world_T_program.inverse()
        Rp, tp = pTw.rotation, pTw.translation
        # einsum, not matmul: numpy's matmul calls the BLAS, whose kernels (OPENBLAS_CORETYPE) round
        # differently, and the optimal time law's second differences of the path would follow them
        return np.einsum("nj,ij->ni", H[:, :3, 3], Rp) + tp, np.einsum("ij,njk->nik", Rp, H[:, :3, :3])

    @property
    def tool(self) -> tuple[float, ...] | None:
        """The TCP in the flange frame as X Y Z (mm) A B C (deg), or None without a flange_frame."""
        if self.flange_frame is None:
            return None
        fl = self.model.frames[self.model.getFrameId(self.flange_frame)]
        tcp = self.model.frames[self.tcp_fid]
        return _xyzabc(fl.placement.inverse() * tcp.placement)

    @property
    def base(self) -> tuple[float, ...]:
        """The program frame in the URDF's root link as X Y Z (mm) A B C (deg)."""
        return _xyzabc(self.world_T_program)

    def same_frame(self, which: str, values: tuple[float, ...], tol: float = 1e-9) -> bool:
        """Whether ``values`` (X Y Z mm, A B C deg) place the ``"tool"`` (TCP in the flange frame)
        or the ``"base"`` (program frame in the root link) where this machine has it: compared as
        transforms (within ``tol`` m and rad), so equal poses written with other angles agree."""
        if which == "tool":
            if self.flange_frame is None:
                return False
            fl = self.model.frames[self.model.getFrameId(self.flange_frame)]
            have = fl.placement.inverse() * self.model.frames[self.tcp_fid].placement
        else:
            have = self.world_T_program
        diff = have.inverse() * _se3(values)
        return bool(np.linalg.norm(diff.translation) <= tol and np.linalg.norm(pin.log3(diff.rotation)) <= tol)

    def tcp_abc(self, q: np.ndarray) -> tuple[float, float, float, float, float, float]:
        """TCP pose in the program frame as G-code numbers: X Y Z in mm, A B C in deg (KUKA ABC)."""
        p, R = self.fk(q)
        a, b, c = np.degrees(matrix_to_abc(R))
        x, y, z = p * 1000.0
        return (float(x), float(y), float(z), float(a), float(b), float(c))


# --- loading ---------------------------------------------------------------------------------


def builtin_machines() -> list[str]:
    """Names of the machines shipped with redundpost."""
    folder = resources.files("redundpost.machine.builtin")
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve_machine_path(spec: str | Path) -> Path:
    """A built-in machine name (``kr500-rail``) or a path to a TOML file -> the TOML path."""
    text = str(spec)
    if not text.endswith(".toml") and "/" not in text and text in builtin_machines():
        return Path(str(resources.files("redundpost.machine.builtin") / f"{text}.toml"))
    path = Path(text)
    if path.is_dir():
        raise MachineError("is a folder, not a machine TOML file", str(path))
    if path.exists() and not path.is_file():
        raise MachineError("is not a regular file (a FIFO or a device?), not a machine TOML file", str(path))
    if not path.is_file():
        known = ", ".join(builtin_machines())
        raise MachineError(f"no such machine file (built-in machines: {known})", str(path))
    return path


def load_machine(spec: str | Path = "kr500-rail", tool: str | None = None, base: str | None = None,
                 cell: str | Path | None = None) -> Machine:
    """Load a machine from a built-in name or a TOML path; raise MachineError on any problem.

    ``tool`` / ``base``: ``"X,Y,Z,A,B,C"`` (mm, deg) overriding the machine's (``--tool``,
    ``--base``); a bad value is a UsageError. ``cell``: a cell file (``--cell``) replacing the
    machine's ``[cell]`` obstacles (:mod:`redundpost.machine.cell`), checked against the machine's
    collision model here, before any work.
    """
    path = resolve_machine_path(spec)
    cfg = _read_toml(path)
    # The override replaces the TOML's tool before the TCP frame is made, so the model gets one TCP
    # frame, the one the run uses (a second frame of the same name would be the first one again).
    m = _build(path, cfg, None if tool is None else parse_xyzabc(tool, "--tool"))
    if base is not None:
        m = replace(m, world_T_program=_se3(parse_xyzabc(base, "--base")), program_frame="base")
    if cell is not None:
        m = replace(m, cell=m.cell.replaced_by(load_cell(cell)))
    from redundpost.machine.collision import CollisionModel  # same layer; it reads the loaded machine

    CollisionModel(m)  # names in exclude_pairs, obstacle names, the URDF's shapes: refused now
    return m


def parse_xyzabc(text: str, option: str) -> tuple[float, ...]:
    """``"X,Y,Z,A,B,C"`` (mm, deg) -> six finite numbers; UsageError otherwise."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option}: expected six finite numbers X,Y,Z,A,B,C (mm, deg), got {text!r}")
    problem = _frame_out_of_range(values)
    if problem:
        raise UsageError(f"{option}: {problem}")
    return values


def xyzabc_text(values: tuple[float, ...]) -> str:
    """Six numbers as ``--tool`` / ``--base`` take them, ``X,Y,Z,A,B,C``: each the shortest text
    that reads back as the same float (``200``, ``0.1``, ``-12.5``)."""
    texts = (repr(float(v) + 0.0) for v in values)
    return ",".join(t[:-2] if t.endswith(".0") else t for t in texts)


def _se3(values: tuple[float, ...]) -> pin.SE3:
    """X Y Z (mm) A B C (deg, KUKA ABC) -> SE3 (m)."""
    x, y, z, a, b, c = values
    R = pin.rpy.rpyToMatrix(math.radians(c), math.radians(b), math.radians(a))
    return pin.SE3(R, np.array([x, y, z]) / 1000.0)


def _xyzabc(T: pin.SE3) -> tuple[float, ...]:
    c, b, a = pin.rpy.matrixToRpy(T.rotation)
    x, y, z = T.translation * 1000.0
    return tuple(float(v) + 0.0 for v in (x, y, z, math.degrees(a), math.degrees(b), math.degrees(c)))


def _attach_tool(model: pin.Model, flange: str, tool: tuple[float, ...], path: Path) -> int:
    """A new frame ``flange+tool`` at ``tool`` in ``flange`` (added to the model); its id. A frame of
    that name already in the model is refused: Pinocchio's addFrame would return the existing one
    and the TCP would silently stay where that frame is."""
    fid = model.getFrameId(flange)
    parent = model.frames[fid]
    name = f"{flange}+tool"
    if model.existFrame(name):
        raise MachineError(f"[machine] tool: the model already has a frame {name!r} (a URDF link of that "
                           "name?); the TCP frame redundpost adds must be new", str(path))
    frame = pin.Frame(name, parent.parentJoint, fid, parent.placement * _se3(tool), pin.FrameType.OP_FRAME)
    added = model.addFrame(frame)
    if added != model.nframes - 1:  # not appended: Pinocchio handed back an existing frame
        raise MachineError(f"[machine] tool: frame {name!r} was not added as a new frame", str(path))
    return added


MAX_TOML_BYTES = 1 << 20
"""Largest machine TOML read, bytes (1 MiB; the built-in one is 5 kB)."""
MAX_URDF_BYTES = 64 << 20
"""Largest URDF read, bytes (64 MiB; the built-in one is 12 kB, meshes are separate files)."""


def _decode_utf8(data: bytes, what: str, file: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise MachineError(f"{what} is not UTF-8 text (byte 0x{data[err.start]:02x} on line {line}; "
                           "save the file as UTF-8)", file) from None


def _read_toml(path: Path) -> dict[str, Any]:
    text = _decode_utf8(read_regular_file(path, MAX_TOML_BYTES, "machine TOML", str(path)), "the TOML file",
                        str(path))
    if text.startswith(_BOM):  # a UTF-8 byte order mark, as Windows editors write it: not TOML, dropped
        text = text[len(_BOM):]
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise MachineError(f"malformed TOML: {err}", str(path)) from None
    except RecursionError:
        raise MachineError("malformed TOML: arrays or tables nested too deeply", str(path)) from None


def _build(path: Path, cfg: dict[str, Any], tool_override: tuple[float, ...] | None = None) -> Machine:
    """The machine of a parsed TOML; ``tool_override`` (``--tool``, mm, deg) replaces its tool (and a
    ``tcp_frame``: the TCP is then the override on ``flange_frame``)."""
    unknown = [k for k in cfg if k not in TABLE_KEYS]
    if unknown:
        tables = ", ".join(f"[{k}]" if k != "axes" else "[[axes]]" for k in TABLE_KEYS)
        raise MachineError(f"unknown table{'s' if len(unknown) > 1 else ''} or key{'s' if len(unknown) > 1 else ''} "
                           f"{', '.join(map(repr, unknown))} at the top level (known tables: {tables})", str(path))
    if "machine" not in cfg:
        raise MachineError("[machine] table is missing", str(path))
    mach = Table(cfg["machine"], "machine", path, TABLE_KEYS["machine"])
    urdf_path = (path.parent / mach.get("urdf", str)).resolve()
    model = _load_urdf(urdf_path, path)
    if model.nq > MAX_JOINTS:
        raise MachineError(f"{urdf_path.name}: {model.nq} joint coordinates; a machine may have at most "
                           f"{MAX_JOINTS}", str(path))
    tcp_frame = mach.get("tcp_frame", str, None)
    flange_frame = mach.get("flange_frame", str, None)
    tool = _pose_key(mach, "tool", path)
    base = _pose_key(mach, "base", path)
    if tool is not None and tcp_frame is not None:
        raise MachineError("[machine] tool and tcp_frame exclude each other: tool places the TCP in "
                           "flange_frame, tcp_frame names a URDF link as the TCP", str(path))
    if tool is not None and flange_frame is None:
        raise MachineError("[machine] tool needs flange_frame (the URDF link the tool is mounted on)", str(path))
    if tcp_frame is None and flange_frame is None:
        raise MachineError("[machine] flange_frame (with tool) or tcp_frame: required key is missing", str(path))
    if base is not None and "program_frame" in mach.data:
        raise MachineError("[machine] base and program_frame exclude each other", str(path))
    program_frame = mach.get("program_frame", str, "world") if base is None else "base"
    orientation = mach.get("orientation", str, "kuka-abc")
    if orientation != "kuka-abc":
        raise MachineError(f"[machine] orientation: unknown convention {orientation!r} (known: kuka-abc)", str(path))
    if flange_frame is not None:
        _frame_id(model, flange_frame, "flange_frame", path)
    if tcp_frame is not None:
        tcp_fid = _frame_id(model, tcp_frame, "tcp_frame", path)
        if flange_frame is not None:
            _check_on_flange(model, flange_frame, tcp_fid, path)
    if tool_override is not None:
        if flange_frame is None:
            raise UsageError(f"--tool: machine {mach.get('name', str, path.stem)} names its TCP by tcp_frame "
                             "only; --tool needs its flange_frame")
        tool = tool_override
    if tool_override is not None or tcp_frame is None:
        tcp_fid = _attach_tool(model, flange_frame, tool or (0.0,) * 6, path)  # type: ignore[arg-type]
        tcp_frame = model.frames[tcp_fid].name
    world_T_program = _se3(base) if base is not None else _fixed_frame_pose(model, program_frame, path)

    ipo = Table(cfg.get("ipo", {}), "ipo", path, TABLE_KEYS["ipo"])
    ipo_s = ipo.positive("clock_s", 0.004)
    if not IPO_RANGE_S[0] <= ipo_s <= IPO_RANGE_S[1]:
        raise MachineError(f"[ipo] clock_s: must be between {IPO_RANGE_S[0]:g} and {IPO_RANGE_S[1]:g} s "
                           f"(controllers run 0.5 to 12 ms), got {ipo_s:g}", str(path))
    axes = _axes(cfg.get("axes"), model, path)

    def table(name: str) -> Table:
        return Table(cfg.get(name, {}), name, path, TABLE_KEYS[name])

    defaults = MachineDefaults(
        solver=SolverTable.load(table("clik")),
        path=PathTable.load(table("path")),
        verdict=VerdictTable.load(table("verdict")),
        limits=LimitsTable.load(table("limits")),
        status=StatusThresholds.load(table("status")),
        output=OutputTable.load(cfg.get("output", {}), path, TABLE_KEYS["output"]),
    )
    return Machine(
        name=mach.get("name", str, path.stem),
        toml_path=path,
        urdf_path=urdf_path,
        model=model,
        tcp_frame=tcp_frame,
        program_frame=program_frame,
        tcp_fid=tcp_fid,
        world_T_program=world_T_program,
        axes=axes,
        ipo_s=ipo_s,
        flange_frame=flange_frame,
        cell=parse_cell(cfg["cell"], path, path.read_text(encoding="utf-8"), "cell") if "cell" in cfg else Cell(),
        defaults=defaults,
    )


def _pose_key(mach: "Table", key: str, path: Path) -> tuple[float, ...] | None:
    """``tool`` / ``base``: six finite numbers X Y Z (mm) A B C (deg), or None when absent."""
    if key not in mach.data:
        return None
    value = mach.data[key]
    if (not isinstance(value, list) or len(value) != 6
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise MachineError(f"[machine] {key}: need six finite numbers [X, Y, Z, A, B, C] (mm, deg), "
                           f"got {value!r}", str(path))
    problem = _frame_out_of_range(value)
    if problem:
        raise MachineError(f"[machine] {key}: {problem}", str(path))
    return tuple(float(v) for v in value)


def _frame_out_of_range(values) -> str:
    """What is out of range in six frame numbers X Y Z (mm) A B C (deg) ("" when nothing is)."""
    for i, (letter, v) in enumerate(zip("XYZABC", values)):
        limit, unit = (MAX_FRAME_MM, "mm") if i < 3 else (MAX_FRAME_DEG, "deg")
        if not abs(v) <= limit:
            return f"{letter} = {v:g} {unit} is out of range (|{letter}| <= {limit:g} {unit})"
    return ""


def _check_on_flange(model: pin.Model, flange: str, tcp_fid: int, path: Path) -> None:
    """With both flange_frame and tcp_frame, the TCP must move with the flange."""
    if model.frames[model.getFrameId(flange)].parentJoint != model.frames[tcp_fid].parentJoint:
        raise MachineError("[machine] tcp_frame is not fixed to flange_frame", str(path))


def _load_urdf(urdf_path: Path, toml_path: Path) -> pin.Model:
    data = read_regular_file(urdf_path, MAX_URDF_BYTES, "URDF", str(toml_path), "[machine] urdf: ")
    text = _decode_utf8(data, f"[machine] urdf: URDF {urdf_path}", str(toml_path))
    try:
        with stderr_silenced():
            return pin.buildModelFromXML(text)
    except (ValueError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise MachineError(f"malformed URDF: {first}", str(urdf_path)) from None


def _frame_id(model: pin.Model, name: str, key: str, path: Path) -> int:
    if not model.existFrame(name):
        raise MachineError(f"[machine] {key}: the URDF has no link {name!r}", str(path))
    return model.getFrameId(name)


def _fixed_frame_pose(model: pin.Model, name: str, path: Path) -> pin.SE3:
    """Pose of a frame fixed to the world (its parent joint is the universe)."""
    fid = _frame_id(model, name, "program_frame", path)
    frame = model.frames[fid]
    if frame.parentJoint != 0:
        raise MachineError(f"[machine] program_frame: link {name!r} moves with joint "
                           f"{model.names[frame.parentJoint]!r}; it must be fixed to the world", str(path))
    return frame.placement.copy()


def _axes(entries: Any, model: pin.Model, path: Path) -> tuple[Axis, ...]:
    if not isinstance(entries, list) or not entries:
        raise MachineError("[[axes]]: at least one output axis is required", str(path))
    axes = tuple(_axis(Table(e, f"axes {i + 1}", path, TABLE_KEYS["axes"]), model, path)
                 for i, e in enumerate(entries))
    names = [a.name for a in axes]
    joints = [a.joint for a in axes]
    for label, seq in (("name", names), ("joint", joints)):
        dup = sorted({n for n in seq if seq.count(n) > 1})
        if dup:
            raise MachineError(f"[[axes]]: {label} used twice: {', '.join(dup)}", str(path))
    actuated = {model.names[j] for j in range(1, model.njoints)}
    missing = sorted(actuated - set(joints))
    if missing:
        raise MachineError(f"[[axes]]: URDF joints without an output axis: {', '.join(missing)}", str(path))
    return axes


def _axis_limit(t: "Table", name: str, key: str, default: float, bounds: tuple[float, float], unit: str,
                path: Path) -> float:
    """An axis' speed, acceleration or jerk limit in the file's units (mm or deg per s^k): the key's
    value or ``default``, positive, finite and within ``bounds``; MachineError naming the axis."""
    value = t.get(key, float, default)
    if not (value > 0 and math.isfinite(value)):
        raise MachineError(f"[{t.where}] {name}: {key} must be a positive finite number, got {value:g} {unit}",
                           str(path))
    low, high = bounds
    if not low <= value <= high:
        raise MachineError(f"[{t.where}] {name}: {key} must be between {low:g} and {high:g} {unit}, "
                           f"got {value:g} {unit}", str(path))
    return value


def _axis(t: Table, model: pin.Model, path: Path) -> Axis:
    name = t.get("name", str)
    if not AXIS_NAME.fullmatch(name):
        raise MachineError(f"[{t.where}] name: {name!r} is not an upper-case word (a letter A-Z, then A-Z, 0-9 "
                           f"or _, e.g. E1): it is written as NAME=value in the output program", str(path))
    joint = t.get("joint", str)
    if not model.existJointName(joint):
        raise MachineError(f"[{t.where}] joint: the URDF has no movable joint {joint!r}", str(path))
    jid = model.getJointId(joint)
    jmodel = model.joints[jid]
    if jmodel.nq != 1 or jmodel.nv != 1:
        raise MachineError(f"[{t.where}] joint {joint!r}: only 1-DoF prismatic/revolute joints are supported", str(path))
    short = jmodel.shortname()
    if not short.startswith(("JointModelP", "JointModelR")):
        raise MachineError(f"[{t.where}] joint {joint!r}: only prismatic/revolute joints are supported", str(path))
    kind: AxisKind = "prismatic" if short.startswith("JointModelP") else "revolute"
    scale = 1000.0 if kind == "prismatic" else 180.0 / math.pi
    unit = "mm" if kind == "prismatic" else "deg"
    qi = jmodel.idx_q
    lo = t.get("min", float, float(model.lowerPositionLimit[qi]) * scale)  # mm / deg
    hi = t.get("max", float, float(model.upperPositionLimit[qi]) * scale)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise MachineError(f"[{t.where}] {name}: joint range must be finite with min < max "
                           f"(got {lo:g} .. {hi:g} {unit})", str(path))
    lower, upper = lo / scale, hi / scale
    speed = _axis_limit(t, name, "max_speed", float(model.velocityLimit[qi]) * scale, AXIS_LIMIT_RANGE,
                        f"{unit}/s", path) / scale
    acc = _axis_limit(t, name, "max_acceleration", 2.0 * speed * scale, AXIS_LIMIT_RANGE, f"{unit}/s^2", path) / scale
    jerk = _axis_limit(t, name, "max_jerk", acc * scale / JERK_RAMP_S, JERK_LIMIT_RANGE, f"{unit}/s^3", path) / scale
    sign = t.get("sign", float, 1.0)
    if sign not in (1.0, -1.0):
        raise MachineError(f"[{t.where}] sign: must be 1 or -1, got {sign:g}", str(path))
    weight = t.positive("weight", 1.0)
    home = t.get("home", float, 0.0)
    preferred = t.get("preferred", float, None)
    slack = 1e-9 * max(1.0, abs(lo), abs(hi))  # URDF limits converted to mm / deg may round
    for key, value in (("home", home), ("preferred", preferred)):
        if value is not None and not (lo - slack <= value <= hi + slack):
            raise MachineError(f"[{t.where}] {name}: {key} = {value:g} {unit} is outside the axis range "
                               f"[{lo:g}, {hi:g}] {unit} (joint value, before sign/offset)", str(path))
    return Axis(
        name=name, joint=joint, kind=kind, q_index=qi, sign=sign,
        offset=t.get("offset", float, 0.0), lower=lower, upper=upper, max_speed=speed, max_acc=acc,
        weight=weight, home=home / scale,
        preferred=None if preferred is None else preferred / scale, max_jerk=jerk,
    )
