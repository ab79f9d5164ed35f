"""Figures of closed-loop runs (:mod:`cableid.simulation`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cableid.plotting import figure, save

if TYPE_CHECKING:  # pragma: no cover
    from cableid.simulation.core import SimulationResult


def plot_simulation(result: SimulationResult, path: str | Path, *,
                    title: str | None = None) -> Path:
    """Write a three-panel PNG of a closed-loop run.

    Panels over time [s]: platform position and the reference per axis [m]; actual cable
    tensions with the model's bounds [N]; the controller's anchor-estimate errors
    ``|a^_i - a_i|`` [m].

    Parameters
    ----------
    result : SimulationResult
    path : path
        The PNG (written atomically).
    title : str, optional
        Default ``"<controller> / <estimator>"``.

    Returns
    -------
    Path
    """
    r = result
    plt, fig, axes = figure(3, 1, size=(8.0, 9.0))
    ax = axes[:, 0]
    for a in ax[1:]:
        a.sharex(ax[0])
    for j, name in enumerate("xyz"[: r.p.shape[1]]):
        ax[0].plot(r.t, r.p[:, j], label=f"p_{name}")
        ax[0].plot(r.t, r.p_des[:, j], "--", color="gray", lw=0.8)
    ax[0].set_ylabel("position [m]")
    ax[0].legend(loc="best")
    for i, c in enumerate(r.plant.cable_names):
        ax[1].plot(r.t, r.tension[:, i], label=c)
    for b in (r.robot.tension_min.min(), r.robot.tension_max.max()):
        if np.isfinite(b):
            ax[1].axhline(b, color="k", lw=0.6, ls=":")
    ax[1].set_ylabel("tension [N]")
    ax[1].legend(loc="best")
    err = np.linalg.norm(r.anchors - r.plant.anchors[None], axis=-1)
    for i, c in enumerate(r.plant.cable_names):
        ax[2].plot(r.t, err[:, i], label=c)
    ax[2].set_ylabel("anchor error [m]")
    ax[2].legend(loc="best")
    for a in ax:
        a.set_xlabel("t [s]")
    fig.suptitle(title or f"{r.controller} / {r.estimator}")
    return save(plt, fig, path)


__all__ = ["plot_simulation"]
