"""Identification of anchors, length offsets and friction from a logged run.

- :func:`identify` / :func:`identify_files` - the public entry points (``cableid identify``)
- :mod:`~cableid.identification.models` - kinematic, force and friction models (vectorised)
- :mod:`~cableid.identification.smoothing` - Kalman/RTS smoother for platform velocity and
  acceleration
- :mod:`~cableid.identification.offline` - robust, noise-weighted nonlinear least squares with
  covariance; linear friction fit
- :mod:`~cableid.identification.recursive` - recursive estimators run over a run, and the UKF
- :mod:`~cableid.identification.identifiability` - what a run determines
- :mod:`~cableid.identification.result` - :class:`IdentificationResult`
- :mod:`~cableid.identification.report` - PNG plots, Markdown, estimate-history MCAP
"""

from cableid.identification.api import (
    METHODS,
    MethodError,
    check_method,
    identify,
    identify_files,
    resolve_method,
)
from cableid.identification.identifiability import Identifiability
from cableid.identification.result import History, IdentificationResult

__all__ = [
    "METHODS",
    "History",
    "Identifiability",
    "IdentificationResult",
    "MethodError",
    "check_method",
    "identify",
    "identify_files",
    "resolve_method",
]
