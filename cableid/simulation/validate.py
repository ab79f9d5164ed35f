"""Judge a calibration in closed loop: nominal vs calibrated model against the same plant.

Both models drive the same plant with the same controller, trajectory and seed; the
improvement of every metric is reported. A fixed-model controller (default ``pda`` without
estimator) keeps the model's anchors fixed, so the comparison measures the calibration itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from cableid.model.robot import Robot
from cableid.simulation.core import SimulationResult, simulate

COMPARED = ("l2_error", "max_error_last_5s", "final_error", "final_anchor_error", "energy")


@dataclass
class ValidationResult:
    """Runs with the nominal and the calibrated model, and their comparison."""

    nominal: SimulationResult
    calibrated: SimulationResult

    def summary(self) -> dict[str, Any]:
        """Metrics of both runs and ``improvement.<metric>`` = nominal / calibrated."""
        a, b = self.nominal.summary(), self.calibrated.summary()
        out: dict[str, Any] = {}
        for k in COMPARED:
            out[f"nominal.{k}"] = a[k]
            out[f"calibrated.{k}"] = b[k]
            out[f"improvement.{k}"] = a[k] / b[k] if b[k] > 0 else float("inf")
        return out

    def to_frame(self) -> pd.DataFrame:
        """One row per metric: nominal, calibrated, ratio."""
        s = self.summary()
        return pd.DataFrame(
            {"nominal": [s[f"nominal.{k}"] for k in COMPARED],
             "calibrated": [s[f"calibrated.{k}"] for k in COMPARED],
             "improvement": [s[f"improvement.{k}"] for k in COMPARED]},
            index=pd.Index(COMPARED, name="metric"))


def validate_calibration(plant: Robot, nominal: Robot, calibrated: Robot,
                         controller: str = "pda", estimator: str | None = "none",
                         **kwargs: Any) -> ValidationResult:
    """Simulate ``nominal`` and ``calibrated`` against ``plant`` and compare (kwargs: simulate)."""
    a = simulate(plant, nominal, controller, estimator, **kwargs)
    b = simulate(plant, calibrated, controller, estimator, **kwargs)
    return ValidationResult(a, b)


__all__ = ["ValidationResult", "validate_calibration"]
