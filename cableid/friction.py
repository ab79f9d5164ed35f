"""Winch friction models (thesis ch. 5).

This module holds the static ``stribeck`` model of the contract (thesis eq. 5.10) with its
linear regressor (eq. 5.22-5.23) used by identification. Other models (Coulomb+viscous 5.7,
Dahl 5.11, LuGre 5.12-5.15, capstan 5.6) live beside it for the simulator.

Sign convention: friction opposes winch motion, so it is positive while the cable pays out
(``l_dot > 0``) and negative while it is reeled in; ``measured = commanded + friction``.
"""

from __future__ import annotations

import numpy as np

from cableid.robot import StribeckFriction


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


__all__ = ["stribeck_force", "stribeck_regressor"]
