"""Robot model: frozen dataclasses for robots, cables and their friction.

A robot is a point-mass platform (planar, ``dimension = 2``, or spatial, ``dimension = 3``)
pulled by ``n >= dimension + 1`` cables from fixed anchors. The file format is fixed by
``CONTRACT.md``; cableid adds ``*_std`` keys beside identified values and an
``[identification]`` table in calibrated files, and keeps any other keys it does not know
(in :attr:`Robot.extra` / :attr:`Cable.extra`) so that a read-write round trip loses nothing.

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

FRICTION_IDENTIFIED = ("static_neg", "coulomb_neg", "static_pos", "coulomb_pos", "viscous")
"""Names of the five friction parameters that are identified (linear in the model)."""

FRICTION_CONSTANTS = ("stribeck_velocity_1", "stribeck_velocity_2", "deadband")
"""Names of the friction constants that are given, not identified."""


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
class Cable:
    """One cable: its anchor [m], encoder length offset [m], tension bounds [N] and friction."""

    name: str
    anchor: np.ndarray
    length_offset: float = 0.0
    tension_min: float = 0.0
    tension_max: float = math.inf
    friction: StribeckFriction | None = None
    anchor_std: np.ndarray | None = None
    length_offset_std: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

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


@dataclass(frozen=True)
class Robot:
    """A cable robot with a point-mass platform.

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
        ``n >= dimension + 1`` cables with distinct names and anchors.
    identification : dict or None
        The ``[identification]`` table of a calibrated file.
    extra : dict
        Top-level keys cableid does not interpret, kept for round trips.
    """

    name: str
    dimension: int
    mass: float
    gravity: np.ndarray
    cables: tuple[Cable, ...]
    identification: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.dimension, bool) or self.dimension not in (2, 3):
            raise RobotFileError(f"dimension must be 2 or 3, got {self.dimension!r}")
        mass = finite_number(self.mass, name="mass")
        if mass <= 0:
            raise RobotFileError(f"mass must be positive, got {self.mass}")
        object.__setattr__(self, "mass", mass)
        d = self.dimension
        object.__setattr__(self, "gravity", _frozen_array(self.gravity, name="gravity", size=d))
        cables = tuple(self.cables)
        if len(cables) < d + 1:
            raise RobotFileError(
                f"a {d}-D robot needs at least {d + 1} cables, got {len(cables)}"
            )
        seen: set[str] = set()
        for c in cables:
            if c.name in seen:
                raise RobotFileError(f"duplicate cable name {c.name!r}")
            seen.add(c.name)
            if c.anchor.shape[0] != d:
                raise RobotFileError(
                    f"cable {c.name!r} anchor has {c.anchor.shape[0]} components, "
                    f"expected {d} (dimension = {d})"
                )
        anchors = np.stack([c.anchor for c in cables])
        dist = np.linalg.norm(anchors[:, None, :] - anchors[None, :, :], axis=-1)
        dist[np.diag_indices(len(cables))] = np.inf
        if np.min(dist) < 1e-9:
            i, j = np.unravel_index(np.argmin(dist), dist.shape)
            raise RobotFileError(
                f"cables {cables[i].name!r} and {cables[j].name!r} share the same anchor"
            )
        object.__setattr__(self, "cables", cables)
        if self.identification is not None:
            object.__setattr__(self, "identification", dict(self.identification))
        object.__setattr__(self, "extra", dict(self.extra))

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

    def cable_index(self, name: str) -> int:
        """Index of the cable called ``name``; raises ``KeyError`` if there is none."""
        for i, c in enumerate(self.cables):
            if c.name == name:
                return i
        raise KeyError(name)

    # -- derived robots ---------------------------------------------------------------------
    def with_anchors(
        self, anchors: np.ndarray, anchor_std: np.ndarray | None = None
    ) -> Robot:
        """Return a copy with anchors (n, d) and optionally their standard deviations replaced."""
        anchors = np.asarray(anchors, dtype=float)
        if anchors.shape != (self.n_cables, self.dimension):
            raise RobotFileError(
                f"anchors must have shape {(self.n_cables, self.dimension)}, got {anchors.shape}"
            )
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


__all__ = [
    "FRICTION_CONSTANTS",
    "FRICTION_IDENTIFIED",
    "Cable",
    "Robot",
    "StribeckFriction",
    "finite_number",
    "upper_bound",
]
