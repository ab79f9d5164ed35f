"""Simulated logging runs with known truth, the shared source of identification test data.

:func:`synthetic_run` prescribes a smooth platform trajectory (one of
:mod:`cableid.simulation.trajectories`) inside the workspace of a "truth" robot, computes cable
tensions that realise ``m (p_ddot - g)`` within the tension bounds, derives commanded tensions
(``measured - friction(l_dot)``), encoder lengths (``geometric - length_offset``) and cable
rates, and samples every stream at its own rate with the sensors of a
:class:`~cableid.simulation.sensors.SensorNoise` (noise, camera glitches, stamp jitter, latency,
dropouts). Everything is vectorised: a 10-minute run with 1 kHz cable streams takes a few
seconds.

The stamps are the true sample instants (the jitter is in *when* a sensor samples, not an error
of the stamp), so the only errors are the ones in the sensors.
"""

from __future__ import annotations

import math

import numpy as np

from cableid.errors import InfeasibleTensionError, SimulationInputError
from cableid.io.run import Run
from cableid.model.cable_model import cable_geometry, length_to_encoder, platform_wrench
from cableid.model.friction import stribeck_force
from cableid.model.kinematics import cable_lengths, length_rates, structure_matrix
from cableid.model.robot import Robot
from cableid.model.rotation import (
    matrix_to_quat,
    so3_exp,
    so3_left_jacobian,
    yaw_to_matrix,
    yaw_to_quat,
)
from cableid.simulation.sensors import T0_NS, SensorNoise, add_outliers, kept, stamps
from cableid.simulation.trajectories import Trajectory, TrajectoryFn, as_trajectory


def trajectory_states(
    robot: Robot,
    t: np.ndarray,
    trajectory: str | TrajectoryFn | Trajectory = "excitation",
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
    trajectory : {"excitation", "multisine", "stopgo"}, Trajectory or callable
        A callable maps ``t`` (N,) to absolute positions (N, d) [m]; a name is sized to the
        robot (:func:`~cableid.simulation.trajectories.named_trajectory`).
    duration : float
        Run length [s] (sets the slow breathing of the excitation, the number of stop-go moves).
    radius : float, optional
        Size of the motion [m]; default
        :func:`~cableid.simulation.trajectories.workspace_radius`.
    accel : float
        Typical acceleration [m/s^2] (sets the speed of the named trajectories).
    seed : int
        Seed of the random phases / waypoints.

    Returns
    -------
    p, v, a : ndarray, each shape (N, d)
        [m], [m/s], [m/s^2].
    """
    ref = as_trajectory(trajectory, robot, duration=duration, radius=radius, accel=accel,
                        seed=seed)
    return ref.evaluate(np.asarray(t, dtype=float), robot.dimension)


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
    return wrench_tensions(robot, A, w, p)


def wrench_tensions(robot: Robot, A: np.ndarray, w: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Tensions [N] (N, n) with ``A tau = w`` (``A`` (N, m, n) the structure or wrench
    matrix, ``w`` (N, m) the wrench), closest to mid-range (see :func:`realising_tensions`).

    Raises
    ------
    InfeasibleTensionError
        If a sample needs a tension outside ``[tension_min, tension_max]``.
    """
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
def _rate(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or value <= 0:
        raise SimulationInputError(f"{name} must be a positive number of Hz, got {value!r}")
    return float(value)


def _setup(truth: Robot, duration: float, noise: SensorNoise | None, pose_rate: float | None,
           cable_rate: float | None, trajectory, radius, accel, seed: int):
    """The checked duration and rates, the sensors, the reference trajectory and the random
    generator of a synthetic run."""
    if isinstance(duration, bool) or not isinstance(duration, int | float) \
            or not math.isfinite(duration) or duration <= 0:
        raise SimulationInputError(f"duration must be a positive number of seconds, got "
                                   f"{duration!r}")
    noise = SensorNoise() if noise is None else noise
    pose_rate = noise.pose_rate if pose_rate is None else _rate(pose_rate, "pose_rate")
    cable_rate = noise.cable_rate if cable_rate is None else _rate(cable_rate, "cable_rate")
    ref = as_trajectory(trajectory, truth, duration=duration, radius=radius, accel=accel,
                        seed=seed)
    return noise, pose_rate, cable_rate, ref, np.random.default_rng(seed)


def synthetic_run(
    truth: Robot,
    *,
    trajectory: str | TrajectoryFn | Trajectory = "excitation",
    duration: float = 60.0,
    pose_rate: float | None = None,
    cable_rate: float | None = None,
    noise: SensorNoise | None = None,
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
    trajectory : {"excitation", "multisine", "stopgo"}, Trajectory or callable
        Platform motion (see :func:`trajectory_states`).
    duration : float
        Length of the run [s].
    pose_rate, cable_rate : float, optional
        Sample rates [Hz] of the camera and of the cable streams (state and command); default
        the sensors' (100 Hz, 1 kHz).
    noise : SensorNoise, optional
        The sensors; default ``SensorNoise()`` (1 mm pose, 1 N tension, 0.02 mm encoder, 1 % of
        camera samples 5 cm off, 5 % stamp jitter). Their feedback noise is not used (there is
        no controller).
    friction : bool
        Apply the truth's friction tables (``measured = command + friction(l_dot)``); cables
        without a table, or ``friction=False``, have none.
    tension, command, velocity : bool
        Whether the run carries load-cell tensions, a command stream, cable rates.
    radius, accel : float, optional
        Size [m] and typical acceleration [m/s^2] of the named trajectories.
    seed : int
        Seed of every random choice (noise, outliers, jitter, dropouts, phases).

    Returns
    -------
    Run
        Times relative to ``t0_ns`` (epoch ns), arrays in the truth's cable order.

    Raises
    ------
    InfeasibleTensionError
        If the trajectory needs tensions outside the bounds.
    SimulationInputError
        On a non-positive duration or rate, or an unknown trajectory.
    """
    noise, pose_rate, cable_rate, ref, rng = _setup(truth, duration, noise, pose_rate,
                                                    cable_rate, trajectory, radius, accel, seed)
    anchors = truth.anchors
    n, d = anchors.shape

    def states(t: np.ndarray, latency: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return ref.evaluate(t if latency == 0 else np.maximum(t - latency, 0.0), d)

    # camera
    tp = stamps(pose_rate, duration, noise.jitter, rng)
    p_true, _, _ = states(tp, noise.pose_latency)
    pose = p_true + noise.pose * rng.standard_normal(p_true.shape)
    pose = add_outliers(p_true, pose, noise, rng)

    # cable state
    tc = stamps(cable_rate, duration, noise.jitter, rng)
    pc, vc, ac = states(tc, noise.cable_latency)
    geom = cable_lengths(anchors, pc)
    ldot = length_rates(anchors, pc, vc)
    length = geom - truth.length_offsets + noise.length * rng.standard_normal(geom.shape)
    vel = ldot + noise.velocity * rng.standard_normal(ldot.shape) if velocity else None
    tau = realising_tensions(truth, pc, ac)
    meas = tau + noise.tension * rng.standard_normal(tau.shape) if tension else None

    # command (stamped when sent: no latency)
    cmd_t = cmd = None
    if command:
        cmd_t = stamps(cable_rate, duration, noise.jitter, rng)
        pk, vk, ak = states(cmd_t, 0.0)
        cmd = realising_tensions(truth, pk, ak)
        if friction:
            lk = length_rates(anchors, pk, vk)
            for i, c in enumerate(truth.cables):
                if c.friction is not None:
                    cmd[:, i] -= stribeck_force(c.friction, lk[:, i])

    if noise.dropout > 0:  # drawn last: without dropouts the same run as before they existed
        kp = kept(rng, tp.size, noise.dropout)
        kc = kept(rng, tc.size, noise.dropout)
        tp, pose = tp[kp], pose[kp]
        tc, length = tc[kc], length[kc]
        vel = None if vel is None else vel[kc]
        meas = None if meas is None else meas[kc]
        if cmd_t is not None and cmd is not None:
            kk = kept(rng, cmd_t.size, noise.dropout)
            cmd_t, cmd = cmd_t[kk], cmd[kk]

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


# -- rigid platforms, pulleys, elastic cables (#12) ------------------------------------------
ROTATION_FREQUENCIES = (0.061, 0.097, 0.143)
"""[Hz] Base frequencies of the orientation motion of :func:`synthetic_rigid_run` (one per
rotation axis; each axis is the sum of this and a 1.7x faster sine)."""


def orientation_states(t: np.ndarray, dimension: int, amplitude_deg: float | np.ndarray,
                       seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth orientation motion: rotations (N, d, d), world-frame angular velocity and
    acceleration (N, k) (``k = 1`` planar yaw, 3 spatial).

    Each rotation-vector (or yaw) component is ``A (0.6 sin(2 pi f t + a) + 0.4 sin(2 pi 1.7 f
    t + b))``, so it stays within ``+-A`` (``amplitude_deg``, per axis or one for all) and
    visits it; phases from ``seed``.
    """
    k = 1 if dimension == 2 else 3
    amp = np.radians(np.broadcast_to(np.asarray(amplitude_deg, dtype=float), (k,)))
    rng = np.random.default_rng(seed + 7919)
    ph = rng.uniform(0, 2 * np.pi, (2, k))
    f = np.array(ROTATION_FREQUENCIES[:k]) if k == 3 else np.array(ROTATION_FREQUENCIES[:1])
    t = np.asarray(t, dtype=float)[:, None]
    w1, w2 = 2 * np.pi * f, 2 * np.pi * 1.7 * f
    phi = amp * (0.6 * np.sin(w1 * t + ph[0]) + 0.4 * np.sin(w2 * t + ph[1]))
    dphi = amp * (0.6 * w1 * np.cos(w1 * t + ph[0]) + 0.4 * w2 * np.cos(w2 * t + ph[1]))
    ddphi = -amp * (0.6 * w1**2 * np.sin(w1 * t + ph[0]) + 0.4 * w2**2 * np.sin(w2 * t + ph[1]))
    if k == 1:
        return yaw_to_matrix(phi[:, 0]), dphi, ddphi
    Jl = so3_left_jacobian(phi)
    omega = np.einsum("kij,kj->ki", Jl, dphi)
    # d/dt (J_l phi_dot) by a central difference of J_l along the motion
    h = 1e-4
    dJ = (so3_left_jacobian(phi + h * dphi) - so3_left_jacobian(phi - h * dphi)) / (2 * h)
    omega_dot = np.einsum("kij,kj->ki", Jl, ddphi) + np.einsum("kij,kj->ki", dJ, dphi)
    return so3_exp(phi), omega, omega_dot


def synthetic_rigid_run(
    truth: Robot,
    *,
    trajectory: str | TrajectoryFn | Trajectory = "multisine",
    duration: float = 60.0,
    rotation_deg: float | np.ndarray = 20.0,
    pose_rate: float | None = None,
    cable_rate: float | None = None,
    noise: SensorNoise | None = None,
    tension: bool = True,
    radius: float | None = None,
    accel: float = 0.5,
    seed: int = 0,
) -> Run:
    """An open-loop logging run of any robot through the one cable model, with known truth.

    The platform follows ``trajectory`` (positions) and, for a rigid platform, a smooth
    orientation motion within ``+-rotation_deg`` about every axis (:func:`orientation_states`;
    planar: the yaw); the cables' tensions realise the Newton-Euler wrench closest to
    mid-range (:func:`wrench_tensions`); encoder readings are the exact geometric lengths of
    :func:`cableid.model.cable_model.cable_geometry` (pulleys, attachments) turned into
    encoder units by :func:`~cableid.model.cable_model.length_to_encoder` (offsets, stretch
    under the true tension, spools). The sensors are :class:`SensorNoise`'s (position and
    orientation noise, glitches, jitter, latency, dropouts); the run carries orientations as
    quaternions. No command stream, no friction.

    Raises
    ------
    InfeasibleTensionError
        If the motion needs tensions outside the bounds.
    SimulationInputError
        On a non-positive duration or rate, or an unknown trajectory.
    """
    noise, pose_rate, cable_rate, ref, rng = _setup(truth, duration, noise, pose_rate,
                                                    cable_rate, trajectory, radius, accel, seed)
    d = truth.dimension

    def states(t: np.ndarray, latency: float):
        tt = t if latency == 0 else np.maximum(t - latency, 0.0)
        p, _, a = ref.evaluate(tt, d)
        R, w, wd = orientation_states(tt, d, rotation_deg if truth.is_rigid else 0.0, seed)
        return p, a, R, w, wd

    tp = stamps(pose_rate, duration, noise.jitter, rng)
    p_true, _, R_true, _, _ = states(tp, noise.pose_latency)
    pose = add_outliers(p_true, p_true + noise.pose * rng.standard_normal(p_true.shape),
                        noise, rng)
    orientation = None
    if truth.is_rigid:
        k = truth.n_rotations
        turn = noise.orientation * rng.standard_normal((tp.size, k))
        if d == 2:
            yaw = np.arctan2(R_true[:, 1, 0], R_true[:, 0, 0]) + turn[:, 0]
            orientation = yaw_to_quat(yaw)
        else:
            orientation = matrix_to_quat(so3_exp(turn) @ R_true)

    tc = stamps(cable_rate, duration, noise.jitter, rng)
    pc, ac, Rc, wc, wdc = states(tc, noise.cable_latency)
    geo = cable_geometry(truth, pc, Rc if truth.is_rigid else None)
    tau = wrench_tensions(truth, geo.wrench_matrix, platform_wrench(truth, Rc, ac, wc, wdc), pc)
    position = length_to_encoder(truth, geo.lengths, tau)
    dpos = length_to_encoder(truth, geo.lengths + 1e-6, tau) - position  # units per um
    position = position + noise.length * 1e6 * dpos * rng.standard_normal(position.shape)
    meas = tau + noise.tension * rng.standard_normal(tau.shape) if tension else None

    if noise.dropout > 0:
        kp = kept(rng, tp.size, noise.dropout)
        kc = kept(rng, tc.size, noise.dropout)
        tp, pose = tp[kp], pose[kp]
        orientation = None if orientation is None else orientation[kp]
        tc, position = tc[kc], position[kc]
        meas = None if meas is None else meas[kc]
    shift = float(min(tp[0], tc[0]))
    return Run(
        t0_ns=T0_NS + int(round(shift * 1e9)), cable_names=truth.cable_names, dimension=d,
        pose_t=tp - shift, pose=pose, cable_t=tc - shift, length=position, tension=meas,
        orientation=orientation,
    )


__all__ = [
    "orientation_states",
    "realising_tensions",
    "synthetic_rigid_run",
    "wrench_tensions",
    "synthetic_run",
    "trajectory_states",
]
