"""The optimal law's bound on the tool speed as the resampling runs it (redundpost.timeoptimal.hermite_speed).

Expectations from the cubic Hermite written out by hand and from dense finite differences of the
curve itself, not from the function's own formula."""

import numpy as np

from redundpost.timeoptimal import hermite_speed


def test_collinear_tangents_short_of_the_chord_peak_mid_step():
    # a straight step of length 1 over D = 1 with both tangents 0.99: H(lam) along x is
    # 3 lam^2 - 2 lam^3 + 0.99 (lam - 2 lam^2 + lam^3) + 0.99 (lam^3 - lam^2); its derivative
    # 6 lam - 6 lam^2 + 0.99 (1 - 4 lam + 3 lam^2) + 0.99 (3 lam^2 - 2 lam) is largest at lam = 1/2:
    # 1.5 - 0.99 / 2 = 1.005 (by hand), above the chord's 1 and the tangents' 0.99
    p0, p1 = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]])
    m = np.array([[0.99, 0.0, 0.0]])
    assert abs(hermite_speed(p0, p1, m, m, np.array([1.0]))[0] - 1.005) < 1e-12


def test_tangents_equal_to_the_chord_give_the_chord_speed():
    # the Hermite of a line with its own slope as both tangents is the line at constant speed
    p0, p1 = np.array([[0.1, 0.2, 0.3]]), np.array([[0.4, -0.2, 0.3]])
    D = np.array([0.25])
    m = (p1 - p0) / D[:, None]
    assert abs(hermite_speed(p0, p1, m, m, D)[0] - np.linalg.norm(m)) < 1e-12


def test_against_dense_differences_of_the_curve():
    rng = np.random.default_rng(7)
    k = 20
    p0, p1 = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    m0, m1 = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    D = rng.uniform(0.1, 2.0, size=k)
    got = hermite_speed(p0, p1, m0, m1, D)
    lam = np.linspace(0.0, 1.0, 20001)[:, None]
    for j in range(k):
        H = ((2 * lam**3 - 3 * lam**2 + 1) * p0[j] + (lam**3 - 2 * lam**2 + lam) * D[j] * m0[j]
             + (-2 * lam**3 + 3 * lam**2) * p1[j] + (lam**3 - lam**2) * D[j] * m1[j])
        sigma = lam[:, 0] * D[j]
        speed = np.linalg.norm(np.gradient(H, sigma, axis=0, edge_order=2), axis=1).max()
        # the sampled maximum is at most the true one and within the curve's change over 1/32 of it
        assert got[j] <= speed * (1 + 1e-6)
        assert got[j] >= speed * (1 - 2e-3)


def test_the_compiled_factor_is_the_numpy_reference_bit_for_bit():
    """redundpost/native/topp.c's rp_hermite_speed against tests/oracles/hermite.py, on random
    steps with zero, negative and NaN step lengths among them."""
    from oracles.hermite import hermite_speed as reference

    rng = np.random.default_rng(3)
    k = 5000
    p0, p1 = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    m0, m1 = rng.normal(size=(k, 3)) * 3.0, rng.normal(size=(k, 3))
    D = rng.uniform(1e-5, 2.0, size=k)
    D[::97], D[5], D[11] = 0.0, -1.0, np.nan
    m0[17, 1] = np.nan
    got = hermite_speed(p0, p1, m0, m1, D)
    ref = reference(p0, p1, m0, m1, D)
    assert got.tobytes() == ref.tobytes()
    assert np.isnan(got[17]) and got[5] == 0.0 and got[11] == 0.0
