"""Verify a written joint program against the programmed path of its source.

For every motion block ``k`` of the joint program: ``q_k = Machine.from_output(values_k)``, the TCP
pose ``(p_k, R_k) = FK(q_k)`` in the program frame; and between consecutive blocks the
joint-linear midpoint ``q = (q_{k-1} + q_k) / 2`` (the controller interpolates joints linearly;
the midpoint is where a chord strays furthest for a short, evenly curved move). The first block
(G0 to the start) is checked as a block; there is no midpoint before it. Each pose is measured
against the source's programmed path with :class:`~redundpost.path.PathTracker` (distance to the
nearest path point, m; angle to the programmed orientation there, rad), in path order:
block 0, midpoint 0-1, block 1, midpoint 1-2, ... A midpoint is reported at the line of the block
that ends its move.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UsageError
from .joint_program import JointBlock, read_header, read_joint_program
from .machine import Machine
from .path import PathTracker
from .pipeline import read_program

_CHUNK = 4096  # blocks per FK + deviation pass


@dataclass
class VerifyResult:
    """Worst deviations of a joint program from its source path (mm, deg) and where they occur."""

    joint_file: str
    source_file: str
    blocks: int
    midpoints: int
    position_max_mm: float
    position_line: int  # joint-program line of the worst position deviation (0: no poses)
    position_source_line: int  # source line of the segment it was measured against
    orientation_max_deg: float
    orientation_line: int
    orientation_source_line: int
    tol_mm: float
    tol_deg: float
    position_over: int  # poses (blocks + midpoints) above tol_mm
    orientation_over: int  # poses above tol_deg

    @property
    def passed(self) -> bool:
        return self.position_over == 0 and self.orientation_over == 0 and self.blocks > 0

    def line(self) -> str:
        """The one-line verdict the CLI prints."""
        verdict = "PASS" if self.passed else "FAIL"
        return (f"{self.joint_file}: {verdict}: {self.blocks} blocks + {self.midpoints} midpoints vs "
                f"{self.source_file}; max position deviation {self.position_max_mm:.4f} mm "
                f"(line {self.position_line}, source line {self.position_source_line}), "
                f"max orientation deviation {self.orientation_max_deg:.5f} deg "
                f"(line {self.orientation_line}, source line {self.orientation_source_line}); "
                f"over tolerance ({self.tol_mm:g} mm / {self.tol_deg:g} deg): "
                f"{self.position_over} position, {self.orientation_over} orientation")


def verify(joint_path: str | Path, source_path: str | Path, machine: Machine, tol_mm: float = 0.01,
           tol_deg: float = 0.01, warn: Callable[[str], None] | None = None) -> VerifyResult:
    """Check the joint program at ``joint_path`` against the path programmed in ``source_path``."""
    if not (tol_mm > 0 and tol_deg > 0):
        raise UsageError(f"tolerances must be > 0 (got {tol_mm} mm, {tol_deg} deg)")
    names = [a.name for a in machine.axes]
    written_for = read_header(joint_path).get("machine")
    if warn is not None and written_for is not None and written_for != machine.name:
        warn(f"{joint_path}: written for machine {written_for!r}, checked with {machine.name!r}")
    tracker = PathTracker(read_program(source_path, warn))
    worst = dict(pos=-1.0, pos_line=0, pos_src=0, ori=-1.0, ori_line=0, ori_src=0)
    counts = dict(blocks=0, mid=0, pos_over=0, ori_over=0)
    prev: JointBlock | None = None
    for chunk in _chunks(read_joint_program(joint_path, names)):
        values, lines = poses_in_path_order(np.stack([b.values for b in chunk]), [b.line for b in chunk],
                                            None if prev is None else (prev.values, prev.line))
        counts["blocks"] += len(chunk)
        counts["mid"] += len(values) - len(chunk)
        prev = chunk[-1]
        p, R = machine.fk_batch(machine.from_output(values))
        dev = tracker.measure(p, R)
        pos_mm = dev.position_m * 1000.0
        ori_deg = np.degrees(dev.orientation_rad)
        counts["pos_over"] += int(np.count_nonzero(pos_mm > tol_mm))
        counts["ori_over"] += int(np.count_nonzero(ori_deg > tol_deg))
        k = int(np.argmax(pos_mm))
        if pos_mm[k] > worst["pos"]:
            worst.update(pos=float(pos_mm[k]), pos_line=int(lines[k]), pos_src=int(dev.line[k]))
        k = int(np.argmax(ori_deg))
        if ori_deg[k] > worst["ori"]:
            worst.update(ori=float(ori_deg[k]), ori_line=int(lines[k]), ori_src=int(dev.line[k]))
    return VerifyResult(str(joint_path), str(source_path), counts["blocks"], counts["mid"],
                        max(worst["pos"], 0.0), worst["pos_line"], worst["pos_src"],
                        max(worst["ori"], 0.0), worst["ori_line"], worst["ori_src"], tol_mm, tol_deg,
                        counts["pos_over"], counts["ori_over"])


def _chunks(blocks: Iterator[JointBlock]) -> Iterator[list[JointBlock]]:
    chunk: list[JointBlock] = []
    for b in blocks:
        chunk.append(b)
        if len(chunk) >= _CHUNK:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def poses_in_path_order(values: np.ndarray, lines: np.ndarray,
                        prev: tuple[np.ndarray, int] | None) -> tuple[np.ndarray, np.ndarray]:
    """Blocks and the joint-linear midpoints between them, in path order, with their lines.

    ``values`` (k, axes) output values (mm, deg) of consecutive blocks, ``lines`` (k,) their lines;
    ``prev`` the block before them (values, line) or None at the program's first block. Returns
    mid(prev, b0), b0, mid(b0, b1), b1, ... (without prev: b0, mid(b0, b1), b1, ...); a midpoint
    carries the line of the block that ends its move.
    """
    lines = np.asarray(lines, dtype=np.int64)
    if prev is not None:
        values = np.concatenate([prev[0][None], values])
        lines = np.concatenate([[prev[1]], lines])
    out = np.empty((2 * len(values) - 1, values.shape[1]))
    out_lines = np.empty(len(out), dtype=np.int64)
    out[0::2], out[1::2] = values, 0.5 * (values[:-1] + values[1:])
    out_lines[0::2], out_lines[1::2] = lines, lines[1:]
    if prev is not None:  # prev itself was measured with the blocks before
        out, out_lines = out[1:], out_lines[1:]
    return out, out_lines
