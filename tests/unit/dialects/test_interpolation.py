"""Interpolation models: the KRC4 spline checked by an independent method, verify measuring the model."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import redundpost.dialects.density as density
from redundpost.dialects.interpolation import Chord, ParabolicBlend, TimeSpline
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine
from redundpost.quality.verify import verify
from oracles.fk import tip_mm

SAMPLES = Path(__file__).resolve().parents[3] / "samples"


def test_the_spline_is_scipys_cubic_spline():
    """Clamped at rest and natural ends against scipy's CubicSpline on uneven knots (12 ms to 14 s)."""
    rng = np.random.default_rng(3)
    h = np.array([0.004, 14.0, 0.012, 0.3, 0.05, 2.0])
    t = np.concatenate([[0.0], np.cumsum(h)])
    y = rng.normal(size=(len(t), 3)) * 100.0
    u = np.linspace(0.05, 1.0, 9)
    for ends, bc in (("clamped", ((1, np.zeros(3)), (1, np.zeros(3)))), ("natural", "natural")):
        ours = TimeSpline(ends).evaluate(y, h, TimeSpline(ends).moments(y, h), u)
        ref = CubicSpline(t, y, bc_type=bc)(t[:-1, None] + u[None, :] * h[:, None])
        np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9)


def test_the_blend_stays_within_p_of_the_corner_and_is_the_chord_at_rest():
    y = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    h = np.array([1.0, 1.0])
    blend = ParabolicBlend(0.05).piece(y, h)
    corner = blend[0, -1]  # u = 1: at the corner
    assert np.max(np.abs(corner - y[1])) == pytest.approx(0.05)
    np.testing.assert_allclose(ParabolicBlend(0.0).piece(y, h)[:, 1], Chord().piece(y, h)[:, 0])


def test_the_blend_without_p_takes_half_of_the_shorter_block():
    """G64 without P: tau = half the shorter of the two moves (1 s and 2 s: 0.5 s), so the corner
    is left by (w2 - w1) tau / 4: w1 = (10, 0) / 1 s, w2 = (0, 10) / 2 s, (-10, 5) * 0.5 / 4."""
    y = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    h = np.array([1.0, 2.0])
    blend = ParabolicBlend(math.inf).piece(y, h)
    np.testing.assert_allclose(blend[0, -1], [10.0 - 1.25, 0.625], atol=1e-12)
    # half-way into the blend (u = 3/4 of the first move, s = -tau / 2): (s + tau)^2 / (4 tau) = tau / 16
    np.testing.assert_allclose(blend[0, 2], [7.5 - 10.0 * 0.5 / 16, 5.0 * 0.5 / 16], atol=1e-12)


def _read_krl(main: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The spline blocks of a krl program read from its files with plain regexes: per block the
    targets (k + 1, axes) in the file's component order (the block's start first) and the
    segment times (k,) s (PART / 100 * END)."""
    blocks = []
    for module in sorted(main.parent.glob(main.stem + "_[0-9][0-9][0-9].src")):
        text = module.read_text()
        for body in re.findall(r"PTP_SPLINE\r\n(.*?)ENDSPLINE", text, re.S):
            targets = [[float(v) for v in re.findall(r"[AE]\d ([-0-9.]+)", t)] for t in re.findall(r"SPTP \{(.*?)\}", body)]
            parts = [float(p) for p in re.findall(r"TIME_BLOCK PART = ([0-9.]+)", body)]
            end = float(re.search(r"TIME_BLOCK END = ([0-9.]+)", body).group(1))
            blocks.append((np.array(targets), np.array(parts) / 100.0 * end))
    return blocks


CORNERS = {"line.nc": [(0, 0, 50), (1500, 0, 50)],
           "g91.nc": [(0, 0, 50), (300, 0, 50), (300, 40, 30), (600, 40, 30)]}
"""The programmed paths (mm, program frame): polylines through the samples' programmed points."""


def _to_polyline(p: np.ndarray, corners) -> np.ndarray:
    """Distance (k,) mm of points p (k, 3) to the polyline through ``corners``."""
    c = np.array(corners, dtype=float)
    best = np.full(len(p), np.inf)
    for a, b in zip(c[:-1], c[1:]):
        d = b - a
        u = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(p - (a + u[:, None] * d), axis=1))
    return best


@pytest.mark.parametrize("sample,s_curve", [("line.nc", False), ("g91.nc", True)])
def test_the_krc4_spline_through_the_written_targets_stays_on_the_path(sample, s_curve, tmp_path):
    """scipy's CubicSpline in time, clamped at rest, through each spline block's targets read back
    from the files, 20 points per segment, Pinocchio's FK: within the 0.01 mm path tolerance of
    the programmed polyline."""
    m = load_machine("kr500-rail")
    out = tmp_path / "P.src"
    res = convert(SAMPLES / sample, out, ConvertSettings.build(m, dialect="krl", s_curve=s_curve))
    assert res.report["emitted"]["position_dev_mm_max"] <= 0.01
    worst = 0.0
    for targets, times in _read_krl(out):
        t = np.concatenate([[0.0], np.cumsum(times)])
        spline = CubicSpline(t, targets, bc_type=((1, np.zeros(targets.shape[1])), (1, np.zeros(targets.shape[1]))))
        s = np.concatenate([np.linspace(t[i], t[i + 1], 20, endpoint=False) for i in range(len(times))] + [t[-1:]])
        p = tip_mm(m, spline(s), ["A1", "A2", "A3", "A4", "A5", "A6", "E1"])
        worst = max(worst, float(np.max(_to_polyline(p, CORNERS[sample]))))
    assert worst <= 0.01, worst


def test_verify_measures_the_spline_not_the_chord(tmp_path, monkeypatch):
    """Blocks chosen for the chord only (the density without its spline stage): every chord is
    within tolerance, the KRC4's spline through the same targets is not (the 12 ms ramp steps
    beside the line's long segment, with the rail following the tool under --rail auto; the planned
    rail stands still on this line): verify fails it by default, passes it with the chord model."""
    m = load_machine("kr500-rail")
    monkeypatch.setattr(density, "_refined", lambda model: None)
    out = tmp_path / "LINE.src"
    convert(SAMPLES / "line.nc", out, ConvertSettings.build(m, dialect="krl", rail="auto"))
    # the path alone: under --rail auto the rail is still moving at the last block, which the
    # accelerations' rest-at-the-end check would fail whatever the model
    model = verify(out, SAMPLES / "line.nc", m, accelerations=False)
    chord = verify(out, SAMPLES / "line.nc", m, interpolation="chord", accelerations=False)
    assert chord.passed and chord.position_max_mm <= 0.01
    assert not model.passed and model.position_max_mm > 0.05, model.line()
    assert "cubic spline" in model.line()


@pytest.mark.parametrize("model", [TimeSpline(), ParabolicBlend(0.05), Chord()], ids=lambda m: m.name)
def test_the_stream_gives_the_same_moves_however_the_runs_are_cut(model):
    """ModelStream over one run and over the same blocks in runs of 1..7 (and a small hold): the
    same modelled values, each piece ending at the stops."""
    from redundpost.dialects.base import JointRun
    from redundpost.dialects.interpolation import ModelStream

    rng = np.random.default_rng(5)
    k = 60
    values = np.cumsum(rng.normal(size=(k, 3)), axis=0)
    dt = rng.uniform(0.012, 0.5, k)
    dt[0] = np.nan
    stop = np.zeros(k, bool)
    stop[[0, 20, 41, k - 1]] = True
    rapid = np.zeros(k, bool)
    rapid[0] = True
    whole = JointRun(np.arange(k), np.arange(k), rapid, values, dt, stop)

    def run_all(cuts, hold):
        stream = ModelStream(model, hold)
        out = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            out += stream.feed(whole[a:b])
        out += stream.finish()
        return JointRun.join(out)

    one = run_all([0, k], 4096)
    rng2 = np.random.default_rng(6)
    cuts = np.unique(np.concatenate([[0, k], np.cumsum(rng2.integers(1, 8, k))]))
    cuts = cuts[cuts <= k]
    many = run_all(list(cuts), 5)
    assert len(one) == len(many) == k
    np.testing.assert_allclose(many.between, one.between, rtol=0, atol=1e-9)
    # at a stop the move after it starts from rest: a spline piece is the piece alone
    if isinstance(model, TimeSpline):
        t = np.concatenate([[0.0], np.cumsum(dt[21:42])])
        ref = CubicSpline(t, values[20:42], bc_type=((1, np.zeros(3)), (1, np.zeros(3))))
        u = model.fractions
        expect = ref(t[:-1, None] + u[None, :] * dt[21:42, None])
        np.testing.assert_allclose(one.between[21:42], expect, atol=1e-9)


def test_verify_measures_linuxcncs_blend_by_default(tmp_path):
    """A linuxcnc program: verify names the blend of its mode line's G64, and the blend's poses are
    measured (four per block, not one midpoint)."""
    m = load_machine("kr500-rail")
    out = tmp_path / "g91.ngc"
    convert(SAMPLES / "g91.nc", out, ConvertSettings.build(m, dialect="linuxcnc"))
    model = verify(out, SAMPLES / "g91.nc", m)
    chord = verify(out, SAMPLES / "g91.nc", m, interpolation="chord")
    assert model.passed and chord.passed
    assert "G64 P" not in out.read_text() and "blended by G64" in model.line()
    assert model.midpoints == 4 * chord.midpoints


@pytest.mark.parametrize("sample", sorted(p.name for p in SAMPLES.iterdir() if p.suffix in (".nc", ".apt", ".cls")))
def test_every_sample_in_krl_stays_within_the_tolerance_under_the_spline(sample, tmp_path):
    """Each sample converted to krl: verify's path check under the KRC4 spline model finds no pose
    over the tolerance (the verdict may fail elsewhere: ring-chamfer's rail accelerations)."""
    m = load_machine("kr500-rail")
    out = tmp_path / "P.src"
    convert(SAMPLES / sample, out, ConvertSettings.build(m, dialect="krl"))
    r = verify(out, SAMPLES / sample, m)
    assert r.path_ok and r.coverage_ok and r.timing_ok, r.line()
    assert "cubic spline" in r.interpolation
