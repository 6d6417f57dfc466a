"""The optimal law's Hermite speed factor (redundpost/timeoptimal.py: hermite_speed) in numpy, as
redundpost/native/topp.c's rp_hermite_speed computes it: the reference
tests/unit/feedlimit/test_hermite_speed.py compares the compiled kernel with, bit for bit."""

from __future__ import annotations

import numpy as np


def hermite_speed(p0: np.ndarray, p1: np.ndarray, m0: np.ndarray, m1: np.ndarray, D: np.ndarray,
                  points: int = 33) -> np.ndarray:
    """Per step the largest ``|dH/dsigma|`` of the cubic Hermite at ``points`` points of the step."""
    lam = np.linspace(0.0, 1.0, points)[None, :]
    c0, c1, c2 = 6 * lam - 6 * lam**2, 3 * lam**2 - 4 * lam + 1, 3 * lam**2 - 2 * lam
    d = p1 - p0
    Dm0, Dm1 = D[:, None] * m0, D[:, None] * m1
    sq = None
    for ax in range(3):  # the squared norm summed as np.linalg.norm sums it
        h = c0 * d[:, ax, None] + c1 * Dm0[:, ax, None] + c2 * Dm1[:, ax, None]
        sq = h * h if sq is None else sq + h * h
    top = np.sqrt(sq.max(axis=1)) if len(d) else np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(D > 0, top / np.where(D > 0, D, 1.0), 0.0)
