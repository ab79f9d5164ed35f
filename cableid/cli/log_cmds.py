"""``cableid log info``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

log_app = typer.Typer(help="MCAP logs and rosbag2 directories.", no_args_is_help=True)


@log_app.command("info")
def info(
    log: Path = typer.Argument(..., help="Log: an MCAP file or a rosbag2 directory."),
    topics: Optional[Path] = typer.Option(None, "--topics", help="Topic map (TOML)."),  # noqa: UP045
    robot: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--robot", help="Robot file, to check cable names (and guess them)."
    ),
    suggest_topics: bool = typer.Option(
        False, "--suggest-topics",
        help="Print a topic map guessed from the log (TOML with comments) instead: "
        "`cableid log info BAG --suggest-topics > topics.toml`.",
    ),
) -> None:
    """Topics, types, rates, joints and the streams cableid reads: samples, gaps, damage.

    Lists every topic whether or not the topic map's streams are there; what stops a stream
    from being read ends the listing with an error (exit 2).
    """
    from cableid.io.files import check_readable
    from cableid.io.info import describe_log, suggest_topic_map

    if topics is not None:
        check_readable(topics, "topic map")
    if suggest_topics:
        typer.echo(suggest_topic_map(log, robot=robot), nl=False)
        return
    d = describe_log(log, topics=topics, robot=robot)
    typer.echo(d.text)
    if d.problems:
        raise d.problems[0]


def register(app: typer.Typer) -> None:
    app.add_typer(log_app, name="log")
