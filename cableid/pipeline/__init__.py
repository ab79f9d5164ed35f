"""Batch pipelines: pipeline files, steps, executors, gates and reports.

:func:`run_batch` reads a pipeline file (:mod:`~cableid.pipeline.parse` into the types of
:mod:`~cableid.pipeline.spec`), runs its steps (:mod:`~cableid.pipeline.registry`: the built-in
simulate -> identify -> validate of :mod:`~cableid.pipeline.steps`, or any
``module:function``) for every run on an executor (:mod:`~cableid.pipeline.executors`: process
pool, Dask, serial; each run in :func:`~cableid.pipeline.worker.run_task`), checks the gates
(:mod:`~cableid.pipeline.gates`) and, given an output directory, writes Markdown/HTML/JSON/PNG
reports (:mod:`~cableid.pipeline.report`). ``cableid batch`` is a thin layer over it.

Modules depend downwards only: spec <- context <- steps <- registry <- parse, worker <- batch.
"""

from cableid.pipeline.batch import run_batch
from cableid.pipeline.context import RunContext
from cableid.pipeline.executors import EXECUTORS, make_executor
from cableid.pipeline.gates import evaluate_gates
from cableid.pipeline.parse import load_pipeline, parse_pipeline
from cableid.pipeline.registry import STEPS, resolve_step
from cableid.pipeline.results import BatchResult, GateOutcome, RunResult
from cableid.pipeline.spec import PipelineSpec, RunTask, expand_runs
from cableid.pipeline.worker import run_task

__all__ = [
    "EXECUTORS",
    "STEPS",
    "BatchResult",
    "GateOutcome",
    "PipelineSpec",
    "RunContext",
    "RunResult",
    "RunTask",
    "evaluate_gates",
    "expand_runs",
    "load_pipeline",
    "make_executor",
    "parse_pipeline",
    "resolve_step",
    "run_batch",
    "run_task",
]
