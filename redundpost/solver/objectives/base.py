"""The interface of a null-space objective (the second stage of the redundancy resolution).

The CLIK step (:mod:`redundpost.solver.clik`) is ``q += z + J# (dx + dt K e - J z)``: any joint
velocity ``z / dt`` is admitted, and ``J# J z`` takes out what would move the tool, so only the
null-space part ``(I - J# J) z`` of it moves the joints. Each objective contributes a joint rate
``w * g(q)`` (rad/s or m/s, ``w`` its weight in 1/s, ``g`` the ascent direction of a measure the
objective wants large, in rad or m); the step takes their sum ``z = dt * sum_k w_k g_k(q)``
(Chiacchio et al. 1991, the paper's ref. [7]; KDL's ``ChainIkSolverVel_pinv_nso``).

An objective is one module with one :class:`Objective` subclass and one compiled function
``add(h, q, J, P, out)`` (C, ``redundpost/native/objectives.h``, called through :func:`add_function`) that adds ``h * w * g(q)`` to ``out`` (``h`` the sample's dt in s, ``J``
Pinocchio's world-aligned geometric Jacobian at the tool, ``P`` the objective's packed parameters,
weight first). :mod:`redundpost.solver.objectives` lists them and sums them in one compiled call
inside the step. With every weight 0 the step is the paper's plain (weighted) pseudoinverse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost import native


@dataclass(frozen=True)
class Objective:
    """One null-space term: its name, the machine TOML key of its weight, and its parameters."""

    weight: float  # 1/s; 0 switches the term off

    name = "objective"  # class attributes of each subclass
    weight_key = ""  # [clik] key of the weight in the machine TOML

    def params(self, machine) -> np.ndarray:  # machine: redundpost.machine.model.Machine
        """The packed parameter vector the compiled ``add`` reads: weight first, then the rest (SI)."""
        raise NotImplementedError

    def describe(self) -> str:
        return f"{self.name} {self.weight:g} 1/s"


def checked(q: np.ndarray, J: np.ndarray, P: np.ndarray, out: np.ndarray) -> tuple:
    """(q, J, P, nq) as C-contiguous float64 arrays, after checking the shapes a compiled term needs
    (q (nq), J (6, nq), out (nq) float64 written in place)."""
    q, J, P = (np.ascontiguousarray(a, dtype=np.float64) for a in (q, J, P))
    nq = q.shape[0]
    if q.ndim != 1 or J.shape != (6, nq) or out.shape != (nq,):
        raise ValueError("null-space term: q (nq), J (6, nq), out (nq)")
    return q, J, P, nq


def add_function(name: str):
    """``add(h, q, J, P, out)`` calling the C term ``name`` (signature h, q, nq, J, P, out)."""
    fn = native.function(name, None, native.DOUBLE, native.F64, native.INT, native.F64, native.F64, native.F64)

    def add(h: float, q: np.ndarray, J: np.ndarray, P: np.ndarray, out: np.ndarray) -> None:
        q, J, P, nq = checked(q, J, P, out)
        fn(h, q, nq, J, P, out)

    return add
