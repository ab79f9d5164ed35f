"""``cableid batch`` — run a pipeline file."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

EXIT_GATE_FAILED = 1
"""Exit status when a run failed or a gate was not met."""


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
    """Run a batch pipeline (simulate -> identify -> validate) and check its gates.

    Prints where the report is on stdout; every failed gate (naming the run and the gate) on
    stderr; with ``--timings`` where the time went on stderr too. Exit status 0 when every run
    completed and met every gate, 1 otherwise.
    """
    from cableid.io.files import check_output_dir, check_readable

    check_readable(pipeline, "pipeline file")
    check_output_dir(out, "output directory")
    from cableid.pipeline import run_batch
    from cableid.pipeline.timing import format_timings

    result = run_batch(pipeline, out, executor=executor, scheduler=scheduler, workers=workers,
                       progress=not quiet)
    n_ok = sum(1 for r in result.runs if r.ok)
    typer.echo(f"cableid batch {result.name}: {len(result.runs)} runs, {n_ok} completed, "
               f"{len(result.failures)} gate failures, {result.elapsed:.1f} s; "
               f"report: {result.reports['markdown']}")
    if timings:
        sys.stderr.write(format_timings(result.timings, f"{result.name} ({result.executor})")
                         + "\n")
    for g in result.failures:
        sys.stderr.write(f"cableid: gate failed: {g.message}\n")
    sys.stderr.flush()
    if not result.passed:
        raise SystemExit(EXIT_GATE_FAILED)


def register(app: typer.Typer) -> None:
    app.command("batch")(batch)
