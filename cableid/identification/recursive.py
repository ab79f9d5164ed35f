"""Recursive estimators of :mod:`cableid.estimators` run over a whole run.

:func:`run_recursive` runs one of ``rls``, ``gradient``, ``kalman`` (the linear estimators of
:mod:`cableid.estimators`) or ``ukf`` over a run:

* with encoder lengths, the squared kinematic model per cable
  (:func:`cableid.model.parametric.squared_length_regressor`, unknowns ``[a_i, o_i, c_i]``);
* with tensions only, the normalised force balance
  (:func:`cableid.model.parametric.force_balance_regressor`), one estimator sharing ``phi``
  across the d coordinates (the thesis' arrangement), cable lengths from the current anchors;
* ``ukf``: :class:`~cableid.estimators.KinematicUKF` on decimated camera samples, two passes
  (the second from the first's estimate).

Camera glitches flagged by the smoother are left out (these estimators have no robust loss).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cableid.errors import IdentificationError
from cableid.estimators import RLS, KalmanRW, KinematicUKF, NormalisedGradient
from cableid.identification.data import AlignedData
from cableid.identification.models import Layout, cable_units
from cableid.identification.result import History
from cableid.model.robot import Robot

UKF_MAX_STEPS = 1000
"""The UKF runs on at most this many (evenly decimated) camera samples."""

HISTORY_POINTS = 200
"""Rows kept in the estimate history of a recursive run."""


@dataclass(frozen=True)
class RecursiveFit:
    """Final estimate of a recursive run with its covariance, layout and history."""

    theta: np.ndarray
    cov: np.ndarray
    layout: Layout
    history: History


def _thin(t: np.ndarray, hist: np.ndarray, std: np.ndarray | None, names: tuple[str, ...]
          ) -> History:
    k = np.unique(np.linspace(0, t.shape[0] - 1, min(HISTORY_POINTS, t.shape[0])).astype(int))
    s = np.full(hist[k].shape, np.nan) if std is None else std[k]
    return History(t=t[k], theta=hist[k], std=s, names=names)


def _make(method: str, dt: float, noise_var: float) -> Any:
    if method == "rls":
        return RLS(forgetting=1.0, p0=1e6)
    if method == "gradient":
        return NormalisedGradient(gamma=6.0, alpha=1.0, dt=dt)
    if method == "kalman":
        return KalmanRW(q=0.0, r=max(noise_var, 1e-18), p0=1e6, block=50)
    raise IdentificationError(f"no recursive estimator called {method!r}")


def run_recursive(method: str, data: AlignedData, robot: Robot) -> RecursiveFit:
    """Run ``method`` (``rls``, ``gradient``, ``kalman``, ``ukf``) over the aligned run.

    Returns
    -------
    RecursiveFit
        Estimate, covariance (the estimator's own, scaled by its noise estimate), layout and
        estimate history (thinned to :data:`HISTORY_POINTS` rows).
    """
    n, d = robot.n_cables, robot.dimension
    dt = float(np.median(np.diff(data.t)))
    good = ~data.smooth.outlier
    if method == "ukf" or data.has_lengths:
        assert data.encoder is not None
        ok = good & data.encoder_ok
        t, p, e = data.t[ok], data.pose[ok], data.encoder[ok]
        layout = Layout(robot.cable_names, d, offsets=True)
        names = layout.names
        if method == "ukf":
            step = max(1, int(np.ceil(t.shape[0] / UKF_MAX_STEPS)))
            t, p, e = t[::step], p[::step], e[::step]
            sp = max(data.smooth.noise, 1e-6)
            ukf = KinematicUKF(n, d, sigma_p=sp, sigma_e=sp / 20,
                               p0=0.25)
            ukf.reset(layout.pack(robot.anchors, robot.length_offsets))
            ukf.fit(p, e)
            # a second pass from the first pass's estimate: with encoders this precise, the
            # first updates linearise far from the truth and leave the filter overconfident
            ukf.reset(ukf.theta_, 0.01)
            ukf.fit(p, e)
            assert ukf.history_ is not None
            return RecursiveFit(theta=ukf.theta_, cov=ukf.cov_, layout=layout,
                                history=_thin(t, ukf.history_, None, names))
        from cableid.model.parametric import squared_length_regressor

        P = layout.size
        theta = np.zeros(P)
        cov = np.zeros((P, P))
        hist = np.zeros((t.shape[0], P))
        for i in range(n):
            H, y = squared_length_regressor(e[:, i], p)
            a0, o0 = robot.anchors[i], robot.length_offsets[i]
            x0 = np.concatenate([a0, [o0, o0 * o0 - a0 @ a0]])
            # noise of y = |p|^2 - e^2 is about 2 l sigma_p
            nv = (2 * float(np.mean(e[:, i] + o0)) * data.smooth.noise) ** 2
            lin = _make(method, dt, nv).reset(x0)
            lin.fit(H, y)
            idx = list(range(i * d, (i + 1) * d)) + [layout.n_anchor + i]
            theta[idx] = lin.theta_[: d + 1]
            cov[np.ix_(idx, idx)] = np.asarray(lin.cov_)[: d + 1, : d + 1]
            hist[:, idx] = lin.history_[:, : d + 1]
        return RecursiveFit(theta=theta, cov=cov, layout=layout,
                            history=_thin(t, hist, None, names))
    # tensions only: normalised force balance, lengths from the current anchors
    from cableid.model.parametric import force_balance_regressor

    assert data.tension is not None
    ok = good & data.force_ok
    t, p, acc, tau = data.t[ok], data.smooth.p[ok], data.smooth.a[ok], data.tension[ok]
    layout = Layout(robot.cable_names, d, offsets=False)
    anchors = robot.anchors.copy()
    est: Any = None
    for _ in range(3):
        _, lengths = cable_units(anchors, p)
        W, Z = force_balance_regressor(tau, lengths, p, acc, robot.mass, robot.gravity)
        est = _make(method, dt, 1e-6).reset(robot.anchors.copy())
        est.fit(W, Z)
        anchors = np.asarray(est.theta_)
    cov_cols = np.asarray(est.cov_)  # (d, n, n): one per coordinate
    P = layout.size
    cov = np.zeros((P, P))
    for j in range(d):
        idx = [i * d + j for i in range(n)]
        cov[np.ix_(idx, idx)] = cov_cols[j]
    hist = np.asarray(est.history_).reshape(t.shape[0], n * d)
    return RecursiveFit(theta=anchors.reshape(-1), cov=cov, layout=layout,
                        history=_thin(t, hist, None, layout.names))


__all__ = ["HISTORY_POINTS", "UKF_MAX_STEPS", "RecursiveFit", "run_recursive"]
