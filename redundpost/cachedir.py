"""The per-user cache folder: the built Lark parsers and the rail plan's reach maps that later runs reuse.

First that is set:

1. ``$REDUNDPOST_CACHE_DIR``
2. ``$XDG_CACHE_HOME/redundpost``
3. ``~/.cache/redundpost``

never the install tree (it may be read-only, shared, or removed by pip; a cache file left in it
turns the package folder into a namespace package that shadows the next install). Each user of
it takes a subfolder named after its tool's version (``lark-1.2.2``), or names its entries by a
digest of everything they are computed from (``reach/``: :mod:`redundpost.solver.railplan`), so an
upgrade never reads an old entry. A folder that cannot be created or written (read-only, missing
parent, no home) only costs time: nothing is cached and everything is built in memory instead.
Entries are only ever added whole (written to a temporary file, then renamed), or by the tool's
own cache, which checks what it reads.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

CACHE_ENV = "REDUNDPOST_CACHE_DIR"


def cache_folder(sub: str) -> Path | None:
    """``<cache root>/<sub>`` (created if missing), or None where no writable one exists."""
    env = os.environ.get(CACHE_ENV)
    if env:
        base = Path(env)
    elif os.environ.get("XDG_CACHE_HOME"):
        base = Path(os.environ["XDG_CACHE_HOME"]) / "redundpost"
    else:
        try:
            base = Path.home() / ".cache" / "redundpost"
        except RuntimeError:  # no home directory
            return None
    folder = base / sub
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return None
    return folder


def lark_cache_file(grammar: str, name: str) -> str | bool:
    """The ``cache=`` argument for ``Lark(grammar, ...)``: a file in the cache folder named after
    the grammar's text (a changed grammar is a new file; Lark also checks the grammar and options
    hash stored in the file and rebuilds on a mismatch or an unreadable file), or False (no cache)."""
    import lark

    folder = cache_folder(f"lark-{lark.__version__}")
    if folder is None:
        return False
    digest = hashlib.sha256(grammar.encode("utf-8")).hexdigest()[:16]
    return str(folder / f"{name}-{digest}.lark")
