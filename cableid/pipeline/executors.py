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

Throughput: :meth:`~Executor.imap` starts the tasks in the ``order`` given (the batch passes
longest first, :mod:`cableid.pipeline.schedule`). Our own workers (pool, ``LocalCluster``)
import the ``warm`` modules when they start and skip the interpreter's clean-up when they exit.
Used as a context manager an executor keeps its workers between calls, so that the report's
plots are drawn there with :meth:`~Executor.map`.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol, Self

from cableid.errors import PipelineError

EXECUTORS = ("process", "dask", "serial")
"""Names accepted by :func:`make_executor`."""

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Executor(Protocol):
    """Maps a picklable function over tasks, yielding ``(index, result)`` as they complete.

    As a context manager, the workers (pool, cluster) stay up between :meth:`imap` and
    :meth:`map` calls until the block ends.
    """

    name: str
    workers: int

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc: object) -> None: ...

    def imap(
        self, fn: Callable[[Any], Any], tasks: Sequence[Any],
        on_error: Callable[[int, BaseException], Any], *, order: Sequence[int] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(i, fn(tasks[i]))`` in completion order; a task whose worker died yields
        ``(i, on_error(i, exc))`` instead. ``order`` is the order in which to start the tasks
        (longest first keeps the idle tail short)."""
        ...

    def map(self, fn: Callable[..., Any], kwargs: Sequence[dict[str, Any]]) -> list[Any]:
        """``[fn(**kw) for kw in kwargs]`` on the workers, in order."""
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

    def __init__(self, workers: int | None = None, *, warm: Sequence[str] = ()) -> None:
        del workers, warm
        self.workers = 1

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def imap(self, fn, tasks, on_error, *, order=None):  # type: ignore[no-untyped-def]
        """Yield ``(i, fn(tasks[i]))`` for each task, in index order (``order`` is ignored:
        one at a time, the order changes nothing)."""
        for i, task in enumerate(tasks):
            yield i, fn(task)

    def map(self, fn: Callable[..., Any], kwargs: Sequence[dict[str, Any]]) -> list[Any]:
        """``[fn(**kw) for kw in kwargs]`` here."""
        return [fn(**kw) for kw in kwargs]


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


_FAST_EXIT_INSTALLED = False


def _fast_exit() -> None:  # pragma: no cover - runs at a worker's interpreter exit
    """Leave without tearing the interpreter down (0.5 s of module clean-up per worker)."""
    import logging
    import sys

    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    logging.shutdown()
    os._exit(0)


def init_worker(modules: tuple[str, ...] = (), fast_exit: bool = True) -> None:
    """Start-up of a worker process of ours: import ``modules`` up front and, with
    ``fast_exit``, skip the interpreter's clean-up when the process ends (every output is
    written and closed by then). Never raises: a module that fails to import here fails the
    runs that need it, with their own error."""
    global _FAST_EXIT_INSTALLED
    if fast_exit and not _FAST_EXIT_INSTALLED:
        import atexit

        atexit.register(_fast_exit)
        _FAST_EXIT_INSTALLED = True
    for name in modules:
        with contextlib.suppress(Exception):
            if name == "matplotlib.pyplot":   # headless workers: never pick a GUI backend
                import matplotlib

                matplotlib.use("Agg", force=True)
            importlib.import_module(name)


def _call(fn: Callable[..., Any], kwargs: dict[str, Any]) -> Any:
    return fn(**kwargs)


class _WorkerSession:
    """Worker lifetime of the pool and Dask executors: inside ``with`` the workers stay up
    between calls (the batch report's plots reuse them); outside, each call closes them."""

    _entered = False

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def __enter__(self) -> Self:
        self._entered = True
        return self

    def __exit__(self, *exc: object) -> None:
        self._entered = False
        self.close()

    def _close_unless_entered(self) -> None:
        if not self._entered:
            self.close()


class ProcessExecutor(_WorkerSession):
    """A local pool of worker processes (``concurrent.futures``, ``spawn`` start method).

    Use it as a context manager to keep the pool for :meth:`map` after :meth:`imap` (the batch
    plots of the report); :meth:`imap` alone opens and closes its own pool. Workers import
    ``warm`` when they start, run single-threaded BLAS, and skip the interpreter's clean-up
    when they exit.

    A worker that dies (segfault, out-of-memory killer, ``os._exit``) breaks the pool and every
    unfinished task with it. The unfinished tasks are then run again one at a time in a
    one-worker pool, where the task that breaks it is known to be the culprit: it is reported
    through ``on_error`` and the others complete.
    """

    name = "process"

    def __init__(self, workers: int | None = None, *, warm: Sequence[str] = ()) -> None:
        self.workers = int(workers) if workers else default_workers()
        if self.workers < 1:
            raise PipelineError(f"--workers must be at least 1, got {workers}")
        self.warm = tuple(warm)
        self._pool: ProcessPoolExecutor | None = None
        self._size = 0

    def _get_pool(self, n: int) -> ProcessPoolExecutor:
        if self._pool is not None and self._size != n:
            self.close()
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                n, mp_context=multiprocessing.get_context("spawn"), initializer=init_worker,
                initargs=(self.warm,))
            self._size = n
        return self._pool

    def close(self) -> None:
        """Shut the pool down (waits for the workers to exit)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def imap(self, fn, tasks, on_error, *, order=None):  # type: ignore[no-untyped-def]
        """Yield ``(i, fn(tasks[i]))`` in completion order; submit in ``order`` (default:
        index order)."""
        pending = list(range(len(tasks))) if order is None else list(order)
        isolated = False
        try:
            while pending:
                n = 1 if isolated else min(self.workers, len(pending))
                broken: list[int] = []
                # the workers start at the first submit and inherit the environment then
                with _single_threaded_blas():
                    pool = self._get_pool(n)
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
                if broken:
                    self.close()
                # the order they were submitted in
                position = {i: k for k, i in enumerate(pending)}
                broken.sort(key=position.__getitem__)
                if broken and isolated:
                    # one worker, tasks in submission order: the first unfinished one broke it
                    culprit = broken.pop(0)
                    yield culprit, on_error(culprit, BrokenProcessPool(
                        "the worker process died while running this task"))
                pending, isolated = broken, isolated or bool(broken)
        finally:
            self._close_unless_entered()

    def map(self, fn: Callable[..., Any], kwargs: Sequence[dict[str, Any]]) -> list[Any]:
        """``[fn(**kw) for kw in kwargs]`` on the pool's workers (the open pool if any)."""
        with _single_threaded_blas():
            pool = self._pool or self._get_pool(max(1, min(self.workers, len(kwargs))))
            futures = [pool.submit(_call, fn, kw) for kw in kwargs]
        try:
            return [f.result() for f in futures]
        finally:
            self._close_unless_entered()


DASK_LOCAL_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Settings of the ``LocalCluster`` this executor starts. Dask's statistical profiler (a
thread sampling the task's stack every 10 ms) and its 20 ms event-loop tick wake the worker
process constantly and compete with the task for the GIL: measured, they cost a run 5-10 %
more CPU than in a process-pool worker; with these settings 2 %."""


class DaskExecutor(_WorkerSession):
    """Run the tasks on a Dask ``distributed`` cluster.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the ``LocalCluster`` (default: one per core); ignored with an
        existing scheduler.
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``); without it a
        ``LocalCluster(n_workers, threads_per_worker=1, processes=True)`` is started (with
        :data:`DASK_LOCAL_CONFIG`, no dashboard, workers importing ``warm`` up front) and
        closed afterwards.
    warm : sequence of str
        Modules the ``LocalCluster`` workers import before their first task.

    Use it as a context manager to keep the cluster for :meth:`map` after :meth:`imap`.
    """

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *,
                 warm: Sequence[str] = ()) -> None:
        self.workers = int(workers) if workers else default_workers()
        self.scheduler = scheduler
        self.warm = tuple(warm)
        self._stack: contextlib.ExitStack | None = None
        self._client: Any = None

    def close(self) -> None:
        """Disconnect; close the ``LocalCluster`` if this executor started it."""
        if self._stack is not None:
            stack, self._stack, self._client = self._stack, None, None
            stack.close()

    def _connect(self, n_tasks: int) -> Any:
        if self._client is not None:
            return self._client
        import logging

        import dask
        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)
        stack = contextlib.ExitStack()
        if self.scheduler:
            _check_reachable(self.scheduler)
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as err:
                raise PipelineError(
                    f"cannot connect to the Dask scheduler {self.scheduler!r} ({err})"
                ) from None
            stack.enter_context(client)
        else:
            n = max(1, min(self.workers, n_tasks))
            try:
                with _single_threaded_blas(), dask.config.set(DASK_LOCAL_CONFIG):
                    cluster = stack.enter_context(LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR))
                    client = stack.enter_context(Client(cluster))
                client.run(init_worker, self.warm)
            except BaseException:
                stack.close()
                raise
        self._stack, self._client = stack, client
        return client

    def imap(self, fn, tasks, on_error, *, order=None):  # type: ignore[no-untyped-def]
        """Yield ``(i, fn(tasks[i]))`` in completion order; ``order`` (default: index order)
        is the order of the tasks' priorities."""
        if not tasks:
            return
        import uuid

        from distributed import as_completed  # in the timings: 0.6-0.9 s the pool does not pay

        batch = uuid.uuid4().hex[:12]   # unique keys: batches may share a scheduler
        order = list(range(len(tasks))) if order is None else list(order)
        try:
            client = self._connect(len(tasks))
            # client.map gives the tasks decreasing priority in list order
            futures = client.map(fn, [tasks[i] for i in order], pure=False,
                                 key=[f"cableid-{batch}-run-{i}" for i in order])
            index = {f.key: i for f, i in zip(futures, order, strict=True)}
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    result = fut.result()
                except Exception as err:  # noqa: BLE001 - a worker died (KilledWorker ...)
                    yield i, on_error(i, err)
                else:
                    yield i, result
        finally:
            self._close_unless_entered()

    def map(self, fn: Callable[..., Any], kwargs: Sequence[dict[str, Any]]) -> list[Any]:
        """``[fn(**kw) for kw in kwargs]`` on the cluster's workers."""
        try:
            client = self._connect(len(kwargs))
            futures = client.map(_call, [fn] * len(kwargs), list(kwargs), pure=False)
            return list(client.gather(futures))
        finally:
            self._close_unless_entered()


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
                  scheduler: str | None = None, warm: Sequence[str] = ()) -> Executor:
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
        return ProcessExecutor(workers, warm=warm)
    return DaskExecutor(workers, scheduler, warm=warm)


__all__ = [
    "DASK_LOCAL_CONFIG",
    "EXECUTORS",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "default_workers",
    "init_worker",
    "make_executor",
]
