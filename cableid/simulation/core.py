"""Closed-loop simulation: :func:`simulate` and its :class:`SimulationResult`.

The plant (the truth) is a point-mass platform pulled by cables that only pull (a cable
whose tension would be negative goes slack and is counted), with winch friction per cable and
optional capstan pulley friction. The controller believes a *robot* (the model of the robot
file given as ``--robot``): its anchors are the initial guesses that adaptive controllers refine
online. Anchor estimation uses the force balance ``sum_i w_i a_i = p + m (p_dd - g) / s`` with
``w_i = (tau_i / l_i) / s`` and ``s = sum_i tau_i / l_i`` (measured tensions, encoder lengths
plus the model's offsets, camera pose and the platform acceleration); with ``dynamic=False`` the
acceleration term is dropped, which is the thesis' static model (eq. 3.10-3.14) and is biased
while the platform moves.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.errors import SimulationError, SimulationInputError
from cableid.io.run import Run
from cableid.model.friction import Capstan, CoulombViscous, Dahl, FrictionModel, LuGre
from cableid.model.robot import Cable, Robot, StribeckFriction
from cableid.simulation import _kernel as K
from cableid.simulation import _rigid_kernel as RK
from cableid.simulation.controllers import (
    ADAPTIVE,
    Gains,
    check_controller,
    internal_tensions,
    tau0_method,
)
from cableid.simulation.metrics import summary_metrics
from cableid.simulation.sensors import T0_NS, SensorNoise, sample_streams
from cableid.simulation.trajectories import (
    SetPoint,
    Trajectory,
    TrajectoryFn,
    as_trajectory,
    default_target,
)

if TYPE_CHECKING:
    import pandas as pd

ESTIMATORS = ("rls", "gradient", "kalman", "none")
"""Online anchor estimators of the ``simulate`` command line."""
INTEGRATORS = ("rk4", "dopri")
THESIS_TARGET = (6.0, -10.0)
"""Default set point of planar robots (thesis ch. 4) [m]; 3-D robots default to (6, -10, 0)."""
DEFAULT_FRICTION_CONSTANTS = (0.01, 0.05, 0.002)
"""``(vs1, vs2, psi)`` [m/s] used for compensation when the model has no friction table."""
COMPILE_SECONDS = {"rk4": 70.0, "dopri": 40.0, "rigid": 22.0}
"""Measured cold compile times [s] of the kernels on an idle 2-core machine (an empty
``NUMBA_CACHE_DIR``; ``benchmarks/bench_simulation.py --compile``, docs/simulation.md "Speed"):
the point-mass RK4 loop, the Dormand-Prince loop, the rigid-platform loop. Compiling is
single-threaded CPU work: on a busy machine the wall time grows with the load."""
COMPILE_NOTICE = ("cableid: compiling the simulator (first use only; numba caches it), "
                  "about {estimate:.0f} s on an idle machine...\n")
"""What ``progress=True`` writes on stderr before numba compiles a closed loop (formatted with
the kernel's :data:`COMPILE_SECONDS`); then a line every :data:`PROGRESS_EVERY` seconds and one
when it is done."""
PROGRESS_EVERY = 15.0
"""Seconds between the progress lines of a compile."""


@dataclass(frozen=True)
class Adaptation:
    """Hyper-parameters of the online estimators (continuous time, thesis ch. 3-5).

    Attributes
    ----------
    beta : float
        RLS forgetting factor [1/s], ``P_dot = beta P - P phi phi^T P / m_s^2`` (thesis 1).
    p0 : float
        Initial anchor covariance ``P(0) = p0 I``.
    normalise : float
        ``alpha`` of the normalising signal ``m_s^2 = 1 + alpha phi^T phi``.
    p_max : float
        Bound on ``trace P``: forgetting stops above it (no unbounded covariance wind-up at
        rest). 1e5: high enough that the estimator keeps adapting as the thesis' (which has
        no bound); the former 300 froze it within seconds and left 10-40x the thesis' final
        errors (docs/simulation.md, "The thesis gap").
    gamma : float
        Gradient adaptation gain (thesis 6).
    q, r : float
        Kalman-Bucy random-walk intensity and measurement-noise intensity.
    dynamic : bool
        Include the ``m (p_dd - g) / s`` term of the force balance (False: thesis' static
        model).
    friction_beta, friction_p0, friction_normalise, friction_p_max : float
        The same for the per-cable friction RLS (eq. 5.25-5.28).
    """

    beta: float = 1.0
    p0: float = 100.0
    normalise: float = 1.0
    p_max: float = 1e5
    gamma: float = 6.0
    q: float = 1e-4
    r: float = 1.0
    dynamic: bool = True
    friction_beta: float = 0.0
    friction_p0: float = 1e3
    friction_normalise: float = 1.0
    friction_p_max: float = 1e4

    def __post_init__(self) -> None:
        for name in ("beta", "p0", "normalise", "p_max", "gamma", "q", "r", "friction_beta",
                     "friction_p0", "friction_normalise", "friction_p_max"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise SimulationInputError(f"adaptation {name} must be a finite number >= 0, "
                                           f"got {v!r}")
        if self.r <= 0 or self.p0 <= 0:
            raise SimulationInputError(
                f"adaptation r and p0 must be positive, got r={self.r}, p0={self.p0}")


def check_estimator(name: str | None, controller: str) -> str:
    """The estimator's canonical name (``"none"`` for a controller that does not adapt).

    Raises
    ------
    SimulationInputError
        On an unknown estimator.
    """
    key = "none" if name is None else str(name).strip().lower()
    if key not in ESTIMATORS:
        raise SimulationInputError(
            f"unknown estimator {name!r}; expected one of {', '.join(ESTIMATORS)}")
    return "none" if controller not in ADAPTIVE else key


def as_robot(robot: Robot | str | os.PathLike[str], what: str) -> Robot:
    """``robot`` itself, or the robot file at that path (read by
    :func:`cableid.io.robotfile.load_robot`)."""
    if isinstance(robot, Robot):
        return robot
    if isinstance(robot, str | os.PathLike):
        from cableid.io.robotfile import load_robot

        return load_robot(Path(robot))
    raise SimulationInputError(f"{what} must be a Robot or a robot file path, got {robot!r}")


def match_cables(plant: Robot, robot: Robot) -> Robot:
    """``robot`` with its cables in the plant's order.

    Raises
    ------
    SimulationInputError
        When the two robots differ in dimension or cable names.
    """
    if plant.dimension != robot.dimension:
        raise SimulationInputError(
            f"plant and model have different dimensions: {plant.dimension} vs {robot.dimension}")
    if set(plant.cable_names) != set(robot.cable_names) or plant.n_cables != robot.n_cables:
        raise SimulationInputError(
            f"plant and model have different cable names: {list(plant.cable_names)} vs "
            f"{list(robot.cable_names)}")
    if plant.cable_names == robot.cable_names:
        return robot
    order = [robot.cable_index(c) for c in plant.cable_names]
    return replace(robot, cables=tuple(robot.cables[i] for i in order))


def _plant_friction(plant: Robot, friction: Any) -> tuple[np.ndarray, np.ndarray]:
    """Kernel codes (n,) and parameters (n, N_FRP) of the plant's winch friction."""
    n = plant.n_cables
    if friction is None:
        models: list[Any] = [c.friction for c in plant.cables]
    elif isinstance(friction, str):
        if friction != "none":
            raise SimulationInputError(f"friction must be a model, a list of models or 'none', "
                                  f"got {friction!r}")
        models = [None] * n
    elif isinstance(friction, Sequence):
        models = list(friction)
        if len(models) != n:
            raise SimulationInputError(f"expected {n} friction models, got {len(models)}")
    else:
        models = [friction] * n
    codes = np.zeros(n, dtype=np.int64)
    prm = np.zeros((n, K.N_FRP))
    for i, m in enumerate(models):
        if m is None:
            continue
        if isinstance(m, StribeckFriction):
            codes[i] = K.FR_STRIBECK
            prm[i, :8] = [*m.theta, m.stribeck_velocity_1, m.stribeck_velocity_2, m.deadband]
        elif isinstance(m, CoulombViscous):
            codes[i] = K.FR_COULOMB_VISCOUS
            prm[i, :4] = [m.coulomb_pos, m.coulomb_neg, m.viscous, m.v_reg]
        elif isinstance(m, Dahl):
            codes[i] = K.FR_DAHL
            prm[i, :3] = [m.sigma, m.coulomb, m.exponent]
        elif isinstance(m, LuGre):
            codes[i] = K.FR_LUGRE
            prm[i, :6] = [m.sigma0, m.sigma1, m.sigma2, m.coulomb, m.static,
                          m.stribeck_velocity]
        else:
            raise SimulationInputError(f"unsupported friction model for cable {i}: {m!r}")
    return codes, prm


def _capstan(n: int, capstan: Capstan | Sequence[Capstan | None] | None) -> np.ndarray:
    if capstan is None:
        return np.zeros(n)
    items = list(capstan) if isinstance(capstan, Sequence) else [capstan] * n
    if len(items) != n:
        raise SimulationInputError(f"expected {n} capstan models, got {len(items)}")
    return np.array([0.0 if c is None else c.mu * c.wrap for c in items])


def _auto_alpha(gains: Gains, model: Robot, start: np.ndarray) -> tuple[Gains, float]:
    """Keep the thesis' alpha when tau_0 at the start is inside the bounds, else rescale."""
    anchors = model.anchors
    t0 = internal_tensions(anchors, start, gains, model.tension_min, model.tension_max)
    method = tau0_method(gains, model.n_cables, model.dimension)
    if method == "closed_form":
        return gains, 1.0
    if np.min(t0) <= 0:
        raise SimulationInputError(
            f"start position {start.tolist()} is outside the workspace of the model robot "
            "(an internal tension is not positive)")
    lo, hi = model.tension_min, model.tension_max
    if gains.tau0 == "thesis" or (np.all(t0 >= lo) and np.all(t0 <= hi)):
        return gains, 1.0
    goal = np.where(np.isfinite(hi), lo + 0.2 * (hi - lo), 2.0 * lo + 1.0)
    scale = float(np.max(goal / t0))
    return gains.replace(alpha=gains.alpha * scale, alpha1=gains.alpha1 * scale,
                         alpha2=gains.alpha2 * scale), scale


@dataclass
class SimulationResult:
    """A closed-loop run, sampled at every integration step.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time [s].
    p, v, a, p_des : ndarray, shape (N, d)
        Platform position [m], velocity [m/s], acceleration [m/s^2] and the reference [m].
    command, tension, friction, length, length_rate : ndarray, shape (N, n)
        Commanded tension [N], actual (measured) tension [N], winch + pulley friction [N],
        geometric cable length [m], length rate [m/s]; cables in the plant's order.
    anchors : ndarray, shape (N, n, d)
        The controller's anchor estimates [m].
    friction_theta : ndarray, shape (N, n, 5)
        Friction estimates (stribeck parameters) used for compensation.
    slack : ndarray of int, shape (N,)
        Number of slack cables at each sample.
    saturated : ndarray of int, shape (N,)
        Number of commanded tensions clipped to the model's bounds.
    plant, robot : Robot
        The plant (integrated) and the robot the controller believes (cables in the plant's
        order).
    controller, estimator, integrator : str
    gains : Gains
    sensors : SensorNoise
        The sensors of the run (its feedback noise, and the default of :meth:`to_run`).
    seed : int
    info : dict
        Wall time, compensation, internal-tension scaling, seed, trajectory.
    orientation : ndarray, shape (N, 4), or None
        Rigid platforms: orientation quaternions ``[x, y, z, w]`` (platform -> world; planar:
        a rotation about z).
    omega : ndarray, shape (N, 3), or None
        Rigid platforms: world-frame angular velocity [rad/s] (planar: z only).
    orientation_error : ndarray, shape (N, 3), or None
        Rigid platforms: ``log(R R_d^T)`` [rad], the rotation vector from the desired to the
        actual orientation (world frame).
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    p_des: np.ndarray
    command: np.ndarray
    tension: np.ndarray
    friction: np.ndarray
    length: np.ndarray
    length_rate: np.ndarray
    anchors: np.ndarray
    friction_theta: np.ndarray
    slack: np.ndarray
    saturated: np.ndarray
    plant: Robot
    robot: Robot
    controller: str
    estimator: str
    integrator: str
    gains: Gains
    sensors: SensorNoise
    seed: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    orientation: np.ndarray | None = None
    omega: np.ndarray | None = None
    orientation_error: np.ndarray | None = None

    @property
    def is_rigid(self) -> bool:
        """True for a rigid-platform run (``orientation`` is then set)."""
        return self.orientation is not None

    @property
    def error(self) -> np.ndarray:
        """Position error ``p - p_d`` [m], (N, d)."""
        return self.p - self.p_des

    @property
    def diverged(self) -> bool:
        """True when the state became non-finite."""
        return not bool(np.all(np.isfinite(self.p)))

    @property
    def n_slack_samples(self) -> int:
        """Samples at which at least one cable was slack."""
        return int(np.count_nonzero(self.slack))

    @property
    def summary(self) -> dict[str, Any]:
        """The contract's JSON summary keys plus run facts (slack, saturation, timing)."""
        out: dict[str, Any] = summary_metrics(
            self.t, self.error, self.tension, self.length_rate, self.plant.mass, self.v,
            self.a, self.anchors[-1], self.plant.anchors)
        out.update({
            "controller": self.controller,
            "estimator": self.estimator,
            "integrator": self.integrator,
            "duration": float(self.t[-1]),
            "dt": float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0,
            "target": [float(x) for x in self.p_des[-1]],
            "final_position": [float(x) for x in self.p[-1]],
            "initial_anchor_error": float(np.max(np.linalg.norm(
                self.anchors[0] - self.plant.anchors, axis=-1))),
            "final_anchors": {c: [float(x) for x in self.anchors[-1, i]]
                              for i, c in enumerate(self.plant.cable_names)},
            "slack_samples": self.n_slack_samples,
            "saturated_samples": int(np.count_nonzero(self.saturated)),
            "diverged": self.diverged,
            "friction_compensation": bool(self.info.get("compensation", False)),
            "wall_time_s": float(self.info.get("wall_time_s", float("nan"))),
        })
        if self.orientation_error is not None and self.orientation is not None:
            ang = np.degrees(np.linalg.norm(self.orientation_error, axis=-1))
            late = self.t >= self.t[-1] - 5.0 - 1e-9
            out["max_orientation_error_last_5s_deg"] = float(np.max(ang[late]))
            out["final_orientation"] = [float(x) for x in self.orientation[-1]]
        return out

    def to_pandas(self) -> pd.DataFrame:
        """The run as a DataFrame indexed by time ``t`` [s].

        Columns (SI units; ``<ax>`` = x, y[, z], ``<c>`` = cable name): ``position.<ax>``,
        ``velocity.<ax>``, ``acceleration.<ax>``, ``target.<ax>`` (the reference),
        ``error.<ax>``; ``command.<c>``, ``tension.<c>``, ``friction.<c>``, ``length.<c>``
        (geometric), ``length_rate.<c>``, ``anchor.<c>.<ax>`` (the controller's estimate);
        ``slack``, ``saturated`` (cable counts).
        """
        import pandas as pd
        axes = "xyz"[: self.p.shape[1]]
        err = self.error
        data: dict[str, np.ndarray] = {}
        for name, arr in (("position", self.p), ("velocity", self.v),
                          ("acceleration", self.a), ("target", self.p_des), ("error", err)):
            for j, ax in enumerate(axes):
                data[f"{name}.{ax}"] = arr[:, j]
        for i, c in enumerate(self.plant.cable_names):
            for name, arr in (("command", self.command), ("tension", self.tension),
                              ("friction", self.friction), ("length", self.length),
                              ("length_rate", self.length_rate)):
                data[f"{name}.{c}"] = arr[:, i]
            for j, ax in enumerate(axes):
                data[f"anchor.{c}.{ax}"] = self.anchors[:, i, j]
        if self.orientation is not None and self.omega is not None:
            for j, c in enumerate("xyzw"):
                data[f"orientation.q{c}"] = self.orientation[:, j]
            for j, ax in enumerate("xyz"):
                data[f"angular_velocity.{ax}"] = self.omega[:, j]
        data["slack"] = self.slack
        data["saturated"] = self.saturated
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"))

    def final_robot(self) -> Robot:
        """The controller's robot with its final anchor estimates."""
        return self.robot.with_anchors(self.anchors[-1])

    def to_run(self, sensors: SensorNoise | None = None, seed: int | None = None) -> Run:
        """The run as the log streams a robot would record (:class:`cableid.io.Run`).

        Sensor noise, rates, latency, dropouts, glitches and jitter come from ``sensors``
        (default: the ones the simulation was run with); ``seed`` defaults to the run's + 1.
        """
        sens = self.sensors if sensors is None else sensors
        rng = np.random.default_rng(self.seed + 1 if seed is None else seed)
        length = self.length
        if self.is_rigid and (self.plant.has_elastic_cables or self.plant.has_spools):
            # the encoder reads unstretched cable (through its spool): the one cable model
            from cableid.model.cable_model import length_to_encoder

            length = length_to_encoder(self.plant, self.length, self.tension) \
                + self.plant.length_offsets
        s = sample_streams(self.t, self.p, length, self.length_rate, self.tension,
                           self.command, self.plant.length_offsets, sens, rng)
        orientation = None
        if self.orientation is not None:
            orientation = _interpolate_quaternions(
                self.t, self.orientation, s["pose_t"] - sens.pose_latency)
        return Run(t0_ns=T0_NS, cable_names=self.plant.cable_names,
                   dimension=self.plant.dimension, pose_t=s["pose_t"], pose=s["pose"],
                   cable_t=s["cable_t"], length=s["length"], velocity=s["velocity"],
                   tension=s["tension"], command_t=s["command_t"], command=s["command"],
                   orientation=orientation)


def _interpolate_quaternions(t: np.ndarray, q: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """Unit quaternions (K, 4) at times ``ts`` (held at the ends) from a continuous run (N, 4)
    on ``t``: normalised linear interpolation (the run's steps are small)."""
    tq = np.clip(ts, t[0], t[-1])
    out = np.stack([np.interp(tq, t, q[:, j]) for j in range(4)], axis=-1)
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where(out[:, 3:4] < 0, -out, out)


@dataclass(frozen=True)
class _Setup:
    """Everything the compiled kernel needs (arrays in the plant's cable order)."""

    X0: np.ndarray
    args: tuple[Any, ...]
    layout: K.Layout
    nsteps: int
    dt: float
    gains: Gains
    robot: Robot
    info: dict[str, Any]


def _reference(trajectory: str | TrajectoryFn | Trajectory | None, target: Any, start: Any,
               plant: Robot, duration: float, seed: int) -> tuple[Trajectory, np.ndarray]:
    """The reference and the start position [m] (checked)."""
    d = plant.dimension
    if trajectory is None:
        if target is None:
            tgt_arr = np.array(THESIS_TARGET if d == 2 else [*THESIS_TARGET, 0.0][:d])
        else:
            tgt_arr = np.asarray(target, dtype=float).ravel()
        if tgt_arr.shape != (d,) or not np.all(np.isfinite(tgt_arr)):
            raise SimulationInputError(
                f"target must have {d} finite components (dimension = {d}), got "
                f"{THESIS_TARGET if target is None else target!r}")
        ref: Trajectory = SetPoint(tgt_arr)
        p_start = np.zeros(d) if start is None else np.asarray(start, dtype=float)
    else:
        ref = as_trajectory(trajectory, plant, duration=duration, seed=seed)
        p_start = ref.start(d) if start is None else np.asarray(start, dtype=float)
    if p_start.shape != (d,) or not np.all(np.isfinite(p_start)):
        raise SimulationInputError(f"start must have {d} finite components, got {start!r}")
    return ref, p_start


def _setup(plant: Robot, robot: Robot, controller: str, estimator: str, *, target: Any = None,
           duration: float = 40.0, dt: float = 1e-3, friction: Any = None,
           compensation: bool = False, friction_estimation: bool | None = None,
           trajectory: Any = None, sensors: SensorNoise | None = None, seed: int = 0,
           gains: Gains | None = None, adaptation: Adaptation | None = None, start: Any = None,
           capstan: Any = None, integrator: str = "rk4") -> _Setup:
    """Check the set-up and lay it out for the kernel (``controller``, ``estimator`` checked)."""
    if isinstance(duration, bool) or not isinstance(duration, int | float) \
            or not math.isfinite(duration) or duration <= 0:
        raise SimulationInputError(
            f"duration must be a positive number of seconds, got {duration!r}")
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
            or dt <= 0 or dt > duration:
        raise SimulationInputError(f"dt must be positive and at most the duration, got {dt!r}")
    if integrator not in INTEGRATORS:
        raise SimulationInputError(f"unknown integrator {integrator!r}; expected rk4 or dopri")
    sensors = SensorNoise.clean() if sensors is None else sensors
    gains = Gains() if gains is None else gains
    adaptation = Adaptation() if adaptation is None else adaptation
    robot = match_cables(plant, robot)
    n, d = plant.n_cables, plant.dimension
    lay = K.Layout.of(n, d)
    reference, p_start = _reference(trajectory, target, start, plant, duration, seed)
    tkind, tprm, twp = reference.kernel_params(d)
    gains, alpha_scale = _auto_alpha(gains, robot, p_start)
    method = tau0_method(gains, n, d)
    tau0_code = {"thesis3": K.TAU0_THESIS3, "thesis4": K.TAU0_THESIS4,
                 "closed_form": K.TAU0_CLOSED_FORM}[method]

    nsteps = int(round(duration / dt))
    rng = np.random.default_rng(seed)
    nn = nsteps + 1
    if sensors.feedback_position > 0 or sensors.feedback_velocity > 0 \
            or sensors.feedback_tension > 0:
        noise_p = sensors.feedback_position * rng.standard_normal((nn, d))
        noise_v = sensors.feedback_velocity * rng.standard_normal((nn, d))
        noise_t = sensors.feedback_tension * rng.standard_normal((nn, n))
    else:
        noise_p, noise_v, noise_t = np.zeros((1, d)), np.zeros((1, d)), np.zeros((1, n))

    geo = np.zeros(K.N_GEO)
    geo[K.G_MASS] = plant.mass
    geo[K.G_G:K.G_G + d] = plant.gravity
    ckind = {"pid": K.PID, "pda": K.PDA, "smsata": K.SMSATA, "ba": K.BA}[controller]
    ctl = np.zeros(K.N_CTL)
    ctl[[K.C_KIND, K.C_KP, K.C_KV, K.C_KI, K.C_LAM, K.C_K1, K.C_EPS, K.C_KB, K.C_TAU0,
         K.C_ALPHA, K.C_ALPHA1, K.C_ALPHA2, K.C_COMP, K.C_MASS]] = [
        ckind, gains.kp, gains.kv, gains.ki, gains.lam, gains.k1, gains.eps, gains.kb,
        tau0_code, gains.alpha, gains.alpha1, gains.alpha2, float(compensation), robot.mass]
    ctl[K.C_G:K.C_G + d] = robot.gravity
    ekind = {"none": K.EST_NONE, "rls": K.EST_RLS, "gradient": K.EST_GRADIENT,
             "kalman": K.EST_KALMAN}[estimator]
    fest = compensation if friction_estimation is None else bool(friction_estimation)
    est = np.zeros(K.N_EST)
    est[[K.E_KIND, K.E_BETA, K.E_NORM, K.E_GAMMA, K.E_Q, K.E_R, K.E_PMAX, K.E_DYNAMIC,
         K.E_FEST, K.E_FBETA, K.E_FNORM, K.E_FPMAX]] = [
        ekind, adaptation.beta, adaptation.normalise, adaptation.gamma, adaptation.q,
        adaptation.r, adaptation.p_max, float(adaptation.dynamic), float(fest),
        adaptation.friction_beta, adaptation.friction_normalise, adaptation.friction_p_max]
    fcode, fprm = _plant_friction(plant, friction)
    fconst = np.zeros((n, 3))
    theta_f0 = np.zeros((n, 5))
    for i, c in enumerate(robot.cables):
        if c.friction is not None:
            fconst[i] = [c.friction.stribeck_velocity_1, c.friction.stribeck_velocity_2,
                         c.friction.deadband]
            theta_f0[i] = c.friction.theta
        else:
            fconst[i] = DEFAULT_FRICTION_CONSTANTS
    cap = _capstan(n, capstan)

    X0 = np.zeros(lay.size)
    X0[lay.p] = p_start
    X0[lay.anchors] = robot.anchors.ravel()
    X0[lay.anchor_cov] = (adaptation.p0 * np.eye(n)).ravel()
    X0[lay.friction_theta] = theta_f0.ravel()
    X0[lay.friction_cov] = np.tile((adaptation.friction_p0 * np.eye(5)).ravel(), n)

    args = (n, d, plant.anchors.copy(), plant.length_offsets, robot.length_offsets, geo, ctl,
            robot.tension_min, robot.tension_max, est, fcode, fprm, cap, fconst, tkind, tprm,
            twp, noise_p, noise_v, noise_t)
    info = {"alpha_scale": alpha_scale, "tau0": method, "compensation": bool(compensation),
            "friction_estimation": bool(fest), "seed": seed,
            "trajectory": type(reference).__name__}
    return _Setup(X0, args, lay, nsteps, float(dt), gains, robot, info)


def _padded(a: np.ndarray, width: int = 3) -> np.ndarray:
    """(n, d) -> (n, 3) with zeros (a planar robot lives in the plane z = 0)."""
    a = np.asarray(a, dtype=float)
    out = np.zeros((a.shape[0], width))
    out[:, : a.shape[1]] = a
    return out


def _body_inertia(robot: Robot) -> np.ndarray:
    """(3, 3) body inertia; a planar platform's ``I_zz`` with unit roll/pitch inertia."""
    if robot.dimension == 3:
        return np.array(robot.inertia_matrix, dtype=float)
    return np.diag([1.0, 1.0, float(robot.inertia_matrix[0, 0])])


def _quaternion(orientation: Any, robot: Robot, what: str) -> np.ndarray:
    """A unit quaternion (4,) from a quaternion (spatial) or a yaw [rad] (planar)."""
    from cableid.model.rotation import yaw_to_quat

    arr = np.asarray(orientation, dtype=float)
    if robot.dimension == 2:
        if arr.size != 1 or not np.all(np.isfinite(arr)):
            raise SimulationInputError(f"{what} of a planar rigid platform is one yaw [rad], "
                                       f"got {orientation!r}")
        return yaw_to_quat(arr.ravel()[:1])[0]
    if arr.shape != (4,) or not np.all(np.isfinite(arr)) or np.linalg.norm(arr) < 1e-9:
        raise SimulationInputError(f"{what} must be a quaternion [x, y, z, w], got "
                                   f"{orientation!r}")
    q = arr / np.linalg.norm(arr)
    return -q if q[3] < 0 else q


@dataclass(frozen=True)
class _RigidSetup:
    """The rigid kernel's arguments (plant's cable order) and what the result needs."""

    X0: np.ndarray
    args: tuple[Any, ...]
    layout: RK.RigidLayout
    nsteps: int
    dt: float
    gains: Gains
    robot: Robot
    info: dict[str, Any]


def _setup_rigid(plant: Robot, robot: Robot, controller: str, estimator: str = "none", *,
                 target: Any = None, duration: float = 40.0, dt: float = 1e-3,
                 friction: Any = None, compensation: bool = False, trajectory: Any = None,
                 sensors: SensorNoise | None = None, seed: int = 0, gains: Gains | None = None,
                 adaptation: Adaptation | None = None, start: Any = None, capstan: Any = None,
                 integrator: str = "rk4", start_orientation: Any = None,
                 target_orientation: Any = None) -> _RigidSetup:
    """Check a rigid-platform set-up and lay it out for :mod:`._rigid_kernel`."""
    if not robot.is_rigid:
        raise SimulationInputError(
            f"the plant {plant.name!r} has a rigid platform but the model {robot.name!r} is a "
            "point mass; give the controller a rigid model (platform = \"rigid\", its "
            "attachments and inertia)")
    if controller not in ("pid", "pda"):
        raise SimulationInputError(
            f"controller {controller!r} is not available for rigid platforms: the sliding-mode "
            "and backstepping laws are derived for a point mass (no orientation part); use "
            "'pid' or 'pda' (PD with the anchors estimated online from the force balance)")
    if estimator == "kalman":
        raise SimulationInputError(
            "estimator 'kalman' is not available for rigid platforms; use rls, gradient or none")
    if integrator != "rk4":
        raise SimulationInputError(
            f"integrator {integrator!r} is not available for rigid platforms; use 'rk4'")
    if compensation:
        raise SimulationInputError(
            "friction compensation is not available for rigid platforms (the plant's friction "
            "is simulated; the controller does not compensate it)")
    if isinstance(duration, bool) or not isinstance(duration, int | float) \
            or not math.isfinite(duration) or duration <= 0:
        raise SimulationInputError(
            f"duration must be a positive number of seconds, got {duration!r}")
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
            or dt <= 0 or dt > duration:
        raise SimulationInputError(f"dt must be positive and at most the duration, got {dt!r}")
    from cableid.simulation.controllers import default_gains

    sensors = SensorNoise.clean() if sensors is None else sensors
    robot = match_cables(plant, robot)
    n, d = plant.n_cables, plant.dimension
    if gains is None:
        gains = default_gains(robot.mass, robot.inertia_matrix)
    if start is None and trajectory is None:
        start = plant.start_position
    if target is None and trajectory is None:
        target = default_target(plant, np.asarray(start, dtype=float))
    reference, p_start = _reference(trajectory, target, start, plant, duration, seed)
    tkind, tprm, twp = reference.kernel_params(d)
    q0 = _quaternion(plant.start_orientation if start_orientation is None else
                     start_orientation, plant, "start orientation")
    qd = q0 if target_orientation is None else _quaternion(target_orientation, plant,
                                                           "target orientation")
    nsteps = int(round(duration / dt))
    rng = np.random.default_rng(seed)
    if sensors.feedback_position > 0 or sensors.feedback_velocity > 0:
        noise_p = np.zeros((nsteps + 1, 3))
        noise_v = np.zeros((nsteps + 1, 3))
        noise_p[:, :d] = sensors.feedback_position * rng.standard_normal((nsteps + 1, d))
        noise_v[:, :d] = sensors.feedback_velocity * rng.standard_normal((nsteps + 1, d))
    else:
        noise_p, noise_v = np.zeros((1, 3)), np.zeros((1, 3))
    Ib = _body_inertia(plant)
    geo = np.zeros(RK.N_RGEO)
    geo[RK.RG_MASS] = plant.mass
    geo[RK.RG_G:RK.RG_G + d] = plant.gravity
    geo[RK.RG_I:RK.RG_I + 9] = Ib.ravel()
    geo[RK.RG_IINV:RK.RG_IINV + 9] = np.linalg.inv(Ib).ravel()
    ctl = np.zeros(RK.N_RCTL)
    ctl[[RK.RC_KP, RK.RC_KV, RK.RC_KI, RK.RC_KR, RK.RC_KW, RK.RC_KRI, RK.RC_MASS]] = [
        gains.kp, gains.kv, gains.ki, gains.kr, gains.kw, gains.kri, robot.mass]
    ctl[RK.RC_G:RK.RC_G + d] = robot.gravity
    ctl[RK.RC_I:RK.RC_I + 9] = _body_inertia(robot).ravel()
    ctl[RK.RC_QD:RK.RC_QD + 4] = qd
    ctl[RK.RC_PLANAR] = float(d == 2)
    adaptation = Adaptation() if adaptation is None else adaptation
    ctl[[RK.RC_KIND, RK.RC_EST, RK.RC_BETA, RK.RC_NORM, RK.RC_GAMMA, RK.RC_PMAX,
         RK.RC_DYN]] = [
        RK.R_PDA if controller == "pda" else RK.R_PID,
        {"none": RK.R_EST_NONE, "rls": RK.R_EST_RLS, "gradient": RK.R_EST_GRADIENT}[estimator],
        adaptation.beta, adaptation.normalise, adaptation.gamma, adaptation.p_max,
        float(adaptation.dynamic)]
    rows = np.arange(6, dtype=np.int64) if d == 3 else np.array([0, 1, 5], dtype=np.int64)
    fcode, fprm = _plant_friction(plant, friction)
    cap = _capstan(n, capstan)

    def pulleys(r: Robot) -> tuple[np.ndarray, np.ndarray]:
        radii = np.array(r.pulley_radii, dtype=float)
        axes = np.where(radii[:, None] > 0, _padded(np.nan_to_num(r.pulley_axes)), 0.0)
        return axes, radii

    p_axis, p_rad = pulleys(plant)
    m_axis, m_rad = pulleys(robot)
    lay = RK.RigidLayout.of(n, d)
    X0 = np.zeros(lay.size)
    X0[lay.p] = p_start
    X0[lay.q] = q0
    X0[lay.anchors] = _padded(robot.anchors).ravel()
    X0[lay.anchor_cov] = (adaptation.p0 * np.eye(n)).ravel()
    tmin = np.array(robot.tension_min, dtype=float)
    tmax = np.where(np.isfinite(robot.tension_max), robot.tension_max, 1e301)
    args = (n, d, _padded(plant.anchors), _padded(plant.attachments), p_axis, p_rad, geo,
            _padded(robot.anchors), _padded(robot.attachments), m_axis, m_rad, ctl, tmin,
            tmax, rows, fcode, fprm, cap, int(tkind), np.asarray(tprm, dtype=float),
            np.asarray(twp, dtype=float), noise_p, noise_v,
            np.array(plant.length_offsets, dtype=float),
            np.array(robot.length_offsets, dtype=float))
    info = {"tau0": "improved_closed_form", "compensation": False, "seed": seed,
            "trajectory": type(reference).__name__, "target_orientation": qd.tolist()}
    return _RigidSetup(X0, args, lay, nsteps, float(dt), gains, robot, info)


def _simulate_rigid(plant: Robot, robot: Robot, ctrl: str, est: str, sens: SensorNoise,
                    progress: bool, **kwargs: Any) -> SimulationResult:
    s = _setup_rigid(plant, robot, ctrl, est, sensors=sens, **kwargs)
    call = (s.X0, s.nsteps, s.dt, *s.args)
    with _compile_progress(RK.run_rigid_rk4, call, "rigid", progress):
        t0 = time.perf_counter()
        Xs, As = RK.run_rigid_rk4(*call)
        wall = time.perf_counter() - t0
    lay = s.layout
    T = np.arange(s.nsteps + 1) * s.dt
    N, n, d = T.size, lay.n, lay.d
    q = Xs[:, lay.q]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return SimulationResult(
        t=T, p=Xs[:, lay.p], v=Xs[:, lay.v], a=As[:, lay.acceleration], p_des=As[:, lay.p_des],
        command=As[:, lay.command], tension=As[:, lay.tension], friction=As[:, lay.friction],
        length=As[:, lay.length], length_rate=As[:, lay.length_rate],
        anchors=Xs[:, lay.anchors].reshape(N, n, 3)[:, :, :d],
        friction_theta=np.zeros((N, n, 5)),
        slack=As[:, lay.slack].astype(np.int64), saturated=As[:, lay.saturated].astype(np.int64),
        plant=plant, robot=s.robot, controller=ctrl, estimator=est, integrator="rk4",
        gains=s.gains, sensors=sens, seed=int(kwargs.get("seed", 0)),
        info=dict(s.info, wall_time_s=wall), orientation=np.where(q[:, 3:4] < 0, -q, q),
        omega=Xs[:, lay.omega], orientation_error=As[:, lay.orientation_error])


def resolve_defaults(plant: Robot, robot: Robot, gains: Gains | None, target: Any,
                     trajectory: Any, start: Any) -> tuple[Gains | None, Any, Any]:
    """The point-mass defaults of :func:`simulate`: ``(gains, target, start)``.

    Start: the plant's ``[start]`` when it has one. Thesis set-up (:func:`thesis_setup`):
    gains and target left to the thesis' (None). Otherwise the gains of
    :func:`~cableid.simulation.controllers.default_gains` (the model's mass) and the target of
    :func:`~cableid.simulation.trajectories.default_target` (without a trajectory).
    """
    if start is None and trajectory is None and plant.start is not None:
        start = plant.start_position
    if gains is None or (target is None and trajectory is None):
        thesis = thesis_setup(plant)
        if gains is None and not thesis:
            from cableid.simulation.controllers import default_gains

            gains = default_gains(robot.mass)
        if target is None and trajectory is None and not thesis:
            target = default_target(plant, None if start is None else
                                    np.asarray(start, dtype=float))
    return gains, target, start


def thesis_setup(plant: Robot) -> bool:
    """Whether the thesis' ch. 4 set-up applies to ``plant``: a planar point mass without
    gravity whose workspace holds the thesis' target (6, -10) (its 3- and 4-cable robots).

    Then the defaults are the thesis' (Table 4.1 gains, target (6, -10)); otherwise they fit
    the robot (:func:`~cableid.simulation.controllers.default_gains`,
    :func:`~cableid.simulation.trajectories.default_target`).
    """
    if plant.is_rigid or plant.dimension != 2 or np.any(np.asarray(plant.gravity) != 0):
        return False
    from cableid.model.workspace import feasible_points

    return bool(feasible_points(plant, np.array([THESIS_TARGET]))[0])


@contextlib.contextmanager
def _compile_progress(dispatcher: Any, args: tuple[Any, ...], kernel: str,
                      progress: bool) -> Iterator[None]:
    """Around the first call of a kernel: when ``progress`` and numba will compile it, write
    :data:`COMPILE_NOTICE` with the kernel's measured estimate, a line with the elapsed time
    every :data:`PROGRESS_EVERY` s, and the time taken at the end (stderr)."""
    if not progress or not K.needs_compiling(dispatcher, args):
        yield
        return
    estimate = COMPILE_SECONDS[kernel]
    sys.stderr.write(COMPILE_NOTICE.format(estimate=estimate))
    sys.stderr.flush()
    done = threading.Event()
    t0 = time.perf_counter()

    def tick() -> None:
        while not done.wait(PROGRESS_EVERY):
            sys.stderr.write(f"cableid: compiling... {time.perf_counter() - t0:.0f} s of "
                             f"about {estimate:.0f} s\n")
            sys.stderr.flush()

    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    try:
        yield
    finally:
        done.set()
        ticker.join()
        sys.stderr.write(f"cableid: compiled in {time.perf_counter() - t0:.0f} s\n")
        sys.stderr.flush()


def _integrate(s: _Setup, integrator: str, rtol: float, progress: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    T = np.arange(s.nsteps + 1) * s.dt
    if integrator == "rk4":
        call = (s.X0, s.nsteps, s.dt, *s.args)
        with _compile_progress(K.run_rk4, call, "rk4", progress):
            Xs, As = K.run_rk4(*call)
        return T, Xs, As
    # scipy's RK45 algorithm (solve_ivp(method="RK45", t_eval=T, rtol, atol=rtol/100)),
    # compiled around the kernel instead of calling it from Python per evaluation
    call = (s.X0, T, rtol, rtol * 1e-2, s.dt, *s.args)
    with _compile_progress(K.run_dopri, call, "dopri", progress):
        Xs, status = K.run_dopri(*call)
    if status != 0:
        raise SimulationError("Dormand-Prince integration failed: required step size is less "
                              "than spacing between numbers")
    As = K.eval_alg(T, Xs, s.dt, *s.args)
    return T, Xs, As


def simulate(plant: Robot | str | os.PathLike[str], robot: Robot | str | os.PathLike[str], *,
             controller: str = "pid", estimator: str | None = "rls",
             target: Sequence[float] | np.ndarray | None = None, duration: float = 40.0,
             dt: float = 1e-3,
             friction: FrictionModel | Sequence[FrictionModel | None] | str | None = None,
             compensation: bool = False, friction_estimation: bool | None = None,
             trajectory: str | TrajectoryFn | Trajectory | None = None,
             sensors: SensorNoise | None = None, seed: int = 0, gains: Gains | None = None,
             adaptation: Adaptation | None = None,
             start: Sequence[float] | np.ndarray | None = None,
             capstan: Capstan | Sequence[Capstan | None] | None = None,
             integrator: str = "rk4", rtol: float = 1e-6,
             progress: bool = False, start_orientation: Any = None,
             target_orientation: Any = None) -> SimulationResult:
    """Simulate the closed loop: ``plant`` is integrated, ``robot`` is what the controller knows.

    Writes nothing and prints nothing (unless ``progress``).

    Parameters
    ----------
    plant, robot : Robot or path
        The truth and the model the controller believes (as ``cableid simulate --plant`` and
        ``--robot``); robot files are read. Same dimension and cable names (the model's cable
        order may differ).
    controller : {"pid", "pda", "smsata", "ba"}
    estimator : {"rls", "gradient", "kalman", "none"}
        Online anchor estimator of the adaptive controllers (ignored for ``pid``).
    target : sequence of d floats, optional
        Set point [m]; default :data:`THESIS_TARGET` (6, -10) (thesis ch. 4) when
        :func:`thesis_setup` holds, else
        :func:`~cableid.simulation.trajectories.default_target` (inside the plant's
        wrench-feasible workspace, a tenth of its smallest extent from the start). Ignored
        when ``trajectory`` is given.
    duration, dt : float
        Simulated time and step (RK4 step; output grid for Dormand-Prince) [s].
    friction : friction model, list of models (one per cable), "none" or None
        Plant winch friction; None uses the plant robot file's ``friction`` tables.
    compensation : bool
        Subtract the estimated friction ``f^(l_dot)`` from the command (thesis ch. 5); the
        initial estimates are the model's friction tables (zero where it has none).
    friction_estimation : bool, optional
        Run the friction RLS online (default: on when compensating).
    trajectory : Trajectory or {"excitation", "multisine", "stopgo"}, optional
        Reference to track instead of the set point (a name is sized to the plant, see
        :func:`~cableid.simulation.trajectories.named_trajectory`); the start is its initial
        point.
    sensors : SensorNoise, optional
        Logged-stream and feedback noise; default :meth:`SensorNoise.clean` (small noise,
        ideal feedback).
    seed : int
        Seed of every random draw.
    gains : Gains, optional
        Thesis Table 4.1 gains when :func:`thesis_setup` holds, else
        :func:`~cableid.simulation.controllers.default_gains` of the model's mass (and
        inertia): a critically damped loop at 6 rad/s (about 1 Hz).
    adaptation : Adaptation, optional
        Estimator hyper-parameters.
    start : sequence of d floats, optional
        Initial position [m] (default the plant's ``[start]``, the origin without one, or the
        trajectory's start).
    capstan : Capstan or list, optional
        Pulley friction (thesis eq. 5.6).
    integrator : {"rk4", "dopri"}
        Fixed-step RK4 (thesis ch. 4) or Dormand-Prince RK45 (thesis ch. 5; scipy's RK45
        algorithm, compiled).
    rtol : float
        Relative tolerance of Dormand-Prince.
    progress : bool
        Say on stderr when the closed loop is about to be compiled (first use only, about a
        minute; numba caches it).
    start_orientation, target_orientation : quaternion [x, y, z, w] or yaw [rad], optional
        Rigid platforms: the initial orientation (default the plant's ``[start]``) and the
        orientation the controller holds (default the initial one).

    Rigid platforms (``plant.is_rigid``; the model must be rigid too) run the Newton-Euler
    plant of :mod:`cableid.simulation._rigid_kernel` under PID on position and orientation
    (SO(3) error); gains default to :func:`~cableid.simulation.controllers.default_gains` of
    the model's mass and inertia, the start to the plant's ``[start]`` pose and the target to
    :func:`~cableid.simulation.trajectories.default_target`. SMSatA, BA, the Kalman estimator,
    friction compensation and Dormand-Prince are refused for them (a clear error).

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationInputError
        On inconsistent plant/robot, unknown estimator, bad target, duration or trajectory.
    ControllerError
        On an unknown controller or invalid gains.
    SimulationError
        When Dormand-Prince cannot continue.
    """
    plant = as_robot(plant, "plant")
    robot = as_robot(robot, "robot")
    ctrl = check_controller(controller)
    est = check_estimator(estimator, ctrl)
    sens = SensorNoise.clean() if sensors is None else sensors
    if plant.is_rigid:
        return _simulate_rigid(
            plant, robot, ctrl, est, sens, progress, target=target, duration=duration,
            dt=dt, friction=friction, compensation=compensation, trajectory=trajectory,
            seed=seed, gains=gains, adaptation=adaptation, start=start, capstan=capstan,
            integrator=integrator, start_orientation=start_orientation,
            target_orientation=target_orientation)
    if robot.is_rigid:
        raise SimulationInputError(
            f"the model {robot.name!r} has a rigid platform but the plant {plant.name!r} is a "
            "point mass; simulate a rigid plant, or use the model's as_point_mass()")
    gains, target, start = resolve_defaults(plant, robot, gains, target, trajectory, start)
    s = _setup(plant, robot, ctrl, est, target=target, duration=duration, dt=dt,
               friction=friction, compensation=compensation,
               friction_estimation=friction_estimation, trajectory=trajectory, sensors=sens,
               seed=seed, gains=gains, adaptation=adaptation, start=start, capstan=capstan,
               integrator=integrator)
    t0 = time.perf_counter()
    T, Xs, As = _integrate(s, integrator, rtol, progress)
    wall = time.perf_counter() - t0
    lay = s.layout
    info = dict(s.info, wall_time_s=wall)
    return SimulationResult(
        t=T, p=Xs[:, lay.p], v=Xs[:, lay.v], a=As[:, lay.acceleration], p_des=As[:, lay.p_des],
        command=As[:, lay.command], tension=As[:, lay.tension], friction=As[:, lay.friction],
        length=As[:, lay.length], length_rate=As[:, lay.length_rate],
        anchors=Xs[:, lay.anchors].reshape(-1, lay.n, lay.d),
        friction_theta=Xs[:, lay.friction_theta].reshape(-1, lay.n, 5),
        slack=As[:, lay.slack].astype(np.int64), saturated=As[:, lay.saturated].astype(np.int64),
        plant=plant, robot=s.robot, controller=ctrl, estimator=est,
        integrator=integrator, gains=s.gains, sensors=sens, seed=seed, info=info)


def warm_up(*, integrator: str = "rk4", progress: bool = False) -> None:
    """Compile the closed loop now (or load it from numba's cache): a one-step run.

    For callers about to run many simulations in parallel processes (``make demo``): they then
    load the compiled kernel instead of all compiling it at once. ``progress`` as in
    :func:`simulate`.
    """
    cables = tuple(Cable(name=f"c{i + 1}", anchor=np.array(a), tension_min=10.0,
                         tension_max=1000.0)
                   for i, a in enumerate(([-1.0, -1.0], [1.0, -1.0], [0.0, 1.0])))
    robot = Robot(name="warm-up", dimension=2, mass=1.0, gravity=np.zeros(2), cables=cables)
    simulate(robot, robot, target=(0.0, 0.0), duration=1e-3, integrator=integrator,
             progress=progress)


__all__ = [
    "COMPILE_NOTICE",
    "COMPILE_SECONDS",
    "PROGRESS_EVERY",
    "ESTIMATORS",
    "INTEGRATORS",
    "THESIS_TARGET",
    "Adaptation",
    "SimulationResult",
    "as_robot",
    "check_estimator",
    "match_cables",
    "resolve_defaults",
    "simulate",
    "thesis_setup",
    "warm_up",
]
