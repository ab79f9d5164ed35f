"""PNG plots of the reports (matplotlib, Agg backend; no display needed).

Each function takes plain arrays, draws one figure, writes it to ``path`` and closes it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

_COLOURS = {"nominal": "tab:red", "calibrated": "tab:green", "truth": "black"}


def _figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (7.0, 4.0),  # type: ignore[no-untyped-def]
            layout: str | None = "constrained"):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False, layout=layout)
    return plt, fig, axes


def _save(plt, fig, path: Path) -> Path:  # type: ignore[no-untyped-def]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def convergence_plot(path: Path, history: np.ndarray, names: Sequence[str],
                     reference: np.ndarray | None = None, *, t: np.ndarray | None = None,
                     title: str = "") -> Path:
    """Estimate history of an identification, as error against a reference.

    Parameters
    ----------
    history : ndarray, shape (K, P)
        Estimates using the data up to each time.
    names : sequence of str, length P
    reference : ndarray, shape (P,), optional
        Values to subtract (truth when known, otherwise the final estimate).
    t : ndarray, shape (K,), optional
        Times of the estimates [s] (default: update index).
    """
    h = np.asarray(history, dtype=float)
    ref = h[-1] if reference is None else np.asarray(reference, dtype=float)
    plt, fig, ax = _figure(size=(7.5, 4.2))
    ax = ax[0, 0]
    x = np.arange(h.shape[0]) if t is None else np.asarray(t, dtype=float)
    err = np.abs(h - ref)
    for j in range(h.shape[1]):
        ax.semilogy(x, np.maximum(err[:, j], 1e-7), lw=1,
                    label=names[j] if j < len(names) else f"p{j}")
    ax.set_xlabel("update" if t is None else "data used up to t [s]")
    ax.set_ylabel("|estimate - " + ("final|" if reference is None else "truth|"))
    ax.grid(True, which="both", alpha=0.3)
    if h.shape[1] <= 16:
        ax.legend(fontsize=6, ncols=2)
    ax.set_title(title or "convergence")
    return _save(plt, fig, path)


def residuals_plot(path: Path, series: Mapping[str, tuple[np.ndarray, np.ndarray, Sequence[str]]],
                   *, title: str = "", xlabel: str = "t [s]") -> Path:
    """Residual traces and their histograms, one row per model.

    Parameters
    ----------
    series : mapping of model label to (x (N,), residuals (N, m), labels (m,))
    """
    rows = max(len(series), 1)
    plt, fig, ax = _figure(rows, 2, (9.0, 2.8 * rows))
    for row, (model, (x, r, labels)) in enumerate(series.items()):
        r = np.asarray(r, dtype=float).reshape(len(x), -1)
        step = max(1, len(x) // 5000)
        for j in range(r.shape[1]):
            lab = labels[j] if j < len(labels) else f"r{j}"
            ax[row, 0].plot(x[::step], r[::step, j], lw=0.5, label=lab)
            finite = r[:, j][np.isfinite(r[:, j])]
            ax[row, 1].hist(finite, bins=60, histtype="step", label=lab)
        ax[row, 0].set_ylabel(model)
        ax[row, 1].set_xlabel(model)
        for a in ax[row]:
            a.grid(True, alpha=0.3)
        if r.shape[1] <= 8:
            ax[row, 1].legend(fontsize=6)
    ax[rows - 1, 0].set_xlabel(xlabel)
    fig.suptitle(title or "residuals")
    return _save(plt, fig, path)


def workspace_plot(path: Path, anchors: Mapping[str, np.ndarray],
                   paths: Mapping[str, np.ndarray], *, title: str = "",
                   feasible: np.ndarray | None = None) -> Path:
    """Anchors (nominal, calibrated, truth) and platform paths in the base x-y plane.

    Parameters
    ----------
    anchors : mapping of label to ndarray, shape (n, d)
    paths : mapping of label to ndarray, shape (N, d)
        Platform positions [m]; spatial robots are shown projected on x-y.
    feasible : ndarray, shape (M, 2), optional
        Points of the wrench-feasible workspace, drawn as a light background.
    """
    plt, fig, ax = _figure(size=(6.0, 5.5))
    ax = ax[0, 0]
    if feasible is not None and len(feasible):
        ax.scatter(feasible[:, 0], feasible[:, 1], s=2, c="tab:blue", alpha=0.15,
                   label="feasible workspace")
    markers = {"nominal": "x", "calibrated": "+", "truth": "o"}
    for label, a in anchors.items():
        a = np.asarray(a, dtype=float)
        ax.scatter(a[:, 0], a[:, 1], marker=markers.get(label, "s"), s=60,
                   facecolors="none" if label == "truth" else None,
                   c=None if label == "truth" else _COLOURS.get(label),
                   edgecolors="black" if label == "truth" else None, label=f"anchors {label}")
    truth = anchors.get("truth", next(iter(anchors.values()), None))
    if truth is not None:
        t = np.asarray(truth, dtype=float)
        closed = np.vstack([t, t[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.7", lw=0.8)
    for label, p in paths.items():
        p = np.asarray(p, dtype=float)
        ax.plot(p[:, 0], p[:, 1], lw=0.8, label=label, color=_COLOURS.get(label.split()[-1]))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "workspace")
    return _save(plt, fig, path)


def validation_plot(path: Path, traces: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
                    title: str = "") -> Path:
    """Position error norm over time of closed-loop runs (nominal vs calibrated model).

    Parameters
    ----------
    traces : mapping of label to (t (N,) [s], error (N,) [m])
    """
    plt, fig, ax = _figure(1, 2, (9.0, 3.6))
    for label, (t, e) in traces.items():
        c = _COLOURS.get(label)
        ax[0, 0].plot(t, e, lw=1, label=label, color=c)
        ax[0, 1].semilogy(t, np.maximum(e, 1e-6), lw=1, label=label, color=c)
    ax[0, 0].set_ylabel("|p - p_d| [m]")
    ax[0, 1].set_ylabel("|p - p_d| [m] (log)")
    for a in ax[0]:
        a.set_xlabel("t [s]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title or "closed-loop validation")
    return _save(plt, fig, path)


def batch_plot(path: Path, runs: Sequence[str], before: Sequence[float],
               after: Sequence[float], *, ylabel: str, title: str = "") -> Path:
    """Per-run bars of a metric before (nominal) and after (calibrated) calibration.

    Margins are fixed from the figure size and the longest run name (constrained layout
    would double the time of this plot, which the batch waits for at its end).
    """
    width, height = max(6.0, 0.6 * len(runs) + 2), 4.0
    longest = max((len(r) for r in runs), default=0)
    plt, fig, ax = _figure(size=(width, height + 0.03 * longest), layout=None)
    fig.subplots_adjust(left=0.9 / width, right=1 - 0.2 / width,
                        top=1 - 0.4 / fig.get_figheight(),
                        bottom=(0.45 + 0.03 * longest) / fig.get_figheight())
    ax = ax[0, 0]
    x = np.arange(len(runs))
    ax.bar(x - 0.2, before, 0.4, label="nominal", color=_COLOURS["nominal"])
    ax.bar(x + 0.2, after, 0.4, label="calibrated", color=_COLOURS["calibrated"])
    ax.set_xticks(x, runs, rotation=30, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(plt, fig, path)


__all__ = ["batch_plot", "convergence_plot", "residuals_plot", "validation_plot",
           "workspace_plot"]
