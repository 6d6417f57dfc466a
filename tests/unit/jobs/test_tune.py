"""Gain tuning: criterion, budget, stability box, reproducibility, --write, CLI errors.

Most tests here check the machinery with the paper's plain criterion (``robust=False``) and the old
box top K t_IPO = 1.9 (``PLAIN``); the robustness term and the default box are tested in
tests/unit/solver/test_robust.py."""

from __future__ import annotations

import hashlib
import math
import re
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import redundpost.jobs.robustness as robustness
import redundpost.jobs.tune as tune_mod
from redundpost.cli import main
from redundpost.solver.clik import ClikSolver
from redundpost.solver.settings import ClikSettings
from redundpost.machine.model import load_machine, resolve_machine_path
from redundpost.pipeline import sample_file_all
from redundpost.jobs.tune import _set_key, simulate, tune, write_toml

ROOT = Path(__file__).resolve().parents[3]
LINE = ROOT / "samples" / "line.nc"
EMPIRIC = np.array([1.0, 1.0, 1.0, 10.0, 2.0, 2.0])
BUDGET = 40
PLAIN = dict(robust=False, kt_max=1.9)  # the paper's criterion in the widest box tested


@pytest.fixture(scope="module")
def machine_copy(tmp_path_factory) -> Path:
    """The built-in machine copied to its own folder: its urdf path is relative to that folder."""
    folder = tmp_path_factory.mktemp("machine")
    src = resolve_machine_path("kr500-rail")
    shutil.copy(src, folder / "cell.toml")
    shutil.copy(src.parent / "kr500-rail.urdf", folder / "kr500-rail.urdf")
    return folder / "cell.toml"


@pytest.fixture(scope="module")
def result(machine_copy):
    return tune(LINE, machine_copy, budget=BUDGET, seed=3, jobs=1, **PLAIN)


def criterion_from_scratch(machine, gains, kind="sum") -> float:
    """J derived directly from two ClikSolver runs: mean over axes with empiric max error > 1 nm/nrad
    of (sum or max of |e_j| under ``gains``) / (the same under the empiric gains)."""
    chunk = sample_file_all(LINE, machine)
    e0 = ClikSolver(machine, ClikSettings.from_machine(machine, gains=EMPIRIC)).run(chunk).e
    e = ClikSolver(machine, ClikSettings.from_machine(machine, gains=np.asarray(gains))).run(chunk).e
    active = np.abs(e0).max(axis=0) > 1e-9
    stat = (lambda a: np.abs(a).sum(axis=0)) if kind == "sum" else (lambda a: np.abs(a).max(axis=0))
    return float(np.mean(stat(e)[active] / stat(e0)[active]))


def test_optimised_criterion_beats_empiric_and_paper(result):
    assert result.references["empiric"].criterion == 1.0  # normalised by itself
    assert result.criterion < 0.5  # far below the empiric setting, not a rounding-level gain
    assert result.criterion < result.references["paper"].criterion
    # the axes the tuner counts are those whose empiric max error is above 1 nm / 1 nrad, derived
    # here from a separate empiric run; on a line along the rail the orientation is rounding noise
    chunk = sample_file_all(LINE, result.machine)
    e0 = ClikSolver(result.machine, ClikSettings.from_machine(result.machine,
                                                                    gains=EMPIRIC)).run(chunk).e
    assert result.active.tolist() == (np.abs(e0).max(axis=0) > 1e-9).tolist()
    assert result.active.any() and not result.active[3:].any()


def test_written_toml_reproduces_the_criterion_bit_for_bit(result, machine_copy, tmp_path, monkeypatch):
    before = hashlib.sha256(machine_copy.read_bytes()).hexdigest()
    out = tmp_path / "out" / "sub" / "tuned.toml"
    out.parent.mkdir(parents=True)
    write_toml(result.machine, result.gains, out)
    assert hashlib.sha256(machine_copy.read_bytes()).hexdigest() == before  # input untouched
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the urdf path must not depend on the working directory
    m2 = load_machine(out)
    assert np.array_equal(m2.defaults.solver.gain_array, result.gains)
    assert criterion_from_scratch(m2, m2.defaults.solver.gain_array) == result.criterion
    assert not list(out.parent.glob("*.tmp"))  # the temp file was renamed, not left behind
    # everything but the gains, the urdf line and their comments is kept verbatim
    old = machine_copy.read_text().splitlines()
    new = out.read_text().splitlines()
    changed = [(a, b) for a, b in zip(old, new) if a != b]
    assert len(old) == len(new) and len(changed) == 2
    assert changed[0][1].startswith("urdf = ") and changed[1][1].startswith("gains = [")


def test_refuses_to_overwrite_the_input(result, machine_copy):
    with pytest.raises(tune_mod.UsageError):
        write_toml(result.machine, result.gains, machine_copy)


def test_same_seed_same_gains_also_across_worker_counts(result, machine_copy):
    again = tune(LINE, machine_copy, budget=BUDGET, seed=3, jobs=2, **PLAIN)
    assert np.array_equal(again.gains, result.gains)
    assert again.criterion == result.criterion
    assert [e.criterion for e in again.evaluations] == [e.criterion for e in result.evaluations]
    other = tune(LINE, machine_copy, budget=BUDGET, seed=4, jobs=1, **PLAIN)
    searched = [[tuple(e.gains) for e in r.evaluations] for r in (result, other)]
    assert searched[0] != searched[1]  # the seed does drive the search


def test_search_starts_from_the_box_corner(result):
    """The corner K_j = kt_max / t_IPO on every active axis (inactive axes kept) is evaluated in
    the first generation; on the line, with its error falling like 1 / K (the test below), it is
    also the best vector of the box: the tuner returns exactly it."""
    corner = np.where(result.active, 1.9 / result.ipo_s, result.kept)
    assert any(np.array_equal(e.gains, corner) for e in result.evaluations[:len(result.references) + result.population])
    assert np.array_equal(result.gains, corner)


def test_every_evaluated_vector_is_stable_and_in_the_box(result):
    t = result.ipo_s
    lo, hi = result.bounds
    assert (lo, hi) == (0.05, 1.9 / 0.004)
    G = np.array([e.gains for e in result.evaluations])
    assert G.shape == (result.runs, 6)
    assert np.all(G * t > 0) and np.all(G * t < 2)
    assert np.all(G >= lo * (1 - 1e-12)) and np.all(G <= hi * (1 + 1e-12))
    # the search explored beyond the paper's range (the box reaches 475 1/s)
    assert G.max() > 100


def test_budget_counts_every_simulator_run(machine_copy, monkeypatch):
    calls = []

    class Counting(ClikSolver):
        def run(self, chunk):
            calls.append(1)
            return super().run(chunk)

    monkeypatch.setattr(tune_mod, "ClikSolver", Counting)
    monkeypatch.setattr(robustness, "ClikSolver", Counting)
    for budget, robust, per in ((17, False, 1), (23, False, 1), (17, True, 5)):
        calls.clear()
        r = tune(LINE, machine_copy, budget=budget, seed=0, jobs=1, robust=robust)
        # an evaluation is one CLIK run, or five with the robustness term (nominal + 4 cases); a
        # candidate refused in a case skips the cases after it, so count those as well
        skipped = sum(f == "not run" for e in r.evaluations for f in e.case_failures)
        assert len(calls) + skipped == per * r.runs and r.runs == len(r.evaluations) <= budget
        assert r.runs == budget  # the search uses the whole budget, then stops cleanly


def test_max_criterion(machine_copy):
    r = tune(LINE, machine_copy, budget=30, seed=1, criterion="max", **PLAIN)
    assert r.references["empiric"].criterion == 1.0
    assert r.criterion < 0.5
    assert criterion_from_scratch(r.machine, r.gains, "max") == r.criterion


def test_error_scales_like_one_over_gain(machine_copy):
    """Discrete view: e_ss = d / (t_IPO K) for a slowly varying d, so doubling every gain well inside
    the box (K t_IPO = 0.2 -> 0.4) halves the error sum of the excited axes."""
    m = load_machine(machine_copy)
    chunk = sample_file_all(LINE, m)
    base = ClikSettings.from_machine(m)
    s50 = simulate(m, chunk, base, np.full(6, 50.0)).sum
    s100 = simulate(m, chunk, base, np.full(6, 100.0)).sum
    ratio = s100[:2] / s50[:2]
    assert np.all(np.abs(ratio - 0.5) < 0.05), ratio


def test_set_key_adds_missing_gains_and_tables_and_replaces_multiline_arrays():
    text = ["[machine]", 'urdf = "a.urdf"', "", "[clik]", "gains = [", "  1, 2,", "  3, 4, 5, 6]  # old",
            "nullspace_gain = 1.0  # keep me"]
    out = _set_key(text, "clik", "gains", "[7.0, 8.0, 9.0, 10.0, 11.0, 12.0]", "new")
    data = tomllib.loads("\n".join(out))
    assert data["clik"]["gains"] == [7.0, 8.0, 9.0, 10.0, 11.0, 12.0]
    assert "nullspace_gain = 1.0  # keep me" in out
    no_gains = _set_key(["[clik]", "nullspace_gain = 1.0"], "clik", "gains", "[1.5, 1, 1, 1, 1, 1]", None)
    assert tomllib.loads("\n".join(no_gains))["clik"] == {"gains": [1.5, 1, 1, 1, 1, 1], "nullspace_gain": 1.0}
    no_table = _set_key(["[machine]", 'name = "x"', "[[axes]]", 'name = "E1"'], "clik", "gains",
                        "[2.0, 1, 1, 1, 1, 1]", None)
    data = tomllib.loads("\n".join(no_table))
    assert data["clik"]["gains"][0] == 2.0 and data["axes"] == [{"name": "E1"}]


def test_cli_prints_the_criterion_the_written_toml_reproduces(machine_copy, tmp_path):
    out = tmp_path / "cli.toml"
    res = CliRunner().invoke(main, ["tune", str(LINE), "--machine", str(machine_copy), "--budget", "30",
                                    "--seed", "5", "--no-robust", "--write", str(out)])
    assert res.exit_code == 0, res.output
    assert "evaluations/s" in res.output and "optimised" in res.output
    printed = float(re.search(r"J_sum = (\S+)", res.output).group(1))
    m2 = load_machine(out)
    assert criterion_from_scratch(m2, m2.defaults.solver.gain_array) == printed < 0.5


@pytest.mark.parametrize("args, text", [
    (["--budget", "0"], "Invalid value for '--budget'"),
    (["--budget", "5"], "--budget 5 is too small"),
    (["-j", "0"], "Invalid value for '-j'"),
    (["--criterion", "mean"], "Invalid value for '--criterion'"),
    (["--ipo", "-1"], "--ipo must be a positive"),
    (["--ipo", "1.0"], "outside the search box"),
    (["--kt-max", "2"], "--kt-max must lie in the discrete stability region 0 < K*t_IPO < 2, got 2"),
    (["--kt-max", "0"], "--kt-max must lie in the discrete stability region"),
    (["--kt-max", "nan"], "--kt-max must lie in the discrete stability region"),
    (["--kt-max", "fast"], "Invalid value for '--kt-max'"),
])
def test_cli_bad_option_values_exit_2_with_a_message(args, text):
    res = CliRunner().invoke(main, ["tune", str(LINE), *args])
    assert res.exit_code == 2
    assert text in res.output
    assert "Traceback" not in res.output


# --- QA fixes: --write targets, the sample bound, inactive axes, located solver errors ----------


def _program_copy(tmp_path: Path, name: str = "prog.nc", text: str | None = None) -> Path:
    p = tmp_path / name
    p.write_text(LINE.read_text() if text is None else text)
    return p


@pytest.mark.parametrize("target, what", [
    ("program", "refusing to overwrite the program"),
    ("program-symlink.toml", "refusing to overwrite the program"),
    ("machine", "refusing to overwrite the machine TOML"),
    ("urdf", "refusing to overwrite the machine URDF"),
    ("out.nc", "ending in .toml"),
    ("out", "ending in .toml"),
])
def test_cli_write_refuses_inputs_and_non_toml_targets_before_tuning(target, what, machine_copy, tmp_path,
                                                                    monkeypatch):
    prog = _program_copy(tmp_path)
    paths = {"program": prog, "machine": machine_copy, "urdf": machine_copy.parent / "kr500-rail.urdf"}
    if target == "program-symlink.toml":  # a .toml name that resolves to the program
        (tmp_path / target).symlink_to(prog)
    out = paths.get(target, tmp_path / target)
    hashes = {k: hashlib.sha256(p.read_bytes()).hexdigest() for k, p in paths.items()}

    def no_tune(*a, **k):  # the refusal must come before any simulator run
        raise AssertionError("tune ran although --write was refused")

    monkeypatch.setattr(tune_mod, "tune", no_tune)
    res = CliRunner().invoke(main, ["tune", str(prog), "--machine", str(machine_copy), "--budget", "30",
                                    "--write", str(out)])
    assert res.exit_code == 2, res.output
    assert what in res.output and "Traceback" not in res.output
    assert {k: hashlib.sha256(p.read_bytes()).hexdigest() for k, p in paths.items()} == hashes
    assert not (tmp_path / "out.nc").exists() and not (tmp_path / "out").exists()


def test_write_toml_refuses_the_program_and_non_toml_names(result, tmp_path):
    prog = _program_copy(tmp_path)
    before = prog.read_bytes()
    with pytest.raises(tune_mod.UsageError, match="the program"):
        write_toml(result.machine, result.gains, prog, program=prog)
    with pytest.raises(tune_mod.UsageError, match=r"\.toml"):
        write_toml(result.machine, result.gains, tmp_path / "gains.txt")
    assert prog.read_bytes() == before and not (tmp_path / "gains.txt").exists()
    assert write_toml(result.machine, result.gains, tmp_path / "OK.TOML", program=prog).exists()


def test_sample_bound_is_exact(machine_copy):
    """The bound compares the running sample count: n samples pass with max_samples = n, fail at n - 1
    (n from an unbounded sampling; chunk_size 7 makes the count cross the bound mid-stream)."""
    m = load_machine(machine_copy)
    full = sample_file_all(LINE, m)
    n = len(full)
    streamed = sample_file_all(LINE, m, max_samples=n, chunk_size=7)
    for k in ("t", "p", "R", "line", "v", "block_end", "omega"):
        assert np.array_equal(getattr(streamed, k), getattr(full, k)), k
    assert streamed.events == full.events
    with pytest.raises(tune_mod.UsageError, match=f"more than {n - 1:,} IPO samples"):
        sample_file_all(LINE, m, max_samples=n - 1, chunk_size=7)


def test_enormous_move_is_refused_within_seconds(machine_copy, tmp_path):
    """100 km at 3 m/min lasts 2e6 s, i.e. 5e8 IPO samples at 4 ms, about a hundred times the bound: the
    refusal must come while sampling, not after materialising the path."""
    prog = _program_copy(tmp_path, "huge.nc", "N10 G90 G21 G94\nN20 G0 X0 Y0 Z50 A90 B0 C180\n"
                                              "N30 G1 X99999999 F3000\nN40 M30\n")
    assert 99999.999 / (3.0 / 60.0) / 0.004 > 99 * tune_mod.MAX_SAMPLES
    t0 = time.perf_counter()
    res = CliRunner().invoke(main, ["tune", str(prog), "--machine", str(machine_copy), "--budget", "30"])
    assert time.perf_counter() - t0 < 20.0
    assert res.exit_code == 2, res.output
    assert f"program too long for tune: more than {tune_mod.MAX_SAMPLES:,} IPO samples" in res.output
    # a small bound through the API: refused at once
    t0 = time.perf_counter()
    with pytest.raises(tune_mod.UsageError, match="more than 1,000 IPO samples"):
        tune(prog, machine_copy, budget=30, max_samples=1000)
    assert time.perf_counter() - t0 < 5.0


def test_inactive_axes_keep_the_machine_gains(result, machine_copy, tmp_path):
    m = load_machine(machine_copy)
    off = ~result.active
    assert off.any()  # line.nc leaves at least the orientation axes at rounding noise
    # inside the box at 4 ms (100 1/s < 475 1/s), so kept as they are
    assert np.array_equal(result.gains[off], m.defaults.solver.gain_array[off])
    # every search vector and the final run carry them; the references come first
    n_ref = result.runs - result.search_runs - 1
    for e in result.evaluations[n_ref:]:
        assert np.array_equal(e.gains[off], m.defaults.solver.gain_array[off])
    out = write_toml(result.machine, result.gains, tmp_path / "kept.toml")
    back = load_machine(out)
    assert np.array_equal(back.defaults.solver.gain_array[off], m.defaults.solver.gain_array[off])
    text = tune_mod.table(result)
    assert "keeps the machine's gain" in text
    for j in np.flatnonzero(off):
        assert tune_mod.GAIN_NAMES[j] in text.splitlines()[-1]


def test_final_run_re_evaluates_a_reference_winner_with_the_kept_gains(machine_copy, tmp_path, monkeypatch):
    """A machine whose inactive gains are 10 1/s and the paper row set to the top of the box on the
    line's one active axis (K t_IPO = 1.9; the error falls like 1/K) and 300 1/s on the inactive
    ones; the search replaced by one that proposes only active gains at most half the box top (each
    a real CLIK run, and each, by the 1/K law, measurably worse than the top): a reference, the
    paper row, leads when the search ends. The counted final run measures that winner's active gain
    with the machine's inactive gains, and of the runs that carry the machine's inactive gains that
    measured run is the best, so it is the result."""
    hi = 1.9 / 0.004
    text = machine_copy.read_text()
    assert "gains = [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]" in text
    cell = tmp_path / "cell.toml"
    cell.write_text(text.replace("gains = [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]",
                                 "gains = [10.0, 100.0, 10.0, 10.0, 10.0, 10.0]"))
    shutil.copy(machine_copy.parent / "kr500-rail.urdf", tmp_path / "kr500-rail.urdf")
    monkeypatch.setitem(tune_mod.PRESETS, "paper", (300.0, hi, 300.0, 300.0, 300.0, 300.0))

    def low_search(func, bounds, *, workers, x0, **_):
        """Rows of ln K_active stepping down from half the box top until the budget ends."""
        lo_u, top = bounds[0][0], float(x0[0])
        for k in range(1, 1000):
            workers(func, [np.full(len(bounds), max(lo_u, top - math.log(2.0) - 0.01 * k))])

    monkeypatch.setattr(tune_mod, "differential_evolution", low_search)
    r = tune(LINE, cell, budget=30, seed=2, **PLAIN)
    m = load_machine(cell)
    assert list(np.flatnonzero(r.active)) == [1]
    off = ~r.active
    searched = [e for e in r.evaluations[:-1] if all(e is not ref for ref in r.references.values())]
    assert searched and all(e.gains[1] <= hi / 2 for e in searched)
    lead = min(r.evaluations[:-1], key=lambda e: e.criterion)
    assert lead is r.references["paper"]
    assert lead.criterion < min(e.criterion for e in searched) * 0.9  # ahead by the 1/K law, not by rounding
    final = r.evaluations[-1]
    assert np.array_equal(final.gains, np.where(r.active, hi, m.defaults.solver.gain_array))
    assert r.runs == 30 == len(r.evaluations)
    assert np.array_equal(r.gains[off], m.defaults.solver.gain_array[off])
    assert r.best is final and r.criterion == final.criterion
    assert r.criterion == min(e.criterion for e in r.evaluations if np.array_equal(e.gains[off], m.defaults.solver.gain_array[off]))
    assert criterion_from_scratch(m, r.gains) == r.criterion


def test_inactive_gain_outside_the_box_is_clipped(machine_copy):
    """At t_IPO = 20 ms the default box top is 0.5 / 0.02 = 25 1/s, below the machine's 100 1/s: the
    machine row is left out and the inactive axes keep 25 1/s, the nearest gain inside the box."""
    r = tune(LINE, machine_copy, budget=30, seed=0, ipo_s=0.02)
    off = ~r.active
    assert "machine" in r.skipped
    assert np.all(r.gains[off] == 0.5 / 0.02)
    assert "clipped into the search box" in tune_mod.table(r)


def test_solver_errors_name_the_program(machine_copy, tmp_path):
    """6 m straight up from Z50 leaves the reach of the arm: the empiric run diverges, and the message
    is located in the program (its path and the line of the G1), not at <input>:0."""
    prog = _program_copy(tmp_path, "far.nc", "N10 G90 G21 G94\nN20 G0 X0 Y0 Z50 A90 B0 C180\n"
                                             "N30 G1 Z6000 F30000\nN40 M30\n")
    res = CliRunner().invoke(main, ["tune", str(prog), "--machine", str(machine_copy), "--budget", "30"])
    assert res.exit_code == 1, res.output
    assert f"error: {prog}:3: t=" in res.output
    assert "<input>" not in res.output
    m = load_machine(machine_copy)
    chunk = sample_file_all(prog, m)
    with pytest.raises(tune_mod.SolverError) as info:
        simulate(m, chunk, ClikSettings.from_machine(m, gains=EMPIRIC), EMPIRIC, str(prog))
    assert info.value.file == str(prog)


def test_free_spin_tunes_the_5d_task_convert_runs(machine_copy):
    """``tune --free-spin`` scores the gains on the run ``convert --free-spin`` makes (orientation
    error form axis): its criterion of the best gains equals J derived from scratch from two
    ClikSolver runs in the axis form (the orient sample turns the tool, so the orientation axes
    count), and differs from the 6-D form's J of the same gains (the option is not ignored)."""
    prog = ROOT / "samples" / "orient.nc"
    res = tune(prog, machine_copy, budget=BUDGET, seed=1, jobs=1, free_spin=True, **PLAIN)
    m = res.machine
    chunk = sample_file_all(prog, m)

    def from_scratch(form):
        runs = [ClikSolver(m, ClikSettings.from_machine(m, gains=np.asarray(g), orientation_error=form)).run(chunk).e
                for g in (EMPIRIC, res.gains)]
        active = np.abs(runs[0]).max(axis=0) > 1e-9
        return float(np.mean(np.abs(runs[1]).sum(axis=0)[active] / np.abs(runs[0]).sum(axis=0)[active]))

    assert res.criterion == pytest.approx(from_scratch("axis"), rel=1e-12)
    assert abs(res.criterion - from_scratch(None)) > 1e-6


def test_cli_free_spin_option_reaches_tune(machine_copy):
    res = CliRunner().invoke(main, ["tune", str(ROOT / "samples" / "orient.nc"), "--machine", str(machine_copy),
                                    "--budget", "20", "--no-robust", "--free-spin", "-q"])
    assert res.exit_code == 0, res.output
    plain = CliRunner().invoke(main, ["tune", str(ROOT / "samples" / "orient.nc"), "--machine", str(machine_copy),
                                      "--budget", "20", "--no-robust", "-q"])
    assert plain.exit_code == 0, plain.output
    assert res.output != plain.output  # the 5-D task gives other errors in the table
