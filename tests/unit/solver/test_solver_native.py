"""The solver's C kernels where the other tests do not reach them.

- The whole-chunk loop is compiled three ways (7 axes, 6 axes, any other count; the same source,
  with the axis count a constant in the first two): on a chain of 8 revolute joints (the generic
  path, which no built-in machine takes) and on the 7-axis built-in machine, the loop must give
  the bits of the same visits made one at a time through ``clik_iteration`` with the chain's own
  FK and Jacobian (a separate C entry point compiled with the axis count unknown).
- Python's float semantics the C code copies: ``%`` in the RPY wrap (sign of the divisor, exact
  multiples) against Python's own ``%``; the rail deadband's ramp against the same operations in
  Python floats.
- The limit scan against a numpy formulation of its contract.
- The wrappers refuse arrays the C code would read or write out of bounds, and
  ``native.address`` refuses what ``native.F64`` refuses (and read-only outputs).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from redundpost import native
from redundpost.machine.model import load_machine
from redundpost.solver import kernels as kern
from redundpost.machine.chain import build_chain, compiled_fk, fk_jacobian
from redundpost.solver.rail import _deadband


def _chain_of(n: int) -> tuple[pin.Model, int]:
    """n revolute joints about z, y, x in turn, 0.3 m apart along a tilted offset, a TCP frame."""
    model = pin.Model()
    parent = 0
    joints = (pin.JointModelRZ, pin.JointModelRY, pin.JointModelRX)
    for j in range(n):
        place = pin.SE3(pin.rpy.rpyToMatrix(0.1 * j, -0.05 * j, 0.2), np.array([0.05, 0.02 * j, 0.3]))
        parent = model.addJoint(parent, joints[j % 3](), place, f"j{j}")
    fid = model.addFrame(pin.Frame("tcp", parent, 0, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.15])),
                                   pin.FrameType.OP_FRAME))
    return model, fid


def _desired_rows(K: np.ndarray, q0: np.ndarray, n: int, dt: float) -> np.ndarray:
    """Rows p, R, dt of the TCP poses along a joint-space sweep from q0 (so reachable)."""
    nq = len(q0)
    H, J = np.empty((4, 4)), np.empty((6, nq))
    S = np.empty((n + 1, 13))
    for k in range(n + 1):
        q = q0 + 0.3 * math.sin(0.01 * k) * np.linspace(1.0, -0.5, nq)
        fk_jacobian(K, q, H, J, False)
        S[k, :3], S[k, 3:12], S[k, 12] = H[:3, 3], H[:3, :3].reshape(9), dt if k else 0.0
    return S


def _both_ways(K, q0, S, C, P, G, e0):
    """(q, O, st) after the compiled loop, and after the same visits one at a time."""
    nq, n = len(q0), len(S) - 1
    out = []
    for whole in (True, False):
        q, O, st = q0.copy(), np.zeros((n, nq + 10)), e0.copy()
        if whole:
            assert kern.clik_loop(K, q, S, C, O, st, P, G) == -1
        else:
            H, J = np.empty((4, 4)), np.empty((6, nq))
            k = 0
            while k <= n:
                fk_jacobian(K, q, H, J, True)
                r = kern.clik_iteration(k, J, H, q, S, C, O, st, P, G)
                assert r >= 0
                k += r
        out.append((q, O, st))
    return out


@pytest.mark.parametrize("tol", [None, 1e-9], ids=["plain", "exact"])
def test_generic_loop_of_8_joints_equals_the_visits_one_by_one(tol) -> None:
    model, fid = _chain_of(8)
    K = build_chain(model, fid)
    assert K is not None and int(K[0]) == 8
    q0 = np.linspace(-0.4, 0.6, 8)
    S = _desired_rows(K, q0, 400, 0.004)
    winv = np.linspace(1.0, 2.0, 8)
    C = kern.pack_constants(np.full(6, 60.0), winv, np.eye(3), np.zeros(3), 0.0, 0.05, tol, 20,
                            kern.FORM_ROTVEC, 1.0, nullspace_acc=np.full(8, 0.5), nullspace_speed=np.full(8, 0.2))
    P = np.array([-1.0, 1.0, 0.0, 17.0, 2.0, *(2.0 * np.ones(8)), *q0])  # posture term, weight 2 1/s
    G = np.full(len(S), np.nan)
    (qa, Oa, sa), (qb, Ob, sb) = _both_ways(K, q0, S, C, P, G, np.zeros(kern.state_size(8, 0)))
    assert np.abs(Oa[:, 8:11]).max() < 1e-3  # it tracked the path (not a vacuous comparison)
    assert np.abs(Oa[:, :8] - q0).max() > 0.1 and np.all(Oa[:, 14] > 0)  # joints moved, mu stored
    assert qa.tobytes() == qb.tobytes() and Oa.tobytes() == Ob.tobytes() and sa.tobytes() == sb.tobytes()


@pytest.mark.parametrize("form", [kern.FORM_ROTVEC, kern.FORM_RPY, kern.FORM_AXIS])
def test_seven_axis_loop_equals_the_visits_one_by_one(form) -> None:
    m = load_machine()
    K = compiled_fk(m).chain
    q0 = m.q_home.copy()
    S = _desired_rows(K, q0, 300, 0.004)
    C = kern.pack_constants(np.full(6, 100.0), 1.0 / m.weights, np.eye(3), np.zeros(3), 0.01, 0.05, None, 10,
                            form, 1.0, delay=1, nullspace_acc=np.full(7, 0.5), nullspace_speed=np.full(7, 0.2))
    # the posture term (5 1/s towards q0 + 0.2), its null-space rate limited: every form's limiter runs
    P = np.array([-1.0, 1.0, 0.0, 15.0, 5.0, *(5.0 * np.ones(7)), *(q0 + 0.2)])
    G = np.full(len(S), np.nan)
    (qa, Oa, sa), (qb, Ob, sb) = _both_ways(K, q0, S, C, P, G, np.zeros(kern.state_size(7, 1)))
    assert np.abs(sa[-7:]).max() > 0.0  # the null space moved (its rate is the state's last 7 values)
    assert np.abs(Oa[:, 7:10]).max() < 1e-3  # it tracked the path
    assert np.abs(Oa[:, :7] - q0).max() > 0.1 and np.all(Oa[:, 13] > 0)  # joints moved, mu stored
    assert qa.tobytes() == qb.tobytes() and Oa.tobytes() == Ob.tobytes() and sa.tobytes() == sb.tobytes()


def test_rpy_wrap_is_pythons_float_modulo() -> None:
    """pose_difference (rpy) = wrap(rpy(Ra) - rpy(Rb)), wrap(x) = pi - ((pi - x) % 2 pi) in Python."""
    rng = np.random.default_rng(7)
    a, b, out = np.empty(3), np.empty(3), np.empty(6)
    p = np.zeros(3)
    angles = list(rng.uniform(-math.pi, math.pi, (300, 2, 3)))
    angles += [np.array([[math.pi, 0.0, -math.pi], [-math.pi, 0.0, math.pi]]),  # differences of +-2 pi
               np.array([[0.5, 0.2, 0.0], [0.5, 0.2, 0.0]])]  # zero difference: exact multiple
    for ra, rb in angles:
        Ra, Rb = pin.rpy.rpyToMatrix(*ra).reshape(9), pin.rpy.rpyToMatrix(*rb).reshape(9)
        kern.rpy(Ra, a)
        kern.rpy(Rb, b)
        kern.pose_difference(p, Ra, p, Rb, kern.FORM_RPY, out)
        expect = [math.pi - ((math.pi - (float(x) - float(y))) % (2.0 * math.pi)) for x, y in zip(a, b)]
        assert [float(v).hex() for v in out[3:]] == [v.hex() for v in expect]


def _deadband_reference(state: list[float], centre, t, half, lo, hi, acc, vmax) -> list[float]:
    """The ramped deadband of ``native/rail.c`` in Python floats, operation for operation."""
    def braking(g: float, dt: float) -> float:
        u = acc * dt
        v = u * (math.sqrt(0.25 + 2.0 * abs(g) / (u * dt)) - 0.5)
        return -v if g < 0.0 else v

    r, v, c_prev, t_prev, dt_prev = state
    out = []
    for c, ti in zip(centre.tolist(), t.tolist()):
        dt = ti - t_prev
        if not dt > 0.0:
            out.append(r)
            c_prev, t_prev = c, (ti if math.isnan(t_prev) else t_prev)
            continue
        w = (c - c_prev) / dt
        vmin, vup = w - braking(r - (c - half), dt), w + braking(c + half - r, dt)
        target = max(vmin, min(vup, 0.0))
        target = max(-braking(r - lo, dt), min(braking(hi - r, dt), target))
        dv = acc * (0.5 * (dt + dt_prev) if dt_prev > 0.0 else dt)
        v = v - dv if v - dv > target else (v + dv if v + dv < target else target)
        v = min(max(v, -vmax), vmax)
        nxt = min(max(r + v * dt, lo), hi)
        v, r = (nxt - r) / dt, nxt
        out.append(r)
        c_prev, t_prev, dt_prev = c, ti, dt
    return out


def test_deadband_ramp_is_its_python_reference() -> None:
    """The ramped deadband against the same operations in Python floats, bit for bit, and its
    contract: the stroke holds, each speed change is within acc times the mean step (but where
    the stroke's end stops it), the rail
    stands still inside the band and follows its edge after a ramp."""
    rng = np.random.default_rng(8)
    dt = np.where(rng.random(3000) < 0.1, rng.uniform(1e-4, 4e-3, 3000), 4e-3)
    t = np.cumsum(dt)
    centre = 0.5 * np.sin(t) + rng.normal(0.0, 1e-6, 3000)  # up to 0.5 m/s and 0.5 m/s^2, a micron of noise
    acc, vmax, half, lo, hi = 1.0, 2.5, 0.05, -0.3, 0.3
    state = np.array([0.0, 0.0, np.nan, np.nan, 0.0])
    out = np.empty_like(centre)
    _deadband(state, centre[:1700], t[:1700], half, lo, hi, acc, vmax, out[:1700])  # two chunks
    tail = np.empty(1300)
    _deadband(state, centre[1700:], t[1700:], half, lo, hi, acc, vmax, tail)
    out[1700:] = tail
    expect = _deadband_reference([0.0, 0.0, math.nan, math.nan, 0.0], centre, t, half, lo, hi, acc, vmax)
    assert [float(x).hex() for x in out] == [x.hex() for x in expect]
    assert out.min() >= lo and out.max() <= hi and np.any(out == hi) and np.any(out == lo)
    v = np.diff(out) / dt[1:]
    ratio = np.abs(np.diff(v)) / (acc * 0.5 * (dt[2:] + dt[1:-1]))
    # the braking curve assumes the next step as long as this one, so at the stroke's end, where
    # the position is clipped, an uneven step can leave a little more than acc (but never twice it)
    at_stroke = (out[2:] == lo) | (out[2:] == hi)
    assert ratio[~at_stroke].max() <= 1 + 1e-9 and ratio.max() < 1.5
    assert np.any(np.diff(out) == 0.0)  # standing inside the band
    # a tool running away at 0.1 m/s from rest: the rail stands until the band's edge is its
    # braking distance v^2 / (2 acc) = 5 mm away (0.45 s), ramps at acc to the edge's speed so the
    # edge never passes it, and then runs on the edge (a step inside it) at the tool's speed
    t = np.arange(1, 2001) * 4e-3
    state = np.array([0.0, 0.0, np.nan, np.nan, 0.0])
    out = np.empty(2000)
    _deadband(state, 0.1 * t, t, half, -1.0, 1.0, acc, vmax, out)
    edge = 0.1 * t - half
    assert (out[t <= 0.45 - 0.004] == 0.0).all() and (out[t > 0.45 + 0.004] > 0.0).all()
    assert (out >= edge - 1e-12).all()
    assert 0.0 <= out[-1] - edge[-1] <= 0.1 * 4e-3 + 1e-9 and abs(state[1] - 0.1) < 1e-9  # a step inside


def test_first_limit_hits_by_numpy() -> None:
    rng = np.random.default_rng(9)
    Q = np.cumsum(rng.normal(0.0, 0.02, (500, 7)), axis=0)
    prev0, dt = np.zeros(7), np.full(500, 0.004)
    dt[::50] = 0.0  # rows with dt 0 never count for the speed
    lo, hi, vmax = np.full(7, -0.2), np.full(7, 0.2), np.full(7, 8.0)
    first = np.empty((7, 3), dtype=np.int64)
    kern.first_limit_hits(Q, prev0, dt, lo, hi, vmax, first)
    speed = np.abs(np.diff(np.vstack([prev0, Q]), axis=0)) / np.where(dt > 0, dt, np.inf)[:, None]

    def first_row(mask: np.ndarray) -> int:
        return int(np.argmax(mask)) if mask.any() else -1

    for j in range(7):
        assert first[j].tolist() == [first_row(Q[:, j] < lo[j]), first_row(Q[:, j] > hi[j]),
                                     first_row(speed[:, j] > vmax[j])]
    assert (first >= 0).sum() >= 7 and (first < 0).sum() >= 1  # hits and misses both occur


def test_wrappers_refuse_arrays_the_c_code_would_overrun() -> None:
    J, v, winv = np.ones((6, 7)), np.ones(6), np.ones(7)
    with pytest.raises(ValueError):
        kern.min_norm_step(J, v, winv, 0.0, 0.05, np.empty(6))  # dq shorter than nq
    with pytest.raises(ValueError):
        kern.log3(np.eye(3).reshape(9), np.empty(2))
    m = load_machine()
    K = compiled_fk(m).chain
    C = kern.pack_constants(np.ones(6), winv, np.eye(3), np.zeros(3), 0.0, 0.05, None, 10, kern.FORM_ROTVEC, 1.0)
    q, S, st, P, G = m.q_home.copy(), np.zeros((11, 13)), np.zeros(kern.state_size(7, 0)), np.array([-1.0, 0.0]), np.full(11, np.nan)
    with pytest.raises(ValueError):
        kern.clik_loop(K, q, S, C, np.zeros((10, 16)), st, P, G)  # O one column short
    with pytest.raises(ValueError):
        kern.clik_loop(K, q, S, C, np.zeros((11, 17)), st, P, G)  # O one row too many for S
    with pytest.raises(ValueError):
        kern.clik_loop(K[:-1], q, S, C, np.zeros((10, 17)), st, P, G)  # not a chain of 7 joints
    with pytest.raises(ValueError):
        compiled_fk(m).fk_batch(np.zeros((3, 6)))  # 6 joint values for 7 axes
    with pytest.raises((TypeError, ValueError)):
        kern.clik_iteration(0, J, np.eye(4), q, S.astype(np.float32), C, np.zeros((10, 17)), st, P, G)


def test_address_is_checked_like_f64() -> None:
    a = np.arange(6.0)
    assert native.address(a) == a.ctypes.data
    for bad in (np.arange(6), a[::2], a.astype(np.float32), [1.0, 2.0]):
        with pytest.raises(TypeError):
            native.address(bad)
    frozen = a.copy()
    frozen.flags.writeable = False
    assert native.address(frozen) == frozen.ctypes.data  # an input may be read-only
    with pytest.raises(TypeError):
        native.address(frozen, out=True)  # a kernel's output may not
