"""Identification of anchors, length offsets and friction from a logged run.

- :func:`identify` (a log path or a :class:`~cableid.io.Run`, and a robot path or
  :class:`~cableid.model.robot.Robot` -> :class:`IdentificationResult`; writes and prints
  nothing) and :func:`identify_files` (``cableid identify``: checks, identify, save, report) —
  :mod:`~cableid.identification.api`
- :mod:`~cableid.identification.plan` — the frozen :class:`FitPlan` built from the method, what
  the run carries and the robot: blocks, parameter groups, friction, starts, fusion
- :mod:`~cableid.identification.layout` — :class:`Layout`: named parameter groups in ``theta``
- :mod:`~cableid.identification.data` — streams aligned on the pose stamps;
  :mod:`~cableid.identification.smoothing` — Kalman/RTS smoother for velocity and acceleration
- :mod:`~cableid.identification.models` — kinematic, force and friction models (vectorised);
  :mod:`~cableid.identification.blocks` — whitened residual blocks built from them
- :mod:`~cableid.identification.offline` — robust, noise-weighted nonlinear least squares with
  covariance, and the offline executor; :mod:`~cableid.identification.recursive` — the
  recursive executor (:mod:`cableid.estimators` over a run)
- :mod:`~cableid.identification.friction` — friction from load cells (linear fit)
- :mod:`~cableid.identification.identifiability` — what a run determines
- :mod:`~cableid.identification.result`, :mod:`~cableid.identification.history` — results
- :mod:`~cableid.identification.report` — Markdown and estimate-history MCAP (figures:
  :mod:`cableid.plotting.identification`)

Names are imported on first use (``import cableid.identification`` is cheap, so the command
line checks its inputs before the numerical stack loads).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cableid.errors import MethodError
    from cableid.identification.api import check_run, identify, identify_files
    from cableid.identification.history import History
    from cableid.identification.identifiability import Identifiability
    from cableid.identification.layout import Layout
    from cableid.identification.plan import METHODS, Carries, FitPlan, check_method, make_plan
    from cableid.identification.result import IdentificationResult

_EXPORTS = {
    "METHODS": "cableid.identification.plan",
    "Carries": "cableid.identification.plan",
    "FitPlan": "cableid.identification.plan",
    "check_method": "cableid.identification.plan",
    "make_plan": "cableid.identification.plan",
    "History": "cableid.identification.history",
    "Identifiability": "cableid.identification.identifiability",
    "IdentificationResult": "cableid.identification.result",
    "Layout": "cableid.identification.layout",
    "MethodError": "cableid.errors",
    "check_run": "cableid.identification.api",
    "identify": "cableid.identification.api",
    "identify_files": "cableid.identification.api",
}


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'cableid.identification' has no attribute {name!r}") from None
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "METHODS",
    "Carries",
    "FitPlan",
    "History",
    "Identifiability",
    "IdentificationResult",
    "Layout",
    "MethodError",
    "check_method",
    "check_run",
    "identify",
    "identify_files",
    "make_plan",
]
