"""PNG figures of a simulated run: position vs reference, tensions, anchor estimates."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def plot_result(result: Any, path: str | Path, *, title: str | None = None) -> Path:
    """Write a three-panel PNG of a :class:`~cableid.simulation.SimulationResult`.

    Panels: position and reference per axis [m]; actual tensions with the model's bounds [N];
    anchor-estimate errors ``|a^_i - a_i|`` [m].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = result
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for j, name in enumerate("xyz"[: r.p.shape[1]]):
        ax[0].plot(r.t, r.p[:, j], label=f"p_{name}")
        ax[0].plot(r.t, r.p_des[:, j], "--", color="gray", lw=0.8)
    ax[0].set_ylabel("position [m]")
    ax[0].legend(loc="best")
    for i, c in enumerate(r.plant.cable_names):
        ax[1].plot(r.t, r.tension[:, i], label=c)
    for b in (r.model.tension_min.min(), r.model.tension_max.max()):
        if np.isfinite(b):
            ax[1].axhline(b, color="k", lw=0.6, ls=":")
    ax[1].set_ylabel("tension [N]")
    ax[1].legend(loc="best")
    err = np.linalg.norm(r.anchors - r.plant.anchors[None], axis=-1)
    for i, c in enumerate(r.plant.cable_names):
        ax[2].plot(r.t, err[:, i], label=c)
    ax[2].set_ylabel("anchor error [m]")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(loc="best")
    fig.suptitle(title or f"{r.controller} / {r.estimator}")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=90)
    plt.close(fig)
    return Path(path)


__all__ = ["plot_result"]
