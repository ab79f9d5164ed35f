"""Bringing streams of different, unaligned rates onto common sample times.

Interpolation never bridges a gap silently: samples that fall outside the source range or
inside a gap (a stretch without source samples longer than ``max_gap``) are marked invalid.
"""

from __future__ import annotations

import numpy as np

from cableid.errors import RunError


def interpolate(
    t_src: np.ndarray,
    values: np.ndarray,
    t_dst: np.ndarray,
    max_gap: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of a sampled signal at new times, with gaps kept visible.

    Parameters
    ----------
    t_src : ndarray, shape (N,)
        Source sample times [s], strictly increasing.
    values : ndarray, shape (N,) or (N, k)
        Source values.
    t_dst : ndarray, shape (M,)
        Times to interpolate at [s] (any order).
    max_gap : float, optional
        Longest source interval [s] that may be bridged. Default: 3x the median source period.

    Returns
    -------
    values_dst : ndarray, shape (M,) or (M, k)
        Interpolated values; NaN where not valid.
    valid : ndarray of bool, shape (M,)
        False where ``t_dst`` is outside ``[t_src[0], t_src[-1]]`` or inside a source interval
        longer than ``max_gap``.

    Raises
    ------
    RunError
        If ``values`` has not as many rows as ``t_src``, or ``t_src`` is not increasing.
    """
    t_src = np.asarray(t_src, dtype=np.float64)
    t_dst = np.asarray(t_dst, dtype=np.float64)
    vals = np.asarray(values, dtype=np.float64)
    if t_src.ndim != 1 or vals.shape[0] != t_src.shape[0]:
        raise RunError(f"values must have {t_src.shape[0]} rows like t_src, "
                         f"got shape {vals.shape}")
    flat = vals.reshape(vals.shape[0], -1)
    m = t_dst.shape[0]
    out = np.full((m, flat.shape[1]), np.nan)
    valid = np.zeros(m, dtype=bool)
    n = t_src.shape[0]
    if n == 0:
        return out.reshape((m,) + vals.shape[1:]), valid
    if n == 1:
        hit = t_dst == t_src[0]
        out[hit] = flat[0]
        return out.reshape((m,) + vals.shape[1:]), hit
    dt = np.diff(t_src)
    if np.any(dt <= 0):
        raise RunError("t_src must be strictly increasing")
    if max_gap is None:
        max_gap = 3.0 * float(np.median(dt))
    j = np.searchsorted(t_src, t_dst, side="right") - 1  # interval [j, j+1]
    inside = (t_dst >= t_src[0]) & (t_dst <= t_src[-1])
    j = np.clip(j, 0, n - 2)
    exact = (t_dst == t_src[j]) | (t_dst == t_src[j + 1])
    bridged = dt[j] <= max_gap
    valid = inside & (bridged | exact)
    w = ((t_dst - t_src[j]) / dt[j])[:, None]
    res = flat[j] * (1.0 - w) + flat[j + 1] * w
    out[valid] = res[valid]
    return out.reshape((m,) + vals.shape[1:]), valid


def gaps(t: np.ndarray, factor: float = 3.0) -> tuple[np.ndarray, float]:
    """Intervals of ``t`` [s] longer than ``factor`` x the median period.

    Returns
    -------
    starts : ndarray of int, shape (g,)
        Index ``i`` of each gap ``t[i] -> t[i + 1]``.
    median_period : float
        Median sample period [s] (NaN with fewer than 2 samples).
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2:
        return np.empty(0, dtype=np.intp), float("nan")
    dt = np.diff(t)
    med = float(np.median(dt))
    return np.flatnonzero(dt > factor * med), med
