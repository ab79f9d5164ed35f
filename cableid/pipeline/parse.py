"""Pipeline files (TOML): read and checked into a :class:`~cableid.pipeline.spec.PipelineSpec`.

A pipeline file says *what* to run; :mod:`cableid.pipeline.batch` says how. Layout::

    name = "ci"                 # batch name (default: file stem)
    description = "..."
    seed = 7                    # base seed; every run gets its own seed derived from it

    [[inputs]]                  # one or more input groups
    name = "thesis3"            # unique; runs are called "<input>/<log stem>" or "<input>/<k>"
    robot = "../data/robots/thesis3_initial.toml"   # nominal robot (start of identification)
    truth = "../data/robots/thesis3_actual.toml"    # optional: plant for validation, reference
    logs = ["../data/logs/thesis3_*.mcap"]          # globs over directories (logs input) ...
    topics = "topics.toml"                          # optional topic map for those logs
    [inputs.simulate]                               # ... or simulated logging runs
    count = 2                   # number of runs (seeds differ)
    duration = 30.0             # s
    trajectory = "excitation"
    encoding = "ros2"           # or "json"
    [inputs.params]             # free-form values handed to every step of these runs
    [inputs.steps.validate]     # step parameters for this input only (override [[steps]])
    target = [0.5, -0.4]

    [[steps]]                   # executed in order for every run
    step = "simulate"           # a built-in step name, or "package.module:function"
    [[steps]]
    step = "identify"
    method = "auto"             # the other keys are the step's parameters
    [[steps]]
    step = "validate"
    controller = "pid"

    [[gates]]                   # thresholds a run's metric must meet
    name = "anchors known"      # optional label
    metric = "anchor_std_max"
    max = 0.05                  # and/or min = ...
    inputs = ["thesis3"]        # optional: only these input groups

    [outputs]
    plots = true                # PNG plots per run and per batch
    html = true                 # report.html beside report.md
    robots = true               # calibrated robot files per run

Relative paths are relative to the directory of the pipeline file. Everything is checked when
the file is loaded (:func:`load_pipeline`), before anything is run or written, and every
problem raises :class:`~cableid.errors.PipelineError` naming the key.
"""

from __future__ import annotations

import glob
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cableid.errors import CableidError, PipelineError
from cableid.io.bag import is_bag_dir, is_log
from cableid.io.files import check_readable, load_toml
from cableid.io.robotfile import load_robot
from cableid.pipeline.registry import resolve_step
from cableid.pipeline.spec import (
    GateSpec,
    InputSpec,
    OutputSpec,
    PipelineSpec,
    SimulateSpec,
    StepSpec,
)

_TOP_KEYS = {"name", "description", "seed", "inputs", "steps", "gates", "outputs"}
_INPUT_KEYS = {"name", "robot", "truth", "logs", "topics", "simulate", "params", "steps"}
_SIM_KEYS = {
    "count", "duration", "trajectory", "encoding", "noise", "pose_rate", "cable_rate",
    "friction", "tension", "command", "velocity", "radius", "accel",
}
_GATE_KEYS = {"name", "metric", "min", "max", "inputs"}
_OUTPUT_KEYS = {"plots", "html", "robots"}
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


# -- parsing --------------------------------------------------------------------------------
def _fail(where: str, message: str) -> PipelineError:
    return PipelineError(f"{where}: {message}")


def _unknown(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise _fail(where, f"unknown key {extra[0]!r} (expected one of {sorted(allowed)})")


def _number(value: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(where, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise _fail(where, f"must be positive, got {value!r}")
    return float(value)


def _count(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _fail(where, f"must be a positive integer, got {value!r}")
    return int(value)


def _file(base: Path, value: Any, where: str, what: str) -> Path:
    if not isinstance(value, str) or not value:
        raise _fail(where, f"must be a file path (string), got {value!r}")
    path = (base / value).resolve() if not Path(value).is_absolute() else Path(value)
    try:
        check_readable(path, what)
    except CableidError as err:
        raise _fail(where, str(err)) from None
    return path


def _robot(path: Path, where: str) -> None:
    try:
        load_robot(path)
    except CableidError as err:
        raise _fail(where, str(err)) from None


def _parse_logs(base: Path, value: Any, where: str) -> tuple[Path, ...]:
    patterns = [value] if isinstance(value, str) else value
    if not isinstance(patterns, list) or not patterns or not all(
        isinstance(p, str) and p for p in patterns
    ):
        raise _fail(where, f"must be a glob or a list of globs, got {value!r}")
    found: list[Path] = []
    for pattern in patterns:
        full = pattern if Path(pattern).is_absolute() else str(base / pattern)
        if Path(full).is_dir() and not is_bag_dir(Path(full)):
            # a directory of logs: its .mcap files and its rosbag2 directories
            names = [*glob.glob(str(Path(full) / "*.mcap")),
                     *(str(d) for d in Path(full).iterdir() if is_bag_dir(d))]
        else:
            names = glob.glob(full, recursive=True)
        # files, and rosbag2 directories as one log each (not their split .mcap files)
        matches = sorted({Path(m).resolve() for m in names})
        matches = [m for m in matches if is_log(m) and not is_bag_dir(m.parent)]
        if not matches:
            raise _fail(where, f"no log matches {pattern!r} (relative to {base})")
        found.extend(m for m in matches if m not in found)
    return tuple(found)


def _parse_input(base: Path, raw: Any, k: int, seen: set[str]) -> InputSpec:
    where = f"inputs[{k}]"
    if not isinstance(raw, dict):
        raise _fail(where, "must be a table ([[inputs]])")
    _unknown(raw, _INPUT_KEYS, where)
    name = raw.get("name", f"input{k + 1}")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _fail(f"{where}.name", f"must be letters, digits, '_', '-' or '.', got {name!r}")
    if name in seen:
        raise _fail(f"{where}.name", f"duplicate input name {name!r}")
    seen.add(name)
    where = f"input {name!r}"
    robot = truth = topics = None
    if "robot" in raw:
        robot = _file(base, raw["robot"], f"{where}.robot", "robot file")
        _robot(robot, f"{where}.robot")
    if "truth" in raw:
        truth = _file(base, raw["truth"], f"{where}.truth", "robot file")
        _robot(truth, f"{where}.truth")
    if "topics" in raw:
        topics = _file(base, raw["topics"], f"{where}.topics", "topic map")
    params = raw.get("params", {})
    if not isinstance(params, dict):
        raise _fail(f"{where}.params", "must be a table")
    step_params = raw.get("steps", {})
    if not isinstance(step_params, dict) or not all(
        isinstance(v, dict) for v in step_params.values()
    ):
        raise _fail(f"{where}.steps", "must hold one table per step ([inputs.steps.validate])")
    if "logs" in raw and "simulate" in raw:
        raise _fail(where, "give either 'logs' or 'simulate', not both")
    logs: tuple[Path, ...] = ()
    sim = None
    count = 1
    if "logs" in raw:
        logs = _parse_logs(base, raw["logs"], f"{where}.logs")
        if robot is None:
            raise _fail(where, "a logs input needs 'robot' (the nominal robot file)")
    elif "simulate" in raw:
        s = raw["simulate"]
        if not isinstance(s, dict):
            raise _fail(f"{where}.simulate", "must be a table")
        _unknown(s, _SIM_KEYS, f"{where}.simulate")
        if truth is None or robot is None:
            raise _fail(where, "a simulate input needs 'truth' (plant) and 'robot' (nominal)")
        encoding = s.get("encoding", "ros2")
        if encoding not in ("ros2", "json"):
            raise _fail(f"{where}.simulate.encoding", f"must be 'ros2' or 'json', got {encoding!r}")
        trajectory = s.get("trajectory", "excitation")
        if not isinstance(trajectory, str):
            raise _fail(f"{where}.simulate.trajectory", f"must be a string, got {trajectory!r}")
        sim = SimulateSpec(
            count=_count(s.get("count", 1), f"{where}.simulate.count"),
            duration=_number(s.get("duration", 30.0), f"{where}.simulate.duration",
                             positive=True),
            trajectory=trajectory,
            encoding=encoding,
            extra={k: v for k, v in s.items()
                   if k not in ("count", "duration", "trajectory", "encoding")},
        )
        count = sim.count
    else:
        count = _count(params.get("count", 1), f"{where}.params.count")
    return InputSpec(name=name, robot=robot, truth=truth, logs=logs, topics=topics,
                     simulate=sim, count=count, params=dict(params),
                     step_params={k: dict(v) for k, v in step_params.items()})


def _parse_step(raw: Any, k: int) -> StepSpec:
    where = f"steps[{k}]"
    if not isinstance(raw, dict):
        raise _fail(where, "must be a table ([[steps]])")
    name = raw.get("step")
    if not isinstance(name, str) or not name:
        raise _fail(f"{where}.step", f"must name a step, got {name!r}")
    try:
        resolve_step(name)
    except PipelineError as err:
        raise _fail(where, str(err)) from None
    return StepSpec(step=name, params={k2: v for k2, v in raw.items() if k2 != "step"})


def _parse_gate(raw: Any, k: int, input_names: set[str]) -> GateSpec:
    where = f"gates[{k}]"
    if not isinstance(raw, dict):
        raise _fail(where, "must be a table ([[gates]])")
    _unknown(raw, _GATE_KEYS, where)
    metric = raw.get("metric")
    if not isinstance(metric, str) or not metric:
        raise _fail(f"{where}.metric", f"must name a metric, got {metric!r}")
    lo = _number(raw["min"], f"{where}.min") if "min" in raw else None
    hi = _number(raw["max"], f"{where}.max") if "max" in raw else None
    if lo is None and hi is None:
        raise _fail(where, f"gate on {metric!r} needs 'min' and/or 'max'")
    if lo is not None and hi is not None and lo > hi:
        raise _fail(where, f"min ({lo:g}) is greater than max ({hi:g})")
    inputs = raw.get("inputs")
    if inputs is not None:
        if isinstance(inputs, str):
            inputs = [inputs]
        if not isinstance(inputs, list) or not all(isinstance(i, str) for i in inputs):
            raise _fail(f"{where}.inputs", f"must be a list of input names, got {inputs!r}")
        unknown = [i for i in inputs if i not in input_names]
        if unknown:
            raise _fail(f"{where}.inputs", f"unknown input {unknown[0]!r}")
        inputs = tuple(inputs)
    name = raw.get("name", metric)
    if not isinstance(name, str) or not name:
        raise _fail(f"{where}.name", f"must be a non-empty string, got {name!r}")
    return GateSpec(name=name, metric=metric, min=lo, max=hi, inputs=inputs)


def parse_pipeline(data: Mapping[str, Any], path: str | Path) -> PipelineSpec:
    """Validate the parsed TOML of a pipeline file.

    Parameters
    ----------
    data : mapping
        The parsed TOML.
    path : path
        Where the file is; relative paths inside are resolved against its directory.

    Returns
    -------
    PipelineSpec

    Raises
    ------
    PipelineError
        Naming the offending key, e.g. ``"input 'lab': logs: no log matches 'x/*.mcap'"``.
    """
    path = Path(path).resolve()
    base = path.parent
    _unknown(data, _TOP_KEYS, "pipeline")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _fail("name", f"must be a non-empty string, got {name!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail("seed", f"must be a non-negative integer, got {seed!r}")
    raw_inputs = data.get("inputs")
    if not isinstance(raw_inputs, list) or not raw_inputs:
        raise _fail("inputs", "the pipeline needs at least one [[inputs]] table")
    seen: set[str] = set()
    inputs = tuple(_parse_input(base, raw, k, seen) for k, raw in enumerate(raw_inputs))
    raw_steps = data.get("steps")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise _fail("steps", "the pipeline needs at least one [[steps]] table")
    steps = tuple(_parse_step(raw, k) for k, raw in enumerate(raw_steps))
    names = {s.step for s in steps}
    for inp in inputs:
        for step in inp.step_params:
            if step not in names:
                raise _fail(f"input {inp.name!r}.steps",
                            f"step {step!r} is not in the pipeline's steps {sorted(names)}")
    raw_gates = data.get("gates", [])
    if not isinstance(raw_gates, list):
        raise _fail("gates", "must be an array of tables ([[gates]])")
    gates = tuple(_parse_gate(raw, k, seen) for k, raw in enumerate(raw_gates))
    raw_out = data.get("outputs", {})
    if not isinstance(raw_out, dict):
        raise _fail("outputs", "must be a table")
    _unknown(raw_out, _OUTPUT_KEYS, "outputs")
    for key, value in raw_out.items():
        if not isinstance(value, bool):
            raise _fail(f"outputs.{key}", f"must be true or false, got {value!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail("description", f"must be a string, got {description!r}")
    return PipelineSpec(name=name, path=path, inputs=inputs, steps=steps, gates=gates,
                        outputs=OutputSpec(**raw_out), seed=seed, description=description)


def load_pipeline(path: str | Path) -> PipelineSpec:
    """Read and validate a pipeline file.

    Raises
    ------
    InputFileNotFoundError
        If the file is missing or unreadable.
    PipelineError
        If it is not TOML or not a valid pipeline (the message starts with the file name).
    """
    p = Path(path)
    data = load_toml(p, "pipeline file", PipelineError)
    try:
        return parse_pipeline(data, p)
    except PipelineError as err:
        raise PipelineError(f"{p}: {err}") from None


__all__ = ["load_pipeline", "parse_pipeline"]
