"""``cableid robot check`` and ``cableid workspace``."""

from __future__ import annotations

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
) -> None:
    """Compute the wrench-feasible workspace (thesis eq. 2.31, Figs. 4.7 and 4.12)."""
    from cableid.model.workspace import workspace_command

    typer.echo(workspace_command(robot, plot=plot, margin=margin, resolution=resolution, csv=csv,
                                 robust=not no_robust, alpha=alpha))


def register(app: typer.Typer) -> None:
    app.add_typer(robot_app, name="robot")
    app.command("workspace")(workspace)
