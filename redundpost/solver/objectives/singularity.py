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

import math
from dataclasses import dataclass

import numpy as np

from redundpost.errors import UsageError
from redundpost.jit import kernel
from redundpost.solver.objectives.base import Objective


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


@kernel
def log_manipulability_gradient(J: np.ndarray, winv: np.ndarray, grad: np.ndarray) -> float:
    """grad = d ln(mu)/dq (module docstring); returns mu (0 and grad = 0 where A is singular)."""
    nq = J.shape[1]
    A = np.zeros((6, 6))
    for i in range(6):
        for j in range(i + 1):
            s = 0.0
            for c in range(nq):
                s += J[i, c] * winv[c] * J[j, c]
            A[i, j] = s
            A[j, i] = s
    L = np.zeros((6, 6))
    for j in range(6):  # Cholesky
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            for c in range(nq):
                grad[c] = 0.0
            return 0.0
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, 6):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    mu = 1.0
    for i in range(6):
        mu *= L[i, i]
    X = np.empty((6, nq))  # X = A^-1 J, so J#[c, i] = winv[c] X[i, c]
    y = np.empty(6)
    for c in range(nq):
        for i in range(6):
            s = J[i, c]
            for k in range(i):
                s -= L[i, k] * y[k]
            y[i] = s / L[i, i]
        for i in range(5, -1, -1):
            s = y[i]
            for k in range(i + 1, 6):
                s -= L[k, i] * y[k]
            y[i] = s / L[i, i]
        for i in range(6):
            X[i, c] = y[i]
    for k in range(nq):
        wx, wy, wz = J[3, k], J[4, k], J[5, k]
        vx, vy, vz = J[0, k], J[1, k], J[2, k]
        g = 0.0
        for c in range(nq):
            s = winv[c]
            if c >= k:
                ax, ay, az = J[0, c], J[1, c], J[2, c]
                bx, by, bz = J[3, c], J[4, c], J[5, c]
                g += s * ((wy * az - wz * ay) * X[0, c] + (wz * ax - wx * az) * X[1, c]
                          + (wx * ay - wy * ax) * X[2, c] + (wy * bz - wz * by) * X[3, c]
                          + (wz * bx - wx * bz) * X[4, c] + (wx * by - wy * bx) * X[5, c])
            else:
                cx, cy, cz = J[3, c], J[4, c], J[5, c]
                g += s * ((cy * vz - cz * vy) * X[0, c] + (cz * vx - cx * vz) * X[1, c]
                          + (cx * vy - cy * vx) * X[2, c])
        grad[k] = g
    return mu


@kernel
def add(h: float, q: np.ndarray, J: np.ndarray, P: np.ndarray, out: np.ndarray) -> None:
    """out += h w g(q) where mu < mu_0 (module docstring)."""
    nq = q.shape[0]
    grad = np.empty(nq)
    mu = log_manipulability_gradient(J, P[2:2 + nq], grad)
    if mu >= P[1] or mu <= 0.0:
        return
    r = mu / P[1]
    f = h * P[0] * (1.0 - r) * r
    for c in range(nq):
        out[c] += f * grad[c]
