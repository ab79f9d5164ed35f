"""Monte Carlo of closed-loop runs with random anchor errors, compiled and in parallel.

Each run starts the controller from anchors ``a_i + N(0, anchor_std^2)`` (per coordinate) on
the same plant; all runs share gains, trajectory and plant friction. The runs execute in the
compiled kernel's ``prange`` loop (one thread per core) and keep only their metrics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from cableid.controllers import Gains, check_controller
from cableid.errors import SimulationError
from cableid.robot import Robot
from cableid.simulation import _kernel as K
from cableid.simulation.core import Adaptation, _check_estimator, _setup
from cableid.simulation.sensors import SensorNoise

METRIC_COLUMNS = ("l2_error", "max_error_first_5s", "max_error_last_5s", "energy",
                  "tension_min", "tension_max", "final_anchor_error", "slack_samples")


@dataclass
class MonteCarloResult:
    """Metrics of every run (R, 8) and the initial anchor errors (R, n, d) [m]."""

    metrics: np.ndarray
    anchor_errors: np.ndarray
    controller: str
    estimator: str
    wall_time_s: float
    info: dict[str, Any] = field(default_factory=dict)

    def to_frame(self) -> pd.DataFrame:
        """One row per run: the metrics and the largest initial anchor error."""
        df = pd.DataFrame(self.metrics, columns=list(METRIC_COLUMNS))
        df["initial_anchor_error"] = np.max(np.linalg.norm(self.anchor_errors, axis=-1),
                                            axis=-1)
        df.index.name = "run"
        return df

    def describe(self) -> pd.DataFrame:
        """Mean, std and percentiles of every metric."""
        return self.to_frame().describe(percentiles=[0.05, 0.5, 0.95])


def monte_carlo(plant: Robot, controller: str = "pda", estimator: str | None = "rls", *,
                n_runs: int = 1000, anchor_std: float = 0.25, duration: float = 40.0,
                dt: float = 1e-3, target: Any = None, seed: int = 0,
                gains: Gains | None = None, adaptation: Adaptation | None = None,
                **kwargs: Any) -> MonteCarloResult:
    """Run ``n_runs`` closed loops whose controllers start from randomly perturbed anchors.

    Parameters
    ----------
    plant : Robot
        The truth (also the nominal model apart from the anchors).
    controller, estimator : str
        As :func:`~cableid.simulation.simulate`.
    n_runs : int
        Number of runs R.
    anchor_std : float
        Standard deviation of the anchor error per coordinate [m].
    duration, dt, target, gains, adaptation, **kwargs
        As :func:`~cableid.simulation.simulate` (kwargs: friction, trajectory, ...).
    """
    if not isinstance(n_runs, int) or n_runs < 1:
        raise SimulationError(f"n_runs must be a positive integer, got {n_runs!r}")
    if not anchor_std >= 0:
        raise SimulationError(f"anchor_std must be >= 0, got {anchor_std}")
    ctrl = check_controller(controller)
    est = _check_estimator(estimator, ctrl)
    rng = np.random.default_rng(seed)
    errs = anchor_std * rng.standard_normal((n_runs, plant.n_cables, plant.dimension))
    s = _setup(plant, plant, ctrl, est, target=target, duration=duration, dt=dt,
               friction=kwargs.pop("friction", None),
               compensation=kwargs.pop("compensation", False),
               friction_estimation=kwargs.pop("friction_estimation", None),
               trajectory=kwargs.pop("trajectory", None),
               sensors=kwargs.pop("sensors", SensorNoise()), seed=seed,
               gains=Gains() if gains is None else gains,
               adaptation=Adaptation() if adaptation is None else adaptation,
               start=kwargs.pop("start", None), capstan=kwargs.pop("capstan", None),
               integrator="rk4")
    if kwargs:
        raise SimulationError(f"unexpected arguments: {', '.join(kwargs)}")
    n, d = s.n, s.d
    X0s = np.tile(s.X0, (n_runs, 1))
    ia = 3 * d
    X0s[:, ia:ia + n * d] = (plant.anchors[None] + errs).reshape(n_runs, -1)
    anchors_s = np.broadcast_to(plant.anchors, (n_runs, n, d)).copy()
    args = list(s.args)
    args[2] = anchors_s
    t0 = time.perf_counter()
    metrics = K.run_many(X0s, s.nsteps, s.dt, *args)
    wall = time.perf_counter() - t0
    return MonteCarloResult(metrics, errs, ctrl, est, wall, dict(s.info, n_runs=n_runs,
                                                                anchor_std=anchor_std))


__all__ = ["METRIC_COLUMNS", "MonteCarloResult", "monte_carlo"]
