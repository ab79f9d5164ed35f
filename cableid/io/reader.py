"""Reading the three streams of a log into a :class:`~cableid.io.run.Run`.

The file is walked once from the start (:mod:`cableid.io.mcapfile`); each batch of messages
is decoded with the specialised CDR (:mod:`cableid.io.cdr`) or JSON
(:mod:`cableid.io.jsonfmt`) decoders into numeric arrays, chunk by chunk, so memory stays
proportional to the numeric data. Damage is repaired per the contract and reported.
"""

from __future__ import annotations

import os
import struct
import sys
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.errors import (
    CableidError,
    CableNameError,
    InputFileNotFoundError,
    LogError,
    MissingStreamError,
)
from cableid.io import cdr, jsonfmt
from cableid.io.files import check_readable
from cableid.io.mcapfile import (
    ROBOT_ATTACHMENT,
    ChannelInfo,
    MessageBatch,
    WalkResult,
    read_statistics,
    walk,
)
from cableid.io.robotfile import as_robot
from cableid.io.run import DamageReport, Run, StreamReport
from cableid.io.topics import STREAMS, TopicMap, as_topic_map

if TYPE_CHECKING:
    from cableid.model.robot import Robot

_BATCH = 1 << 16
_JOINT_ROLES = ("cable_state", "command")
_EXPECTED_TYPE = {"pose": (cdr.POSE_STAMPED, jsonfmt.POSE_IN_FRAME),
                  "cable_state": (cdr.JOINT_STATE, jsonfmt.JOINT_STATE),
                  "command": (cdr.JOINT_STATE, jsonfmt.JOINT_STATE)}


@dataclass
class TopicStats:
    """Messages of one topic (any topic, also those cableid does not use)."""

    topic: str
    messages: int = 0
    encodings: set[str] = field(default_factory=set)
    schemas: set[str] = field(default_factory=set)
    first_log_ns: int | None = None
    last_log_ns: int | None = None


@dataclass
class StreamData:
    """A cleaned stream: sorted, finite, unique stamps.

    Attributes
    ----------
    stamp_ns : ndarray of int64, shape (m,)
        Sample times [epoch ns].
    values : ndarray, shape (m, k)
        Pose (m, 3) or the main array of a JointState stream (position, or effort for the
        command stream).
    velocity, effort : ndarray (m, n) or None
        Only for the cable-state stream.
    report : StreamReport
    """

    stamp_ns: np.ndarray
    values: np.ndarray
    velocity: np.ndarray | None
    effort: np.ndarray | None
    report: StreamReport


def _load_trim():
    try:
        import ctypes

        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None


_MALLOC_TRIM = _load_trim() if sys.platform.startswith("linux") else None


def _trim() -> None:
    """Give freed heap memory back to the OS (glibc keeps the many small per-chunk parts)."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


class _Accumulator:
    """Numeric parts of one stream, in file order, before cleaning."""

    def __init__(self, role: str, topic: str, names: tuple[str, ...] | None) -> None:
        self.role = role
        self.topic = topic
        # joint streams: the cable order of the columns (the robot's, else the first message's)
        self.names = names
        self.perm: dict[tuple[str, ...], np.ndarray] = {}
        self.messages = 0
        self.log_time_stamps = 0
        self.encodings: set[str] = set()
        self.stamps: list[np.ndarray] = []
        self.parts: list[list[np.ndarray | None]] = []  # pose: [xyz]; joint: [pos, vel, eff]
        # joint: per part, rows whose message left the array empty (None: none did)
        self.absent: list[list[np.ndarray | None]] = []

    def add(self, stamp: np.ndarray, log_time: np.ndarray, arrays: list[np.ndarray | None],
            absent: list[np.ndarray | None] | None = None):
        zero = stamp == 0
        if zero.any():
            self.log_time_stamps += int(zero.sum())
            stamp = np.where(zero, log_time.astype(np.int64), stamp)
        self.messages += stamp.size
        self.stamps.append(stamp)
        self.parts.append(arrays)
        self.absent.append(absent if absent is not None else [None] * len(arrays))

    def absent_column(self, j: int) -> np.ndarray:
        """(rows,) bool: samples whose message left array ``j`` empty (not NaN values)."""
        out: list[np.ndarray] = []
        for s, a in zip(self.stamps, self.absent, strict=True):
            mask = a[j]
            out.append(np.zeros(s.size, dtype=bool) if mask is None else mask)
        return np.concatenate(out) if out else np.zeros(0, dtype=bool)

    def full_column(self, j: int, width: int) -> np.ndarray:
        """Like :meth:`column`, NaN where no part has the array."""
        col = self.column(j, width)
        if col is None:
            return np.full((sum(s.size for s in self.stamps), width), np.nan)
        return col

    def column(self, j: int, width: int) -> np.ndarray | None:
        """Array ``j`` of all parts, concatenated; the parts are released (call once per j)."""
        for part, absent, s in zip(self.parts, self.absent, self.stamps, strict=True):
            if part[j] is None:
                absent[j] = np.ones(s.size, dtype=bool)
        parts = [p[j] for p in self.parts]
        for part in self.parts:
            part[j] = None  # memory: the parts go as soon as the column is built
        if all(p is None for p in parts):
            return None
        out = np.empty((sum(s.size for s in self.stamps), width))
        at = 0
        for k, (s, p) in enumerate(zip(self.stamps, parts, strict=True)):
            out[at:at + s.size] = np.nan if p is None else p
            parts[k] = None
            at += s.size
        _trim()
        return out


class _Collector:
    """Dispatches message batches to the decoders of the stream channels."""

    def __init__(self, topics: TopicMap, cable_names: Sequence[str] | None) -> None:
        self.topics = topics
        self.walk = WalkResult()
        self.robot_names: tuple[str, ...] | None = (
            None if cable_names is None else tuple(cable_names))
        self.streams: dict[str, _Accumulator] = {}
        self.stats: dict[str, TopicStats] = {}
        self._decoders: dict[int, Any] = {}

    # -- channel set-up -------------------------------------------------------------------
    def _decoder(self, cid: int):
        dec = self._decoders.get(cid)
        if dec is not None:
            return dec
        ch = self.walk.channels.get(cid)
        if ch is None:  # a channel not (yet) defined: skip its messages, look again later
            return (None, None)
        else:
            st = self.stats.setdefault(ch.topic, TopicStats(ch.topic))
            st.encodings.add(ch.message_encoding)
            schema = self.walk.schemas.get(ch.schema_id)
            if schema is not None:
                st.schemas.add(schema.name)
            role = self.topics.role_of(ch.topic)
            dec = (st, None if role is None else self._stream_decoder(role, ch))
        self._decoders[cid] = dec
        return dec

    def _stream_decoder(self, role: str, ch: ChannelInfo):
        acc = self.streams.setdefault(role, _Accumulator(role, ch.topic, self.robot_names))
        acc.encodings.add(ch.message_encoding)
        schema = self.walk.schemas.get(ch.schema_id)
        name = schema.name if schema is not None else ""
        cdr_type, json_type = _EXPECTED_TYPE[role]
        if ch.message_encoding == "cdr":
            if name != cdr_type:
                raise LogError(f"topic {ch.topic}: expected schema {cdr_type}, got "
                               f"{name or 'no schema'!r}")
            return (self._cdr_pose if role == "pose" else self._cdr_joint), acc
        if ch.message_encoding == "json":
            return (self._json_pose if role == "pose" else self._json_joint), acc
        raise LogError(f"topic {ch.topic}: unsupported message encoding "
                       f"{ch.message_encoding!r}; expected cdr or json")

    # -- batches --------------------------------------------------------------------------
    def __call__(self, batch: MessageBatch) -> None:
        for start in range(0, batch.channel.size, _BATCH):
            sl = slice(start, start + _BATCH)
            self._batch(batch.buffer, batch.channel[sl], batch.log_time[sl],
                        batch.offset[sl], batch.size[sl])

    def _batch(self, buf, channel, log_time, offset, size) -> None:
        ids = np.flatnonzero(np.bincount(channel))
        for cid in ids.tolist():
            if ids.size == 1:
                lt, off, sz = log_time, offset, size
            else:
                sel = channel == cid
                lt, off, sz = log_time[sel], offset[sel], size[sel]
            st, dec = self._decoder(cid)
            if st is None:
                continue
            st.messages += lt.size
            lo, hi = int(lt.min()), int(lt.max())
            st.first_log_ns = lo if st.first_log_ns is None else min(st.first_log_ns, lo)
            st.last_log_ns = hi if st.last_log_ns is None else max(st.last_log_ns, hi)
            if dec is not None:
                fn, acc = dec
                try:
                    fn(acc, buf, lt, off, sz)
                except cdr.CdrError as err:
                    raise LogError(f"topic {acc.topic}: {err}") from None

    def _cdr_pose(self, acc: _Accumulator, buf, lt, off, sz) -> None:
        k = lt.size
        stamp = np.empty(k, dtype=np.int64)
        xyz = np.empty((k, 3))
        for d in cdr.decode_pose_batch(buf, off, sz):
            stamp[d.rows] = d.stamp_ns
            xyz[d.rows] = d.values[0]
        acc.add(stamp, lt, [xyz])

    def _json_pose(self, acc: _Accumulator, buf, lt, off, sz) -> None:
        msgs = jsonfmt.loads_batch(buf, off, sz, acc.topic)
        stamp, xyz = jsonfmt.pose_columns(msgs, acc.topic)
        acc.add(stamp, lt, [xyz])

    def _permutation(self, names: tuple[str, ...], acc: _Accumulator) -> np.ndarray:
        """Columns of a message with cables ``names`` in the stream's order (cached)."""
        perm = acc.perm.get(names)
        if perm is not None:
            return perm
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise CableNameError(f"topic {acc.topic}: cable name(s) repeated in one message: "
                                 f"{', '.join(dup)}")
        if acc.names is None:
            acc.names = names
        ref = acc.names
        unknown = [n for n in names if n not in ref]
        missing = [n for n in ref if n not in names]
        if unknown or missing:
            where, whose = (("the robot file", "robot") if self.robot_names is not None
                            else ("the stream's first message", "first message's"))
            parts = []
            if unknown:
                parts.append(f"cable name(s) {', '.join(unknown)} not in {where}")
            if missing:
                parts.append(f"{whose} cable(s) {', '.join(missing)} missing from the message")
            raise CableNameError(f"topic {acc.topic}: {'; '.join(parts)} "
                                 f"({whose} cables: {', '.join(ref)})")
        perm = np.array([names.index(n) for n in ref], dtype=np.intp)
        acc.perm[names] = perm
        return perm

    def _joint_arrays(self, acc, k, groups) -> tuple[list[np.ndarray | None],
                                                     list[np.ndarray | None]]:
        """Fill (k, n) arrays in robot order from decoded groups of (rows, names, arrays).

        Also returns, per array, the rows whose message left it empty (None: none did).
        """
        out: list[np.ndarray | None] = [None, None, None]
        absent: list[np.ndarray | None] = [None, None, None]
        if acc.names is None and len(groups) > 1:  # the stream's first message sets the order
            groups = sorted(groups, key=lambda g: int(g[0].min()))
        for rows, names, arrays, *extra in groups:
            perm = self._permutation(names, acc)
            n = perm.size
            empty_rows = extra[0] if extra else (None,) * len(arrays)
            for j, arr in enumerate(arrays):
                if arr is None or empty_rows[j] is not None:
                    if absent[j] is None:
                        absent[j] = np.zeros(k, dtype=bool)
                    where = rows if arr is None else rows[empty_rows[j]]
                    absent[j][where] = True  # type: ignore[index]
                if arr is None:
                    continue
                if arr.shape[1] != len(names):
                    field_name = ("position", "velocity", "effort")[j]
                    raise LogError(f"topic {acc.topic}: field {field_name} has {arr.shape[1]} "
                                   f"values for {len(names)} names")
                if out[j] is None:
                    out[j] = np.full((k, n), np.nan)
                out[j][rows] = arr[:, perm]  # type: ignore[index]
        return out, absent

    def _cdr_joint(self, acc: _Accumulator, buf, lt, off, sz) -> None:
        k = lt.size
        stamp = np.empty(k, dtype=np.int64)
        groups = []
        for d in cdr.decode_joint_state_batch(buf, off, sz):
            stamp[d.rows] = d.stamp_ns
            groups.append((d.rows, d.layout.names, d.values))  # type: ignore[union-attr]
        acc.add(stamp, lt, *self._joint_arrays(acc, k, groups))

    def _json_joint(self, acc: _Accumulator, buf, lt, off, sz) -> None:
        msgs = jsonfmt.loads_batch(buf, off, sz, acc.topic)
        k = len(msgs)
        stamp = np.empty(k, dtype=np.int64)
        groups = []
        for rows, names, st, arrays, absent in jsonfmt.joint_state_columns(msgs, acc.topic):
            stamp[rows] = st
            groups.append((rows, names, arrays, absent))
        acc.add(stamp, lt, *self._joint_arrays(acc, k, groups))


@dataclass
class Scan:
    """Everything one pass over a log found: cleaned streams, per-topic counts, damage."""

    path: Path
    topics: TopicMap
    walk: WalkResult
    stats: dict[str, TopicStats]
    streams: dict[str, StreamData]
    cable_names: tuple[str, ...]
    dimension: int
    dimension_from: str
    """Where the dimension came from: ``"robot"``, ``"attachment"`` (the robot file attached
    to the log) or ``"pose"`` (the pose data)."""
    report: DamageReport


def _optional_arrays(stamp: np.ndarray, velocity: np.ndarray | None,
                     effort: np.ndarray | None, absent: tuple[np.ndarray, np.ndarray]
                     ) -> tuple[np.ndarray | None, np.ndarray | None, dict[str, int],
                                tuple[str, ...]]:
    """Cable-state ``velocity`` / ``effort`` that some messages left empty (CONTRACT: "may be
    empty"): a sample whose message has no such array (``absent``, (N,) bool each) is not
    damaged, its position stands. The gaps are filled by linear interpolation in time; an array
    empty in over half of the messages is dropped. NaN values in a present array stay NaN
    (damage: the caller drops and counts those samples)."""
    filled: dict[str, int] = {}
    dropped: list[str] = []
    out: list[np.ndarray | None] = []
    for name, arr, empty in (("velocity", velocity, absent[0]), ("effort", effort, absent[1])):
        if arr is None:
            out.append(None)
            continue
        k = int(empty.sum())
        if k == 0:
            out.append(arr)
        elif 2 * k > empty.size:
            dropped.append(name)
            out.append(None)
        else:
            have = np.flatnonzero(~empty)
            order = have[np.argsort(stamp[have], kind="stable")]
            t = (stamp - stamp[order[0]]).astype(float)
            arr = arr.copy()
            for j in range(arr.shape[1]):
                arr[empty, j] = np.interp(t[empty], t[order], arr[order, j])
            filled[name] = k
            out.append(arr)
    return out[0], out[1], filled, tuple(dropped)


def _take(rows: np.ndarray, stamp: np.ndarray, values: np.ndarray, velocity: np.ndarray | None,
          effort: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                               np.ndarray | None]:
    """The samples ``rows`` (bool mask or indices) of a stream's arrays; None stays None."""
    return (stamp[rows], values[rows], None if velocity is None else velocity[rows],
            None if effort is None else effort[rows])


def _clean(acc: _Accumulator, dimension: int, n: int) -> StreamData:
    stamp = np.concatenate(acc.stamps) if acc.stamps else np.empty(0, dtype=np.int64)
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    filled: dict[str, int] = {}
    dropped: tuple[str, ...] = ()
    values: np.ndarray
    if acc.role == "pose":
        values = acc.full_column(0, 3)
        used = values[:, :dimension]
        finite = np.isfinite(used).all(axis=1)
    else:
        position, velocity, effort = (acc.column(j, n) for j in range(3))
        if acc.role == "command":
            if effort is None:
                raise LogError(f"topic {acc.topic}: field effort (commanded tension) is empty "
                               "in every message")
            values, velocity, effort = effort, None, None
            finite = np.isfinite(values).all(axis=1)
        else:
            if position is None:
                raise LogError(f"topic {acc.topic}: field position (encoder cable length) is "
                               "empty in every message")
            values = position
            velocity, effort, filled, dropped = _optional_arrays(
                stamp, velocity, effort, (acc.absent_column(1), acc.absent_column(2)))
            finite = np.isfinite(values).all(axis=1)
            for extra in (velocity, effort):
                if extra is not None:
                    finite &= np.isfinite(extra).all(axis=1)
    nonfinite = int(stamp.size - finite.sum())
    if nonfinite:
        stamp, values, velocity, effort = _take(finite, stamp, values, velocity, effort)
    reordered = 0
    if stamp.size > 1:
        late = stamp[1:] < np.maximum.accumulate(stamp)[:-1]
        reordered = int(late.sum())
        if reordered:
            order = np.argsort(stamp, kind="stable")
            stamp, values, velocity, effort = _take(order, stamp, values, velocity, effort)
    duplicates = 0
    if stamp.size > 1:
        keep = np.r_[True, stamp[1:] != stamp[:-1]]
        duplicates = int(stamp.size - keep.sum())
        if duplicates:
            stamp, values, velocity, effort = _take(keep, stamp, values, velocity, effort)
    report = StreamReport(
        topic=acc.topic, messages=acc.messages, kept=int(stamp.size), nonfinite=nonfinite,
        reordered=reordered, duplicates=duplicates, log_time_stamps=acc.log_time_stamps,
        encodings=tuple(sorted(acc.encodings)), filled=filled, fields_dropped=dropped,
    )
    if stamp.size == 0:
        raise MissingStreamError(
            f"topic {acc.topic} ({acc.role.replace('_', ' ')} stream) has no valid samples: "
            f"{acc.messages} messages, {nonfinite} dropped with NaN/infinite values")
    return StreamData(stamp, values, velocity, effort, report)


def _attached_dimension(walk: WalkResult) -> int | None:
    """``dimension`` of the robot file attached to the log (cableid's writer attaches it)."""
    raw = walk.attachments.get(ROBOT_ATTACHMENT)
    if raw is None:
        return None
    try:
        dim = tomllib.loads(raw.decode("utf-8")).get("dimension")
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None
    return dim if dim in (2, 3) and not isinstance(dim, bool) else None


def _pose_dimension(acc: _Accumulator) -> int:
    """3 when some pose sample has a finite, non-zero z; else 2 (a planar robot logs z = 0)."""
    for part in acc.parts:
        xyz = part[0]
        if xyz is not None and np.any(np.isfinite(xyz[:, 2]) & (xyz[:, 2] != 0)):
            return 3
    return 2


def _command_order(col: _Collector) -> np.ndarray | None:
    """Columns of the command stream in the cable-state stream's order, when they differ.

    Only without a robot, when each joint stream took its cable order from its own first
    message. Raises CableNameError when the two streams name different cables.
    """
    cable, command = col.streams["cable_state"], col.streams.get("command")
    if command is None or command.messages == 0 or command.names == cable.names:
        return None
    names, theirs = cable.names or (), command.names or ()
    if set(names) != set(theirs):
        raise CableNameError(f"topic {command.topic}: cable names {', '.join(theirs)} do not "
                             f"match those of {cable.topic} ({', '.join(names)})")
    return np.array([theirs.index(n) for n in names], dtype=np.intp)


def pose_optional(topics: TopicMap) -> bool:
    """True when a log may lack the pose stream: no topic map names a pose topic (the pose
    topic is the default one), so a log without it is self-calibrated (CONTRACT.md)."""
    return topics.pose == TopicMap().pose


def scan(
    path: str | os.PathLike[str],
    topics: TopicMap | str | os.PathLike[str] | None = None,
    cable_names: Sequence[str] | None = None,
    dimension: int | None = None,
    *,
    progress: bool = False,
) -> Scan:
    """Walk a log once and return its cleaned streams (see :func:`read_run`).

    ``cable_names=None`` takes the names (and their order) from the first cable-state
    message; ``dimension=None`` takes it from the log as :func:`read_run` does without a
    robot. Raises the errors listed in :func:`read_run`.
    """
    tm = as_topic_map(topics)
    p = check_readable(path, "log")
    col = _Collector(tm, cable_names)
    status = None
    if progress and sys.stderr.isatty():
        from rich.console import Console

        status = Console(stderr=True).status(f"reading {p.name}")
        status.start()
    try:
        walk(p, col, col.walk)  # channels are looked up in col.walk as they arrive
    except CableidError:
        raise
    except (OSError, struct.error, ValueError, IndexError, KeyError) as err:
        raise LogError(f"{p}: cannot read log ({type(err).__name__}: {err})") from err
    finally:
        if status is not None:
            status.stop()
    w = col.walk
    found = sorted(col.stats)
    # -- self-calibration (#14): a log without a pose topic, when no topic map names one, is
    # read without a pose stream (the platform poses become unknowns of the fit)
    missing, required = [], False
    for role in ("pose", "cable_state"):
        topic = getattr(tm, role)
        acc = col.streams.get(role)
        if acc is None or acc.messages == 0:
            missing.append(f"{role.replace('_', ' ')} topic {topic} "
                           f"{'not in the log' if acc is None else 'has no messages'}")
            required |= not (acc is None and role == "pose" and pose_optional(tm))
    if required:
        listing = ", ".join(found) if found else "none"
        raise MissingStreamError(f"{' and '.join(missing)} (topics found: {listing})")
    source = "robot"
    if dimension is None:
        dimension = _attached_dimension(w)
        source = "attachment"
        if dimension is None and "pose" not in col.streams:
            dimension, source = 3, "default"
        elif dimension is None:
            dimension, source = _pose_dimension(col.streams["pose"]), "pose"
    names = col.streams["cable_state"].names or ()
    reorder = _command_order(col)
    streams: dict[str, StreamData] = {}
    for role in STREAMS:
        acc = col.streams.get(role)
        if acc is None or acc.messages == 0:
            continue
        streams[role] = _clean(acc, dimension, len(names))
    if reorder is not None:
        streams["command"].values = streams["command"].values[:, reorder]
    report = DamageReport(
        streams={role: s.report for role, s in streams.items()},
        truncated=w.truncated, truncated_at=w.truncated_at, truncated_reason=w.truncated_reason,
    )
    return Scan(p, tm, w, col.stats, streams, tuple(names), dimension, source, report)


def read_run(
    path: str | os.PathLike[str],
    robot: Robot | str | os.PathLike[str] | None = None,
    topics: TopicMap | str | os.PathLike[str] | None = None,
    *,
    progress: bool = False,
) -> Run:
    """Read the pose, cable-state and (optional) command streams of an MCAP log.

    Parameters
    ----------
    path : path-like
        MCAP file, ROS 2 CDR and/or JSON channels (decided per channel by its encoding).
    robot : Robot or path of a robot file, optional
        Gives the cable names (matched whatever their order in each message, and checked: a
        cable the robot lacks, or one of its cables missing, is an error; arrays come out in
        the robot file's order) and the dimension (pose columns used). Without a robot the
        cable names and their order are those of the first cable-state message (every other
        message of both joint streams must name the same cables), and the dimension is that
        of the robot file attached to the log (cableid's writer attaches it) or, without one,
        taken from the pose data: 2 when z is 0 in every pose sample (not counting NaN or
        infinite z), else 3.
    topics : TopicMap or path of a topic-map TOML, optional
        Defaults to ``/platform/pose``, ``/cables/state``, ``/cables/command``.
    progress : bool
        Show a status line on a terminal while reading.

    Returns
    -------
    Run
        Without a pose topic in the log (and none named by ``topics``) the run has no pose
        samples (``pose_t`` empty): a log for self-calibration; without a robot its dimension
        is then that of the attached robot file, or 3.
        Times relative to ``t0_ns`` (earliest sample of any stream); ``velocity``/``tension``
        None when the log has no such arrays; ``command_t``/``command`` None without a command
        stream; ``report`` says what was repaired. ``Run.to_pandas()`` gives DataFrames.

    Raises
    ------
    InputFileNotFoundError
        Missing or unreadable file (the log, or the robot file given as a path).
    RobotFileError
        The robot file given as a path is not a valid robot.
    NotMcapError
        Empty file or not MCAP.
    MissingStreamError
        Cable-state topic missing, or a pose topic that the topic map names (the message lists
        the topics found), or a stream left with no valid samples.
    CableNameError
        A message names a cable not in the robot file, or lacks one of its cables (without a
        robot: names other cables than the first cable-state message).
    LogError
        A required field is missing or malformed, an unsupported encoding or schema.

    Examples
    --------
    >>> run = read_run("data/logs/thesis3_excitation.mcap")  # doctest: +SKIP
    >>> run.to_pandas("pose").head()                         # doctest: +SKIP
    """
    rob = None if robot is None else as_robot(robot)
    s = scan(path, topics, None if rob is None else rob.cable_names,
             None if rob is None else rob.dimension, progress=progress)
    starts = [int(d.stamp_ns[0]) for d in s.streams.values()]
    t0 = min(starts)

    def rel(stamp: np.ndarray) -> np.ndarray:
        return (stamp - t0).astype(np.float64) * 1e-9

    pose = s.streams.get("pose")  # None: no pose stream, a self-calibration log
    cable = s.streams["cable_state"]
    command = s.streams.get("command")
    return Run(
        t0_ns=t0,
        cable_names=s.cable_names,
        dimension=s.dimension,
        pose_t=np.empty(0) if pose is None else rel(pose.stamp_ns),
        pose=np.empty((0, s.dimension)) if pose is None else
        np.ascontiguousarray(pose.values[:, : s.dimension]),
        cable_t=rel(cable.stamp_ns),
        length=cable.values,
        velocity=cable.velocity,
        tension=cable.effort,
        command_t=None if command is None else rel(command.stamp_ns),
        command=None if command is None else command.values,
        report=s.report,
    )


def log_duration(path: str | os.PathLike[str]) -> float | None:
    """Time from the first to the last message of a log [s], from its MCAP summary.

    Cheap whatever the file size (the messages are not read); for an estimate before the log
    is read. The message log times are used, not the stamps :func:`read_run` takes, and all
    topics count.

    Returns
    -------
    float or None
        None when the log has no summary statistics (a file cut off before its footer, or a
        writer that wrote no summary).

    Raises
    ------
    InputFileNotFoundError
        Missing or unreadable file.
    NotMcapError
        Empty file or not MCAP.
    """
    p = check_readable(path, "log")
    try:
        stats = read_statistics(p)
    except OSError as err:
        raise InputFileNotFoundError(f"log cannot be read: {p} ({err.strerror})") from err
    if stats is None or stats.message_count == 0:
        return None
    return (stats.message_end_time - stats.message_start_time) * 1e-9
