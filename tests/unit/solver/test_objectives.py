"""Null-space objectives: each term's gradient against an independent derivation, and a
tilt where the plain posture pull stops at the A5 limit while the joint-limit term carries it.

Independent references: the joint-limit measure H written out again here in numpy and
differentiated by central differences; the manipulability from ``numpy.linalg.det`` of Pinocchio
Jacobians at perturbed postures (central differences), never the kernel's own Hessian formula.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from redundpost.errors import SolverError
from redundpost.machine.model import Machine, load_machine
from redundpost.pipeline import sample_file, solve
from redundpost.solver import objectives
from redundpost.solver.objectives import JointLimits, Posture, Singularity
from redundpost.solver.objectives import joint_limits, posture, singularity
from redundpost.solver.objectives.singularity import arm_mask, log_manipulability_gradient
from redundpost.solver.settings import ClikSettings

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# B-76 C215 from the tool-down start: the wrist tilts back until A5 passes 120 deg (its limit)
TILT = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z0 A90 B0 C180\nN30 G1 B-76 C215 F3000\nN40 M30\n"


@pytest.fixture(scope="module")
def machine() -> Machine:
    return load_machine()


def jac(m: Machine, q: np.ndarray) -> np.ndarray:
    data = m.model.createData()
    return pin.computeFrameJacobian(m.model, data, q, m.tcp_fid, WORLD).copy()


@pytest.mark.parametrize("arm_only", [True, False])
def test_manipulability_gradient_matches_finite_differences(machine: Machine, arm_only: bool) -> None:
    rng = np.random.default_rng(3)
    d = arm_mask(machine) if arm_only else 1.0 / machine.weights
    for _ in range(5):
        q = machine.q_home + rng.normal(0.0, 0.4, machine.model.nq)
        grad = np.zeros(machine.model.nq)
        mu = log_manipulability_gradient(jac(machine, q), d, grad)

        def ln_mu(x: np.ndarray) -> float:
            J = jac(machine, x)
            return 0.5 * math.log(np.linalg.det(J @ np.diag(d) @ J.T))

        assert mu == pytest.approx(math.exp(ln_mu(q)), rel=1e-10)
        h = 1e-6
        fd = [(ln_mu(q + h * e) - ln_mu(q - h * e)) / (2 * h) for e in np.eye(machine.model.nq)]
        np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7)
    if arm_only:
        assert grad[0] == 0.0  # the rail position does not change the arm's Jacobian


def test_arm_manipulability_vanishes_at_wrist_singularity(machine: Machine) -> None:
    """A5 = 0 aligns A4 and A6: det(J_arm) = 0 (spherical wrist), and it grows like sin(A5)."""
    q = machine.q_home.copy()
    mus = []
    for a5 in (0.0, 5.0, 10.0):
        q[5] = math.radians(a5)
        mus.append(log_manipulability_gradient(jac(machine, q), arm_mask(machine), np.zeros(7)))
    assert mus[0] < 1e-6 * mus[1]  # zero up to rounding (sqrt of a ~1e-15 determinant)
    assert mus[2] / mus[1] == pytest.approx(math.sin(math.radians(10)) / math.sin(math.radians(5)), rel=0.02)


def test_joint_limit_term_is_the_gradient_of_its_measure(machine: Machine) -> None:
    term = JointLimits(7.0, 0.1)
    lo, hi = machine.q_lower, machine.q_upper
    rho = 0.1 * (hi - lo)

    def H(q: np.ndarray) -> float:  # the module docstring's measure, written out again
        return -0.5 * float(np.sum(np.maximum(0, rho - (q - lo)) ** 2 + np.maximum(0, rho - (hi - q)) ** 2))

    P = term.params(machine)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = lo + rng.uniform(-0.05, 1.05, 7) * (hi - lo)  # inside, in the zones, and beyond the limits
        out = np.zeros(7)
        joint_limits.add(0.004, q, np.zeros((6, 7)), P, out)
        fd = np.array([(H(q + 1e-7 * e) - H(q - 1e-7 * e)) / 2e-7 for e in np.eye(7)])
        np.testing.assert_allclose(out, 0.004 * 7.0 * fd, rtol=1e-6, atol=1e-12)
    middle = 0.5 * (lo + hi)
    out = np.zeros(7)
    joint_limits.add(0.004, middle, np.zeros((6, 7)), P, out)
    assert np.all(out == 0.0)  # away from the limits the term is off


def test_posture_term_and_the_packed_sum(machine: Machine) -> None:
    """The compiled sum equals the sum of the terms; weight 0 terms are left out of the pack."""
    q = machine.q_home + 0.3
    q[5] = machine.q_upper[5] - 0.01  # A5 inside its upper zone
    J = jac(machine, q)
    terms = (Posture(2.0), JointLimits(50.0, 0.1), Singularity(0.0, 0.5))
    P = objectives.pack(terms, machine)
    assert int(P[1]) == 2
    z = np.zeros(7)
    objectives.nullspace_step(0.004, q, J, P, math.nan, z)
    expect = 0.004 * 2.0 * machine.preferred_mask * (machine.q_preferred - q)
    rho = 0.1 * (machine.q_upper[5] - machine.q_lower[5])
    expect[5] -= 0.004 * 50.0 * (rho - 0.01)
    np.testing.assert_allclose(z, expect, rtol=1e-12, atol=1e-15)
    held = objectives.pack(terms, machine, held=0)
    objectives.nullspace_step(0.004, q, J, held, 1.25, z)
    assert z[0] == pytest.approx(1.25 - q[0]) and np.all(z[1:] == 0.0)


def _run(path: Path, m: Machine, **kw: float) -> np.ndarray:
    s = ClikSettings.from_machine(m, **kw)
    sols = [x.solution for x in solve(sample_file(path, m), m, s, str(path)) if x.solution is not None]
    e = np.concatenate([x.e for x in sols])
    assert np.abs(e[:, :3]).max() < 1e-5 and np.abs(e[:, 3:]).max() < 1e-5  # on the path (m, rad)
    return m.to_output(np.concatenate([x.q for x in sols]))


def test_joint_limit_objective_carries_a_tilt_past_the_a5_limit(machine: Machine, tmp_path: Path) -> None:
    path = tmp_path / "tilt.nc"
    path.write_text(TILT)
    with pytest.raises(SolverError, match=r"axis A5 position 120\.\d+ deg beyond its limit 120"):
        _run(path, machine, joint_limit_gain=0.0)  # today's solver: the posture pull only
    # the README's setting. The push at 50 1/s takes the whole of each axis' limits
    # (nullspace_share 1.0): at the default 0.5 the rail is still gathering speed towards its
    # 1.25 m/s share when the program ends, and the plain loop lags 14 um behind the path there
    out = _run(path, machine, joint_limit_gain=50.0, joint_limit_zone=0.1, nullspace_share=1.0)
    a5 = out[:, 5]
    assert 110.0 < a5.max() < 116.0  # the wrist still tilts far back, but stays out of its last 5 deg
    for k, axis in enumerate(machine.axes):
        assert axis.lower * axis.scale <= out[:, k].min() and out[:, k].max() <= axis.upper * axis.scale
    assert out[:, 0].max() - out[:, 0].min() > 300.0  # it is the rail (the null space) that made room
