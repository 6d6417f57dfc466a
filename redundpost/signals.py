"""Signals end a run cleanly: SIGINT (Ctrl-C), SIGTERM (a killed job, a CI timeout) and SIGHUP (a
dropped ssh connection) unwind the program like an exception, so every temporary output is
removed on the way out, worker processes are ended, and the process exits with ``128 + signal``
(130, 143, 129; never 1, which means "the verdict failed").

Contract:

- :func:`install` (the CLI's entry) sets the handlers; they raise :class:`Terminated`, a
  ``BaseException`` (like ``KeyboardInterrupt``), so ``except Exception`` blocks do not swallow it.
- An exception raised while C code runs a Python callback (a C library calling back into Python,
  e.g. ctypes converting a kernel's arguments: redundpost.native re-raises that one) can be swallowed
  there, so the handler re-arms itself on SIGALRM and raises again every second until
  the unwinding takes. Cleanup code calls :func:`unwinding` first: that cancels the re-arm and
  from then on further signals are ignored, so the cleanup itself is never interrupted.
- The CLI's top level turns :class:`Terminated` (and ``KeyboardInterrupt``) into one line on stderr
  and the exit code :func:`exit_code`.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from typing import Any

HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_REARM_S = 1.0

_state = {"signum": 0, "acknowledged": False}


class Terminated(BaseException):
    """The run was ended by a signal (``signum``)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum

    def __str__(self) -> str:
        return f"ended by {signal.Signals(self.signum).name}"


def exit_code(signum: int) -> int:
    """The shell's convention: 128 + the signal number (SIGINT 130, SIGTERM 143, SIGHUP 129)."""
    return 128 + signum


def install() -> None:
    """Handlers for SIGINT, SIGTERM and SIGHUP (main thread only; a no-op elsewhere), and the
    unraisable hook that keeps a swallowed :class:`Terminated` quiet (:func:`_unraisable`)."""
    _state.update(signum=0, acknowledged=False)
    if sys.unraisablehook is not _unraisable:
        _previous_unraisable[0] = sys.unraisablehook
        sys.unraisablehook = _unraisable
    try:
        for sig in HANDLED:
            signal.signal(sig, _handler)
    except ValueError:  # not the main thread
        pass


def _handler(signum: int, frame: Any) -> None:
    if signum == signal.SIGALRM:
        signum = _state["signum"]
        if not signum:
            return
    elif _state["signum"]:
        # already ending (a Ctrl-C reaches a batch's workers and then its SIGTERM follows): a second
        # raise could land before the cleanup's unwinding() and skip it; the SIGALRM re-arm still
        # raises again where the first raise was swallowed
        return
    if _state["acknowledged"]:
        return  # cleanup is under way: let it finish
    if not _state["signum"]:
        _state["signum"] = signum
    signal.signal(signal.SIGALRM, _handler)
    signal.setitimer(signal.ITIMER_REAL, _REARM_S)
    raise Terminated(_state["signum"])


_previous_unraisable = [sys.__unraisablehook__]


def _unraisable(info: Any) -> None:
    """A :class:`Terminated` raised where Python cannot propagate it (a generator's ``finally``
    run by the garbage collector while the run unwinds, a ``__del__``) is dropped without the
    "Exception ignored" traceback: the SIGALRM re-arm raises it again where it can propagate.
    Everything else goes to the previous hook."""
    if isinstance(info.exc_value, (Terminated, KeyboardInterrupt)):
        return
    _previous_unraisable[0](info)


def unwinding() -> None:
    """Cleanup has begun: cancel the SIGALRM re-arm and ignore further signals (when a signal is
    being handled at all; otherwise nothing happens)."""
    if _state["signum"]:
        _state["acknowledged"] = True
        try:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
        except ValueError:
            pass


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back for the block (a commit of several renames, a temp file
    made and registered), and the SIGALRM of the re-arm too; a signal that came meanwhile is
    delivered when the block ends."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED + (signal.SIGALRM,))
    except (ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def pending() -> int:
    """The signal that ended the run (0: none)."""
    return int(_state["signum"])


def reset_in_child() -> None:
    """In a forked worker: forget the parent's state, keep the handlers."""
    _state.update(signum=0, acknowledged=False)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
    except ValueError:
        pass
