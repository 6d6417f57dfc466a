"""Singularity avoidance: climb the gradient of the manipulability where it is low.

Manipulability of the arm ``mu = sqrt(det(J D J^T))`` (Yoshikawa; ``J`` Pinocchio's world-aligned
geometric Jacobian at the tool, rows linear then angular; ``D`` = 1 for the revolute joints, 0 for
prismatic ones, so for a 6R arm on a rail mu = |det J_arm|). The arm's own figure, not the
7-axis weighted one the step reports: a rail adds translation only, so it cannot supply the
angular direction a wrist singularity loses, while its large column keeps the 7-axis figure high
right up to the singularity. The measure, active only below ``mu_0`` (``[clik] singularity_zone``,
in the arm's units: m^3 for the KR 500), is

    H(q) = -1/2 (1 - mu / mu_0)^2   for mu < mu_0,   0 otherwise

(continuously differentiable at mu_0), gradient ``g = (1 - mu / mu_0) (mu / mu_0) d ln(mu)/dq``,
bounded as mu -> 0 (a logarithmic barrier was tried: its unbounded push near A5 = 0 threw the
loop off the path). With

    d ln(mu) / dq_k = 1/2 tr(A^-1 dA/dq_k) = sum_{i,c} (dJ/dq_k)[i, c] J#[c, i],
    A = J D J^T,  J# = D J^T A^-1.

dJ/dq_k comes from the Jacobian itself (the kinematic Hessian of a serial chain whose joints are
numbered from the base: joint c is an ancestor of k exactly when c < k): with v_c, w_c the linear
and angular parts of column c (w = 0 for a prismatic joint),

    c >= k:  dJ_c/dq_k = [w_k x v_c ; w_k x w_c]        (joint k turns everything after it)
    c <  k:  dJ_c/dq_k = [w_c x v_k ; 0]                (joint k moves the tool by v_k)

so no extra kinematics call is made. ``g`` is in 1/rad, the weight ``w`` (``[clik]
singularity_gain``) in rad^2/s. On the KR 500 mu is about 2.5 sin(A5) m^3 near the wrist
singularity (0.43 at A5 = 10 deg); the wing sample stays above 1.2. With one degree of
redundancy the null space often cannot move A5 much (a tilt in the arm's plane fixes it), so the
term is a nudge, off in the built-in machine (``singularity_gain = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost import native
from redundpost.errors import UsageError
from redundpost.solver.objectives.base import Objective, add_function


@dataclass(frozen=True)
class Singularity(Objective):
    zone: float = 0.1  # manipulability below which the term acts

    name = "singularity"
    weight_key = "singularity_gain"

    def params(self, machine) -> np.ndarray:
        """w, mu_0, then D (nq): 1 for revolute joints, 0 for prismatic ones."""
        model = machine.model
        if self.weight > 0 and any(model.parents[j] != j - 1 for j in range(1, model.njoints)):
            raise UsageError(f"singularity avoidance needs a serial chain numbered from the base; "
                             f"machine {machine.name} is not one (set [clik] singularity_gain = 0)")
        return np.concatenate([[self.weight, self.zone], arm_mask(machine)])


def arm_mask(machine) -> np.ndarray:
    """1.0 for the revolute joints (model order), 0.0 for the prismatic ones."""
    mask = np.zeros(machine.model.nq)
    for axis in machine.axes:
        mask[axis.q_index] = 1.0 if axis.kind == "revolute" else 0.0
    return mask


_gradient = native.function("rp_log_manipulability_gradient", native.DOUBLE, native.F64, native.INT, native.F64,
                            native.F64)


def log_manipulability_gradient(J: np.ndarray, winv: np.ndarray, grad: np.ndarray) -> float:
    """grad = d ln(mu)/dq (module docstring); returns mu (0 and grad = 0 where A is singular).
    C (``redundpost/native/objectives.h``): the Cholesky factor of A, X = A^-1 J by forward and
    back substitution per column, then the Hessian-free sum above."""
    J = np.ascontiguousarray(J, dtype=np.float64)
    winv = np.ascontiguousarray(winv, dtype=np.float64)
    nq = J.shape[1]
    if J.shape != (6, nq) or winv.shape != (nq,) or grad.shape != (nq,):
        raise ValueError("log_manipulability_gradient: J (6, nq), winv (nq), grad (nq)")
    return _gradient(J, nq, winv, grad)


add = add_function("rp_singularity_add")
"""add(h, q, J, P, out): out += h w g(q) where mu < mu_0 (module docstring; C)."""
