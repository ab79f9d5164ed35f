"""The workspace figure: wrench-feasible regions, anchors and platform paths in the x-y plane.

One figure for both uses: ``cableid workspace --plot`` (the regions of a robot for its actual
anchors and their uncertainty bounds, thesis Figs. 4.7 and 4.12) and the batch report (the
truth robot's region with the nominal, calibrated and true anchors and the logged and
validation paths).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import WorkspaceError
from cableid.model.workspace import WorkspaceGrid, WorkspaceSet
from cableid.plotting import COLOURS, figure, save

REGION_STYLES: dict[str, tuple[object, str]] = {
    "actual": ("solid", "tab:blue"),
    "lower": ("dotted", "tab:green"),
    "upper": ("dashed", "tab:red"),
    "robust": ("dashdot", "black"),
    "homogeneous": ((0, (1, 3, 5, 3)), "tab:purple"),
}
"""Line style and colour of each region's boundary (others: solid grey)."""

MAX_PATH_POINTS = 4000
"""Samples a path is thinned to at most (every k-th); a 40 s closed-loop run has 40 001."""

_ANCHOR_MARKERS = {"nominal": "x", "calibrated": "+", "truth": "o"}


def plot_workspace(
    workspaces: WorkspaceSet | WorkspaceGrid | None,
    path: str | Path,
    *,
    anchors: Mapping[str, np.ndarray] | None = None,
    paths: Mapping[str, np.ndarray] | None = None,
    z: float | Sequence[float] | None = None,
    slices: int = 1,
    title: str | None = None,
) -> Path:
    """Write a PNG of the workspace(s), anchors and paths (x-y plane, metres).

    The first region is shaded; every region's boundary is drawn in its style of
    :data:`REGION_STYLES` (lower dotted, upper dashed, robust dash-dot ...) and its area (or
    volume) is in the legend.

    Parameters
    ----------
    workspaces : WorkspaceSet or WorkspaceGrid or None
        The regions to draw; for a spatial robot horizontal slices (see ``z``, ``slices``).
        ``None`` draws anchors and paths only.
    path : path
        PNG to write (atomically).
    anchors : mapping of label to ndarray, shape (n, d), optional
        Anchor sets [m] (``"nominal"``, ``"calibrated"``, ``"truth"`` have their own markers
        and colours); default: the workspace's anchors, numbered.
    paths : mapping of label to ndarray, shape (N, d), optional
        Platform positions [m]; spatial ones are projected on x-y; drawn at most
        :data:`MAX_PATH_POINTS` samples each.
    z : float or sequence of float, optional
        Heights [m] of the slices of a spatial grid (the nearest grid levels); default
        ``slices`` levels spread over the grid (one: its middle).
    slices : int
        Number of slices drawn side by side when ``z`` is not given (spatial grids only).
    title : str, optional

    Raises
    ------
    WorkspaceError
        For fewer than one slice.
    """
    if isinstance(slices, bool) or not isinstance(slices, int) or slices < 1:
        raise WorkspaceError(f"slices must be a positive integer, got {slices!r}")
    regions: dict[str, WorkspaceGrid] = {}
    name = ""
    if isinstance(workspaces, WorkspaceGrid):
        regions = {workspaces.label: workspaces}
    elif isinstance(workspaces, WorkspaceSet):
        regions, name = dict(workspaces.regions), workspaces.robot.name
    first = next(iter(regions.values()), None)
    levels: list[int | None] = [None]
    if first is not None and first.dimension == 3:
        zs = first.axes[2]
        if z is None:
            heights = ([0.5 * (zs[0] + zs[-1])] if slices == 1 else
                       list(np.linspace(zs[0], zs[-1], slices + 2)[1:-1]))
        else:
            heights = [float(h) for h in np.atleast_1d(np.asarray(z, dtype=float))]
        levels = list(dict.fromkeys(int(np.argmin(np.abs(zs - h))) for h in heights))
    numbered = None
    if anchors is None and first is not None:
        numbered = first.anchors
    ncols = len(levels)
    plt, fig, axes = figure(1, ncols, size=(6.4, 7.2) if ncols == 1 else (4.2 * ncols, 5.2))
    if title is None:
        title = f"{name} wrench-feasible workspace" if name else "wrench-feasible workspace"
        if first is not None and first.orientation_range > 0:
            title += f", all orientations within +-{np.degrees(first.orientation_range):.3g} deg"
    for col, k in enumerate(levels):
        _draw(axes[0, col], regions, k, numbered, anchors, paths, legend=col == 0)
        z_text = "" if k is None or first is None else f"z = {first.axes[2][k]:.3g} m"
        if ncols == 1:
            axes[0, col].set_title(f"{title} ({z_text})" if z_text else title)
        else:
            axes[0, col].set_title(z_text)
    if ncols > 1:
        fig.suptitle(title)
    fig.legend(loc="outside lower center", ncols=2 if ncols == 1 else 4, fontsize=8,
               frameon=False)
    return save(plt, fig, path)


def _draw(ax: Any, regions: Mapping[str, WorkspaceGrid], k: int | None,
          numbered: np.ndarray | None, anchors: Mapping[str, np.ndarray] | None,
          paths: Mapping[str, np.ndarray] | None, *, legend: bool) -> None:
    """One x-y panel: the regions (slice ``k`` of a spatial grid), anchors and paths."""
    box: list[np.ndarray] = []

    def entry(label: str) -> str | None:
        return label if legend else None

    for n, (label, grid) in enumerate(regions.items()):
        xs, ys = grid.axes[0], grid.axes[1]
        box += [np.array([xs[0], ys[0]]), np.array([xs[-1], ys[-1]])]
        m = (grid.mask if k is None else grid.mask[:, :, k]).T.astype(float)
        linestyle, color = REGION_STYLES.get(label, ("solid", "0.5"))
        if n == 0:
            ax.contourf(xs, ys, m, levels=[0.5, 1.5], colors=["#9ecae1"], alpha=0.6)
        if np.any(m) and not np.all(m):
            ax.contour(xs, ys, m, levels=[0.5], linewidths=1.4, linestyles=[linestyle],
                       colors=color)
        unit = "m^2" if grid.dimension == 2 else "m^3"
        ax.plot([], [], color=color, linestyle=linestyle,  # the legend entry
                label=entry(f"{label} ({grid.measure:.3g} {unit})"))
    if numbered is not None:
        ax.plot(numbered[:, 0], numbered[:, 1], "k^", ms=7, label=entry("anchors"))
        for i, (x, y) in enumerate(numbered[:, :2]):
            ax.annotate(f"a{i + 1}", (x, y), textcoords="offset points", xytext=(4, 4))
        box.append(numbered[:, :2])
    for label, a in (anchors or {}).items():
        a = np.asarray(a, dtype=float)
        hollow = label == "truth"
        ax.scatter(a[:, 0], a[:, 1], marker=_ANCHOR_MARKERS.get(label, "s"), s=60,
                   facecolors="none" if hollow else None,
                   c=None if hollow else COLOURS.get(label),
                   edgecolors="black" if hollow else None, label=entry(f"anchors {label}"))
        box.append(a[:, :2])
    if anchors:
        outline = np.asarray(anchors.get("truth", next(iter(anchors.values()))), dtype=float)
        closed = np.vstack([outline, outline[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.7", lw=0.8)
    for label, p in (paths or {}).items():
        p = np.asarray(p, dtype=float)
        p = p[:: max(1, -(-len(p) // MAX_PATH_POINTS))]
        ax.plot(p[:, 0], p[:, 1], lw=0.8, label=entry(label),
                color=COLOURS.get(label.split()[-1]))
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if box:
        pts = np.vstack([np.atleast_2d(b) for b in box])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.05 * max(float(np.max(hi - lo)), 1e-3)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)


__all__ = ["MAX_PATH_POINTS", "REGION_STYLES", "plot_workspace"]
