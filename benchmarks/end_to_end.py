"""End to end through the CLI: ``redundpost convert`` from parse to written program and report.

    python benchmarks/end_to_end.py [--repeats N] [--no-10x]
    python benchmarks/end_to_end.py --stages     (where the time goes, in process)

Programs (generated in a temporary folder by :func:`generate`, back-and-forth passes
along the rail with a changing tool orientation, F6000):

- long: 20 passes of 20 mm blocks, about 307,000 IPO samples (the wing's geometry, 12.5 x its length);
- dense: 11 passes of 0.5 mm blocks (a CAM point cloud: 132,000 blocks, about 300,000 samples,
  every block end a sample of its own);
- long x 10 (200 passes, about 3.1 M samples): once, for the peak memory only.

Each run is ``redundpost convert IN -o OUT --report R.json -q`` in its own process (the installed
command beside this interpreter), timed by the CPU time (user + system) of that process, read with
``os.wait4`` together with its peak RSS; wall time is printed beside it (on the shared machine the
wall time is mostly waiting for a core). Start-up subtracted: every repeat also converts
``samples/line.nc`` (3,764 samples: imports, kernel loading, machine and parser set-up), and the
figure is the difference per extra sample, ``(T_prog - T_line) / (N_prog - N_line)`` us/sample
(the CLI has no stage timing of its own, so this is the trivial-convert subtraction; the line's
own 3,764 samples are taken out of the count, not only its time).

The floor, timed in this process in every repeat (CPU time): a bare Python loop of
``pin.computeFrameJacobian`` plus reading ``oMf`` at every sample of the solved wing
(``benchmarks/clik.py``'s :func:`time_floor`). The ratios are taken within one repeat and the
medians over the repeats printed. Targets: <= 2.0 x the floor on the long program, <= 4 x on the
dense one; peak RSS of long x 10 / long about 1 (memory flat in program length).

``--stages``: the same two programs converted in this process under cProfile (CPU time), each
stage's cumulative time in us/sample: parse + interpret (the RS274 reader's generator), sampling
(the sampler's generator without the reader it pulls from), CLIK (``ClikSolver.run``, with its
limit check), emit (the dialect's block writer: ``_emit_chunk`` without the emitted check), the
emitted check (FK of the written blocks and midpoints, the tracker's path distance, the segments
it reads), the report (``ReportBuilder.add``), the axis utilisation the feed plan measures
(``AxisUtilisation.add``) and the rest. The profiler's own overhead is in every figure (a few
percent for these chunked stages, more for the per-block Python ones). A conversion of one pass of
0.5 mm blocks before them loads every kernel, so these are steady-state figures; the CLI figures
above include the kernels a long program loads beyond those ``samples/line.nc`` needs.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from clik import time_floor  # noqa: E402  (benchmarks/ is not a package)

LINE = ROOT / "samples" / "line.nc"
WING = ROOT / "samples" / "wing-edge.nc"
PROGRAMS = {"long": (20, 20.0), "dense": (11, 0.5)}  # name: (passes, block length mm)
TARGETS = {"long": 2.0, "dense": 4.0}  # x the floor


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


def command() -> list[str]:
    """The installed ``redundpost`` command of this interpreter's environment."""
    exe = shutil.which("redundpost", path=str(Path(sys.executable).parent)) or shutil.which("redundpost")
    if exe is None:
        raise SystemExit("the redundpost command is not installed (pip install -e .)")
    return [exe]


def convert_once(src: Path, folder: Path) -> dict[str, float]:
    """One CLI conversion of ``src``: CPU s (user + system), wall s, peak RSS MB, IPO samples."""
    report = folder / "r.json"
    argv = command() + ["convert", str(src), "-o", str(folder / "out.nc"), "--report", str(report), "-q"]
    with open(folder / "stderr.txt", "w+b") as err:  # a file, not a pipe: wait4 cannot block on it
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own CPU time and peak RSS
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode not in (0, 1):  # 1: written, verdict failed (still a full conversion)
            err.seek(0)
            raise SystemExit(f"{' '.join(argv)} exited {proc.returncode}:\n{err.read().decode()}")
    samples = json.loads(report.read_text())["samples"]
    return {"cpu": usage.ru_utime + usage.ru_stime, "wall": wall, "rss_mb": usage.ru_maxrss / 1024.0,
            "samples": samples}


def floor_qs():
    """The machine and the solved joint values of the wing (the floor loop's configurations)."""
    from redundpost.machine.model import load_machine
    from redundpost.pipeline import sample_file
    from redundpost.solver.clik import ClikSolver
    from redundpost.solver.settings import ClikSettings

    import numpy as np

    machine = load_machine()
    solver = ClikSolver(machine, ClikSettings.from_machine(machine))
    return machine, np.concatenate([solver.run(c).q for c in sample_file(WING, machine)])


#: stage: (file suffix, function) whose cumulative time it is, less the stages it calls
STAGES = {
    "parse + interpret": (("inputs/rs274/reader.py", "_from_file"), ()),
    "sample": (("path/sampler.py", "sample_program"), ("parse + interpret",)),
    "CLIK": (("solver/clik.py", "run"), ()),
    "emit": (("jobs/convert.py", "_emit_chunk"), ("emitted check",)),
    "emitted check": (("jobs/convert.py", "add"), ()),
    "report": (("quality/report.py", "add"), ()),
    "feed plan measure": (("redundpost/feedlimit.py", "add"), ()),
}


def stages(paths: dict[str, Path], folder: Path) -> None:
    """Per-stage CPU time of an in-process conversion of each program (see the docstring)."""
    from redundpost.jobs.convert import ConvertSettings, convert

    warm = folder / "warm.nc"  # one pass of 0.5 mm blocks: past every size at which a kernel loads
    generate(warm, 1, 0.5)
    convert(warm, folder / "warm.joint.nc", ConvertSettings.build())  # kernels loaded before profiling
    for name, path in paths.items():
        prof = cProfile.Profile(time.process_time)
        c0 = time.process_time()
        prof.enable()
        r = convert(path, folder / "out.nc", ConvertSettings.build(report=folder / "r.json"))
        prof.disable()
        total = time.process_time() - c0
        n = r.report["samples"]
        prof.create_stats()
        cum = {}
        for stage, ((suffix, func), _) in STAGES.items():
            cum[stage] = sum(v[3] for k, v in prof.stats.items() if k[0].endswith(suffix) and k[2] == func)
        own = {stage: cum[stage] - sum(cum[s] for s in less) for stage, (_, less) in STAGES.items()}
        parts = ", ".join(f"{stage} {t / n * 1e6:.2f}" for stage, t in own.items())
        rest = total - sum(own.values())
        print(f"stages {name} ({n} samples, {total / n * 1e6:.2f} us/sample CPU in process, profiled): "
              f"{parts}, other {rest / n * 1e6:.2f} us/sample")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-10x", dest="tenfold", action="store_false", help="skip the 10x-length memory run")
    ap.add_argument("--stages", action="store_true", help="per-stage CPU time in process (cProfile), nothing else")
    args = ap.parse_args(argv)
    if args.stages:
        with tempfile.TemporaryDirectory() as tmp:
            paths = {}
            for name, (passes, step) in PROGRAMS.items():
                paths[name] = Path(tmp) / f"{name}.nc"
                generate(paths[name], passes, step)
            stages(paths, Path(tmp))
        return 0
    machine, qs = floor_qs()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = {}
        for name, (passes, step) in PROGRAMS.items():
            paths[name] = folder / f"{name}.nc"
            generate(paths[name], passes, step)
        convert_once(LINE, folder)  # warm-up: caches (kernels, parsers) loaded or built, untimed
        convert_once(paths["long"], folder)
        rows: dict[str, list[dict[str, float]]] = {k: [] for k in ["line", "floor", *PROGRAMS]}
        for _ in range(args.repeats):  # interleaved: a change of the machine's load hits all of them
            rows["floor"].append({"cpu": time_floor(machine, qs) / len(qs)})
            rows["line"].append(convert_once(LINE, folder))
            for name in PROGRAMS:
                rows[name].append(convert_once(paths[name], folder))
        ten = None
        if args.tenfold:
            big = folder / "long10.nc"
            generate(big, PROGRAMS["long"][0] * 10, PROGRAMS["long"][1])
            ten = convert_once(big, folder)

    med = statistics.median
    floor_us = med(r["cpu"] for r in rows["floor"]) * 1e6
    line = rows["line"]
    print(f"floor (bare computeFrameJacobian + oMf loop, {len(qs)} wing samples, CPU): {floor_us:.3f} us/sample, "
          f"median of {args.repeats}")
    print(f"start-up (CLI convert of samples/line.nc, {int(line[0]['samples'])} samples): "
          f"{med(r['cpu'] for r in line):.2f} s CPU, {med(r['wall'] for r in line):.2f} s wall, "
          f"peak RSS {med(r['rss_mb'] for r in line):.0f} MB")
    for name in PROGRAMS:
        runs = rows[name]
        us = [(r["cpu"] - b["cpu"]) / (r["samples"] - b["samples"]) * 1e6 for r, b in zip(runs, line)]
        wall_us = [(r["wall"] - b["wall"]) / (r["samples"] - b["samples"]) * 1e6 for r, b in zip(runs, line)]
        ratios = [u / (f["cpu"] * 1e6) for u, f in zip(us, rows["floor"])]
        n = int(runs[0]["samples"])
        ratio = med(ratios)
        print(f"end to end {name}: {n} samples, {med(r['cpu'] for r in runs):.2f} s CPU "
              f"({med(r['wall'] for r in runs):.2f} s wall) per run; start-up subtracted "
              f"{med(us):.2f} us/sample CPU ({med(wall_us):.2f} wall), {1e6 / med(us):,.0f} samples/s; "
              f"ratio to the floor {ratio:.2f} (runs {', '.join(f'{x:.2f}' for x in ratios)}); "
              f"target <= {TARGETS[name]:g}: {'met' if ratio <= TARGETS[name] else 'MISSED'}; "
              f"peak RSS {med(r['rss_mb'] for r in runs):.0f} MB")
    if ten is not None:
        one = med(r["rss_mb"] for r in rows["long"])
        print(f"memory: long {int(rows['long'][0]['samples'])} samples peak RSS {one:.0f} MB, long x 10 "
              f"{int(ten['samples'])} samples {ten['rss_mb']:.0f} MB: ratio {ten['rss_mb'] / one:.2f} "
              f"(flat: ~1; {ten['cpu']:.1f} s CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
