"""One exception family for everything redundpost refuses or cannot do.

Every error a user can cause carries where it happened. ``str(err)`` is the one-line message the
CLI prints (``FILE:LINE:COL: what is wrong``); the CLI maps :attr:`RedundpostError.exit_code` to the
process exit code and never shows a traceback for these.
"""

from __future__ import annotations


class RedundpostError(Exception):
    """Base of all errors redundpost raises on purpose. ``exit_code`` is what the CLI returns."""

    exit_code = 2

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class InputError(RedundpostError):
    """Bad input text at a known place: ``FILE:LINE:COL: message`` (line and column 1-based)."""

    def __init__(self, message: str, file: str = "<input>", line: int = 0, column: int = 0) -> None:
        super().__init__(message)
        self.file = file
        self.line = line
        self.column = column

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}: {self.message}"


class GcodeError(InputError):
    """The G-code program is malformed or uses something redundpost does not implement."""


class MachineError(RedundpostError):
    """A machine description (TOML or URDF) is missing, malformed or inconsistent."""

    def __init__(self, message: str, file: str = "<machine>") -> None:
        super().__init__(message)
        self.file = file

    def __str__(self) -> str:
        return f"{self.file}: {self.message}"


class StdoutClosed(RedundpostError):
    """Whoever read stdout went away (EPIPE: ``redundpost machine show | head -1``): the CLI exits
    without a message, with the shell's code of a process ended by SIGPIPE, as other command-line
    tools do."""

    exit_code = 141

    def __init__(self) -> None:
        super().__init__("stdout: its reader went away")


class UsageError(RedundpostError):
    """An option value is out of range (gains outside the stability bound, bad tolerance, ...)."""


class WorkerError(RedundpostError):
    """A worker process of a parallel run died (killed from outside, out of memory)."""

    exit_code = 1


class SolverError(RedundpostError):
    """The CLIK run cannot go on: joint/rail limit or speed violated, divergence, unreachable pose.

    ``line`` is the source block line, ``t`` the IPO time in s at which it happened.
    """

    exit_code = 1

    def __init__(self, message: str, line: int = 0, t: float = 0.0, file: str = "<input>") -> None:
        super().__init__(message)
        self.line = line
        self.t = t
        self.file = file

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: t={self.t:.3f} s: {self.message}"


class ClusterError(RedundpostError):
    """``--scheduler``: Dask is not installed, the scheduler cannot be reached or has no workers,
    a worker runs another redundpost version, or the scheduler was lost during the run."""
