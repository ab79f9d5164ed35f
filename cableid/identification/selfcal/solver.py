"""Levenberg-Marquardt on the robot parameters with the platform poses profiled out.

Variable projection (Golub-Pereyra, with Kaufman's Jacobian): for the current ``theta`` every
bin's pose is solved on its own (:meth:`Problem.solve_poses`), so the cost is a function of
``theta`` alone, and the step uses the reduced normal equations — the Schur complement of the
pose blocks, accumulated bin by bin::

    A = sum_k Jt_k^T Jt_k - (Jp_k^T Jt_k)^T (Jp_k^T Jp_k)^-1 (Jp_k^T Jt_k)      (P x P)
    g = sum_k Jt_k^T r_k  - (Jp_k^T Jt_k)^T (Jp_k^T Jp_k)^-1 (Jp_k^T r_k)

Memory and time are linear in the number of bins (chunks of :data:`CHUNK`), the linear algebra
is P x P. The prior adds ``1/std^2`` on its diagonal; the gauge directions the data and the
priors leave open are fixed by the linear constraint of :mod:`~.gauge` in every step (a KKT
system), so the iterate stays the geometry closest to the nominal anchors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cableid.identification.selfcal.gauge import Gauge, anchor_metric, basis, find_gauge
from cableid.identification.selfcal.problem import Poses, Problem
from cableid.identification.selfcal.samples import PoseSamples

CHUNK = 8192
"""Bins per chunk of the normal equations."""


@dataclass
class Weights:
    """``1/sigma`` of every bin's rows: lengths (B, n) [1/m], force (B,) [1/N] or None."""

    length: np.ndarray
    force: np.ndarray | None = None

    def take(self, index: np.ndarray | slice) -> Weights:
        return Weights(self.length[index], None if self.force is None else self.force[index])


@dataclass
class Normal:
    """Reduced normal equations of the data at one ``theta`` (free parameters only)."""

    A: np.ndarray
    g: np.ndarray
    cost: float


@dataclass
class FitState:
    """Where the fit ended.

    Attributes
    ----------
    x : ndarray, shape (P_free,)
        Free parameters.
    theta : ndarray, shape (P,)
    poses : Poses
    normal : Normal
        Data normal equations at ``theta``.
    prior_info : ndarray, shape (P_free,)
        ``1/std^2`` of the priors (0 where none).
    gauge : Gauge
    cost : float
        Data + prior cost (sum of squared weighted residuals).
    bin_cost : ndarray, shape (B,)
    iterations : int
    converged : bool
    message : str
    """

    x: np.ndarray
    theta: np.ndarray
    poses: Poses
    normal: Normal
    prior_info: np.ndarray
    gauge: Gauge
    cost: float
    bin_cost: np.ndarray
    iterations: int
    converged: bool
    message: str

    @property
    def info(self) -> np.ndarray:
        """Information of data and priors over the free parameters."""
        return self.normal.A + np.diag(self.prior_info)


def _chunks(B: int) -> list[slice]:
    return [slice(s, min(s + CHUNK, B)) for s in range(0, B, CHUNK)] or [slice(0, 0)]


def normal_equations(problem: Problem, theta: np.ndarray, samples: PoseSamples, poses: Poses,
                     weights: Weights) -> Normal:
    """The data's reduced normal equations at ``theta`` and the poses ``poses`` (solved)."""
    P = problem.n_free
    A = np.zeros((P, P))
    g = np.zeros(P)
    cost = 0.0
    eye = np.eye(problem.dof)
    for sl in _chunks(samples.n_bins):
        idx = np.arange(sl.start, sl.stop)
        w = weights.take(sl)
        sub = samples.subset(idx)
        r, Jp, Jt = problem.evaluate(theta, sub, poses.take(idx), w.length, w.force)
        assert Jt is not None
        Jp[sub.known_mask, :, :problem.robot.dimension] = 0.0  # known positions: not profiled
        Q = np.einsum("kra,krb->kab", Jp, Jp) + 1e-12 * eye
        b = np.einsum("kra,krp->kap", Jp, Jt)
        c = np.einsum("kra,kr->ka", Jp, r)
        X = np.linalg.solve(Q, np.concatenate([b, c[..., None]], axis=2))
        A += np.einsum("krp,krq->pq", Jt, Jt) - np.einsum("kap,kaq->pq", b, X[..., :P])
        g += np.einsum("krp,kr->p", Jt, r) - np.einsum("kap,ka->p", b, X[..., P])
        cost += float(np.sum(r * r))
    return Normal(A=0.5 * (A + A.T), g=g, cost=cost)


def prior_terms(problem: Problem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Diagonal information (P_free,), gradient and cost of the priors at ``x``."""
    std = problem.prior[problem.free]
    nominal = problem.nominal[problem.free]
    info = np.where(np.isfinite(std), 1.0 / np.where(np.isfinite(std), std, 1.0) ** 2, 0.0)
    dev = x - nominal
    return info, info * dev, float(np.sum(info * dev * dev))


def _step(A: np.ndarray, g: np.ndarray, H: np.ndarray, h: np.ndarray, lam: float) -> np.ndarray:
    """``argmin g.d + d^T (A + lam D) d / 2`` subject to ``H^T d = h`` (D = diag(A))."""
    P = A.shape[0]
    D = np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300))
    M = A + lam * np.diag(D) + 1e-14 * np.diag(D)
    s = np.sqrt(D)
    k = H.shape[1]
    K = np.zeros((P + k, P + k))
    K[:P, :P] = M / np.outer(s, s)
    Hs = H / s[:, None]
    if k:
        hn = np.linalg.norm(Hs, axis=0)
        Hs = Hs / hn
        K[:P, P:] = Hs
        K[P:, :P] = Hs.T
        rhs = np.r_[-g / s, h / hn]
    else:
        rhs = -g / s
    try:
        sol = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    return sol[:P] / s


def fit(problem: Problem, samples: PoseSamples, x0: np.ndarray, poses0: Poses,
        weights: Weights, *, gauge: Gauge | None = None, max_iterations: int = 80,
        rtol: float = 1e-10) -> FitState:
    """Levenberg-Marquardt from the free parameters ``x0`` and the poses ``poses0``.

    Parameters
    ----------
    problem : Problem
    samples : PoseSamples
    x0 : ndarray, shape (P_free,)
    poses0 : Poses
        Starting poses (refined at ``x0`` before the first step).
    weights : Weights
    gauge : Gauge, optional
        The open directions (default: found at ``x0`` from the data).
    max_iterations : int
    rtol : float
        Converged when the predicted relative decrease of the cost is below this.

    Returns
    -------
    FitState
    """
    x = np.asarray(x0, dtype=float).copy()
    theta = problem.full(x)
    poses, bins = problem.solve_poses(theta, samples, poses0, weights.length, weights.force)
    nominal = problem.nominal[problem.free]
    metric = anchor_metric(problem)
    lam = 1e-3
    converged, message, done = False, "maximum number of iterations reached", 0
    normal = normal_equations(problem, theta, samples, poses, weights)
    if gauge is None:
        known = samples.known_mask
        gauge = find_gauge(problem, theta,
                           None if samples.known is None else samples.known[known])
    p_info, p_g, p_cost = prior_terms(problem, x)
    cost = float(bins.sum()) + p_cost
    for it in range(1, max_iterations + 1):
        done = it
        A = normal.A + np.diag(p_info)
        g = normal.g + p_g
        H = metric[:, None] * basis(gauge, problem, theta)
        h = -H.T @ (x - nominal)
        accepted = False
        for _ in range(12):
            dx = _step(A, g, H, h, lam)
            x_new = x + dx
            th_new = problem.full(x_new)
            poses_new, bins_new = problem.solve_poses(th_new, samples, poses, weights.length,
                                                      weights.force)
            _, _, pc_new = prior_terms(problem, x_new)
            cost_new = float(bins_new.sum()) + pc_new
            predicted = -(g @ dx + 0.5 * dx @ A @ dx)
            if np.isfinite(cost_new) and cost_new <= cost:
                accepted = True
                break
            lam *= 5.0
        if not accepted:
            converged, message = True, "no step reduces the cost (at a minimum)"
            break
        x, theta, poses, bins = x_new, th_new, poses_new, bins_new
        decrease = cost - cost_new
        cost = cost_new
        lam = max(lam / 4.0, 1e-9)
        normal = normal_equations(problem, theta, samples, poses, weights)
        p_info, p_g, p_cost = prior_terms(problem, x)
        if max(decrease, predicted) <= rtol * max(cost, 1e-300):
            converged, message = True, "the cost stopped decreasing"
            break
    return FitState(x=x, theta=theta, poses=poses, normal=normal, prior_info=p_info,
                    gauge=gauge, cost=cost, bin_cost=bins, iterations=done, converged=converged,
                    message=message)


__all__ = ["CHUNK", "FitState", "Normal", "Weights", "fit", "normal_equations", "prior_terms"]
