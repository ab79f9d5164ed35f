"""Topic names of the three streams, and topic-map files (TOML)."""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, fields

from cableid.errors import TopicMapError
from cableid.io.files import check_readable

STREAMS = ("pose", "cable_state", "command")
"""Stream roles, in the order cableid reports them."""


@dataclass(frozen=True)
class TopicMap:
    """Topic of each stream in a log.

    Attributes
    ----------
    pose : str
        Platform pose topic (``PoseStamped`` / ``foxglove.PoseInFrame``).
    cable_state : str
        Cable state topic (``JointState``: encoder lengths, rates, measured tensions).
    command : str
        Cable command topic (``JointState``: commanded tensions in ``effort``).
    """

    pose: str = "/platform/pose"
    cable_state: str = "/cables/state"
    command: str = "/cables/command"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, str) or not value:
                raise TopicMapError(f"topic of stream {f.name!r} must be a non-empty string, "
                                    f"got {value!r}")
        topics = [self.pose, self.cable_state, self.command]
        if len(set(topics)) != len(topics):
            raise TopicMapError(f"the three streams need distinct topics, got {topics}")

    def role_of(self, topic: str) -> str | None:
        """Stream role (``"pose"``, ``"cable_state"``, ``"command"``) of ``topic``, or None."""
        for role in STREAMS:
            if getattr(self, role) == topic:
                return role
        return None


def load_topic_map(path: str | os.PathLike[str]) -> TopicMap:
    """Read a topic map file.

    The file has a ``[topics]`` table with any of the keys ``pose``, ``cable_state`` and
    ``command``; missing keys keep the default topics.

    Raises
    ------
    InputFileNotFoundError
        If the file is missing or unreadable.
    TopicMapError
        If it is not TOML, has no ``[topics]`` table, or has unknown keys or non-string topics.
    """
    p = check_readable(path, "topic map")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise TopicMapError(f"{p}: not a valid TOML topic map ({err})") from None
    table = data.get("topics")
    if not isinstance(table, dict):
        raise TopicMapError(f"{p}: expected a [topics] table with keys {', '.join(STREAMS)}")
    unknown = sorted(set(table) - set(STREAMS))
    if unknown:
        raise TopicMapError(f"{p}: unknown key(s) in [topics]: {', '.join(unknown)}; "
                            f"expected {', '.join(STREAMS)}")
    try:
        return TopicMap(**table)
    except TopicMapError as err:
        raise TopicMapError(f"{p}: {err}") from None


def as_topic_map(topics: TopicMap | str | os.PathLike[str] | None) -> TopicMap:
    """``topics`` as a :class:`TopicMap`: None gives the defaults, a path is loaded."""
    if topics is None:
        return TopicMap()
    if isinstance(topics, TopicMap):
        return topics
    return load_topic_map(topics)
