"""Cable kinematics of a point-mass platform, vectorised over whole runs.

Shapes: ``anchors`` is (n, d); a pose ``p`` is (d,) or a run of poses (N, d). Functions
broadcast: a single pose gives results without the leading N axis.

Conventions (``CONTRACT.md``): the unit vector ``u_i = (a_i - p) / |a_i - p|`` points from the
platform to the anchor, the cable pulls the platform along it, and ``l_dot > 0`` pays cable out,
so ``l_dot_i = -u_i . p_dot``.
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


__all__ = [
    "cable_lengths",
    "cable_vectors",
    "jacobian",
    "length_covariance",
    "length_rates",
    "structure_matrix",
    "unit_vectors",
    "unit_vectors_and_lengths",
    "wrench",
]
