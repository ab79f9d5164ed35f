"""Reference trajectories of the closed-loop simulator.

- :class:`SetPoint` — regulation to a fixed target (thesis ch. 4: origin to (6, -10));
- :class:`Excitation` — the thesis' persistently exciting spiral, eq. 3.38,
  ``p = Omega + d w0 t (cos w1 t, sin w1 t)``;
- :class:`MultiSine` — smooth multi-sine around a centre, faded in by a quintic ramp;
- :class:`StopGo` — quintic moves between way-points with dwells (stop-and-go routine).

Each gives ``(p_d, v_d, a_d)`` at any time (:meth:`evaluate`, vectorised) and its compiled
form for the simulator kernel (:meth:`kernel_params`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cableid.errors import SimulationError
from cableid.simulation import _kernel as K


def _vec(x: object, name: str) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SimulationError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


class Trajectory:
    """Base of the reference trajectories."""

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:  # pragma: no cover
        """``(kind, float params, way-points (K, d))`` for the compiled kernel."""
        raise NotImplementedError

    def start(self, d: int) -> np.ndarray:
        """Desired position at t = 0 [m], shape (d,)."""
        p, _, _ = self.evaluate(np.zeros(1), d)
        return p[0]

    def evaluate(self, t: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired position [m], velocity [m/s], acceleration [m/s^2], each (N, d)."""
        kind, tp, wp = self.kernel_params(d)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return K.traj_many(t, kind, tp, wp, d)


@dataclass(frozen=True)
class SetPoint(Trajectory):
    """Constant target ``p_d`` [m] (a step at t = 0; the thesis' regulation task)."""

    target: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", _vec(self.target, "target"))

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        if self.target.shape != (d,):
            raise SimulationError(
                f"target has {self.target.size} components, expected {d} (dimension = {d})")
        return K.TR_SETPOINT, np.array(self.target, dtype=float), np.zeros((1, d))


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

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        tp = np.array([self.omega1, self.omega2, self.d * self.w0, self.w1, self.z])
        return K.TR_EXCITATION, tp, np.zeros((1, d))


@dataclass(frozen=True)
class MultiSine(Trajectory):
    """``p = c + r(t) sum_k A_k (sin(w_k t + phi_k) - sin phi_k)``, ``r`` a quintic fade-in.

    Attributes
    ----------
    centre : ndarray, shape (d,)
        Centre [m] (and start position).
    amplitudes : ndarray, shape (K, d)
        Amplitudes [m] per frequency and axis.
    omegas : ndarray, shape (K,)
        Angular frequencies [rad/s].
    phases : ndarray, shape (K, d), optional
        Phases [rad] (default zero).
    ramp : float
        Fade-in time [s].
    """

    centre: np.ndarray
    amplitudes: np.ndarray
    omegas: np.ndarray
    phases: np.ndarray | None = None
    ramp: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vec(self.centre, "centre"))
        amps = _vec(np.atleast_2d(self.amplitudes), "amplitudes")
        om = _vec(np.atleast_1d(self.omegas), "omegas")
        if amps.shape[0] != om.shape[0] or amps.shape[1] != self.centre.shape[0]:
            raise SimulationError(
                f"amplitudes must have shape (K, d) = ({om.shape[0]}, {self.centre.shape[0]}),"
                f" got {amps.shape}")
        ph = np.zeros_like(amps) if self.phases is None else _vec(self.phases, "phases")
        if ph.shape != amps.shape:
            raise SimulationError(f"phases must have shape {amps.shape}, got {ph.shape}")
        if not self.ramp > 0:
            raise SimulationError(f"ramp must be positive, got {self.ramp}")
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

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        if self.centre.shape != (d,):
            raise SimulationError(f"centre must have {d} components, got {self.centre.size}")
        phases = np.zeros_like(self.amplitudes) if self.phases is None else self.phases
        rows = [np.concatenate([[w], a, p]) for w, a, p in
                zip(self.omegas, self.amplitudes, phases, strict=True)]
        tp = np.concatenate([[self.ramp, len(rows)], self.centre, *rows])
        return K.TR_MULTISINE, tp, np.zeros((1, d))


@dataclass(frozen=True)
class StopGo(Trajectory):
    """Quintic point-to-point moves through ``waypoints`` (K, d) [m], each ``move`` s long,
    with ``dwell`` s at rest after each (stop-and-go routine)."""

    waypoints: np.ndarray
    move: float = 3.0
    dwell: float = 1.0

    def __post_init__(self) -> None:
        wp = _vec(np.atleast_2d(self.waypoints), "waypoints")
        if wp.shape[0] < 1:
            raise SimulationError("StopGo needs at least one way-point")
        if not (self.move > 0 and self.dwell >= 0):
            raise SimulationError(f"move must be > 0 and dwell >= 0, got {self.move}, "
                                  f"{self.dwell}")
        object.__setattr__(self, "waypoints", wp)

    def kernel_params(self, d: int) -> tuple[int, np.ndarray, np.ndarray]:
        if self.waypoints.shape[1] != d:
            raise SimulationError(f"waypoints must have {d} columns, got "
                                  f"{self.waypoints.shape[1]}")
        return K.TR_STOPGO, np.array([self.move, self.dwell]), np.array(self.waypoints)

    @property
    def duration(self) -> float:
        """Time to visit every way-point [s]."""
        return (self.waypoints.shape[0] - 1) * (self.move + self.dwell)


__all__ = ["Excitation", "MultiSine", "SetPoint", "StopGo", "Trajectory"]
