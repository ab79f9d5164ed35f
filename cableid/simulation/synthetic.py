"""Simulated logging runs with known truth, the shared source of identification test data.

:func:`synthetic_run` prescribes a smooth platform trajectory inside the workspace of a "truth"
robot, computes cable tensions that realise ``m (p_ddot - g)`` within the tension bounds,
derives commanded tensions (``measured - friction(l_dot)``), encoder lengths
(``geometric - length_offset``) and cable rates, adds sensor noise and camera outliers, and
samples every stream at its own rate with a small random stamp jitter. Everything is vectorised:
a 10-minute run with 1 kHz cable streams takes a few seconds.

The stamps are the true sample instants (the jitter is in *when* a sensor samples, not an error
of the stamp), so the only errors are the ones in :class:`Noise`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from cableid.errors import InfeasibleTensionError
from cableid.io.run import Run
from cableid.model.friction import stribeck_force
from cableid.model.kinematics import cable_lengths, length_rates, structure_matrix
from cableid.model.robot import Robot

TrajectoryFn = Callable[[np.ndarray], np.ndarray]
"""A trajectory given as a function of time ``t`` (N,) [s] returning positions (N, d) [m]."""

T0_NS = 1_765_000_000_000_000_000
"""Epoch ns of the start of synthetic runs (December 2025), large as in real logs."""


@dataclass(frozen=True)
class Noise:
    """Sensor noise of a synthetic run (standard deviations, white, Gaussian).

    Attributes
    ----------
    pose : float
        Camera position noise per axis [m].
    tension : float
        Load-cell noise [N].
    encoder : float
        Encoder length noise [m].
    velocity : float
        Cable-rate noise [m/s].
    outlier_fraction : float
        Fraction of camera samples that are glitches.
    outlier_size : float
        Distance of a glitch from the true position [m] (random direction).
    jitter : float
        Sampling-instant jitter as a fraction of each stream's period (uniform, +-).
    """

    pose: float = 1e-3
    tension: float = 1.0
    encoder: float = 2e-5
    velocity: float = 1e-4
    outlier_fraction: float = 0.01
    outlier_size: float = 0.05
    jitter: float = 0.05

    def __post_init__(self) -> None:
        for name in ("pose", "tension", "encoder", "velocity", "outlier_size", "jitter"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"Noise.{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.outlier_fraction < 1:
            raise ValueError(
                f"Noise.outlier_fraction must be in [0, 1), got {self.outlier_fraction}"
            )
        if self.jitter >= 0.5:
            raise ValueError(f"Noise.jitter must be < 0.5 (keeps stamps ordered), got "
                             f"{self.jitter}")


NO_NOISE = Noise(pose=0.0, tension=0.0, encoder=0.0, velocity=0.0, outlier_fraction=0.0,
                 outlier_size=0.0, jitter=0.0)
"""Noise-free sensors (exact samples on a regular grid)."""


# -- trajectories -----------------------------------------------------------------------------
def workspace_centre(robot: Robot) -> np.ndarray:
    """Centroid of the anchors [m], shape (d,) (thesis Table 3.1 uses it as Omega)."""
    return robot.anchors.mean(axis=0)


def workspace_radius(robot: Robot) -> float:
    """A radius [m] around :func:`workspace_centre` used to size trajectories.

    The smallest distance from the centre to an anchor, scaled by 0.2.
    """
    c = workspace_centre(robot)
    return 0.2 * float(np.min(np.linalg.norm(robot.anchors - c, axis=1)))


def _excitation(t: np.ndarray, d: int, radius: float, accel: float, duration: float,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A spiral that breathes in and out (bounded version of thesis eq. 3.38).

    ``r(t) = R (0.15 + 0.85 s(t))`` with ``s = (1 - cos(2 pi t / T)) / 2`` and the angle at
    ``omega = sqrt(accel / R)``; in 3-D the height oscillates at an incommensurate frequency.
    Returns positions, velocities, accelerations relative to the centre, each (N, d).
    """
    w = np.sqrt(accel / radius)
    period = max(duration / max(1.0, np.round(duration / 30.0)), 1e-9)
    ws = 2 * np.pi / period
    s = 0.15 + 0.85 * 0.5 * (1 - np.cos(ws * t))
    ds = 0.85 * 0.5 * ws * np.sin(ws * t)
    dds = 0.85 * 0.5 * ws**2 * np.cos(ws * t)
    c, sn = np.cos(w * t), np.sin(w * t)
    r, dr, ddr = radius * s, radius * ds, radius * dds
    x = r * c
    y = r * sn
    vx = dr * c - r * w * sn
    vy = dr * sn + r * w * c
    ax = ddr * c - 2 * dr * w * sn - r * w**2 * c
    ay = ddr * sn + 2 * dr * w * c - r * w**2 * sn
    p = [x, y]
    v = [vx, vy]
    a = [ax, ay]
    if d == 3:
        wz = w * (np.sqrt(5) - 1) / 2
        hz = 0.6 * radius
        p.append(hz * np.sin(wz * t))
        v.append(hz * wz * np.cos(wz * t))
        a.append(-hz * wz**2 * np.sin(wz * t))
    return np.stack(p, -1), np.stack(v, -1), np.stack(a, -1)


def _multisine(t: np.ndarray, d: int, radius: float, accel: float, rng: np.random.Generator,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three sines per axis with incommensurate frequencies and random phases."""
    w0 = np.sqrt(accel / radius)
    ratios = np.array([1.0, 1.618034, 2.414214, 0.707107, 1.324718, 3.141593, 0.866025,
                       2.236068, 1.189207])
    p = np.zeros((t.size, d))
    v = np.zeros_like(p)
    a = np.zeros_like(p)
    for j in range(d):
        for k in range(3):
            w = w0 * ratios[3 * j + k] / 2.0
            amp = radius / 3.0 / max(1.0, ratios[3 * j + k] / 2.0) ** 2
            ph = rng.uniform(0, 2 * np.pi)
            p[:, j] += amp * np.sin(w * t + ph)
            v[:, j] += amp * w * np.cos(w * t + ph)
            a[:, j] -= amp * w**2 * np.sin(w * t + ph)
    return p, v, a


def _stopgo(t: np.ndarray, d: int, radius: float, accel: float, duration: float,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk moves between random waypoints, each followed by a dwell."""
    move = max(2.0, 2.5 * np.sqrt(radius / accel))
    dwell = 1.0
    seg = move + dwell
    n_seg = int(np.ceil(duration / seg)) + 2
    pts = rng.uniform(-1, 1, size=(n_seg + 1, d))
    pts = radius * pts / np.maximum(1.0, np.linalg.norm(pts, axis=1, keepdims=True))
    pts[0] = 0.0
    k = np.clip((t // seg).astype(int), 0, n_seg - 1)
    tau = np.clip((t - k * seg) / move, 0.0, 1.0)
    moving = ((t - k * seg) < move)[:, None]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / move
    dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / move**2
    delta = pts[k + 1] - pts[k]
    p = pts[k] + s[:, None] * delta
    v = np.where(moving, ds[:, None] * delta, 0.0)
    a = np.where(moving, dds[:, None] * delta, 0.0)
    return p, v, a


def _numeric(fn: TrajectoryFn, t: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions of a user trajectory and its derivatives by 4th-order central differences."""
    h = 1e-3
    pts = [np.asarray(fn(t + k * h), dtype=float).reshape(t.size, d) for k in (-2, -1, 0, 1, 2)]
    v = (pts[0] - 8 * pts[1] + 8 * pts[3] - pts[4]) / (12 * h)
    a = (-pts[0] + 16 * pts[1] - 30 * pts[2] + 16 * pts[3] - pts[4]) / (12 * h**2)
    return pts[2], v, a


def trajectory_states(
    robot: Robot,
    t: np.ndarray,
    trajectory: str | TrajectoryFn = "excitation",
    *,
    duration: float,
    radius: float | None = None,
    accel: float = 1.5,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Platform position, velocity and acceleration along a named or given trajectory.

    Parameters
    ----------
    robot : Robot
        Sets the dimension and the workspace (centre and size).
    t : ndarray, shape (N,)
        Times [s].
    trajectory : {"excitation", "multisine", "stopgo"} or callable
        A callable maps ``t`` (N,) to absolute positions (N, d) [m].
    duration : float
        Run length [s] (sets the slow breathing of the excitation, the number of stop-go moves).
    radius : float, optional
        Size of the motion [m]; default :func:`workspace_radius`.
    accel : float
        Typical acceleration [m/s^2] (sets the speed of the named trajectories).
    seed : int
        Seed of the random phases / waypoints.

    Returns
    -------
    p, v, a : ndarray, each shape (N, d)
        [m], [m/s], [m/s^2].
    """
    d = robot.dimension
    t = np.asarray(t, dtype=float)
    if callable(trajectory):
        return _numeric(trajectory, t, d)
    R = workspace_radius(robot) if radius is None else float(radius)
    rng = np.random.default_rng([seed, 7])
    if trajectory == "excitation":
        p, v, a = _excitation(t, d, R, accel, duration)
    elif trajectory == "multisine":
        p, v, a = _multisine(t, d, R, accel, rng)
    elif trajectory == "stopgo":
        p, v, a = _stopgo(t, d, R, accel, duration, rng)
    else:
        raise ValueError(
            f"trajectory must be 'excitation', 'multisine', 'stopgo' or a callable, got "
            f"{trajectory!r}"
        )
    return p + workspace_centre(robot), v, a


# -- tensions ---------------------------------------------------------------------------------
def realising_tensions(robot: Robot, p: np.ndarray, p_ddot: np.ndarray) -> np.ndarray:
    """Tensions [N] (N, n) realising ``A tau = m (p_ddot - g)``, closest to mid-range.

    ``tau = t_mid + A^+ (w - A t_mid)``: the minimum-norm correction of the mid-range tension
    vector that produces the wrench (a vectorised closed form).

    Raises
    ------
    InfeasibleTensionError
        If a sample needs a tension outside ``[tension_min, tension_max]``.
    """
    A = structure_matrix(robot.anchors, p)  # (N, d, n)
    w = robot.mass * (p_ddot - robot.gravity)  # (N, d)
    tmin, tmax = robot.tension_min, robot.tension_max
    tmax_f = np.where(np.isfinite(tmax), tmax, 10 * np.maximum(tmin, 1.0) + 10 * np.abs(w).max())
    t_mid = 0.5 * (tmin + tmax_f)
    resid = w - np.einsum("ndk,k->nd", A, t_mid)
    AAt = np.einsum("ndk,nek->nde", A, A)
    corr = np.einsum("ndk,nd->nk", A, np.linalg.solve(AAt, resid[..., None])[..., 0])
    tau = t_mid + corr
    bad = (tau < tmin - 1e-9) | (tau > tmax + 1e-9)
    if np.any(bad):
        k = int(np.argmax(bad.any(axis=1)))
        raise InfeasibleTensionError(
            f"trajectory leaves the wrench-feasible workspace at p = {np.round(p[k], 3).tolist()}"
            f" (tensions {np.round(tau[k], 1).tolist()} N, bounds {tmin.tolist()}-"
            f"{tmax.tolist()} N)"
        )
    return tau


# -- the run -----------------------------------------------------------------------------------
def _stamps(rate: float, duration: float, jitter: float, rng: np.random.Generator) -> np.ndarray:
    n = int(np.floor(duration * rate)) + 1
    t = np.arange(n) / rate
    if jitter > 0:
        t = t + rng.uniform(-jitter, jitter, n) / rate
        t[0] = max(t[0], 0.0)
    return t[(t >= 0) & (t <= duration)]


def synthetic_run(
    truth: Robot,
    *,
    trajectory: Literal["excitation", "multisine", "stopgo"] | TrajectoryFn = "excitation",
    duration: float = 60.0,
    pose_rate: float = 100.0,
    cable_rate: float = 1000.0,
    noise: Noise | None = None,
    friction: bool = True,
    tension: bool = True,
    command: bool = True,
    velocity: bool = True,
    radius: float | None = None,
    accel: float = 1.5,
    seed: int = 0,
) -> Run:
    """A simulated logging run of ``truth`` with known parameters.

    Parameters
    ----------
    truth : Robot
        The real robot: anchors, length offsets, mass, gravity, bounds, friction tables.
    trajectory : {"excitation", "multisine", "stopgo"} or callable
        Platform motion (see :func:`trajectory_states`).
    duration : float
        Length of the run [s].
    pose_rate, cable_rate : float
        Sample rates [Hz] of the camera and of the cable streams (state and command).
    noise : Noise, optional
        Sensor noise; default ``Noise()`` (1 mm pose, 1 N tension, 0.02 mm encoder, 1 % of
        camera samples 5 cm off).
    friction : bool
        Apply the truth's friction tables (``measured = command + friction(l_dot)``); cables
        without a table, or ``friction=False``, have none.
    tension, command, velocity : bool
        Whether the run carries load-cell tensions, a command stream, cable rates.
    radius, accel : float, optional
        Size [m] and typical acceleration [m/s^2] of the named trajectories.
    seed : int
        Seed of every random choice (noise, outliers, jitter, phases).

    Returns
    -------
    Run
        Times relative to ``t0_ns`` (epoch ns), arrays in the truth's cable order.

    Raises
    ------
    InfeasibleTensionError
        If the trajectory needs tensions outside the bounds.
    """
    if duration <= 0:
        raise ValueError(f"duration must be positive, got {duration}")
    if pose_rate <= 0 or cable_rate <= 0:
        raise ValueError(f"rates must be positive, got {pose_rate}, {cable_rate}")
    noise = Noise() if noise is None else noise
    rng = np.random.default_rng(seed)
    anchors = truth.anchors
    n, d = anchors.shape

    def states(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return trajectory_states(truth, t, trajectory, duration=duration, radius=radius,
                                 accel=accel, seed=seed)

    # camera
    tp = _stamps(pose_rate, duration, noise.jitter, rng)
    p_true, _, _ = states(tp)
    pose = p_true + noise.pose * rng.standard_normal(p_true.shape)
    n_out = int(round(noise.outlier_fraction * tp.size))
    if n_out and noise.outlier_size > 0:
        idx = rng.choice(tp.size, n_out, replace=False)
        direction = rng.standard_normal((n_out, d))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        pose[idx] = p_true[idx] + noise.outlier_size * direction

    # cable state
    tc = _stamps(cable_rate, duration, noise.jitter, rng)
    pc, vc, ac = states(tc)
    geom = cable_lengths(anchors, pc)
    ldot = length_rates(anchors, pc, vc)
    length = geom - truth.length_offsets + noise.encoder * rng.standard_normal(geom.shape)
    vel = ldot + noise.velocity * rng.standard_normal(ldot.shape) if velocity else None
    tau = realising_tensions(truth, pc, ac)
    meas = tau + noise.tension * rng.standard_normal(tau.shape) if tension else None

    # command
    cmd_t = cmd = None
    if command:
        cmd_t = _stamps(cable_rate, duration, noise.jitter, rng)
        pk, vk, ak = states(cmd_t)
        cmd = realising_tensions(truth, pk, ak)
        if friction:
            lk = length_rates(anchors, pk, vk)
            for i, c in enumerate(truth.cables):
                if c.friction is not None:
                    cmd[:, i] -= stribeck_force(c.friction, lk[:, i])

    t0 = min(tp[0], tc[0], cmd_t[0] if cmd_t is not None else np.inf)
    shift = float(t0)
    return Run(
        t0_ns=T0_NS + int(round(shift * 1e9)),
        cable_names=truth.cable_names,
        dimension=d,
        pose_t=tp - shift,
        pose=pose,
        cable_t=tc - shift,
        length=length,
        velocity=vel,
        tension=meas,
        command_t=None if cmd_t is None else cmd_t - shift,
        command=cmd,
    )


__all__ = [
    "NO_NOISE",
    "Noise",
    "T0_NS",
    "TrajectoryFn",
    "realising_tensions",
    "synthetic_run",
    "trajectory_states",
    "workspace_centre",
    "workspace_radius",
]
