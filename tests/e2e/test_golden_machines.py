"""The golden files hold on other machines: the same bytes under other BLAS kernels and another
build of the C library's maths.

A machine differs from the one that wrote the golden files in the kernels numpy's OpenBLAS picks
for its CPU (``OPENBLAS_CORETYPE`` picks one by name: Prescott has neither AVX nor FMA, Haswell
has AVX2 and FMA, SkylakeX AVX-512) and in the code glibc picks for ``sin``, ``exp``, ``atan2``
(with FMA or without: ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX`` hides them). Each
differs from another in the last bits of some products and sines; the written program and report
must not (their numbers are written well above that noise). Each variant converts every sample in
a subprocess (``tests/golden/regenerate.py --into``) and compares byte for byte. A variant the CPU
cannot run (a kernel's instructions it lacks) is skipped, saying why.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden"
SAMPLES = sorted((ROOT / "samples").glob("*.nc")) + sorted([*(ROOT / "samples").glob("*.apt"),
                                                            *(ROOT / "samples").glob("*.cls")])


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


FLAGS = _cpu_flags()
X86 = platform.machine() in ("x86_64", "AMD64")

VARIANTS = [
    # (id, environment, expected OpenBLAS kernel name or None, CPU flags the variant needs)
    ("openblas-prescott", {"OPENBLAS_CORETYPE": "Prescott"}, {"Katmai", "Prescott"}, set()),
    ("openblas-haswell", {"OPENBLAS_CORETYPE": "Haswell"}, {"Haswell"}, {"avx2", "fma"}),
    ("openblas-skylakex", {"OPENBLAS_CORETYPE": "SkylakeX"}, {"SkylakeX"}, {"avx512f", "avx512bw", "avx512vl"}),
    ("glibc-without-fma", {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX"}, None, {"fma"}),
]


@pytest.mark.parametrize("env, cores, needs", [v[1:] for v in VARIANTS], ids=[v[0] for v in VARIANTS])
def test_golden_files_hold_under(env: dict[str, str], cores: set[str] | None, needs: set[str], tmp_path: Path) -> None:
    if not X86:
        pytest.skip(f"the variants name x86-64 kernels; this machine is {platform.machine()}")
    missing = needs - FLAGS
    if missing:
        pytest.skip(f"this CPU lacks {' '.join(sorted(missing))}: the variant cannot run (or changes nothing) here")
    run = subprocess.run([sys.executable, str(GOLDEN / "regenerate.py"), "--into", str(tmp_path)],
                         env={**os.environ, **env}, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    core = next(line.split(":", 1)[1].strip() for line in run.stdout.splitlines() if line.startswith("blas-core:"))
    if cores is not None:
        if core == "unknown":
            pytest.skip("numpy carries no OpenBLAS of its own here, so OPENBLAS_CORETYPE picks nothing")
        assert core in cores, f"OpenBLAS ran kernel {core}, not the one asked for ({env})"
    differ = []
    for src in SAMPLES:
        for name in (f"{src.stem}.joint.nc", f"{src.stem}.report.json"):
            if (tmp_path / name).read_bytes() != (GOLDEN / name).read_bytes():
                differ.append(name)
    assert not differ, f"under {env} these differ from their golden files: {', '.join(differ)}"
