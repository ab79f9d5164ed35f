"""The topic map: which topic holds each stream, and how a lab's log differs from the defaults.

A topic map (TOML, ``docs/contract.md`` "Topic map") has the tables ``[topics]`` (topic of
each stream), ``[cables]`` (robot cable name -> joint name in the log), ``[arrays]`` (element
order of a Float64/Float32MultiArray stream), ``[units]`` (``length_scale``) and ``[pose]``
(``child_frame``, ``rotation``, ``translation``, ``latency``). Every table and key is
optional. What can be checked without the log is checked here (a rotation that is not a
rotation, a scale of the wrong shape ...); what needs the log or the robot (a ``[cables]``
entry naming an absent joint, an array shorter than the cable list) is checked by the reader.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import TopicMapError
from cableid.io.files import load_toml

STREAMS = ("pose", "cable_state", "command", "tension")
"""Stream roles, in the order cableid reports them. ``tension`` is the measured tensions on a
stream of their own (when the topic map names one; else they are the cable state's effort)."""

ARRAY_STREAMS = ("command", "tension")
"""Streams that may be a ``std_msgs`` Float64/Float32MultiArray (element order from
``[arrays]``)."""

_TABLES = ("topics", "cables", "arrays", "units", "pose")
_POSE_KEYS = ("child_frame", "rotation", "translation", "latency")
_UNITS_KEYS = ("length_scale",)
_MAX_LATENCY = 10.0
"""Largest accepted ``[pose] latency`` [s] (larger is a unit mistake, e.g. milliseconds)."""
_ROTATION_TOL = 1e-3
"""A ``[pose] rotation`` may differ from orthonormal by this much (hand-typed decimals); it
is then replaced by the nearest rotation."""

_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _scale(value: Any, where: str) -> float:
    if not _is_number(value) or not math.isfinite(value) or value == 0:
        raise TopicMapError(f"{where} must be a finite non-zero number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class PoseSettings:
    """The ``[pose]`` table: which transform is the platform, and the mocap-to-robot frame.

    Attributes
    ----------
    child_frame : str or None
        ``child_frame_id`` of the platform's transform in a ``tf2_msgs/msg/TFMessage`` or
        ``foxglove.FrameTransform(s)`` stream (and, when given, the one a
        ``TransformStamped``/``Odometry`` stream must carry).
    rotation : tuple of 3 tuples of 3 floats
        ``robot = rotation @ mocap + translation`` (rows). Checked to be a rotation
        (orthonormal within 1e-3, determinant +1) and stored as the nearest exact rotation.
    translation : tuple of 3 floats
        [m].
    latency : float or None
        Seconds the pose stamps lag the encoders (a pose stamped t shows the platform at
        t - latency), known; None: to be estimated (``"estimate"``, the default).
    """

    child_frame: str | None = None
    rotation: tuple[tuple[float, ...], ...] = _IDENTITY
    translation: tuple[float, ...] = (0.0, 0.0, 0.0)
    latency: float | None = None

    def __post_init__(self) -> None:
        if self.child_frame is not None and (not isinstance(self.child_frame, str)
                                             or not self.child_frame):
            raise TopicMapError(f"[pose] child_frame must be a non-empty string, got "
                                f"{self.child_frame!r}")
        object.__setattr__(self, "rotation", _rotation(self.rotation))
        t = self.translation
        if (not isinstance(t, list | tuple) or len(t) != 3
                or not all(_is_number(v) and math.isfinite(v) for v in t)):
            raise TopicMapError(f"[pose] translation must be 3 finite numbers [m], got {t!r}")
        object.__setattr__(self, "translation", tuple(float(v) for v in t))
        lat = self.latency
        if lat is not None:
            if not _is_number(lat) or not math.isfinite(lat) or abs(lat) > _MAX_LATENCY:
                raise TopicMapError(f'[pose] latency must be "estimate" or a number of seconds '
                                    f"within +-{_MAX_LATENCY:g}, got {lat!r}")
            object.__setattr__(self, "latency", float(lat))

    @property
    def rotation_matrix(self) -> np.ndarray:
        """``rotation`` as a (3, 3) array."""
        return np.array(self.rotation, dtype=float)

    @property
    def is_identity(self) -> bool:
        """True when the frame change is the identity (no rotation, no translation)."""
        return self.rotation == _IDENTITY and self.translation == (0.0, 0.0, 0.0)


def _rotation(value: Any) -> tuple[tuple[float, ...], ...]:
    """``value`` (3x3 rows) checked to be a rotation; the nearest exact rotation."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3, 3) or not np.isfinite(arr).all():
        raise TopicMapError(f"[pose] rotation must be 3 rows of 3 finite numbers, got {value!r}")
    if tuple(map(tuple, arr.tolist())) == _IDENTITY:
        return _IDENTITY
    det = float(np.linalg.det(arr))
    if det < 0:
        raise TopicMapError(f"[pose] rotation is not a rotation: its determinant is {det:.3g} "
                            "(a reflection: it turns a right-handed frame into a left-handed "
                            "one); expected +1")
    off = float(np.abs(arr @ arr.T - np.eye(3)).max())
    if off > _ROTATION_TOL:
        raise TopicMapError(f"[pose] rotation is not a rotation: rotation @ rotation.T differs "
                            f"from the identity by up to {off:.3g} (expected orthonormal rows, "
                            f"within {_ROTATION_TOL:g})")
    u, _, vt = np.linalg.svd(arr)
    nearest = u @ vt
    return tuple(tuple(float(v) for v in row) for row in nearest)


@dataclass(frozen=True)
class TopicMap:
    """How to find the streams in a log (the topic map file, see the module docstring).

    Attributes
    ----------
    pose : str
        Platform pose topic (PoseStamped, TransformStamped, TFMessage, Odometry,
        PoseWithCovarianceStamped; JSON PoseInFrame, FrameTransform(s)).
    cable_state : str
        Cable state topic (``JointState``: encoder lengths, rates, measured tensions).
    command : str
        Cable command topic (``JointState`` effort, or a Float64/Float32MultiArray).
    tension : str or None
        Measured tensions on their own topic (JointState effort or a MultiArray); replaces the
        cable state's effort. None: the tensions are the cable state's effort.
    cables : dict of str to str
        Robot cable name -> joint name in the log (cables not listed keep their names).
    arrays : dict of str to tuple of str
        ``"command"`` / ``"tension"`` -> the cable of each element of a MultiArray message.
    length_scale : float or dict of str to float
        Encoder length [m] = position * length_scale (also applied to velocity): one number,
        or one per cable name (every cable of the run must be listed).
    pose_settings : PoseSettings
        The ``[pose]`` table.
    """

    pose: str = "/platform/pose"
    cable_state: str = "/cables/state"
    command: str = "/cables/command"
    tension: str | None = None
    cables: Mapping[str, str] = field(default_factory=dict)
    arrays: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    length_scale: float | Mapping[str, float] = 1.0
    pose_settings: PoseSettings = field(default_factory=PoseSettings)

    def __post_init__(self) -> None:
        for name in ("pose", "cable_state", "command", "tension"):
            value = getattr(self, name)
            if name == "tension" and value is None:
                continue
            if not isinstance(value, str) or not value:
                raise TopicMapError(f"topic of stream {name!r} must be a non-empty string, "
                                    f"got {value!r}")
        topics = [self.pose, self.cable_state, self.command]
        if self.tension is not None:
            topics.append(self.tension)
        if len(set(topics)) != len(topics):
            raise TopicMapError(f"the streams need distinct topics, got {topics}")
        object.__setattr__(self, "cables", _cables(self.cables))
        object.__setattr__(self, "arrays", _arrays(self.arrays))
        ls = self.length_scale
        if isinstance(ls, Mapping):
            if not ls:
                raise TopicMapError("[units] length_scale table is empty; expected a number or "
                                    "one number per cable name")
            object.__setattr__(self, "length_scale", {
                str(k): _scale(v, f"[units] length_scale.{k}") for k, v in ls.items()})
        elif _is_number(ls):
            object.__setattr__(self, "length_scale", _scale(ls, "[units] length_scale"))
        else:
            raise TopicMapError(f"[units] length_scale must be a number or a table of one "
                                f"number per cable name, got {ls!r}")
        if not isinstance(self.pose_settings, PoseSettings):
            raise TopicMapError(f"pose_settings must be a PoseSettings, got "
                                f"{type(self.pose_settings).__name__}")

    def role_of(self, topic: str) -> str | None:
        """Stream role (one of :data:`STREAMS`) of ``topic``, or None."""
        for role in STREAMS:
            if getattr(self, role) == topic:
                return role
        return None

    def topic_of(self, role: str) -> str | None:
        """Topic of stream ``role`` (None: ``tension`` without a topic of its own)."""
        return getattr(self, role)

    def joint_of(self, cable: str) -> str:
        """Joint name in the log of robot cable ``cable`` (``[cables]``, else the same)."""
        return self.cables.get(cable, cable)

    def scale_of(self, cables: tuple[str, ...]) -> np.ndarray | None:
        """Per-cable ``length_scale`` (n,) in the order of ``cables``; None when all are 1.

        Raises
        ------
        TopicMapError
            A per-cable table that lacks one of ``cables`` or names a cable not among them.
        """
        ls = self.length_scale
        if isinstance(ls, Mapping):
            unknown = sorted(set(ls) - set(cables))
            missing = [c for c in cables if c not in ls]
            if unknown or missing:
                parts = []
                if unknown:
                    parts.append(f"names {', '.join(unknown)}, not cable(s) of the run")
                if missing:
                    parts.append(f"lacks cable(s) {', '.join(missing)}")
                raise TopicMapError(f"[units] length_scale table {'; '.join(parts)} (cables: "
                                    f"{', '.join(cables)}); give one number per cable, or one "
                                    "number for all")
            out = np.array([ls[c] for c in cables], dtype=float)
        else:
            out = np.full(len(cables), float(ls))
        return None if np.all(out == 1.0) else out


def _cables(value: Any) -> dict[str, str]:
    if not isinstance(value, Mapping):
        raise TopicMapError(f"[cables] must be a table of cable name = joint name, got {value!r}")
    out: dict[str, str] = {}
    for k, v in value.items():
        if not isinstance(v, str) or not v:
            raise TopicMapError(f"[cables] {k} must be a joint name (a non-empty string), "
                                f"got {v!r}")
        out[str(k)] = v
    joints = list(out.values())
    dup = sorted({j for j in joints if joints.count(j) > 1})
    if dup:
        raise TopicMapError(f"[cables] maps several cables to the same joint: {', '.join(dup)}")
    return out


def _arrays(value: Any) -> dict[str, tuple[str, ...]]:
    if not isinstance(value, Mapping):
        raise TopicMapError(f"[arrays] must be a table, got {value!r}")
    out: dict[str, tuple[str, ...]] = {}
    for k, v in value.items():
        if k not in ARRAY_STREAMS:
            raise TopicMapError(f"unknown key in [arrays]: {k}; expected "
                                f"{', '.join(ARRAY_STREAMS)}")
        if (not isinstance(v, list | tuple) or not v
                or not all(isinstance(c, str) and c for c in v)):
            raise TopicMapError(f"[arrays] {k} must be a list of cable names (one per array "
                                f"element), got {v!r}")
        dup = sorted({c for c in v if list(v).count(c) > 1})
        if dup:
            raise TopicMapError(f"[arrays] {k} lists cable(s) more than once: {', '.join(dup)}")
        out[k] = tuple(v)
    return out


def topic_map_from_dict(data: Mapping[str, Any], where: str = "topic map") -> TopicMap:
    """A :class:`TopicMap` from the tables of a topic-map file (as ``tomllib`` returns them).

    Raises
    ------
    TopicMapError
        Unknown tables or keys, values of the wrong type or shape, a rotation that is not one.
    """
    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise TopicMapError(f"{where}: unknown table(s) {', '.join(unknown)}; expected "
                            f"{', '.join(f'[{t}]' for t in _TABLES)}")
    if not any(t in data for t in _TABLES):
        raise TopicMapError(f"{where}: expected a [topics] table with keys "
                            f"{', '.join(STREAMS)}")
    for t in _TABLES:
        if t in data and not isinstance(data[t], dict):
            raise TopicMapError(f"{where}: [{t}] must be a table, got {data[t]!r}")
    topics = data.get("topics", {})
    bad = sorted(set(topics) - set(STREAMS))
    if bad:
        raise TopicMapError(f"{where}: unknown key(s) in [topics]: {', '.join(bad)}; "
                            f"expected {', '.join(STREAMS)}")
    units = data.get("units", {})
    bad = sorted(set(units) - set(_UNITS_KEYS))
    if bad:
        raise TopicMapError(f"{where}: unknown key(s) in [units]: {', '.join(bad)}; expected "
                            f"{', '.join(_UNITS_KEYS)}")
    pose = dict(data.get("pose", {}))
    bad = sorted(set(pose) - set(_POSE_KEYS))
    if bad:
        raise TopicMapError(f"{where}: unknown key(s) in [pose]: {', '.join(bad)}; expected "
                            f"{', '.join(_POSE_KEYS)}")
    if "latency" in pose:
        lat = pose["latency"]
        if lat == "estimate":
            pose["latency"] = None
        elif not _is_number(lat):
            raise TopicMapError(f'{where}: [pose] latency must be "estimate" or a number of '
                                f"seconds, got {lat!r}")
    try:
        return TopicMap(**topics, cables=data.get("cables", {}), arrays=data.get("arrays", {}),
                        length_scale=units.get("length_scale", 1.0),
                        pose_settings=PoseSettings(**pose))
    except TopicMapError as err:
        raise TopicMapError(f"{where}: {err}") from None


def load_topic_map(path: str | os.PathLike[str]) -> TopicMap:
    """Read a topic map file (TOML).

    The tables ``[topics]`` (keys ``pose``, ``cable_state``, ``command``, ``tension``),
    ``[cables]``, ``[arrays]``, ``[units]`` and ``[pose]`` are all optional (at least one must
    be there); missing keys keep the defaults.

    Raises
    ------
    InputFileNotFoundError
        If the file is missing or unreadable.
    TopicMapError
        If it is not TOML, has none of the tables, unknown tables or keys, or values of the
        wrong type or shape (see :class:`TopicMap`, :class:`PoseSettings`).
    """
    p = Path(path)
    data = load_toml(p, "topic map", TopicMapError)
    return topic_map_from_dict(data, str(p))


def as_topic_map(topics: TopicMap | str | os.PathLike[str] | None) -> TopicMap:
    """``topics`` as a :class:`TopicMap`: None gives the defaults, a path is loaded."""
    if topics is None:
        return TopicMap()
    if isinstance(topics, TopicMap):
        return topics
    return load_topic_map(topics)
