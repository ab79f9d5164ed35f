"""Batch pipelines: pipeline files, executors, steps, gates and reports.

``cableid batch PIPELINE.toml --out DIR`` reads a pipeline file (:mod:`~cableid.pipeline.spec`),
runs its steps (:mod:`~cableid.pipeline.steps`: simulate -> identify -> validate) for every run
on an executor (:mod:`~cableid.pipeline.executors`: process pool, Dask, serial), checks the
gates (:mod:`~cableid.pipeline.gates`) and writes Markdown/HTML/JSON/PNG reports
(:mod:`~cableid.pipeline.report`).
"""

from cableid.pipeline.executors import EXECUTORS, make_executor
from cableid.pipeline.gates import GateOutcome, evaluate_gates
from cableid.pipeline.results import BatchResult, RunResult
from cableid.pipeline.run import run_pipeline, run_pipeline_command
from cableid.pipeline.spec import PipelineSpec, RunTask, expand_runs, load_pipeline
from cableid.pipeline.steps import STEPS, RunContext, run_task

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
    "run_pipeline",
    "run_pipeline_command",
    "run_task",
]
