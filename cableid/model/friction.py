"""Winch friction models (thesis ch. 5).

This module holds the static ``stribeck`` model of the contract (thesis eq. 5.10) with its
linear regressor (eq. 5.22-5.23) used by identification. Other models (Coulomb+viscous 5.7,
Dahl 5.11, LuGre 5.12-5.15, capstan 5.6) live beside it for the simulator.

Sign convention: friction opposes winch motion, so it is positive while the cable pays out
(``l_dot > 0``) and negative while it is reeled in; ``measured = commanded + friction``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cableid.errors import FrictionModelError
from cableid.model.robot import StribeckFriction


def stribeck_regressor(
    v: np.ndarray, vs1: float | np.ndarray, vs2: float | np.ndarray, psi: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Regressor of the stribeck model: ``f(v) = phi(v) @ theta`` (thesis eq. 5.23).

    ``theta = [static_neg, coulomb_neg, static_pos, coulomb_pos, viscous]``.

    Parameters
    ----------
    v : ndarray, shape (...,)
        Cable length rate [m/s].
    vs1, vs2, psi : float or ndarray broadcastable to ``v``
        Stribeck velocities and deadband [m/s].

    Returns
    -------
    phi : ndarray, shape (..., 5)
    valid : ndarray of bool, shape (...,)
        False inside the deadband ``|v| < psi`` where the model says nothing.
    """
    v = np.asarray(v, dtype=float)
    av = np.abs(v)
    e1 = np.exp(-av / vs1)
    e2 = 1.0 - np.exp(-av / vs2)
    pos = v >= psi
    neg = v <= -psi
    phi = np.stack(
        [
            np.where(neg, e1, 0.0),
            np.where(neg, e2, 0.0),
            np.where(pos, e1, 0.0),
            np.where(pos, e2, 0.0),
            np.where(pos | neg, v, 0.0),
        ],
        axis=-1,
    )
    return phi, pos | neg


def stribeck_force(friction: StribeckFriction, v: np.ndarray) -> np.ndarray:
    """Friction force [N] of the stribeck model at length rates ``v`` [m/s].

    Inside the deadband the model is undefined; this returns 0 there.
    """
    phi, _ = stribeck_regressor(
        v, friction.stribeck_velocity_1, friction.stribeck_velocity_2, friction.deadband
    )
    return phi @ friction.theta




# ---------------------------------------------------------------------------------------------
# Further models for the simulator's plant (thesis ch. 5.1)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CoulombViscous:
    """Coulomb + viscous friction (thesis eq. 5.7).

    ``f = coulomb_pos + viscous v`` for ``v >= 0``, ``coulomb_neg + viscous v`` for ``v < 0``
    [N]. For simulation the sign switch is regularised: for ``|v| < v_reg`` [m/s] the force is
    the linear interpolation through zero between the values at ``+-v_reg``.
    """

    coulomb_pos: float
    coulomb_neg: float
    viscous: float
    v_reg: float = 1e-3
    model: str = "coulomb_viscous"

    def __post_init__(self) -> None:
        _check_signs(self, pos=("coulomb_pos", "viscous"), neg=("coulomb_neg",))
        if not self.v_reg > 0:
            raise FrictionModelError(f"v_reg must be positive, got {self.v_reg}")

    def force(self, v: np.ndarray) -> np.ndarray:
        """Friction force [N] at length rates ``v`` [m/s], any shape."""
        return coulomb_viscous_force(v, self.coulomb_pos, self.coulomb_neg, self.viscous,
                                     self.v_reg)


@dataclass(frozen=True)
class Dahl:
    """Dahl friction (thesis eq. 5.11): a first-order state ``F`` (the friction force).

    ``dF/dx = sigma |1 - F/Fc sgn v|^i sgn(1 - F/Fc sgn v)`` with ``dx = v dt``.
    ``sigma`` [N/m] is the stiffness at velocity reversal, ``coulomb`` [N] > 0 the Coulomb
    level, ``exponent`` the shape exponent ``i``.
    """

    sigma: float
    coulomb: float
    exponent: float = 1.0
    model: str = "dahl"

    def __post_init__(self) -> None:
        _check_signs(self, pos=("sigma", "coulomb", "exponent"), neg=(), strict=True)

    def rate(self, F: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``dF/dt`` [N/s] for friction states ``F`` [N] at length rates ``v`` [m/s]."""
        return dahl_rate(F, v, self.sigma, self.coulomb, self.exponent)


@dataclass(frozen=True)
class LuGre:
    """LuGre friction (thesis eq. 5.12-5.15), state ``z`` = mean bristle deflection [m].

    ``dz/dt = v - |v| z / g(v)``, ``sigma0 g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2)``,
    ``F = sigma0 z + sigma1 dz/dt + sigma2 v``.
    """

    sigma0: float
    sigma1: float
    sigma2: float
    coulomb: float
    static: float
    stribeck_velocity: float
    model: str = "lugre"

    def __post_init__(self) -> None:
        _check_signs(self, pos=("sigma0", "coulomb", "static", "stribeck_velocity"), neg=(),
                     strict=True)
        _check_signs(self, pos=("sigma1", "sigma2"), neg=())

    def rate_and_force(self, z: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(dz/dt [m/s], F [N])`` for states ``z`` [m] at length rates ``v`` [m/s]."""
        return lugre_rate_force(z, v, self.sigma0, self.sigma1, self.sigma2, self.coulomb,
                                self.static, self.stribeck_velocity)

    def steady_force(self, v: np.ndarray) -> np.ndarray:
        """Steady-state (constant velocity) force [N]: ``sgn(v) sigma0 g(v) + sigma2 v``."""
        v = np.asarray(v, dtype=float)
        g = self.coulomb + (self.static - self.coulomb) * np.exp(
            -((v / self.stribeck_velocity) ** 2))
        return np.sign(v) * g + self.sigma2 * v


@dataclass(frozen=True)
class Capstan:
    """Capstan pulley friction (thesis eq. 5.6): ``tau_2 = tau_1 exp(mu beta)``.

    ``mu`` is the cable-pulley friction coefficient, ``wrap`` [rad] the contact angle. The
    tension grows against the direction of cable motion, so on the platform side it is
    ``tau_winch exp(+mu beta)`` while paying out and ``exp(-mu beta)`` while reeling in.
    """

    mu: float
    wrap: float
    model: str = "capstan"

    def __post_init__(self) -> None:
        _check_signs(self, pos=("mu", "wrap"), neg=())

    def factor(self, v: np.ndarray, v_reg: float = 1e-3) -> np.ndarray:
        """Tension ratio platform/winch at length rates ``v`` [m/s] (smooth through 0)."""
        return capstan_factor(v, self.mu, self.wrap, v_reg)


FrictionModel = StribeckFriction | CoulombViscous | Dahl | LuGre
"""Winch friction models the simulator's plant accepts (one per cable)."""



def _check_signs(obj: object, *, pos: tuple[str, ...], neg: tuple[str, ...],
                 strict: bool = False) -> None:
    for name in pos:
        v = float(getattr(obj, name))
        if not np.isfinite(v) or (v <= 0 if strict else v < 0):
            raise FrictionModelError(
                f"{type(obj).__name__}.{name} must be {'positive' if strict else '>= 0'}, "
                f"got {v}")
    for name in neg:
        v = float(getattr(obj, name))
        if not np.isfinite(v) or v > 0:
            raise FrictionModelError(f"{type(obj).__name__}.{name} must be <= 0, got {v}")


def coulomb_viscous_force(v: np.ndarray, coulomb_pos: float, coulomb_neg: float,
                          viscous: float, v_reg: float = 0.0) -> np.ndarray:
    """Coulomb + viscous friction (thesis eq. 5.7) [N] at length rates ``v`` [m/s].

    With ``v_reg > 0`` the force is linear through zero for ``|v| < v_reg`` (regularised sign).
    """
    v = np.asarray(v, dtype=float)
    f = np.where(v >= 0, coulomb_pos, coulomb_neg) + viscous * v
    if v_reg > 0:
        edge = np.where(v >= 0, coulomb_pos + viscous * v_reg, -(coulomb_neg - viscous * v_reg))
        f = np.where(np.abs(v) < v_reg, edge * v / v_reg, f)
    return f


def stribeck_plant_force(friction: StribeckFriction, v: np.ndarray) -> np.ndarray:
    """Stribeck force (5.10) as the simulator's plant applies it [N].

    Outside the deadband this is :func:`stribeck_force`; inside ``|v| < psi`` (where the
    contract's model says nothing) the force is linear through zero up to the boundary value,
    which keeps the plant continuous at rest.
    """
    v = np.asarray(v, dtype=float)
    psi = friction.deadband
    if psi <= 0:
        return stribeck_force(friction, np.where(v == 0, 0.0, v)) * (v != 0)
    edge = stribeck_force(friction, np.where(v >= 0, psi, -psi))
    return np.where(np.abs(v) < psi, edge * np.abs(v) / psi, stribeck_force(friction, v))


def dahl_rate(F: np.ndarray, v: np.ndarray, sigma: float, coulomb: float,
              exponent: float = 1.0) -> np.ndarray:
    """Dahl model (thesis eq. 5.11): ``dF/dt = sigma |1 - F/Fc sgn v|^i sgn(.) v`` [N/s]."""
    F = np.asarray(F, dtype=float)
    v = np.asarray(v, dtype=float)
    x = 1.0 - F / coulomb * np.sign(v)
    return sigma * np.abs(x) ** exponent * np.sign(x) * v


def lugre_rate_force(z: np.ndarray, v: np.ndarray, sigma0: float, sigma1: float, sigma2: float,
                     coulomb: float, static: float, vs: float) -> tuple[np.ndarray, np.ndarray]:
    """LuGre model (thesis eq. 5.12-5.15): ``(dz/dt [m/s], F [N])``."""
    z = np.asarray(z, dtype=float)
    v = np.asarray(v, dtype=float)
    g = coulomb + (static - coulomb) * np.exp(-((v / vs) ** 2))
    dz = v - np.abs(v) * sigma0 * z / g
    return dz, sigma0 * z + sigma1 * dz + sigma2 * v


def capstan_factor(v: np.ndarray, mu: float, wrap: float, v_reg: float = 1e-3) -> np.ndarray:
    """Capstan ratio (thesis eq. 5.6) ``exp(mu beta s(v))``, ``s`` a sign saturated at v_reg."""
    v = np.asarray(v, dtype=float)
    return np.exp(mu * wrap * np.clip(v / v_reg, -1.0, 1.0))


__all__ = [
    "Capstan",
    "CoulombViscous",
    "Dahl",
    "FrictionModel",
    "FrictionModelError",
    "LuGre",
    "capstan_factor",
    "coulomb_viscous_force",
    "dahl_rate",
    "lugre_rate_force",
    "stribeck_force",
    "stribeck_plant_force",
    "stribeck_regressor",
]
