"""Peak memory against program length: ``redundpost convert`` (with and without ``--status``) and
``redundpost verify`` (with and without ``--status``) on generated point-cloud programs.

The programs are CAM-like point clouds: ``G1 X Y Z A B C F`` blocks of 0.5 mm at F6000 to
F6006 (5 ms a block, so 10M blocks are 13.9 h of motion, under the 24 h cap) along a spiral
from 150 mm to 50 mm around the workpiece origin of ``kr500-rail`` (the tool down, A90 B0 C180,
a slight Z wave; the turns closer together the longer the program, never crossing, so verify
locates every block), so the robot stays in the same place however long the program is and
little but its length changes between sizes. Each run is its own subprocess, started from a helper process of
its own, and its peak RSS is the helper's ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` (the
maximum over the children waited for: with one child per helper, that child's). Bytes per block: ``(RSS(N) - RSS(N0)) / (N - N0)`` against the smallest size N0,
the memory that grows with the program; the ratio ``RSS(N) / RSS(N0)`` is near 1 when memory is
flat in program length.

Options as a user converts such a program: none (the machine's IPO clock, 4 ms on
``kr500-rail``: about 1.4 samples a block, every block end among them; the default rail plan,
which samples the program once more ahead of the run and plans it in windows of 2^14 corridor
samples, about 14 min of motion: from about 170,000 blocks on). ``--ipo S`` and ``--rail R`` pass
other ones; neither changes what is kept per block.

Decimated output (``--decimated``): programs of N lines of 400 mm at F600 along the rail (a
zig-zag, 40 s each, 2,500 IPO samples at 16 ms: ``--decimated`` converts at ``--ipo 0.016 --rail auto``
unless told otherwise), written with ``--dialect linuxcnc`` whose chord
density keeps about one block per 48 samples; verify then compares each block with the tens of
plan samples it spans. Sizes are the programmed lines (default ``400,1000,2000``: 1M, 2.5M, 5M
samples, 21k to 105k blocks; 2000 lines run 22 h, near the 24 h cap; verify's chunk of 4096
blocks is full from the smallest on); B/block is per written block. Only ``convert`` and
``verify`` are run.

Run: ``python benchmarks/memory.py [--sizes 100000,1000000] [--ten-million] [--no-verify] [--decimated]``
(default sizes 0.1M and 1M; ``--ten-million`` adds 10M blocks, a long run).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

STEP_MM = 0.5  # block length
FEED_MM_MIN = 6000  # about: each block adds 0..6 mm/min, so no two in a row are alike
# the CLI as the console script runs it, with this interpreter
BIN = [sys.executable, "-c", "import sys; from redundpost.cli import main; sys.argv[0] = 'redundpost'; main()"]


def program(blocks: int) -> Iterator[str]:
    """A point cloud of ``blocks`` blocks (module docstring)."""
    yield "N1 G90 G21 G17 G94 (generated point cloud)"
    r0, r1 = 150.0, 50.0  # the spiral's outer and inner radius, mm
    theta_end = blocks * STEP_MM / (0.5 * (r0 + r1))  # about the angle the blocks' arc length covers
    yield f"N2 G0 X{r0:.3f} Y0. Z20. A90. B0. C180."
    theta = 0.0
    for i in range(3, blocks + 1):
        r = r0 - (r0 - r1) * min(theta / theta_end, 1.0)
        theta += STEP_MM / r
        x, y, z = r * math.cos(theta), r * math.sin(theta), 0.2 * math.sin(3 * theta)
        yield f"N{i} G1 X{x:.3f} Y{y:.3f} Z{z:.3f} A90. B0. C180. F{FEED_MM_MIN + i % 7}"
    yield "M30"


def write_program(path: Path, blocks: int) -> None:
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        for line in program(blocks):
            fh.write(line + "\n")


def decimated_program(lines: int) -> Iterator[str]:
    """``lines`` lines of 400 mm at F600 across the rail's workspace (module docstring)."""
    yield "N1 G90 G21 G94 (generated long lines)"
    yield "N2 G0 X1500 Y-200 Z400 A0 B90 C0"
    for i in range(lines):
        yield f"N{3 + i} G1 X{1500 + (i % 3) * 5} Y{200 if i % 2 == 0 else -200} F600"
    yield "M30"


def written_blocks(path: Path) -> int:
    """Motion blocks of a written program (its G0/G1 lines, numbered or not)."""
    import re

    motion = re.compile(r"(N\d+ )?G[01] ")
    with open(path, encoding="ascii") as fh:
        return sum(1 for line in fh if motion.match(line))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100000,1000000", help="program lengths in blocks, comma-separated")
    ap.add_argument("--ten-million", action="store_true", help="add a 10,000,000-block program (long)")
    ap.add_argument("--ipo", default=None, help="IPO clock in s (default: the machine's)")
    ap.add_argument("--rail", default=None, help="rail strategy (default: convert's, the plan)")
    ap.add_argument("--no-verify", action="store_true", help="skip verify")
    ap.add_argument("--keep", type=Path, default=None, help="folder for the programs (default: a temporary one)")
    ap.add_argument("--decimated", action="store_true", help="long lines written by linuxcnc's chord density")
    args = ap.parse_args(argv)
    if args.decimated and args.sizes == ap.get_default("sizes"):
        args.sizes = "400,1000,2000"
    if args.decimated:  # its figures are at the 16 ms clock without a rail plan (docstring)
        args.ipo, args.rail = args.ipo or "0.016", args.rail or "auto"
    sizes = sorted({int(s) for s in args.sizes.split(",")} | ({10_000_000} if args.ten_million else set()))
    kinds = ["convert", "convert --status"] + ([] if args.no_verify else ["verify", "verify --status"])
    if args.decimated:
        kinds = ["convert"] + ([] if args.no_verify else ["verify"])
    # ru_maxrss of RUSAGE_CHILDREN is the maximum over all children so far: one child process of
    # this script per measurement keeps the figures apart (each kind runs in its own helper)
    results: dict[str, list[tuple[int, int, float, int]]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for n in sizes:
            stem = f"lines{n}" if args.decimated else f"cloud{n}"
            src = folder / f"{stem}.ngc"
            if not src.exists():
                if args.decimated:
                    src.write_text("\n".join(decimated_program(n)) + "\n", encoding="ascii")
                else:
                    write_program(src, n)
            out = folder / f"{stem}.joint.nc"
            status = folder / f"{stem}.status.csv"
            opts = ((["--ipo", args.ipo] if args.ipo else []) + (["--rail", args.rail] if args.rail else []) + ["-q"]
                    + (["--dialect", "linuxcnc"] if args.decimated else []))
            cmds = {"convert": BIN + ["convert", str(src), "-o", str(out)] + opts,
                    "convert --status": BIN + ["convert", str(src), "-o", str(out), "--status", str(status)] + opts,
                    "verify": BIN + ["verify", str(out), "--against", str(src)],
                    "verify --status": BIN + ["verify", str(out), "--against", str(src), "--status", str(status)]}
            for kind in kinds:
                rss, wall, _, rc = _isolated(cmds[kind])
                if args.decimated and out.exists():  # per written block
                    n = written_blocks(out)
                results[kind].append((n, rss, wall, rc))
                print(f"{kind:17s} {n:>10,d} blocks: peak RSS {rss / 2**20:8.1f} MiB, {wall:7.1f} s, exit {rc}",
                      file=sys.stderr, flush=True)
    print(f"{'run':17s} {'blocks':>11s} {'peak RSS MiB':>13s} {'B/block':>9s} {'ratio':>7s} {'time s':>8s}")
    for kind in kinds:
        rows = results[kind]
        n0, r0 = rows[0][0], rows[0][1] or math.nan
        for n, rss, wall, rc in rows:
            per = (rss - r0) / (n - n0) if n != n0 else float("nan")
            per_text = "-" if n == n0 else f"{per:9.0f}"
            print(f"{kind:17s} {n:>11,d} {rss / 2**20:13.1f} {per_text:>9s} {rss / r0:7.2f} {wall:8.1f}"
                  + ("" if rc in (0, 1) else f"  (exit {rc})"))


def _isolated(cmd: list[str]) -> tuple[int, float, float, int]:
    """Run ``cmd`` from a fresh helper process, so its RUSAGE_CHILDREN holds this command alone:
    the peak RSS (bytes), wall time and CPU time (user + system, s: the figure to compare on a
    loaded machine), exit code."""
    import json

    code = ("import json, resource, subprocess, sys, time\n"
            "t0 = time.perf_counter()\n"
            "done = subprocess.run(json.loads(sys.argv[1]), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)\n"
            "wall = time.perf_counter() - t0\n"
            "sys.stderr.write(done.stderr if done.returncode not in (0, 1) else '')\n"
            "r = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
            "print(json.dumps([r.ru_maxrss * 1024, wall, r.ru_utime + r.ru_stime, done.returncode]))\n")
    done = subprocess.run([sys.executable, "-c", code, json.dumps(cmd)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})
    if done.returncode:
        sys.stderr.write(done.stderr)
        return 0, math.nan, math.nan, done.returncode
    rss, wall, cpu, rc = json.loads(done.stdout)
    return int(rss), float(wall), float(cpu), int(rc)


if __name__ == "__main__":
    main()
