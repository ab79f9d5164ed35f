"""Figures of a designed calibration run (``cableid plan``): the rest poses among the anchors
and the predicted std per parameter, designed vs a random run of the same length."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cableid.plotting import figure, save

if TYPE_CHECKING:
    from cableid.identification.design import Design, Trajectory
    from cableid.model.robot import Robot


def plot_design(design: Design, robot: Robot, path: str | Path, *,
                trajectory: Trajectory | None = None) -> Path:
    """Two panels: poses (and the trajectory through them) and anchors seen from above (x-y,
    height as colour for a spatial robot), and the predicted std [mm] per parameter: designed,
    random, the trajectory's and the existing log's alone."""
    plt, fig, axes = figure(1, 2, size=(11.0, 4.5))
    ax = axes[0, 0]
    a, P = robot.anchors, design.poses
    colour = P[:, 2] if P.shape[1] == 3 else None
    sc = ax.scatter(P[:, 0], P[:, 1], c=colour, s=18, cmap="viridis", label="rest poses")
    if trajectory is None:
        ax.plot(P[:, 0], P[:, 1], lw=0.5, color="0.6")
    else:
        ax.plot(trajectory.p[:, 0], trajectory.p[:, 1], lw=0.5, color="0.6", label="trajectory")
    ax.scatter(a[:, 0], a[:, 1], marker="^", s=60, color="tab:red", label="anchors (nominal)")
    for name, xy in zip(robot.cable_names, a, strict=True):
        ax.annotate(name, xy[:2], textcoords="offset points", xytext=(4, 4))
    if colour is not None:
        fig.colorbar(sc, ax=ax, label="z [m]")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{P.shape[0]} rest poses ({design.criterion}-optimal, {design.mode})")
    ax = axes[0, 1]
    est = design.std > 0
    k = np.arange(int(est.sum()))
    bars = [("designed", design.std), ("random, same length", design.random_std)]
    if trajectory is not None:
        bars.append(("trajectory", trajectory.std))
    if design.before_std is not None and np.all(np.isfinite(design.before_std)):
        bars.append(("the log alone", design.before_std))
    w = 0.8 / len(bars)
    for j, (label, s) in enumerate(bars):
        ax.bar(k - 0.4 + (j + 0.5) * w, s[est] * 1000, width=w, label=label)
    ax.set_xticks(k)
    ax.set_xticklabels([n for n, e in zip(design.names, est, strict=True) if e], rotation=90,
                       fontsize=7)
    ax.set_ylabel("predicted std [mm]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title(f"encoder noise {design.noise * 1000:g} mm")
    return save(plt, fig, path)


__all__ = ["plot_design"]
