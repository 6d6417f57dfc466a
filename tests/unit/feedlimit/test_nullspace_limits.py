"""The null-space motion within its share of every axis' speed and acceleration (redundpost/solver/clik.py).

The null-space terms ask for a joint rate at once (the posture pull: w (q_pref - q)), and no feed
slows it. Checked here:

- on the step itself: the null-space rate the step keeps (the loop state, ``st``'s last nq values)
  changes by at most its share of max_acceleration times dt per step and stays within its share of
  max_speed, and starts from 0;
- on a written program, by finite differences of the file alone: samples/kukacnc-cell.nc starts
  its Cartesian motion from an #MCS posture 5 deg from the preferred one; the pull's step there
  used to accelerate the rail at 77 700 mm/s^2 (39 times its limit). Now no axis speed or
  acceleration between written blocks is above its limit, and the path is still followed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import MachineError, UsageError
from redundpost.machine import load_machine
from redundpost.solver import kernels as kern
from redundpost.solver import objectives
from redundpost.machine.chain import compiled_fk, fk_jacobian
from redundpost.solver.objectives import Posture
from redundpost.solver.settings import ClikSettings

from test_allow_limits import finite_differences
from variants import builtin_variant
from oracles.written import written_blocks

ROOT = Path(__file__).resolve().parents[3]
CELL = ROOT / "samples" / "kukacnc-cell.nc"


def test_each_step_keeps_the_null_space_rate_within_its_share_of_the_limits() -> None:
    """A standing pose, the posture pull at 20 1/s from 0.3 rad (or m) off the preferred posture on
    every axis: unlimited, the first step's null-space rate would be w |q_pref - q| ~ 6 units/s.
    With shares of 0.5 (rad, m)/s^2 and 0.2 (rad, m)/s the kept rate grows by at most 0.5 dt per
    step from 0 and never exceeds 0.2; it reaches that cap (the pull wants more); the tool stands."""
    m = load_machine()
    K = compiled_fk(m).chain
    nq, n, dt = 7, 200, 0.004
    q_pref = m.q_home.copy()
    q0 = q_pref + 0.3  # every axis 0.3 rad (the rail 0.3 m) off its preference
    H, J = np.empty((4, 4)), np.empty((6, nq))
    fk_jacobian(K, q0, H, J, False)
    S = np.empty((n + 1, 13))
    S[:, :3], S[:, 3:12], S[:, 12] = H[:3, 3], H[:3, :3].reshape(9), dt
    S[0, 12] = 0.0
    acc, speed = np.full(nq, 0.5), np.full(nq, 0.2)
    C = kern.pack_constants(np.full(6, 100.0), 1.0 / m.weights, np.eye(3), np.zeros(3), 0.0, 0.05, None, 10,
                            kern.FORM_ROTVEC, 1.0, nullspace_acc=acc, nullspace_speed=speed)
    P = np.array([-1.0, 1.0, 0.0, 1.0 + 2 * nq, 20.0, *(20.0 * np.ones(nq)), *q_pref])  # posture, 20 1/s
    G = np.full(n + 1, np.nan)
    q, O, st = q0.copy(), np.zeros((n, nq + 10)), np.zeros(kern.state_size(nq, 0))
    rates = [st[-nq - 2:-2].copy()]  # the null-space rate (kernels: state_size)
    k = 0
    while k <= n:
        fk_jacobian(K, q, H, J, True)
        k += kern.clik_iteration(k, J, H, q, S, C, O, st, P, G)
        if k >= 1 and len(rates) < k + 1:
            rates.append(st[-nq - 2:-2].copy())
    rates = np.array(rates)
    steps = np.abs(np.diff(rates, axis=0))
    assert np.all(steps <= acc * dt * (1 + 1e-12))  # the acceleration share, every step, every axis
    assert np.all(np.abs(rates) <= speed * (1 + 1e-12))  # the speed share
    assert np.abs(rates).max() == pytest.approx(0.2, rel=1e-9)  # the pull wanted more: it is at the cap
    assert np.abs(O[:, 7:10]).max() < 1e-6  # the tool stands (m): only the null space moved
    assert np.abs(O[-1, :nq] - q0).max() > 0.05  # and it did move


def test_kukacnc_cell_written_program_keeps_every_axis_within_its_limits(tmp_path: Path) -> None:
    m = load_machine()
    out = tmp_path / "cell.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(CELL), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    values, T = written_blocks(out, [a.name for a in m.axes])
    s, s_allow, a, a_allow = finite_differences(values, T, m)
    keep = (np.diff(T)[1:] > 1e-4) & (np.diff(T)[:-1] > 1e-4)  # a block a microsecond long says nothing
    assert np.all(s <= s_allow)
    assert np.all(a[keep] <= a_allow[keep]), np.argwhere(a[keep] > a_allow[keep])[:5]
    rail = values[:, 0]
    assert rail.max() - rail.min() > 30.0  # the rail did move (not a vacuous check)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(CELL), "--accelerations"])
    assert res.exit_code == 0 and "PASS" in res.output, res.output


def test_the_share_is_checked_where_it_is_read(tmp_path: Path) -> None:
    m = load_machine()
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(UsageError, match="nullspace_share must be in"):
            ClikSettings.from_machine(m, nullspace_share=bad)
    spec = builtin_variant(tmp_path, {"\nnullspace_share = 0.5 ": "\nnullspace_share = 2.0 "})
    with pytest.raises(MachineError, match=r"nullspace_share: must be in \(0, 1\]"):
        load_machine(str(spec))
    assert objectives.pack((Posture(0.0),), m)[1] == 0.0  # no terms: the step has no null space to limit
