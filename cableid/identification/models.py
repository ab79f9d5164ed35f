"""Measurement models of identification: residuals, Jacobians and noise models, vectorised.

Parameters are packed in one vector ``theta`` described by a
:class:`~cableid.identification.layout.Layout` of named groups (``anchors`` (n, d),
``offsets`` (n,), ``friction`` (n, 5)); the Jacobians fill the columns of the groups they
differentiate by (:meth:`Layout.slice <cableid.identification.layout.Layout.slice>`).

Models (shapes: N samples, n cables, d dimensions):

* **kinematic** ``r_ki = |a_i - p_k| - e_ki - o_i`` [m] with camera position ``p`` and encoder
  length ``e``. Its noise is ``-u_k . dp + de``, so per sample the covariance is
  ``sigma_p^2 U U^T + sigma_e^2 I`` (n, n) (:func:`cableid.model.kinematics.length_covariance`):
  camera noise along the cable directions, encoder noise in every cable. Whitening with it is
  the first-order errors-in-variables maximum likelihood: the part of the residual the camera
  cannot explain (orthogonal to the columns of ``U``) is weighted by the encoder noise and
  carries most of the information when ``n > d``.
* **force** ``r_k = sum_i tau_ki u_ki - m (p_ddot_k - g)`` [N] (contract dynamics), with
  ``u_i = (a_i - p)/|a_i - p|`` exact, for any n and d, with gravity and during motion. The
  tension is measured, or ``command + friction(l_dot)`` when the run has no load cells (friction
  from the dynamics, stacked over time - unbiased, unlike the thesis' ``A^+`` projection).
  With encoder lengths the platform position in ``u_i`` is not the camera's but the one the
  lengths give, ``p*(theta)`` (least squares over the cables, :func:`length_positions`), and
  the Jacobian carries ``dp*/dtheta``: camera errors, slow after smoothing and multiplied by the
  cable stiffness ``sum tau_i (I - u_i u_i^T)/l_i`` of the internal tensions, would otherwise
  be common to the kinematic and force residuals and bias the joint fit.
* **friction** ``measured - command = phi(l_dot) theta_f`` [N] per cable (thesis eq. 5.20-5.23),
  linear.
"""

from __future__ import annotations

import numpy as np

from cableid.identification.chi2 import chi2_median
from cableid.identification.layout import Layout
from cableid.model.friction import stribeck_regressor
from cableid.model.kinematics import unit_vectors_and_lengths
from cableid.model.robot import Robot


# -- kinematic -------------------------------------------------------------------------------
def kinematic_residuals(anchors: np.ndarray, offsets: np.ndarray, p: np.ndarray,
                        encoder: np.ndarray) -> np.ndarray:
    """``|a_i - p_k| - e_ki - o_i`` [m], shape (N, n)."""
    return np.linalg.norm(anchors[None] - p[:, None, :], axis=-1) - encoder - offsets


def whitening(cov: np.ndarray) -> np.ndarray:
    """Whitening matrices ``W`` with ``W^T W = cov^-1`` (inverse Cholesky factor), (..., m, m)."""
    L = np.linalg.cholesky(cov)
    return np.linalg.inv(L)


def kinematic_noise(r: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """Robust camera and encoder noise [m] from kinematic residuals.

    ``r = -U dp + de``: the least-squares ``dp`` of each sample gives the camera noise
    (``|dp|^2 ~ sigma_p^2 chi2(d)``) and the part orthogonal to ``U`` the encoder noise
    (``|r_perp|^2 ~ sigma_e^2 chi2(n - d)``); medians make both insensitive to glitches.

    Parameters
    ----------
    r : ndarray, shape (N, n)
    u : ndarray, shape (N, n, d)

    Returns
    -------
    sigma_p, sigma_e : float
    """
    _, n, d = u.shape
    UtU = np.einsum("kid,kie->kde", u, u)
    Utr = np.einsum("kid,ki->kd", u, r)
    dp = np.linalg.solve(UtU, Utr[..., None])[..., 0]
    perp = r - np.einsum("kid,kd->ki", u, dp)
    sp2 = np.median(np.sum(dp**2, axis=1)) / chi2_median(d)
    se2 = np.median(np.sum(perp**2, axis=1)) / chi2_median(n - d) if n > d else 1e-12
    return float(np.sqrt(max(sp2, 1e-18))), float(np.sqrt(max(se2, 1e-18)))


def kinematic_jacobian(W: np.ndarray, u: np.ndarray, layout: Layout) -> np.ndarray:
    """Whitened Jacobian of the kinematic residuals, shape (N, n, layout.size).

    ``d r_i / d a_i = u_i``, ``d r_i / d o_i = -1``; rows are then mixed by ``W`` (N, n, n).
    """
    N, n, d = u.shape
    J = np.zeros((N, n, layout.size))
    J[:, :, layout.slice("anchors")] = (W[:, :, :, None] * u[:, None, :, :]).reshape(N, n, n * d)
    if "offsets" in layout:
        J[:, :, layout.slice("offsets")] = -W
    return J


# -- force -----------------------------------------------------------------------------------
def force_residuals(anchors: np.ndarray, p: np.ndarray, p_ddot: np.ndarray, tension: np.ndarray,
                    mass: float, gravity: np.ndarray) -> np.ndarray:
    """``sum_i tau_i u_i - m (p_ddot - g)`` [N], shape (N, d)."""
    u, _ = unit_vectors_and_lengths(anchors, p)
    return np.einsum("kid,ki->kd", u, tension) - mass * (p_ddot - gravity)


def _tension_projections(u: np.ndarray, lengths: np.ndarray, tension: np.ndarray) -> np.ndarray:
    """``tau_i (I - u_i u_i^T) / l_i`` per sample and cable, (N, n, d, d): the derivative of
    ``tau_i u_i`` by the anchor ``a_i`` (and minus that by the platform position)."""
    d = u.shape[-1]
    proj = np.eye(d)[None, None] - u[..., :, None] * u[..., None, :]
    return proj * (tension / lengths)[..., None, None]


def cable_stiffness(anchors: np.ndarray, p: np.ndarray, tension: np.ndarray) -> np.ndarray:
    """``K = sum_i tau_i (I - u_i u_i^T) / l_i`` [N/m], (N, d, d): the force balance's
    residual changes by ``-K dp`` when the platform moves by ``dp`` at fixed tensions."""
    u, lengths = unit_vectors_and_lengths(anchors, p)
    return _tension_projections(u, lengths, tension).sum(axis=1)


def _force_jacobian_terms(anchors: np.ndarray, p: np.ndarray, tension: np.ndarray,
                          Wf: np.ndarray, layout: Layout, friction_phi: np.ndarray | None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`force_jacobian`, plus the unit vectors (N, n, d) and the tension projections
    (N, n, d, d) it was built from."""
    u, lengths = unit_vectors_and_lengths(anchors, p)
    N, n, d = u.shape
    Ja = _tension_projections(u, lengths, tension)  # (N, n, d(out), d(param))
    J = np.zeros((N, d, layout.size))
    J[:, :, layout.slice("anchors")] = np.einsum("ef,kifj->keij", Wf, Ja).reshape(N, d, n * d)
    if "friction" in layout and friction_phi is not None:
        Jf = u[..., :, None] * friction_phi[..., None, :]  # (N, n, d, 5)
        J[:, :, layout.slice("friction")] = np.einsum("ef,kifm->keim", Wf, Jf).reshape(
            N, d, 5 * n)
    return J, u, Ja


def force_jacobian(anchors: np.ndarray, p: np.ndarray, tension: np.ndarray, Wf: np.ndarray,
                   layout: Layout, friction_phi: np.ndarray | None = None) -> np.ndarray:
    """Whitened Jacobian of the force residuals, shape (N, d, layout.size).

    ``d r / d a_i = tau_i (I - u_i u_i^T) / l_i``; with friction from the dynamics
    ``d r / d theta_fi = u_i phi_i^T`` (``friction_phi`` (N, n, 5)). ``Wf`` (d, d) whitens.
    """
    return _force_jacobian_terms(anchors, p, tension, Wf, layout, friction_phi)[0]


def length_positions(anchors: np.ndarray, offsets: np.ndarray, encoder: np.ndarray,
                     p0: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Platform positions the cable lengths give: ``argmin_p sum_i (|a_i - p| - e_i - o_i)^2``.

    Gauss-Newton from ``p0`` (camera or smoothed positions, within millimetres), vectorised over
    samples.

    Parameters
    ----------
    anchors : ndarray, shape (n, d)
    offsets : ndarray, shape (n,)
    encoder : ndarray, shape (N, n)
        Encoder lengths [m].
    p0 : ndarray, shape (N, d)
        Starting positions [m].

    Returns
    -------
    ndarray, shape (N, d)
    """
    p = np.array(p0, dtype=float)
    for _ in range(iterations):
        u, lengths = unit_vectors_and_lengths(anchors, p)
        r = lengths - encoder - offsets
        UtU = np.einsum("kid,kie->kde", u, u)
        p = p + np.linalg.solve(UtU, np.einsum("kid,ki->kd", u, r)[..., None])[..., 0]
    return p


def length_position_jacobian(anchors: np.ndarray, p: np.ndarray, tension: np.ndarray,
                             Wf: np.ndarray, layout: Layout,
                             friction_phi: np.ndarray | None = None) -> np.ndarray:
    """Whitened Jacobian of the force residuals at ``p = p*(theta)`` (N, d, layout.size).

    ``d r / d theta = d r / d theta |_p + (d r / d p) dp*/dtheta`` with
    ``d r / d p = -K``, ``K = sum_i tau_i (I - u_i u_i^T)/l_i`` and
    ``dp*/dtheta = (U^T U)^-1 U^T d r_kin/d theta`` (``d r_kin,i / d a_i = u_i^T``,
    ``d r_kin,i / d o_i = -1``).
    """
    J, u, Ja = _force_jacobian_terms(anchors, p, tension, Wf, layout, friction_phi)
    N, n, d = u.shape
    K = Ja.sum(axis=1)  # cable_stiffness, (N, d, d)
    UtU = np.einsum("kid,kie->kde", u, u)
    M = np.linalg.solve(UtU, np.transpose(u, (0, 2, 1)))  # (N, d, n)
    WK = np.einsum("ef,kfg->keg", Wf, K)  # (N, d, d)
    WKM = np.einsum("keg,kgi->kei", WK, M)  # (N, d, n)
    # anchors: -K M_i u_i^T ; offsets: +K M_i
    J[:, :, layout.slice("anchors")] -= (WKM[..., None] * u[:, None, :, :]).reshape(N, d, n * d)
    if "offsets" in layout:
        J[:, :, layout.slice("offsets")] += WKM
    return J


# -- friction --------------------------------------------------------------------------------
def friction_phi(robot: Robot, ldot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stribeck regressors of every cable: phi (N, n, 5) and valid (N, n) (outside deadband)."""
    N, n = ldot.shape
    phi = np.zeros((N, n, 5))
    valid = np.zeros((N, n), dtype=bool)
    for i, c in enumerate(robot.cables):
        f = c.friction
        if f is None:
            continue
        phi[:, i], valid[:, i] = stribeck_regressor(
            ldot[:, i], f.stribeck_velocity_1, f.stribeck_velocity_2, f.deadband
        )
    return phi, valid


def autocorrelation_time(x: np.ndarray, max_lag: int = 500) -> float:
    """Integrated autocorrelation time (>= 1) of residual series ``x`` (N,) or (N, m).

    ``1 + 2 sum_k rho_k`` summed until the autocorrelation first drops below 0.05; the
    information of correlated samples is this many times smaller than if they were white.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    x = x - x.mean(axis=0)
    N = x.shape[0]
    if N < 20:
        return 1.0
    var = float(np.sum(x * x))
    if var <= 0:
        return 1.0
    nfft = 1 << int(np.ceil(np.log2(2 * N)))
    f = np.fft.rfft(x, nfft, axis=0)
    ac = np.fft.irfft(np.sum(np.abs(f) ** 2, axis=1), nfft)[: min(max_lag, N // 4)] / var
    tau = 1.0
    for k in range(1, ac.shape[0]):
        if ac[k] < 0.05:
            break
        tau += 2.0 * ac[k]
    return float(tau)


__all__ = [
    "autocorrelation_time",
    "cable_stiffness",
    "force_jacobian",
    "force_residuals",
    "friction_phi",
    "kinematic_jacobian",
    "kinematic_noise",
    "kinematic_residuals",
    "length_position_jacobian",
    "length_positions",
    "whitening",
]
