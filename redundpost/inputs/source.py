"""Opening program files for reading: every reader of a program (G-code, joint program, header
and dialect detection, the tool-vector scan) opens it through :func:`open_source`.

A regular file is opened as it is, once per reader: a conversion reads its input once for the
rail plan (which needs the whole program ahead of the run) and once for the run; what the scans
of a file found (its dialect, its tool vectors) is kept per content (:func:`known`), so they read
it once per process.
A file that cannot be read twice (a pipe ``convert <(cat f.nc)``, a named FIFO, a character device
such as ``/dev/stdin``) is read exactly once, on its first open, into a private temporary regular
file, and every later open of the same path in this process reads that copy: the program is
parsed as a regular file with the same content would be, and a FIFO is never opened a second time
(its writer is gone: that open would wait forever). The copies are removed when the process
exits (:func:`discard_buffers`, also registered with :mod:`atexit`).

Line bound: a line is never held longer than :data:`MAX_LINE_BYTES` + 1 bytes before it is
decoded. The copy ends at the first line longer than that, after its first
``MAX_LINE_BYTES + 1`` bytes: every reader refuses the program at that line, having read at most
that much of it, and none reads past it, so the rest of the stream (``/dev/zero`` never ends) is
not read at all. :func:`bounded_lines` is the line reader for code that only looks at a few lines
(detection, headers).
"""

from __future__ import annotations

import atexit
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

MAX_LINE_BYTES = 1 << 20
"""Longest line accepted, bytes with its line end (1 MiB; CAM lines are under 200 bytes). A longer
line is an error naming its line, found after reading at most this many bytes of it, so a hostile
file (one 200 MB line, ``/dev/zero``) costs neither the memory nor the time of tokenising it."""

_COPY_BYTES = 1 << 20  # bytes read from a non-regular input per call while copying it

_buffers: dict[str, Path] = {}  # the path as given -> its private regular copy
_folder: Path | None = None  # the private folder of the copies
_owner = 0  # the process that made it (a forked child leaving must not remove the parent's copies)


def open_source(path: str | Path) -> BinaryIO:
    """``path`` opened for binary reading: the file itself when it is a regular file (or cannot be
    looked at: the open reports why), else its one-time copy (module docstring). Raises
    :class:`OSError` as :func:`open` does."""
    key = os.fspath(path)
    copy = _buffers.get(key)
    if copy is not None:
        return open(copy, "rb")  # noqa: SIM115 - the caller closes it
    try:
        mode = os.stat(key).st_mode
    except OSError:
        mode = stat.S_IFREG  # missing, a loop, no permission: the open below says which
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return open(key, "rb")  # noqa: SIM115 - the caller closes it (a folder: its open fails)
    _buffers[key] = _copy(key)
    return open(_buffers[key], "rb")  # noqa: SIM115


def _copy(key: str) -> Path:
    """Read the non-regular file ``key`` once into a private regular file, up to and including the
    first ``MAX_LINE_BYTES + 1`` bytes of its first over-long line (module docstring)."""
    global _folder, _owner
    if _folder is None or _owner != os.getpid():
        _folder, _owner = Path(tempfile.mkdtemp(prefix="redundpost-input.")), os.getpid()
    fd, name = tempfile.mkstemp(dir=_folder)
    target = Path(name)
    line = 0  # bytes of the current line copied so far (its line end included once seen)
    with os.fdopen(fd, "wb") as out, open(key, "rb", buffering=0) as src:
        while piece := src.read(_COPY_BYTES):
            pos = 0
            while pos < len(piece):
                nl = piece.find(b"\n", pos)
                end = len(piece) if nl < 0 else nl + 1  # this piece's part of the line
                if line + end - pos > MAX_LINE_BYTES:  # the readers refuse it: nothing after it counts
                    out.write(piece[pos:pos + MAX_LINE_BYTES + 1 - line])
                    return target
                out.write(piece[pos:end])
                line = 0 if nl >= 0 else line + end - pos
                pos = end
    return target


_facts: dict[tuple, Any] = {}  # (question, path, identity) -> answer, see known()


def identity(path: str | Path) -> tuple | None:
    """What names one content of ``path`` in this process: the regular file's device, inode, size
    and modification time in ns (its one-time copy's, for a non-regular input already read; None
    when it cannot be looked at, or is a non-regular input not read yet)."""
    key = os.fspath(path)
    target = _buffers.get(key, key)
    try:
        st = os.stat(target)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    return (key, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def known(question: str, path: str | Path, answer: Callable[[str | Path], Any]) -> Any:
    """``answer(path)``, computed once per content of ``path`` (:func:`identity`) and
    ``question``: a conversion's passes (the rail plan's, the run's, the check's) each ask which
    dialect the file is and whether it has tool vectors, and the scans behind those answers read
    the file; an edited file (another size or modification time) is asked again."""
    before = identity(path)
    if before is not None and (question, before) in _facts:
        return _facts[(question, before)]
    result = answer(path)
    after = identity(path)  # a non-regular input has its copy now
    if after is not None and (before is None or before == after):
        if len(_facts) > 256:  # a batch asks about every file: keep the memory bounded
            _facts.clear()
        _facts[(question, after)] = result
    return result


def bounded_lines(path: str | Path, count: int) -> Iterator[bytes]:
    """The first ``count`` lines of ``path`` as bytes, each cut to ``MAX_LINE_BYTES + 1`` bytes
    (a reader refuses a longer one; a look at the head need not hold it whole), ending at the
    first line that long. :class:`OSError` as :func:`open_source`."""
    with open_source(path) as fh:
        for _ in range(count):
            raw = fh.readline(MAX_LINE_BYTES + 1)
            if not raw:
                return
            yield raw
            if len(raw) > MAX_LINE_BYTES:
                return


def discard_buffers() -> None:
    """Remove the copies of non-regular inputs (at exit; tests call it between runs)."""
    global _folder
    _buffers.clear()
    _facts.clear()
    if _folder is not None and _owner == os.getpid():
        shutil.rmtree(_folder, ignore_errors=True)
    _folder = None


atexit.register(discard_buffers)
