"""Robot model: frozen dataclasses for robots, cables and what a cable may carry.

A robot's platform is a point mass (``platform = "point"``, the default) or a rigid body
(``platform = "rigid"``: an ``inertia`` and per cable an ``attachment`` in the platform frame),
planar (``dimension = 2``) or spatial (``dimension = 3``), pulled by cables from anchors. A
cable may also run over a swivelling :class:`Pulley` at its anchor, stretch with an
``axial_stiffness`` (EA), be wound on a :class:`Spool` whose encoder measures motor rotation, and
carry a :class:`CablePrior` (how well the nominal values are known). The contract's keys are in
``docs/contract.md``; the keys beyond it are documented there ("Keys beyond the contract") and
in ``docs/model.md``. cableid adds ``*_std`` keys beside identified values and an
``[identification]`` table in calibrated files, and keeps any other keys it does not know
(in the ``extra`` mappings) so that a read-write round trip loses nothing.

Minimum cable counts: a point mass needs ``dimension + 1`` cables; a rigid planar platform 3;
a rigid spatial platform 6, or 3 when gravity is non-zero (a suspended robot, where gravity
provides the missing constraint in the workspace's interior).

Models are frozen dataclasses that check shapes and signs once, where they are made; the
maths elsewhere assumes valid robots.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from cableid.errors import RobotFileError
from cableid.model.pulley import default_pulley_axes

FRICTION_IDENTIFIED = ("static_neg", "coulomb_neg", "static_pos", "coulomb_pos", "viscous")
"""Names of the five friction parameters that are identified (linear in the model)."""

FRICTION_CONSTANTS = ("stribeck_velocity_1", "stribeck_velocity_2", "deadband")
"""Names of the friction constants that are given, not identified."""

PLATFORMS = ("point", "rigid")
"""Values of the robot file's ``platform`` key."""

ENCODER_UNITS = ("rad", "counts")
"""Values of a spool's ``encoder`` key: what the cable-state ``position`` of that cable holds."""

SPOOL_PARAMETERS = ("radius", "buildup")
"""The spool parameters a file may list in ``identify``."""

PRIOR_KEYS = ("anchor", "length_offset", "attachment", "axial_stiffness", "spool_radius",
              "spool_buildup", "pulley_axis")
"""Keys of a ``[cables.prior]`` table (prior standard deviations of the nominal values)."""

UNIT_TOLERANCE = 1e-3
"""How far from 1 the norm of a pulley axis or a start quaternion may be (they are normalised)."""


def _frozen_array(values: Any, *, name: str, size: int | None = None) -> np.ndarray:
    arr = np.array(values, dtype=float)
    if arr.ndim != 1:
        raise RobotFileError(f"{name} must be a vector, got an array of shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise RobotFileError(
            f"{name} has {arr.shape[0]} components, expected {size} (dimension = {size})"
        )
    if not np.all(np.isfinite(arr)):
        raise RobotFileError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def upper_bound(value: Any, *, name: str) -> float:
    """A finite number or +inf (an unbounded cable)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise RobotFileError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or v == -math.inf:
        raise RobotFileError(f"{name} must be a number or inf, got {value!r}")
    return v


def finite_number(value: Any, *, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise RobotFileError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise RobotFileError(f"{name} must be finite, got {value!r}")
    return v


def _positive(value: Any, *, name: str) -> float:
    v = finite_number(value, name=name)
    if v <= 0:
        raise RobotFileError(f"{name} must be positive, got {value!r}")
    return v


def _std(value: Any, *, name: str) -> float | None:
    """An optional standard deviation: None, or a finite number >= 0."""
    if value is None:
        return None
    v = finite_number(value, name=name)
    if v < 0:
        raise RobotFileError(f"{name} must be >= 0, got {value!r}")
    return v


def _std_vector(value: Any, *, name: str, size: int | None = None) -> np.ndarray | None:
    if value is None:
        return None
    arr = _frozen_array(value, name=name, size=size)
    if np.any(arr < 0):
        raise RobotFileError(f"{name} must be >= 0, got {arr.tolist()}")
    return arr


def _prior_std(value: Any, *, name: str) -> float | None:
    """A prior standard deviation: None (no prior), a number >= 0, or inf (no information)."""
    if value is None:
        return None
    v = upper_bound(value, name=name)
    if v < 0:
        raise RobotFileError(f"{name} must be >= 0 (0: known exactly), got {value!r}")
    return v


def _prior_vector(value: Any, *, name: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.array(value, dtype=float)
    if arr.ndim != 1:
        raise RobotFileError(f"{name} must be a vector, got an array of shape {arr.shape}")
    if np.any(np.isnan(arr)) or np.any(arr < 0):
        raise RobotFileError(f"{name} must be >= 0 (0: known exactly, inf: unknown), "
                             f"got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _unit_vector(value: Any, *, name: str) -> np.ndarray:
    arr = _frozen_array(value, name=name)
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise RobotFileError(f"{name} must be a unit vector, got {arr.tolist()} (norm {norm:.6g})")
    return arr


def _integer(value: Any, *, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise RobotFileError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise RobotFileError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def _extra(value: Mapping[str, Any]) -> dict[str, Any]:
    return dict(value)


@dataclass(frozen=True)
class StribeckFriction:
    """Winch friction model ``stribeck`` (thesis eq. 5.10), one set per cable.

    ``f(v)`` for ``v = l_dot`` [m/s], in N; see :func:`cableid.model.friction.stribeck_force`.
    ``static_neg`` and ``coulomb_neg`` are negative numbers (friction opposes reeling in).
    ``*_std`` hold standard deviations of identified values (``None`` when not identified).
    """

    static_neg: float
    coulomb_neg: float
    static_pos: float
    coulomb_pos: float
    viscous: float
    stribeck_velocity_1: float
    stribeck_velocity_2: float
    deadband: float
    static_neg_std: float | None = None
    coulomb_neg_std: float | None = None
    static_pos_std: float | None = None
    coulomb_pos_std: float | None = None
    viscous_std: float | None = None
    model: str = "stribeck"

    def __post_init__(self) -> None:
        if self.model != "stribeck":
            raise RobotFileError(f"friction.model must be 'stribeck', got {self.model!r}")
        for f in fields(self):
            if f.name == "model":
                continue
            v = getattr(self, f.name)
            if v is None and f.name.endswith("_std"):
                continue
            object.__setattr__(self, f.name, finite_number(v, name=f"friction.{f.name}"))
        for name in ("stribeck_velocity_1", "stribeck_velocity_2"):
            if getattr(self, name) <= 0:
                raise RobotFileError(
                    f"friction.{name} must be positive, got {getattr(self, name)}"
                )
        if self.deadband < 0:
            raise RobotFileError(f"friction.deadband must be >= 0, got {self.deadband}")
        for name in FRICTION_IDENTIFIED:
            s = getattr(self, f"{name}_std")
            if s is not None and s < 0:
                raise RobotFileError(f"friction.{name}_std must be >= 0, got {s}")

    @property
    def theta(self) -> np.ndarray:
        """The five identified parameters as a vector, in :data:`FRICTION_IDENTIFIED` order."""
        return np.array([getattr(self, k) for k in FRICTION_IDENTIFIED])

    def with_theta(
        self, theta: Sequence[float], std: Sequence[float] | None = None
    ) -> StribeckFriction:
        """Return a copy with the identified parameters (and optionally their std) replaced.

        Where ``std`` is NaN or infinite the parameter is left as it was (not determined).
        """
        values: dict[str, Any] = dict(
            zip(FRICTION_IDENTIFIED, (float(x) for x in theta), strict=True)
        )
        if std is not None:
            # a non-finite std marks a parameter the data did not determine: value and std kept
            for k, s in zip(FRICTION_IDENTIFIED, std, strict=True):
                if math.isfinite(float(s)):
                    values[f"{k}_std"] = float(s)
                else:
                    values[k] = getattr(self, k)
        return replace(self, **values)


@dataclass(frozen=True)
class Pulley:
    """A swivelling pulley of radius ``radius`` [m] at the cable's anchor.

    The anchor is the point on the swivel ``axis`` where the cable enters the groove from the
    winch, travelling along ``+axis``; the geometry is in :mod:`cableid.model.pulley`. Without
    an ``axis`` the file asks for it to be identified (a starting guess comes from
    :func:`cableid.model.pulley.default_pulley_axes`). ``axis`` is stored as written (its norm
    within :data:`UNIT_TOLERANCE` of 1) and normalised where it is used.

    Attributes
    ----------
    radius : float
        [m], > 0.
    axis : ndarray, shape (d,), or None
        Unit swivel axis (in the robot's plane for a planar robot).
    radius_std, axis_std : float, ndarray (d,), or None
        Standard deviations of identified values (calibrated files).
    extra : dict
        Keys of the ``[cables.pulley]`` table cableid does not interpret.
    """

    radius: float
    axis: np.ndarray | None = None
    radius_std: float | None = None
    axis_std: np.ndarray | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, name="pulley.radius"))
        if self.axis is not None:
            object.__setattr__(self, "axis", _unit_vector(self.axis, name="pulley.axis"))
        object.__setattr__(self, "radius_std", _std(self.radius_std, name="pulley.radius_std"))
        size = None if self.axis is None else self.axis.shape[0]
        object.__setattr__(self, "axis_std",
                           _std_vector(self.axis_std, name="pulley.axis_std", size=size))
        object.__setattr__(self, "extra", _extra(self.extra))


@dataclass(frozen=True)
class Spool:
    """A spool or drum whose encoder measures motor rotation (see :mod:`cableid.model.spool`).

    Attributes
    ----------
    radius : float
        Winding radius [m] when the encoder reads zero, > 0.
    buildup : float
        ``d(r^2)/d(line wound)`` [m], >= 0 (0: a drum; Hangprinter's ``spool_buildup_factor``
        [mm] times lines per spool / 1000).
    line_count : int
        Lines between anchor and platform (mechanical advantage), >= 1: the cable length
        changes by ``payout / line_count``.
    encoder : {"rad", "counts"}
        Unit of the cable state's ``position`` for this cable.
    counts_per_rev : int or None
        Encoder counts per encoder revolution (required with ``encoder = "counts"``).
    gear_ratio : float
        Encoder (motor) revolutions per drum revolution, > 0 (default 1).
    direction : {1, -1}
        +1: the encoder position grows while cable pays out; -1: while it is reeled in.
    identify : tuple of str
        Which of :data:`SPOOL_PARAMETERS` identification estimates; the others are known.
    radius_std, buildup_std : float or None
        Standard deviations of identified values (calibrated files).
    extra : dict
        Keys of the ``[cables.spool]`` table cableid does not interpret.
    """

    radius: float
    buildup: float = 0.0
    line_count: int = 1
    encoder: str = "rad"
    counts_per_rev: int | None = None
    gear_ratio: float = 1.0
    direction: int = 1
    identify: tuple[str, ...] = ()
    radius_std: float | None = None
    buildup_std: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, name="spool.radius"))
        buildup = finite_number(self.buildup, name="spool.buildup")
        if buildup < 0:
            raise RobotFileError(f"spool.buildup must be >= 0, got {self.buildup!r}")
        object.__setattr__(self, "buildup", buildup)
        object.__setattr__(self, "line_count",
                           _integer(self.line_count, name="spool.line_count", minimum=1))
        if self.encoder not in ENCODER_UNITS:
            raise RobotFileError(
                f"spool.encoder must be one of {list(ENCODER_UNITS)}, got {self.encoder!r}")
        if self.encoder == "counts":
            if self.counts_per_rev is None:
                raise RobotFileError("spool.counts_per_rev is missing (encoder = 'counts')")
            object.__setattr__(self, "counts_per_rev", _integer(
                self.counts_per_rev, name="spool.counts_per_rev", minimum=1))
        elif self.counts_per_rev is not None:
            raise RobotFileError(
                f"spool.counts_per_rev is only for encoder = 'counts', got encoder = "
                f"{self.encoder!r}")
        object.__setattr__(self, "gear_ratio", _positive(self.gear_ratio,
                                                         name="spool.gear_ratio"))
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise RobotFileError(f"spool.direction must be 1 or -1, got {self.direction!r}")
        object.__setattr__(self, "direction", int(self.direction))
        if isinstance(self.identify, str) or not isinstance(self.identify, Sequence):
            raise RobotFileError(
                f"spool.identify must be a list of names from {list(SPOOL_PARAMETERS)}, "
                f"got {self.identify!r}")
        ident = tuple(self.identify)
        for k in ident:
            if k not in SPOOL_PARAMETERS:
                raise RobotFileError(
                    f"spool.identify: unknown parameter {k!r} (expected names from "
                    f"{list(SPOOL_PARAMETERS)})")
        if len(set(ident)) != len(ident):
            raise RobotFileError(f"spool.identify lists a parameter twice: {list(ident)}")
        object.__setattr__(self, "identify", ident)
        object.__setattr__(self, "radius_std", _std(self.radius_std, name="spool.radius_std"))
        object.__setattr__(self, "buildup_std", _std(self.buildup_std, name="spool.buildup_std"))
        object.__setattr__(self, "extra", _extra(self.extra))

    @property
    def angle_per_unit(self) -> float:
        """Drum radians (positive paying out) per encoder unit (rad or count)."""
        per_rev = 2.0 * math.pi if self.counts_per_rev is None else float(self.counts_per_rev)
        return self.direction * 2.0 * math.pi / (per_rev * self.gear_ratio)

    def with_values(
        self, *, radius: float | None = None, buildup: float | None = None,
        radius_std: float | None = None, buildup_std: float | None = None,
    ) -> Spool:
        """A copy with the given radius/buildup (and stds) replaced; ``None`` keeps a value."""
        changes: dict[str, Any] = {}
        for key, value in (("radius", radius), ("buildup", buildup),
                           ("radius_std", radius_std), ("buildup_std", buildup_std)):
            if value is not None:
                changes[key] = float(value)
        return replace(self, **changes)


@dataclass(frozen=True)
class CablePrior:
    """Prior standard deviations of a cable's nominal values (``[cables.prior]``).

    ``None`` (key absent): no prior, the data alone decide. ``0``: known exactly (fixed by
    construction, e.g. "anchor C is 75.5 mm below home": anchor z = -0.0755, prior z std 0).
    ``inf``: no information (per coordinate, so ``anchor = [0, inf, inf]`` fixes only x).
    These are deliberately not the ``*_std`` keys, which hold posterior stds written by
    ``identify``: a calibrated file fed back as a nominal does not become a tight prior.

    Attributes
    ----------
    anchor, attachment : ndarray, shape (d,), or None
        [m] per coordinate.
    length_offset : float or None
        [m].
    axial_stiffness : float or None
        [N].
    spool_radius, spool_buildup : float or None
        [m].
    pulley_axis : float or None
        [rad]: the angle by which the swivel axis may differ from the nominal one.
    extra : dict
        Keys of the table cableid does not interpret.
    """

    anchor: np.ndarray | None = None
    length_offset: float | None = None
    attachment: np.ndarray | None = None
    axial_stiffness: float | None = None
    spool_radius: float | None = None
    spool_buildup: float | None = None
    pulley_axis: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("anchor", "attachment"):
            object.__setattr__(self, name, _prior_vector(getattr(self, name),
                                                         name=f"prior.{name}"))
        for name in ("length_offset", "axial_stiffness", "spool_radius", "spool_buildup",
                     "pulley_axis"):
            object.__setattr__(self, name, _prior_std(getattr(self, name), name=f"prior.{name}"))
        object.__setattr__(self, "extra", _extra(self.extra))


@dataclass(frozen=True)
class StartPose:
    """The simulator's initial pose (``[start]``); absent parts default to level at the origin.

    Attributes
    ----------
    position : ndarray, shape (d,), or None
        [m].
    orientation : ndarray, shape (4,), or None
        Unit quaternion ``[x, y, z, w]`` (spatial rigid platforms), stored as written.
    yaw : float or None
        [rad] (planar rigid platforms).
    extra : dict
        Keys of the table cableid does not interpret.
    """

    position: np.ndarray | None = None
    orientation: np.ndarray | None = None
    yaw: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.position is not None:
            object.__setattr__(self, "position",
                               _frozen_array(self.position, name="start.position"))
        if self.orientation is not None:
            q = _frozen_array(self.orientation, name="start.orientation")
            if q.shape[0] != 4:
                raise RobotFileError(
                    f"start.orientation must be a quaternion [x, y, z, w], got "
                    f"{q.shape[0]} components")
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > UNIT_TOLERANCE:
                raise RobotFileError(
                    f"start.orientation must be a unit quaternion [x, y, z, w], got "
                    f"{q.tolist()} (norm {norm:.6g})")
            object.__setattr__(self, "orientation", q)
        if self.yaw is not None:
            object.__setattr__(self, "yaw", finite_number(self.yaw, name="start.yaw"))
        object.__setattr__(self, "extra", _extra(self.extra))


@dataclass(frozen=True)
class Cable:
    """One cable: anchor [m], encoder length offset [m], tension bounds [N], and optionally
    friction, a platform ``attachment`` [m] (rigid platforms), a :class:`Pulley`, an
    ``axial_stiffness`` EA [N], a :class:`Spool` and a :class:`CablePrior`.

    ``*_std`` attributes hold standard deviations of identified values (calibrated files).
    """

    name: str
    anchor: np.ndarray
    length_offset: float = 0.0
    tension_min: float = 0.0
    tension_max: float = math.inf
    friction: StribeckFriction | None = None
    anchor_std: np.ndarray | None = None
    length_offset_std: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    attachment: np.ndarray | None = None
    attachment_std: np.ndarray | None = None
    pulley: Pulley | None = None
    axial_stiffness: float | None = None
    axial_stiffness_std: float | None = None
    spool: Spool | None = None
    prior: CablePrior | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise RobotFileError(f"cable name must be a non-empty string, got {self.name!r}")
        label = f"cable {self.name!r}"
        object.__setattr__(self, "anchor", _frozen_array(self.anchor, name=f"{label} anchor"))
        d = self.anchor.shape[0]
        if self.anchor_std is not None:
            std = _frozen_array(self.anchor_std, name=f"{label} anchor_std", size=d)
            if np.any(std < 0):
                raise RobotFileError(f"{label} anchor_std must be >= 0, got {std.tolist()}")
            object.__setattr__(self, "anchor_std", std)
        object.__setattr__(
            self, "length_offset", finite_number(self.length_offset, name=f"{label} length_offset")
        )
        if self.length_offset_std is not None:
            s = finite_number(self.length_offset_std, name=f"{label} length_offset_std")
            if s < 0:
                raise RobotFileError(f"{label} length_offset_std must be >= 0, got {s}")
            object.__setattr__(self, "length_offset_std", s)
        tmin = finite_number(self.tension_min, name=f"{label} tension_min")
        tmax = upper_bound(self.tension_max, name=f"{label} tension_max")
        if tmin < 0:
            raise RobotFileError(f"{label} tension_min must be >= 0, got {tmin}")
        if tmax <= 0:
            raise RobotFileError(f"{label} tension_max must be positive, got {tmax}")
        if tmin > tmax:
            raise RobotFileError(
                f"{label} tension_min ({tmin}) is greater than tension_max ({tmax})"
            )
        object.__setattr__(self, "tension_min", tmin)
        object.__setattr__(self, "tension_max", tmax)
        object.__setattr__(self, "extra", dict(self.extra))
        self._check_optional(label)

    def _check_optional(self, label: str) -> None:
        """The keys beyond the contract: types, signs, and what each needs."""
        if self.attachment is not None:
            object.__setattr__(self, "attachment",
                               _frozen_array(self.attachment, name=f"{label} attachment"))
        if self.attachment_std is not None:
            if self.attachment is None:
                raise RobotFileError(f"{label} has attachment_std but no attachment")
            object.__setattr__(self, "attachment_std", _std_vector(
                self.attachment_std, name=f"{label} attachment_std",
                size=self.attachment.shape[0]))
        if self.axial_stiffness is not None:
            object.__setattr__(self, "axial_stiffness", _positive(
                self.axial_stiffness, name=f"{label} axial_stiffness"))
        if self.axial_stiffness_std is not None:
            if self.axial_stiffness is None:
                raise RobotFileError(f"{label} has axial_stiffness_std but no axial_stiffness")
            object.__setattr__(self, "axial_stiffness_std", _std(
                self.axial_stiffness_std, name=f"{label} axial_stiffness_std"))
        for key, kind in (("pulley", Pulley), ("spool", Spool), ("prior", CablePrior),
                          ("friction", StribeckFriction)):
            value = getattr(self, key)
            if value is not None and not isinstance(value, kind):
                raise RobotFileError(f"{label} {key} must be a {kind.__name__}, got {value!r}")
        prior = self.prior
        if prior is None:
            return
        needs = (("attachment", self.attachment, "attachment"),
                 ("axial_stiffness", self.axial_stiffness, "axial_stiffness"),
                 ("spool_radius", self.spool, "[cables.spool] table"),
                 ("spool_buildup", self.spool, "[cables.spool] table"),
                 ("pulley_axis", self.pulley, "[cables.pulley] table"))
        for key, present, what in needs:
            if getattr(prior, key) is not None and present is None:
                raise RobotFileError(f"{label} prior.{key} is given but the cable has no {what}")
        if self.spool is not None:
            for param in SPOOL_PARAMETERS:
                p_std = getattr(prior, f"spool_{param}")
                if p_std is None:
                    continue
                if param not in self.spool.identify:
                    raise RobotFileError(
                        f"{label} prior.spool_{param} is given but {param!r} is not in "
                        f"spool.identify (a parameter not identified needs no prior)")
                if p_std == 0:
                    raise RobotFileError(
                        f"{label} prior.spool_{param} is 0 (known exactly) but spool.identify "
                        f"lists {param!r}: remove one of them")


@dataclass(frozen=True)
class Robot:
    """A cable robot with a point-mass or rigid platform.

    Attributes
    ----------
    name : str
    dimension : int
        2 (planar, base x-y plane) or 3 (spatial).
    mass : float
        Platform mass [kg], positive.
    gravity : ndarray, shape (dimension,)
        Gravity acceleration [m/s^2].
    cables : tuple of Cable
        Enough cables (see the module docstring) with distinct names and distinct anchors (a
        rigid platform's cables may share an anchor when their attachments differ).
    identification : dict or None
        The ``[identification]`` table of a calibrated file.
    extra : dict
        Top-level keys cableid does not interpret, kept for round trips.
    platform : {"point", "rigid"}
        ``"rigid"``: every cable has an ``attachment`` and the robot an ``inertia``.
    inertia : ndarray or None
        Rigid platforms: about the centre of mass in the platform frame [kg m^2]; shape (3, 3)
        symmetric positive definite (spatial) or (1, 1) (planar: about the plane's normal; the
        file gives one number).
    start : StartPose or None
        The ``[start]`` table (the simulator's initial pose).
    """

    name: str
    dimension: int
    mass: float
    gravity: np.ndarray
    cables: tuple[Cable, ...]
    identification: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    platform: str = "point"
    inertia: np.ndarray | None = None
    start: StartPose | None = None

    def __post_init__(self) -> None:
        if isinstance(self.dimension, bool) or self.dimension not in (2, 3):
            raise RobotFileError(f"dimension must be 2 or 3, got {self.dimension!r}")
        mass = finite_number(self.mass, name="mass")
        if mass <= 0:
            raise RobotFileError(f"mass must be positive, got {self.mass}")
        object.__setattr__(self, "mass", mass)
        d = self.dimension
        object.__setattr__(self, "gravity", _frozen_array(self.gravity, name="gravity", size=d))
        if self.platform not in PLATFORMS:
            raise RobotFileError(
                f"platform must be one of {list(PLATFORMS)}, got {self.platform!r}")
        rigid = self.platform == "rigid"
        object.__setattr__(self, "inertia", self._checked_inertia(rigid))
        cables = tuple(self.cables)
        minimum = self._minimum_cables()
        if len(cables) < minimum:
            what = f"a {d}-D robot" if not rigid else f"a rigid {d}-D platform"
            raise RobotFileError(f"{what} needs at least {minimum} cables, got {len(cables)}")
        seen: set[str] = set()
        for c in cables:
            if c.name in seen:
                raise RobotFileError(f"duplicate cable name {c.name!r}")
            seen.add(c.name)
            self._check_cable(c, rigid)
        self._check_distinct(cables, rigid)
        object.__setattr__(self, "cables", cables)
        self._check_start(rigid)
        if self.identification is not None:
            object.__setattr__(self, "identification", dict(self.identification))
        object.__setattr__(self, "extra", dict(self.extra))

    # -- validation -------------------------------------------------------------------------
    def _minimum_cables(self) -> int:
        d = self.dimension
        if self.platform == "point":
            return d + 1
        if d == 2:
            return 3
        return 3 if np.any(self.gravity != 0) else 6

    def _checked_inertia(self, rigid: bool) -> np.ndarray | None:
        if self.inertia is None:
            if rigid:
                raise RobotFileError("missing key 'inertia' (platform = 'rigid' needs one)")
            return None
        if not rigid:
            raise RobotFileError("inertia is only for platform = 'rigid' (platform is 'point')")
        if self.dimension == 2:
            value = self.inertia
            if isinstance(value, np.ndarray) and value.size == 1:
                value = value.reshape(()).item()
            if not isinstance(value, int | float | np.floating | np.integer) or isinstance(
                    value, bool):
                raise RobotFileError(
                    f"inertia of a planar platform is one number [kg m^2] (about the plane's "
                    f"normal), got {value!r}")
            v = _positive(value, name="inertia")
            arr = np.array([[v]])
        else:
            try:
                arr = np.array(self.inertia, dtype=float)
            except (TypeError, ValueError):
                raise RobotFileError(
                    f"inertia must be a 3x3 matrix (rows) [kg m^2], got {self.inertia!r}"
                ) from None
            if arr.shape != (3, 3):
                raise RobotFileError(
                    f"inertia of a spatial platform must be a 3x3 matrix (rows) [kg m^2], got "
                    f"shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise RobotFileError(f"inertia must be finite, got {arr.tolist()}")
            scale = float(np.max(np.abs(arr)))
            if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-9 * max(scale, 1e-300)):
                raise RobotFileError(f"inertia must be symmetric, got {arr.tolist()}")
            eig = np.linalg.eigvalsh(0.5 * (arr + arr.T))
            if eig[0] <= 0:
                raise RobotFileError(
                    f"inertia must be positive definite, got eigenvalues "
                    f"{[float(f'{e:.6g}') for e in eig]}")
        arr.setflags(write=False)
        return arr

    def _check_cable(self, c: Cable, rigid: bool) -> None:
        d = self.dimension
        label = f"cable {c.name!r}"

        def size(value: np.ndarray | None, what: str) -> None:
            if value is not None and value.shape[0] != d:
                raise RobotFileError(
                    f"{label} {what} has {value.shape[0]} components, expected {d} "
                    f"(dimension = {d})")

        size(c.anchor, "anchor")
        size(c.anchor_std, "anchor_std")
        size(c.attachment, "attachment")
        if rigid and c.attachment is None:
            raise RobotFileError(
                f"{label}: missing key 'attachment' (platform = 'rigid' needs one per cable)")
        if not rigid and c.attachment is not None:
            raise RobotFileError(
                f"{label} attachment is only for platform = 'rigid' (platform is 'point')")
        if c.pulley is not None:
            size(c.pulley.axis, "pulley.axis")
            size(c.pulley.axis_std, "pulley.axis_std")
        if c.prior is not None:
            size(c.prior.anchor, "prior.anchor")
            size(c.prior.attachment, "prior.attachment")

    def _check_distinct(self, cables: tuple[Cable, ...], rigid: bool) -> None:
        anchors = np.stack([c.anchor for c in cables])
        dist = np.linalg.norm(anchors[:, None, :] - anchors[None, :, :], axis=-1)
        if rigid:  # cables may share an anchor when their attachments differ
            att = np.stack([np.asarray(c.attachment) for c in cables])
            dist = dist + np.linalg.norm(att[:, None, :] - att[None, :, :], axis=-1)
        dist[np.diag_indices(len(cables))] = np.inf
        if np.min(dist) < 1e-9:
            i, j = np.unravel_index(np.argmin(dist), dist.shape)
            what = "the same anchor and attachment" if rigid else "the same anchor"
            raise RobotFileError(f"cables {cables[i].name!r} and {cables[j].name!r} share {what}")

    def _check_start(self, rigid: bool) -> None:
        st = self.start
        if st is None:
            return
        if not isinstance(st, StartPose):
            raise RobotFileError(f"start must be a StartPose, got {st!r}")
        d = self.dimension
        if st.position is not None and st.position.shape[0] != d:
            raise RobotFileError(
                f"start.position has {st.position.shape[0]} components, expected {d} "
                f"(dimension = {d})")
        if st.orientation is not None:
            if not rigid or d != 3:
                raise RobotFileError(
                    "start.orientation is only for a spatial rigid platform (planar rigid "
                    "platforms give start.yaw)")
        if st.yaw is not None and (not rigid or d != 2):
            raise RobotFileError(
                "start.yaw is only for a planar rigid platform (spatial ones give "
                "start.orientation)")

    # -- convenient array views -------------------------------------------------------------
    @property
    def n_cables(self) -> int:
        """Number of cables ``n``."""
        return len(self.cables)

    @property
    def cable_names(self) -> tuple[str, ...]:
        """Cable names in file order."""
        return tuple(c.name for c in self.cables)

    @property
    def anchors(self) -> np.ndarray:
        """Anchor positions [m], shape (n, d)."""
        return np.stack([c.anchor for c in self.cables])

    @property
    def length_offsets(self) -> np.ndarray:
        """Encoder length offsets [m], shape (n,)."""
        return np.array([c.length_offset for c in self.cables])

    @property
    def tension_min(self) -> np.ndarray:
        """Lower tension bounds [N], shape (n,)."""
        return np.array([c.tension_min for c in self.cables])

    @property
    def tension_max(self) -> np.ndarray:
        """Upper tension bounds [N], shape (n,)."""
        return np.array([c.tension_max for c in self.cables])

    @property
    def has_friction(self) -> bool:
        """True when every cable has a friction table."""
        return all(c.friction is not None for c in self.cables)

    @property
    def is_rigid(self) -> bool:
        """True for ``platform = "rigid"``."""
        return self.platform == "rigid"

    @property
    def dof(self) -> int:
        """Degrees of freedom of the platform: 2/3 (point mass), 3 (planar rigid), 6 (spatial)."""
        if not self.is_rigid:
            return self.dimension
        return 3 if self.dimension == 2 else 6

    @property
    def n_rotations(self) -> int:
        """Rotational degrees of freedom: 0 (point mass), 1 (planar rigid), 3 (spatial rigid)."""
        return self.dof - self.dimension

    @property
    def attachments(self) -> np.ndarray:
        """Platform-frame attachment points ``b_i`` [m], shape (n, d); zeros for a point mass."""
        if not self.is_rigid:
            return np.zeros((self.n_cables, self.dimension))
        return np.stack([np.asarray(c.attachment) for c in self.cables])

    @property
    def inertia_matrix(self) -> np.ndarray:
        """Rotational inertia [kg m^2], shape (n_rotations, n_rotations): (0, 0) for a point
        mass, (1, 1) planar, (3, 3) spatial (about the centre of mass, platform frame)."""
        if self.inertia is None:
            return np.zeros((0, 0))
        return np.array(self.inertia)

    @property
    def has_pulleys(self) -> bool:
        """True when any cable runs over a pulley."""
        return any(c.pulley is not None for c in self.cables)

    @property
    def pulley_radii(self) -> np.ndarray:
        """Pulley radii [m], shape (n,); 0 for cables without a pulley."""
        return np.array([0.0 if c.pulley is None else c.pulley.radius for c in self.cables])

    @property
    def pulley_axis_given(self) -> np.ndarray:
        """(n,) bool: the file gives the cable's swivel axis (False: none, or to identify)."""
        return np.array([c.pulley is not None and c.pulley.axis is not None
                         for c in self.cables])

    @property
    def pulley_axes(self) -> np.ndarray:
        """Unit swivel axes, shape (n, d): the file's (normalised), else the starting guess of
        :func:`cableid.model.pulley.default_pulley_axes` about the anchors' centroid; NaN rows
        for cables without a pulley."""
        anchors = self.anchors
        guess = default_pulley_axes(anchors, anchors.mean(axis=0), self.gravity)
        out = np.full((self.n_cables, self.dimension), np.nan)
        for i, c in enumerate(self.cables):
            if c.pulley is None:
                continue
            if c.pulley.axis is None:
                out[i] = guess[i]
            else:
                out[i] = c.pulley.axis / np.linalg.norm(c.pulley.axis)
        return out

    @property
    def has_elastic_cables(self) -> bool:
        """True when any cable has an ``axial_stiffness``."""
        return any(c.axial_stiffness is not None for c in self.cables)

    @property
    def axial_stiffness(self) -> np.ndarray:
        """Axial stiffness EA [N], shape (n,); inf for rigid (inextensible) cables."""
        return np.array([math.inf if c.axial_stiffness is None else c.axial_stiffness
                         for c in self.cables])

    @property
    def has_spools(self) -> bool:
        """True when any cable's encoder measures motor rotation through a spool."""
        return any(c.spool is not None for c in self.cables)

    @property
    def spools(self) -> tuple[Spool | None, ...]:
        """Each cable's spool (or None), in file order."""
        return tuple(c.spool for c in self.cables)

    @property
    def start_position(self) -> np.ndarray:
        """The simulator's initial position [m], shape (d,) (default the origin)."""
        if self.start is None or self.start.position is None:
            return np.zeros(self.dimension)
        return np.array(self.start.position)

    @property
    def start_orientation(self) -> np.ndarray:
        """The initial orientation: quaternion ``[x, y, z, w]`` (4,) for a spatial robot, yaw
        [rad] as shape () for a planar one (default level: identity / 0); a point mass gives
        the identity too."""
        if self.dimension == 2:
            yaw = 0.0 if self.start is None or self.start.yaw is None else self.start.yaw
            return np.array(yaw)
        if self.start is None or self.start.orientation is None:
            return np.array([0.0, 0.0, 0.0, 1.0])
        q = np.array(self.start.orientation)
        return q / np.linalg.norm(q)

    def prior_std(self, key: str) -> np.ndarray:
        """Prior standard deviations of one kind of parameter, inf where no prior is given.

        Parameters
        ----------
        key : str
            One of :data:`PRIOR_KEYS`.

        Returns
        -------
        ndarray
            Shape (n, d) for ``anchor`` and ``attachment``, (n,) otherwise. ``0``: known
            exactly; ``inf``: no prior (the information ``1 / std^2`` is then 0).
        """
        if key not in PRIOR_KEYS:
            raise RobotFileError(f"unknown prior {key!r}, expected one of {list(PRIOR_KEYS)}")
        vector = key in ("anchor", "attachment")
        shape: tuple[int, ...] = (self.n_cables, self.dimension) if vector else (self.n_cables,)
        out = np.full(shape, math.inf)
        for i, c in enumerate(self.cables):
            value = None if c.prior is None else getattr(c.prior, key)
            if value is not None:
                out[i] = value
        return out

    def cable_index(self, name: str) -> int:
        """Index of the cable called ``name``; raises ``KeyError`` if there is none."""
        for i, c in enumerate(self.cables):
            if c.name == name:
                return i
        raise KeyError(name)

    # -- derived robots ---------------------------------------------------------------------
    def _vectors(self, values: Any, name: str) -> np.ndarray:
        arr = np.asarray(values, dtype=float)
        if arr.shape != (self.n_cables, self.dimension):
            raise RobotFileError(
                f"{name} must have shape {(self.n_cables, self.dimension)}, got {arr.shape}")
        return arr

    def _scalars(self, values: Any, name: str) -> np.ndarray:
        arr = np.asarray(values, dtype=float)
        if arr.shape != (self.n_cables,):
            raise RobotFileError(f"{name} must have shape {(self.n_cables,)}, got {arr.shape}")
        return arr

    def with_anchors(
        self, anchors: np.ndarray, anchor_std: np.ndarray | None = None
    ) -> Robot:
        """Return a copy with anchors (n, d) and optionally their standard deviations replaced."""
        anchors = self._vectors(anchors, "anchors")
        cables = tuple(
            replace(
                c,
                anchor=anchors[i],
                anchor_std=None if anchor_std is None else np.asarray(anchor_std)[i],
            )
            for i, c in enumerate(self.cables)
        )
        return replace(self, cables=cables)

    def with_length_offsets(
        self, offsets: np.ndarray, std: np.ndarray | None = None
    ) -> Robot:
        """Return a copy with length offsets (n,) and optionally their std replaced."""
        offsets = np.asarray(offsets, dtype=float).reshape(self.n_cables)
        cables = tuple(
            replace(
                c,
                length_offset=float(offsets[i]),
                length_offset_std=None if std is None else float(np.asarray(std)[i]),
            )
            for i, c in enumerate(self.cables)
        )
        return replace(self, cables=cables)

    def with_friction(self, frictions: Sequence[StribeckFriction | None]) -> Robot:
        """Return a copy with one friction model (or ``None``) per cable."""
        if len(frictions) != self.n_cables:
            raise RobotFileError(f"expected {self.n_cables} friction models, got {len(frictions)}")
        cables = tuple(replace(c, friction=f) for c, f in zip(self.cables, frictions, strict=True))
        return replace(self, cables=cables)

    def with_attachments(
        self, attachments: np.ndarray, std: np.ndarray | None = None
    ) -> Robot:
        """Return a copy with attachments (n, d) [m] and optionally their std (n, d) replaced.

        The robot must be rigid (a point mass has no attachments: see :meth:`as_rigid`).
        """
        if not self.is_rigid:
            raise RobotFileError("with_attachments needs platform = 'rigid'")
        values = self._vectors(attachments, "attachments")
        stds = None if std is None else self._vectors(std, "attachment std")
        cables = tuple(
            replace(c, attachment=values[i], attachment_std=None if stds is None else stds[i])
            for i, c in enumerate(self.cables)
        )
        return replace(self, cables=cables)

    def with_stiffness(
        self, stiffness: np.ndarray | None, std: np.ndarray | None = None
    ) -> Robot:
        """Return a copy with axial stiffnesses EA (n,) [N] and optionally their std replaced.

        ``inf`` entries (or ``stiffness=None`` for all) make a cable rigid (no key).
        """
        values = (np.full(self.n_cables, math.inf) if stiffness is None
                  else self._scalars(stiffness, "stiffness"))
        stds = None if std is None else self._scalars(std, "stiffness std")
        cables = []
        for i, c in enumerate(self.cables):
            ea = None if math.isinf(values[i]) else float(values[i])
            s = None if stds is None or ea is None else float(stds[i])
            cables.append(replace(c, axial_stiffness=ea, axial_stiffness_std=s))
        return replace(self, cables=tuple(cables))

    def with_spools(self, spools: Sequence[Spool | None]) -> Robot:
        """Return a copy with one spool (or ``None``) per cable (see :meth:`Spool.with_values`)."""
        if len(spools) != self.n_cables:
            raise RobotFileError(f"expected {self.n_cables} spools, got {len(spools)}")
        cables = tuple(replace(c, spool=s) for c, s in zip(self.cables, spools, strict=True))
        return replace(self, cables=cables)

    def with_pulley_axes(
        self, axes: np.ndarray, std: np.ndarray | None = None
    ) -> Robot:
        """Return a copy with the swivel axes (n, d) (normalised) and optionally their std.

        Rows of cables without a pulley are ignored (they may be NaN).
        """
        values = self._vectors(axes, "pulley axes")
        stds = None if std is None else self._vectors(std, "pulley axis std")
        cables = []
        for i, c in enumerate(self.cables):
            if c.pulley is None:
                cables.append(c)
                continue
            axis = values[i] / np.linalg.norm(values[i])
            pulley = replace(c.pulley, axis=axis, axis_std=None if stds is None else stds[i])
            cables.append(replace(c, pulley=pulley))
        return replace(self, cables=tuple(cables))

    def as_rigid(self, attachments: np.ndarray, inertia: Any) -> Robot:
        """The same robot with a rigid platform: attachments (n, d) [m] and inertia [kg m^2]
        (a 3x3 matrix, or one number for a planar robot)."""
        values = self._vectors(attachments, "attachments")
        cables = tuple(replace(c, attachment=values[i]) for i, c in enumerate(self.cables))
        return replace(self, platform="rigid", inertia=inertia, cables=cables)

    def as_point_mass(self) -> Robot:
        """The same robot with its platform taken as a point mass (attachments, inertia, priors
        on attachments and start orientation dropped) — to compare with the rigid model."""
        if not self.is_rigid:
            return self
        cables = []
        for c in self.cables:
            prior = c.prior
            if prior is not None and prior.attachment is not None:
                prior = replace(prior, attachment=None)
            cables.append(replace(c, attachment=None, attachment_std=None, prior=prior))
        start = self.start
        if start is not None:
            start = replace(start, orientation=None, yaw=None)
        return replace(self, platform="point", inertia=None, cables=tuple(cables), start=start)

    def without_pulleys(self) -> Robot:
        """The same robot with every pulley removed (cables from the anchor points)."""
        cables = []
        for c in self.cables:
            prior = c.prior
            if prior is not None and prior.pulley_axis is not None:
                prior = replace(prior, pulley_axis=None)
            cables.append(replace(c, pulley=None, prior=prior))
        return replace(self, cables=tuple(cables))

    def without_elasticity(self) -> Robot:
        """The same robot with every cable taken as rigid (no ``axial_stiffness``)."""
        cables = []
        for c in self.cables:
            prior = c.prior
            if prior is not None and prior.axial_stiffness is not None:
                prior = replace(prior, axial_stiffness=None)
            cables.append(replace(c, axial_stiffness=None, axial_stiffness_std=None, prior=prior))
        return replace(self, cables=tuple(cables))


__all__ = [
    "ENCODER_UNITS",
    "FRICTION_CONSTANTS",
    "FRICTION_IDENTIFIED",
    "PLATFORMS",
    "PRIOR_KEYS",
    "SPOOL_PARAMETERS",
    "UNIT_TOLERANCE",
    "Cable",
    "CablePrior",
    "Pulley",
    "Robot",
    "Spool",
    "StartPose",
    "StribeckFriction",
    "finite_number",
    "upper_bound",
]
