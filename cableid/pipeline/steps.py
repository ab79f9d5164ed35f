"""Pipeline steps and the worker entry point :func:`run_task`.

A step is a function ``step(ctx, **params) -> None`` that reads what earlier steps left in the
:class:`RunContext` and records its own results there (``ctx.metrics``, ``ctx.info``,
``ctx.artifacts``). Built-in steps:

``simulate``
    For a ``simulate`` input: generate a logging run of the truth robot with the simulator and
    write it as MCAP; for a ``logs`` input nothing to do.
``identify``
    Read the log and identify anchors, length offsets (and friction) from the nominal robot;
    write the calibrated robot file.
``validate``
    Simulate the truth plant in closed loop with the nominal and with the calibrated model and
    compare the contract summary metrics.
``toy_data``, ``toy_fit``, ``toy_fail``
    A seeded straight-line fit and a step that fails on request: small, fast steps that exercise
    the framework (executors, gates, reports, error isolation) in tests.

A pipeline may also name any importable function as ``"package.module:function"``. Steps run
inside worker processes (possibly on other machines under Dask), so they must be importable,
not defined in ``__main__``.
"""

from __future__ import annotations

import importlib
import inspect
import math
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import CableidError, PipelineError, SimulationError
from cableid.pipeline.results import RunResult
from cableid.pipeline.spec import RunTask

StepFunction = Callable[..., None]


@dataclass
class RunContext:
    """Worker-local state of one run, handed from step to step.

    Attributes
    ----------
    task : RunTask
    rng : numpy.random.Generator
        Seeded with ``task.seed``; the only source of randomness a step may use.
    log : Path or None
        The run's log (given, or written by ``simulate``).
    metrics : dict of str to float
    info : dict
    artifacts : dict of str to str
        Paths relative to the batch output directory.
    data : dict
        In-memory objects shared between steps (``run``, ``identification`` ...); not sent
        back to the parent.
    """

    task: RunTask
    rng: np.random.Generator
    log: Path | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    artifacts: dict[str, str] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def params(self) -> Mapping[str, Any]:
        """The input group's free-form ``params`` table."""
        return self.task.input.params

    @property
    def out_dir(self) -> Path:
        """The run's output directory (created on first use)."""
        self.task.out_dir.mkdir(parents=True, exist_ok=True)
        return self.task.out_dir

    @property
    def batch_dir(self) -> Path:
        """The batch output directory."""
        return self.task.out_dir.parent.parent

    def add_artifact(self, kind: str, path: Path) -> None:
        """Record a file the run wrote, relative to the batch directory."""
        try:
            rel = Path(path).resolve().relative_to(self.batch_dir.resolve())
        except ValueError:
            rel = Path(path)
        self.artifacts[kind] = rel.as_posix()

    def robot(self) -> Any:
        """The nominal robot of the input (loaded once)."""
        if "robot" not in self.data:
            from cableid.io.robotfile import load_robot

            if self.task.input.robot is None:
                raise PipelineError(f"input {self.task.input.name!r} has no 'robot' file")
            self.data["robot"] = load_robot(self.task.input.robot)
        return self.data["robot"]

    def truth(self) -> Any:
        """The truth robot of the input, or ``None`` when the input has none."""
        if "truth" not in self.data:
            from cableid.io.robotfile import load_robot

            path = self.task.input.truth
            self.data["truth"] = None if path is None else load_robot(path)
        return self.data["truth"]


# -- the worker entry point -----------------------------------------------------------------
def run_task(task: RunTask) -> RunResult:
    """Execute every step of one run; never raises for a failing step.

    Parameters
    ----------
    task : RunTask

    Returns
    -------
    RunResult
        ``status == "ok"`` with the metrics, or ``status == "error"`` naming the step and the
        exception; a failing run does not take the batch down.
    """
    _headless_matplotlib()
    ctx = RunContext(task=task, rng=np.random.default_rng(task.seed), log=task.log)
    elapsed: dict[str, float] = {}
    status, error, failed = "ok", None, None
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
    return RunResult(
        name=task.name, input=task.input.name, index=task.index, seed=task.seed,
        status=status, error=error, failed_step=failed,
        metrics={k: float(v) for k, v in ctx.metrics.items()},
        info=_jsonable(ctx.info), artifacts=dict(ctx.artifacts), elapsed=elapsed,
    )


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


# -- registry -------------------------------------------------------------------------------
def resolve_step(name: str) -> StepFunction:
    """The function of a step name (built-in or ``"package.module:function"``).

    Raises
    ------
    PipelineError
        If the name is unknown or the function cannot be imported.
    """
    if name in STEPS:
        return STEPS[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            fn = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as err:
            raise PipelineError(f"step {name!r} cannot be imported ({err})") from None
        if not callable(fn):
            raise PipelineError(f"step {name!r} is not a function")
        return fn  # type: ignore[no-any-return]
    raise PipelineError(
        f"unknown step {name!r} (expected one of {sorted(STEPS)} or 'module:function')"
    )


_REAL_STEP_MODULES = ("cableid.io", "cableid.identification", "cableid.simulation",
                      "cableid.simulation.synthetic", "cableid.model.workspace")


def worker_modules(steps: Sequence[str], plots: bool) -> tuple[str, ...]:
    """Modules a worker imports before its first run of these steps (its warm-up).

    The built-in science steps need the log reader, identification, simulator and workspace
    modules, plots need matplotlib, and a ``"package.module:function"`` step its module.
    """
    mods = ["cableid.pipeline.steps"]
    if any(s in ("simulate", "identify", "validate") for s in steps):
        mods += _REAL_STEP_MODULES
    mods += [s.partition(":")[0] for s in steps if ":" in s]
    if plots:
        mods.append("matplotlib.pyplot")
    return tuple(dict.fromkeys(mods))


def step_parameters(name: str) -> tuple[str, ...]:
    """Keyword parameters a step accepts (for validating pipeline files)."""
    sig = inspect.signature(resolve_step(name))
    return tuple(p for p in list(sig.parameters)[1:])


# -- toy steps (framework tests) ------------------------------------------------------------
def toy_data(ctx: RunContext, n: int = 200, slope: float = 2.0, intercept: float = 1.0,
             noise: float = 0.1) -> None:
    """Draw ``y = intercept + slope * x + noise * N(0, 1)`` at ``n`` points ``x`` in [0, 1].

    The input's ``params`` override the step's parameters, so that input groups differ.
    """
    p = {"n": n, "slope": slope, "intercept": intercept, "noise": noise}
    p.update({k: v for k, v in ctx.params.items() if k in p})
    x = np.linspace(0.0, 1.0, int(p["n"]))
    y = p["intercept"] + p["slope"] * x + p["noise"] * ctx.rng.standard_normal(x.shape)
    ctx.data["x"], ctx.data["y"] = x, y
    ctx.info["toy_truth"] = {"slope": float(p["slope"]), "intercept": float(p["intercept"])}


def toy_fit(ctx: RunContext, plot: bool = False) -> None:
    """Least-squares line fit of ``toy_data``: metrics ``slope``, ``slope_std``, ``residual_rms``.

    ``slope_std`` is the usual ``sqrt(s^2 (X^T X)^-1)`` with ``s^2 = RSS / (n - 2)``.
    """
    if "x" not in ctx.data:
        raise PipelineError("step 'toy_fit' needs 'toy_data' before it")
    x, y = ctx.data["x"], ctx.data["y"]
    X = np.column_stack([np.ones_like(x), x])
    theta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ theta
    s2 = float(r @ r) / max(len(x) - 2, 1)
    cov = s2 * np.linalg.inv(X.T @ X)
    ctx.metrics.update({
        "intercept": float(theta[0]), "slope": float(theta[1]),
        "slope_std": float(np.sqrt(cov[1, 1])), "residual_rms": float(np.sqrt(np.mean(r * r))),
    })
    if plot and ctx.task.outputs.plots:
        from cableid.pipeline import plots

        path = ctx.out_dir / "residuals.png"
        plots.residuals_plot(path, {"y": (x, r[:, None], ["y"])}, title=ctx.task.name,
                             xlabel="x")
        ctx.add_artifact("residuals", path)


def toy_fail(ctx: RunContext, message: str = "toy failure requested") -> None:
    """Raise :class:`~cableid.errors.SimulationError` when the input's ``params.fail`` is
    true or the run name is in ``params.fail_runs``; otherwise do nothing."""
    runs = ctx.params.get("fail_runs", [])
    if ctx.params.get("fail", False) or ctx.task.name in runs:
        raise SimulationError(f"{message} (run {ctx.task.name})")


def toy_raise(ctx: RunContext) -> None:
    """Raise a plain ``ZeroDivisionError`` (an unexpected bug) for the runs in
    ``params.fail_runs``: the batch must report it like any other failure."""
    if ctx.task.name in ctx.params.get("fail_runs", []):
        _ = 1 / 0


def toy_exit(ctx: RunContext) -> None:
    """Kill the worker process (``os._exit``) for the runs in ``params.exit_runs``: a crash
    no ``try`` can catch, as a segfault or the out-of-memory killer would be. In the main
    process (serial executor) it raises instead, so it never ends the batch itself."""
    import multiprocessing
    import os

    if ctx.task.name in ctx.params.get("exit_runs", []):
        if multiprocessing.parent_process() is None:
            raise SimulationError(f"toy_exit in the main process (run {ctx.task.name})")
        os._exit(17)


# -- real steps -----------------------------------------------------------------------------
from cableid.pipeline._real import (  # noqa: E402
    identify_step,
    simulate_step,
    validate_step,
    workspace_figure,
)

STEPS: dict[str, StepFunction] = {
    "simulate": simulate_step,
    "identify": identify_step,
    "validate": validate_step,
    "toy_data": toy_data,
    "toy_fit": toy_fit,
    "toy_fail": toy_fail,
    "toy_raise": toy_raise,
    "toy_exit": toy_exit,
}
"""Built-in steps by name."""

__all__ = [
    "STEPS",
    "RunContext",
    "identify_step",
    "resolve_step",
    "run_task",
    "simulate_step",
    "step_parameters",
    "toy_data",
    "toy_exit",
    "toy_fail",
    "toy_fit",
    "toy_raise",
    "validate_step",
    "worker_modules",
]
