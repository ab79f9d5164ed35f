"""``cableid log info`` and ``cableid log import``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

log_app = typer.Typer(help="MCAP logs.", no_args_is_help=True)


@log_app.command("info")
def info(
    log: Path = typer.Argument(..., help="Log file (MCAP)."),
    topics: Optional[Path] = typer.Option(None, "--topics", help="Topic map (TOML)."),  # noqa: UP045
    robot: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--robot", help="Robot file, to check cable names."
    ),
) -> None:
    """Streams found, rates, duration, gaps and damage of a log."""
    from cableid.io import log_info_text

    typer.echo(log_info_text(log, topics=topics, robot=robot))


@log_app.command("import")
def import_(
    csv: Path = typer.Argument(..., help="CSV file of samples (columns: docs/selfcal.md)."),
    output: Path = typer.Option(..., "--output", help="MCAP log to write."),
    robot: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--robot", help="Robot file: cable names, order, dimension, reading units."),
    encoding: str = typer.Option("ros2", "--encoding", help="ros2 (CDR) or json."),
) -> None:
    """Convert a CSV file of samples into a contract MCAP log."""
    from cableid.io.csvimport import import_csv
    from cableid.io.files import check_readable, check_writable
    from cableid.io.robotfile import load_robot

    rob = load_robot(robot) if robot is not None else None
    check_readable(csv, "CSV file")
    out = check_writable(output, "output")
    done = import_csv(csv, out, rob, encoding=encoding)
    run = done.run
    dropped = f", {done.dropped} rows with an empty reading dropped" if done.dropped else ""
    pose = "with" if run.pose_t.size else "without"
    typer.echo(f"wrote {out}: {run.cable_t.size} samples of {run.n_cables} cables {pose} "
               f"poses{dropped}")


def register(app: typer.Typer) -> None:
    app.add_typer(log_app, name="log")
