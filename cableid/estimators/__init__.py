"""Recursive parameter estimators behind one interface (STYLE.md §4).

The linear estimators solve the parametric model ``z_k = Theta^T phi_k + noise`` where

- ``phi_k`` is the regressor, shape (p,);
- ``Theta`` is the parameter vector (p,) for a scalar output, or a matrix (p, m) when m outputs
  share one regressor — the thesis' arrangement for anchors (``theta_1`` = x coordinates,
  ``theta_2`` = y coordinates, one ``phi`` built from tension ratios);
- ``z_k`` is a scalar or a vector (m,).

Interface (:class:`~cableid.estimators.base.RecursiveEstimator`): hyperparameters in
``__init__``; ``reset`` sets the initial estimate and covariance; ``update`` takes one sample;
``fit`` runs a whole run and gives the same estimate, history, ``P_`` and noise variance as
looping ``update``; learned state lives in trailing-underscore attributes ``theta_``, ``P_``,
``n_updates_``, ``history_``, with ``noise_var_``, ``cov_``, ``std_`` for the uncertainty.

Modules, one per family:

- :mod:`~cableid.estimators.base` — the interface, the pure step functions
  (:func:`rls_step`, :func:`gradient_step`, :func:`kalman_rw_step`), the engine choice
  (:func:`use_engine`);
- :mod:`~cableid.estimators.rls` — :class:`RLS`, :class:`ContinuousRLS`;
- :mod:`~cableid.estimators.gradient` — :class:`NormalisedGradient`;
- :mod:`~cableid.estimators.kalman` — :class:`KalmanRW` (``update`` through filterpy);
- :mod:`~cableid.estimators.ukf` — :class:`KinematicUKF` (filterpy's unscented filter on the
  nonlinear kinematic model);
- behind ``fit``: :mod:`~cableid.estimators._compiled` (numba kernels, O(p^2) per sample, no
  (N, p, p) temporaries, several million samples/s for p <= 12) and
  :mod:`~cableid.estimators._numpy` (vectorised over chunks: the information form for RLS, a
  pairwise scan for the gradient law, a square-root block fold for the Kalman filter). The
  numpy paths serve when numba is missing and, with the default engine ``"auto"``, short runs
  while numba is not yet imported (its start-up costs about a second). Both are tested against
  looping ``update`` and against each other.

Covariance. ``P_`` is the estimator's own matrix; ``cov_`` scales it by the noise variance
estimated from the (normalised) prediction errors, so that for ``forgetting = 1`` it is the
least-squares covariance of the estimate: column j of ``Theta`` has covariance
``noise_var_[j] * P_``.
"""

from __future__ import annotations

from typing import Any

from cableid.errors import EstimatorInputError
from cableid.estimators.base import (
    RecursiveEstimator,
    get_engine,
    gradient_step,
    kalman_rw_step,
    rls_step,
    set_engine,
    use_engine,
)
from cableid.estimators.gradient import NormalisedGradient
from cableid.estimators.kalman import KalmanRW
from cableid.estimators.rls import RLS, ContinuousRLS
from cableid.estimators.ukf import KinematicUKF

ESTIMATORS: dict[str, type[RecursiveEstimator]] = {
    "rls": RLS,
    "crls": ContinuousRLS,
    "gradient": NormalisedGradient,
    "kalman": KalmanRW,
    "ukf": KinematicUKF,
}
"""Registry of the estimators by short name."""


def make_estimator(name: str, **params: Any) -> RecursiveEstimator:
    """Construct an estimator by short name (``rls``, ``crls``, ``gradient``, ``kalman``,
    ``ukf``) with its hyperparameters."""
    try:
        cls = ESTIMATORS[name]
    except KeyError:
        raise EstimatorInputError(
            f"unknown estimator {name!r}; expected one of {sorted(ESTIMATORS)}"
        ) from None
    return cls(**params)


__all__ = [
    "ESTIMATORS",
    "RLS",
    "ContinuousRLS",
    "EstimatorInputError",
    "KalmanRW",
    "KinematicUKF",
    "NormalisedGradient",
    "RecursiveEstimator",
    "get_engine",
    "gradient_step",
    "kalman_rw_step",
    "make_estimator",
    "rls_step",
    "set_engine",
    "use_engine",
]
