"""The state of one run inside a worker, handed from step to step."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import PipelineError
from cableid.io.robotfile import load_robot
from cableid.model.robot import Robot
from cableid.pipeline.spec import RunTask


@dataclass
class RunContext:
    """Worker-local state of one run.

    A step reads what earlier steps left here and records its own results: scalar
    ``metrics`` for the gates, JSON-ready ``info`` for the reports, the files it wrote in
    ``artifacts`` (only when the batch has an output directory), in-memory objects for later
    steps in ``data``.

    Attributes
    ----------
    task : RunTask
    rng : numpy.random.Generator
        Seeded with ``task.seed``; the only source of randomness a step may use.
    work_dir : Path
        Where the run's files go: its output directory, or for a batch without one a private
        temporary directory that is removed when the run ends.
    log : Path or None
        The run's log (given, or written by ``simulate``).
    metrics : dict of str to float
    info : dict
    artifacts : dict of str to str
        Paths relative to the batch output directory.
    data : dict
        In-memory objects shared between steps (``run``, ``identification`` ...); not sent
        back to the parent.
    """

    task: RunTask
    rng: np.random.Generator
    work_dir: Path
    log: Path | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    artifacts: dict[str, str] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def params(self) -> Mapping[str, Any]:
        """The input group's free-form ``params`` table."""
        return self.task.input.params

    @property
    def plots(self) -> bool:
        """Whether the run draws its plots (the batch writes outputs and ``outputs.plots``)."""
        return self.task.outputs.plots

    def path(self, name: str) -> Path:
        """``work_dir / name``, the directory created."""
        self.work_dir.mkdir(parents=True, exist_ok=True)
        return self.work_dir / name

    def add_artifact(self, kind: str, path: Path) -> None:
        """Record a file the run keeps (relative to the batch directory); nothing is recorded
        for a batch without an output directory, whose files are removed with the run."""
        if self.task.out is None:
            return
        full = Path(path).resolve()
        try:
            rel = full.relative_to(self.task.out.resolve())
        except ValueError:  # a file outside the batch directory: its absolute path
            rel = full
        self.artifacts[kind] = rel.as_posix()

    def robot(self) -> Robot:
        """The nominal robot of the input (loaded once)."""
        if "robot" not in self.data:
            if self.task.input.robot is None:
                raise PipelineError(f"input {self.task.input.name!r} has no 'robot' file")
            self.data["robot"] = load_robot(self.task.input.robot)
        robot: Robot = self.data["robot"]
        return robot

    def truth(self) -> Robot | None:
        """The truth robot of the input, or ``None`` when the input has none."""
        if "truth" not in self.data:
            path = self.task.input.truth
            self.data["truth"] = None if path is None else load_robot(path)
        truth: Robot | None = self.data["truth"]
        return truth


__all__ = ["RunContext"]
