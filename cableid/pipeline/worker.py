"""The worker entry point :func:`run_task`: every step of one run, isolated from the batch."""

from __future__ import annotations

import contextlib
import math
import os
import socket
import tempfile
import time
import traceback
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import CableidError
from cableid.pipeline.context import RunContext
from cableid.pipeline.registry import resolve_step
from cableid.pipeline.results import RunResult, TaskTiming
from cableid.pipeline.spec import RunTask
from cableid.pipeline.steps import workspace_figure


def run_task(task: RunTask) -> RunResult:
    """Execute every step of one run; never raises for a failing step.

    Parameters
    ----------
    task : RunTask

    Returns
    -------
    RunResult
        ``status == "ok"`` with the metrics, or ``status == "error"`` naming the step and the
        exception; a failing run does not take the batch down. A run is a pure function of its
        task: the same metrics whichever process runs it, with or without an output directory.
    """
    cpu_before, start = time.process_time(), time.time()
    _headless_matplotlib()
    elapsed: dict[str, float] = {}
    status, error, failed = "ok", None, None
    with _work_dir(task) as work:
        ctx = RunContext(task=task, rng=np.random.default_rng(task.seed), work_dir=work,
                         log=task.log)
        for step in task.steps:
            t = time.perf_counter()
            try:
                fn = resolve_step(step.step)
                fn(ctx, **task.input.params_for(step))
            except CableidError as err:
                status, error, failed = "error", f"{type(err).__name__}: {err}", step.step
            except Exception as err:  # noqa: BLE001 - isolate the run, report what broke
                where = traceback.extract_tb(err.__traceback__)[-1]
                status, failed = "error", step.step
                error = (f"{type(err).__name__}: {err} "
                         f"(at {Path(where.filename).name}:{where.lineno})")
            elapsed[step.step] = time.perf_counter() - t
            if status != "ok":
                break
        if status == "ok":
            try:
                workspace_figure(ctx)
            except Exception as err:  # noqa: BLE001 - a plot must not fail the run
                ctx.info.setdefault("warnings", []).append(f"workspace plot: {err}")
    metrics = {k: float(v) for k, v in ctx.metrics.items()}
    info = _jsonable(ctx.info)
    timing = TaskTiming(worker=f"{socket.gethostname()}:{os.getpid()}", start=start,
                        end=time.time(), cpu=time.process_time() - cpu_before,
                        cpu_before=cpu_before)
    return RunResult(
        name=task.name, input=task.input.name, index=task.index, seed=task.seed,
        status=status, error=error, failed_step=failed, metrics=metrics, info=info,
        artifacts=dict(ctx.artifacts), elapsed=elapsed, timing=timing,
    )


@contextlib.contextmanager
def _work_dir(task: RunTask) -> Iterator[Path]:
    """The run's output directory, or a temporary one removed afterwards (no output)."""
    if task.out_dir is not None:
        yield task.out_dir
        return
    with tempfile.TemporaryDirectory(prefix="cableid-run-") as tmp:
        yield Path(tmp)


def _headless_matplotlib() -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


__all__ = ["run_task"]
