"""``cableid simulate``: robot files in, an MCAP log and a JSON summary out.

Everything is checked before anything is written; outputs go through
:func:`cableid.io.files.atomic_output`, and the MCAP is moved into place only after the summary
(and plot) have been written successfully, so a failure leaves no new file and existing files
untouched.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import SimulationError, SimulationInputError
from cableid.io.files import atomic_output
from cableid.io.robotfile import load_robot
from cableid.simulation.controllers import check_controller
from cableid.simulation.core import check_estimator, match_cables, simulate

ENCODINGS = ("ros2", "json")


def parse_target(text: str | None, dimension: int) -> tuple[float, ...] | None:
    """Parse ``"X,Y[,Z]"`` into ``dimension`` finite floats (None stays None).

    Raises
    ------
    SimulationInputError
        Naming the text and the expected number of components.
    """
    if text is None:
        return None
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise SimulationInputError(
            f"bad --target {text!r}: expected {dimension} comma-separated numbers") from None
    if len(values) != dimension or not all(math.isfinite(v) for v in values):
        raise SimulationInputError(
            f"bad --target {text!r}: expected {dimension} finite comma-separated numbers "
            f"(dimension = {dimension}), got {len(values)}")
    return values


@contextlib.contextmanager
def _maybe_output(path: str | Path | None) -> Iterator[Path | None]:
    if path is None:
        yield None
    else:
        with atomic_output(path) as tmp:
            yield tmp


def _json_default(value: Any) -> Any:
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def simulate_files(plant: str | Path, robot: str | Path, *, controller: str,
                   estimator: str | None = "rls", target: str | None = None,
                   duration: float = 40.0, output: str | Path | None = None,
                   summary: str | Path | None = None, encoding: str = "ros2",
                   plot: str | Path | None = None, echo: bool = True,
                   progress: bool = False, gains_file: str | Path | None = None,
                   **kwargs: Any) -> dict[str, Any]:
    """Run :func:`~cableid.simulation.simulate` on robot files and write the outputs.

    Parameters
    ----------
    plant, robot : path
        Robot files of the plant (integrated, the truth) and of the model the controller
        believes (nominal or calibrated).
    controller, estimator : str
        As :func:`~cableid.simulation.simulate`; the estimator is ignored for ``pid``.
    target : str, optional
        ``"X,Y[,Z]"`` set point [m].
    duration : float
        Simulated time [s], positive.
    output : path, optional
        MCAP log of the run (contract format: pose 100 Hz, cable state and command 1 kHz).
    summary : path, optional
        JSON summary (contract keys ``l2_error``, ``max_error_first_5s``, ...).
    encoding : {"ros2", "json"}
    plot : path, optional
        PNG of position, tensions and anchor estimates.
    echo : bool
        Print the main figures on stdout.
    progress : bool
        Say on stderr when the simulator is about to be compiled (first use).
    gains_file : path, optional
        TOML file of gains (keys :data:`~cableid.simulation.controllers.GAINS_FILE_KEYS`,
        top level or in a ``[gains]`` table) replacing the defaults (thesis' or the robot's,
        see :func:`~cableid.simulation.simulate`).
    **kwargs
        Passed on to :func:`~cableid.simulation.simulate`.

    Returns
    -------
    dict
        The summary.
    """
    ctrl = check_controller(controller)
    est = check_estimator(estimator, ctrl)
    if encoding not in ENCODINGS:
        raise SimulationInputError(f"unknown encoding {encoding!r}; expected ros2 or json")
    if not isinstance(duration, int | float) or not math.isfinite(duration) or duration <= 0:
        raise SimulationInputError(
            f"--duration must be a positive number of seconds, got {duration}")
    plant_robot = load_robot(plant)
    model_robot = load_robot(robot)
    match_cables(plant_robot, model_robot)
    tgt = parse_target(target, plant_robot.dimension)
    feasible = True
    if tgt is not None:
        from cableid.simulation.trajectories import default_target, held_at_rest

        feasible = bool(held_at_rest(plant_robot, np.array(tgt))[0])
        if not feasible:
            hint = default_target(plant_robot)
            raise SimulationInputError(
                f"target {', '.join(f'{x:g}' for x in tgt)} is outside the plant's static "
                "wrench-feasible workspace (no tensions within the cable bounds hold the "
                f"platform there); pick a target inside it, e.g. "
                f"{','.join(f'{x:.3g}' for x in hint)}")
    if gains_file is not None:
        from cableid.io.gainsfile import read_gains_file
        from cableid.simulation.controllers import Gains, default_gains, gains_from_mapping
        from cableid.simulation.core import thesis_setup

        inertia = model_robot.inertia_matrix if model_robot.is_rigid else None
        base = Gains() if thesis_setup(plant_robot) else default_gains(model_robot.mass, inertia)
        kwargs["gains"] = gains_from_mapping(read_gains_file(gains_file), base,
                                             model_robot.mass, inertia)
    result = simulate(plant_robot, model_robot, controller=ctrl, estimator=est, target=tgt,
                      duration=float(duration), progress=progress, **kwargs)
    if result.diverged:
        raise SimulationError("the simulation diverged (non-finite state); no output written")
    summ = result.summary
    summ["target_feasible"] = feasible
    summ["plant"] = str(plant)
    summ["robot"] = str(robot)
    text = json.dumps(summ, indent=2, default=_json_default, allow_nan=True) + "\n"
    run = result.to_run() if output is not None else None
    with _maybe_output(output) as mcap_tmp, _maybe_output(summary) as sum_tmp, \
            _maybe_output(plot) as plot_tmp:
        if mcap_tmp is not None and run is not None:
            from cableid.io import write_run

            meta = {"generator": "cableid simulate", "controller": ctrl, "estimator": est,
                    "plant": plant_robot.name, "model": model_robot.name}
            write_run(mcap_tmp, run, plant_robot, encoding=encoding, metadata=meta)
        if sum_tmp is not None:
            sum_tmp.write_text(text, encoding="utf-8")
        if plot_tmp is not None:
            from cableid.plotting.simulation import plot_simulation

            plot_simulation(result, plot_tmp)
    if echo:
        _echo(summ)
    return summ


def _echo(s: dict[str, Any]) -> None:
    keys = ("l2_error", "max_error_first_5s", "max_error_last_5s", "energy", "tension_min",
            "tension_max", "final_anchor_error")
    line = "  ".join(f"{k}={s[k]:.6g}" for k in keys)
    sys.stdout.write(f"{s['controller']}/{s['estimator']}: {line}\n")
    if s.get("slack_samples"):
        sys.stdout.write(f"warning: a cable was slack at {s['slack_samples']} samples\n")


__all__ = ["parse_target", "simulate_files"]
