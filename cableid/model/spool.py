"""Spools and drums: from an encoder's motor rotation to the cable length it pays out.

Model (the level-wound spool of Hangprinter's calibration, derived here from volume
conservation; ``radius`` is the effective winding radius when the encoder reads zero)::

    drum angle      phi = direction * theta / gear_ratio    [rad], > 0 while paying out
                    (theta: the encoder's rotation [rad];
                    counts: theta = 2 pi counts / counts_per_rev)
    wound line      r(phi)^2 = radius^2 - buildup * payout   (the line's cross-section fills the
                    spool: buildup = d(r^2)/d(line wound) [m] = line area / (pi * spool width))
    payout          d payout = r d phi  =>  r(phi) = radius - buildup * phi / 2,
                    payout(phi) = radius * phi - buildup * phi^2 / 4
    inverse         phi(payout) = 2 payout / (radius + sqrt(radius^2 - buildup * payout))
    cable length    encoder length = payout / line_count     (a block of line_count lines
                    between the anchor and the platform: the line pays out line_count times the
                    platform-side length change)

``buildup = 0`` is a drum (single layer, constant radius): ``payout = radius * phi``. The
radius changes linearly with the angle (a spiral), and the model holds while
``r(phi) > 0`` (``phi < 2 radius / buildup``); beyond, the functions return NaN.

Hangprinter's ``spool_buildup_factor`` (mm, per line) relates as ``buildup = factor *
lines_per_spool / 1000`` (several lines on one spool build up together), its mechanical
advantage is ``line_count`` and its spool-to-motor gearing ``gear_ratio``.

All functions are vectorised: per-cable parameters have shape (n,) and broadcast against
positions of shape (N, n) (or (n,)).
"""

from __future__ import annotations

import numpy as np


def drum_angle(position: np.ndarray, angle_per_unit: np.ndarray) -> np.ndarray:
    """Drum rotation ``phi`` [rad] (> 0 paying out) from encoder positions.

    Parameters
    ----------
    position : ndarray, shape (..., n)
        Encoder readings (rad or counts).
    angle_per_unit : ndarray, shape (n,)
        ``direction / gear_ratio`` (rad encoders) or ``direction * 2 pi / (counts_per_rev *
        gear_ratio)`` (counts): drum radians per encoder unit, see
        :meth:`cableid.model.robot.Spool.angle_per_unit`.
    """
    return np.asarray(position, dtype=float) * np.asarray(angle_per_unit, dtype=float)


def payout(phi: np.ndarray, radius: np.ndarray, buildup: np.ndarray) -> np.ndarray:
    """Line paid out [m] since the encoder's zero: ``radius phi - buildup phi^2 / 4``.

    NaN where the winding radius ``radius - buildup phi / 2`` would not be positive.
    """
    phi = np.asarray(phi, dtype=float)
    radius = np.asarray(radius, dtype=float)
    buildup = np.asarray(buildup, dtype=float)
    out = radius * phi - 0.25 * buildup * phi * phi
    return np.where(radius - 0.5 * buildup * phi > 0, out, np.nan)


def payout_angle(length: np.ndarray, radius: np.ndarray, buildup: np.ndarray) -> np.ndarray:
    """Inverse of :func:`payout`: the drum angle [rad] that pays out ``length`` [m].

    ``2 length / (radius + sqrt(radius^2 - buildup length))`` (no division by ``buildup``, so
    exact for a drum); NaN where more line would be paid out than is wound.
    """
    length = np.asarray(length, dtype=float)
    radius = np.asarray(radius, dtype=float)
    buildup = np.asarray(buildup, dtype=float)
    with np.errstate(invalid="ignore"):
        root = np.sqrt(radius * radius - buildup * length)
    return 2.0 * length / (radius + root)


def winding_radius(phi: np.ndarray, radius: np.ndarray, buildup: np.ndarray) -> np.ndarray:
    """Effective winding radius ``radius - buildup phi / 2`` [m] at drum angle ``phi``."""
    return np.asarray(radius, dtype=float) - 0.5 * np.asarray(buildup, dtype=float) * phi


def d_payout_d_radius(phi: np.ndarray) -> np.ndarray:
    """``d payout / d radius = phi`` [m/m]."""
    return np.asarray(phi, dtype=float)


def d_payout_d_buildup(phi: np.ndarray) -> np.ndarray:
    """``d payout / d buildup = -phi^2 / 4`` [m/m]."""
    phi = np.asarray(phi, dtype=float)
    return -0.25 * phi * phi


def d_payout_d_angle(phi: np.ndarray, radius: np.ndarray, buildup: np.ndarray) -> np.ndarray:
    """``d payout / d phi`` = the winding radius [m/rad]."""
    return winding_radius(phi, radius, buildup)


__all__ = [
    "d_payout_d_angle",
    "d_payout_d_buildup",
    "d_payout_d_radius",
    "drum_angle",
    "payout",
    "payout_angle",
    "winding_radius",
]
