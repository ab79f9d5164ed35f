"""The order in which a batch's runs start: the expected longest first.

With a few runs per worker, the batch ends when its last run ends, and every other worker sits
idle from the end of its own last run until then. Starting the long runs first and leaving the
short ones for the end (longest processing time first) keeps that idle tail to a fraction of
the shortest run. The order changes no result: every run is a pure function of its task, and
the results are reported in pipeline order.

The cost of a run is estimated from what is known before it runs: how much data it identifies
from (the log's duration from its MCAP summary, or the simulated duration), how many cables the
robot has and whether it has friction, and how long the closed-loop validation simulates. Only
the ranking matters; the weights are per-second costs measured on the benchmark's runs
(``benchmarks/bench_pipeline.py``), rounded.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

from cableid.errors import CableidError
from cableid.io.reader import log_duration
from cableid.io.robotfile import load_robot
from cableid.pipeline.spec import RunTask

IDENTIFY_S_PER_CABLE_SECOND = 0.01
"""CPU seconds of identification per second of log and per cable."""
FRICTION_FACTOR = 1.3
"""Identification also fitting friction costs this much more."""
VALIDATE_S_PER_CABLE_SECOND = 0.008
"""CPU seconds of the two closed-loop validation runs per simulated second and per cable."""
LOG_BYTES_PER_SECOND = 22_000.0
"""Size of one second of a bundled log (both encodings, 100-200 Hz streams), for a log whose
summary has no statistics."""


@functools.lru_cache(maxsize=64)
def _robot_shape(path: Path | None) -> tuple[int, bool]:
    """(number of cables, has friction) of a robot file; (1, False) without one."""
    if path is None:
        return 1, False
    try:
        robot = load_robot(path)
    except CableidError:  # an estimate only; the run will report the bad file
        return 1, False
    return robot.n_cables, robot.has_friction


@functools.lru_cache(maxsize=256)
def _log_seconds(path: Path) -> float:
    """Duration [s] of a log from its summary (its size / rate without statistics)."""
    try:
        duration = log_duration(path)
        return duration if duration is not None else path.stat().st_size / LOG_BYTES_PER_SECOND
    except (CableidError, OSError):  # an estimate only; the run will report the bad log
        return 0.0


def _data_seconds(task: RunTask) -> float:
    if task.log is not None:
        return _log_seconds(task.log)
    sim = task.input.simulate
    return 0.0 if sim is None else sim.duration


def expected_cost(task: RunTask) -> float:
    """Estimated CPU seconds of one run (for ordering; 0 for steps it knows nothing about)."""
    n_cables, friction = _robot_shape(task.input.robot)
    cost = 0.0
    for step in task.steps:
        if step.step == "identify":
            cost += (IDENTIFY_S_PER_CABLE_SECOND * _data_seconds(task) * n_cables
                     * (FRICTION_FACTOR if friction else 1.0))
        elif step.step == "validate":
            duration = float(task.input.params_for(step).get("duration", 20.0))
            cost += VALIDATE_S_PER_CABLE_SECOND * duration * n_cables
    return cost


def longest_first(tasks: Sequence[RunTask]) -> list[int]:
    """Task indices by decreasing :func:`expected_cost` (ties, to 0.01 s, in pipeline order)."""
    costs = [round(expected_cost(t), 2) for t in tasks]
    return sorted(range(len(tasks)), key=lambda i: (-costs[i], i))


__all__ = ["expected_cost", "longest_first"]
