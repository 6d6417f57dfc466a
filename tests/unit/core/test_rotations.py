"""Rotation helpers against Pinocchio (an independent implementation) and hand-derived matrices."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from redundpost.rotations import abc_to_matrix, log3, matrix_to_abc, rotation_angle, skew

RNG = np.random.default_rng(7)


def random_rotvecs(n: int, max_angle: float = np.pi) -> np.ndarray:
    w = RNG.normal(size=(n, 3))
    return w / np.linalg.norm(w, axis=1, keepdims=True) * RNG.uniform(0, max_angle, size=(n, 1))


def test_abc_by_hand() -> None:
    # Rz(90 deg): x -> y, y -> -x
    assert np.allclose(abc_to_matrix(np.pi / 2, 0, 0), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    # Ry(90 deg): z -> x, x -> -z
    assert np.allclose(abc_to_matrix(0, np.pi / 2, 0), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    # Rx(90 deg): y -> z
    assert np.allclose(abc_to_matrix(0, 0, np.pi / 2), [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)


def test_abc_matches_pinocchio_rpy() -> None:
    abc = RNG.uniform(-np.pi, np.pi, size=(200, 3))
    ours = abc_to_matrix(abc[:, 0], abc[:, 1], abc[:, 2])
    for (a, b, c), r in zip(abc, ours):
        assert np.allclose(r, pin.rpy.rpyToMatrix(c, b, a), atol=1e-14)  # KUKA (A,B,C) = (yaw,pitch,roll)


def test_matrix_to_abc_roundtrip_and_pinocchio() -> None:
    abc = np.column_stack([RNG.uniform(-3, 3, 300), RNG.uniform(-1.5, 1.5, 300), RNG.uniform(-3, 3, 300)])
    r = abc_to_matrix(abc[:, 0], abc[:, 1], abc[:, 2])
    back = matrix_to_abc(r)
    assert np.allclose(back, abc, atol=1e-12)
    for m, ours in zip(r[:20], back[:20]):
        assert np.allclose(ours, pin.rpy.matrixToRpy(m)[::-1], atol=1e-12)


@pytest.mark.parametrize("b", [np.pi / 2, -np.pi / 2])
def test_matrix_to_abc_gimbal(b: float) -> None:
    r = abc_to_matrix(0.7, b, -0.4)
    abc = matrix_to_abc(r)
    assert abc[1] == pytest.approx(b, abs=1e-7)
    assert abc[2] == 0.0
    assert np.allclose(abc_to_matrix(*abc), r, atol=1e-12)


def test_log3_and_rotation_angle_match_pinocchio() -> None:
    w = random_rotvecs(300)
    r = np.stack([pin.exp3(wi) for wi in w])
    for ri in r:
        assert np.allclose(log3(ri), pin.log3(ri), atol=1e-12)
    assert np.allclose(log3(r), w, atol=1e-12)
    assert np.allclose(rotation_angle(r), np.linalg.norm(w, axis=1), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-3, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-10, np.pi])
def test_log3_edge_angles(angle: float) -> None:
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    r = pin.exp3(axis * angle)
    w = log3(r)
    assert np.linalg.norm(w) == pytest.approx(angle, abs=1e-9)
    assert np.allclose(pin.exp3(w), r, atol=1e-13)
    assert rotation_angle(r) == pytest.approx(angle, abs=1e-12)
    if 0 < angle < np.pi - 1e-6:
        assert np.allclose(w, axis * angle, atol=1e-12)


def test_log3_shortest_rotation_of_abc_wrap() -> None:
    # A = 179 deg then -179 deg: the relative rotation is 2 deg about z (not 358)
    r0, r1 = abc_to_matrix(np.radians(179), 0, 0), abc_to_matrix(np.radians(-179), 0, 0)
    w = log3(r0.T @ r1)
    assert np.allclose(w, [0, 0, np.radians(2)], atol=1e-13)


def test_skew_is_cross_product() -> None:
    w, v = RNG.normal(size=3), RNG.normal(size=3)
    assert np.allclose(skew(w) @ v, np.cross(w, v), atol=1e-15)


def test_exp3_is_pinocchios_and_inverts_log3() -> None:
    """Rotation vectors to matrices against Pinocchio's exp3 (an independent implementation), for
    angles from 0 and 1e-9 rad (the series) to nearly pi, and log3 of the result back."""
    import pinocchio as pin

    from redundpost.rotations import exp3, log3

    rng = np.random.default_rng(9)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.concatenate([[0.0, 1e-9, 1e-7], rng.uniform(0.0, np.pi - 1e-3, 37)])
    w = axes * angles[:, None]
    R = exp3(w)
    for k in range(len(w)):
        assert np.allclose(R[k], pin.exp3(w[k]), atol=1e-14)
        assert np.allclose(log3(R[k]), w[k], atol=1e-12)


def test_our_sin_cos_atan2_acos_are_within_two_ulp_of_the_c_librarys() -> None:
    """redundpost.rotations' sin, cos, atan2 and acos (fdlibm's kernels in plain IEEE arithmetic,
    the same bits on every machine) against numpy's (the C library's): within 2 ulp over angles of
    +-1000 rad, ratios over 16 decades and every quadrant, and exact at the special values by hand."""
    from redundpost.rotations import acos, atan2, sin_cos

    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(-1000.0, 1000.0, 200_000), np.linspace(-7.0, 7.0, 100_001)])
    s, c = sin_cos(x)

    def ulps(got, want):
        return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300))

    assert ulps(s, np.sin(x)).max() <= 2.0 and ulps(c, np.cos(x)).max() <= 2.0
    y = rng.normal(size=200_000) * 10.0 ** rng.uniform(-8, 8, 200_000)
    z = rng.normal(size=200_000) * 10.0 ** rng.uniform(-8, 8, 200_000)
    assert ulps(atan2(y, z), np.arctan2(y, z)).max() <= 2.0
    u = rng.uniform(-1.0, 1.0, 200_000)
    assert np.abs(acos(u) - np.arccos(u)).max() <= 4 * np.spacing(np.pi)
    assert sin_cos(0.0) == (0.0, 1.0)
    assert atan2(0.0, 1.0) == 0.0 and atan2(1.0, 0.0) == np.pi / 2 and atan2(0.0, -1.0) == np.pi
    assert atan2(-1.0, 0.0) == -np.pi / 2 and acos(1.0) == 0.0 and acos(-1.0) == np.pi
