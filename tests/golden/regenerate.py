"""Regenerate the golden files after an intended change: ``python tests/golden/regenerate.py``.

For every ``samples/*.nc`` (and the cutter-location samples ``*.apt`` ``*.cls``) it writes ``tests/golden/<stem>.joint.nc`` and ``<stem>.report.json``
exactly as ``redundpost convert samples/<stem>.<ext> -o ... --report ...`` (default options) does.
Review the diff before committing it.

``--into DIR`` writes the same files into DIR instead (the golden tests under other BLAS kernels
and C libraries run it in a subprocess and compare), and prints the BLAS kernel numpy's OpenBLAS
chose (``blas-core: NAME``, or ``unknown`` where numpy has no OpenBLAS of its own).
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

from redundpost.jobs.convert import ConvertSettings, convert  # noqa: E402


def cases() -> list[Path]:
    """The G-code samples, then the cutter-location ones (APT ``*.apt``, NX CLSF ``*.cls``)."""
    samples = ROOT / "samples"
    return sorted(samples.glob("*.nc")) + sorted([*samples.glob("*.apt"), *samples.glob("*.cls")])


def regenerate(folder: Path = HERE) -> None:
    for src in cases():
        out = folder / f"{src.stem}.joint.nc"
        convert(src, out, ConvertSettings.build(report=folder / f"{src.stem}.report.json"))
        print(f"wrote {out}")


def blas_core() -> str:
    """The kernel name OpenBLAS chose at load time (``OPENBLAS_CORETYPE`` or the CPU's)."""
    import numpy

    libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, "numpy.libs", "*openblas*.so*"))
    for lib in libs:
        handle = ctypes.CDLL(lib)
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            get = getattr(handle, symbol, None)
            if get is not None:
                get.restype = ctypes.c_char_p
                return get().decode()
    return "unknown"


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--into":
        print(f"blas-core: {blas_core()}")
        regenerate(Path(sys.argv[2]))
    else:
        regenerate()
