"""The order in which a batch's runs start: the expected longest first.

With as many runs as a few per worker, the batch ends when its last run ends; every other
worker sits idle from the end of its own last run until then. Starting the long runs first and
leaving the short ones for the end (longest processing time first, LPT) keeps that idle tail
to a fraction of the shortest run. The order changes no result: every run is a pure function
of its task, and the results are reported in pipeline order.

The cost of a run is estimated from what is known before it runs: how much data it identifies
from (the log's duration, from its MCAP summary, or the simulated duration), how many cables
the robot has and whether friction is identified too, and how long the closed-loop validation
simulates. Only the ranking matters; the weights below are per-second costs measured on the
benchmark's runs (``benchmarks/bench_pipeline.py``), rounded.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

from cableid.pipeline.spec import RunTask

IDENTIFY_S_PER_CABLE_SECOND = 0.01
"""CPU seconds of identification per second of log and per cable."""
FRICTION_FACTOR = 1.3
"""Identification also fitting friction costs this much more."""
VALIDATE_S_PER_CABLE_SECOND = 0.008
"""CPU seconds of the two closed-loop validation runs per simulated second and per cable."""
LOG_BYTES_PER_SECOND = 15_000.0
"""Log size per second of data, for a log whose MCAP summary cannot be read."""


@functools.lru_cache(maxsize=256)
def _log_duration(path: Path) -> float:
    """Duration [s] of a log from its MCAP summary (file size / rate when unreadable)."""
    from cableid.errors import CableidError
    from cableid.io.reader import log_duration

    try:
        duration = log_duration(path)
        if duration is not None and duration > 0:
            return duration
    except CableidError:  # an estimate only; the run will report a bad log
        pass
    try:
        return path.stat().st_size / LOG_BYTES_PER_SECOND
    except OSError:
        return 0.0


@functools.lru_cache(maxsize=64)
def _robot_shape(path: Path | None) -> tuple[int, bool]:
    """(number of cables, has friction) of a robot file; (1, False) when unreadable."""
    if path is None:
        return 1, False
    try:
        from cableid.io.robotfile import load_robot

        robot = load_robot(path)
        return robot.n_cables, bool(robot.has_friction)
    except Exception:  # noqa: BLE001 - an estimate only
        return 1, False


def expected_cost(task: RunTask) -> float:
    """Estimated CPU seconds of one run (for ordering; 0 for steps it knows nothing about)."""
    names = [s.step for s in task.steps]
    cost = 0.0
    n_cables, friction = _robot_shape(task.input.robot)
    if "identify" in names:
        if task.log is not None:
            duration = _log_duration(task.log)
        elif task.input.simulate is not None:
            duration = task.input.simulate.duration
        else:
            duration = 0.0
        cost += (IDENTIFY_S_PER_CABLE_SECOND * duration * n_cables
                 * (FRICTION_FACTOR if friction else 1.0))
    for step in task.steps:
        if step.step == "validate":
            params = task.input.params_for(step)
            duration = float(params.get("duration", 20.0))
            cost += VALIDATE_S_PER_CABLE_SECOND * duration * n_cables
    return cost


def longest_first(tasks: Sequence[RunTask]) -> list[int]:
    """Task indices by decreasing :func:`expected_cost` (ties, to 0.01 s, in pipeline order)."""
    costs = [round(expected_cost(t), 2) for t in tasks]
    return sorted(range(len(tasks)), key=lambda i: (-costs[i], i))


__all__ = ["expected_cost", "longest_first"]
