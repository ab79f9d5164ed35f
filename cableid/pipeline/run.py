"""Running a pipeline: :func:`run_pipeline` (library) and :func:`run_pipeline_command` (CLI).

The pipeline file is read and checked completely before anything runs or is written; then the
runs execute on the chosen executor (a failing run is recorded with its error and the others
go on), the gates are checked and the reports are written.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from cableid.errors import PipelineError
from cableid.pipeline.executors import make_executor
from cableid.pipeline.gates import evaluate_gates
from cableid.pipeline.report import write_reports
from cableid.pipeline.results import BatchResult, RunResult
from cableid.pipeline.schedule import longest_first
from cableid.pipeline.spec import RunTask, expand_runs, load_pipeline
from cableid.pipeline.steps import run_task, worker_modules

EXIT_OK = 0
EXIT_GATE_FAILED = 1


def _worker_died(tasks: list[RunTask]) -> Callable[[int, BaseException], RunResult]:
    def on_error(i: int, err: BaseException) -> RunResult:
        t = tasks[i]
        return RunResult(name=t.name, input=t.input.name, index=t.index, seed=t.seed,
                         status="error", failed_step=None,
                         error=f"worker failed: {type(err).__name__}: {err}")
    return on_error


def run_pipeline(
    path: str | Path,
    out: str | Path,
    *,
    executor: str = "process",
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> BatchResult:
    """Run every run of a pipeline file, check its gates and write its reports.

    Parameters
    ----------
    path : path
        Pipeline file (TOML, see :mod:`cableid.pipeline.spec`).
    out : path
        Output directory (created); reports at ``out/report.md``, ``out/report.html``,
        ``out/batch.json``, run files under ``out/runs/``.
    executor : {"process", "dask", "serial"}
        Where the runs execute (see :mod:`cableid.pipeline.executors`).
    scheduler : str, optional
        Dask scheduler address (``executor="dask"`` only); default a ``LocalCluster``.
    workers : int, optional
        Worker processes (default: one per core).
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    BatchResult
        Runs in pipeline order whatever order they completed in; ``passed`` tells whether
        every run completed and met every gate.

    Raises
    ------
    PipelineError, InputFileNotFoundError
        On a bad pipeline file or executor options; nothing is written then.
    """
    clock = _Phases()
    spec = load_pipeline(path)
    warm = worker_modules([s.step for s in spec.steps], spec.outputs.plots)
    ex = make_executor(executor, workers=workers, scheduler=scheduler, warm=warm)
    out = Path(out).resolve()
    if out.exists() and not out.is_dir():
        raise PipelineError(f"output directory {out} exists and is not a directory")
    tasks = expand_runs(spec, out)
    order = longest_first(tasks)
    clock.mark("prepare")
    t0 = time.perf_counter()
    results: list[RunResult | None] = [None] * len(tasks)
    on_error = _worker_died(tasks)
    with ex:   # the workers stay up for the batch plots
        if progress:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            bar = Progress(TextColumn(f"[bold]{spec.name}[/] ({ex.name})"), BarColumn(),
                           MofNCompleteColumn(), TimeElapsedColumn(),
                           TextColumn("{task.description}"),
                           console=Console(stderr=True), transient=False)
            with bar:
                job = bar.add_task("", total=len(tasks))
                for i, res in ex.imap(run_task, tasks, on_error, order=order):
                    results[i] = res
                    mark = "ok" if res.ok else "[red]error[/]"
                    bar.update(job, advance=1, description=f"{res.name} {mark}")
        else:
            for i, res in ex.imap(run_task, tasks, on_error, order=order):
                results[i] = res
        clock.mark("execute")
        runs = tuple(r if r is not None else on_error(i, RuntimeError("no result"))
                     for i, r in enumerate(results))
        gates = evaluate_gates(runs, spec.gates)
        batch = BatchResult(name=spec.name, pipeline=spec.path, out=out, executor=ex.name,
                            runs=runs, gates=gates, elapsed=time.perf_counter() - t0)
        reports = write_reports(batch, html_report=spec.outputs.html,
                                plots=spec.outputs.plots, plot_map=ex.map)
        clock.mark("report")
    clock.mark("close")
    timings = clock.as_dict()
    if ex.timings is not None:
        timings.update({f"executor.{k}": v for k, v in ex.timings.summary().items()})
    return BatchResult(name=batch.name, pipeline=batch.pipeline, out=out, executor=ex.name,
                       runs=runs, gates=gates, reports=reports,
                       elapsed=batch.elapsed, timings=timings,
                       task_timings=tuple(ex.timings.tasks if ex.timings is not None else ()))


class _Phases:
    """Wall and CPU time of the main process's phases (``prepare``, ``execute``, ``report``,
    ``close``: the workers shutting down)."""

    def __init__(self) -> None:
        self._wall, self._cpu = time.perf_counter(), time.process_time()
        self._marks: dict[str, float] = {}

    def mark(self, phase: str) -> None:
        wall, cpu = time.perf_counter(), time.process_time()
        self._marks[f"{phase}.wall"] = wall - self._wall
        self._marks[f"{phase}.cpu"] = cpu - self._cpu
        self._wall, self._cpu = wall, cpu

    def as_dict(self) -> dict[str, float]:
        return dict(self._marks)


def run_pipeline_command(path: str | Path, out: str | Path, *, timings: bool = False,
                         **kw: object) -> int:
    """``cableid batch``: run the pipeline, print a summary, return the exit code.

    Prints where the report is on stdout; every failed gate (naming the run and the gate) and
    every failed run on stderr; with ``timings``, where the time went on stderr too.

    Returns
    -------
    int
        0 when every run completed and met every gate, 1 otherwise.
    """
    batch = run_pipeline(path, out, **kw)  # type: ignore[arg-type]
    n_ok = sum(1 for r in batch.runs if r.ok)
    report = batch.reports.get("markdown", batch.out / "report.md")
    print(f"cableid batch {batch.name}: {len(batch.runs)} runs, {n_ok} completed, "
          f"{len(batch.failures)} gate failures, {batch.elapsed:.1f} s; report: {report}")
    if timings:
        from cableid.pipeline.timing import format_timings

        sys.stderr.write(format_timings(batch.timings, f"{batch.name} ({batch.executor})")
                         + "\n")
    for g in batch.failures:
        sys.stderr.write(f"cableid: gate failed: {g.message}\n")
    sys.stderr.flush()
    return EXIT_OK if batch.passed else EXIT_GATE_FAILED


__all__ = ["EXIT_GATE_FAILED", "EXIT_OK", "run_pipeline", "run_pipeline_command"]
