"""Executors: where the runs of a batch execute.

All three give identical results, because a run is a pure function of its
:class:`~cableid.pipeline.spec.RunTask` (the seed is in the task) and results are put back in
batch order whatever order they complete in.

``serial``
    In this process, one run after another (debugging, and the reference for speed-ups).
``process`` (default)
    A local process pool (``spawn`` start method) with one worker per core; BLAS libraries are
    limited to one thread per worker so that workers do not oversubscribe the cores.
``dask``
    A Dask ``distributed`` cluster: an existing scheduler (``scheduler="tcp://host:8786"``)
    or, without an address, a ``LocalCluster`` of worker processes that is closed afterwards.
    Workers must be able to import :mod:`cableid` and see the input and output paths.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from cableid.errors import PipelineError

EXECUTORS = ("process", "dask", "serial")
"""Names accepted by :func:`make_executor`."""

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Executor(Protocol):
    """Maps a picklable function over tasks, yielding ``(index, result)`` as they complete."""

    name: str
    workers: int

    def imap(
        self, fn: Callable[[Any], Any], tasks: Sequence[Any],
        on_error: Callable[[int, BaseException], Any],
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(i, fn(tasks[i]))`` in completion order; a task whose worker died yields
        ``(i, on_error(i, exc))`` instead."""
        ...


def default_workers() -> int:
    """Number of usable cores (at least 1)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


class SerialExecutor:
    """Run the tasks in this process, in order."""

    name = "serial"

    def __init__(self, workers: int | None = None) -> None:
        del workers
        self.workers = 1

    def imap(self, fn, tasks, on_error):  # type: ignore[no-untyped-def]
        """Yield ``(i, fn(tasks[i]))`` for each task in order."""
        for i, task in enumerate(tasks):
            yield i, fn(task)


@contextlib.contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """Set the BLAS thread variables to 1 for child processes started inside the block."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class ProcessExecutor:
    """A local pool of worker processes (``concurrent.futures``, ``spawn`` start method).

    A worker that dies (segfault, out-of-memory killer, ``os._exit``) breaks the pool and every
    unfinished task with it. The unfinished tasks are then run again one at a time in a
    one-worker pool, where the task that breaks it is known to be the culprit: it is reported
    through ``on_error`` and the others complete.
    """

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = int(workers) if workers else default_workers()
        if self.workers < 1:
            raise PipelineError(f"--workers must be at least 1, got {workers}")

    def imap(self, fn, tasks, on_error):  # type: ignore[no-untyped-def]
        """Yield ``(i, fn(tasks[i]))`` in completion order."""
        ctx = multiprocessing.get_context("spawn")
        pending = list(range(len(tasks)))
        isolated = False
        while pending:
            n = 1 if isolated else min(self.workers, len(pending))
            broken: list[int] = []
            with _single_threaded_blas(), ProcessPoolExecutor(n, mp_context=ctx) as pool:
                futures = {pool.submit(fn, tasks[i]): i for i in pending}
                not_done = set(futures)
                while not_done:
                    done, not_done = wait(not_done, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = futures[fut]
                        try:
                            result = fut.result()
                        except BrokenProcessPool:
                            broken.append(i)
                        except Exception as err:  # noqa: BLE001 - e.g. unpicklable result
                            yield i, on_error(i, err)
                        else:
                            yield i, result
            broken.sort()
            if broken and isolated:
                # one worker, tasks in submission order: the first unfinished one broke it
                culprit = broken.pop(0)
                yield culprit, on_error(culprit, BrokenProcessPool(
                    "the worker process died while running this task"))
            pending, isolated = broken, isolated or bool(broken)


class DaskExecutor:
    """Run the tasks on a Dask ``distributed`` cluster.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the ``LocalCluster`` (default: one per core); ignored with an
        existing scheduler.
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``); without it a
        ``LocalCluster(n_workers, threads_per_worker=1, processes=True)`` is started and closed.
    """

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        self.workers = int(workers) if workers else default_workers()
        self.scheduler = scheduler

    @contextlib.contextmanager
    def _client(self, n_tasks: int) -> Iterator[Any]:
        import logging

        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)
        if self.scheduler:
            _check_reachable(self.scheduler)
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as err:
                raise PipelineError(
                    f"cannot connect to the Dask scheduler {self.scheduler!r} ({err})"
                ) from None
            with client:
                yield client
            return
        n = max(1, min(self.workers, n_tasks))
        with _single_threaded_blas(), \
                LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                             dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            yield client

    def imap(self, fn, tasks, on_error):  # type: ignore[no-untyped-def]
        """Yield ``(i, fn(tasks[i]))`` in completion order."""
        from distributed import as_completed

        if not tasks:
            return
        import uuid

        batch = uuid.uuid4().hex[:12]   # unique keys: batches may share a scheduler
        with self._client(len(tasks)) as client:
            futures = client.map(fn, list(tasks), pure=False,
                                 key=[f"cableid-{batch}-run-{i}" for i in range(len(tasks))])
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    result = fut.result()
                except Exception as err:  # noqa: BLE001 - a worker died (KilledWorker ...)
                    yield i, on_error(i, err)
                else:
                    yield i, result


def _check_reachable(address: str) -> None:
    """Fail fast (instead of after Dask's connection timeout) when nothing listens there."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls") or not parts.hostname or not parts.port:
        return  # other transports (inproc, ucx ...): let Dask judge
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=3.0):
            pass
    except OSError as err:
        raise PipelineError(
            f"cannot connect to the Dask scheduler {address!r} ({err.strerror or err})"
        ) from None


def make_executor(name: str = "process", *, workers: int | None = None,
                  scheduler: str | None = None) -> Executor:
    """The executor called ``name``.

    Raises
    ------
    PipelineError
        For an unknown name, ``workers < 1``, or a scheduler address without ``dask``.
    """
    if name not in EXECUTORS:
        raise PipelineError(f"unknown executor {name!r} (expected one of {list(EXECUTORS)})")
    if workers is not None and workers < 1:
        raise PipelineError(f"--workers must be at least 1, got {workers}")
    if scheduler and name != "dask":
        raise PipelineError(f"--scheduler needs --executor dask, got --executor {name}")
    if name == "serial":
        return SerialExecutor(workers)
    if name == "process":
        return ProcessExecutor(workers)
    return DaskExecutor(workers, scheduler)


__all__ = [
    "EXECUTORS",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "default_workers",
    "make_executor",
]
