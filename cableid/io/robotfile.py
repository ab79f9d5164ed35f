"""Robot files (TOML): read, write and compare robots.

The file format is fixed by ``docs/contract.md`` (with the rigid-platform keys ``platform``,
``inertia``, ``attachment``); the keys beyond the contract (``[cables.pulley]``,
``axial_stiffness``, ``[cables.spool]``, ``[cables.prior]``, ``[start]``) are documented there
under "Keys beyond the contract" and in ``docs/model.md``. cableid adds ``*_std`` keys beside
identified values and an ``[identification]`` table in calibrated files, and keeps any other
keys it does not know (in the ``extra`` mappings of the robot, its cables and their tables) so
that a read-write round trip loses nothing. Every error names the key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from cableid.errors import RobotFileError
from cableid.io.files import atomic_output, load_toml
from cableid.model.robot import (
    FRICTION_CONSTANTS,
    FRICTION_IDENTIFIED,
    PLATFORMS,
    PRIOR_KEYS,
    Cable,
    CablePrior,
    Pulley,
    Robot,
    Spool,
    StartPose,
    StribeckFriction,
    finite_number,
    upper_bound,
)

_CABLE_KEYS = {
    "name", "anchor", "length_offset", "tension_min", "tension_max", "friction",
    "anchor_std", "length_offset_std", "attachment", "attachment_std", "pulley",
    "axial_stiffness", "axial_stiffness_std", "spool", "prior",
}
_ROBOT_KEYS = {"name", "dimension", "mass", "gravity", "cables", "identification", "platform",
               "inertia", "start"}
_PULLEY_KEYS = ("radius", "radius_std", "axis", "axis_std")
_SPOOL_KEYS = ("radius", "radius_std", "buildup", "buildup_std", "line_count", "encoder",
               "counts_per_rev", "gear_ratio", "direction", "identify")
_START_KEYS = ("position", "orientation", "yaw")
MAX_CABLES = 256
"""Most cables a robot file may have (real robots have 4 to 12)."""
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
    if len(raw_cables) > MAX_CABLES:
        raise RobotFileError(f"{len(raw_cables)} cables, more than a robot file may have "
                             f"({MAX_CABLES} at most)")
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
        for key in ("length_offset", "tension_min", "length_offset_std", "axial_stiffness",
                    "axial_stiffness_std"):
            if key in raw:
                finite_number(raw[key], name=f"{label}.{key}")
        upper_bound(raw["tension_max"], name=f"{label}.tension_max")
        for key in ("attachment", "attachment_std"):
            if key in raw:
                _check_vector(raw[key], f"{label}.{key}", dim)
        try:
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
                    attachment=raw.get("attachment"),
                    attachment_std=raw.get("attachment_std"),
                    pulley=_pulley_from_dict(raw["pulley"], label, dim) if "pulley" in raw
                    else None,
                    axial_stiffness=raw.get("axial_stiffness"),
                    axial_stiffness_std=raw.get("axial_stiffness_std"),
                    spool=_spool_from_dict(raw["spool"], label) if "spool" in raw else None,
                    prior=_prior_from_dict(raw["prior"], label, dim) if "prior" in raw
                    else None,
                )
            )
        except RobotFileError as err:
            msg = str(err)
            raise RobotFileError(msg if msg.startswith(("cable ", "cables[")) else
                                 f"{label}: {msg}") from None
    ident = data.get("identification")
    if ident is not None and not isinstance(ident, dict):
        raise RobotFileError("identification must be a table")
    platform = data.get("platform", "point")
    if platform not in PLATFORMS:
        raise RobotFileError(f"platform must be one of {list(PLATFORMS)}, got {platform!r}")
    inertia = data.get("inertia")
    if inertia is not None:
        _check_inertia(inertia, dim)
    start = _start_from_dict(data["start"], dim) if "start" in data else None
    return Robot(
        name=data["name"],
        dimension=dim,
        mass=finite_number(data["mass"], name="mass"),
        gravity=np.asarray(gravity, dtype=float),
        cables=tuple(cables),
        identification=ident,
        extra={k: v for k, v in data.items() if k not in _ROBOT_KEYS},
        platform=platform,
        inertia=inertia,
        start=start,
    )


def _table(raw: Any, name: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise RobotFileError(f"{name} must be a table, got {raw!r}")
    return raw


def _check_inertia(value: Any, dim: int) -> None:
    if dim == 2:
        if isinstance(value, list):
            raise RobotFileError(
                f"inertia of a planar platform is one number [kg m^2] (about the plane's "
                f"normal), got {value!r}")
        finite_number(value, name="inertia")
        return
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(row, list) and len(row) == 3 for row in value)):
        raise RobotFileError(
            f"inertia of a spatial platform must be a 3x3 matrix given as 3 rows of 3 numbers "
            f"[kg m^2], got {value!r}")
    for i, row in enumerate(value):
        for j, v in enumerate(row):
            finite_number(v, name=f"inertia[{i}][{j}]")


def _pulley_from_dict(raw: Any, label: str, dim: int) -> Pulley:
    name = f"{label}.pulley"
    raw = _table(raw, name)
    if "radius" not in raw:
        raise RobotFileError(f"{name}: missing key 'radius'")
    for key in ("radius", "radius_std"):
        if key in raw:
            finite_number(raw[key], name=f"{name}.{key}")
    for key in ("axis", "axis_std"):
        if key in raw:
            _check_vector(raw[key], f"{name}.{key}", dim)
    if "axis_std" in raw and "axis" not in raw:
        raise RobotFileError(f"{name} has axis_std but no axis")
    return Pulley(**{k: raw[k] for k in _PULLEY_KEYS if k in raw},
                  extra={k: v for k, v in raw.items() if k not in _PULLEY_KEYS})


def _spool_from_dict(raw: Any, label: str) -> Spool:
    name = f"{label}.spool"
    raw = _table(raw, name)
    if "radius" not in raw:
        raise RobotFileError(f"{name}: missing key 'radius'")
    for key in ("radius", "radius_std", "buildup", "buildup_std", "gear_ratio"):
        if key in raw:
            finite_number(raw[key], name=f"{name}.{key}")
    if "identify" in raw and (not isinstance(raw["identify"], list)
                              or not all(isinstance(k, str) for k in raw["identify"])):
        raise RobotFileError(
            f"{name}.identify must be a list of names (e.g. [\"radius\", \"buildup\"]), got "
            f"{raw['identify']!r}")
    return Spool(**{k: raw[k] for k in _SPOOL_KEYS if k in raw},
                 extra={k: v for k, v in raw.items() if k not in _SPOOL_KEYS})


def _prior_from_dict(raw: Any, label: str, dim: int) -> CablePrior:
    name = f"{label}.prior"
    raw = _table(raw, name)
    for key in ("anchor", "attachment"):
        if key in raw:
            value = raw[key]
            if not isinstance(value, list) or len(value) != dim:
                raise RobotFileError(
                    f"{name}.{key} must be a vector of {dim} standard deviations (dimension = "
                    f"{dim}), got {value!r}")
            for i, v in enumerate(value):
                upper_bound(v, name=f"{name}.{key}[{i}]")
    for key in PRIOR_KEYS:
        if key not in ("anchor", "attachment") and key in raw:
            upper_bound(raw[key], name=f"{name}.{key}")
    return CablePrior(**{k: raw[k] for k in PRIOR_KEYS if k in raw},
                      extra={k: v for k, v in raw.items() if k not in PRIOR_KEYS})


def _start_from_dict(raw: Any, dim: int) -> StartPose:
    raw = _table(raw, "start")
    if "position" in raw:
        _check_vector(raw["position"], "start.position", dim)
    if "orientation" in raw:
        q = raw["orientation"]
        if not isinstance(q, list) or len(q) != 4:
            raise RobotFileError(
                f"start.orientation must be a quaternion [x, y, z, w], got {q!r}")
        for i, v in enumerate(q):
            finite_number(v, name=f"start.orientation[{i}]")
    if "yaw" in raw:
        finite_number(raw["yaw"], name="start.yaw")
    return StartPose(**{k: raw[k] for k in _START_KEYS if k in raw},
                     extra={k: v for k, v in raw.items() if k not in _START_KEYS})


def _check_vector(value: Any, name: str, size: int) -> None:
    if not isinstance(value, list):
        raise RobotFileError(f"{name} must be a vector of {size} numbers, got {value!r}")
    if len(value) != size:
        raise RobotFileError(
            f"{name} has {len(value)} components, expected {size} (dimension = {size})"
        )
    for i, v in enumerate(value):
        finite_number(v, name=f"{name}[{i}]")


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
            finite_number(v, name=f"{label}.friction.{k}")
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
    if robot.is_rigid:
        out["platform"] = robot.platform
        inertia = robot.inertia_matrix
        out["inertia"] = (float(inertia[0, 0]) if robot.dimension == 2
                          else [[float(v) for v in row] for row in inertia])
    out.update(_plain(dict(robot.extra)))
    if robot.start is not None:
        st = robot.start
        start: dict[str, Any] = {}
        if st.position is not None:
            start["position"] = _floats(st.position)
        if st.orientation is not None:
            start["orientation"] = _floats(st.orientation)
        if st.yaw is not None:
            start["yaw"] = st.yaw
        start.update(_plain(dict(st.extra)))
        out["start"] = start
    cables = []
    for c in robot.cables:
        entry: dict[str, Any] = {"name": c.name, "anchor": [float(a) for a in c.anchor]}
        if c.anchor_std is not None:
            entry["anchor_std"] = [float(s) for s in c.anchor_std]
        if c.attachment is not None:
            entry["attachment"] = _floats(c.attachment)
        if c.attachment_std is not None:
            entry["attachment_std"] = _floats(c.attachment_std)
        entry["length_offset"] = c.length_offset
        if c.length_offset_std is not None:
            entry["length_offset_std"] = c.length_offset_std
        entry["tension_min"] = c.tension_min
        entry["tension_max"] = c.tension_max
        if c.axial_stiffness is not None:
            entry["axial_stiffness"] = c.axial_stiffness
        if c.axial_stiffness_std is not None:
            entry["axial_stiffness_std"] = c.axial_stiffness_std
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
        if c.pulley is not None:
            entry["pulley"] = _pulley_to_dict(c.pulley)
        if c.spool is not None:
            entry["spool"] = _spool_to_dict(c.spool)
        if c.prior is not None:
            entry["prior"] = _prior_to_dict(c.prior)
        cables.append(entry)
    out["cables"] = cables
    if robot.identification is not None:
        out["identification"] = _plain(dict(robot.identification))
    return out


def _floats(values: np.ndarray) -> list[float]:
    return [float(v) for v in values]


def _pulley_to_dict(p: Pulley) -> dict[str, Any]:
    out: dict[str, Any] = {"radius": p.radius}
    if p.radius_std is not None:
        out["radius_std"] = p.radius_std
    if p.axis is not None:
        out["axis"] = _floats(p.axis)
    if p.axis_std is not None:
        out["axis_std"] = _floats(p.axis_std)
    out.update(_plain(dict(p.extra)))
    return out


def _spool_to_dict(s: Spool) -> dict[str, Any]:
    out: dict[str, Any] = {"radius": s.radius}
    if s.radius_std is not None:
        out["radius_std"] = s.radius_std
    out["buildup"] = s.buildup
    if s.buildup_std is not None:
        out["buildup_std"] = s.buildup_std
    out["line_count"] = s.line_count
    out["encoder"] = s.encoder
    if s.counts_per_rev is not None:
        out["counts_per_rev"] = s.counts_per_rev
    out["gear_ratio"] = s.gear_ratio
    out["direction"] = s.direction
    out["identify"] = list(s.identify)
    out.update(_plain(dict(s.extra)))
    return out


def _prior_to_dict(p: CablePrior) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in PRIOR_KEYS:
        value = getattr(p, key)
        if value is None:
            continue
        out[key] = _floats(value) if isinstance(value, np.ndarray) else value
    out.update(_plain(dict(p.extra)))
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


def load_robot(path: str | os.PathLike[str]) -> Robot:
    """Read a robot file.

    Raises
    ------
    InputFileNotFoundError
        If the file is missing or unreadable.
    RobotFileError
        If it is not valid TOML or not a valid robot; the message starts with the file name.
    """
    p = Path(path)
    data = load_toml(p, "robot file", RobotFileError)
    try:
        return robot_from_dict(data)
    except RobotFileError as err:
        raise RobotFileError(f"{p}: {err}") from None


def as_robot(robot: Robot | str | os.PathLike[str]) -> Robot:
    """``robot`` as a :class:`Robot`: a path is read with :func:`load_robot`."""
    return robot if isinstance(robot, Robot) else load_robot(robot)


def dumps_robot(robot: Robot) -> str:
    """The robot file text (TOML)."""
    return tomli_w.dumps(robot_to_dict(robot))


def save_robot(robot: Robot, path: str | os.PathLike[str]) -> Path:
    """Write ``robot`` to ``path`` atomically (an existing file is replaced only on success)."""
    text = dumps_robot(robot)
    with atomic_output(path, "robot file") as tmp:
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
    "as_robot",
    "dumps_robot",
    "load_robot",
    "robot_from_dict",
    "robot_to_dict",
    "robots_equal",
    "save_robot",
]
