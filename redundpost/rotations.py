"""Vectorised rotation helpers (numpy only; no Pinocchio here so the G-code side stays light).

Conventions, all angles in rad:

- KUKA ABC: ``R = Rz(a) @ Ry(b) @ Rx(c)`` (the same matrix as Pinocchio's ``rpyToMatrix(c, b, a)``).
- ``rotation_angle(R)``: the angle in [0, pi] of a rotation (the one formula every check uses);
  ``orientation_angle(R, axis_only)`` the same or, for free-spin programs, the tool-axis angle.
- ``log3(R)``: matrix -> rotation vector of angle in [0, pi]: the shortest rotation. The angle is
  ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)`` (accurate at 0 and pi, unlike ``arccos``); near pi
  the axis comes from the symmetric part ``(R + R^T)/2 = cos t I + (1 - cos t) a a^T``.

Every function broadcasts over leading axes: ``(..., 3)`` vectors, ``(..., 3, 3)`` matrices.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]

_SMALL = 1e-6  # rad: below this, series expansions replace sin(t)/t and friends
_NEAR_PI_SIN = 1e-3  # sin(t) below this with cos(t) < 0: take the axis from the symmetric part


def skew(w: ArrayLike) -> F64:
    """``[w]x`` for ``(..., 3)`` vectors: ``skew(w) @ v == cross(w, v)``."""
    w = np.asarray(w, dtype=float)
    k = np.zeros(w.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -w[..., 2], w[..., 1]
    k[..., 1, 0], k[..., 1, 2] = w[..., 2], -w[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -w[..., 1], w[..., 0]
    return k


def exp3(w: ArrayLike) -> F64:
    """Rotation vectors ``(k, 3)`` (rad) -> matrices ``(k, 3, 3)`` (Rodrigues), the inverse of
    :func:`log3`; below 1e-8 rad the series' first terms."""
    w = np.asarray(w, dtype=float)
    t = np.linalg.norm(w, axis=1)[:, None, None]
    K = skew(w)
    small = t < 1e-8
    a = np.where(small, 1.0, np.sin(t) / np.where(small, 1.0, t))
    b = np.where(small, 0.5, (1.0 - np.cos(t)) / np.where(small, 1.0, t * t))
    return np.eye(3)[None] + a * K + b * (K @ K)


def abc_to_matrix(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> F64:
    """KUKA ABC (rad) -> rotation matrix ``Rz(a) Ry(b) Rx(c)``, shape ``broadcast(a,b,c) + (3, 3)``."""
    a, b, c = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, b, c)))
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    r = np.empty(a.shape + (3, 3))
    r[..., 0, 0] = ca * cb
    r[..., 0, 1] = ca * sb * sc - sa * cc
    r[..., 0, 2] = ca * sb * cc + sa * sc
    r[..., 1, 0] = sa * cb
    r[..., 1, 1] = sa * sb * sc + ca * cc
    r[..., 1, 2] = sa * sb * cc - ca * sc
    r[..., 2, 0] = -sb
    r[..., 2, 1] = cb * sc
    r[..., 2, 2] = cb * cc
    return r


def matrix_to_abc(r: ArrayLike) -> F64:
    """Rotation matrix -> KUKA ABC ``(..., 3)`` with a, c in (-pi, pi], b in [-pi/2, pi/2].

    ``b = atan2(-R20, hypot(R00, R10))``. At the singularity b = +-90 deg only ``c - a`` (b=+90) or
    ``c + a`` (b=-90) is defined; there c is set to 0 and ``a = atan2(-R01, R11)``, which gives back
    the same matrix.
    """
    r = np.asarray(r, dtype=float)
    cb = np.hypot(r[..., 0, 0], r[..., 1, 0])
    b = np.arctan2(-r[..., 2, 0], cb)
    gimbal = cb < 1e-12
    a = np.where(gimbal, np.arctan2(-r[..., 0, 1], r[..., 1, 1]), np.arctan2(r[..., 1, 0], r[..., 0, 0]))
    c = np.where(gimbal, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    return np.stack([a, b, c], axis=-1)


def rotation_angle(r: ArrayLike) -> F64:
    """Rotation angle in [0, pi] of rotation matrices ``(..., 3, 3)``:
    ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``, accurate near 0 and pi."""
    r = np.asarray(r, dtype=float)
    v = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    return np.arctan2(0.5 * np.linalg.norm(v, axis=-1), 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0))


def orientation_angle(r: ArrayLike, axis_only: bool = False) -> F64:
    """Deviation (rad) expressed by relative rotations ``(..., 3, 3)`` ``R_a^T R_b``: the rotation
    angle, or with ``axis_only`` the angle between the two z axes (the tool axis: a free-spin
    program leaves the rotation about it open): ``atan2(hypot(M02, M12), M22)``."""
    r = np.asarray(r, dtype=float)
    if not axis_only:
        return rotation_angle(r)
    return np.arctan2(np.hypot(r[..., 0, 2], r[..., 1, 2]), r[..., 2, 2])


def log3(r: ArrayLike) -> F64:
    """Rotation matrix ``(..., 3, 3)`` -> rotation vector ``(..., 3)``, angle in [0, pi]."""
    r = np.asarray(r, dtype=float)
    v = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    s = 0.5 * np.linalg.norm(v, axis=-1)  # sin(t)
    c = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)  # cos(t)
    t = np.arctan2(s, c)
    small = s < _SMALL
    fac = np.where(small & (c > 0), 0.5 * (1.0 + t * t / 6.0), 0.5 * t / np.where(small, 1.0, s))
    w = v * fac[..., None]
    near_pi = (c < 0) & (s < _NEAR_PI_SIN)
    if np.any(near_pi):
        w[near_pi] = _log3_near_pi(r[near_pi], v[near_pi], t[near_pi], c[near_pi])
    return w


def _log3_near_pi(r: F64, v: F64, t: F64, c: F64) -> F64:
    """Axis from ``a a^T = ((R + R^T)/2 - c I) / (1 - c)``: the column of largest diagonal, sign from v."""
    aat = (0.5 * (r + np.swapaxes(r, -1, -2)) - c[:, None, None] * np.eye(3)) / (1.0 - c)[:, None, None]
    col = np.argmax(np.diagonal(aat, axis1=-2, axis2=-1), axis=-1)
    axis = aat[np.arange(len(r)), :, col]
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    sign = np.where(np.einsum("ni,ni->n", axis, v) < 0, -1.0, 1.0)
    return axis * (sign * t)[:, None]
