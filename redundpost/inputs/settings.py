"""What an input reader takes from outside the program file (:class:`InputSettings`); its own
module so that the readers and the registry in :mod:`redundpost.inputs` both import it from below."""

from __future__ import annotations

from dataclasses import dataclass

from redundpost.program import JointSpace, Pose


@dataclass(frozen=True)
class InputSettings:
    """What readers take from outside the program file.

    - ``initial``: pose (m, rad) whose components fill the words the first positioning block
      leaves out (the machine's home TCP pose with ``--start-from-home``); None: such a block is
      an error naming the missing words.
    - ``joints``: the machine's joint space, needed for joint moves (``#MCS``); None: a joint
      move is an error.
    - ``ijk_tool_vector``: RS274 only: I J K in G0/G1 blocks are the tool vector, not arc centres.
    - ``block_delete``: the block delete switch (RS274, KUKA.CNC): on, ``/`` blocks are skipped;
      off (the default), they run (:mod:`redundpost.inputs.rs274.interpreter`).
    """

    initial: Pose | None = None
    joints: JointSpace | None = None
    ijk_tool_vector: bool = False  # RS274: I J K of G0/G1 blocks are the tool vector (--ijk-tool-vector)
    block_delete: bool = False  # --block-delete on: '/' blocks are skipped
