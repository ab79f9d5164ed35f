"""``cableid simulate`` — the contract's command line, plus optional extras."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def simulate(
    plant: Path = typer.Option(..., "--plant", help="Robot file of the plant (the truth)."),
    robot: Path = typer.Option(..., "--robot", help="Robot file the controller believes."),
    controller: str = typer.Option(..., "--controller", help="pid, pda, smsata or ba."),
    estimator: str = typer.Option(
        "rls", "--estimator",
        help="Online anchor estimator of the adaptive controllers (pda, smsata, ba): rls, "
        "gradient, kalman or none. pid does not adapt: it always runs with none.",
    ),
    target: Optional[str] = typer.Option(  # noqa: UP045
        None, "--target",
        help="Set point X,Y[,Z] [m]; an error if the plant cannot be held there. Default: "
        "(6, -10) of thesis ch. 4 for the thesis' robots, else a point inside the plant's "
        "wrench-feasible workspace a tenth of its size from the start.",
    ),
    gains: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--gains",
        help="TOML file of controller gains: kp, kv, ki, kr, kw, kri (rigid orientation), lam, "
        "k1, eps, kb, alpha, alpha1, alpha2, tau0, or bandwidth [rad/s] and damping to rescale "
        "the defaults (thesis Table 4.1 for the thesis' robots, else from the model's mass and "
        "inertia). See docs/simulation.md.",
    ),
    duration: float = typer.Option(40.0, "--duration", help="Simulated time [s]."),
    output: Optional[Path] = typer.Option(None, "--output", help="Write the run as MCAP."),  # noqa: UP045
    summary: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--summary", help="Write the JSON summary."
    ),
    encoding: str = typer.Option("ros2", "--encoding", help="MCAP encoding: ros2 or json."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a PNG of the run."),  # noqa: UP045
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print no summary."),
) -> None:
    """Run the closed-loop simulator: PLANT is integrated, ROBOT is what the controller knows."""
    from cableid.io.files import check_readable, check_writable

    for path, what in ((plant, "plant robot file"), (robot, "robot file")):
        check_readable(path, what)
    for out, what in ((output, "output"), (summary, "summary"), (plot, "plot")):
        if out is not None:
            check_writable(out, what)
    from cableid.simulation import simulate_files

    simulate_files(
        plant,
        robot,
        controller=controller,
        estimator=estimator,
        target=target,
        duration=duration,
        output=output,
        summary=summary,
        encoding=encoding,
        plot=plot,
        echo=not quiet,
        progress=True,
        gains_file=gains,
    )


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
