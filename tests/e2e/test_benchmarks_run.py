"""The quick benchmarks still run and print their figures (nothing else runs them in CI, and a
benchmark that stopped running after an API change went unnoticed twice). Each is run as a user
runs it, ``python benchmarks/NAME.py``, and must exit 0 and print the figure its docstring
promises. The figures themselves are not judged here: the machine is shared and noisy
(docs/performance.md); the long ones (end to end, memory, tune, LinuxCNC, the cluster) are left
out for their minutes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

QUICK = {
    "parse.py": r"blocks/s",
    "sample.py": r"ratio to the baseline",
    "clik.py": r"us/sample",
    "emit.py": r"us/block",
    "check.py": r"emitted check <= 1 us/sample",
    "multiturn.py": r"vs 10 turns",
    "collision.py": r"us/sample",
    "status.py": r"ratio status / CLIK",
    "five_axis.py": r"peak speed",
    "topp.py": r"toppra",
}


@pytest.mark.parametrize("name", sorted(QUICK))
def test_the_benchmark_runs_and_prints_its_figure(name: str) -> None:
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / name)], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-3000:])
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
    assert QUICK[name] in done.stdout + done.stderr, done.stdout[-2000:]
