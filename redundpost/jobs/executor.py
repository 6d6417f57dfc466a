"""Where the parallel work of ``batch`` and ``tune`` runs: a local process pool or a Dask cluster.

An executor maps one module-level function over a list of items and hands the results back to
the client. Both backends keep the same contract, so the jobs do not know where they run:

- ``as_completed(fn, items, shared)`` yields ``(index, result)`` as each item finishes;
  ``map(fn, items, shared)`` yields the results in item order. ``fn`` is a module-level function
  (pickled by reference, so every worker must import the same redundpost), called as ``fn(item)``,
  or ``fn(shared, item)`` when ``shared`` is given. ``shared`` travels once per worker process, not
  once per task (tune's sampled path is the same for every evaluation).
- A dead worker process (killed from outside, out of memory): a local pool cannot finish its
  items elsewhere, so the run ends with :class:`~redundpost.errors.WorkerError` (exit 1); on a
  cluster the scheduler reruns them on other workers, and only an item whose tasks killed several
  workers comes back as a :class:`TaskLost` result (batch reports it as that file's error, tune
  stops with it). Exceptions raised by ``fn`` itself propagate (the jobs catch their own per-item
  errors in ``fn``).
- Signals (:mod:`redundpost.signals`): local worker processes get the CLI's handlers; a signal in
  a worker ends that worker once its ``fn`` has unwound (convert removes its temporary files).
  A local worker ends with its parent: a parent killed outright (SIGKILL, no handler runs) leaves
  no worker converting the rest of the queue or waiting for work under init.
- ``close()`` (also on leaving the ``with`` block) is idempotent. Leaving on an exception (a
  signal's :class:`~redundpost.signals.Terminated`, Ctrl-C) first calls
  :func:`redundpost.signals.unwinding`, then ends the work at once: a local pool's pending items
  are cancelled and its running workers get SIGTERM (each removes its temporary files and exits;
  killed after 30 s), all joined before close returns; a cluster's unfinished tasks are cancelled
  and the worker processes of a ``local:N`` cluster are killed (a task already running on a
  worker of a cluster of one's own cannot be interrupted: it finishes on its own and, writing
  through :mod:`redundpost.files`, leaves a complete output or none).

Backends, chosen by :func:`open_executor`:

- :class:`LocalExecutor` (the default, no Dask needed): N forked processes
  (:class:`concurrent.futures.ProcessPoolExecutor`); N = 1 runs in the calling process.
- :class:`redundpost.jobs.dask_executor.DaskExecutor` for ``--scheduler ADDRESS``
  (``tcp://host:port`` of a running ``dask scheduler``, or ``local:N`` for a cluster of N worker
  processes started and stopped with the run). Its module, and Dask, are imported only then.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from redundpost import signals
from redundpost.errors import WorkerError
from redundpost.jobs.executor_base import Executor
from redundpost.jobs import CONNECT_TIMEOUT_S  # noqa: F401  (defined beside the jobs: the CLI reads it)


# --- local processes ----------------------------------------------------------------------------

_SHARED: dict[int, Any] = {}  # in a pool process: the shared objects of this pool, by id


def _install_shared(objects: dict[int, Any], parent_pid: int) -> None:
    """Pool initializer: the CLI's signal handlers (inherited through fork, set anew under spawn,
    without the parent's state), the end of the worker with its parent (:func:`_exit_with_parent`)
    and the shared objects, once per process."""
    signals.install()
    _exit_with_parent(parent_pid)
    _blas_one_thread()
    _SHARED.clear()
    _SHARED.update(objects)


def _blas_one_thread() -> None:
    """One OpenBLAS thread in this worker: the pool's processes share the cores already, and
    OpenBLAS's own threads (one per core, spinning a while after each call) took them from the
    other workers (a --no-robust tune evaluation: 39 ms of workers' CPU with them, 32 without).
    Best effort: numpy's bundled OpenBLAS, found among the loaded libraries; else nothing."""
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and "/" in line})
    except OSError:
        return
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                     "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.argtypes = [ctypes.c_int]
                fn.restype = None
                fn(1)
                return


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _exit_with_parent(parent_pid: int) -> None:
    """A worker whose parent is gone (``kill -9`` of the batch or tune process) must not convert the
    rest of the queue and then wait forever under init: on Linux the kernel sends it SIGTERM when
    its parent dies (``prctl(PR_SET_PDEATHSIG)``; the handler ends it as a signal to the run does,
    its temporary files removed), and a parent that died before that request was made ends it here
    (its parent pid is no longer ``parent_pid``). Elsewhere a thread looks at the parent pid once a
    second and sends the same SIGTERM."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0:
                if os.getppid() != parent_pid:
                    os._exit(signals.exit_code(signal.SIGTERM))
                return
        except (OSError, AttributeError):
            pass  # no prctl: the watching thread below

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    if os.getppid() != parent_pid:
        os._exit(signals.exit_code(signal.SIGTERM))
    threading.Thread(target=watch, name="redundpost-parent-watch", daemon=True).start()


def _run_in_worker(fn: Callable[..., Any], key: int | None, item: Any) -> Any:
    """``fn`` in a pool process: a signal ends the process once ``fn`` has unwound (convert has
    removed its temporary files); the pool would otherwise keep an idle worker alive, or orphan it."""
    try:
        return fn(item) if key is None else fn(_SHARED[key], item)
    except (signals.Terminated, KeyboardInterrupt) as err:
        signals.unwinding()
        os._exit(signals.exit_code(err.signum if isinstance(err, signals.Terminated) else signal.SIGINT))


def _end_workers(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: pending tasks cancelled, running workers sent SIGTERM (each removes its
    temporary files and exits), killed if still alive after 30 s; all joined."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            try:
                os.kill(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for p in procs:
        p.join(timeout=30)
        if p.is_alive():
            p.kill()
            p.join(timeout=5)


class LocalExecutor(Executor):
    """``workers`` forked processes on this machine; 1 runs every item in the calling process.

    The pool starts at the first call, its processes receive the shared object of that call
    (the pool initializer); a later call with another shared object starts a new pool.
    """

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(1, int(workers))
        self._pool: ProcessPoolExecutor | None = None
        self._shared_key: int | None = None
        self._shared_obj: Any = None

    def _pool_for(self, shared: Any) -> ProcessPoolExecutor:
        key = id(shared)
        if self._pool is not None and (self._shared_key != key or self._shared_obj is not shared):
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._pool is None:
            ctx = mp.get_context("fork" if os.name == "posix" else "spawn")
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_install_shared,
                                             initargs=({key: shared} if shared is not None else {}, os.getpid()))
            self._shared_key, self._shared_obj = key, shared
        return self._pool

    def as_completed(self, fn: Callable[..., Any], items: Sequence[Any],
                     shared: Any = None) -> Iterator[tuple[int, Any]]:
        if self.workers == 1:
            for i, item in enumerate(items):
                yield i, (fn(item) if shared is None else fn(shared, item))
            return
        if not items:
            return
        pool = self._pool_for(shared)
        key = None if shared is None else id(shared)
        futures = {pool.submit(_run_in_worker, fn, key, item): i for i, item in enumerate(items)}
        pending: set[Future[Any]] = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=futures.__getitem__):
                    try:
                        result = f.result()
                    except BrokenProcessPool:
                        self.close(cancel=True)
                        unfinished = len(pending) + sum(1 for g in done if g.exception() is not None)
                        raise WorkerError(f"a worker process died (killed from outside or out of memory) with "
                                          f"{unfinished} of {len(items)} tasks unfinished; their outputs "
                                          f"were not written") from None
                    yield futures[f], result
        finally:
            for f in pending:
                f.cancel()

    def close(self, cancel: bool = False) -> None:
        """``cancel``: end the workers now (see the module docstring); else wait for them."""
        pool, self._pool = self._pool, None
        if pool is not None:
            if cancel:
                _end_workers(pool)
            else:
                pool.shutdown(wait=True)
        self._shared_key, self._shared_obj = None, None


# --- choosing one -------------------------------------------------------------------------------



def open_executor(scheduler: str | None = None, jobs: int | None = None,
                  connect_timeout_s: float = CONNECT_TIMEOUT_S) -> Executor:
    """The executor for ``--scheduler`` / ``-j``: a local pool of ``jobs`` processes (default: the
    number of cores) without a scheduler; a Dask client with one (``jobs`` must then be None).

    Raises :class:`~redundpost.errors.UsageError` for both at once or a malformed address and
    :class:`~redundpost.errors.ClusterError` when Dask is missing or the scheduler cannot be
    reached within ``connect_timeout_s`` (both exit 2).
    """
    from redundpost.errors import UsageError

    if scheduler is None:
        return LocalExecutor(jobs or os.cpu_count() or 1)
    if jobs is not None:
        raise UsageError("-j/--jobs sets the local processes; with --scheduler the cluster's workers do "
                         "the work (local:N for N local worker processes)")
    if not (connect_timeout_s > 0):
        raise UsageError(f"--connect-timeout must be a positive number of seconds, got {connect_timeout_s:g}")
    from redundpost.jobs import dask_executor  # imports dask.distributed, or says how to install it

    return dask_executor.DaskExecutor(scheduler, connect_timeout_s)
