"""The compiled chain against Pinocchio, and the compiled CLIK loop against the
per-sample reference loop (Pinocchio's FK and Jacobian, then one compiled step per sample).

Pinocchio is the independent method here: the chain is packed from the model, but its FK and
Jacobian are computed by different code (redundpost.machine.chain) and must agree with
``pin.computeFrameJacobian`` / ``data.oMf`` to 1e-12 on random configurations, including
Pinocchio's own sample manipulator (a chain not from our URDFs). The compiled loop must give the
reference loop's joint values to 1e-12 for every orientation form and option, on the bundled
samples and on a generated program.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from redundpost.errors import SolverError
from redundpost.machine.model import builtin_machines, load_machine
from redundpost.pipeline import sample_file
from redundpost.machine.chain import build_chain, compiled_fk, fk_jacobian
from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import ClikSettings

ROOT = Path(__file__).resolve().parents[3]
SAMPLES = sorted((ROOT / "samples").glob("*.nc"))
WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _random_q(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """Configurations over and beyond the joint ranges (FK has no limits)."""
    span = hi - lo
    return rng.uniform(lo - 0.5 * span, hi + 0.5 * span, (n, len(lo)))


def _compare_with_pinocchio(model: pin.Model, fid: int, Q: np.ndarray) -> tuple[float, float]:
    K = build_chain(model, fid)
    assert K is not None
    data = model.createData()
    H, J = np.empty((4, 4)), np.empty((6, model.nq))
    worst_h = worst_j = 0.0
    for q in Q:
        J_pin = pin.computeFrameJacobian(model, data, q, fid, WORLD)
        fk_jacobian(K, q, H, J, True)
        worst_h = max(worst_h, float(np.abs(H - data.oMf[fid].homogeneous).max()))
        worst_j = max(worst_j, float(np.abs(J - J_pin).max()))
    return worst_h, worst_j


@pytest.mark.parametrize("name", builtin_machines())
@pytest.mark.parametrize("frames", [{}, {"tool": "12.5,-40,310,15,-20,35", "base": "300,-150,80,30,5,-10"}],
                         ids=["as-loaded", "tool-and-base"])
def test_chain_fk_and_jacobian_equal_pinocchio(name: str, frames: dict) -> None:
    m = load_machine(name, **frames)
    Q = _random_q(np.random.default_rng(15), m.q_lower, m.q_upper, 500)
    worst_h, worst_j = _compare_with_pinocchio(m.model, m.tcp_fid, Q)
    assert worst_h <= 1e-12 and worst_j <= 1e-12, (worst_h, worst_j)
    # the emitted check's batch FK against the machine's Pinocchio FK (program frame)
    P, R = compiled_fk(m).fk_batch(Q)
    P_pin, R_pin = m.fk_batch(Q)
    assert np.abs(P - P_pin).max() <= 1e-12 and np.abs(R - R_pin).max() <= 1e-12


@pytest.mark.parametrize("lanes", [2, 4, "default"])
@pytest.mark.parametrize("name", builtin_machines())
def test_batch_fk_lanes_give_the_single_pose_bits(name: str, lanes) -> None:
    """The batch FK works on 2 or 4 poses at once (chain_lanes.h: SIMD lanes, 4 with AVX2); each
    pose must come out bit for bit as the one-pose FK (the Jacobian code's) gives it, then the
    program frame applied in the C's order (written out here in Python floats), for a count that
    leaves a short last group and with a tool and a base frame."""
    from redundpost import native

    m = load_machine(name, tool="12.5,-40,310,15,-20,35", base="300,-150,80,30,5,-10")
    fk = compiled_fk(m)
    Q = _random_q(np.random.default_rng(40), m.q_lower, m.q_upper, 301)
    Q[7] = 0.0  # an exact pose: zeros whose signs the products decide
    if lanes == "default":
        P, R = fk.fk_batch(Q)
    else:
        run = native.function("rp_fk_program_lanes", native.INT, native.F64, native.F64, native.INT, native.F64,
                              native.F64, native.F64, native.F64, native.INT)
        P, R = np.empty((len(Q), 3)), np.empty((len(Q), 3, 3))
        pTw = m.world_T_program.inverse()
        if not run(fk.chain, np.ascontiguousarray(Q), len(Q), np.ascontiguousarray(pTw.rotation),
                   np.ascontiguousarray(pTw.translation), P, R, lanes):
            pytest.skip(f"this CPU has no AVX2 for {lanes} lanes")
    pTw = m.world_T_program.inverse()
    Rpw, tpw = pTw.rotation.reshape(9).tolist(), pTw.translation.tolist()
    H, J = np.empty((4, 4)), np.empty((6, m.model.nq))
    for k, q in enumerate(Q):
        fk_jacobian(fk.chain, q, H, J, False)
        h = H.tolist()
        p_want = [(h[0][3] * Rpw[3 * i] + h[1][3] * Rpw[3 * i + 1] + h[2][3] * Rpw[3 * i + 2]) + tpw[i] for i in range(3)]
        R_want = [Rpw[3 * i] * h[0][c] + Rpw[3 * i + 1] * h[1][c] + Rpw[3 * i + 2] * h[2][c]
                  for i in range(3) for c in range(3)]
        assert P[k].tobytes() == np.array(p_want).tobytes(), k
        assert R[k].reshape(9).tobytes() == np.array(R_want).tobytes(), k


def test_chain_on_pinocchios_own_sample_manipulator() -> None:
    """A chain built by Pinocchio itself (not from our URDFs), TCP at an offset frame."""
    model = pin.buildSampleModelManipulator()
    last = model.njoints - 1
    fid = model.addFrame(pin.Frame("tcp", last, 0, pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.7),
                                                         np.array([0.05, -0.02, 0.3])), pin.FrameType.OP_FRAME))
    Q = _random_q(np.random.default_rng(3), -np.pi * np.ones(model.nq), np.pi * np.ones(model.nq), 300)
    worst_h, worst_j = _compare_with_pinocchio(model, fid, Q)
    assert worst_h <= 1e-12 and worst_j <= 1e-12, (worst_h, worst_j)


def test_chain_frame_on_an_inner_joint_has_zero_columns_after_it() -> None:
    m = load_machine()
    fid = m.model.addFrame(pin.Frame("elbow", 4, 0, pin.SE3(np.eye(3), np.array([0.1, 0.2, 0.3])),
                                     pin.FrameType.OP_FRAME))
    Q = _random_q(np.random.default_rng(5), m.q_lower, m.q_upper, 100)
    worst_h, worst_j = _compare_with_pinocchio(m.model, fid, Q)
    assert worst_h <= 1e-12 and worst_j <= 1e-12


def test_a_model_that_is_not_a_serial_chain_keeps_the_reference_path() -> None:
    humanoid = pin.buildSampleModelHumanoid()  # free-flyer root and branches
    assert build_chain(humanoid, humanoid.nframes - 1) is None


# --- the compiled loop against the reference loop ---------------------------------------------------

OPTIONS = {
    "rotvec": {},
    "rpy": dict(orientation_error="rpy"),
    "axis": dict(orientation_error="axis"),
    "exact": dict(exact_tol_mm=1e-4),
    "exact-axis": dict(exact_tol_mm=1e-4, orientation_error="axis"),
    "damped": dict(manipulability_threshold=50.0, damping_max=0.05),
    "objectives": dict(joint_limit_gain=3.0, joint_limit_zone=0.3, singularity_gain=0.5, singularity_zone=10.0),
    "no-nullspace": dict(nullspace_gain=0.0),
    "rail-fixed": dict(rail="fixed=1500"),
    "rail-offset": dict(rail="offset=-150"),
    "rail-deadband": dict(rail="deadband=200"),
    "delay": dict(gains="empiric", feedback_delay=2),
    "limits": dict(allow_limits=True),
}


def _weighted(m):
    """The machine with unequal axis weights W (the rail moving less)."""
    m = replace(m, axes=tuple(replace(a, weight=4.0 if a.kind == "prismatic" else 1.0 + 0.25 * i) for i, a in enumerate(m.axes)))
    return m


def _generated(path: Path) -> Path:
    """Lines and arcs in random order over the rail's length, the tool tilting, seeded."""
    rng = np.random.default_rng(2026)
    lines = ["G90 G21 G94", "G0 X0 Y0 Z40 A90 B0 C180", "G1 Z0 F4000"]
    x = 0.0
    for k in range(60):
        x += rng.uniform(-150.0, 400.0)
        y, z = rng.uniform(-120.0, 120.0), rng.uniform(-60.0, 60.0)
        a, b, c = 90 + rng.uniform(-20, 20), rng.uniform(-25, 25), 180 + rng.uniform(-20, 20)
        if k % 4 == 3:
            lines.append(f"G17 G2 X{x:.3f} Y{y:.3f} R{300 + 50 * rng.random():.3f} A{a:.3f} B{b:.3f} C{c:.3f}")
        else:
            lines.append(f"G1 X{x:.3f} Y{y:.3f} Z{z:.3f} A{a:.3f} B{b:.3f} C{c:.3f} F{rng.uniform(1000, 9000):.0f}")
    lines += ["G1 Z40", "M30"]
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(m, settings, chunks, reference: bool):
    solver = ClikSolver(m, settings, reference=reference)
    assert (solver.chain is None) == reference
    try:
        return [solver.run(c) for c in chunks]
    except SolverError as e:
        return str(e)


def _assert_same(a, b) -> None:
    if isinstance(a, str) or isinstance(b, str):
        assert a == b  # both stopped, with the same message (line, time, values)
        return
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.abs(x.q - y.q).max() <= 1e-12
        assert np.abs(x.e - y.e).max() <= 1e-12
        assert np.abs(x.manipulability - y.manipulability).max() <= 1e-12
        assert np.array_equal(x.damped, y.damped) and np.array_equal(x.iterations, y.iterations)
        assert np.abs(x.angle - y.angle).max() <= 1e-12
        assert [(v.axis, v.kind, v.line) for v in x.violations] == [(v.axis, v.kind, v.line) for v in y.violations]
        assert (x.spin is None) == (y.spin is None)
        if x.spin is not None:
            assert np.abs(x.spin - y.spin).max() <= 1e-12


@pytest.fixture(scope="module")
def programs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {p.stem: p for p in SAMPLES}
    out["generated"] = _generated(tmp_path_factory.mktemp("chain") / "generated.nc")
    return out


@pytest.mark.parametrize("option", list(OPTIONS))
def test_compiled_loop_equals_the_reference_loop(option: str, programs: dict[str, Path]) -> None:
    m = load_machine()
    settings = ClikSettings.from_machine(m, **OPTIONS[option])
    solved = 0
    for name, path in programs.items():
        chunks = list(sample_file(path, m))
        a, b = _run(m, settings, chunks, False), _run(m, settings, chunks, True)
        _assert_same(a, b)
        solved += not isinstance(a, str)
    assert solved >= 3, "most programs must run through with each option (else the comparison is thin)"


def test_compiled_loop_equals_the_reference_with_weights(programs: dict[str, Path]) -> None:
    m = _weighted(load_machine())
    settings = ClikSettings.from_machine(m, allow_limits=True)
    assert len(set(m.weights)) > 2
    for path in (programs["wing-edge"], programs["generated"]):
        chunks = list(sample_file(path, m))
        a, b = _run(m, settings, chunks, False), _run(m, settings, chunks, True)
        assert not isinstance(a, str)
        _assert_same(a, b)


def test_compiled_loop_equals_the_reference_on_the_kr10(programs: dict[str, Path]) -> None:
    m = load_machine("kr10-rail")
    settings = ClikSettings.from_machine(m, allow_limits=True)
    for path in (programs["line"], programs["arc"]):
        chunks = list(sample_file(path, m))
        _assert_same(_run(m, settings, chunks, False), _run(m, settings, chunks, True))


def test_compiled_loop_reports_divergence_like_the_reference(tmp_path: Path) -> None:
    """A pose out of reach: both loops stop at the same sample with the same message."""
    m = load_machine()
    src = tmp_path / "far.nc"
    src.write_text("G90 G21 G94\nG0 X0 Y0 Z0 A90 B0 C180\nG1 Y4000 F6000\nM30\n")
    settings = ClikSettings.from_machine(m, rail="fixed=1000")
    chunks = list(sample_file(src, m))
    a, b = _run(m, settings, chunks, False), _run(m, settings, chunks, True)
    assert a == b and "exceeds the divergence bound" in a


def test_chunk_continuity_small_chunks_equal_one_run(programs: dict[str, Path]) -> None:
    """The loop's state carries over chunk boundaries: many small chunks give the joint values of
    the reference loop over the same chunks (the sampler's chunking is the pipeline's)."""
    m = load_machine()
    settings = ClikSettings.from_machine(m)
    chunks = list(sample_file(programs["wing-edge"], m, chunk_size=997))
    assert len(chunks) > 10
    _assert_same(_run(m, settings, chunks, False), _run(m, settings, chunks, True))
    whole = np.concatenate([s.q for s in _run(m, settings, list(sample_file(programs["wing-edge"], m)), False)])
    small = np.concatenate([s.q for s in _run(m, settings, chunks, False)])
    assert np.abs(whole - small).max() <= 1e-12
    assert math.isfinite(float(whole.sum()))


def test_a_pickled_compiled_chain_computes_in_the_process_that_loads_it() -> None:
    """A machine is sent to Dask workers by pickle, its cached compiled chain with it: the copy's
    kernel arguments must be the copy's arrays (the sender's addresses mean nothing there; a
    worker crashed on them), so the copy gives Pinocchio's poses after the original is gone."""
    import gc
    import pickle
    import subprocess
    import sys

    from redundpost import native
    from redundpost.machine.chain import compiled_fk
    from redundpost.machine.model import load_machine

    m = load_machine("kr500-rail")
    fk = compiled_fk(m)
    copy = pickle.loads(pickle.dumps(fk))
    del fk, m
    gc.collect()
    assert copy._fixed[0] == native.address(copy.chain)
    q = np.tile(copy.machine.q_home, (5, 1))
    P, R = copy.fk_batch(q)
    P_ref, R_ref = copy.machine.fk_batch(q)
    assert np.allclose(P, P_ref, atol=1e-12) and np.allclose(R, R_ref, atol=1e-12)
    # and in another process, as a Dask worker would load it
    code = ("import pickle, sys, numpy as np; fk = pickle.loads(sys.stdin.buffer.read()); "
            "q = np.tile(fk.machine.q_home, (3, 1)); P, _ = fk.fk_batch(q); P0, _ = fk.machine.fk_batch(q); "
            "sys.exit(0 if np.allclose(P, P0, atol=1e-12) else 1)")
    r = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(copy), capture_output=True, timeout=120)
    assert r.returncode == 0, r.stderr.decode()[-2000:]


def test_a_pickled_machine_leaves_its_cache_behind_and_derives_it_afresh() -> None:
    """A worker's copy of a machine carries its configuration, not what the sender derived from it
    (the compiled chain, the chord test's last chunk): the pickle is no bigger with a full cache,
    the copy starts with an empty cache and its own workspace, and its FK equals Pinocchio's."""
    import pickle

    from redundpost.machine.chain import compiled_fk
    from redundpost.machine.model import load_machine

    m = load_machine("kr500-rail")
    bare = len(pickle.dumps(m))
    compiled_fk(m)
    m.cache["chord_chunk"] = np.zeros(100_000)  # as a chord test's copied chunk would sit there
    assert len(pickle.dumps(m)) == bare
    copy = pickle.loads(pickle.dumps(m))
    assert copy.cache == {} and copy.data is not m.data
    assert copy.name == m.name and copy.axes == m.axes and copy.defaults == m.defaults
    q = np.tile(m.q_home, (3, 1))
    P, R = compiled_fk(copy).fk_batch(q)
    P_ref, R_ref = m.fk_batch(q)
    assert np.allclose(P, P_ref, atol=1e-12) and np.allclose(R, R_ref, atol=1e-12)


@pytest.mark.parametrize("name", builtin_machines())
def test_joint_frames_are_pinocchios_joint_placements(name: str) -> None:
    """joint_frames (numpy, every sample at once) against Pinocchio's ``data.oMi`` after
    ``forwardKinematics``, per configuration: every joint's rotation and origin to 1e-12."""
    from redundpost.machine.chain import joint_frames

    m = load_machine(name)
    model, data = m.model, m.model.createData()
    K = build_chain(model, m.tcp_fid)
    Q = _random_q(np.random.default_rng(7), model.lowerPositionLimit, model.upperPositionLimit, 64)
    R, p = joint_frames(K, Q, model.njoints - 1)
    for i, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        for j in range(1, model.njoints):
            np.testing.assert_allclose(R[i, j - 1], data.oMi[j].rotation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(p[i, j - 1], data.oMi[j].translation, rtol=0, atol=1e-12)
