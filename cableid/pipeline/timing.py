"""Where a batch's wall time goes, from the :class:`~cableid.pipeline.results.TaskTiming` of
its runs.

Every run records on its worker when it started and ended (``time.time()``, so that timings
from different processes on one host line up), its CPU time and the CPU time its process had
used before it (for a worker's first run: interpreter start-up and imports).
:func:`timeline_summary` splits the worker-seconds of a batch into runs and fixed overheads;
:func:`format_timings` prints them (``cableid batch --timings``, the benchmark). CPU times and
the structure of the timeline stay meaningful on a loaded machine, when wall times do not.
Diagnostics only; they are not part of the reproducible results.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from cableid.pipeline.results import TaskTiming


def timeline_summary(started: float, closed: float,
                     tasks: Sequence[TaskTiming]) -> dict[str, float]:
    """The overheads of running ``tasks`` between ``started`` and ``closed`` [s, ``time.time()``].

    With ``k`` workers used, ``k * wall == task_wall + idle_before_first + gaps + tail_idle +
    idle_after_last``: every worker-second is in a run or in one of the four overheads.

    Returns
    -------
    dict of str to float
        ``wall`` (started to closed); ``n_workers_used``; ``first_task_mean``,
        ``first_task_max`` (started to each worker's first run); ``worker_boot_cpu`` (mean CPU
        a worker used before its first run: interpreter, imports); ``task_wall``, ``task_cpu``
        (sums over the runs); ``idle_before_first`` (summed over the workers); ``gaps`` (idle
        between a worker's consecutive runs: dispatch, results); ``tail_idle`` (from a worker's
        last run to the batch's last run end, summed); ``idle_after_last`` (workers x (closed -
        last run end): batch plots, shut-down); ``busy_fraction`` (task wall over workers x
        wall).
    """
    wall = closed - started
    out: dict[str, float] = {"wall": wall}
    by_worker: dict[str, list[TaskTiming]] = {}
    for t in sorted(tasks, key=lambda t: t.start):
        by_worker.setdefault(t.worker, []).append(t)
    if not by_worker:
        return out
    k = len(by_worker)
    firsts = [ts[0] for ts in by_worker.values()]
    last_end = max(t.end for t in tasks)
    task_wall = sum(t.end - t.start for t in tasks)
    out.update({
        "n_workers_used": float(k),
        "first_task_mean": sum(t.start - started for t in firsts) / k,
        "first_task_max": max(t.start - started for t in firsts),
        "worker_boot_cpu": sum(t.cpu_before for t in firsts) / k,
        "task_wall": task_wall,
        "task_cpu": sum(t.cpu for t in tasks),
        "idle_before_first": sum(t.start - started for t in firsts),
        "gaps": sum(b.start - a.end for ts in by_worker.values()
                    for a, b in zip(ts, ts[1:], strict=False)),
        "tail_idle": sum(last_end - ts[-1].end for ts in by_worker.values()),
        "idle_after_last": k * (closed - last_end),
        "busy_fraction": task_wall / (k * wall) if wall > 0 else math.nan,
    })
    return out


def format_timings(timings: Mapping[str, float], label: str = "batch") -> str:
    """Where a batch's wall time went (``BatchResult.timings``), as four lines of text: the main
    process's phases, the worker-seconds split into runs and overheads, the workers' start-up,
    the runs' CPU and wall time."""

    def g(key: str) -> float:
        return float(timings.get(key, math.nan))

    k = int(timings.get("executor.n_workers_used", 1))
    phases = ("prepare", "execute", "report", "close")
    total = sum(g(f"{p}.wall") for p in phases)
    return "\n".join([
        f"  {label}: {total:.1f} s = " + " + ".join(f"{p} {g(f'{p}.wall'):.2f}" for p in phases)
        + f" (main process; its CPU in report {g('report.cpu'):.2f} s)",
        f"    {k} worker(s) x {g('executor.wall'):.2f} s = {k * g('executor.wall'):.1f} "
        f"worker-s: tasks {g('executor.task_wall'):.1f} + before first task "
        f"{g('executor.idle_before_first'):.2f} + gaps {g('executor.gaps'):.2f} + tail "
        f"{g('executor.tail_idle'):.2f} + after last {g('executor.idle_after_last'):.2f}",
        f"    start-up: first task at {g('executor.first_task_mean'):.2f} s (max "
        f"{g('executor.first_task_max'):.2f}), worker CPU before it "
        f"{g('executor.worker_boot_cpu'):.2f} s",
        f"    tasks: CPU {g('executor.task_cpu'):.1f} s, wall {g('executor.task_wall'):.1f} s",
    ])


__all__ = ["format_timings", "timeline_summary"]
