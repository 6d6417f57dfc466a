"""Jerk-limited (S-curve) block profiles in the path coordinate s (SI: m, m/s, m/s^2, m/s^3; rad
for rotation-only blocks). The geometry is untouched: only s(t) changes (the time law kept apart
from the geometric path, as in TOPP-RA's formulation).

Speed change (a "transition") from u to w at zero acceleration on both ends, acceleration limit
``a``, jerk limit ``j``, ``dv = |w - u|``:

- ``dv >= a^2 / j``: jerk ramp ``tj = a / j``, constant acceleration ``tk = dv / a - a / j``,
  ramp down ``tj``: time ``dv / a + a / j``;
- otherwise the acceleration never reaches ``a``: ``tj = sqrt(dv / j)``, ``tk = 0``, peak
  acceleration ``sqrt(dv j)``, time ``2 sqrt(dv / j)``;
- the profile is point-symmetric in time, so its distance is ``(u + w) / 2`` times its time.

A block (length S, entry v0, exit v1, cap vmax): transition v0 -> vc, cruise at vc, transition
vc -> v1, the 7-segment profile (jerk +j, 0, -j, cruise, -j, 0, +j), reduced where a phase has no
room. ``vc`` is the largest speed <= vmax whose two transitions fit in S (bisection: the distance
grows with vc). A rest-to-rest line that reaches its feed F therefore lasts
``T = S / F + F / a + a / j`` (``F >= a^2 / j``). Junction speeds carried between blocks have zero
path acceleration, so the acceleration is continuous along the whole program and the jerk |s'''|
never exceeds ``j``.

Look-ahead: the largest speed reachable from u within S (the reach of ``native/lookahead.c``)
replaces the trapezoid's
``sqrt(u^2 + 2 a S)``: with ``x = sqrt(dv)`` and no constant-acceleration phase,
``S = (2 u + x^2) x / sqrt(j)``, the cubic ``x^3 + 2 u x - S sqrt(j) = 0`` (Cardano, one real
root, polished by Newton); with one, ``S = (2 u + dv) (dv / a + a / j) / 2``, a quadratic in dv.

G93 (inverse time): ``vc`` by bisection so the block lasts the programmed time (the time falls as
vc grows: the faster profile is ahead at every s); where even the fastest profile is slower the
block runs in its minimum time, where even ``vc = max(v0, v1)`` is faster it runs at that speed
(the trapezoid's closed form has no jerk-limited counterpart).

:func:`profiles` runs compiled (``redundpost/native/scurve.c``; its numpy reference, element by
element, is ``scurve_profiles`` in tests/oracles/timelaw.py), and so do the reach inside the
look-ahead (``native/lookahead.c``; its Python reference ``reach`` is in tests/oracles/timelaw.py)
and :func:`evaluate` inside the sampler's pieces (``native/sampler.c``, around numpy's cubes); the
Python/numpy functions here are the definitions the kernels are tested against.
"""

from __future__ import annotations


import numpy as np

from redundpost import native

_ITER = 64  # bisection steps: the interval shrinks by 2^-64, below double rounding


def transition(dv: np.ndarray, a: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jerk phase ``tj`` and constant-acceleration phase ``tk`` (s) of a speed change by |dv|."""
    dv = np.abs(dv)
    full = dv * j >= a * a
    tj = np.where(full, a / j, np.sqrt(dv / j))
    tk = np.where(full, dv / a - a / j, 0.0)
    return tj, np.maximum(tk, 0.0)


def distance(u: np.ndarray, w: np.ndarray, a: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Path length (m) of the transition between speeds u and w."""
    tj, tk = transition(w - u, a, j)
    return 0.5 * (u + w) * (2.0 * tj + tk)


def _block_time(v0, v1, vc, S, a, j):
    ja, ka = transition(vc - v0, a, j)
    jd, kd = transition(vc - v1, a, j)
    Ta, Td = 2 * ja + ka, 2 * jd + kd
    rest = S - 0.5 * (v0 + vc) * Ta - 0.5 * (vc + v1) * Td
    return Ta, Td, rest


_profiles = native.function("rp_scurve_profiles", None, *[native.F64] * 7, native.INT, native.F64)


def profiles(v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, S: np.ndarray, a: np.ndarray,
             j: np.ndarray, dur: np.ndarray) -> dict[str, np.ndarray]:
    """Per block: cruise speed ``vc``, transition and cruise times ``Ta``, ``Tc``, ``Td``, total
    ``T`` (s; for S = 0: ``dur``, a dwell), and the phases ``ja, ka, jd, kd`` (s). ``dur``: the
    G93 block time (NaN: none). Compiled (redundpost/native/scurve.c): tests/oracles/timelaw.py's
    ``scurve_profiles`` element by element, operation for operation (tests compare the bits)."""
    cols = [np.ascontiguousarray(x, dtype=float) for x in (v0, v1, vmax, S, a, j, dur)]
    n = len(cols[0])
    if any(x.shape != (n,) for x in cols):
        raise ValueError("profiles: arrays of unequal length")
    out = np.empty((9, n))
    _profiles(*cols, n, out)
    return dict(vc=out[0], v0=v0, v1=v1, Ta=out[1], Tc=out[2], Td=out[3], T=out[4], ja=out[5], ka=out[6],
                jd=out[7], kd=out[8])


def _transition_at(tau, vs, sign, tj, tk, j):
    """s and s' after time tau (clipped to the transition) of a transition from speed vs."""
    ap = j * tj
    t1 = np.clip(tau, 0.0, tj)
    t2 = np.clip(tau - tj, 0.0, tk)
    t3 = np.clip(tau - tj - tk, 0.0, tj)
    v1 = vs + sign * 0.5 * j * tj * tj
    v2 = v1 + sign * ap * tk
    s = (vs * t1 + sign * j * t1 ** 3 / 6.0 + v1 * t2 + sign * 0.5 * ap * t2 * t2
         + v2 * t3 + sign * (0.5 * ap * t3 * t3 - j * t3 ** 3 / 6.0))
    v = vs + sign * (0.5 * j * t1 * t1 + ap * t2 + ap * t3 - 0.5 * j * t3 * t3)
    return s, v


def evaluate(tau: np.ndarray, q: dict[str, np.ndarray], j: np.ndarray,
             S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s(tau) and ds/dtau of the blocks' S-curves (``q``: the :func:`profiles` rows per sample)."""
    v0, vc, Ta, Tc = q["v0"], q["vc"], q["Ta"], q["Tc"]
    sa, va = _transition_at(tau, v0, 1.0, q["ja"], q["ka"], j)
    sd, vd = _transition_at(tau - Ta - Tc, vc, -1.0, q["jd"], q["kd"], j)
    cruise = np.clip(tau - Ta, 0.0, Tc)
    s = np.where(tau > Ta + Tc, sa + vc * Tc + sd, sa + vc * cruise)
    v = np.where(tau < Ta, va, np.where(tau <= Ta + Tc, vc, vd))
    return np.clip(s, 0.0, S), np.maximum(v, 0.0)
