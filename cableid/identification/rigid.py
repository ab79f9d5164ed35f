"""The kinematic block through the one cable model: rigid platforms, pulleys, elastic cables.

:class:`CableModelBlock` is the pose-based kinematic residual of any robot the model layer
describes (:mod:`cableid.model.cable_model`), used wherever the point-mass block
(:class:`~cableid.identification.blocks.KinematicBlock`) would be wrong — a rigid platform
(planar ``x, y, yaw`` or spatial 6-DOF), cables over pulleys, elastic cables:

``r_ki = l_i(a_i, b_i, pulley_i; p_k, R_k) - (e_ki + o_i) (1 + c_i T_ki)``

with the camera pose ``(p_k, R_k)``, the encoder length ``e`` (through the spools where there
are), the compliance ``c_i = 1 / EA_i`` and the measured tension ``T`` (window means at the pose
stamps). Parameters (groups of :mod:`~cableid.identification.layout`): ``anchors`` (the pulley
positions for cables over pulleys), ``attachments`` (platform frame), ``offsets``,
``pulley_axes`` (the tilt of a swivel axis the file does not give, ``d - 1`` angles from its
starting direction), ``compliance`` (cables with an ``axial_stiffness``, a run with tensions),
the spool groups and ``latency``. The Jacobian is analytic, from the cable model's
derivatives: ``dl/da = u``, ``dl/db = -R^T u``, ``dl/de_axis`` (the pulley's), ``dl/d(p, theta)
= -W^T``.

**Noise** (errors in variables, as the point-mass block): per sample the residual's covariance
is ``sigma_p^2 J_p J_p^T + sigma_r^2 J_r J_r^T + sigma_e^2 I`` with ``J = -W^T = [J_p, J_r]``
the length Jacobian by position and world-frame rotation: camera position and orientation
noise along the directions they move the lengths, encoder noise in every cable. The three are
re-estimated from the residuals (the per-sample least-squares pose correction gives
``sigma_p`` and ``sigma_r``, the part it cannot explain ``sigma_e``, medians for robustness).

**Pose latency**: the platform is moved to the encoders' time with the smoothed motion,
``p + tau v + tau^2 a / 2`` and ``R -> exp(tau omega + tau^2 omega_dot / 2) R``.
"""

from __future__ import annotations

import numpy as np

from cableid.identification.blocks import (
    REJECT_TAIL,
    ForceBlock,
    KinematicBlock,
    score_spread_inflation,
)
from cableid.identification.chi2 import chi2_isf, chi2_median
from cableid.identification.data import AlignedData
from cableid.identification.layout import Layout
from cableid.identification.models import autocorrelation_time, whitening
from cableid.identification.priors import robot_at
from cableid.model.cable_model import (
    CableGeometry,
    EncoderDerivatives,
    cable_geometry,
    encoder_lengths,
    encoder_to_length_derivatives,
    platform_wrench,
)
from cableid.model.robot import Robot
from cableid.model.rotation import so3_exp, yaw_to_matrix

CHUNK_VALUES = 1 << 18
"""Jacobian entries per chunk of samples in the accumulated normal equations (2 MB: the chunk
stays in cache while ``J^T J`` is formed)."""


def needs_cable_model(robot: Robot) -> bool:
    """True when the point-mass kinematic block would be wrong for ``robot``: a rigid
    platform, a pulley or an elastic cable."""
    return robot.is_rigid or robot.has_pulleys or robot.has_elastic_cables


def frozen_base(robot: Robot) -> Robot:
    """``robot`` as the block's base: pulley axes frozen (the guess of an absent axis depends
    on the anchors, which the fit moves) and no elasticity (the block stretches itself)."""
    base = robot.without_elasticity()
    if base.has_pulleys:
        base = base.with_pulley_axes(robot.pulley_axes)
    return base


def nominal_compliance(robot: Robot) -> np.ndarray:
    """``1 / EA`` [1/N] per cable (0 for rigid cables)."""
    return 1.0 / robot.axial_stiffness


class AxisChart:
    """Swivel axes as tilts from their starting directions ``e0`` (n, d): ``e = (e0 + T t) /
    |e0 + T t|`` with ``T`` (n, d, d - 1) an orthonormal basis perpendicular to ``e0``."""

    def __init__(self, axes0: np.ndarray) -> None:
        e0 = np.array(axes0, dtype=float)
        e0[~np.all(np.isfinite(e0), axis=1)] = np.eye(e0.shape[1])[0]
        e0 /= np.linalg.norm(e0, axis=1, keepdims=True)
        self.e0 = e0
        if e0.shape[1] == 2:
            self.T = np.stack([-e0[:, 1], e0[:, 0]], axis=1)[:, :, None]
        else:
            helper = np.where(np.abs(e0[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
            t1 = np.cross(e0, helper)
            t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
            t2 = np.cross(e0, t1)
            self.T = np.stack([t1, t2], axis=2)

    def axes(self, tilt: np.ndarray) -> np.ndarray:
        """Unit axes (n, d) at tilts (n, d - 1) [rad]."""
        v = self.e0 + np.einsum("ndk,nk->nd", self.T, tilt)
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    def d_tilt(self, tilt: np.ndarray) -> np.ndarray:
        """``de/dt`` (n, d, d - 1)."""
        v = self.e0 + np.einsum("ndk,nk->nd", self.T, tilt)
        norm = np.linalg.norm(v, axis=1)
        e = v / norm[:, None]
        proj = np.eye(v.shape[1])[None] - e[:, :, None] * e[:, None, :]
        return np.einsum("nde,nek->ndk", proj, self.T) / norm[:, None, None]

    def std(self, tilt: np.ndarray, cov: np.ndarray) -> np.ndarray:
        """Std of the axis components (n, d) from the tilts' covariances (n, d-1, d-1)."""
        D = self.d_tilt(tilt)
        C = np.einsum("ndk,nkl,nel->nde", D, cov, D)
        return np.sqrt(np.clip(np.diagonal(C, axis1=1, axis2=2), 0, None))


def model_robot(base: Robot, layout: Layout, theta: np.ndarray, chart: AxisChart) -> Robot:
    """``base`` with ``theta``'s anchors, offsets, spools, attachments and pulley axes (the
    groups ``layout`` holds)."""
    rob = robot_at(base, layout, theta)
    if "attachments" in layout:
        rob = rob.with_attachments(layout.get(theta, "attachments"))
    if "pulley_axes" in layout:
        rob = rob.with_pulley_axes(chart.axes(layout.get(theta, "pulley_axes")))
    return rob


def _cached_robot(block: CableModelBlock | CableModelForceBlock, theta: np.ndarray) -> Robot:
    """:func:`model_robot` of ``block`` at ``theta``, remembered for the last ``theta`` (the
    residuals and the Jacobian ask for it several times per evaluation; making a checked
    robot costs more than its geometry on short runs)."""
    key = np.asarray(theta, dtype=float).tobytes()
    cache = block._robot_cache
    if cache is None or cache[0] != key:
        cache = (key, model_robot(block.base, block.layout, theta, block.chart))
        block._robot_cache = cache
    return cache[1]


def _spread(W: np.ndarray, D: np.ndarray, out: np.ndarray) -> None:
    """Whitened per-cable parameter columns into ``out`` (N, n, n*m): ``W (N, n, n)`` times the
    block-diagonal derivative ``D (N, n, m)`` (cable i's m parameters move only residual i)."""
    N, n, m = D.shape
    np.multiply(W[:, :, :, None], D[:, None, :, :], out=out.reshape(N, n, n, m))


def pose_noise(r: np.ndarray, J: np.ndarray, d: int,
               fallback: tuple[float, float, float]) -> tuple[float, float, float]:
    """Robust camera position [m], orientation [rad] and encoder [m] noise from residuals.

    ``r = J dx + de`` per sample with ``J`` (N, n, dof) the length Jacobian: the least-squares
    ``dx`` gives the pose noise (``|dp|^2 ~ sigma_p^2 chi2(d)``, ``|dtheta|^2 ~ sigma_r^2
    chi2(dof - d)``), the part orthogonal to ``J`` the encoder noise (``chi2(n - dof)``). With
    ``n <= dof`` the encoder noise cannot be told apart: ``fallback``'s is kept (and with
    ``n < dof`` the pose noises keep their ratio, scaled to the residuals).
    """
    _, n, dof = J.shape
    sp0, sr0, se0 = fallback
    if n < dof:
        cov = sp0**2 * np.einsum("kid,kjd->kij", J[..., :d], J[..., :d]) + sr0**2 * np.einsum(
            "kid,kjd->kij", J[..., d:], J[..., d:]) + se0**2 * np.eye(n)
        w = np.einsum("kij,kj->ki", whitening(cov), r)
        scale = np.sqrt(np.median(np.sum(w * w, axis=1)) / chi2_median(n))
        return sp0 * scale, sr0 * scale, se0
    JtJ = np.einsum("kid,kie->kde", J, J)
    dx = np.linalg.solve(JtJ, np.einsum("kid,ki->kd", J, r)[..., None])[..., 0]
    perp = r - np.einsum("kid,kd->ki", J, dx)
    sp2 = np.median(np.sum(dx[:, :d] ** 2, axis=1)) / chi2_median(d)
    sr2 = (np.median(np.sum(dx[:, d:] ** 2, axis=1)) / chi2_median(dof - d)
           if dof > d else 0.0)
    se = (float(np.sqrt(max(np.median(np.sum(perp**2, axis=1)) / chi2_median(n - dof),
                            1e-18))) if n > dof else se0)
    return float(np.sqrt(max(sp2, 1e-18))), float(np.sqrt(max(sr2, 1e-18))), se


class CableModelBlock(KinematicBlock):
    """Whitened kinematic residuals through the one cable model (see the module docstring).

    Parameters
    ----------
    p : ndarray, shape (N, d)
        Camera positions [m].
    position : ndarray, shape (N, n)
        Cable-state positions (m, or rad / counts for cables with a spool).
    layout : Layout
    sigma_p, sigma_e : float
        Initial camera position and encoder noise [m].
    robot : Robot
        The nominal robot (the values ``theta`` does not hold).
    t : ndarray, optional
    motion : (ndarray, ndarray), optional
        Smoothed velocity and acceleration (N, d) (pose latency, residual lag).
    rotation : ndarray, shape (N, d, d), optional
        Camera orientations (a rigid platform; required for one).
    angular : (ndarray, ndarray), optional
        Smoothed world-frame angular velocity and acceleration (N, k).
    sigma_r : float
        Initial camera orientation noise [rad].
    tension : ndarray, shape (N, n), optional
        Measured tensions at the samples [N] (elastic cables stretch by ``1 + c T``).
    """

    _robot_cache: tuple[bytes, Robot] | None = None

    def __init__(self, p: np.ndarray, position: np.ndarray, layout: Layout, sigma_p: float,
                 sigma_e: float, robot: Robot, *, t: np.ndarray | None = None,
                 name: str = "kinematic",
                 motion: tuple[np.ndarray, np.ndarray] | None = None,
                 rotation: np.ndarray | None = None,
                 angular: tuple[np.ndarray, np.ndarray] | None = None,
                 sigma_r: float = 1e-3, tension: np.ndarray | None = None) -> None:
        base = frozen_base(robot)
        super().__init__(p, encoder_lengths(base, position), layout, sigma_p, sigma_e, t=t,
                         name=name, motion=motion)
        self.base = base
        self.position = position
        self.rigid = robot.is_rigid
        self.R0 = rotation if robot.is_rigid else None
        self.angular = angular if robot.is_rigid else None
        self.sigma_r = sigma_r
        self.tension_at = tension if robot.has_elastic_cables else None
        self.c0 = nominal_compliance(robot)
        self.chart = AxisChart(base.pulley_axes)
        self._pose_cache: tuple[float, np.ndarray, np.ndarray | None] | None = None
        # a rigid platform: the offline fit accumulates the normal equations chunk by chunk
        # (many parameters per sample). Robots with only pulleys / elastic cables keep MINPACK:
        # on runs that leave a pulley tilt weakly determined neither solver converges in its
        # 100 evaluations, and the two stop at different points of the valley
        self.accumulates = robot.is_rigid

    # -- the model ---------------------------------------------------------------------------
    def pose(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Platform positions (N, d) and orientations (N, d, d) at the encoders' time."""
        if self.motion is None:
            return self.p0, self.R0
        tau = float(self.layout.get(theta, "latency")[0])
        if self._pose_cache is None or self._pose_cache[0] != tau:
            v, acc = self.motion
            p = self.p0 + tau * v + 0.5 * tau * tau * acc
            R = self.R0
            if R is not None and self.angular is not None:
                w, wd = self.angular
                step = tau * w + 0.5 * tau * tau * wd
                R = (np.einsum("kij,kjl->kil", _turn(step), R))
            self._pose_cache = (tau, p, R)
        return self._pose_cache[1], self._pose_cache[2]

    def positions(self, theta: np.ndarray) -> np.ndarray:
        return self.pose(theta)[0]

    def _robot(self, theta: np.ndarray) -> Robot:
        return _cached_robot(self, theta)

    def _compliance(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(self.layout.get(theta, "compliance", self.c0))

    def geometry(self, theta: np.ndarray, keep: np.ndarray) -> CableGeometry:
        p, R = self.pose(theta)
        return cable_geometry(self._robot(theta), p[keep], None if R is None else R[keep])

    def _encoder(self, theta: np.ndarray, keep: np.ndarray
                 ) -> tuple[EncoderDerivatives, np.ndarray, np.ndarray]:
        """Encoder derivatives (unstretched), the stretch ``1 + c T`` and ``T`` (N_kept, n)."""
        ed = encoder_to_length_derivatives(self._robot(theta), self.position[keep])
        if self.tension_at is None:
            T = np.zeros_like(ed.unstretched)
            return ed, np.ones_like(T), T
        T = self.tension_at[keep]
        return ed, 1.0 + self._compliance(theta) * T, T

    def _raw(self, theta: np.ndarray, keep: np.ndarray
             ) -> tuple[np.ndarray, CableGeometry, EncoderDerivatives, np.ndarray, np.ndarray]:
        geo = self.geometry(theta, keep)
        ed, s, T = self._encoder(theta, keep)
        return geo.lengths - ed.unstretched * s, geo, ed, s, T

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Unwhitened residuals [m] (N_kept, n)."""
        return self._raw(theta, self.keep if keep is None else keep)[0]

    def _covariance(self, J: np.ndarray) -> np.ndarray:
        d = self.layout.dimension
        Jp, Jr = J[..., :d], J[..., d:]
        cov = self.sigma_p**2 * np.einsum("kid,kjd->kij", Jp, Jp)
        if Jr.shape[-1]:
            cov += self.sigma_r**2 * np.einsum("kid,kjd->kij", Jr, Jr)
        return cov + self.sigma_e**2 * np.eye(J.shape[1])

    def set_whitening(self, theta: np.ndarray) -> None:
        geo = self.geometry(theta, self.keep)
        self.W = whitening(self._covariance(geo.length_jacobian))

    def _twist(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """The platform's twist (N_kept, dof) at the encoders' time (for d r / d tau)."""
        assert self.smooth_motion is not None
        tau = float(self.layout.get(theta, "latency")[0]) if "latency" in self.layout else 0.0
        v, acc = self.smooth_motion
        parts = [v[keep] + tau * acc[keep]]
        if self.rigid:
            if self.angular is None:
                parts.append(np.zeros((parts[0].shape[0], self.base.n_rotations)))
            else:
                w, wd = self.angular
                parts.append(w[keep] + tau * wd[keep])
        return np.concatenate(parts, axis=1)

    def latency_column(self, theta: np.ndarray) -> np.ndarray:
        """Whitened ``dr/dtau = J (v, omega)`` (N_kept * n,)."""
        geo = self.geometry(theta, self.keep)
        dr = np.einsum("kid,kd->ki", geo.length_jacobian, self._twist(theta, self.keep))
        return (np.einsum("kij,kj->ki", self.W, dr) / np.sqrt(self.tau)).ravel()

    def _rows(self, theta: np.ndarray, keep: np.ndarray, W: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Whitened residuals (S, n) and Jacobian (S, n, P) of the samples ``keep`` (a mask or
        indices of the run, ``S`` of them) with their whitening matrices ``W`` (S, n, n)."""
        lay = self.layout
        r, geo, ed, s, T = self._raw(theta, keep)
        N, n = geo.lengths.shape
        J = np.zeros((N, n, lay.size))
        _spread(W, geo.d_anchor, J[:, :, lay.slice("anchors")])
        if "attachments" in lay:
            _spread(W, geo.d_attachment, J[:, :, lay.slice("attachments")])
        if "offsets" in lay:
            J[:, :, lay.slice("offsets")] = -W * s[:, None, :]
        if "compliance" in lay:
            J[:, :, lay.slice("compliance")] = -W * (ed.unstretched * T)[:, None, :]
        if "pulley_axes" in lay:
            dt = self.chart.d_tilt(lay.get(theta, "pulley_axes"))  # (n, d, d-1)
            D = np.einsum("kid,idm->kim", geo.d_pulley_axis, dt)
            _spread(W, D, J[:, :, lay.slice("pulley_axes")])
        for g, deriv in (("spool_radius", ed.spool_radius), ("spool_buildup", ed.spool_buildup)):
            if g in lay:
                J[:, :, lay.slice(g)] = -W * (deriv * s)[:, None, :]
        if self.motion is not None:
            dr = np.einsum("kid,kd->ki", geo.length_jacobian, self._twist(theta, keep))
            J[:, :, lay.slice("latency")] = np.einsum("kij,kj->ki", W, dr)[:, :, None]
        rw = np.einsum("kij,kj->ki", W, r)
        if self.tau != 1.0:
            J /= np.sqrt(self.tau)
            rw /= np.sqrt(self.tau)
        return rw, J

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        return self._rows(theta, self.keep, self.W)[1].reshape(-1, self.layout.size)


    def _chunks(self, edges: np.ndarray | None) -> list[tuple[int, int, int]]:
        """``(stretch, first, end)`` kept-sample positions of chunks of at most
        :data:`CHUNK_VALUES` Jacobian entries within each stretch ``edges[s]:edges[s+1]``."""
        e = np.array([0, self.n_used]) if edges is None else np.asarray(edges)
        step = max(64, CHUNK_VALUES // max(self.layout.n * self.layout.size, 1))
        return [(s, lo, min(lo + step, int(e[s + 1])))
                for s in range(e.size - 1) for lo in range(int(e[s]), int(e[s + 1]), step)]

    def normal_equations(self, theta: np.ndarray, edges: np.ndarray | None = None,
                         extra: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``J^T J`` (S, P, P), ``J^T r`` (S, P) and the cost (S,) of the kept samples in the
        stretches bounded by ``edges`` (positions among the kept samples; default all),
        assembled chunk by chunk: the whole Jacobian is never formed. ``extra`` (N_kept * n,
        k): whitened columns appended to ``J`` (P then counts them)."""
        n = self.layout.n
        k = 0 if extra is None else extra.shape[1]
        P = self.layout.size + k
        S = 1 if edges is None else len(edges) - 1
        A, g, c = np.zeros((S, P, P)), np.zeros((S, P)), np.zeros(S)
        idx = np.flatnonzero(self.keep)
        for s, lo, hi in self._chunks(edges):
            rw, J = self._rows(theta, idx[lo:hi], self.W[lo:hi])
            J2, r2 = J.reshape(-1, self.layout.size), rw.ravel()
            if extra is not None:
                J2 = np.column_stack([J2, extra[lo * n: hi * n]])
            A[s] += J2.T @ J2
            g[s] += J2.T @ r2
            c[s] += 0.5 * float(r2 @ r2)
        return A, g, c

    def scores(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-sample scores ``J_k^T r_k`` (N_kept, P) and the information ``J^T J`` (P, P),
        chunk by chunk (:func:`~cableid.identification.blocks.score_inflation`'s inputs)."""
        P = self.layout.size
        G, A = np.empty((self.n_used, P)), np.zeros((P, P))
        idx = np.flatnonzero(self.keep)
        for _, lo, hi in self._chunks(None):
            rw, J = self._rows(theta, idx[lo:hi], self.W[lo:hi])
            G[lo:hi] = np.einsum("krp,kr->kp", J, rw)
            J2 = J.reshape(-1, P)
            A += J2.T @ J2
        return G, A

    def refine(self, theta: np.ndarray) -> None:
        """Re-estimate the noise (position, orientation, encoder), reject outliers, set the
        autocorrelation time."""
        everything = np.ones(self.p.shape[0], dtype=bool)
        r, geo, *_ = self._raw(theta, everything)
        J = geo.length_jacobian
        self.sigma_p, self.sigma_r, self.sigma_e = pose_noise(
            r[self.keep], J[self.keep], self.layout.dimension,
            (self.sigma_p, self.sigma_r, self.sigma_e))
        self.sigma_p, self.sigma_r = max(self.sigma_p, 1e-7), max(self.sigma_r, 1e-7)
        self.sigma_e = max(self.sigma_e, 1e-8)
        W = whitening(self._covariance(J))
        w = np.einsum("kij,kj->ki", W, r)
        chi2 = np.sum(w * w, axis=1)
        self.keep = chi2 < chi2_isf(REJECT_TAIL, self.layout.n)
        self.W = W[self.keep]
        self.tau = 1.0
        self.tau = max(autocorrelation_time(w[self.keep]),
                       score_spread_inflation(*self.scores(theta)))


class CableModelForceBlock(ForceBlock):
    """Whitened force **and moment** balance through the one cable model (Newton-Euler).

    ``r_k = W(a, b, pulleys; p_k, R_k) T_k - w_k`` (dof,) with the wrench matrix ``W``
    (columns ``[u_i; r_i x u_i]``, force directions towards the pulleys' tangent points) and
    the wrench the motion needs, ``w = [m (p_ddot - g); I_w omega_dot + omega x I_w omega]``
    (:func:`cableid.model.cable_model.platform_wrench`), on the smoothed pose, acceleration
    and angular motion; ``T`` the measured tensions (window means). The noise is a robust
    covariance of the residuals (dof, dof) as in the point-mass force block, with its
    outlier rejection, autocorrelation time and Birge-ratio weighting against the lengths.
    The Jacobian by the anchors, attachments and pulley tilts is a central difference, one
    coordinate of every cable at a time (cable i's parameters move only its column of ``W``).
    The latency is not modelled here (the lengths carry it).

    Parameters
    ----------
    p : ndarray, shape (N, d)
        Smoothed positions [m].
    rotation : ndarray, shape (N, d, d), or None
        Smoothed orientations (rigid platforms).
    wrench : ndarray, shape (N, dof)
        The wrench the motion needs [N, N m].
    tension : ndarray, shape (N, n)
        Measured tensions [N].
    layout : Layout
    robot : Robot
    t : ndarray, optional
    """

    _robot_cache: tuple[bytes, Robot] | None = None

    def __init__(self, p: np.ndarray, rotation: np.ndarray | None, wrench: np.ndarray,
                 tension: np.ndarray, layout: Layout, robot: Robot, *,
                 t: np.ndarray | None = None) -> None:
        super().__init__(p, np.zeros_like(p), tension, robot.mass, robot.gravity, layout, t=t)
        self.rotation = rotation if robot.is_rigid else None
        self.wrench = wrench
        self.base = frozen_base(robot)
        self.chart = AxisChart(self.base.pulley_axes)
        dof = wrench.shape[1]
        self.Wf = np.eye(dof)
        self.cov = np.eye(dof)
        self.acceleration = None

    def _columns(self, theta: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """``T_i [u_i; r_i x u_i]`` per sample and cable, (N_kept, dof, n)."""
        rob = _cached_robot(self, theta)
        R = None if self.rotation is None else self.rotation[keep]
        W = cable_geometry(rob, self.p[keep], R).wrench_matrix
        return W * self.tension0[keep][:, None, :]

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Unwhitened residuals [N, N m] (N_kept, dof)."""
        k = self.keep if keep is None else keep
        return self._columns(theta, k).sum(axis=2) - self.wrench[k]

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        lay, keep = self.layout, self.keep
        n = lay.n
        N = int(keep.sum())
        dof = self.wrench.shape[1]
        J = np.zeros((N, dof, lay.size))
        for g, h in (("anchors", 1e-6), ("attachments", 1e-6), ("pulley_axes", 1e-6)):
            if g not in lay:
                continue
            sl = lay.slice(g)
            m = (sl.stop - sl.start) // n
            for j in range(m):
                up, down = theta.copy(), theta.copy()
                idx = sl.start + np.arange(n) * m + j
                up[idx] += h
                down[idx] -= h
                diff = (self._columns(up, keep) - self._columns(down, keep)) / (2 * h)
                J[:, :, idx] = diff  # cable i's column moves with its own coordinate
        J = np.einsum("ef,kfp->kep", self.Wf, J)
        return (J / np.sqrt(self.tau * self.inflation)).reshape(-1, lay.size)

    def _inliers(self, chi2: np.ndarray, k: int) -> np.ndarray:
        keep = super()._inliers(chi2, k)
        if keep.sum() < 4 * k:
            # a residual offset far beyond its spread (a run that does not determine the
            # geometry, e.g. without rotation): keep the samples, the diagnosis follows
            keep = np.isfinite(chi2)
        return keep


def cable_model_force_block(data: AlignedData, robot: Robot, layout: Layout,
                            ok: np.ndarray) -> CableModelForceBlock:
    """The :class:`CableModelForceBlock` of an aligned run on the samples ``ok``."""
    assert data.tension is not None  # the plan has tensions
    ori = data.orientation
    R = w = wd = None
    if robot.is_rigid:
        assert ori is not None  # the plan checked it
        R, w, wd = ori.smoothed[ok], ori.omega[ok], ori.omega_dot[ok]
    wrench = platform_wrench(robot, R, data.smooth.a[ok], w, wd)
    return CableModelForceBlock(data.smooth.p[ok], R, wrench, data.tension[ok], layout, robot,
                                t=data.t[ok])


def cable_model_block(data: AlignedData, robot: Robot, layout: Layout) -> CableModelBlock:
    """The :class:`CableModelBlock` of an aligned run: samples with encoder lengths (and, for
    elastic cables with tensions, the load cells' window means)."""
    assert data.encoder is not None  # the plan has lengths
    ok = data.encoder_ok.copy()
    tension = None
    if robot.has_elastic_cables and data.tension is not None:
        ok &= data.force_ok | data.smooth.outlier  # windows filled (glitches: rejected later)
        tension = data.tension[ok]
    ori = data.orientation
    rotation = angular = None
    sigma_r = 1e-3
    if robot.is_rigid:
        assert ori is not None  # the plan checked it
        rotation = ori.rotation[ok]
        angular = (ori.omega[ok], ori.omega_dot[ok])
        sigma_r = max(ori.noise, 1e-6)
    return CableModelBlock(data.pose[ok], data.encoder[ok], layout, data.smooth.noise,
                           data.smooth.noise, robot, t=data.t[ok],
                           motion=(data.smooth.v[ok], data.smooth.a[ok]), rotation=rotation,
                           angular=angular, sigma_r=sigma_r, tension=tension)


def _turn(step: np.ndarray) -> np.ndarray:
    """Rotation matrices of world-frame rotation steps (N, k): yaw (k = 1) or rotation
    vectors (k = 3)."""
    return yaw_to_matrix(step[:, 0]) if step.shape[1] == 1 else so3_exp(step)


__all__ = [
    "AxisChart",
    "CableModelBlock",
    "CableModelForceBlock",
    "cable_model_block",
    "cable_model_force_block",
    "frozen_base",
    "model_robot",
    "needs_cable_model",
    "nominal_compliance",
    "pose_noise",
]
