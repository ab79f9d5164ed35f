"""What a pipeline is: the parsed pipeline file and the runs it expands into.

Plain frozen dataclasses, no I/O: :mod:`cableid.pipeline.parse` reads and checks a pipeline
file into a :class:`PipelineSpec`; :func:`expand_runs` turns it into one picklable
:class:`RunTask` per run, which is all a worker process needs.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cableid.io.bag import log_name


@dataclass(frozen=True)
class SimulateSpec:
    """How to generate the logging runs of a ``simulate`` input.

    Attributes
    ----------
    count : int
        Number of runs, each with its own seed.
    duration : float
        Length of each run [s].
    trajectory : str
        Excitation trajectory name understood by the log simulator.
    encoding : str
        MCAP encoding of the written log, ``"ros2"`` or ``"json"``.
    extra : dict
        Further keyword arguments for the log simulator (``noise``, ``pose_rate`` ...).
    """

    count: int = 1
    duration: float = 30.0
    trajectory: str = "excitation"
    encoding: str = "ros2"
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StepSpec:
    """One step: a built-in name or ``module:function``, with its parameters."""

    step: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class InputSpec:
    """One input group: logs matched by globs, simulated runs, or bare parameter runs."""

    name: str
    robot: Path | None = None
    truth: Path | None = None
    logs: tuple[Path, ...] = ()
    topics: Path | None = None
    simulate: SimulateSpec | None = None
    count: int = 1
    params: Mapping[str, Any] = field(default_factory=dict)
    step_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def params_for(self, step: StepSpec) -> dict[str, Any]:
        """The parameters of ``step`` for this input: the pipeline's, overridden by the
        input's ``[inputs.steps.<step>]`` table."""
        return {**step.params, **self.step_params.get(step.step, {})}

    @property
    def kind(self) -> str:
        """``"logs"``, ``"simulate"`` or ``"params"``."""
        if self.logs:
            return "logs"
        if self.simulate is not None:
            return "simulate"
        return "params"


@dataclass(frozen=True)
class GateSpec:
    """A threshold on one metric: ``min <= value <= max`` (either bound optional)."""

    name: str
    metric: str
    min: float | None = None
    max: float | None = None
    inputs: tuple[str, ...] | None = None

    def applies_to(self, input_name: str) -> bool:
        """True when the gate checks runs of the input group ``input_name``."""
        return self.inputs is None or input_name in self.inputs

    def describe(self) -> str:
        """The condition as text, e.g. ``"anchor_std_max <= 0.05"``."""
        parts = []
        if self.min is not None:
            parts.append(f"{self.min:g} <=")
        parts.append(self.metric)
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        return " ".join(parts)


@dataclass(frozen=True)
class OutputSpec:
    """What a batch with an output directory writes besides the JSON and Markdown reports."""

    plots: bool = True
    html: bool = True
    robots: bool = True


NO_OUTPUTS = OutputSpec(plots=False, html=False, robots=False)
"""The outputs of a batch without an output directory: none."""


@dataclass(frozen=True)
class PipelineSpec:
    """A parsed, validated pipeline file."""

    name: str
    path: Path
    inputs: tuple[InputSpec, ...]
    steps: tuple[StepSpec, ...]
    gates: tuple[GateSpec, ...] = ()
    outputs: OutputSpec = OutputSpec()
    seed: int = 0
    description: str = ""


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs to execute one run (picklable, no open handles).

    Attributes
    ----------
    name : str
        ``"<input>/<log stem>"`` or ``"<input>/<k>"``; unique in the batch.
    index : int
        Position of the run in the batch (report order).
    input : InputSpec
    steps : tuple of StepSpec
    seed : int
        Seed of this run, derived from the pipeline seed and the run name only, so that a run
        gives the same result whichever executor, worker or order runs it.
    log : Path or None
        The log of a ``logs`` input.
    out : Path or None
        The batch output directory; ``None`` for a batch that writes nothing.
    outputs : OutputSpec
        What the run writes (:data:`NO_OUTPUTS` when ``out`` is ``None``).
    """

    name: str
    index: int
    input: InputSpec
    steps: tuple[StepSpec, ...]
    seed: int
    log: Path | None
    out: Path | None
    outputs: OutputSpec = NO_OUTPUTS

    @property
    def slug(self) -> str:
        """File-system safe form of the run name."""
        return slugify(self.name)

    @property
    def out_dir(self) -> Path | None:
        """Directory of the run's files, ``<out>/runs/<slug>`` (``None`` without ``out``)."""
        return None if self.out is None else self.out / "runs" / self.slug


def slugify(name: str) -> str:
    """Run name as a directory name: ``"thesis3/run-01"`` -> ``"thesis3__run-01"``."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name.replace("/", "__"))


def run_seed(base_seed: int, run_name: str) -> int:
    """Seed of one run, a pure function of the pipeline seed and the run name.

    Parameters
    ----------
    base_seed : int
    run_name : str

    Returns
    -------
    int
        A 32-bit seed from ``numpy.random.SeedSequence([base_seed, crc32(run_name)])``.
    """
    ss = np.random.SeedSequence([int(base_seed) & 0xFFFFFFFF, zlib.crc32(run_name.encode())])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def expand_runs(spec: PipelineSpec, out: str | Path | None = None) -> list[RunTask]:
    """The runs of a pipeline, in report order, each with its seed and output directory.

    Parameters
    ----------
    spec : PipelineSpec
    out : path, optional
        Batch output directory; run ``r`` writes into ``out/runs/<slug(r)>``. Without it the
        runs write nothing (their outputs are :data:`NO_OUTPUTS`).

    Returns
    -------
    list of RunTask
    """
    base = None if out is None else Path(out)
    outputs = NO_OUTPUTS if base is None else spec.outputs
    tasks: list[RunTask] = []
    for inp in spec.inputs:
        names: list[tuple[str, Path | None]] = []
        if inp.kind == "logs":
            stems = [f"{inp.name}/{log_name(p)}" for p in inp.logs]
            # two logs with the same stem in different directories: make names unique
            names = [(n if stems.count(n) == 1 else f"{n}-{k}", p)
                     for k, (n, p) in enumerate(zip(stems, inp.logs, strict=True))]
        else:
            width = max(len(str(inp.count)), 2)
            names = [(f"{inp.name}/{k:0{width}d}", None) for k in range(inp.count)]
        for run_name, log in names:
            tasks.append(RunTask(
                name=run_name, index=len(tasks), input=inp, steps=spec.steps,
                seed=run_seed(spec.seed, run_name), log=log, out=base, outputs=outputs,
            ))
    return tasks


__all__ = [
    "NO_OUTPUTS",
    "GateSpec",
    "InputSpec",
    "OutputSpec",
    "PipelineSpec",
    "RunTask",
    "SimulateSpec",
    "StepSpec",
    "expand_runs",
    "run_seed",
    "slugify",
]
