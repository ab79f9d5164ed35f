"""Figures of the batch reports: per run convergence against the truth and closed-loop
validation; per batch the before/after bars. (A run's residuals are
:func:`cableid.plotting.identification.residuals_plot`, its workspace figure
:mod:`cableid.plotting.workspace`.)

Each function takes plain arrays, draws one figure through :func:`cableid.plotting.figure`,
writes it with :func:`cableid.plotting.save` and returns the path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from cableid.plotting import COLOURS, figure, save

MAX_POINTS = 4000
"""Samples per line a trace is thinned to at most (a 40 s closed-loop run has 40 001): it looks
the same and draws several times faster."""


def convergence_plot(path: str | Path, history: np.ndarray, names: Sequence[str],
                     reference: np.ndarray | None = None, *, t: np.ndarray | None = None,
                     units: Sequence[str] = (), title: str = "") -> Path:
    """Estimate history of an identification as the error against a reference (the truth
    robot's values in a batch), on a log scale; one panel per unit.

    (:func:`cableid.plotting.identification.history_plot` draws the same history against its
    final value with the +-2 sigma band, one panel per parameter.)

    Parameters
    ----------
    path : path
        PNG to write.
    history : ndarray, shape (K, P)
        Estimates using the data up to each time.
    names : sequence of str, length P
        Parameter names (``"<cable>.anchor_x"``, ``"<cable>.length_offset"``, friction keys).
    reference : ndarray, shape (P,), optional
        Values to subtract (truth when known, otherwise the final estimate).
    t : ndarray, shape (K,), optional
        Times of the estimates [s] (default: update index).
    units : sequence of str, length P, optional
        Unit of each parameter (``History.units``); without them one panel, unlabelled.
    """
    h = np.asarray(history, dtype=float)
    ref = h[-1] if reference is None else np.asarray(reference, dtype=float)
    labels = [names[j] if j < len(names) else f"p{j}" for j in range(h.shape[1])]
    unit_of = list(units) if len(units) == h.shape[1] else [""] * h.shape[1]
    panels = list(dict.fromkeys(unit_of))
    plt, fig, axes = figure(len(panels), 1, (7.5, 3.2 * len(panels)))
    x = np.arange(h.shape[0]) if t is None else np.asarray(t, dtype=float)
    err = np.abs(h - ref)
    against = "final" if reference is None else "truth"
    for row, unit in enumerate(panels):
        ax = axes[row, 0]
        cols = [j for j in range(h.shape[1]) if unit_of[j] == unit]
        for j in cols:
            ax.semilogy(x, np.maximum(err[:, j], 1e-7), lw=1, label=labels[j])
        ax.set_ylabel(f"|estimate - {against}|" + (f" [{unit}]" if unit else ""))
        ax.grid(True, which="both", alpha=0.3)
        if len(cols) <= 16:
            ax.legend(fontsize=6, ncols=2)
    axes[-1, 0].set_xlabel("update" if t is None else "data used up to t [s]")
    axes[0, 0].set_title(title or "convergence")
    return save(plt, fig, path)


def validation_plot(path: str | Path, traces: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
                    title: str = "") -> Path:
    """Position error norm over time of closed-loop runs (nominal vs calibrated model).

    Parameters
    ----------
    path : path
        PNG to write.
    traces : mapping of label to (t (N,) [s], error (N,) [m])
        Drawn at most :data:`MAX_POINTS` samples each (every k-th).
    """
    plt, fig, ax = figure(1, 2, (9.0, 3.6))
    for label, (t, e) in traces.items():
        c = COLOURS.get(label)
        k = max(1, -(-len(t) // MAX_POINTS))
        t, e = np.asarray(t)[::k], np.asarray(e)[::k]
        ax[0, 0].plot(t, e, lw=1, label=label, color=c)
        ax[0, 1].semilogy(t, np.maximum(e, 1e-6), lw=1, label=label, color=c)
    ax[0, 0].set_ylabel("|p - p_d| [m]")
    ax[0, 1].set_ylabel("|p - p_d| [m] (log)")
    for a in ax[0]:
        a.set_xlabel("t [s]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title or "closed-loop validation")
    return save(plt, fig, path)


def batch_plot(path: str | Path, runs: Sequence[str], before: Sequence[float],
               after: Sequence[float], *, ylabel: str, title: str = "") -> Path:
    """Per-run bars of a metric before (nominal) and after (calibrated) calibration.

    ``ylabel`` names the metric with its unit. Margins are fixed from the figure size and the
    longest run name (constrained layout would double the time of this plot, which the batch
    waits for at its end).
    """
    width, height = max(6.0, 0.6 * len(runs) + 2), 4.0
    longest = max((len(r) for r in runs), default=0)
    plt, fig, ax = figure(size=(width, height + 0.03 * longest), layout=None)
    fig.subplots_adjust(left=0.9 / width, right=1 - 0.2 / width,
                        top=1 - 0.4 / fig.get_figheight(),
                        bottom=(0.45 + 0.03 * longest) / fig.get_figheight())
    ax = ax[0, 0]
    x = np.arange(len(runs))
    ax.bar(x - 0.2, before, 0.4, label="nominal", color=COLOURS["nominal"])
    ax.bar(x + 0.2, after, 0.4, label="calibrated", color=COLOURS["calibrated"])
    ax.set_xticks(x, runs, rotation=30, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return save(plt, fig, path)


__all__ = ["MAX_POINTS", "batch_plot", "convergence_plot", "validation_plot"]
