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


# sin, cos, atan2 and acos in numpy's own arithmetic, the operations of redundpost/native/detmath.h in
# the same order (the same bits in numpy and C): numpy's, math's and the C library's functions pick
# variants by the CPU (glibc's FMA ones), which round the last bit differently, and the optimal time
# law's second differences of the path amplify a last bit some 1e5 times into the written digits.
# fdlibm's kernels: sin and cos by a Cody-Waite reduction by pi/2 in three parts, atan by its
# reduction to four intervals; within 2 ulp.
_PIO2 = (1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624879595063154e-21)
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_ATAN_HI = np.array([4.63647609000806093515e-01, 7.85398163397448278999e-01, 9.82793723247329054082e-01,
                     1.57079632679489655800e+00])
_ATAN_LO = np.array([2.26987774529616870924e-17, 3.06161699786838301793e-17, 1.39033110312309984516e-17,
                     6.12323399573676603587e-17])
_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)
_PI, _PI_LO = 3.1415926535897931160e+00, 1.2246467991473531772e-16


def sin_cos(x: ArrayLike) -> tuple[F64, F64]:
    """``(sin x, cos x)`` (rad, |x| up to about 1e6), within 2 ulp, the same bits on every machine
    (only IEEE additions, multiplications and rint, in a fixed order)."""
    x = np.asarray(x, dtype=float)
    k = np.rint(x * 0.63661977236758134308)  # 2 / pi
    r = ((x - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    z = r * r
    s = r + r * z * (_SIN[0] + z * (_SIN[1] + z * (_SIN[2] + z * (_SIN[3] + z * (_SIN[4] + z * _SIN[5])))))
    c = 1.0 - 0.5 * z + z * z * (_COS[0] + z * (_COS[1] + z * (_COS[2] + z * (_COS[3] + z * (_COS[4] + z * _COS[5])))))
    q = np.mod(k, 4.0)
    sin = np.where(q == 0, s, np.where(q == 1, c, np.where(q == 2, -s, -c)))
    cos = np.where(q == 0, c, np.where(q == 1, -s, np.where(q == 2, -c, s)))
    return sin, cos


def _atan_nonneg(x: F64) -> F64:
    """atan of ``x >= 0`` (``+inf`` too), as :func:`sin_cos`."""
    i = np.where(x < 0.4375, -1, np.where(x < 0.6875, 0, np.where(x < 1.1875, 1, np.where(x < 2.4375, 2, 3))))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(i == -1, x, np.where(i == 0, (2.0 * x - 1.0) / (2.0 + x), np.where(
            i == 1, (x - 1.0) / (x + 1.0), np.where(i == 2, (x - 1.5) / (1.0 + 1.5 * x), -1.0 / x))))
    z = t * t
    w = z * z
    s1 = z * (_AT[0] + w * (_AT[2] + w * (_AT[4] + w * (_AT[6] + w * (_AT[8] + w * _AT[10])))))
    s2 = w * (_AT[1] + w * (_AT[3] + w * (_AT[5] + w * (_AT[7] + w * _AT[9]))))
    j = np.maximum(i, 0)
    return np.where(i < 0, t - t * (s1 + s2), _ATAN_HI[j] - ((t * (s1 + s2) - _ATAN_LO[j]) - t))


def atan2(y: ArrayLike, x: ArrayLike) -> F64:
    """``arctan2(y, x)`` (rad, in [-pi, pi]; ``atan2(0, -0)`` is 0) within 2 ulp, as :func:`sin_cos`."""
    y, x = np.broadcast_arrays(np.asarray(y, dtype=float), np.asarray(x, dtype=float))
    ay, ax = np.abs(y), np.abs(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = _atan_nonneg(np.where(ax > 0, ay / np.where(ax > 0, ax, 1.0), np.inf))
    z = np.where(ay == 0.0, 0.0, np.where(ax == 0.0, 0.5 * _PI, z))
    z = np.where(x < 0.0, np.where(ay == 0.0, _PI, _PI - (z - _PI_LO)), z)
    return np.where(np.signbit(y), -z, z)


def acos(x: ArrayLike) -> F64:
    """``arccos x`` for x in [-1, 1]: ``atan2(sqrt((1 - x) (1 + x)), x)``, as :func:`sin_cos`."""
    x = np.asarray(x, dtype=float)
    return atan2(np.sqrt((1.0 - x) * (1.0 + x)), x)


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
    sn, cs = sin_cos(t)
    a = np.where(small, 1.0, sn / np.where(small, 1.0, t))
    b = np.where(small, 0.5, (1.0 - cs) / np.where(small, 1.0, t * t))
    return np.eye(3)[None] + a * K + b * (K @ K)


def abc_to_matrix(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> F64:
    """KUKA ABC (rad) -> rotation matrix ``Rz(a) Ry(b) Rx(c)``, shape ``broadcast(a,b,c) + (3, 3)``."""
    a, b, c = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, b, c)))
    (sa, ca), (sb, cb), (sc, cc) = sin_cos(a), sin_cos(b), sin_cos(c)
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
    b = atan2(-r[..., 2, 0], cb)
    gimbal = cb < 1e-12
    a = np.where(gimbal, atan2(-r[..., 0, 1], r[..., 1, 1]), atan2(r[..., 1, 0], r[..., 0, 0]))
    c = np.where(gimbal, 0.0, atan2(r[..., 2, 1], r[..., 2, 2]))
    return np.stack([a, b, c], axis=-1)


def rotation_angle(r: ArrayLike) -> F64:
    """Rotation angle in [0, pi] of rotation matrices ``(..., 3, 3)``:
    ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``, accurate near 0 and pi."""
    r = np.asarray(r, dtype=float)
    v = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    return atan2(0.5 * np.linalg.norm(v, axis=-1), 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0))


def orientation_angle(r: ArrayLike, axis_only: bool = False) -> F64:
    """Deviation (rad) expressed by relative rotations ``(..., 3, 3)`` ``R_a^T R_b``: the rotation
    angle, or with ``axis_only`` the angle between the two z axes (the tool axis: a free-spin
    program leaves the rotation about it open): ``atan2(hypot(M02, M12), M22)``."""
    r = np.asarray(r, dtype=float)
    if not axis_only:
        return rotation_angle(r)
    return atan2(np.hypot(r[..., 0, 2], r[..., 1, 2]), r[..., 2, 2])


def log3(r: ArrayLike) -> F64:
    """Rotation matrix ``(..., 3, 3)`` -> rotation vector ``(..., 3)``, angle in [0, pi]."""
    r = np.asarray(r, dtype=float)
    v = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    s = 0.5 * np.linalg.norm(v, axis=-1)  # sin(t)
    c = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)  # cos(t)
    t = atan2(s, c)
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
