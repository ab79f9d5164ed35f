"""The result of an identification: estimates, covariance, residuals, history, diagnostics."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from cableid.identification.identifiability import Identifiability
from cableid.model.robot import Robot


@dataclass(frozen=True)
class History:
    """Estimates over time.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times [s] (relative to the run's ``t0_ns``).
    theta : ndarray, shape (K, P)
        Estimate using the data up to ``t``.
    std : ndarray, shape (K, P)
        Its standard deviation (NaN when the estimator gives none).
    names : tuple of str
    """

    t: np.ndarray
    theta: np.ndarray
    std: np.ndarray
    names: tuple[str, ...]

    def to_frame(self) -> pd.DataFrame:
        """Columns ``<name>`` and ``<name>_std`` indexed by ``t``."""
        data: dict[str, np.ndarray] = {}
        for k, n in enumerate(self.names):
            data[n] = self.theta[:, k]
            data[f"{n}_std"] = self.std[:, k]
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"))


@dataclass(frozen=True)
class IdentificationResult:
    """Everything :func:`cableid.identification.identify` found.

    Attributes
    ----------
    robot : Robot
        The calibrated robot (estimates, ``*_std``, ``identification`` table).
    nominal : Robot
        The robot it started from.
    theta : ndarray, shape (P,)
        Estimated parameters (see ``names``).
    cov : ndarray, shape (P, P)
    names : tuple of str
    method : str
        Estimator actually used (``auto`` resolved).
    residuals : dict of str to ndarray
        Unwhitened residuals of the inliers per model (``kinematic`` (N, n) [m], ``force``
        (N, d) [N], ``friction`` (N, n) [N]).
    residual_t : dict of str to ndarray
        Their times [s].
    residual_rms : dict of str to float
    n_samples : dict of str to int
        Samples used per model (inliers).
    noise : dict of str to float
        Estimated noise per stream (``pose_m``, ``encoder_m``, ``force_N``, ``tension_N``).
    identifiability : Identifiability
    history : History or None
    success : bool
    message : str
    info : dict
        Anything else worth recording (outliers rejected, autocorrelation times ...).
    """

    robot: Robot
    nominal: Robot
    theta: np.ndarray
    cov: np.ndarray
    names: tuple[str, ...]
    method: str
    residuals: dict[str, np.ndarray]
    residual_t: dict[str, np.ndarray]
    residual_rms: dict[str, float]
    n_samples: dict[str, int]
    noise: dict[str, float]
    identifiability: Identifiability
    history: History | None = None
    success: bool = True
    message: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def std(self) -> np.ndarray:
        """Standard deviations of ``theta``, shape (P,)."""
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))

    def estimate(self, name: str) -> tuple[float, float]:
        """Estimate and standard deviation of the parameter called ``name``."""
        k = self.names.index(name)
        return float(self.theta[k]), float(self.std[k])

    def to_frame(self) -> pd.DataFrame:
        """One row per parameter: ``estimate``, ``std``, ``nominal``, ``change``."""
        nominal = nominal_theta(self.nominal, self.names)
        return pd.DataFrame(
            {"estimate": self.theta, "std": self.std, "nominal": nominal,
             "change": self.theta - nominal},
            index=pd.Index(self.names, name="parameter"),
        )

    def summary_lines(self) -> list[str]:
        """A short human summary (a few lines)."""
        determined = int(np.isfinite(self.std).sum())
        lines = [f"identified {determined} parameters with {self.method} "
                 f"from {sum(self.n_samples.values())} samples"]
        rms = ", ".join(
            f"{k} {v * 1000:.3g} mm" if k == "kinematic" else f"{k} {v:.3g} N"
            for k, v in self.residual_rms.items()
        )
        if rms:
            lines.append(f"residual RMS: {rms}")
        a = self.robot.anchors
        a0 = self.nominal.anchors
        move = np.linalg.norm(a - a0, axis=1)
        lines.append(f"anchors moved by up to {move.max() * 1000:.1f} mm from the nominal file")
        if not self.identifiability.ok:
            lines.append("warning: " + self.identifiability.summary())
        if not self.success:
            lines.append("warning: " + self.message)
        return lines


def nominal_theta(robot: Robot, names: tuple[str, ...]) -> np.ndarray:
    """Values of the named parameters in ``robot`` (NaN for unknown names)."""
    out = np.full(len(names), np.nan)
    axes = {"x": 0, "y": 1, "z": 2}
    for k, name in enumerate(names):
        cable, _, key = name.partition(".")
        try:
            c = robot.cables[robot.cable_index(cable)]
        except KeyError:
            continue
        if key.startswith("anchor_"):
            out[k] = c.anchor[axes[key[-1]]]
        elif key == "length_offset":
            out[k] = c.length_offset
        elif c.friction is not None and hasattr(c.friction, key):
            out[k] = getattr(c.friction, key)
    return out


__all__ = ["History", "IdentificationResult", "nominal_theta"]
