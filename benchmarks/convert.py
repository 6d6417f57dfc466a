"""End-to-end conversion speed (parse + sample + CLIK + emit + report) and peak memory.

    python benchmarks/convert.py

Runs each case in a fresh subprocess (so each peak RSS is that run's own); inside it a small
conversion first pays the one-time start-up (numba loading its cached kernels), printed apart: the bundled wing sample (~24,600 IPO samples) and
generated programs of ~100,000 and ~500,000 samples (back-and-forth passes over the wing with a
changing tool orientation). Prints IPO samples per second and the peak resident memory; flat
memory means the two generated sizes peak at about the same RSS. Target: >= 50,000 samples/s.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def generate(path: Path, passes: int, step_mm: float = 20.0) -> None:
    """Back-and-forth passes over x 0..6000 mm, ``step_mm`` blocks (20: wing-like; 0.5: a dense
    CAM point cloud), F6000, orientation varying."""
    lines = ["G90 G21 G94", "G0 X0 Y0 Z20 A90 B0 C180", "G1 Z0 F6000"]
    n = round(6000 / step_mm)
    for k in range(passes):
        xs = [i * step_mm for i in (range(0, n + 1) if k % 2 == 0 else range(n, -1, -1))]
        y = -30.0 + (k % 13) * 5.0
        for x in xs:
            u = x / 6000.0
            lines.append(f"G1 X{x:g} Y{y + 5 * math.sin(6 * math.pi * u):.3f} Z{3 * u:.3f} "
                         f"A{90 + 4 * math.sin(math.pi * u):.3f} B{5 * math.sin(2 * math.pi * u):.3f} C180")
    lines += ["G1 Z20", "M30"]
    path.write_text("\n".join(lines) + "\n")


def one(src: str) -> None:
    """Child process: one small conversion (loads numba's cached kernels: the per-process start-up
    cost), then ``src``; prints samples, seconds, start-up seconds and peak RSS as JSON."""
    from redundpost.jobs.convert import ConvertSettings, convert

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        convert(ROOT / "samples" / "line.nc", Path(tmp) / "warm.nc", ConvertSettings.build())
        t1 = time.perf_counter()
        r = convert(src, Path(tmp) / "out.nc", ConvertSettings.build(report=Path(tmp) / "r.json"))
        dt = time.perf_counter() - t1
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"samples": r.report["samples"], "seconds": dt, "startup_s": t1 - t0, "peak_rss_mb": rss_mb}))


def run_child(src: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--one", str(src)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    wing = ROOT / "samples" / "wing-edge.nc"
    run_child(wing)  # warm-up: numba compiles or loads its cache
    with tempfile.TemporaryDirectory() as tmp:
        cases = [("wing-edge.nc", wing)]
        for passes, label in ((7, "generated ~100k samples"), (34, "generated ~500k samples")):
            path = Path(tmp) / f"gen{passes}.nc"
            generate(path, passes)
            cases.append((label, path))
        print(f"{'program':<26} {'samples':>9} {'seconds':>8} {'samples/s':>10} {'peak RSS MB':>12} {'start-up s':>11}")
        for label, path in cases:
            r = run_child(path)
            print(f"{label:<26} {r['samples']:>9} {r['seconds']:>8.2f} {r['samples'] / r['seconds']:>10.0f}"
                  f" {r['peak_rss_mb']:>12.1f} {r['startup_s']:>11.2f}")
    print("samples/s: parse + sample + CLIK + emit + report + emitted-path check, after the process's")
    print("one-time start-up (numba loading its cached kernels, timed on samples/line.nc: start-up s)")
    print("target: >= 50,000 samples/s on one core; peak memory flat in program length")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--one":
        one(sys.argv[2])
    else:
        main()
