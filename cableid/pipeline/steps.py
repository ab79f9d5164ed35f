"""The built-in steps: ``simulate``, ``identify``, ``validate``, and the run's workspace figure.

They are thin: the work is done by :mod:`cableid.simulation.synthetic` (logging runs with known
truth), :mod:`cableid.io` (MCAP), :mod:`cableid.identification` and :mod:`cableid.simulation`;
the steps turn those results into scalar metrics for the gates, details for the reports and
plots. The science modules are imported when a step first runs (a pipeline file can be checked
without loading the simulator).

Metrics (all SI):

identify
    ``n_samples``; ``residual_rms.<model>`` (``kinematic`` [m], ``force`` [N], ``friction``
    [N]); ``identification_success`` (1 or 0); ``anchor_std_max`` [m] (largest anchor
    coordinate std); ``length_offset_std_max`` [m]; ``friction_std_max``; with a truth robot
    also ``anchor_error_nominal`` / ``anchor_error_calibrated`` [m] (largest anchor distance to
    the truth), ``anchor_error_ratio`` (calibrated / nominal), ``length_offset_error`` [m],
    ``friction_error_max`` [N or N s/m] (largest error of an identified friction parameter).
validate
    ``nominal.<key>`` and ``calibrated.<key>`` for every numeric key of the simulator's summary
    (``l2_error``, ``max_error_first_5s``, ``max_error_last_5s``, ``energy``, ``tension_min``,
    ``tension_max``, ``final_anchor_error`` ...); ``ratio.<key>`` = calibrated / nominal for the
    error keys; ``calibrated.tension_violation`` [N] (how far the calibrated run's tensions went
    outside the plant's bounds, 0 when inside).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.errors import PipelineError
from cableid.model.robot import FRICTION_IDENTIFIED, Robot, StribeckFriction
from cableid.pipeline.context import RunContext
from cableid.plotting import pipeline as plots
from cableid.plotting.identification import residuals_plot
from cableid.plotting.workspace import plot_workspace

if TYPE_CHECKING:  # pragma: no cover
    from cableid.identification import IdentificationResult
    from cableid.simulation import SimulationResult


def _max_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)))


# -- simulate -------------------------------------------------------------------------------
def simulate_step(ctx: RunContext, encoding: str | None = None) -> None:
    """Generate the run's logging run (``simulate`` inputs) and write it as ``log.mcap``.

    For a ``logs`` input the log already exists and nothing is done. The run is simulated from
    the input's ``truth`` robot with :func:`cableid.simulation.synthetic.synthetic_run`, seeded
    with the run's seed; ``encoding`` overrides the input's.
    """
    sim = ctx.task.input.simulate
    if sim is None:
        return
    from cableid.io import write_run
    from cableid.simulation.sensors import SensorNoise
    from cableid.simulation.synthetic import synthetic_run

    name = ctx.task.input.name
    kwargs: dict[str, Any] = dict(sim.extra)
    if "noise" in kwargs:
        if not isinstance(kwargs["noise"], dict):
            raise PipelineError(f"input {name!r}: simulate.noise must be a table")
        try:
            kwargs["noise"] = SensorNoise(**kwargs["noise"])
        except (TypeError, ValueError) as err:
            raise PipelineError(f"input {name!r}: simulate.noise: {err}") from None
    truth = ctx.truth()
    if truth is None:  # the spec requires one for a simulate input
        raise PipelineError(f"input {name!r}: a simulate input needs a 'truth' robot")
    run = synthetic_run(truth, trajectory=sim.trajectory,
                        duration=sim.duration, seed=ctx.task.seed, **kwargs)
    enc = encoding or sim.encoding
    ctx.log = write_run(ctx.path("log.mcap"), run, truth, encoding=enc)
    ctx.add_artifact("log", ctx.log)
    ctx.info["log"] = {"simulated": True, "encoding": enc, "duration_s": sim.duration,
                       "trajectory": sim.trajectory}


# -- identify -------------------------------------------------------------------------------
def identify_step(ctx: RunContext, method: str = "auto", plot: bool = True,
                  **options: Any) -> None:
    """Read the log and identify the robot (anchors, length offsets, friction).

    Parameters
    ----------
    method : str
        Passed to :func:`cableid.identification.identify`.
    plot : bool
        Draw the convergence and residual plots (when the batch writes plots).
    **options
        Further keyword arguments of ``identify``.
    """
    from cableid.identification import identify
    from cableid.io import read_run
    from cableid.io.robotfile import save_robot

    if ctx.log is None:
        raise PipelineError(
            f"run {ctx.task.name}: no log to identify from (add a 'simulate' step before "
            "'identify' for a simulate input)"
        )
    robot = ctx.robot()
    run = read_run(ctx.log, robot, ctx.task.input.topics)
    res = identify(run, robot, method=method, **options)
    cal = res.robot
    ctx.data["run"] = run
    ctx.data["calibrated"] = cal
    truth = ctx.truth()

    m = ctx.metrics
    m["n_samples"] = float(sum(res.n_samples.values()))
    for model, rms in res.residual_rms.items():  # kinematic [m], force [N], friction [N]
        m[f"residual_rms.{model}"] = float(rms)
    m["identification_success"] = 1.0 if res.success else 0.0
    stds = [c.anchor_std for c in cal.cables if c.anchor_std is not None]
    if stds:
        m["anchor_std_max"] = float(np.max(stds))
    ostd = [c.length_offset_std for c in cal.cables if c.length_offset_std is not None]
    if ostd:
        m["length_offset_std_max"] = float(np.max(ostd))
    fstd = [s for c in cal.cables if c.friction is not None
            for s in _friction_std(c.friction) if s is not None]
    if fstd:
        m["friction_std_max"] = float(np.max(fstd))
    info: dict[str, Any] = {
        "cables": list(cal.cable_names),
        "anchors_nominal": robot.anchors, "anchors_calibrated": cal.anchors,
        "anchor_std": [c.anchor_std for c in cal.cables],
        "length_offsets_nominal": robot.length_offsets,
        "length_offsets_calibrated": cal.length_offsets,
        "length_offset_std": [c.length_offset_std for c in cal.cables],
        "message": res.message,
        "method": res.method,
        "success": res.success,
    }
    if cal.has_friction:
        info["friction_calibrated"] = {c.name: _friction_values(c.friction)
                                       for c in cal.cables if c.friction is not None}
    if truth is not None:
        info["anchors_truth"] = truth.anchors
        info["length_offsets_truth"] = truth.length_offsets
        m["anchor_error_nominal"] = _max_distance(robot.anchors, truth.anchors)
        m["anchor_error_calibrated"] = _max_distance(cal.anchors, truth.anchors)
        if m["anchor_error_nominal"] > 0:
            m["anchor_error_ratio"] = m["anchor_error_calibrated"] / m["anchor_error_nominal"]
        m["length_offset_error"] = float(np.max(np.abs(cal.length_offsets
                                                       - truth.length_offsets)))
        if cal.has_friction and truth.has_friction:
            err = [np.abs(c.friction.theta - t.friction.theta)
                   for c, t in zip(cal.cables, truth.cables, strict=True)
                   if c.friction is not None and t.friction is not None]
            m["friction_error_max"] = float(np.max(err))
            info["friction_truth"] = {c.name: _friction_values(c.friction)
                                      for c in truth.cables if c.friction is not None}
    ctx.info["identification"] = info
    if ctx.task.outputs.robots:
        ctx.add_artifact("calibrated_robot", save_robot(cal, ctx.path("calibrated.toml")))
    if plot and ctx.plots:
        _identification_plots(ctx, res, truth)


def _friction_values(f: StribeckFriction) -> dict[str, float]:
    return {k: float(getattr(f, k)) for k in FRICTION_IDENTIFIED}


def _friction_std(f: StribeckFriction) -> list[float | None]:
    return [getattr(f, f"{k}_std") for k in FRICTION_IDENTIFIED]


def _identification_plots(ctx: RunContext, res: IdentificationResult,
                          truth: Robot | None) -> None:
    from cableid.identification.result import nominal_theta

    hist = res.history
    if hist is not None and len(hist.t) > 1:
        ref = None if truth is None else nominal_theta(truth, hist.names)
        if ref is not None and not np.all(np.isfinite(ref)):
            ref = None
        ctx.add_artifact("convergence", plots.convergence_plot(
            ctx.path("convergence.png"), hist.theta, hist.names, ref, t=hist.t,
            units=hist.units, title=f"{ctx.task.name}: convergence"))
    if res.residuals:
        ctx.add_artifact("residuals", residuals_plot(
            ctx.path("residuals.png"), res.residuals, res.residual_t))


# -- validate -------------------------------------------------------------------------------
_NOT_RESULTS = frozenset({"wall_time_s", "dt", "duration"})
"""Summary keys that are settings or timings, not reproducible results."""
_ERROR_KEYS = ("l2_error", "max_error_first_5s", "max_error_last_5s", "final_anchor_error")


def validate_step(ctx: RunContext, controller: str = "pid", estimator: str = "none",
                  duration: float = 20.0, target: list[float] | None = None,
                  plot: bool = True, samples: int = 16, trajectory: str | None = "stopgo",
                  **options: Any) -> None:
    """Closed-loop validation: the truth plant with the nominal and the calibrated model.

    Runs :func:`cableid.simulation.validate` and records its results as metrics.

    The controller (PID by default, which cannot adapt, so a model error shows as an offset)
    believes first the nominal robot, then the calibrated one; both runs use the same plant,
    reference (the stop-and-go trajectory through the plant's workspace, or ``target``),
    duration and seed (the run's). Summary metrics are recorded as ``nominal.*``,
    ``calibrated.*`` and ``ratio.*`` (calibrated / nominal); with ``samples`` calibrated models
    drawn from the calibrated anchors' ``anchor_std``, the spread as ``confidence.*``
    (``max_error_last_5s.p95``, ``.better_fraction``, ``.nominal_over_p95``, the same for
    ``l2_error``; see :class:`cableid.simulation.validate.ValidationResult`).

    Parameters
    ----------
    controller, estimator : str
        As for ``cableid simulate``.
    duration : float
        Simulated time [s].
    target : list of float, optional
        Set point [m] instead of the trajectory.
    samples : int
        Calibrated models drawn from the anchors' uncertainty (0: no spread).
    trajectory : str, optional
        Named reference (``stopgo``, ``multisine``, ``excitation``) sized to the plant; None
        with no ``target``: the simulator's default set point.
    **options
        Further keyword arguments of :func:`cableid.simulation.simulate` (``dt``,
        ``compensation``, ``friction_estimation``, ``start``, ``seed`` ...); a ``gains`` table
        becomes :class:`cableid.simulation.controllers.Gains`.
    """
    from cableid.simulation.controllers import Gains
    from cableid.simulation.validate import validate

    truth = ctx.truth()
    if truth is None:
        raise PipelineError(
            f"step 'validate' needs a 'truth' robot (the plant) in input {ctx.task.input.name!r}"
        )
    if "calibrated" not in ctx.data:
        raise PipelineError("step 'validate' needs 'identify' before it")
    kwargs = dict(options)
    if isinstance(kwargs.get("gains"), dict):
        try:
            kwargs["gains"] = Gains(**kwargs["gains"])
        except TypeError as err:
            raise PipelineError(f"step 'validate': gains: {err}") from None
    if target is not None:
        kwargs["target"] = np.asarray(target, dtype=float)
    kwargs.setdefault("seed", ctx.task.seed)
    if truth.is_rigid and controller in ("pda", "smsata", "ba"):
        raise PipelineError(f"step 'validate': controller {controller!r} is not available for "
                            "rigid platforms; use 'pid'")
    val = validate(truth, ctx.robot(), ctx.data["calibrated"], controller=controller,
                   estimator=estimator, duration=duration, samples=samples,
                   trajectory=None if target is not None else trajectory, **kwargs)
    summaries: dict[str, dict[str, Any]] = {}
    traces: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    paths: dict[str, np.ndarray] = {}
    for label, res in (("nominal", val.nominal), ("calibrated", val.calibrated)):
        summary = {k: v for k, v in res.summary.items() if k != "wall_time_s"}
        summaries[label] = summary
        for k, v in summary.items():
            if k not in _NOT_RESULTS and isinstance(v, int | float) and not isinstance(v, bool):
                ctx.metrics[f"{label}.{k}"] = float(v)
        traces[label] = (res.t, _error_norm(res))
        paths[f"validation {label}"] = res.p
    for k in _ERROR_KEYS:
        a, b = ctx.metrics.get(f"nominal.{k}"), ctx.metrics.get(f"calibrated.{k}")
        if a is not None and b is not None:
            ctx.metrics[f"ratio.{k}"] = _ratio(b, a)
    cal = summaries["calibrated"]
    tmin, tmax = float(np.min(truth.tension_min)), float(np.max(truth.tension_max))
    ctx.metrics["calibrated.tension_violation"] = max(
        0.0, tmin - float(cal["tension_min"]), float(cal["tension_max"]) - tmax)
    for k, v in val.confidence.items():
        ctx.metrics[f"confidence.{k}"] = float(v)
    ctx.info["validation"] = {"controller": controller, "estimator": estimator,
                              "duration_s": duration, "summaries": summaries,
                              **{k: v for k, v in val.info.items() if k != "duration_s"}}
    if val.confidence:
        ctx.info["validation"]["statement"] = val.statement()
    ctx.data["validation_paths"] = paths
    if plot and ctx.plots:
        ctx.add_artifact("validation", plots.validation_plot(
            ctx.path("validation.png"), traces,
            title=f"{ctx.task.name}: {controller} on the truth plant, nominal vs calibrated model",
        ))


def _error_norm(res: SimulationResult) -> np.ndarray:
    """``|p - p_d|`` [m] of a closed-loop run, (N,)."""
    return np.asarray(np.linalg.norm(res.error, axis=-1))


def _ratio(num: float, den: float) -> float:
    if den == 0:
        return 1.0 if num == 0 else math.inf
    return num / den


# -- after the last step --------------------------------------------------------------------
WORKSPACE_GRID = 90
"""Grid points per axis of the wrench-feasible region behind a planar run's workspace plot."""


def workspace_figure(ctx: RunContext) -> None:
    """Workspace plot of the run: anchors before/after/truth, identification and validation
    paths over the wrench-feasible workspace (drawn once all steps ran, from what they left
    in the context)."""
    if not ctx.plots or "calibrated" not in ctx.data:
        return
    from cableid.model.workspace import wrench_feasible_grid

    calibrated: Robot = ctx.data["calibrated"]
    anchors = {"nominal": ctx.robot().anchors, "calibrated": calibrated.anchors}
    truth = ctx.truth()
    if truth is not None:
        anchors["truth"] = truth.anchors
    paths: dict[str, np.ndarray] = {}
    run = ctx.data.get("run")
    if run is not None:
        paths["logged run"] = run.pose[:: max(1, len(run.pose) // 3000)]
    paths.update(ctx.data.get("validation_paths", {}))
    robot = truth if truth is not None else calibrated
    grid = None
    if robot.dimension == 2:
        lo, hi = robot.anchors.min(axis=0), robot.anchors.max(axis=0)
        grid = wrench_feasible_grid(robot, np.linspace(lo[0], hi[0], WORKSPACE_GRID),
                                    np.linspace(lo[1], hi[1], WORKSPACE_GRID),
                                    label="wrench-feasible, truth" if truth is not None
                                    else "wrench-feasible, calibrated")
    ctx.add_artifact("workspace", plot_workspace(
        grid, ctx.path("workspace.png"), anchors=anchors, paths=paths,
        title=f"{ctx.task.name}: anchors and paths"))


__all__ = ["WORKSPACE_GRID", "identify_step", "simulate_step", "validate_step",
           "workspace_figure"]
