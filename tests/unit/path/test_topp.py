"""TOPP-RA on a fixed joint path (redundpost/path/topp.py), against closed forms and finite
differences of the timed path, not its own numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from redundpost.path import topp
from oracles import topp as topp_oracle


def _rail_problem(D: float, n: int, F: float, v_rail: float, a_rail: float):
    """The tool along the rail's direction by D with only the rail moving: q(s) = (s, 0, ...)."""
    s = np.linspace(0.0, D, n + 1)
    qs, qss = np.zeros((n + 1, 7)), np.zeros((n + 1, 7))
    qs[:, 0] = 1.0
    amax = np.array([a_rail] + [1.0] * 6)
    x_max = np.minimum((v_rail / 1.0) ** 2, F * F) * np.ones(n + 1)
    return s, x_max, qs, qss, np.broadcast_to(amax, qs.shape)


@pytest.mark.parametrize("D, F, v, a, expected", [
    (1.0, 0.3, 0.25, 0.5, 1.0 / 0.25 + 0.25 / 0.5),  # trapezoid: D / v + v / a, v the rail's (below F)
    (1.0, 0.2, 0.25, 0.5, 1.0 / 0.2 + 0.2 / 0.5),  # the feed below the rail's speed: F sets v
    (0.1, 0.3, 0.25, 0.5, 2.0 * math.sqrt(0.1 / 0.5)),  # too short to reach v: triangle 2 sqrt(D / a)
])
def test_a_straight_rail_move_takes_the_closed_form_trapezoid(D, F, v, a, expected) -> None:
    s, x_max, qs, qss, amax = _rail_problem(D, 2000, F, v, a)
    x, dt = topp.parameterize(s, x_max, qs, qss, amax)
    assert dt.sum() == pytest.approx(expected, rel=2e-5)
    assert x[0] == 0.0 and x[-1] == 0.0
    assert math.sqrt(x.max()) <= min(F, v) * (1 + 1e-12)


def test_a_curvature_bound_caps_the_speed() -> None:
    """A second axis that does not move with s (dq/ds = 0) but is curved, d2q/ds2 = k: its
    acceleration k s'^2 caps the speed at sqrt(a_2 / k) (the maximum velocity curve), so the
    rest-to-rest time is D / v + v / a_1 with that v."""
    n, D, k, a1, a2 = 4000, 2.0, 4.0, 0.5, 1.0
    s = np.linspace(0.0, D, n + 1)
    qs, qss = np.zeros((n + 1, 2)), np.zeros((n + 1, 2))
    qs[:, 0], qss[:, 1] = 1.0, k
    x, dt = topp.parameterize(s, np.full(n + 1, np.inf), qs, qss, np.broadcast_to([a1, a2], (n + 1, 2)))
    v = math.sqrt(a2 / k)
    assert dt.sum() == pytest.approx(D / v + v / a1, rel=1e-4)


def test_a_timed_curved_path_keeps_every_axis_within_its_limits_by_finite_differences() -> None:
    """q(s) = (s, 0.3 sin 5s, 0.2 cos 3s), every axis limited in speed and acceleration: sampled at
    a 1 ms clock from the profile and differentiated by hand, no axis speed or acceleration is
    above its limit (by more than the discretisation: 1 %), and some are at it (time-optimal:
    one constraint is active almost everywhere)."""
    n, D = 3000, 1.5
    s = np.linspace(0.0, D, n + 1)

    def q_of(z):
        return np.column_stack([z, 0.3 * np.sin(5 * z), 0.2 * np.cos(3 * z)])

    qs = np.column_stack([np.ones_like(s), 1.5 * np.cos(5 * s), -0.6 * np.sin(3 * s)])
    qss = np.column_stack([np.zeros_like(s), -7.5 * np.sin(5 * s), -1.8 * np.cos(3 * s)])
    vmax, amax = np.array([0.5, 0.4, 0.3]), np.array([1.0, 2.0, 1.5])
    with np.errstate(divide="ignore"):  # an axis at rest (dq/ds = 0) bounds no speed
        x_max = np.min(np.where(qs != 0, (vmax / np.abs(qs)) ** 2, np.inf), axis=1)
    x, dt = topp.parameterize(s, x_max, qs, qss, np.broadcast_to(amax, qs.shape))
    T = dt.sum()
    t = np.arange(0.0, T, 1e-3)
    Q = q_of(topp.position_at(t, s, x, dt))
    V = np.diff(Q, axis=0) / 1e-3
    A = np.diff(V, axis=0) / 1e-3
    assert np.all(np.abs(V) <= vmax * 1.01)
    assert np.all(np.abs(A) <= amax * 1.01)
    busy = np.max(np.maximum(np.abs(V[1:]) / vmax, np.abs(A) / amax), axis=1)
    assert np.median(busy) > 0.95


def test_derivatives_are_exact_for_a_quadratic_on_a_non_uniform_grid() -> None:
    s = np.cumsum(np.concatenate([[0.0], np.linspace(0.01, 0.05, 40)]))
    q = np.column_stack([3 * s * s - s + 2, -0.5 * s * s])
    d1, d2 = topp.derivatives(s, q)
    assert np.abs(d1[1:-1] - np.column_stack([6 * s - 1, -s])[1:-1]).max() < 1e-10
    assert np.abs(d2 - np.array([6.0, -1.0])).max() < 1e-8


def _point_tangents(s: np.ndarray, q: np.ndarray, monotone: int | None = None) -> np.ndarray:
    """One block's tangents at its grid points, from the steps' start and end tangents."""
    m0, m1 = topp.block_tangents(s, q, [0, len(s) - 1], monotone)
    return np.concatenate([m0, m1[-1:]])


def test_block_tangents_are_the_per_block_definition_bit_for_bit() -> None:
    """All blocks in one pass against the per-block loop of the reference (tests/oracles/topp.py):
    blocks of 2, 3, 4, 5 and more grid points, a rail column that stands still and reverses."""
    rng = np.random.default_rng(7)
    s = np.cumsum(np.concatenate([[0.0], rng.uniform(1e-4, 2e-3, 60)]))
    Y = np.column_stack([np.sin(40 * s), s * s, np.cos(9 * s), np.where(s > s[30], s[30], s) - 0.1 * (s > s[45]) * (s - s[45])])
    bounds = [0, 1, 3, 6, 10, 15, 30, 31, 45, 60]
    m0, m1 = topp.block_tangents(s, Y, bounds, monotone=3)
    r0, r1 = topp_oracle.block_tangents(s, Y, bounds, col=3)
    assert np.array_equal(m0, r0) and np.array_equal(m1, r1)


def test_tangents_are_exact_on_a_quadratic_and_on_both_sides_of_a_curvature_step() -> None:
    """On a quadratic (non-uniform grid) the tangents are its derivative at every inner point; on
    a line that turns into a parabola at a grid point (a rail that starts braking there, q'' 0 then
    -400 /m) the tangent there is the line's slope by hand, 1, where the centred parabola reads the
    mean of the two sides' curvature into it (0.96 on the 0.4 mm grid)."""
    s = np.cumsum(np.concatenate([[0.0], np.linspace(0.01, 0.05, 40)]))
    q = np.column_stack([3 * s * s - s + 2, -0.5 * s * s])
    assert np.abs(_point_tangents(s, q)[1:-1] - np.column_stack([6 * s - 1, -s])[1:-1]).max() < 1e-10
    s = np.arange(20) * 4e-4
    sb = s[10]
    r = np.where(s <= sb, s, s - 200.0 * (s - sb) ** 2)
    slope = np.where(s <= sb, 1.0, 1.0 - 400.0 * (s - sb))
    assert abs(topp.derivatives(s, r)[0][10, 0] - 1.0) > 0.03  # the case the median is for
    assert np.abs(_point_tangents(s, r)[1:-1, 0] - slope[1:-1]).max() < 1e-9


def test_monotone_tangents_keep_the_hermite_within_its_samples() -> None:
    """A rail that reaches its stroke end and stands (values by hand): with the unlimited tangents
    the cubic Hermite of the step after the arrival climbs beyond the end (its tangent at the
    arrival is positive, the samples after it equal); with the limited ones every step stays
    within its two samples."""
    s = np.arange(8) * 1e-3
    y = np.array([0.0, 0.4, 0.7, 0.9, 1.0, 1.0, 1.0, 1.0])
    m = topp.derivatives(s, y)[0][:, 0]

    def peak(tan: np.ndarray) -> float:
        lam = np.linspace(0.0, 1.0, 201)[:, None]
        D = np.diff(s)[None, :]
        H = ((2 * lam**3 - 3 * lam**2 + 1) * y[:-1] + (lam**3 - 2 * lam**2 + lam) * D * tan[:-1]
             + (-2 * lam**3 + 3 * lam**2) * y[1:] + (lam**3 - lam**2) * D * tan[1:])
        return float(H.max())

    assert peak(m) > 1.0 + 1e-3
    limited = _point_tangents(s, y, monotone=0)[:, 0]
    assert peak(limited) <= 1.0 + 1e-15
    assert np.all(limited[:4] > 0.0) and np.all(limited[4:] == 0.0)


def test_a_start_speed_that_cannot_stop_in_time_is_refused() -> None:
    s, x_max, qs, qss, amax = _rail_problem(0.01, 100, 1.0, 1.0, 0.5)
    # from 0.2 m/s the rail needs 0.04 m to stop at 0.5 m/s^2; the path has 0.01 m
    with pytest.raises(topp.Infeasible, match="outside the controllable set"):
        topp.parameterize(s, x_max, qs, qss, amax, x_start=0.04)


def test_the_compiled_passes_are_the_python_ones_to_the_bit() -> None:
    """Random rows (some without a bound on u, some bounding x alone), both passes compiled
    (redundpost/native/topp.c) and in Python: the same controllable sets and profile, bit for bit."""
    rng = np.random.default_rng(7)
    n, m = 400, 5
    s = np.cumsum(np.concatenate([[0.0], rng.uniform(1e-4, 2e-3, n)]))
    a = rng.normal(size=(n + 1, m))
    a[:, 0] = 0.0  # a row that bounds x alone
    b = rng.normal(size=(n + 1, m)) * 3.0
    c = rng.uniform(0.5, 2.0, size=(n + 1, m))
    x_max = rng.uniform(0.05, 0.2, n + 1)
    lo0, lo1, hi0, hi1, xcap = topp._u_bounds(a, b, c)
    X = np.maximum(np.minimum(np.minimum(x_max, xcap), topp._static_xmax(lo0, lo1, hi0, hi1)), 0.0)
    D = np.diff(s)
    empty, klo, khi = topp_oracle.backward(D, X, lo0, lo1, hi0, hi1, 0.0)
    assert empty == -1
    x_ref = topp_oracle.forward(D, lo0, lo1, hi0, hi1, klo, khi, 0.0)
    x, dt = topp.parameterize(s, x_max, a, b, c)
    assert x.tobytes() == x_ref.tobytes()
    assert np.all(np.isfinite(dt)) and x.max() > 0.0


def test_the_compiled_bounds_and_maximum_velocity_curve_are_the_numpy_reference_bit_for_bit() -> None:
    """u's bounds and the maximum velocity curve (redundpost/native/topp.c) against their numpy
    reference (tests/oracles/topp.py), on random rows with every kind the law makes: rows that
    bound x alone (a = 0), a tiny a below A_ZERO, b = 0, negative a, a NaN and an infinite c."""
    rng = np.random.default_rng(11)
    n, m = 300, 7
    a = rng.normal(size=(n, m))
    b = rng.normal(size=(n, m)) * 3.0
    c = rng.uniform(0.5, 2.0, size=(n, m))
    a[:, 0] = 0.0
    a[::5, 1] = 1e-13
    b[::3, 0] = 0.0
    a[7, 3], b[9, 0], c[11, 4] = np.nan, np.nan, np.inf
    got = topp._u_bounds(a, b, c)
    ref = topp_oracle.u_bounds(a, b, c, topp.A_ZERO)
    for g, r in zip(got, ref):
        assert g.tobytes() == r.tobytes()
    lo0, lo1, hi0, hi1, _ = ref
    assert topp._static_xmax(lo0, lo1, hi0, hi1).tobytes() == topp_oracle.static_xmax(lo0, lo1, hi0, hi1).tobytes()
    assert np.isnan(got[4][9]) and np.isfinite(topp._static_xmax(lo0, lo1, hi0, hi1)).sum() > n // 2
