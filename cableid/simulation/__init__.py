"""Simulated runs: the closed-loop simulator (thesis ch. 4-5) and known-truth logging runs.

- :func:`simulate` — one closed-loop run (:class:`SimulationResult`: ``.summary``,
  ``.to_pandas()``, ``.to_run()``), plant and robot as :class:`~cableid.model.robot.Robot` or
  robot-file paths; writes and prints nothing;
- :func:`validate` — nominal vs calibrated model against the same plant
  (:class:`ValidationResult`);
- :func:`simulate_files` — the ``cableid simulate`` command: robot files in, MCAP + JSON out;
- :func:`monte_carlo` — many runs with random anchor errors, in parallel;
- :func:`~cableid.simulation.synthetic.synthetic_run` — a logging run with known truth;
- one :class:`SensorNoise` and one trajectory family (:class:`SetPoint`, :class:`Excitation`,
  :class:`Spiral`, :class:`MultiSine`, :class:`StopGo`) for both kinds of run.
"""

from cableid.simulation.core import (
    ESTIMATORS,
    INTEGRATORS,
    THESIS_TARGET,
    Adaptation,
    SimulationResult,
    simulate,
    warm_up,
)
from cableid.simulation.sensors import T0_NS, SensorNoise
from cableid.simulation.trajectories import (
    Excitation,
    FunctionTrajectory,
    MultiSine,
    SetPoint,
    Spiral,
    StopGo,
    Trajectory,
)
from cableid.simulation.validate import ValidationResult, validate


def __getattr__(name: str):  # lazy: these pull in the log writer, plotting, threads
    if name == "simulate_files":
        from cableid.simulation.files import simulate_files

        return simulate_files
    if name in ("monte_carlo", "MonteCarloResult"):
        from cableid.simulation import montecarlo

        return getattr(montecarlo, name)
    if name == "synthetic_run":
        from cableid.simulation.synthetic import synthetic_run

        return synthetic_run
    raise AttributeError(name)


__all__ = [
    "ESTIMATORS",
    "INTEGRATORS",
    "T0_NS",
    "THESIS_TARGET",
    "Adaptation",
    "Excitation",
    "FunctionTrajectory",
    "MonteCarloResult",
    "MultiSine",
    "SensorNoise",
    "SetPoint",
    "SimulationResult",
    "Spiral",
    "StopGo",
    "Trajectory",
    "ValidationResult",
    "monte_carlo",
    "simulate",
    "simulate_files",
    "synthetic_run",
    "validate",
    "warm_up",
]
