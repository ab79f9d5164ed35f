"""Running a pipeline: :func:`run_batch`.

The pipeline file is read and checked completely before anything runs or is written; then the
runs execute on the chosen executor (a failing run is recorded with its error and the others
go on), the gates are checked and, with an output directory, the reports are written.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from cableid.errors import PipelineError
from cableid.pipeline.executors import make_executor
from cableid.pipeline.gates import evaluate_gates
from cableid.pipeline.parse import load_pipeline
from cableid.pipeline.registry import worker_modules
from cableid.pipeline.report import write_reports
from cableid.pipeline.results import BatchResult, RunResult
from cableid.pipeline.schedule import longest_first
from cableid.pipeline.spec import PipelineSpec, RunTask, expand_runs
from cableid.pipeline.timing import timeline_summary
from cableid.pipeline.worker import run_task


def run_batch(
    pipeline: str | Path | PipelineSpec,
    out: str | Path | None = None,
    *,
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
) -> BatchResult:
    """Run every run of a pipeline, check its gates and, given ``out``, write its reports.

    Parameters
    ----------
    pipeline : path or PipelineSpec
        Pipeline file (TOML, see :mod:`cableid.pipeline.parse`) or an already loaded one.
    out : path, optional
        Output directory (created): reports at ``out/report.md``, ``out/report.html``,
        ``out/batch.json``, each run's files under ``out/runs/``. Without it nothing is written:
        the results stay in memory (no reports, plots or calibrated robot files; a simulated
        log lives in a temporary directory for the length of its run). The metrics are the
        same either way.
    executor : {"process", "dask", "serial"}
        Where the runs execute (see :mod:`cableid.pipeline.executors`).
    workers : int, optional
        Worker processes (default: one per core).
    scheduler : str, optional
        Dask scheduler address (``executor="dask"`` only); default a ``LocalCluster``.
    progress : bool
        Show a progress bar on stderr; otherwise nothing is printed.

    Returns
    -------
    BatchResult
        Runs in pipeline order whatever order they completed in; ``passed`` tells whether
        every run completed and met every gate.

    Raises
    ------
    PipelineError, InputFileNotFoundError
        On a bad pipeline file, executor options or output directory; nothing is written then.
    """
    clock = _Phases()
    spec = pipeline if isinstance(pipeline, PipelineSpec) else load_pipeline(pipeline)
    warm = worker_modules([s.step for s in spec.steps], spec.outputs.plots and out is not None)
    ex = make_executor(executor, workers=workers, scheduler=scheduler, warm=warm)
    out_dir = None if out is None else Path(out).resolve()
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise PipelineError(f"output directory {out_dir} exists and is not a directory")
    tasks = expand_runs(spec, out_dir)
    order = longest_first(tasks)
    if ex.name != "serial" and len(tasks) > 1 and any(s.step == "validate" for s in spec.steps):
        from cableid.simulation import warm_up

        # compile the closed-loop simulator here, once and announced when progress is shown
        # (first use after an install: about a minute; later a cache load of ~1 s), rather
        # than silently in every worker at the same time
        warm_up(progress=progress)
    clock.mark("prepare")
    t0, started = time.perf_counter(), time.time()
    results: list[RunResult | None] = [None] * len(tasks)
    on_error = _worker_died(tasks)
    with ex:   # the workers stay up for the batch plots
        with _progress(spec.name, ex.name, len(tasks), progress) as advance:
            for i, res in ex.imap(run_task, tasks, on_error, order=order):
                results[i] = res
                advance(res)
        clock.mark("execute")
        runs = tuple(r if r is not None else on_error(i, PipelineError("no result"))
                     for i, r in enumerate(results))
        gates = evaluate_gates(runs, spec.gates)
        batch = BatchResult(name=spec.name, pipeline=spec.path, out=out_dir, executor=ex.name,
                            runs=runs, gates=gates, elapsed=time.perf_counter() - t0)
        reports = {} if out_dir is None else write_reports(
            batch, html_report=spec.outputs.html, plots=spec.outputs.plots, plot_map=ex.map)
        clock.mark("report")
    clock.mark("close")
    timings = clock.as_dict()
    summary = timeline_summary(started, time.time(), [r.timing for r in runs if r.timing])
    timings.update({f"executor.{k}": v for k, v in summary.items()})
    return BatchResult(name=batch.name, pipeline=batch.pipeline, out=out_dir, executor=ex.name,
                       runs=runs, gates=gates, reports=reports, elapsed=batch.elapsed,
                       timings=timings)


def _worker_died(tasks: list[RunTask]) -> Callable[[int, BaseException], RunResult]:
    def on_error(i: int, err: BaseException) -> RunResult:
        t = tasks[i]
        return RunResult(name=t.name, input=t.input.name, index=t.index, seed=t.seed,
                         status="error", failed_step=None,
                         error=f"worker failed: {type(err).__name__}: {err}")
    return on_error


@contextlib.contextmanager
def _progress(name: str, executor: str, total: int,
              show: bool) -> Iterator[Callable[[RunResult], None]]:
    """A progress bar on stderr (``rich``), or nothing; yields ``advance(result)``."""
    if not show:
        yield lambda res: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn(f"[bold]{name}[/] ({executor})"), BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("{task.description}"),
                  console=Console(stderr=True), transient=False) as bar:
        job = bar.add_task("", total=total)

        def advance(res: RunResult) -> None:
            mark = "ok" if res.ok else "[red]error[/]"
            bar.update(job, advance=1, description=f"{res.name} {mark}")

        yield advance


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


__all__ = ["run_batch"]
