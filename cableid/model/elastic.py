"""Elastic cables: the stretch of a cable of axial stiffness ``EA`` under tension.

The encoder measures unstretched cable, so with ``l0 = encoder length + length_offset`` (the
unstretched length between the cable's fixed point and the attachment) a cable of axial
stiffness ``EA`` [N] (Young's modulus times cross-section; ``k = EA / l0`` [N/m] is the spring
constant) under tension ``T`` [N] has the geometric length::

    l = l0 (1 + T / EA)

``EA = inf`` is a rigid cable. The tension is the force the cable exerts on the platform (with
a block of ``line_count`` lines, all lines together, and ``EA`` the block's effective
stiffness). The model is linear in the compliance ``c = 1 / EA`` (``l = l0 + l0 T c``), which
is how an identification would best parametrise it; the derivatives below are wrt ``EA`` as the
robot file states it.

All functions broadcast (for example ``(N, n)`` lengths and tensions with ``(n,)`` stiffnesses).
"""

from __future__ import annotations

import numpy as np


def stretched_length(unstretched: np.ndarray, tension: np.ndarray,
                     stiffness: np.ndarray) -> np.ndarray:
    """Geometric length ``l0 (1 + T / EA)`` [m]."""
    l0 = np.asarray(unstretched, dtype=float)
    return l0 * (1.0 + np.asarray(tension, dtype=float) / np.asarray(stiffness, dtype=float))


def unstretched_length(geometric: np.ndarray, tension: np.ndarray,
                       stiffness: np.ndarray) -> np.ndarray:
    """Inverse of :func:`stretched_length`: ``l / (1 + T / EA)`` [m]."""
    l_geo = np.asarray(geometric, dtype=float)
    return l_geo / (1.0 + np.asarray(tension, dtype=float) / np.asarray(stiffness, dtype=float))


def elastic_tension(geometric: np.ndarray, unstretched: np.ndarray,
                    stiffness: np.ndarray) -> np.ndarray:
    """Tension [N] of a cable stretched from ``l0`` to ``l``: ``EA (l / l0 - 1)``, 0 when slack.

    The plant of a simulator with elastic cables: the winch sets ``l0``, the platform's pose
    ``l``, and the cable acts as a spring of constant ``EA / l0``.
    """
    l_geo = np.asarray(geometric, dtype=float)
    l0 = np.asarray(unstretched, dtype=float)
    return np.maximum(np.asarray(stiffness, dtype=float) * (l_geo / l0 - 1.0), 0.0)


def d_length_d_unstretched(tension: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """``dl / dl0 = 1 + T / EA`` (also ``dl / d length_offset``)."""
    return 1.0 + np.asarray(tension, dtype=float) / np.asarray(stiffness, dtype=float)


def d_length_d_stiffness(unstretched: np.ndarray, tension: np.ndarray,
                         stiffness: np.ndarray) -> np.ndarray:
    """``dl / dEA = -l0 T / EA^2`` [m/N]."""
    ea = np.asarray(stiffness, dtype=float)
    return -np.asarray(unstretched, dtype=float) * np.asarray(tension, dtype=float) / (ea * ea)


def d_length_d_tension(unstretched: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """``dl / dT = l0 / EA`` [m/N] (the cable's compliance; 0 for a rigid cable)."""
    return np.asarray(unstretched, dtype=float) / np.asarray(stiffness, dtype=float)


__all__ = [
    "d_length_d_stiffness",
    "d_length_d_tension",
    "d_length_d_unstretched",
    "elastic_tension",
    "stretched_length",
    "unstretched_length",
]
