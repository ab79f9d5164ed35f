"""Plots (matplotlib, Agg backend, PNG): the one home of every figure cableid draws.

One module per subject — :mod:`~cableid.plotting.identification` (estimate histories,
residuals, anchors), :mod:`~cableid.plotting.simulation` (closed-loop runs),
:mod:`~cableid.plotting.workspace` (wrench-feasible workspace), :mod:`~cableid.plotting.pipeline`
(batch reports) — all drawing through :func:`figure` and writing through :func:`save`, so that
every PNG is written atomically (no partial file on failure) with the same resolution.
Each plotting function takes results or plain arrays, draws one figure, writes it and closes it.
Axes are labelled with units.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cableid.io.files import atomic_output

DPI = 90
"""Resolution of every PNG."""

COLOURS = {"nominal": "tab:red", "calibrated": "tab:green", "truth": "black"}
"""Colours of the robot models in every figure that compares them."""


def figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (7.0, 4.0),
           layout: str | None = "constrained") -> tuple[Any, Any, Any]:
    """``(pyplot, figure, axes)`` with ``axes`` a 2-D array (``squeeze=False``), Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False, layout=layout)
    return plt, fig, axes


def save(plt: Any, fig: Any, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` as PNG (atomically) and close it."""
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, format="png", dpi=DPI)
    finally:
        plt.close(fig)
    return Path(path)


__all__ = ["COLOURS", "DPI", "figure", "save"]
