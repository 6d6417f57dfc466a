"""Output dialects: the registry (``dialects.get(name)``, ``names()``, ``detect(path)``).

Each dialect is a module behind :class:`redundpost.dialects.base.Dialect`; adding one is a new
module and one line in ``_REGISTRY``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from redundpost.dialects.base import Dialect
from redundpost.errors import UsageError
from redundpost.inputs.source import bounded_lines

DEFAULT = "rs274-named"
"""The dialect of a machine TOML without ``[output] dialect``."""


def _rs274_named() -> Dialect:
    from redundpost.dialects.rs274_named import Rs274Named

    return Rs274Named()


def _linuxcnc() -> Dialect:
    from redundpost.dialects.linuxcnc import LinuxCnc

    return LinuxCnc()


def _krl() -> Dialect:
    from redundpost.dialects.krl import Krl

    return Krl()


_REGISTRY: dict[str, Callable[[], Dialect]] = {
    "rs274-named": _rs274_named,
    "linuxcnc": _linuxcnc,
    "krl": _krl,
}


def names() -> list[str]:
    """The known dialect names, in registry order."""
    return list(_REGISTRY)


def get(name: str) -> Dialect:
    """The dialect called ``name``; UsageError naming the known ones otherwise."""
    factory = _REGISTRY.get(name)
    if factory is None:
        raise UsageError(f"unknown dialect {name!r} (known: {', '.join(names())})")
    return factory()


def detect(path: str | Path, lines: int = 40) -> Dialect | None:
    """The dialect whose header the first ``lines`` lines of ``path`` show (None: none does)."""
    try:  # each line cut at the readers' limit: a header line is short, a longer one is refused later
        head = [raw.decode("utf-8", errors="replace").rstrip("\r\n") for raw in bounded_lines(path, lines)]
    except OSError:
        return None
    for name in sorted(names(), key=lambda n: n == DEFAULT):  # the loosest test last
        dialect = get(name)
        if dialect.detects(head):
            return dialect
    return None
