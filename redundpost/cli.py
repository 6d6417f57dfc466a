"""Command line: argument handling and exit codes only; the work is done by the Python API.

Every :class:`~redundpost.errors.RedundpostError` becomes one line on stderr and its exit code,
never a traceback.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
from pathlib import Path
from collections.abc import Callable
from typing import Any

import click

from redundpost import __version__, signals
from redundpost.errors import RedundpostError, StdoutClosed


def echo(text: str) -> None:
    """``text`` and a line end on stdout, flushed. A stdout that cannot take it is an error line,
    not a traceback: its reader gone (EPIPE, ``| head -1``) is :class:`StdoutClosed` (a quiet exit),
    anything else (``> /dev/full``: no space) an error naming stdout. Either way stdout is pointed
    at /dev/null, so the interpreter's last flush of what is still buffered cannot fail again."""
    try:
        click.echo(text)
    except OSError as err:
        _stdout_to_devnull()
        if isinstance(err, BrokenPipeError):
            raise StdoutClosed() from None
        raise RedundpostError(f"stdout: cannot write: {err.strerror or err}") from None


def _stdout_to_devnull() -> None:
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError):
        pass


def report_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Run a command body; turn redundpost errors into ``redundpost: <message>`` and an exit code
    (:class:`StdoutClosed`: no message, as other command-line tools whose reader went away)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except StdoutClosed as err:
            _stdout_to_devnull()
            sys.exit(err.exit_code)
        except RedundpostError as err:
            click.echo(f"redundpost: error: {err}", err=True)
            sys.exit(err.exit_code)
        except (signals.Terminated, KeyboardInterrupt) as err:
            signals.unwinding()
            signum = err.signum if isinstance(err, signals.Terminated) else signal.SIGINT
            click.echo(f"redundpost: interrupted: ended by {signal.Signals(signum).name} (outputs of "
                       "unfinished runs removed)", err=True)
            _exit_now_if_threads_would_block(signals.exit_code(signum))
            sys.exit(signals.exit_code(signum))

    return wrapper


def _exit_now_if_threads_would_block(code: int) -> None:
    """Exit at once when a thread other than the main one is still alive after a signal.

    The cleanup is done by now (temporary files removed, workers ended). What can remain is a
    process pool's manager thread: some Python 3.11 releases (Debian's 3.11.2 among them) leave it
    waiting for the workers that were just ended, and interpreter exit joins it forever (measured:
    batch -j 2 + SIGTERM never exited). ``os._exit`` after flushing skips only that join."""
    import threading

    if any(t is not threading.main_thread() and t.is_alive() and not t.daemon for t in threading.enumerate()):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="redundpost")
def main() -> None:
    """Post-process 6-axis Cartesian G-code for robots with a redundant rail axis."""
    signals.install()  # SIGINT, SIGTERM, SIGHUP unwind: temp files go, exit 130 / 143 / 129


# --- redundpost check (the G-code front end alone) ----------------------------------------------


def input_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--input-dialect``, ``--start-from-home``, ``--ijk-tool-vector``, ``--block-delete`` (convert, batch,
    check, tune, verify)."""
    opts = [
        click.option("--input-dialect", "input_dialect", type=click.Choice(["auto", "rs274", "kukacnc", "apt", "clsf"]),
                     default="auto", show_default=True,
                     help="Input dialect; auto: KUKA.CNC when the program has # directives, NX CLSF when it "
                          "has a TOOL PATH/ header, APT when it has APT statements (GOTO/...), else RS274/NGC."),
        click.option("--start-from-home", is_flag=True,
                     help="Take the words the first positioning block leaves out from the machine's home TCP pose."),
        click.option("--ijk-tool-vector", "ijk_tool_vector", is_flag=True,
                     help="RS274: I J K in G0/G1 blocks are the tool vector (tip to spindle), not arc centres; "
                          "the spin is free. G2/G3 then need the R form."),
        click.option("--block-delete", "block_delete", type=click.Choice(["on", "off"]), default="off",
                     show_default=True, callback=lambda _ctx, _param, value: value == "on",
                     help="The block delete switch: on skips the blocks that start with '/', as a controller "
                          "with the switch on does; off runs them (with a warning)."),
    ]
    for opt in reversed(opts):
        func = opt(func)
    return func


def cell_option(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--cell FILE``: the obstacles and the clearance to keep (convert, batch, verify, tune)."""
    return click.option("--cell", "cell", default=None, metavar="CELL.toml",
                        type=click.Path(dir_okay=False, path_type=str),
                        help="Cell file: obstacles and min_clearance_mm, checked on every sample with the "
                             "machine's self-collision (default: the machine's [cell] table).")(func)


def frame_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--tool`` and ``--base``: the machine's tool and base frames for one run."""
    opts = [
        click.option("--tool", default=None, metavar="X,Y,Z,A,B,C",
                     help="TCP in the machine's flange frame (mm, KUKA ABC deg), instead of the machine's tool."),
        click.option("--base", default=None, metavar="X,Y,Z,A,B,C",
                     help="Program frame in the URDF's root link (mm, KUKA ABC deg), instead of the machine's base."),
    ]
    for opt in reversed(opts):
        func = opt(func)
    return func


@main.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=True, path_type=str))
@click.option("--machine", "machine_spec", default="kr500-rail", show_default=True, metavar="NAME|PATH",
              help="Machine for --start-from-home, joint moves (#MCS) and the time law of the planned duration.")
@click.option("--ipo", "ipo_s", type=float, default=None, metavar="SECONDS",
              help="IPO clock in s (default: the machine's).")
@input_options
@frame_options
@report_errors
def check_command(files: tuple[str, ...], machine_spec: str, ipo_s: float | None, input_dialect: str,
                  start_from_home: bool, ijk_tool_vector: bool, tool: str | None, base: str | None,
                  block_delete: bool = False) -> None:
    """Parse and interpret FILE... without converting; one summary line (or error) per file,
    with the planned duration (the machine's time law, not sampled).

    Exit 0 when every file is valid, 2 otherwise. Warnings go to stderr (also a planned duration
    or sample count over convert's default limits).
    """
    from redundpost.jobs.check import check_file
    from redundpost.machine.joints import MachineJoints
    from redundpost.machine.model import load_machine
    from redundpost.path.budget import MAX_DURATION_S, MAX_SAMPLES
    from redundpost.path.sampler import JointTiming
    from redundpost.path.timelaw import TimeLaw

    if ipo_s is not None and not (0 < ipo_s < 10):
        from redundpost.errors import UsageError
        raise UsageError(f"--ipo must be a positive number of seconds below 10, got {ipo_s:g}")
    m = load_machine(machine_spec, tool, base)
    law, timing = TimeLaw.from_machine(m, ipo_s), JointTiming.from_machine(m)
    joints = MachineJoints(m)
    initial = joints.pose(joints.home()) if start_from_home else None
    failed = False
    for path in files:
        try:
            summary = check_file(path, warn=lambda text: click.echo(f"redundpost: warning: {text}", err=True),
                                 dialect=input_dialect, joints=joints, initial=initial, law=law,
                                 joint_timing=timing, ijk_tool_vector=ijk_tool_vector,
                                 slow_feed=(m.defaults.limits.block_warn_s, m.defaults.limits.feed_warn), block_delete=block_delete)
        except RedundpostError as err:
            click.echo(f"redundpost: error: {err}", err=True)
            failed = True
            continue
        echo(summary.line())
        plan = summary.plan
        if plan is not None and (plan.duration_s > MAX_DURATION_S or plan.samples > MAX_SAMPLES):
            click.echo(f"redundpost: warning: {path}: convert refuses this program by default (planned "
                       f"{plan.duration_s:.6g} s, {plan.samples:,} IPO samples; limits {MAX_DURATION_S:g} s, "
                       f"{MAX_SAMPLES:,}); longest block: line {plan.longest_line}", err=True)
    if failed:
        sys.exit(2)


# --- machine -----------------------------------------------------------------------------------

MACHINE_HELP = "Built-in machine name or path to a machine TOML file."


@main.group()
def machine() -> None:
    """Inspect machine descriptions (URDF + TOML)."""


@machine.command("list")
@report_errors
def machine_list() -> None:
    """List the built-in machines."""
    from redundpost.machine.model import builtin_machines

    for name in builtin_machines():
        echo(name)


@machine.command("show")
@click.argument("spec", required=False, default="kr500-rail", metavar="[NAME|PATH]")
@report_errors
def machine_show(spec: str) -> None:
    """Print axes, limits, speeds, IPO clock, gains and the TCP pose at home."""
    from redundpost.machine.model import load_machine
    from redundpost.machine.describe import describe

    echo(describe(load_machine(spec)))


@machine.group("export")
def machine_export() -> None:
    """Write a controller configuration for a machine."""


@machine_export.command("linuxcnc")
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path), metavar="DIR")
@click.option("--machine", "machine_spec", default="kr500-rail", show_default=True, metavar="NAME|PATH",
              help=MACHINE_HELP)
@report_errors
def machine_export_linuxcnc(folder: Path, machine_spec: str) -> None:
    """Write a LinuxCNC 2.9 configuration (INI, HAL, tool table, headless driver) into DIR.

    trivkins with the machine's letters, joint and axis limits, speeds and accelerations from the
    machine TOML. Run a linuxcnc-dialect program in it headless (as a non-root user):
    RP_PROGRAM=/abs/prog.ngc linuxcnc DIR/NAME.ini
    """
    from redundpost.dialects.linuxcnc import export_config
    from redundpost.machine.model import load_machine

    for path in export_config(load_machine(machine_spec), folder):
        echo(f"wrote {path}")


# --- redundpost convert / batch ----------------------------------------------------------------


def path_tol_options(what: str) -> list[Callable[..., Any]]:
    """The verdict's tolerances, shared by convert, batch and verify (default: the machine's)."""
    return [
        click.option("--path-tol", "path_tol_mm", type=float, default=None, metavar="MM",
                     help=f"Largest allowed position deviation of the {what} from the programmed path "
                          "(default: the machine's, 0.01 for the built-in machines)."),
        click.option("--path-tol-deg", "path_tol_deg", type=float, default=None, metavar="DEG",
                     help=f"Largest allowed orientation deviation of the {what} (default: the machine's, 0.01)."),
    ]


def apply_options(opts: list[Callable[..., Any]]) -> Callable[..., Any]:
    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        for opt in reversed(opts):
            func = opt(func)
        return func
    return decorate


def time_law_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The S-curve switches of ``convert``, ``batch`` and ``tune``."""
    return apply_options([
        click.option("--s-curve", "s_curve", is_flag=True,
                     help="Jerk-limited (S-curve) path acceleration with the machine's [path] jerk_mm_s3 "
                          "(default 20000 mm/s^3) instead of trapezoids."),
        click.option("--path-jerk", "path_jerk_mm_s3", type=float, default=None, metavar="MM/S3",
                     help="S-curve with this path jerk in mm/s^3 (implies --s-curve)."),
    ])(func)


FREE_SPIN = click.option(
    "--free-spin", is_flag=True,
    help="Treat the spin about the tool axis as free: only the tool axis of A B C is followed, the redundancy "
         "resolves rail and spin (the orientation error form axis; in a run file or machine file: "
         "[clik] orientation_error = \"axis\").")

SPIN_START = click.option(
    "--spin-start", "spin_start_deg", type=float, default=None, metavar="DEG",
    help="Free spin: the start posture's spin about the tool axis, deg from the program's start orientation "
         "(default: where the start solve puts it).")


def convert_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Options shared by ``convert`` and ``batch``."""
    opts = [
        click.option("--machine", "machine_spec", default="kr500-rail", show_default=True, metavar="NAME|PATH",
                     help=MACHINE_HELP),
        click.option("--ipo", "ipo_s", type=float, default=None, metavar="SECONDS",
                     help="IPO clock in s (default: the machine's, 0.004 for kr500-rail)."),
        click.option("--gains", default=None, metavar="PRESET|K6",
                     help="empiric, paper, or KX,KY,KZ,KPHI,KTHETA,KPSI in 1/s (default: the machine's)."),
        click.option("--orientation-error", type=click.Choice(["rotvec", "rpy"]), default=None,
                     help="Orientation error form of the 6-D task (default: the machine's; rotvec for "
                          "kr500-rail); --free-spin for the 5-D task of position and tool axis."),
        FREE_SPIN,
        SPIN_START,
        click.option("--exact-tol", "exact_tol_mm", type=float, default=None, metavar="MM",
                     help="Exact mode: corrector iterations until the pose error is below MM "
                          "(orientation: the same number in mrad)."),
        click.option("--time-law", "time_law", type=click.Choice(["trapezoid", "optimal"]), default=None,
                     help="optimal (the default: the joint path solved once, then timed in least time "
                          "within the feeds and every axis' speed, acceleration and, with --s-curve, jerk) or "
                          "trapezoid (the feed plan's blocks, the feed held back where an axis cannot follow); "
                          "in a run or machine file: [path] time_law."),
        click.option("--rail", default=None, metavar="auto|plan|fixed=MM|offset=MM|deadband=MM",
                     help="Who places the rail: plan (planned for the whole program first: least travel "
                          "through the rail positions the arm reaches from; the default, falling back to auto "
                          "where no plan can be made or its run fails the verdict, as the report's rail "
                          "strategy says; given explicitly, no fallback), auto (CLIK with the null-space "
                          "objectives), fixed=MM (the rail holds MM), offset=MM (the rail follows the tool at MM), "
                          "deadband=MM (the rail stands still while the arm stays within +-MM of its "
                          "preferred posture)."),
        click.option("--allow-limits", is_flag=True,
                     help="Report joint position limit violations instead of stopping (speeds and "
                          "accelerations are kept within the limits by holding the feed back)."),
        click.option("--dialect", default=None, metavar="NAME",
                     help="Output dialect: rs274-named, linuxcnc, krl (default: the machine's, rs274-named "
                          "for kr500-rail)."),
        click.option("--every", type=click.IntRange(min=1, max=10**9), default=None, metavar="N",
                     help="One block per N IPO samples (block ends always kept; default: the dialect's "
                          "density, every sample for rs274-named)."),
        click.option("--chord-tol", "chord_tol_mm", type=float, default=None, metavar="MM",
                     help="Drop blocks while joint-linear interpolation stays within MM of the path "
                          "(default for linuxcnc and krl: half of --path-tol)."),
        click.option("--min-block", "min_block_s", type=float, default=None, metavar="SECONDS",
                     help="Merge blocks shorter than this where the path tolerance allows (default: the "
                          "machine's [output] min_block_s, else the dialect's: linuxcnc 0.003, krl 0.024, rs274-named 0)."),
        *path_tol_options("emitted program"),
        click.option("--max-duration", "max_duration_s", type=float, default=None, metavar="SECONDS",
                     help="Refuse programs planned longer than this (default 86400 = 24 h; 0: no limit)."),
        click.option("--max-blocks", "max_blocks", type=click.IntRange(min=0, max=10**15), default=None, metavar="N",
                     help="Refuse programs of more IPO samples (blocks) than N (default 25000000; 0: no limit)."),
        click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary."),
        click.option("--config", "run_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
                     metavar="RUN.toml",
                     help="Take the settings from a run file (the machine file's tables: [machine] name, "
                          "[clik] rail, [output] dialect, ...; README \"Run files\"); options given here override it."),
    ]
    return cell_option(time_law_options(frame_options(input_options(apply_options(opts)(func)))))


def _options(machine_spec: str, run_file: Path | None = None, **kw: Any):  # -> ConvertSettings
    from redundpost.jobs.convert import ConvertSettings
    from redundpost.jobs.options import read_run_file

    kw.pop("quiet", None)
    kw["machine_spec"] = machine_spec
    if run_file is not None:
        ctx = click.get_current_context()
        for name, value in read_run_file(run_file).items():
            if ctx.get_parameter_source(name) in (None, click.core.ParameterSource.DEFAULT):
                kw[name] = value
    return ConvertSettings.build(kw.pop("machine_spec"), **kw)


def _summary(result: Any) -> str:
    """The short run summary convert prints on stderr."""
    r = result.report
    em, err, rail, motion = r["emitted"], r["error"], r["rail_mm"], r["rail"]
    target = "stdout" if result.output is None else str(result.output)
    tol = r["verdict"]
    verdict = "OK" if result.ok else "FAIL: " + "; ".join(result.problems)
    if not r["samples"]:  # a program without motion: its events only
        return f"{result.source} -> {target}: no motion (0 IPO samples, 0 blocks): the events only: {verdict}"
    return "\n".join([
        f"{result.source} -> {target}: {r['samples']} IPO samples ({r['duration_s']:.2f} s), {em['blocks']} blocks",
        f"  rail {motion['strategy']}: {rail['min']:.1f} .. {rail['max']:.1f} mm, travel {motion['travel_mm']:.1f} mm, "
        f"{motion['reversals']} reversals, moving {100 * motion['moving_fraction']:.0f} % of the time",
        _feed_line(r.get("feed_limited")) if "time_law" not in r else _law_line(r["time_law"]),
        f"  CLIK error max "
        f"{err['position_mm']['max']:.2g} mm / {err['orientation_deg']['max']:.2g} deg; Lyapunov "
        f"{'stable' if r['lyapunov']['stable'] else 'NOT stable'}",
        f"  emitted program deviation max {em['position_dev_mm_max']:.2g} mm / {em['orientation_dev_deg_max']:.2g} deg"
        f" (tolerance {tol['path_tol_mm']:g} mm / {tol['path_tol_deg']:g} deg): {verdict}",
    ] + _spin_line(r) + _start_line(r) + ([f"  {result.status.line()}"] if result.status is not None else []))


def _spin_line(report: dict[str, Any]) -> list[str]:
    """A free-spin run: the spin range used about the tool axis and where it started."""
    spin = report.get("free_spin")
    if spin is None:
        return []
    how = "--spin-start" if spin["spin_start"] == "--spin-start" else "the start solve's"
    return [f"  free spin: {spin['spin_deg']['min']:.1f} .. {spin['spin_deg']['max']:.1f} deg about the tool axis "
            f"(start {spin['spin_start_deg']:.1f} deg, {how}), tool axis error max {spin['tool_axis_deg']['max']:.2g} deg"]


def _start_line(report: dict[str, Any]) -> list[str]:
    """With --start-from-home: which words of the first positioning block came from the home pose."""
    start = report.get("start_from_home")
    if start is None:
        return []
    filled = " ".join(start["filled"]) or "none"
    return [f"  start from home: line {start['line']}: {filled} taken from the machine's home pose"]


def _law_line(law: dict[str, Any]) -> str:
    """The summary's time law line of an optimal-law run: its duration beside the trapezoid's."""
    return (f"  time law {law['law']}: {law['duration_s']:.3f} s (the trapezoid law as programmed "
            f"{law['trapezoid_as_programmed_s']:.3f} s); verify of the written program: {law.get('verify', 'not run')}")


def _feed_line(feed: dict | None) -> str:
    """The summary's feed line: where the feed was held back and how much longer the program runs."""
    if not feed:
        return "  feed as programmed"
    stuck = feed.get("not_feed_driven") or []
    note = "" if not stuck else (
        f"; {len(stuck)} line{'s' if len(stuck) > 1 else ''} above a limit a slower feed does not relieve "
        f"(first: line {stuck[0]['line']}, {stuck[0]['axis']} {stuck[0]['limit']} "
        f"{100 * stuck[0]['utilisation']:.0f} %)")
    if not feed["stretches"]:
        return (f"  feed as programmed: axes at most {100 * feed['speed_utilisation_max']:.0f} % of their speed, "
                f"{100 * feed['acceleration_utilisation_max']:.0f} % of their acceleration limits{note}")
    first = feed["stretches"][0]
    pct = 100 * feed["longer_s"] / feed["programmed_s"] if feed["programmed_s"] > 0 else 0.0
    return (f"  feed held back on {len(feed['stretches'])} stretch{'es' if len(feed['stretches']) > 1 else ''} "
            f"(first: line {first['line']}, {first['planned']:.0f} -> {first['achieved']:.0f} {first['unit']}"
            + (f", junction {first['junction_planned']:.0f} -> {first['junction_achieved']:.0f} mm/min"
               if "junction_planned" in first else "") + ", "
            f"{first['axis']} {first['limit']}): the program runs {feed['longer_s']:.2f} s ({pct:.1f} %) longer{note}")


@main.command("convert")
@click.argument("program", type=click.Path(dir_okay=False, path_type=Path), metavar="IN.nc")
@click.option("-o", "--output", default=None, metavar="OUT.nc",
              help="Joint program to write ('-' for stdout; default: IN.joint.nc next to the input).")
@click.option("--report", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="R.json",
              help="Write the error report (JSON).")
@click.option("--csv", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="S.csv",
              help="Write the per-sample time series (CSV).")
@click.option("--plot", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Write PNG plots of the path error and dV/dt (needs redundpost[plot]).")
@click.option("--html", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="R.html",
              help="Write the visual report: the machine playing the program, plots (needs redundpost[html]).")
@click.option("--status", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="S.csv",
              help="Write the per-line status table (CSV): limits, singularities, speeds, feed, jumps, ok/warn/fail.")
@convert_options
@report_errors
def convert_command(program: Path, output: str | None, report: Path | None, csv: Path | None,
                    plot: Path | None, html: Path | None, status: Path | None, quiet: bool, **kw: Any) -> None:
    """Convert a 6-axis Cartesian program IN.nc into a 7-axis joint program.

    Exit code 0 when the emitted program is within the path tolerance and the loop is stable,
    1 when it was written but the verdict failed or the run stopped (limits, divergence),
    2 on bad input or options.
    """
    from redundpost.jobs.convert import convert

    opts = _options(report=report, csv=csv, plot=plot, html=html, status=status, **kw)
    warn = None if quiet else (lambda msg: click.echo(f"redundpost: warning: {msg}", err=True))
    show = not quiet and sys.stderr.isatty()
    if show:
        total = _count_lines(program)
        with click.progressbar(length=total, label="converting", file=sys.stderr) as bar:
            state = {"at": 0}

            def progress(line: int) -> None:
                bar.update(max(0, line - state["at"]))
                state["at"] = max(state["at"], line)

            result = convert(program, output, opts, progress=progress, warn=warn)
            bar.update(total - state["at"])  # the lines after the last motion block
    else:
        result = convert(program, output, opts, warn=warn)
    if not quiet:
        click.echo(_summary(result), err=True)
    if not result.ok:
        sys.exit(1)


def _count_lines(path: Path) -> int:
    try:
        if not path.is_file():  # a FIFO would be drained before the conversion reads it
            return 1
        with open(path, "rb") as fh:  # in fixed pieces: one 200 MB line must not be held whole
            return max(1, sum(piece.count(b"\n") for piece in iter(lambda: fh.read(1 << 20), b"")))
    except OSError:
        return 1


def scheduler_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--scheduler`` and ``--connect-timeout``, shared by ``batch`` and ``tune``."""
    from redundpost.jobs import CONNECT_TIMEOUT_S

    func = click.option("--connect-timeout", "connect_timeout_s", type=float, default=CONNECT_TIMEOUT_S,
                        show_default=True, metavar="SECONDS",
                        help="With --scheduler: how long the scheduler may take to answer and have a worker.")(func)
    return click.option("--scheduler", default=None, metavar="ADDRESS",
                        help="Run the work on a Dask cluster: tcp://HOST:PORT of a running scheduler, or "
                             "local:N for N local worker processes (needs redundpost[dask]; batch: INDIR and "
                             "OUTDIR must be at the same paths on every worker).")(func)


@main.command("batch")
@click.argument("indir", type=click.Path(file_okay=False, path_type=Path), metavar="INDIR")
@click.option("-o", "--output", "outdir", required=True, type=click.Path(file_okay=False, path_type=Path),
              metavar="OUTDIR", help="Folder for the joint programs and reports (same relative paths).")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None, metavar="N",
              help="Parallel processes (default: the number of cores).")
@click.option("--status", "with_status", is_flag=True,
              help="Also write each program's per-line status table beside its report (NAME.status.csv).")
@click.option("--html", "with_html", is_flag=True,
              help="Also write each program's visual report beside its report (NAME.html; needs redundpost[html]).")
@scheduler_options
@convert_options
@report_errors
def batch_command(indir: Path, outdir: Path, jobs: int | None, with_status: bool, with_html: bool,
                  scheduler: str | None, connect_timeout_s: float, quiet: bool, **kw: Any) -> None:
    """Convert every *.nc *.ngc *.mpf *.gcode and APT/CL *.apt *.cls *.clsf *.cl below INDIR into
    OUTDIR, a report beside each (each file read as --input-dialect says, by default as detected).

    Goes on past failing files; prints each file's warnings as it finishes and one summary table
    (with -q: neither, only one line per failing file on stderr); exit 1 if any file failed.
    """
    from redundpost.jobs.batch import batch, summary_table

    opts = _options(**kw)
    extra = ("status",) * with_status + ("html",) * with_html
    with _Progress("converting", quiet) as bar:
        rows = batch(indir, outdir, opts, jobs, bar.row, scheduler, connect_timeout_s, extra)
    if not quiet:
        echo(summary_table(rows))
    else:  # the exit code's reason, nothing else
        for r in rows:
            if not r.ok:
                click.echo(f"{'SKIP' if r.skipped else 'FAIL'} {r.source}: {r.message}", err=True)
    if not all(r.ok for r in rows):
        sys.exit(1)


class _Progress:
    """Batch progress on stderr: a bar on a terminal, one line per finished file otherwise;
    nothing with ``-q``."""

    def __init__(self, label: str, quiet: bool) -> None:
        self.label, self.quiet = label, quiet
        self.tty = not quiet and sys.stderr.isatty()
        self.bar: Any = None

    def __enter__(self) -> _Progress:
        return self

    def row(self, row: Any, total: int) -> None:
        """``row`` None: the run starts (``total`` files); else one file finished."""
        if self.quiet:
            return
        if self.tty and self.bar is None:
            self.bar = click.progressbar(length=total, label=self.label, file=sys.stderr,
                                         item_show_func=lambda name: name)
            self.bar.__enter__()
        if row is None:
            return
        for text in getattr(row, "warnings", ()):  # a batch file's warnings, as convert prints them
            click.echo(f"redundpost: warning: {text}", err=True)
        if self.bar is None:
            click.echo(f"{'ok  ' if row.ok else 'FAIL'} {row.source}", err=True)
        else:
            self.bar.update(1, row.source)

    def __exit__(self, *exc: Any) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)


# --- redundpost tune (gain tuning) --------------------------------------------------------------


@main.command("tune")
@click.argument("program", type=click.Path(exists=True, dir_okay=False, path_type=str), metavar="IN.nc")
@click.option("--machine", "machine_spec", default="kr500-rail", show_default=True, metavar="NAME|PATH",
              help="Built-in machine name or path to a machine TOML file.")
@click.option("--budget", type=click.IntRange(min=1, max=10**7), default=300, show_default=True,
              help="Candidate evaluations in total, references included (each is one CLIK run, "
                   "five with --robust); at least the reference runs plus one population, about 10: "
                   "a smaller budget is refused with the count it needs.")
@click.option("--seed", type=click.IntRange(min=0, max=2**32 - 1), default=0, show_default=True,
              help="Seed of the optimiser.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None, metavar="J",
              help="Parallel simulator processes, default 1 (the result does not depend on it).")
@click.option("--criterion", type=click.Choice(["sum", "max"]), default="sum", show_default=True,
              help="Per-axis error sum or max error, each normalised by its empiric-gain value.")
@click.option("--ipo", "ipo_s", type=float, default=None, metavar="SECONDS",
              help="IPO clock in s (default: the machine's).")
@click.option("--kt-max", "kt_max", type=float, default=None, metavar="X",
              help="Top of the search box as K*t_IPO, inside the stability region (0, 2) "
                   "[default: 0.5, half of dead-beat: the loop still survives two IPO cycles of feedback delay; see docs/tuning.md].")
@click.option("--robust/--no-robust", default=True, show_default=True,
              help="Score each candidate on its worst case among the nominal run and perturbed runs "
                   "(one cycle of feedback delay with a fault, clock +5 %, joint offsets 0.03 deg, "
                   "feed x1.5); --no-robust: the paper's plain criterion.")
@click.option("--write", "out_toml", type=click.Path(dir_okay=False, path_type=str), default=None,
              metavar="OUT.toml", help="Write a copy of the machine TOML with the optimised gains.")
@FREE_SPIN
@SPIN_START
@input_options
@frame_options
@scheduler_options
@cell_option
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
@time_law_options
@report_errors
def tune_command(program: str, machine_spec: str, budget: int, seed: int, jobs: int | None, criterion: str,
                 ipo_s: float | None, kt_max: float | None, robust: bool, out_toml: str | None, free_spin: bool,
                 spin_start_deg: float | None, input_dialect: str, start_from_home: bool, ijk_tool_vector: bool,
                 tool: str | None, base: str | None, scheduler: str | None, connect_timeout_s: float,
                 quiet: bool, s_curve: bool = False, path_jerk_mm_s3: float | None = None,
                 block_delete: bool = False, cell: str | None = None) -> None:
    """Optimise the six CLIK gains K for IN.nc by simulation (the paper's Table 1).

    Differential evolution varies ln K inside 0 < K t_IPO <= --kt-max; each candidate is scored by
    CLIK runs of the program (with --robust also perturbed ones). Prints a Table-1 style
    comparison with the stability margins of each gain set.
    """
    from redundpost.machine.model import load_machine
    from redundpost.jobs.tune import KT_MAX, check_write_target, summary, table, tune, write_toml
    from redundpost.pipeline import InputOptions
    from redundpost.solver.settings import check_kt_max

    kt_max = check_kt_max(KT_MAX if kt_max is None else kt_max)  # before any work: a bad value costs nothing

    from redundpost.path.timelaw import TimeLaw

    m = load_machine(machine_spec, tool, base, cell)
    law = TimeLaw.from_machine(m, s_curve=s_curve, path_jerk_mm_s3=path_jerk_mm_s3)
    inputs = InputOptions(input_dialect, start_from_home, ijk_tool_vector, block_delete)
    if ipo_s is not None and not (ipo_s > 0):
        from redundpost.errors import UsageError

        raise UsageError(f"--ipo must be a positive number of seconds, got {ipo_s:g}")
    if out_toml is not None:
        check_write_target(out_toml, m, program)  # before the tune: a bad target costs no run
    if scheduler is not None:
        from redundpost.jobs.executor import open_executor

        cluster: Any = open_executor(scheduler, jobs, connect_timeout_s)  # refuses -j with --scheduler
    else:
        cluster = contextlib.nullcontext()
    with cluster as executor:
        if not quiet and sys.stderr.isatty():
            with click.progressbar(length=budget, label="tuning", file=sys.stderr) as bar:
                result = tune(program, m, budget, seed, jobs or 1, criterion, ipo_s, progress=bar.update,
                              inputs=inputs, kt_max=kt_max, robust=robust, executor=executor,
                              spin_start_deg=spin_start_deg, free_spin=free_spin, law=law)
        else:
            result = tune(program, m, budget, seed, jobs or 1, criterion, ipo_s, inputs=inputs, kt_max=kt_max,
                          robust=robust, executor=executor, spin_start_deg=spin_start_deg, free_spin=free_spin,
                          law=law)
    echo(table(result))
    echo(summary(result))
    if out_toml is not None:
        write_toml(m, result.gains, out_toml, ipo_s,
                   note=f"tuned by redundpost tune ({result.program}, criterion {criterion}"
                        f"{', robust' if robust else ''}, K t_IPO <= {kt_max:g}, budget {budget}, seed {seed}: "
                        f"J = {result.criterion:.6g})", program=program)
        echo(f"wrote {out_toml}")


# --- redundpost verify -----------------------------------------------------------------------


@main.command("verify")
@click.argument("joint_program", metavar="OUT.nc", type=click.Path(dir_okay=False, path_type=str))
@click.option("--against", "source", required=True, metavar="IN.nc",
              type=click.Path(dir_okay=False, path_type=str), help="The Cartesian source program.")
@click.option("--machine", "machine_spec", default=None, metavar="NAME|PATH",
              help="Built-in machine name or path to a machine TOML file (default: the built-in machine the "
                   "header names, else kr500-rail).")
@apply_options(path_tol_options("joint program"))
@click.option("--dialect", default=None, metavar="NAME",
              help="Dialect of OUT.nc (default: detected from its header).")
@input_options
@frame_options
@click.option("--html", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="R.html",
              help="Write the visual report: the machine playing the joint program, plots, the failing lines (needs redundpost[html]).")
@click.option("--accelerations/--no-accelerations", default=True,
              help="Axis accelerations over the machine's max_acceleration, and axes still moving after the last "
                   "block, fail the verdict (default; --no-accelerations: reported only).")
@click.option("--jerk", is_flag=True,
              help="Axis jerks over the machine's max_jerk fail the verdict (default: reported per axis only; only "
                   "the optimal time law with the S-curve limits the axes' jerk).")
@click.option("--status", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="S.csv",
              help="Write the per-line status table of the written program (CSV) and print its counts.")
@click.option("--interpolation", type=click.Choice(["model", "chord"]), default="model", show_default=True,
              help="How the controller moves between blocks: the dialect's model (krl: a cubic spline in time "
                   "through each spline block's targets; linuxcnc: chords blended by G64, the planner's largest blend) "
                   "or joint-linear chords.")
@cell_option
@report_errors
def verify_command(joint_program: str, source: str, machine_spec: str, path_tol_mm: float | None,
                   path_tol_deg: float | None, dialect: str | None, input_dialect: str, start_from_home: bool,
                   ijk_tool_vector: bool, tool: str | None, base: str | None, html: Path | None,
                   accelerations: bool, jerk: bool, status: Path | None, block_delete: bool = False,
                   interpolation: str = "model", cell: str | None = None) -> None:
    """Check a joint program OUT.nc against the program IN.nc it was made from.

    FK of every block and of the motion between consecutive blocks (the dialect's interpolation
    model, or the joint-linear midpoint with --interpolation chord) against the programmed path; every programmed block end reached, in order, from the start pose to the
    final pose; the block times adding up to the planned program time; the M/S/T words in the
    source's order. Prints one verdict line; exit 0 when all hold, 1 when one fails, 2 on bad
    input.
    """
    from redundpost.machine.model import load_machine
    from redundpost.quality.verdict import Verdict
    from redundpost.machine.model import builtin_machines
    from redundpost.quality.verify import header_setup, verify

    from redundpost.pipeline import InputOptions

    # --tool / --base as the conversion had them (its header), unless given here; a given one
    # that differs from the header's is refused by verify; the machine the header names when it
    # is a built-in one and --machine is not given (a machine file's path is not in the header)
    recorded = header_setup(joint_program, dialect)
    if machine_spec is None:
        named = recorded.get("machine")
        machine_spec = named if named in builtin_machines() else "kr500-rail"
    recorded_cell = None if cell is not None else _header_cell(joint_program, recorded.get("cell"))
    m = load_machine(machine_spec, recorded.get("tool") if tool is None else tool,
                     recorded.get("base") if base is None else base, cell if cell is not None else
                     (recorded_cell[1] if recorded_cell else None))
    if recorded_cell is not None and m.cell.digest != recorded_cell[0]:
        from redundpost.errors import UsageError

        raise UsageError(f"{joint_program}: the cell file {recorded_cell[1]} has changed since the conversion "
                         f"(sha256 {m.cell.digest}, the header's {recorded_cell[0]}): give --cell FILE to check "
                         "against a cell anyway")
    inputs = InputOptions(input_dialect, start_from_home, ijk_tool_vector, block_delete)
    record = None
    if html is not None:
        from redundpost.quality import html as page
        from redundpost.quality.trace import Recording

        page.check_target(html, [joint_program, source])
        record = Recording(page.verify_trace(m))
    table = None
    if status is not None:
        from redundpost.quality.status import StatusTable, check_target

        check_target(status, [joint_program, source, html])
        table = StatusTable.spooled(m)  # rows to a temporary file as they are finished, not held
    result = verify(joint_program, source, m, Verdict.from_machine(m, path_tol_mm, path_tol_deg),
                    warn=lambda text: click.echo(f"redundpost: warning: {text}", err=True), dialect=dialect,
                    inputs=inputs, record=record, accelerations=accelerations, status=table,
                    interpolation=interpolation, jerks=jerk)
    if record is not None:
        page.save_verify_page(html, m, result, record, source, inputs)
    echo(result.line())
    if table is not None:
        from redundpost.quality.status import save

        echo(save(status, m, table))
    if not result.passed:
        sys.exit(1)


def _header_cell(joint_program: str, text: str | None) -> tuple[str, str] | None:
    """The cell a joint program was converted in (its header's ``cell`` field): (digest, the cell
    file's path, relative paths from the program's folder); None: converted without --cell. A field
    that cannot be read, or a cell file that is not there, is a UsageError naming it."""
    from redundpost.dialects.base import parse_cell_field
    from redundpost.errors import UsageError

    if text is None:
        return None
    parsed = parse_cell_field(text)
    if parsed is None:
        raise UsageError(f"{joint_program}: unreadable cell in the header '(cell: {text})': give --cell FILE")
    digest, written = parsed
    path = (Path(written) if Path(written).is_absolute() else Path(joint_program).resolve().parent / written).resolve()
    if not path.is_file():
        raise UsageError(f"{joint_program}: converted with --cell {written} (its header), and {path} is not there: "
                         "give --cell FILE")
    return digest, str(path)


if __name__ == "__main__":  # pragma: no cover
    main()
