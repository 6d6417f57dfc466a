"""The compiled library (redundpost/native.py): built by the install, and a clear refusal without it.

A package copied without building its C library (or installed where no compiler ran) must not
fail with a ctypes traceback deep in a run: the first kernel call raises ``NativeMissing``, which the
CLI prints as one line naming the missing file and the fix, exit code 2, no output file left.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from redundpost import native

ROOT = Path(__file__).resolve().parents[3]

WITHOUT_LIBRARY = """
import importlib.machinery, sys
importlib.machinery.EXTENSION_SUFFIXES[:] = []  # so redundpost.native finds no _native*.so
from redundpost.cli import main
main(sys.argv[1:])
"""


def test_the_library_is_built_and_loaded():
    assert native.LIBRARY is not None, "redundpost/_native*.so was not built (pip install -e . builds it)"
    path = native._find()
    assert path is not None and path.parent == Path(native.__file__).resolve().parent


def test_a_missing_library_is_a_one_line_error_not_a_traceback(tmp_path):
    out = tmp_path / "out.nc"
    done = subprocess.run([sys.executable, "-c", WITHOUT_LIBRARY, "convert", str(ROOT / "samples" / "line.nc"),
                           "-o", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("redundpost: error:")]
    assert len(lines) == 1, done.stderr
    assert "_native" in lines[0] and "is missing" in lines[0] and "pip install" in lines[0], lines[0]
    assert not out.exists()
    assert not list(tmp_path.iterdir())  # no temporary file left either


def test_a_wrong_array_is_refused_before_the_call():
    """An argument declared F64 is checked: an int array or a strided view is a TypeError
    (ctypes.ArgumentError), not a read of the wrong bytes."""
    import ctypes

    import numpy as np
    import pytest

    from redundpost.quality.railmotion import _reversals

    state = np.zeros(2)
    assert _reversals(np.array([0.0, 1.0, 0.0]), 3, state, 0.1) == 1  # up 1, back down: one reversal
    with pytest.raises(ctypes.ArgumentError):
        _reversals(np.array([0, 1, 0]), 3, state, 0.1)
    with pytest.raises(ctypes.ArgumentError):
        _reversals(np.arange(6.0)[::2], 3, state, 0.1)


def test_a_library_older_than_its_sources_is_not_used(tmp_path):
    """In a checkout, a C source edited (or pulled) after the last build: the old machine code is
    refused with the rebuild command, not run."""
    import os
    import shutil

    pkg = tmp_path / "redundpost"
    (pkg / "native").mkdir(parents=True)
    lib = native._find()
    shutil.copy(lib, pkg / lib.name)
    src = pkg / "native" / "railmotion.c"
    shutil.copy(ROOT / "redundpost" / "native" / "railmotion.c", src)
    os.utime(pkg / lib.name, (1_000_000, 1_000_000))
    assert native._stale(pkg / lib.name) == src
    os.utime(src, (999_000, 999_000))
    assert native._stale(pkg / lib.name) is None


def test_two_declarations_of_one_kernel_keep_their_own_signatures():
    import ctypes

    import numpy as np
    import pytest

    as_double = native.function("rp_rail_reversals", native.INT, native.F64, native.INT, native.F64, native.DOUBLE)
    as_int64 = native.function("rp_rail_reversals", native.INT, native.I64, native.INT, native.F64, native.DOUBLE)
    assert as_double(np.array([0.0, 1.0, 0.0]), 3, np.zeros(2), 0.1) == 1
    with pytest.raises(ctypes.ArgumentError):  # the second declaration did not change the first
        as_double(np.array([0, 1, 0]), 3, np.zeros(2), 0.1)
    with pytest.raises(ctypes.ArgumentError):
        as_int64(np.array([0.0, 1.0, 0.0]), 3, np.zeros(2), 0.1)


@pytest.mark.parametrize("compiler, mode", [("gcc", "iso"), ("clang", "gnu"), ("clang", "iso")])
def test_the_kernels_build_with_other_compilers_and_give_the_same_bits(tmp_path, compiler, mode):
    """Every kernel built by another compiler or as plain ISO C11 (``iso``: RP_ISO_C, no GNU
    attributes, vector types or CPU dispatch, as a compiler without them such as MSVC gets;
    -pedantic-errors, no variable-length arrays; ``gnu``: clang with its vector types, as on
    macOS), then the batch FK, whose lanes differ between these builds (GNU vectors of 2 or 4,
    one double twice), compared with the installed library's bit for bit on the KR 500's chain."""
    import ctypes
    import shutil

    import numpy as np

    from redundpost.machine.chain import build_chain, fk_program
    from redundpost.machine.model import load_machine

    cc = shutil.which(compiler)
    if cc is None:
        pytest.skip(f"{compiler} is not installed (.ci/run installs it with apt-get)")
    native_dir = Path(native.__file__).resolve().parent / "native"
    lib = tmp_path / f"{compiler}-{mode}.so"
    iso = ["-std=c11", "-DRP_ISO_C", "-pedantic-errors"] if mode == "iso" else ["-std=c99"]
    sources = sorted(map(str, native_dir.glob("*.c")))
    build = subprocess.run([cc, "-shared", "-fPIC", "-O2", *iso, "-Werror=vla", "-Wall", "-Wextra",
                            "-Wno-unused-parameter", "-Werror", "-ffp-contract=off", "-fno-math-errno",
                            *sources, "-o", str(lib), "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    other = ctypes.CDLL(str(lib))
    m = load_machine("kr500-rail")
    K = build_chain(m.model, m.tcp_fid)
    rng = np.random.default_rng(7)
    Q = rng.uniform(-2.0, 2.0, size=(37, m.model.nq))
    pTw = m.world_T_program.inverse()
    Rpw, tpw = np.ascontiguousarray(pTw.rotation).reshape(9), np.ascontiguousarray(pTw.translation).reshape(3)
    P, R = np.empty((37, 3)), np.empty((37, 3, 3))
    fk_program(K, Q, Rpw, tpw, P, R)
    P2, R2 = np.empty((37, 3)), np.empty((37, 3, 3))
    c = ctypes.c_void_p
    other.rp_fk_program(c(K.ctypes.data), c(Q.ctypes.data), ctypes.c_int64(37), c(Rpw.ctypes.data),
                        c(tpw.ctypes.data), c(P2.ctypes.data), c(R2.ctypes.data))
    assert P.tobytes() == P2.tobytes() and R.tobytes() == R2.tobytes()
    assert np.abs(P).max() > 0.1  # real poses, not two untouched buffers
