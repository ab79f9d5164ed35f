"""The normalised gradient law (:class:`NormalisedGradient`)."""

from __future__ import annotations

import numpy as np

from cableid.errors import EstimatorInputError
from cableid.estimators import _numpy
from cableid.estimators.base import Array, RecursiveEstimator, gradient_step, kernel, loop_state


class NormalisedGradient(RecursiveEstimator):
    """Normalised gradient law (thesis eq. 3.26-3.30), Euler-integrated at ``dt``.

    ``theta_dot = Gamma eps phi``, ``eps = (z - theta^T phi)/m_s^2``,
    ``m_s^2 = 1 + alpha phi^T phi``.

    The law has no covariance of its own; ``P_`` is the covariance matrix a least-squares fit of
    the same data would have (``(P0^-1 + sum phi phi^T/m^2)^-1``), so ``std_`` is a lower bound
    on the gradient estimate's error, reached once it has converged.

    Parameters
    ----------
    gamma : float or ndarray (p, p)
        Adaptive gain (thesis: 6).
    alpha : float
        Normalisation constant.
    dt : float
        Sample period [s].
    p0 : float
        Initial scale of ``P_`` (the prior of the least-squares covariance).
    """

    _param_names = ("gamma", "alpha", "dt", "p0")

    def __init__(
        self, gamma: float | Array = 6.0, alpha: float = 0.0, dt: float = 1e-3, p0: float = 1e6
    ):
        g = np.asarray(gamma, dtype=float)
        if g.ndim == 0 and g <= 0:
            raise EstimatorInputError(f"gamma must be positive, got {gamma}")
        if dt <= 0:
            raise EstimatorInputError(f"dt must be positive, got {dt}")
        self.gamma = gamma
        self.alpha = alpha
        self.dt = dt
        self.p0 = p0

    def update(self, phi: Array, z: Array | float) -> NormalisedGradient:
        phi, z = self._check(phi, np.asarray(z))
        ms2 = 1.0 + self.alpha * float(phi @ phi)
        # LS covariance of the data seen, and residual statistics for noise_var_
        self._info_update(phi, ms2)
        self.theta_, err = gradient_step(self.theta_, phi, z, self.gamma, self.alpha, self.dt)
        self._sse = self._sse + np.square(err) / ms2
        self._neff += 1.0
        self.n_updates_ += 1
        return self

    def _info_update(self, phi: Array, ms2: float) -> None:
        Pphi = self.P_ @ phi
        self.P_ = self.P_ - np.outer(Pphi, Pphi) / (ms2 + float(phi @ Pphi))

    def fit(self, Phi: Array, Z: Array, *, every: int = 1) -> NormalisedGradient:
        """Run over a whole run (same answer as looping ``update``); ``every`` as in
        :meth:`RecursiveEstimator.fit`.

        Compiled (numba): the Euler recursion of :func:`gradient_step`, O(p m) per sample (plus
        O(p^2) for the information sum behind ``P_``). Without numba: a pairwise scan of the
        affine recursion in chunks (:func:`cableid.estimators._numpy.gradient_fit`).
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        N, p = Phi.shape
        loop = kernel("gradient_loop", N)
        g = np.asarray(self.gamma, dtype=float)
        thT, _, Zm, sse = loop_state(self, Z)
        if loop is None:
            if N == 0:
                self.history_ = np.empty((0, *self.theta_.shape))
                return self
            G = g * np.eye(p) if g.ndim == 0 else g
            theta, P, dsse, hist = _numpy.gradient_fit(
                np.reshape(self.theta_, (p, -1)), self.P_, Phi, Zm, G, self.alpha, self.dt,
                every)
            self._finish(theta.T, P, sse + dsse, hist, N)
            self._neff += N
            return self
        scalar = g.ndim == 0
        GT = np.ascontiguousarray(np.eye(p) if scalar else g.T)
        S = np.zeros((p, p))
        hist = np.empty((N // every, p, thT.shape[0]))
        loop(np.ascontiguousarray(Phi), Zm, thT, GT, float(g) if scalar else 0.0, scalar,
             float(self.alpha), float(self.dt), S, sse, every, hist)
        P = np.linalg.inv(np.linalg.inv(self.P_) + 0.5 * (S + S.T))
        self._finish(thT, P, sse, hist, N)
        self._neff += N
        return self


__all__ = ["NormalisedGradient"]
