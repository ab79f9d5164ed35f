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
from cableid.model.friction import stribeck_force
from cableid.model.kinematics import cable_lengths, length_rates, structure_matrix
from cableid.model.robot import Robot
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
    if isinstance(duration, bool) or not isinstance(duration, int | float) \
            or not math.isfinite(duration) or duration <= 0:
        raise SimulationInputError(f"duration must be a positive number of seconds, got "
                                   f"{duration!r}")
    noise = SensorNoise() if noise is None else noise
    pose_rate = noise.pose_rate if pose_rate is None else _rate(pose_rate, "pose_rate")
    cable_rate = noise.cable_rate if cable_rate is None else _rate(cable_rate, "cable_rate")
    ref = as_trajectory(trajectory, truth, duration=duration, radius=radius, accel=accel,
                        seed=seed)
    rng = np.random.default_rng(seed)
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


__all__ = [
    "realising_tensions",
    "synthetic_run",
    "trajectory_states",
]
