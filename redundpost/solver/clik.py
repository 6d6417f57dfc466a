"""Closed-loop inverse kinematics (CLIK), the paper's eq. 9, sampled at the IPO clock.

For every IPO sample i (dt_i = t_i - t_{i-1} <= t_IPO)::

    q_i = q_{i-1} + z_i + J#(q_{i-1}) [ dx_des_i + dt_i K e_{i-1} - J z_i ]
    e_{i-1} = x_des(t_{i-1}) - FK(q_{i-1})                     (eq. 8)
    J# = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1                 (eq. 6, weighted, damped)
    z_i = dt_i sum_k w_k g_k(q_{i-1})                           (null-space terms: J# J z drops out)

K = diag(K_x, K_y, K_z, K_phi, K_theta, K_psi) in 1/s is the continuous-time gain of the paper's
Lyapunov proof; the paper's eq. 9 writes ``K e`` where the discrete step needs ``dt K e``. With
J J# = I the error obeys e_i = (I - dt K) e_{i-1} + d_i, so each gain needs 0 < K_j t_IPO < 2
(K_j = 1/t_IPO is dead-beat); :mod:`redundpost.solver.settings` refuses gains outside. With k_0 = 0, W = I and lambda = 0 the
step is exactly the paper's plain pseudoinverse J^T (J J^T)^-1.

Null-space terms (:mod:`redundpost.solver.objectives`, weights w_k from the machine's ``[clik]``):
the preferred posture (g = M (q_pref - q), weight ``nullspace_gain``), joint-limit avoidance (the
depth inside a zone near each limit) and singularity avoidance (the gradient of ln
manipulability below a threshold). With all weights 0 the step is the plain pseudoinverse.

The null-space motion within the axes' limits: the terms' sum z pulls at once (at rest after a
joint move, a posture 5 deg from the preferred one asks A1 for 10 deg/s in one IPO cycle: 39
times the rail's acceleration on samples/kukacnc-cell.nc), and no feed slows it, so each step
takes z's null-space part N = z - J# J z, scales it so no axis moves faster than its share of
``max_speed``, and moves it from the last step's null-space rate by the largest fraction that
changes no axis' rate by more than its share of ``max_acceleration`` times dt (the share:
``[clik] nullspace_share``, default 0.5; the rate starts at 0 at rest and after a joint move; its
state is carried from chunk to chunk). The tool path is untouched (J# J removes what would move
the tool); only how fast the redundancy is used changes. Not with a held joint (rail strategies
other than auto: no null space left).

Per unit of path length (``nullspace_speed``, machine ``[clik] nullspace_speed_mm_s``): the
null-space part of a step (the terms' z, the share of the limits and the rail's braking at its
stroke) is taken over the step's length along the programmed path, ``hn = hypot(|dp| / v_ref,
|dtheta| / w_ref)`` (dp, dtheta: the desired pose's change over the step; v_ref =
``nullspace_speed``, w_ref the machine's ``orientation_speed_deg_s``), in place of its duration
dt. That is the null-space velocity scaled by the path speed: ``z = dt (s' / v_ref) sum w_k g_k``,
so dq/ds of the null-space motion is the same at every feed (the joint path q(s) does not depend
on the timing; the time law can be chosen afterwards) and at rest wherever the path is (a dwell,
a stop, the program's start and end). At the path speed v_ref the step is the per-second one
above; the weights keep their per-second meaning at that speed. The task part (``dt K e``, the
loop and its Lyapunov bound) is unchanged: K acts per second on the tracking error.

Orientation error and Jacobian, two forms (``orientation_error``), both in program-frame axes:

- ``rotvec`` (default): geometric Jacobian, e_rot = log3(R_des R_act^T), dx_rot =
  log3(R_des,i R_des,i-1^T); components about the program x, y, z axes get K_phi, K_theta, K_psi.
  Well defined at every orientation, including B = +-90 deg where the KR 500's HOME flange sits,
  which is why it is the default.
- ``rpy``: the paper's analytical Jacobian J_a = [J_v; E(rpy)^-1 J_w] with RPY error components
  (roll phi = C, pitch theta = B, yaw psi = A), singular at B = +-90 deg.

Exact mode (``tol_m``): Newton corrector steps q += J#(q) e(q) on the same machinery after each
CLIK step until |e_pos| <= tol_m and |e_rot| <= tol_m / (1 m) rad. Damped least squares only where
the manipulability sqrt(det(J W^-1 J^T)) falls below a threshold.

Each run of CLIK samples in a chunk is one compiled call (:func:`redundpost.solver.kernels.clik_loop`)
that computes the chain's FK and Jacobian itself (:mod:`redundpost.machine.chain`, built from the
Pinocchio model at load time and bit for bit equal to Pinocchio's on the built-in machines). Every
option runs in it: the three orientation forms, W, damping, exact mode, every null-space objective
(the singularity term's manipulability gradient is computed from the Jacobian inside the step),
the rail strategies (their targets are computed per chunk beforehand) and the feedback delay. The
per-sample reference loop (Pinocchio's FK and Jacobian, then one compiled step per sample) stays as
the tests' oracle (``reference=True``) and runs models that are not a plain serial chain. The
start solve, joint-move samples and error messages use Pinocchio. Everything here is SI (m, rad,
s); nothing here knows G-code text.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from redundpost.solver import kernels as kern
from redundpost.solver import objectives
from redundpost.errors import SolverError, UsageError
from redundpost.machine.model import Machine
from redundpost.path.sampler import SampleChunk
from redundpost.rotations import skew, atan2, sin_cos
from redundpost.machine.chain import build_chain, compiled_fk
from redundpost.solver.rail import RailPlanner
from redundpost.solver.settings import ClikSettings

POSITION_NOISE = 1e-9  # m or rad: far below the written 4 decimals (mm) and 5 (deg), far above rounding

FORMS = {"rotvec": kern.FORM_ROTVEC, "rpy": kern.FORM_RPY, "axis": kern.FORM_AXIS}
WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class Violation:
    """A joint position or speed limit exceeded over one run of consecutive samples (output units:
    mm, deg, mm/s, deg/s; times in s).

    Positions are the controller's values (``offset + sign * scale * q``, as the program is
    written), speeds their magnitudes (``scale * |dq/dt|``).
    ``value``, ``line``, ``t``: the run's first sample beyond the limit (where a stop happens);
    ``peak``, ``peak_line``, ``peak_t``: its worst sample (the position farthest beyond the limit,
    the highest speed); ``end_t``: its last sample beyond the limit. A run still beyond the limit
    at the end of a chunk is continued by the next chunk (:meth:`ClikSolver._check_limits`
    updates this object in place), so it is one violation however the stream is chunked."""

    axis: str
    kind: str  # "position" or "speed"
    value: float
    limit: float
    line: int
    t: float
    peak: float = math.nan
    peak_line: int = 0
    peak_t: float = math.nan
    end_t: float = math.nan
    peak_worse: float = field(default=-math.inf, repr=False)  # how far beyond the peak is (joint units), to compare

    def __post_init__(self) -> None:
        if math.isnan(self.peak):  # a one-sample run: the start is the peak and the end
            self.peak, self.peak_line, self.peak_t, self.end_t = self.value, self.line, self.t, self.t

    def message(self, unit: str) -> str:
        rate = "/s" if self.kind == "speed" else ""
        return (f"axis {self.axis} {self.kind} {self.value:.4f} {unit}{rate} beyond its limit "
                f"{self.limit:.4f} {unit}{rate}")


@dataclass
class SolutionChunk:
    """The solver's result for one sample chunk (rows align with the chunk's samples)."""

    samples: SampleChunk
    q: np.ndarray  # (n, nq) joint values, model order, SI
    e: np.ndarray  # (n, 6) x_des - FK(q) after the step: m, then rad (form's components), program axes
    iterations: np.ndarray  # (n,) corrector iterations
    manipulability: np.ndarray  # (n,) sqrt(det(J W^-1 J^T)) of the Jacobian used for the step
    damped: np.ndarray  # (n,) bool: damped least squares was used for the step
    angle: np.ndarray  # (n,) rad, rotation angle |log3(R_des R_act^T)| (equals |e_rot| in rotvec form;
    # the tool-axis angle in the axis form)
    violations: list[Violation] = field(default_factory=list)
    spin: np.ndarray | None = None  # (n,) rad, axis form: the spin chosen about the tool axis,
    # relative to the program's (representative) orientation; None in the 6-D forms


class ClikSolver:
    """Runs eq. 9 over a stream of sample chunks, carrying its state from chunk to chunk."""

    def __init__(self, machine: Machine, settings: ClikSettings, file: str = "<input>",
                 reference: bool = False) -> None:
        """``reference``: run the per-sample reference loop (Pinocchio's FK and Jacobian, one
        compiled step per sample) instead of the compiled whole-chunk loop; the tests' oracle.
        Models that are not a plain serial chain (:func:`redundpost.machine.chain.build_chain`
        returns None) always run it."""
        if machine.model.nq < 6:
            raise UsageError(f"machine {machine.name} has {machine.model.nq} axes; 6 or more are needed")
        self.m, self.s, self.file = machine, settings, file
        self.model, self.data = machine.model, machine.model.createData()
        self.fid = machine.tcp_fid
        self.chain = None if reference else build_chain(machine.model, machine.tcp_fid)
        pTw = machine.world_T_program.inverse()
        self.winv_free = 1.0 / machine.weights
        self.winv = self.winv_free.copy()
        self.rail = (RailPlanner(settings.rail, machine, settings.rail_plan, settings.nullspace_share)
                     if settings.rail.held else None)
        held = -1 if self.rail is None else self.rail.j
        if held >= 0:  # the rail's position is prescribed: weight 0 in the pseudoinverse
            self.winv[held] = 0.0
        n_acc, n_speed = np.full(self.model.nq, np.inf), np.full(self.model.nq, np.inf)
        for axis in machine.axes:  # the null-space motion's share of each axis' limits
            n_acc[axis.q_index] = settings.nullspace_share * axis.max_acc
            n_speed[axis.q_index] = settings.nullspace_share * axis.max_speed
        self.C = kern.pack_constants(
            settings.gains, self.winv, pTw.rotation, pTw.translation, settings.manipulability_threshold,
            settings.damping_max, settings.tol_m, settings.max_corrector_iters,
            FORMS[settings.orientation_error], settings.max_error_m, settings.feedback_delay, n_acc, n_speed,
            self._stroke(machine, settings) if held < 0 else None,
            None if settings.nullspace_speed is None else (settings.nullspace_speed, machine.defaults.path.orient_speed))
        self.P = objectives.pack(settings.objectives(), machine, held)
        # the clearance term's gradient needs coal's distances per sample: the per-sample loop
        # writes it into P before each step (redundpost.solver.objectives.clearance)
        slot = objectives.clearance_slot(self.P)
        self.clearance = None
        if slot is not None:
            from redundpost.solver.objectives.clearance import Clearance, ClearanceField

            term = next(t for t in settings.objectives() if isinstance(t, Clearance))
            self.clearance = (ClearanceField(machine, term), slot)
            self.chain = None
        self.q: np.ndarray | None = None
        self.rows = 5 if settings.orientation_error == "axis" else 6  # task dimension
        self.form = FORMS[settings.orientation_error]  # the task form _task uses (start: see start())
        self.delay = settings.feedback_delay
        # error at the last stored sample, the delay's history, the null-space rate (kernels' module docstring)
        self.st = np.zeros(kern.state_size(self.model.nq, self.delay))
        self._rate = slice(len(self.st) - self.model.nq - 2, len(self.st) - 2)  # where st holds the rate
        self._hold = slice(len(self.st) - 2, len(self.st))  # the stroke's hold (kernels' docstring)
        self.prev_row = np.zeros(13)  # desired row of the last sample (p, R, dt)
        self.q_last: np.ndarray | None = None
        self._open: dict[tuple[int, int], Violation] = {}  # (joint, limit): a violation the last chunk ended in
        vmax = np.full(self.model.nq, np.inf)
        for axis in machine.axes:
            vmax[axis.q_index] = axis.max_speed * (1 + 1e-9)
        # model order; axes without limits: none. A position within POSITION_NOISE of an end is at it:
        # a joint held at its end (the rail at its stroke) lands there to the last bits of q + (end - q)
        self._limits = (machine.q_lower - POSITION_NOISE, machine.q_upper + POSITION_NOISE, vmax)
        self._t_last: float | None = None  # time of the last sample run (None: nothing run yet)

    # --- start -------------------------------------------------------------------------------
    @staticmethod
    def _stroke(machine, settings) -> tuple[int, float, float, float] | None:
        """The rail (first prismatic axis) under ``--rail auto``: kept within its stroke by the step,
        braking at ``nullspace_share`` of its acceleration before an end and held there while the
        task would push it beyond, the arm taking over (None: no rail)."""
        rail = next((a for a in machine.axes if a.kind == "prismatic"), None)
        if rail is None:
            return None
        return rail.q_index, rail.lower, rail.upper, settings.nullspace_share * rail.max_acc

    def start(self, p0: np.ndarray, R0: np.ndarray, line: int, q_seed: np.ndarray | None = None,
              tol: float = 1e-13, max_iter: int = 5000) -> np.ndarray:
        """Solve FK(q_0) = x_des(t_0) from the home seed, the rail placed by the null-space terms.

        Newton steps q += z + J# (s e - J z), s limiting a step to 0.2 m or rad, z the null-space
        terms over a pseudo-step h = 0.5 / (largest weight): first the posture term alone
        (z = 0.5 M (q_pref - q); weight 1 when its gain is 0), then all the loop's terms, so the
        start posture is their equilibrium and the loop does not jump off it in its first cycle.
        Each until |e| < ``tol`` and the null-space motion has settled. SolverError if out of reach.

        Free spin with ``spin_start`` (``--spin-start``): these steps solve the full 6-D pose
        R0 Rz(spin_start) (rotvec form) instead of the 5-D task, so the start posture has that spin
        about the tool axis relative to R0; the loop then goes on in the 5-D task from there.
        """
        row = _rows(np.asarray(p0)[None], np.asarray(R0)[None], np.zeros(1))[0]
        spin = self.s.spin_start if self.rows == 5 else None
        if spin is not None:  # the start solve in 6-D, onto the given spin (see the docstring)
            s_, c = (float(v) for v in sin_cos(spin))
            R_spin = np.asarray(R0) @ np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            self.rows, self.form = 6, kern.FORM_ROTVEC
            try:
                q = self._start_posture(_rows(np.asarray(p0)[None], R_spin[None], np.zeros(1))[0], p0, q_seed,
                                        tol, max_iter)
            finally:
                self.rows, self.form = 5, kern.FORM_AXIS
        else:
            q = self._start_posture(row, p0, q_seed, tol, max_iter)
        hold = None if self.rail is None else self.rail.start_target(p0)
        Jt, e = self._task(q, row)
        if not (np.all(np.isfinite(e)) and np.linalg.norm(e[:3]) < 1e-9 and np.linalg.norm(e[3:]) < 1e-9):
            pitch = math.degrees(abs(pin.rpy.matrixToRpy(np.asarray(R0))[1]))
            hint = (" - the rpy orientation error is singular at B = +-90 deg; use "
                    "--orientation-error rotvec" if self.s.orientation_error == "rpy" and abs(pitch - 90) < 1.0 else "")
            where = "" if hold is None else f" with the rail at {hold * 1000:.1f} mm ({self._rail_text()})"
            spun = "" if spin is None else f" with the spin {math.degrees(spin):g} deg (--spin-start)"
            raise SolverError(f"start pose{spun} is out of reach of the machine{where} (remaining error "
                              f"{np.linalg.norm(e[:3]) * 1000:.3f} mm, "
                              f"{math.degrees(np.linalg.norm(e[3:])):.3f} deg){hint}", line=line, t=0.0,
                              file=self.file)
        if self.rail is not None:
            self.rail.started(p0, float(q[self.rail.j]))
        self.q, self.prev_row = q, row
        self._set_state(e)
        return q

    def _start_posture(self, row: np.ndarray, p0: np.ndarray, q_seed: np.ndarray | None, tol: float,
                       max_iter: int) -> np.ndarray:
        """The Newton phases of :meth:`start` onto ``row`` (in the current task form)."""
        seed = self.m.q_home if q_seed is None else q_seed
        q = seed.astype(float).copy()
        hold = None if self.rail is None else self.rail.start_target(p0)
        if hold is not None:
            q[self.rail.j] = hold
        terms = self.s.objectives()
        posture = terms[0] if terms[0].weight > 0 else replace(terms[0], weight=1.0)
        # first the posture alone (a Newton start may land a whole turn off, where a joint-limit
        # term would push the wrong way), then, from the wrapped posture, all the loop's terms
        q = self._wrap_revolute(self._newton(q, row, (posture,), tol, max_iter, hold), seed)
        if any(t.weight > 0 for t in terms[1:]) and hold is None:
            q = self._wrap_revolute(self._newton(q, row, (posture,) + terms[1:], tol, max_iter), seed)
        return q

    def _newton(self, q: np.ndarray, row: np.ndarray, terms: tuple, tol: float, max_iter: int,
                hold: float | None = None) -> np.ndarray:
        """Newton steps with the null-space terms over a pseudo-step h = 0.5 / (largest weight);
        ``hold``: the rail stays at this value (m), the arm alone solves."""
        h = 0.5 / max(t.weight for t in terms)
        held = -1 if hold is None else self.rail.j
        P = objectives.pack(terms, self.m, held)
        winv = self.winv if hold is not None else self.winv_free
        target = math.nan if hold is None else hold
        dq = np.zeros_like(q)
        z = np.zeros_like(q)
        for _ in range(max_iter):
            Jt, e = self._task_step(q, row)
            J = self._J
            norm = max(np.linalg.norm(e[:3]), np.linalg.norm(e[3:]))
            scale = min(1.0, 0.2 / norm) if norm > 0 else 1.0
            objectives.nullspace_step(h, q, J, P, target, z)
            kern.min_norm_step(Jt, scale * e - Jt @ z, winv, 0.0, 1e-3, dq, self.rows)
            q = q + z + dq
            if not np.all(np.isfinite(q)) or (norm < tol and np.linalg.norm(z + dq) < 1e-11):
                break
        return q

    def _wrap_revolute(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """Shift revolute joints by whole turns (same pose) to the turn nearest the seed, and into
        their range when a whole turn gets them there: Newton knows nothing of 2 pi."""
        q = q.copy()
        turn = 2.0 * math.pi
        for axis in self.m.axes:
            if axis.kind != "revolute" or not np.isfinite(q[axis.q_index]):
                continue
            j = axis.q_index
            q[j] -= turn * round((q[j] - seed[j]) / turn)
            for k in (1.0, -1.0):
                if not axis.lower <= q[j] <= axis.upper and axis.lower <= q[j] - k * turn <= axis.upper:
                    q[j] -= k * turn
        return q

    def _task(self, q: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task Jacobian (program axes, the form's coordinates) and pose error at q; Pinocchio's
        world-aligned J stays in ``self._J`` (the null-space terms read it)."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, WORLD).copy()
        H = self.data.oMf[self.fid].homogeneous
        Jt, p, R, e = np.empty((6, len(q))), np.empty(3), np.empty(9), np.empty(6)
        form = self.form
        kern.task_jacobian(J, H, self.C, form, Jt, p, R)
        kern.pose_difference(row[0:3], row[3:12], p, R, form, e)
        self._J = J
        return Jt, e

    def _task_step(self, q: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`_task`, with the error in the task's coordinates (the axis form: its angular
        part on the basis of the actual tool axis, the spin component 0)."""
        Jt, e = self._task(q, row)
        if self.rows == 5:
            R = (self._R_pw @ self.data.oMf[self.fid].rotation).reshape(9)
            B = np.empty(9)
            kern.axis_basis(R, B)
            kern.to_basis(B, e)
            e[5] = 0.0
        return Jt, e

    def disturb(self, dq: np.ndarray) -> None:
        """Add a joint displacement to the current state (a fault), to watch the loop recover."""
        assert self.q is not None
        self.q = self.q + dq
        e = self._task(self.q, self.prev_row)[1]
        self.st[:6] = e  # the last sample's error is replaced, not a new sample
        if self.delay:  # history row 0 is that same sample
            self.st[6:12] = e

    def _set_state(self, e: np.ndarray) -> None:
        """A fresh loop state at rest: error e, (feedback delay) every earlier error taken as e too,
        and no null-space motion."""
        errors = np.tile(e, self.delay + 2) if self.delay else e
        self.st = np.concatenate([errors, np.zeros(self.model.nq + 2)])

    def _push_errors(self, E: np.ndarray) -> None:
        """Errors of samples just taken (rows, oldest first) become the state: the newest in st[:6],
        and, with a feedback delay D, the newest D + 1 in the history rows (newest first)."""
        self.st[:6] = E[-1]
        if self.delay:
            history = slice(6, 6 * (self.delay + 2))
            older = self.st[history].reshape(self.delay + 1, 6)[::-1]
            self.st[history] = np.concatenate([older, E])[::-1][: self.delay + 1].ravel()

    # --- the loop ----------------------------------------------------------------------------
    def run(self, chunk: SampleChunk) -> SolutionChunk:
        """Advance the loop over one chunk (the stream's first sample is the start pose, dt = 0).

        Samples of joint moves (finite rows of ``chunk.q``) are taken as they are (q = the row,
        the error measured, no CLIK step); the loop continues from the last of them.
        """
        joint = None if chunk.q is None else np.isfinite(chunk.q[:, 0])
        if self.q is None:
            if joint is not None and joint[0]:
                self.q = chunk.q[0].copy()  # type: ignore[index]
                self.prev_row = _rows(chunk.p[:1], chunk.R[:1], np.zeros(1))[0]
                self._set_state(self._task(self.q, self.prev_row)[1])
                if self.rail is not None:  # a joint-move start: the rail strategy takes over from it
                    self.rail.started(chunk.p[0], float(self.q[self.rail.j]))
            else:
                self.start(chunk.p[0], chunk.R[0], int(chunk.line[0]))
            t_before = float(chunk.t[0])
        else:  # after start() alone (a fault injected before the first chunk) the first sample's time
            t_before = float(chunk.t[0]) if self._t_last is None else self._t_last
        n, nq = len(chunk.t), self.model.nq
        S = np.empty((n + 1, 13))
        S[0] = self.prev_row
        S[1:] = _rows(chunk.p, chunk.R, np.diff(np.concatenate([[t_before], chunk.t])))
        O = np.zeros((n, nq + 10))
        G = np.full(n + 1, np.nan)  # rail targets of a prescribed strategy (row 0: unused)
        if self.rail is not None:
            G[1:] = self.rail.targets(chunk.p, chunk.t, chunk.q, chunk.line, self.file)
        q = self.q.copy()
        if joint is None or not joint.any():
            self._loop(q, S, O, G, chunk)
            if self.delay:
                self._push_errors(O[:, nq:nq + 6])
        else:
            self._loop_with_joint_moves(q, S, O, G, chunk, joint)
        self.q, self.prev_row, self._t_last = q, S[-1].copy(), float(chunk.t[-1])
        spin = None
        if self.rows == 5:  # free spin: downstream, the desired pose is the axis with the spin solved
            R_solved = self._with_solved_spin(chunk.R, O[:, :nq])
            D = np.swapaxes(chunk.R, 1, 2) @ R_solved  # a rotation about z: the spin
            spin = atan2(D[:, 1, 0], D[:, 0, 0])
            chunk = replace(chunk, R=R_solved)
        sol = SolutionChunk(chunk, O[:, :nq], O[:, nq:nq + 6], O[:, nq + 8].astype(np.int64),
                            O[:, nq + 6], O[:, nq + 7] > 0.5, O[:, nq + 9], spin=spin)
        self._check_limits(sol, S[1:, 12])
        return sol

    def _loop(self, q: np.ndarray, S: np.ndarray, O: np.ndarray, G: np.ndarray, chunk: SampleChunk,
              first: int = 0) -> None:
        """The run of samples in one compiled call (:func:`kernels.clik_loop`), or, without a
        compiled chain, :meth:`_loop_reference`.

        ``S``, ``G`` and ``O`` may be a run of the chunk starting at sample ``first`` (for messages)."""
        if self.chain is None:
            self._loop_reference(q, S, O, G, chunk, first)
            return
        i = kern.clik_loop(self.chain, q, S, self.C, O, self.st, self.P, G)
        if i >= 0:
            self._diverged(i, q, S, chunk, first)

    def _loop_reference(self, q: np.ndarray, S: np.ndarray, O: np.ndarray, G: np.ndarray,
                        chunk: SampleChunk, first: int = 0) -> None:
        """Per sample: Pinocchio's Jacobian + FK, then one compiled kernel call (the oracle)."""
        model, data, fid = self.model, self.data, self.fid
        cfj, oMf = pin.computeFrameJacobian, data.oMf
        step = kern.iteration(q, S, self.C, O, self.st, self.P, G)  # clik_iteration, arrays bound once
        n = len(O)
        k = 0
        P = self.P
        field, slot = self.clearance if self.clearance is not None else (None, None)
        while k <= n:
            J = cfj(model, data, q, fid, WORLD)
            if field is not None and k < n:  # the clearance gradient at this q, for the step into sample k
                field.write(q, P[slot])
            r = step(k, J, oMf[fid].homogeneous)
            if r < 0:
                self._diverged(k - 1, q, S, chunk, first)
            k += r

    def _loop_with_joint_moves(self, q: np.ndarray, S: np.ndarray, O: np.ndarray, G: np.ndarray,
                               chunk: SampleChunk, joint: np.ndarray) -> None:
        """Runs of CLIK samples through :meth:`_loop`; joint-move samples copied, their error measured."""
        nq, winv = self.model.nq, 1.0 / self.m.weights
        cuts = np.flatnonzero(np.diff(joint.astype(np.int8))) + 1
        for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(joint)]])):
            if not joint[a]:
                self._loop(q, S[a:b + 1], O[a:b], G[a:b + 1], chunk, int(a))
                if self.delay:
                    self._push_errors(O[a:b, nq:nq + 6])
                continue
            for k in range(a, b):
                q[:] = chunk.q[k]  # type: ignore[index]
                Jt, e = self._task(q, S[k + 1])
                O[k, :nq], O[k, nq:nq + 6] = q, e
                O[k, nq + 6] = math.sqrt(max(np.linalg.det((Jt * winv) @ Jt.T), 0.0))
                R = self.data.oMf[self.fid].rotation
                O[k, nq + 9] = np.linalg.norm(pin.log3(S[k + 1, 3:12].reshape(3, 3) @
                                                       (self._R_pw @ R).T))
            self._push_errors(O[a:b, nq:nq + 6])
            self.st[self._rate] = 0.0  # a joint move ends at rest: the null space starts from there
            self.st[self._hold] = 0.0

    def _with_solved_spin(self, R_des: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The free-spin run's desired orientations with the spin the loop chose: the actual TCP
        rotation turned by the shortest rotation that puts its z axis onto the desired axis."""
        _, R = compiled_fk(self.m).fk_batch(q)
        a, d = R[:, :, 2], R_des[:, :, 2]
        w = np.cross(a, d)
        sn = np.linalg.norm(w, axis=1)
        ang = atan2(sn, np.einsum("ij,ij->i", a, d))
        k = w / np.where(sn > 0, sn, 1.0)[:, None]
        K = skew(k)
        s_ang, c_ang = sin_cos(ang)
        turn = np.eye(3) + s_ang[:, None, None] * K + (1 - c_ang)[:, None, None] * (K @ K)
        return turn @ R

    @property
    def _R_pw(self) -> np.ndarray:
        return self.m.world_T_program.rotation.T

    def _diverged(self, i: int, q: np.ndarray, S: np.ndarray, chunk: SampleChunk, first: int = 0) -> None:
        _, e = self._task(q, S[i + 1])
        stroke = self._stroke(self.m, self.s) if self.rail is None else None
        at_end = stroke is not None and q[stroke[0]] in (stroke[1], stroke[2])
        raise SolverError(
            f"path error {np.linalg.norm(e[:3]) * 1000:.4g} mm / {math.degrees(np.linalg.norm(e[3:])):.4g} deg "
            f"exceeds the divergence bound {self.s.max_error_m * 1000:g} mm: the pose is out of reach "
            + (f"of the arm with the rail at {q[self.rail.j] * 1000:.1f} mm ({self._rail_text()}"
               f"{self.rail.ramp_text(float(chunk.t[first + i]))})"
               if self.rail is not None else
               f"of the arm with the rail at the end of its stroke, {q[stroke[0]] * 1000:.1f} mm" if at_end
               else "or too close to a singularity"),
            line=int(chunk.line[first + i]), t=float(chunk.t[first + i]), file=self.file)

    def _rail_text(self) -> str:
        return f"--rail {self.s.rail.describe()}"

    def _check_limits(self, sol: SolutionChunk, dt: np.ndarray) -> None:
        """Joint position and speed limits over the chunk; stop unless allowed.

        One compiled pass finds the first sample beyond each limit (most chunks have none, and
        then nothing else is done). Where there is one, the chunk's samples beyond that limit are
        cut into runs of consecutive samples (for the speed only samples with dt > 0 count: a
        zero-length step neither starts nor breaks a run), each run one :class:`Violation` with
        its first and its worst sample; a run that reaches the chunk's last sample stays open in
        ``self._open`` and the next chunk's run from its first sample continues it (a chunk
        without a sample beyond the limit closes it). ``sol.violations``: the runs that start
        in this chunk."""
        Q = sol.q
        prev0 = Q[0] if self.q_last is None else self.q_last
        self.q_last = Q[-1].copy()
        lo, hi, vmax = self._limits
        first = np.empty((Q.shape[1], 3), dtype=np.int64)
        kern.first_limit_hits(Q, prev0, dt, lo, hi, vmax, first)
        out: list[Violation] = []
        ch = sol.samples
        for axis in self.m.axes:
            j, s = axis.q_index, axis.scale
            for c, (kind, limit) in enumerate((("position", axis.lower), ("position", axis.upper),
                                               ("speed", axis.max_speed))):
                # output units: a position as the controller reads it, a speed's magnitude
                out_scale, out_offset = (s, 0.0) if c == 2 else (axis.sign * s, axis.offset)
                key = (j, c)
                if first[j, c] < 0:  # nothing beyond this limit here: a run open before ended
                    if key in self._open and (c < 2 or np.any(dt > 0)):
                        del self._open[key]
                    continue
                if c == 2:
                    rows = np.flatnonzero(dt > 0)  # the samples that have a speed
                    x = Q[rows, j] - np.concatenate([[prev0[j]], Q[:, j]])[rows]
                    value = np.abs(x) / dt[rows]
                    beyond, worse = value > vmax[j], value
                else:
                    rows = np.arange(len(Q))
                    value = Q[:, j]
                    beyond = value < lo[j] if c == 0 else value > hi[j]
                    worse = -value if c == 0 else value
                out.extend(self._runs(key, axis.name, kind, float(limit * out_scale + out_offset), out_scale,
                                      out_offset, rows, value, beyond, worse, ch))
        sol.violations = sorted(out, key=lambda v: (v.t, v.axis))
        stops = [v for v in sol.violations if v.kind == "position" or self.s.stop_on_speed]
        if stops and not self.s.allow_limits:
            v = stops[0]
            unit = next(a.unit for a in self.m.axes if a.name == v.axis)
            raise SolverError(v.message(unit) + " (--allow-limits reports it instead of stopping)",
                              line=v.line, t=v.t, file=self.file)

    def _runs(self, key: tuple[int, int], name: str, kind: str, limit: float, scale: float, offset: float,
              rows: np.ndarray, value: np.ndarray, beyond: np.ndarray, worse: np.ndarray,
              ch: SampleChunk) -> list[Violation]:
        """The runs of consecutive ``beyond`` entries (``rows``: their samples in the chunk,
        ``value`` SI, ``worse``: larger is further beyond the limit) as violations in output units
        (``value * scale + offset``); the first run continues the open one of ``key`` when it
        starts at the first entry, the last stays open when it ends at the last entry."""
        hit = np.flatnonzero(beyond)
        cut = np.flatnonzero(np.diff(hit) > 1)
        starts, ends = np.concatenate([[0], cut + 1]), np.concatenate([cut, [len(hit) - 1]])
        opened = self._open.pop(key, None)
        new: list[Violation] = []
        for a, b in zip(hit[starts].tolist(), hit[ends].tolist()):
            k = a + int(np.argmax(worse[a:b + 1]))
            i, ip, ie = int(rows[a]), int(rows[k]), int(rows[b])
            peak, peak_line, peak_t = float(value[k] * scale + offset), int(ch.line[ip]), float(ch.t[ip])
            if a == 0 and opened is not None:  # the run the chunk before ended with goes on
                v = opened
                if worse[k] > v.peak_worse:  # further beyond (joint space: the output's sign may flip it)
                    v.peak, v.peak_line, v.peak_t, v.peak_worse = peak, peak_line, peak_t, float(worse[k])
                v.end_t = float(ch.t[ie])
            else:
                v = Violation(name, kind, float(value[a] * scale + offset), limit, int(ch.line[i]), float(ch.t[i]),
                              peak, peak_line, peak_t, float(ch.t[ie]), float(worse[k]))
                new.append(v)
            if b == len(value) - 1:
                self._open[key] = v
        return new


def _rows(p: np.ndarray, R: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Desired rows for the kernel: p(3), R(9, row-major), dt(1)."""
    S = np.empty((len(p), 13))
    S[:, :3] = p
    S[:, 3:12] = R.reshape(len(p), 9)
    S[:, 12] = dt
    return S
