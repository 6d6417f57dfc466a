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
import io
import os
import re
import shutil
import tempfile
from pathlib import Path
from collections.abc import Iterator
from typing import TextIO

from redundpost.errors import RedundpostError, UsageError


@contextlib.contextmanager
def folder_locks(targets: list[Path]) -> Iterator[None]:
    """Exclusive ``flock`` on the folders of ``targets`` (each once, by device and inode, in that
    order, so two runs never deadlock) while
    a run renames its outputs into place: two runs writing the same program and report commit
    one after the other, so a program is never paired with the other run's report."""
    fds: list[int] = []
    try:
        by_identity: dict[tuple[int, int], int] = {}  # one folder named two ways ("." and its path) is one lock
        for folder in sorted({str(Path(t).parent if str(Path(t).parent) else Path(".")) for t in targets}):
            try:
                fd = os.open(folder, os.O_RDONLY)
            except OSError:
                continue  # not there (made by the rename) or unreadable: nothing to lock
            fds.append(fd)
            st = os.fstat(fd)
            by_identity.setdefault((st.st_dev, st.st_ino), fd)
        for key in sorted(by_identity):  # the same order in every run, however it names the folders
            fcntl.flock(by_identity[key], fcntl.LOCK_EX)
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
    with :func:`os.replace` once it is complete, before closing the descriptor.

    The descriptor holds an exclusive ``flock`` on the file: it marks the file as being written
    by a live process (the kernel releases it when the process ends, however it ends), so
    :func:`remove_stale_temps` removes only what dead writers left. A file system without locks
    gives no mark (and no sweep)."""
    folder = target.parent if str(target.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    while True:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:  # a sweeper holds it between its lock and its unlink: it goes
                os.close(fd)
                continue
            except OSError:  # no locks on this file system
                break
            try:  # a sweeper may have removed it between mkstemp and our lock: then make another
                if os.stat(name).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        except BaseException:  # an error or a signal before the caller holds the file: remove it
            _close_and_remove(fd, name)
            raise
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.fchmod(fd, 0o666 & ~mask)
    except BaseException:
        _close_and_remove(fd, name)
        raise
    return fd, Path(name)


def _close_and_remove(fd: int, name: str) -> None:
    """Close ``fd`` (if still open) and unlink ``name`` (if still there); never raises."""
    with contextlib.suppress(OSError):
        os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)


class _NamedText(io.TextIOWrapper):
    """A UTF-8 text file whose write errors (a full disk, a quota) name ``target``: an OSError
    from a write carries no file name, and the message must say which output failed."""

    def __init__(self, raw: io.BufferedWriter, target: Path) -> None:
        super().__init__(raw, encoding="utf-8", newline="\n")
        self._target = str(target)

    def _named(self, err: OSError) -> OSError:
        return OSError(err.errno, err.strerror, self._target)

    def write(self, text: str) -> int:
        try:
            return super().write(text)
        except OSError as err:
            raise self._named(err) from None

    def writelines(self, lines) -> None:  # type: ignore[override]
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        try:
            super().flush()
        except OSError as err:
            raise self._named(err) from None

    def close(self) -> None:
        try:
            super().close()
        except OSError as err:
            raise self._named(err) from None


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
            self.fh = _NamedText(os.fdopen(fd, "wb"), self.target)

    def commit(self) -> None:
        """Rename the temporary file onto the target, or copy into the device or pipe the target
        is; an OSError names the target (a write error alone names no file)."""
        if self.stream:
            self.fh.seek(0)
            try:
                with open(self.real, "w", encoding="utf-8", newline="\n") as out:
                    shutil.copyfileobj(self.fh, out)
            except OSError as err:
                raise OSError(err.errno, err.strerror, str(self.target)) from None
            self.fh.close()
        else:
            assert self.tmp is not None
            self.fh.flush()
            os.replace(self.tmp, self.real)  # still open: its lock keeps sweepers off until here
            self.fh.close()

    def discard(self) -> None:
        with contextlib.suppress(OSError):  # closing flushes, and the disk may be the reason
            self.fh.close()
        if self.tmp is not None:
            self.tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def written(target: Path) -> Iterator[TextIO]:
    """One text output written whole or not at all: yields the handle of a :class:`PendingFile`
    for ``target``, committed when the block ends normally, discarded otherwise; an ``OSError``
    (permissions, a full disk) becomes a :class:`UsageError` naming ``target``."""
    out: PendingFile | None = None
    try:
        out = PendingFile(Path(target))
        yield out.fh
        out.commit()
    except OSError as err:
        if out is not None:
            out.discard()
        raise UsageError(f"{target}: cannot write: {err.strerror or err}") from None
    except BaseException:
        if out is not None:
            out.discard()
        raise


def remove_stale_temps(target: Path, siblings: bool = False) -> list[Path]:
    """Remove the temporary files :func:`temp_beside` made for ``target`` (``.NAME.XXXXXXXX.tmp``
    beside it) that a process killed mid-write (SIGKILL, a lost cluster worker) left behind;
    ``siblings``: also those of the files a dialect writes beside its program, named
    ``<stem>_...`` (krl's motion modules ``<stem>_001.src``).

    A file whose ``flock`` is held belongs to a live writer (another convert onto the same target,
    a cluster task still running) and is kept; so is every file on a file system without locks.
    Returns the removed paths; never raises (a folder that vanished or cannot be read, a symlink
    loop at ``target``: nothing removed there), as it runs on the way out of errors."""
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
            if (name == target.name or (siblings and name.startswith(target.stem + "_"))) and _unlink_if_dead(tmp):
                removed.append(tmp)
    except (OSError, RedundpostError):
        pass
    return removed


def _unlink_if_dead(tmp: Path) -> bool:
    """Unlink ``tmp`` if no live process holds its ``flock`` (taken while unlinking, so a writer
    that locks it later sees it gone: :func:`temp_beside`)."""
    try:
        fd = os.open(tmp, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # held by a live writer, or no locks here: keep it
        os.close(fd)
        return False
    try:
        os.unlink(tmp)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


_TEMP = re.compile(r"^\.(.+)\.[a-z0-9_]{8}\.tmp$")  # temp_beside's names (mkstemp: 8 of [a-z0-9_])
