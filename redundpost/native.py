"""The compiled kernels: one C library built at install time, called through ctypes.

Where numpy's per-call overhead (about 1 us a call) costs more than the arithmetic (the CLIK
step's 6x7 algebra, the byte scanner, the line formatter, the look-ahead), the loop is a C function
in ``redundpost/native/*.c``; ``pip install`` compiles all of them into one shared library,
``redundpost/_native<suffix>.so`` (setup.py says how, and why the flags keep the arithmetic
bit-exact). Nothing is compiled at run time: the first run after an install is as fast as any
other, and importing this module costs ctypes and one ``dlopen``.

Why C and not a JIT compiler such as numba (measured on an idle 2-core machine): ``import numba`` alone took 0.2 s
wall on top of numpy + Pinocchio's 0.17 s, loading its cached kernels another 0.1-0.3 s, and the
first run after an install compiled for 12-13 s (the fully inlined CLIK loop: 47 s); a C library
loads in under a millisecond and gcc inlines the whole loop at install time in a few seconds.

Contract of a kernel (``rp.h``): C-contiguous float64 / int64 / uint8 arrays as pointers, sizes as
separate arguments, no allocation, no pointer kept, no global state; ctypes releases the GIL around
each call. Declare one with :func:`function`; an argument declared :data:`F64` and friends is
checked (dtype, C order) on every call, so a wrong array is a TypeError, never a wild write.
The declarations themselves are checked by the compiler: ``tests/unit/core/test_native_signatures.py``
compiles, with gcc and clang, a call of every kernel with the C types its declaration passes
against the kernel's definition, warnings as errors (arity, pointer types, number conversions,
result type), the check cffi's API mode makes at build time, without a binding module to build.

A missing library (the package copied without building it) is :class:`NativeMissing`, a located
one-line error the CLI prints, raised by the first call of any kernel, not at import. So is a stale
one: in a checkout (an editable install), a C source newer than the library means it was edited or
pulled after the last build, and running the old machine code would be silent and wrong; rebuild
with ``pip install -e .`` (or ``python setup.py build_ext --inplace``, setuptools >= 77).
"""

from __future__ import annotations

import ctypes
import importlib.machinery
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from redundpost import signals
from redundpost.errors import RedundpostError

def _data_field_works() -> bool:
    """Whether an array's data pointer is the word after its object header (numpy's
    ``PyArrayObject_fields.data``, what the C API's ``PyArray_DATA`` reads), checked on arrays."""
    try:
        probes = [np.zeros(3), np.zeros((4, 2))[1:], np.arange(5, dtype=np.int64)]
        return all(ctypes.c_void_p.from_address(id(a) + _HEAD).value == a.ctypes.data for a in probes)
    except (ValueError, OverflowError):  # pragma: no cover - another interpreter layout
        return False


_HEAD = object.__basicsize__  # bytes of a PyObject header (16 on 64-bit builds)
_DATA_FIELD = _data_field_works()


class _Array:
    """A ctypes argument type: a C-contiguous numpy array of one dtype (any shape), passed as its
    data pointer; anything else is a TypeError (ctypes.ArgumentError from the call). The checks of
    ``np.ctypeslib.ndpointer`` at a fraction of its cost: its ``obj.ctypes`` chain took 3-5 us per
    array and call (most of a kernel call with ten arrays); here the pointer is read from the
    array's data field (checked at import against ``obj.ctypes.data``, which is the fallback)."""

    def __init__(self, dtype: Any) -> None:
        self.dtype = np.dtype(dtype)

    def from_param(self, obj: Any) -> ctypes.c_void_p:
        if not isinstance(obj, np.ndarray) or obj.dtype != self.dtype or not obj.flags.c_contiguous:
            what = f"{obj.dtype} array, C order {obj.flags.c_contiguous}" if isinstance(obj, np.ndarray) else type(obj).__name__
            raise TypeError(f"needs a C-contiguous {self.dtype} array, got {what}")
        if _DATA_FIELD:
            return ctypes.c_void_p.from_address(id(obj) + _HEAD)
        return ctypes.c_void_p(obj.ctypes.data)  # pragma: no cover


F64 = _Array(np.float64)
"""Argument type: a C-contiguous float64 array (any shape)."""
I64 = _Array(np.int64)
"""Argument type: a C-contiguous int64 array (any shape)."""
U8 = _Array(np.uint8)
"""Argument type: a C-contiguous uint8 array (bytes)."""
INT = ctypes.c_int64
DOUBLE = ctypes.c_double


class NativeMissing(RedundpostError):
    """redundpost's compiled library was not built (installed without a C compiler, or copied)."""


def _find() -> Path | None:
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / f"_native{suffix}"
        if path.is_file():
            return path
    return None


def library_path() -> Path | None:
    """The compiled library's file (None where it is missing): what a cache of results computed
    with its kernels names among its inputs."""
    return _find()


def _stale(path: Path) -> Path | None:
    """The newest C source beside the package (a checkout) that is newer than the library, if any.
    An installed wheel (a ``redundpost-*.dist-info`` folder beside the package) is never stale:
    pip writes its files in archive order, the sources after the library."""
    if any(path.parent.parent.glob(f"{path.parent.name}-*.dist-info")):
        return None
    sources = [*path.parent.glob("native/*.c"), *path.parent.glob("native/*.h")]
    newest = max(sources, key=lambda p: p.stat().st_mtime, default=None)
    if newest is not None and newest.stat().st_mtime > path.stat().st_mtime:
        return newest
    return None


def _load() -> tuple[ctypes.CDLL | None, str]:
    """The library and, where there is none to use, why not (the message's first part)."""
    path = _find()
    if path is None:
        return None, (f"{Path(__file__).resolve().parent}: the compiled library _native*.so is missing; "
                      "reinstall with a C compiler present: pip install . (Debian: apt-get install gcc)")
    newer = _stale(path)
    if newer is not None:
        return None, (f"{path}: the compiled library is older than its source {newer.name}; rebuild it: "
                      "pip install -e . (or, with setuptools >= 77, python setup.py build_ext --inplace)")
    return ctypes.CDLL(str(path)), ""


LIBRARY, _WHY_NOT = _load()
"""The loaded library, or None when it is missing or stale (``_WHY_NOT`` says which)."""


def _missing(name: str) -> Callable[..., Any]:
    def call(*args: Any) -> Any:
        raise NativeMissing(f"{_WHY_NOT} (needed by {name})")
    return call


def function(name: str, restype: Any, *argtypes: Any) -> Callable[..., Any]:
    """The kernel ``name`` of the library with its C signature (ctypes types; arrays as :data:`F64`,
    :data:`I64`, :data:`U8`; integers :data:`INT`; floats :data:`DOUBLE`)."""
    if LIBRARY is None:
        return _missing(name)
    fn = LIBRARY[name]  # a new function object per declaration (getattr caches one per name, so a
    fn.restype = restype  # second declaration would overwrite the first one's argument types)
    fn.argtypes = list(argtypes)

    def call(*args: Any) -> Any:
        try:
            return fn(*args)
        except ctypes.ArgumentError:
            # the array checks (_Array.from_param) are Python code: a signal's Terminated raised
            # there comes out as an ArgumentError ("argument 1: Terminated: ended by SIGHUP"), which
            # would end the run with a traceback and exit 1; it is the signal (redundpost.signals)
            if signals.pending():
                raise signals.Terminated(signals.pending()) from None
            raise

    call.__name__ = call.__qualname__ = name
    return call


PTR = ctypes.c_void_p
"""Argument type: an array's data address, from :func:`address` (for kernels called per sample or
per Newton step from Python with arrays that stay the same over many calls: their addresses are
taken once)."""
_F64_DTYPE = np.dtype(np.float64)


def address(a: np.ndarray, out: bool = False) -> int:
    """The data address of ``a`` for a :data:`PTR` argument, checked as :data:`F64` is (a
    C-contiguous float64 array, else TypeError; ``out``: and writable, for an array the kernel
    writes); the caller keeps ``a`` alive while the address is used."""
    if not isinstance(a, np.ndarray) or a.dtype is not _F64_DTYPE or not a.flags.c_contiguous:
        raise TypeError(f"expected a C-contiguous float64 array, got {type(a).__name__} "
                        f"{getattr(a, 'dtype', '')} {getattr(a, 'shape', '')}")
    if out and not a.flags.writeable:
        raise TypeError("expected a writable array for a kernel's output")
    if _DATA_FIELD:
        return ctypes.c_void_p.from_address(id(a) + _HEAD).value or 0
    return a.ctypes.data  # pragma: no cover
