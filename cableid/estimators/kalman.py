"""Kalman filter on random-walk parameters (:class:`KalmanRW`), with ``update`` through
filterpy's ``KalmanFilter`` (our adapter: filterpy's public mutable matrices stay inside)."""

from __future__ import annotations

import numpy as np

from cableid.errors import EstimatorInputError
from cableid.estimators import _numpy
from cableid.estimators.base import Array, RecursiveEstimator, kernel, loop_state


class KalmanRW(RecursiveEstimator):
    """Kalman filter on random-walk parameters, through ``filterpy.kalman.KalmanFilter``.

    Model: ``theta_{k+1} = theta_k + w`` (``Q = q I``), ``z_k = theta_k^T phi_k + v`` (``R = r``),
    each of the m output columns an independent filter with the same ``P`` (the outputs share
    ``phi``). ``P_`` is the filter's posterior covariance for measurement noise ``r``; ``cov_``
    is ``P_`` when ``r`` is known (``estimate_noise = False``) and ``P_`` rescaled by
    ``noise_var_ / r`` (the normalised innovations' estimate of the noise variance) otherwise.

    Parameters
    ----------
    q : float
        Process noise variance per step (0: constant parameters, equals RLS with ``P0``).
    r : float
        Measurement noise variance.
    p0 : float
        Initial covariance scale.
    block : int
        1: one predict/update per sample. ``block > 1``: the samples of each block of that many
        are folded into one update (exact when the parameters are constant over a block; process
        noise ``q * block`` is added before each block; every sample of a block gets the
        block-end estimate in ``history_``).
    estimate_noise : bool
        Scale ``cov_`` by the innovation-based noise estimate instead of ``r``.
    """

    _param_names = ("q", "r", "p0", "block", "estimate_noise")

    def __init__(
        self, q: float = 0.0, r: float = 1.0, p0: float = 1e6, block: int = 1,
        estimate_noise: bool = True,
    ):
        if q < 0 or r <= 0 or p0 <= 0:
            raise EstimatorInputError(f"need q >= 0, r > 0, p0 > 0; got q={q}, r={r}, p0={p0}")
        if int(block) < 1:
            raise EstimatorInputError(f"block must be >= 1, got {block}")
        self.q = q
        self.r = r
        self.p0 = p0
        self.block = int(block)
        self.estimate_noise = estimate_noise

    def reset(self, theta0: Array, P0: Array | float | None = None) -> KalmanRW:
        super().reset(theta0, P0)
        from filterpy.kalman import KalmanFilter

        p = self.theta_.shape[0]
        kf = KalmanFilter(dim_x=p, dim_z=1)
        kf.F = np.eye(p)
        kf.Q = self.q * np.eye(p)
        kf.R = np.array([[self.r]])
        kf.P = self.P_.copy()
        self._kf = kf
        return self

    def update(self, phi: Array, z: Array | float) -> KalmanRW:
        phi, z = self._check(phi, np.asarray(z))
        kf = self._kf
        err = z - phi @ self.theta_
        kf.P = self.P_
        kf.x = np.zeros((self.theta_.shape[0], 1))
        kf.predict()
        kf.H = phi[None, :]
        # update on the innovation with x = 0: the gain applies identically to each column
        kf.update(np.array([[1.0]]))
        k = kf.K[:, 0]
        s = float(kf.S[0, 0])
        self.theta_ = self.theta_ + (np.outer(k, err) if self.theta_.ndim == 2 else k * err)
        self.P_ = kf.P.copy()
        self._sse = self._sse + np.square(err) * (self.r / s)
        self._neff += 1.0
        self.n_updates_ += 1
        return self

    def fit(self, Phi: Array, Z: Array, *, every: int = 1) -> KalmanRW:
        """Run over a whole run (same answer as looping ``update``, or the block filter for
        ``block > 1``); ``every`` as in :meth:`RecursiveEstimator.fit`.

        Compiled (numba): the recursion of :func:`kalman_rw_step` (which the tests check against
        filterpy's ``KalmanFilter`` and against looping ``update``), O(p^2) per sample; blocks
        as sequential updates without process noise inside the block. Without numba:
        ``block = 1`` loops ``update`` (filterpy), ``block > 1`` folds each block into one
        square-root information update (:func:`cableid.estimators._numpy.kalman_blocks_fit`).
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        N, p = Phi.shape
        loop = kernel("kalman_loop", max(N, 50 * N / self.block))
        if loop is None and self.block == 1:
            return super().fit(Phi, Z, every=every)  # type: ignore[return-value]
        thT, P, Zm, sse = loop_state(self, Z)
        if loop is None:
            theta, P, dsse, hist = _numpy.kalman_blocks_fit(
                np.reshape(self.theta_, (p, -1)).copy(), self.P_, Phi, Zm, self.q, self.r,
                self.block, every)
            self._finish(theta.T, P, sse + dsse, hist, N)
            self._neff += N
            return self
        hist = np.empty((N // every, p, thT.shape[0]))
        loop(np.ascontiguousarray(Phi), Zm, thT, P, float(self.q), float(self.r), self.block,
             sse, every, hist)
        self._finish(thT, P, sse, hist, N)
        self._neff += N
        return self

    @property
    def noise_var_(self) -> Array:
        if self.estimate_noise:
            return super().noise_var_
        return np.full(self._sse.shape, self.r)

    def _cov_scale(self) -> Array:
        # P_ is already in units of the noise variance r (unlike RLS's P)
        return np.asarray(self.noise_var_) / self.r


__all__ = ["KalmanRW"]
