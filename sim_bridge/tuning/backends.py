"""Where tuning evaluations run: a local process pool (default) or a dask.distributed cluster.

A backend maps a picklable function over a list of items and returns the results IN ITEM ORDER
(so a tuning run is reproducible whatever the number of workers or the order of completion),
calling ``on_done(index, result)`` in the calling process as each one completes (progress).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, Protocol

OnDone = Callable[[int, Any], None]


class Backend(Protocol):
    """Runs evaluations; ``close`` releases the workers."""

    name: str
    workers: int

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], on_done: OnDone) -> list[Any]:
        """``[fn(item) for item in items]``, in parallel."""
        ...

    def close(self) -> None:
        """Stop the workers (idempotent)."""


class BackendError(RuntimeError):
    """A backend cannot be started (one line: what and what to do)."""


class ProcessBackend:
    """A ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes (default: every
    core). Workers come from a forkserver: forking the caller directly would copy whatever
    threads it runs (a progress bar's monitor, a dask client) into every worker."""

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            context = multiprocessing.get_context("forkserver")
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context)
        return self._pool

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], on_done: OnDone) -> list[Any]:
        pool = self._executor()
        futures: dict[Future[Any], int] = {pool.submit(fn, item): i for i, item in enumerate(items)}
        results: list[Any] = [None] * len(items)
        for future in as_completed(futures):
            index = futures[future]
            results[index] = future.result()
            on_done(index, results[index])
        return results

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


class DaskBackend:
    """The workers of the dask.distributed scheduler at ``address`` (``Client(address).map``).

    The workers must be able to import this package (same environment). Needs the optional
    ``cluster`` extra: ``pip install 'spherepilot[cluster]'``."""

    name = "dask"

    def __init__(self, address: str, *, timeout_s: float = 20.0) -> None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise BackendError(
                "--scheduler needs dask.distributed: pip install 'spherepilot[cluster]'"
            ) from None
        try:
            self._client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise BackendError(f"cannot reach the dask scheduler at {address}: {exc}") from exc
        workers = self._client.scheduler_info().get("workers", {})
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
        self.address = address

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], on_done: OnDone) -> list[Any]:
        from dask.distributed import as_completed as dask_completed

        futures = self._client.map(fn, list(items), pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        results: list[Any] = [None] * len(items)
        for future in dask_completed(futures):
            i = index[future.key]
            results[i] = future.result()
            on_done(i, results[i])
        return results

    def close(self) -> None:
        self._client.close()
