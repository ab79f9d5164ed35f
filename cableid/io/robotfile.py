"""Robot files (TOML): read, write and compare robots.

The file format is fixed by ``docs/contract.md``; cableid adds ``*_std`` keys beside identified
values and an ``[identification]`` table in calibrated files, and keeps any other keys it does
not know (in :attr:`Robot.extra` / :attr:`Cable.extra`) so that a read-write round trip loses
nothing.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from cableid.errors import RobotFileError
from cableid.io.files import atomic_output, check_readable
from cableid.model.robot import (
    FRICTION_CONSTANTS,
    FRICTION_IDENTIFIED,
    Cable,
    Robot,
    StribeckFriction,
    finite_number,
    upper_bound,
)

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
                finite_number(raw[key], name=f"{label}.{key}")
        upper_bound(raw["tension_max"], name=f"{label}.tension_max")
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
        mass=finite_number(data["mass"], name="mass"),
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


def load_robot(path: str | os.PathLike[str]) -> Robot:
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
