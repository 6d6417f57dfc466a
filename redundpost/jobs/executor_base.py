"""The interface every executor implements (:class:`Executor`) and the result of a lost task
(:class:`TaskLost`); the contract is in :mod:`redundpost.jobs.executor`'s docstring. Its own module
so that the local executor there and the Dask one in :mod:`redundpost.jobs.dask_executor` both
build on it without importing each other."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from redundpost import signals


@dataclass(frozen=True)
class TaskLost:
    """The result of an item whose worker died without finishing it (and no retry succeeded)."""

    message: str


class Executor:
    """Maps a function over items somewhere; see the module docstring for the contract."""

    #: parallel task slots (worker processes x threads); ``describe`` says where they are
    workers: int = 1

    def as_completed(self, fn: Callable[..., Any], items: Sequence[Any],
                     shared: Any = None) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def map(self, fn: Callable[..., Any], items: Sequence[Any], shared: Any = None) -> Iterator[Any]:
        """The results in item order (each yielded as soon as it and all before it are done)."""
        done: dict[int, Any] = {}
        nxt = 0
        for i, result in self.as_completed(fn, items, shared):
            done[i] = result
            while nxt in done:
                yield done.pop(nxt)
                nxt += 1

    def describe(self) -> str:
        return f"-j {self.workers}"

    def close(self, cancel: bool = False) -> None:
        """Release the workers; ``cancel``: drop the items not yet started."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            signals.unwinding()  # cleanup is never interrupted by a second signal
        self.close(cancel=exc_type is not None)
