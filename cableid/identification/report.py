"""Identification report: PNG plots, a Markdown summary and an MCAP of the estimate histories.

``write_report(result, run, directory)`` writes

* ``history.png`` - every estimate over time (growing-window or recursive) with its +-2 sigma
  band, relative to the final value;
* ``residuals.png`` - the residuals of each model over time;
* ``anchors.png`` - nominal and calibrated anchors (x-y view) with 2-sigma error bars;
* ``report.md`` - parameters table, noise, residuals, identifiability, repairs of the log;
* ``estimates.mcap`` - the estimate history as JSON messages on ``/identification/estimates``
  (``jsonschema`` schema; opens in Foxglove's plot panel), stamped at the run's epoch times.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cableid.identification.result import IdentificationResult
from cableid.io.run import Run

ESTIMATES_TOPIC = "/identification/estimates"
"""Topic of the estimate-history MCAP."""

def _key(name: str) -> str:
    return name.replace(".", "_")


def write_estimates_mcap(result: IdentificationResult, t0_ns: int, path: Path) -> Path:
    """The estimate history as an MCAP file (JSON encoding) at ``path``."""
    from cableid.io.writer import write_series

    hist = result.history
    columns: dict[str, np.ndarray | str] = {"method": result.method}
    t = np.empty(0)
    if hist is not None:
        t = hist.t
        for part, values in (("estimate", hist.theta), ("std", hist.std)):
            columns.update({f"{part}.{_key(n)}": values[:, k] for k, n in enumerate(hist.names)})
    return write_series(path, t0_ns, {ESTIMATES_TOPIC: (t, columns)},
                        schema_names={ESTIMATES_TOPIC: "cableid.Estimates"})


def _plots(result: IdentificationResult, directory: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    hist = result.history
    if hist is not None and hist.t.size:
        P = len(hist.names)
        cols = min(4, P)
        rows = int(np.ceil(P / cols))
        fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.2 * rows), squeeze=False,
                                 sharex=True)
        final = hist.theta[-1]
        for k in range(P):
            ax = axes[k // cols][k % cols]
            y = hist.theta[:, k] - final[k]
            ax.plot(hist.t, y, lw=1.2)
            s = hist.std[:, k]
            if np.any(np.isfinite(s)):
                ax.fill_between(hist.t, y - 2 * s, y + 2 * s, alpha=0.3, lw=0)
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(hist.names[k], fontsize=8)
            ax.tick_params(labelsize=7)
        for k in range(P, rows * cols):
            axes[k // cols][k % cols].axis("off")
        fig.suptitle(f"estimate - final value, +-2 sigma ({result.method})", fontsize=9)
        fig.tight_layout()
        fig.savefig(directory / "history.png", dpi=90)
        plt.close(fig)
        files.append("history.png")
    if result.residuals:
        fig, axes = plt.subplots(len(result.residuals), 1,
                                 figsize=(8, 2.2 * len(result.residuals)), squeeze=False)
        for ax, (name, r) in zip(axes[:, 0], result.residuals.items(), strict=True):
            t = result.residual_t[name]
            unit = "m" if name == "kinematic" else "N"
            ax.plot(t, r, ".", ms=1)
            ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
        axes[-1, 0].set_xlabel("t [s]")
        fig.tight_layout()
        fig.savefig(directory / "residuals.png", dpi=90)
        plt.close(fig)
        files.append("residuals.png")
    fig, ax = plt.subplots(figsize=(5, 5))
    a0, a1 = result.nominal.anchors, result.robot.anchors
    ax.plot(a0[:, 0], a0[:, 1], "o", mfc="none", label="nominal")
    ax.plot(a1[:, 0], a1[:, 1], "x", label="calibrated")
    for c in result.robot.cables:
        if c.anchor_std is not None:
            ax.errorbar(c.anchor[0], c.anchor[1], xerr=2 * c.anchor_std[0],
                        yerr=2 * c.anchor_std[1], fmt="none", ecolor="k", lw=0.8)
        ax.annotate(c.name, (float(c.anchor[0]), float(c.anchor[1])), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(directory / "anchors.png", dpi=90)
    plt.close(fig)
    files.append("anchors.png")
    return files


def markdown(result: IdentificationResult, run: Run, plots: list[str]) -> str:
    """The Markdown summary."""
    df = result.to_frame()
    lines = ["# cableid identification report", ""]
    lines += [f"- {s}" for s in result.summary_lines()]
    lines += ["", "## Parameters", "", "| parameter | estimate | std | nominal | change |",
              "|---|---|---|---|---|"]
    for name, row in df.iterrows():
        lines.append(f"| {name} | {row['estimate']:.6g} | {row['std']:.3g} | "
                     f"{row['nominal']:.6g} | {row['change']:.3g} |")
    lines += ["", "## Noise estimates", ""]
    lines += [f"- {k}: {v:.4g}" for k, v in result.noise.items()]
    lines += ["", "## Identifiability", "", result.identifiability.summary(), ""]
    damage = run.report.lines()
    lines += ["## Log repairs", ""] + ([f"- {d}" for d in damage] or ["none"]) + [""]
    lines += [f"![{p}]({p})" for p in plots]
    return "\n".join(lines) + "\n"


def write_report(result: IdentificationResult, run: Run, directory: str | os.PathLike[str]
                 ) -> Path:
    """Write the report files into ``directory`` (created); returns its path."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    plots = _plots(result, out)
    (out / "report.md").write_text(markdown(result, run, plots), encoding="utf-8")
    write_estimates_mcap(result, run.t0_ns, out / "estimates.mcap")
    return out


__all__ = ["ESTIMATES_TOPIC", "markdown", "write_estimates_mcap", "write_report"]
