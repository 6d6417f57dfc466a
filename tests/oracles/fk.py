"""Tool-tip positions of written joint values by Pinocchio itself (not the compiled chain): the
independent forward kinematics tests measure written programs with."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def tip_mm(m, values: np.ndarray, order: list[str]) -> np.ndarray:
    """Tool tip positions (k, 3) mm in the program frame of machine ``m``, from rows of written
    values in component ``order`` (the machine's axes by name, e.g. the rail E1, A1..A6)."""
    cols = [order.index(a.name) for a in m.axes]
    q_all = m.from_output(np.asarray(values, dtype=float)[:, cols])
    data = m.model.createData()
    pTw = m.world_T_program.inverse()
    out = np.empty((len(q_all), 3))
    for k, q in enumerate(q_all):
        pin.framesForwardKinematics(m.model, data, q)
        out[k] = (pTw * data.oMf[m.tcp_fid]).translation * 1000.0
    return out
