"""The options of a conversion in one table, and the run file that sets them.

:data:`OPTIONS` maps every setting ``convert`` and ``batch`` take to its command-line option and
its key in a run file (``--config run.toml``). The run file's tables are the machine file's
(``[machine]``, ``[ipo]``, ``[clik]``, ``[path]``, ``[output]``, ``[verdict]``, ``[limits]``) plus
``[input]`` for how the program is read; each key overrides the machine's value for this run, and
an option given on the command line overrides the run file. Units are in the key names as in the
machine file (``clock_s`` s, ``chord_tol_mm`` mm, ``jerk_mm_s3`` mm/s^3)::

    [machine]
    name = "kr10-rail"            # a built-in machine, or a machine TOML relative to this file
    tool = [0, 0, 120, 0, 0, 0]   # mm, KUKA ABC deg: the TCP in the flange frame (or "X,Y,Z,A,B,C")
    cell = "cell.toml"            # the cell's obstacles (--cell), relative to this file
    [clik]
    rail = "plan"
    orientation_error = "axis"
    [output]
    dialect = "krl"
    chord_tol_mm = 0.005
    [input]
    start_from_home = true

A key the table does not know, a value of the wrong type or a file TOML cannot read is refused
with the file, the line and what is wrong; the values then pass the same checks as the options.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from redundpost.errors import UsageError


@dataclass(frozen=True)
class Option:
    """One setting: ``name`` the keyword of :meth:`ConvertSettings.build` (and the click
    parameter), ``flag`` its command-line option, ``table``/``key`` its place in a run file,
    ``kind`` what the run file may give: ``float``, ``int``, ``bool``, ``str``, ``"frame"`` (six
    numbers or their comma-separated text), ``"gains"`` (a preset name or six numbers) or
    ``"file"`` (a file name, relative to the run file)."""

    name: str
    flag: str
    table: str
    key: str
    kind: Any


OPTIONS: tuple[Option, ...] = (
    Option("machine_spec", "--machine", "machine", "name", str),
    Option("tool", "--tool", "machine", "tool", "frame"),
    Option("base", "--base", "machine", "base", "frame"),
    Option("cell", "--cell", "machine", "cell", "file"),
    Option("ipo_s", "--ipo", "ipo", "clock_s", float),
    Option("gains", "--gains", "clik", "gains", "gains"),
    Option("orientation_error", "--orientation-error", "clik", "orientation_error", str),
    Option("exact_tol_mm", "--exact-tol", "clik", "exact_tol_mm", float),
    Option("allow_limits", "--allow-limits", "clik", "allow_limits", bool),
    Option("spin_start_deg", "--spin-start", "clik", "spin_start_deg", float),
    Option("rail", "--rail", "clik", "rail", str),
    Option("s_curve", "--s-curve", "path", "s_curve", bool),
    Option("path_jerk_mm_s3", "--path-jerk", "path", "jerk_mm_s3", float),
    Option("time_law", "--time-law", "path", "time_law", str),
    Option("dialect", "--dialect", "output", "dialect", str),
    Option("every", "--every", "output", "every", int),
    Option("chord_tol_mm", "--chord-tol", "output", "chord_tol_mm", float),
    Option("min_block_s", "--min-block", "output", "min_block_s", float),
    Option("path_tol_mm", "--path-tol", "verdict", "path_tol_mm", float),
    Option("path_tol_deg", "--path-tol-deg", "verdict", "path_tol_deg", float),
    Option("max_duration_s", "--max-duration", "limits", "max_duration_s", float),
    Option("max_blocks", "--max-blocks", "limits", "max_blocks", int),
    Option("input_dialect", "--input-dialect", "input", "dialect", str),
    Option("start_from_home", "--start-from-home", "input", "start_from_home", bool),
    Option("ijk_tool_vector", "--ijk-tool-vector", "input", "ijk_tool_vector", bool),
    Option("block_delete", "--block-delete", "input", "block_delete", bool),
)
"""Every setting of a conversion, by run-file table and key. ``--free-spin`` is
``[clik] orientation_error = "axis"``, as in the machine file."""

_BY_PLACE = {(o.table, o.key): o for o in OPTIONS}
_TABLES = tuple(dict.fromkeys(o.table for o in OPTIONS))


def read_run_file(path: str | Path) -> dict[str, Any]:
    """The settings a run file gives, by :attr:`Option.name` (values as the command line's);
    UsageError ``FILE:LINE: [table] key: what is wrong``."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as err:
        raise UsageError(f"{path}: cannot read the run file: {err.strerror or err}") from None
    except UnicodeDecodeError as err:
        raise UsageError(f"{path}: the run file is not UTF-8 text ({err.reason} at byte {err.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise UsageError(f"{path}: not a TOML file: {err}") from None
    out: dict[str, Any] = {}
    for table, values in data.items():
        if table not in _TABLES:
            raise UsageError(f"{path}:{_line(text, table)}: unknown table [{table}] (known: "
                             f"{', '.join(f'[{t}]' for t in _TABLES)})")
        if not isinstance(values, dict):
            raise UsageError(f"{path}:{_line(text, None, table)}: {table} must be a table ([{table}])")
        for key, value in values.items():
            option = _BY_PLACE.get((table, key))
            where = f"{path}:{_line(text, table, key)}: [{table}] {key}"
            if option is None:
                known = ", ".join(o.key for o in OPTIONS if o.table == table)
                raise UsageError(f"{where}: unknown key (known in [{table}]: {known})")
            out[option.name] = _value(option, value, where, path.parent)
    return out


def _value(option: Option, value: Any, where: str, folder: Path) -> Any:
    kind = option.kind
    if kind in ("frame", "gains") and isinstance(value, list):
        if len(value) != 6 or not all(_number(v) for v in value):
            raise UsageError(f"{where}: must be six numbers, got {value!r}")
        return ",".join(repr(float(v)) for v in value)
    if kind in ("frame", "gains"):
        kind = str
    if kind == "file":
        if not isinstance(value, str):
            raise UsageError(f"{where}: must be a file name, got {value!r}")
        return str(folder / value)  # relative to the run file
    if kind is float and _number(value):
        value = float(value)
        if not math.isfinite(value):
            raise UsageError(f"{where}: must be a finite number, got {value!r}")
        return value
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        name = {float: "number", int: "whole number", bool: "true or false", str: "string"}[kind]
        raise UsageError(f"{where}: must be a {name}, got {value!r}")
    if option.name == "machine_spec" and ("/" in value or value.endswith(".toml")):
        return str(folder / value)  # a machine file, relative to the run file
    return value


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _line(text: str, table: str | None, key: str | None = None) -> int:
    """The line of ``key`` in ``[table]`` (or of the table's header), 1 when not found."""
    lines = text.splitlines()
    header = re.compile(r"^\s*\[\s*" + re.escape(table) + r"\s*\]") if table else None
    start = 0
    if header is not None:
        start = next((i for i, line in enumerate(lines) if header.match(line)), -1)
        if start < 0:
            start = 0
        elif key is None:
            return start + 1
    if key is not None:
        pattern = re.compile(r"^\s*" + re.escape(key) + r"\s*=")
        for i in range(start, len(lines)):
            if pattern.match(lines[i]):
                return i + 1
    return start + 1
