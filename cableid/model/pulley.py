"""Swivelling pulleys at the anchors: cable lengths, tangent points, force directions, derivatives.

The model (the same as CASPR's ``BaseRotatingPulleyAttachment``, WireX's pulley kinematics and
Pott's book, *Cable-Driven Parallel Robots*, 2018, sect. on pulley kinematics)::

            winch
              |            e  (swivel axis, unit vector; the cable runs along +e into the
              |  cable        groove at A)
              v
     ---------A-----------          A   anchor: on the swivel axis, where the cable enters
             /  \\                       the pulley groove from the winch (fixed in the frame)
            | C  |  <- pulley       C   pulley centre, C = A + r w      (r: pulley radius)
             \\  /T                  w   unit vector in the pulley plane, perpendicular to e,
                 \\                      towards the attachment: the pulley swivels about e so
                  \\  straight part      that its plane contains e and the attachment B
                   \\                T   tangent point: where the cable leaves the pulley
                    B               B   attachment point on the platform

The cable arrives at ``A`` travelling along ``+e``, wraps the pulley by the angle ``beta``
(from ``A`` to ``T``, turning towards ``w``) and runs straight from ``T`` to ``B``. In the
pulley plane, with coordinates along ``e`` and ``w`` and ``s = B - A``::

    b_e = s . e,   b_w = |s - b_e e|  (>= 0),   w = (s - b_e e) / b_w
    CB  = (b_e, b_w - r),   d = |CB| (> r: B outside the pulley)
    straight length  L = sqrt(d^2 - r^2)
    beta = delta - gamma,  delta = atan2(b_e, r - b_w) in [0, 2 pi),  gamma = arccos(r / d)
    geometric length l = r beta + L

``beta`` is 0 when ``B`` lies straight ahead along ``e`` and grows past 90 degrees when the
cable doubles back (the arc is not limited to 180 degrees as an ``arccos`` of the two radii
would be). The straight part's direction ``u_s = cos(beta) e + sin(beta) w`` runs from ``T``
to ``B``; the cable pulls the platform along ``u = -u_s`` (towards ``T``) — the force
direction, **not** the direction towards the anchor. As ``r -> 0`` this is the plain model:
``T -> A``, ``u -> (A - B)/|A - B|``, ``l -> |A - B|``.

Derivatives (first order, exact; checked against finite differences in the tests):

- attachment point: ``dl/dB = -u`` (the wrap and the tangent point's motion cancel), so the
  length rate is ``l_dot = -u . v_B`` as for a plain cable, with ``v_B`` the attachment's
  velocity;
- anchor (pulley moved rigidly, axis fixed): ``dl/dA = u``;
- axis (a perturbation ``de`` perpendicular to ``e``): ``dl = (b_w cos(beta) - b_e sin(beta))
  (w . de)`` — the gradient ``(b_w cos(beta) - b_e sin(beta)) w`` lies in the pulley plane;
- radius: ``dl/dr = beta - sin(beta)`` (>= 0).

A planar robot uses the same model with ``e`` in the robot's plane (the pulley lies in the
plane; ``w`` is the in-plane normal of ``e`` on the attachment's side).

Valid geometry: the attachment is outside the pulley (``d > r``) and off the swivel axis
(``b_w > 0``; on the axis the pulley's swivel angle is undefined). :attr:`PulleyCables.valid`
marks it; lengths there are NaN or meaningless.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PulleyCables:
    """Geometry of cables running over swivelling pulleys (see the module docstring).

    Shapes: ``...`` is the run's leading axis (none for one pose), ``n`` cables, ``d``
    dimensions.

    Attributes
    ----------
    length : ndarray, shape (..., n)
        Geometric length ``r beta + L`` [m] from the anchor ``A`` to the attachment.
    straight_length : ndarray, shape (..., n)
        ``L = |B - T|`` [m].
    wrap_angle : ndarray, shape (..., n)
        ``beta`` [rad], in ``[0, 2 pi)``.
    tangent_points : ndarray, shape (..., n, d)
        ``T`` [m], where the cable leaves the pulley.
    centres : ndarray, shape (..., n, d)
        Pulley centres ``C`` [m].
    unit_vectors : ndarray, shape (..., n, d)
        Force directions ``u = (T - B)/|T - B|`` on the platform.
    plane_directions : ndarray, shape (..., n, d)
        ``w``: in the pulley plane, perpendicular to the axis, towards the attachment.
    axial, radial : ndarray, shape (..., n)
        ``b_e``, ``b_w`` [m]: the attachment's coordinates relative to ``A`` along ``e`` and
        ``w``.
    radius : ndarray, shape (n,)
        Pulley radii [m].
    axes : ndarray, shape (n, d)
        Unit swivel axes ``e``.
    """

    length: np.ndarray
    straight_length: np.ndarray
    wrap_angle: np.ndarray
    tangent_points: np.ndarray
    centres: np.ndarray
    unit_vectors: np.ndarray
    plane_directions: np.ndarray
    axial: np.ndarray
    radial: np.ndarray
    radius: np.ndarray
    axes: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """(..., n) bool: attachment outside the pulley and off the swivel axis."""
        with np.errstate(invalid="ignore"):
            d2 = self.axial**2 + (self.radial - self.radius) ** 2
            return (self.radial > 0) & (d2 > self.radius**2) & np.isfinite(self.length)

    @property
    def d_point(self) -> np.ndarray:
        """``dl/dB = -u``, shape (..., n, d): length change per attachment-point displacement."""
        return -self.unit_vectors

    @property
    def d_anchor(self) -> np.ndarray:
        """``dl/dA = u``, shape (..., n, d): length change per anchor displacement (axis fixed)."""
        return self.unit_vectors

    @property
    def d_axis(self) -> np.ndarray:
        """Gradient of the length wrt the unit axis, shape (..., n, d).

        ``dl = d_axis . de`` for a perturbation ``de`` perpendicular to ``e`` (the gradient is
        perpendicular to ``e``: ``(b_w cos(beta) - b_e sin(beta)) w``).
        """
        k = self.radial * np.cos(self.wrap_angle) - self.axial * np.sin(self.wrap_angle)
        return k[..., None] * self.plane_directions

    @property
    def d_radius(self) -> np.ndarray:
        """``dl/dr = beta - sin(beta)``, shape (..., n)."""
        return self.wrap_angle - np.sin(self.wrap_angle)


def pulley_cables(
    anchors: np.ndarray, axes: np.ndarray, radii: np.ndarray, points: np.ndarray
) -> PulleyCables:
    """Lengths, tangent points and force directions of cables over swivelling pulleys.

    Parameters
    ----------
    anchors : ndarray, shape (n, d) or (..., n, d)
        Anchor points ``A`` [m] (cable entry on the swivel axis).
    axes : ndarray, shape (n, d)
        Unit swivel axes ``e`` (the cable runs along ``+e`` into the pulley).
    radii : ndarray, shape (n,)
        Pulley radii ``r`` [m], ``>= 0`` (0 gives the plain model).
    points : ndarray, shape (n, d) or (N, n, d)
        Attachment points ``B`` [m] in the world frame.

    Returns
    -------
    PulleyCables
        With the leading shape of ``points``.
    """
    A = np.asarray(anchors, dtype=float)
    e = np.asarray(axes, dtype=float)
    r = np.asarray(radii, dtype=float)
    B = np.asarray(points, dtype=float)
    s = B - A
    b_e = np.einsum("...nd,nd->...n", s, e)
    w_vec = s - b_e[..., None] * e
    b_w = np.linalg.norm(w_vec, axis=-1)
    w = w_vec / np.where(b_w > 0, b_w, 1.0)[..., None]
    rb = b_w - r
    d = np.hypot(b_e, rb)
    with np.errstate(invalid="ignore", divide="ignore"):
        straight = np.sqrt((d - r) * (d + r))
        delta = np.arctan2(b_e, -rb)
        delta = np.where(delta < 0, delta + 2.0 * np.pi, delta)
        gamma = np.arccos(np.minimum(r / d, 1.0))
    beta = delta - gamma
    cb, sb = np.cos(beta), np.sin(beta)
    u_s = cb[..., None] * e + sb[..., None] * w
    C = A + r[:, None] * w
    T = C + r[:, None] * (sb[..., None] * e - cb[..., None] * w)
    return PulleyCables(
        length=r * beta + straight,
        straight_length=straight,
        wrap_angle=beta,
        tangent_points=T,
        centres=C,
        unit_vectors=-u_s,
        plane_directions=w,
        axial=b_e,
        radial=b_w,
        radius=np.broadcast_to(r, b_e.shape[-1:]),
        axes=e,
    )


def default_pulley_axes(
    anchors: np.ndarray, centre: np.ndarray, gravity: np.ndarray
) -> np.ndarray:
    """A starting guess for swivel axes a robot file does not give (to be identified).

    The guess makes the cable wrap a quarter turn (``beta = 90`` degrees) when the platform is
    at ``centre``: the axis is perpendicular to the direction from the anchor to ``centre``,
    the one closest to "up" (``-gravity``; without gravity: +z for a spatial robot, and for a
    planar one the direction to the centre turned by +90 degrees). Half-way in the range of
    wrap angles, the guess is the best-conditioned start for either true sign of the axis.

    Parameters
    ----------
    anchors : ndarray, shape (n, d)
    centre : ndarray, shape (d,)
        A point inside the workspace (for example the anchors' centroid).
    gravity : ndarray, shape (d,)

    Returns
    -------
    ndarray, shape (n, d)
        Unit vectors.
    """
    A = np.asarray(anchors, dtype=float)
    n, dim = A.shape
    c = np.asarray(centre, dtype=float) - A
    c = c / np.linalg.norm(c, axis=-1, keepdims=True)
    g = np.asarray(gravity, dtype=float)
    if np.linalg.norm(g) > 0:
        up = np.broadcast_to(-g / np.linalg.norm(g), (n, dim))
    elif dim == 3:
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, dim))
    else:
        up = np.stack([-c[:, 1], c[:, 0]], axis=-1)
    e = up - np.sum(up * c, axis=-1, keepdims=True) * c
    norm = np.linalg.norm(e, axis=-1, keepdims=True)
    if np.any(norm < 1e-6):  # "up" points at the centre: any perpendicular will do
        alt = np.zeros(dim)
        alt[0] = 1.0
        fix = alt - np.sum(alt * c, axis=-1, keepdims=True) * c
        fix = np.where(np.linalg.norm(fix, axis=-1, keepdims=True) < 1e-6,
                       np.roll(alt, 1) - np.sum(np.roll(alt, 1) * c, axis=-1, keepdims=True) * c,
                       fix)
        e = np.where(norm < 1e-6, fix, e)
        norm = np.linalg.norm(e, axis=-1, keepdims=True)
    return e / norm


__all__ = ["PulleyCables", "default_pulley_axes", "pulley_cables"]
