"""Clearance: push the machine away from the cell's obstacles.

For the link-obstacle pairs nearer than ``zone`` (the cell's ``min_clearance_mm`` plus ``[clik]
clearance_zone_mm``; :class:`redundpost.machine.collision.CollisionModel`), with distance
``d_k`` and witness points ``p_k1``, ``p_k2`` (the closest points of the two bodies, in the world),
the measure is

    H(q) = -1/2 sum_k max(0, zone - d_k)^2                                      (m^2)

zero away from every obstacle and continuously differentiable at the zone's edge. Its gradient is
``g = sum_k (zone - d_k) n_k^T (J_k1 - J_k2)`` with ``n_k = (p_k1 - p_k2) / |p_k1 - p_k2|`` and
``J_ki`` the linear Jacobian of the witness point on its body (an obstacle's is 0): the depth of
the pair in the zone times the direction that opens the gap. With weight ``w`` (1/s, ``[clik]
clearance_gain``) a pair that entered the zone by delta is opened at ``w delta`` as far as the null
space allows: the rail, and the spin about the tool axis where it is free; the tool path is not
changed (``J# J`` takes out what would move the tool), and the step keeps the null-space motion
within ``nullspace_share`` of each axis' speed and acceleration (:mod:`redundpost.solver.clik`).
The machine's own pairs are checked (:mod:`redundpost.quality.clearance`), not pushed: the wrist
brings some of them within the zone by design (the flange comes within 30 mm of the forearm at the
ends of A5's range), which the rail cannot change, and the posture term already holds the arm near
its preferred posture.

Only with a cell (``--cell`` or ``[cell]`` obstacles): ``g`` is computed per sample
(:meth:`redundpost.machine.collision.CollisionModel.gradient`: closed-form distances, witness
points and Jacobians in C where the shapes are capsules and boxes, coal and Pinocchio for the
rest), so the solver then runs its per-sample loop (Pinocchio's Jacobian, one compiled step per
sample) and writes ``g`` into the packed parameters before each step; the compiled term adds
``h w g``. A capped cylinder (a cylinder with a sphere of its radius on each end) counts once, as
the capsule it closes. Pairs whose bounding spheres are outside the zone cost one sphere test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost.machine.collision import CollisionModel
from redundpost.solver.objectives.base import Objective, add_function


@dataclass(frozen=True)
class Clearance(Objective):
    zone: float = 0.1  # m beyond the cell's min_clearance where the push starts

    name = "clearance"
    weight_key = "clearance_gain"

    def params(self, machine) -> np.ndarray:
        """w, then the gradient g (nq), 0 until the solver writes a sample's (:class:`ClearanceField`)."""
        return np.concatenate([[self.weight], np.zeros(machine.model.nq)])


class ClearanceField:
    """The gradient of the module docstring at a posture, written where the packed term reads it."""

    def __init__(self, machine, term: Clearance) -> None:
        self.model = CollisionModel(machine)
        self.zone = machine.cell.min_clearance_m + term.zone
        self.winv = 1.0 / machine.weights

    def write(self, q: np.ndarray, out: np.ndarray) -> float:
        """out[:] = W^-1 g(q) (m); returns the smallest distance within the zone (inf: none)."""
        d, g = self.model.gradient(q, self.zone)
        out[:] = self.winv * g
        return d


add = add_function("rp_clearance_add")
"""add(h, q, J, P, out): out += h w g, g the gradient stored in P (C, ``redundpost/native/objectives.h``)."""
