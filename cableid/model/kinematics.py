"""Cable kinematics of point-mass and rigid platforms, vectorised over whole runs.

Shapes: ``anchors`` is (n, d); a position ``p`` is (d,) or a run of positions (N, d); a
rotation ``R`` is (d, d) or (N, d, d) (planar 2 x 2, spatial 3 x 3; see
:mod:`cableid.model.rotation` for quaternions and yaw); ``attachments`` (the platform-frame
points ``b_i``) are (n, d). Functions broadcast: a single pose gives results without the
leading N axis.

Conventions (``docs/contract.md``): the unit vector ``u_i = (a_i - p) / |a_i - p|`` points from
the platform to the anchor, the cable pulls the platform along it, and ``l_dot > 0`` pays cable
out, so ``l_dot_i = -u_i . p_dot``.

Rigid platform: the cable leaves the platform at ``p + R b_i``, so the cable vector is
``a_i - (p + R b_i)``, and the cable's force ``tension_i u_i`` acts at the moment arm
``r_i = R b_i`` (world frame). The wrench the cables apply is ``W @ tension`` with the wrench
matrix ``W`` (columns ``[u_i; r_i x u_i]``: (dof, n), dof = 3 planar (the moment is the scalar
``r_x u_y - r_y u_x`` about the plane's normal) or 6 spatial). The length rates under the twist
``(v, omega)`` (``v = p_dot``, ``omega`` the world-frame angular velocity; the yaw rate for a
planar platform) are ``l_dot = -W^T [v; omega]``: the length Jacobian wrt the twist is
``-W^T`` (``dl/dp = -u_i``, ``dl/domega = -(r_i x u_i)``). The point mass is the special case
``b_i = 0``, ``R = I``, where ``W`` is the structure matrix ``A``. The same ``W`` holds for
cables over pulleys (:mod:`cableid.model.pulley`) with ``u_i`` the straight part's direction:
:func:`wrench_matrix` takes the unit vectors and moment arms, whatever computed them.
"""

from __future__ import annotations

import numpy as np


def cable_vectors(anchors: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Vectors from platform to anchors ``a_i - p`` [m].

    Parameters
    ----------
    anchors : ndarray, shape (n, d)
    p : ndarray, shape (d,) or (N, d)

    Returns
    -------
    ndarray, shape (n, d) or (N, n, d)
    """
    anchors = np.asarray(anchors, dtype=float)
    p = np.asarray(p, dtype=float)
    return anchors - p[..., None, :]


def cable_lengths(anchors: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Geometric cable lengths ``|a_i - p|`` [m], shape (n,) or (N, n)."""
    return np.linalg.norm(cable_vectors(anchors, p), axis=-1)


def unit_vectors(anchors: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Unit vectors ``u_i`` from platform to anchor, shape (n, d) or (N, n, d)."""
    v = cable_vectors(anchors, p)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def structure_matrix(anchors: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Structure matrix ``A`` (thesis eq. 2.21/2.27): columns are the unit vectors.

    The wrench the cables apply is ``A @ tension``.

    Returns
    -------
    ndarray, shape (d, n) or (N, d, n)
    """
    return np.swapaxes(unit_vectors(anchors, p), -1, -2)


def length_rates(anchors: np.ndarray, p: np.ndarray, p_dot: np.ndarray) -> np.ndarray:
    """Cable length rates ``l_dot = -u . p_dot`` [m/s] (thesis eq. 2.17-2.18), (n,) or (N, n)."""
    u = unit_vectors(anchors, p)
    return -np.einsum("...nd,...d->...n", u, np.asarray(p_dot, dtype=float))


def jacobian(anchors: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Length Jacobian ``dl/dp = -A^T`` (thesis eq. 2.18), shape (n, d) or (N, n, d)."""
    return -unit_vectors(anchors, p)


def wrench(anchors: np.ndarray, p: np.ndarray, tension: np.ndarray) -> np.ndarray:
    """Force the cables apply to the platform, ``A @ tension`` [N], shape (d,) or (N, d)."""
    u = unit_vectors(anchors, p)
    return np.einsum("...nd,...n->...d", u, np.asarray(tension, dtype=float))


def unit_vectors_and_lengths(anchors: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors ``u_i`` (n, d) or (N, n, d) and lengths ``|a_i - p|`` [m] (n,) or (N, n),
    from one evaluation of the cable vectors (what :func:`unit_vectors` and
    :func:`cable_lengths` give)."""
    v = cable_vectors(anchors, p)
    lengths = np.linalg.norm(v, axis=-1)
    return v / lengths[..., None], lengths


def length_covariance(u: np.ndarray, sigma_p: float, sigma_e: float) -> np.ndarray:
    """Covariance [m^2] of cable lengths computed from a measured platform position and read
    by encoders: ``sigma_p^2 U U^T + sigma_e^2 I`` (position noise ``sigma_p`` per axis
    propagated through ``dl/dp = -U``, encoder noise ``sigma_e`` in every cable).

    Parameters
    ----------
    u : ndarray, shape (N, n, d)
        Unit vectors.
    sigma_p, sigma_e : float
        Position and encoder noise [m].

    Returns
    -------
    ndarray, shape (N, n, n)
    """
    n = u.shape[1]
    return sigma_p**2 * np.einsum("kid,kjd->kij", u, u) + sigma_e**2 * np.eye(n)
# -- rigid platforms ---------------------------------------------------------------------------
def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar cross product ``a_x b_y - a_y b_x`` over the last axis (shape (..., 2) -> (...))."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def moment_arms(attachments: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    """Attachments in world orientation ``r_i = R b_i`` [m].

    Parameters
    ----------
    attachments : ndarray, shape (n, d)
        Platform-frame attachment points ``b_i``.
    R : ndarray, shape (d, d) or (N, d, d), optional
        Platform orientation; ``None`` is the identity.

    Returns
    -------
    ndarray, shape (n, d) or (N, n, d)
    """
    b = np.asarray(attachments, dtype=float)
    if R is None:
        return b.copy()
    return np.matmul(b, np.swapaxes(np.asarray(R, dtype=float), -1, -2))


def attachment_points(attachments: np.ndarray, p: np.ndarray,
                      R: np.ndarray | None = None) -> np.ndarray:
    """World attachment points ``p + R b_i`` [m], shape (n, d) or (N, n, d)."""
    p = np.asarray(p, dtype=float)
    return p[..., None, :] + moment_arms(attachments, R)


def rigid_cable_vectors(anchors: np.ndarray, attachments: np.ndarray, p: np.ndarray,
                        R: np.ndarray | None = None) -> np.ndarray:
    """Cable vectors ``a_i - (p + R b_i)`` [m] from attachment to anchor, (n, d) or (N, n, d)."""
    return np.asarray(anchors, dtype=float) - attachment_points(attachments, p, R)


def rigid_cable_lengths(anchors: np.ndarray, attachments: np.ndarray, p: np.ndarray,
                        R: np.ndarray | None = None) -> np.ndarray:
    """Geometric cable lengths ``|a_i - p - R b_i|`` [m], shape (n,) or (N, n)."""
    return np.linalg.norm(rigid_cable_vectors(anchors, attachments, p, R), axis=-1)


def rigid_unit_vectors(anchors: np.ndarray, attachments: np.ndarray, p: np.ndarray,
                       R: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors ``u_i`` from attachment point to anchor, shape (n, d) or (N, n, d)."""
    v = rigid_cable_vectors(anchors, attachments, p, R)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def wrench_matrix(unit: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """Wrench matrix ``W`` from the cables' unit vectors and moment arms.

    Column ``i`` is ``[u_i; r_i x u_i]``: the force and the moment about the platform's origin
    (the centre of mass) of a unit tension in cable ``i``. The cables' wrench is ``W @ tension``.

    Parameters
    ----------
    unit : ndarray, shape (n, d) or (N, n, d)
        Force directions ``u_i`` (towards the anchor, or the pulley's tangent point).
    arms : ndarray, shape (n, d) or (N, n, d)
        Moment arms ``r_i = R b_i`` [m].

    Returns
    -------
    ndarray, shape (dof, n) or (N, dof, n)
        dof = 3 (planar: ``F_x, F_y, M_z``) or 6 (spatial: ``F; M``).
    """
    u, r = np.broadcast_arrays(np.asarray(unit, dtype=float), np.asarray(arms, dtype=float))
    d = u.shape[-1]
    out = np.empty((*u.shape[:-2], 3 if d == 2 else 6, u.shape[-2]))
    for k in range(d):
        out[..., k, :] = u[..., k]
    if d == 2:
        out[..., 2, :] = r[..., 0] * u[..., 1] - r[..., 1] * u[..., 0]
    else:
        out[..., 3, :] = r[..., 1] * u[..., 2] - r[..., 2] * u[..., 1]
        out[..., 4, :] = r[..., 2] * u[..., 0] - r[..., 0] * u[..., 2]
        out[..., 5, :] = r[..., 0] * u[..., 1] - r[..., 1] * u[..., 0]
    return out


BLOCK = 1024
"""Poses per block of the rigid wrench matrix over a run (the temporaries stay in cache)."""


def rigid_wrench_matrix(anchors: np.ndarray, attachments: np.ndarray, p: np.ndarray,
                        R: np.ndarray | None = None) -> np.ndarray:
    """Wrench matrix of a rigid platform, (dof, n) or (N, dof, n) (see :func:`wrench_matrix`).

    Runs are processed in blocks of :data:`BLOCK` poses.
    """
    a = np.asarray(anchors, dtype=float)
    b = np.asarray(attachments, dtype=float)
    p = np.asarray(p, dtype=float)
    R = None if R is None else np.asarray(R, dtype=float)
    lead = np.broadcast_shapes(p.shape[:-1], () if R is None else R.shape[:-2])
    if len(lead) != 1 or lead[0] <= BLOCK:
        arms = moment_arms(b, R)
        v = a - (p[..., None, :] + arms)
        return wrench_matrix(v / np.linalg.norm(v, axis=-1, keepdims=True), arms)
    N = lead[0]
    d = a.shape[-1]
    P = np.broadcast_to(p, (N, d))
    Rs = None if R is None else np.broadcast_to(R, (N, d, d))
    out = np.empty((N, 3 if d == 2 else 6, a.shape[0]))
    for s in range(0, N, BLOCK):
        blk = slice(s, s + BLOCK)
        _rigid_wrench_block(a, b, P[blk], None if Rs is None else Rs[blk], out[blk])
    return out


def _rigid_wrench_block(a: np.ndarray, b: np.ndarray, P: np.ndarray, R: np.ndarray | None,
                        out: np.ndarray) -> None:
    """``out[k] = W(P[k], R[k])`` computed in the (pose, coordinate, cable) layout."""
    d = a.shape[-1]
    if R is None:
        arms = np.broadcast_to(b.T, (P.shape[0], d, b.shape[0]))
    else:  # arms[k, j, i] = sum_m R[k, j, m] b[i, m]
        arms = R[:, :, 0, None] * b[:, 0]
        for m in range(1, d):
            arms = arms + R[:, :, m, None] * b[:, m]
    v = a.T - P[:, :, None] - arms
    sq = v[:, 0] * v[:, 0]
    for m in range(1, d):
        sq += v[:, m] * v[:, m]
    u = v / np.sqrt(sq)[:, None, :]
    out[:, :d] = u
    if d == 2:
        out[:, 2] = arms[:, 0] * u[:, 1] - arms[:, 1] * u[:, 0]
    else:
        out[:, 3] = arms[:, 1] * u[:, 2] - arms[:, 2] * u[:, 1]
        out[:, 4] = arms[:, 2] * u[:, 0] - arms[:, 0] * u[:, 2]
        out[:, 5] = arms[:, 0] * u[:, 1] - arms[:, 1] * u[:, 0]


def twist_jacobian(unit: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """Length Jacobian wrt the twist ``(v, omega)``: ``-W^T``, shape (n, dof) or (N, n, dof).

    ``l_dot = J @ [v; omega]`` with ``omega`` the world-frame angular velocity (planar: the yaw
    rate); columns ``dl/dp = -u_i`` and ``dl/domega = -(r_i x u_i)``. To first order a small
    rotation ``R -> exp([dtheta]x) R`` changes the lengths by ``J[:, d:] @ dtheta``.
    """
    return -np.swapaxes(wrench_matrix(unit, arms), -1, -2)


def rigid_length_rates(anchors: np.ndarray, attachments: np.ndarray, p: np.ndarray,
                       R: np.ndarray | None, v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Cable length rates [m/s] of a rigid platform, ``-u_i . (v + omega x r_i)``, (n,) or (N, n).

    Parameters
    ----------
    v : ndarray, shape (d,) or (N, d)
        Velocity of the platform's origin [m/s].
    omega : ndarray, shape (3,) or (N, 3) spatial; () or (N,) planar (yaw rate)
        World-frame angular velocity [rad/s].
    """
    arms = moment_arms(attachments, R)
    vec = np.asarray(anchors, dtype=float) - (np.asarray(p, dtype=float)[..., None, :] + arms)
    u = vec / np.linalg.norm(vec, axis=-1, keepdims=True)
    om = np.asarray(omega, dtype=float)
    if u.shape[-1] == 2:
        om = om[..., None]
    twist = np.concatenate([np.asarray(v, dtype=float), om], axis=-1)
    return np.einsum("...nk,...k->...n", twist_jacobian(u, arms), twist)


def length_jacobian_anchors(unit: np.ndarray) -> np.ndarray:
    """``dl_i/da_i = u_i`` (the length of cable i depends only on anchor i), (n, d) or (N, n, d)."""
    return np.asarray(unit, dtype=float).copy()


def length_jacobian_attachments(unit: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    """``dl_i/db_i = -R^T u_i`` (platform-frame attachment), shape (n, d) or (N, n, d)."""
    u = np.asarray(unit, dtype=float)
    if R is None:
        return -u
    return -np.einsum("...kj,...nk->...nj", np.asarray(R, dtype=float), u)


__all__ = [
    "attachment_points",
    "cable_lengths",
    "cable_vectors",
    "cross2",
    "jacobian",
    "length_covariance",
    "length_jacobian_anchors",
    "length_jacobian_attachments",
    "length_rates",
    "moment_arms",
    "rigid_cable_lengths",
    "rigid_cable_vectors",
    "rigid_length_rates",
    "rigid_unit_vectors",
    "rigid_wrench_matrix",
    "structure_matrix",
    "twist_jacobian",
    "unit_vectors",
    "unit_vectors_and_lengths",
    "wrench",
    "wrench_matrix",
]
