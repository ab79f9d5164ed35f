"""Compiled batch kernels (numba) of the recursive estimators — imported only when one is used.

Each ``*_loop`` is the per-sample recursion of the class's ``update`` written as plain loops
for numba: O(p^2) per sample, no temporaries, IEEE arithmetic (no fastmath). They assume
checked, C-contiguous float64 input: ``Phi`` (N, p), ``Z`` (N, m); ``thT`` (m, p) is the
estimate transposed and ``P`` (p, p) the covariance (symmetric), both updated in place;
``hist`` (N // every, p, m) receives the estimate after samples every-1, 2 every-1, ...

``P`` stays exactly symmetric: its rank-1 update is ``P - u u^T`` with ``u = P phi /
sqrt(denominator)``, and ``P phi`` of the next sample is accumulated in the same pass
(:func:`_downdate`, shared by RLS and the Kalman filter).

The helpers are inlined into the kernels by numba (``inline="always"``); the kernels run as
fast as the hand-written loops they replaced (benchmarks/bench_estimators.py), which is fragile:
taking ``p`` from ``P`` and a row view ``P[i]`` in :func:`_downdate`, and writing the Kalman
innovation variance out in its kernel, each mattered 1.5-2x at p = 3.

Importing this module imports numba; :func:`cableid.estimators.base.kernel` decides whether
to (see ``AUTO_MIN_SAMPLES`` there). The kernels are compiled on first call and cached on disk
(``cableid/estimators/__pycache__``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

Array = np.ndarray

_jit = njit(cache=True, error_model="numpy", nogil=True)
_inline = njit(cache=True, error_model="numpy", nogil=True, inline="always")


# -- shared pieces ------------------------------------------------------------------------------
@_inline
def _mat_t_vec(M: Array, Phi: Array, n: int, out: Array) -> None:
    """``out = M^T Phi[n]`` (for symmetric ``M``: ``M Phi[n]``), summed over rows of ``M``."""
    p = out.shape[0]
    for i in range(p):
        out[i] = 0.0
    for j in range(p):
        for i in range(p):
            out[i] += M[j, i] * Phi[n, j]


@_inline
def _row_dot(Phi: Array, n: int, v: Array, s: float) -> float:
    """``s + Phi[n] . v`` (summed left to right from ``s``)."""
    for i in range(v.shape[0]):
        s += Phi[n, i] * v[i]
    return s


@_inline
def _error(Phi: Array, Z: Array, n: int, thT: Array, j: int) -> float:
    """A-priori error ``Z[n, j] - Phi[n] . thT[j]`` of output column ``j``."""
    s = 0.0
    for i in range(thT.shape[1]):
        s += Phi[n, i] * thT[j, i]
    return Z[n, j] - s


@_inline
def _downdate(P: Array, Pphi: Array, Pn: Array, inv_d: float, scale: float, Phi: Array,
              nn: int) -> None:
    """``P <- (P - Pphi Pphi^T inv_d) * scale`` as ``P - u u^T`` (``u = Pphi sqrt(inv_d)``),
    exactly symmetric, and ``Pphi <- P Phi[nn]`` of the updated ``P`` in the same pass."""
    p = P.shape[0]
    sd = math.sqrt(inv_d)
    for i in range(p):
        Pphi[i] *= sd
        Pn[i] = 0.0
    for i in range(p):
        ui = Pphi[i]
        fi = Phi[nn, i]
        Pi = P[i]
        for j in range(p):
            v = (Pi[j] - ui * Pphi[j]) * scale
            Pi[j] = v
            Pn[j] += v * fi
    for i in range(p):
        Pphi[i] = Pn[i]


@_inline
def _store(hist: Array, row: int, thT: Array) -> None:
    """``hist[row] = thT^T``."""
    m, p = thT.shape
    for i in range(p):
        for j in range(m):
            hist[row, i, j] = thT[j, i]


# -- kernels ------------------------------------------------------------------------------------
@_jit
def rls_loop(
    Phi: Array, Z: Array, thT: Array, P: Array, sse: Array, neff: float, lam: float,
    alpha: float, gain: float, every: int, hist: Array,
) -> float:
    """:func:`~cableid.estimators.base.rls_step` over the rows of ``Phi`` with ``c = gain /
    (1 + alpha phi^T phi)``, and the noise statistics of :meth:`RLS.update
    <cableid.estimators.rls.RLS.update>`; returns the new effective sample count."""
    N, p = Phi.shape
    m = Z.shape[1]
    Pphi = np.zeros(p)
    Pn = np.empty(p)
    inv_lam = 1.0 / lam
    row = 0
    nxt = every - 1
    if N > 0:
        _mat_t_vec(P, Phi, 0, Pphi)
    for n in range(N):
        pp = 0.0
        for i in range(p):
            pp += Phi[n, i] * Phi[n, i]
        c = 1.0 / (1.0 + alpha * pp) * gain
        denom = _row_dot(Phi, n, Pphi, lam / c)
        inv_d = 1.0 / denom
        w = lam * inv_d
        for j in range(m):
            e = _error(Phi, Z, n, thT, j)
            for i in range(p):
                thT[j, i] += (Pphi[i] * inv_d) * e
            sse[j] = lam * sse[j] + e * e * w
        neff = lam * neff + 1.0
        _downdate(P, Pphi, Pn, inv_d, inv_lam, Phi, min(n + 1, N - 1))
        if n == nxt:
            _store(hist, row, thT)
            row += 1
            nxt += every
    return neff


@_jit
def gradient_loop(
    Phi: Array, Z: Array, thT: Array, GT: Array, g: float, scalar_gain: bool, alpha: float,
    dt: float, S: Array, sse: Array, every: int, hist: Array,
) -> None:
    """:func:`~cableid.estimators.base.gradient_step` over the rows of ``Phi`` (gain ``g`` if
    ``scalar_gain``, else the matrix ``GT.T``), the noise statistics of
    :meth:`NormalisedGradient.update <cableid.estimators.gradient.NormalisedGradient.update>`,
    and ``sum phi phi^T / m^2`` added to ``S`` (in partial sums of 4096 samples, for
    accuracy)."""
    N, p = Phi.shape
    m = Z.shape[1]
    gphi = np.empty(p)
    Sc = np.zeros((p, p))
    row = 0
    nxt = every - 1
    for n in range(N):
        pp = 0.0
        for i in range(p):
            pp += Phi[n, i] * Phi[n, i]
        ms2 = 1.0 + alpha * pp
        if scalar_gain:
            for i in range(p):
                gphi[i] = g * Phi[n, i]
        else:
            _mat_t_vec(GT, Phi, n, gphi)
        step = dt / ms2
        for j in range(m):
            e = _error(Phi, Z, n, thT, j)
            for i in range(p):
                thT[j, i] += gphi[i] * e * step
            sse[j] += e * e / ms2
        w = 1.0 / ms2
        for i in range(p):
            wi = Phi[n, i] * w
            for j in range(p):
                Sc[i, j] += wi * Phi[n, j]
        if n % 4096 == 4095:
            for i in range(p):
                for j in range(p):
                    S[i, j] += Sc[i, j]
                    Sc[i, j] = 0.0
        if n == nxt:
            _store(hist, row, thT)
            row += 1
            nxt += every
    for i in range(p):
        for j in range(p):
            S[i, j] += Sc[i, j]


@_jit
def kalman_loop(
    Phi: Array, Z: Array, thT: Array, P: Array, q: float, r: float, block: int, sse: Array,
    every: int, hist: Array,
) -> None:
    """:func:`~cableid.estimators.base.kalman_rw_step` over the rows of ``Phi`` (``block =
    1``), or the block filter.

    ``block > 1``: before each block of that many samples ``q * block`` is added to ``P``, then
    the block's samples are taken one by one without process noise — the exact posterior for
    parameters constant over the block, i.e. the information-form fold of the numpy path — and
    every sample of the block gets the block-end estimate in ``hist``. The noise statistics
    sum the normalised innovations of the samples taken one by one (within a block without
    process noise): the chain rule of the block's innovation ``e^T (H P H^T + r I)^-1 e`` under
    its prior, as the numpy path computes it. (Until issue 15 each sample's innovation under
    the block prior was weighted by its own variance alone, which ignores that the block's
    innovations share the prior's error: a first block under a diffuse prior then added ~0
    while its samples were counted, 4e-10 instead of 9e-5 for one block of 32.) With
    ``block = 1`` they are those of :meth:`KalmanRW.update
    <cableid.estimators.kalman.KalmanRW.update>`.
    """
    N, p = Phi.shape
    m = Z.shape[1]
    Pphi = np.zeros(p)
    Pn = np.empty(p)
    row = 0
    nxt = every - 1
    hi = 0
    if N > 0:
        _mat_t_vec(P, Phi, 0, Pphi)
    for n in range(N):
        if n == hi:  # block start: process noise of the whole block
            hi = min(N, n + block)
            qb = q * (hi - n)
            for i in range(p):
                P[i, i] += qb
                Pphi[i] += qb * Phi[n, i]
        s = r  # (not _row_dot: numba then compiles this loop 1.5x slower at p = 3)
        for i in range(p):
            s += Phi[n, i] * Pphi[i]
        inv_s = 1.0 / s
        w = r / s
        for j in range(m):
            e = _error(Phi, Z, n, thT, j)
            for i in range(p):
                thT[j, i] += (Pphi[i] * inv_s) * e
            sse[j] += e * e * w
        _downdate(P, Pphi, Pn, inv_s, 1.0, Phi, min(n + 1, N - 1))
        if n == hi - 1:
            while nxt <= n:
                _store(hist, row, thT)
                row += 1
                nxt += every


__all__ = ["gradient_loop", "kalman_loop", "rls_loop"]
