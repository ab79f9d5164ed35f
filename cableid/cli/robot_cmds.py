"""``cableid robot check`` and ``cableid workspace``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

robot_app = typer.Typer(help="Robot files.", no_args_is_help=True)


@robot_app.command("check")
def check(file: Path = typer.Argument(..., help="Robot file (TOML).")) -> None:
    """Validate a robot file and print a summary."""
    from cableid.io.robotfile import load_robot

    r = load_robot(file)
    kind = ("planar" if r.dimension == 2 else "spatial") + (" rigid" if r.is_rigid else "")
    inertia = ""
    if r.is_rigid:
        i = r.inertia_matrix
        inertia = (f", inertia {i[0, 0]:g} kg m^2" if r.dimension == 2 else
                   f", inertia {[[round(float(v), 6) for v in row] for row in i]} kg m^2")
    typer.echo(
        f"{r.name}: {kind} robot, {r.n_cables} cables, mass {r.mass:g} kg, "
        f"gravity {[float(g) for g in r.gravity]}{inertia}"
    )
    for c in r.cables:
        fr = " friction=stribeck" if c.friction is not None else ""
        att = ("" if c.attachment is None else
               f" attachment {[round(float(a), 6) for a in c.attachment]}")
        more = ""
        if c.pulley is not None:
            more += f" pulley r={c.pulley.radius:g} m"
            more += "" if c.pulley.axis is not None else " (axis to identify)"
        if c.axial_stiffness is not None:
            more += f" EA={c.axial_stiffness:g} N"
        if c.spool is not None:
            more += f" spool r={c.spool.radius:g} m x{c.spool.line_count} ({c.spool.encoder})"
        typer.echo(
            f"  {c.name}: anchor {[round(float(a), 6) for a in c.anchor]}{att} "
            f"offset {c.length_offset:g} m tension [{c.tension_min:g}, {c.tension_max:g}] N"
            f"{fr}{more}"
        )


def workspace(
    robot: Path = typer.Argument(..., help="Robot file (TOML)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a PNG of the workspace."),  # noqa: UP045
    margin: float = typer.Option(
        0.25, "--margin", help="Anchor uncertainty [m] for the lower/upper bound workspaces."
    ),
    resolution: float = typer.Option(0.25, "--resolution", help="Grid spacing [m]."),
    csv: Optional[Path] = typer.Option(None, "--csv", help="Write the grid as CSV."),  # noqa: UP045
    alpha: Optional[float] = typer.Option(  # noqa: UP045
        None, "--alpha",
        help="Also mark where the thesis' internal tensions (eq. 3.5/3.9) with this constant "
        "stay within the bounds (planar 3-/4-cable robots; thesis: 0.1 and 0.006).",
    ),
    no_robust: bool = typer.Option(
        False, "--no-robust", help="Skip the robust (worst case over the anchor boxes) region."
    ),
    orientation_range: float = typer.Option(
        0.0, "--orientation-range",
        help="Rigid platforms: hold every position at all orientations within +- this many "
        "degrees about the start orientation (rotation-vector box; planar: yaw). 0: constant "
        "orientation.",
    ),
    slices: int = typer.Option(
        3, "--slices", help="Spatial robots: horizontal slices (z) drawn in the plot."
    ),
) -> None:
    """Compute the wrench-feasible workspace (thesis eq. 2.31, Figs. 4.7 and 4.12)."""
    typer.echo(workspace_command(robot, plot=plot, margin=margin, resolution=resolution, csv=csv,
                                 robust=not no_robust, alpha=alpha,
                                 orientation_range=orientation_range, slices=slices))


def workspace_command(
    robot_path: str | Path,
    plot: str | Path | None = None,
    margin: float = 0.25,
    resolution: float = 0.25,
    csv: str | Path | None = None,
    *,
    robust: bool = True,
    alpha: float | None = None,
    orientation_range: float = 0.0,
    slices: int = 3,
) -> str:
    """``cableid workspace``: compute the workspaces of a robot file; return a summary text.

    Rigid platforms are checked with the full wrench (moment rows) at every orientation
    within ``orientation_range`` [degrees] of the start orientation
    (:func:`cableid.model.workspace.orientation_samples`); ``slices`` horizontal cuts of a
    spatial robot's regions are drawn in the plot.

    The grid spans the anchors' bounding box at ``resolution`` [m]
    (:func:`cableid.model.workspace.anchor_box_axes`), the regions are
    :func:`cableid.model.workspace.workspace_regions`. ``plot`` writes a PNG, ``csv`` the grid
    (coordinates and a 0/1 column per region). Outputs are written atomically, and only once
    everything is computed.

    Raises
    ------
    InputFileNotFoundError, RobotFileError
        For a missing or invalid robot file.
    WorkspaceError
        For a non-positive resolution, a negative margin, too fine a grid, an orientation
        range for a point mass or outside [0, 180] degrees, or fewer than one slice.
    """
    import numpy as np

    from cableid.errors import WorkspaceError
    from cableid.io.files import atomic_output
    from cableid.io.robotfile import load_robot
    from cableid.model.workspace import (
        anchor_box_axes,
        orientation_samples,
        static_wrench,
        workspace_regions,
    )

    robot = load_robot(robot_path)
    if not math.isfinite(margin) or margin < 0:
        raise WorkspaceError(f"margin must be a non-negative number of metres, got {margin}")
    if not math.isfinite(orientation_range) or not 0 <= orientation_range <= 180:
        raise WorkspaceError(
            f"--orientation-range must be between 0 and 180 degrees, got {orientation_range}")
    if isinstance(slices, bool) or not isinstance(slices, int) or slices < 1:
        raise WorkspaceError(f"--slices must be a positive integer, got {slices!r}")
    rng_rad = math.radians(orientation_range)
    orientation_samples(robot, rng_rad)  # a range for a point mass is refused up front
    axes = anchor_box_axes(robot, resolution)
    ws = workspace_regions(robot, *axes, margin=margin, robust=robust, alpha=alpha,
                           orientation_range=rng_rad)
    unit = "m^2" if robot.dimension == 2 else "m^3"
    box = float(np.prod([ax.size * resolution for ax in axes]))
    w = static_wrench(robot)
    kind = "" if not robot.is_rigid else (
        " (rigid platform, force and moment"
        + (f", all orientations within +-{orientation_range:g} deg of the start)"
           if orientation_range > 0 else ", start orientation)"))
    lines = [
        f"{robot.name}: wrench-feasible workspace{kind}, static wrench "
        f"{[round(float(x), 6) + 0.0 for x in w]} {'N' if not robot.is_rigid else 'N, N m'}, "
        f"tensions [{robot.tension_min.min():g}, {robot.tension_max.max():g}] N",
        f"  grid {' x '.join(str(ax.size) for ax in axes)} points at {resolution:g} m over the "
        f"anchor box ({box:.4g} {unit} of cells)",
    ]
    describe = {
        "actual": "actual anchors",
        "lower": f"anchors -{margin:g} m",
        "upper": f"anchors +{margin:g} m",
        "robust": f"every anchor anywhere in +-{margin:g} m "
                  f"({ws.n_corner_combinations} corner combinations)",
        "homogeneous": "" if alpha is None else
        f"internal tension of eq. 3.5/3.9 with alpha = {alpha:g} in bounds",
    }
    for label, grid in ws.regions.items():
        lines.append(
            f"  {label:<11} {grid.measure:10.4g} {unit}  ({100 * grid.fraction:5.1f} % of grid)"
            f"  {describe.get(label, '')}"
        )
    if csv is not None:
        frame = ws.to_pandas()
        for label in ws.regions:
            frame[label] = frame[label].astype(int)
        with atomic_output(csv) as tmp:
            frame.to_csv(tmp, index=False, float_format="%.6g")
        lines.append(f"  csv: {csv}")
    if plot is not None:
        from cableid.plotting.workspace import plot_workspace

        plot_workspace(ws, plot, slices=slices if robot.dimension == 3 else 1)
        lines.append(f"  plot: {plot}")
    return "\n".join(lines)


def register(app: typer.Typer) -> None:
    app.add_typer(robot_app, name="robot")
    app.command("workspace")(workspace)
