"""Recursive least squares: discrete (:class:`RLS`) and continuous-time (:class:`ContinuousRLS`)."""

from __future__ import annotations

import math

import numpy as np

from cableid.errors import EstimatorInputError
from cableid.estimators import _numpy
from cableid.estimators.base import Array, RecursiveEstimator, kernel, loop_state, rls_step


class RLS(RecursiveEstimator):
    """Discrete recursive least squares with forgetting factor and normalisation.

    Minimises ``sum_k forgetting^(N-k) (z_k - Theta^T phi_k)^2 / m_k^2`` with
    ``m_k^2 = 1 + normalise * phi_k^T phi_k`` (thesis eq. 3.17, 3.24-3.25 in discrete time).

    Parameters
    ----------
    forgetting : float
        Forgetting factor in (0, 1]; 1 keeps all data (then ``cov_`` is the LS covariance).
    p0 : float
        Initial covariance scale when ``reset`` gets no ``P0``.
    normalise : float
        ``alpha >= 0`` of the normalising signal; 0 gives plain RLS.
    """

    _param_names: tuple[str, ...] = ("forgetting", "p0", "normalise")

    def __init__(self, forgetting: float = 1.0, p0: float = 1e6, normalise: float = 0.0):
        if not 0.0 < forgetting <= 1.0:
            raise EstimatorInputError(f"forgetting must be in (0, 1], got {forgetting}")
        if p0 <= 0:
            raise EstimatorInputError(f"p0 must be positive, got {p0}")
        if normalise < 0:
            raise EstimatorInputError(f"normalise must be >= 0, got {normalise}")
        self.forgetting = forgetting
        self.p0 = p0
        self.normalise = normalise

    def _weights(self, Phi: Array) -> Array:
        return 1.0 / (1.0 + self.normalise * np.einsum("np,np->n", Phi, Phi))

    def _lam_c(self, phi: Array) -> tuple[float, float]:
        return self.forgetting, 1.0 / (1.0 + self.normalise * float(phi @ phi))

    def update(self, phi: Array, z: Array | float) -> RLS:
        phi, z = self._check(phi, np.asarray(z))
        lam, c = self._lam_c(phi)
        self.theta_, self.P_, err, denom = rls_step(self.theta_, self.P_, phi, z, lam, c)
        # a-priori error / (lam/c + phi'P phi) * (lam/c): the exact LS cost increment / c
        self._sse = lam * self._sse + np.square(err) * (lam / denom)
        self._neff = lam * self._neff + 1.0
        self.n_updates_ += 1
        return self

    def _sample_lam_c(self, Phi: Array) -> tuple[float, Array]:
        return self.forgetting, self._weights(Phi)

    def _gain(self) -> float:
        return 1.0

    def fit(self, Phi: Array, Z: Array, *, every: int = 1) -> RLS:
        """Run over a whole run (same answer as looping ``update``); ``every`` as in
        :meth:`RecursiveEstimator.fit`.

        Compiled (numba): the covariance-form recursion of :func:`rls_step`, O(p^2) per sample.
        Without numba: the information form, vectorised in chunks
        (:func:`cableid.estimators._numpy.rls_fit`).
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        N = Phi.shape[0]
        loop = kernel("rls_loop", N)
        thT, P, Zm, sse = loop_state(self, Z)
        if loop is None:
            if N == 0:
                self.history_ = np.empty((0, *self.theta_.shape))
                return self
            lam, c = self._sample_lam_c(Phi)
            theta, P, sse, neff, hist = _numpy.rls_fit(
                np.reshape(self.theta_, (Phi.shape[1], -1)), self.P_, sse, self._neff, Phi,
                Zm, lam, c, every)
            self._finish(theta.T, P, sse, hist, N)
            self._neff = neff
            return self
        hist = np.empty((N // every, Phi.shape[1], thT.shape[0]))
        neff = loop(np.ascontiguousarray(Phi), Zm, thT, P, sse, float(self._neff),
                    float(self.forgetting), float(self.normalise), float(self._gain()), every,
                    hist)
        self._finish(thT, P, sse, hist, N)
        self._neff = float(neff)
        return self


class ContinuousRLS(RLS):
    """Continuous-time RLS with forgetting (thesis eq. 3.22-3.25), integrated exactly.

    ``theta_dot = P eps phi``, ``P_dot = beta P - P phi phi^T P / m^2``,
    ``eps = (z - theta^T phi)/m^2``, ``m^2 = 1 + alpha phi^T phi``. (The thesis prints
    ``P_dot = beta P - P phi^T P``; the ``phi phi^T / m^2`` is Ioannou & Fidan's.) In information
    form ``S = P^-1`` the equations are linear, ``S_dot = -beta S + phi phi^T/m^2``; with
    ``phi`` and ``z`` held over a step ``dt`` they integrate exactly to an :class:`RLS` step with
    forgetting ``exp(-beta dt)`` and weight ``(1 - exp(-beta dt))/(beta m^2)``.

    Parameters
    ----------
    beta : float
        Forgetting rate [1/s], >= 0 (thesis: 1).
    alpha : float
        Normalisation constant, >= 0.
    dt : float
        Sample period [s].
    p0 : float
        Initial covariance scale.
    """

    _param_names = ("beta", "alpha", "dt", "p0")

    def __init__(self, beta: float = 1.0, alpha: float = 0.0, dt: float = 1e-3, p0: float = 1e3):
        if beta < 0:
            raise EstimatorInputError(f"beta must be >= 0, got {beta}")
        if dt <= 0:
            raise EstimatorInputError(f"dt must be positive, got {dt}")
        super().__init__(forgetting=math.exp(-beta * dt), p0=p0, normalise=alpha)
        self.beta = beta
        self.alpha = alpha
        self.dt = dt

    def _gain(self) -> float:
        return self.dt if self.beta == 0 else -math.expm1(-self.beta * self.dt) / self.beta

    def _lam_c(self, phi: Array) -> tuple[float, float]:
        lam, c = super()._lam_c(phi)
        return lam, c * self._gain()

    def _sample_lam_c(self, Phi: Array) -> tuple[float, Array]:
        return self.forgetting, self._weights(Phi) * self._gain()


__all__ = ["RLS", "ContinuousRLS"]
