"""Recursive parameter estimators behind one interface (STYLE.md §4).

Every estimator solves the linear parametric model ``z_k = Theta^T phi_k + noise`` where

- ``phi_k`` is the regressor, shape (p,);
- ``Theta`` is the parameter vector (p,) for a scalar output, or a matrix (p, m) when m outputs
  share one regressor — the thesis' arrangement for anchors (``theta_1`` = x coordinates,
  ``theta_2`` = y coordinates, one ``phi`` built from tension ratios);
- ``z_k`` is a scalar or a vector (m,).

Interface: hyperparameters in ``__init__``; :meth:`reset` sets the initial estimate and
covariance; :meth:`update` takes one sample; :meth:`fit` runs a whole run and gives the same
estimate, history, ``P_`` and noise variance as looping :meth:`update`; learned state lives in
trailing-underscore attributes ``theta_``, ``P_``, ``n_updates_``, ``history_``.

Batch paths. :meth:`fit` runs the per-sample recursion compiled by numba (O(p^2) per sample, no
(N, p, p) temporaries, several million samples/s for p <= 12). Without numba, and for short
runs while numba is not yet imported (its start-up costs about a second; see
:data:`_ENGINE`), it takes numpy paths vectorised over chunks of the run: the information form
for RLS, a pairwise scan for the gradient law, a square-root (QR) block fold (or the filterpy
loop) for the Kalman filter. Both paths are tested against looping :meth:`update` and against
each other.

Covariance. ``P_`` is the estimator's own matrix; :attr:`cov_` scales it by the noise variance
estimated from the (normalised) prediction errors, so that for ``forgetting = 1`` it is the
least-squares covariance of the estimate: column j of ``Theta`` has covariance
``noise_var_[j] * P_``.

The maths are exported as pure functions (:func:`rls_step`, :func:`gradient_step`,
:func:`kalman_rw_step`) which the classes' :meth:`update` call; the Kalman filter's
:meth:`update` goes through ``filterpy.kalman.KalmanFilter``, and tests check its compiled batch
path against filterpy and against :func:`kalman_rw_step`.
"""

from __future__ import annotations

import math
import sys
from abc import ABC, abstractmethod
from typing import Any, Literal

import numpy as np

from cableid.errors import EstimatorInputError

Array = np.ndarray



# ---------------------------------------------------------------------------------------------
# pure maths
# ---------------------------------------------------------------------------------------------
def rls_step(
    theta: Array, P: Array, phi: Array, z: Array, lam: float, c: float
) -> tuple[Array, Array, Array, float]:
    """One step of recursive least squares in its general information-form-consistent shape.

    The information matrix ``S = P^-1`` and vector ``r = S theta`` evolve as
    ``S' = lam S + c phi phi^T`` and ``r' = lam r + c phi z^T``; this returns the equivalent
    covariance-form update (Sherman-Morrison).

    Parameters
    ----------
    theta : ndarray, shape (p,) or (p, m)
    P : ndarray, shape (p, p)
    phi : ndarray, shape (p,)
    z : ndarray, shape () or (m,)
    lam : float
        Forgetting factor in (0, 1].
    c : float
        Weight of this sample (``1/m_s^2`` for normalised RLS, ``dt/m_s^2`` in continuous form).

    Returns
    -------
    theta, P, error, denom
        Updated estimate and covariance, the a-priori error ``z - Theta^T phi`` (m,) or (), and
        the innovation denominator ``lam/c + phi^T P phi`` (used for the noise estimate).
    """
    Pphi = P @ phi
    denom = lam / c + float(phi @ Pphi)
    k = Pphi / denom  # gain, equals c P' phi
    err = z - phi @ theta
    theta = theta + (np.outer(k, err) if theta.ndim == 2 else k * err)
    P = (P - np.outer(k, Pphi)) / lam
    return theta, P, err, denom


def gradient_step(
    theta: Array, phi: Array, z: Array, gamma: Array | float, alpha: float, dt: float
) -> tuple[Array, Array]:
    """One Euler step of the normalised gradient law (thesis eq. 3.28).

    ``theta_dot = Gamma eps phi`` with ``eps = (z - theta^T phi)/m_s^2``,
    ``m_s^2 = 1 + alpha phi^T phi``.
    """
    ms2 = 1.0 + alpha * float(phi @ phi)
    err = z - phi @ theta
    g = np.asarray(gamma)
    gphi = g * phi if g.ndim == 0 else g @ phi
    step = dt / ms2
    theta = theta + (np.outer(gphi, err) * step if theta.ndim == 2 else gphi * err * step)
    return theta, err


def kalman_rw_step(
    theta: Array, P: Array, phi: Array, z: Array, q: float, r: float
) -> tuple[Array, Array, Array, float]:
    """One predict/update step of a Kalman filter on random-walk parameters.

    Model: ``theta_{k+1} = theta_k + w``, ``w ~ N(0, q I)``; ``z_k = theta_k^T phi_k + v``,
    ``v ~ N(0, r)`` (independently for each of the m output columns).
    """
    Pm = P + q * np.eye(P.shape[0])
    Pphi = Pm @ phi
    s = float(phi @ Pphi) + r
    k = Pphi / s
    err = z - phi @ theta
    theta = theta + (np.outer(k, err) if theta.ndim == 2 else k * err)
    P = Pm - np.outer(k, Pphi)
    return theta, P, err, s


def _affine_scan(A: Array, B: Array, x0: Array) -> Array:
    """States of ``x_k = A_k x_{k-1} + B_k`` (k = 0..N-1, ``x_{-1} = x0``), vectorised.

    Pairwise reduction: neighbouring steps are composed into one, the half-length problem is
    solved recursively for the odd states, and the even states follow by one step each. About
    2N small matrix products in all (work-efficient, depth log N).

    A (N, p, p), B (N, p, m), x0 (p, m) -> (N, p, m).
    """
    n = A.shape[0]
    out = np.empty_like(B)
    if n == 1:
        out[0] = A[0] @ x0 + B[0]
        return out
    h = n // 2
    a_odd, a_even = A[1 : 2 * h : 2], A[0 : 2 * h : 2]
    A2 = np.matmul(a_odd, a_even)
    B2 = np.matmul(a_odd, B[0 : 2 * h : 2]) + B[1 : 2 * h : 2]
    odd = _affine_scan(A2, B2, x0)
    out[1 : 2 * h : 2] = odd
    out[0] = A[0] @ x0 + B[0]
    ne = (n - 1) // 2  # even indices 2, 4, ... < n
    if ne:
        out[2 : 2 * ne + 1 : 2] = np.matmul(A[2 : 2 * ne + 1 : 2], odd[:ne]) + B[2 : 2 * ne + 1 : 2]
    return out


def _decay_cumsum(X: Array, lam: float, x0: Array) -> Array:
    """``y_k = lam y_{k-1} + X_k`` with ``y_{-1} = x0`` over the first axis, in chunks.

    Chunked so that ``lam^-L`` stays below 1e8 (no overflow, little cancellation).
    """
    n = X.shape[0]
    if lam == 1.0:
        return np.cumsum(X, axis=0) + x0
    L = max(1, min(n, int(math.floor(8.0 * math.log(10.0) / -math.log(lam)))))
    out = np.empty_like(X)
    prev = x0
    for start in range(0, n, L):
        stop = min(n, start + L)
        k = np.arange(stop - start, dtype=float)
        shape = (-1,) + (1,) * (X.ndim - 1)
        w_in = lam ** (-k).reshape(shape)
        w_out = lam ** k.reshape(shape)
        acc = np.cumsum(X[start:stop] * w_in, axis=0)
        out[start:stop] = w_out * (acc + lam * prev)
        prev = out[stop - 1]
    return out


# ---------------------------------------------------------------------------------------------
# compiled batch paths (numba), with the numpy paths below as the fallback
# ---------------------------------------------------------------------------------------------
# The ``_*_loop`` functions are the per-sample recursions of ``update`` written as plain loops
# for numba: O(p^2) per sample, no temporaries, IEEE arithmetic (no fastmath). They assume
# checked, C-contiguous float64 input: ``Phi`` (N, p), ``Z`` (N, m); ``thT`` (m, p) is the
# estimate transposed and ``P`` (p, p) the covariance (symmetric), both updated in place;
# ``hist`` (N // every, p, m) receives the estimate after samples every-1, 2 every-1, ...
# ``P`` stays exactly symmetric: its rank-1 update is ``P - u u^T`` with ``u = P phi /
# sqrt(denominator)``, and ``P phi`` of the next sample is accumulated in the same pass.

_ENGINE: Literal["auto", "compiled", "numpy"] = "auto"
"""Batch path. ``"compiled"``: numba whenever it imports; ``"numpy"``: the numpy paths;
``"auto"``: compiled when numba is already imported or the run is long enough to repay
importing it (about 1 s per process: import and first dispatch), numpy otherwise."""

_AUTO_MIN_SAMPLES = 100_000
"""``"auto"``: runs shorter than this (in samples; for the Kalman filter, in numpy-path
iterations, ``N / block``: 2 000) take the numpy path unless numba is already imported."""

_COMPILED: dict[str, Any] = {}

_NUMPY_CHUNK = 8192
"""Samples per chunk of the numpy fallback paths (bounds their (chunk, p, p) temporaries)."""


def _rls_loop(
    Phi: Array, Z: Array, thT: Array, P: Array, sse: Array, neff: float, lam: float,
    alpha: float, gain: float, every: int, hist: Array,
) -> float:
    """:func:`rls_step` over the rows of ``Phi`` with ``c = gain / (1 + alpha phi^T phi)``,
    and the noise statistics of :meth:`RLS.update`; returns the new effective sample count."""
    N, p = Phi.shape
    m = Z.shape[1]
    Pphi = np.zeros(p)
    Pn = np.empty(p)
    inv_lam = 1.0 / lam
    row = 0
    nxt = every - 1
    if N > 0:
        for j in range(p):
            for i in range(p):
                Pphi[i] += P[j, i] * Phi[0, j]
    for n in range(N):
        pp = 0.0
        for i in range(p):
            pp += Phi[n, i] * Phi[n, i]
        c = 1.0 / (1.0 + alpha * pp) * gain
        denom = lam / c
        for i in range(p):
            denom += Phi[n, i] * Pphi[i]
        inv_d = 1.0 / denom
        w = lam * inv_d
        for j in range(m):
            s = 0.0
            for i in range(p):
                s += Phi[n, i] * thT[j, i]
            e = Z[n, j] - s
            for i in range(p):
                thT[j, i] += (Pphi[i] * inv_d) * e
            sse[j] = lam * sse[j] + e * e * w
        neff = lam * neff + 1.0
        sd = math.sqrt(inv_d)
        for i in range(p):
            Pphi[i] *= sd
            Pn[i] = 0.0
        nn = min(n + 1, N - 1)
        for i in range(p):
            ui = Pphi[i]
            fi = Phi[nn, i]
            for j in range(p):
                v = (P[i, j] - ui * Pphi[j]) * inv_lam
                P[i, j] = v
                Pn[j] += v * fi
        for i in range(p):
            Pphi[i] = Pn[i]
        if n == nxt:
            for i in range(p):
                for j in range(m):
                    hist[row, i, j] = thT[j, i]
            row += 1
            nxt += every
    return neff


def _gradient_loop(
    Phi: Array, Z: Array, thT: Array, GT: Array, g: float, scalar_gain: bool, alpha: float,
    dt: float, S: Array, sse: Array, every: int, hist: Array,
) -> None:
    """:func:`gradient_step` over the rows of ``Phi`` (gain ``g`` if ``scalar_gain``, else the
    matrix ``GT.T``), the noise statistics of :meth:`NormalisedGradient.update`, and
    ``sum phi phi^T / m^2`` added to ``S`` (in partial sums of 4096 samples, for accuracy)."""
    N, p = Phi.shape
    m = Z.shape[1]
    gphi = np.empty(p)
    Sc = np.zeros((p, p))
    row = 0
    nxt = every - 1
    for n in range(N):
        pp = 0.0
        for i in range(p):
            pp += Phi[n, i] * Phi[n, i]
        ms2 = 1.0 + alpha * pp
        if scalar_gain:
            for i in range(p):
                gphi[i] = g * Phi[n, i]
        else:
            for i in range(p):
                gphi[i] = 0.0
            for j in range(p):
                for i in range(p):
                    gphi[i] += GT[j, i] * Phi[n, j]
        step = dt / ms2
        for j in range(m):
            s = 0.0
            for i in range(p):
                s += Phi[n, i] * thT[j, i]
            e = Z[n, j] - s
            for i in range(p):
                thT[j, i] += gphi[i] * e * step
            sse[j] += e * e / ms2
        w = 1.0 / ms2
        for i in range(p):
            wi = Phi[n, i] * w
            for j in range(p):
                Sc[i, j] += wi * Phi[n, j]
        if n % 4096 == 4095:
            for i in range(p):
                for j in range(p):
                    S[i, j] += Sc[i, j]
                    Sc[i, j] = 0.0
        if n == nxt:
            for i in range(p):
                for j in range(m):
                    hist[row, i, j] = thT[j, i]
            row += 1
            nxt += every
    for i in range(p):
        for j in range(p):
            S[i, j] += Sc[i, j]


def _kalman_loop(
    Phi: Array, Z: Array, thT: Array, P: Array, q: float, r: float, block: int, sse: Array,
    every: int, hist: Array,
) -> None:
    """:func:`kalman_rw_step` over the rows of ``Phi`` (``block = 1``), or the block filter.

    ``block > 1``: before each block of that many samples ``q * block`` is added to ``P``, then
    the block's samples are taken one by one without process noise — the exact posterior for
    parameters constant over the block, i.e. the information-form fold of the numpy path — and
    every sample of the block gets the block-end estimate in ``hist``. The noise statistics
    use each sample's innovation under the block's prior (``theta``, ``P + q block I``), as the
    numpy path does; with ``block = 1`` they are those of :meth:`KalmanRW.update`.
    """
    N, p = Phi.shape
    m = Z.shape[1]
    Pphi = np.zeros(p)
    Pn = np.empty(p)
    Pm = np.empty((p, p))
    a = np.empty(p)
    th0 = np.empty((m, p))
    row = 0
    nxt = every - 1
    hi = 0
    if N > 0:
        for j in range(p):
            for i in range(p):
                Pphi[i] += P[j, i] * Phi[0, j]
    for n in range(N):
        if n == hi:  # block start: process noise of the whole block
            hi = min(N, n + block)
            qb = q * (hi - n)
            for i in range(p):
                P[i, i] += qb
                Pphi[i] += qb * Phi[n, i]
            if block > 1:
                for i in range(p):
                    for j in range(p):
                        Pm[i, j] = P[i, j]
                    for j in range(m):
                        th0[j, i] = thT[j, i]
        s = r
        for i in range(p):
            s += Phi[n, i] * Pphi[i]
        inv_s = 1.0 / s
        if block > 1:
            for i in range(p):
                a[i] = 0.0
            for j in range(p):
                for i in range(p):
                    a[i] += Pm[j, i] * Phi[n, j]
            s0 = r
            for i in range(p):
                s0 += Phi[n, i] * a[i]
            w0 = r / s0
            for j in range(m):
                e0 = 0.0
                for i in range(p):
                    e0 += Phi[n, i] * th0[j, i]
                e0 = Z[n, j] - e0
                sse[j] += e0 * e0 * w0
        w = r / s
        for j in range(m):
            e = 0.0
            for i in range(p):
                e += Phi[n, i] * thT[j, i]
            e = Z[n, j] - e
            for i in range(p):
                thT[j, i] += (Pphi[i] * inv_s) * e
            if block == 1:
                sse[j] += e * e * w
        sd = math.sqrt(inv_s)
        for i in range(p):
            Pphi[i] *= sd
            Pn[i] = 0.0
        nn = min(n + 1, N - 1)
        for i in range(p):
            ui = Pphi[i]
            fi = Phi[nn, i]
            for j in range(p):
                v = P[i, j] - ui * Pphi[j]
                P[i, j] = v
                Pn[j] += v * fi
        for i in range(p):
            Pphi[i] = Pn[i]
        if n == hi - 1:
            while nxt <= n:
                for i in range(p):
                    for j in range(m):
                        hist[row, i, j] = thT[j, i]
                row += 1
                nxt += every


def _numba_imported() -> bool:
    return "numba" in sys.modules


def _compiled(func: Any, work: float, min_work: float = _AUTO_MIN_SAMPLES) -> Any:
    """The numba-compiled ``func`` (compiled on first use and cached on disk), or ``None`` for
    the numpy path: numba unavailable, :data:`_ENGINE` ``"numpy"``, or ``"auto"`` with ``work <
    min_work`` and numba not yet imported."""
    if _ENGINE == "numpy":
        return None
    if _ENGINE == "auto" and work < min_work and not _numba_imported():
        return None
    name = func.__name__
    if name not in _COMPILED:
        try:
            from numba import njit
        except ImportError:  # pragma: no cover - exercised only without numba
            _COMPILED[name] = None
        else:
            _COMPILED[name] = njit(cache=True, error_model="numpy", nogil=True)(func)
    return _COMPILED[name]


def _loop_state(est: RecursiveEstimator, Z: Array) -> tuple[Array, Array, Array, Array]:
    """Working copies for a compiled loop: ``thT`` (m, p), ``P`` (p, p) symmetrised, ``Z``
    (N, m) and ``sse`` (m,)."""
    p = est.theta_.shape[0]
    thT = np.ascontiguousarray(np.reshape(est.theta_, (p, -1)).T, dtype=float)
    P = np.asarray(est.P_, dtype=float)
    P = np.ascontiguousarray(0.5 * (P + P.T))
    Zm = np.ascontiguousarray(Z, dtype=float).reshape(Z.shape[0], thT.shape[0])
    sse = np.array(est._sse, dtype=float).reshape(-1)
    return thT, P, Zm, sse


def _first_kept(lo: int, every: int) -> int:
    """Index j of the first history row whose sample ``(j + 1) every - 1`` is ``>= lo``."""
    return -(-(lo + 1) // every) - 1


# ---------------------------------------------------------------------------------------------
# interface
# ---------------------------------------------------------------------------------------------
class RecursiveEstimator(ABC):
    """Common interface of the recursive estimators.

    Attributes (after :meth:`reset`)
    ---------------------------------
    theta_ : ndarray, shape (p,) or (p, m)
    P_ : ndarray, shape (p, p)
    n_updates_ : int
    history_ : ndarray, shape (N, p) or (N, p, m) — set by :meth:`fit`
    noise_var_ : ndarray, shape () or (m,) — residual variance estimate
    """

    p0: float

    def reset(self, theta0: Array, P0: Array | float | None = None) -> RecursiveEstimator:
        """Set the initial estimate ``theta0`` (p,) or (p, m) and covariance ``P0``.

        ``P0`` may be a (p, p) matrix, a scalar (times identity) or ``None`` (``p0`` from
        ``__init__`` times identity).
        """
        theta = np.array(theta0, dtype=float)
        if theta.ndim not in (1, 2):
            raise EstimatorInputError(f"theta0 must be (p,) or (p, m), got shape {theta.shape}")
        p = theta.shape[0]
        if P0 is None:
            P = self.p0 * np.eye(p)
        else:
            P = np.asarray(P0, dtype=float)
            P = P * np.eye(p) if P.ndim == 0 else P.copy()
        if P.shape != (p, p):
            raise EstimatorInputError(f"P0 must be ({p}, {p}), got shape {P.shape}")
        self.theta_ = theta
        self.P_ = P
        self.n_updates_ = 0
        m = () if theta.ndim == 1 else (theta.shape[1],)
        self._sse = np.zeros(m)
        self._neff = 0.0
        self.history_: Array | None = None
        return self

    def _check(self, phi: Array, z: Array) -> tuple[Array, Array]:
        if not hasattr(self, "theta_"):
            raise EstimatorInputError(f"{type(self).__name__}: call reset(theta0) before update")
        phi = np.asarray(phi, dtype=float)
        z = np.asarray(z, dtype=float)
        p = self.theta_.shape[0]
        if phi.shape != (p,):
            raise EstimatorInputError(f"phi must have shape ({p},), got {phi.shape}")
        zshape = self.theta_.shape[1:]
        if z.shape != zshape:
            raise EstimatorInputError(f"z must have shape {zshape}, got {z.shape}")
        return phi, z

    def _check_batch(self, Phi: Array, Z: Array) -> tuple[Array, Array]:
        if not hasattr(self, "theta_"):
            raise EstimatorInputError(f"{type(self).__name__}: call reset(theta0) before fit")
        Phi = np.asarray(Phi, dtype=float)
        Z = np.asarray(Z, dtype=float)
        p = self.theta_.shape[0]
        if Phi.ndim != 2 or Phi.shape[1] != p:
            raise EstimatorInputError(f"Phi must have shape (N, {p}), got {Phi.shape}")
        zshape = (Phi.shape[0], *self.theta_.shape[1:])
        if Z.shape != zshape:
            raise EstimatorInputError(f"Z must have shape {zshape}, got {Z.shape}")
        return Phi, Z

    @abstractmethod
    def update(self, phi: Array, z: Array | float) -> RecursiveEstimator:
        """Take one sample: regressor ``phi`` (p,) and measurement ``z`` () or (m,)."""

    def fit(self, Phi: Array, Z: Array, *, every: int = 1) -> RecursiveEstimator:
        """Run over a whole run ``Phi`` (N, p), ``Z`` (N,) or (N, m); records ``history_``.

        Gives the same result as calling :meth:`update` for each row (the default
        implementation does exactly that; subclasses run a compiled loop).

        ``every``: keep the estimate history at every ``every``-th sample only (``history_``
        rows are the estimates after samples ``every-1, 2 every-1, ...``, ``N // every`` rows);
        the final estimate is the same.
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        hist = np.empty((Phi.shape[0] // every, *self.theta_.shape))
        for k in range(Phi.shape[0]):
            self.update(Phi[k], Z[k])
            if k % every == every - 1:
                hist[k // every] = self.theta_
        self.history_ = hist
        return self

    def _finish(self, thT: Array, P: Array, sse: Array, hist: Array, n: int) -> None:
        """Store the state left by a compiled loop (``thT`` (m, p), ``sse`` (m,),
        ``hist`` (H, p, m)) in the shapes of ``theta_``."""
        vec = self.theta_.ndim == 1
        self.theta_ = thT[0].copy() if vec else np.ascontiguousarray(thT.T)
        self.P_ = P
        self._sse = sse.reshape(np.shape(self._sse))
        self.n_updates_ += n
        self.history_ = hist[:, :, 0] if vec else hist

    # -- uncertainty -------------------------------------------------------------------------
    @property
    def noise_var_(self) -> Array:
        """Residual variance estimate per output column, from normalised prediction errors."""
        p = self.theta_.shape[0]
        dof = self._neff - p
        if dof <= 0:
            return np.full(self._sse.shape, np.nan)
        return self._sse / dof

    @property
    def cov_(self) -> Array:
        """Covariance of the estimate: (p, p) for scalar output, (m, p, p) for m outputs."""
        nv = np.asarray(self.noise_var_)
        if nv.ndim == 0:
            return nv * self.P_
        return nv[:, None, None] * self.P_[None]

    @property
    def std_(self) -> Array:
        """Standard deviations of ``theta_``, same shape as ``theta_``."""
        d = np.sqrt(np.clip(np.diagonal(self.P_), 0, None))
        nv = np.sqrt(np.asarray(self.noise_var_))
        return d * nv if nv.ndim == 0 else np.outer(d, nv)

    def get_params(self) -> dict[str, Any]:
        """Hyperparameters given to ``__init__``."""
        return {k: getattr(self, k) for k in self._param_names}

    _param_names: tuple[str, ...] = ()

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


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
        Without numba: the information form, vectorised in chunks (see :meth:`_fit_numpy`).
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        N = Phi.shape[0]
        loop = _compiled(_rls_loop, N)
        if loop is None:
            return self._fit_numpy(Phi, Z, every)
        thT, P, Zm, sse = _loop_state(self, Z)
        hist = np.empty((N // every, Phi.shape[1], thT.shape[0]))
        neff = loop(np.ascontiguousarray(Phi), Zm, thT, P, sse, float(self._neff),
                    float(self.forgetting), float(self.normalise), float(self._gain()), every,
                    hist)
        self._finish(thT, P, sse, hist, N)
        self._neff = float(neff)
        return self

    def _fit_numpy(self, Phi: Array, Z: Array, every: int) -> RLS:
        """The batch path without numba: information form ``S_k = lam S_{k-1} + c phi phi^T``,
        ``r_k = lam r_{k-1} + c phi z^T`` by decayed cumulative sums over chunks of
        :data:`_NUMPY_CHUNK` samples, then batched solves; the noise variance from the exactly
        minimised weighted cost."""
        N, p = Phi.shape
        if N == 0:
            self.history_ = np.empty((0, *self.theta_.shape))
            return self
        lam, c = self._sample_lam_c(Phi)
        vec = self.theta_.ndim == 1
        theta0 = self.theta_[:, None] if vec else self.theta_
        Zm = Z[:, None] if vec else Z
        S0 = np.linalg.inv(self.P_)
        r0 = S0 @ theta0
        hist = np.empty((N // every, *theta0.shape))
        S_end, R_end = S0, r0
        for lo in range(0, N, _NUMPY_CHUNK):
            hi = min(N, lo + _NUMPY_CHUNK)
            ph, cw = Phi[lo:hi], c[lo:hi, None, None]
            S = _decay_cumsum(cw * ph[:, :, None] * ph[:, None, :], lam, S_end)
            R = _decay_cumsum(cw * ph[:, :, None] * Zm[lo:hi, None, :], lam, R_end)
            j0 = _first_kept(lo, every)
            keep = slice((j0 + 1) * every - 1 - lo, None, every)
            sol = np.linalg.solve(S[keep], R[keep])
            hist[j0 : j0 + sol.shape[0]] = sol
            S_end, R_end = S[-1], R[-1]
        theta = np.linalg.solve(S_end, R_end)
        # the recursive cost sum equals the minimised exponentially weighted LS cost plus the
        # prior term; compute it directly (numerically stabler than summing increments)
        res = Zm - Phi @ theta
        decay = lam ** np.arange(N - 1, -1, -1, dtype=float)
        dtheta = theta - theta0
        prior = lam**N * (np.einsum("pm,pq,qm->m", dtheta, S0, dtheta))
        cost = np.einsum("n,nm->m", decay * c, np.square(res)) + prior
        # J_min(after) = lam^N J_min(before) + cost: the quadratic prior summarises earlier data
        new_sse = lam**N * np.reshape(self._sse, (-1,)) + cost
        self._sse = new_sse[0] if vec else new_sse
        self._neff = float(lam**N * self._neff + np.sum(decay))
        self.P_ = np.linalg.inv(S_end)
        self.theta_ = theta[:, 0] if vec else theta
        self.n_updates_ += N
        self.history_ = hist[:, :, 0] if vec else hist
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
        affine recursion in chunks (see :meth:`_fit_numpy`).
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        N, p = Phi.shape
        loop = _compiled(_gradient_loop, N)
        if loop is None:
            return self._fit_numpy(Phi, Z, every)
        thT, _, Zm, sse = _loop_state(self, Z)
        g = np.asarray(self.gamma, dtype=float)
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

    def _fit_numpy(self, Phi: Array, Z: Array, every: int) -> NormalisedGradient:
        """The batch path without numba: the affine recursion ``theta_k = A_k theta_{k-1} +
        B_k`` by a work-efficient pairwise scan (about 2N small matrix products), in chunks of
        :data:`_NUMPY_CHUNK` samples."""
        N, p = Phi.shape
        if N == 0:
            self.history_ = np.empty((0, *self.theta_.shape))
            return self
        vec = self.theta_.ndim == 1
        x = self.theta_[:, None] if vec else self.theta_
        Zm = Z[:, None] if vec else Z
        g = np.asarray(self.gamma, dtype=float)
        G = g * np.eye(p) if g.ndim == 0 else g
        hist = np.empty((N // every, *x.shape))
        sse = np.zeros(x.shape[1])
        S = np.linalg.inv(self.P_)
        for lo in range(0, N, _NUMPY_CHUNK):
            hi = min(N, lo + _NUMPY_CHUNK)
            ph, zc = Phi[lo:hi], Zm[lo:hi]
            ms2 = 1.0 + self.alpha * np.einsum("np,np->n", ph, ph)
            GPhi = ph @ G.T  # rows Gamma phi_k
            w = self.dt / ms2
            A = np.eye(p)[None] - w[:, None, None] * GPhi[:, :, None] * ph[:, None, :]
            B = w[:, None, None] * GPhi[:, :, None] * zc[:, None, :]
            h = _affine_scan(A, B, x)
            prev = np.concatenate([x[None], h[:-1]], axis=0)
            err = zc - np.einsum("np,npm->nm", ph, prev)
            sse += np.sum(np.square(err) / ms2[:, None], axis=0)
            S = S + np.einsum("n,np,nq->pq", 1.0 / ms2, ph, ph)
            j0 = _first_kept(lo, every)
            kept = h[(j0 + 1) * every - 1 - lo :: every]
            hist[j0 : j0 + kept.shape[0]] = kept
            x = h[-1]
        self.P_ = np.linalg.inv(S)
        self.theta_ = x[:, 0] if vec else x
        self._sse = self._sse + (sse[0] if vec else sse)
        self._neff += N
        self.n_updates_ += N
        self.history_ = hist[:, :, 0] if vec else hist
        return self


class KalmanRW(RecursiveEstimator):
    """Kalman filter on random-walk parameters, through ``filterpy.kalman.KalmanFilter``.

    Model: ``theta_{k+1} = theta_k + w`` (``Q = q I``), ``z_k = theta_k^T phi_k + v`` (``R = r``),
    each of the m output columns an independent filter with the same ``P`` (the outputs share
    ``phi``). ``cov_`` uses ``r`` as the noise variance when ``r`` is known (``estimate_noise =
    False``) and the normalised innovations otherwise.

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
        m = 1 if self.theta_.ndim == 1 else self.theta_.shape[1]
        kf = KalmanFilter(dim_x=p, dim_z=1)
        kf.F = np.eye(p)
        kf.Q = self.q * np.eye(p)
        kf.R = np.array([[self.r]])
        kf.P = self.P_.copy()
        self._kf = kf
        self._m = m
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
        information-form update (:meth:`_fit_blocks_numpy`).
        """
        Phi, Z = self._check_batch(Phi, Z)
        every = max(1, int(every))
        N = Phi.shape[0]
        loop = _compiled(_kalman_loop, max(N, 50 * N / self.block))
        if loop is None:
            if self.block == 1:
                return super().fit(Phi, Z, every=every)  # type: ignore[return-value]
            return self._fit_blocks_numpy(Phi, Z, every)
        thT, P, Zm, sse = _loop_state(self, Z)
        hist = np.empty((N // every, Phi.shape[1], thT.shape[0]))
        loop(np.ascontiguousarray(Phi), Zm, thT, P, float(self.q), float(self.r), self.block,
             sse, every, hist)
        self._finish(thT, P, sse, hist, N)
        self._neff += N
        return self

    def _fit_blocks_numpy(self, Phi: Array, Z: Array, every: int) -> KalmanRW:
        """Block filter without numba: each block's information ``sum phi phi^T / r``,
        ``sum phi z^T / r`` added to the prior's in one update, in square-root form (QR of
        the stacked prior factor ``chol(P + q block I)^-1`` and block rows ``phi / sqrt(r)``:
        the conditioning of the covariance, not of its square, as the per-sample filter)."""
        N, p = Phi.shape
        vec = self.theta_.ndim == 1
        theta = self.theta_[:, None] if vec else self.theta_.copy()
        Zm = Z[:, None] if vec else Z
        P = self.P_
        hist = np.empty((N // every, *theta.shape))
        sse = np.zeros(theta.shape[1])
        eye = np.eye(p)
        sr = math.sqrt(self.r)
        for lo in range(0, N, self.block):
            hi = min(N, lo + self.block)
            ph, zb = Phi[lo:hi], Zm[lo:hi]
            Pm = P + self.q * (hi - lo) * eye
            Pm = 0.5 * (Pm + Pm.T)
            err = zb - ph @ theta
            # innovation variance of each sample under the block prior, for the noise estimate
            s = np.einsum("np,pq,nq->n", ph, Pm, ph) + self.r
            sse += np.sum(np.square(err) * (self.r / s)[:, None], axis=0)
            W0 = np.linalg.solve(np.linalg.cholesky(Pm), eye)  # W0^T W0 = Pm^-1
            Q, R = np.linalg.qr(np.vstack([W0, ph / sr]))
            Rinv = np.linalg.solve(R, eye)
            theta = theta + Rinv @ (Q[p:].T @ (err / sr))
            P = Rinv @ Rinv.T
            j0 = _first_kept(lo, every)
            j1 = hi // every
            hist[j0:j1] = theta
        self.P_ = P
        self.theta_ = theta[:, 0] if vec else theta
        self._sse = self._sse + (sse[0] if vec else sse)
        self._neff += N
        self.n_updates_ += N
        self.history_ = hist[:, :, 0] if vec else hist
        return self

    @property
    def noise_var_(self) -> Array:
        if self.estimate_noise:
            return super().noise_var_
        return np.full(self._sse.shape, self.r)


ESTIMATORS: dict[str, type[RecursiveEstimator]] = {
    "rls": RLS,
    "crls": ContinuousRLS,
    "gradient": NormalisedGradient,
    "kalman": KalmanRW,
}
"""Registry of the estimators by short name."""


def make_estimator(name: str, **params: Any) -> RecursiveEstimator:
    """Construct an estimator by short name (``rls``, ``crls``, ``gradient``, ``kalman``)."""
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
    "NormalisedGradient",
    "RecursiveEstimator",
    "gradient_step",
    "kalman_rw_step",
    "make_estimator",
    "rls_step",
]
