"""``cableid plan ROBOT.toml``: design a calibration run (where to move)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def plan(
    robot: Path = typer.Argument(..., help="Nominal robot file (TOML)."),
    output: Path = typer.Option(..., "--output", help="CSV of the rest poses to write."),
    poses: int = typer.Option(40, "--poses", help="Number of rest poses."),
    mode: str = typer.Option("selfcal", "--mode",
                             help="selfcal (no camera: lengths alone) or pose (with a camera)."),
    criterion: str = typer.Option("D", "--criterion", help="D- or A-optimal."),
    noise: float = typer.Option(1e-4, "--noise", help="Encoder noise of one reading [m]."),
    samples: int = typer.Option(1, "--samples-per-pose", help="Readings averaged per pose."),
    log: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--log", help="An existing pose-free log: design the poses to add to it."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG of the design."),  # noqa: UP045
    seed: int = typer.Option(0, "--seed", help="Seed of the candidate poses."),
    candidates: int = typer.Option(
        2000, "--candidates",
        help="Random feasible candidate poses (as many more on the workspace boundary)."),
    trajectory: bool = typer.Option(
        False, "--trajectory",
        help="Write a continuous trajectory (t, x, y[, z]) through the designed poses."),
    speed: float = typer.Option(0.1, "--speed", help="Trajectory top speed [m/s]."),
    rate: float = typer.Option(100.0, "--rate", help="Trajectory sample rate [Hz]."),
    dwell: float = typer.Option(0.0, "--dwell", help="Trajectory rest at each pose [s]."),
) -> None:
    """Design rest poses (or a trajectory) in the wrench-feasible workspace that minimise the
    predicted std."""
    from cableid.identification.planning import plan_files

    for line in plan_files(robot, output, poses=poses, mode=mode, criterion=criterion,
                           noise=noise, samples_per_pose=samples, log=log, plot=plot,
                           seed=seed, candidates=candidates, trajectory=trajectory,
                           speed=speed, rate=rate, dwell=dwell):
        typer.echo(line)


def register(app: typer.Typer) -> None:
    app.command("plan")(plan)
