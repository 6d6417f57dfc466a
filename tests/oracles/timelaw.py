"""References of the time laws' compiled kernels: the numpy block profiles (redundpost/native/timelaw.c
and scurve.c), which tests/unit/path/test_path_kernels.py compares the kernels with bit for bit
(the same operations, element by element, vectorised), and the look-ahead passes written out as
Python loops (redundpost/native/lookahead.c), compared within a relative 1e-12."""

from __future__ import annotations

import math

import numpy as np

from redundpost.path.scurve import _ITER, _block_time, transition
from redundpost.path.timelaw import _Blocks


def trapezoid_profiles(b: _Blocks, v0: np.ndarray, v1: np.ndarray) -> dict[str, np.ndarray]:
    """The trapezoid profiles, vectorised: the reference the compiled
    :func:`redundpost.path.timelaw._profiles` is tested against (cruise speed vc, phase times ta, tc, td, total T, s)."""
    a, S, dur = b.a["acc"], b.a["S"], b.a["dur"]
    vc = np.minimum(b.a["vmax"], np.sqrt(0.5 * (2 * a * S + v0 * v0 + v1 * v1)))
    vc = np.maximum(vc, np.maximum(v0, v1))
    timed = ~np.isnan(dur) & (S > 0)
    if np.any(timed):
        vc = np.where(timed, _inverse_time_speed(a, S, np.where(timed, dur, 1.0), v0, v1, b.a["vcap"]), vc)
    moving = S > 0
    asafe = np.where(moving, a, 1.0)
    ta = np.where(moving, (vc - v0) / asafe, 0.0)
    td = np.where(moving, (vc - v1) / asafe, 0.0)
    dc = S - (vc * vc - v0 * v0) / (2 * asafe) - (vc * vc - v1 * v1) / (2 * asafe)
    tc = np.where(moving, np.maximum(dc, 0.0) / np.where(vc > 0, vc, 1.0), 0.0)
    T = np.where(moving, ta + tc + td, np.nan_to_num(dur))
    return dict(vc=vc, ta=ta, tc=tc, td=td, T=T, v0=v0, v1=v1)


def _inverse_time_speed(a: np.ndarray, S: np.ndarray, T: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                        vcap: np.ndarray) -> np.ndarray:
    """Cruise speed making the block last exactly T (G93); falls back to the minimum-time profile.

    The smaller root of ``vc^2 - B vc + C = 0`` (``B = a T + v0 + v1``, ``C = a S + (v0^2 + v1^2) / 2``)
    in the cancellation-free form ``vc = 2 C / (B + sqrt(B^2 - 4 C))``: for a long block (B^2 >> C,
    ``G93 G1 X10 F0.000001``: 694 days) ``(B - sqrt(B^2 - 4C)) / 2`` cancels to 0 and the block was
    timed as the minimum-time profile (10 ms) instead."""
    B = a * T + v0 + v1
    C = a * S + 0.5 * (v0 * v0 + v1 * v1)
    disc = B * B - 4 * C
    root = np.sqrt(np.maximum(disc, 0.0))
    den = B + root
    vc = np.where(den > 0, 2.0 * C / np.where(den > 0, den, 1.0), 0.0)
    ok = (disc >= 0) & (vc <= vcap * (1 + 1e-12)) & (vc >= np.maximum(v0, v1) * (1 - 1e-12))
    ok &= (2 * vc * vc - v0 * v0 - v1 * v1) / (2 * a) <= S * (1 + 1e-12)
    slowest = np.maximum(np.minimum(vcap, np.sqrt(0.5 * (2 * a * S + v0 * v0 + v1 * v1))), np.maximum(v0, v1))
    return np.where(ok, vc, slowest)


def scurve_profiles(v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, S: np.ndarray, a: np.ndarray,
                   j: np.ndarray, dur: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`redundpost.path.scurve.profiles` vectorised in numpy (the reference of the compiled one)."""
    moving = S > 0
    a = np.where(moving, a, 1.0)
    j = np.where(moving, j, 1.0)
    lo = np.maximum(v0, v1)
    # a jerk-limited change needs at least the trapezoid's distance (v^2 - u^2) / (2 a), so no vc
    # above the trapezoid's peak fits (this also bounds an infinite cap)
    hi = np.maximum(lo, np.minimum(vmax, np.sqrt(a * S + 0.5 * (v0 * v0 + v1 * v1))))
    fits = _block_time(v0, v1, hi, S, a, j)[2] >= 0
    lo_b, hi_b = lo.copy(), hi.copy()
    for _ in range(_ITER):  # the largest vc whose transitions fit in S
        mid = 0.5 * (lo_b + hi_b)
        ok = _block_time(v0, v1, mid, S, a, j)[2] >= 0
        lo_b, hi_b = np.where(ok, mid, lo_b), np.where(ok, hi_b, mid)
    vc = np.where(fits, hi, lo_b)
    timed = ~np.isnan(dur) & moving
    if np.any(timed):
        vc = np.where(timed, _timed_speed(v0, v1, vc, S, a, j, np.where(timed, dur, 1.0)), vc)
    Ta, Td, rest = _block_time(v0, v1, vc, S, a, j)
    Tc = np.where(vc > 0, np.maximum(rest, 0.0) / np.where(vc > 0, vc, 1.0), 0.0)
    ja, ka = transition(vc - v0, a, j)
    jd, kd = transition(vc - v1, a, j)
    z = np.zeros_like(vc)
    T = np.where(moving, Ta + Tc + Td, np.nan_to_num(dur))
    return dict(vc=vc, v0=v0, v1=v1, Ta=np.where(moving, Ta, z), Tc=np.where(moving, Tc, z),
                Td=np.where(moving, Td, z), T=T, ja=ja, ka=ka, jd=jd, kd=kd)


def _timed_speed(v0, v1, fastest, S, a, j, dur):
    """vc making the block last ``dur`` (bisection between max(v0, v1) and the fastest vc)."""
    def total(vc):
        Ta, Td, rest = _block_time(v0, v1, vc, S, a, j)
        return Ta + Td + np.maximum(rest, 0.0) / np.where(vc > 0, vc, np.inf)

    lo = np.minimum(np.maximum(v0, v1), fastest)
    hi = fastest.copy()
    lo_b, hi_b = lo.copy(), hi.copy()
    for _ in range(_ITER):
        mid = 0.5 * (lo_b + hi_b)
        slow = total(mid) > dur  # still too slow: go faster
        lo_b, hi_b = np.where(slow, mid, lo_b), np.where(slow, hi_b, mid)
    vc = 0.5 * (lo_b + hi_b)
    vc = np.where(total(fastest) >= dur, fastest, vc)  # cannot make it: minimum time
    return np.where((lo > 0) & (total(lo) <= dur), lo, vc)


def lookahead_passes(lim: list[float], reach2: list[float], v_in: float) -> list[float]:
    """The two look-ahead passes of the trapezoid law: backward
    ``lim[j] = min(lim[j], sqrt(lim[j + 1]^2 + reach2[j]))`` (the speed block j can enter with and
    still reach lim[j + 1]), then forward from v_in."""
    for j in range(len(reach2) - 1, -1, -1):
        lim[j] = min(lim[j], (lim[j + 1] ** 2 + reach2[j]) ** 0.5)
    lim[0] = v_in
    for j in range(len(reach2)):
        lim[j + 1] = min(lim[j + 1], (lim[j] ** 2 + reach2[j]) ** 0.5)
    return lim


def reach(u: float, S: float, a: float, j: float) -> float:
    """Largest speed w >= u that a transition from u reaches within distance S (floats)."""
    if not S > 0:
        return u
    d_star = (2.0 * u + a * a / j) * a / j  # distance of the change by a^2 / j
    if S <= d_star:
        p, q = 2.0 * u, -S * math.sqrt(j)
        disc = math.sqrt(0.25 * q * q + p ** 3 / 27.0)
        y1, y2 = -0.5 * q + disc, -0.5 * q - disc
        x = math.copysign(abs(y1) ** (1.0 / 3.0), y1) + math.copysign(abs(y2) ** (1.0 / 3.0), y2)
        for _ in range(3):  # Newton on x^3 + p x + q (Cardano's sum cancels for small S)
            df = 3.0 * x * x + p
            if df > 0:
                x -= (x ** 3 + p * x + q) / df
        return u + max(x, 0.0) ** 2
    B = 2.0 * u + a * a / j
    C = 2.0 * u * a * a / j - 2.0 * S * a  # < 0 here
    return u + (-2.0 * C) / (B + math.sqrt(B * B - 4.0 * C))


def scurve_lookahead_passes(lim: list[float], S: list[float], acc: list[float], jerk: list[float],
                            v_in: float) -> list[float]:
    """The S-curve look-ahead passes: :func:`lookahead_passes` with the jerk-limited :func:`reach`,
    each junction lowered only where its neighbour is slower."""
    n = len(S)
    for j in range(n - 1, -1, -1):
        if lim[j] > lim[j + 1]:
            lim[j] = min(lim[j], reach(lim[j + 1], S[j], acc[j], jerk[j]))
    lim[0] = v_in
    for j in range(n):
        if lim[j + 1] > lim[j]:
            lim[j + 1] = min(lim[j + 1], reach(lim[j], S[j], acc[j], jerk[j]))
    return lim
