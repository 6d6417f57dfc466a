"""Null-space objectives: the registry, their packing, and the one compiled sum the CLIK step calls.

Each objective is a module here (:mod:`.base` says what one provides): :mod:`.posture` (the
preferred posture, ``[clik] nullspace_gain``), :mod:`.joint_limits` (``joint_limit_gain``,
``joint_limit_zone``), :mod:`.singularity` (``singularity_gain``, ``singularity_zone``), :mod:`.clearance`
(``clearance_gain``, ``clearance_zone_mm``; only with a cell). Their
weights come from the machine TOML's ``[clik]`` table; all weights 0 is the paper's plain
pseudoinverse.

Packed layout ``P`` (float64): ``held, count``, then per term ``kind, length, params(length)``.
``held`` >= 0 is a joint whose position is prescribed per sample (a rail strategy, see
:mod:`redundpost.solver.rail`): the step sets ``z[held] = target - q[held]`` and the solver gives
that joint weight 0 in the pseudoinverse, so the arm alone follows the tool (6-axis problem, no
null space left: the terms are dropped then).

A new objective: a module with an :class:`~.base.Objective` subclass and its ``add`` in C
(``redundpost/native/objectives.h``, exported to Python by ``objectives.c``), one entry in ``KINDS``
and one branch in the C ``rp_obj_nullspace_step`` (the CLIK loop inlines the dispatch, so the sum
costs no Python call per sample).
"""

from __future__ import annotations

import numpy as np

from redundpost import native
from redundpost.solver.objectives import joint_limits, posture, singularity
from redundpost.solver.objectives.base import Objective, checked
from redundpost.solver.objectives.clearance import Clearance
from redundpost.solver.objectives.joint_limits import JointLimits
from redundpost.solver.objectives.posture import Posture
from redundpost.solver.objectives.singularity import Singularity

KINDS: dict[type, int] = {Posture: 0, JointLimits: 1, Singularity: 2, Clearance: 3}
"""Objective class -> the kind number :func:`nullspace_step` dispatches on."""


def pack(terms: tuple[Objective, ...], m, held: int = -1) -> np.ndarray:
    """The packed vector of the module docstring; terms of weight 0 (and all, when held) left out."""
    parts: list[np.ndarray] = []
    active = [] if held >= 0 else [t for t in terms if t.weight > 0]
    for t in active:
        p = t.params(m)
        parts.append(np.concatenate([[float(KINDS[type(t)]), float(len(p))], p]))
    return np.concatenate([[float(held), float(len(active))], *parts]) if parts else \
        np.array([float(held), 0.0])


_nullspace_step = native.function("rp_nullspace_step", None, native.DOUBLE, native.F64, native.INT, native.F64,
                                  native.F64, native.DOUBLE, native.F64)


def nullspace_step(h: float, q: np.ndarray, J: np.ndarray, P: np.ndarray, target: float,
                   out: np.ndarray) -> None:
    """out = z for one step of length h (s): the sum of the terms, or the held joint's move
    (``target``, NaN: none). C (``redundpost/native/objectives.h``, which the CLIK loop inlines)."""
    q, J, P, nq = checked(q, J, P, out)
    _nullspace_step(h, q, nq, J, P, target, out)



def clearance_slot(P: np.ndarray) -> slice | None:
    """Where the clearance term's gradient sits in a packed vector (None: no such term)."""
    a, count = 2, int(P[1])
    for _ in range(count):
        kind, n = int(P[a]), int(P[a + 1])
        if kind == KINDS[Clearance]:
            return slice(a + 3, a + 2 + n)
        a += 2 + n
    return None
