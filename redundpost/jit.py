"""Compiled kernels and where their machine code is cached.

``kernel`` is ``numba.njit`` with an on-disk cache in the per-user cache folder
(:mod:`redundpost.cachedir`, subfolder ``numba-<version>``), never in the install tree. A folder
that cannot be created or written only costs time: the kernels are compiled in memory on every
run instead.

Loading a cached kernel (start-up, issue 15): numba refreshes its whole compiler context first
(imports and installs every implementation registry: about 0.3 s of a 1 s start), which only
compiling needs. :meth:`_Cache.load_overload` loads the machine code with the runtime (NRT)
initialised and nothing else; on a cache miss numba compiles, and its compiler refreshes the
context itself (``CompilerBase.__init__``), then with the registries loaded as
:func:`_load_registries_without_scipy` says.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from numba import njit
from numba.core.caching import FunctionCache, UserProvidedCacheLocator
from numba.core.caching import CompileResultCacheImpl

from redundpost.cachedir import CACHE_ENV, cache_folder  # noqa: F401  (CACHE_ENV: the variable's name)


def cache_root() -> Path | None:
    """The folder kernels are cached in (created if missing), or None where no writable one exists."""
    return cache_folder(f"numba-{numba.__version__}")


_ROOT = cache_root()


class _Locator(UserProvidedCacheLocator):
    """numba's user-directory locator pointed at :func:`cache_root` (not at ``NUMBA_CACHE_DIR``)."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        assert _ROOT is not None
        self._cache_path = str(_ROOT / self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> "_Locator | None":
        if _ROOT is None or not os.path.exists(py_file):
            return None
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:
            return None
        return self


class _Impl(CompileResultCacheImpl):
    _locator_classes = [_Locator]


_REGISTRIES_READY = False


def _load_registries_without_scipy() -> None:
    """Import numba's array implementations without importing ``scipy.linalg`` (start-up time).

    The first time numba compiles or loads any kernel it imports its implementation registries;
    one of them, ``numba.np.arraymath``, probes for BLAS at import by importing
    ``scipy.linalg.cython_blas``, which imports all of ``scipy.linalg`` (about 0.3 s of a ~1 s
    start on an idle 2-core machine, 1.5 s under load; issue 15). The probe only picks BLAS over a
    plain loop for ``np.convolve``/``np.correlate`` inner products, which no kernel here uses;
    numba's own linear algebra (``np.dot``, ``np.linalg``) still calls the real ``ensure_blas`` /
    ``ensure_lapack`` when it is compiled, so a kernel that used it would still get scipy's BLAS.
    So the probe is answered "no BLAS" while ``arraymath`` is imported, and the real function is
    put back right after. Done once per process, before the first kernel is loaded; a no-op if
    numba's layout differs (then numba imports scipy as usual: slower, same results).
    """
    global _REGISTRIES_READY
    if _REGISTRIES_READY:
        return
    _REGISTRIES_READY = True
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    try:
        from numba.np import linalg
    except ImportError:  # pragma: no cover - another numba layout
        return
    real = getattr(linalg, "ensure_blas", None)
    if real is None:  # pragma: no cover
        return

    def no_blas_probe() -> None:
        raise ImportError("BLAS probe skipped at start-up (redundpost.jit)")

    linalg.ensure_blas = no_blas_probe
    try:
        from numba.np import arraymath
    finally:
        linalg.ensure_blas = real
    if getattr(arraymath, "ensure_blas", None) is no_blas_probe:
        arraymath.ensure_blas = real


class _Cache(FunctionCache):
    _impl_class = _Impl

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        """The cached overload for ``sig`` with only the runtime initialised (module docstring);
        None on a miss, after readying the registries for the compile that follows."""
        from numba.core.runtime import rtsys

        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            found = self._load_overload(sig, target_context)
            if found is not None:
                return found
        _load_registries_without_scipy()
        return None


def kernel(func: Callable[..., Any] | None = None, *, inline: bool = False) -> Any:
    """``numba.njit(func)`` cached in :func:`cache_root` where there is one, uncached otherwise.

    ``@kernel(inline=True)``: numba inlines the function into its compiled callers at the IR
    level (``njit(inline="always")``; it stays callable from Python too). A call between compiled
    functions costs some 10-40 ns (reference counts of every array argument, no optimisation
    across it), which for the chain's 3x3 products and the CLIK step's small helpers was most of
    their time (issue 15: the chain's FK + Jacobian 0.84 us/sample as calls, 0.31 us inlined).
    Inlining does not change the floating-point operations (no fast-math), so results are the
    same bit for bit. It costs compile time, paid once per machine (then cached): inlining every
    CLIK helper into the loop made the loop 0.64-0.87 x a bare ``computeFrameJacobian`` loop but
    the first run's compile 47 s CPU (10 s before); so only the chain's 3x3 products, the CLIK
    step's leaf helpers and the visit itself are inlined (13 s CPU first run, the loop 0.94-1.27 x).
    """
    if func is None:
        return lambda f: kernel(f, inline=inline)
    dispatcher = njit(inline="always")(func) if inline else njit(func)
    if _ROOT is not None:
        try:
            dispatcher._cache = _Cache(dispatcher.py_func)
        except RuntimeError:  # no locator: the folder went away between the check and here
            pass
    return dispatcher
