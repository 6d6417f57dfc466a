"""The rail plan's corridor test in numpy (the reference of the compiled ``rp_rail_corridor``,
:meth:`redundpost.solver.railplan.ReachMap.corridor`): from the same per-pose terms
(:meth:`~redundpost.solver.railplan.ReachMap.pose_terms`), the kernel's geometry on whole
(pose x rail position) arrays, as the plan computed it before the kernel."""

from __future__ import annotations

import math

import numpy as np

from redundpost.solver.railplan import CELL_M, SHOULDER_CLEAR_M, WRIST_CLEAR, ReachMap


def corridor_reference(self: ReachMap, p: np.ndarray, R: np.ndarray, grid: np.ndarray,
                       relaxed: bool = False) -> np.ndarray:
    """:meth:`ReachMap.corridor` of ``self`` in numpy: (n, len(grid)) bool."""
    rho0, h0, cells, alpha = self._relaxed() if relaxed else (self.rho0, self.h0, self.reach, self.alpha)
    along, across, h, a6 = self.pose_terms(p, R)  # the kernel's inputs, as the plan prepares them
    rel = along[:, None] - grid[None, :]
    rho = np.sqrt(rel * rel + np.einsum("ni,ni->n", across, across)[:, None])
    i = np.floor((rho - rho0) / CELL_M).astype(np.int64)
    j = np.broadcast_to(np.floor((h - h0) / CELL_M).astype(np.int64)[:, None], i.shape)
    inside = (i >= 0) & (i < cells.shape[0]) & (j >= 0) & (j < cells.shape[1])
    ic, jc = np.where(inside, i, 0), np.where(inside, j, 0)
    ok = inside & cells[ic, jc]
    with np.errstate(invalid="ignore", divide="ignore"):
        e = (rel[..., None] * self.d + across[:, None, :]) / rho[..., None]
    al = alpha[ic, jc]
    f = np.cos(al)[..., None] * e + np.sin(al)[..., None] * self.u1
    a5 = np.arccos(np.clip(np.einsum("ngi,ni->ng", f, a6), -1.0, 1.0))
    ok &= a5 <= (self.a5_full if relaxed else self.a5_max)
    clear = ok & (a5 >= WRIST_CLEAR) & (rho >= SHOULDER_CLEAR_M)
    ok = np.where(clear.any(axis=1)[:, None], clear, ok)
    turn = np.arctan2(np.einsum("ngi,i->ng", np.cross(self.e_home, e), self.u1), e @ self.e_home)
    a1 = self.a1_home + turn
    lo, hi = self.a1_full if relaxed else self.a1_lim
    k = np.ceil((lo - a1) / (2.0 * math.pi))
    return ok & (a1 + k * (2.0 * math.pi) <= hi)
