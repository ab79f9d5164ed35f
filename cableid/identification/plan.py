"""The fit plan: what an identification will do, decided once, before any fitting.

:func:`make_plan` turns the requested method, what the aligned run carries (:class:`Carries`)
and the nominal robot into a frozen :class:`FitPlan`: the estimator, the residual blocks, the
parameter groups (a :class:`~cableid.identification.layout.Layout`), where friction comes from,
the starting points to try and the fusion rule. The executors
(:func:`cableid.identification.offline.fit_offline`,
:func:`cableid.identification.recursive.fit_recursive`) carry it out and do not look at the
method name again; :func:`cableid.identification.identify` reads it top to bottom.

The decisions (``--method`` in docs/identification.md):

=============  ==========================  ==================================================
method         the run carries             plan
=============  ==========================  ==================================================
``auto``       lengths and tensions        ``joint``: kinematic + force blocks, the force
                                           block fused only if it shrinks some anchor/offset
                                           std by :data:`FORCE_GAIN` (``informative``)
``auto``       lengths                     ``kinematic``
``auto``       tensions                    ``force``
``kinematic``  lengths                     kinematic block; anchors, offsets
``force``      tensions                    force block; anchors only
``joint``      lengths and tensions        kinematic + force blocks, always fused
``dynamics``   lengths and commands        ``kinematic``, plus friction inside the fit from
                                           the dynamics when the run has no load cells (with
                                           load cells, or without friction tables, a note
                                           says what ran instead)
``rls`` ...    lengths, or tensions        a recursive estimator on the squared kinematic
                                           model (lengths) or the force balance (tensions)
``ukf``        lengths                     the unscented filter on the kinematic model
=============  ==========================  ==================================================

Friction (robots with ``friction`` tables, runs with commands): ``load_cells`` when the run
has measured tensions (a linear fit after the geometry), ``dynamics`` (a parameter group of the
fit) for ``--method dynamics`` without load cells, otherwise ``nominal`` (kept, with a note);
``none`` without tables or commands, and for the recursive estimators.

Rigid platforms, pulleys, elastic cables (#12; ``_model_plan``, docs/rigid.md): the kinematic
block through the one cable model (groups ``anchors``, ``attachments`` for a rigid platform,
``offsets``, ``pulley_axes`` for axes the file does not give, ``compliance`` for elastic cables
when the run has tensions, spools, latency) and, with load cells, the Newton-Euler force and
moment balance (``joint``; ``auto`` fuses it where it adds information). ``rls``,
``gradient`` and ``kalman`` run in their extended forms on the same kinematic block (the same
groups without ``latency``; :mod:`cableid.identification.recursive_model`) and need encoder
lengths; ``ukf`` (the point-mass model), ``dynamics`` and ``force`` alone are refused with a
:class:`MethodError` naming the methods that run; a rigid platform without orientations in the
run is :class:`NotIdentifiableError`.

Pose latency (CONTRACT.md, ``[pose] latency``): when the run's latency is not known
(``Run.pose_latency`` None, the default of a log) and it has encoder lengths, the offline plans
estimate it with the other parameters (a ``latency`` group, last in ``theta``); a known latency
is taken as it is. The recursive estimators do not estimate it (the residuals' lag is reported
instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from cableid.errors import IdentificationError, MethodError, NotIdentifiableError
from cableid.identification.layout import Layout
from cableid.identification.priors import has_priors, sensor_groups
from cableid.identification.rigid import needs_cable_model
from cableid.model.robot import Robot

if TYPE_CHECKING:
    from cableid.identification.data import AlignedData

METHODS = ("auto", "kinematic", "force", "joint", "dynamics", "rls", "gradient", "kalman", "ukf",
           "selfcal")
"""Estimators of ``--method``: ``auto`` fuses everything the run carries; ``dynamics`` is the
kinematic fit plus friction from the dynamics (commands without load cells); ``selfcal``
calibrates from the cable lengths alone, the poses unknown (what ``auto`` does on a log without
a pose stream; :mod:`cableid.identification.selfcal`)."""

OFFLINE = ("kinematic", "force", "joint")
"""Estimators of the offline (nonlinear least-squares) fit."""

RECURSIVE = ("rls", "gradient", "kalman", "ukf")
"""Estimators run recursively over the run."""

FORCE_GAIN = 0.5
"""``auto`` fuses the force model with the lengths only if it shrinks some anchor/offset
standard deviation by at least this fraction."""

Friction = Literal["none", "load_cells", "dynamics", "nominal"]
Fusion = Literal["all", "informative"]
Start = Literal["nominal", "squared_lengths", "force_balance"]

NOTE_DYNAMICS_LOAD_CELLS = (
    "method 'dynamics' ran the kinematic fit with friction from the load cells (measured - "
    "command), as auto does: the run has measured tensions, which determine friction better "
    "than the dynamics")
NOTE_DYNAMICS_NO_TABLES = (
    "method 'dynamics' ran the kinematic fit alone: the robot file has no friction tables to "
    "fit from the dynamics")

NOTE_FRICTION_KEPT = ("friction kept from the nominal file: the log has no measured tensions "
                      "(--method dynamics estimates it from the dynamics)")


@dataclass(frozen=True)
class Carries:
    """What an aligned run carries, as far as the plan is concerned.

    Attributes
    ----------
    lengths : bool
        Encoder lengths at (some of) the pose stamps.
    tension : bool
        Measured tensions (load cells).
    command : bool
        Commanded tensions.
    latency : bool
        The pose latency is unknown (to be estimated) and the run has lengths.
    orientation : bool
        Platform orientations (aligned for a rigid platform).
    """

    lengths: bool
    tension: bool
    command: bool
    latency: bool = False
    orientation: bool = False

    @classmethod
    def of(cls, data: AlignedData) -> Carries:
        """What ``data`` carries."""
        return cls(lengths=data.has_lengths, tension=data.has_tension, command=data.has_command,
                   latency=data.estimates_latency, orientation=data.orientation is not None)


@dataclass(frozen=True)
class FitPlan:
    """What an identification does (see the module docstring for the rules).

    Attributes
    ----------
    method : str
        The method asked for (one of :data:`METHODS`).
    estimator : str
        The estimator it stands for on this run: ``kinematic``, ``force``, ``joint`` (offline)
        or ``rls``, ``gradient``, ``kalman``, ``ukf`` (recursive). (``joint`` under the
        ``informative`` rule may end as ``kinematic``; the result says.)
    blocks : tuple of str
        Offline: the residual blocks in fit order (``kinematic``, ``force``, ``dynamics``).
        Recursive: the measurement model (``kinematic``: lengths; ``force``: force balance).
    layout : Layout
        The parameter groups estimated and their place in ``theta``.
    friction : str
        ``none``, ``load_cells``, ``dynamics`` or ``nominal`` (see the module docstring).
    starts : tuple of str
        Starting points, the first (``nominal``) then alternatives kept when their residuals
        are smaller: ``squared_lengths`` (closed form of the squared kinematic model),
        ``force_balance`` (linear force-balance fit).
    fusion : str
        ``all``: every block enters the fit; ``informative``: the force block only if it
        shrinks some anchor/offset std by :data:`FORCE_GAIN`.
    notes : tuple of str
        Notes known before fitting (for the ``[identification]`` table).
    """

    method: str
    estimator: str
    blocks: tuple[str, ...]
    layout: Layout
    friction: Friction
    starts: tuple[Start, ...]
    fusion: Fusion
    notes: tuple[str, ...] = ()

    @property
    def recursive(self) -> bool:
        """A recursive estimator (else the offline fit)."""
        return self.estimator in RECURSIVE

    @property
    def staged(self) -> bool:
        """Offline with the kinematic block and others: lengths first, then the other blocks
        weighted by their noise and agreement with it, then all together."""
        data = [b for b in self.blocks if b != "prior"]
        return not self.recursive and data[0] == "kinematic" and len(data) > 1


def check_method(method: str) -> str:
    """Return ``method`` if it is one of :data:`METHODS`; raise :class:`MethodError` otherwise."""
    if method not in METHODS:
        raise MethodError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return method


def _estimator(method: str, carries: Carries) -> str:
    """The estimator ``method`` stands for on a run that carries ``carries``; raise if the run
    lacks the data for it."""
    lengths, tension = carries.lengths, carries.tension
    if method == "dynamics":
        if not lengths:
            raise MethodError("method 'dynamics' needs encoder lengths; the run has none")
        if not carries.command:
            raise MethodError("method 'dynamics' needs the command stream; the run has none")
        return "kinematic"
    if method == "auto":
        if lengths and tension:
            return "joint"
        if lengths:
            return "kinematic"
        if tension:
            return "force"
        raise IdentificationError("the run has neither encoder lengths nor tensions to identify")
    if method == "selfcal":  # carried out by cableid.identification.selfcal (no pose needed)
        if not lengths:
            raise MethodError("method 'selfcal' needs encoder lengths; the run has none")
        return "selfcal"
    if method in ("kinematic", "joint", "ukf") and not lengths:
        raise MethodError(f"method {method!r} needs encoder lengths; the run has none")
    if method in ("force", "joint") and not tension:
        raise MethodError(
            f"method {method!r} needs measured tensions (effort in the cable state); the run "
            "has none"
        )
    if method in ("rls", "gradient", "kalman") and not (lengths or tension):
        raise MethodError(f"method {method!r} needs encoder lengths or tensions")
    return method


def make_plan(method: str, carries: Carries, robot: Robot) -> FitPlan:
    """The plan for ``method`` on a run that carries ``carries``, for ``robot``.

    Raises
    ------
    MethodError
        Unknown method, or one the run lacks the data for.
    IdentificationError
        ``auto`` on a run with neither encoder lengths nor tensions.
    """
    check_method(method)
    if needs_cable_model(robot) and method != "selfcal":
        return _model_plan(method, carries, robot)
    estimator = _estimator(method, carries)
    names, d = robot.cable_names, robot.dimension
    if estimator in RECURSIVE:
        on_lengths = estimator == "ukf" or carries.lengths
        return FitPlan(
            method=method, estimator=estimator,
            blocks=("kinematic",) if on_lengths else ("force",),
            layout=Layout(names, d, ("anchors", "offsets") if on_lengths else ("anchors",)),
            friction="none", starts=("nominal",), fusion="all")
    kinematic = estimator in ("kinematic", "joint", "selfcal")
    force = estimator in ("force", "joint")
    friction: Friction = "none"
    if robot.has_friction and carries.command:
        # CONTRACT: friction where the log carries tension and command; from the dynamics (no
        # load cells) only on request, since the static terms are often weak there
        if carries.tension:
            friction = "load_cells"
        else:
            friction = "dynamics" if method == "dynamics" else "nominal"
    blocks = (("kinematic",) if kinematic else ()) + (("force",) if force else ()) + (
        ("dynamics",) if friction == "dynamics" else ())
    groups = ("anchors",) + (("offsets",) if kinematic else ()) + (
        ("friction",) if friction == "dynamics" else ())
    if kinematic:  # spools identified and the nominal file's priors (#14)
        groups += sensor_groups(robot)
        blocks += ("prior",) if has_priors(robot) else ()
    if carries.latency and kinematic:  # the pose latency, last in theta
        groups += ("latency",)
    starts: tuple[Start, ...] = ("nominal", "squared_lengths") if kinematic else (
        ("nominal", "force_balance"))
    return FitPlan(
        method=method, estimator=estimator, blocks=blocks, layout=Layout(names, d, groups),
        friction=friction, starts=starts,
        fusion="informative" if method == "auto" and kinematic and force else "all",
        notes=_notes(method, friction))


def _notes(method: str, friction: Friction) -> tuple[str, ...]:
    """The plan's notes: friction kept from the nominal file, or ``dynamics`` asked for but
    not what runs (the ``[identification]`` table and the summary say so)."""
    notes: tuple[str, ...] = (NOTE_FRICTION_KEPT,) if friction == "nominal" else ()
    if method == "dynamics" and friction == "load_cells":
        notes += (NOTE_DYNAMICS_LOAD_CELLS,)
    elif method == "dynamics" and friction == "none":
        notes += (NOTE_DYNAMICS_NO_TABLES,)
    return notes


def _what(robot: Robot) -> str:
    parts = (["a rigid platform"] if robot.is_rigid else []) + (
        ["pulleys"] if robot.has_pulleys else []) + (
        ["elastic cables"] if robot.has_elastic_cables else [])
    return " and ".join(parts)


def _model_plan(method: str, carries: Carries, robot: Robot) -> FitPlan:
    """The plan for a robot the point-mass models would get wrong (rigid platform, pulleys,
    elastic cables): the kinematic block through the one cable model
    (:class:`~cableid.identification.rigid.CableModelBlock`) and, with load cells, the force
    and moment balance (:class:`~cableid.identification.rigid.CableModelForceBlock`)."""
    what = _what(robot)
    if method == "ukf":
        raise MethodError(
            f"method 'ukf' is not available for a robot with {what}: the unscented filter "
            "runs the point-mass model; use --method rls, kalman or gradient (extended, "
            "through the full cable model) or kinematic (or auto, joint), the offline fit")
    if method in RECURSIVE and not carries.lengths:
        raise MethodError(
            f"method {method!r} needs encoder lengths for a robot with {what} (the recursive "
            "estimators run the kinematic model through the full cable model; the force and "
            "moment balance alone does not calibrate it reliably)")
    if method == "dynamics":
        raise MethodError(
            f"method 'dynamics' is not available for a robot with {what} (friction from the "
            "dynamics is the point-mass model); use --method kinematic, joint or auto")
    estimator = _estimator(method, carries)
    recursive = estimator in RECURSIVE
    if estimator == "force":
        raise MethodError(
            f"method {method!r}: the force and moment balance alone does not calibrate a robot "
            f"with {what} reliably (it is fused with the lengths); the run needs encoder "
            "lengths, then use --method joint or auto")
    if robot.is_rigid and not carries.orientation:
        raise NotIdentifiableError(
            "the run carries no platform orientation (pose messages without a rotation): a "
            "rigid platform's attachments and anchors need it; log the orientation, or "
            "calibrate the robot as a point mass (platform = \"point\", anchors taken to the "
            "attachment points)")
    kinematic = estimator in ("kinematic", "joint") or recursive
    force = estimator in ("force", "joint")
    notes: list[str] = []
    groups: tuple[str, ...] = ("anchors",) + (("attachments",) if robot.is_rigid else ())
    groups += ("offsets",) if kinematic else ()
    if robot.has_pulleys and not np.all(robot.pulley_axis_given[robot.pulley_radii > 0]):
        groups += ("pulley_axes",)
    if robot.has_elastic_cables and kinematic:
        if carries.tension:
            groups += ("compliance",)
        else:
            notes.append("elastic cables taken as unstretched: the run has no measured "
                         "tensions")
    if kinematic:
        groups += sensor_groups(robot)
    pins = "pulley_axes" in groups or "compliance" in groups
    blocks: tuple[str, ...] = (("kinematic",) if kinematic else ()) + (
        ("force",) if force else ()) + (("prior",) if has_priors(robot) or pins else ())
    if carries.latency and kinematic and not recursive:  # (the recursive ones: its lag)
        groups += ("latency",)
    return FitPlan(method=method, estimator=estimator, blocks=blocks,
                   layout=Layout(robot.cable_names, robot.dimension, groups), friction="none",
                   starts=("nominal",),
                   fusion="informative" if method == "auto" and kinematic and force else "all",
                   notes=tuple(notes))


def plan_for(method: str, data: AlignedData, robot: Robot) -> FitPlan:
    """:func:`make_plan` for the aligned run ``data``."""
    return make_plan(method, Carries.of(data), robot)


_DESCRIPTIONS = {
    "joint": "joint kinematic + force nonlinear least squares (robust, noise-weighted)",
    "kinematic": "kinematic nonlinear least squares (robust, noise-weighted)",
    "force": "force-balance nonlinear least squares (robust, noise-weighted)",
    "rls": "recursive least squares",
    "gradient": "normalised gradient law",
    "kalman": "Kalman filter on random-walk parameters",
    "ukf": "unscented Kalman filter on the kinematic model",
    "selfcal": "self-calibration: cable lengths alone, platform poses as unknowns",
}


def describe(estimator: str, friction: Friction) -> str:
    """The ``estimator`` line of the ``[identification]`` table."""
    base = _DESCRIPTIONS[estimator]
    if friction == "dynamics":
        base += "; friction from the dynamics"
    elif friction == "load_cells":
        base += "; friction by weighted linear least squares on measured - command"
    return base


__all__ = [
    "FORCE_GAIN",
    "METHODS",
    "NOTE_DYNAMICS_LOAD_CELLS",
    "NOTE_DYNAMICS_NO_TABLES",
    "OFFLINE",
    "RECURSIVE",
    "Carries",
    "FitPlan",
    "check_method",
    "describe",
    "make_plan",
    "plan_for",
]
