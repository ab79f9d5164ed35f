"""Where each identified parameter sits in the parameter vector ``theta``: named groups.

A :class:`Layout` is an ordered tuple of parameter *groups* for one robot. Each group is a
kind of parameter — per cable (``anchors`` (n, d), ``offsets`` (n,), ``friction`` (n, 5)) or
for the whole robot (``latency`` (1,): the pose latency [s]) — with its parameter names and
units, defined once in :data:`GROUPS`.
``theta`` is the groups' values concatenated in the layout's order, each group cable-major.
Residual models ask for a group by name (:meth:`Layout.get`, :meth:`Layout.slice`) and never
count offsets themselves, so a new group (a rigid platform's attachments, pulley positions,
cable stiffness, spool radii, a pose latency, a prior-only term) is one entry in
:data:`GROUPS` plus the models that use it; the models that do not use it are unchanged.

Parameter names are ``<cable>.<key>`` (``c1.anchor_x``, ``c1.length_offset``,
``c1.viscous``) for per-cable groups and ``<key>`` for robot-wide ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, TypeVar, overload

import numpy as np

from cableid.errors import IdentificationError
from cableid.model.robot import FRICTION_IDENTIFIED

AXES = ("x", "y", "z")

_T = TypeVar("_T")
_REQUIRED: Any = object()


@dataclass(frozen=True)
class Group:
    """One kind of parameter.

    Attributes
    ----------
    name : str
        Group name (``anchors``).
    keys : tuple of str
        Parameter keys of one cable (``anchor_x``, ``anchor_y``), or of the robot for a
        robot-wide group.
    units : tuple of str
        Unit of each key (SI: ``m``, ``N``, ``N s/m``, ``s`` ...).
    per_cable : bool
        One set of ``keys`` per cable (else one for the robot).
    scalar : bool
        A per-cable group with one key is stored as shape (n,) instead of (n, 1).
    """

    name: str
    keys: tuple[str, ...]
    units: tuple[str, ...]
    per_cable: bool = True
    scalar: bool = False

    def shape(self, n_cables: int) -> tuple[int, ...]:
        """Shape of the group's values for ``n_cables`` cables."""
        if not self.per_cable:
            return (len(self.keys),)
        return (n_cables,) if self.scalar else (n_cables, len(self.keys))


def _groups(dimension: int) -> dict[str, Group]:
    return {
        "anchors": Group("anchors", tuple(f"anchor_{a}" for a in AXES[:dimension]),
                         ("m",) * dimension),
        "offsets": Group("offsets", ("length_offset",), ("m",), scalar=True),
        "friction": Group("friction", FRICTION_IDENTIFIED, ("N", "N", "N", "N", "N s/m")),
        # a pose stamped t shows the platform at t - latency (the camera lags the encoders)
        "latency": Group("latency", ("pose_latency",), ("s",), per_cable=False),
        # spools (#14): winding radius and buildup of cables whose spool.identify lists them
        # (the other cables' entries are held at their nominal values by the priors)
        "spool_radius": Group("spool_radius", ("spool_radius",), ("m",), scalar=True),
        "spool_buildup": Group("spool_buildup", ("spool_buildup",), ("m",), scalar=True),
        # rigid platforms, pulleys, elastic cables (#12): platform-frame attachment points,
        # the swivel axis as a tilt from its starting direction (d - 1 angles) and the
        # compliance 1/EA of elastic cables (the model is linear in it)
        "attachments": Group("attachments", tuple(f"attachment_{a}" for a in AXES[:dimension]),
                             ("m",) * dimension),
        "pulley_axes": Group("pulley_axes", ("pulley_tilt_u", "pulley_tilt_v")[:dimension - 1],
                             ("rad",) * (dimension - 1)),
        "compliance": Group("compliance", ("compliance",), ("1/N",), scalar=True),
    }


GROUPS = tuple(_groups(3))
"""The parameter groups cableid identifies, in their canonical order."""


def group(name: str, dimension: int) -> Group:
    """The definition of group ``name`` for a robot of ``dimension`` (2 or 3)."""
    try:
        return _groups(dimension)[name]
    except KeyError:
        raise IdentificationError(
            f"unknown parameter group {name!r}; expected one of {', '.join(GROUPS)}"
        ) from None


@dataclass(frozen=True)
class Layout:
    """The parameter groups identified for one robot, and their place in ``theta``.

    Parameters
    ----------
    cable_names : tuple of str
    dimension : int
    groups : tuple of str
        Group names in ``theta`` order (see :data:`GROUPS`).
    """

    cable_names: tuple[str, ...]
    dimension: int
    groups: tuple[str, ...] = ("anchors", "offsets")
    _specs: tuple[Group, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(set(self.groups)) != len(self.groups):
            raise IdentificationError(f"parameter groups repeat: {self.groups}")
        specs = tuple(group(g, self.dimension) for g in self.groups)
        object.__setattr__(self, "_specs", specs)

    @property
    def n(self) -> int:
        """Number of cables."""
        return len(self.cable_names)

    def __contains__(self, name: object) -> bool:
        return name in self.groups

    @cached_property
    def _slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for g in self._specs:
            size = int(np.prod(g.shape(self.n)))
            out[g.name] = slice(start, start + size)
            start += size
        return out

    @property
    def size(self) -> int:
        """Length of ``theta``."""
        return sum(s.stop - s.start for s in self._slices.values())

    def slice(self, name: str) -> slice:
        """Where group ``name`` sits in ``theta``."""
        try:
            return self._slices[name]
        except KeyError:
            raise IdentificationError(
                f"the layout has no parameter group {name!r}; it has {', '.join(self.groups)}"
            ) from None

    def spec(self, name: str) -> Group:
        """The definition of group ``name``."""
        return self._specs[self.groups.index(name)] if name in self else group(name,
                                                                              self.dimension)

    @overload
    def get(self, theta: np.ndarray, name: str) -> np.ndarray: ...

    @overload
    def get(self, theta: np.ndarray, name: str, default: _T) -> np.ndarray | _T: ...

    def get(self, theta: np.ndarray, name: str, default: Any = _REQUIRED) -> Any:
        """Group ``name``'s values in ``theta`` in the group's shape (a view); ``default`` when
        the layout does not hold the group (without a default that is an error)."""
        if name not in self:
            if default is _REQUIRED:
                self.slice(name)  # raises, naming the groups the layout has
            return default
        return np.asarray(theta)[self._slices[name]].reshape(self.spec(name).shape(self.n))

    def unpack(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Every group's values in ``theta``, by group name."""
        return {g: self.get(theta, g) for g in self.groups}

    def pack(self, values: Mapping[str, np.ndarray | None] | None = None,
             **groups: np.ndarray | None) -> np.ndarray:
        """``theta`` from values by group name (``pack(anchors=a, offsets=o)``).

        Groups the layout holds but not given (or given as None) are zeros; values of known
        groups the layout does not hold are ignored (so callers can pass everything they have).
        """
        given = {**(values or {}), **groups}
        for name in given:
            group(name, self.dimension)  # a known group name
        parts = []
        for g in self._specs:
            v = given.get(g.name)
            size = int(np.prod(g.shape(self.n)))
            parts.append(np.zeros(size) if v is None else np.asarray(v, dtype=float).reshape(-1))
            if parts[-1].size != size:
                raise IdentificationError(
                    f"group {g.name!r} needs {size} values, got {parts[-1].size}")
        return np.concatenate(parts) if parts else np.zeros(0)

    @cached_property
    def names(self) -> tuple[str, ...]:
        """Parameter names in ``theta`` order: ``c1.anchor_x``, ``c1.length_offset`` ..."""
        out: list[str] = []
        for g in self._specs:
            if g.per_cable:
                out += [f"{c}.{k}" for c in self.cable_names for k in g.keys]
            else:
                out += list(g.keys)
        return tuple(out)

    @cached_property
    def units(self) -> tuple[str, ...]:
        """Unit of every parameter, in ``theta`` order."""
        out: list[str] = []
        for g in self._specs:
            out += list(g.units) * (self.n if g.per_cable else 1)
        return tuple(out)

    def indices(self, unit: str) -> np.ndarray:
        """Indices into ``theta`` of the parameters in ``unit`` (``"m"``: the geometry)."""
        return np.flatnonzero(np.array(self.units) == unit)


__all__ = ["AXES", "GROUPS", "Group", "Layout", "group"]
