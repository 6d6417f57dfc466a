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


# --- redundpost check (G-code front end, issue 3) ------------------------------------------------


@main.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=True, path_type=str))
@report_errors
def check_command(files: tuple[str, ...]) -> None:
    """Parse and interpret FILE... without converting; one summary line (or error) per file.

    Exit 0 when every file is valid, 2 otherwise. Warnings go to stderr.
    """
    from .check import check_file

    failed = False
    for path in files:
        try:
            summary = check_file(path, warn=lambda text: click.echo(f"redundpost: warning: {text}", err=True))
        except RedundpostError as err:
            click.echo(f"redundpost: error: {err}", err=True)
            failed = True
            continue
        click.echo(summary.line())
    if failed:
        sys.exit(2)


if __name__ == "__main__":  # pragma: no cover
    main()


# --- machine -----------------------------------------------------------------------------------

MACHINE_HELP = "Built-in machine name or path to a machine TOML file."


@main.group()
def machine() -> None:
    """Inspect machine descriptions (URDF + TOML)."""


@machine.command("list")
@report_errors
def machine_list() -> None:
    """List the built-in machines."""
    from .machine import builtin_machines

    for name in builtin_machines():
        click.echo(name)


@machine.command("show")
@click.argument("spec", required=False, default="kr500-rail", metavar="[NAME|PATH]")
@report_errors
def machine_show(spec: str) -> None:
    """Print axes, limits, speeds, IPO clock, gains and the TCP pose at home."""
    from .machine import load_machine
    from .machine_text import describe

    click.echo(describe(load_machine(spec)))
