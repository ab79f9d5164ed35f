"""The one cable model: from a robot and a pose to geometric lengths, and from encoders to lengths.

Identification and simulation share exactly these functions, so the residual of a sample is::

    cable_model_lengths(robot, p, R) - encoder_to_length(robot, position, tension)

- :func:`cable_geometry` / :func:`cable_model_lengths` — the kinematic side: for a point mass or
  a rigid platform (attachment ``p + R b_i``), each cable straight from its anchor or over its
  swivelling pulley (:mod:`cableid.model.pulley`): lengths, force directions, the wrench matrix
  and the derivatives identification needs.
- :func:`encoder_to_length` / :func:`length_to_encoder` — the sensor side: the encoder reading
  (metres of cable, or motor rad / counts through a :class:`~cableid.model.robot.Spool`), plus
  the ``length_offset``, stretched by the tension where the cable has an ``axial_stiffness``::

      encoder length  e = position                               (no spool)
                        = payout(drum angle(position)) / line_count   (spool)
      geometric length l = (e + length_offset) * (1 + tension / EA)

Shapes: ``N`` poses (or none), ``n`` cables, ``d`` dimensions, ``dof`` platform degrees of
freedom (:attr:`~cableid.model.robot.Robot.dof`). Lengths in m, tensions in N.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from cableid.model import elastic, spool
from cableid.model.kinematics import moment_arms, wrench_matrix
from cableid.model.pulley import PulleyCables, pulley_cables
from cableid.model.robot import Robot


@dataclass(frozen=True)
class CableGeometry:
    """The cables of one robot at one pose or a run of poses.

    Attributes
    ----------
    lengths : ndarray, shape (..., n)
        Geometric lengths [m] (over the pulley where there is one).
    unit_vectors : ndarray, shape (..., n, d)
        Force directions ``u_i`` on the platform: towards the anchor, or the pulley's tangent
        point.
    attachment_points : ndarray, shape (..., n, d)
        World attachment points ``p + R b_i`` [m].
    moment_arms : ndarray, shape (..., n, d)
        ``r_i = R b_i`` [m] (zeros for a point mass).
    rotation : ndarray, shape (..., d, d), or None
        The platform orientation used (``None``: identity / point mass).
    pulleys : PulleyCables or None
        Pulley geometry of the cables in ``pulley_index`` (their columns, in that order).
    pulley_index : ndarray of int, shape (k,)
        Which cables run over pulleys.
    rigid : bool
        True for a rigid platform (the wrench matrix then has moment rows).
    """

    lengths: np.ndarray
    unit_vectors: np.ndarray
    attachment_points: np.ndarray
    moment_arms: np.ndarray
    rotation: np.ndarray | None
    pulleys: PulleyCables | None
    pulley_index: np.ndarray
    rigid: bool

    @property
    def wrench_matrix(self) -> np.ndarray:
        """``W`` (..., dof, n): the cables' wrench is ``W @ tension``; for a point mass the
        structure matrix ``A`` (..., d, n)."""
        if not self.rigid:
            return np.swapaxes(self.unit_vectors, -1, -2)
        return wrench_matrix(self.unit_vectors, self.moment_arms)

    @property
    def length_jacobian(self) -> np.ndarray:
        """``dl/d(p, theta) = -W^T`` (..., n, dof) wrt the position and a small world-frame
        rotation (``l_dot = J @ [v; omega]``)."""
        return -np.swapaxes(self.wrench_matrix, -1, -2)

    @property
    def d_anchor(self) -> np.ndarray:
        """``dl_i/da_i`` (..., n, d) (the pulley moved rigidly with its anchor: also ``u_i``)."""
        return self.unit_vectors.copy()

    @property
    def d_attachment(self) -> np.ndarray:
        """``dl_i/db_i`` (..., n, d) wrt the platform-frame attachment: ``-R^T u_i``."""
        if self.rotation is None:
            return -self.unit_vectors
        return -np.einsum("...kj,...nk->...nj", self.rotation, self.unit_vectors)

    @property
    def d_pulley_axis(self) -> np.ndarray:
        """Gradient wrt the unit swivel axis (..., n, d) (see
        :attr:`cableid.model.pulley.PulleyCables.d_axis`); zeros for cables without a pulley."""
        out = np.zeros_like(self.unit_vectors)
        if self.pulleys is not None:
            out[..., self.pulley_index, :] = self.pulleys.d_axis
        return out

    @property
    def d_pulley_radius(self) -> np.ndarray:
        """``dl/dr = beta - sin(beta)`` (..., n); zeros for cables without a pulley."""
        out = np.zeros_like(self.lengths)
        if self.pulleys is not None:
            out[..., self.pulley_index] = self.pulleys.d_radius
        return out

    @property
    def wrap_angles(self) -> np.ndarray:
        """Wrap angles on the pulleys [rad] (..., n); 0 for cables without a pulley."""
        out = np.zeros_like(self.lengths)
        if self.pulleys is not None:
            out[..., self.pulley_index] = self.pulleys.wrap_angle
        return out

    @property
    def valid(self) -> np.ndarray:
        """(..., n) bool: finite lengths, attachments outside their pulleys and off the axes."""
        ok = np.isfinite(self.lengths) & (self.lengths > 0)
        if self.pulleys is not None:
            ok[..., self.pulley_index] &= self.pulleys.valid
        return ok


GEOMETRY_BLOCK = 4096
"""Poses per block of :func:`cable_geometry` over a run (the temporaries stay in cache)."""


def cable_geometry(robot: Robot, position: np.ndarray,
                   rotation: np.ndarray | None = None) -> CableGeometry:
    """The cables of ``robot`` at positions (and, for a rigid platform, orientations).

    Parameters
    ----------
    robot : Robot
        Point mass or rigid platform, cables with or without pulleys.
    position : ndarray, shape (d,) or (N, d)
        Platform position [m] (the platform frame's origin, the centre of mass).
    rotation : ndarray, shape (d, d) or (N, d, d), optional
        Platform orientation (see :func:`cableid.model.rotation.orientation_matrix`);
        ``None`` is level (identity). Ignored for a point mass.

    Returns
    -------
    CableGeometry
        Runs longer than :data:`GEOMETRY_BLOCK` poses are computed block by block.
    """
    p = np.asarray(position, dtype=float)
    R = None if rotation is None or not robot.is_rigid else np.asarray(rotation, dtype=float)
    static = _Static.of(robot)
    lead = np.broadcast_shapes(p.shape[:-1], () if R is None else R.shape[:-2])
    if len(lead) != 1 or lead[0] <= GEOMETRY_BLOCK:
        return _geometry(static, p, R)
    N, d = lead[0], robot.dimension
    P = np.broadcast_to(p, (N, d))
    Rs = None if R is None else np.broadcast_to(R, (N, d, d))
    blocks = [slice(s, s + GEOMETRY_BLOCK) for s in range(0, N, GEOMETRY_BLOCK)]
    part = _geometry(static, P[blocks[0]], None if Rs is None else Rs[blocks[0]])
    out = _allocate(part, N, Rs)
    _assign(out, part, blocks[0])
    for blk in blocks[1:]:
        _assign(out, _geometry(static, P[blk], None if Rs is None else Rs[blk]), blk)
    return out


@dataclass(frozen=True)
class _Static:
    """What :func:`cable_geometry` needs of the robot, gathered once per call."""

    anchors: np.ndarray
    attachments: np.ndarray | None
    index: np.ndarray
    axes: np.ndarray
    radii: np.ndarray

    @classmethod
    def of(cls, robot: Robot) -> _Static:
        index = np.flatnonzero(robot.pulley_radii > 0)
        return cls(anchors=robot.anchors,
                   attachments=robot.attachments if robot.is_rigid else None,
                   index=index, axes=robot.pulley_axes[index], radii=robot.pulley_radii[index])


def _geometry(st: _Static, p: np.ndarray, R: np.ndarray | None) -> CableGeometry:
    anchors = st.anchors
    if st.attachments is not None:
        arms = moment_arms(st.attachments, R)
        if arms.ndim < p.ndim + 1:
            arms = np.broadcast_to(arms, (*p.shape[:-1], *arms.shape))
        points = p[..., None, :] + arms
    else:
        points = np.broadcast_to(p[..., None, :], (*p.shape[:-1], *anchors.shape))
        arms = np.zeros(points.shape)
    vec = anchors - points
    lengths = np.linalg.norm(vec, axis=-1)
    unit = vec / lengths[..., None]
    pc = None
    if st.index.size:
        pc = pulley_cables(anchors[st.index], st.axes, st.radii, points[..., st.index, :])
        lengths[..., st.index] = pc.length
        unit[..., st.index, :] = pc.unit_vectors
    return CableGeometry(
        lengths=lengths, unit_vectors=unit, attachment_points=points, moment_arms=arms,
        rotation=R, pulleys=pc, pulley_index=st.index, rigid=st.attachments is not None,
    )


_PER_POSE = ("lengths", "unit_vectors", "attachment_points", "moment_arms")
_PULLEY_CONSTANT = ("radius", "axes")


def _allocate(part: CableGeometry, N: int, R: np.ndarray | None) -> CableGeometry:
    """Empty arrays for a run of ``N`` poses shaped like the block ``part``."""

    def like(a: np.ndarray) -> np.ndarray:
        return np.empty((N, *a.shape[1:]))

    pc = None
    if part.pulleys is not None:
        pc = PulleyCables(**{
            f.name: getattr(part.pulleys, f.name) if f.name in _PULLEY_CONSTANT
            else like(getattr(part.pulleys, f.name)) for f in fields(PulleyCables)})
    return CableGeometry(
        **{name: like(getattr(part, name)) for name in _PER_POSE},
        rotation=R, pulleys=pc, pulley_index=part.pulley_index, rigid=part.rigid,
    )


def _assign(out: CableGeometry, part: CableGeometry, blk: slice) -> None:
    for name in _PER_POSE:
        getattr(out, name)[blk] = getattr(part, name)
    if out.pulleys is not None and part.pulleys is not None:
        for f in fields(PulleyCables):
            if f.name not in _PULLEY_CONSTANT:
                getattr(out.pulleys, f.name)[blk] = getattr(part.pulleys, f.name)


def cable_model_lengths(robot: Robot, position: np.ndarray,
                        rotation: np.ndarray | None = None) -> np.ndarray:
    """Geometric cable lengths [m], shape (n,) or (N, n), of any robot (:func:`cable_geometry`)."""
    return cable_geometry(robot, position, rotation).lengths


def platform_wrench(robot: Robot, rotation: np.ndarray | None, p_ddot: np.ndarray,
                    omega: np.ndarray | None = None,
                    omega_dot: np.ndarray | None = None) -> np.ndarray:
    """The wrench the cables must exert on the platform (Newton-Euler about the centre of
    mass), shape (N, dof): ``m (p_ddot - g)`` and, for a rigid platform, ``I_w omega_dot +
    omega x I_w omega`` with ``I_w = R I R^T`` (planar: ``I omega_dot``), so that
    ``W @ tension == platform_wrench``.

    Parameters
    ----------
    rotation : ndarray, shape (N, d, d), or None
        Orientations (a rigid spatial platform needs them; ignored otherwise).
    p_ddot : ndarray, shape (N, d)
    omega, omega_dot : ndarray, shape (N, k), optional
        World-frame angular velocity and acceleration (``k`` = :attr:`Robot.n_rotations`);
        zeros when not given.
    """
    force = robot.mass * (np.asarray(p_ddot, dtype=float) - robot.gravity)
    if not robot.is_rigid:
        return force
    k = robot.n_rotations
    w = np.zeros((force.shape[0], k)) if omega is None else np.asarray(omega, dtype=float)
    wd = np.zeros((force.shape[0], k)) if omega_dot is None else np.asarray(omega_dot,
                                                                            dtype=float)
    inertia = robot.inertia_matrix
    if robot.dimension == 2:
        return np.concatenate([force, inertia[0, 0] * wd], axis=1)
    R = np.broadcast_to(np.eye(3), (force.shape[0], 3, 3)) if rotation is None else rotation
    Iw = np.einsum("kij,jl,kml->kim", R, inertia, R)
    moment = np.einsum("kij,kj->ki", Iw, wd) + np.cross(w, np.einsum("kij,kj->ki", Iw, w))
    return np.concatenate([force, moment], axis=1)


# -- the sensor side ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _SpoolArrays:
    present: np.ndarray  # (n,) bool
    radius: np.ndarray  # (n,) [m]
    buildup: np.ndarray  # (n,) [m]
    angle_per_unit: np.ndarray  # (n,) drum rad per encoder unit
    line_count: np.ndarray  # (n,)


def _spool_arrays(robot: Robot) -> _SpoolArrays:
    spools = robot.spools
    present = np.array([s is not None for s in spools])

    def col(attr: str, default: float) -> np.ndarray:
        return np.array([default if s is None else float(getattr(s, attr)) for s in spools])

    return _SpoolArrays(present=present, radius=col("radius", 1.0), buildup=col("buildup", 0.0),
                        angle_per_unit=col("angle_per_unit", 1.0),
                        line_count=col("line_count", 1.0))


def encoder_lengths(robot: Robot, position: np.ndarray) -> np.ndarray:
    """Encoder cable length [m] (before the offset) from the cable state's ``position``.

    Parameters
    ----------
    position : ndarray, shape (n,) or (N, n)
        Metres for cables without a spool; rad or counts (the spool's ``encoder``) for those
        with one.

    Returns
    -------
    ndarray, shape (n,) or (N, n)
        ``position`` itself, or ``payout / line_count`` through the spool.
    """
    pos = np.asarray(position, dtype=float)
    if not robot.has_spools:
        return pos
    sp = _spool_arrays(robot)
    phi = spool.drum_angle(pos, sp.angle_per_unit)
    through = spool.payout(phi, sp.radius, sp.buildup) / sp.line_count
    return np.where(sp.present, through, pos)


def encoder_positions(robot: Robot, lengths: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encoder_lengths`: the encoder readings of encoder lengths [m]."""
    e = np.asarray(lengths, dtype=float)
    if not robot.has_spools:
        return e
    sp = _spool_arrays(robot)
    phi = spool.payout_angle(e * sp.line_count, sp.radius, sp.buildup)
    return np.where(sp.present, phi / sp.angle_per_unit, e)


def _stretch(robot: Robot, tension: np.ndarray | None) -> np.ndarray | float:
    if tension is None or not robot.has_elastic_cables:
        return 1.0
    return elastic.d_length_d_unstretched(tension, robot.axial_stiffness)


def encoder_to_length(robot: Robot, position: np.ndarray,
                      tension: np.ndarray | None = None) -> np.ndarray:
    """The geometric length [m] an encoder reading stands for.

    ``(encoder length + length_offset) * (1 + tension / EA)``; without ``tension`` (or where a
    cable has no ``axial_stiffness``) the cable is taken as unstretched.

    Parameters
    ----------
    position : ndarray, shape (n,) or (N, n)
        Cable-state positions (m, or rad / counts for cables with a spool).
    tension : ndarray, shape (n,) or (N, n), optional
        Cable tensions [N] (measured or simulated).

    Returns
    -------
    ndarray, shape (n,) or (N, n)
    """
    l0 = encoder_lengths(robot, position) + robot.length_offsets
    return l0 * _stretch(robot, tension)


def length_to_encoder(robot: Robot, length: np.ndarray,
                      tension: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`encoder_to_length`: the encoder reading of a geometric length [m]."""
    l0 = np.asarray(length, dtype=float) / _stretch(robot, tension)
    return encoder_positions(robot, l0 - robot.length_offsets)


@dataclass(frozen=True)
class EncoderDerivatives:
    """Derivatives of :func:`encoder_to_length` per cable, each shape (..., n).

    Attributes
    ----------
    length_offset : ndarray
        ``dl/d length_offset = 1 + T/EA``.
    axial_stiffness : ndarray
        ``dl/dEA = -l0 T / EA^2`` [m/N] (0 for rigid cables or without tensions).
    spool_radius, spool_buildup : ndarray
        ``dl/d radius = s phi / m``, ``dl/d buildup = -s phi^2 / (4 m)`` with ``s = 1 + T/EA``,
        ``m`` the line count (0 for cables without a spool).
    tension : ndarray
        ``dl/dT = l0 / EA`` [m/N] (0 for rigid cables).
    position : ndarray
        ``dl/d position`` [m per encoder unit] (1 for cables without a spool): to carry encoder
        noise to length noise.
    unstretched : ndarray
        ``l0 = encoder length + length_offset`` [m].
    """

    length_offset: np.ndarray
    axial_stiffness: np.ndarray
    spool_radius: np.ndarray
    spool_buildup: np.ndarray
    tension: np.ndarray
    position: np.ndarray
    unstretched: np.ndarray


def encoder_to_length_derivatives(robot: Robot, position: np.ndarray,
                                  tension: np.ndarray | None = None) -> EncoderDerivatives:
    """Derivatives of :func:`encoder_to_length` wrt its parameters, tension and reading."""
    pos = np.asarray(position, dtype=float)
    l0 = encoder_lengths(robot, pos) + robot.length_offsets
    ea = robot.axial_stiffness
    t = np.zeros_like(l0) if tension is None else np.broadcast_to(
        np.asarray(tension, dtype=float), l0.shape)
    stretch = elastic.d_length_d_unstretched(t, ea)
    zeros = np.zeros_like(l0)
    if robot.has_spools:
        sp = _spool_arrays(robot)
        phi = spool.drum_angle(pos, sp.angle_per_unit)
        d_r = np.where(sp.present, stretch * spool.d_payout_d_radius(phi) / sp.line_count, 0.0)
        d_b = np.where(sp.present, stretch * spool.d_payout_d_buildup(phi) / sp.line_count, 0.0)
        d_pos = np.where(sp.present, stretch * spool.d_payout_d_angle(phi, sp.radius, sp.buildup)
                         * sp.angle_per_unit / sp.line_count, stretch)
    else:
        d_r, d_b, d_pos = zeros, zeros.copy(), stretch
    return EncoderDerivatives(
        length_offset=stretch,
        axial_stiffness=elastic.d_length_d_stiffness(l0, t, ea),
        spool_radius=d_r,
        spool_buildup=d_b,
        tension=elastic.d_length_d_tension(l0, ea),
        position=np.broadcast_to(d_pos, l0.shape).copy(),
        unstretched=l0,
    )


__all__ = [
    "CableGeometry",
    "EncoderDerivatives",
    "cable_geometry",
    "cable_model_lengths",
    "encoder_lengths",
    "encoder_positions",
    "encoder_to_length",
    "encoder_to_length_derivatives",
    "length_to_encoder",
    "platform_wrench",
]
