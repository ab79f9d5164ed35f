"""Robot model and TOML robot files.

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
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from cableid._files import atomic_output, check_readable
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


def _upper_bound(value: Any, *, name: str) -> float:
    """A finite number or +inf (an unbounded cable)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise RobotFileError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or v == -math.inf:
        raise RobotFileError(f"{name} must be a number or inf, got {value!r}")
    return v


def _finite(value: Any, *, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise RobotFileError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise RobotFileError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class StribeckFriction:
    """Winch friction model ``stribeck`` (thesis eq. 5.10), one set per cable.

    ``f(v)`` for ``v = l_dot`` [m/s], in N; see :func:`cableid.friction.stribeck_force`.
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
            object.__setattr__(self, f.name, _finite(v, name=f"friction.{f.name}"))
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
            self, "length_offset", _finite(self.length_offset, name=f"{label} length_offset")
        )
        if self.length_offset_std is not None:
            s = _finite(self.length_offset_std, name=f"{label} length_offset_std")
            if s < 0:
                raise RobotFileError(f"{label} length_offset_std must be >= 0, got {s}")
            object.__setattr__(self, "length_offset_std", s)
        tmin = _finite(self.tension_min, name=f"{label} tension_min")
        tmax = _upper_bound(self.tension_max, name=f"{label} tension_max")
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
        mass = _finite(self.mass, name="mass")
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


# -- TOML (de)serialisation -----------------------------------------------------------------
_CABLE_KEYS = {
    "name", "anchor", "length_offset", "tension_min", "tension_max", "friction",
    "anchor_std", "length_offset_std",
}
_ROBOT_KEYS = {"name", "dimension", "mass", "gravity", "cables", "identification"}
_REQUIRED_ROBOT = ("name", "dimension", "mass", "gravity", "cables")
_REQUIRED_CABLE = ("name", "anchor", "length_offset", "tension_min", "tension_max")
_FRICTION_REQUIRED = ("model", *FRICTION_IDENTIFIED, *FRICTION_CONSTANTS)


def robot_from_dict(data: Mapping[str, Any]) -> Robot:
    """Build a :class:`Robot` from the parsed contents of a robot file.

    Raises
    ------
    RobotFileError
        Naming the missing or invalid key and the value found.
    """
    for key in _REQUIRED_ROBOT:
        if key not in data:
            raise RobotFileError(f"missing key {key!r}")
    if not isinstance(data["name"], str):
        raise RobotFileError(f"name must be a string, got {data['name']!r}")
    dim = data["dimension"]
    if isinstance(dim, bool) or not isinstance(dim, int) or dim not in (2, 3):
        raise RobotFileError(f"dimension must be 2 or 3, got {dim!r}")
    raw_cables = data["cables"]
    if not isinstance(raw_cables, list) or not all(isinstance(c, dict) for c in raw_cables):
        raise RobotFileError("cables must be an array of tables ([[cables]])")
    gravity = data["gravity"]
    if not isinstance(gravity, list):
        raise RobotFileError(f"gravity must be a vector of {dim} numbers, got {gravity!r}")
    _check_vector(gravity, "gravity", dim)
    cables = []
    for k, raw in enumerate(raw_cables):
        label = f"cables[{k}]" + (f" ({raw['name']!r})" if "name" in raw else "")
        for key in _REQUIRED_CABLE:
            if key not in raw:
                raise RobotFileError(f"{label}: missing key {key!r}")
        if not isinstance(raw["name"], str):
            raise RobotFileError(f"{label}: name must be a string, got {raw['name']!r}")
        _check_vector(raw["anchor"], f"{label}.anchor", dim)
        if "anchor_std" in raw:
            _check_vector(raw["anchor_std"], f"{label}.anchor_std", dim)
        friction = None
        if "friction" in raw:
            friction = _friction_from_dict(raw["friction"], label)
        for key in ("length_offset", "tension_min", "length_offset_std"):
            if key in raw:
                _finite(raw[key], name=f"{label}.{key}")
        _upper_bound(raw["tension_max"], name=f"{label}.tension_max")
        cables.append(
            Cable(
                name=raw["name"],
                anchor=np.asarray(raw["anchor"], dtype=float),
                length_offset=raw["length_offset"],
                tension_min=raw["tension_min"],
                tension_max=raw["tension_max"],
                friction=friction,
                anchor_std=raw.get("anchor_std"),
                length_offset_std=raw.get("length_offset_std"),
                extra={k: v for k, v in raw.items() if k not in _CABLE_KEYS},
            )
        )
    ident = data.get("identification")
    if ident is not None and not isinstance(ident, dict):
        raise RobotFileError("identification must be a table")
    return Robot(
        name=data["name"],
        dimension=dim,
        mass=_finite(data["mass"], name="mass"),
        gravity=np.asarray(gravity, dtype=float),
        cables=tuple(cables),
        identification=ident,
        extra={k: v for k, v in data.items() if k not in _ROBOT_KEYS},
    )


def _check_vector(value: Any, name: str, size: int) -> None:
    if not isinstance(value, list):
        raise RobotFileError(f"{name} must be a vector of {size} numbers, got {value!r}")
    if len(value) != size:
        raise RobotFileError(
            f"{name} has {len(value)} components, expected {size} (dimension = {size})"
        )
    for i, v in enumerate(value):
        _finite(v, name=f"{name}[{i}]")


def _friction_from_dict(raw: Any, label: str) -> StribeckFriction:
    if not isinstance(raw, dict):
        raise RobotFileError(f"{label}.friction must be a table")
    for key in _FRICTION_REQUIRED:
        if key not in raw:
            raise RobotFileError(f"{label}.friction: missing key {key!r}")
    if raw["model"] != "stribeck":
        raise RobotFileError(
            f"{label}.friction.model must be 'stribeck', got {raw['model']!r}"
        )
    known = {f.name for f in fields(StribeckFriction)}
    kwargs = {k: v for k, v in raw.items() if k in known}
    for k, v in kwargs.items():
        if k != "model" and v is not None:
            _finite(v, name=f"{label}.friction.{k}")
    try:
        return StribeckFriction(**kwargs)
    except RobotFileError as err:
        raise RobotFileError(f"{label}: {err}") from None


def robot_to_dict(robot: Robot) -> dict[str, Any]:
    """The robot as a TOML-ready dict (contract keys first, ``_std`` keys beside values)."""
    out: dict[str, Any] = {
        "name": robot.name,
        "dimension": robot.dimension,
        "mass": robot.mass,
        "gravity": [float(g) for g in robot.gravity],
    }
    out.update(_plain(dict(robot.extra)))
    cables = []
    for c in robot.cables:
        entry: dict[str, Any] = {"name": c.name, "anchor": [float(a) for a in c.anchor]}
        if c.anchor_std is not None:
            entry["anchor_std"] = [float(s) for s in c.anchor_std]
        entry["length_offset"] = c.length_offset
        if c.length_offset_std is not None:
            entry["length_offset_std"] = c.length_offset_std
        entry["tension_min"] = c.tension_min
        entry["tension_max"] = c.tension_max
        entry.update(_plain(dict(c.extra)))
        if c.friction is not None:
            fr: dict[str, Any] = {"model": c.friction.model}
            for name in FRICTION_IDENTIFIED:
                fr[name] = getattr(c.friction, name)
                std = getattr(c.friction, f"{name}_std")
                if std is not None:
                    fr[f"{name}_std"] = std
            for name in FRICTION_CONSTANTS:
                fr[name] = getattr(c.friction, name)
            entry["friction"] = fr
        cables.append(entry)
    out["cables"] = cables
    if robot.identification is not None:
        out["identification"] = _plain(dict(robot.identification))
    return out


def _plain(value: Any) -> Any:
    """Convert numpy scalars/arrays and tuples into TOML-writable Python values."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def load_robot(path: str | Path) -> Robot:
    """Read a robot file.

    Raises
    ------
    InputFileNotFoundError
        If the file is missing or unreadable.
    RobotFileError
        If it is not valid TOML or not a valid robot; the message starts with the file name.
    """
    p = check_readable(path, "robot file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise RobotFileError(f"{p}: not a valid TOML robot file ({err})") from None
    try:
        return robot_from_dict(data)
    except RobotFileError as err:
        raise RobotFileError(f"{p}: {err}") from None


def dumps_robot(robot: Robot) -> str:
    """The robot file text (TOML)."""
    return tomli_w.dumps(robot_to_dict(robot))


def save_robot(robot: Robot, path: str | Path) -> Path:
    """Write ``robot`` to ``path`` atomically (an existing file is replaced only on success)."""
    text = dumps_robot(robot)
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def robots_equal(a: Robot, b: Robot, *, atol: float = 0.0) -> bool:
    """True when two robots hold the same values (arrays compared with ``atol``)."""
    da, db = robot_to_dict(a), robot_to_dict(b)
    return _deep_equal(da, db, atol)


def _deep_equal(x: Any, y: Any, atol: float) -> bool:
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_deep_equal(x[k], y[k], atol) for k in x)
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(_deep_equal(a, b, atol) for a, b in zip(x, y, strict=True))
    if isinstance(x, float) or isinstance(y, float):
        try:
            return bool(abs(float(x) - float(y)) <= atol or float(x) == float(y))
        except (TypeError, ValueError):
            return False
    return bool(x == y)


__all__ = [
    "FRICTION_CONSTANTS",
    "FRICTION_IDENTIFIED",
    "Cable",
    "Robot",
    "StribeckFriction",
    "dumps_robot",
    "load_robot",
    "robot_from_dict",
    "robot_to_dict",
    "robots_equal",
    "save_robot",
]
