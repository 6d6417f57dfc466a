"""The compiled chord decimation (redundpost/native/density.c) against its numpy reference in
redundpost/dialects/density.py: the same kept samples on solved chunks of the samples for several
tolerances, and the same chord test on random sample pairs (the FK inside is the batch FK's, the
angle's 3x3 product written out instead of numpy's BLAS one: equal away from the tolerance)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from redundpost.dialects.density import ChordSelector, chord_ok, chord_ok_reference
from redundpost.machine.model import load_machine
from redundpost.pipeline import read_program, sample, solve
from redundpost.solver.settings import ClikSettings

ROOT = Path(__file__).resolve().parents[3]


def _solutions(name: str):
    m = load_machine()
    src = ROOT / "samples" / name
    settings = ClikSettings.from_machine(m)
    return m, [s.solution for s in solve(sample(read_program(src, None, m), m), m, settings, str(src))
               if s.solution is not None]


@pytest.mark.parametrize("name", ["wing-edge.nc", "arc.nc", "orient.nc"])
@pytest.mark.parametrize("tol_mm", [0.0005, 0.005, 0.05])
def test_greedy_keeps_the_samples_the_reference_keeps(name: str, tol_mm: float) -> None:
    m, sols = _solutions(name)
    sel = ChordSelector(m, tol_mm * 1e-3)
    total = 0
    for sol in sols:
        mask = sol.samples.block_end.copy()
        mask[0] = mask[-1] = True
        hard = np.flatnonzero(mask)
        for a, b in zip(hard[:-1].tolist(), hard[1:].tolist()):
            got = sel._greedy(sol, a, b)
            assert got == sel._greedy_reference(sol, a, b), (a, b)
            total += len(got)
    assert total > 0


def test_chord_test_equals_the_reference_on_random_pairs() -> None:
    m, sols = _solutions("wing-edge.nc")
    rng = np.random.default_rng(3)
    sol = sols[0]
    n = len(sol.samples.t)
    outcomes = set()
    for _ in range(300):
        a = int(rng.integers(0, n - 2))
        b = int(min(n - 1, a + rng.integers(1, 400)))
        tol = float(10.0 ** rng.uniform(-8, -4))
        want = chord_ok_reference(m, sol, a, b, tol)
        assert chord_ok(m, sol, a, b, tol) == want, (a, b, tol)
        outcomes.add(want)
    assert outcomes == {True, False}


@pytest.mark.parametrize("tol", [1e-8, 5e-6, 1e-3, 0.3])
def test_chord_test_at_the_orientation_tolerance(tol: float) -> None:
    """The compiled test compares the angle with the tolerance through tan (atan2 only near the
    boundary): a sample whose desired orientation is its chord pose's turned by tol (1 -+ 1e-6)
    about a tilted axis, its desired position the chord pose's own, passes below and fails above
    (the angle comes from the geometry: R_desired = R Rot(axis, theta))."""
    from dataclasses import replace

    from redundpost.rotations import skew
    from redundpost.machine.chain import compiled_fk

    m, sols = _solutions("wing-edge.nc")
    sol = sols[0]
    a, b, j = 100, 102, 101
    t = sol.samples.t
    s = (t[j] - t[a]) / (t[b] - t[a])
    p, R = compiled_fk(m).fk_batch((sol.q[a] + s * (sol.q[b] - sol.q[a]))[None])
    K = skew(np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81]))
    for factor, want in ((1 - 1e-6, True), (1 + 1e-6, False)):
        theta = tol * factor
        Pd, Rd = sol.samples.p.copy(), sol.samples.R.copy()
        Pd[j] = p[0]
        Rd[j] = R[0] @ (np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K)  # Rodrigues
        moved = replace(sol, samples=replace(sol.samples, p=Pd, R=Rd))
        assert chord_ok(m, moved, a, b, tol) is want, (tol, factor)
