"""Stability margins, the feedback-delay hook, the perturbed cases and robust tuning."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import SolverError
from redundpost.jobs import robustness
from redundpost.jobs.tune import KT_MAX, tune
from redundpost.machine.model import Machine, load_machine
from redundpost.machine.offsets import with_joint_offsets
from redundpost.path.sampler import SampleChunk
from redundpost.pipeline import read_program, sample_file_all, scale_feed
from redundpost.rotations import abc_to_matrix
from redundpost.solver import stability
from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import PRESETS, ClikSettings

ROOT = Path(__file__).resolve().parents[3]
LINE = ROOT / "samples" / "line.nc"
WING = ROOT / "samples" / "wing-edge.nc"
IPO = 0.004


@pytest.fixture(scope="module")
def machine() -> Machine:
    return load_machine()


def spectral_radius_of(k: float, d: int) -> float:
    """Largest root modulus of z^(d+1) - z^d + k, the characteristic polynomial of
    e_i = e_{i-1} - k e_{i-1-d} (independent of the closed-form bound: numpy's companion matrix)."""
    coeffs = np.zeros(d + 2)
    coeffs[0], coeffs[1] = 1.0, -1.0
    coeffs[-1] += k  # d = 0: z - 1 + k
    return float(np.abs(np.roots(coeffs)).max())


# --- the delay bound k_d = 2 sin(pi / (2 (2d + 1))) ---------------------------------------------


@pytest.mark.parametrize("d", range(0, 7))
def test_delay_bound_is_where_the_roots_leave_the_unit_circle(d: int) -> None:
    kd = stability.delay_bound(d)
    assert spectral_radius_of(kd * (1 - 1e-6), d) < 1.0 < spectral_radius_of(kd * (1 + 1e-6), d)
    assert spectral_radius_of(kd, d) == pytest.approx(1.0, abs=1e-9)
    # no earlier crossing: stable on a grid over the whole interval (0, k_d)
    assert max(spectral_radius_of(k, d) for k in np.linspace(1e-4, kd * (1 - 1e-4), 200)) < 1.0
    # the figures quoted in the docs
    assert [round(stability.delay_bound(i), 3) for i in range(4)] == [2.0, 1.0, 0.618, 0.445]


@pytest.mark.parametrize("k", [0.04, 0.07, 0.1, 0.25, 0.4, 0.445, 0.45, 0.5, 0.618, 0.62, 0.8,
                               0.999, 1.0, 1.2, 1.9, 1.999])
def test_max_stable_delay_matches_brute_force_on_the_roots(k: float) -> None:
    brute = -1
    for d in range(0, 500):
        if spectral_radius_of(k, d) < 1.0 - 1e-12:
            brute = d
        else:
            break
    assert stability.max_stable_delay(k) == brute
    assert stability.max_stable_delay(2.0) == stability.max_stable_delay(0.0) == -1


def test_margins_of_the_presets_by_hand() -> None:
    """empiric K = (1, 1, 1, 10, 2, 2) 1/s at 4 ms: K t = 0.004 ... 0.04, radius 1 - K t."""
    kt = stability.kt(np.array(PRESETS["empiric"]), IPO)
    np.testing.assert_allclose(kt, [0.004, 0.004, 0.004, 0.04, 0.008, 0.008])
    np.testing.assert_allclose(stability.spectral_radius(np.array(PRESETS["empiric"]), IPO),
                               [0.996, 0.996, 0.996, 0.96, 0.992, 0.992])
    # 0.04 < 2 sin(pi/78) = 0.0805 (d = 19) but not < 2 sin(pi/82)... computed, not copied:
    d = stability.max_stable_delays(np.array(PRESETS["empiric"]), IPO)[3]
    assert 0.04 < stability.delay_bound(int(d)) and not 0.04 < stability.delay_bound(int(d) + 1)


# --- the feedback-delay hook in the solver --------------------------------------------------------


def stationary(n: int, t0: float = 0.0, index0: int = 0) -> SampleChunk:
    """A hand-made dwell at X0 Y0 Z0 A90 B0 C180 (program frame), n samples at the IPO clock."""
    t = t0 + IPO * np.arange(n)
    R = abc_to_matrix(math.pi / 2, 0.0, math.pi)
    return SampleChunk(index0, t, np.zeros((n, 3)), np.repeat(R[None], n, 0), np.full(n, 7, np.int64),
                       np.zeros(n), np.zeros(n, bool), [])


@pytest.mark.parametrize("d", [1, 2])
def test_delayed_feedback_follows_the_scalar_recursion(machine: Machine, d: int) -> None:
    """A fault e_0 on a dwell decays as e_i = e_{i-1} - K t e_{i-1-d} per component (errors before the
    fault are 0), whether the samples come in one chunk or in pieces (the history crosses chunks).
    Tolerance as in test_clik's undelayed decay test: linearisation, 1e-3 of |e_0|."""
    K = np.array([10.0, 50.0, 80.0, 100.0, 120.0, 60.0])  # K t = 0.04 .. 0.48
    e0 = np.array([1.0, -2.0, 1.5, -1.0, 2.0, -1.5]) * 1e-5
    n = 40
    expected = np.zeros((n + d + 1, 6))  # rows: d zeros (before the fault), e_0, then the recursion
    expected[d] = e0
    for i in range(d + 1, n + d + 1):
        expected[i] = expected[i - 1] - K * IPO * expected[i - 1 - d]
    runs = []
    for pieces in ([n], [7, 1, 32]):
        solver = ClikSolver(machine, ClikSettings.from_machine(machine, gains=K, feedback_delay=d))
        solver.run(stationary(5))
        Jt, _ = solver._task(solver.q, solver.prev_row)
        solver.disturb(-np.linalg.pinv(Jt) @ e0)
        np.testing.assert_allclose(solver.st[:6], e0, atol=1e-9)
        whole, out, a = stationary(n, t0=5 * IPO, index0=5), [], 0
        for m in pieces:  # the same samples (same time stamps), cut into pieces
            piece = SampleChunk(5 + a, whole.t[a:a + m], whole.p[a:a + m], whole.R[a:a + m],
                                whole.line[a:a + m], whole.v[a:a + m], whole.block_end[a:a + m], [])
            out.append(solver.run(piece).e)
            a += m
        runs.append(np.concatenate(out))
    np.testing.assert_allclose(runs[0], expected[d + 1:], rtol=0, atol=1e-3 * np.abs(e0).max())
    np.testing.assert_array_equal(runs[0], runs[1])  # chunking changes nothing, to the bit


def test_delayed_feedback_through_joint_moves_is_chunk_independent(machine: Machine) -> None:
    """The KUKA.CNC sample mixes joint moves (#MCS, taken as they are) with CLIK runs: the delay's
    history runs on across both and across chunk cuts (one chunk or pieces of 97: the same bits)."""
    chunk = sample_file_all(ROOT / "samples" / "kukacnc-cell.nc", machine)
    assert chunk.q is not None and np.isfinite(chunk.q[:, 0]).any() and not np.isfinite(chunk.q[:, 0]).all()
    settings = ClikSettings.from_machine(machine, gains=np.full(6, 100.0), feedback_delay=1)
    whole = ClikSolver(machine, settings).run(chunk).e
    solver, parts = ClikSolver(machine, settings), []
    for a in range(0, len(chunk.t), 97):
        sl = slice(a, a + 97)
        piece = SampleChunk(chunk.index0 + a, chunk.t[sl], chunk.p[sl], chunk.R[sl], chunk.line[sl], chunk.v[sl],
                            chunk.block_end[sl], [], chunk.omega[sl], chunk.q[sl])
        parts.append(solver.run(piece).e)
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_feedback_delay_must_be_a_whole_number(machine: Machine) -> None:
    from redundpost.errors import UsageError

    for bad in (-1, 1.5, True):
        with pytest.raises(UsageError, match="feedback delay must be a whole number"):
            ClikSettings.from_machine(machine, feedback_delay=bad)


# --- the perturbed cases' building blocks -----------------------------------------------------------


def test_joint_offsets_shift_the_zero_of_each_axis(machine: Machine) -> None:
    """FK of the shifted model at q equals FK of the original at q + offsets (the definition)."""
    off = robustness.joint_offsets(machine, 0.03)
    assert off[0] == 0.0 and np.allclose(np.abs(off[1:]), math.radians(0.03))
    assert list(np.sign(off[1:])) == [1, -1, 1, -1, 1, -1]
    shifted = with_joint_offsets(machine, off)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = machine.q_home + rng.uniform(-0.5, 0.5, machine.model.nq)
        p1, R1 = shifted.fk(q)
        p2, R2 = machine.fk(q + off[np.argsort(machine.output_index)])
        np.testing.assert_allclose(p1, p2, atol=1e-12)
        np.testing.assert_allclose(R1, R2, atol=1e-12)
    assert np.linalg.norm(shifted.fk(machine.q_home)[0] - machine.fk(machine.q_home)[0]) > 1e-4  # it moved


def test_scale_feed_scales_feeds_and_inverse_times_only() -> None:
    items = list(read_program(LINE))
    scaled = list(scale_feed(items, 1.5))
    for a, b in zip(items, scaled):
        if getattr(a, "kind", None) in ("line", "arc") and a.feed is not None:
            assert b.feed == a.feed * 1.5
        else:
            assert a == b


# --- robust tuning: the injected one-cycle delay --------------------------------------------------


def run_with_delay(m: Machine, gains: np.ndarray, delay: int) -> float:
    """Largest position error (mm) of line.nc with this feedback delay; inf if the run diverges."""
    chunk = sample_file_all(LINE, m)
    try:
        e = ClikSolver(m, ClikSettings.from_machine(m, gains=gains, feedback_delay=delay)).run(chunk).e
    except SolverError as err:
        assert "divergence bound" in str(err)
        return math.inf
    return float(np.linalg.norm(e[:, :3], axis=1).max() * 1000.0)


@pytest.fixture(scope="module")
def plain_and_robust(machine: Machine):
    plain = tune(LINE, machine, budget=25, seed=0, robust=False, kt_max=1.9)
    robust = tune(LINE, machine, budget=25, seed=0, robust=True, kt_max=1.9)
    return plain, robust


def test_plain_gains_diverge_with_one_cycle_of_delay_robust_ones_stay_in_tolerance(machine, plain_and_robust):
    plain, robust = plain_and_robust
    y = 1  # line.nc excites y only: the tuned axis
    assert plain.active.tolist() == [False, True, False, False, False, False]
    # the plain optimum runs to the top of the stability region, past the one-cycle-delay bound 1
    assert plain.gains[y] * IPO > 1.0
    assert robust.gains[y] * IPO < stability.delay_bound(1)
    tol_mm = machine.defaults.verdict.path_tol_mm
    assert run_with_delay(machine, plain.gains, 0) < tol_mm  # fine on the exact loop ...
    assert run_with_delay(machine, plain.gains, 1) == math.inf  # ... diverges with one cycle of delay
    assert run_with_delay(machine, robust.gains, 1) < tol_mm
    # the robust tuner saw the divergence: the plain optimum scores the penalty in the delay case
    assert robust.criterion < 1.0 and plain.criterion < robust.references["paper"].criterion


def test_robust_criterion_recomputed_by_hand(machine, plain_and_robust):
    """J_robust of the result = the worst of the nominal J and the four cases' J, each case run here
    directly (delay + fault, clock x1.05, shifted joint zeros, feed x1.5) and normalised by the
    empiric gains' run of the same case."""
    _, r = plain_and_robust
    emp = np.array(PRESETS["empiric"])
    active = r.active

    def stats(m, chunk, gains, ipo=IPO, delay=0, fault=False):
        s = ClikSolver(m, ClikSettings.from_machine(m, gains=gains, ipo_s=ipo, feedback_delay=delay))
        if fault:
            s.start(chunk.p[0], chunk.R[0], int(chunk.line[0]))
            Jt, _ = s._task(s.q, s.prev_row)
            s.disturb(-np.linalg.pinv(Jt) @ np.array([1e-4] * 6))
        a = np.abs(s.run(chunk).e)
        return a.sum(0), a.max(0)

    nominal = sample_file_all(LINE, machine)
    shifted = with_joint_offsets(machine, robustness.joint_offsets(machine, 0.03))
    cases = [  # (machine, chunk, ipo, delay, fault, statistic index: 0 sum, 1 max)
        (machine, nominal, IPO, 0, False, 0),
        (machine, nominal, IPO, 1, True, 0),
        (machine, sample_file_all(LINE, machine, IPO * 1.05), IPO * 1.05, 0, False, 0),
        (shifted, nominal, IPO, 0, False, 0),
        (machine, sample_file_all(LINE, machine, feed_scale=1.5), IPO, 0, False, 0),
    ]
    values = []
    for m, chunk, ipo, delay, fault, k in cases:
        ref = stats(m, chunk, emp, ipo, delay, fault)[k]
        got = stats(m, chunk, r.gains, ipo, delay, fault)[k]
        values.append(float(np.mean(got[active] / ref[active])))
    assert max(values) == pytest.approx(r.criterion, rel=1e-12)


def test_robust_tune_is_reproducible(machine, plain_and_robust):
    _, r = plain_and_robust
    again = tune(LINE, machine, budget=25, seed=0, robust=True, kt_max=1.9, jobs=2)
    assert np.array_equal(again.gains, r.gains) and again.criterion == r.criterion
    assert [e.criterion for e in again.evaluations] == [e.criterion for e in r.evaluations]


def test_wing_with_the_defaults_writes_gains_within_the_default_bound(tmp_path):
    """`tune` on the wing with every default but a minimal budget (robust, K t_IPO <= KT_MAX): every
    evaluated and every written gain is inside the default bound, and the table prints the margins."""
    out = tmp_path / "wing.toml"
    res = CliRunner().invoke(main, ["tune", str(WING), "--budget", "10", "-j", "2", "--write", str(out)])
    assert res.exit_code == 0, res.output
    written = load_machine(out).defaults.solver.gain_array
    assert KT_MAX == 0.5 and np.all(written * IPO <= KT_MAX)
    assert "J_robust (sum) *" in res.output and "max stable delay [IPO]" in res.output
    for name in ("x", "y", "z", "phi", "theta", "psi"):
        assert re.search(rf"\|1 - K_{name} t_IPO\|", res.output)
    # the table's margin rows of the written gains, recomputed here from K t_IPO
    row = next(line for line in res.output.splitlines() if line.startswith("max stable delay"))
    assert int(row.split()[-1]) == min(stability.max_stable_delay(k) for k in written * IPO)


def test_search_vectors_never_round_above_the_box_top(machine):
    """DE proposes u = ln K up to ln(hi) exactly; exp(ln 125) is 125.00000000000004, so without the
    clip a corner vector would be written with K t_IPO a rounding step above --kt-max."""
    from redundpost.jobs import tune as tune_mod

    chunk = sample_file_all(LINE, machine)
    case = robustness.Case(robustness.NOMINAL, machine, chunk, ClikSettings.from_machine(machine))
    ev = tune_mod._Evaluator([case], 5, None)
    hi = KT_MAX / IPO
    ev.bounds, ev.kept, ev.active = (0.05, hi), np.full(6, 100.0), np.ones(6, bool)
    assert math.exp(math.log(hi)) > hi  # the rounding guarded against
    g = ev.gains_of(np.full(6, math.log(hi)))
    assert np.all(g == hi) and np.all(g * IPO <= KT_MAX)


@pytest.mark.parametrize("program", ["wing-edge.nc", "ring-chamfer.nc", "kukacnc-cell.nc"])
def test_cases_started_from_their_cached_posture_equal_fresh_runs(machine, program):
    """Case.run solves the start posture once and starts later runs from it (it does not depend on
    K): every case's statistics, for several gain vectors in a row, equal bit for bit those of a
    fresh solver that solves its own start (the delay case with its fault injected the same way);
    kukacnc-cell starts with a #MCS joint move, where the run itself starts and nothing is cached."""
    from dataclasses import replace

    from redundpost.inputs import tool_vector

    src = ROOT / "samples" / program
    free = tool_vector(src, "auto", False)
    base = ClikSettings.from_machine(machine, gains=np.array(PRESETS["empiric"]),
                                     orientation_error="axis" if free else None)
    nominal = sample_file_all(src, machine)
    cases = [robustness.Case(robustness.NOMINAL, machine, nominal, base)]
    cases += [robustness.prepare(sc, src, machine, base, None, nominal) for sc in robustness.PERTURBED]
    rng = np.random.default_rng(3)

    def fresh(case, gains):
        solver = ClikSolver(case.machine, replace(case.base, gains=gains), str(src))
        c = case.chunk
        if case.scenario.fault:
            solver.start(c.p[0], c.R[0], int(c.line[0]))
            Jt, _ = solver._task(solver.q, solver.prev_row)
            step = np.array([robustness.FAULT_M] * 3 + [robustness.FAULT_RAD] * 3)
            solver.disturb(-np.linalg.pinv(Jt) @ step)
        e = np.abs(solver.run(c).e)
        return e.sum(axis=0), e.max(axis=0)

    def outcome(run):
        try:
            return run()
        except SolverError as err:
            return str(err)

    for gains in (np.array(PRESETS["empiric"]), np.full(6, 100.0), rng.uniform(5.0, 120.0, 6)):
        for case in cases:
            got = outcome(lambda: case.run(gains, str(src)))
            want = outcome(lambda: fresh(case, gains))
            if isinstance(want, str):
                assert got == want, case.scenario.name
            else:
                assert np.array_equal(got.sum, want[0]) and np.array_equal(got.max, want[1]), case.scenario.name
    for k in cases:  # a joint-move start is the run's own: nothing solved, nothing cached
        joint_start = k.chunk.q is not None and np.isfinite(k.chunk.q[0, 0])
        assert (k.start_q is None) == (joint_start and not k.scenario.fault), k.scenario.name


def test_error_stats_are_numpys_sum_and_max(machine):
    """The compiled statistics (redundpost/native/errorstats.c) equal np.abs(e).sum(axis=0) and
    .max(axis=0) bit for bit: on a real run's errors (a strided view of the solver's output), on
    random arrays of many lengths and scales, and with a NaN (which wins the max and the sum)."""
    chunk = sample_file_all(WING, machine)
    e = ClikSolver(machine, ClikSettings.from_machine(machine)).run(chunk).e
    cases = [e]
    rng = np.random.default_rng(11)
    for n in (1, 2, 7, 8, 9, 129, 4097, 24584):
        cases.append(rng.standard_normal((n, 6)) * 10.0 ** rng.uniform(-12, 0))
    with_nan = rng.standard_normal((50, 6))
    with_nan[7, 3] = np.nan
    cases.append(with_nan)
    for x in cases:
        got = robustness.error_stats(x)
        a = np.abs(x)
        assert np.array_equal(got.sum, a.sum(axis=0), equal_nan=True)
        assert np.array_equal(got.max, a.max(axis=0), equal_nan=True)
