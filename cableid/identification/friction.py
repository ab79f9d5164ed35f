"""Friction from load cells: ``measured - command = phi(l_dot) theta_f`` per cable (thesis eq.
5.20-5.23), by weighted linear least squares on the fast cable time base, after the geometry.

(Friction from the dynamics, for runs without load cells, is a parameter group of the offline
fit instead: the ``dynamics`` block of :mod:`cableid.identification.blocks`.)

**Cable rates** (:func:`cable_rates`): the Stribeck regressor switches with the sign of the rate
and bends within ``stribeck_velocity_1`` (~10 mm/s) of zero, so noise on the rate (a few mm/s)
is an error in the regressor that biases the static terms and makes their std far too small
(issue 15: 45 % off at 30-40 reported std with 2 mm/s of noise). The rates are therefore also
taken from the encoder lengths by a Savitzky-Golay derivative
(:func:`~cableid.identification.smoothing.rate_from_positions`, its window the shortest whose
rate noise is :data:`RATE_NOISE_TARGET` of the deadband, from the sample rate and the encoder
noise); the log's velocity is used only when it agrees with them to within
:data:`LOG_RATE_TOLERANCE` times their noise (the log's own rates are then at least as good).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cableid.identification.data import AlignedData, interp_columns
from cableid.identification.models import autocorrelation_time, friction_phi
from cableid.identification.smoothing import (
    rate_from_positions,
    rate_window,
    white_noise_from_differences,
)
from cableid.model.kinematics import unit_vectors_and_lengths
from cableid.model.robot import Robot

MIN_SAMPLES = 20
"""Fewer cable samples with a command than this: no friction fit."""

RATE_NOISE_TARGET = 0.25
"""Rate noise of the encoder-derived cable rates, as a fraction of the smallest deadband."""

LOG_RATE_TOLERANCE = 2.0
"""The log's velocity is used when its robust spread about the encoder-derived rates is within
this many times the latter's own noise."""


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


@dataclass(frozen=True)
class LoadCellFriction:
    """:func:`friction_from_load_cells`: the fit and its residuals.

    Attributes
    ----------
    fit : FrictionFit
    t : ndarray, shape (Nc,)
        Times of the cable samples used [s].
    residuals : ndarray, shape (Nc, n)
        ``measured - command - phi theta`` [N] (NaN inside the deadband).
    note : str
        Where the cable rates came from when not from the log's velocity (for the
        ``[identification]`` table).
    """

    fit: FrictionFit
    t: np.ndarray
    residuals: np.ndarray
    note: str = ""


def cable_rates_at(anchors: np.ndarray, t_src: np.ndarray, v: np.ndarray, p: np.ndarray,
                   t_dst: np.ndarray) -> np.ndarray:
    """Cable rates ``-u . p_dot`` [m/s] (N, n) at ``t_dst`` from the smoothed platform
    position ``p`` and velocity ``v`` at ``t_src``."""
    vi, _ = interp_columns(t_src, v, t_dst, np.inf)
    pi, _ = interp_columns(t_src, p, t_dst, np.inf)
    u, _ = unit_vectors_and_lengths(anchors, pi)
    return -np.einsum("kid,kd->ki", u, vi)


def friction_from_load_cells(data: AlignedData, robot: Robot,
                             anchors: np.ndarray) -> LoadCellFriction | None:
    """Fit every cable's friction on ``measured - command`` at the cable samples.

    Cable rates come from the log's velocity arrays, or from the smoothed platform motion and
    the identified ``anchors`` (n, d). Returns None when fewer than :data:`MIN_SAMPLES` cable
    samples carry a command (or the run has no load cells or commands).
    """
    if data.cable_tension is None or data.cable_command is None:
        return None
    ok = data.cable_command_ok
    t = data.cable_t[ok]
    if t.shape[0] < MIN_SAMPLES:
        return None
    z = data.cable_tension[ok] - data.cable_command[ok]
    ld, rate_ok, note = cable_rates(data, robot, anchors)
    ld, rate_ok = ld[ok], rate_ok[ok]
    phi, valid = friction_phi(robot, ld)
    valid &= rate_ok[:, None]
    theta0 = np.stack([c.friction.theta for c in robot.cables])  # type: ignore[union-attr]
    fit = fit_linear_friction(z, phi, valid, theta0)
    resid = np.where(valid, z - np.einsum("kim,im->ki", phi, fit.theta), np.nan)
    return LoadCellFriction(fit=fit, t=t, residuals=resid, note=note)


def cable_rates(data: AlignedData, robot: Robot, anchors: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, str]:
    """Cable rates [m/s] (Nc, n) at ``data.cable_t`` for the friction fit, a mask (Nc,) of
    usable samples and a note saying where they came from (empty: the log's velocity).

    From the encoder lengths by a Savitzky-Golay derivative unless the log's velocity agrees
    with them (module docstring); without encoder lengths at the cable stamps, the log's
    velocity, else the smoothed platform motion through the identified ``anchors`` (n, d).
    """
    nc = data.cable_t.shape[0]
    logged = data.cable_velocity
    length = data.cable_length
    if logged is not None and not np.isfinite(logged).all():  # a column masked by the reader
        logged = None
    if length is None or not np.all(np.isfinite(length)) or nc < 8:
        if logged is not None:
            return logged, np.ones(nc, dtype=bool), ""
        return (cable_rates_at(anchors, data.t, data.smooth.v, data.smooth.p, data.cable_t),
                np.ones(nc, dtype=bool), "cable rates for friction from the platform motion")
    deadband = min((c.friction.deadband for c in robot.cables if c.friction is not None),
                   default=0.002)
    target = max(RATE_NOISE_TARGET * deadband, 1e-5)
    noise = white_noise_from_differences(length)
    rates, ok = rate_from_positions(data.cable_t, length, noise, target)
    dt = float(np.median(np.diff(data.cable_t)))
    own = [float(_slope_noise(e, dt, target)) for e in noise]
    if logged is not None:
        d = logged[ok] - rates[ok]
        spread = 1.4826 * np.median(np.abs(d - np.median(d, axis=0)), axis=0)
        if np.all(spread <= LOG_RATE_TOLERANCE * np.maximum(own, 1e-6)):
            return logged, np.ones(nc, dtype=bool), ""
        why = (f"the log's velocity scatters by {float(np.max(spread)) * 1000:.2g} mm/s about "
               "them")
    elif data.cable_velocity is not None:
        why = "the log's velocity of some cable is not finite (masked by the reader)"
    else:
        why = "the log has no velocity"
    return rates, ok, (f"cable rates for friction from the encoder lengths (Savitzky-Golay, "
                       f"rate noise {max(own) * 1000:.2g} mm/s): {why}")


def _slope_noise(noise: float, dt: float, target: float) -> float:
    """Rate noise [m/s] of the Savitzky-Golay window chosen for encoder noise ``noise``."""
    M = rate_window(noise if np.isfinite(noise) else 0.0, dt, target)
    return noise / dt * np.sqrt(12.0 / (M * (M * M - 1))) if np.isfinite(noise) else 0.0


__all__ = ["LOG_RATE_TOLERANCE", "MIN_SAMPLES", "RATE_NOISE_TARGET", "FrictionFit",
           "LoadCellFriction", "cable_rates", "cable_rates_at",
           "fit_linear_friction", "friction_from_load_cells"]
