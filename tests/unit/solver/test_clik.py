"""CLIK engine acceptance tests, expected values from independent derivations.

Geometry of the built-in machine kr500-rail (shared/reference/robot-kr500-rail.md and the URDF):
rail along world +x, A1 axis 1.045 m above the carriage, A2 0.5 m out from A1, upper arm 1.3 m,
forearm sqrt(1.025^2 + 0.055^2) = 1.026474 m to the wrist centre, wrist centre -> flange 0.29 m,
flange -> TCP 0.35 m along the tool axis. The program frame ``workpiece`` sits at world
(1.0, -2.0, 0.6) with identity rotation. Tool down is A90 B0 C180.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from redundpost.solver import kernels as kern
from redundpost.solver.clik import ClikSolver, SolutionChunk
from redundpost.solver.settings import PRESETS, ClikSettings, check_gains, parse_gains
from redundpost.errors import SolverError, UsageError
from redundpost.machine.model import Machine, load_machine
from redundpost.pipeline import sample_file, solve
from redundpost.rotations import abc_to_matrix
from redundpost.path.sampler import SampleChunk
from variants import builtin_variant

IPO = 0.004
LINE6 = """N10 G90 G21 G94
N20 G0 X0 Y0 Z0 A90 B0 C180
N30 G1 X6000 F6000
N40 M30
"""
# the 6 m line: 0.1 m/s cruise, 2 m/s^2 ramps (machine [path]); s(t) = 0.1 t - 0.0025 m after 0.05 s


@pytest.fixture(scope="module")
def machine() -> Machine:
    return load_machine()


@pytest.fixture(scope="module")
def line6(tmp_path_factory: pytest.TempPathFactory, machine: Machine) -> list[SampleChunk]:
    path = tmp_path_factory.mktemp("clik") / "line6.nc"
    path.write_text(LINE6)
    return list(sample_file(path, machine))


def run(chunks: list[SampleChunk], m: Machine, **kw: object) -> list[SolutionChunk]:
    return [x.solution for x in solve(chunks, m, ClikSettings.from_machine(m, **kw)) if x.solution is not None]


def stack(sols: list[SolutionChunk], name: str) -> np.ndarray:
    return np.concatenate([getattr(s, name) for s in sols])


def program(tmp_path: Path, text: str, m: Machine, name: str = "p.nc") -> list[SampleChunk]:
    path = tmp_path / name
    path.write_text(text)
    return list(sample_file(path, m))


def machine_variant(tmp_path: Path, edit: dict[str, str]) -> Machine:
    """A copy of the built-in TOML with text replacements (first occurrence; the rail is axis 1)."""
    return load_machine(builtin_variant(tmp_path, edit))


def true_pose_errors(m: Machine, q: np.ndarray, chunks: list[SampleChunk]) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation angle (rad) of FK(q) against x_des, via Machine.fk and pin.log3."""
    P = np.concatenate([c.p for c in chunks])
    R = np.concatenate([c.R for c in chunks])
    pos, rot = np.empty(len(q)), np.empty(len(q))
    for i, qi in enumerate(q):
        p, Ra = m.fk(qi)
        pos[i] = np.linalg.norm(P[i] - p)
        rot[i] = np.linalg.norm(pin.log3(R[i] @ Ra.T))
    return pos, rot


# --- 1. the 6 m line along the rail ------------------------------------------------------------


def arm_alone_x_span(z_tcp_world: float, y_tcp_world: float) -> float:
    """Largest x travel the arm can cover with its base fixed, tool pointing down (hand geometry).

    Tool down: the wrist centre is 0.35 + 0.29 m straight above the TCP. The wrist centre lies
    within 1.3 + 1.026474 m of the A2 axis, which is 1.045 m up and 0.5 m out from the A1 axis,
    so its horizontal distance from A1 is r <= 0.5 + sqrt(2.326474^2 - dz^2); with the base at
    y = 0 the x offset is at most sqrt(r^2 - y^2) either side of the base.
    """
    dz = z_tcp_world + 0.35 + 0.29 - 1.045
    r = 0.5 + math.sqrt((1.3 + math.hypot(1.025, 0.055)) ** 2 - dz * dz)
    return 2.0 * math.sqrt(r * r - y_tcp_world ** 2)


def test_line6_empiric_rail_travel_and_error(machine: Machine, line6: list[SampleChunk]) -> None:
    sols = run(line6, machine, gains=np.array(PRESETS["empiric"]))
    q, e = stack(sols, "q"), stack(sols, "e")
    assert len(q) > 14_000  # 60 s at 4 ms
    assert q[-1, 0] - q[0, 0] >= 5.5  # the rail carries the move
    assert np.linalg.norm(e[:, :3], axis=1).max() < 0.08e-3  # below the 0.08 mm repeatability
    # the reported error is the true one (second evaluation through Machine.fk), checked sparsely
    pos, rot = true_pose_errors(machine, q[::97], [_thin(c, 97) for c in [_concat(line6)]])
    assert pos.max() < 0.08e-3 and rot.max() < 1e-6
    assert not any(s.violations for s in sols)


def _concat(chunks: list[SampleChunk]) -> SampleChunk:
    return SampleChunk(0, *(np.concatenate([getattr(c, k) for c in chunks]) for k in ("t", "p", "R", "line", "v", "block_end")), [])


def _thin(c: SampleChunk, k: int) -> SampleChunk:
    return SampleChunk(0, c.t[::k], c.p[::k], c.R[::k], c.line[::k], c.v[::k], c.block_end[::k], [])


def test_line6_paper_gains_beat_empiric(machine: Machine, line6: list[SampleChunk]) -> None:
    """Paper Table 1: the optimised gains give smaller extreme errors than the empirical ones."""
    worst = {}
    for name in ("empiric", "paper"):
        e = stack(run(line6, machine, gains=np.array(PRESETS[name])), "e")
        worst[name] = np.abs(e[:, :3]).max()
    assert worst["paper"] < worst["empiric"]


def test_line6_exact_mode(machine: Machine, line6: list[SampleChunk]) -> None:
    """--exact-tol 1e-6 mm: every sample within 1e-6 mm, verified by an independent FK evaluation."""
    sols = run(line6, machine, gains=np.array(PRESETS["empiric"]), tol_m=1e-9)
    q, e = stack(sols, "q"), stack(sols, "e")
    assert np.linalg.norm(e[:, :3], axis=1).max() <= 1e-9
    assert np.linalg.norm(e[:, 3:], axis=1).max() <= 1e-9
    assert stack(sols, "iterations").sum() > 0  # the corrector did work (plain CLIK lags ~1e-6 m)
    pos, _ = true_pose_errors(machine, q[::50], [_thin(_concat(line6), 50)])
    assert pos.max() <= 1e-9 + 1e-12


def test_arm_alone_cannot_follow_6m(machine: Machine, line6: list[SampleChunk], tmp_path: Path) -> None:
    """Two proofs: by reach (hand geometry) and by running with the rail made immovable.

    TCP at program Z0 = world z 0.6, program Y0 = world y -2.0: the arm covers at most ~3.97 m of
    x with a fixed base, less than 6 m. With a rail weight of 1e12 the weighted pseudoinverse
    effectively locks the rail; starting centred (rail at the TCP's x, see the start test), the
    run must then fail once the TCP is half that span away, i.e. near s = 1.986 m.
    """
    span = arm_alone_x_span(0.6, -2.0)
    assert span < 6.0
    assert 3.9 < span < 4.0  # sanity of the hand numbers
    locked = machine_variant(tmp_path, {"weight = 0.1 ": "weight = 1e12 "})  # the rail's weight
    with pytest.raises(SolverError) as err:
        run(line6, locked)
    s_fail = 0.1 * err.value.t - 0.0025  # path length at the failure time (trapezoid, see LINE6)
    assert err.value.line == 3
    # fails at the reach bound; 1 cm allows for the 1 mm divergence bound being reached just past it
    assert abs(s_fail - span / 2) < 0.01
    assert "divergence bound" in str(err.value)


# --- 2. plain pseudoinverse reproduced independently ----------------------------------------


def plain_pinv_run(m: Machine, q0: np.ndarray, chunk: SampleChunk, gains: np.ndarray,
                   winv: np.ndarray | None = None) -> np.ndarray:
    """Eq. 9 with J^T (J J^T)^-1 (or W^-1 J^T (J W^-1 J^T)^-1), geometric Jacobian and log3
    errors, numpy + Pinocchio only."""
    model, data = m.model, m.model.createData()
    fid = model.getFrameId(m.tcp_frame)
    wTp = m.world_T_program
    Rpw = wTp.rotation.T
    B = np.zeros((6, 6))
    B[:3, :3] = B[3:, 3:] = Rpw
    Winv = np.eye(len(q0)) if winv is None else np.diag(winv)
    qs = [q0.copy()]
    q = q0.copy()
    for i in range(1, len(chunk)):
        J = B @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        act = wTp.actInv(data.oMf[fid])
        e = np.concatenate([chunk.p[i - 1] - act.translation, pin.log3(chunk.R[i - 1] @ act.rotation.T)])
        dx = np.concatenate([chunk.p[i] - chunk.p[i - 1], pin.log3(chunk.R[i] @ chunk.R[i - 1].T)])
        dt = chunk.t[i] - chunk.t[i - 1]
        q = q + Winv @ J.T @ np.linalg.solve(J @ Winv @ J.T, dx + dt * gains * e)
        qs.append(q.copy())
    return np.array(qs)


@pytest.mark.parametrize("rail_weight", [1.0, 0.1])
def test_plain_pseudoinverse_reproduced(tmp_path: Path, rail_weight: float) -> None:
    """Null-space gains 0: unit weights give J^T (J J^T)^-1 exactly; the built-in rail weight 0.1
    gives the weighted W^-1 J^T (J W^-1 J^T)^-1 exactly."""
    machine = machine_variant(tmp_path, {"weight = 0.1 ": f"weight = {rail_weight} "})
    chunks = program(tmp_path, "N10 G0 X0 Y0 Z0 A90 B0 C180\nN20 G1 X300 Y-100 Z50 A80 B10 C175 F6000\n",
                     machine)
    c = _concat(chunks)
    n = 120
    head = SampleChunk(0, c.t[:n], c.p[:n], c.R[:n], c.line[:n], c.v[:n], c.block_end[:n], [])
    gains = np.array([3.0, 5.0, 7.0, 20.0, 30.0, 40.0])  # large enough for the feedback to matter
    settings = ClikSettings.from_machine(machine, gains=gains, nullspace_gain=0.0, joint_limit_gain=0.0,
                                         singularity_gain=0.0, manipulability_threshold=0.0)
    expected = np.ones(7)
    expected[0] = rail_weight
    assert np.all(machine.weights == expected)
    sol = ClikSolver(machine, settings).run(head)
    assert not sol.damped.any()
    ref = plain_pinv_run(machine, sol.q[0], head, gains, None if rail_weight == 1.0 else 1.0 / expected)
    assert np.abs(ref[-1] - ref[0]).max() > 1e-3  # the path really moves the joints
    np.testing.assert_allclose(sol.q, ref, rtol=0, atol=1e-12)


# --- 3. step disturbance decays like (1 - dt K_j)^n ------------------------------------------


def stationary(m: Machine, n: int, t0: float = 0.0, index0: int = 0) -> SampleChunk:
    """A hand-made dwell at X0 Y0 Z0 A90 B0 C180 (program frame), n samples at the IPO clock."""
    t = t0 + IPO * np.arange(n)
    R = abc_to_matrix(math.pi / 2, 0.0, math.pi)
    return SampleChunk(index0, t, np.zeros((n, 3)), np.repeat(R[None], n, 0), np.full(n, 7, np.int64),
                       np.zeros(n), np.zeros(n, bool), [])


@pytest.mark.parametrize("form", ["rotvec", "rpy"])
def test_disturbance_decays_per_component(machine: Machine, form: str) -> None:
    """e_n = (I - dt K)^n e_0 per component, with six distinct gains (two above 1/dt: alternating).

    Linearisation: the loop is e_i = (I - dt K) e_{i-1} + O(|dq|^2); with |e_0| ~ 2e-5 (m, rad)
    the second-order remainder per step is ~|e|^2 times a curvature of order 1/m, i.e. < 1e-9, a
    relative 5e-5 of e_0. Tolerance 1e-3 |e_0|_max (2e-8) covers it with margin and still tells
    apart neighbouring rates (factors differ by >= 0.2 per step).
    """
    K = np.array([10.0, 50.0, 100.0, 200.0, 300.0, 400.0])  # dt K = 0.04 .. 1.6
    solver = ClikSolver(machine, ClikSettings.from_machine(machine, gains=K, orientation_error=form))
    first = solver.run(stationary(machine, 5))
    assert np.abs(first.e).max() < 1e-12
    Jt, _ = solver._task(solver.q, solver.prev_row)
    dx0 = np.array([1.0, -2.0, 1.5, -1.0, 2.0, -1.5]) * 1e-5  # wanted initial error, all six differ
    dq = -np.linalg.pinv(Jt) @ dx0  # e = x_des - FK: moving FK by -dx0 gives e = +dx0
    solver.disturb(dq)
    e0 = solver.st[:6].copy()  # the error (the null-space rate follows it)
    np.testing.assert_allclose(e0, dx0, atol=1e-9)  # linear map holds at this size
    n = 12
    sol = solver.run(stationary(machine, n, t0=5 * IPO, index0=5))
    steps = np.arange(1, n + 1)[:, None]
    expected = (1.0 - IPO * K)[None, :] ** steps * e0[None, :]
    np.testing.assert_allclose(sol.e, expected, rtol=0, atol=1e-3 * np.abs(e0).max())
    assert np.all(np.sign(sol.e[:2, 5]) == [-np.sign(e0[5]), np.sign(e0[5])])  # dt K = 1.6 rings


# --- 4. refused gains, unreachable poses, limit violations ---------------------------------


@pytest.mark.parametrize("text", ["garbage", "1,2,3", "1,2,3,4,5,6,7", "1,2,x,4,5,6", ""])
def test_gain_text_refused(text: str) -> None:
    with pytest.raises(UsageError, match=r"--gains: expected a preset \(empiric, paper\) or six numbers"):
        parse_gains(text)


def test_gain_presets_are_table_1() -> None:
    np.testing.assert_array_equal(parse_gains("empiric"), [1, 1, 1, 10, 2, 2])
    np.testing.assert_array_equal(parse_gains("paper"), [1.92, 1.84, 1.87, 11.09, 5.98, 2.27])
    np.testing.assert_array_equal(parse_gains("1,2,3,4,5,6.5"), [1, 2, 3, 4, 5, 6.5])


@pytest.mark.parametrize("k, name", [(500.0, "K_x"), (0.0, "K_x"), (-1.0, "K_x"), (math.nan, "K_x"),
                                     (math.inf, "K_x")])
def test_gains_outside_stability_bound_refused(machine: Machine, k: float, name: str) -> None:
    """K t_IPO = 2 (K = 500/s at 4 ms) is the first unstable gain; 0 and below do not converge."""
    gains = np.array([k, 1, 1, 10, 2, 2])
    with pytest.raises(UsageError, match=rf"gain {name}=\S+ 1/s is outside the discrete stability bound "
                                         r"0 < K\*t_IPO < 2 \(t_IPO=0.004 s: need 0 < K < 500 1/s\)"):
        ClikSolver(machine, ClikSettings.from_machine(machine, gains=gains))
    check_gains(np.array([499.9, 1, 1, 10, 2, 2]), IPO)  # just inside: accepted


def test_unreachable_start_pose(machine: Machine, tmp_path: Path) -> None:
    chunks = program(tmp_path, "N10 G0 X0 Y0 Z0 A90 B0 C180\nN20 G0 Y-10000\n", machine)
    # the rapid itself is reachable only for a while; the error names block line 2
    with pytest.raises(SolverError) as err:
        run(chunks, machine)
    assert err.value.line == 2 and "divergence bound 1 mm" in str(err.value) and ":2: t=" in str(err.value)
    chunks = program(tmp_path, "N10 G0 X0 Y-10000 Z0 A90 B0 C180\nN20 G1 X10 F100\n", machine)
    with pytest.raises(SolverError, match=r"<input>:1: t=0.000 s: start pose is out of reach"):
        run(chunks, machine)


def test_unreachable_never_nan(machine: Machine, tmp_path: Path) -> None:
    """Run up to the failure with a generous bound: what is emitted before it is finite."""
    chunks = program(tmp_path, "N10 G0 X0 Y0 Z0 A90 B0 C180\nN20 G1 Y-10000 F60000\n", machine)
    solver = ClikSolver(machine, ClikSettings.from_machine(machine, max_error_m=0.5))
    done = []
    with pytest.raises(SolverError) as err:
        for c in chunks:
            done.append(solver.run(c))
    assert err.value.line == 2
    assert all(np.isfinite(s.q).all() and np.isfinite(s.e).all() for s in done)


def test_rail_stroke_end_holds_the_rail_and_the_arm_takes_over(machine: Machine, line6: list[SampleChunk],
                                                                 tmp_path: Path) -> None:
    """Rail stroke cut to 1500 mm: the rail (home 1000 mm) follows the 6 m line, brakes before the
    end of its stroke and stands there while the arm reaches on, until the tool is out of the arm's
    reach: the run stops there naming the rail at its end, never with the rail beyond it."""
    short = machine_variant(tmp_path, {"max = 8500.0": "max = 1500.0"})
    with pytest.raises(SolverError) as err:
        run(line6, short)
    msg = str(err.value)
    assert err.value.line == 3
    assert re.search(r"^<input>:3: t=\d+\.\d{3} s: path error .* the pose is out of reach of the arm with the rail "
                     r"at the end of its stroke, 1500\.0 mm$", msg), msg
    # the rail reaches 1500 mm after more than the TCP's 5.025 s (it shares the motion with the arm)
    # and the arm then reaches on along the rail
    assert err.value.t > 6.0


def test_speed_violation(machine: Machine, line6: list[SampleChunk], tmp_path: Path) -> None:
    """Rail max speed 50 mm/s against the 100 mm/s feed along the rail."""
    slow = machine_variant(tmp_path, {"max_speed = 2500.0": "max_speed = 50.0"})
    with pytest.raises(SolverError, match=r"<input>:3: t=\S+ s: axis E1 speed 5\d\.\d{4} mm/s beyond its "
                                          r"limit 50\.0000 mm/s"):
        run(line6, slow)
    sols = run(line6, slow, allow_limits=True)
    v = [x for s in sols for x in s.violations]
    # independent finite differences of the emitted rail positions name the same first sample
    q, t = stack(sols, "q"), np.concatenate([s.samples.t for s in sols])
    rail_speed = np.diff(q[:, 0]) / np.diff(t)
    assert v[0].axis == "E1" and v[0].kind == "speed" and v[0].line == 3
    assert v[0].t == t[1 + np.argmax(rail_speed > 0.05)]
    # at cruise the null-space pull has handed the whole 100 mm/s feed to the rail: the peak of
    # the run (one record for it, however many chunks it spans), the finite differences' maximum
    assert max(x.peak for x in v) == pytest.approx(100.0, rel=1e-6)
    assert max(x.peak for x in v) == pytest.approx(1e3 * rail_speed.max(), rel=1e-12)


# --- 5. start -------------------------------------------------------------------------------


def test_start_on_path_and_rail_by_preference(machine: Machine) -> None:
    """FK(q_0) = x_des(t_0); the rail is where the preferred posture puts it.

    Preference (A1, A2, A3) = (90, -60, 100) deg, A4..A6 free. The tool-down pose's wrist centre
    lies straight above the TCP, so A1..A3 depend only on it; mirroring the arm in the plane
    x = rail (A1 = 90 + d <-> 90 - d) leaves A2, A3 unchanged, so the cost is even in d and its
    minimum is A1 = 90 deg exactly: the rail stands at the TCP's world x = program X + 1.0 m.
    Shifting the pose by 2 m shifts the rail by 2 m and leaves the arm unchanged. Tolerance 1e-9:
    the start iterates until its step is below 1e-11 (m, rad) with a contraction factor 0.5.
    """
    R = abc_to_matrix(math.pi / 2, 0.0, math.pi)
    starts = {}
    for x in (0.0, 2.0):
        s = ClikSolver(machine, ClikSettings.from_machine(machine))
        p = np.array([x, 0.0, 0.0])
        q0 = s.start(p, R, line=1)
        pa, Ra = machine.fk(q0)
        assert np.linalg.norm(pa - p) < 1e-9
        assert np.linalg.norm(pin.log3(R @ Ra.T)) < 1e-9
        starts[x] = q0
    assert starts[0.0][0] == pytest.approx(1.0, abs=1e-9)
    assert starts[2.0][0] - starts[0.0][0] == pytest.approx(2.0, abs=1e-9)
    np.testing.assert_allclose(starts[2.0][1:], starts[0.0][1:], atol=1e-9)
    assert starts[0.0][1] == pytest.approx(math.pi / 2, abs=1e-9)


@pytest.mark.parametrize("form", ["rotvec", "rpy"])
def test_start_posture_within_joint_ranges(machine: Machine, form: str) -> None:
    """Tool tilted to B = 80 deg: the rpy-form Newton start used to land on A5 = 262 deg, a whole
    turn off an in-range posture of the same pose (-98 deg), and the run stopped at t = 0."""
    R = abc_to_matrix(0.0, math.radians(80.0), 0.0)
    p = np.array([0.0, 0.0, 0.6])
    q0 = ClikSolver(machine, ClikSettings.from_machine(machine, orientation_error=form)).start(p, R, line=1)
    assert np.all(machine.q_lower <= q0) and np.all(q0 <= machine.q_upper)
    pa, Ra = machine.fk(q0)
    assert np.linalg.norm(pa - p) < 1e-9 and np.linalg.norm(pin.log3(R @ Ra.T)) < 1e-9


def test_run_starts_on_path(machine: Machine, line6: list[SampleChunk]) -> None:
    sol = ClikSolver(machine, ClikSettings.from_machine(machine)).run(line6[0])
    assert np.abs(sol.e[0]).max() < 1e-9
    assert sol.q[0, 0] == pytest.approx(1.0, abs=1e-9)


# --- 6. orientation forms ------------------------------------------------------------------


def test_rpy_and_rotvec_agree_away_from_gimbal_lock(machine: Machine, tmp_path: Path) -> None:
    """Both forms track within ~2e-5 (m, rad) with the same gains, so their joint paths differ by
    about that over the Jacobian's inverse gain (~1/m): 1e-4 is a loose, justified bound."""
    chunks = program(tmp_path, "N10 G0 X0 Y0 Z0 A90 B0 C180\nN20 G1 X1000 A60 B20 C170 F6000\n"
                               "N30 G1 X1500 Y-200 A100 B-10 C190\n", machine)
    q = {f: stack(run(chunks, machine, orientation_error=f), "q") for f in ("rotvec", "rpy")}
    assert np.abs(q["rotvec"] - q["rpy"]).max() < 1e-4
    assert np.abs(q["rotvec"][-1] - q["rotvec"][0]).max() > 0.1  # not a trivial path


def test_rotvec_fine_at_b90_rpy_not(machine: Machine, tmp_path: Path) -> None:
    """B = 90 deg (tool axis along +x, the HOME flange orientation): rotvec tracks, rpy fails."""
    text = "N10 G0 X0 Y0 Z600 A0 B90 C0\nN20 G1 X500 F6000\nN30 G1 Z400\n"
    chunks = program(tmp_path, text, machine)
    q = stack(run(chunks, machine, orientation_error="rotvec"), "q")
    pos, rot = true_pose_errors(machine, q, chunks)
    assert pos.max() < 0.08e-3 and rot.max() < 1e-4
    with pytest.raises(SolverError):  # E(rpy)^-1 has 1/cos(B) = 1/cos(90 deg): the start cannot solve
        run(chunks, machine, orientation_error="rpy")


# --- 7. kernel helpers against Pinocchio -----------------------------------------------------


def random_rotations(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        w = rng.normal(size=3)
        out.append(pin.exp3(w / np.linalg.norm(w) * rng.uniform(0, math.pi)))
    return out


def test_kernel_log3_vs_pinocchio() -> None:
    """Against the rotation vector each R was built from (pin.exp3) and against pin.log3.

    Near pi the axis comes from R's symmetric part; the angle must come from atan2, not acos
    (acos loses ~1e-16 / sin(theta), and theta / (2 sin theta) amplifies it again: the old kernel
    was 2.5e-8 rad off at pi - 1.4e-4). 1e-11 is a few hundred ulps of pi.
    """
    rng = np.random.default_rng(3)
    cases = []
    for _ in range(300):
        w = rng.normal(size=3)
        cases.append(w / np.linalg.norm(w) * rng.uniform(0, math.pi))
    for angle in (1e-12, 1e-9, 1e-6, 0.999e-4, 1.001e-4, 1e-2):  # near 0, both sides of the switch
        w = rng.normal(size=3)
        cases.append(w / np.linalg.norm(w) * angle)
    for eps in (1e-11, 1e-9, 1e-6, 0.999e-4, 1.001e-4, 1.37e-4, 1e-3):  # near pi, both sides
        for _ in range(5):
            w = rng.normal(size=3)
            cases.append(w / np.linalg.norm(w) * (math.pi - eps))
    out = np.empty(3)
    for w in cases:
        R = pin.exp3(w)
        kern.log3(np.ascontiguousarray(R).reshape(9), out)
        np.testing.assert_allclose(out, w, atol=1e-11)
        np.testing.assert_allclose(out, pin.log3(R), atol=1e-10)


def test_kernel_rpy_vs_pinocchio() -> None:
    rng = np.random.default_rng(4)
    out = np.empty(3)
    for _ in range(300):
        r, p, y = rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)
        R = pin.rpy.rpyToMatrix(r, p, y)
        kern.rpy(np.ascontiguousarray(R).reshape(9), out)
        np.testing.assert_allclose(out, pin.rpy.matrixToRpy(R), atol=1e-12)


def test_kernel_rpy_jacobian_vs_pinocchio(machine: Machine) -> None:
    """Angular rows of the rpy task Jacobian = computeRpyJacobianInverse(rpy, WORLD) @ omega rows."""
    rng = np.random.default_rng(5)
    C = kern.pack_constants(np.ones(6), np.ones(7), np.eye(3), np.zeros(3),
                            0.0, 0.05, None, 10, kern.FORM_RPY, 1e-3)
    for _ in range(50):
        r, p, y = rng.uniform(-3, 3), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
        H = np.eye(4)
        H[:3, :3] = pin.rpy.rpyToMatrix(r, p, y)
        H[:3, 3] = rng.normal(size=3)
        J = rng.normal(size=(6, 7))
        Jt, pp, R = np.empty((6, 7)), np.empty(3), np.empty(9)
        kern.task_jacobian(J, H, C, kern.FORM_RPY, Jt, pp, R)
        Einv = pin.rpy.computeRpyJacobianInverse(np.array([r, p, y]), pin.ReferenceFrame.WORLD)
        np.testing.assert_allclose(Jt[:3], J[:3], atol=1e-14)
        np.testing.assert_allclose(Jt[3:], Einv @ J[3:], atol=1e-10)
        np.testing.assert_allclose(pp, H[:3, 3], atol=1e-15)


def test_kernel_min_norm_step_vs_numpy() -> None:
    """Weighted, undamped: W^-1 J^T (J W^-1 J^T)^-1 v; damped: (J W^-1 J^T + lambda^2 I)."""
    rng = np.random.default_rng(6)
    for _ in range(20):
        J = rng.normal(size=(6, 7))
        v = rng.normal(size=6)
        winv = rng.uniform(0.1, 3.0, size=7)
        dq = np.empty(7)
        A = J @ np.diag(winv) @ J.T
        mu, damped = kern.min_norm_step(J, v, winv, 0.0, 0.05, dq)
        assert not damped and mu == pytest.approx(math.sqrt(np.linalg.det(A)), rel=1e-10)
        np.testing.assert_allclose(dq, winv * (J.T @ np.linalg.solve(A, v)), rtol=1e-10, atol=1e-12)
        thr = 2.0 * mu
        mu2, damped = kern.min_norm_step(J, v, winv, thr, 0.05, dq)
        lam = 0.05 * (1 - (mu / thr) ** 2)
        assert damped
        np.testing.assert_allclose(dq, winv * (J.T @ np.linalg.solve(A + lam * lam * np.eye(6), v)),
                                   rtol=1e-10, atol=1e-12)


# --- 8. damped least squares, determinism -----------------------------------------------------


def test_damped_least_squares_reported_and_tracking(machine: Machine, line6: list[SampleChunk]) -> None:
    """Threshold above every manipulability on the run: each step is damped, the loop still tracks.

    The damping leaves a fraction f ~ lambda^2 / sigma_min^2 of each feed-forward increment
    unexecuted; the feedback settles where dt K e = f dx, e ~ f v / K: bounded, here < 0.08 mm.
    (With thr = 10 mu, lambda ~ 0.05, it sits at ~0.97 mm, just under the divergence bound.)"""
    plain = run(line6[:1], machine)
    mu = stack(plain, "manipulability")[1:]
    thr = 1.05 * mu.max()  # lambda = 0.05 (1 - (mu/thr)^2) ~ 0.004
    sols = run(line6[:1], machine, manipulability_threshold=thr)
    damped = stack(sols, "damped")
    assert damped[1:].all()  # row 0 is the start (no step)
    assert (stack(sols, "manipulability")[1:] < thr).all()
    e = stack(sols, "e")
    assert np.linalg.norm(e[:, :3], axis=1).max() < 0.08e-3
    assert not stack(plain, "damped").any()


def test_deterministic(machine: Machine, line6: list[SampleChunk]) -> None:
    a = stack(run(line6, machine), "q")
    b = stack(run(line6, machine), "q")
    assert np.array_equal(a, b)
