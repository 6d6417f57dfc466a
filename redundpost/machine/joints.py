"""The machine's joint space as readers see it (:class:`redundpost.program.JointSpace`).

Controller values are what the pendant shows and what the output program writes: value = sign *
joint + offset, in deg (revolute) or mm (prismatic). The arm axes A1..A6 are the machine's
revolute axes in output order (there must be six); the rail is its first prismatic axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from redundpost.errors import UsageError
from redundpost.machine.model import Machine
from redundpost.program import Joints, Pose
from redundpost.rotations import matrix_to_abc


class MachineJoints:
    """:class:`~redundpost.program.JointSpace` of a loaded machine."""

    def __init__(self, machine: Machine) -> None:
        self.m = machine
        self.arm = [a for a in machine.axes if a.kind == "revolute"]
        rails = [a for a in machine.axes if a.kind == "prismatic"]
        self.rail = rails[0] if rails else None

    def _arm(self) -> list:
        if len(self.arm) != 6:
            raise UsageError(f"machine {self.m.name} has {len(self.arm)} revolute axes: joint moves "
                             "(#MCS) need six (A1..A6)")
        return self.arm

    def home(self) -> Joints:
        return tuple(float(v) for v in self.m.q_home)

    def arm_values(self, q: Joints) -> tuple[float, ...]:
        return tuple(float(q[a.q_index] * a.sign * a.scale + a.offset) for a in self._arm())

    def with_values(self, q: Joints, arm: Sequence[float | None], rail_mm: float | None) -> Joints:
        out = list(q)
        for axis, value in zip(self._arm(), arm):
            if value is not None:
                out[axis.q_index] = (value - axis.offset) / (axis.sign * axis.scale)
        if rail_mm is not None:
            if self.rail is None:
                raise UsageError(f"machine {self.m.name} has no rail for a rail position")
            out[self.rail.q_index] = (rail_mm - self.rail.offset) / (self.rail.sign * self.rail.scale)
        return tuple(float(v) for v in out)

    def beyond_range(self, q: Joints) -> tuple[int, str] | None:
        axes = list(enumerate(self._arm())) + ([(6, self.rail)] if self.rail is not None else [])
        for where, axis in axes:
            value = q[axis.q_index]
            if value == value and not axis.lower <= value <= axis.upper:  # NaN: kept from the start
                lo, hi = sorted((axis.lower * axis.sign * axis.scale + axis.offset,
                                 axis.upper * axis.sign * axis.scale + axis.offset))
                shown = value * axis.sign * axis.scale + axis.offset
                return where, (f"{axis.name} {shown:.4f} {axis.unit} is beyond its range "
                               f"{lo:.4f}..{hi:.4f} {axis.unit}")
        return None

    def pose(self, q: Joints) -> Pose:
        p, R = self.m.fk(np.asarray(q, dtype=float))
        a, b, c = matrix_to_abc(R)
        return (float(p[0]), float(p[1]), float(p[2]), float(a), float(b), float(c))
