"""The result of an identification: estimates, covariance, residuals, history, diagnostics.

* :class:`IdentificationResult` — what :func:`cableid.identification.identify` returns:
  ``theta``, ``cov``, ``names``, ``std`` (a pandas Series by parameter name), ``to_pandas()``,
  ``robot`` (the calibrated robot), ``save(path)``, ``write_report(directory)``,
  ``summary_lines()``;
* :class:`Estimate` — what an executor (offline or recursive) hands to ``identify``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.identification.blocks import Block
from cableid.identification.history import History
from cableid.identification.identifiability import Identifiability
from cableid.identification.layout import Layout
from cableid.io.run import DamageReport
from cableid.model.robot import Robot

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Estimate:
    """What an executor found: the estimate of the plan's parameter groups.

    Attributes
    ----------
    theta : ndarray, shape (P,)
    cov : ndarray, shape (P, P)
    info : ndarray, shape (P, P)
        Information matrix (offline: ``J^T J``; recursive: ``pinv(cov)``).
    layout : Layout
    estimator : str
        The estimator that produced it (``joint`` may have become ``kinematic``).
    blocks : tuple of Block
        The fitted residual blocks (offline; empty for the recursive estimators).
    history : History or None
    converged : bool or None
        The optimiser's verdict (offline), None where the identifiability decides (recursive).
    message : str
    notes : tuple of str
        Notes for the ``[identification]`` table.
    """

    theta: np.ndarray
    cov: np.ndarray
    info: np.ndarray
    layout: Layout
    estimator: str
    blocks: tuple[Block, ...] = ()
    history: History | None = None
    converged: bool | None = None
    message: str = ""
    notes: tuple[str, ...] = ()


def _unit(name: str) -> str:
    return "m" if name == "kinematic" else "N"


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
        Parameter names (``c1.anchor_x``, ``c1.length_offset``, ``c1.viscous`` ...).
    method : str
        Estimator actually used (``auto`` resolved).
    residuals : dict of str to ndarray
        Unwhitened residuals of the inliers per model (``kinematic`` (N, n) [m], ``force``
        (N, d) [N], ``dynamics`` (N, d) [N], ``friction`` (N, n) [N]).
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
    units : tuple of str
        Unit of each parameter (``m``, ``N``, ``N s/m``).
    damage : DamageReport or None
        What was repaired while reading the log.
    t0_ns : int
        The run's epoch [ns] (times are relative to it).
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
    units: tuple[str, ...] = ()
    damage: DamageReport | None = None
    t0_ns: int = 0

    @property
    def std(self) -> pd.Series:
        """Standard deviations of ``theta`` as a Series indexed by parameter name
        (``r.std["c1.anchor_x"]``; arithmetic with arrays is element-wise in ``names`` order)."""
        import pandas as pd
        return pd.Series(self._std, index=pd.Index(self.names, name="parameter"), name="std")

    @property
    def _std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))

    def estimate(self, name: str) -> tuple[float, float]:
        """Estimate and standard deviation of the parameter called ``name``."""
        k = self.names.index(name)
        return float(self.theta[k]), float(self._std[k])

    def to_pandas(self) -> pd.DataFrame:
        """One row per parameter (index ``parameter``): ``nominal``, ``estimate``, ``std``,
        ``change`` (estimate - nominal), ``unit`` and ``determined`` (the run determines it)."""
        import pandas as pd
        nominal = nominal_theta(self.nominal, self.names)
        std = self._std
        undetermined = set(self.identifiability.undetermined)
        determined = [n not in undetermined and bool(np.isfinite(s))
                      for n, s in zip(self.names, std, strict=True)]
        units = self.units if len(self.units) == len(self.names) else ("",) * len(self.names)
        return pd.DataFrame(
            {"nominal": nominal, "estimate": self.theta, "std": std,
             "change": self.theta - nominal, "unit": list(units), "determined": determined},
            index=pd.Index(self.names, name="parameter"),
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the calibrated robot file (TOML) to ``path``, atomically; returns the path."""
        from cableid.io.robotfile import save_robot

        return save_robot(self.robot, Path(path))

    def write_report(self, directory: str | os.PathLike[str]) -> Path:
        """Write the report (PNG plots, Markdown, estimate-history MCAP) into ``directory``
        (created); returns its path. See :mod:`cableid.identification.report`."""
        from cableid.identification.report import write_report

        return write_report(self, directory)

    def summary_lines(self) -> list[str]:
        """A short human summary (a few lines)."""
        determined = int(np.isfinite(self._std).sum())
        lines = [f"identified {determined} parameters with {self.method} "
                 f"from {sum(self.n_samples.values())} samples"]
        rms = ", ".join(
            f"{k} {v * 1000:.3g} mm" if _unit(k) == "m" else f"{k} {v:.3g} N"
            for k, v in self.residual_rms.items()
        )
        if rms:
            lines.append(f"residual RMS: {rms}")
        table = self.robot.identification or {}
        # a method asked for that ran as another (``--method dynamics`` with load cells)
        lines += [f"note: {n}" for n in str(table.get("note", "")).split("; ")
                  if n.startswith("method ")]
        if "pose_latency" in table:
            tau, std = table["pose_latency"], table.get("pose_latency_std", 0.0)
            how = "known" if std == 0 else ("estimated" if np.isfinite(std) else "not estimated")
            lines.append(f"pose latency: {tau * 1000:.2f} ms"
                         + (f" +- {std * 1000:.2f} ms" if std and np.isfinite(std) else "")
                         + f" ({how})")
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
        elif key.startswith("attachment_") and c.attachment is not None:
            out[k] = c.attachment[axes[key[-1]]]
        elif key == "compliance":
            out[k] = 0.0 if c.axial_stiffness is None else 1.0 / c.axial_stiffness
        elif key.startswith("pulley_tilt_"):
            out[k] = 0.0
        elif key.startswith("spool_") and c.spool is not None:
            out[k] = getattr(c.spool, key.removeprefix("spool_"))
        elif c.friction is not None and hasattr(c.friction, key):
            out[k] = getattr(c.friction, key)
    return out


__all__ = ["Estimate", "IdentificationResult", "nominal_theta"]
