"""Linear parametric models of a cable robot, shared by identification and adaptive control.

Force balance (any n, 2-D or 3-D, gravity, during motion). With ``u_i = (a_i - p)/l_i``,

    sum_i tau_i u_i = m (p_ddot - g)
    sum_i (tau_i / l_i) a_i = m (p_ddot - g) + p * sum_i tau_i / l_i

which is linear in the anchors. Dividing by ``s = sum_i tau_i / l_i`` gives the normalised form

    p + m (p_ddot - g) / s = sum_i w_i a_i,     w_i = (tau_i / l_i) / s,

a convex combination of the anchors. For ``p_ddot = g = 0`` this is exactly the thesis' static
model (eq. 3.10-3.14): ``w = [l2 l3, k1 l1 l3, k2 l1 l2] / sigma`` with ``k1 = tau2/tau1``,
``k2 = tau3/tau1``. For the 4-cable robot the thesis takes triplets of cables (eq. 3.31-3.35) of
the internal (homogeneous) tensions; :func:`thesis_regressor` reproduces that. In the notation of
:mod:`cableid.estimators` ``phi = w`` (n,), ``z`` (d,), ``Theta = anchors`` (n, d).

Kinematic model: ``|a_i - p|^2 = (e_i + o_i)^2`` with encoder length ``e_i`` and offset ``o_i``.
Expanding, ``2 a_i.p + 2 e_i o_i + (o_i^2 - |a_i|^2) = |p|^2 - e_i^2`` is linear in
``[a_i, o_i, c_i = o_i^2 - |a_i|^2]`` (:func:`squared_length_regressor`), which gives a closed-form
starting point for the nonlinear fit.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

Array = np.ndarray


def force_balance_regressor(
    tension: Array,
    lengths: Array,
    p: Array,
    p_ddot: Array | None = None,
    mass: float = 0.0,
    gravity: Array | None = None,
) -> tuple[Array, Array]:
    """Normalised force-balance regressor: ``Z = W @ anchors``.

    Parameters
    ----------
    tension : ndarray, shape (N, n) or (n,)
        Cable tensions [N] acting on the platform.
    lengths : ndarray, shape (N, n) or (n,)
        Geometric cable lengths [m] (encoder + offset, or ``|a - p|``).
    p : ndarray, shape (N, d) or (d,)
        Platform positions [m].
    p_ddot : ndarray, shape (N, d) or (d,), optional
        Platform accelerations [m/s^2]; ``None`` for the quasi-static model.
    mass : float
        Platform mass [kg].
    gravity : ndarray, shape (d,), optional
        Gravity acceleration [m/s^2].

    Returns
    -------
    W : ndarray, shape (N, n) or (n,)
        Weights ``w_i = (tau_i/l_i) / sum_j tau_j/l_j``; each row sums to 1.
    Z : ndarray, shape (N, d) or (d,)
        ``p + m (p_ddot - g) / s``.
    """
    tension = np.asarray(tension, dtype=float)
    lengths = np.asarray(lengths, dtype=float)
    p = np.asarray(p, dtype=float)
    q = tension / lengths
    s = np.sum(q, axis=-1, keepdims=True)
    W = q / s
    acc = np.zeros_like(p) if p_ddot is None else np.asarray(p_ddot, dtype=float)
    if gravity is not None:
        acc = acc - np.asarray(gravity, dtype=float)
    Z = p + mass * acc / s
    return W, Z


def force_balance_scale(tension: Array, lengths: Array) -> Array:
    """``s = sum_i tau_i / l_i`` [N/m]: multiplies the normalised residual into newtons."""
    return np.sum(np.asarray(tension, dtype=float) / np.asarray(lengths, dtype=float), axis=-1)


def thesis_regressor(tension: Array, lengths: Array, triplet: tuple[int, int, int] | None = None
                     ) -> Array:
    """The thesis' static regressor (eq. 3.13-3.14 / 3.34-3.35) for three cables.

    ``phi = [l_j l_k, k_a l_i l_k, k_b l_i l_j] / sigma`` with ``k_a = tau_j/tau_i``,
    ``k_b = tau_k/tau_i``; identical to :func:`force_balance_regressor`'s ``W`` restricted to
    the triplet's cables.

    Parameters
    ----------
    tension, lengths : ndarray, shape (N, n) or (n,)
    triplet : (i, j, k), optional
        Zero-based cable indices; default (0, 1, 2).

    Returns
    -------
    ndarray, shape (N, 3) or (3,)
    """
    i, j, k = (0, 1, 2) if triplet is None else triplet
    t = np.asarray(tension, dtype=float)
    L = np.asarray(lengths, dtype=float)
    li, lj, lk = L[..., i], L[..., j], L[..., k]
    ka = t[..., j] / t[..., i]
    kb = t[..., k] / t[..., i]
    sigma = lj * lk + ka * li * lk + kb * li * lj
    return np.stack([lj * lk, ka * li * lk, kb * li * lj], axis=-1) / sigma[..., None]


def cable_triplets(n: int) -> list[tuple[int, int, int]]:
    """All triplets ``i < j < k`` of ``n`` cables (thesis eq. 3.6)."""
    return list(combinations(range(n), 3))


def squared_length_regressor(encoder: Array, p: Array) -> tuple[Array, Array]:
    """Linear form of ``|a_i - p| = e_i + o_i`` for one cable after squaring.

    Unknowns ``x = [a_i (d), o_i, c_i]`` with ``c_i = o_i^2 - |a_i|^2``:
    ``[2 p, 2 e_i, 1] @ x = |p|^2 - e_i^2``.

    Parameters
    ----------
    encoder : ndarray, shape (N,)
        Encoder lengths of cable i [m].
    p : ndarray, shape (N, d)
        Platform positions [m].

    Returns
    -------
    H : ndarray, shape (N, d + 2)
    y : ndarray, shape (N,)
    """
    e = np.asarray(encoder, dtype=float)
    p = np.asarray(p, dtype=float)
    H = np.concatenate([2.0 * p, 2.0 * e[:, None], np.ones((e.shape[0], 1))], axis=1)
    y = np.einsum("nd,nd->n", p, p) - e**2
    return H, y


def solve_squared_length(encoder: Array, p: Array) -> tuple[Array, float]:
    """Closed-form anchor ``a_i`` (d,) and offset ``o_i`` of one cable from the squared model.

    Ordinary least squares on :func:`squared_length_regressor`; a starting point for the
    nonlinear fit (the squared residuals weight far samples more).
    """
    H, y = squared_length_regressor(encoder, p)
    x, *_ = np.linalg.lstsq(H, y, rcond=None)
    d = np.asarray(p).shape[1]
    return x[:d], float(x[d])


__all__ = [
    "cable_triplets",
    "force_balance_regressor",
    "force_balance_scale",
    "solve_squared_length",
    "squared_length_regressor",
    "thesis_regressor",
]
