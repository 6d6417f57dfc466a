"""Start-up: ``redundpost convert samples/line.nc`` from the CLI, warm and after a fresh install.

    python benchmarks/start.py [REPEATS]

- warm: the installed ``redundpost`` command, caches warm (one untimed run first), best of
  REPEATS (default 5) wall and CPU (user + system) times;
- beside it, timed the same way in the same run: ``python -c "import numpy, pinocchio"`` (the
  floor no conversion goes under), and the ratio;
- fresh: the same conversion with an empty cache folder (``REDUNDPOST_CACHE_DIR`` a new
  folder: Lark builds its parsers, as on the first run after ``pip install``), best of 2, each in
  its own new folder. The compiled kernels are a C library built by ``pip install`` (setup.py),
  so nothing is compiled at run time;
- build: what that costs the install, once: ``python setup.py build_ext`` of the library into a
  new temporary folder (the C compiler's time; pip adds its own unpacking and copying).

Every run here may write Python's bytecode cache (``PYTHONDONTWRITEBYTECODE`` is dropped from the
children's environment): an installed package has it (pip compiles it at install), and without it
each start recompiles every module from source (0.1-0.2 s here), which no user pays.

Targets: warm <= 0.5 s, fresh <= 5 s. On the shared 2-core machine the wall time is
mostly waiting for a core when others work; the CPU time is the process's own work.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINE = ROOT / "samples" / "line.nc"


def timed(argv: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run of ``argv`` (raises on failure)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime


def best(argv: list[str], repeats: int, env: dict[str, str] | None = None) -> tuple[float, float]:
    """Best wall and best CPU time of ``repeats`` runs after one untimed warm-up run."""
    subprocess.run(argv, check=True, capture_output=True, cwd=ROOT, env=env)
    runs = [timed(argv, env) for _ in range(repeats)]
    return min(w for w, _ in runs), min(c for _, c in runs)


def command() -> list[str]:
    exe = shutil.which("redundpost", path=str(Path(sys.executable).parent)) or shutil.which("redundpost")
    if exe is None:
        raise SystemExit("the redundpost command is not installed (pip install -e .)")
    return [exe]


def main(repeats: int = 5) -> dict[str, float]:
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)  # the children may keep their bytecode (docstring)
    cli = command()
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        convert = [*cli, "convert", str(LINE), "-o", str(Path(tmp) / "line.nc")]
        out["warm"], out["warm_cpu"] = best(convert, repeats)
        out["floor"], out["floor_cpu"] = best([sys.executable, "-c", "import numpy, pinocchio"], repeats)
        fresh = []
        for i in range(2):
            env = dict(os.environ, REDUNDPOST_CACHE_DIR=str(Path(tmp) / f"cache{i}"))
            fresh.append(timed(convert, env))
        out["fresh"], out["fresh_cpu"] = min(w for w, _ in fresh), min(c for _, c in fresh)
        build = Path(tmp) / "build"
        try:
            out["build"], out["build_cpu"] = timed([sys.executable, "setup.py", "-q", "build_ext", "--build-lib",
                                                    str(build / "lib"), "--build-temp", str(build / "temp")])
        except subprocess.CalledProcessError:  # this interpreter's setuptools is older than pyproject needs
            out["build"] = out["build_cpu"] = float("nan")
    print(f"start warm: CLI convert samples/line.nc  {out['warm']:.3f} s wall, {out['warm_cpu']:.3f} s CPU "
          f"(best of {repeats})")
    print(f"floor: python -c 'import numpy, pinocchio'  {out['floor']:.3f} s wall, {out['floor_cpu']:.3f} s CPU; "
          f"ratio {out['warm'] / out['floor']:.1f} wall, {out['warm_cpu'] / out['floor_cpu']:.1f} CPU")
    print(f"start fresh: empty cache folder  {out['fresh']:.3f} s wall, {out['fresh_cpu']:.3f} s CPU (best of 2)")
    if out["build"] == out["build"]:
        print(f"install: the C library builds in {out['build']:.3f} s wall, {out['build_cpu']:.3f} s CPU")
    else:
        print("install: not measured (python setup.py needs setuptools >= 77 in this interpreter)")
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
