"""The machine's serial chain as numbers, and its forward kinematics and Jacobian compiled (numba).

Pinocchio stays the model: :func:`build_chain` reads the joint placements, joint types and axes
and the TCP frame out of the loaded Pinocchio model once, at load time, and packs them into one
float64 vector; the compiled :func:`fk_jacobian` then gives what ``pin.computeFrameJacobian(...,
LOCAL_WORLD_ALIGNED)`` and ``data.oMf[tcp]`` give, inside other compiled code (the CLIK loop of
:mod:`redundpost.solver.clik`, the batch FK of the emitted check), with no Python call per sample.
The tests compare both with Pinocchio on random configurations of every built-in machine
(``tests/test_chain.py``, <= 1e-12).

Kinematics (Pinocchio's conventions, world = the URDF root; SE3 products ``R = R1 R2``,
``p = p1 + R1 p2``):

    oMi_j = oMi_{j-1} * X_j * M_j(q_j)        (X_j the joint placement in its parent, oMi_0 = I)
    oMf   = oMi_f * X_f                        (f the TCP frame's parent joint, X_f its placement)

``M_j``: a revolute joint about unit axis a is the rotation by q_j about a (Rodrigues, the
aligned axes x, y, z written out exactly as Pinocchio's RX/RY/RZ do), a prismatic one the
translation q_j a. Jacobian columns (world axes, velocity of the TCP point, Pinocchio's
LOCAL_WORLD_ALIGNED), with ``w_j = R_j a`` the joint's world axis and ``p_j`` its origin:
revolute ``[w_j x (p_f - p_j) ; w_j]``, prismatic ``[w_j ; 0]``; joints after f give zero
columns. The products are written in the order Pinocchio 3 evaluates them, so on the built-in
machines the pose comes out bit for bit equal to Pinocchio's and the Jacobian too (measured on
random configurations; the tests only require 1e-12).

Chains this module takes: one degree of freedom per joint (``nq == nv == njoints - 1``), joints
numbered from the base (``parents[j] == j - 1``, ``idx_q == j - 1``), each of type RX, RY, RZ,
RevoluteUnaligned, PX, PY, PZ or PrismaticUnaligned (every built-in machine). For any other
model :func:`build_chain` returns None and the callers use Pinocchio per sample (the reference
path), which is slower but the same maths.

Packed layout ``K``: ``nj, f`` then per joint ``kind, a(3), X.R(9, row-major), X.p(3)`` (16
numbers), then ``X_f.R(9) X_f.p(3)``. Kinds: 0..2 revolute about x, y, z; 3 revolute about a;
4..6 prismatic along x, y, z; 7 prismatic along a.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from redundpost.jit import kernel

_KINDS = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelRevoluteUnaligned": 3,
          "JointModelPX": 4, "JointModelPY": 5, "JointModelPZ": 6, "JointModelPrismaticUnaligned": 7}
_AXES = {0: (1.0, 0.0, 0.0), 1: (0.0, 1.0, 0.0), 2: (0.0, 0.0, 1.0)}
_PER_JOINT = 16


def build_chain(model: pin.Model, fid: int) -> np.ndarray | None:
    """The packed chain (module docstring) of ``model`` up to frame ``fid``, or None where the model
    is not a chain this module takes (then the caller keeps Pinocchio per sample)."""
    nj = model.njoints - 1
    if nj < 1 or model.nq != nj or model.nv != nj:
        return None
    parts: list[float] = [float(nj), float(model.frames[fid].parentJoint)]
    for j in range(1, nj + 1):
        joint = model.joints[j]
        kind = _KINDS.get(joint.shortname())
        if kind is None or model.parents[j] != j - 1 or joint.idx_q != j - 1 or joint.nq != 1:
            return None
        if kind in (3, 7):
            axis = tuple(float(a) for a in joint.extract().axis)
        else:
            axis = _AXES[kind % 4]
        X = model.jointPlacements[j]
        parts += [float(kind), *axis, *X.rotation.reshape(9), *X.translation]
    Xf = model.frames[fid].placement
    parts += [*Xf.rotation.reshape(9), *Xf.translation]
    return np.array(parts)


@kernel(inline=True)
def _compose(A: np.ndarray, iR: int, ip: int, B: np.ndarray, jR: int, jp: int, O: np.ndarray, oR: int,
             op: int) -> None:
    """(R, p) at offsets oR, op of O = (A[iR:iR+9], A[ip:ip+3]) * (B[jR:jR+9], B[jp:jp+3]): SE3
    product on row-major 9-vectors, R = R_A R_B, p = p_A + R_A p_B (the output must not overlap the
    inputs). Offsets, not slices: a slice costs numba a reference count per call, which was most of
    the chain's time."""
    for i in range(3):
        a0, a1, a2 = A[iR + 3 * i], A[iR + 3 * i + 1], A[iR + 3 * i + 2]
        for j in range(3):
            O[oR + 3 * i + j] = a0 * B[jR + j] + a1 * B[jR + 3 + j] + a2 * B[jR + 6 + j]
        O[op + i] = A[ip + i] + (a0 * B[jp] + a1 * B[jp + 1] + a2 * B[jp + 2])


@kernel(inline=True)
def _joint_motion(kind: int, ax: float, ay: float, az: float, qj: float, W: np.ndarray, oR: int,
                  op: int) -> None:
    """M_j(q_j) of the module docstring as (R, p) at offsets oR, op of W."""
    W[op], W[op + 1], W[op + 2] = 0.0, 0.0, 0.0
    if kind >= 4:
        for i in range(9):
            W[oR + i] = 0.0
        W[oR], W[oR + 4], W[oR + 8] = 1.0, 1.0, 1.0
        W[op], W[op + 1], W[op + 2] = qj * ax, qj * ay, qj * az
        return
    s, c = math.sin(qj), math.cos(qj)
    if kind == 0:
        W[oR], W[oR + 1], W[oR + 2] = 1.0, 0.0, 0.0
        W[oR + 3], W[oR + 4], W[oR + 5] = 0.0, c, -s
        W[oR + 6], W[oR + 7], W[oR + 8] = 0.0, s, c
    elif kind == 1:
        W[oR], W[oR + 1], W[oR + 2] = c, 0.0, s
        W[oR + 3], W[oR + 4], W[oR + 5] = 0.0, 1.0, 0.0
        W[oR + 6], W[oR + 7], W[oR + 8] = -s, 0.0, c
    elif kind == 2:
        W[oR], W[oR + 1], W[oR + 2] = c, -s, 0.0
        W[oR + 3], W[oR + 4], W[oR + 5] = s, c, 0.0
        W[oR + 6], W[oR + 7], W[oR + 8] = 0.0, 0.0, 1.0
    else:  # Rodrigues as Pinocchio's toRotationMatrix(axis, cos, sin)
        c1 = 1.0 - c
        W[oR] = c1 * (ax * ax) + c
        W[oR + 4] = c1 * (ay * ay) + c
        W[oR + 8] = c1 * (az * az) + c
        t, u = c1 * ax * ay, s * az
        W[oR + 1], W[oR + 3] = t - u, t + u
        t, u = c1 * ax * az, s * ay
        W[oR + 2], W[oR + 6] = t + u, t - u
        t, u = c1 * ay * az, s * ax
        W[oR + 5], W[oR + 7] = t - u, t + u


@kernel(inline=True)
def fk_jacobian(K: np.ndarray, q: np.ndarray, H: np.ndarray, J: np.ndarray, want_jacobian: bool) -> None:
    """H (4, 4) = the TCP's world pose oMf, and (``want_jacobian``) J (6, nq) its world-aligned
    Jacobian (module docstring), at joint values q."""
    _fk_jacobian(K, q, H, J, want_jacobian, np.empty(fk_work_size(int(K[0]))))


@kernel
def fk_work_size(nj: int) -> int:
    """Length of the work vector of :func:`_fk_jacobian` for a chain of nj joints."""
    return 12 * (nj + 1) + 36


@kernel
def _fk_jacobian(K: np.ndarray, q: np.ndarray, H: np.ndarray, J: np.ndarray, want_jacobian: bool,
                 W: np.ndarray) -> None:
    """:func:`fk_jacobian` with its work vector given (length :func:`fk_work_size`): world R of
    each joint frame (9 per joint, entry 0 the universe I), then their world p (3 each), then M_j
    (12), X_j M_j (12) and the TCP's oMf (12)."""
    nj, f = int(K[0]), int(K[1])
    P0 = 9 * (nj + 1)
    M, L, F = 12 * (nj + 1), 12 * (nj + 1) + 12, 12 * (nj + 1) + 24
    for i in range(9):
        W[i] = 0.0
    W[0], W[4], W[8] = 1.0, 1.0, 1.0
    W[P0], W[P0 + 1], W[P0 + 2] = 0.0, 0.0, 0.0
    for j in range(1, f + 1):
        b = 2 + _PER_JOINT * (j - 1)
        _joint_motion(int(K[b]), K[b + 1], K[b + 2], K[b + 3], q[j - 1], W, M, M + 9)
        _compose(K, b + 4, b + 13, W, M, M + 9, W, L, L + 9)  # liMi = X_j M_j
        _compose(W, 9 * (j - 1), P0 + 3 * (j - 1), W, L, L + 9, W, 9 * j, P0 + 3 * j)  # oMi
    b = 2 + _PER_JOINT * nj
    _compose(W, 9 * f, P0 + 3 * f, K, b, b + 9, W, F, F + 9)
    for i in range(3):
        for c in range(3):
            H[i, c] = W[F + 3 * i + c]
        H[i, 3] = W[F + 9 + i]
        H[3, i] = 0.0
    H[3, 3] = 1.0
    if not want_jacobian:
        return
    pfx, pfy, pfz = W[F + 9], W[F + 10], W[F + 11]
    for j in range(1, nj + 1):
        c = j - 1
        if j > f:
            for i in range(6):
                J[i, c] = 0.0
            continue
        b = 2 + _PER_JOINT * (j - 1)
        kind = int(K[b])
        ax, ay, az = K[b + 1], K[b + 2], K[b + 3]
        r = 9 * j  # the joint frame after M_j (whose axis M_j leaves unchanged)
        wx = W[r] * ax + W[r + 1] * ay + W[r + 2] * az
        wy = W[r + 3] * ax + W[r + 4] * ay + W[r + 5] * az
        wz = W[r + 6] * ax + W[r + 7] * ay + W[r + 8] * az
        if kind >= 4:
            J[0, c], J[1, c], J[2, c] = wx, wy, wz
            J[3, c], J[4, c], J[5, c] = 0.0, 0.0, 0.0
        else:
            o = P0 + 3 * j
            dx, dy, dz = pfx - W[o], pfy - W[o + 1], pfz - W[o + 2]
            J[0, c] = wy * dz - wz * dy  # w_j x (p_f - p_j)
            J[1, c] = wz * dx - wx * dz
            J[2, c] = wx * dy - wy * dx
            J[3, c], J[4, c], J[5, c] = wx, wy, wz


@kernel
def fk_program(K: np.ndarray, Q: np.ndarray, Rpw: np.ndarray, tpw: np.ndarray, P: np.ndarray,
               R: np.ndarray) -> None:
    """TCP poses in the program frame for joint vectors Q (n, nq): P (n, 3) m, R (n, 3, 3);
    ``Rpw``, ``tpw`` the program frame's pose in the world inverted (program_T_world)."""
    H = np.empty((4, 4))
    J = np.empty((6, Q.shape[1]))
    W = np.empty(fk_work_size(int(K[0])))
    for k in range(Q.shape[0]):
        _fk_jacobian(K, Q[k], H, J, False, W)
        for i in range(3):
            P[k, i] = (H[0, 3] * Rpw[i, 0] + H[1, 3] * Rpw[i, 1] + H[2, 3] * Rpw[i, 2]) + tpw[i]
            for c in range(3):
                R[k, i, c] = Rpw[i, 0] * H[0, c] + Rpw[i, 1] * H[1, c] + Rpw[i, 2] * H[2, c]


class CompiledFK:
    """The compiled chain of one machine (its TCP and program frame as loaded): ``fk_batch`` with
    the signature and results of :meth:`redundpost.machine.model.Machine.fk_batch` (to rounding),
    ``chain`` the packed vector, or None where the model is not a chain this module takes
    (``fk_batch`` then is the machine's own, Pinocchio per sample)."""

    def __init__(self, machine) -> None:  # machine: redundpost.machine.model.Machine
        self.machine = machine
        self.chain = build_chain(machine.model, machine.tcp_fid)
        pTw = machine.world_T_program.inverse()
        self._Rpw, self._tpw = np.ascontiguousarray(pTw.rotation), np.ascontiguousarray(pTw.translation)

    def fk_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP poses in the program frame for joint vectors Q (n, nq): (n, 3) m, (n, 3, 3)."""
        if self.chain is None:
            return self.machine.fk_batch(Q)
        Q = np.ascontiguousarray(Q, dtype=float).reshape(-1, self.machine.model.nq)
        P, R = np.empty((len(Q), 3)), np.empty((len(Q), 3, 3))
        fk_program(self.chain, Q, self._Rpw, self._tpw, P, R)
        return P, R


def compiled_fk(machine) -> CompiledFK:
    """The machine's :class:`CompiledFK`, built once per machine object and TCP/program frame."""
    key = (machine.tcp_fid, machine.world_T_program.homogeneous.tobytes())
    cached = machine.__dict__.get("_compiled_fk")
    if cached is None or cached[0] != key:
        cached = (key, CompiledFK(machine))
        machine.__dict__["_compiled_fk"] = cached
    return cached[1]
