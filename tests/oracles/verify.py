"""numpy references of verify's compiled passes (redundpost/native/verifycheck.c), which the tests
compare the kernels with: the same integers, the same bits."""

from __future__ import annotations

import numpy as np


def plan_bounds(t: np.ndarray, T: np.ndarray, tau: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`redundpost.quality.motion.plan_bounds` by ``searchsorted``: the nearest plan sample
    (the earlier on a tie) and the samples within ``T -+ tau``, at most ``window // 2`` either side."""
    near = np.clip(np.searchsorted(t, T), 1, len(t) - 1)
    near = np.where(np.abs(t[near - 1] - T) <= np.abs(t[near] - T), near - 1, near)
    near = np.where(len(t) == 1, 0, near)
    i0 = np.searchsorted(t, T - tau, "left")
    i1 = np.searchsorted(t, T + tau, "right")
    i0 = np.minimum(np.maximum(i0, near - window // 2), near)
    i1 = np.maximum(np.minimum(i1, near + window // 2 + 1), near + 1)
    return near, i0, i1
