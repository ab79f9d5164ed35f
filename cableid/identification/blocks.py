"""Residual blocks of the offline fit: whitened residuals, Jacobians and noise models of one
measurement model over one run, constructed complete (samples, times, name) and then refined by
the fit (noise, inliers, autocorrelation time, weight).

* :class:`KinematicBlock` — the kinematic model at the camera stamps (lengths and camera);
* :class:`ForceBlock` — the force balance at the camera stamps, with measured tensions
  (``name = "force"``) or with commands plus friction from the dynamics (``name =
  "dynamics"``, Stribeck regressors ``phi``).

Both read their parameters from ``theta`` by group name
(:class:`~cableid.identification.layout.Layout`).

**Pose latency** (a ``latency`` group, ``tau``): a pose stamped t shows the platform where it
was at t - tau, while the cable streams show time t. The models keep every measurement where
it is and move the platform to time t instead, with the smoothed motion:
``p(t) = p_k + tau v_k + tau^2 a_k / 2`` (camera positions, kinematic block) and
``p_ddot(t) = a(t_k + tau)`` (interpolated smoothed acceleration, force block). Re-sampling the
noisy encoder or load-cell streams at ``t - tau`` instead would change how their noise
averages with ``tau`` (half-way between two samples the variance halves), which pulls the
estimate towards such points; the smoothed motion carries no such structure.
"""

from __future__ import annotations

import numpy as np

from cableid.identification.chi2 import chi2_isf
from cableid.identification.layout import Layout
from cableid.identification.models import (
    autocorrelation_time,
    force_jacobian,
    force_residuals,
    kinematic_jacobian,
    kinematic_noise,
    kinematic_residuals,
    length_position_jacobian,
    length_positions,
    whitening,
)
from cableid.identification.normal_equations import DenseNormalEquations
from cableid.model.kinematics import length_covariance, unit_vectors_and_lengths

REJECT_TAIL = 1e-4
"""Samples whose whitened squared residual is beyond this chi-square tail are outliers."""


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


class KinematicBlock(DenseNormalEquations):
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
    t : ndarray, shape (N,), optional
        Sample times [s] (default: sample numbers).
    name : str
        Name of the block in the result (``kinematic``).
    motion : (ndarray, ndarray), optional
        Smoothed velocity [m/s] and acceleration [m/s^2] (N, d) at the samples: with a
        ``latency`` group the platform is moved to the encoders' time,
        ``p + tau v + tau^2 a / 2``; without one they serve the residuals' lag
        (:func:`~cableid.identification.diagnose.residual_lag`).
    """

    def __init__(self, p: np.ndarray, encoder: np.ndarray, layout: Layout, sigma_p: float,
                 sigma_e: float, *, t: np.ndarray | None = None,
                 name: str = "kinematic",
                 motion: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.name = name
        self.p0 = p
        self.smooth_motion = motion  # also for the residuals' lag (diagnose.residual_lag)
        self.motion = motion if "latency" in layout else None
        self.e = encoder
        self.layout = layout
        self.sigma_p = sigma_p
        self.sigma_e = sigma_e
        self.keep = np.ones(p.shape[0], dtype=bool)
        self.tau = 1.0
        self.W: np.ndarray = np.broadcast_to(np.eye(encoder.shape[1]),
                                             (p.shape[0], encoder.shape[1], encoder.shape[1]))
        self.t = np.arange(p.shape[0], dtype=float) if t is None else t
        self._tau_cache: tuple[float, np.ndarray] | None = None

    @property
    def p(self) -> np.ndarray:
        """Camera positions (N, d) at the pose stamps (latency 0)."""
        return self.p0

    def positions(self, theta: np.ndarray) -> np.ndarray:
        """Platform positions (N, d) at the encoders' time: with a latency group
        ``p + tau v + tau^2 a / 2``, else the camera's."""
        if self.motion is None:
            return self.p0
        tau = float(self.layout.get(theta, "latency")[0])
        if self._tau_cache is None or self._tau_cache[0] != tau:
            v, acc = self.motion
            self._tau_cache = (tau, self.p0 + tau * v + 0.5 * tau * tau * acc)
        return self._tau_cache[1]

    def _anchors_offsets(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = self.layout.get(theta, "anchors")
        o = self.layout.get(theta, "offsets", np.zeros(self.layout.n))
        return a, o

    def set_whitening(self, theta: np.ndarray) -> None:
        a = self.layout.get(theta, "anchors")
        u, _ = unit_vectors_and_lengths(a, self.positions(theta)[self.keep])
        self.W = whitening(length_covariance(u, self.sigma_p, self.sigma_e))

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Unwhitened residuals [m] (N_kept, n)."""
        a, o = self._anchors_offsets(theta)
        k = self.keep if keep is None else keep
        return kinematic_residuals(a, o, self.positions(theta)[k], self.e[k])

    def residual(self, theta: np.ndarray) -> np.ndarray:
        r = self.raw(theta)
        return (np.einsum("kij,kj->ki", self.W, r) / np.sqrt(self.tau)).ravel()

    def latency_column(self, theta: np.ndarray) -> np.ndarray:
        """Whitened derivative of the residuals (N_kept * n,) by the pose latency:
        ``dr_i/dtau = -u_i . (v + tau a)`` (the motion must be given)."""
        assert self.smooth_motion is not None
        a = self.layout.get(theta, "anchors")
        u, _ = unit_vectors_and_lengths(a, self.positions(theta)[self.keep])
        tau = float(self.layout.get(theta, "latency")[0]) if "latency" in self.layout else 0.0
        v, acc = self.smooth_motion
        dr = -np.einsum("kid,kd->ki", u, v[self.keep] + tau * acc[self.keep])
        return (np.einsum("kij,kj->ki", self.W, dr) / np.sqrt(self.tau)).ravel()

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        a = self.layout.get(theta, "anchors")
        u, _ = unit_vectors_and_lengths(a, self.positions(theta)[self.keep])
        J = kinematic_jacobian(self.W, u, self.layout) / np.sqrt(self.tau)
        J = J.reshape(-1, self.layout.size)
        if self.motion is not None:
            J[:, self.layout.slice("latency")] = self.latency_column(theta)[:, None]
        return J

    def refine(self, theta: np.ndarray) -> None:
        """Re-estimate the noise, reject outliers, set the autocorrelation time."""
        a = self.layout.get(theta, "anchors")
        everything = np.ones(self.p.shape[0], dtype=bool)
        r = self.raw(theta, everything)
        u, _ = unit_vectors_and_lengths(a, self.positions(theta))
        sp, se = kinematic_noise(r[self.keep], u[self.keep])
        self.sigma_p, self.sigma_e = max(sp, 1e-7), max(se, 1e-8)
        W = whitening(length_covariance(u, self.sigma_p, self.sigma_e))
        w = np.einsum("kij,kj->ki", W, r)
        chi2 = np.sum(w * w, axis=1)
        n = self.layout.n
        self.keep = chi2 < chi2_isf(REJECT_TAIL, n)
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


class ForceBlock(DenseNormalEquations):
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
        not ``p``, which is only the starting point; used when the layout holds ``offsets``.
    t : ndarray, shape (N,), optional
        Sample times [s] (default: sample numbers).
    name : str
        ``force`` (measured tensions) or ``dynamics`` (commands plus friction).
    acceleration : (ndarray, ndarray), optional
        The smoothed acceleration on the pose stamps (times (M,), values (M, d)): with a
        ``latency`` group ``p_ddot`` is taken at ``t + tau`` from it (the platform at the
        cable streams' time); the latency's Jacobian column is then a central difference.
    """

    def __init__(self, p: np.ndarray, p_ddot: np.ndarray, tension: np.ndarray, mass: float,
                 gravity: np.ndarray, layout: Layout, *, phi: np.ndarray | None = None,
                 encoder: np.ndarray | None = None, t: np.ndarray | None = None,
                 name: str = "force",
                 acceleration: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.name = name
        self.p = p
        self.encoder = encoder if "offsets" in layout else None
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
        self.t = np.arange(p.shape[0], dtype=float) if t is None else t
        self.inflation = 1.0
        self.acceleration = acceleration if "latency" in layout else None

    def p_ddot(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Platform acceleration (N_kept, d) at the cable streams' time."""
        if self.acceleration is None:
            return self.acc[keep]
        tau = float(self.layout.get(theta, "latency")[0])
        ts, a = self.acceleration
        t = self.t[keep] + tau
        return np.stack([np.interp(t, ts, a[:, j]) for j in range(a.shape[1])], axis=1)

    def tension(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        t = self.tension0[keep]
        fr = self.layout.get(theta, "friction", None)
        if self.phi is not None and fr is not None:
            t = t + np.einsum("kim,im->ki", self.phi[keep], fr)
        return t

    def positions(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Platform positions [m] (N_kept, d) in the cable directions."""
        if self.encoder is None:
            return self.p[keep]
        a = self.layout.get(theta, "anchors")
        o = self.layout.get(theta, "offsets")
        return length_positions(a, o, self.encoder[keep], self.p[keep])

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Unwhitened residuals [N] (N_kept, d)."""
        k = self.keep if keep is None else keep
        a = self.layout.get(theta, "anchors")
        return force_residuals(a, self.positions(theta, k), self.p_ddot(theta, k),
                               self.tension(theta, k), self.mass, self.gravity)

    def residual(self, theta: np.ndarray) -> np.ndarray:
        return (self.raw(theta) @ self.Wf.T / np.sqrt(self.tau * self.inflation)).ravel()

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        a = self.layout.get(theta, "anchors")
        phi = None if self.phi is None else self.phi[self.keep]
        jac = force_jacobian if self.encoder is None else length_position_jacobian
        J = jac(a, self.positions(theta, self.keep), self.tension(theta, self.keep), self.Wf,
                self.layout, phi)
        if self.acceleration is not None:
            # dr/dtau = -m d p_ddot(t + tau)/dtau: a central difference of the smooth motion
            at = self.layout.slice("latency").start
            h = 1e-4
            up, down = theta.copy(), theta.copy()
            up[at] += h
            down[at] -= h
            diff = self.p_ddot(up, self.keep) - self.p_ddot(down, self.keep)
            J[:, :, at] = (-self.mass * diff / (2 * h)) @ self.Wf.T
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
        self.keep = self._inliers(chi2, r.shape[1])
        self.tau = 1.0
        self.tau = max(autocorrelation_time(w[self.keep]),
                       score_inflation(self.jacobian(theta), self.residual(theta), self.n_used)
                       / self.inflation)

    def _inliers(self, chi2: np.ndarray, k: int) -> np.ndarray:
        """The samples kept: whitened squared residual (``k`` dof) below the rejection tail."""
        return chi2 < chi2_isf(REJECT_TAIL, k)

    @property
    def n_used(self) -> int:
        return int(self.keep.sum())

    def weigh(self, theta: np.ndarray, cov: np.ndarray) -> None:
        """Noise, inliers and weight of the force model at an estimate ``theta`` (covariance
        ``cov``) found without it: whitening, outlier rejection and autocorrelation time
        (:meth:`refine`), then the Birge-ratio inflation (:func:`birge_ratio`)."""
        self.set_whitening(theta)
        self.refine(theta)
        self.inflation = birge_ratio(self, theta, cov)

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
    return score_spread_inflation(g, J.T @ J, batches)


def score_spread_inflation(g: np.ndarray, info: np.ndarray, batches: int = 20) -> float:
    """:func:`score_inflation` from the per-sample scores ``g`` (N, P) and the information
    ``info = J^T J`` (P, P) (a block that never forms its whole Jacobian)."""
    n_samples = g.shape[0]
    if n_samples < 4 * batches:
        return 1.0
    edges = np.linspace(0, n_samples, batches + 1).astype(int)
    G = np.add.reduceat(g, edges[:-1], axis=0)
    G = G - G.mean(axis=0)
    S = G.T @ G * batches / (batches - 1)
    Ci = np.linalg.pinv(info, hermitian=True)
    rank = max(1, int(np.linalg.matrix_rank(info, hermitian=True)))
    return max(1.0, float(np.trace(Ci @ S)) / rank)


def birge_ratio(force: ForceBlock, theta: np.ndarray, cov: np.ndarray) -> float:
    """Consistency of the force model with an estimate from the other models.

    The Gauss-Newton step the force block alone would take from ``theta`` (estimated without
    it, covariance ``cov``) is compared with its expected size: ``H = d^T (C_f + C_0)^-1 d``
    over the anchor coordinates is chi-square with ``n*d`` degrees of freedom when both agree.
    Returns ``max(1, H / (n*d))``, the factor by which the force block's covariance must grow
    to be consistent (unmodelled acceleration or tension errors show up here).
    """
    anchors = force.layout.slice("anchors")
    J = force.jacobian(theta)[:, anchors]
    r = force.residual(theta)
    info = J.T @ J
    Cf = np.linalg.pinv(info, hermitian=True)
    step = -Cf @ (J.T @ r)
    C = Cf + cov[anchors, anchors]
    H = float(step @ np.linalg.pinv(C, hermitian=True) @ step)
    return max(1.0, H / J.shape[1])



__all__ = ["REJECT_TAIL", "Block", "ForceBlock", "KinematicBlock", "birge_ratio", "robust_cov",
           "score_inflation", "score_spread_inflation"]
