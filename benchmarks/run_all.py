"""Every speed figure of issue 15 in one table, each beside its target, met or missed.

    python benchmarks/run_all.py [--skip NAME ...]   (NAME: parse, sample, clik, emit, check, convert, start)

Runs the other benchmarks of this folder as subprocesses (each in its own process, so one's
caches and memory do not colour the next), reads the figures they print and prints one table.
``linuxcnc_run.py`` (a real controller, minutes) is not run. Ratios are taken between figures
measured in the same run (the machine is shared and noisy: compare ratios, not absolute times):

- CLIK us/sample against the bare Pinocchio loop (``pin.computeFrameJacobian`` + ``oMf``) that
  ``clik.py`` times in its own process on the same samples;
- end to end (``convert.py``: parse + sample + CLIK + emit + report + emitted check, in process,
  the process's start-up subtracted) in us/sample against that same Pinocchio floor;
- start-up (``start.py``): ``redundpost convert samples/line.nc`` from the CLI (best of 5 after one
  untimed warm-up run, so the caches are warm), printed beside ``python -c "import numpy, pinocchio"``
  timed the same way in the same run: the floor no conversion can go under; and the first run
  with an empty cache folder (a fresh install). Wall and CPU time (user + system) both: on the
  loaded shared machine the wall time is mostly waiting for a core.

Figures no benchmark measures yet (the dense CAM end to end, tune -j 2)
are listed as "not measured", not left out. Exit code 1 if a benchmark failed to run or a figure
could not be read from its output (a missed target is reported, not an error).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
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

    def missing(self, name: str, target: str, why: str) -> None:
        self.rows.append((name, "not measured", target, why))

    def error(self, name: str, err: Exception) -> None:
        self.failed += 1
        first = str(err).strip().splitlines()[-1] if str(err).strip() else type(err).__name__
        self.rows.append((name, "FAILED", "-", first[:80]))

    def print(self) -> None:
        widths = [max(len(r[i]) for r in self.rows + [("figure", "measured", "target", "verdict")]) for i in range(3)]
        head = ("figure", "measured", "target", "verdict")
        for r in [head] + self.rows:
            print(f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:<{widths[2]}}  {r[3]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip", nargs="*", default=[], choices=["parse", "sample", "clik", "emit", "check", "convert", "start"])
    skip = set(ap.parse_args(argv).skip)
    t = Table()
    floor_us = None

    if "parse" not in skip:
        try:
            text = run("parse.py")
            ratio, base = number(r"ratio to the baseline ([\d.]+)", text), number(r"baseline .*?: ([\d,]+) blocks/s", text)
            t.add("parse + interpret (200k dense blocks)", number(r"best of 3\): ([\d,]+) blocks/s", text), "blocks/s",
                  400_000, ">=", f"(x{ratio:.0f} the per-line Lark path's {base:,.0f} blocks/s)")
            text = run("parse_kukacnc.py")
            ratio = number(r"ratio to rs274 ([\d.]+)", text)
            t.add("parse + interpret, KUKA.CNC (200k blocks, X1= on each)", number(r"kukacnc: .*?([\d,]+) blocks/s", text),
                  "blocks/s", None, ">=", f"(ratio to the rs274 per-line path {ratio:.2f})")
        except Exception as e:  # noqa: BLE001 - reported in the table, exit code 1
            t.error("parse + interpret", e)

    if "sample" not in skip:
        try:
            text = run("sample.py")
            us, base = number(r"best of 3\).*?([\d.]+) us/block", text), number(r"baseline .*?([\d.]+) us/block", text)
            t.add("sampling (20k short G1 blocks, Moves runs)", us, "us/block", 2.0, "<=",
                  f"(one Segment per block: {base:.2f} us/block)")
        except Exception as e:  # noqa: BLE001
            t.error("sampling", e)

    if "clik" not in skip:
        try:
            text = run("clik.py")
            us = number(r"CLIK loop\s+([\d.]+) us/sample", text)
            floor_us = number(r"Pinocchio floor\s+([\d.]+) us/sample", text)
            t.add("CLIK loop (wing, warm)", us, "us/sample", 1.2, "<=")
            t.add("CLIK / bare computeFrameJacobian loop", us / floor_us, "x", 1.0, "<=",
                  f"(floor {floor_us:.2f} us/sample)")
        except Exception as e:  # noqa: BLE001
            t.error("CLIK", e)

    if "emit" not in skip:
        try:
            text = run("emit.py")
            found = re.findall(r"emit (\S+)\s+([\d.]+) us/block", text)
            if not found:
                raise ValueError(f"no emit figures in\n{text}")
            base = number(r"baseline str\.format.*?([\d.]+) us/block", text)
            for name, us in found:
                t.add(f"emit, {name} writer", float(us), "us/block", 0.6, "<=",
                      f"({float(us) / base:.2f} x str.format one by one, {base:.2f} us/block in the same run)")
        except Exception as e:  # noqa: BLE001
            t.error("emit", e)
    if "check" not in skip:
        try:
            text = run("check.py")
            fk_ratio = number(r"ratio ([\d.]+)", text.split("compiled FK", 1)[1])
            t.add("emitted check (wing: FK + path distance)", number(r"emitted check\s+([\d.]+) us/sample", text),
                  "us/sample", 1.0, "<=", f"(compiled FK / Pinocchio fk_batch {fk_ratio:.2f})")
            t.add("verify (wing, in process)", number(r"verify\s+([\d.]+) us/sample", text), "us/sample", 1.0, "<=")
        except Exception as e:  # noqa: BLE001
            t.error("emitted check", e)

    if "convert" not in skip:
        try:
            text = run("convert.py")
            rows = {}
            for line in text.splitlines():
                m = re.match(r"(.+?)\s+(\d+)\s+([\d.]+)\s+(\d+)\s+([\d.]+)\s+([\d.]+)$", line)
                if m:
                    rows[m.group(1).strip()] = [float(g) for g in m.groups()[1:]]
            if "generated ~500k samples" not in rows or "generated ~100k samples" not in rows:
                raise ValueError(f"convert.py table not found in\n{text}")
            for label, (samples, seconds, per_s, rss, _start) in rows.items():
                us = seconds / samples * 1e6
                if floor_us is not None:
                    t.add(f"end to end, {label}", us / floor_us, "x floor", 2.0, "<=",
                          f"({us:.2f} us/sample, {per_s:,.0f} samples/s)")
                else:
                    t.add(f"end to end, {label}", us, "us/sample", None, "<=", "no floor (clik skipped)")
            small, big = rows["generated ~100k samples"][3], rows["generated ~500k samples"][3]
            t.add("peak RSS ~500k / ~100k samples", big / small, "x", 1.2, "<=", f"({small:.0f} -> {big:.0f} MB; flat memory)")
        except Exception as e:  # noqa: BLE001
            t.error("end to end", e)
    t.missing("end to end, dense CAM (0.5 mm blocks)", "<= 4x floor", "no benchmark yet")

    if "start" not in skip:
        try:
            text = run("start.py")
            warm = number(r"start warm: .*?([\d.]+) s wall", text)
            warm_cpu = number(r"start warm: .*? ([\d.]+) s CPU", text)
            floor = number(r"floor: .*?([\d.]+) s wall", text)
            floor_cpu = number(r"floor: .*? ([\d.]+) s CPU", text)
            fresh = number(r"start fresh: .*?([\d.]+) s wall", text)
            t.add("start: CLI convert samples/line.nc (warm), wall", warm, "s", 0.5, "<=",
                  f"(import numpy, pinocchio: {floor:.2f} s, ratio {warm / floor:.1f})")
            t.add("start: the same, CPU (user + system)", warm_cpu, "s", 0.5, "<=",
                  f"(import numpy, pinocchio: {floor_cpu:.2f} s, ratio {warm_cpu / floor_cpu:.1f})")
            t.add("start: first run after a fresh install (empty caches), wall", fresh, "s", 5.0, "<=")
        except Exception as e:  # noqa: BLE001
            t.error("start-up", e)
    t.missing("tune -j 2", ">= 60 evaluations/s", "no benchmark yet")

    t.print()
    return 1 if t.failed else 0


if __name__ == "__main__":
    sys.exit(main())
