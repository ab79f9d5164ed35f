"""Offline estimators: weighted (nonlinear) least squares with robust loss, outlier rejection
and an honest covariance.

:func:`fit_nls` fits anchors, length offsets and (optionally) friction from the kinematic and
force models of :mod:`cableid.identification.models`, each whitened by its noise model, with
``scipy.optimize.least_squares``:

1. a robust pass (``soft_l1`` loss) from the starting point, with isotropic length noise;
2. noise re-estimated from the residuals (camera and encoder noise from the kinematic
   residuals, a robust covariance of the force residuals), samples whose whitened residual is
   beyond the 1e-4 tail of its chi-square distribution rejected (camera glitches), the
   information of each block divided by the integrated autocorrelation time of its residuals
   (smoothed accelerations are not white);
3. plain least squares on the inliers, twice, the covariance ``(J^T J)^-1`` of the whitened
   Jacobian at the solution.

:func:`fit_linear_friction` fits friction from load cells (``measured - command``) per cable by
weighted linear least squares with covariance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, stats

from cableid.identification.models import (
    Layout,
    autocorrelation_time,
    cable_units,
    force_jacobian,
    force_residuals,
    kinematic_covariance,
    kinematic_jacobian,
    kinematic_noise,
    kinematic_residuals,
    length_position_jacobian,
    length_positions,
    whitening,
)

REJECT_TAIL = 1e-4
"""Samples whose whitened squared residual is beyond this chi-square tail are outliers."""

ROBUST_SAMPLES = 1000
"""At most this many samples per block enter the first, robust pass."""


def robust_cov(r: np.ndarray) -> np.ndarray:
    """Robust covariance (d, d) of residual rows ``r`` (N, d): MAD scales, 5-sigma clipped."""
    med = np.median(r, axis=0)
    mad = 1.4826 * np.median(np.abs(r - med), axis=0)
    mad = np.maximum(mad, 1e-12)
    ok = np.all(np.abs(r - med) < 5 * mad, axis=1)
    x = r[ok] if ok.sum() > r.shape[1] + 2 else r
    c = np.cov(x, rowvar=False).reshape(r.shape[1], r.shape[1])
    # 5-sigma clipping of a Gaussian loses almost nothing: no correction needed
    return c + 1e-18 * np.eye(r.shape[1])


class KinematicBlock:
    """Whitened kinematic residuals at the pose stamps.

    Parameters
    ----------
    p : ndarray, shape (N, d)
        Camera positions [m].
    encoder : ndarray, shape (N, n)
        Encoder lengths at the pose stamps [m].
    layout : Layout
    sigma_p, sigma_e : float
        Initial camera and encoder noise [m].
    """

    name = "kinematic"

    def __init__(self, p: np.ndarray, encoder: np.ndarray, layout: Layout, sigma_p: float,
                 sigma_e: float) -> None:
        self.p = p
        self.e = encoder
        self.layout = layout
        self.sigma_p = sigma_p
        self.sigma_e = sigma_e
        self.keep = np.ones(p.shape[0], dtype=bool)
        self.tau = 1.0
        self.W: np.ndarray = np.broadcast_to(np.eye(encoder.shape[1]),
                                             (p.shape[0], encoder.shape[1], encoder.shape[1]))
        self.t = np.arange(p.shape[0], dtype=float)

    def set_whitening(self, theta: np.ndarray) -> None:
        a, _, _ = self.layout.unpack(theta)
        u, _ = cable_units(a, self.p[self.keep])
        self.W = whitening(kinematic_covariance(u, self.sigma_p, self.sigma_e))

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Unwhitened residuals [m] (N_kept, n)."""
        a, o, _ = self.layout.unpack(theta)
        k = self.keep if keep is None else keep
        return kinematic_residuals(a, o, self.p[k], self.e[k])

    def residual(self, theta: np.ndarray) -> np.ndarray:
        r = self.raw(theta)
        return (np.einsum("kij,kj->ki", self.W, r) / np.sqrt(self.tau)).ravel()

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        a, _, _ = self.layout.unpack(theta)
        u, _ = cable_units(a, self.p[self.keep])
        J = kinematic_jacobian(self.W, u, self.layout) / np.sqrt(self.tau)
        return J.reshape(-1, self.layout.size)

    def refine(self, theta: np.ndarray) -> None:
        """Re-estimate the noise, reject outliers, set the autocorrelation time."""
        a, _, _ = self.layout.unpack(theta)
        everything = np.ones(self.p.shape[0], dtype=bool)
        r = self.raw(theta, everything)
        u, _ = cable_units(a, self.p)
        sp, se = kinematic_noise(r[self.keep], u[self.keep])
        self.sigma_p, self.sigma_e = max(sp, 1e-7), max(se, 1e-8)
        W = whitening(kinematic_covariance(u, self.sigma_p, self.sigma_e))
        w = np.einsum("kij,kj->ki", W, r)
        chi2 = np.sum(w * w, axis=1)
        n = self.layout.n
        self.keep = chi2 < stats.chi2.isf(REJECT_TAIL, n)
        self.W = W[self.keep]
        self.tau = 1.0
        self.tau = max(autocorrelation_time(w[self.keep]),
                       score_inflation(self.jacobian(theta), self.residual(theta), self.n_used))

    @property
    def n_used(self) -> int:
        return int(self.keep.sum())

    def rms(self, theta: np.ndarray) -> float:
        """RMS of the unwhitened residuals of the inliers [m]."""
        return float(np.sqrt(np.mean(self.raw(theta) ** 2)))


class ForceBlock:
    """Whitened force-balance residuals at the pose stamps.

    Parameters
    ----------
    p, p_ddot : ndarray, shape (N, d)
        Smoothed position [m] and acceleration [m/s^2].
    tension : ndarray, shape (N, n)
        Measured tensions [N]; or, with ``phi`` given, commanded tensions (the friction the
        model adds is then estimated).
    mass : float
    gravity : ndarray, shape (d,)
    layout : Layout
    phi : ndarray, shape (N, n, 5), optional
        Stribeck regressors (friction from the dynamics).
    encoder : ndarray, shape (N, n), optional
        Encoder lengths: the cable directions then use the positions the lengths give for the
        current anchors and offsets (:func:`~cableid.identification.models.length_positions`),
        not ``p``, which is only the starting point; requires ``layout.offsets``.
    """

    name = "force"

    def __init__(self, p: np.ndarray, p_ddot: np.ndarray, tension: np.ndarray, mass: float,
                 gravity: np.ndarray, layout: Layout, phi: np.ndarray | None = None,
                 encoder: np.ndarray | None = None) -> None:
        self.p = p
        self.encoder = encoder if layout.offsets else None
        self.acc = p_ddot
        self.tension0 = tension
        self.mass = mass
        self.gravity = gravity
        self.layout = layout
        self.phi = phi
        self.keep = np.ones(p.shape[0], dtype=bool)
        self.tau = 1.0
        self.Wf = np.eye(p.shape[1])
        self.cov = np.eye(p.shape[1])
        self.t = np.arange(p.shape[0], dtype=float)
        self.inflation = 1.0

    def tension(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        t = self.tension0[keep]
        if self.phi is not None and self.layout.friction:
            _, _, fr = self.layout.unpack(theta)
            assert fr is not None
            t = t + np.einsum("kim,im->ki", self.phi[keep], fr)
        return t

    def positions(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Platform positions [m] (N_kept, d) in the cable directions."""
        if self.encoder is None:
            return self.p[keep]
        a, o, _ = self.layout.unpack(theta)
        return length_positions(a, o, self.encoder[keep], self.p[keep])

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Unwhitened residuals [N] (N_kept, d)."""
        k = self.keep if keep is None else keep
        a, _, _ = self.layout.unpack(theta)
        return force_residuals(a, self.positions(theta, k), self.acc[k],
                               self.tension(theta, k), self.mass, self.gravity)

    def residual(self, theta: np.ndarray) -> np.ndarray:
        return (self.raw(theta) @ self.Wf.T / np.sqrt(self.tau * self.inflation)).ravel()

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        a, _, _ = self.layout.unpack(theta)
        phi = None if self.phi is None else self.phi[self.keep]
        jac = force_jacobian if self.encoder is None else length_position_jacobian
        J = jac(a, self.positions(theta, self.keep), self.tension(theta, self.keep), self.Wf,
                self.layout, phi)
        return (J / np.sqrt(self.tau * self.inflation)).reshape(-1, self.layout.size)

    def set_whitening(self, theta: np.ndarray) -> None:
        self.cov = robust_cov(self.raw(theta))
        self.Wf = whitening(self.cov)

    def refine(self, theta: np.ndarray) -> None:
        everything = np.ones(self.p.shape[0], dtype=bool)
        r = self.raw(theta, everything)
        self.cov = robust_cov(r[self.keep])
        self.Wf = whitening(self.cov)
        w = r @ self.Wf.T
        chi2 = np.sum(w * w, axis=1)
        self.keep = chi2 < stats.chi2.isf(REJECT_TAIL, self.p.shape[1])
        self.tau = 1.0
        self.tau = max(autocorrelation_time(w[self.keep]),
                       score_inflation(self.jacobian(theta), self.residual(theta), self.n_used)
                       / self.inflation)

    @property
    def n_used(self) -> int:
        return int(self.keep.sum())

    def rms(self, theta: np.ndarray) -> float:
        """RMS of the unwhitened residuals of the inliers [N]."""
        return float(np.sqrt(np.mean(self.raw(theta) ** 2)))


Block = KinematicBlock | ForceBlock


def score_inflation(J: np.ndarray, r: np.ndarray, n_samples: int, batches: int = 20) -> float:
    """How much more the per-sample scores ``J_k^T r_k`` vary than white residuals would make
    them (batch means over ``batches`` contiguous stretches of the run).

    With whitened white residuals the covariance of the summed score is the information
    ``I = J^T J``; slowly varying model errors (smoother lag, tension filtering) add
    correlated scores that the per-sample residual autocorrelation misses when white noise
    dominates the residuals. Returns ``max(1, trace(I^-1 S) / rank)`` with ``S`` the
    batch-means covariance of the score: the factor by which the block's covariance must grow.
    """
    if n_samples < 4 * batches:
        return 1.0
    rows = J.shape[0] // n_samples
    g = np.einsum("krp,kr->kp", J.reshape(n_samples, rows, -1), r.reshape(n_samples, rows))
    edges = np.linspace(0, n_samples, batches + 1).astype(int)
    G = np.add.reduceat(g, edges[:-1], axis=0)
    G = G - G.mean(axis=0)
    S = G.T @ G * batches / (batches - 1)
    info = J.T @ J
    Ci = np.linalg.pinv(info, hermitian=True)
    rank = max(1, int(np.linalg.matrix_rank(info, hermitian=True)))
    return max(1.0, float(np.trace(Ci @ S)) / rank)


def birge_ratio(force: ForceBlock, theta: np.ndarray, cov: np.ndarray, n_anchor: int) -> float:
    """Consistency of the force model with an estimate from the other models.

    The Gauss-Newton step the force block alone would take from ``theta`` (estimated without
    it, covariance ``cov``) is compared with its expected size: ``H = d^T (C_f + C_0)^-1 d``
    over the anchor coordinates is chi-square with ``n*d`` degrees of freedom when both agree.
    Returns ``max(1, H / (n*d))``, the factor by which the force block's covariance must grow
    to be consistent (unmodelled acceleration or tension errors show up here).
    """
    J = force.jacobian(theta)[:, :n_anchor]
    r = force.residual(theta)
    info = J.T @ J
    Cf = np.linalg.pinv(info, hermitian=True)
    step = -Cf @ (J.T @ r)
    C = Cf + cov[:n_anchor, :n_anchor]
    H = float(step @ np.linalg.pinv(C, hermitian=True) @ step)
    return max(1.0, H / n_anchor)


@dataclass
class NLSFit:
    """Result of :func:`fit_nls`.

    Attributes
    ----------
    theta : ndarray, shape (P,)
    cov : ndarray, shape (P, P)
        Covariance of ``theta`` from the whitened Jacobian at the solution.
    info : ndarray, shape (P, P)
        Information matrix ``J^T J``.
    blocks : list of Block
        The residual blocks (noise estimates, inlier masks, autocorrelation times).
    success : bool
    message : str
    nfev : int
    cost : float
        Half the sum of squared whitened residuals at the solution.
    """

    theta: np.ndarray
    cov: np.ndarray
    info: np.ndarray
    blocks: list[Block]
    success: bool
    message: str
    nfev: int
    cost: float
    history: list[np.ndarray] = field(default_factory=list)


def _stack(blocks: list[Block], theta: np.ndarray) -> np.ndarray:
    return np.concatenate([b.residual(theta) for b in blocks])


def _stack_jac(blocks: list[Block], theta: np.ndarray) -> np.ndarray:
    return np.concatenate([b.jacobian(theta) for b in blocks], axis=0)


def _solve(blocks: list[Block], theta: np.ndarray, loss: str,
           lower: np.ndarray | None = None) -> optimize.OptimizeResult:
    del lower
    # "lm" (MINPACK, QR) for plain least squares on every sample; "trf" (robust loss) runs on a
    # subset, where its dense SVD per iteration is cheap
    kw: dict[str, Any]
    if loss == "linear":
        kw = {"method": "lm", "ftol": 1e-12, "xtol": 1e-12, "gtol": 1e-12}
    else:
        kw = {"method": "trf", "loss": loss, "f_scale": 3.0, "ftol": 1e-8, "xtol": 1e-8,
              "gtol": 1e-8}
    return optimize.least_squares(
        lambda x: _stack(blocks, x),
        theta,
        jac=lambda x: _stack_jac(blocks, x),
        x_scale="jac",
        max_nfev=100,
        **kw,
    )


def covariance(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Covariance ``(J^T J)^-1`` (pseudo-inverse where singular) and information ``J^T J``."""
    info = J.T @ J
    scale = np.sqrt(np.maximum(np.diag(info), 1e-300))
    scaled = info / np.outer(scale, scale)
    cov = np.linalg.pinv(scaled, rcond=1e-13, hermitian=True) / np.outer(scale, scale)
    return cov, info


def fit_nls(
    blocks: list[Block],
    theta0: np.ndarray,
    *,
    robust: bool = True,
    passes: int = 2,
    callback: Callable[[str], None] | None = None,
) -> NLSFit:
    """Fit ``theta`` to the whitened residual blocks (see module docstring).

    Parameters
    ----------
    blocks : list of KinematicBlock / ForceBlock
        Their noise settings at entry are the starting assumptions.
    theta0 : ndarray, shape (P,)
        Starting point (nominal robot or a closed-form estimate).
    robust : bool
        Start with a ``soft_l1`` pass and reject outliers.
    passes : int
        Number of noise-refinement + least-squares passes after the first.
    callback : callable, optional
        Called with a short stage name as the fit proceeds (progress reporting).

    Returns
    -------
    NLSFit
    """
    theta = np.asarray(theta0, dtype=float).copy()
    # the robust pass only has to find the basin and expose the glitches: run it on a
    # regular subset of at most ROBUST_SAMPLES samples per block
    for b in blocks:
        stride = max(1, int(np.ceil(b.keep.size / ROBUST_SAMPLES)))
        sub = np.zeros_like(b.keep)
        sub[::stride] = True
        b.keep = b.keep & sub
        b.set_whitening(theta)
    history = [theta.copy()]
    res = _solve(blocks, theta, "soft_l1" if robust else "linear")
    theta = res.x
    for b in blocks:
        b.keep = np.ones_like(b.keep)
    history.append(theta.copy())
    nfev = int(res.nfev)
    if callback:
        callback("robust fit")
    for _ in range(passes):
        for b in blocks:
            b.refine(theta)
        res = _solve(blocks, theta, "linear")
        theta = res.x
        nfev += int(res.nfev)
        history.append(theta.copy())
        if callback:
            callback("refined fit")
    J = _stack_jac(blocks, theta)
    cov, info = covariance(J)
    return NLSFit(theta=theta, cov=cov, info=info, blocks=blocks, success=bool(res.success),
                  message=str(res.message), nfev=nfev, cost=float(res.cost), history=history)


@dataclass(frozen=True)
class FrictionFit:
    """Per-cable friction from load cells (``measured - command = phi theta``).

    Attributes
    ----------
    theta : ndarray, shape (n, 5)
        ``[static_neg, coulomb_neg, static_pos, coulomb_pos, viscous]`` per cable [N, N s/m].
    std : ndarray, shape (n, 5)
    cov : ndarray, shape (n, 5, 5)
    noise : ndarray, shape (n,)
        Residual standard deviation [N].
    rms : ndarray, shape (n,)
    samples : ndarray of int, shape (n,)
        Samples used (outside the deadband, inliers).
    fitted : ndarray of bool, shape (n,)
        Cables whose five parameters the data determined.
    """

    theta: np.ndarray
    std: np.ndarray
    cov: np.ndarray
    noise: np.ndarray
    rms: np.ndarray
    samples: np.ndarray
    fitted: np.ndarray


def fit_linear_friction(z: np.ndarray, phi: np.ndarray, valid: np.ndarray,
                        theta0: np.ndarray) -> FrictionFit:
    """Weighted linear least squares of the stribeck parameters, cable by cable.

    Parameters
    ----------
    z : ndarray, shape (N, n)
        ``measured - command`` [N].
    phi : ndarray, shape (N, n, 5)
        Stribeck regressors at the cable rates.
    valid : ndarray of bool, shape (N, n)
        Samples outside the deadband with finite data.
    theta0 : ndarray, shape (n, 5)
        Values kept for cables, or parameters, the data do not determine (a cable that only
        paid out determines ``static_pos``, ``coulomb_pos`` and ``viscous``; its ``*_neg``
        terms keep ``theta0`` and a NaN std).

    Returns
    -------
    FrictionFit
    """
    N, n = z.shape
    theta = np.array(theta0, dtype=float)
    std = np.full((n, 5), np.nan)
    cov = np.full((n, 5, 5), np.nan)
    noise = np.full(n, np.nan)
    rms = np.full(n, np.nan)
    samples = np.zeros(n, dtype=int)
    fitted = np.zeros(n, dtype=bool)
    for i in range(n):
        ok = valid[:, i] & np.isfinite(z[:, i])
        if ok.sum() < 20:
            continue
        H, y = phi[ok, i], z[ok, i]
        # a cable that moved one way only determines that side's terms (and the viscous one):
        # fit the columns the data excite, keep the others at theta0 (their std stays unknown)
        cols = np.flatnonzero(np.count_nonzero(H, axis=0) >= 10)
        if cols.size == 0:
            continue
        Hc = H[:, cols]
        x, *_ = np.linalg.lstsq(Hc, y, rcond=None)
        r = y - Hc @ x
        s = 1.4826 * np.median(np.abs(r - np.median(r)))
        inl = np.abs(r) < max(5 * s, 1e-12)
        Hc, y = Hc[inl], y[inl]
        info = Hc.T @ Hc
        k = cols.size
        if np.linalg.matrix_rank(info, tol=1e-9 * max(np.trace(info), 1e-300)) < k:
            continue
        x = np.linalg.solve(info, Hc.T @ y)
        r = y - Hc @ x
        var = float(r @ r / max(r.shape[0] - k, 1))
        tau = autocorrelation_time(r)
        c = np.linalg.inv(info) * var * tau
        theta[i, cols] = x
        cov[i][np.ix_(cols, cols)] = c
        std[i, cols] = np.sqrt(np.diag(c))
        noise[i], rms[i] = np.sqrt(var), np.sqrt(np.mean(r * r))
        samples[i] = r.shape[0]
        fitted[i] = True
    return FrictionFit(theta=theta, std=std, cov=cov, noise=noise, rms=rms, samples=samples,
                       fitted=fitted)


__all__ = [
    "REJECT_TAIL",
    "Block",
    "ForceBlock",
    "FrictionFit",
    "KinematicBlock",
    "NLSFit",
    "birge_ratio",
    "covariance",
    "fit_linear_friction",
    "fit_nls",
    "robust_cov",
    "score_inflation",
]
