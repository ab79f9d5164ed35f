"""The self-calibration problem: unknowns, the per-pose residuals and their Jacobians.

Unknowns: the robot parameters ``theta`` (a :class:`~cableid.identification.layout.Layout`
of ``anchors``, ``offsets`` and the spool groups a spool asks to identify; values known
exactly — prior 0, or a spool parameter not identified — are held, not estimated) and one
platform pose per bin (position; for a rigid platform also the orientation, its attachments
known).

Residuals of bin ``k`` (B bins, n cables, d dimensions, ``dof`` pose coordinates)::

    lengths  r_ki = (cable_length_i(pose_k; theta) - encoder_to_length_i(position_ki; theta))
                    / sigma_ki                                         (n rows)
    force    f_k  = (sum_i tau_ki u_ki + m g) / sigma_f                (d rows, point mass at
                                                                         rest with tensions)

through the one cable model (:mod:`cableid.model.cable_model`: pulleys, elastic cables,
spools). Jacobians: ``d r / d pose`` (B, rows, dof) is ``-W^T`` of the cable model, a pose
update being ``p += dp`` and ``R = exp([dw]x) R`` (planar: ``yaw += dw``); ``d r / d theta``
(B, rows, P) has per cable ``u_i`` (anchor), ``-(1 + T/EA)`` (offset) and minus the spool
derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cableid.identification.layout import Layout
from cableid.identification.priors import nominal_values, prior_std, robot_at, sensor_groups
from cableid.identification.selfcal.samples import PoseSamples
from cableid.model.cable_model import cable_geometry, encoder_to_length_derivatives
from cableid.model.robot import Robot
from cableid.model.rotation import so3_exp, yaw_to_matrix


@dataclass
class Poses:
    """Platform poses of the bins.

    Attributes
    ----------
    p : ndarray, shape (B, d)
        Positions [m].
    R : ndarray, shape (B, d, d), or None
        Orientations (rigid platforms; None for a point mass).
    yaw : ndarray, shape (B,), or None
        Planar rigid platforms: the yaw [rad] behind ``R``.
    """

    p: np.ndarray
    R: np.ndarray | None = None
    yaw: np.ndarray | None = None

    def moved(self, step: np.ndarray, mask: np.ndarray | None = None) -> Poses:
        """Poses moved by ``step`` (B, dof): position then rotation (world frame)."""
        d = self.p.shape[1]
        step = step if mask is None else step * mask[:, None]
        p = self.p + step[:, :d]
        if self.R is None:
            return Poses(p)
        if self.yaw is not None:
            yaw = self.yaw + step[:, d]
            return Poses(p, yaw_to_matrix(yaw), yaw)
        return Poses(p, so3_exp(step[:, d:]) @ self.R)

    def take(self, index: np.ndarray) -> Poses:
        """The poses ``index``."""
        return Poses(self.p[index], None if self.R is None else self.R[index],
                     None if self.yaw is None else self.yaw[index])

    def put(self, index: np.ndarray, other: Poses) -> None:
        """Set the poses ``index`` to ``other``'s (in place)."""
        self.p[index] = other.p
        if self.R is not None and other.R is not None:
            self.R[index] = other.R
        if self.yaw is not None and other.yaw is not None:
            self.yaw[index] = other.yaw

    def copy(self) -> Poses:
        return Poses(self.p.copy(), None if self.R is None else self.R.copy(),
                     None if self.yaw is None else self.yaw.copy())


@dataclass(frozen=True)
class Problem:
    """Parameters and residual model of one self-calibration.

    Attributes
    ----------
    robot : Robot
        The nominal robot (known values, attachments, pulleys, stiffness, spools).
    layout : Layout
        ``theta``'s groups: anchors, offsets, spool groups.
    nominal : ndarray, shape (P,)
        The nominal values.
    prior : ndarray, shape (P,)
        Prior std (inf: none, 0: known).
    free : ndarray of bool, shape (P,)
        Parameters estimated (prior std not 0).
    cable : ndarray of int, shape (P,)
        The cable of each parameter.
    force : bool
        Force-balance rows at rest bins (point mass without pulleys, tensions in the run).
    """

    robot: Robot
    layout: Layout
    nominal: np.ndarray
    prior: np.ndarray
    free: np.ndarray
    cable: np.ndarray
    force: bool

    @classmethod
    def of(cls, robot: Robot, samples: PoseSamples, *, force: bool = True) -> Problem:
        """The problem of calibrating ``robot`` from ``samples`` (``force``: use the force
        balance where the samples have tensions at rest)."""
        layout = Layout(robot.cable_names, robot.dimension,
                        ("anchors", "offsets", *sensor_groups(robot)))
        prior = prior_std(layout, robot)
        cable = np.concatenate([
            np.repeat(np.arange(robot.n_cables), int(np.prod(layout.spec(g).shape(1))))
            for g in layout.groups])
        use_force = bool(force and samples.tension is not None and not robot.is_rigid
                         and not np.any(robot.pulley_radii > 0) and np.any(samples.rest))
        return cls(robot=robot, layout=layout, nominal=nominal_values(layout, robot),
                   prior=prior, free=prior != 0, cable=cable, force=use_force)

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Pose coordinates per bin."""
        return self.robot.dof

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    def rows(self) -> int:
        """Residual rows per bin."""
        return self.robot.n_cables + (self.robot.dimension if self.force else 0)

    def full(self, x: np.ndarray) -> np.ndarray:
        """``theta`` (P,) from the free parameters ``x``."""
        theta = self.nominal.copy()
        theta[self.free] = x
        return theta

    # -- the robot at theta --------------------------------------------------------------------
    def robot_at(self, theta: np.ndarray) -> Robot:
        """The nominal robot with ``theta``'s anchors, offsets and spool parameters."""
        return robot_at(self.robot, self.layout, theta)

    # -- residuals -----------------------------------------------------------------------------
    def evaluate(self, theta: np.ndarray, samples: PoseSamples, poses: Poses,
                 w_len: np.ndarray, w_force: np.ndarray | None, *, with_theta: bool = True,
                 robot: Robot | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Weighted residuals and Jacobians of every bin.

        Parameters
        ----------
        theta : ndarray, shape (P,)
        samples : PoseSamples
        poses : Poses
        w_len : ndarray, shape (B, n)
            ``1 / sigma`` of each bin's lengths [1/m].
        w_force : ndarray, shape (B,), or None
            ``1 / sigma_f`` of each bin's force balance [1/N] (0: no force rows there).
        with_theta : bool
            Also the Jacobian wrt the free parameters.
        robot : Robot, optional
            ``robot_at(theta)`` when the caller has it (the per-pose solve evaluates one
            ``theta`` many times).

        Returns
        -------
        r : ndarray, shape (B, rows)
        Jp : ndarray, shape (B, rows, dof)
        Jt : ndarray, shape (B, rows, P_free), or None
        """
        rob = self.robot_at(theta) if robot is None else robot
        n, d = rob.n_cables, rob.dimension
        geo = cable_geometry(rob, poses.p, poses.R)
        tension = samples.tension if rob.has_elastic_cables else None
        enc = encoder_to_length_derivatives(rob, samples.position, tension)
        r_len = geo.lengths - enc.unstretched * enc.length_offset
        B = poses.p.shape[0]
        rows = self.rows()
        r = np.zeros((B, rows))
        Jp = np.zeros((B, rows, self.dof))
        r[:, :n] = r_len * w_len
        Jp[:, :n] = geo.length_jacobian * w_len[..., None]
        Jt = None
        lay = self.layout
        if with_theta:
            Jfull = np.zeros((B, rows, lay.size))
            cols = np.arange(n)
            a0 = lay.slice("anchors").start
            for j in range(d):
                Jfull[:, cols, a0 + cols * d + j] = geo.d_anchor[:, :, j] * w_len
            Jfull[:, cols, lay.slice("offsets").start + cols] = -enc.length_offset * w_len
            for g, deriv in (("spool_radius", enc.spool_radius),
                             ("spool_buildup", enc.spool_buildup)):
                if g in lay:
                    Jfull[:, cols, lay.slice(g).start + cols] = -deriv * w_len
        if self.force and w_force is not None and samples.tension is not None:
            u, lengths = geo.unit_vectors, geo.lengths
            tau = samples.tension
            # at rest m (p_ddot - g) = -m g: the residual is sum tau u + m g
            f = np.einsum("kid,ki->kd", u, tau) + rob.mass * rob.gravity[None]
            r[:, n:] = f * w_force[:, None]
            proj = np.eye(d)[None, None] - u[..., :, None] * u[..., None, :]
            Ka = proj * (tau / lengths)[..., None, None]  # d(tau_i u_i)/d a_i, (B, n, d, d)
            Jp[:, n:] = -Ka.sum(axis=1) * w_force[:, None, None]
            if with_theta:
                a0 = lay.slice("anchors").start
                for i in range(n):
                    Jfull[:, n:, a0 + i * d:a0 + (i + 1) * d] = Ka[:, i] * w_force[:, None, None]
        if with_theta:
            Jt = Jfull[:, :, self.free]
        return r, Jp, Jt

    # -- poses ---------------------------------------------------------------------------------
    def initial_poses(self, theta: np.ndarray, samples: PoseSamples) -> Poses:
        """Poses from the lengths at ``theta`` by linear multilateration (level orientation
        for a rigid platform, the attachment offsets folded into the anchors), to be refined by
        :meth:`solve_poses`."""
        rob = self.robot_at(theta)
        d = rob.dimension
        L = encoder_to_length_derivatives(rob, samples.position).unstretched
        a = rob.anchors - (rob.attachments if rob.is_rigid else 0.0)
        # |a_i - p|^2 = L_i^2, minus the mean over cables: 2 (a_i - abar) . p = rhs_i
        abar = a.mean(axis=0)
        A = 2.0 * (a - abar)
        rhs = (np.sum(a * a, axis=1) - np.mean(np.sum(a * a, axis=1)))[None] - (
            L * L - np.mean(L * L, axis=1, keepdims=True))
        p, *_ = np.linalg.lstsq(A, rhs.T, rcond=None)
        p = np.ascontiguousarray(p.T)
        known = samples.known_mask
        if np.any(known):
            assert samples.known is not None
            p[known] = samples.known[known]
        if not rob.is_rigid:
            return Poses(p)
        B = p.shape[0]
        if d == 2:
            yaw = np.zeros(B)
            return Poses(p, yaw_to_matrix(yaw), yaw)
        return Poses(p, np.broadcast_to(np.eye(3), (B, 3, 3)).copy())

    def solve_poses(self, theta: np.ndarray, samples: PoseSamples, poses: Poses,
                    w_len: np.ndarray, w_force: np.ndarray | None, *, iterations: int = 8,
                    tol: float = 1e-11) -> tuple[Poses, np.ndarray]:
        """Each bin's pose that minimises its residuals at ``theta`` (Gauss-Newton per bin,
        a step halved where it would increase the bin's cost). Returns the poses and the cost
        of every bin (B,)."""
        poses = poses.copy()
        d = self.robot.dimension
        rob = self.robot_at(theta)
        r, Jp, _ = self.evaluate(theta, samples, poses, w_len, w_force, with_theta=False,
                                 robot=rob)
        cost = np.sum(r * r, axis=1)
        eye = np.eye(self.dof)
        for _ in range(iterations):
            H = np.einsum("kra,krb->kab", Jp, Jp) + 1e-12 * eye
            g = np.einsum("kra,kr->ka", Jp, r)
            step = -np.linalg.solve(H, g[..., None])[..., 0]
            step[samples.known_mask, :d] = 0.0  # known positions stay
            trial = poses.moved(step)
            r2, Jp2, _ = self.evaluate(theta, samples, trial, w_len, w_force, with_theta=False,
                                       robot=rob)
            c2 = np.sum(r2 * r2, axis=1)
            worse = ~(c2 <= cost)
            if np.any(worse):
                half = poses.take(worse).moved(0.5 * step[worse])
                trial.put(worse, half)
                r2, Jp2, _ = self.evaluate(theta, samples, trial, w_len, w_force,
                                           with_theta=False, robot=rob)
                c2 = np.sum(r2 * r2, axis=1)
                still = ~(c2 <= cost)
                if np.any(still):  # keep the old pose where even half a step is worse
                    trial.put(still, poses.take(still))
                    r2[still], Jp2[still], c2[still] = r[still], Jp[still], cost[still]
            done = np.max(np.abs(step)) < tol
            poses, r, Jp, cost = trial, r2, Jp2, c2
            if done:
                break
        return poses, cost


__all__ = ["Poses", "Problem"]
