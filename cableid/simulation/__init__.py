"""Closed-loop simulator: plant, sensors, controllers, trajectories, metrics (thesis ch. 4-5).

- :func:`simulate` — one closed-loop run (:class:`SimulationResult`, ``.summary()``,
  ``.to_frame()``, ``.to_run()``);
- :func:`simulate_files` — the ``cableid simulate`` command: robot files in, MCAP + JSON out;
- :func:`validate_calibration` — nominal vs calibrated model against the same plant;
- :func:`monte_carlo` — many runs with random anchor errors, in parallel.
"""

from cableid.simulation.core import (
    ESTIMATORS,
    INTEGRATORS,
    THESIS_TARGET,
    Adaptation,
    SimulationResult,
    simulate,
)
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.trajectories import Excitation, MultiSine, SetPoint, StopGo, Trajectory


def __getattr__(name: str):  # lazy: these pull in the log writer / plotting
    if name == "simulate_files":
        from cableid.simulation.files import simulate_files

        return simulate_files
    if name in ("validate_calibration", "ValidationResult"):
        from cableid.simulation import validate

        return getattr(validate, name)
    if name in ("monte_carlo", "MonteCarloResult"):
        from cableid.simulation import montecarlo

        return getattr(montecarlo, name)
    raise AttributeError(name)


__all__ = [
    "ESTIMATORS",
    "INTEGRATORS",
    "THESIS_TARGET",
    "Adaptation",
    "Excitation",
    "MonteCarloResult",
    "MultiSine",
    "SensorNoise",
    "SetPoint",
    "SimulationResult",
    "StopGo",
    "Trajectory",
    "ValidationResult",
    "monte_carlo",
    "simulate",
    "simulate_files",
    "validate_calibration",
]
