"""``cableid batch`` — run a pipeline file."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def batch(
    pipeline: Path = typer.Argument(..., help="Pipeline file (TOML)."),
    out: Path = typer.Option(Path("out"), "--out", help="Output directory."),
    executor: str = typer.Option("process", "--executor", help="process, dask or serial."),
    scheduler: Optional[str] = typer.Option(  # noqa: UP045
        None, "--scheduler", help="Dask scheduler address (default: a LocalCluster)."
    ),
    workers: Optional[int] = typer.Option(None, "--workers", help="Number of workers."),  # noqa: UP045
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    timings: bool = typer.Option(
        False, "--timings", help="Print where the time went (start-up, runs, idle tail ...)."
    ),
) -> None:
    """Run a batch pipeline (simulate -> identify -> validate) and check its gates."""
    from cableid.pipeline import run_pipeline_command

    code = run_pipeline_command(
        pipeline, out, executor=executor, scheduler=scheduler, workers=workers,
        progress=not quiet, timings=timings,
    )
    if code:
        raise SystemExit(code)


def register(app: typer.Typer) -> None:
    app.command("batch")(batch)
