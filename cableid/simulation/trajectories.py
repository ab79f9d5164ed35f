"""Reference trajectories of every simulated run: the closed loop and the synthetic logging runs.

- :class:`SetPoint` — regulation to a fixed target (thesis ch. 4: origin to (6, -10));
- :class:`Excitation` — the thesis' persistently exciting spiral, eq. 3.38,
  ``p = Omega + d w0 t (cos w1 t, sin w1 t)`` (its radius grows without bound);
- :class:`Spiral` — a spiral whose radius breathes in and out, a bounded eq. 3.38 (the
  synthetic runs' ``"excitation"``);
- :class:`MultiSine` — sines around a centre, plain or faded in by a quintic ramp;
- :class:`StopGo` — quintic moves between way-points with dwells (stop-and-go routine);
- :class:`FunctionTrajectory` — positions given as a function of time (synthetic runs only).

Each gives ``(p_d, v_d, a_d)`` at any times (:meth:`~Trajectory.evaluate`, pure vectorised
numpy) and its compiled form for the simulator kernel (:meth:`~Trajectory.kernel_params`); a
test checks that both agree. :func:`named_trajectory` sizes the named ones (``"excitation"``,
``"multisine"``, ``"stopgo"``) to a robot's workspace, :func:`as_trajectory` turns a name, a
function or a trajectory into a trajectory.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cableid.errors import SimulationInputError
from cableid.model.robot import Robot

# kinds of the compiled kernel (cableid.simulation._kernel dispatches on them)
TR_SETPOINT, TR_EXCITATION, TR_MULTISINE, TR_STOPGO, TR_SPIRAL = 0, 1, 2, 3, 4

NAMES = ("excitation", "multisine", "stopgo")
"""Trajectories :func:`named_trajectory` sizes to a robot."""

TrajectoryFn = Callable[[np.ndarray], np.ndarray]
"""A trajectory given as a function of time ``t`` (N,) [s] returning positions (N, d) [m]."""

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


def _vec(x: object, name: str) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SimulationInputError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _positive(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or value <= 0:
        raise SimulationInputError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _times(t: Any) -> np.ndarray:
    return np.atleast_1d(np.asarray(t, dtype=float))


class Trajectory(ABC):
    """Base of the reference trajectories."""

    @abstractmethod
    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        """Desired position [m], velocity [m/s], acceleration [m/s^2] at times ``t`` (N,) [s],
        each (N, d)."""

    @abstractmethod
    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        """``(kind, float params, way-points (K, d))`` for the compiled kernel."""

    def start(self, d: int) -> np.ndarray:
        """Desired position at t = 0 [m], shape (d,)."""
        p, _, _ = self.evaluate(np.zeros(1), d)
        return p[0]


@dataclass(frozen=True)
class SetPoint(Trajectory):
    """Constant target ``p_d`` [m] (a step at t = 0; the thesis' regulation task)."""

    target: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", _vec(self.target, "target"))

    def _check(self, d: int) -> None:
        if self.target.shape != (d,):
            raise SimulationInputError(
                f"target has {self.target.size} components, expected {d} (dimension = {d})")

    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        self._check(d)
        t = _times(t)
        p = np.array(np.broadcast_to(self.target, (t.size, d)))
        return p, np.zeros_like(p), np.zeros_like(p)

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        self._check(d)
        return TR_SETPOINT, np.array(self.target, dtype=float), np.zeros((1, d))


@dataclass(frozen=True)
class Excitation(Trajectory):
    """Thesis eq. 3.38 spiral; defaults are Table 3.1 (fully constrained robot).

    ``p_x = Omega_1 + d w0 t cos(w1 t)``, ``p_y = Omega_2 + d w0 t sin(w1 t)`` (``z`` fixed).
    The redundant robot's values are ``w0 = 10, d = 0.03``.
    """

    omega1: float = 0.83
    omega2: float = -4.33
    w0: float = 9.0
    w1: float = math.pi
    d: float = 0.024
    z: float = 0.0

    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        t = _times(t)
        c, w = self.d * self.w0, self.w1
        cw, sw = np.cos(w * t), np.sin(w * t)
        p = np.zeros((t.size, d))
        v = np.zeros_like(p)
        a = np.zeros_like(p)
        p[:, 0] = self.omega1 + c * t * cw
        p[:, 1] = self.omega2 + c * t * sw
        v[:, 0] = c * cw - c * t * w * sw
        v[:, 1] = c * sw + c * t * w * cw
        a[:, 0] = -2.0 * c * w * sw - c * t * w * w * cw
        a[:, 1] = 2.0 * c * w * cw - c * t * w * w * sw
        if d == 3:
            p[:, 2] = self.z
        return p, v, a

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        tp = np.array([self.omega1, self.omega2, self.d * self.w0, self.w1, self.z])
        return TR_EXCITATION, tp, np.zeros((1, d))


@dataclass(frozen=True)
class Spiral(Trajectory):
    """A spiral that breathes in and out: a bounded version of thesis eq. 3.38.

    ``p = c + r(t) (cos w t, sin w t)`` with ``r(t) = R (0.15 + 0.85 (1 - cos(2 pi t / T)) / 2)``;
    in 3-D the height oscillates, ``p_z = c_z + h sin(w_z t)``.

    Attributes
    ----------
    centre : ndarray, shape (d,)
        Centre [m].
    radius : float
        Largest radius R [m].
    omega : float
        Angular rate w [rad/s].
    period : float
        Breathing period T [s].
    height, omega_z : float
        Amplitude [m] and angular frequency [rad/s] of the height (3-D only).
    """

    centre: np.ndarray
    radius: float
    omega: float
    period: float
    height: float = 0.0
    omega_z: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vec(self.centre, "centre"))
        for name in ("radius", "omega", "period"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        for name in ("height", "omega_z"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise SimulationInputError(f"{name} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))

    def _check(self, d: int) -> None:
        if self.centre.shape != (d,):
            raise SimulationInputError(f"centre must have {d} components, got {self.centre.size}")

    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        self._check(d)
        t = _times(t)
        w = np.float64(self.omega)
        ws = 2 * np.pi / np.float64(self.period)
        s = 0.15 + 0.85 * 0.5 * (1 - np.cos(ws * t))
        ds = 0.85 * 0.5 * ws * np.sin(ws * t)
        dds = 0.85 * 0.5 * ws**2 * np.cos(ws * t)
        c, sn = np.cos(w * t), np.sin(w * t)
        r, dr, ddr = self.radius * s, self.radius * ds, self.radius * dds
        p = [r * c, r * sn]
        v = [dr * c - r * w * sn, dr * sn + r * w * c]
        a = [ddr * c - 2 * dr * w * sn - r * w**2 * c, ddr * sn + 2 * dr * w * c - r * w**2 * sn]
        if d == 3:
            hz, wz = self.height, np.float64(self.omega_z)
            p.append(hz * np.sin(wz * t))
            v.append(hz * wz * np.cos(wz * t))
            a.append(-hz * wz**2 * np.sin(wz * t))
        return np.stack(p, -1) + self.centre, np.stack(v, -1), np.stack(a, -1)

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        self._check(d)
        tp = np.array([self.radius, self.omega, 2 * np.pi / self.period, self.height,
                       self.omega_z, *self.centre])
        return TR_SPIRAL, tp, np.zeros((1, d))


@dataclass(frozen=True)
class MultiSine(Trajectory):
    """Sines around a centre, faded in by a quintic ramp or plain.

    With a ramp, ``p = c + r(t) sum_k A_k (sin(w_k t + phi_k) - sin phi_k)``, ``r`` rising
    from 0 to 1 over ``ramp`` seconds: the reference starts at the centre, at rest. Without
    (``ramp=None``), ``p = c + sum_k A_k sin(w_k t + phi_k)`` from t = 0 (a stationary
    multi-sine, what identification runs use).

    Attributes
    ----------
    centre : ndarray, shape (d,)
        Centre [m].
    amplitudes : ndarray, shape (K, d)
        Amplitudes [m] per frequency and axis.
    omegas : ndarray, shape (K,)
        Angular frequencies [rad/s].
    phases : ndarray, shape (K, d), optional
        Phases [rad] (default zero).
    ramp : float or None
        Fade-in time [s], or None for none.
    """

    centre: np.ndarray
    amplitudes: np.ndarray
    omegas: np.ndarray
    phases: np.ndarray | None = None
    ramp: float | None = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vec(self.centre, "centre"))
        amps = _vec(np.atleast_2d(self.amplitudes), "amplitudes")
        om = _vec(np.atleast_1d(self.omegas), "omegas")
        if amps.shape[0] != om.shape[0] or amps.shape[1] != self.centre.shape[0]:
            raise SimulationInputError(
                f"amplitudes must have shape (K, d) = ({om.shape[0]}, {self.centre.shape[0]}),"
                f" got {amps.shape}")
        ph = np.zeros_like(amps) if self.phases is None else _vec(self.phases, "phases")
        if ph.shape != amps.shape:
            raise SimulationInputError(f"phases must have shape {amps.shape}, got {ph.shape}")
        if self.ramp is not None:
            object.__setattr__(self, "ramp", _positive(self.ramp, "ramp"))
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "omegas", om)
        object.__setattr__(self, "phases", ph)

    @classmethod
    def default(cls, centre: np.ndarray, radius: float = 2.0, seed: int = 0) -> MultiSine:
        """Three incommensurate frequencies per axis, peak excursion about ``radius`` [m]."""
        rng = np.random.default_rng(seed)
        centre = np.asarray(centre, dtype=float)
        d = centre.shape[0]
        om = np.array([0.31, 0.73, 1.37]) * 2 * math.pi / 2.0
        amps = radius / 3.0 * rng.uniform(0.6, 1.0, size=(3, d))
        return cls(centre, amps, om, rng.uniform(0, 2 * math.pi, size=(3, d)))

    def _check(self, d: int) -> None:
        if self.centre.shape != (d,):
            raise SimulationInputError(f"centre must have {d} components, got {self.centre.size}")

    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        self._check(d)
        t = _times(t)
        assert self.phases is not None  # noqa: S101 - set in __post_init__
        s0 = np.zeros((t.size, d))
        s1 = np.zeros_like(s0)
        s2 = np.zeros_like(s0)
        shifted = self.ramp is not None
        for k, w in enumerate(self.omegas):
            for j in range(d):
                amp, ph = self.amplitudes[k, j], self.phases[k, j]
                if amp == 0.0:
                    continue
                sv = np.sin(w * t + ph)
                s0[:, j] += amp * (sv - math.sin(ph)) if shifted else amp * sv
                s1[:, j] += amp * w * np.cos(w * t + ph)
                s2[:, j] -= amp * w**2 * sv
        if self.ramp is None:
            return s0 + self.centre, s1, s2
        x = np.clip(t / self.ramp, 0.0, 1.0)[:, None]
        m0 = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        m1 = np.where(x < 1.0, 30.0 * x * x * (1.0 - x) ** 2 / self.ramp, 0.0)
        m2 = np.where(x < 1.0, 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / self.ramp**2, 0.0)
        return (self.centre + m0 * s0, m1 * s0 + m0 * s1, m2 * s0 + 2.0 * m1 * s1 + m0 * s2)

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        self._check(d)
        assert self.phases is not None  # noqa: S101 - set in __post_init__
        rows = [np.concatenate([[w], a, p]) for w, a, p in
                zip(self.omegas, self.amplitudes, self.phases, strict=True)]
        ramp = 0.0 if self.ramp is None else self.ramp  # 0: no fade-in, no shift
        tp = np.concatenate([[ramp, len(rows)], self.centre, *rows])
        return TR_MULTISINE, tp, np.zeros((1, d))


@dataclass(frozen=True)
class StopGo(Trajectory):
    """Quintic point-to-point moves through ``waypoints`` (K, d) [m], each ``move`` s long,
    with ``dwell`` s at rest after each (stop-and-go routine); before t = 0 and after the last
    move the reference rests at the first and last way-point."""

    waypoints: np.ndarray
    move: float = 3.0
    dwell: float = 1.0

    def __post_init__(self) -> None:
        wp = _vec(np.atleast_2d(self.waypoints), "waypoints")
        if wp.shape[0] < 1:
            raise SimulationInputError("StopGo needs at least one way-point")
        if not (self.move > 0 and self.dwell >= 0):
            raise SimulationInputError(f"move must be > 0 and dwell >= 0, got {self.move}, "
                                       f"{self.dwell}")
        object.__setattr__(self, "waypoints", wp)
        object.__setattr__(self, "move", float(self.move))
        object.__setattr__(self, "dwell", float(self.dwell))

    def _check(self, d: int) -> None:
        if self.waypoints.shape[1] != d:
            raise SimulationInputError(f"waypoints must have {d} columns, got "
                                       f"{self.waypoints.shape[1]}")

    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        self._check(d)
        t = np.maximum(_times(t), 0.0)
        wp, move = self.waypoints, self.move
        nw = wp.shape[0]
        period = move + self.dwell
        seg = (t // period).astype(np.int64)
        if nw == 1:
            p = np.array(np.broadcast_to(wp[0], (t.size, d)))
            return p, np.zeros_like(p), np.zeros_like(p)
        done = seg >= nw - 1
        k = np.minimum(seg, nw - 2)
        tau = t - k * period
        moving = (~done) & (tau < move)
        x = np.clip(tau / move, 0.0, 1.0)[:, None]
        s0 = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
        s1 = 30.0 * x * x * (1.0 - x) * (1.0 - x) / move
        s2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (move * move)
        dp = wp[k + 1] - wp[k]
        p = np.where(moving[:, None], wp[k] + s0 * dp, wp[k + 1])
        v = np.where(moving[:, None], s1 * dp, 0.0)
        a = np.where(moving[:, None], s2 * dp, 0.0)
        return p, v, a

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        self._check(d)
        return TR_STOPGO, np.array([self.move, self.dwell]), np.array(self.waypoints)

    @property
    def duration(self) -> float:
        """Time to visit every way-point [s]."""
        return (self.waypoints.shape[0] - 1) * (self.move + self.dwell)


@dataclass(frozen=True)
class FunctionTrajectory(Trajectory):
    """Positions given by a function ``fn(t (N,)) -> (N, d)`` [m]; velocity and acceleration
    by 4th-order central differences (step ``h`` [s]). Synthetic runs only: the compiled closed
    loop cannot call Python."""

    fn: TrajectoryFn
    h: float = 1e-3

    def evaluate(self, t: np.ndarray, d: int) -> Triple:
        t = _times(t)
        h = self.h
        pts = [np.asarray(self.fn(t + k * h), dtype=float).reshape(t.size, d)
               for k in (-2, -1, 0, 1, 2)]
        v = (pts[0] - 8 * pts[1] + 8 * pts[3] - pts[4]) / (12 * h)
        a = (-pts[0] + 16 * pts[1] - 30 * pts[2] + 16 * pts[3] - pts[4]) / (12 * h**2)
        return pts[2], v, a

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        raise SimulationInputError(
            "a trajectory given as a function runs in synthetic runs only; the closed loop "
            "needs a SetPoint, Excitation, Spiral, MultiSine or StopGo")


# -- trajectories sized to a robot ------------------------------------------------------------
def workspace_centre(robot: Robot) -> np.ndarray:
    """Centroid of the anchors [m], shape (d,) (thesis Table 3.1 uses it as Omega)."""
    return robot.anchors.mean(axis=0)


def workspace_radius(robot: Robot) -> float:
    """A radius [m] around :func:`workspace_centre` used to size trajectories.

    The smallest distance from the centre to an anchor, scaled by 0.2.
    """
    c = workspace_centre(robot)
    return 0.2 * float(np.min(np.linalg.norm(robot.anchors - c, axis=1)))


def default_target(robot: Robot, start: np.ndarray | None = None,
                   distance: float | None = None) -> np.ndarray:
    """A set point inside the robot's static wrench-feasible workspace, away from the start.

    ``distance`` [m] defaults to a tenth of the anchors' smallest bounding-box extent (0.3 m
    on the 4 x 3 x 3 m spatial robot, 0.2 m on a 3 x 2 m frame). The candidates are
    ``start + distance * u`` along the diagonals, then the axes (``u`` unit vectors); the first
    that is wrench-feasible (rigid platforms: at the start orientation; an under-constrained
    one, fewer cables than degrees of freedom: its point-mass model) is returned; if none
    is, the same at half, then a quarter of the distance; finally the start itself.

    Parameters
    ----------
    robot : Robot
        The plant (the truth).
    start : ndarray, shape (d,), optional
        Start position [m] (default the robot's ``start_position``).
    distance : float, optional
        Distance [m] from the start.

    Returns
    -------
    ndarray, shape (d,)
    """
    import itertools

    d = robot.dimension
    p0 = robot.start_position if start is None else np.asarray(start, dtype=float)
    a = robot.anchors
    if distance is None:
        distance = 0.1 * float(np.min(a.max(axis=0) - a.min(axis=0)))
    diag = np.array(list(itertools.product((1.0, -1.0), repeat=d))) / math.sqrt(d)
    axes = np.concatenate([np.eye(d), -np.eye(d)])
    dirs = np.concatenate([diag, axes])
    for scale in (1.0, 0.5, 0.25):
        cand = p0 + scale * distance * dirs
        ok = held_at_rest(robot, cand)
        if np.any(ok):
            return cand[int(np.argmax(ok))]
    return np.array(p0, dtype=float)


def held_at_rest(robot: Robot, points: np.ndarray) -> np.ndarray:
    """Whether the robot's cables hold the platform at rest at positions (M, d), (M,) bool:
    :func:`cableid.model.workspace.feasible_points` (rigid platforms at the start orientation;
    an under-constrained one, fewer cables than degrees of freedom, through its point-mass
    model)."""
    from cableid.model.workspace import feasible_points

    check = robot.as_point_mass() if robot.is_rigid and robot.n_cables < robot.dof else robot
    return feasible_points(check, np.atleast_2d(np.asarray(points, dtype=float)))


_RATIOS = np.array([1.0, 1.618034, 2.414214, 0.707107, 1.324718, 3.141593, 0.866025, 2.236068,
                    1.189207])


def named_trajectory(name: str, robot: Robot, *, duration: float, radius: float | None = None,
                     accel: float = 1.5, seed: int = 0) -> Trajectory:
    """A named trajectory sized to ``robot``'s workspace.

    Parameters
    ----------
    name : {"excitation", "multisine", "stopgo"}
        ``"excitation"``: a :class:`Spiral` with angular rate ``sqrt(accel / radius)`` that
        breathes once per about 30 s; ``"multisine"``: three plain sines per axis with
        incommensurate frequencies and random phases; ``"stopgo"``: minimum-jerk moves between
        random way-points within ``radius``, each followed by a 1 s dwell.
    robot : Robot
        Sets the dimension and the workspace (centre :func:`workspace_centre`).
    duration : float
        Run length [s] (sets the breathing period and the number of stop-go moves).
    radius : float, optional
        Size of the motion [m]; default :func:`workspace_radius`.
    accel : float
        Typical acceleration [m/s^2] (sets the speed).
    seed : int
        Seed of the random phases / way-points.

    Raises
    ------
    SimulationInputError
        On an unknown name or a non-positive size, acceleration or duration.
    """
    if name not in NAMES:
        raise SimulationInputError(
            f"trajectory must be one of {', '.join(map(repr, NAMES))}, a Trajectory or a "
            f"callable, got {name!r}")
    R = workspace_radius(robot) if radius is None else _positive(radius, "radius")
    _positive(accel, "accel")
    _positive(duration, "duration")
    c = workspace_centre(robot)
    d = robot.dimension
    rng = np.random.default_rng([seed, 7])
    if name == "excitation":
        w = np.sqrt(accel / R)
        period = max(duration / max(1.0, np.round(duration / 30.0)), 1e-9)
        three = d == 3
        return Spiral(c, R, float(w), float(period), height=0.6 * R if three else 0.0,
                      omega_z=float(w * (np.sqrt(5) - 1) / 2) if three else 0.0)
    if name == "multisine":
        w0 = np.sqrt(accel / R)
        amps = np.zeros((3 * d, d))
        om = np.zeros(3 * d)
        ph = np.zeros((3 * d, d))
        for j in range(d):
            for k in range(3):
                q = 3 * j + k
                om[q] = w0 * _RATIOS[q] / 2.0
                amps[q, j] = R / 3.0 / max(1.0, _RATIOS[q] / 2.0) ** 2
                ph[q, j] = rng.uniform(0, 2 * np.pi)
        return MultiSine(c, amps, om, ph, ramp=None)
    move = max(2.0, 2.5 * np.sqrt(R / accel))
    dwell = 1.0
    n_seg = int(np.ceil(duration / (move + dwell))) + 2
    pts = rng.uniform(-1, 1, size=(n_seg + 1, d))
    pts = R * pts / np.maximum(1.0, np.linalg.norm(pts, axis=1, keepdims=True))
    pts[0] = 0.0
    return StopGo(pts + c, move=float(move), dwell=dwell)


def as_trajectory(trajectory: str | TrajectoryFn | Trajectory, robot: Robot, *,
                  duration: float, radius: float | None = None, accel: float = 1.5,
                  seed: int = 0) -> Trajectory:
    """``trajectory`` itself, the :func:`named_trajectory` of that name, or a
    :class:`FunctionTrajectory` of a callable (other arguments as :func:`named_trajectory`)."""
    if isinstance(trajectory, Trajectory):
        return trajectory
    if isinstance(trajectory, str):
        return named_trajectory(trajectory, robot, duration=duration, radius=radius,
                                accel=accel, seed=seed)
    if callable(trajectory):
        return FunctionTrajectory(trajectory)
    raise SimulationInputError(
        f"trajectory must be one of {', '.join(map(repr, NAMES))}, a Trajectory or a callable, "
        f"got {trajectory!r}")


__all__ = [
    "NAMES",
    "Excitation",
    "FunctionTrajectory",
    "MultiSine",
    "SetPoint",
    "Spiral",
    "StopGo",
    "Trajectory",
    "TrajectoryFn",
    "as_trajectory",
    "default_target",
    "held_at_rest",
    "named_trajectory",
    "workspace_centre",
    "workspace_radius",
]
