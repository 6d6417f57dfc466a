"""Input dialects: one reader per dialect, all yielding the motion stream of :mod:`redundpost.program`.

Contract of a reader: ``reader(path, settings, warn)`` returns an iterator of
:class:`~redundpost.program.Segment` and :class:`~redundpost.program.Event` in program order
(SI units), read lazily (memory flat in program length); bad input raises
:class:`~redundpost.errors.GcodeError` ``FILE:LINE:COL``; warnings go to ``warn`` as
``FILE:LINE:COL: message`` strings.

Dialects (:data:`DIALECTS`):

- ``rs274``: RS274/NGC (LinuxCNC) words, :mod:`redundpost.inputs.rs274`. A program with Sinumerik
  tool vectors (``A3= B3= C3=``, found by a scan of the file) or read with ``ijk_tool_vector``
  (``--ijk-tool-vector``: I J K of G0/G1 blocks are the tool vector) is read by
  :mod:`redundpost.inputs.rs274.toolvector` and, like APT, runs with the spin free.
- ``kukacnc``: KUKA.CNC (ISG kernel) programs as RoboDK's and CAM posts write them,
  :mod:`redundpost.inputs.kukacnc` (``#CS``, ``#MCS``, ``#HSC``, ``#TRAFO``, ``#PTP``).
- ``apt``: APT / CLDATA cutter-location files (``GOTO/x,y,z,i,j,k``), :mod:`redundpost.inputs.apt`.
  A tool-vector dialect (:data:`TOOL_VECTOR`): its programs give the tool axis, not the spin, and
  always run with the orientation error form ``axis`` (:func:`tool_vector`).
- ``clsf``: Siemens NX CLSF files (``TOOL PATH/``, ``MSYS/``, NX's ``CIRCLE/``, ``NURBS/``),
  :mod:`redundpost.inputs.clsf`; a tool-vector dialect as APT is.
- ``auto`` (default): :func:`detect` by content, the first of its first :data:`DETECT_LINES` lines
  that decides: KUKA.CNC when a line is a block (optionally numbered ``N..``) that starts with a
  ``#`` directive word (``#CS``, ``#MCS``, ``#HSC``, any ``#`` followed by a letter); NX CLSF when
  a line starts with ``TOOL PATH/`` (NX's operation header, also after APT-like lines such as
  ``$$`` comments); APT when a line starts with a ``$$`` comment or one of the APT major words of
  :data:`_APT_WORDS` followed by ``/`` (``GOTO/``, ``FROM/``, ``PARTNO/``, ...) and no ``TOOL
  PATH/`` line follows within the lines looked at; otherwise RS274/NGC. RS274/NGC's own ``#``
  (parameters ``#1``, ``#<name>``) is followed by a digit or ``<``, and RS274 has no ``$`` and no
  ``/`` after a word, so neither ever matches.

:class:`InputSettings` carries what a reader may need from outside the file: the home TCP pose
that fills the first positioning block (``--start-from-home``) and the machine's joint space for
joint moves (:class:`~redundpost.program.JointSpace`).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path

from redundpost.errors import UsageError
from redundpost.inputs.settings import InputSettings
from redundpost.inputs.source import bounded_lines, known
from redundpost.program import Event, Moves, Segment, expand

DETECT_LINES = 1000
"""Lines looked at by :func:`detect`."""

_DIRECTIVE = re.compile(rb"^[ \t]*(?:[Nn][ \t]*[0-9]+[ \t]*)?#[A-Za-z]")
_APT_WORDS = (b"GOTO", b"FROM", b"FEDRAT", b"MULTAX", b"UNITS", b"UNIT", b"LOADTL", b"PARTNO", b"MACHIN",
              b"CUTTER", b"SPINDL", b"COOLNT", b"RAPID", b"PPRINT", b"MODE", b"LOAD", b"TLAXIS", b"CIRCLE",
              b"MOVARC", b"GODLTA", b"FINI")
_CLSF = re.compile(rb"^[ \t]*TOOL[ \t]+PATH[ \t]*/", re.IGNORECASE)
_APT = re.compile(rb"^[ \t]*(?:\$\$|(?:" + b"|".join(_APT_WORDS) + rb")[ \t]*/)", re.IGNORECASE)

Warn = Callable[[str], None]


Reader = Callable[[str | Path, InputSettings, Warn | None], Iterator[Segment | Event | Moves]]
"""A reader may yield :class:`~redundpost.program.Moves` runs; :func:`read_program` expands them
unless its caller takes them (``runs=True``)."""


def _rs274(path: str | Path, settings: InputSettings, warn: Warn | None) -> Iterator[Segment | Event | Moves]:
    from redundpost.inputs.rs274 import toolvector
    from redundpost.inputs.rs274.reader import read_file

    if settings.ijk_tool_vector or toolvector.uses_tool_vector(path):
        return toolvector.read_file(path, settings.initial, warn, settings.ijk_tool_vector, settings.block_delete)
    return read_file(path, settings.initial, warn, runs=True, block_delete=settings.block_delete)


def _kukacnc(path: str | Path, settings: InputSettings, warn: Warn | None) -> Iterator[Segment | Event]:
    from redundpost.inputs.kukacnc.reader import read_file

    return read_file(path, settings, warn)


def _apt(path: str | Path, settings: InputSettings, warn: Warn | None) -> Iterator[Segment | Event]:
    from redundpost.inputs.apt.reader import read_file

    return read_file(path, settings, warn)


def _clsf(path: str | Path, settings: InputSettings, warn: Warn | None) -> Iterator[Segment | Event]:
    from redundpost.inputs.clsf.reader import read_file

    return read_file(path, settings, warn)


DIALECTS: dict[str, Reader] = {"rs274": _rs274, "kukacnc": _kukacnc, "apt": _apt, "clsf": _clsf}
"""Registered readers by dialect name (``--input-dialect``)."""
CHOICES = ("auto", *DIALECTS)
TOOL_VECTOR = frozenset({"apt", "clsf"})
"""Dialects whose programs give the tool axis only (the spin is free: orientation error ``axis``);
an RS274 program does when it has tool vectors (:func:`tool_vector`)."""


def detect(path: str | Path) -> str:
    """The dialect of a program file by its content (see the module docstring); looked at once per
    content (:func:`redundpost.inputs.source.known`)."""
    return known("dialect", path, _detect)


def _detect(path: str | Path) -> str:
    apt = False
    try:  # lines cut at the reader's limit (a longer one is refused there anyway)
        for number, raw in enumerate(bounded_lines(path, DETECT_LINES)):
            line = raw.lstrip(b"\xef\xbb\xbf") if number == 0 else raw
            if _CLSF.match(line):
                return "clsf"
            if apt:
                continue  # an APT-like file: only NX's header can still change the answer
            if _DIRECTIVE.match(line):
                return "kukacnc"
            if _APT.match(line):
                apt = True
    except OSError:
        pass  # the reader reports the unreadable file with its reason
    return "apt" if apt else "rs274"


def resolve_dialect(path: str | Path, dialect: str = "auto") -> str:
    """``dialect``, or the detected one for ``auto``; UsageError for an unknown name."""
    if dialect == "auto":
        return detect(path)
    if dialect not in DIALECTS:
        raise UsageError(f"--input-dialect must be one of {', '.join(CHOICES)}, got {dialect!r}")
    return dialect


def tool_vector(path: str | Path, dialect: str = "auto", ijk_tool_vector: bool = False) -> bool:
    """Whether the program gives the tool axis only, so it runs with the spin free: a
    :data:`TOOL_VECTOR` dialect, or an RS274 program read with ``ijk_tool_vector`` or having
    ``A3= B3= C3=`` words."""
    resolved = _check_ijk(path, resolve_dialect(path, dialect), ijk_tool_vector)
    if resolved in TOOL_VECTOR or ijk_tool_vector:
        return True
    if resolved != "rs274":
        return False
    from redundpost.inputs.rs274.toolvector import uses_tool_vector

    return uses_tool_vector(path)


def _check_ijk(path: str | Path, resolved: str, ijk_tool_vector: bool) -> str:
    if ijk_tool_vector and resolved != "rs274":
        raise UsageError(f"{path}: --ijk-tool-vector reads RS274 programs (I J K in G0/G1 blocks); this one is "
                         f"read as {resolved}")
    return resolved


def read_program(path: str | Path, dialect: str = "auto", settings: InputSettings | None = None,
                 warn: Warn | None = None, runs: bool = False) -> Iterator[Segment | Event | Moves]:
    """Segments and events of a program file in the given (or detected) dialect, lazily;
    ``runs=True``: runs of straight moves may come as :class:`~redundpost.program.Moves` items
    (the sampler reads their columns), otherwise every block is one Segment."""
    settings = settings or InputSettings()
    reader = DIALECTS[_check_ijk(path, resolve_dialect(path, dialect), settings.ijk_tool_vector)]
    items = reader(path, settings, warn)
    return items if runs else expand(items)


__all__ = ["CHOICES", "DIALECTS", "TOOL_VECTOR", "InputSettings", "detect", "read_program", "resolve_dialect",
           "tool_vector"]
