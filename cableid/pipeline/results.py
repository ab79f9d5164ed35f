"""Result objects of a batch: a :class:`RunResult` per run, a :class:`GateOutcome` per gate
checked, a :class:`BatchResult` overall.

All are plain, picklable frozen dataclasses holding JSON-friendly values, so a worker process
(or a Dask worker on another machine) can send them back, and ``to_dict`` gives the report JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd



@dataclass(frozen=True)
class TaskTiming:
    """When, where and at what CPU cost one run executed (diagnostics, not a result).

    Attributes
    ----------
    worker : str
        ``"host:pid"`` of the process that ran it.
    start, end : float
        ``time.time()`` [s] at the start and end of the run (comparable across the processes
        of one host).
    cpu : float
        CPU time of the run in its process [s].
    cpu_before : float
        CPU time the process had used before the run [s]: for a worker's first run, what its
        start-up and imports cost.
    """

    worker: str
    start: float
    end: float
    cpu: float
    cpu_before: float


@dataclass(frozen=True)
class GateOutcome:
    """The check of one gate on one run.

    Attributes
    ----------
    run : str
        Run name.
    gate : str
        Gate name (``"completed"`` for the implicit one).
    condition : str
        The condition as text, e.g. ``"anchor_std_max <= 0.05"``.
    status : str
        ``"pass"``, ``"fail"`` or ``"n/a"`` (metric not produced by this run).
    value : float or None
        The metric's value.
    message : str
        One line naming the run, the gate and the value, for the console and the reports.
    gate_metric : str or None
        The metric the gate checks (``None`` for ``completed``).
    """

    run: str
    gate: str
    condition: str
    status: str
    value: float | None
    message: str
    gate_metric: str | None = None

    @property
    def passed(self) -> bool:
        """True unless the status is ``"fail"``."""
        return self.status != "fail"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        v = self.value
        return {"run": self.run, "gate": self.gate, "condition": self.condition,
                "status": self.status,
                "value": v if v is None or math.isfinite(v) else None,
                "metric": self.gate_metric, "message": self.message}


@dataclass(frozen=True)
class RunResult:
    """What one run produced.

    Attributes
    ----------
    name : str
        Run name, ``"<input>/<log stem>"`` or ``"<input>/<k>"``.
    input : str
        Name of its input group.
    index : int
        Position in the batch.
    seed : int
        Seed the run used.
    status : str
        ``"ok"``, or ``"error"`` when a step raised (the batch goes on without it).
    error : str or None
        ``"<ExceptionType>: <message>"`` of the failure.
    failed_step : str or None
        Name of the step that raised.
    metrics : dict of str to float
        Scalar results the gates check (``anchor_std_max`` [m], ``residual_rms``,
        ``calibrated.max_error_last_5s`` [m], ``ratio.l2_error`` ...).
    info : dict
        Details for the reports (anchors before/after, std, friction, messages), JSON-ready.
    artifacts : dict of str to str
        Files the run wrote (kind -> path relative to the batch output directory).
    elapsed : dict of str to float
        Wall-clock time per step [s] (not part of the reproducible result).
    timing : TaskTiming or None
        When and where the run executed (``None`` when its worker died); not in ``to_dict``.
    """

    name: str
    input: str
    index: int
    seed: int
    status: str
    error: str | None = None
    failed_step: str | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)
    info: Mapping[str, Any] = field(default_factory=dict)
    artifacts: Mapping[str, str] = field(default_factory=dict)
    elapsed: Mapping[str, float] = field(default_factory=dict)
    timing: TaskTiming | None = field(default=None, compare=False)

    @property
    def ok(self) -> bool:
        """True when every step completed."""
        return self.status == "ok"

    def to_pandas(self) -> pd.DataFrame:
        """The metrics as a one-column DataFrame indexed by metric name."""
        import pandas as pd
        return pd.DataFrame({self.name: pd.Series(dict(self.metrics), dtype=float)}).rename_axis(
            "metric")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite metrics become ``None``)."""
        return {
            "name": self.name,
            "input": self.input,
            "index": self.index,
            "seed": self.seed,
            "status": self.status,
            "error": self.error,
            "failed_step": self.failed_step,
            "metrics": {k: _json_float(v) for k, v in self.metrics.items()},
            "info": dict(self.info),
            "artifacts": dict(self.artifacts),
            "elapsed_s": dict(self.elapsed),
        }


def _json_float(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class BatchResult:
    """The outcome of :func:`cableid.pipeline.run_batch`.

    Attributes
    ----------
    name : str
        Pipeline name.
    pipeline : Path
        The pipeline file.
    out : Path or None
        Output directory; ``None`` for a batch that wrote nothing (results in memory only).
    executor : str
        Executor that ran the batch (``serial``, ``process`` or ``dask``).
    runs : tuple of RunResult
        In batch order.
    gates : tuple of GateOutcome
        One per (run, gate) pair checked, plus a ``completed`` outcome per run.
    reports : dict of str to Path
        Report files written (``markdown``, ``html``, ``json``, plots ...); empty without
        ``out``.
    elapsed : float
        Wall-clock time of the batch's runs and gates [s] (``timings`` has the rest).
    timings : dict of str to float
        Where the time went [s], for throughput diagnostics: the main process's phases
        (``prepare.wall``, ``execute.wall``, ``report.wall``, ``close.wall`` and their
        ``.cpu``) and the workers' (``executor.task_wall``, ``executor.tail_idle`` ...; see
        :func:`cableid.pipeline.timing.timeline_summary`). Not in ``batch.json``.
    """

    name: str
    pipeline: Path
    out: Path | None
    executor: str
    runs: tuple[RunResult, ...]
    gates: tuple[GateOutcome, ...]
    reports: Mapping[str, Path] = field(default_factory=dict)
    elapsed: float = 0.0
    timings: Mapping[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True when every run completed and met every gate."""
        return all(g.passed for g in self.gates)

    @property
    def failures(self) -> tuple[GateOutcome, ...]:
        """The gate outcomes that failed, in batch order."""
        return tuple(g for g in self.gates if not g.passed)

    def run(self, name: str) -> RunResult:
        """The run called ``name``; raises ``KeyError`` if there is none."""
        for r in self.runs:
            if r.name == name:
                return r
        raise KeyError(name)

    def to_pandas(self) -> pd.DataFrame:
        """One row per run: status, error and every metric (columns), indexed by run name."""
        import pandas as pd
        rows = []
        for r in self.runs:
            row: dict[str, Any] = {"run": r.name, "input": r.input, "status": r.status,
                                   "error": r.error}
            row.update(r.metrics)
            row["gates_failed"] = sum(
                1 for g in self.gates if g.run == r.name and not g.passed
            )
            rows.append(row)
        return pd.DataFrame(rows).set_index("run")

    def to_dict(self) -> dict[str, Any]:
        """The machine-readable report (``batch.json``)."""
        return {
            "name": self.name,
            "pipeline": str(self.pipeline),
            "executor": self.executor,
            "passed": self.passed,
            "n_runs": len(self.runs),
            "n_failed_runs": sum(1 for r in self.runs if not r.ok),
            "elapsed_s": self.elapsed,
            "runs": [r.to_dict() for r in self.runs],
            "gates": [g.to_dict() for g in self.gates],
            "failures": [g.to_dict() for g in self.failures],
            "reports": {k: _rel(v, self.out) for k, v in self.reports.items()},
        }


def _rel(path: Path, base: Path | None) -> str:
    if base is None:
        return str(path)
    try:
        return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()
    except ValueError:
        return str(path)


__all__ = ["BatchResult", "GateOutcome", "RunResult", "TaskTiming"]
