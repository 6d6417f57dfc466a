"""The joint path does not depend on the timing: the null-space terms per unit of path length.

The CLIK's null-space part is taken over the step's length along the programmed path (over the
reference speeds ``[clik] nullspace_speed_mm_s`` and the orientation speed), not over its
duration (redundpost/solver/clik.py). Checked from outside the kernel:

- a standing tool (the path at rest, s' = 0) leaves every joint where it is, where the per-second
  null space walks the joints towards the preferred posture;
- along a path sampled at exactly the reference speed, the per-length step is the per-second one;
- the same program at two feeds, resampled by the tool tip's arc length (FK of the solved joints,
  not the sampler's own s), gives the same joints q(s); with the per-second null space it does
  not (so the comparison can fail).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from redundpost.errors import MachineError, UsageError
from redundpost.machine import load_machine
from redundpost.machine.chain import compiled_fk, fk_jacobian
from redundpost.pipeline import read_program, sample, scale_feed, solve
from redundpost.solver import kernels as kern
from redundpost.solver.settings import ClikSettings

from variants import builtin_variant

PROGRAM = """(two feeds, one joint path)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
N30 G1 X400 Y300 Z80 A95 B10 C175 F2000
N40 G1 X900 Y-200 Z20 A85 B-10 C185
N50 G1 X300 Y-300 Z60 A90 B0 C180
N60 M30
"""


def _run_kernel(m, S: np.ndarray, q0: np.ndarray, path_speeds) -> np.ndarray:
    """The compiled step over the desired rows S, the posture pull at 20 1/s towards home."""
    K = compiled_fk(m).chain
    nq, n = len(q0), len(S) - 1
    C = kern.pack_constants(np.full(6, 100.0), 1.0 / m.weights, np.eye(3), np.zeros(3), 0.0, 0.05, None, 10,
                            kern.FORM_ROTVEC, 1.0, nullspace_acc=np.full(nq, 50.0), nullspace_speed=np.full(nq, 5.0),
                            path_speeds=path_speeds)
    P = np.array([-1.0, 1.0, 0.0, 1.0 + 2 * nq, 20.0, *(20.0 * np.ones(nq)), *m.q_home])
    G = np.full(n + 1, np.nan)
    q, O, st = q0.copy(), np.zeros((n, nq + 10)), np.zeros(kern.state_size(nq, 0))
    H, J = np.empty((4, 4)), np.empty((6, nq))
    k = 0
    while k <= n:
        fk_jacobian(K, q, H, J, True)
        k += kern.clik_iteration(k, J, H, q, S, C, O, st, P, G)
    return O[:, :nq]


def _pose_rows(m, q0: np.ndarray, n: int, dt: float, step: np.ndarray) -> np.ndarray:
    K = compiled_fk(m).chain
    H, J = np.empty((4, 4)), np.empty((6, len(q0)))
    fk_jacobian(K, q0, H, J, False)
    S = np.empty((n + 1, 13))
    S[:, :3] = H[:3, 3] + np.arange(n + 1)[:, None] * step
    S[:, 3:12], S[:, 12] = H[:3, :3].reshape(9), dt
    S[0, 12] = 0.0
    return S


@pytest.mark.parametrize("noise_m", [0.0, 1e-14])
def test_a_standing_tool_leaves_the_null_space_at_rest(noise_m: float) -> None:
    """200 IPO cycles of the same pose (a dwell), 0.3 rad (m) off the preferred posture: per length
    nothing moves (the path has no length; a pose that stands to within rounding, 1e-14 m from
    cycle to cycle, neither); per second the pull moves the joints."""
    m = load_machine()
    q0 = m.q_home + 0.3
    S = _pose_rows(m, q0, 200, 0.004, np.zeros(3))
    S[1:, :3] += noise_m * (-1.0) ** np.arange(200)[:, None]
    per_length = _run_kernel(m, S, q0, (0.05, 1.0))
    per_second = _run_kernel(m, S, q0, None)
    assert np.abs(per_length - q0).max() < 1e-12
    assert np.abs(per_second[-1] - q0).max() > 0.05


def test_at_the_reference_speed_the_step_is_the_per_second_one() -> None:
    """A straight path sampled at exactly v_ref = 50 mm/s (0.2 mm per 4 ms cycle): the null-space
    step hn = |dp| / v_ref is dt (to rounding), so the two modes give the same joints."""
    m = load_machine()
    q0 = m.q_home + 0.05
    dt, v_ref = 0.004, 0.05
    S = _pose_rows(m, q0, 300, dt, np.array([v_ref * dt, 0.0, 0.0]))
    a = _run_kernel(m, S, q0, (v_ref, 1.0))
    b = _run_kernel(m, S, q0, None)
    assert np.abs(a - b).max() < 1e-9
    assert np.abs(a[-1] - q0).max() > 1e-3  # the pull did move the joints (not a vacuous equality)


def _joint_path(m, program: Path, factor: float, per_second: bool) -> tuple[np.ndarray, np.ndarray, float]:
    s = ClikSettings.from_machine(m)
    if per_second:
        s = replace(s, nullspace_speed=None)
    items = scale_feed(read_program(program, None, m, runs=True), factor)
    Q, T = [], 0.0
    for step in solve(sample(items, m), m, s):
        if step.solution is not None:
            Q.append(step.solution.q)
            T = float(step.samples.t[-1])
    q = np.concatenate(Q)
    p, _ = compiled_fk(m).fk_batch(q)  # the tool tip from the joints: not the sampler's s
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return arc, q, T


def _resampled(arc: np.ndarray, q: np.ndarray, grid: np.ndarray) -> np.ndarray:
    keep = np.concatenate([[True], np.diff(arc) > 1e-12])  # the samples where the tip stands add nothing
    return np.column_stack([np.interp(grid, arc[keep], q[keep, j]) for j in range(q.shape[1])])


def test_the_same_program_at_two_feeds_has_the_same_joint_path(tmp_path: Path) -> None:
    """F2000 and F6000 over three 5-axis lines with the posture pull moving the rail by about a
    metre: the joints at the same arc length agree within 0.2 mm / 0.2 mrad (what remains is the
    step size, 3 times longer at the higher feed); per second they differ by tens of mm."""
    m = load_machine()
    program = tmp_path / "feeds.nc"
    program.write_text(PROGRAM)
    tol = 2e-4  # m or rad
    diffs = {}
    for per_second in (False, True):
        slow, fast = (_joint_path(m, program, f, per_second) for f in (1.0, 3.0))
        assert fast[2] < 0.5 * slow[2]  # the feed did change the timing
        grid = np.linspace(0.0, min(slow[0][-1], fast[0][-1]), 3000)
        diffs[per_second] = np.abs(_resampled(slow[0], slow[1], grid) - _resampled(fast[0], fast[1], grid)).max()
        assert np.ptp(slow[1][:, 0]) > 0.5  # the rail moved: the null space had work to do
    assert diffs[False] < tol
    assert diffs[True] > 100 * tol


def test_the_reference_speed_is_checked_where_it_is_read(tmp_path: Path) -> None:
    m = load_machine()
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(UsageError, match="nullspace_speed must be a positive path speed"):
            ClikSettings.from_machine(m, nullspace_speed=bad)
    spec = builtin_variant(tmp_path, {"\n[clik]\n": "\n[clik]\nnullspace_speed_mm_s = 0.0\n"})
    with pytest.raises(MachineError, match="nullspace_speed_mm_s"):
        load_machine(str(spec))
    assert load_machine().defaults.solver.nullspace_speed == pytest.approx(0.05)
