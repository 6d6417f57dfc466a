"""The CLIK step's small-matrix arithmetic, compiled (C, ``redundpost/native/clik.c``).

What the CLIK step does per IPO sample is 6x7 and 3x3 arithmetic, where numpy's per-call overhead
(about 1 us per call, some 20 calls per step) costs more than the maths, so it is C (built at
install time, :mod:`redundpost.native`); the functions here are thin ctypes wrappers. :func:`clik_iteration` does
one visit of a sample given the Jacobian and the TCP pose; :func:`clik_loop` runs a whole chunk in
one compiled call, the chain's FK and Jacobian (:mod:`redundpost.machine.chain`, built from the
Pinocchio model) computed inside it. The per-sample reference loop of :mod:`redundpost.solver.clik`
calls :func:`clik_iteration` with Pinocchio's J and pose instead (the tests' oracle, and the path
for models that are not a plain serial chain).

Layouts (all float64):

- desired rows ``S[r]`` (program frame): ``p(3) R(9, row-major) dt(1)``; row 0 is the sample before
  the chunk, rows 1..n the chunk's samples; ``dt`` of row r is t_r - t_{r-1} (s).
- constants ``C``: see :func:`pack_constants`.
- outputs ``O[i]``: ``q(nq) e(6) manipulability damped iterations angle`` (angle: |log3(R_des R^T)|;
  in the axis form the tool-axis angle).

The axis form (``FORM_AXIS``, free spin about the tool axis: a 5-D task, r = 7 - 5 = 2) uses the
geometric Jacobian with its angular rows in the basis ``(u, v, a)`` of the actual tool axis ``a``
(the TCP frame's z axis; u, v perpendicular to it) and solves on the first 5 rows only: the spin
row is free. Its orientation error is the rotation taking the actual axis onto the desired one,
``w = angle(a, d) (a x d) / |a x d|`` (program axes, no component about ``a`` by construction);
the feed-forward term is the rotation of the desired axis from one sample to the next. The gains
K_phi, K_theta, K_psi act on w's program-axis components, as in the rotvec form.
- state ``st`` (:func:`state_size`): ``e(6)`` the error at the last stored sample, then, with a
  feedback delay of D cycles, ``D + 1`` more rows of 6: the errors of the samples 1, 2, ..., D + 1
  places before the chunk's first sample (row m at ``st[6 + 6 m]``; the caller refreshes them
  after each chunk); then ``rate(nq)``, the null-space joint rate of the last step (per second of
  its null-space step ``hn``, :func:`pack_constants`' ``path_speeds``; 0 at rest), from which the
  next step's may differ by its share of the axis' acceleration; then ``hold(2)``: 1 where the
  last step held the stroke's joint (``pack_constants``' ``stroke``) at its braking step, else 0,
  and that joint's last step (m), from which a step after a hold may differ by its deceleration
  times hn^2.
- null-space terms ``P``: :func:`redundpost.solver.objectives.pack`; held-joint targets ``G[r]``
  (m or rad, NaN: none), rows as in ``S``.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from redundpost import native

F64, I64, INT, DOUBLE = native.F64, native.I64, native.INT, native.DOUBLE

FORM_ROTVEC = 0
FORM_RPY = 1
FORM_AXIS = 2  # free spin: the 5-D task of position + tool axis (the TCP z axis)
_NC_FIXED = 6 + 9 + 3 + 7  # K, Rpw, tpw, [thr, damping_max, tol, max_it, form, max_err, nq]
# then winv(nq) delay(1) nullspace_acc(nq) nullspace_speed(nq) stroke(4) path_speeds(2)


def pack_constants(gains: np.ndarray, winv: np.ndarray, R_pw: np.ndarray, t_pw: np.ndarray,
                   threshold: float, damping_max: float, tol: float | None, max_iter: int, form: int,
                   max_error: float, delay: int = 0, nullspace_acc: np.ndarray | None = None,
                   nullspace_speed: np.ndarray | None = None,
                   stroke: tuple[int, float, float, float] | None = None,
                   path_speeds: tuple[float, float] | None = None) -> np.ndarray:
    """Constants of a run as one vector: K(6) Rpw(9) tpw(3) thr damp tol max_it form max_err nq
    then winv(nq) delay nullspace_acc(nq) nullspace_speed(nq). ``tol`` < 0 means no corrector.
    ``delay`` (cycles, an int >= 0) is the feedback delay D of :func:`clik_iteration` (0: the plain
    eq. 9). ``nullspace_acc``, ``nullspace_speed``: per joint the acceleration (m/s^2, rad/s^2) and
    speed (m/s, rad/s) the null-space motion may use (None: unbounded). ``stroke``: (joint index,
    lower, upper, deceleration m/s^2) of a joint the step keeps within its range by braking it
    before an end and holding it there while the task would push it beyond (the rail under
    ``--rail auto``; None: no joint). ``path_speeds``: (v_ref m/s, w_ref rad/s), the null-space
    terms per unit of path length: a step's null-space part (the terms, the share of the limits
    and the stroke's braking) is taken over ``hn = hypot(|dp| / v_ref, |dtheta| / w_ref)``, dp and
    dtheta the desired pose's change over the step, in place of its duration, so the joint path
    does not depend on the feed (None: per second, hn = dt). The null-space terms have their own
    vector (:func:`redundpost.solver.objectives.pack`)."""
    nq = len(winv)
    head = np.concatenate([gains, R_pw.reshape(9), t_pw,
                           [threshold, damping_max, -1.0 if tol is None else tol, float(max_iter),
                            float(form), max_error, float(nq)]])
    unbounded = np.full(nq, np.inf)
    acc = unbounded if nullspace_acc is None else np.asarray(nullspace_acc, dtype=float)
    speed = unbounded if nullspace_speed is None else np.asarray(nullspace_speed, dtype=float)
    _need(acc.shape == (nq,) and speed.shape == (nq,) and bool(np.all(acc > 0)) and bool(np.all(speed > 0)),
          "pack_constants: nullspace_acc and nullspace_speed: nq values > 0")
    j, lo, hi, dec = (-1, 0.0, 0.0, 0.0) if stroke is None else stroke
    _need(stroke is None or (0 <= j < nq and lo <= hi and dec > 0), "pack_constants: stroke (j, lo <= hi, deceleration > 0)")
    v_ref, w_ref = (0.0, 0.0) if path_speeds is None else (float(path_speeds[0]), float(path_speeds[1]))
    _need(path_speeds is None or (math.isfinite(v_ref) and math.isfinite(w_ref) and v_ref > 0 and w_ref > 0),
          "pack_constants: path_speeds (v_ref > 0, w_ref > 0)")
    return np.concatenate([head, winv, [float(delay)], acc, speed, [float(j), lo, hi, dec, v_ref, w_ref]])


def state_size(nq: int, delay: int) -> int:
    """Length of the loop state ``st`` (module docstring) for nq joints and a feedback delay (cycles)."""
    return (6 * (delay + 2) if delay else 6) + nq + 2


def _f64(a) -> np.ndarray:
    """An input as a C-contiguous float64 array (no copy when it is one already)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def _need(ok: bool, what: str) -> None:
    if not ok:
        raise ValueError(f"redundpost.solver.kernels: {what}")


_log3 = native.function("rp_log3", None, F64, F64)
_rpy = native.function("rp_rpy", None, F64, F64)
_axis_rotation = native.function("rp_axis_rotation", None, *[DOUBLE] * 6, F64)
_axis_basis = native.function("rp_axis_basis", None, F64, F64)
_to_basis = native.function("rp_to_basis", None, F64, F64)
_pose_difference = native.function("rp_pose_difference", None, F64, F64, F64, F64, INT, F64)
_rotation_angle = native.function("rp_rotation_angle", DOUBLE, F64, F64)
_task_jacobian = native.function("rp_task_jacobian", None, F64, INT, F64, F64, INT, F64, F64, F64)
_min_norm_step = native.function("rp_min_norm_step", DOUBLE, F64, INT, F64, F64, DOUBLE, DOUBLE, F64, INT,
                                 ctypes.POINTER(ctypes.c_int64))
# the reference loop's step: the run's arrays bound once by address (iteration), J and H per call
_ad, PTR = native.address, native.PTR
_clik_iteration = native.function("rp_clik_iteration", INT, INT, PTR, PTR, PTR, INT, PTR, INT, PTR, PTR, PTR, PTR,
                                  PTR)
_clik_loop = native.function("rp_clik_loop", INT, F64, F64, INT, F64, INT, F64, F64, F64, F64, F64)
_first_limit_hits = native.function("rp_first_limit_hits", None, F64, INT, INT, F64, F64, F64, F64, F64, I64)


def log3(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector w with exp(skew(w)) = R (R a 9-vector, row-major); out (3).

    atan2, not acos(c), for the angle: acos loses ~1e-16 / sin(theta) near pi, which
    f = theta / (2 sin theta) then amplifies by another 1 / sin(theta) (2.5e-8 rad wrong at
    pi - 1.4e-4); near pi the axis comes from the symmetric part, c I + (1 - c) a a^T."""
    R = _f64(R)
    _need(R.size == 9 and out.size >= 3, "log3: R 9, out 3")
    _log3(R, out)


def rpy(R: np.ndarray, out: np.ndarray) -> None:
    """Roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll) (R row-major 9-vector), as Pinocchio."""
    R = _f64(R)
    _need(R.size == 9 and out.size >= 3, "rpy: R 9, out 3")
    _rpy(R, out)


def pose_difference(pa: np.ndarray, Ra: np.ndarray, pb: np.ndarray, Rb: np.ndarray, form: int,
                    out: np.ndarray) -> None:
    """out = x_a - x_b in program axes: position (m), then log3(R_a R_b^T) (rotvec), the rotation
    taking b's tool axis onto a's (axis) or the wrapped RPY difference (rpy), rad. The one formula
    of both the pose error e = x_des - x_act and the feed-forward increment dx_des = x_des,i - x_des,i-1."""
    pa, Ra, pb, Rb = _f64(pa), _f64(Ra), _f64(pb), _f64(Rb)
    _need(pa.size >= 3 and pb.size >= 3 and Ra.size >= 9 and Rb.size >= 9 and out.size >= 6,
          "pose_difference: p 3, R 9, out 6")
    _pose_difference(pa, Ra, pb, Rb, int(form), out)


def axis_rotation(bx: float, by: float, bz: float, ax: float, ay: float, az: float, out: np.ndarray) -> None:
    """Rotation vector (rad) of the shortest rotation taking unit vector b onto unit vector a:
    angle atan2(|b x a|, b.a) about b x a (zero for a = b; about a vector perpendicular to b for
    a = -b)."""
    _need(out.size >= 3, "axis_rotation: out needs 3 entries")
    _axis_rotation(bx, by, bz, ax, ay, az, out)


def axis_basis(R: np.ndarray, B: np.ndarray) -> None:
    """Rows u, v, a (9-vector) of an orthonormal basis whose third vector is the tool axis
    a = R[:, 2] (R row-major 9-vector): u is the program x axis made perpendicular to a (y where
    a is nearly x), v = a x u."""
    R = _f64(R)
    _need(R.size == 9 and B.size >= 9, "axis_basis: R 9, B 9")
    _axis_basis(R, B)


def to_basis(B: np.ndarray, x: np.ndarray) -> None:
    """x[3:6] (program axes) -> its components on the rows of B, in place."""
    B = _f64(B)
    _need(B.size == 9 and x.size >= 6, "to_basis: B 9, x 6")
    _to_basis(B, x)


def rotation_angle(des: np.ndarray, R: np.ndarray) -> float:
    """Angle (rad) of the rotation R_des R^T (R_des = des[3:12], a desired row): |log3|, accurate
    for small angles too."""
    des, R = _f64(des), _f64(R)
    _need(des.size >= 12 and R.size == 9, "rotation_angle: des 12, R 9")
    return _rotation_angle(des, R)


def task_jacobian(J: np.ndarray, H: np.ndarray, C: np.ndarray, form: int,
                  Jt: np.ndarray, p: np.ndarray, R: np.ndarray) -> None:
    """Jacobian and TCP pose in program axes from Pinocchio's world-aligned J and world pose H.

    rotvec: J_t = blockdiag(R_pw, R_pw) J (geometric). rpy: angular rows mapped by E(rpy)^-1 with
    omega = E(rpy) d(rpy)/dt, E = [[cy cp, -sy, 0], [sy cp, cy, 0], [-sp, 0, 1]] (J_a of the paper).
    axis: the angular rows on the basis of :func:`axis_basis`.
    """
    J, H, C = _f64(J), _f64(H), _f64(C)
    nq = J.shape[1]
    _need(J.shape == (6, nq) and H.shape == (4, 4) and Jt.shape == (6, nq) and p.size >= 3 and R.size >= 9
          and C.size >= 18, "task_jacobian: J, Jt (6, nq), H (4, 4), C of pack_constants, p 3, R 9")
    _task_jacobian(J, nq, H, C, int(form), Jt, p, R)


def min_norm_step(Jt: np.ndarray, v: np.ndarray, winv: np.ndarray, threshold: float,
                  damping_max: float, dq: np.ndarray, m: int = 6) -> tuple[float, bool]:
    """dq = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 v on the first ``m`` task rows (6, or 5 in the
    axis form); returns (manipulability, damped).

    manipulability = sqrt(det(J W^-1 J^T)) = prod(diag(L)) (L the Cholesky factor); lambda = 0 unless
    it falls below ``threshold``, then lambda = damping_max (1 - (mu/threshold)^2).
    """
    Jt, v, winv = _f64(Jt), _f64(v), _f64(winv)
    nq = Jt.shape[1]
    _need(Jt.ndim == 2 and Jt.shape[0] >= m and 1 <= m <= 6 and v.size >= m and winv.size >= nq and dq.size >= nq,
          "min_norm_step: Jt (>= m, nq), v m, winv nq, dq nq")
    damped = ctypes.c_int64(0)
    mu = _min_norm_step(Jt, nq, v, winv, threshold, damping_max, dq, int(m), ctypes.byref(damped))
    return mu, bool(damped.value)


def _check_loop(q: np.ndarray, S: np.ndarray, C: np.ndarray, O: np.ndarray, st: np.ndarray, P: np.ndarray,
                G: np.ndarray) -> tuple[int, int]:
    """(nq, n) of a loop's arrays, after checking their shapes (the layouts of the module docstring)."""
    nq, n = q.shape[0], O.shape[0]
    delay = int(C[_NC_FIXED + nq]) if C.size > _NC_FIXED + nq else -1
    _need(q.ndim == 1 and S.shape == (n + 1, 13) and O.shape == (n, nq + 10) and G.size >= n + 1
          and C.size == _NC_FIXED + 3 * nq + 7 and int(C[24]) == nq and delay >= 0
          and st.size >= state_size(nq, delay) and P.size >= 2,
          "loop arrays: q (nq), S (n + 1, 13), O (n, nq + 10), G n + 1, C of pack_constants, st, P")
    return nq, n


def iteration(q: np.ndarray, S: np.ndarray, C: np.ndarray, O: np.ndarray, st: np.ndarray, P: np.ndarray,
              G: np.ndarray):
    """``step(k, J, H)`` = :func:`clik_iteration` ``(k, J, H, q, S, C, O, st, P, G)`` with these arrays
    checked once (they are the same for every visit of a run; the per-sample reference loop calls
    ``step`` once per visit, so it pays ctypes' argument conversion for J and H only)."""
    nq, n = _check_loop(q, S, C, O, st, P, G)
    pq, pS, pC, pO, pst, pP, pG = (_ad(a, out) for a, out in ((q, True), (S, False), (C, False), (O, True),
                                                             (st, True), (P, False), (G, False)))
    keep = (q, S, C, O, st, P, G)  # the step holds them while it may be called
    raw = _clik_iteration

    shape_J, shape_H = (6, nq), (4, 4)

    def step(k: int, J: np.ndarray, H: np.ndarray) -> int:
        try:
            pJ, pH = _ad(J), _ad(H)
        except TypeError:  # not C-contiguous float64 (Pinocchio's are): a converted copy
            J, H = _f64(J), _f64(H)
            pJ, pH = _ad(J), _ad(H)
        if J.shape != shape_J or H.shape != shape_H or not 0 <= k <= n:
            raise ValueError("redundpost.solver.kernels: clik_iteration: J (6, nq), H (4, 4), k 0..n")
        return raw(k, pJ, pH, pq, nq, pS, n, pC, pO, pst, pP, pG)

    step.arrays = keep  # type: ignore[attr-defined]
    return step


def clik_iteration(k: int, J: np.ndarray, H: np.ndarray, q: np.ndarray, S: np.ndarray,
                   C: np.ndarray, O: np.ndarray, st: np.ndarray, P: np.ndarray, G: np.ndarray) -> int:
    """One visit of the loop; J, H are Pinocchio's Jacobian and TCP pose at the current q.

    For k >= 1 first the error of sample k-1 is evaluated (exact mode: a corrector step
    q += J# e is taken instead and 0 returned, so the caller re-evaluates J, H and calls again);
    sample k-1 is stored. Then, for k < n, the eq. 9 step into sample k:
    q += z + J# (dx_k + dt_k K e_{k-1} - J z), z the null-space terms' sum over dt_k (or the held
    joint's move to its target G[k], :func:`redundpost.solver.objectives.nullspace_step`). Returns 1 to advance,
    0 after a corrector step, -1 if the error of sample k-1 exceeds the divergence bound (or NaN).
    With a feedback delay D the step uses the error of sample k-1-D (this chunk's output, or the
    history in ``st``). ``q``, ``S``, ``C``, ``O``, ``st``, ``P``, ``G``: C-contiguous float64.
    """
    return iteration(q, S, C, O, st, P, G)(k, J, H)


def clik_loop(K: np.ndarray, q: np.ndarray, S: np.ndarray, C: np.ndarray, O: np.ndarray,
              st: np.ndarray, P: np.ndarray, G: np.ndarray) -> int:
    """The whole loop over a run of samples in one compiled call: at each visit the chain's FK and
    Jacobian (:func:`redundpost.machine.chain.fk_jacobian`, packed chain ``K``) then
    :func:`clik_iteration`, exactly the visits the per-sample reference loop makes with Pinocchio's
    J and pose (corrector re-visits included). Returns -1 when every sample was taken, else the
    index i >= 0 of the sample whose error exceeded the divergence bound (q then is the state the
    error was measured at). One ctypes call per run: the arrays are passed once per chunk."""
    nq, n = _check_loop(q, S, C, O, st, P, G)
    _need(int(K[0]) == nq and K.size == 2 + 16 * nq + 12, "clik_loop: K is not a chain of nq joints")
    return _clik_loop(K, q, nq, S, n, C, O, st, P, G)


def first_limit_hits(Q: np.ndarray, prev0: np.ndarray, dt: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     vmax: np.ndarray, first: np.ndarray) -> None:
    """first[j] = the first row of Q (n, nq) below lo[j], above hi[j], and moving faster than
    vmax[j] (|q_i - q_{i-1}| / dt_i, q_{-1} = prev0; rows with dt_i <= 0 never), -1 where none.
    ``first``: (nq, 3) int64. One call per chunk."""
    Q = _f64(Q)
    n, nq = Q.shape
    prev0, dt, lo, hi, vmax = (_f64(a) for a in (prev0, dt, lo, hi, vmax))
    _need(prev0.size == nq and dt.size >= n and lo.size == nq and hi.size == nq and vmax.size == nq
          and first.shape == (nq, 3), "first_limit_hits: Q (n, nq), dt n, prev0/lo/hi/vmax nq, first (nq, 3)")
    _first_limit_hits(Q, n, nq, prev0, dt, lo, hi, vmax, first)
