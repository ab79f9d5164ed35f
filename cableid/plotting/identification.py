"""Figures of an identification report: estimate histories, residuals, anchors.

Each function draws one figure from plain arrays or robots, writes it with
:func:`cableid.plotting.save` (PNG, atomically) and returns the path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from cableid.model.robot import Robot
from cableid.plotting import COLOURS, figure, save


def history_plot(path: str | Path, t: np.ndarray, theta: np.ndarray, std: np.ndarray,
                 names: Sequence[str], units: Sequence[str] = (), *,
                 title: str = "") -> Path:
    """Every estimate over time relative to its final value, with its +-2 sigma band.

    Parameters
    ----------
    path : path
        PNG to write.
    t : ndarray, shape (K,)
        Times [s].
    theta, std : ndarray, shape (K, P)
        Estimates and standard deviations (NaN where there is none).
    names : sequence of str
        Parameter names (P).
    units : sequence of str
        Their units (P); empty: unlabelled.
    title : str
        Figure title (the method, say).
    """
    P = len(names)
    cols = min(4, P)
    rows = int(np.ceil(P / cols))
    plt, fig, axes = figure(rows, cols, size=(3.2 * cols, 2.2 * rows + 0.4))
    final = theta[-1]
    for k in range(P):
        ax = axes[k // cols][k % cols]
        if k:
            ax.sharex(axes[0][0])
        y = theta[:, k] - final[k]
        ax.plot(t, y, lw=1.2)
        s = std[:, k]
        if np.any(np.isfinite(s)):
            ax.fill_between(t, y - 2 * s, y + 2 * s, alpha=0.3, lw=0)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(names[k], fontsize=8)
        ax.tick_params(labelsize=7)
        if len(units) == P:
            ax.set_ylabel(f"[{units[k]}]", fontsize=7)
        if k // cols == rows - 1 or k + cols >= P:
            ax.set_xlabel("t [s]", fontsize=7)
    for k in range(P, rows * cols):
        axes[k // cols][k % cols].axis("off")
    fig.suptitle(f"estimate - final value, +-2 sigma{f' ({title})' if title else ''}",
                 fontsize=9)
    return save(plt, fig, path)


def residuals_plot(path: str | Path, residuals: Mapping[str, np.ndarray],
                   times: Mapping[str, np.ndarray],
                   units: Mapping[str, str] | None = None) -> Path:
    """The residuals of each model over time, one panel per model.

    Parameters
    ----------
    path : path
        PNG to write.
    residuals : mapping of str to ndarray, shape (N, k)
        Residuals per model (``kinematic`` [m], ``force`` [N] ...).
    times : mapping of str to ndarray, shape (N,)
        Their times [s].
    units : mapping of str to str, optional
        Unit per model (default: ``m`` for ``kinematic``, ``N`` otherwise).
    """
    plt, fig, axes = figure(len(residuals), 1, size=(8.0, 2.2 * len(residuals)))
    for ax, (name, r) in zip(axes[:, 0], residuals.items(), strict=True):
        unit = (units or {}).get(name, "m" if name == "kinematic" else "N")
        ax.plot(times[name], r, ".", ms=1)
        ax.set_ylabel(f"{name} residual [{unit}]", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    return save(plt, fig, path)


def anchors_plot(path: str | Path, nominal: Robot, calibrated: Robot) -> Path:
    """Nominal and calibrated anchors (x-y view) with 2-sigma error bars."""
    plt, fig, axes = figure(size=(5.0, 5.0))
    ax = axes[0, 0]
    a0, a1 = nominal.anchors, calibrated.anchors
    ax.plot(a0[:, 0], a0[:, 1], "o", mfc="none", color=COLOURS["nominal"], label="nominal")
    ax.plot(a1[:, 0], a1[:, 1], "x", color=COLOURS["calibrated"], label="calibrated")
    for c in calibrated.cables:
        if c.anchor_std is not None:
            ax.errorbar(c.anchor[0], c.anchor[1], xerr=2 * c.anchor_std[0],
                        yerr=2 * c.anchor_std[1], fmt="none", ecolor="k", lw=0.8)
        ax.annotate(c.name, (float(c.anchor[0]), float(c.anchor[1])), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    return save(plt, fig, path)


__all__ = ["anchors_plot", "history_plot", "residuals_plot"]
