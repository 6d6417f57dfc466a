"""Convert a folder of programs: same relative paths below the output folder, a report beside each.

Files taken: the G-code ``*.nc *.ngc *.mpf *.gcode`` and the APT/CL files ``*.apt *.cls *.clsf
*.cl`` (any case) below the input folder (recursively, sorted), except ``*.joint.nc``
(redundpost's own output); each is read as ``--input-dialect`` says, by default as detected from
its content (an APT file by its ``$$`` comments or ``WORD/`` statements). The report of ``part.nc`` is
``part.report.json``; when ``part.nc`` and ``part.mpf`` share a folder, ``part.nc.report.json``
and ``part.mpf.report.json``. With ``--status`` / ``--html`` the per-line status table and the
visual report go beside it on the same base name (``part.status.csv``, ``part.html``), the same
files ``convert --status`` / ``--html`` write. The input folder is never written to: an output folder
inside it (or equal to it) is refused. A failing file does not stop the others, and its error
(file, line, column) goes into the summary. Each file's warnings come back in its row (and are in
its report's ``warnings``, as convert writes them).

One task per file on an executor (:mod:`redundpost.jobs.executor`): N local processes, or the
workers of a Dask cluster (``scheduler``). The settings (the loaded machine included) travel to
each worker once, not once per file. On a cluster the workers get absolute
paths (they need not share the client's working directory, only its file system); the error
messages they return name the files as the caller gave them, so the summary is the local one.
A cluster worker killed mid-file leaves its temporary files behind (the outputs themselves never
appear partially); the task is retried elsewhere, and once the last task is done the temporary
files that dead writers left beside this batch's targets are removed (a live writer's are kept:
:func:`redundpost.files.remove_stale_temps`). A signal (SIGINT, SIGTERM, SIGHUP) ends the
workers at once (see :mod:`redundpost.jobs.executor`), and the same sweep runs on the way out.

Entries that cannot be taken (see :func:`find_programs`) are SKIP rows at the top of the summary,
counted as failed.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from redundpost import dialects
from redundpost.errors import RedundpostError, UsageError
from redundpost.files import remove_stale_temps, resolve
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.jobs.executor import CONNECT_TIMEOUT_S, open_executor
from redundpost.jobs.executor_base import TaskLost

GCODE_PATTERNS = ("*.nc", "*.ngc", "*.mpf", "*.gcode")
CL_PATTERNS = ("*.apt", "*.cls", "*.clsf", "*.cl")
"""Cutter-location files (APT/CLDATA: CAMWorks ``.apt``, NX ``.cls``/``.clsf``, ``.cl``)."""
PATTERNS = GCODE_PATTERNS + CL_PATTERNS


@dataclass(frozen=True)
class BatchRow:
    """The outcome of one file."""

    source: str  # relative to the input folder
    ok: bool
    samples: int = 0
    duration_s: float = 0.0
    error_mm: float = 0.0  # CLIK position error max
    emitted_dev_mm: float = 0.0
    message: str = ""  # the error, or the verdict's problems
    warnings: tuple[str, ...] = ()  # the conversion's warnings, in order (also in its report)
    skipped: bool = False  # not converted: not a regular file, or in a folder that cannot be read


SUFFIXES = {pattern[1:] for pattern in PATTERNS}


def find_programs(indir: Path, skipped: list[tuple[str, str]] | None = None) -> list[Path]:
    """Programs below ``indir`` (suffixes in any case: ``.NC`` too), sorted by relative path.

    What cannot be taken goes to ``skipped`` as (relative path, reason): folders that cannot be
    read, and entries with a program suffix that are not regular files (FIFOs, devices, broken
    symlinks, symlink loops). Symlinked folders are not followed (no loops)."""
    found: list[Path] = []
    notes: list[tuple[str, str]] = []

    def unreadable(err: OSError) -> None:
        rel = Path(err.filename).relative_to(indir).as_posix() if err.filename else "?"
        notes.append((rel + "/", f"folder not read: {err.strerror or err}"))

    for folder, _, names in os.walk(indir, onerror=unreadable):
        for name in names:
            p = Path(folder) / name
            if p.suffix.lower() not in SUFFIXES or name.lower().endswith(".joint.nc"):
                continue
            try:
                regular = p.is_file()
            except OSError as err:  # a symlink loop
                regular, why = False, err.strerror or str(err)
            else:
                why = "broken symlink" if p.is_symlink() and not p.exists() else "not a regular file"
            if regular:
                found.append(p)
            else:
                notes.append((p.relative_to(indir).as_posix(), f"skipped: {why}"))
    if skipped is not None:
        skipped.extend(sorted(notes))
    return sorted(found, key=lambda p: p.relative_to(indir).as_posix())


EXTRA_OUTPUTS = {"status": ".status.csv", "html": ".html"}
"""The optional outputs beside each report (``batch --status``, ``--html``): their suffixes after the
report's base name (``part.status.csv``, ``part.html``)."""


def _names(indir: Path, outdir: Path, src: Path, twins: bool, dialect: str,
           extra: tuple[str, ...]) -> tuple[Path, ...]:
    rel = src.relative_to(indir)
    out = outdir / rel.parent / dialects.get(dialect).batch_name(src.name, twins)
    base = outdir / rel
    stem = base.name if twins else base.stem
    return (out, base.with_name(stem + ".report.json"), *(base.with_name(stem + EXTRA_OUTPUTS[k]) for k in extra))


def output_names(indir: Path, outdir: Path, files: list[Path], dialect: str = dialects.DEFAULT,
                 extra: tuple[str, ...] = ()) -> dict[Path, tuple[Path, ...]]:
    """The output paths of every file: its joint program named by the dialect (rs274-named: the
    source's name; others: ``<stem><suffix>``, ``<name><suffix>`` for twins), ``<stem>.report.json``
    beside the source's name, then the ``extra`` outputs (names of :data:`EXTRA_OUTPUTS`) on the
    report's base name. A file whose stem-based names would meet another file's names (``part.nc``
    and ``part.mpf``; or ``part.nc.nc``, whose stem is ``part.nc``) takes the names built from its
    whole file name, which is unique in its folder; repeated until no two outputs share a path (each
    round moves at least one file to its unique names, so it ends).

    Programs are compared as the dialect's controller tells files apart
    (:meth:`~redundpost.dialects.base.Dialect.file_key`: krl ignores case) after every change the
    dialect makes to a name (krl: other characters to ``_``, 20 characters at most), and a program
    named like another's sibling file (krl's motion module ``PART_001.src`` of ``PART.src``) meets
    it too. Names that still meet once every file involved has its whole-name form
    (``wing-edge.nc`` and ``wing_edge.nc`` both ``wing_edge_nc.src``): :class:`UsageError` naming
    the sources and the name, before anything is converted."""
    d = dialects.get(dialect)
    twins = {f: False for f in files}
    while True:
        names = {f: _names(indir, outdir, f, twins[f], dialect, extra) for f in files}
        owners: dict[tuple[Path, str], list[Path]] = {}
        for f, paths in names.items():
            program, *others = paths
            owners.setdefault((program.parent, d.file_key(program.name)), []).append(f)
            for p in others:
                owners.setdefault((p.parent, p.name), []).append(f)
        groups = [(group, "") for group in owners.values() if len(group) > 1]
        for f, paths in names.items():  # a program named like another's sibling file
            main = d.sibling_of(paths[0].name)
            for g in owners.get((paths[0].parent, main), []) if main is not None else []:
                groups.append(([g, f], f" (a motion module of {names[g][0].name})"))
        if not groups:
            return names
        clash = {f for group, _ in groups for f in group if not twins[f]}
        if not clash:
            (a, b, *_), why = groups[0]
            raise UsageError(f"batch: {a.relative_to(indir).as_posix()} and {b.relative_to(indir).as_posix()} would "
                             f"both write {names[b][0].relative_to(outdir).as_posix()}{why}: the {dialect} dialect's "
                             "file names cannot tell them apart; rename one of them")
        for f in clash:
            twins[f] = True


@dataclass(frozen=True)
class _Task:
    """One file: where it is read and written (absolute on a cluster) and its name as given."""

    rel: str  # relative to the input folder
    src: Path
    out: Path
    report: Path
    shown: str  # the source path as the caller named it, for error messages
    extra: tuple[tuple[str, Path], ...] = ()  # (Outputs field, path) of the optional outputs

    @property
    def written(self) -> list[Path]:
        return [self.out, self.report, *(path for _, path in self.extra)]


def _convert_one(opts: ConvertSettings, task: _Task) -> BatchRow:
    warnings: list[str] = []

    def shown(message: str) -> str:  # the source named as the caller gave it
        return task.shown + message[len(str(task.src)):] if message.startswith(str(task.src)) else message

    try:
        result = convert(task.src, task.out, opts.with_outputs(report=task.report, **dict(task.extra)),
                         warn=lambda text: warnings.append(shown(text)))
    except RedundpostError as err:
        return BatchRow(task.rel, False, message=shown(str(err)), warnings=tuple(warnings))
    except Exception as err:  # noqa: BLE001 - a bug in one file must not stop the batch
        return BatchRow(task.rel, False, message=f"internal error: {type(err).__name__}: {err}",
                        warnings=tuple(warnings))
    r = result.report
    return BatchRow(task.rel, result.ok, r["samples"], r["duration_s"], r["error"]["position_mm"]["max"],
                    r["emitted"]["position_dev_mm_max"], "; ".join(result.problems), tuple(warnings))


def batch(indir: str | Path, outdir: str | Path, opts: ConvertSettings, jobs: int | None = None,
          progress: Callable[[BatchRow | None, int], None] | None = None, scheduler: str | None = None,
          connect_timeout_s: float = CONNECT_TIMEOUT_S, extra: tuple[str, ...] = ()) -> list[BatchRow]:
    """Convert every program below ``indir`` into ``outdir``; one row per file: the skipped
    entries first, then the programs in path order.

    ``jobs``: local processes (default: the cores); ``scheduler``: a Dask scheduler address or
    ``local:N`` instead (see :func:`redundpost.jobs.executor.open_executor`). ``progress(None,
    total)`` is called once the workers are ready (``total`` rows), then ``progress(row, total)``
    for each skipped entry and as each file finishes (in completion order). ``extra``: the
    optional outputs beside each report (``"status"``, ``"html"``: :data:`EXTRA_OUTPUTS`), as
    convert's ``--status`` and ``--html`` write them.
    """
    unknown = [k for k in extra if k not in EXTRA_OUTPUTS]
    if unknown:
        raise UsageError(f"batch: unknown extra outputs {unknown} (known: {', '.join(EXTRA_OUTPUTS)})")
    if "html" in extra:  # refused once, not once per file
        from redundpost.quality import html

        html.require_plotly()
    indir, outdir = Path(indir), Path(outdir)
    if not indir.is_dir():
        raise UsageError(f"{indir}: not a folder")
    a, b = resolve(indir), resolve(outdir)  # a symlink loop: an error naming it
    if b == a or a in b.parents:
        raise UsageError(f"output folder {outdir} lies inside the input folder {indir}: batch never writes into it")
    skipped: list[tuple[str, str]] = []
    files = find_programs(indir, skipped)
    if not files:
        extra = f" ({len(skipped)} entries could not be taken, first: {skipped[0][0]}: {skipped[0][1]})" if skipped else ""
        raise UsageError(f"{indir}: no {' '.join(PATTERNS)} files found{extra}")
    remote = scheduler is not None
    names = output_names(indir, outdir, files, opts.dialect, extra)
    tasks = []
    for f in files:
        out, report, *more = names[f] if not remote else [b / p.relative_to(outdir) for p in names[f]]
        src = a / f.relative_to(indir) if remote else f
        tasks.append(_Task(f.relative_to(indir).as_posix(), src, out, report, str(f), tuple(zip(extra, more))))
    skip_rows = [BatchRow(rel, False, message=why, skipped=True) for rel, why in skipped]
    total = len(skip_rows) + len(tasks)
    rows: list[BatchRow | None] = [None] * len(tasks)
    opened = False
    try:
        local_jobs = jobs if remote else min(jobs or os.cpu_count() or 1, len(files))
        with open_executor(scheduler, local_jobs, connect_timeout_s) as ex:
            opened = True
            if progress:
                progress(None, total)
                for row in skip_rows:
                    progress(row, total)
            for i, row in ex.as_completed(_convert_one, tasks, opts):
                if isinstance(row, TaskLost):
                    row = BatchRow(tasks[i].rel, False, message=f"not converted: {row.message}")
                rows[i] = row
                if progress:
                    progress(row, total)
    finally:
        # every task has ended (or, on a cluster after a signal, is left to finish on its own):
        # what a killed worker left half-written goes; files.remove_stale_temps keeps what a live
        # writer holds (a task still running remotely, a convert of its own onto the same target)
        for t in tasks:
            if opened:
                remove_stale_temps(t.out, siblings=True)
                for path in t.written[1:]:
                    remove_stale_temps(path)
    return skip_rows + [r for r in rows if r is not None]


def _printable(text: str) -> str:
    """A name or message on one table line: control characters (a newline in a file name) escaped."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def summary_table(rows: list[BatchRow]) -> str:
    """The table printed at the end of a batch run."""
    rows = [replace(r, source=_printable(r.source), message=_printable(r.message)) for r in rows]
    width = max([len(r.source) for r in rows] + [4])
    lines = [f"{'file':<{width}}  {'result':<6} {'samples':>8} {'time s':>8} {'clik mm':>9} {'emit mm':>9}  message",
             "-" * (width + 50)]
    for r in rows:
        status = "ok" if r.ok else ("SKIP" if r.skipped else "FAIL" if r.samples else "ERROR")
        nums = (f"{r.samples:>8} {r.duration_s:>8.2f} {r.error_mm:>9.2e} {r.emitted_dev_mm:>9.2e}"
                if r.samples else f"{'-':>8} {'-':>8} {'-':>9} {'-':>9}")
        lines.append(f"{r.source:<{width}}  {status:<6} {nums}  {r.message}")
    failed = sum(not r.ok for r in rows)
    lines.append(f"{len(rows)} file{'' if len(rows) == 1 else 's'}, {len(rows) - failed} ok, {failed} failed")
    return "\n".join(lines)
