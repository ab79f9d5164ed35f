"""cableid — calibrate cable-driven parallel robots from logged runs.

The package is laid out by concept:

- :mod:`cableid.model.robot` — robot model and TOML robot files
- :mod:`cableid.model.kinematics` — cable vectors, lengths, structure matrix
- :mod:`cableid.model.tension` — tension distribution (homogeneous solutions, QP, closed form)
- :mod:`cableid.model.workspace` — wrench-feasible workspace
- :mod:`cableid.model.friction` — winch friction models
- :mod:`cableid.io` — MCAP log reading and writing
- :mod:`cableid.estimators` — recursive estimators (RLS, gradient, Kalman, UKF)
- :mod:`cableid.identification` — anchors, length offsets and friction from runs
- :mod:`cableid.simulation.controllers` — PID, PDA, SMSatA, backstepping
- :mod:`cableid.simulation` — closed-loop simulator
- :mod:`cableid.pipeline` — batch pipelines and executors
- :mod:`cableid.cli` — the ``cableid`` command line
"""

from importlib.metadata import PackageNotFoundError, version

from cableid.errors import CableidError

try:
    __version__ = version("cableid")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["CableidError", "__version__"]
