"""The interface every recursive estimator follows, the pure step functions, the engine choice.

* :class:`RecursiveEstimator` — hyperparameters in ``__init__``, :meth:`~RecursiveEstimator.reset`,
  :meth:`~RecursiveEstimator.update` per sample, :meth:`~RecursiveEstimator.fit` over a whole run
  (same answer as looping ``update``), learned state in trailing-underscore attributes.
* :func:`rls_step`, :func:`gradient_step`, :func:`kalman_rw_step` — the maths of one sample as
  pure functions; the classes' ``update`` call them (or, for the Kalman filter, filterpy, which
  the tests check against :func:`kalman_rw_step`).
* The batch paths behind ``fit``: numba kernels (:mod:`cableid.estimators._compiled`) or numpy
  paths (:mod:`cableid.estimators._numpy`); :func:`use_engine` forces one, :func:`kernel` picks.
"""

from __future__ import annotations

import contextlib
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from typing import Any, Literal

import numpy as np

from cableid.errors import EstimatorInputError

Array = np.ndarray

Engine = Literal["auto", "compiled", "numpy"]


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

    Parameters
    ----------
    theta : ndarray, shape (p,) or (p, m)
    phi : ndarray, shape (p,)
    z : ndarray, shape () or (m,)
    gamma : float or ndarray, shape (p, p)
        Adaptive gain.
    alpha : float
        Normalisation constant.
    dt : float
        Step [s].

    Returns
    -------
    theta, error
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

    Returns
    -------
    theta, P, error, s
        Updated estimate and covariance, the innovation (m,) or () and its variance ``s``.
    """
    Pm = P + q * np.eye(P.shape[0])
    Pphi = Pm @ phi
    s = float(phi @ Pphi) + r
    k = Pphi / s
    err = z - phi @ theta
    theta = theta + (np.outer(k, err) if theta.ndim == 2 else k * err)
    P = Pm - np.outer(k, Pphi)
    return theta, P, err, s


# ---------------------------------------------------------------------------------------------
# batch engines
# ---------------------------------------------------------------------------------------------
_ENGINE: Engine = "auto"
"""Batch path. ``"compiled"``: numba whenever it imports; ``"numpy"``: the numpy paths;
``"auto"``: compiled when numba is already imported or the run is long enough to repay
importing it (about 1 s per process: import and first dispatch), numpy otherwise."""

AUTO_MIN_SAMPLES = 100_000
"""``"auto"``: runs shorter than this (in samples; for the Kalman filter, in numpy-path
iterations, ``N / block``: 2 000) take the numpy path unless numba is already imported."""

_KERNELS: dict[str, Any] = {}
"""Compiled kernels by name (``None``: numba is not available)."""


def set_engine(engine: Engine) -> Engine:
    """Choose the batch path of every ``fit`` (``"auto"``, ``"compiled"``, ``"numpy"``);
    returns the previous choice."""
    global _ENGINE
    if engine not in ("auto", "compiled", "numpy"):
        raise EstimatorInputError(
            f"engine must be 'auto', 'compiled' or 'numpy', got {engine!r}")
    old, _ENGINE = _ENGINE, engine
    return old


def get_engine() -> Engine:
    """The batch path chosen by :func:`set_engine` (default ``"auto"``)."""
    return _ENGINE


@contextlib.contextmanager
def use_engine(engine: Engine) -> Iterator[None]:
    """Run the ``with`` block on one batch path (tests and benchmarks)."""
    old = set_engine(engine)
    try:
        yield
    finally:
        set_engine(old)


def _numba_imported() -> bool:
    return "numba" in sys.modules


def kernel(name: str, work: float, min_work: float = AUTO_MIN_SAMPLES) -> Callable[..., Any] | None:
    """The compiled kernel ``name`` of :mod:`cableid.estimators._compiled` (compiled on first
    use, cached on disk), or ``None`` for the numpy path: numba unavailable, engine
    ``"numpy"``, or ``"auto"`` with ``work < min_work`` and numba not yet imported."""
    if _ENGINE == "numpy":
        return None
    if _ENGINE == "auto" and work < min_work and not _numba_imported():
        return None
    if name not in _KERNELS:
        try:
            import numba  # noqa: F401
        except ImportError:  # pragma: no cover - exercised only without numba
            _KERNELS[name] = None
        else:
            from cableid.estimators import _compiled

            _KERNELS[name] = getattr(_compiled, name)
    return _KERNELS[name]


def loop_state(est: RecursiveEstimator, Z: Array) -> tuple[Array, Array, Array, Array]:
    """Working copies for a compiled kernel: ``thT`` (m, p), ``P`` (p, p) symmetrised, ``Z``
    (N, m) and ``sse`` (m,)."""
    p = est.theta_.shape[0]
    thT = np.ascontiguousarray(np.reshape(est.theta_, (p, -1)).T, dtype=float)
    P = np.asarray(est.P_, dtype=float)
    P = np.ascontiguousarray(0.5 * (P + P.T))
    Zm = np.ascontiguousarray(Z, dtype=float).reshape(Z.shape[0], thT.shape[0])
    sse = np.array(est._sse, dtype=float).reshape(-1)
    return thT, P, Zm, sse


# ---------------------------------------------------------------------------------------------
# interface
# ---------------------------------------------------------------------------------------------
class RecursiveEstimator(ABC):
    """Common interface of the recursive estimators.

    The linear estimators solve ``z_k = Theta^T phi_k + noise`` with ``phi_k`` (p,) and
    ``Theta`` (p,) or (p, m) (m outputs sharing one regressor); :class:`KinematicUKF
    <cableid.estimators.ukf.KinematicUKF>` overrides the shapes for its nonlinear model.

    Attributes (after :meth:`reset`)
    ---------------------------------
    theta_ : ndarray, shape (p,) or (p, m)
    P_ : ndarray, shape (p, p)
    n_updates_ : int
    history_ : ndarray, shape (N, p) or (N, p, m) — set by :meth:`fit`
    noise_var_ : ndarray, shape () or (m,) — residual variance estimate
    cov_, std_ : covariance and standard deviations of ``theta_``
    """

    p0: float
    _param_names: tuple[str, ...] = ()

    def reset(self, theta0: Array, P0: Array | float | None = None) -> RecursiveEstimator:
        """Set the initial estimate ``theta0`` (p,) or (p, m) and covariance ``P0``.

        ``P0`` may be a (p, p) matrix, a scalar (times identity) or ``None`` (``p0`` from
        ``__init__`` times identity).
        """
        theta = np.array(theta0, dtype=float)
        if theta.ndim not in (1, 2):
            raise EstimatorInputError(f"theta0 must be (p,) or (p, m), got shape {theta.shape}")
        p = theta.shape[0]
        self.theta_ = theta
        self.P_ = self._initial_cov(p, P0)
        self.n_updates_ = 0
        m = () if theta.ndim == 1 else (theta.shape[1],)
        self._sse = np.zeros(m)
        self._neff = 0.0
        self.history_: Array | None = None
        return self

    def _initial_cov(self, p: int, P0: Array | float | None) -> Array:
        if P0 is None:
            P = self.p0 * np.eye(p)
        else:
            P = np.asarray(P0, dtype=float)
            P = P * np.eye(p) if P.ndim == 0 else P.copy()
        if P.shape != (p, p):
            raise EstimatorInputError(f"P0 must be ({p}, {p}), got shape {P.shape}")
        return P

    def _shapes(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Shapes of one regressor ``phi`` and one measurement ``z``."""
        return (self.theta_.shape[0],), self.theta_.shape[1:]

    def _check(self, phi: Array, z: Array) -> tuple[Array, Array]:
        if not hasattr(self, "theta_"):
            raise EstimatorInputError(f"{type(self).__name__}: call reset(theta0) before update")
        phi = np.asarray(phi, dtype=float)
        z = np.asarray(z, dtype=float)
        phi_shape, z_shape = self._shapes()
        if phi.shape != phi_shape:
            raise EstimatorInputError(f"phi must have shape {phi_shape}, got {phi.shape}")
        if z.shape != z_shape:
            raise EstimatorInputError(f"z must have shape {z_shape}, got {z.shape}")
        return phi, z

    def _check_batch(self, Phi: Array, Z: Array) -> tuple[Array, Array]:
        if not hasattr(self, "theta_"):
            raise EstimatorInputError(f"{type(self).__name__}: call reset(theta0) before fit")
        Phi = np.asarray(Phi, dtype=float)
        Z = np.asarray(Z, dtype=float)
        (p,), z_shape = self._shapes()
        if Phi.ndim != 2 or Phi.shape[1] != p:
            raise EstimatorInputError(f"Phi must have shape (N, {p}), got {Phi.shape}")
        zshape = (Phi.shape[0], *z_shape)
        if Z.shape != zshape:
            raise EstimatorInputError(f"Z must have shape {zshape}, got {Z.shape}")
        return Phi, Z

    @abstractmethod
    def update(self, phi: Array, z: Array | float) -> RecursiveEstimator:
        """Take one sample: regressor ``phi`` (p,) and measurement ``z`` () or (m,)."""

    def fit(self, Phi: Array, Z: Array, *, every: int = 1) -> RecursiveEstimator:
        """Run over a whole run ``Phi`` (N, p), ``Z`` (N,) or (N, m); records ``history_``.

        Gives the same result as calling :meth:`update` for each row (this implementation does
        exactly that; subclasses run a compiled kernel or a vectorised numpy path).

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
        """Store the state left by a compiled kernel (``thT`` (m, p), ``sse`` (m,),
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

    def _cov_scale(self) -> Array:
        """Factor (per output column) that turns ``P_`` into the covariance of ``theta_``:
        the noise variance, for a ``P_`` in units of the noise variance (RLS)."""
        return np.asarray(self.noise_var_)

    @property
    def cov_(self) -> Array:
        """Covariance of the estimate: (p, p) for scalar output, (m, p, p) for m outputs."""
        s = self._cov_scale()
        if s.ndim == 0:
            return s * self.P_
        return s[:, None, None] * self.P_[None]

    @property
    def std_(self) -> Array:
        """Standard deviations of ``theta_``, same shape as ``theta_``."""
        d = np.sqrt(np.clip(np.diagonal(self.P_), 0, None))
        s = np.sqrt(self._cov_scale())
        return d * s if s.ndim == 0 else np.outer(d, s)

    def get_params(self) -> dict[str, Any]:
        """Hyperparameters given to ``__init__``."""
        return {k: getattr(self, k) for k in self._param_names}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def first_kept(lo: int, every: int) -> int:
    """Index j of the first history row whose sample ``(j + 1) every - 1`` is ``>= lo``."""
    return -(-(lo + 1) // every) - 1


__all__ = [
    "AUTO_MIN_SAMPLES",
    "Array",
    "Engine",
    "RecursiveEstimator",
    "first_kept",
    "get_engine",
    "gradient_step",
    "kalman_rw_step",
    "kernel",
    "loop_state",
    "rls_step",
    "set_engine",
    "use_engine",
]
