"""The executor of a recursive :class:`~cableid.identification.plan.FitPlan`: one of the
estimators of :mod:`cableid.estimators` run over the whole run.

* ``blocks == ("kinematic",)`` (the run has encoder lengths): ``rls``, ``gradient``,
  ``kalman`` on the squared kinematic model per cable
  (:func:`cableid.model.parametric.squared_length_regressor`, unknowns ``[a_i, o_i, c_i]``);
  ``ukf``: :class:`~cableid.estimators.KinematicUKF` on decimated camera samples, two passes
  (the second from the first's estimate);
* ``blocks == ("force",)`` (tensions only): the normalised force balance
  (:func:`cableid.model.parametric.force_balance_regressor`), one estimator sharing ``phi``
  across the d coordinates (the thesis' arrangement), cable lengths from the current anchors.

Camera glitches flagged by the smoother are left out (these estimators have no robust loss).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cableid.estimators import KinematicUKF, RecursiveEstimator, make_estimator
from cableid.identification.data import AlignedData
from cableid.identification.history import History
from cableid.identification.layout import Layout
from cableid.identification.plan import FitPlan
from cableid.identification.result import Estimate
from cableid.model.kinematics import unit_vectors_and_lengths
from cableid.model.parametric import force_balance_regressor, squared_length_regressor
from cableid.model.robot import Robot

UKF_MAX_STEPS = 1000
"""The UKF runs on at most this many (evenly decimated) camera samples."""

HISTORY_POINTS = 200
"""Rows kept in the estimate history of a recursive run."""


def _hyperparameters(estimator: str, dt: float, noise_var: float) -> dict[str, Any]:
    """Hyperparameters of the linear estimators as ``identify`` runs them."""
    if estimator == "rls":
        return {"forgetting": 1.0, "p0": 1e6}
    if estimator == "gradient":
        return {"gamma": 6.0, "alpha": 1.0, "dt": dt}
    return {"q": 0.0, "r": max(noise_var, 1e-18), "p0": 1e6, "block": 50}  # kalman


def _linear(estimator: str, dt: float, noise_var: float) -> RecursiveEstimator:
    return make_estimator(estimator, **_hyperparameters(estimator, dt, noise_var))


def _thin(t: np.ndarray, hist: np.ndarray, layout: Layout) -> History:
    k = np.unique(np.linspace(0, t.shape[0] - 1, min(HISTORY_POINTS, t.shape[0])).astype(int))
    return History(t=t[k], theta=hist[k], std=np.full(hist[k].shape, np.nan),
                   names=layout.names, units=layout.units)


def fit_recursive(plan: FitPlan, data: AlignedData, robot: Robot) -> Estimate:
    """Carry out a recursive plan on the aligned run ``data`` of ``robot`` (the nominal one).

    Returns
    -------
    Estimate
        Estimate, covariance (the estimator's own, scaled by its noise estimate; the
        information is its pseudo-inverse) and the estimate history (thinned to
        :data:`HISTORY_POINTS` rows).
    """
    if plan.blocks == ("kinematic",):
        theta, cov, t, hist = (_ukf if plan.estimator == "ukf" else _squared_lengths)(
            plan, data, robot)
    else:
        theta, cov, t, hist = _force_balance(plan, data, robot)
    return Estimate(theta=theta, cov=cov, info=np.linalg.pinv(cov, hermitian=True),
                    layout=plan.layout, estimator=plan.estimator,
                    history=_thin(t, hist, plan.layout))


Fit = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _length_samples(data: AlignedData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    assert data.encoder is not None  # the plan has lengths
    ok = ~data.smooth.outlier & data.encoder_ok
    return data.t[ok], data.pose[ok], data.encoder[ok]


def _ukf(plan: FitPlan, data: AlignedData, robot: Robot) -> Fit:
    t, p, e = _length_samples(data)
    step = max(1, int(np.ceil(t.shape[0] / UKF_MAX_STEPS)))
    t, p, e = t[::step], p[::step], e[::step]
    sp = max(data.smooth.noise, 1e-6)
    ukf = KinematicUKF(robot.n_cables, robot.dimension, sigma_p=sp, sigma_e=sp / 20, p0=0.25)
    ukf.reset(plan.layout.pack(anchors=robot.anchors, offsets=robot.length_offsets))
    ukf.fit(p, e)
    # a second pass from the first pass's estimate: with encoders this precise, the first
    # updates linearise far from the truth and leave the filter overconfident
    ukf.reset(ukf.theta_, 0.01)
    ukf.fit(p, e)
    assert ukf.history_ is not None
    return ukf.theta_, ukf.cov_, t, ukf.history_


def _squared_lengths(plan: FitPlan, data: AlignedData, robot: Robot) -> Fit:
    t, p, e = _length_samples(data)
    layout, d = plan.layout, robot.dimension
    dt = float(np.median(np.diff(data.t)))
    P = layout.size
    theta = np.zeros(P)
    cov = np.zeros((P, P))
    hist = np.zeros((t.shape[0], P))
    anchors, offsets = layout.slice("anchors"), layout.slice("offsets")
    for i in range(robot.n_cables):
        H, y = squared_length_regressor(e[:, i], p)
        a0, o0 = robot.anchors[i], robot.length_offsets[i]
        x0 = np.concatenate([a0, [o0, o0 * o0 - a0 @ a0]])
        # noise of y = |p|^2 - e^2 is about 2 l sigma_p
        nv = (2 * float(np.mean(e[:, i] + o0)) * data.smooth.noise) ** 2
        lin = _linear(plan.estimator, dt, nv).reset(x0)
        lin.fit(H, y)
        assert lin.history_ is not None
        idx = [*range(anchors.start + i * d, anchors.start + (i + 1) * d), offsets.start + i]
        theta[idx] = lin.theta_[: d + 1]
        cov[np.ix_(idx, idx)] = np.asarray(lin.cov_)[: d + 1, : d + 1]
        hist[:, idx] = lin.history_[:, : d + 1]
    return theta, cov, t, hist


def _force_balance(plan: FitPlan, data: AlignedData, robot: Robot) -> Fit:
    assert data.tension is not None  # the plan has tensions
    ok = ~data.smooth.outlier & data.force_ok
    t, p, acc, tau = data.t[ok], data.smooth.p[ok], data.smooth.a[ok], data.tension[ok]
    n, d = robot.n_cables, robot.dimension
    dt = float(np.median(np.diff(data.t)))
    anchors = robot.anchors.copy()
    est: RecursiveEstimator | None = None
    for _ in range(3):
        _, lengths = unit_vectors_and_lengths(anchors, p)
        W, Z = force_balance_regressor(tau, lengths, p, acc, robot.mass, robot.gravity)
        est = _linear(plan.estimator, dt, 1e-6).reset(robot.anchors.copy())
        est.fit(W, Z)
        anchors = np.asarray(est.theta_)
    assert est is not None and est.history_ is not None
    cov_cols = np.asarray(est.cov_)  # (d, n, n): one per coordinate
    P = plan.layout.size
    cov = np.zeros((P, P))
    for j in range(d):
        idx = [i * d + j for i in range(n)]
        cov[np.ix_(idx, idx)] = cov_cols[j]
    hist = np.asarray(est.history_).reshape(t.shape[0], n * d)
    return anchors.reshape(-1), cov, t, hist


__all__ = ["HISTORY_POINTS", "UKF_MAX_STEPS", "fit_recursive"]
