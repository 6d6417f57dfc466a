"""The Dask backend of :mod:`redundpost.jobs.executor`: tasks on a ``dask.distributed`` cluster.

Imported only for ``--scheduler ADDRESS`` (it needs the optional extra ``redundpost[dask]``;
without it the import raises :class:`~redundpost.errors.ClusterError`, exit 2, saying so).

``ADDRESS`` is a running scheduler (``tcp://host:8786``, or any address ``dask.distributed``
accepts) or ``local:N``: a cluster of N worker processes (one thread each) on this machine,
started for the run and stopped with it.

Contract, on top of the executor's:

- Connecting is bounded: the scheduler must answer, and have at least one worker, within
  ``connect_timeout_s``; otherwise one :class:`ClusterError` naming the address (exit 2). Every
  worker connected then must run the client's redundpost version (the output is byte-identical
  to a local run only with the same code), or the run is refused before any task.
- One task per item, with a key naming the function and the item's index. The shared object is
  scattered once to every worker (``broadcast``) and reused while the same object is passed again
  (tune's generations). Items are not pure: a retried item runs the function again.
- A worker that dies (killed, out of memory) has its running and queued tasks rescheduled on
  the other workers by the scheduler; an item whose tasks killed ``distributed.scheduler.
  allowed-failures`` + 1 workers (Dask's default: 4) comes back as :class:`TaskLost`.
- Losing the scheduler mid-run (its futures cancelled) ends the run with a :class:`ClusterError`.
- While the executor is open, the ``distributed`` logger is at CRITICAL: Dask would print a
  traceback for each connection problem, which the one error line already says.
- ``close(cancel=True)`` cancels the tasks not finished; the client disconnects and a ``local:N``
  cluster is shut down before close returns. On ``cancel`` (a signal) its worker processes are
  killed first, like a local pool's: closing a Dask worker waits for its running task, which
  would finish and commit its file after the signal.
"""

from __future__ import annotations

import logging
import os
import signal
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from redundpost import __version__
from redundpost.errors import ClusterError, UsageError
from redundpost.jobs.executor_base import Executor, TaskLost

try:
    import dask
    import distributed
except ImportError:  # the optional extra is not installed
    raise ClusterError("--scheduler needs dask.distributed, which is not installed: "
                       "pip install 'redundpost[dask]'") from None


#: Dask's workers sample the stack of the running task every 10 ms for the dashboard's profile;
#: on the CLIK loop (a Python loop around one compiled call per IPO sample) that made a
#: conversion 1.3-2 times slower than in a local process. ``local:N`` starts its workers with the
#: profiler off; for a cluster of your own, start the workers with
#: ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` (the README says so).
PROFILING = "distributed.worker.profile.enabled"


def _worker_version() -> str:
    """Run on every worker: the redundpost version it imports."""
    return __version__


def _call_shared(fn: Callable[..., Any], shared: Any, item: Any) -> Any:
    return fn(shared, item)


def _local_workers(address: str) -> int | None:
    """N of ``local:N`` (UsageError if N is not a positive integer), None for a scheduler address."""
    if not address.startswith("local:"):
        return None
    text = address[len("local:"):]
    if not text.isdigit() or int(text) < 1:
        raise UsageError(f"--scheduler {address}: local:N needs a number of worker processes N >= 1")
    return int(text)


class DaskExecutor(Executor):
    """A client of a Dask scheduler (or of a ``local:N`` cluster it starts); see the module docstring."""

    def __init__(self, address: str, connect_timeout_s: float) -> None:
        self.address = address
        self.cluster: Any = None
        self.client: Any = None
        self._scattered: tuple[Any, Any] | None = None  # (object, its future on the cluster)
        self._running: list[Any] = []
        n_local = _local_workers(address)
        if n_local is None and "://" not in address and ":" not in address:
            raise UsageError(f"--scheduler {address}: expected tcp://HOST:PORT or local:N")
        # dask logs connection trouble as tracebacks on stderr; our errors say it in one line
        self._levels = {name: logging.getLogger(name).level for name in list(logging.root.manager.loggerDict)
                        if name == "distributed" or name.startswith("distributed.")}
        for name in self._levels:
            logging.getLogger(name).setLevel(logging.CRITICAL)
        try:
            if n_local is not None:
                with dask.config.set({PROFILING: False}):
                    self.cluster = distributed.LocalCluster(
                        n_workers=n_local, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, silence_logs=logging.CRITICAL,
                        # no dashboard; the scheduler's small HTTP server on a free port (its
                        # default 8787 taken, by another run say, printed a warning)
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
                address = self.cluster.scheduler_address
            self.client = distributed.Client(address, timeout=connect_timeout_s, set_as_default=False)
        except Exception as err:  # noqa: BLE001 - OSError, TimeoutError, dask's own: one message
            what = ("cannot start a local cluster" if n_local is not None and self.cluster is None
                    else f"cannot reach the Dask scheduler within {connect_timeout_s:g} s")
            self.close()
            raise ClusterError(f"--scheduler {self.address}: {what} ({type(err).__name__}: {err})") from None
        try:
            self.client.wait_for_workers(1, timeout=connect_timeout_s)
        except Exception:  # noqa: BLE001 - dask raises TimeoutError (its own in older versions)
            self.close()
            raise ClusterError(f"--scheduler {self.address}: the scheduler has no workers (waited "
                               f"{connect_timeout_s:g} s); start some with: dask worker {address}") from None
        try:
            versions = self.client.run(_worker_version)
        except Exception as err:  # noqa: BLE001 - a worker that cannot import redundpost
            self.close()
            raise ClusterError(f"--scheduler {self.address}: a worker cannot run redundpost "
                               f"({type(err).__name__}: {err}); install it on every worker") from None
        other = sorted(f"{w} has {v}" for w, v in versions.items() if v != __version__)
        if other:
            self.close()
            raise ClusterError(f"--scheduler {self.address}: workers run another redundpost version than "
                               f"this client's {__version__}: {', '.join(other)}")
        self.workers = max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        return f"--scheduler {self.address} ({self.workers} workers)"

    def _share(self, shared: Any) -> Any:
        if self._scattered is None or self._scattered[0] is not shared:
            self._scattered = (shared, self.client.scatter(shared, broadcast=True, hash=False))
        return self._scattered[1]

    def as_completed(self, fn: Callable[..., Any], items: Sequence[Any],
                     shared: Any = None) -> Iterator[tuple[int, Any]]:
        if not items:
            return
        tag = f"{fn.__name__}-{uuid.uuid4().hex[:12]}"
        try:
            if shared is None:
                futures = [self.client.submit(fn, item, key=f"{tag}-{i}", pure=False)
                           for i, item in enumerate(items)]
            else:
                remote = self._share(shared)
                futures = [self.client.submit(_call_shared, fn, remote, item, key=f"{tag}-{i}", pure=False)
                           for i, item in enumerate(items)]
        except Exception as err:  # noqa: BLE001 - the scheduler went away between tasks
            raise ClusterError(f"--scheduler {self.address}: cannot submit tasks "
                               f"({type(err).__name__}: {err})") from None
        index = {f.key: i for i, f in enumerate(futures)}
        self._running = futures
        try:
            for f in distributed.as_completed(futures, loop=self.client.loop):
                i = index[f.key]
                if f.status == "finished":
                    yield i, f.result()
                elif f.status == "error":
                    err = f.exception()
                    if isinstance(err, distributed.KilledWorker):
                        yield i, TaskLost(f"the workers running it died ({err})")
                    else:
                        raise err
                else:  # cancelled: the scheduler connection is gone
                    raise ClusterError(f"--scheduler {self.address}: lost the scheduler during the run "
                                       f"(task {f.key} {f.status})")
        finally:
            unfinished = [f for f in futures if not f.done()]
            if unfinished:
                try:
                    self.client.cancel(unfinished)
                except Exception:  # noqa: BLE001 - no scheduler to tell: nothing more to cancel
                    pass
            self._running = []

    def close(self, cancel: bool = False) -> None:
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        self._scattered = None
        if client is not None:
            if cancel and self._running:
                try:
                    client.cancel(self._running)
                except Exception:  # noqa: BLE001
                    pass
            try:
                client.close(timeout=10)
            except Exception:  # noqa: BLE001 - closing a client of a dead scheduler
                pass
        if cluster is not None:
            if cancel:  # our own worker processes: ended now, as a local pool's are (no task finishes)
                _kill_workers(cluster)
            try:
                cluster.close(timeout=20)
            except Exception:  # noqa: BLE001 - its workers are ended either way
                pass
        for name, level in self._levels.items():
            logging.getLogger(name).setLevel(level)


def _kill_workers(cluster: Any) -> None:
    """SIGKILL the worker processes of a ``local:N`` cluster: a running task cannot be interrupted
    otherwise (closing a worker waits for it, so a signal would let it finish and commit its
    outputs). Their temporary files stay behind, their locks released with the process: batch's
    sweep removes them. A nanny that restarts its worker meanwhile has it closed with the cluster."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
