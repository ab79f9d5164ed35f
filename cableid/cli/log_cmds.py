"""``cableid log info`` and ``cableid log import``."""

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
