"""Command line: argument handling and exit codes only; the work is done by the Python API.

Every :class:`~redundpost.errors.RedundpostError` becomes one line on stderr and its exit code,
never a traceback.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

import click

from . import __version__
from .errors import RedundpostError


def report_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Run a command body; turn redundpost errors into ``redundpost: <message>`` and an exit code."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except RedundpostError as err:
            click.echo(f"redundpost: error: {err}", err=True)
            sys.exit(err.exit_code)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="redundpost")
def main() -> None:
    """Post-process 6-axis Cartesian G-code for robots with a redundant rail axis."""


if __name__ == "__main__":  # pragma: no cover
    main()
