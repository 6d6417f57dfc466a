"""Peak memory and time of ``convert --time-law optimal`` against the trapezoid law, on point clouds
that never rest.

The programs are benchmarks/memory.py's point clouds (``G1`` blocks of 1 mm along a spiral at
F3000-F3006, about six IPO samples a block at kr500-rail's 4 ms): the tool never stops between the
program's start and its end, so the optimal law's whole program is one rest-to-rest stretch, timed
in receding windows (``redundpost.timeoptimal.WINDOW``). Each size is converted under both laws,
each run in its own subprocess started from a helper process of its own (benchmarks/memory.py's
``_isolated``: the peak RSS is that child's ``ru_maxrss``), with convert's defaults otherwise (the
rail plan; the optimal law verifies what it wrote, as convert does). Printed per size: each law's
peak RSS, wall and CPU time (user + system: on a loaded machine the wall time is mostly waiting),
the optimal law's over the trapezoid's (the memory and the CPU time ratios), and each law's RSS
over its RSS at the smallest size (near 1: flat in program length).

Run: ``python benchmarks/optimal_memory.py [--sizes 30000,100000,300000] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from memory import BIN, _isolated, write_program  # noqa: E402

LAWS = ("trapezoid", "optimal")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="30000,100000,300000", help="program lengths in blocks, comma-separated")
    ap.add_argument("--keep", type=Path, default=None, help="folder for the programs (default: a temporary one)")
    args = ap.parse_args(argv)
    sizes = sorted({int(s) for s in args.sizes.split(",")})
    rows: list[tuple[int, dict[str, tuple[int, float, float, int]]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for n in sizes:
            src = folder / f"cloud{n}.ngc"
            if not src.exists():
                write_program(src, n)
            got = {}
            for law in LAWS:
                out = folder / f"cloud{n}.{law}.nc"
                got[law] = _isolated(BIN + ["convert", str(src), "-o", str(out), "-q", "--time-law", law])
                rss, wall, cpu, rc = got[law]
                print(f"{law:9s} {n:>9,d} blocks: peak RSS {rss / 2**20:8.1f} MiB, {wall:7.1f} s wall, "
                      f"{cpu:7.1f} s CPU, exit {rc}", file=sys.stderr, flush=True)
            rows.append((n, got))
    base = rows[0][1]
    print(f"{'blocks':>9s} {'trap MiB':>9s} {'opt MiB':>8s} {'RSS ratio':>9s} {'trap wall':>9s} {'opt wall':>8s} "
          f"{'trap CPU':>8s} {'opt CPU':>7s} {'CPU ratio':>9s} {'trap flat':>9s} {'opt flat':>8s}")
    for n, got in rows:
        (rt, wt, ut, ct), (ro, wo, uo, co) = got["trapezoid"], got["optimal"]
        print(f"{n:>9,d} {rt / 2**20:9.1f} {ro / 2**20:8.1f} {ro / rt:9.2f} {wt:9.1f} {wo:8.1f} {ut:8.1f} {uo:7.1f} "
              f"{uo / ut:9.2f} {rt / base['trapezoid'][0]:9.2f} {ro / base['optimal'][0]:8.2f}"
              + ("" if ct in (0, 1) and co in (0, 1) else f"  (exit {ct}, {co})"))


if __name__ == "__main__":
    main()
