"""Toy pipeline steps for the framework tests (not part of the package).

A pipeline names them as ``"pipeline_toys:toy_data"``; the tests put this directory on
``PYTHONPATH`` so that worker processes can import them too. A seeded straight-line fit and
steps that fail on request: small, fast steps that exercise the executors, gates, reports and
error isolation.
"""

from __future__ import annotations

import multiprocessing
import os

import numpy as np

from cableid.errors import PipelineError, SimulationError
from cableid.pipeline.context import RunContext
from cableid.plotting.identification import residuals_plot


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
    if plot and ctx.plots:
        path = residuals_plot(ctx.path("residuals.png"), {"y": r[:, None]}, {"y": x},
                              units={"y": "1"})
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
    if ctx.task.name in ctx.params.get("exit_runs", []):
        if multiprocessing.parent_process() is None:
            raise SimulationError(f"toy_exit in the main process (run {ctx.task.name})")
        os._exit(17)
