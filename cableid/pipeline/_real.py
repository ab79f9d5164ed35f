"""The built-in science steps: ``simulate``, ``identify``, ``validate``.

They are thin: the work is done by :mod:`cableid.simulation.synthetic` (logging runs with known truth),
:mod:`cableid.io` (MCAP), :mod:`cableid.identification` and :mod:`cableid.simulation`; the
steps turn those results into scalar metrics for the gates, details for the reports and plots.

Metrics (all SI):

identify
    ``n_samples``; ``residual_rms``; ``anchor_std_max`` [m] (largest anchor coordinate std);
    ``length_offset_std_max`` [m]; ``friction_std_max``; with a truth robot also
    ``anchor_error_nominal`` / ``anchor_error_calibrated`` [m] (largest anchor distance to the
    truth), ``anchor_error_ratio`` (calibrated / nominal), ``length_offset_error`` [m],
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

if TYPE_CHECKING:  # pragma: no cover
    from cableid.pipeline.steps import RunContext

DEFAULT_TARGET_2D = (6.0, -10.0)
"""Thesis ch. 4 set point [m], the simulator's default for planar robots."""


def _max_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)))


# -- simulate -------------------------------------------------------------------------------
def simulate_step(ctx: RunContext, encoding: str | None = None) -> None:
    """Generate the run's logging run (``simulate`` inputs) and write it as ``log.mcap``.

    For a ``logs`` input the log already exists and nothing is done. The run is simulated from
    the input's ``truth`` robot with :func:`cableid.simulation.synthetic.synthetic_run`, seeded with the
    run's seed; ``encoding`` overrides the input's.
    """
    inp = ctx.task.input
    if inp.kind != "simulate":
        return
    assert inp.simulate is not None  # noqa: S101 - guaranteed by InputSpec.kind
    from cableid.io import write_run
    from cableid.simulation.sensors import SensorNoise
    from cableid.simulation.synthetic import synthetic_run

    sim = inp.simulate
    kwargs: dict[str, Any] = dict(sim.extra)
    if "noise" in kwargs:
        noise = kwargs["noise"]
        if not isinstance(noise, dict):
            raise PipelineError(f"input {inp.name!r}: simulate.noise must be a table")
        try:
            kwargs["noise"] = SensorNoise(**noise)
        except (TypeError, ValueError) as err:
            raise PipelineError(f"input {inp.name!r}: simulate.noise: {err}") from None
    truth = ctx.truth()
    run = synthetic_run(truth, trajectory=sim.trajectory,  # type: ignore[arg-type]
                        duration=sim.duration,
                        seed=ctx.task.seed, **kwargs)
    path = ctx.out_dir / "log.mcap"
    write_run(path, run, truth, encoding=encoding or sim.encoding)
    ctx.log = path
    ctx.add_artifact("log", path)
    ctx.info["log"] = {"simulated": True, "encoding": encoding or sim.encoding,
                       "duration_s": sim.duration, "trajectory": sim.trajectory}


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
    topics = None
    if ctx.task.input.topics is not None:
        from cableid.io import load_topic_map

        topics = load_topic_map(ctx.task.input.topics)
    run = read_run(ctx.log, robot, topics)
    ctx.data["run"] = run
    res = identify(run, robot, method=method, **options)
    cal = res.robot
    ctx.data["identification"] = res
    ctx.data["calibrated"] = cal
    truth = ctx.truth()

    m = ctx.metrics
    n_samples = getattr(res, "n_samples", len(run.pose_t))
    rms = getattr(res, "residual_rms", {})
    if isinstance(n_samples, dict):
        m["n_samples"] = float(sum(n_samples.values()))
    else:
        m["n_samples"] = float(n_samples)
    if isinstance(rms, dict):   # one RMS per model: kinematic [m], force [N], friction [N]
        for k, v in rms.items():
            m[f"residual_rms.{k}"] = float(v)
    else:
        m["residual_rms"] = float(np.max(np.atleast_1d(np.asarray(rms, dtype=float))))
    m["identification_success"] = 1.0 if getattr(res, "success", True) else 0.0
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
        "anchor_std": [None if c.anchor_std is None else c.anchor_std for c in cal.cables],
        "length_offsets_nominal": robot.length_offsets,
        "length_offsets_calibrated": cal.length_offsets,
        "length_offset_std": [c.length_offset_std for c in cal.cables],
        "message": str(getattr(res, "message", "")),
        "method": str(getattr(res, "method", method)),
        "success": bool(getattr(res, "success", True)),
    }
    if cal.has_friction:
        info["friction_calibrated"] = {
            c.name: _friction_values(c.friction) for c in cal.cables
        }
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
                                      for c in truth.cables}
    ctx.info["identification"] = info
    if ctx.task.outputs.robots:
        path = save_robot(cal, ctx.out_dir / "calibrated.toml")
        ctx.add_artifact("calibrated_robot", path)
    if plot and ctx.task.outputs.plots:
        _identification_plots(ctx, res, truth)


def _friction_values(f: Any) -> dict[str, float]:
    from cableid.model.robot import FRICTION_IDENTIFIED

    return {k: float(getattr(f, k)) for k in FRICTION_IDENTIFIED}


def _friction_std(f: Any) -> list[float | None]:
    from cableid.model.robot import FRICTION_IDENTIFIED

    return [getattr(f, f"{k}_std") for k in FRICTION_IDENTIFIED]


def _identification_plots(ctx: RunContext, res: Any, truth: Any) -> None:
    from cableid.pipeline import plots

    hist = getattr(res, "history", None)
    if hist is not None and np.asarray(hist.theta).ndim == 2 and len(hist.t) > 1:
        ref = None
        if truth is not None:
            from cableid.identification.result import nominal_theta

            ref = nominal_theta(truth, tuple(hist.names))
            if not np.all(np.isfinite(ref)):
                ref = None
        path = plots.convergence_plot(ctx.out_dir / "convergence.png", np.asarray(hist.theta),
                                      list(hist.names), ref, t=np.asarray(hist.t),
                                      title=f"{ctx.task.name}: convergence")
        ctx.add_artifact("convergence", path)
    resid = getattr(res, "residuals", None)
    times = getattr(res, "residual_t", {})
    if isinstance(resid, dict) and resid:
        cal = ctx.data["calibrated"]
        series = {}
        for model, r in resid.items():
            r = np.asarray(r, dtype=float)
            r = r.reshape(r.shape[0], -1)
            t = np.asarray(times.get(model, np.arange(r.shape[0])), dtype=float)
            unit = "m" if model == "kinematic" else "N"
            series[f"{model} [{unit}]"] = (t, r, _residual_labels(r.shape[1], cal))
        path = plots.residuals_plot(ctx.out_dir / "residuals.png", series,
                                    title=f"{ctx.task.name}: residuals")
        ctx.add_artifact("residuals", path)


def _residual_labels(m: int, robot: Any) -> list[str]:
    if m == robot.n_cables:
        return list(robot.cable_names)
    if m == robot.dimension:
        return ["x", "y", "z"][:m]
    return [f"r{j}" for j in range(m)]


# -- validate -------------------------------------------------------------------------------
_NOT_RESULTS = frozenset({"wall_time_s", "dt", "duration"})
"""Summary keys that are settings or timings, not reproducible results."""
_ERROR_KEYS = ("l2_error", "max_error_first_5s", "max_error_last_5s", "final_anchor_error")


def validate_step(ctx: RunContext, controller: str = "pid", estimator: str = "none",
                  duration: float = 20.0, target: list[float] | None = None,
                  plot: bool = True, **options: Any) -> None:
    """Closed-loop validation: the truth plant with the nominal and the calibrated model.

    Runs :func:`cableid.simulation.validate` and records its results as metrics.

    The controller (PID by default, which cannot adapt, so a model error shows as an offset)
    believes first the nominal robot, then the calibrated one; both runs use the same plant,
    set point, duration and seed. Summary metrics are recorded as ``nominal.*``,
    ``calibrated.*`` and ``ratio.*`` (calibrated / nominal).

    Parameters
    ----------
    controller, estimator : str
        As for ``cableid simulate``.
    duration : float
        Simulated time [s].
    target : list of float, optional
        Set point [m] (default: the simulator's, thesis (6, -10) for planar robots).
    **options
        Further keyword arguments of :func:`cableid.simulation.simulate` (``dt``,
        ``compensation``, ``friction_estimation``, ``start`` ...); a ``gains`` table becomes
        :class:`cableid.simulation.controllers.Gains`.
    """
    from cableid.simulation import validate

    truth = ctx.truth()
    if truth is None:
        raise PipelineError(
            f"step 'validate' needs a 'truth' robot (the plant) in input {ctx.task.input.name!r}"
        )
    if "calibrated" not in ctx.data:
        raise PipelineError("step 'validate' needs 'identify' before it")
    models = {"nominal": ctx.robot(), "calibrated": ctx.data["calibrated"]}
    kwargs = dict(options)
    if isinstance(kwargs.get("gains"), dict):
        from cableid.simulation.controllers import Gains

        try:
            kwargs["gains"] = Gains(**kwargs["gains"])
        except TypeError as err:
            raise PipelineError(f"step 'validate': gains: {err}") from None
    if target is not None:
        kwargs["target"] = np.asarray(target, dtype=float)
    kwargs.setdefault("seed", ctx.task.seed)
    summaries: dict[str, dict[str, Any]] = {}
    traces: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    paths: dict[str, np.ndarray] = {}
    val = validate(truth, models["nominal"], models["calibrated"], controller=controller,
                   estimator=estimator, duration=duration, **kwargs)
    for label, res in (("nominal", val.nominal), ("calibrated", val.calibrated)):
        summary = {k: v for k, v in res.summary.items() if k != "wall_time_s"}
        summaries[label] = summary
        for k, v in summary.items():
            if k in _NOT_RESULTS:
                continue
            if isinstance(v, int | float) and not isinstance(v, bool):
                ctx.metrics[f"{label}.{k}"] = float(v)
        tr = _trace(res, kwargs.get("target"), truth.dimension)
        if tr is not None:
            traces[label] = (tr[0], tr[1])
            paths[f"validation {label}"] = tr[2]
    for k in _ERROR_KEYS:
        a, b = ctx.metrics.get(f"nominal.{k}"), ctx.metrics.get(f"calibrated.{k}")
        if a is not None and b is not None:
            ctx.metrics[f"ratio.{k}"] = _ratio(b, a)
    cal = summaries["calibrated"]
    if "tension_min" in cal and "tension_max" in cal:
        tmin, tmax = float(np.min(truth.tension_min)), float(np.max(truth.tension_max))
        ctx.metrics["calibrated.tension_violation"] = max(
            0.0, tmin - float(cal["tension_min"]), float(cal["tension_max"]) - tmax
        )
    ctx.info["validation"] = {"controller": controller, "estimator": estimator,
                              "duration_s": duration, "summaries": summaries}
    ctx.data["validation_paths"] = paths
    if plot and ctx.task.outputs.plots and traces:
        from cableid.pipeline import plots

        path = plots.validation_plot(
            ctx.out_dir / "validation.png", traces,
            title=f"{ctx.task.name}: {controller} on the truth plant, nominal vs calibrated model",
        )
        ctx.add_artifact("validation", path)


def _ratio(num: float, den: float) -> float:
    if den == 0:
        return 1.0 if num == 0 else math.inf
    return num / den


def _trace(res: Any, target: Any, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(t, |p - target|, p) of a simulation result, or ``None`` if it has no trajectory."""
    t = p = None
    for tn, pn in (("t", "p"), ("t", "position"), ("time", "position")):
        if hasattr(res, tn) and hasattr(res, pn):
            t, p = np.asarray(getattr(res, tn), float), np.asarray(getattr(res, pn), float)
            break
    if t is None and hasattr(res, "to_run"):
        run = res.to_run()
        t, p = np.asarray(run.pose_t, float), np.asarray(run.pose, float)
    if t is None or p is None or p.ndim != 2:
        return None
    tgt = getattr(res, "p_des", None)
    if tgt is None:
        tgt = getattr(res, "target", None)
    if tgt is None:
        tgt = target
    if tgt is None:
        tgt = DEFAULT_TARGET_2D if d == 2 else np.zeros(d)
    tgt = np.asarray(tgt, dtype=float)
    if tgt.ndim == 2:  # a trajectory of set points, one per sample
        tgt = tgt[: len(p)]
    return t, np.linalg.norm(p - tgt, axis=-1), p


# -- after the last step --------------------------------------------------------------------
def workspace_figure(ctx: RunContext) -> None:
    """Workspace plot of the run: anchors before/after/truth, identification and validation
    paths (drawn once all steps ran, from what they left in the context)."""
    if not ctx.task.outputs.plots or "calibrated" not in ctx.data:
        return
    from cableid.pipeline import plots

    anchors = {"nominal": ctx.robot().anchors, "calibrated": ctx.data["calibrated"].anchors}
    truth = ctx.truth()
    if truth is not None:
        anchors["truth"] = truth.anchors
    paths: dict[str, np.ndarray] = {}
    run = ctx.data.get("run")
    if run is not None:
        pose = np.asarray(run.pose)
        paths["logged run"] = pose[:: max(1, len(pose) // 3000)]
    paths.update(ctx.data.get("validation_paths", {}))
    robot = truth if truth is not None else ctx.data["calibrated"]
    feasible = _feasible_points(robot) if robot.dimension == 2 else None
    path = plots.workspace_plot(ctx.out_dir / "workspace.png", anchors, paths,
                                title=f"{ctx.task.name}: anchors and paths", feasible=feasible)
    ctx.add_artifact("workspace", path)


def _feasible_points(robot: Any, n: int = 90) -> np.ndarray | None:
    """Grid points (M, 2) [m] of the static wrench-feasible workspace (thesis eq. 2.31)."""
    from cableid.model.workspace import wrench_feasible_grid

    lo, hi = robot.anchors.min(axis=0), robot.anchors.max(axis=0)
    grid = wrench_feasible_grid(robot, np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    return grid.points()[grid.mask.ravel()]


__all__ = ["identify_step", "simulate_step", "validate_step", "workspace_figure"]
