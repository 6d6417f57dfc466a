"""Gain tuning (issue 7): criterion, budget, stability box, reproducibility, --write, CLI errors."""

from __future__ import annotations

import hashlib
import re
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import redundpost.tune as tune_mod
from redundpost.cli import main
from redundpost.clik import ClikSettings, ClikSolver
from redundpost.machine import load_machine, resolve_machine_path
from redundpost.pipeline import sample_file_all
from redundpost.tune import _set_key, simulate, tune, write_toml

ROOT = Path(__file__).resolve().parents[1]
LINE = ROOT / "samples" / "line.nc"
EMPIRIC = np.array([1.0, 1.0, 1.0, 10.0, 2.0, 2.0])
BUDGET = 40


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
    return tune(LINE, machine_copy, budget=BUDGET, seed=3, jobs=1)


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
    assert np.array_equal(m2.gains, result.gains)
    assert criterion_from_scratch(m2, m2.gains) == result.criterion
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
    again = tune(LINE, machine_copy, budget=BUDGET, seed=3, jobs=2)
    assert np.array_equal(again.gains, result.gains)
    assert again.criterion == result.criterion
    assert [e.criterion for e in again.evaluations] == [e.criterion for e in result.evaluations]
    other = tune(LINE, machine_copy, budget=BUDGET, seed=4, jobs=1)
    assert not np.array_equal(other.gains, result.gains)  # the seed does drive the search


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
    for budget in (17, 23):
        calls.clear()
        r = tune(LINE, machine_copy, budget=budget, seed=0, jobs=1)
        assert len(calls) == r.runs == len(r.evaluations) <= budget
        assert r.runs == budget  # the search uses the whole budget, then stops cleanly


def test_max_criterion(machine_copy):
    r = tune(LINE, machine_copy, budget=30, seed=1, criterion="max")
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
                                    "--seed", "5", "--write", str(out)])
    assert res.exit_code == 0, res.output
    assert "evaluations/s" in res.output and "optimised" in res.output
    printed = float(re.search(r"J_sum = (\S+)", res.output).group(1))
    m2 = load_machine(out)
    assert criterion_from_scratch(m2, m2.gains) == printed < 0.5


@pytest.mark.parametrize("args, text", [
    (["--budget", "0"], "Invalid value for '--budget'"),
    (["--budget", "5"], "--budget 5 is too small"),
    (["-j", "0"], "Invalid value for '-j'"),
    (["--criterion", "mean"], "Invalid value for '--criterion'"),
    (["--ipo", "-1"], "--ipo must be a positive"),
    (["--ipo", "1.0"], "outside the search box"),
])
def test_cli_bad_option_values_exit_2_with_a_message(args, text):
    res = CliRunner().invoke(main, ["tune", str(LINE), *args])
    assert res.exit_code == 2
    assert text in res.output
    assert "Traceback" not in res.output
