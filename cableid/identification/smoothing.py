"""Platform velocity and acceleration from the camera pose stream: Kalman filter + RTS smoother.

The motion model is a white-jerk model per axis (state ``[p, p_dot, p_ddot]``) with the camera
position as measurement. Two paths give the same estimates:

* :func:`kalman_smooth` - filterpy's :class:`~filterpy.kalman.KalmanFilter` with its
  ``batch_filter`` / ``rts_smoother`` over the true (irregular) sample intervals; exact but
  about 20-40 us per sample.
* :func:`steady_state_smooth` - the same filter and smoother at their steady-state gains on a
  regular grid, run as linear recursive filters (``scipy.signal.lfilter``): vectorised, for long
  logs. Stamp jitter is handled by moving each sample to the grid with the first-pass velocity.

:func:`smooth_pose` picks one, rejects camera glitches (samples far from the smoothed path) and
re-smooths without them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cableid.errors import IdentificationError, MethodError

if TYPE_CHECKING:
    import pandas as pd

EXACT_MAX_SAMPLES = 2_000
"""Above this many pose samples :func:`smooth_pose` uses the steady-state path by default."""


def white_jerk_model(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition ``F`` (3, 3) and process noise ``Q`` (3, 3) of the white-jerk model.

    Parameters
    ----------
    dt : float
        Sample interval [s].
    q : float
        Jerk power spectral density [m^2/s^5].
    """
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = q * np.array(
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    return F, Q


def kalman_smooth(
    t: np.ndarray, z: np.ndarray, *, q: float, r: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RTS-smoothed position, velocity and acceleration through filterpy (exact, per sample).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times [s], increasing (irregular intervals allowed).
    z : ndarray, shape (N, d)
        Measured positions [m].
    q : float
        Jerk power spectral density [m^2/s^5].
    r : float
        Position measurement standard deviation [m].

    Returns
    -------
    p, v, a : ndarray, each shape (N, d)
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    N, d = z.shape
    from filterpy.kalman import KalmanFilter  # imported on use: filterpy loads scipy.stats

    kf = KalmanFilter(dim_x=3 * d, dim_z=d)
    idx = np.arange(d)
    H = np.zeros((d, 3 * d))
    H[idx, 3 * idx] = 1.0
    kf.H = H
    kf.R = np.eye(d) * r * r
    x0 = np.zeros(3 * d)
    x0[3 * idx] = z[0]
    kf.x = x0
    P0 = np.zeros(3 * d)
    P0[3 * idx] = r * r
    P0[3 * idx + 1] = 10.0
    P0[3 * idx + 2] = 100.0
    kf.P = np.diag(P0)
    dts = np.diff(t, prepend=t[0] - (t[1] - t[0] if N > 1 else 1.0))
    Fs, Qs = [], []
    eye = np.eye(d)
    for dt in dts:
        F, Q = white_jerk_model(float(dt), q)
        Fs.append(np.kron(eye, F))
        Qs.append(np.kron(eye, Q))
    # filterpy 2.0.0 no longer reshapes 1-D measurement rows: pass column vectors
    zs = [row.reshape(d, 1) for row in z]
    kf.x = kf.x.reshape(-1, 1)
    means, covs, _, _ = kf.batch_filter(zs, Fs=Fs, Qs=Qs, update_first=True)
    xs, _, _, _ = kf.rts_smoother(means, covs, Fs=Fs, Qs=Qs)
    xs = np.asarray(xs).reshape(N, d, 3)
    return xs[:, :, 0], xs[:, :, 1], xs[:, :, 2]


@dataclass(frozen=True)
class SteadyStateGains:
    """Steady-state Kalman gain ``K`` (3,), RTS gain ``C`` (3, 3) and innovation variance ``S``
    of one axis."""

    F: np.ndarray
    K: np.ndarray
    C: np.ndarray
    S: float


def prediction_covariance(F: np.ndarray, Q: np.ndarray, r: float) -> np.ndarray:
    """Steady-state a-priori covariance (3, 3) of the filter measuring the first state.

    Solves the discrete Riccati equation by the structure-preserving doubling algorithm
    (quadratic convergence, a few dozen 3x3 operations; much cheaper than a general solver).
    """
    A = F.T.copy()
    G = np.zeros((3, 3))
    G[0, 0] = 1.0 / (r * r)
    H = Q.copy()
    eye = np.eye(3)
    for _ in range(100):
        Winv = np.linalg.inv(eye + G @ H)
        A1 = A @ Winv @ A
        G1 = G + A @ Winv @ G @ A.T
        H1 = H + A.T @ H @ Winv @ A
        done = np.max(np.abs(H1 - H)) <= 1e-13 * max(np.max(np.abs(H1)), 1e-300)
        A, G, H = A1, 0.5 * (G1 + G1.T), 0.5 * (H1 + H1.T)
        if done:
            break
    return H


def steady_state_gains(dt: float, q: float, r: float) -> SteadyStateGains:
    """Steady-state gains of the white-jerk filter/smoother (discrete Riccati equation)."""
    F, Q = white_jerk_model(dt, q)
    Pp = prediction_covariance(F, Q, r)
    S = Pp[0, 0] + r * r
    K = Pp[:, 0] / S
    P = Pp - np.outer(K, Pp[0, :])
    C = P @ F.T @ np.linalg.inv(Pp)
    return SteadyStateGains(F=F, K=K, C=C, S=float(S))


def _lti(A: np.ndarray, B: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Run ``x_k = A x_{k-1} + B u_k`` from ``x_{-1} = 0``; u (N, m, ...) -> x (N, 3, ...)."""
    import scipy.signal  # imported on use: it loads scipy.stats (a second on a CLI error path)

    out = np.zeros((u.shape[0], A.shape[0], *u.shape[2:]))
    for j in range(B.shape[1]):
        # output x_k (after input u_k): C = A, D = B of the shifted state x_{k-1}
        num, den = scipy.signal.ss2tf(A, B[:, j : j + 1], A, B[:, j : j + 1])
        for i in range(A.shape[0]):
            out[:, i] += scipy.signal.lfilter(num[i], den, u[:, j], axis=0)
    return out


def steady_state_smooth(
    t: np.ndarray, z: np.ndarray, *, q: float, r: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady-state Kalman + RTS smoother, vectorised (same inputs/outputs as kalman_smooth).

    The samples are moved to a regular grid of the median interval, the steady-state filter runs
    forward and the smoother backward as linear recursive filters, and the result is moved back
    to the sample times. Edges are padded by odd reflection so the start-up transients fall
    outside the data. A second pass corrects the grid move with the first-pass velocity.
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    N = z.shape[0]
    dt = float(np.median(np.diff(t)))
    # each sample to its slot of the regular grid (strictly increasing; missing messages leave
    # empty slots, filled by interpolation), so the offsets t - grid stay within the jitter
    ar = np.arange(N)
    t0 = t[0]
    for _ in range(3):  # the median interval drifts over long runs: refine it on the slots
        k = np.rint((t - t0) / dt).astype(np.int64)
        k = np.maximum.accumulate(k - ar) + ar
        if N > 2:
            dt, t0 = (float(c) for c in np.polyfit(k.astype(float), t, 1))
    M = int(k[-1]) + 1
    grid = t0 + dt * np.arange(M)
    off = t - grid[k]
    filled = np.zeros(M, dtype=bool)
    filled[k] = True
    g = steady_state_gains(dt, q, r)
    Af = (np.eye(3) - np.outer(g.K, [1.0, 0.0, 0.0])) @ g.F
    Ab = g.C
    Bb = np.eye(3) - g.C @ g.F
    # settle length from the slowest pole
    rho = max(np.max(np.abs(np.linalg.eigvals(Af))), np.max(np.abs(np.linalg.eigvals(Ab))))
    pad = int(min(M - 1, max(10, np.ceil(np.log(1e-9) / np.log(max(rho, 1e-12))))))
    v_est = np.zeros_like(z)
    for _ in range(2):
        zs = z - v_est * off[:, None]
        zg = np.empty((M, z.shape[1]))
        zg[k] = zs
        if not filled.all():
            for j in range(z.shape[1]):
                zg[~filled, j] = np.interp(grid[~filled], grid[k], zs[:, j])
        ext = np.concatenate(
            [2 * zg[0] - zg[pad:0:-1], zg, 2 * zg[-1] - zg[-2 : -pad - 2 : -1]], axis=0
        )
        xf = _lti(Af, g.K[:, None], ext[:, None, :])  # (M + 2 pad, 3, d)
        xs = _lti(Ab, Bb, xf[::-1])[::-1]
        xs = xs[pad : pad + M][k]
        v_est = xs[:, 1]
    p = xs[:, 0] + xs[:, 1] * off[:, None] + 0.5 * xs[:, 2] * (off**2)[:, None]
    v = xs[:, 1] + xs[:, 2] * off[:, None]
    return p, v, xs[:, 2]


def estimate_jerk_psd(t: np.ndarray, z: np.ndarray, r: float) -> float:
    """Maximum-likelihood jerk spectral density [m^2/s^5] of the white-jerk model.

    A grid search (half-decade steps, 1e-6 to 1e4) of the innovation likelihood of the
    steady-state filter on the regularly resampled positions; innovations are clipped at
    5 sigma so camera glitches do not drive the choice.
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    dt = float(np.median(np.diff(t)))
    grid = np.logspace(-6, 4, 21)
    best, best_ll = grid[0], -np.inf
    H = np.array([1.0, 0.0, 0.0])
    N = z.shape[0]
    for q in grid:
        g = steady_state_gains(dt, q, r)
        Af = (np.eye(3) - np.outer(g.K, H)) @ g.F
        # settle the filter on an odd reflection of the start so no transient is scored
        rho = float(np.max(np.abs(np.linalg.eigvals(Af))))
        pad = int(min(N - 2, max(10, np.ceil(np.log(1e-6) / np.log(max(rho, 1e-12))))))
        zz = z - z[0]
        ext = np.concatenate([-zz[pad:0:-1], zz], axis=0)
        xf = _lti(Af, g.K[:, None], ext[:, None, :])  # (pad + N, 3, d)
        pred = np.einsum("i,ij,njd->nd", H, g.F, xf[pad - 1 : -1])
        e = zz - pred
        S = g.S
        ll = -0.5 * float(np.sum(np.minimum(e * e / S, 25.0) + np.log(S)))
        if ll > best_ll:
            best, best_ll = q, ll
    return float(best)


@dataclass(frozen=True)
class SmoothedPose:
    """Result of :func:`smooth_pose`.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s] (those of the input).
    p, v, a : ndarray, shape (N, d)
        Smoothed position [m], velocity [m/s], acceleration [m/s^2].
    outlier : ndarray of bool, shape (N,)
        Camera samples rejected as glitches.
    noise : float
        Robust estimate of the camera noise per axis [m].
    q : float
        Jerk spectral density used [m^2/s^5].
    method : str
        ``"kalman"`` (filterpy, exact) or ``"steady"``.
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    outlier: np.ndarray
    noise: float
    q: float
    method: str

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``p0.., v0.., a0.., outlier`` indexed by ``t``."""
        import pandas as pd
        d = self.p.shape[1]
        data = {}
        for name, arr in (("p", self.p), ("v", self.v), ("a", self.a)):
            for j in range(d):
                data[f"{name}{j}"] = arr[:, j]
        data["outlier"] = self.outlier
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"))


def _gross_glitches(z: np.ndarray, noise: float, window: int = 9) -> np.ndarray:
    """Samples far off a running median (per axis): > 20 robust deviations and > 50 noise-sigma.

    Returns a bool mask (N,). The running median follows a smooth path to within its curvature
    over ``window`` samples, so only glitches much larger than the motion per sample show.
    """
    from scipy.ndimage import median_filter

    med = median_filter(z, size=(window, 1), mode="nearest")
    dev = np.abs(z - med)
    scale = 1.4826 * np.median(dev, axis=0) + 1e-12
    limit = np.maximum(20.0 * scale, 50.0 * noise)
    return np.any(dev > limit, axis=1)


def smooth_pose(
    t: np.ndarray,
    pose: np.ndarray,
    *,
    noise: float | None = None,
    q: float | None = None,
    method: str = "auto",
    reject: float = 5.0,
) -> SmoothedPose:
    """Smoothed platform position, velocity and acceleration from the camera stream.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Pose sample times [s], increasing, N >= 8.
    pose : ndarray, shape (N, d)
        Camera positions [m] (may contain glitches).
    noise : float, optional
        Camera noise per axis [m]; default: estimated robustly from second differences.
    q : float, optional
        Jerk spectral density [m^2/s^5]; default: the maximum-likelihood value over 30.
    method : {"auto", "kalman", "steady"}
        ``auto`` uses filterpy up to :data:`EXACT_MAX_SAMPLES` samples.
    reject : float
        Samples further than ``reject`` noise-sigmas (per axis, robust) from the smoothed path
        are treated as glitches and replaced before the final pass.

    Returns
    -------
    SmoothedPose
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(pose, dtype=float)
    N = z.shape[0]
    if N < 8:
        raise IdentificationError(f"need at least 8 pose samples to smooth, got {N}")
    if method == "auto":
        method = "kalman" if N <= EXACT_MAX_SAMPLES else "steady"
    if method not in ("kalman", "steady"):
        raise MethodError(
            f"smoother method must be 'auto', 'kalman' or 'steady', got {method!r}")
    if noise is None:
        # third differences of a smooth signal are pure noise: var = 20 r^2
        d3 = np.diff(z, 3, axis=0)
        mad = np.median(np.abs(d3 - np.median(d3, axis=0)), axis=0) * 1.4826
        noise = float(max(np.median(mad) / np.sqrt(20.0), 1e-9))
    # gross glitches (far beyond the path's own scale) would drag the first smoothing pass
    # and make good neighbours look bad: take them out against a running median first
    zc = z.copy()
    gross = _gross_glitches(z, noise)
    if np.any(gross) and not np.all(gross):
        for j in range(z.shape[1]):
            zc[gross, j] = np.interp(t[gross], t[~gross], z[~gross, j])
    first = steady_state_smooth if N > 200 else kalman_smooth
    q0 = 1.0 if q is None else q
    p1, _, _ = first(t, zc, q=q0, r=noise)
    dev = np.abs(z - p1)
    outlier = np.any(dev > reject * max(noise, 1e-12) * 2.0, axis=1) | gross
    zc = z.copy()
    if np.any(outlier) and not np.all(outlier):
        good = ~outlier
        for j in range(z.shape[1]):
            zc[outlier, j] = np.interp(t[outlier], t[good], p1[good, j])
    if q is None:
        # the likelihood optimum tracks position; acceleration is more accurate about 1.5
        # decades lower (measured on smooth and stop-go trajectories, docs/identification.md)
        q = estimate_jerk_psd(t, zc, noise) / 30.0
    fn = kalman_smooth if method == "kalman" else steady_state_smooth
    p, v, a = fn(t, zc, q=q, r=noise)
    dev = np.abs(z - p)
    outlier = np.any(dev > reject * noise, axis=1)
    return SmoothedPose(t=t, p=p, v=v, a=a, outlier=outlier, noise=noise, q=q, method=method)


RATE_WINDOW_MAX_S = 0.1
"""[s] Longest window of :func:`rate_from_positions` (motion curvature beyond it biases)."""


def white_noise_from_differences(x: np.ndarray) -> np.ndarray:
    """Standard deviation (m,) of the white noise on the columns of ``x`` (N, m) sampled fast
    enough that their third differences are noise: ``var(d^3 x) = 20 sigma^2`` (MAD-robust)."""
    d3 = np.diff(x, n=3, axis=0)
    if d3.shape[0] < 8:
        return np.full(x.shape[1], np.nan)
    return 1.4826 * np.median(np.abs(d3 - np.median(d3, axis=0)), axis=0) / np.sqrt(20.0)


def rate_window(noise: float, dt: float, target: float) -> int:
    """Odd number of samples ``M`` (3 <= M, M dt <= :data:`RATE_WINDOW_MAX_S`) of the
    shortest Savitzky-Golay window whose rate noise ``noise / dt * sqrt(12 / (M (M^2 - 1)))``
    (the least-squares slope of M samples of white noise ``noise``) is at most ``target``."""
    longest = max(3, int(RATE_WINDOW_MAX_S / dt) | 1)
    M = 3
    while M < longest and noise / dt * np.sqrt(12.0 / (M * (M * M - 1))) > target:
        M += 2
    return M


def rate_from_positions(t: np.ndarray, x: np.ndarray, noise: np.ndarray, target: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Rates (N, m) of positions ``x`` (N, m) at times ``t`` (N,) by a Savitzky-Golay
    derivative (quadratic, centred: no lag), the window per column from :func:`rate_window`
    for its ``noise`` (m,) and the ``target`` rate noise; and a mask (N,) of samples whose
    window holds no gap (an interval beyond 1.5 median intervals) and lies inside the run.

    Returns the rates and the mask; the rate noise of column j is
    ``noise_j / dt * sqrt(12 / (M_j (M_j^2 - 1)))``.
    """
    import scipy.signal

    N, m = x.shape
    rates = np.full((N, m), np.nan)
    ok = np.zeros(N, dtype=bool)
    if N < 5:
        return rates, ok
    dts = np.diff(t)
    dt = float(np.median(dts))
    gap = np.concatenate([[0], np.cumsum(dts > 1.5 * dt)])  # gaps before each sample
    ok = np.ones(N, dtype=bool)
    for j in range(m):
        M = min(rate_window(float(noise[j]) if np.isfinite(noise[j]) else 0.0, dt, target),
                N - (1 - N % 2))
        h = M // 2
        rates[:, j] = scipy.signal.savgol_filter(x[:, j], M, 2, deriv=1, delta=dt,
                                                 mode="interp")
        inside = np.zeros(N, dtype=bool)
        inside[h: N - h] = gap[2 * h:] - gap[: N - 2 * h] == 0
        ok &= inside
    return rates, ok


__all__ = [
    "EXACT_MAX_SAMPLES",
    "RATE_WINDOW_MAX_S",
    "SmoothedPose",
    "SteadyStateGains",
    "estimate_jerk_psd",
    "kalman_smooth",
    "rate_from_positions",
    "rate_window",
    "smooth_pose",
    "steady_state_gains",
    "steady_state_smooth",
    "white_noise_from_differences",
    "white_jerk_model",
]
