"""Unscented Kalman filter on anchors and length offsets with the nonlinear kinematic model
(:class:`KinematicUKF`), through filterpy's ``UnscentedKalmanFilter`` (Merwe sigma points).

It follows the interface of :class:`~cableid.estimators.base.RecursiveEstimator` with the
regressor ``phi`` the platform position ``p`` (d,) and the measurement ``z`` the encoder
lengths (n,); the parameter vector is ``theta = [anchors (n*d, cable-major), offsets (n)]`` and
the measurement model ``z_i = |a_i - p| - o_i`` with noise covariance
:func:`~cableid.model.kinematics.length_covariance` (camera noise along the cables, encoder
noise in every cable). There is no compiled path: ``fit`` loops ``update``.
"""

from __future__ import annotations

import numpy as np

from cableid.errors import EstimatorInputError
from cableid.estimators.base import Array, RecursiveEstimator
from cableid.model.kinematics import length_covariance, unit_vectors


class KinematicUKF(RecursiveEstimator):
    """Unscented Kalman filter on anchors and offsets with the kinematic measurement model.

    Parameters
    ----------
    n_cables, dimension : int
    sigma_p : float
        Camera noise per axis [m].
    sigma_e : float
        Encoder noise [m].
    q : float
        Random-walk variance of every parameter per step [m^2] (0: constant parameters).
    p0 : float
        Initial variance of every parameter [m^2] when ``reset`` gets no ``P0``.
    alpha : float
        Spread of the sigma points (Merwe).

    Notes
    -----
    The measurement noise is given (``sigma_p``, ``sigma_e``), so ``cov_`` is ``P_`` itself and
    ``noise_var_`` is NaN (nothing is estimated).
    """

    _param_names = ("n_cables", "dimension", "sigma_p", "sigma_e", "q", "p0", "alpha")

    def __init__(self, n_cables: int, dimension: int, sigma_p: float = 1e-3,
                 sigma_e: float = 2e-5, q: float = 0.0, p0: float = 1.0,
                 alpha: float = 1.0) -> None:
        if sigma_p <= 0 or sigma_e <= 0 or p0 <= 0 or q < 0:
            raise EstimatorInputError(
                "need sigma_p, sigma_e, p0 > 0 and q >= 0; got "
                f"sigma_p={sigma_p}, sigma_e={sigma_e}, p0={p0}, q={q}"
            )
        self.n_cables = n_cables
        self.dimension = dimension
        self.sigma_p = sigma_p
        self.sigma_e = sigma_e
        self.q = q
        self.p0 = p0
        self.alpha = alpha

    def _shapes(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        return (self.dimension,), (self.n_cables,)

    def _hx(self, x: Array, p: Array) -> Array:
        n, d = self.n_cables, self.dimension
        a = x[: n * d].reshape(n, d)
        return np.linalg.norm(a - p, axis=1) - x[n * d :]

    def reset(self, theta0: Array, P0: Array | float | None = None) -> KinematicUKF:
        """Initial ``theta0`` = [anchors (n*d), offsets (n)] and covariance ``P0``."""
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        theta = np.array(theta0, dtype=float)
        size = self.n_cables * (self.dimension + 1)
        if theta.shape != (size,):
            raise EstimatorInputError(
                f"theta0 must have shape ({size},) (anchors and offsets of {self.n_cables} "
                f"cables), got {theta.shape}"
            )
        pts = MerweScaledSigmaPoints(size, alpha=self.alpha, beta=2.0, kappa=0.0)
        ukf = UnscentedKalmanFilter(dim_x=size, dim_z=self.n_cables, dt=1.0, hx=self._hx,
                                    fx=lambda x, dt: x, points=pts)
        ukf.x = theta.copy()
        ukf.P = self._initial_cov(size, P0)
        ukf.Q = self.q * np.eye(size)
        self._ukf = ukf
        self.theta_ = ukf.x.copy()
        self.P_ = ukf.P.copy()
        self.n_updates_ = 0
        self.history_ = None
        return self

    def update(self, phi: Array, z: Array | float) -> KinematicUKF:
        """One camera sample ``phi = p`` (d,) with encoder lengths ``z`` (n,)."""
        p, lengths = self._check(phi, np.asarray(z))
        n, d = self.n_cables, self.dimension
        u = unit_vectors(self._ukf.x[: n * d].reshape(n, d), p[None])
        R = length_covariance(u, self.sigma_p, self.sigma_e)[0]
        self._ukf.predict()
        self._ukf.update(lengths, R=R, p=p)
        self.theta_ = self._ukf.x.copy()
        self.P_ = self._ukf.P.copy()
        self.n_updates_ += 1
        return self

    @property
    def noise_var_(self) -> Array:
        """NaN: the measurement noise is given, not estimated."""
        return np.full((), np.nan)

    def _cov_scale(self) -> Array:
        return np.ones(())


__all__ = ["KinematicUKF"]
