"""Identification report: PNG plots, a Markdown summary and an MCAP of the estimate histories.

``write_report(result, directory)`` (or ``result.write_report(directory)``) writes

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
from typing import TYPE_CHECKING, Protocol

import numpy as np

from cableid.identification.history import History
from cableid.identification.identifiability import Identifiability
from cableid.io.files import atomic_output
from cableid.io.run import DamageReport
from cableid.model.robot import Robot

if TYPE_CHECKING:
    import pandas as pd


class ReportSource(Protocol):
    """What a report is written from (an :class:`~cableid.identification.result.
    IdentificationResult`; a protocol, so that the result can call the report without an
    import cycle)."""

    @property
    def robot(self) -> Robot: ...
    @property
    def nominal(self) -> Robot: ...
    @property
    def method(self) -> str: ...
    @property
    def history(self) -> History | None: ...
    @property
    def residuals(self) -> dict[str, np.ndarray]: ...
    @property
    def residual_t(self) -> dict[str, np.ndarray]: ...
    @property
    def noise(self) -> dict[str, float]: ...
    @property
    def identifiability(self) -> Identifiability: ...
    @property
    def damage(self) -> DamageReport | None: ...
    @property
    def t0_ns(self) -> int: ...

    def summary_lines(self) -> list[str]: ...

    def to_pandas(self) -> pd.DataFrame: ...


ESTIMATES_TOPIC = "/identification/estimates"
"""Topic of the estimate-history MCAP."""


def _key(name: str) -> str:
    return name.replace(".", "_")


def write_estimates_mcap(result: ReportSource, t0_ns: int, path: Path) -> Path:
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


def _plots(result: ReportSource, directory: Path) -> list[str]:
    from cableid.plotting.identification import anchors_plot, history_plot, residuals_plot

    files = []
    hist = result.history
    if hist is not None and hist.t.size:
        history_plot(directory / "history.png", hist.t, hist.theta, hist.std, hist.names,
                     hist.units, title=result.method)
        files.append("history.png")
    if result.residuals:
        residuals_plot(directory / "residuals.png", result.residuals, result.residual_t)
        files.append("residuals.png")
    anchors_plot(directory / "anchors.png", result.nominal, result.robot)
    files.append("anchors.png")
    return files


def markdown(result: ReportSource, plots: list[str]) -> str:
    """The Markdown summary."""
    df = result.to_pandas()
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
    damage = result.damage.lines() if result.damage is not None else []
    lines += ["## Log repairs", ""] + ([f"- {d}" for d in damage] or ["none"]) + [""]
    lines += [f"![{p}]({p})" for p in plots]
    return "\n".join(lines) + "\n"


def write_report(result: ReportSource, directory: str | os.PathLike[str]) -> Path:
    """Write the report files into ``directory`` (created); returns its path."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    plots = _plots(result, out)
    with atomic_output(out / "report.md") as tmp:
        tmp.write_text(markdown(result, plots), encoding="utf-8")
    write_estimates_mcap(result, result.t0_ns, out / "estimates.mcap")
    return out


__all__ = ["ESTIMATES_TOPIC", "ReportSource", "markdown", "write_estimates_mcap", "write_report"]
