"""Output files that appear only when complete: a temporary file beside the target, then a rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def temp_beside(target: Path) -> tuple[int, Path]:
    """Create a temporary file in ``target``'s folder (made if missing) with the permissions a
    plain ``open`` would give (0666 less the umask; mkstemp's own 0600 would hide outputs from
    the cell's other users). Returns the open descriptor and the path; rename it onto ``target``
    with :func:`os.replace` once it is complete."""
    folder = target.parent if str(target.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    mask = os.umask(0)
    os.umask(mask)
    os.fchmod(fd, 0o666 & ~mask)
    return fd, Path(name)
