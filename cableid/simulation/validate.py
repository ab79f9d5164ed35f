"""Judge a calibration in closed loop: nominal vs calibrated model against the same plant.

Both models drive the same plant with the same controller, reference and seed; the ratio of
every metric is reported. The default controller is a PD law with the model's anchors fixed
(``pda`` without estimator; ``pid`` with ``ki = 0`` for a rigid platform): its tracking error
is a steady function of the model error, so the comparison measures the calibration itself. (A
PID's slow integral removes part of the offset as time goes on, and an adaptive controller
corrects the anchors online.)

**Reference**: a trajectory through the workspace by default, the stop-and-go routine of
:func:`~cableid.simulation.trajectories.named_trajectory` sized to the plant (moves between
way-points with dwells), not one set point; ``target=`` gives a set point instead.

**Friction**: when the calibrated model carries friction tables (identified with the anchors)
the controller compensates friction with the model's tables (``compensation``, without online
friction estimation), so the nominal and the calibrated friction are part of the comparison;
``compensation=False`` turns it off.

**Confidence**: the calibrated anchors are uncertain (their ``anchor_std`` in the calibrated
file, the diagonal of the identification's covariance). With ``samples = R > 0`` the calibrated
model is also run with ``R`` anchor sets drawn from ``N(anchors, anchor_std^2)`` (compiled and
in parallel, :func:`~cableid.simulation.montecarlo.model_samples`); :attr:`ValidationResult.
confidence` then reports each metric's median and 95th percentile over the samples, the share
of samples better than the nominal model, and ``nominal / p95``: "calibration helped" with a
confidence statement (``p95 < nominal``: at least 95 % of the plausible calibrated models do
better than the nominal one).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.errors import SimulationInputError
from cableid.model.robot import Robot
from cableid.simulation.core import SimulationResult, as_robot, simulate
from cableid.simulation.montecarlo import METRIC_COLUMNS, MonteCarloResult, model_samples

if TYPE_CHECKING:
    import pandas as pd

COMPARED = ("l2_error", "max_error_last_5s", "final_error", "final_anchor_error", "energy")
"""Summary metrics compared by :class:`ValidationResult`."""

SPREAD_METRICS = ("l2_error", "max_error_last_5s")
"""Metrics whose spread over the calibration's uncertainty :attr:`ValidationResult.confidence`
reports."""

DEFAULT_SAMPLES = 64
"""Calibrated models drawn from the anchors' uncertainty by default."""


@dataclass
class ValidationResult:
    """The runs with the nominal and with the calibrated model, and their comparison.

    Attributes
    ----------
    nominal, calibrated : SimulationResult
        The two closed-loop runs (same plant, controller, reference, seed).
    spread : MonteCarloResult or None
        Runs of calibrated models drawn from the anchors' uncertainty (None: no samples, or
        no ``anchor_std`` in the calibrated file).
    info : dict
        Reference, controller, compensation and the sampling set-up.
    """

    nominal: SimulationResult
    calibrated: SimulationResult
    spread: MonteCarloResult | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def improvement(self) -> dict[str, float]:
        """``{metric: nominal / calibrated}`` for the :data:`COMPARED` metrics (> 1: better)."""
        a, b = self.nominal.summary, self.calibrated.summary
        return {k: a[k] / b[k] if b[k] > 0 else float("inf") for k in COMPARED}

    @property
    def confidence(self) -> dict[str, float]:
        """Per metric of :data:`SPREAD_METRICS`: ``<m>.p50``, ``<m>.p95`` over the sampled
        calibrated models, ``<m>.better_fraction`` (share of samples below the nominal run)
        and ``<m>.nominal_over_p95``; empty without samples."""
        if self.spread is None:
            return {}
        a = self.nominal.summary
        out: dict[str, float] = {"samples": float(self.spread.metrics.shape[0])}
        for k in SPREAD_METRICS:
            col = self.spread.metrics[:, METRIC_COLUMNS.index(k)]
            p50, p95 = (float(x) for x in np.percentile(col, [50.0, 95.0]))
            out[f"{k}.p50"] = p50
            out[f"{k}.p95"] = p95
            out[f"{k}.better_fraction"] = float(np.mean(col < a[k]))
            out[f"{k}.nominal_over_p95"] = a[k] / p95 if p95 > 0 else float("inf")
        return out

    @property
    def summary(self) -> dict[str, Any]:
        """``nominal.<metric>``, ``calibrated.<metric>``, ``improvement.<metric>`` and the
        ``confidence.*`` entries."""
        a, b = self.nominal.summary, self.calibrated.summary
        imp = self.improvement
        out: dict[str, Any] = {}
        for k in COMPARED:
            out[f"nominal.{k}"] = a[k]
            out[f"calibrated.{k}"] = b[k]
            out[f"improvement.{k}"] = imp[k]
        for k, v in self.confidence.items():
            out[f"confidence.{k}"] = v
        return out

    def statement(self, metric: str = "max_error_last_5s") -> str:
        """One sentence on whether the calibration helped, with its confidence."""
        a, b = self.nominal.summary[metric], self.calibrated.summary[metric]
        text = f"{metric}: nominal {a:.4g}, calibrated {b:.4g} ({a / b:.3g}x)" if b > 0 else \
            f"{metric}: nominal {a:.4g}, calibrated {b:.4g}"
        conf = self.confidence
        if conf:
            text += (f"; over {int(conf['samples'])} calibrated models drawn from the anchors' "
                     f"uncertainty the 95th percentile is {conf[f'{metric}.p95']:.4g} "
                     f"({conf[f'{metric}.nominal_over_p95']:.3g}x below nominal), "
                     f"{100 * conf[f'{metric}.better_fraction']:.0f} % better than nominal")
        return text

    def to_pandas(self) -> pd.DataFrame:
        """One row per compared metric (index ``metric``): ``nominal``, ``calibrated``,
        ``improvement`` (nominal / calibrated) and, with samples, ``calibrated_p50``,
        ``calibrated_p95``."""
        import pandas as pd
        a, b = self.nominal.summary, self.calibrated.summary
        imp = self.improvement
        frame = pd.DataFrame(
            {"nominal": [a[k] for k in COMPARED], "calibrated": [b[k] for k in COMPARED],
             "improvement": [imp[k] for k in COMPARED]},
            index=pd.Index(COMPARED, name="metric"))
        if self.spread is not None:
            for q in (50, 95):
                frame[f"calibrated_p{q}"] = [
                    float(np.percentile(self.spread.metrics[:, METRIC_COLUMNS.index(k)], q))
                    if k in METRIC_COLUMNS else np.nan for k in COMPARED]
        return frame


def anchor_samples(robot: Robot, samples: int, seed: int = 0) -> np.ndarray | None:
    """``samples`` anchor sets (R, n, d) drawn from ``N(anchors, anchor_std^2)`` per coordinate
    (None when the robot has no ``anchor_std``, or ``samples == 0``)."""
    stds = [c.anchor_std for c in robot.cables]
    if samples == 0 or all(s is None for s in stds):
        return None
    std = np.array([np.zeros(robot.dimension) if s is None else s for s in stds], dtype=float)
    if not np.any(std > 0):
        return None
    rng = np.random.default_rng(seed)
    return robot.anchors[None] + std[None] * rng.standard_normal((samples, *std.shape))


def validate(plant: Robot | str | os.PathLike[str], nominal: Robot | str | os.PathLike[str],
             calibrated: Robot | str | os.PathLike[str], *, controller: str | None = None,
             estimator: str | None = "none", trajectory: Any = "stopgo",
             samples: int = DEFAULT_SAMPLES, compensation: bool | None = None,
             duration: float = 40.0, **kwargs: Any) -> ValidationResult:
    """Simulate ``nominal`` and ``calibrated`` against ``plant`` and compare them.

    Writes nothing and prints nothing (unless ``progress=True``).

    Parameters
    ----------
    plant, nominal, calibrated : Robot or path
        The truth, and the two models the controller believes in turn.
    controller, estimator : str
        As :func:`~cableid.simulation.simulate`; the default, PD without estimator (``pda``;
        a rigid platform: ``pid`` with ``ki = 0``), keeps each model's anchors.
    trajectory : str, Trajectory or None
        The reference (default the stop-and-go routine through the plant's workspace); a
        ``target=`` keyword runs that set point instead.
    samples : int
        Calibrated models drawn from the calibrated anchors' ``anchor_std`` (0: none).
    compensation : bool, optional
        Friction compensation with each model's friction tables (default: on when the
        calibrated model has friction tables).
    duration : float
        Simulated time [s].
    **kwargs
        Further arguments of :func:`~cableid.simulation.simulate` (``dt``, ``seed``,
        ``gains`` ...), the same for every run.

    Returns
    -------
    ValidationResult

    Raises
    ------
    SimulationInputError
        For a negative number of samples (and everything :func:`simulate` refuses).
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise SimulationInputError(f"samples must be an integer >= 0, got {samples!r}")
    truth = as_robot(plant, "plant")
    nom = as_robot(nominal, "nominal")
    cal = as_robot(calibrated, "calibrated")
    kw: dict[str, Any] = dict(kwargs, duration=duration)
    if controller is None:
        controller = "pid" if truth.is_rigid else "pda"
        if truth.is_rigid and "gains" not in kw:
            from cableid.simulation.controllers import default_gains

            kw["gains"] = default_gains(cal.mass, cal.inertia_matrix).replace(ki=0.0, kri=0.0)
    if "target" in kw and kw["target"] is not None:
        trajectory = None
    if trajectory is not None:
        from cableid.simulation.trajectories import named_trajectory

        if isinstance(trajectory, str):
            trajectory = named_trajectory(trajectory, truth, duration=duration,
                                          seed=int(kw.get("seed", 0)))
        kw["trajectory"] = trajectory
    if compensation is None:
        compensation = cal.has_friction and not truth.is_rigid
    if compensation:
        kw["compensation"] = True
        kw.setdefault("friction_estimation", False)
    a = simulate(truth, nom, controller=controller, estimator=estimator, **kw)
    b = simulate(truth, cal, controller=controller, estimator=estimator, **kw)
    spread = None
    draws = anchor_samples(cal, samples, int(kw.get("seed", 0)) + 7)
    if draws is not None:
        spread = model_samples(truth, cal, draws, controller=controller, estimator=estimator,
                               **{k: v for k, v in kw.items() if k != "progress"})
    info = {"controller": controller, "estimator": a.estimator,
            "reference": type(trajectory).__name__ if trajectory is not None else "SetPoint",
            "compensation": bool(compensation), "samples": 0 if draws is None else samples,
            "duration_s": duration}
    return ValidationResult(a, b, spread, info)


__all__ = ["COMPARED", "DEFAULT_SAMPLES", "SPREAD_METRICS", "ValidationResult",
           "anchor_samples", "validate"]
