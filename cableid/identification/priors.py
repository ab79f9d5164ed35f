"""What the nominal file says is known: prior standard deviations as a term of the fit.

A nominal robot file may give, per cable, ``[cables.prior]`` standard deviations of its
nominal values (``Robot.prior_std``: inf where none is given, 0 where a value is known
exactly), and spools whose ``identify`` lists the parameters to estimate. Both fits
(pose-based and self-calibration) then maximise the posterior: the data's likelihood times the
Gaussian prior, i.e. least squares with one extra residual per parameter with a finite prior,
``(theta_k - nominal_k) / std_k``. A prior of 0 fixes the value: the self-calibration removes
it from the unknowns; the pose-based fit (scipy's least squares over the whole layout) holds it
with a residual of weight :data:`PIN` (its std comes out as ~0).

* :func:`sensor_groups` — the spool parameter groups a robot asks to identify;
* :func:`nominal_values`, :func:`prior_std` — ``theta`` of the nominal file and the prior std
  of every parameter of a :class:`~cableid.identification.layout.Layout`;
* :class:`PriorBlock` — the prior as a residual block of the pose-based fit.
"""

from __future__ import annotations

import numpy as np

from cableid.identification.layout import Layout
from cableid.identification.normal_equations import DenseNormalEquations
from cableid.model.robot import Robot

SPOOL_GROUPS = ("spool_radius", "spool_buildup")
"""Layout groups of the spool parameters (:data:`cableid.model.robot.SPOOL_PARAMETERS`)."""

PIN = 1e-9
"""Standard deviation [in the parameter's unit] with which the pose-based fit holds a value
known exactly (prior 0) or not identified (a spool parameter not in ``identify``)."""

_PRIOR_KEY = {"anchors": "anchor", "offsets": "length_offset", "spool_radius": "spool_radius",
              "spool_buildup": "spool_buildup"}


def sensor_groups(robot: Robot) -> tuple[str, ...]:
    """The spool groups (``spool_radius``, ``spool_buildup``) some cable's ``spool.identify``
    lists, in layout order."""
    wanted = {f"spool_{k}" for s in robot.spools if s is not None for k in s.identify}
    return tuple(g for g in SPOOL_GROUPS if g in wanted)


def spool_values(robot: Robot) -> dict[str, np.ndarray]:
    """Nominal ``spool_radius`` and ``spool_buildup`` of every cable (1 m and 0 for cables
    without a spool, whose entries are fixed)."""
    spools = robot.spools
    return {"spool_radius": np.array([1.0 if s is None else s.radius for s in spools]),
            "spool_buildup": np.array([0.0 if s is None else s.buildup for s in spools])}


def nominal_values(layout: Layout, robot: Robot) -> np.ndarray:
    """``theta`` of the nominal robot for ``layout`` (anchors, offsets, spools, friction)."""
    friction = None
    if "friction" in layout:
        friction = np.stack([np.zeros(5) if c.friction is None else c.friction.theta
                             for c in robot.cables])
    values: dict[str, np.ndarray | None] = {"anchors": robot.anchors,
                                            "offsets": robot.length_offsets,
                                            "friction": friction, **spool_values(robot)}
    if "attachments" in layout:
        values["attachments"] = robot.attachments
    if "compliance" in layout:
        values["compliance"] = 1.0 / robot.axial_stiffness
    return layout.pack(values)  # pulley_axes: tilts from the starting axes, 0


def prior_std(layout: Layout, robot: Robot) -> np.ndarray:
    """Prior standard deviation of every parameter of ``layout`` (P,): inf where the nominal
    file gives none (the data alone decide), 0 where the value is known exactly — spool
    parameters not in their cable's ``spool.identify`` and cables without a spool included."""
    out = []
    for g in layout.groups:
        size = layout.slice(g).stop - layout.slice(g).start
        if g in _MODEL_PRIORS:
            out.append(_MODEL_PRIORS[g](robot, layout).reshape(-1))
            continue
        if g not in _PRIOR_KEY:
            out.append(np.full(size, np.inf))
            continue
        std = np.array(robot.prior_std(_PRIOR_KEY[g]), dtype=float)
        if g in SPOOL_GROUPS:
            key = g.removeprefix("spool_")
            for i, s in enumerate(robot.spools):
                if s is None or key not in s.identify:
                    std[i] = 0.0
        out.append(std.reshape(-1))
    return np.concatenate(out) if out else np.zeros(0)


def _compliance_prior(robot: Robot, layout: Layout) -> np.ndarray:
    """Prior std of ``1/EA`` [1/N] (n,): from the ``axial_stiffness`` prior (``std / EA^2``),
    inf without one, 0 (held) for rigid cables."""
    ea = robot.axial_stiffness
    std = robot.prior_std("axial_stiffness") / np.where(np.isfinite(ea), ea, 1.0) ** 2
    return np.where(np.isfinite(ea), std, 0.0)


def _tilt_prior(robot: Robot, layout: Layout) -> np.ndarray:
    """Prior std of the swivel-axis tilts [rad] (n, d-1): the ``pulley_axis`` prior, 0 (held)
    for axes the file gives and cables without a pulley."""
    free = (robot.pulley_radii > 0) & ~robot.pulley_axis_given
    std = np.where(free, robot.prior_std("pulley_axis"), 0.0)
    return np.repeat(std[:, None], layout.dimension - 1, axis=1)


_MODEL_PRIORS = {
    "attachments": lambda robot, layout: robot.prior_std("attachment"),
    "compliance": _compliance_prior,
    "pulley_axes": _tilt_prior,
}


def robot_at(robot: Robot, layout: Layout, theta: np.ndarray) -> Robot:
    """``robot`` with ``theta``'s anchors, offsets and spool parameters (the groups ``layout``
    holds; the others kept)."""
    out = robot.with_anchors(layout.get(theta, "anchors"))
    if "offsets" in layout:
        out = out.with_length_offsets(layout.get(theta, "offsets"))
    if "spool_radius" in layout or "spool_buildup" in layout:
        from dataclasses import replace

        radius = layout.get(theta, "spool_radius", None)
        buildup = layout.get(theta, "spool_buildup", None)
        out = out.with_spools([None if s is None else replace(
            s, radius=float(s.radius if radius is None else radius[i]),
            buildup=float(s.buildup if buildup is None else max(buildup[i], 0.0)))
            for i, s in enumerate(out.spools)])
    return out


def has_priors(robot: Robot) -> bool:
    """True when the nominal file gives any prior (a finite or zero prior std) on the anchors,
    offsets, attachments, stiffnesses or pulley axes, or asks to identify spool parameters."""
    finite = [np.isfinite(robot.prior_std(k)).any()
              for k in ("anchor", "length_offset", "attachment", "axial_stiffness",
                        "pulley_axis")]
    return any(finite) or bool(sensor_groups(robot))


class PriorBlock(DenseNormalEquations):
    """The prior as residual rows of the pose-based fit: ``(theta_k - nominal_k) / std_k`` for
    every parameter with a finite prior (``std_k = PIN`` for values known exactly).

    It has the interface of the data blocks (:mod:`cableid.identification.blocks`) so the
    offline fit stacks it with them; its noise is given, so ``refine`` changes nothing.

    Parameters
    ----------
    layout : Layout
    nominal : ndarray, shape (P,)
    std : ndarray, shape (P,)
        :func:`prior_std`.
    """

    name = "prior"

    def __init__(self, layout: Layout, nominal: np.ndarray, std: np.ndarray) -> None:
        self.layout = layout
        self.index = np.flatnonzero(np.isfinite(std))
        self.nominal = np.asarray(nominal, dtype=float)[self.index]
        self.std = np.maximum(np.asarray(std, dtype=float)[self.index], PIN)
        self.keep = np.ones(self.index.size, dtype=bool)
        self.t = np.zeros(self.index.size)
        self.tau = 1.0

    @classmethod
    def of(cls, layout: Layout, robot: Robot) -> PriorBlock:
        """The prior block of ``robot``'s nominal file for ``layout``."""
        return cls(layout, nominal_values(layout, robot), prior_std(layout, robot))

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Departures from the nominal values (in the parameters' units), (k, 1)."""
        del keep
        return (np.asarray(theta)[self.index] - self.nominal)[:, None]

    def residual(self, theta: np.ndarray) -> np.ndarray:
        return self.raw(theta)[:, 0] / self.std

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        J = np.zeros((self.index.size, self.layout.size))
        J[np.arange(self.index.size), self.index] = 1.0 / self.std
        return J

    def set_whitening(self, theta: np.ndarray) -> None:
        del theta
        self.keep = np.ones(self.index.size, dtype=bool)

    def refine(self, theta: np.ndarray) -> None:
        self.set_whitening(theta)

    @property
    def n_used(self) -> int:
        return int(self.index.size)

    def rms(self, theta: np.ndarray) -> float:
        """RMS of the whitened departures (1 when the data agree with the prior)."""
        r = self.residual(theta)
        return float(np.sqrt(np.mean(r * r))) if r.size else 0.0


__all__ = ["PIN", "SPOOL_GROUPS", "PriorBlock", "has_priors", "nominal_values", "prior_std",
           "robot_at", "sensor_groups", "spool_values"]
