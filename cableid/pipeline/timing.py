"""Where a batch's wall time goes: per-task timings from the workers and their summary.

Every executor wraps the run function in :func:`timed_call`, which records on the worker when
the task started and ended (``time.time()``, so that timings from different processes on one
host line up), the task's CPU time and the CPU time the worker process had used before it
(imports, warm-up, earlier tasks). :class:`ExecutorTimings` collects these with the times the
executor started, had its workers up and finished, and :meth:`ExecutorTimings.summary` turns
them into the fixed overheads of the batch (start-up, time to each worker's first task, worker
warm-up, idle tail, dispatch gaps).

CPU times and the structure of the timeline stay meaningful on a loaded machine, when wall
times do not: a worker's CPU time before its first task is its import cost whatever the load.
The figures are diagnostics only; they are not part of the reproducible results.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class WarmUp:
    """The warm-up of one worker process (imports done before its first task).

    Attributes
    ----------
    start, end : float
        ``time.time()`` [s] on the worker.
    cpu : float
        CPU time of the warm-up [s].
    error : str or None
        Why the warm-up failed (the tasks then import what they need themselves).
    """

    start: float
    end: float
    cpu: float
    error: str | None = None


@dataclass(frozen=True)
class TaskTiming:
    """When, where and at what CPU cost one task ran.

    Attributes
    ----------
    index : int
        Task index in the batch.
    worker : str
        ``"host:pid"`` of the worker process.
    start, end : float
        ``time.time()`` [s] on the worker at the start and end of the task.
    cpu : float
        CPU time of the task in the worker process [s] (all its threads).
    cpu_before : float
        CPU time the worker process had used before the task [s]: for its first task, what
        start-up and imports cost.
    process_start : float
        ``time.time()`` [s] at which the worker process started.
    warm_up : WarmUp or None
        The worker's warm-up, on the first task of a worker that had one.
    """

    index: int
    worker: str
    start: float
    end: float
    cpu: float
    cpu_before: float
    process_start: float
    warm_up: WarmUp | None = None


# -- worker side ----------------------------------------------------------------------------
_WORKER_STATE: dict[str, Any] = {}
"""Per worker process: its warm-up (reported with its first task) and its start time."""


def _process_start() -> float:
    try:
        import psutil

        return float(psutil.Process().create_time())
    except Exception:  # noqa: BLE001 - diagnostics only
        return math.nan


def worker_id() -> str:
    """``"host:pid"`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def warm_up(modules: tuple[str, ...], hook: Callable[[], Any] | None = None) -> WarmUp:
    """Import ``modules`` (and call ``hook``) in this worker before any task; never raises.

    The result is kept in the process and reported with the worker's first task.
    """
    import importlib

    if "warm_up" in _WORKER_STATE:
        return _WORKER_STATE["warm_up"]  # type: ignore[no-any-return]
    t, c = time.time(), time.process_time()
    error = None
    try:
        for name in modules:
            if name == "matplotlib.pyplot":   # headless workers: never pick a GUI backend
                import matplotlib

                matplotlib.use("Agg", force=True)
            importlib.import_module(name)
        if hook is not None:
            hook()
    except Exception as err:  # noqa: BLE001 - the tasks will raise it where it matters
        error = f"{type(err).__name__}: {err}"
    w = WarmUp(start=t, end=time.time(), cpu=time.process_time() - c, error=error)
    _WORKER_STATE["warm_up"] = w
    return w


def timed_call(fn: Callable[[Any], Any], index: int, task: Any) -> tuple[Any, TaskTiming]:
    """``fn(task)`` and its :class:`TaskTiming` (runs on the worker)."""
    first = not _WORKER_STATE.get("ran", False)
    _WORKER_STATE["ran"] = True
    cpu_before = time.process_time()
    t = time.time()
    result = fn(task)
    end = time.time()
    cpu = time.process_time() - cpu_before
    if "process_start" not in _WORKER_STATE:
        _WORKER_STATE["process_start"] = _process_start()
    timing = TaskTiming(index=index, worker=worker_id(), start=t, end=end, cpu=cpu,
                        cpu_before=cpu_before, process_start=_WORKER_STATE["process_start"],
                        warm_up=_WORKER_STATE.get("warm_up") if first else None)
    return result, timing


# -- parent side ----------------------------------------------------------------------------
@dataclass
class ExecutorTimings:
    """The timeline of one :meth:`Executor.imap` call.

    Attributes
    ----------
    executor : str
    workers : int
        Worker processes asked for.
    started : float
        ``time.time()`` [s] when the executor was called (before any worker existed).
    ready : float
        When the pool or cluster object was up (NaN if unknown); its workers may still be
        importing.
    finished : float
        When the last result arrived.
    closed : float
        When the pool or cluster had shut down.
    tasks : list of TaskTiming
        One per task that returned (not for tasks whose worker died).
    main_cpu : float
        CPU time of the calling process during the call [s] (scheduling, unpickling results;
        for a ``LocalCluster`` also its scheduler).
    """

    executor: str
    workers: int
    started: float = field(default_factory=time.time)
    ready: float = math.nan
    finished: float = math.nan
    closed: float = math.nan
    tasks: list[TaskTiming] = field(default_factory=list)
    main_cpu: float = 0.0

    def summary(self) -> dict[str, float]:
        """The overheads of the call, in seconds (NaN when not measurable).

        With ``k`` workers used, ``k * wall == task_wall + idle_before_first + gaps +
        tail_idle + idle_after_last``: every worker-second is in a task or in one of the four
        overheads.

        Keys: ``wall`` (started to closed); ``startup`` (started to ready: the pool or cluster
        object); ``first_task_mean``, ``first_task_max`` (started to each worker's first task
        start); ``worker_boot_cpu`` (mean CPU a worker used before its first task:
        interpreter, imports, warm-up); ``warm_up_wall``, ``warm_up_cpu`` (mean warm-up);
        ``task_wall``, ``task_cpu`` (sums over the tasks); ``first_task_extra_cpu`` (mean CPU of
        the workers' first tasks minus that of their later tasks: imports and cache loads left
        to the first task; biased when task costs differ); ``idle_before_first`` (summed over
        the workers: started to their first task); ``gaps`` (summed idle time between a
        worker's consecutive tasks: dispatch, result transfer); ``tail_idle`` (summed over the
        workers, from their last task's end to the batch's last task end: idle while the
        others finished); ``idle_after_last`` (workers x (closed - last task end): result
        transfer and shutdown); ``shutdown`` (last result to closed); ``busy_fraction`` (task
        wall over workers x wall); ``main_cpu`` (CPU of the calling process).
        """
        nan = math.nan
        wall = self.closed - self.started
        out: dict[str, float] = {"wall": wall, "startup": self.ready - self.started,
                                 "shutdown": self.closed - self.finished,
                                 "main_cpu": self.main_cpu}
        by_worker: dict[str, list[TaskTiming]] = {}
        for t in sorted(self.tasks, key=lambda t: t.start):
            by_worker.setdefault(t.worker, []).append(t)
        if not by_worker:
            return out
        k = len(by_worker)
        firsts = [ts[0] for ts in by_worker.values()]
        later = [t.cpu for ts in by_worker.values() for t in ts[1:]]
        warm = [t.warm_up for t in firsts if t.warm_up is not None]
        last_end = max(t.end for t in self.tasks)
        out.update({
            "n_workers_used": float(k),
            "first_task_mean": _mean([t.start - self.started for t in firsts]),
            "first_task_max": max(t.start - self.started for t in firsts),
            "worker_boot_cpu": _mean([t.cpu_before for t in firsts]),
            "warm_up_wall": _mean([w.end - w.start for w in warm]) if warm else nan,
            "warm_up_cpu": _mean([w.cpu for w in warm]) if warm else nan,
            "task_wall": sum(t.end - t.start for t in self.tasks),
            "task_cpu": sum(t.cpu for t in self.tasks),
            "first_task_extra_cpu": (_mean([t.cpu for t in firsts]) - _mean(later)
                                     if later else nan),
            "idle_before_first": sum(t.start - self.started for t in firsts),
            "gaps": sum(b.start - a.end for ts in by_worker.values()
                        for a, b in zip(ts, ts[1:], strict=False)),
            "tail_idle": sum(last_end - ts[-1].end for ts in by_worker.values()),
            "idle_after_last": k * (self.closed - last_end),
        })
        out["busy_fraction"] = out["task_wall"] / (k * wall) if wall > 0 else nan
        return out


def format_timings(timings: Mapping[str, float], label: str = "batch") -> str:
    """Where a batch's wall time went, as text (``BatchResult.timings``; ``cableid batch
    --timings``, the benchmark).

    Lines: the main process's phases; the worker-seconds split into runs and overheads; the
    workers' start-up; the runs' CPU and wall time.
    """
    nan = math.nan

    def g(key: str, default: float = 0.0) -> float:
        return float(timings.get(key, default))

    k = int(g("executor.n_workers_used", 1))
    total = sum(g(f"{p}.wall") for p in ("prepare", "execute", "report", "close"))
    lines = [
        f"  {label}: {total:.1f} s = prepare {g('prepare.wall'):.2f} + execute "
        f"{g('execute.wall'):.2f} + report {g('report.wall'):.2f} + close "
        f"{g('close.wall'):.2f} (main process; its CPU in report {g('report.cpu'):.2f} s, "
        f"in close {g('close.cpu'):.2f} s)",
        f"    {k} worker(s) x {g('executor.wall'):.2f} s = {k * g('executor.wall'):.1f} "
        f"worker-s: tasks {g('executor.task_wall'):.1f} + before first task "
        f"{g('executor.idle_before_first'):.2f} + gaps {g('executor.gaps'):.2f} + tail "
        f"{g('executor.tail_idle'):.2f} + after last {g('executor.idle_after_last'):.2f}",
        f"    start-up: pool/cluster object {g('executor.startup'):.2f} s, first task at "
        f"{g('executor.first_task_mean'):.2f} s (max {g('executor.first_task_max'):.2f}), "
        f"worker CPU before it {g('executor.worker_boot_cpu'):.2f} s (warm-up wall "
        f"{g('executor.warm_up_wall', nan):.2f} s, CPU {g('executor.warm_up_cpu', nan):.2f} s), "
        f"first task extra CPU {g('executor.first_task_extra_cpu', nan):.2f} s",
        f"    tasks: CPU {g('executor.task_cpu'):.1f} s, wall {g('executor.task_wall'):.1f} s; "
        f"main-process CPU while executing {g('executor.main_cpu'):.2f} s",
    ]
    return "\n".join(lines)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else math.nan


__all__ = ["ExecutorTimings", "TaskTiming", "WarmUp", "format_timings", "timed_call", "warm_up",
           "worker_id"]
