"""``cableid log info``."""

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


def register(app: typer.Typer) -> None:
    app.add_typer(log_app, name="log")
