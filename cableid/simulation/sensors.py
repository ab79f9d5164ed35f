"""Sensor models of the simulator: noise, rates, latency and dropouts of the logged streams.

The simulator integrates at 1 kHz and records the true signals. :func:`sample_streams` turns
them into what a logging robot would record (contract streams): camera poses at
``pose_rate``, winch encoder lengths / rates and load-cell tensions at ``cable_rate``, and the
controller's commanded tensions, each with white Gaussian noise, a fixed latency (the stamped
value is the true one ``latency`` seconds earlier) and random dropouts. The controller's own
feedback noise (``feedback_*``) is applied inside the closed loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from cableid.errors import SimulationError


@dataclass(frozen=True)
class SensorNoise:
    """Sensor configuration (standard deviations of white Gaussian noise, rates, latencies).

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
    pose_rate, cable_rate : float
        Stream rates [Hz]; the cable rate must divide the simulation rate.
    pose_latency, cable_latency : float
        Delay between the sampled truth and its stamp [s].
    dropout : float
        Probability that a message is lost (each stream independently).
    feedback_position, feedback_velocity : float
        Noise on the controller's position [m] and velocity [m/s] feedback.
    feedback_tension : float
        Noise on the tensions the online anchor estimator sees [N].
    """

    pose: float = 2e-4
    length: float = 1e-5
    velocity: float = 1e-4
    tension: float = 0.2
    pose_rate: float = 100.0
    cable_rate: float = 1000.0
    pose_latency: float = 0.0
    cable_latency: float = 0.0
    dropout: float = 0.0
    feedback_position: float = 0.0
    feedback_velocity: float = 0.0
    feedback_tension: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise SimulationError(f"sensor {f.name} must be a finite number, got {v!r}")
            if v < 0:
                raise SimulationError(f"sensor {f.name} must be >= 0, got {v}")
            object.__setattr__(self, f.name, float(v))
        for name in ("pose_rate", "cable_rate"):
            if getattr(self, name) <= 0:
                raise SimulationError(f"sensor {name} must be positive")
        if self.dropout >= 1:
            raise SimulationError(f"sensor dropout must be < 1, got {self.dropout}")

    @classmethod
    def ideal(cls) -> SensorNoise:
        """No noise, no latency, no dropouts."""
        return cls(pose=0.0, length=0.0, velocity=0.0, tension=0.0)


def _delayed(t: np.ndarray, y: np.ndarray, ts: np.ndarray, latency: float) -> np.ndarray:
    """Values of ``y`` (N, k) sampled on ``t`` at times ``ts - latency`` (held at the start)."""
    tq = np.clip(ts - latency, t[0], t[-1])
    return np.stack([np.interp(tq, t, y[:, j]) for j in range(y.shape[1])], axis=-1)


def _keep(rng: np.random.Generator, n: int, dropout: float) -> np.ndarray:
    keep = rng.random(n) >= dropout if dropout > 0 else np.ones(n, dtype=bool)
    keep[0] = True
    return keep


def sample_streams(t: np.ndarray, p: np.ndarray, length: np.ndarray, rate: np.ndarray,
                   tension: np.ndarray, command: np.ndarray, length_offset: np.ndarray,
                   sensors: SensorNoise, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Sample the true 1 kHz signals into the three contract streams.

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
    """
    dt = float(t[1] - t[0]) if t.size > 1 else 1e-3
    T = float(t[-1])
    pose_t = np.arange(0.0, T + 1e-9, 1.0 / sensors.pose_rate)
    step = max(1, round(1.0 / (sensors.cable_rate * dt)))
    cable_idx = np.arange(0, t.size, step)
    cable_t = t[cable_idx]
    pose = _delayed(t, p, pose_t, sensors.pose_latency)
    pose = pose + sensors.pose * rng.standard_normal(pose.shape)
    if sensors.cable_latency > 0:
        src = np.concatenate([length, rate, tension], axis=1)
        lag = _delayed(t, src, cable_t, sensors.cable_latency)
        n = length.shape[1]
        L, V, F = lag[:, :n], lag[:, n:2 * n], lag[:, 2 * n:]
    else:
        L, V, F = length[cable_idx], rate[cable_idx], tension[cable_idx]
    enc = L - length_offset + sensors.length * rng.standard_normal(L.shape)
    vel = V + sensors.velocity * rng.standard_normal(V.shape)
    ten = F + sensors.tension * rng.standard_normal(F.shape)
    kp = _keep(rng, pose_t.size, sensors.dropout)
    kc = _keep(rng, cable_t.size, sensors.dropout)
    kk = _keep(rng, cable_t.size, sensors.dropout)
    return {
        "pose_t": pose_t[kp], "pose": pose[kp],
        "cable_t": cable_t[kc], "length": enc[kc], "velocity": vel[kc], "tension": ten[kc],
        "command_t": cable_t[kk], "command": command[cable_idx][kk],
    }


__all__ = ["SensorNoise", "sample_streams"]
