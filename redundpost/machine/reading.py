"""Reading the machine's own files: a regular file of bounded size, never a FIFO or a device
(:func:`read_regular_file`), and the C++ URDF parser's stderr kept quiet (:class:`stderr_silenced`).
Below the machine model, the cell and the collision model, which all read files."""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

from redundpost.errors import MachineError


def read_regular_file(path: Path, limit: int, what: str, file: str, prefix: str = "") -> bytes:
    """The bytes of ``path``, refusing anything but a regular file of at most ``limit`` bytes with one
    :class:`MachineError` naming ``file``: a FIFO, a device (``/dev/zero``, ``/dev/urandom``), a
    folder or a socket would block forever or never end. Opened non-blocking, so opening a FIFO
    does not wait for a writer; size checked before reading and again while reading (a growing file)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as err:
        raise MachineError(f"{prefix}cannot read {what} {path}: {err.strerror or err}", file) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise MachineError(f"{prefix}{what} {path} is not a regular file", file)
        if st.st_size > limit:
            raise MachineError(f"{prefix}{what} {path} is {st.st_size:,} bytes, more than the limit of {limit:,}", file)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(limit + 1)
    except OSError as err:
        raise MachineError(f"{prefix}cannot read {what} {path}: {err.strerror or err}", file) from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise MachineError(f"{prefix}{what} {path} is more than the limit of {limit:,} bytes", file)
    return data


class stderr_silenced:
    """Point the process's file descriptor 2 at /dev/null for the block (urdfdom's C++ parser prints
    ``at line ... in /project/urdfdom/...`` there before raising; our own error says what is wrong)."""

    def __enter__(self) -> None:
        self.saved = None
        try:
            sys.stderr.flush()
        except (AttributeError, ValueError, OSError):
            pass
        try:
            self.saved = os.dup(2)
            devnull = os.open(os.devnull, os.O_WRONLY)
        except OSError:  # no fd 2 to redirect (or no /dev/null): leave stderr as it is
            if self.saved is not None:
                os.close(self.saved)
                self.saved = None
            return
        try:
            os.dup2(devnull, 2)
        finally:
            os.close(devnull)

    def __exit__(self, *exc: object) -> None:
        if self.saved is not None:
            try:
                os.dup2(self.saved, 2)
            finally:
                os.close(self.saved)
