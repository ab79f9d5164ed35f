"""Monte Carlo of closed-loop runs with random anchor errors, compiled and in parallel.

Each run starts the controller from anchors ``a_i + N(0, anchor_std^2)`` (per coordinate) on
the same plant; all runs share gains, trajectory and plant friction. The runs execute in the
compiled kernel's ``prange`` loop (one thread per core by default) and keep only their
metrics; each run gives the numbers of the same :func:`~cableid.simulation.simulate` (the
same compiled loop; the metrics are summed in the kernel instead of numpy).

Threads: numba picks its threading layer at the first parallel call (``tbb``, ``omp`` or its
bundled ``workqueue``, the only one a plain ``pip install`` is sure to have). ``workqueue``
aborts the process when two threads launch parallel kernels at once, so launches are
serialised here (a launch uses every core anyway).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.errors import SimulationInputError
from cableid.model.robot import Robot
from cableid.simulation import _kernel as K
from cableid.simulation.controllers import Gains, check_controller
from cableid.simulation.core import (
    Adaptation,
    _setup,
    as_robot,
    check_estimator,
    match_cables,
    resolve_defaults,
    simulate,
)

if TYPE_CHECKING:
    import pandas as pd

_LAUNCH = threading.Lock()  # one parallel kernel at a time (see the module docstring)

_OPTIONS = frozenset({"friction", "compensation", "friction_estimation", "trajectory", "sensors",
                      "start", "capstan"})
"""Further keyword arguments of :func:`monte_carlo` (as :func:`~cableid.simulation.simulate`)."""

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

    def to_pandas(self) -> pd.DataFrame:
        """One row per run: the metrics and the largest initial anchor error."""
        import pandas as pd
        df = pd.DataFrame(self.metrics, columns=list(METRIC_COLUMNS))
        df["initial_anchor_error"] = np.max(np.linalg.norm(self.anchor_errors, axis=-1),
                                            axis=-1)
        df.index.name = "run"
        return df

    def describe(self) -> pd.DataFrame:
        """Mean, std and percentiles of every metric."""
        return self.to_pandas().describe(percentiles=[0.05, 0.5, 0.95])


def monte_carlo(plant: Robot | str, *, controller: str = "pda", estimator: str | None = "rls",
                n_runs: int = 1000, anchor_std: float = 0.25, duration: float = 40.0,
                dt: float = 1e-3, target: Any = None, seed: int = 0,
                gains: Gains | None = None, adaptation: Adaptation | None = None,
                threads: int | None = None, **kwargs: Any) -> MonteCarloResult:
    """Run ``n_runs`` closed loops whose controllers start from randomly perturbed anchors.

    Parameters
    ----------
    plant : Robot or path
        The truth (also the nominal model apart from the anchors).
    controller, estimator : str
        As :func:`~cableid.simulation.simulate`.
    n_runs : int
        Number of runs R.
    anchor_std : float
        Standard deviation of the anchor error per coordinate [m].
    threads : int, optional
        Threads of the compiled loop (default: numba's, one per core).
    duration, dt, target, gains, adaptation, **kwargs
        As :func:`~cableid.simulation.simulate` (kwargs: friction, trajectory, ...).

    Returns
    -------
    MonteCarloResult
        ``info`` also holds ``threads`` and numba's ``threading_layer``.
    """
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise SimulationInputError(f"n_runs must be a positive integer, got {n_runs!r}")
    if not anchor_std >= 0:
        raise SimulationInputError(f"anchor_std must be >= 0, got {anchor_std}")
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise SimulationInputError(f"threads must be a positive integer, got {threads!r}")
    unknown = set(kwargs) - _OPTIONS
    if unknown:
        raise SimulationInputError(
            f"unexpected arguments: {', '.join(sorted(unknown))}; expected some of "
            f"{', '.join(sorted(_OPTIONS))}")
    plant = as_robot(plant, "plant")
    ctrl = check_controller(controller)
    est = check_estimator(estimator, ctrl)
    rng = np.random.default_rng(seed)
    errs = anchor_std * rng.standard_normal((n_runs, plant.n_cables, plant.dimension))
    s = _setup(plant, plant, ctrl, est, target=target, duration=duration, dt=dt, seed=seed,
               gains=gains, adaptation=adaptation, integrator="rk4", **kwargs)
    lay = s.layout
    n, d = lay.n, lay.d
    X0s = np.tile(s.X0, (n_runs, 1))
    X0s[:, lay.anchors] = (plant.anchors[None] + errs).reshape(n_runs, -1)
    anchors_s = np.broadcast_to(plant.anchors, (n_runs, n, d)).copy()
    args = list(s.args)
    args[2] = anchors_s
    with _LAUNCH:
        before, layer = _threads(threads)
        running = _threads(None)[0]  # what numba actually runs with (capped)
        try:
            t0 = time.perf_counter()
            metrics = K.run_many(X0s, s.nsteps, s.dt, *args)
            wall = time.perf_counter() - t0
        finally:
            if threads is not None:
                _threads(before)  # restore, also when the run raises
        if layer is None:
            layer = _threading_layer()
    return MonteCarloResult(metrics, errs, ctrl, est, wall, dict(
        s.info, n_runs=n_runs, anchor_std=anchor_std, threads=running,
        threading_layer=layer))


_MODEL_OPTIONS = _OPTIONS | {"duration", "dt", "target", "seed", "gains", "adaptation",
                             "friction_estimation"}


def model_samples(plant: Robot | str, model: Robot | str, anchors: np.ndarray, *,
                  controller: str = "pda", estimator: str | None = "none",
                  threads: int | None = None, **kwargs: Any) -> MonteCarloResult:
    """Closed loops of one plant under models that differ only in their anchors.

    The spread of a calibration: ``anchors`` (R, n, d) are samples of the calibrated anchors
    (for example from their standard deviations); run ``r`` is
    :func:`~cableid.simulation.simulate` with ``model.with_anchors(anchors[r])`` (same
    defaults: gains, target, start), except that the internal-tension scale (``alpha``, see
    :func:`~cableid.simulation.simulate`'s ``info["alpha_scale"]``) is the model's for every
    sample. Point-mass runs execute in the compiled parallel loop (:func:`monte_carlo`'s);
    rigid platforms run one after the other.

    Parameters
    ----------
    plant, model : Robot or path
    anchors : ndarray, shape (R, n, d)
        The model's anchors of every run [m] (cables in the model's order).
    controller, estimator : str
    threads : int, optional
    **kwargs
        As :func:`~cableid.simulation.simulate` (duration, dt, target, seed, gains,
        trajectory, friction, compensation, ...).

    Returns
    -------
    MonteCarloResult
        ``anchor_errors`` are ``anchors - model.anchors``.
    """
    unknown = set(kwargs) - _MODEL_OPTIONS
    if unknown:
        raise SimulationInputError(
            f"unexpected arguments: {', '.join(sorted(unknown))}; expected some of "
            f"{', '.join(sorted(_MODEL_OPTIONS))}")
    plant = as_robot(plant, "plant")
    model = as_robot(model, "model")
    A = np.asarray(anchors, dtype=float)
    if A.ndim != 3 or A.shape[1:] != model.anchors.shape or A.shape[0] < 1:
        raise SimulationInputError(
            f"anchors must have shape (R, {model.n_cables}, {model.dimension}), got {A.shape}")
    ctrl = check_controller(controller)
    est = check_estimator(estimator, ctrl)
    errs = A - model.anchors[None]
    if plant.is_rigid:
        t0 = time.perf_counter()
        rows = []
        for a in A:
            summ = simulate(plant, model.with_anchors(a), controller=ctrl, estimator=est,
                            **kwargs).summary
            rows.append([summ[k] for k in METRIC_COLUMNS])
        return MonteCarloResult(np.array(rows, dtype=float), errs, ctrl, est,
                                time.perf_counter() - t0, {"n_runs": len(A), "threads": 1})
    matched = match_cables(plant, model)
    A = A[:, [model.cable_index(c) for c in plant.cable_names]]
    model = matched
    kw = dict(kwargs)
    gains, target, start = resolve_defaults(plant, model, kw.pop("gains", None),
                                            kw.pop("target", None), kw.get("trajectory"),
                                            kw.pop("start", None))
    s = _setup(plant, model, ctrl, est, gains=gains, target=target, start=start,
               integrator="rk4", **kw)
    lay = s.layout
    R = A.shape[0]
    X0s = np.tile(s.X0, (R, 1))
    X0s[:, lay.anchors] = A.reshape(R, -1)
    args = list(s.args)
    args[2] = np.broadcast_to(plant.anchors, (R, lay.n, lay.d)).copy()
    with _LAUNCH:
        before, layer = _threads(threads)
        running = _threads(None)[0]
        try:
            t0 = time.perf_counter()
            metrics = K.run_many(X0s, s.nsteps, s.dt, *args)
            wall = time.perf_counter() - t0
        finally:
            if threads is not None:
                _threads(before)
        if layer is None:
            layer = _threading_layer()
    return MonteCarloResult(metrics, errs, ctrl, est, wall, dict(
        s.info, n_runs=R, threads=running, threading_layer=layer))


def _threads(n: int | None) -> tuple[int, str | None]:
    """Set numba's thread count for this thread (None: leave it); returns the previous one."""
    try:
        import numba
    except ImportError:  # pragma: no cover - the kernel then runs as Python
        return 1, "none"
    old = numba.get_num_threads()
    if n is not None:
        numba.set_num_threads(min(n, int(getattr(numba.config, "NUMBA_NUM_THREADS", n))))
    return old, None


def _threading_layer() -> str:
    try:
        import numba

        return str(numba.threading_layer())
    except (ImportError, ValueError):  # pragma: no cover - no parallel launch happened
        return "none"


__all__ = ["METRIC_COLUMNS", "MonteCarloResult", "model_samples", "monte_carlo"]
