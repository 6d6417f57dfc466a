"""Compiled small-matrix arithmetic of the CLIK step (numba, cached on disk after the first run).

What the CLIK step does per IPO sample is 6x7 and 3x3 arithmetic, where numpy's per-call overhead
(about 1 us per call, some 20 calls per step) costs more than the maths. :func:`clik_iteration` does
one visit of a sample given the Jacobian and the TCP pose; :func:`clik_loop` runs a whole chunk in
one compiled call, the chain's FK and Jacobian (:mod:`redundpost.solver.chain`, built from the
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
- state ``st``: ``e(6)`` the error at the last stored sample, then, with a feedback delay of D
  cycles, ``D + 1`` more rows of 6: the errors of the samples 1, 2, ..., D + 1 places before the
  chunk's first sample (row m at ``st[6 + 6 m]``; the caller refreshes them after each chunk).
- null-space terms ``P``: :func:`redundpost.solver.objectives.pack`; held-joint targets ``G[r]``
  (m or rad, NaN: none), rows as in ``S``.
"""

from __future__ import annotations

import math

import numpy as np
from redundpost.solver.chain import _fk_jacobian, fk_work_size
from redundpost.jit import kernel
from redundpost.solver.objectives import nullspace_step

FORM_ROTVEC = 0
FORM_RPY = 1
FORM_AXIS = 2  # free spin: the 5-D task of position + tool axis (the TCP z axis)
_NC_FIXED = 6 + 9 + 3 + 7  # K, Rpw, tpw, [thr, damping_max, tol, max_it, form, max_err, nq]
# then winv(nq) delay(1)


def pack_constants(gains: np.ndarray, winv: np.ndarray, R_pw: np.ndarray, t_pw: np.ndarray,
                   threshold: float, damping_max: float, tol: float | None, max_iter: int, form: int,
                   max_error: float, delay: int = 0) -> np.ndarray:
    """Constants of a run as one vector: K(6) Rpw(9) tpw(3) thr damp tol max_it form max_err nq
    then winv(nq) delay. ``tol`` < 0 means no corrector. ``delay`` (cycles, an int >= 0) is the
    feedback delay D of :func:`clik_iteration` (0: the plain eq. 9). The null-space terms have
    their own vector (:func:`redundpost.solver.objectives.pack`)."""
    nq = len(winv)
    head = np.concatenate([gains, R_pw.reshape(9), t_pw,
                           [threshold, damping_max, -1.0 if tol is None else tol, float(max_iter),
                            float(form), max_error, float(nq)]])
    return np.concatenate([head, winv, [float(delay)]])


@kernel(inline=True)
def log3(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector w with exp(skew(w)) = R (R a 9-vector, row-major; a (3, 3) array does not type)."""
    r00, r01, r02 = R[0], R[1], R[2]
    r10, r11, r12 = R[3], R[4], R[5]
    r20, r21, r22 = R[6], R[7], R[8]
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    s2 = math.sqrt(wx * wx + wy * wy + wz * wz)  # 2 sin theta
    # atan2, not acos(c): acos loses ~1e-16 / sin(theta) near pi, which f = theta / (2 sin theta)
    # then amplifies by another 1 / sin(theta) (2.5e-8 rad wrong at pi - 1.4e-4)
    theta = math.atan2(0.5 * s2, c)
    c = min(1.0, max(-1.0, c))
    if theta < 1e-4:
        f = 0.5 * (1.0 + theta * theta / 6.0 + 7.0 * theta ** 4 / 360.0)  # theta / (2 sin theta)
        out[0], out[1], out[2] = f * wx, f * wy, f * wz
    elif theta < math.pi - 1e-4:
        f = theta / s2
        out[0], out[1], out[2] = f * wx, f * wy, f * wz
    else:  # near pi: axis from the symmetric part, c I + (1 - c) a a^T
        d = 1.0 - c
        a0 = math.sqrt(max(0.0, (r00 - c) / d))
        a1 = math.sqrt(max(0.0, (r11 - c) / d))
        a2 = math.sqrt(max(0.0, (r22 - c) / d))
        if a0 >= a1 and a0 >= a2:
            a1 = 0.5 * (r01 + r10) / (d * a0)
            a2 = 0.5 * (r02 + r20) / (d * a0)
        elif a1 >= a2:
            a0 = 0.5 * (r01 + r10) / (d * a1)
            a2 = 0.5 * (r12 + r21) / (d * a1)
        else:
            a0 = 0.5 * (r02 + r20) / (d * a2)
            a1 = 0.5 * (r12 + r21) / (d * a2)
        if a0 * wx + a1 * wy + a2 * wz < 0.0:
            a0, a1, a2 = -a0, -a1, -a2
        out[0], out[1], out[2] = theta * a0, theta * a1, theta * a2


@kernel(inline=True)
def rpy(R: np.ndarray, out: np.ndarray) -> None:
    """Roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll) (R row-major 9-vector), as Pinocchio."""
    m = math.sqrt(R[7] * R[7] + R[8] * R[8])
    p = math.atan2(-R[6], m)
    if abs(abs(p) - 0.5 * math.pi) < 1e-3:
        out[0] = 0.0
        out[2] = math.atan2(-R[1], R[4])
    else:
        out[2] = math.atan2(R[3], R[0])
        out[0] = math.atan2(R[7], R[8])
    out[1] = p


@kernel(inline=True)
def _wrap(a: float) -> float:
    """Angle to (-pi, pi]."""
    return math.pi - ((math.pi - a) % (2.0 * math.pi))


@kernel(inline=True)
def _matmul3t(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A B^T for row-major 9-vectors."""
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = A[3 * i] * B[3 * j] + A[3 * i + 1] * B[3 * j + 1] + A[3 * i + 2] * B[3 * j + 2]


@kernel
def pose_difference(pa: np.ndarray, Ra: np.ndarray, pb: np.ndarray, Rb: np.ndarray, form: int,
                    out: np.ndarray) -> None:
    """out = x_a - x_b in program axes: position (m), then log3(R_a R_b^T) (rotvec) or the wrapped
    RPY difference (rpy), rad. The one formula of both the pose error e = x_des - x_act and the
    feed-forward increment dx_des = x_des,i - x_des,i-1."""
    _pose_difference(pa, Ra, pb, Rb, form, out, np.empty(9), np.empty(3), np.empty(3))


@kernel
def _pose_difference(pa: np.ndarray, Ra: np.ndarray, pb: np.ndarray, Rb: np.ndarray, form: int,
                     out: np.ndarray, D: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    """:func:`pose_difference` with its scratch arrays given (D 9, a 3, b 3): an allocation costs
    some 40 ns, more than the rest of a rotvec difference."""
    out[0], out[1], out[2] = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
    if form == FORM_ROTVEC:
        _matmul3t(Ra, Rb, D)
        log3(D, out[3:6])
    elif form == FORM_AXIS:
        axis_rotation(Rb[2], Rb[5], Rb[8], Ra[2], Ra[5], Ra[8], out[3:6])
    else:
        rpy(Ra, a)
        rpy(Rb, b)
        for j in range(3):
            out[3 + j] = _wrap(a[j] - b[j])


@kernel(inline=True)
def axis_rotation(bx: float, by: float, bz: float, ax: float, ay: float, az: float, out: np.ndarray) -> None:
    """Rotation vector (rad) of the shortest rotation taking unit vector b onto unit vector a:
    angle atan2(|b x a|, b.a) about b x a (zero for a = b; about a vector perpendicular to b for
    a = -b)."""
    cx, cy, cz = by * az - bz * ay, bz * ax - bx * az, bx * ay - by * ax
    sn = math.sqrt(cx * cx + cy * cy + cz * cz)
    cs = bx * ax + by * ay + bz * az
    ang = math.atan2(sn, cs)
    if sn > 1e-300:
        f = ang / sn
        out[0], out[1], out[2] = cx * f, cy * f, cz * f
    elif cs > 0.0:
        out[0], out[1], out[2] = 0.0, 0.0, 0.0
    else:  # opposite: any perpendicular axis
        px, py, pz = (0.0, -bz, by) if abs(bx) < 0.9 else (-bz, 0.0, bx)
        n = math.sqrt(px * px + py * py + pz * pz)
        out[0], out[1], out[2] = math.pi * px / n, math.pi * py / n, math.pi * pz / n


@kernel(inline=True)
def axis_basis(R: np.ndarray, B: np.ndarray) -> None:
    """Rows u, v, a (9-vector) of an orthonormal basis whose third vector is the tool axis
    a = R[:, 2] (R row-major 9-vector): u is the program x axis made perpendicular to a (y where
    a is nearly x), v = a x u."""
    ax, ay, az = R[2], R[5], R[8]
    ux, uy, uz = (1.0, 0.0, 0.0) if abs(ax) < 0.9 else (0.0, 1.0, 0.0)
    d = ux * ax + uy * ay + uz * az
    ux, uy, uz = ux - d * ax, uy - d * ay, uz - d * az
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / n, uy / n, uz / n
    B[0], B[1], B[2] = ux, uy, uz
    B[3], B[4], B[5] = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
    B[6], B[7], B[8] = ax, ay, az


@kernel(inline=True)
def to_basis(B: np.ndarray, x: np.ndarray) -> None:
    """x[3:6] (program axes) -> its components on the rows of B, in place."""
    x0, x1, x2 = x[3], x[4], x[5]
    for i in range(3):
        x[3 + i] = B[3 * i] * x0 + B[3 * i + 1] * x1 + B[3 * i + 2] * x2


@kernel
def rotation_angle(des: np.ndarray, R: np.ndarray) -> float:
    """Angle (rad) of the rotation R_des R^T: |log3|, accurate for small angles too."""
    return _rotation_angle(des, R, np.empty(9), np.empty(3))


@kernel
def _rotation_angle(des: np.ndarray, R: np.ndarray, D: np.ndarray, w: np.ndarray) -> float:
    """:func:`rotation_angle` with its scratch arrays given (D 9, w 3)."""
    _matmul3t(des[3:12], R, D)
    log3(D, w)
    return math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])


@kernel
def task_jacobian(J: np.ndarray, H: np.ndarray, C: np.ndarray, form: int,
                  Jt: np.ndarray, p: np.ndarray, R: np.ndarray) -> None:
    """Jacobian and TCP pose in program axes from Pinocchio's world-aligned J and world pose H.

    rotvec: J_t = blockdiag(R_pw, R_pw) J (geometric). rpy: angular rows mapped by E(rpy)^-1 with
    omega = E(rpy) d(rpy)/dt, E = [[cy cp, -sy, 0], [sy cp, cy, 0], [-sp, 0, 1]] (J_a of the paper).
    """
    _task_jacobian(J, H, C, form, Jt, p, R, np.empty(9), np.empty(6), np.empty(3))


@kernel
def _task_jacobian(J: np.ndarray, H: np.ndarray, C: np.ndarray, form: int, Jt: np.ndarray,
                   p: np.ndarray, R: np.ndarray, B: np.ndarray, w: np.ndarray, a: np.ndarray) -> None:
    """:func:`task_jacobian` with its scratch arrays given (B 9, w 6, a 3)."""
    nq = J.shape[1]
    Rpw = C[6:15]
    for i in range(3):
        p[i] = Rpw[3 * i] * H[0, 3] + Rpw[3 * i + 1] * H[1, 3] + Rpw[3 * i + 2] * H[2, 3] + C[15 + i]
        for j in range(3):
            R[3 * i + j] = Rpw[3 * i] * H[0, j] + Rpw[3 * i + 1] * H[1, j] + Rpw[3 * i + 2] * H[2, j]
    for c in range(nq):
        for i in range(3):
            Jt[i, c] = Rpw[3 * i] * J[0, c] + Rpw[3 * i + 1] * J[1, c] + Rpw[3 * i + 2] * J[2, c]
            Jt[3 + i, c] = Rpw[3 * i] * J[3, c] + Rpw[3 * i + 1] * J[4, c] + Rpw[3 * i + 2] * J[5, c]
    if form == FORM_AXIS:
        axis_basis(R, B)
        for c in range(nq):
            w[3], w[4], w[5] = Jt[3, c], Jt[4, c], Jt[5, c]
            to_basis(B, w)
            Jt[3, c], Jt[4, c], Jt[5, c] = w[3], w[4], w[5]
    if form == FORM_RPY:
        rpy(R, a)
        sy, cy = math.sin(a[2]), math.cos(a[2])
        sp, cp = math.sin(a[1]), math.cos(a[1])
        for c in range(nq):
            wx, wy, wz = Jt[3, c], Jt[4, c], Jt[5, c]
            rr = (cy * wx + sy * wy) / cp
            Jt[3, c] = rr
            Jt[4, c] = -sy * wx + cy * wy
            Jt[5, c] = wz + sp * rr


@kernel(inline=True)
def _cholesky(A: np.ndarray, L: np.ndarray, m: int) -> bool:
    """Lower Cholesky factor of the leading m x m block of an SPD matrix; False if not positive definite."""
    for j in range(m):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, m):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    return True


@kernel
def min_norm_step(Jt: np.ndarray, v: np.ndarray, winv: np.ndarray, threshold: float,
                  damping_max: float, dq: np.ndarray, m: int = 6) -> tuple[float, bool]:
    """dq = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 v on the first ``m`` task rows (6, or 5 in the
    axis form); returns (manipulability, damped).

    manipulability = sqrt(det(J W^-1 J^T)) = prod(diag(L)); lambda = 0 unless it falls below
    ``threshold``, then lambda = damping_max (1 - (mu/threshold)^2).
    """
    return _min_norm_step(Jt, v, winv, threshold, damping_max, dq, m, np.zeros((6, 6)), np.zeros((6, 6)),
                          np.empty(6))


@kernel
def _min_norm_step(Jt: np.ndarray, v: np.ndarray, winv: np.ndarray, threshold: float,
                   damping_max: float, dq: np.ndarray, m: int, A: np.ndarray, L: np.ndarray,
                   y: np.ndarray) -> tuple[float, bool]:
    """:func:`min_norm_step` with its scratch arrays given (A, L (6, 6), y 6; every entry read is
    written first, so they need no clearing)."""
    nq = Jt.shape[1]
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for c in range(nq):
                s += Jt[i, c] * winv[c] * Jt[j, c]
            A[i, j] = s
            A[j, i] = s
    ok = _cholesky(A, L, m)
    mu = 1.0
    if ok:
        for i in range(m):
            mu *= L[i, i]
    else:
        mu = 0.0
    damped = False
    if mu < threshold or not ok:
        lam = damping_max * (1.0 - (mu / threshold) ** 2) if threshold > 0.0 else damping_max
        for i in range(m):
            A[i, i] += lam * lam
        damped = True
        if not _cholesky(A, L, m):
            for c in range(nq):
                dq[c] = math.nan
            return mu, damped
    for i in range(m):  # forward: L y' = v
        s = v[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):  # backward: L^T y = y'
        s = y[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
    for c in range(nq):
        s = 0.0
        for i in range(m):
            s += Jt[i, c] * y[i]
        dq[c] = winv[c] * s
    return mu, damped


@kernel
def clik_iteration(k: int, J: np.ndarray, H: np.ndarray, q: np.ndarray, S: np.ndarray,
                   C: np.ndarray, O: np.ndarray, st: np.ndarray, P: np.ndarray, G: np.ndarray) -> int:
    """One visit of the loop; J, H are Pinocchio's Jacobian and TCP pose at the current q.

    For k >= 1 first the error of sample k-1 is evaluated (exact mode: a corrector step
    q += J# e is taken instead and 0 returned, so the caller re-evaluates J, H and calls again);
    sample k-1 is stored. Then, for k < n, the eq. 9 step into sample k:
    q += z + J# (dx_k + dt_k K e_{k-1} - J z), z the null-space terms' sum over dt_k (or the held
    joint's move to its target G[k], :func:`redundpost.solver.objectives.nullspace_step`). Returns 1 to advance,
    0 after a corrector step, -1 if the error of sample k-1 exceeds the divergence bound (or NaN).
    """
    return _clik_visit(k, J, H, q, S, C, O, st, P, G, workspace(q.shape[0]))


@kernel(inline=True)
def workspace(nq: int) -> tuple:
    """Scratch arrays of one loop visit, allocated once per compiled loop rather than at every
    sample (some 15 allocations of ~40 ns each were half the step's time): Jt, A, L, then p, R, B,
    e, ec, dq, v, z, D, a, b, y, w and the chain's work vector (:func:`redundpost.solver.chain.fk_jacobian`)."""
    return (np.empty((6, nq)), np.zeros((6, 6)), np.zeros((6, 6)), np.empty(3), np.empty(9), np.empty(9),
            np.empty(6), np.empty(6), np.empty(nq), np.empty(6), np.empty(nq), np.empty(9), np.empty(3),
            np.empty(3), np.empty(6), np.empty(6), np.empty(fk_work_size(nq)))


@kernel(inline=True)
def _clik_visit(k: int, J: np.ndarray, H: np.ndarray, q: np.ndarray, S: np.ndarray, C: np.ndarray,
                O: np.ndarray, st: np.ndarray, P: np.ndarray, G: np.ndarray, ws: tuple) -> int:
    """:func:`clik_iteration` with the scratch arrays of :func:`workspace`."""
    Jt, A, L, p, R, B, e, ec, dq, v, z, D, a, b, y, w, _ = ws
    nq = q.shape[0]
    n = S.shape[0] - 1
    thr, damp, tol, max_it = C[18], C[19], C[20], int(C[21])
    form, max_err = int(C[22]), C[23]
    winv = C[25:25 + nq]
    delay = int(C[25 + nq])
    _task_jacobian(J, H, C, form, Jt, p, R, B, w, a)
    m = 5 if form == FORM_AXIS else 6
    if form == FORM_AXIS:
        axis_basis(R, B)
    if k >= 1:
        _pose_difference(S[k, 0:3], S[k, 3:12], p, R, form, e, D, a, b)
        ep = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
        er = e[3] * e[3] + e[4] * e[4] + e[5] * e[5]
        if not (ep <= max_err * max_err and er <= max_err * max_err):
            return -1
        row = O[k - 1]
        if tol >= 0.0 and (ep > tol * tol or er > tol * tol) and row[nq + 8] < max_it:
            for j in range(6):
                ec[j] = e[j]
            if form == FORM_AXIS:
                to_basis(B, ec)
            _min_norm_step(Jt, ec, winv, thr, damp, dq, m, A, L, y)
            for c in range(nq):
                q[c] += dq[c]
            row[nq + 8] += 1.0
            return 0
        for c in range(nq):
            row[c] = q[c]
        for j in range(6):
            row[nq + j] = e[j]
            st[j] = e[j]
        row[nq + 9] = _rotation_angle(S[k], R, D, a) if form == FORM_RPY else math.sqrt(er)
    else:
        for j in range(6):
            e[j] = st[j]
    if k == n:
        return 1
    if delay > 0:  # the error measured D cycles earlier: this chunk's output, or the history in st
        j = k - 1 - delay
        for c in range(6):
            e[c] = O[j, nq + c] if j >= 0 else st[6 + 6 * (-j - 1) + c]
    h = S[k + 1, 12]
    if h > 0.0:
        _pose_difference(S[k + 1, 0:3], S[k + 1, 3:12], S[k, 0:3], S[k, 3:12], form, v, D, a, b)
        nullspace_step(h, q, J, P, G[k + 1], z)
        for j in range(6):
            v[j] += h * C[j] * e[j]
        if form == FORM_AXIS:
            to_basis(B, v)
        for j in range(6):
            s = v[j]
            for c in range(nq):
                s -= Jt[j, c] * z[c]
            v[j] = s
        mu, damped = _min_norm_step(Jt, v, winv, thr, damp, dq, m, A, L, y)
        for c in range(nq):
            q[c] += z[c] + dq[c]
        O[k, nq + 7] = 1.0 if damped else 0.0
    else:
        for j in range(6):
            v[j] = 0.0
        mu, damped = _min_norm_step(Jt, v, winv, thr, damp, dq, m, A, L, y)
    O[k, nq + 6] = mu
    return 1


@kernel
def clik_loop(K: np.ndarray, q: np.ndarray, S: np.ndarray, C: np.ndarray, O: np.ndarray,
              st: np.ndarray, P: np.ndarray, G: np.ndarray) -> int:
    """The whole loop over a run of samples in one compiled call: at each visit the chain's FK and
    Jacobian (:func:`redundpost.solver.chain.fk_jacobian`, packed chain ``K``) then
    :func:`clik_iteration`, exactly the visits the per-sample reference loop makes with Pinocchio's
    J and pose (corrector re-visits included). Returns -1 when every sample was taken, else the
    index i >= 0 of the sample whose error exceeded the divergence bound (q then is the state the
    error was measured at)."""
    n = O.shape[0]
    J = np.empty((6, q.shape[0]))
    H = np.empty((4, 4))
    ws = workspace(q.shape[0])
    W = ws[16]
    k = 0
    while k <= n:
        _fk_jacobian(K, q, H, J, True, W)
        r = _clik_visit(k, J, H, q, S, C, O, st, P, G, ws)
        if r < 0:
            return k - 1
        k += r
    return -1


@kernel
def first_limit_hits(Q: np.ndarray, prev0: np.ndarray, dt: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     vmax: np.ndarray, first: np.ndarray) -> None:
    """first[j] = the first row of Q (n, nq) below lo[j], above hi[j], and moving faster than
    vmax[j] (|q_i - q_{i-1}| / dt_i, q_{-1} = prev0; rows with dt_i <= 0 never), -1 where none."""
    n, nq = Q.shape
    for j in range(nq):
        first[j, 0] = -1
        first[j, 1] = -1
        first[j, 2] = -1
        for i in range(n):
            x = Q[i, j]
            if first[j, 0] < 0 and x < lo[j]:
                first[j, 0] = i
            if first[j, 1] < 0 and x > hi[j]:
                first[j, 1] = i
            if first[j, 2] < 0 and dt[i] > 0.0:
                before = Q[i - 1, j] if i > 0 else prev0[j]
                if abs(x - before) / dt[i] > vmax[j]:
                    first[j, 2] = i
