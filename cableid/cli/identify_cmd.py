"""``cableid identify`` — the contract's command line, plus optional extras."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def identify(
    log: Path = typer.Argument(..., help="Log of the run: an MCAP file or a rosbag2 directory."),
    robot: Path = typer.Option(..., "--robot", help="Nominal robot file (TOML)."),
    output: Path = typer.Option(..., "--output", help="Calibrated robot file to write (TOML)."),
    topics: Optional[Path] = typer.Option(None, "--topics", help="Topic map (TOML)."),  # noqa: UP045
    method: str = typer.Option(
        "auto",
        "--method",
        help="Estimator: auto (fuse all available), kinematic, force, joint, dynamics "
        "(kinematic + friction from the dynamics, no load cells needed), rls, gradient, "
        "kalman, ukf, selfcal (cable lengths alone, poses unknown: what auto does on a log "
        "without a pose stream).",
    ),
    report: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--report", help="Directory for a report (PNG plots, Markdown, estimate MCAP)."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar or summary."),
) -> None:
    """Identify anchors, length offsets and friction from LOG; write the calibrated robot."""
    # identify_files checks every input before it loads the numerical stack
    from cableid.io.files import check_output_dir, check_writable

    check_writable(output, "output")
    if report is not None:
        check_output_dir(report, "report directory")
    from cableid.identification.api import identify_files

    identify_files(
        log, robot, output, topics=topics, method=method, report=report, progress=not quiet
    )


def register(app: typer.Typer) -> None:
    app.command("identify")(identify)
