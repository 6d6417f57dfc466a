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


def package_digest(name: str) -> str:
    """A digest of the installed package ``name``'s ``__init__`` file (where its version is), found
    without importing it; "" where it is not installed. Names cache entries computed with it."""
    import importlib.util

    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return ""
    if spec is None or not spec.origin:
        return ""
    try:
        return hashlib.sha256(Path(spec.origin).read_bytes()).hexdigest()[:16]
    except OSError:
        return ""


def load_bytes(sub: str, name: str) -> bytes | None:
    """The bytes stored as ``<cache root>/<sub>/<name>``, or None (none, or unreadable)."""
    folder = cache_folder(sub)
    if folder is None:
        return None
    try:
        return (folder / name).read_bytes()
    except OSError:
        return None


def store_bytes(sub: str, name: str, data: bytes) -> None:
    """Store ``data`` as ``<cache root>/<sub>/<name>``, whole (a temporary file renamed); nothing
    where no cache folder is writable."""
    folder = cache_folder(sub)
    if folder is None:
        return
    tmp = None
    try:
        with tempfile.NamedTemporaryFile("wb", dir=folder, delete=False, suffix=".tmp") as f:
            tmp = f.name
            f.write(data)
        os.replace(tmp, folder / name)
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def load_entry(sub: str, name: str) -> object:
    """The JSON value stored as ``<cache root>/<sub>/<name>``, or None (none, unreadable or damaged)."""
    import json

    data = load_bytes(sub, name)
    if data is None:
        return None
    try:
        return json.loads(data.decode("utf-8"))
    except ValueError:  # UnicodeDecodeError too
        return None


def store_entry(sub: str, name: str, value: object) -> None:
    """Store ``value`` as JSON in ``<cache root>/<sub>/<name>`` (:func:`store_bytes`)."""
    import json

    store_bytes(sub, name, json.dumps(value).encode("utf-8"))
