"""Rotations of a rigid platform, vectorised over runs: quaternions, matrices, yaw, SO(3) exp/log.

Conventions
-----------
- Quaternions are ``[x, y, z, w]`` (vector part first, as ROS ``geometry_msgs/Quaternion``,
  ``foxglove.Pose`` and ``scipy.spatial.transform.Rotation`` order them), Hamilton product,
  and rotate platform-frame vectors into the world (base) frame: ``v_world = R(q) @ v_platform``.
  Functions accept unnormalised quaternions and normalise them first; results put ``w >= 0``.
- A planar platform turns about the plane's normal by the yaw ``psi`` [rad]:
  ``R(psi) = [[cos, -sin], [sin, cos]]``; from a quaternion the yaw is the rotation about z.
- Rotation vectors (axis times angle [rad], shape (..., 3)) are the SO(3) exponential
  coordinates: ``so3_exp(omega)`` is the rotation by ``|omega|`` about ``omega``.
- Every function broadcasts over leading axes: ``(4,)`` or ``(N, 4)`` quaternions, ``(3, 3)``
  or ``(N, 3, 3)`` matrices, scalars or ``(N,)`` yaws.

The maths assumes valid input (finite numbers; non-zero quaternions); it does not check.
"""

from __future__ import annotations

import numpy as np

_SMALL_ANGLE = 1e-6
"""Below this rotation angle [rad] the exp/log maps use their Taylor series."""


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[v]x`` with ``[v]x @ w == v x w``.

    Parameters
    ----------
    v : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``q / |q|`` with ``w >= 0`` (the same rotation), shape (..., 4)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``[-x, -y, -z, w]`` (the inverse rotation of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (rotate by ``q2`` first, then ``q1``), shape (..., 4)."""
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    v1, w1 = q1[..., :3], q1[..., 3:]
    v2, w2 = q2[..., :3], q2[..., 3:]
    v = w1 * v2 + w2 * v1 + np.cross(v1, v2)
    w = w1 * w2 - np.sum(v1 * v2, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions ``[x, y, z, w]`` (normalised first).

    Parameters
    ----------
    q : ndarray, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``R`` with ``v_world = R @ v_platform``.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[x, y, z, w]`` (``w >= 0``) of rotation matrices.

    Shepperd's method: of the four algebraically equal formulas the one with the largest
    denominator is used per matrix, so the result is accurate for every rotation (also near
    180 degrees, where ``w`` is small).

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)
        Proper rotation matrices (orthonormal, determinant +1).

    Returns
    -------
    ndarray, shape (..., 4)
    """
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # 4 w^2, 4 x^2, 4 y^2, 4 z^2 (each >= 0 up to rounding)
    cand = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22],
                    axis=-1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], axis=-1)[..., 0], 0.0)) * 2
    d21 = R[..., 2, 1] - R[..., 1, 2]
    d02 = R[..., 0, 2] - R[..., 2, 0]
    d10 = R[..., 1, 0] - R[..., 0, 1]
    s21 = R[..., 2, 1] + R[..., 1, 2]
    s02 = R[..., 0, 2] + R[..., 2, 0]
    s10 = R[..., 1, 0] + R[..., 0, 1]
    # the four formulas, by which component is largest (w, x, y, z); all divide by that s > 0
    q0 = np.stack([d21 / s, d02 / s, d10 / s, s / 4], axis=-1)
    q1 = np.stack([s / 4, s10 / s, s02 / s, d21 / s], axis=-1)
    q2 = np.stack([s10 / s, s / 4, s21 / s, d02 / s], axis=-1)
    q3 = np.stack([s02 / s, s21 / s, s / 4, d10 / s], axis=-1)
    kk = k[..., None]
    q = np.where(kk == 0, q0, np.where(kk == 1, q1, np.where(kk == 2, q2, q3)))
    return quat_normalize(q)


def quat_from_rotvec(omega: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotation vectors (the exponential map), shape (..., 3) -> (..., 4)."""
    omega = np.asarray(omega, dtype=float)
    theta = np.linalg.norm(omega, axis=-1, keepdims=True)
    half = 0.5 * theta
    small = theta < _SMALL_ANGLE
    # sin(theta/2)/theta, with its Taylor series 1/2 - theta^2/48 near zero
    safe = np.where(small, 1.0, theta)
    k = np.where(small, 0.5 - theta * theta / 48.0, np.sin(half) / safe)
    q = np.concatenate([k * omega, np.cos(half)], axis=-1)
    return np.where(q[..., 3:4] < 0, -q, q)


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (angle in [0, pi]) of quaternions (the logarithm), (..., 4) -> (..., 3)."""
    q = quat_normalize(q)
    v, w = q[..., :3], q[..., 3:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, w)
    small = s < 0.5 * _SMALL_ANGLE
    # theta / s -> 2 / w as s -> 0 (w -> 1); error O(s^2)
    k = np.where(small, 2.0 / np.where(small, w, 1.0), theta / np.where(small, 1.0, s))
    return k * v


def so3_exp(omega: np.ndarray) -> np.ndarray:
    """Rotation matrices ``exp([omega]x)`` (Rodrigues), shape (..., 3) -> (..., 3, 3)."""
    omega = np.asarray(omega, dtype=float)
    theta = np.linalg.norm(omega, axis=-1)[..., None, None]
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    K = skew(omega)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices (angle in [0, pi]), (..., 3, 3) -> (..., 3).

    Computed through :func:`matrix_to_quat`, so it is accurate near 0 and near 180 degrees
    (where ``(R - R^T)/2`` vanishes and the axis must come from the symmetric part).
    """
    return rotvec_from_quat(matrix_to_quat(R))


def so3_left_jacobian(omega: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J_l`` of SO(3) at rotation vectors ``omega``, (..., 3) -> (..., 3, 3).

    ``exp(omega + d) = exp(J_l(omega) d) exp(omega)`` to first order, so a rotation
    ``R(t) = exp(phi(t)) R_0`` turns at the world-frame angular velocity
    ``J_l(phi) phi_dot``: ``J_l = I + (1 - cos t)/t^2 [omega]x + (t - sin t)/t^3 [omega]x^2``.
    """
    omega = np.asarray(omega, dtype=float)
    theta = np.linalg.norm(omega, axis=-1)[..., None, None]
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (safe - np.sin(safe)) / safe**3)
    K = skew(omega)
    return np.eye(3) + a * K + b * (K @ K)


def orientation_error(R: np.ndarray, R_target: np.ndarray) -> np.ndarray:
    """World-frame rotation vector that turns ``R`` into ``R_target``: ``log(R_target R^T)``.

    ``exp(e) @ R == R_target``; a torque proportional to ``e`` turns the platform towards the
    target (the SO(3) error of an orientation controller), ``|e|`` is the angle between them.

    Parameters
    ----------
    R, R_target : ndarray, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    R = np.asarray(R, dtype=float)
    return so3_log(np.asarray(R_target, dtype=float) @ np.swapaxes(R, -1, -2))


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into ``[-pi, pi)`` [rad]."""
    angle = np.asarray(angle, dtype=float)
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def yaw_to_matrix(yaw: np.ndarray) -> np.ndarray:
    """Planar rotation matrices of yaw angles [rad], shape (...) -> (..., 2, 2)."""
    yaw = np.asarray(yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty((*yaw.shape, 2, 2))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    return out


def matrix_to_yaw(R: np.ndarray) -> np.ndarray:
    """Yaw [rad] in ``[-pi, pi]`` of planar rotation matrices, shape (..., 2, 2) -> (...)."""
    R = np.asarray(R, dtype=float)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def quat_to_yaw(q: np.ndarray) -> np.ndarray:
    """Rotation about z [rad] of quaternions ``[x, y, z, w]`` (a planar platform's yaw).

    For a quaternion that is a pure rotation about z this is exact; otherwise it is the yaw of
    the z-y-x (yaw-pitch-roll) decomposition, i.e. the heading of the rotated x axis.
    """
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_to_quat(yaw: np.ndarray) -> np.ndarray:
    """Quaternions ``[0, 0, sin(yaw/2), cos(yaw/2)]`` (``w >= 0``), shape (...) -> (..., 4)."""
    yaw = wrap_angle(yaw)
    half = 0.5 * yaw
    zeros = np.zeros_like(half)
    return np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)


def orientation_matrix(orientation: np.ndarray, dimension: int) -> np.ndarray:
    """Rotation matrices of a run's orientations: yaw (planar) or quaternions (spatial).

    Parameters
    ----------
    orientation : ndarray, shape (N,) or () for ``dimension = 2`` (yaw [rad]);
        shape (N, 4) or (4,) for ``dimension = 3`` (quaternions ``[x, y, z, w]``).
    dimension : int
        2 or 3.

    Returns
    -------
    ndarray, shape (N, d, d) or (d, d)
    """
    if dimension == 2:
        return yaw_to_matrix(orientation)
    return quat_to_matrix(orientation)


__all__ = [
    "matrix_to_quat",
    "matrix_to_yaw",
    "orientation_error",
    "orientation_matrix",
    "quat_conjugate",
    "quat_from_rotvec",
    "quat_multiply",
    "quat_normalize",
    "quat_to_matrix",
    "quat_to_yaw",
    "rotvec_from_quat",
    "skew",
    "so3_exp",
    "so3_left_jacobian",
    "so3_log",
    "wrap_angle",
    "yaw_to_matrix",
    "yaw_to_quat",
]
