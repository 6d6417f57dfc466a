"""Output files that appear only when complete: a temporary file beside the target, then a rename.

A target that is a symlink is written through (the file it points to is replaced, the link kept);
a target that exists but is not a regular file (``/dev/null``, a FIFO, a terminal) cannot be
renamed onto, so its content is staged in an anonymous temporary file and copied into it on
commit: it still receives nothing from a failed run.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import re
import shutil
import tempfile
from pathlib import Path
from collections.abc import Iterator
from typing import TextIO

from redundpost.errors import RedundpostError


@contextlib.contextmanager
def folder_locks(targets: list[Path]) -> Iterator[None]:
    """Exclusive ``flock`` on the folders of ``targets`` (sorted, so two runs never deadlock) while
    a run renames its outputs into place: two runs writing the same program and report commit
    one after the other, so a program is never paired with the other run's report."""
    fds: list[int] = []
    try:
        for folder in sorted({str(Path(t).parent if str(Path(t).parent) else Path(".")) for t in targets}):
            try:
                fd = os.open(folder, os.O_RDONLY)
            except OSError:
                continue  # not there (made by the rename) or unreadable: nothing to lock
            fds.append(fd)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        for fd in fds:
            os.close(fd)


def resolve(path: str | Path) -> Path:
    """``Path(path).resolve()``, a symlink loop being a :class:`RedundpostError` naming ``path``
    (pathlib raises RuntimeError or OSError ELOOP for it)."""
    try:
        return Path(path).resolve(strict=False)
    except (RuntimeError, OSError) as err:
        raise RedundpostError(f"{path}: cannot use: a symlink loop "
                              f"({getattr(err, 'strerror', None) or err})") from None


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


class PendingFile:
    """A text output being written; it becomes ``target`` on :meth:`commit`, nothing on :meth:`discard`."""

    def __init__(self, target: Path) -> None:
        self.target = Path(target)
        self.real = resolve(self.target) if self.target.is_symlink() else self.target
        self.stream = self.real.exists() and not self.real.is_file()
        self.tmp: Path | None = None
        if self.stream:
            self.fh: TextIO = tempfile.TemporaryFile("w+", encoding="utf-8", newline="\n")
        else:
            fd, self.tmp = temp_beside(self.real)
            self.fh = os.fdopen(fd, "w", encoding="utf-8", newline="\n")

    def commit(self) -> None:
        if self.stream:
            self.fh.seek(0)
            with open(self.real, "w", encoding="utf-8", newline="\n") as out:
                shutil.copyfileobj(self.fh, out)
            self.fh.close()
        else:
            self.fh.close()
            assert self.tmp is not None
            os.replace(self.tmp, self.real)

    def discard(self) -> None:
        self.fh.close()
        if self.tmp is not None:
            self.tmp.unlink(missing_ok=True)


def remove_stale_temps(target: Path, siblings: bool = False) -> list[Path]:
    """Remove the temporary files :func:`temp_beside` made for ``target`` (``.NAME.XXXXXXXX.tmp``
    beside it) that a process killed mid-write (SIGKILL, a lost cluster worker) left behind;
    ``siblings``: also those of the files a dialect writes beside its program, named
    ``<stem>_...`` (krl's motion modules ``<stem>_001.src``).

    Only for a caller that knows no writer of ``target`` is still running (batch, after its last
    task). Returns the removed paths; never raises (a folder that vanished or cannot be read, a
    symlink loop at ``target``: nothing removed there), as it runs on the way out of errors."""
    removed: list[Path] = []
    try:
        target = Path(target)
        target = resolve(target) if target.is_symlink() else target  # PendingFile writes beside the real file
        folder = target.parent if str(target.parent) else Path(".")
        if not folder.is_dir():
            return removed
        for tmp in folder.glob(f".{glob.escape(target.stem if siblings else target.name)}*.tmp"):
            m = _TEMP.match(tmp.name)
            if m is None or not tmp.is_file():
                continue
            name = m.group(1)
            if name == target.name or (siblings and name.startswith(target.stem + "_")):
                tmp.unlink(missing_ok=True)
                removed.append(tmp)
    except (OSError, RedundpostError):
        pass
    return removed


_TEMP = re.compile(r"^\.(.+)\.[a-z0-9_]{8}\.tmp$")  # temp_beside's names (mkstemp: 8 of [a-z0-9_])
