"""Numpy batch paths of the recursive estimators: the fallback without numba, and the path
``"auto"`` takes for short runs while numba is not yet imported.

Vectorised over chunks of :data:`CHUNK` samples (no (N, p, p) temporaries): the information
form for RLS (:func:`rls_fit`), a pairwise scan of the affine recursion for the gradient law
(:func:`gradient_fit`), a square-root (QR) fold per block for the block Kalman filter
(:func:`kalman_blocks_fit`). Each takes the estimator's state in matrix form — ``theta`` (p, m),
``P`` (p, p), ``Z`` (N, m) — and returns the new state and the history (N // every, p, m),
the rows after samples ``every-1, 2 every-1, ...``; the classes store it.
"""

from __future__ import annotations

import math

import numpy as np

from cableid.estimators.base import Array, first_kept

CHUNK = 8192
"""Samples per chunk (bounds the (chunk, p, p) temporaries)."""


def affine_scan(A: Array, B: Array, x0: Array) -> Array:
    """States of ``x_k = A_k x_{k-1} + B_k`` (k = 0..N-1, ``x_{-1} = x0``), vectorised.

    Pairwise reduction: neighbouring steps are composed into one, the half-length problem is
    solved recursively for the odd states, and the even states follow by one step each. About
    2N small matrix products in all (work-efficient, depth log N).

    A (N, p, p), B (N, p, m), x0 (p, m) -> (N, p, m).
    """
    n = A.shape[0]
    out = np.empty_like(B)
    if n == 1:
        out[0] = A[0] @ x0 + B[0]
        return out
    h = n // 2
    a_odd, a_even = A[1 : 2 * h : 2], A[0 : 2 * h : 2]
    A2 = np.matmul(a_odd, a_even)
    B2 = np.matmul(a_odd, B[0 : 2 * h : 2]) + B[1 : 2 * h : 2]
    odd = affine_scan(A2, B2, x0)
    out[1 : 2 * h : 2] = odd
    out[0] = A[0] @ x0 + B[0]
    ne = (n - 1) // 2  # even indices 2, 4, ... < n
    if ne:
        out[2 : 2 * ne + 1 : 2] = np.matmul(A[2 : 2 * ne + 1 : 2], odd[:ne]) + B[2 : 2 * ne + 1 : 2]
    return out


def decay_cumsum(X: Array, lam: float, x0: Array) -> Array:
    """``y_k = lam y_{k-1} + X_k`` with ``y_{-1} = x0`` over the first axis, in chunks.

    Chunked so that ``lam^-L`` stays below 1e8 (no overflow, little cancellation).
    """
    n = X.shape[0]
    if lam == 1.0:
        return np.cumsum(X, axis=0) + x0
    L = max(1, min(n, int(math.floor(8.0 * math.log(10.0) / -math.log(lam)))))
    out = np.empty_like(X)
    prev = x0
    for start in range(0, n, L):
        stop = min(n, start + L)
        k = np.arange(stop - start, dtype=float)
        shape = (-1,) + (1,) * (X.ndim - 1)
        w_in = lam ** (-k).reshape(shape)
        w_out = lam ** k.reshape(shape)
        acc = np.cumsum(X[start:stop] * w_in, axis=0)
        out[start:stop] = w_out * (acc + lam * prev)
        prev = out[stop - 1]
    return out


def rls_fit(theta0: Array, P: Array, sse: Array, neff: float, Phi: Array, Z: Array,
            lam: float, c: Array, every: int) -> tuple[Array, Array, Array, float, Array]:
    """RLS over a run in information form: ``S_k = lam S_{k-1} + c_k phi phi^T``, ``r_k = lam
    r_{k-1} + c_k phi z^T`` by decayed cumulative sums, then batched solves; the noise
    statistics from the exactly minimised weighted cost.

    Parameters
    ----------
    theta0 : ndarray, shape (p, m)
    P : ndarray, shape (p, p)
    sse : ndarray, shape (m,)
        Weighted squared errors so far.
    neff : float
        Effective sample count so far.
    Phi : ndarray, shape (N, p), N >= 1
    Z : ndarray, shape (N, m)
    lam : float
        Forgetting factor.
    c : ndarray, shape (N,)
        Sample weights.
    every : int

    Returns
    -------
    theta (p, m), P (p, p), sse (m,), neff, history (N // every, p, m)
    """
    N, p = Phi.shape
    S0 = np.linalg.inv(P)
    r0 = S0 @ theta0
    hist = np.empty((N // every, *theta0.shape))
    S_end, R_end = S0, r0
    for lo in range(0, N, CHUNK):
        hi = min(N, lo + CHUNK)
        ph, cw = Phi[lo:hi], c[lo:hi, None, None]
        S = decay_cumsum(cw * ph[:, :, None] * ph[:, None, :], lam, S_end)
        R = decay_cumsum(cw * ph[:, :, None] * Z[lo:hi, None, :], lam, R_end)
        j0 = first_kept(lo, every)
        keep = slice((j0 + 1) * every - 1 - lo, None, every)
        sol = np.linalg.solve(S[keep], R[keep])
        hist[j0 : j0 + sol.shape[0]] = sol
        S_end, R_end = S[-1], R[-1]
    theta = np.linalg.solve(S_end, R_end)
    # the recursive cost sum equals the minimised exponentially weighted LS cost plus the
    # prior term; compute it directly (numerically stabler than summing increments)
    res = Z - Phi @ theta
    decay = lam ** np.arange(N - 1, -1, -1, dtype=float)
    dtheta = theta - theta0
    prior = lam**N * (np.einsum("pm,pq,qm->m", dtheta, S0, dtheta))
    cost = np.einsum("n,nm->m", decay * c, np.square(res)) + prior
    # J_min(after) = lam^N J_min(before) + cost: the quadratic prior summarises earlier data
    sse = lam**N * sse + cost
    neff = float(lam**N * neff + np.sum(decay))
    return theta, np.linalg.inv(S_end), sse, neff, hist


def gradient_fit(x: Array, P: Array, Phi: Array, Z: Array, G: Array, alpha: float, dt: float,
                 every: int) -> tuple[Array, Array, Array, Array]:
    """The normalised gradient law over a run: the affine recursion ``theta_k = A_k
    theta_{k-1} + B_k`` by a work-efficient pairwise scan (about 2N small matrix products) in
    chunks, and the least-squares covariance ``(P^-1 + sum phi phi^T / m^2)^-1``.

    Parameters
    ----------
    x : ndarray, shape (p, m)
    P : ndarray, shape (p, p)
    Phi, Z : ndarray, shapes (N, p), (N, m), N >= 1
    G : ndarray, shape (p, p)
        Gain matrix.
    alpha, dt : float
    every : int

    Returns
    -------
    theta (p, m), P (p, p), sse increment (m,), history (N // every, p, m)
    """
    N, p = Phi.shape
    hist = np.empty((N // every, *x.shape))
    sse = np.zeros(x.shape[1])
    S = np.linalg.inv(P)
    for lo in range(0, N, CHUNK):
        hi = min(N, lo + CHUNK)
        ph, zc = Phi[lo:hi], Z[lo:hi]
        ms2 = 1.0 + alpha * np.einsum("np,np->n", ph, ph)
        GPhi = ph @ G.T  # rows Gamma phi_k
        w = dt / ms2
        A = np.eye(p)[None] - w[:, None, None] * GPhi[:, :, None] * ph[:, None, :]
        B = w[:, None, None] * GPhi[:, :, None] * zc[:, None, :]
        h = affine_scan(A, B, x)
        prev = np.concatenate([x[None], h[:-1]], axis=0)
        err = zc - np.einsum("np,npm->nm", ph, prev)
        sse += np.sum(np.square(err) / ms2[:, None], axis=0)
        S = S + np.einsum("n,np,nq->pq", 1.0 / ms2, ph, ph)
        j0 = first_kept(lo, every)
        kept = h[(j0 + 1) * every - 1 - lo :: every]
        hist[j0 : j0 + kept.shape[0]] = kept
        x = h[-1]
    return x, np.linalg.inv(S), sse, hist


def kalman_blocks_fit(theta: Array, P: Array, Phi: Array, Z: Array, q: float, r: float,
                      block: int, every: int) -> tuple[Array, Array, Array, Array]:
    """The block Kalman filter over a run: each block's information ``sum phi phi^T / r``,
    ``sum phi z^T / r`` added to the prior's in one update, in square-root form (QR of the
    stacked prior factor ``chol(P + q block I)^-1`` and block rows ``phi / sqrt(r)``: the
    conditioning of the covariance, not of its square, as the per-sample filter).

    Parameters
    ----------
    theta : ndarray, shape (p, m)
    P : ndarray, shape (p, p)
    Phi, Z : ndarray, shapes (N, p), (N, m)
    q, r : float
        Process and measurement noise variances.
    block, every : int

    Returns
    -------
    theta (p, m), P (p, p), sse increment (m,), history (N // every, p, m)
    """
    N, p = Phi.shape
    hist = np.empty((N // every, *theta.shape))
    sse = np.zeros(theta.shape[1])
    eye = np.eye(p)
    sr = math.sqrt(r)
    for lo in range(0, N, block):
        hi = min(N, lo + block)
        ph, zb = Phi[lo:hi], Z[lo:hi]
        Pm = P + q * (hi - lo) * eye
        Pm = 0.5 * (Pm + Pm.T)
        err = zb - ph @ theta
        W0 = np.linalg.solve(np.linalg.cholesky(Pm), eye)  # W0^T W0 = Pm^-1
        Q, R = np.linalg.qr(np.vstack([W0, ph / sr]))
        # the block's innovation under its prior, r e^T (H Pm H^T + r I)^-1 e per column (its
        # samples' innovations share the prior's error, so not each by its own variance): the
        # minimised cost of the stacked system [W0; phi / sqrt(r)] d = [0; e / sqrt(r)]
        b = np.vstack([np.zeros((p, err.shape[1])), err / sr])
        res = b - Q @ (Q.T @ b)
        sse += r * np.sum(res * res, axis=0)
        Rinv = np.linalg.solve(R, eye)
        theta = theta + Rinv @ (Q[p:].T @ (err / sr))
        P = Rinv @ Rinv.T
        j0 = first_kept(lo, every)
        j1 = hi // every
        hist[j0:j1] = theta
    return theta, P, sse, hist


__all__ = ["CHUNK", "affine_scan", "decay_cumsum", "gradient_fit", "kalman_blocks_fit",
           "rls_fit"]
