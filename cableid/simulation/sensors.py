"""Sensors of simulated runs: noise, rates, latency, dropouts, camera glitches, stamp jitter.

One :class:`SensorNoise` describes the sensors of every simulated run: the known-truth logging
runs of :func:`cableid.simulation.synthetic.synthetic_run` and the closed loop of
:func:`cableid.simulation.simulate` (its logged streams, :meth:`SimulationResult.to_run`, and
the feedback its controller sees). The streams are the contract's: camera poses at
``pose_rate``, winch encoder lengths / rates and load-cell tensions at ``cable_rate``, and the
commanded tensions, each with white Gaussian noise, a fixed latency (the stamped value is the
true one ``latency`` seconds earlier), random dropouts, a fraction of camera glitches and a
random jitter of the sampling instants (the stamps are the true sampling instants). The
controller's own feedback noise (``feedback_*``) acts inside the closed loop only.

:func:`sample_streams` turns the closed loop's 1 kHz signals into those streams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from cableid.errors import SimulationInputError

T0_NS = 1_765_000_000_000_000_000
"""Epoch ns of time 0 of every simulated log (December 2025, large like real UNIX stamps)."""


@dataclass(frozen=True)
class SensorNoise:
    """Sensors of a simulated run (standard deviations of white Gaussian noise, rates, ...).

    The defaults are a typical lab robot: 1 mm camera with 1 % glitches, 20 um encoders, 1 N
    load cells, 5 % stamp jitter. :meth:`clean` (the closed-loop simulator's default) and
    :meth:`ideal` are the other presets.

    Attributes
    ----------
    pose : float
        Camera position noise per axis [m].
    length : float
        Encoder length noise [m].
    velocity : float
        Cable-rate noise [m/s].
    tension : float
        Load-cell noise [N].
    outlier_fraction : float
        Fraction of camera samples that are glitches, in [0, 1).
    outlier_size : float
        Distance of a glitch from the true position [m] (random direction).
    jitter : float
        Sampling-instant jitter as a fraction of each stream's period (uniform, +-), < 0.5.
    pose_rate, cable_rate : float
        Stream rates [Hz]; in the closed loop the cable rate must divide the simulation rate.
    pose_latency, cable_latency : float
        Delay between the sampled truth and its stamp [s].
    dropout : float
        Probability that a message is lost (each stream independently), in [0, 1).
    feedback_position, feedback_velocity : float
        Noise on the controller's position [m] and velocity [m/s] feedback (closed loop only).
    feedback_tension : float
        Noise on the tensions the online anchor estimator sees [N] (closed loop only).
    orientation : float
        Camera orientation noise per axis [rad] (a small world-frame rotation; rigid
        platforms only, default 1 mrad = 0.057 deg).
    """

    pose: float = 1e-3
    length: float = 2e-5
    velocity: float = 1e-4
    tension: float = 1.0
    outlier_fraction: float = 0.01
    outlier_size: float = 0.05
    jitter: float = 0.05
    pose_rate: float = 100.0
    cable_rate: float = 1000.0
    pose_latency: float = 0.0
    cable_latency: float = 0.0
    dropout: float = 0.0
    feedback_position: float = 0.0
    feedback_velocity: float = 0.0
    feedback_tension: float = 0.0
    orientation: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise SimulationInputError(f"sensor {f.name} must be a finite number, got {v!r}")
            if v < 0:
                raise SimulationInputError(f"sensor {f.name} must be >= 0, got {v}")
            object.__setattr__(self, f.name, float(v))
        for name in ("pose_rate", "cable_rate"):
            if getattr(self, name) <= 0:
                raise SimulationInputError(f"sensor {name} must be positive, got 0")
        for name in ("dropout", "outlier_fraction"):
            if getattr(self, name) >= 1:
                raise SimulationInputError(
                    f"sensor {name} must be in [0, 1), got {getattr(self, name)}")
        if self.jitter >= 0.5:
            raise SimulationInputError(
                f"sensor jitter must be < 0.5 (keeps stamps ordered), got {self.jitter}")

    @classmethod
    def ideal(cls) -> SensorNoise:
        """Exact samples on a regular grid: no noise, glitches, jitter, latency or dropouts."""
        return cls(pose=0.0, length=0.0, velocity=0.0, tension=0.0, outlier_fraction=0.0,
                   outlier_size=0.0, jitter=0.0, orientation=0.0)

    @classmethod
    def clean(cls) -> SensorNoise:
        """The closed-loop simulator's default: 0.2 mm camera, 10 um encoders, 0.2 N load
        cells, 1e-4 m/s rates, no glitches, no jitter."""
        return cls(pose=2e-4, length=1e-5, velocity=1e-4, tension=0.2, outlier_fraction=0.0,
                   outlier_size=0.0, jitter=0.0)

    def replace(self, **changes: float) -> SensorNoise:
        """A copy with some fields changed."""
        return replace(self, **changes)


def stamps(rate: float, duration: float, jitter: float, rng: np.random.Generator) -> np.ndarray:
    """Sampling instants [s] of a stream at ``rate`` [Hz] over ``[0, duration]``.

    ``k / rate`` plus, with ``jitter > 0``, a uniform ``+-jitter / rate`` (one draw per sample).
    """
    n = int(np.floor(duration * rate)) + 1
    t = np.arange(n) / rate
    if jitter > 0:
        t = t + rng.uniform(-jitter, jitter, n) / rate
        t[0] = max(t[0], 0.0)
    return t[(t >= 0) & (t <= duration)]


def add_outliers(p_true: np.ndarray, pose: np.ndarray, sensors: SensorNoise,
                 rng: np.random.Generator) -> np.ndarray:
    """``pose`` (N, d) with ``round(outlier_fraction N)`` samples replaced by glitches.

    A glitch is the true position plus ``outlier_size`` in a random direction. No draw when
    the sensors have no glitches.
    """
    n_out = int(round(sensors.outlier_fraction * pose.shape[0]))
    if not n_out or sensors.outlier_size <= 0:
        return pose
    pose = pose.copy()
    idx = rng.choice(pose.shape[0], n_out, replace=False)
    direction = rng.standard_normal((n_out, pose.shape[1]))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    pose[idx] = p_true[idx] + sensors.outlier_size * direction
    return pose


def kept(rng: np.random.Generator, n: int, dropout: float) -> np.ndarray:
    """Mask (n,) of the messages that survive ``dropout`` (the first always does)."""
    keep = rng.random(n) >= dropout if dropout > 0 else np.ones(n, dtype=bool)
    if n:
        keep[0] = True
    return keep


def _delayed(t: np.ndarray, y: np.ndarray, ts: np.ndarray, latency: float) -> np.ndarray:
    """Values of ``y`` (N, k) sampled on ``t`` at times ``ts - latency`` (held at the ends)."""
    tq = np.clip(ts - latency, t[0], t[-1])
    return np.stack([np.interp(tq, t, y[:, j]) for j in range(y.shape[1])], axis=-1)


def sample_streams(t: np.ndarray, p: np.ndarray, length: np.ndarray, rate: np.ndarray,
                   tension: np.ndarray, command: np.ndarray, length_offset: np.ndarray,
                   sensors: SensorNoise, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Sample the closed loop's signals into the three contract streams.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Simulation times [s] (uniform).
    p : ndarray, shape (N, d)
        Platform positions [m].
    length, rate, tension, command : ndarray, shape (N, n)
        Geometric lengths [m], length rates [m/s], actual tensions [N], commands [N].
    length_offset : ndarray, shape (n,)
        The plant's encoder offsets [m]: encoder = geometric - offset.
    sensors : SensorNoise
    rng : numpy Generator

    Returns
    -------
    dict
        ``pose_t, pose, cable_t, length, velocity, tension, command_t, command``.

    Notes
    -----
    Without jitter the cable streams are every ``1 / (cable_rate dt)``-th simulation sample
    and the command is the one applied there; with jitter (or latency) the signals are
    interpolated linearly between the simulation samples. Glitches, jitter and dropouts draw
    random numbers only when present.
    """
    dt = float(t[1] - t[0]) if t.size > 1 else 1e-3
    T = float(t[-1])
    pose_t = np.arange(0.0, T + 1e-9, 1.0 / sensors.pose_rate)
    step = max(1, round(1.0 / (sensors.cable_rate * dt)))
    cable_idx = np.arange(0, t.size, step)
    cable_t = t[cable_idx]
    if sensors.jitter > 0:  # jittered sampling instants, the signals interpolated there
        pose_t = stamps(sensors.pose_rate, T, sensors.jitter, rng)
        cable_t = stamps(1.0 / (step * dt), T, sensors.jitter, rng)
    p_true = _delayed(t, p, pose_t, sensors.pose_latency)
    pose = p_true + sensors.pose * rng.standard_normal(p_true.shape)
    n = length.shape[1]
    if sensors.cable_latency > 0 or sensors.jitter > 0:
        src = np.concatenate([length, rate, tension], axis=1)
        lag = _delayed(t, src, cable_t, sensors.cable_latency)
        L, V, F = lag[:, :n], lag[:, n:2 * n], lag[:, 2 * n:]
    else:
        L, V, F = length[cable_idx], rate[cable_idx], tension[cable_idx]
    C = _delayed(t, command, cable_t, 0.0) if sensors.jitter > 0 else command[cable_idx]
    enc = L - length_offset + sensors.length * rng.standard_normal(L.shape)
    vel = V + sensors.velocity * rng.standard_normal(V.shape)
    ten = F + sensors.tension * rng.standard_normal(F.shape)
    kp = kept(rng, pose_t.size, sensors.dropout)
    kc = kept(rng, cable_t.size, sensors.dropout)
    kk = kept(rng, cable_t.size, sensors.dropout)
    pose = add_outliers(p_true, pose, sensors, rng)
    return {
        "pose_t": pose_t[kp], "pose": pose[kp],
        "cable_t": cable_t[kc], "length": enc[kc], "velocity": vel[kc], "tension": ten[kc],
        "command_t": cable_t[kk], "command": C[kk],
    }


__all__ = ["T0_NS", "SensorNoise", "add_outliers", "kept", "sample_streams", "stamps"]
