"""Preferred posture: pull each joint that has a preference towards it.

Measure ``-1/2 |M (q - q_pref)|^2`` (M the mask of axes with a ``preferred`` value), ascent
direction ``g = M (q_pref - q)``: with weight ``w`` (1/s, the machine's ``[clik] nullspace_gain``)
a deviation decays like exp(-w t) as far as the null space allows. This is the term the solver
had before the objectives were split out; it is computed exactly as then (``h w M (q_pref - q)``
in that order), so its results are bit for bit the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost.solver.objectives.base import Objective, add_function


@dataclass(frozen=True)
class Posture(Objective):
    name = "posture"
    weight_key = "nullspace_gain"

    def params(self, machine) -> np.ndarray:
        """w, then w M (nq), q_pref (nq)."""
        return np.concatenate([[self.weight], self.weight * machine.preferred_mask, machine.q_preferred])


add = add_function("rp_posture_add")
"""add(h, q, J, P, out): out += h w M (q_pref - q) (C, ``redundpost/native/objectives.h``)."""
