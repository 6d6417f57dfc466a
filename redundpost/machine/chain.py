"""The machine's serial chain as numbers, and its forward kinematics and Jacobian compiled (C).

Pinocchio stays the model: :func:`build_chain` reads the joint placements, joint types and axes
and the TCP frame out of the loaded Pinocchio model once, at load time, and packs them into one
float64 vector; the compiled :func:`fk_jacobian` then gives what ``pin.computeFrameJacobian(...,
LOCAL_WORLD_ALIGNED)`` and ``data.oMf[tcp]`` give, inside other compiled code (``redundpost/native/
chain.h``, inlined into the CLIK loop of
:mod:`redundpost.solver.clik`, the batch FK of the emitted check), with no Python call per sample.
The tests compare both with Pinocchio on random configurations of every built-in machine
(``tests/unit/machine/test_chain.py``, <= 1e-12).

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
random configurations; the tests only require 1e-12). The batch FK (:meth:`CompiledFK.fk_batch`,
verify's :meth:`CompiledFK.path_poses`, the chord test) computes 2 poses at once in SIMD lanes, 4
where the CPU has AVX2 (chosen at run time); each lane's pose is bit for bit the one-pose FK's
(``redundpost/native/chain_lanes.h``; ``tests/unit/machine/test_chain.py`` checks both widths).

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

import numpy as np
import pinocchio as pin

from redundpost import native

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


_fk_jacobian = native.function("rp_fk_jacobian", None, native.F64, native.F64, native.F64, native.F64, native.INT)
_fk_program = native.function("rp_fk_program", None, native.PTR, native.PTR, native.INT, native.PTR, native.PTR,
                              native.PTR, native.PTR)
"""rp_fk_program(K, Q, n, Rpw, tpw, P, R) with :func:`redundpost.native.address` arguments: the
emitted check and the density rules call it per chunk or per candidate block of a few poses, so
:class:`CompiledFK` takes the constant arguments' addresses (chain, program frame) once."""


def _chain_size(K: np.ndarray) -> int:
    """nq of a packed chain, after checking its length."""
    nj = int(K[0])
    if K.dtype != np.float64 or K.ndim != 1 or nj < 1 or K.size != 2 + _PER_JOINT * nj + 12:
        raise ValueError("redundpost.machine.chain: K is not a packed chain (build_chain)")
    return nj


def fk_jacobian(K: np.ndarray, q: np.ndarray, H: np.ndarray, J: np.ndarray, want_jacobian: bool) -> None:
    """H (4, 4) = the TCP's world pose oMf, and (``want_jacobian``) J (6, nq) its world-aligned
    Jacobian (module docstring), at joint values q (C: ``redundpost/native/chain.h``)."""
    nq = _chain_size(K)
    q = np.ascontiguousarray(q, dtype=np.float64)
    if q.shape != (nq,) or H.shape != (4, 4) or (want_jacobian and J.shape != (6, nq)):
        raise ValueError("redundpost.machine.chain.fk_jacobian: q (nq), H (4, 4), J (6, nq)")
    _fk_jacobian(K, q, H, J if want_jacobian else H, 1 if want_jacobian else 0)


_fk_output_path = native.function("rp_fk_output_path", None, native.PTR, native.PTR, native.PTR, native.INT,
                                  native.INT, native.PTR, native.INT, native.PTR, native.PTR, native.PTR,
                                  native.PTR, native.PTR, native.PTR, native.PTR, native.PTR, native.PTR)
"""rp_fk_output_path(K, V, L, k, na, pv, has_prev, idx, off, scale, Rpw, tpw, Q, Lo, P, R): verify's
blocks and midpoints in path order from written values, to joints and TCP poses, in one call
(:meth:`CompiledFK.path_poses`)."""


def fk_work_size(nj: int) -> int:
    """Length of the chain's work vector for nj joints (world R of each joint frame, 9 per joint
    with entry 0 the universe I, their world p, 3 each, then M_j, X_j M_j and oMf, 12 each)."""
    return 12 * (nj + 1) + 36


def fk_program(K: np.ndarray, Q: np.ndarray, Rpw: np.ndarray, tpw: np.ndarray, P: np.ndarray,
               R: np.ndarray) -> None:
    """TCP poses in the program frame for joint vectors Q (n, nq): P (n, 3) m, R (n, 3, 3);
    ``Rpw``, ``tpw`` the program frame's pose in the world inverted (program_T_world). One C call
    for all n poses."""
    nq = _chain_size(K)
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    n = Q.shape[0]
    if Q.shape != (n, nq) or P.shape != (n, 3) or R.shape != (n, 3, 3):
        raise ValueError("redundpost.machine.chain.fk_program: Q (n, nq), P (n, 3), R (n, 3, 3)")
    Rpw = np.ascontiguousarray(Rpw, dtype=np.float64).reshape(9)
    tpw = np.ascontiguousarray(tpw, dtype=np.float64).reshape(3)
    ad = native.address
    if n:
        _fk_program(ad(K), ad(Q), n, ad(Rpw), ad(tpw), ad(P, True), ad(R, True))


def joint_frames(K: np.ndarray, Q: np.ndarray, upto: int) -> tuple[np.ndarray, np.ndarray]:
    """The world placements ``oMi`` of joints 1 .. ``upto`` at joint vectors Q (n, nq), all n at
    once (numpy, a few array operations per joint): rotations (n, upto, 3, 3) and origins
    (n, upto, 3) m, the products of :func:`fk_jacobian` in its order, element by element (the
    same to rounding: numpy's sine and cosine are not the C library's). For measures of the
    chain's own joints (the status table's singularities, :mod:`redundpost.quality.status`)."""
    nq = _chain_size(K)
    Q = np.asarray(Q, dtype=np.float64).reshape(-1, nq)
    n = len(Q)
    if not 1 <= upto <= nq:
        raise ValueError(f"redundpost.machine.chain.joint_frames: joints 1 .. {nq}, not {upto}")
    R_out, p_out = np.empty((n, upto, 3, 3)), np.empty((n, upto, 3))
    one, zero = np.ones(n), np.zeros(n)
    W = [one, zero, zero, zero, one, zero, zero, zero, one]  # the universe: I, 0
    P = [zero, zero, zero]
    for j in range(1, upto + 1):
        b = K[2 + _PER_JOINT * (j - 1):2 + _PER_JOINT * j]
        kind, (ax, ay, az), X, Xp = int(b[0]), b[1:4], b[4:13], b[13:16]
        q = Q[:, j - 1]
        if kind >= 4:
            M = [one, zero, zero, zero, one, zero, zero, zero, one]
            Mp = [q * ax, q * ay, q * az]
        else:
            s, c = np.sin(q), np.cos(q)
            Mp = [zero, zero, zero]
            if kind == 0:
                M = [one, zero, zero, zero, c, -s, zero, s, c]
            elif kind == 1:
                M = [c, zero, s, zero, one, zero, -s, zero, c]
            elif kind == 2:
                M = [c, -s, zero, s, c, zero, zero, zero, one]
            else:  # Rodrigues, as rp_chain_joint_motion
                c1 = 1.0 - c
                t1, u1 = c1 * ax * ay, s * az
                t2, u2 = c1 * ax * az, s * ay
                t3, u3 = c1 * ay * az, s * ax
                M = [c1 * (ax * ax) + c, t1 - u1, t2 + u2, t1 + u1, c1 * (ay * ay) + c, t3 - u3,
                     t2 - u2, t3 + u3, c1 * (az * az) + c]
        L = [X[3 * i] * M[k] + X[3 * i + 1] * M[3 + k] + X[3 * i + 2] * M[6 + k] for i in range(3) for k in range(3)]
        Lp = [Xp[i] + (X[3 * i] * Mp[0] + X[3 * i + 1] * Mp[1] + X[3 * i + 2] * Mp[2]) for i in range(3)]
        P = [P[i] + (W[3 * i] * Lp[0] + W[3 * i + 1] * Lp[1] + W[3 * i + 2] * Lp[2]) for i in range(3)]
        W = [W[3 * i] * L[k] + W[3 * i + 1] * L[3 + k] + W[3 * i + 2] * L[6 + k] for i in range(3) for k in range(3)]
        R_out[:, j - 1] = np.stack(W, axis=1).reshape(n, 3, 3)
        p_out[:, j - 1] = np.stack(P, axis=1)
    return R_out, p_out


def poses_in_path_order(values: np.ndarray, lines: np.ndarray,
                        prev: tuple[np.ndarray, int] | None) -> tuple[np.ndarray, np.ndarray]:
    """Blocks and the joint-linear midpoints between them, in path order, with their lines.

    ``values`` (k, axes) output values (mm, deg) of consecutive blocks, ``lines`` (k,) their lines;
    ``prev`` the block before them (values, line) or None at the program's first block. Returns
    mid(prev, b0), b0, mid(b0, b1), b1, ... (without prev: b0, mid(b0, b1), b1, ...); a midpoint
    carries the line of the block that ends its move.
    """
    lines = np.asarray(lines, dtype=np.int64)
    if prev is not None:
        values = np.concatenate([prev[0][None], values])
        lines = np.concatenate([[prev[1]], lines])
    out = np.empty((2 * len(values) - 1, values.shape[1]))
    out_lines = np.empty(len(out), dtype=np.int64)
    out[0::2], out[1::2] = values, 0.5 * (values[:-1] + values[1:])
    out_lines[0::2], out_lines[1::2] = lines, lines[1:]
    if prev is not None:  # prev itself was measured with the blocks before
        out, out_lines = out[1:], out_lines[1:]
    return out, out_lines


class CompiledFK:
    """The compiled chain of one machine (its TCP and program frame as loaded): ``fk_batch`` with
    the signature and results of :meth:`redundpost.machine.model.Machine.fk_batch` (to rounding),
    ``chain`` the packed vector, or None where the model is not a chain this module takes
    (``fk_batch`` then is the machine's own, Pinocchio per sample)."""

    def __init__(self, machine) -> None:  # machine: redundpost.machine.model.Machine
        self.machine = machine
        self.chain = build_chain(machine.model, machine.tcp_fid)
        pTw = machine.world_T_program.inverse()
        self._Rpw = np.ascontiguousarray(pTw.rotation, dtype=np.float64)
        self._tpw = np.ascontiguousarray(pTw.translation, dtype=np.float64)
        self._nq = machine.model.nq
        if self.chain is not None:  # the constant arguments' addresses, once (the arrays live with self)
            _chain_size(self.chain)
            self._take_addresses()
            axes = machine.axes
            self._out = (np.array([a.q_index for a in axes], dtype=np.int64),
                         np.array([a.offset for a in axes], dtype=np.float64),
                         np.array([a.sign * a.scale for a in axes], dtype=np.float64))

    def _take_addresses(self) -> None:
        ad = native.address
        self._fixed = (ad(self.chain), ad(self._Rpw), ad(self._tpw))

    def __getstate__(self) -> dict:
        """Without the arrays' addresses: they belong to this process (a machine sent to a Dask
        worker carries its cached chain; the worker's copies of the arrays live elsewhere)."""
        return {k: v for k, v in self.__dict__.items() if k != "_fixed"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        for name in ("chain", "_Rpw", "_tpw"):  # fresh arrays of the canonical float64 (an unpickled
            value = getattr(self, name)         # array's dtype is an equal but other object)
            if value is not None:
                setattr(self, name, np.ascontiguousarray(value).astype(np.float64))
        if self.chain is not None:
            self._take_addresses()

    def fk_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP poses in the program frame for joint vectors Q (n, nq): (n, 3) m, (n, 3, 3). One C
        call (a few us of call overhead, then ~0.25 us per pose)."""
        if self.chain is None:
            return self.machine.fk_batch(Q)
        Q = np.ascontiguousarray(Q, dtype=np.float64).reshape(-1, self._nq)
        n = len(Q)
        P, R = np.empty((n, 3)), np.empty((n, 3, 3))
        if n:
            k, r, t = self._fixed
            ad = native.address
            _fk_program(k, ad(Q), n, r, t, ad(P, True), ad(R, True))
        return P, R


    def path_poses(self, values: np.ndarray, lines: np.ndarray, prev: tuple[np.ndarray, int] | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Blocks and the joint-linear midpoints between them in path order, as joints and TCP
        poses: ``(q, lines, P, R)`` with ``q = machine.from_output(v)`` and ``(P, R) =
        fk_batch(q)`` of ``v, lines = poses_in_path_order(values, lines,
        prev)``, the same operations in one C call (values (k, axes) mm, deg; q (m, nq) SI; P m)."""
        values = np.asarray(values, dtype=np.float64)
        k, na = values.shape
        if self.chain is None or na > 64 or k == 0:
            v, out_lines = poses_in_path_order(values, lines, prev)
            q = self.machine.from_output(v)
            P, R = self.fk_batch(q)
            return q, out_lines, P, R
        values = np.ascontiguousarray(values)
        L = np.ascontiguousarray(lines, dtype=np.int64)
        m = 2 * k - 1 + (prev is not None)
        pv = np.ascontiguousarray(prev[0], dtype=np.float64) if prev is not None else values[0]
        Q, Lo = np.empty((m, self._nq)), np.empty(m, np.int64)
        P, R = np.empty((m, 3)), np.empty((m, 3, 3))
        idx, off, scale = self._out
        kk, r, t = self._fixed
        addr = native.address
        _fk_output_path(kk, addr(values), L.ctypes.data, k, na, addr(pv), int(prev is not None), idx.ctypes.data,
                        addr(off), addr(scale), r, t, addr(Q, True), Lo.ctypes.data, addr(P, True), addr(R, True))
        return Q, Lo, P, R


def compiled_fk(machine) -> CompiledFK:
    """The machine's :class:`CompiledFK`, built once per machine object and TCP/program frame."""
    key = (machine.tcp_fid, machine.world_T_program.homogeneous.tobytes())
    cached = machine.cache.get("compiled_fk")
    if cached is None or cached[0] != key:
        cached = (key, CompiledFK(machine))
        machine.cache["compiled_fk"] = cached
    return cached[1]
