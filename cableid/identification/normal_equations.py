"""Levenberg-Marquardt on normal equations accumulated block by block.

The whitened least-squares problem of the offline fit, ``min 1/2 |r(theta)|^2`` over the
stacked residual blocks (:mod:`cableid.identification.blocks`), needs only the information
``A = J^T J`` (P, P), the gradient ``g = J^T r`` (P,) and the cost at each iterate. A block
builds them sample chunk by sample chunk (``normal_equations``): the whole Jacobian (N samples
x n rows x P parameters) is never in memory, and ``J^T J`` of a chunk is one BLAS-3 product,
where MINPACK's Levenberg-Marquardt QR-factorises the whole stacked Jacobian every iteration
(unblocked, ~N n P^2 flops).

:func:`levenberg_marquardt` then solves the P x P system with MINPACK's scaling and
tolerances (columns scaled by the largest norm seen, ``ftol``, ``xtol``, ``gtol``, at most
``max_nfev`` residual evaluations): a Gauss-Newton step first (eigen-solve of the scaled
information, directions below ``RCOND`` of the largest left alone, as the covariance's
pseudo-inverse does), damped (``A + lambda D^2``) only when a step does not reduce the cost,
accepted when the actual reduction is at least 1e-4 of the predicted one, the damping
updated as Nielsen's. It stops when the predicted reduction of the Gauss-Newton step is
below ``ftol`` of the cost (the actual reduction is then below the cost's rounding), the
step below ``xtol`` of the scaled parameters or the gradient's largest cosine with a column
below ``gtol``. :func:`information_covariance` is the covariance of the offline fit, from the
information however it was built.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from scipy.optimize import OptimizeResult

RCOND = 1e-13
"""Eigenvalues of the scaled information below this fraction of the largest are not
determined: the Gauss-Newton step leaves them, the covariance's pseudo-inverse drops them."""

ACCEPT = 1e-4
"""A step is taken when the cost falls by at least this fraction of the predicted fall."""


class Accumulating(Protocol):
    """What the solver needs of a residual block."""

    def residual(self, theta: np.ndarray) -> np.ndarray: ...

    def normal_equations(self, theta: np.ndarray, edges: np.ndarray | None = None,
                         extra: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class DenseNormalEquations:
    """The normal equations of a block from its whole Jacobian (every block but the ones that
    accumulate them chunk by chunk, which override both members)."""

    accumulates = False
    """Whether the offline fit should ask :meth:`normal_equations` rather than stack the
    Jacobian (see :func:`~cableid.identification.offline.pick_solver`)."""

    @property
    def n_used(self) -> int:
        raise NotImplementedError

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def residual(self, theta: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def normal_equations(self, theta: np.ndarray, edges: np.ndarray | None = None,
                         extra: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``J^T J``, ``J^T r`` and cost per stretch of kept samples bounded by ``edges``
        (``extra``: whitened columns appended to ``J``; see :func:`dense_normal_equations`)."""
        return dense_normal_equations(self.jacobian(theta), self.residual(theta), self.n_used,
                                      edges, extra)


def dense_normal_equations(J: np.ndarray, r: np.ndarray, n_samples: int,
                           edges: np.ndarray | None = None, extra: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Information, gradient and cost per stretch of samples from a whole whitened Jacobian.

    Parameters
    ----------
    J : ndarray, shape (n_samples * rows, P)
        Whitened Jacobian, ``rows`` consecutive rows per sample.
    r : ndarray, shape (n_samples * rows,)
        Whitened residuals.
    n_samples : int
    edges : ndarray of int, shape (S + 1,), optional
        Sample positions bounding the stretches (default: one stretch, ``[0, n_samples]``).
    extra : ndarray, shape (n_samples * rows, k), optional
        Whitened columns appended to ``J`` (a parameter the block does not hold).

    Returns
    -------
    A : ndarray, shape (S, P, P)
        ``J^T J`` of each stretch.
    g : ndarray, shape (S, P)
        ``J^T r``.
    cost : ndarray, shape (S,)
        ``r^T r / 2``.
    """
    rows = J.shape[0] // max(n_samples, 1)
    if extra is not None:
        J = np.column_stack([J, extra])
    e = np.array([0, n_samples]) if edges is None else np.asarray(edges)
    S, P = e.size - 1, J.shape[1]
    A, g, c = np.zeros((S, P, P)), np.zeros((S, P)), np.zeros(S)
    for s in range(S):
        Js, rs = J[e[s] * rows: e[s + 1] * rows], r[e[s] * rows: e[s + 1] * rows]
        A[s], g[s], c[s] = Js.T @ Js, Js.T @ rs, 0.5 * float(rs @ rs)
    return A, g, c


def information(blocks: Sequence[Accumulating], theta: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """``J^T J`` (P, P), ``J^T r`` (P,) and the cost ``r^T r / 2`` of all blocks at
    ``theta``."""
    P = np.asarray(theta).size
    A, g, cost = np.zeros((P, P)), np.zeros(P), 0.0
    for b in blocks:
        Ab, gb, cb = b.normal_equations(theta)
        A += Ab.sum(axis=0)
        g += gb.sum(axis=0)
        cost += float(cb.sum())
    return A, g, cost


def total_cost(blocks: Sequence[Accumulating], theta: np.ndarray) -> float:
    """``r^T r / 2`` over all blocks (inf where a residual is not finite)."""
    c = 0.0
    for b in blocks:
        r = b.residual(theta)
        c += 0.5 * float(r @ r)
    return c if np.isfinite(c) else np.inf


def information_covariance(info: np.ndarray, rcond: float = RCOND) -> np.ndarray:
    """Covariance ``info^-1`` (P, P) of the whitened fit: the pseudo-inverse (relative
    cut-off ``rcond``, default :data:`RCOND`) of the information scaled to a unit diagonal,
    scaled back (its null space: the directions the data do not determine)."""
    scale = np.sqrt(np.maximum(np.diag(info), 1e-300))
    scaled = info / np.outer(scale, scale)
    return np.asarray(np.linalg.pinv(scaled, rcond=rcond, hermitian=True)
                      / np.outer(scale, scale))


def _step(w: np.ndarray, b: np.ndarray, V: np.ndarray, lam: float
          ) -> tuple[np.ndarray, float]:
    """Scaled step ``z = -(A_s + lam I)^+ g_s`` from the eigen-decomposition ``A_s = V w V^T``
    (``b = V^T g_s``) and its predicted cost reduction ``-g_s^T z - z^T A_s z / 2``."""
    top = max(float(w[-1]), 0.0)
    wc = np.maximum(w, 0.0)
    if lam > 0:
        c = b / (wc + lam)
    else:
        ok = w > RCOND * top
        c = np.where(ok, b / np.where(ok, w, 1.0), 0.0)
    z = -V @ c
    pred = float(np.sum(b * c) - 0.5 * np.sum(wc * c * c))
    return z, pred


def levenberg_marquardt(blocks: Sequence[Accumulating], theta0: np.ndarray, *,
                        ftol: float = 1e-12, xtol: float = 1e-12, gtol: float = 1e-12,
                        max_nfev: int = 100) -> OptimizeResult:
    """Minimise the blocks' ``r^T r / 2`` from ``theta0`` (see the module docstring).

    Parameters
    ----------
    blocks : sequence of blocks with ``residual`` and ``normal_equations``
    theta0 : ndarray, shape (P,)
    ftol, xtol, gtol : float
        MINPACK's tolerances on the relative cost reduction, the relative scaled step and the
        gradient's cosine with the Jacobian's columns.
    max_nfev : int
        Most residual evaluations (each normal-equations evaluation counts as one).

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``x``, ``cost``, ``info`` (``J^T J`` at ``x``), ``grad``, ``nfev``, ``njev``,
        ``status`` (0: ``max_nfev`` reached, 1: ``gtol``, 2: ``ftol``, 3: ``xtol``, 4: no
        step reduces the cost), ``success`` (status > 0) and ``message``.
    """
    x = np.array(theta0, dtype=float)
    A, g, cost = information(blocks, x)
    nfev = njev = 1
    diag = np.zeros(x.size)
    lam, nu = 0.0, 2.0
    status = 0
    while True:
        col = np.sqrt(np.maximum(np.diag(A), 0.0))
        diag = np.maximum(diag, col)
        D = np.where(diag > 0, diag, 1.0)
        rnorm = np.sqrt(2.0 * max(cost, 0.0))
        live = col > 0
        if rnorm == 0 or not np.any(live) or np.max(
                np.abs(g[live]) / (col[live] * rnorm)) <= gtol:
            status = 1
            break
        As = A / np.outer(D, D)
        gs = g / D
        w, V = np.linalg.eigh(As)
        b = V.T @ gs
        _, pred_gn = _step(w, b, V, 0.0)
        if pred_gn <= ftol * cost:
            status = 2
            break
        taken = False
        while nfev < max_nfev:
            z, pred = _step(w, b, V, lam)
            if not pred > 0:
                break
            xn = x + z / D
            cn = total_cost(blocks, xn)
            nfev += 1
            rho = (cost - cn) / pred
            if rho > ACCEPT:
                small_x = float(np.linalg.norm(z)) <= xtol * (xtol + float(np.linalg.norm(D * x)))
                x = xn
                if lam > 0:
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    if lam < RCOND * max(float(w[-1]), 0.0):
                        lam = 0.0
                nu = 2.0
                A, g, cost = information(blocks, x)
                nfev += 1
                njev += 1
                taken = True
                if small_x:
                    status = 3
                break
            lam = lam * nu if lam > 0 else 1e-3 * max(float(w[-1]), 1e-300)
            nu *= 2.0
        if status or not taken:
            if not taken and nfev < max_nfev:
                status = 4  # no step reduces the cost: the minimum within rounding
            break
    messages = {0: "the maximum number of function evaluations is exceeded",
                1: "gtol: the gradient is orthogonal to the Jacobian's columns",
                2: "ftol: the predicted reduction of the cost is below ftol",
                3: "xtol: the step is below xtol of the parameters",
                4: "no step reduces the cost further (the minimum within rounding)"}
    from scipy.optimize import OptimizeResult  # on use: scipy.optimize costs a CLI call 0.3 s

    return OptimizeResult(x=x, cost=cost, info=A, grad=g, nfev=nfev, njev=njev,
                          status=status, success=status > 0, message=messages[status])


__all__ = [
    "ACCEPT",
    "RCOND",
    "Accumulating",
    "dense_normal_equations",
    "information",
    "information_covariance",
    "levenberg_marquardt",
    "total_cost",
]
