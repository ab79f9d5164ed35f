"""Judge a calibration in closed loop: nominal vs calibrated model against the same plant.

Both models drive the same plant with the same controller, reference and seed; the ratio of
every metric is reported. The default is a PD law with the model's anchors fixed (``pda``
without estimator): its regulation offset is a steady function of the model error, so the
comparison measures the calibration itself. (A PID's slow integral removes part of the offset
as time goes on, and an adaptive controller corrects the anchors online.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import pandas as pd

from cableid.model.robot import Robot
from cableid.simulation.core import SimulationResult, as_robot, simulate

COMPARED = ("l2_error", "max_error_last_5s", "final_error", "final_anchor_error", "energy")
"""Summary metrics compared by :class:`ValidationResult`."""


@dataclass
class ValidationResult:
    """The runs with the nominal and with the calibrated model, and their comparison.

    Attributes
    ----------
    nominal, calibrated : SimulationResult
        The two closed-loop runs (same plant, controller, reference, seed).
    """

    nominal: SimulationResult
    calibrated: SimulationResult

    @property
    def improvement(self) -> dict[str, float]:
        """``{metric: nominal / calibrated}`` for the :data:`COMPARED` metrics (> 1: better)."""
        a, b = self.nominal.summary, self.calibrated.summary
        return {k: a[k] / b[k] if b[k] > 0 else float("inf") for k in COMPARED}

    @property
    def summary(self) -> dict[str, Any]:
        """``nominal.<metric>``, ``calibrated.<metric>`` and ``improvement.<metric>``."""
        a, b = self.nominal.summary, self.calibrated.summary
        imp = self.improvement
        out: dict[str, Any] = {}
        for k in COMPARED:
            out[f"nominal.{k}"] = a[k]
            out[f"calibrated.{k}"] = b[k]
            out[f"improvement.{k}"] = imp[k]
        return out

    def to_pandas(self) -> pd.DataFrame:
        """One row per compared metric (index ``metric``): ``nominal``, ``calibrated``,
        ``improvement`` (nominal / calibrated)."""
        a, b = self.nominal.summary, self.calibrated.summary
        imp = self.improvement
        return pd.DataFrame(
            {"nominal": [a[k] for k in COMPARED], "calibrated": [b[k] for k in COMPARED],
             "improvement": [imp[k] for k in COMPARED]},
            index=pd.Index(COMPARED, name="metric"))


def validate(plant: Robot | str | os.PathLike[str], nominal: Robot | str | os.PathLike[str],
             calibrated: Robot | str | os.PathLike[str], *, controller: str = "pda",
             estimator: str | None = "none", **kwargs: Any) -> ValidationResult:
    """Simulate ``nominal`` and ``calibrated`` against ``plant`` and compare them.

    Writes nothing and prints nothing (unless ``progress=True``).

    Parameters
    ----------
    plant, nominal, calibrated : Robot or path
        The truth, and the two models the controller believes in turn.
    controller, estimator : str
        As :func:`~cableid.simulation.simulate`; the default, PD without estimator, keeps each
        model's anchors.
    **kwargs
        Further arguments of :func:`~cableid.simulation.simulate` (``target``, ``duration``,
        ``seed``, ``gains`` ...), the same for both runs.

    Returns
    -------
    ValidationResult
    """
    truth = as_robot(plant, "plant")
    a = simulate(truth, nominal, controller=controller, estimator=estimator, **kwargs)
    b = simulate(truth, calibrated, controller=controller, estimator=estimator, **kwargs)
    return ValidationResult(a, b)


__all__ = ["COMPARED", "ValidationResult", "validate"]
