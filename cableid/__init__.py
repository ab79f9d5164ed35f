"""cableid — calibrate cable-driven parallel robots from logged runs, and prove the calibration
in closed-loop simulation.

The face for notebooks and scripts (nothing here writes a file or prints unless asked)::

    import cableid as ci

    robot = ci.load_robot("data/robots/thesis3_initial.toml")     # nominal robot file
    run = ci.read_run("data/logs/thesis3_excitation.mcap")          # a log -> arrays
    run.to_pandas()                                                 # ... -> DataFrame
    r = ci.identify(run, robot)                                     # or a log path
    r.to_pandas(); r.std; r.robot                                   # estimates, std, Robot
    r.save("calibrated.toml")                                       # only when asked
    sim = ci.simulate(plant=ci.load_robot("data/robots/thesis3_actual.toml"),
                      robot=r.robot, controller="pid", duration=2.0)
    sim.to_pandas(); sim.summary

The layers underneath, each a subpackage (see ``docs/DESIGN.md``):

- :mod:`cableid.model` — robot model, kinematics, tension distribution, workspace, friction
- :mod:`cableid.io` — every file: MCAP logs, robot files, topic maps, atomic output
- :mod:`cableid.estimators` — recursive estimators (RLS, gradient, Kalman, UKF), one interface
- :mod:`cableid.identification` — geometry and friction from runs, with covariance
- :mod:`cableid.simulation` — closed-loop simulator, controllers, synthetic runs
- :mod:`cableid.plotting` — every figure
- :mod:`cableid.pipeline` — batch pipelines and executors (process pool, Dask)
- :mod:`cableid.cli` — the ``cableid`` command line, a thin layer over this face

Names are loaded on first use, so ``import cableid`` is cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from cableid._version import __version__
from cableid.errors import (
    CableidError,
    CableNameError,
    IdentificationError,
    InputFileNotFoundError,
    LogError,
    MissingStreamError,
    NotIdentifiableError,
    NotMcapError,
    OutputPathError,
    PipelineError,
    RobotFileError,
    SimulationError,
    TopicMapError,
)

if TYPE_CHECKING:
    from cableid.identification import IdentificationResult, identify
    from cableid.io import Run, TopicMap, load_topic_map, read_run, write_run
    from cableid.io.robotfile import load_robot, save_robot
    from cableid.model.robot import Cable, Robot, StribeckFriction
    from cableid.pipeline import BatchResult, run_batch
    from cableid.simulation import SimulationResult, ValidationResult, simulate, validate

_EXPORTS = {
    # robots
    "Robot": "cableid.model.robot",
    "Cable": "cableid.model.robot",
    "StribeckFriction": "cableid.model.robot",
    "load_robot": "cableid.io.robotfile",
    "save_robot": "cableid.io.robotfile",
    # logs
    "Run": "cableid.io",
    "TopicMap": "cableid.io",
    "load_topic_map": "cableid.io",
    "read_run": "cableid.io",
    "write_run": "cableid.io",
    # identification
    "identify": "cableid.identification",
    "IdentificationResult": "cableid.identification",
    # simulation and validation
    "simulate": "cableid.simulation",
    "validate": "cableid.simulation",
    "SimulationResult": "cableid.simulation",
    "ValidationResult": "cableid.simulation",
    # batch
    "run_batch": "cableid.pipeline",
    "BatchResult": "cableid.pipeline",
}


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'cableid' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "BatchResult",
    "Cable",
    "CableNameError",
    "CableidError",
    "IdentificationError",
    "IdentificationResult",
    "InputFileNotFoundError",
    "LogError",
    "MissingStreamError",
    "NotIdentifiableError",
    "NotMcapError",
    "OutputPathError",
    "PipelineError",
    "Robot",
    "RobotFileError",
    "Run",
    "SimulationError",
    "SimulationResult",
    "StribeckFriction",
    "TopicMap",
    "TopicMapError",
    "ValidationResult",
    "__version__",
    "identify",
    "load_robot",
    "load_topic_map",
    "read_run",
    "run_batch",
    "save_robot",
    "simulate",
    "validate",
    "write_run",
]
