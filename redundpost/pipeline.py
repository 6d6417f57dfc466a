"""The pipeline's stages chained over one program: parse -> interpret -> sample -> solve.

Each stage is a generator handing plain data on (Block, Segment | Event, SampleChunk,
SolutionChunk), so memory stays flat in program length. Emitting and reporting read the
SolutionChunk stream (:mod:`redundpost.convert`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from .clik import ClikSettings, ClikSolver, SolutionChunk
from .gcode.interpreter import interpret
from .gcode.parser import parse_file
from .gcode.program import Event, Segment
from .machine import Machine
from .sampling import SampleChunk, sample_all, sample_program


def read_program(path: str | Path, warn: Callable[[str], None] | None = None) -> Iterator[Segment | Event]:
    """Segments and events of a G-code file, in program order (SI units)."""
    return interpret(parse_file(path), str(path), None, warn)


def sample_file(path: str | Path, machine: Machine, ipo_s: float | None = None,
                warn: Callable[[str], None] | None = None, chunk_size: int = 8192) -> Iterator[SampleChunk]:
    """Desired TCP poses of a program at the IPO clock (machine's, or ``ipo_s`` in s)."""
    return sample_program(read_program(path, warn), machine.time_law(ipo_s), chunk_size)


def sample_file_all(path: str | Path, machine: Machine, ipo_s: float | None = None,
                    warn: Callable[[str], None] | None = None) -> SampleChunk:
    """The whole sampled path as one chunk (the tuner reuses it for every evaluation)."""
    return sample_all(read_program(path, warn), machine.time_law(ipo_s))


def solve(chunks: Iterator[SampleChunk] | list[SampleChunk], machine: Machine, settings: ClikSettings,
          file: str = "<input>") -> Iterator[SolutionChunk]:
    """Run the CLIK loop over a stream of sample chunks."""
    solver = ClikSolver(machine, settings, file)
    for chunk in chunks:
        yield solver.run(chunk)
