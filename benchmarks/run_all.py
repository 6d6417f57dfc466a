"""Every throughput figure in one table, each beside its target, met or missed.

    python benchmarks/run_all.py [--skip NAME ...]   (NAME: parse, sample, clik, emit, check, e2e, start, tune)

Runs the other benchmarks of this folder as subprocesses (each in its own process, so one's
caches and memory do not colour the next), reads the figures they print and prints one table.
``linuxcnc_run.py`` (a real controller, minutes) is not run. Ratios are
taken between figures measured in the same run (the machine is shared and noisy: compare
ratios, not absolute times):

- CLIK us/sample against the bare Pinocchio loop (``pin.computeFrameJacobian`` + ``oMf``) that
  ``clik.py`` times in its own process on the same samples;
- end to end (``end_to_end.py``): ``redundpost convert`` through the CLI on a 307k-sample program
  and on a dense CAM program (0.5 mm blocks), the start-up subtracted (a convert of
  ``samples/line.nc`` in the same run), in us/sample against the same Pinocchio floor timed in
  that process; peak RSS at 10 x the long program's length over 1 x;
- start-up (``start.py``): ``redundpost convert samples/line.nc`` from the CLI (best of 5 after one
  untimed warm-up run, so the caches are warm), printed beside ``python -c "import numpy, pinocchio"``
  timed the same way in the same run: the floor no conversion can go under; and the first run
  with an empty cache folder (a fresh install). Wall and CPU time (user + system) both: on the
  loaded shared machine the wall time is mostly waiting for a core;
- tune (``tune.py``): wing-length CLIK runs per second with ``-j 2`` from the workers' CPU time
  (what two free cores give), robust (the default: up to 5 runs per evaluation) and
  ``--no-robust`` (one run per evaluation), each against the Pinocchio floor.

Each benchmark is one entry of ``BENCHMARKS``: the scripts it runs and a function reading its
figures from their output. Exit code 1 if a benchmark failed to run or a figure could not be read
from its output (a missed target is reported, not an error).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HERE = ROOT / "benchmarks"


def run(script: str, *args: str) -> str:
    """stdout of ``python benchmarks/<script> args`` (raises on a non-zero exit)."""
    out = subprocess.run([sys.executable, str(HERE / script), *args], check=True, capture_output=True,
                         text=True, cwd=ROOT)
    return out.stdout


def number(pattern: str, text: str) -> float:
    """The first group of ``pattern`` in ``text`` as a float (thousands commas allowed)."""
    m = re.search(pattern, text)
    if m is None:
        raise ValueError(f"figure not found: {pattern!r} in\n{text}")
    return float(m.group(1).replace(",", ""))


class Table:
    """Rows of (figure, measured, target, verdict); ``failed`` counts figures that could not be read."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str, str]] = []
        self.failed = 0

    def add(self, name: str, value: float, unit: str, target: float | None, better: str, note: str = "") -> None:
        """``better`` is "<=" (lower is better) or ">=" (higher is better)."""
        fmt = f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"
        if target is None:
            self.rows.append((name, f"{fmt} {unit}", "-", note))
            return
        met = value <= target if better == "<=" else value >= target
        tfmt = f"{target:,.0f}" if target >= 1000 else f"{target:g}"
        self.rows.append((name, f"{fmt} {unit}", f"{better} {tfmt} {unit}", ("met" if met else "MISSED") + (f"  {note}" if note else "")))

    def error(self, name: str, err: Exception) -> None:
        self.failed += 1
        first = str(err).strip().splitlines()[-1] if str(err).strip() else type(err).__name__
        self.rows.append((name, "FAILED", "-", first[:80]))

    def print(self) -> None:
        widths = [max(len(r[i]) for r in self.rows + [("figure", "measured", "target", "verdict")]) for i in range(3)]
        head = ("figure", "measured", "target", "verdict")
        for r in [head] + self.rows:
            print(f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:<{widths[2]}}  {r[3]}")


Row = tuple  # (figure, value, unit, target or None, "<=" / ">=", note): the arguments of Table.add


def parse_rows(text: str, kuka: str) -> list[Row]:
    ratio, base = number(r"ratio to the baseline ([\d.]+)", text), number(r"baseline .*?: ([\d,]+) blocks/s", text)
    kuka_ratio = number(r"ratio to rs274 ([\d.]+)", kuka)
    return [("parse + interpret (200k dense blocks)", number(r"best of 3\): ([\d,]+) blocks/s", text), "blocks/s",
             400_000, ">=", f"(x{ratio:.0f} the per-line Lark path's {base:,.0f} blocks/s)"),
            ("parse + interpret, KUKA.CNC (200k blocks, X1= on each)", number(r"kukacnc: .*?([\d,]+) blocks/s", kuka),
             "blocks/s", None, ">=", f"(ratio to the rs274 per-line path {kuka_ratio:.2f})")]


def sample_rows(text: str) -> list[Row]:
    us, base = number(r"best of 3\).*?([\d.]+) us/block", text), number(r"baseline .*?([\d.]+) us/block", text)
    return [("sampling (20k short G1 blocks, Moves runs)", us, "us/block", 2.0, "<=",
             f"(one Segment per block: {base:.2f} us/block)")]


def clik_rows(text: str) -> list[Row]:
    us, floor_us = number(r"CLIK loop\s+([\d.]+) us/sample", text), number(r"Pinocchio floor\s+([\d.]+) us/sample", text)
    return [("CLIK loop (wing, warm)", us, "us/sample", 1.2, "<="),
            ("CLIK / bare computeFrameJacobian loop", us / floor_us, "x", 1.0, "<=", f"(floor {floor_us:.2f} us/sample)")]


def emit_rows(text: str) -> list[Row]:
    found = re.findall(r"emit (\S+)\s+([\d.]+) us/block", text)
    if not found:
        raise ValueError(f"no emit figures in\n{text}")
    base = number(r"baseline str\.format.*?([\d.]+) us/block", text)
    return [(f"emit, {name} writer", float(us), "us/block", 0.6, "<=",
             f"({float(us) / base:.2f} x str.format one by one, {base:.2f} us/block in the same run)") for name, us in found]


def check_rows(text: str) -> list[Row]:
    fk_ratio = number(r"ratio ([\d.]+)", text.split("compiled FK", 1)[1])
    v_ratio = number(r"ratio ([\d.]+)", text.split("verify ", 1)[1])
    return [("emitted check (wing: FK + path distance)", number(r"emitted check\s+([\d.]+) us/sample", text),
             "us/sample", 1.0, "<=", f"(compiled FK / Pinocchio fk_batch {fk_ratio:.2f})"),
            ("--chord-tol 0.005 (wing: the chord decimation)", number(r"--chord-tol\s+([\d.]+) us/sample", text),
             "us/sample", 1.0, "<="),
            ("verify (wing, in process)", number(r"verify\s+([\d.]+) us/sample", text), "us/sample", 1.0, "<=",
             f"({v_ratio:.2f} x the per-line reader in the same run)")]


def e2e_rows(text: str) -> list[Row]:
    floor = number(r"floor .*?: ([\d.]+) us/sample", text)
    rows = []
    for name, label, target in (("long", "long program", 2.0), ("dense", "dense CAM, 0.5 mm blocks", 4.0)):
        line = next((ln for ln in text.splitlines() if ln.startswith(f"end to end {name}:")), "")
        n, us = number(r": (\d+) samples", line), number(r"subtracted ([\d.]+) us/sample", line)
        rows.append((f"end to end, CLI, {label} ({n / 1000:.0f}k samples)", number(r"ratio to the floor ([\d.]+)", line),
                     "x floor", target, "<=", f"({us:.2f} us/sample, {1e6 / us:,.0f} samples/s; floor {floor:.2f})"))
    mem = next((ln for ln in text.splitlines() if ln.startswith("memory:")), "")
    one, ten = number(r"peak RSS ([\d.]+) MB", mem), number(r"samples ([\d.]+) MB: ratio", mem)
    rows.append(("peak RSS, long program x 10 / x 1", number(r"ratio ([\d.]+)", mem), "x", 1.2, "<=",
                 f"({one:.0f} -> {ten:.0f} MB; flat memory)"))
    return rows


def start_rows(text: str) -> list[Row]:
    warm, warm_cpu = number(r"start warm: .*?([\d.]+) s wall", text), number(r"start warm: .*? ([\d.]+) s CPU", text)
    floor, floor_cpu = number(r"floor: .*?([\d.]+) s wall", text), number(r"floor: .*? ([\d.]+) s CPU", text)
    return [("start: CLI convert samples/line.nc (warm), wall", warm, "s", 0.5, "<=",
             f"(import numpy, pinocchio: {floor:.2f} s, ratio {warm / floor:.1f})"),
            ("start: the same, CPU (user + system)", warm_cpu, "s", 0.5, "<=",
             f"(import numpy, pinocchio: {floor_cpu:.2f} s, ratio {warm_cpu / floor_cpu:.1f})"),
            ("start: first run after a fresh install (empty caches), wall",
             number(r"start fresh: .*?([\d.]+) s wall", text), "s", 5.0, "<=")]


def tune_rows(text: str) -> list[Row]:
    rows = []
    for name, label in (("robust (default)", "robust"), ("--no-robust", "--no-robust")):
        line = next((ln for ln in text.splitlines() if ln.startswith(f"tune {name}:")), "")
        runs, eps = number(r"= ([\d.]+) wing-length runs/s", line), number(r"cores ([\d.]+) evaluations/s", line)
        floor = number(r"ratio to the floor ([\d.]+)", line)
        rows.append((f"tune -j 2, {label}: wing-length CLIK runs/s (CPU)", runs, "runs/s", 60.0, ">=",
                     f"({eps:.1f} evaluations/s; {floor:.2f} x the floor per run)"))
    return rows


#: name (for --skip): the scripts it runs and the function reading the table's rows from their output
BENCHMARKS: dict[str, tuple[tuple[str, ...], Callable[..., list[Row]]]] = {
    "parse": (("parse.py", "parse_kukacnc.py"), parse_rows),
    "sample": (("sample.py",), sample_rows),
    "clik": (("clik.py",), clik_rows),
    "emit": (("emit.py",), emit_rows),
    "check": (("check.py",), check_rows),
    "e2e": (("end_to_end.py",), e2e_rows),
    "start": (("start.py",), start_rows),
    "tune": (("tune.py",), tune_rows),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip", nargs="*", default=[], choices=list(BENCHMARKS))
    skip = set(ap.parse_args(argv).skip)
    t = Table()
    for name, (scripts, rows) in BENCHMARKS.items():
        if name in skip:
            continue
        try:
            for row in rows(*(run(script) for script in scripts)):
                t.add(*row)
        except Exception as e:  # noqa: BLE001 - reported in the table, exit code 1
            t.error(name, e)
    t.print()
    return 1 if t.failed else 0


if __name__ == "__main__":
    sys.exit(main())
