"""Performance indices of a closed-loop run (thesis eq. 4.112-4.114), vectorised.

The thesis' definitions are partly inconsistent; what cableid computes:

- ``l2_error`` = ``sqrt(int |e|^2 dt)`` (contract). The thesis' eq. 4.112 divides by the
  duration, but its Tables 4.2 / 4.4 print ``sqrt(1/2 int |e|^2 dt)`` (= the mean over the two
  axes, ``sqrt(int mean_j e_j^2 dt)``): the PD / PID values are reproduced within 1-3 % by that
  reading, never by the contract's (for the exact-model PD the closed form gives 22.83 against
  the printed 16.28; see docs/simulation.md). Reported as ``l2_error_thesis``; the divided
  eq. 4.112 as ``l2_error_mean``;
- ``max_error_first_5s`` / ``max_error_last_5s`` = largest ``|e|`` over ``t <= 5`` and over the
  last 5 s (the thesis swapped the labels ``e_l`` / ``e_f``; the first-5-s value is the initial
  error 11.661 m for a step from the origin to (6, -10));
- ``energy`` = actuator work ``sum_i int |tau_i l_dot_i| dt`` [J]. Eq. 4.114,
  ``m int p_dd . p_d dt``, is the change of kinetic energy and is zero for a run that starts
  and ends at rest, so it cannot be the W_k of Tables 4.2/4.4; the variants are reported too:
  ``kinetic_work`` = ``m int |p_dd . p_dot| dt`` and ``net_kinetic_energy`` (eq. 4.114 as
  printed);
- ``tension_min`` / ``tension_max`` = range of the actual cable tensions [N];
- ``final_anchor_error`` = largest ``|a^_i - a_i|`` at the end [m].
"""

from __future__ import annotations

import numpy as np


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if t.size > 1 else 0.0


def l2_error(t: np.ndarray, e: np.ndarray) -> float:
    """``sqrt(int |e|^2 dt)`` [m s^0.5] for errors ``e`` (N, d) at times ``t`` (N,)."""
    return float(np.sqrt(_trapz(np.sum(np.asarray(e) ** 2, axis=-1), np.asarray(t))))


def l2_error_thesis(t: np.ndarray, e: np.ndarray) -> float:
    """``sqrt(1/2 int |e|^2 dt)`` [m s^0.5]: the L2 error as the thesis' tables print it."""
    return l2_error(t, e) / float(np.sqrt(2.0))


def max_error_window(t: np.ndarray, e: np.ndarray, start: float, stop: float) -> float:
    """Largest ``|e|`` [m] over ``start <= t <= stop`` (NaN when no sample falls inside)."""
    t = np.asarray(t)
    m = (t >= start - 1e-9) & (t <= stop + 1e-9)
    return float(np.max(np.linalg.norm(np.asarray(e)[m], axis=-1))) if m.any() else float("nan")


def actuator_work(t: np.ndarray, tension: np.ndarray, rate: np.ndarray) -> float:
    """``sum_i int |tau_i l_dot_i| dt`` [J], tensions and length rates (N, n)."""
    return _trapz(np.sum(np.abs(np.asarray(tension) * np.asarray(rate)), axis=-1), t)


def kinetic_work(t: np.ndarray, mass: float, v: np.ndarray, a: np.ndarray) -> float:
    """``m int |p_dd . p_dot| dt`` [J]."""
    return mass * _trapz(np.abs(np.sum(np.asarray(v) * np.asarray(a), axis=-1)), t)


def net_kinetic_energy(t: np.ndarray, mass: float, v: np.ndarray, a: np.ndarray) -> float:
    """Thesis eq. 4.114 as printed: ``m int p_dd . p_dot dt`` [J] (= change of kinetic energy)."""
    return mass * _trapz(np.sum(np.asarray(v) * np.asarray(a), axis=-1), t)


def summary_metrics(t: np.ndarray, e: np.ndarray, tension: np.ndarray, rate: np.ndarray,
                    mass: float, v: np.ndarray, a: np.ndarray, anchors_final: np.ndarray,
                    anchors_true: np.ndarray) -> dict[str, float]:
    """All indices of a run as a dict with the contract's keys (and a few more)."""
    T = float(t[-1])
    return {
        "l2_error": l2_error(t, e),
        "max_error_first_5s": max_error_window(t, e, 0.0, 5.0),
        "max_error_last_5s": max_error_window(t, e, T - 5.0, T),
        "energy": actuator_work(t, tension, rate),
        "tension_min": float(np.min(tension)),
        "tension_max": float(np.max(tension)),
        "final_anchor_error": float(np.max(np.linalg.norm(
            np.asarray(anchors_final) - np.asarray(anchors_true), axis=-1))),
        "final_error": float(np.linalg.norm(np.asarray(e)[-1])),
        "kinetic_work": kinetic_work(t, mass, v, a),
        "net_kinetic_energy": net_kinetic_energy(t, mass, v, a),
        "l2_error_thesis": l2_error_thesis(t, e),
        "l2_error_mean": l2_error(t, e) / np.sqrt(max(T, 1e-12)),
    }


__all__ = [
    "actuator_work",
    "kinetic_work",
    "l2_error",
    "l2_error_thesis",
    "max_error_window",
    "net_kinetic_energy",
    "summary_metrics",
]
