"""Joint-limit avoidance: push a joint out of a zone near each end of its range.

For joint j with range [l_j, u_j] and zone width ``rho_j = zone * (u_j - l_j)`` (``zone`` the
machine's ``[clik] joint_limit_zone``, a fraction of the range), the distances to the ends are
``d_lo = q_j - l_j`` and ``d_hi = u_j - q_j``. The measure is

    H(q) = -1/2 sum_j [ max(0, rho_j - d_lo)^2 + max(0, rho_j - d_hi)^2 ]      (m^2 / rad^2)

zero away from the limits and continuously differentiable, so the push starts smoothly at the
zone's edge. Its gradient ``g_j = max(0, rho_j - d_lo) - max(0, rho_j - d_hi)`` is the depth of
the joint in the zone, signed away from the limit (rad or m): with weight ``w`` (1/s, ``[clik]
joint_limit_gain``) a joint that entered the zone by delta is driven back at ``w delta`` as far as
the null space allows. Beyond the limit the depth keeps growing, so the push does too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost.solver.objectives.base import Objective, add_function


@dataclass(frozen=True)
class JointLimits(Objective):
    zone: float = 0.1  # fraction of each joint's range at either end where the push acts

    name = "joint-limits"
    weight_key = "joint_limit_gain"

    def params(self, machine) -> np.ndarray:
        """w, then lower (nq), upper (nq), rho (nq) in m / rad."""
        lo, hi = machine.q_lower, machine.q_upper
        return np.concatenate([[self.weight], lo, hi, self.zone * (hi - lo)])


add = add_function("rp_joint_limits_add")
"""add(h, q, J, P, out): out += h w g(q), g the signed depth in the zones (module docstring; C,
``redundpost/native/objectives.h``)."""
