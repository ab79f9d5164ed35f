"""Position controllers of thesis ch. 4 with internal tensions (and ch. 5 friction compensation).

Four laws, each producing a wrench ``F`` that is mapped to tensions by the pseudo-inverse of
the structure matrix the controller believes, ``tau = A^+ F + tau_0`` (eq. 2.22), and clipped
to the cable bounds:

- ``pid``: ``F = -Kp e - Kv e_dot - Ki int e`` with the inexact ``A~`` and ``tau~_0`` of the
  initial anchors (eq. 4.110-4.111; the thesis prints ``-Ki int -e`` in 4.110 and ``-Ki int e``
  in 4.111, only the latter is stabilising);
- ``pda``: ``F = -Kp e - Kv e_dot`` (eq. 4.71), adaptive;
- ``smsata``: ``F = M (-lambda p_dot - K1 sat(s/eps))``, ``s = e_dot + lambda e`` (eq. 4.42);
- ``ba``: ``F = M (-K^2 e_1 - 2K e_2 + p_dd_d)`` (eq. 4.109), adaptive.

All laws add gravity compensation ``-m g`` and the feed-forward ``m p_dd_d`` of the model
(both zero in the thesis' horizontal set-point runs). The adaptive ones recompute ``A^`` and
``tau^_0`` from the online anchor estimates (certainty equivalence, :mod:`cableid.simulation`).

This module holds the gains and the pure, vectorised reference maths; the simulator runs the
same maths compiled (``cableid.simulation._kernel``) and a test checks that both agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from cableid.errors import ControllerError
from cableid.model.kinematics import cable_vectors

CONTROLLERS = ("pid", "pda", "smsata", "ba")
"""Controller names of the ``simulate`` command line."""
ADAPTIVE = frozenset({"pda", "smsata", "ba"})
"""Controllers that estimate the anchors online."""
TAU0_METHODS = ("auto", "thesis", "closed_form")



def thesis_ba_gain(l2: float = 16.3084, e0: float = math.hypot(6.0, 10.0)) -> float:
    """Backstepping gain ``K`` [1/s] the thesis does not give, chosen to match its L2 error.

    With an exact model the BA closed loop is ``e'' + 2K e' + K^2 e = 0`` (double pole at -K),
    so from rest ``int |e|^2 dt = 1.25 |e0|^2 / K``; solving for the thesis' reported
    ``L2(e) = 16.3084`` (Table 4.2) gives ``K = 1.25 |e0|^2 / L2^2`` = 0.639 1/s. This reads
    the table as the contract's ``sqrt(int |e|^2 dt)``; the PD / PID rows of the same table are
    ``sqrt(1/2 int |e|^2 dt)``, under which ``K`` would be half as large (0.320 1/s).
    """
    return 1.25 * e0**2 / l2**2


@dataclass(frozen=True)
class Gains:
    """Controller gains and internal-tension constants (defaults: thesis Tables 4.1 / 4.3).

    Attributes
    ----------
    kp, kv, ki : float
        PD/PID gains [N/m], [N s/m], [N/(m s)] (thesis 5.0, 30.0, 0.01).
    lam, k1, eps : float
        Sliding surface pole [1/s], switching gain [m/s^2], boundary layer [m/s]
        (thesis 0.2, 9.0, 5).
    kb : float
        Backstepping gain K [1/s] (not in the thesis; see :func:`thesis_ba_gain`).
    alpha : float
        Internal-tension constant of the 3-cable robot, eq. 3.5 [N/m^3] (thesis 0.1).
    alpha1, alpha2 : float
        Constants of the 4-cable robot, eq. 3.9 [N/m^4] (thesis 0.006).
    tau0 : str
        ``"thesis"`` (eq. 3.5 / 3.9, planar 3- and 4-cable robots only), ``"closed_form"``
        (projection of the middle of the bounds onto the nullspace, any robot) or ``"auto"``
        (thesis where it applies, closed form elsewhere).
    kr, kw, kri : float
        Rigid platforms: orientation PID gains [N m/rad], [N m s/rad], [N m/(rad s)] on the
        SO(3) error ``log(R R_d^T)`` (world frame); 0 by default (see :func:`default_gains`).
    """

    kp: float = 5.0
    kv: float = 30.0
    ki: float = 0.01
    lam: float = 0.2
    k1: float = 9.0
    eps: float = 5.0
    kb: float = thesis_ba_gain()
    alpha: float = 0.1
    alpha1: float = 0.006
    alpha2: float = 0.006
    tau0: str = "auto"
    kr: float = 0.0
    kw: float = 0.0
    kri: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "ki", "lam", "k1", "eps", "kb", "alpha", "alpha1", "alpha2",
                     "kr", "kw", "kri"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ControllerError(f"gain {name} must be a finite number, got {v!r}")
            if v < 0 or (name in ("eps",) and v == 0):
                raise ControllerError(f"gain {name} must be positive, got {v}")
            object.__setattr__(self, name, float(v))
        if self.tau0 not in TAU0_METHODS:
            raise ControllerError(f"tau0 must be one of {TAU0_METHODS}, got {self.tau0!r}")

    def replace(self, **changes: float | str) -> Gains:
        """A copy with some gains changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


DEFAULT_BANDWIDTH = 6.0
"""Closed-loop natural frequency [rad/s] of :func:`default_gains`."""
DEFAULT_DAMPING = 1.0
"""Closed-loop damping ratio of :func:`default_gains` (critically damped)."""


def default_gains(mass: float, inertia: np.ndarray | None = None, *,
                  bandwidth: float = DEFAULT_BANDWIDTH, damping: float = DEFAULT_DAMPING,
                  base: Gains | None = None) -> Gains:
    """PID gains that place the exact-model closed loop at ``bandwidth`` and ``damping``.

    With the model's gravity compensated, the PD part of ``F = -Kp e - Kv e_dot`` on a mass
    ``m`` gives ``e'' + (Kv/m) e' + (Kp/m) e = 0``: ``Kp = m w^2``, ``Kv = 2 zeta m w``; the
    integral gain ``Ki = Kp w / 10`` puts its zero a decade below (it removes the steady
    error of a wrong model without changing the transient). The orientation gains are the same
    with the largest principal moment of inertia ``I``: ``Kr = I w^2``, ``Kw = 2 zeta I w``,
    ``Kri = Kr w / 10``. The backstepping gain is ``K = w`` (its double pole). The sliding mode
    ``F = m (-lam e_dot - K1 sat(s / eps))`` is, inside its boundary layer, the PD
    ``Kv/m = lam + K1/eps``, ``Kp/m = K1 lam / eps``: ``lam = w`` and ``K1 = w eps`` give the
    same double pole at ``w``, with the boundary layer ``eps = 1 m/s`` (linear while
    ``|e_dot + w e| < 1 m/s``, beyond it the law reaches at ``K1`` m/s^2). (The thesis'
    ``lam = 0.2, K1 = 9, eps = 5`` are a 0.2/1.8 1/s loop: on a lab robot with winch friction
    it stalls 0.29 m short.)

    Parameters
    ----------
    mass : float
        Model mass [kg].
    inertia : ndarray, shape (3, 3) or (1, 1), optional
        Model inertia [kg m^2] (rigid platforms).
    bandwidth : float
        Natural frequency ``w`` [rad/s].
    damping : float
        Damping ratio ``zeta``.
    base : Gains, optional
        Gains whose other fields (internal tensions) are kept.
    """
    for name, v in (("mass", mass), ("bandwidth", bandwidth), ("damping", damping)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ControllerError(f"{name} must be a positive number, got {v!r}")
    w, z = float(bandwidth), float(damping)
    kp = mass * w * w
    changes: dict[str, float | str] = {
        "kp": kp, "kv": 2.0 * z * mass * w, "ki": kp * w / 10.0, "kb": w,
        "lam": w, "eps": 1.0, "k1": w * 1.0}
    if inertia is not None:
        inertia_max = float(np.max(np.linalg.eigvalsh(np.atleast_2d(inertia))))
        kr = inertia_max * w * w
        changes.update({"kr": kr, "kw": 2.0 * z * inertia_max * w, "kri": kr * w / 10.0})
    return (Gains() if base is None else base).replace(**changes)


GAINS_FILE_KEYS = ("kp", "kv", "ki", "lam", "k1", "eps", "kb", "alpha", "alpha1", "alpha2",
                   "tau0", "kr", "kw", "kri", "bandwidth", "damping")
"""Keys of a gains file (``cableid simulate --gains``): :class:`Gains`' fields, plus
``bandwidth`` [rad/s] and ``damping`` that re-derive the defaults (:func:`default_gains`)
before the explicit gains are applied."""


def gains_from_mapping(values: dict[str, object], defaults: Gains, mass: float,
                       inertia: np.ndarray | None = None) -> Gains:
    """Gains from a gains file's table: ``defaults`` with the given keys replaced.

    ``bandwidth`` / ``damping`` first rebuild the PID gains from the model's ``mass`` and
    ``inertia`` (:func:`default_gains`), then every other key replaces its gain.

    Raises
    ------
    ControllerError
        For an unknown key (naming the known ones) or an invalid value.
    """
    unknown = sorted(set(values) - set(GAINS_FILE_KEYS))
    if unknown:
        raise ControllerError(f"unknown gains key(s) {', '.join(unknown)}; expected some of "
                              f"{', '.join(GAINS_FILE_KEYS)}")
    gains = defaults
    if "bandwidth" in values or "damping" in values:
        bw = values.get("bandwidth", DEFAULT_BANDWIDTH)
        dmp = values.get("damping", DEFAULT_DAMPING)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (bw, dmp)):
            raise ControllerError(f"bandwidth and damping must be numbers, got {bw!r}, {dmp!r}")
        gains = default_gains(mass, inertia, bandwidth=float(bw),  # type: ignore[arg-type]
                              damping=float(dmp), base=defaults)  # type: ignore[arg-type]
    rest = {k: v for k, v in values.items() if k not in ("bandwidth", "damping")}
    try:
        return gains.replace(**rest)  # type: ignore[arg-type]
    except TypeError as err:  # pragma: no cover - keys are checked above
        raise ControllerError(str(err)) from None


def check_controller(name: str) -> str:
    """Return ``name`` lower-cased if it is a known controller, else raise ControllerError."""
    key = str(name).strip().lower()
    if key not in CONTROLLERS:
        raise ControllerError(
            f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}")
    return key


def tau0_method(gains: Gains, n: int, d: int) -> str:
    """The internal-tension method used for an ``n``-cable, ``d``-D robot."""
    thesis_ok = d == 2 and n in (3, 4)
    if gains.tau0 == "thesis" and not thesis_ok:
        raise ControllerError(
            f"tau0='thesis' needs a planar 3- or 4-cable robot, got n={n}, dimension={d}")
    if gains.tau0 == "closed_form" or not thesis_ok:
        return "closed_form"
    return "thesis3" if n == 3 else "thesis4"


def control_wrench(controller: str, e: np.ndarray, e_dot: np.ndarray, e_int: np.ndarray,
                   gains: Gains, mass: float, gravity: np.ndarray | None = None,
                   a_des: np.ndarray | None = None) -> np.ndarray:
    """Wrench ``F`` [N] the controller asks of the cables, vectorised over samples.

    Parameters
    ----------
    controller : {"pid", "pda", "smsata", "ba"}
    e, e_dot, e_int : ndarray, shape (..., d)
        Position error ``p - p_d`` [m], its rate [m/s] and integral [m s].
    gains : Gains
    mass : float
        Model mass [kg].
    gravity, a_des : ndarray, shape (d,) or (..., d), optional
        Model gravity [m/s^2] (compensated) and desired acceleration (feed-forward).
    """
    kind = check_controller(controller)
    e = np.asarray(e, dtype=float)
    e_dot = np.asarray(e_dot, dtype=float)
    g = np.zeros(e.shape[-1]) if gravity is None else np.asarray(gravity, dtype=float)
    ff = mass * ((0.0 if a_des is None else np.asarray(a_des, dtype=float)) - g)
    if kind == "pid":
        return ff - gains.kp * e - gains.kv * e_dot - gains.ki * np.asarray(e_int, dtype=float)
    if kind == "pda":
        return ff - gains.kp * e - gains.kv * e_dot
    if kind == "smsata":
        s = e_dot + gains.lam * e
        return ff + mass * (-gains.lam * e_dot - gains.k1 * np.clip(s / gains.eps, -1.0, 1.0))
    return ff + mass * (-gains.kb**2 * e - 2.0 * gains.kb * e_dot)


def rigid_control_wrench(e: np.ndarray, e_dot: np.ndarray, e_int: np.ndarray,
                         e_rot: np.ndarray, omega: np.ndarray, rot_int: np.ndarray,
                         gains: Gains, mass: float, inertia_world: np.ndarray,
                         gravity: np.ndarray | None = None,
                         a_des: np.ndarray | None = None) -> np.ndarray:
    """Wrench ``[F; tau]`` (..., 6) of the rigid-platform PID, vectorised over samples.

    ``F = m (a_d - g) - Kp e - Kv e_dot - Ki int e`` and
    ``tau = -Kr e_R - Kw omega - Kri int e_R + omega x (I_w omega)`` (the gyroscopic term of the
    model's world-frame inertia ``I_w = R I_b R^T``), with the SO(3) error
    ``e_R = log(R R_d^T)`` (:func:`cableid.model.rotation.orientation_error` of ``(R_d, R)``).
    The compiled kernel (:mod:`cableid.simulation._rigid_kernel`) runs the same law; a test
    checks that both agree. Planar platforms use the rows ``F_x, F_y, tau_z``.

    Parameters
    ----------
    e, e_dot, e_int : ndarray, shape (..., 3)
        Position error ``p - p_d`` [m], its rate [m/s] and integral [m s].
    e_rot, omega, rot_int : ndarray, shape (..., 3)
        Orientation error [rad], world-frame angular velocity [rad/s], integral of ``e_R``.
    gains : Gains
    mass : float
        Model mass [kg].
    inertia_world : ndarray, shape (..., 3, 3)
        Model inertia in the world frame [kg m^2].
    gravity, a_des : ndarray, shape (3,) or (..., 3), optional
    """
    e = np.asarray(e, dtype=float)
    g = np.zeros(3) if gravity is None else np.asarray(gravity, dtype=float)
    ff = mass * ((0.0 if a_des is None else np.asarray(a_des, dtype=float)) - g)
    F = ff - gains.kp * e - gains.kv * np.asarray(e_dot) - gains.ki * np.asarray(e_int)
    w = np.asarray(omega, dtype=float)
    Iw = np.einsum("...ij,...j->...i", np.asarray(inertia_world, dtype=float), w)
    tau = (-gains.kr * np.asarray(e_rot) - gains.kw * w - gains.kri * np.asarray(rot_int)
           + np.cross(w, Iw))
    return np.concatenate([F, tau], axis=-1)


def _columns(anchors: np.ndarray, p: np.ndarray, lengths: np.ndarray | None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(b = a^ - p, model lengths |b|, columns b / l)``; ``l`` = measured lengths if given."""
    b = cable_vectors(anchors, p)
    lm = np.linalg.norm(b, axis=-1)
    ll = lm if lengths is None else np.asarray(lengths, dtype=float)
    return b, lm, b / ll[..., None]


def internal_tensions(anchors: np.ndarray, p: np.ndarray, gains: Gains,
                      tmin: np.ndarray, tmax: np.ndarray,
                      lengths: np.ndarray | None = None) -> np.ndarray:
    """Internal tensions ``tau_0`` [N] (nullspace of the model's ``A``), shape (..., n).

    ``anchors`` (n, d) or (..., n, d) are the anchors the controller believes, ``p`` (..., d)
    the poses. ``lengths`` (..., n), when given, are the measured cable lengths [m] that replace
    ``|a^_i - p|`` in eq. 3.5 / 3.9 and in the columns of ``A^`` (eq. 2.29), as the
    simulator's controller does; ``A^ tau_0 = 0`` holds either way.
    """
    anchors = np.asarray(anchors, dtype=float)
    p = np.asarray(p, dtype=float)
    n, d = anchors.shape[-2:]
    method = tau0_method(gains, n, d)
    b, lm, u = _columns(anchors, p, lengths)
    L = lm if lengths is None else np.asarray(lengths, dtype=float)

    def C(i: int, j: int) -> np.ndarray:
        return b[..., i, 0] * b[..., j, 1] - b[..., i, 1] * b[..., j, 0]

    if method == "thesis3":  # eq. 3.5 (corrected, see cableid.model.tension.homogeneous_3cable)
        c = np.stack([C(1, 2), C(2, 0), C(0, 1)], axis=-1)
        sign = np.where(np.sum(c, axis=-1, keepdims=True) >= 0, 1.0, -1.0)
        return sign * gains.alpha * L * c
    if method == "thesis4":  # eq. 3.9
        a1, a2 = gains.alpha1, gains.alpha2
        l1, l2, l3, l4 = (L[..., i] for i in range(4))
        return np.stack([
            a1 * l1 * l2 * C(2, 3),
            a2 * l1 * l2 * C(2, 3),
            -a1 * l2 * l3 * C(0, 3) - a2 * l1 * l3 * C(1, 3),
            a1 * l2 * l4 * C(0, 2) + a2 * l1 * l4 * C(1, 2),
        ], axis=-1)
    tmin = np.broadcast_to(np.asarray(tmin, dtype=float), (n,))
    tmax = np.broadcast_to(np.asarray(tmax, dtype=float), (n,))
    tm = np.where(np.isfinite(tmax), 0.5 * (tmin + tmax), 2.0 * tmin + 1.0)
    w = np.einsum("...nd,n->...d", u, tm)
    M = np.einsum("...nd,...ne->...de", u, u)
    y = np.linalg.solve(M, w[..., None])[..., 0]
    return tm - np.einsum("...nd,...d->...n", u, y)


def command_tensions(anchors: np.ndarray, p: np.ndarray, wrench: np.ndarray, gains: Gains,
                     tmin: np.ndarray, tmax: np.ndarray, lengths: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Tensions ``clip(A^+ F + tau_0, tmin, tmax)`` [N] and a saturation mask, (..., n).

    ``A^`` is built from the believed ``anchors`` (n, d) at poses ``p`` (..., d), with columns
    ``(a^_i - p) / l_i`` (``lengths`` measured, default ``|a^_i - p|``).
    """
    anchors = np.asarray(anchors, dtype=float)
    p = np.asarray(p, dtype=float)
    _, _, u = _columns(anchors, p, lengths)  # (..., n, d) = A^T
    M = np.einsum("...nd,...ne->...de", u, u)
    y = np.linalg.solve(M, np.asarray(wrench, dtype=float)[..., None])[..., 0]
    tau = np.einsum("...nd,...d->...n", u, y) + internal_tensions(
        anchors, p, gains, tmin, tmax, lengths)
    clipped = np.clip(tau, tmin, tmax)
    return clipped, clipped != tau


__all__ = [
    "ADAPTIVE",
    "CONTROLLERS",
    "DEFAULT_BANDWIDTH",
    "DEFAULT_DAMPING",
    "GAINS_FILE_KEYS",
    "ControllerError",
    "Gains",
    "check_controller",
    "command_tensions",
    "control_wrench",
    "default_gains",
    "gains_from_mapping",
    "internal_tensions",
    "rigid_control_wrench",
    "tau0_method",
    "thesis_ba_gain",
]
