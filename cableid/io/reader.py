"""Reading the streams of a log (an MCAP file or a rosbag2 directory) into a
:class:`~cableid.io.run.Run`.

The files are walked once each, in time order (:mod:`cableid.io.mcapfile`); each batch of
messages is decoded with the specialised CDR (:mod:`cableid.io.cdr`) or JSON
(:mod:`cableid.io.jsonfmt`) decoders into numeric arrays, chunk by chunk, so memory stays
proportional to the numeric data. The topic map says which topic is which stream and how the
log differs from the defaults (joint names, element order of arrays, units, the mocap frame).
Damage is repaired per the contract and reported.
"""

from __future__ import annotations

import os
import struct
import sys
import tomllib
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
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
from cableid.io.bag import LogSource, log_source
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
from cableid.io.topics import STREAMS, PoseSettings, TopicMap, as_topic_map
from cableid.model.rotation import matrix_to_quat, quat_conjugate, quat_multiply

if TYPE_CHECKING:
    from cableid.model.robot import Robot

_BATCH = 1 << 16
_REQUIRED = ("pose", "cable_state")
_OPTIONAL = ("command", "tension")
_JOINT_ROLES = ("cable_state", "command", "tension")
_STAMP_GAP_NS = 3600 * 10**9
"""Stamps separated from the bulk of their stream by more than this are damaged samples (a
stamp changed to 2**62 s), not part of the run's time span."""
_SYSTEMATIC = 1000
"""Messages of a stream that cannot be decoded, none can, before the stream fails at once."""
_DAMAGED_FRACTION = 0.5
"""A stream whose messages cannot be decoded in more than this fraction fails (with the first
message's error): a systematic problem, not damage."""
_DEAD_FRACTION = 0.5
"""A cable's column NaN in more than this fraction of a stream's messages is a dead sensor."""
_MASK_FRACTION = 0.05
"""A cable's column of velocity, effort, command or tension not finite in more than this
fraction of the messages (a dead load cell, a rate lost over long stretches) is masked for that
cable (its NaN values stay, the samples and the other cables' values are kept); sporadic NaN
values below it drop their samples (counted)."""

_POSE_KIND = {**{t: "cdr-pose" for t in cdr.POSE_TYPES},
              **{t: "json-pose" for t in jsonfmt.POSE_TYPES}}
_ACCEPTED = {
    "pose": ", ".join(cdr.POSE_TYPES + jsonfmt.POSE_TYPES),
    "cable_state": f"{cdr.JOINT_STATE} or {jsonfmt.JOINT_STATE}",
    "command": f"{cdr.JOINT_STATE}, {', '.join(cdr.ARRAY_TYPES)} or {jsonfmt.JOINT_STATE}",
}
_ACCEPTED["tension"] = _ACCEPTED["command"]


@dataclass
class TopicStats:
    """Messages of one topic (any topic, also those cableid does not use).

    ``joint_sets``, ``child_frames``, ``array_lengths`` and ``fields`` are filled when the
    log is surveyed (:func:`cableid.io.info.describe_log`) or for the streams read.
    """

    topic: str
    messages: int = 0
    encodings: set[str] = field(default_factory=set)
    schemas: set[str] = field(default_factory=set)
    first_log_ns: int | None = None
    last_log_ns: int | None = None
    joint_sets: Counter = field(default_factory=Counter)
    """JointState: messages per name tuple."""
    fields: Counter = field(default_factory=Counter)
    """JointState: messages with a non-empty ``position`` / ``velocity`` / ``effort``."""
    child_frames: Counter = field(default_factory=Counter)
    """Transforms (TFMessage, TransformStamped, Odometry, FrameTransform(s)) per child frame."""
    array_lengths: Counter = field(default_factory=Counter)
    """MultiArray: messages per element count."""

    @property
    def rate(self) -> float:
        """Messages per second over the log-time span (NaN for fewer than two)."""
        if self.messages < 2 or self.first_log_ns is None or self.last_log_ns is None:
            return float("nan")
        span = (self.last_log_ns - self.first_log_ns) * 1e-9
        return (self.messages - 1) / span if span > 0 else float("nan")

    @property
    def joints(self) -> tuple[str, ...]:
        """Every joint name seen, in order of first appearance."""
        seen: dict[str, None] = {}
        for names in self.joint_sets:
            for n in names:
                seen.setdefault(n, None)
        return tuple(seen)


@dataclass
class StreamData:
    """A cleaned stream: sorted, finite, unique stamps.

    Attributes
    ----------
    stamp_ns : ndarray of int64, shape (m,)
        Sample times [epoch ns] (the pose's with its known latency taken out).
    values : ndarray, shape (m, k)
        Pose (m, 3) in the robot frame, or the main array of a cable stream in cable order
        (cable state: encoder length [m]; command, tension: [N]).
    velocity, effort : ndarray (m, n) or None
        Only for the cable-state stream (length rate [m/s], measured tension [N]).
    orientation : ndarray (m, 4) or None
        Only for the pose stream: unit quaternions ``[x, y, z, w]`` in the robot frame.
    report : StreamReport
    """

    stamp_ns: np.ndarray
    values: np.ndarray
    velocity: np.ndarray | None
    effort: np.ndarray | None
    report: StreamReport
    orientation: np.ndarray | None = None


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


def _concat(parts: list[np.ndarray | None], sizes: list[int], width: int) -> np.ndarray:
    """Parts (k_i, width) one after the other (NaN for a None part); the list is emptied."""
    out = np.empty((sum(sizes), width))
    at = 0
    for k, (p, s) in enumerate(zip(parts, sizes, strict=True)):
        out[at:at + s] = np.nan if p is None else p
        parts[k] = None
        at += s
    _trim()
    return out


# -- accumulators: the numeric parts of one stream, in file order, before cleaning ----------
class _Acc:
    """Stamps, counts and encodings of one stream."""

    def __init__(self, role: str, topic: str) -> None:
        self.role = role
        self.topic = topic
        self.messages = 0
        self.log_time_stamps = 0
        self.encodings: set[str] = set()
        self.types: set[str] = set()
        self.stamps: list[np.ndarray] = []
        self.undecodable = 0  # messages that could not be decoded (damaged)
        self.damage_error: CableidError | None = None  # why the first of them could not

    def checkpoint(self) -> dict[str, Any]:
        """The state to go back to when a batch fails half-way (lists by length)."""
        return {k: len(v) if isinstance(v, list) else
                (v.copy() if isinstance(v, (dict, set)) else v) for k, v in vars(self).items()}

    def restore(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            cur = getattr(self, k)
            if isinstance(cur, list):
                del cur[v:]
            else:
                setattr(self, k, v)

    def _stamp(self, stamp: np.ndarray | None, log_time: np.ndarray) -> np.ndarray:
        lt = log_time.astype(np.int64)
        if stamp is None:  # a type without a header: the log time is the sample time
            return lt
        zero = stamp == 0
        if zero.any():
            self.log_time_stamps += int(zero.sum())
            stamp = np.where(zero, lt, stamp)
        return stamp

    @property
    def samples(self) -> int:
        return sum(s.size for s in self.stamps)


class _PoseAcc(_Acc):
    def __init__(self, role: str, topic: str, child_frame: str | None) -> None:
        super().__init__(role, topic)
        self.child_frame = child_frame
        self.adopted = False  # child frame taken from the only one on the topic
        self.xyz: list[np.ndarray] = []
        self.quat: list[np.ndarray | None] = []
        self.unmatched = 0
        self.child_frames: Counter = Counter()

    def add(self, stamp: np.ndarray, log_time: np.ndarray, xyz: np.ndarray,
            quat: np.ndarray | None) -> None:
        self.stamps.append(self._stamp(stamp, log_time))
        self.xyz.append(xyz)
        self.quat.append(quat)


class _JointAcc(_Acc):
    """A cable stream (JointState or MultiArray): parts in cable order, or raw until the
    cables are known (without a robot)."""

    def __init__(self, role: str, topic: str, joints: tuple[str, ...] | None,
                 cables: tuple[str, ...] | None, where: str) -> None:
        super().__init__(role, topic)
        self.joints = joints  # joint name of each cable (None: not known yet)
        self.cables = cables
        self.where = where  # "the robot file" / "[cables]"
        self.perm: dict[tuple[str, ...], np.ndarray | None] = {}
        # per part: (names or None, [arrays], [absent masks]); names None = in cable order
        self.parts: list[tuple[tuple[str, ...] | None, list[np.ndarray | None],
                               list[np.ndarray | None]]] = []
        self.skipped = 0  # messages without any of the cables' joints
        self.ignored: dict[str, None] = {}  # joints that are not cables
        self.sets: Counter = Counter()  # messages per name tuple
        self.first_names: tuple[str, ...] | None = None
        self.kinds: set[str] = set()  # "joint" (JointState), "array" (MultiArray)
        self.fields: Counter = Counter()  # messages with a non-empty position/velocity/effort
        self.lengths: Counter = Counter()  # MultiArray: messages per element count

    def permutation(self, names: tuple[str, ...]) -> np.ndarray | None:
        """Columns of a message with joints ``names`` in cable order; None: skip (no cable)."""
        if names in self.perm:
            return self.perm[names]
        assert self.joints is not None
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise CableNameError(f"topic {self.topic}: joint name(s) repeated in one message: "
                                 f"{', '.join(dup)}")
        index = {n: i for i, n in enumerate(names)}
        cols = [index.get(j, -1) for j in self.joints]
        if all(c < 0 for c in cols):
            perm = None
        elif any(c < 0 for c in cols):
            raise CableNameError(self._mismatch(names))
        else:
            perm = np.array(cols, dtype=np.intp)
            for n in names:
                if n not in self.joints:
                    self.ignored.setdefault(n, None)
        self.perm[names] = perm
        return perm

    def _mismatch(self, names: tuple[str, ...]) -> str:
        assert self.joints is not None and self.cables is not None
        unknown = [n for n in names if n not in self.joints]
        missing = [c if j == c else f"{c} (joint {j})"
                   for c, j in zip(self.cables, self.joints, strict=True) if j not in names]
        whose = "robot" if self.where == "the robot file" else "the stream's"
        if self.where == "[cables]":
            whose = "[cables]"
        parts = []
        if unknown:
            parts.append(f"cable name(s) {', '.join(unknown)} not in {self.where}")
        parts.append(f"{whose} cable(s) {', '.join(missing)} missing from the message")
        return (f"topic {self.topic}: {'; '.join(parts)} ({whose} cables: "
                f"{', '.join(self.cables)})")

    def add(self, names: tuple[str, ...] | None, stamp: np.ndarray | None,
            log_time: np.ndarray, arrays: list[np.ndarray | None],
            absent: list[np.ndarray | None] | None = None) -> None:
        """One group of messages with the same joint names (None: MultiArray elements)."""
        k = log_time.size
        absent = absent if absent is not None else [None] * len(arrays)
        if names is not None:
            self.sets[names] += k
            if self.first_names is None:
                self.first_names = names
            for fname, arr, gone in zip(("position", "velocity", "effort"), arrays, absent,
                                        strict=False):
                if arr is not None:
                    self.fields[fname] += k - (0 if gone is None else int(gone.sum()))
        elif arrays and arrays[0] is not None:
            self.lengths[arrays[0].shape[1]] += k
        if names is not None and self.joints is not None:
            perm = self.permutation(names)
            if perm is None:
                self.skipped += k
                return
            arrays = [None if a is None else a[:, perm] for a in arrays]
            names = None
        self.stamps.append(self._stamp(stamp, log_time))
        self.parts.append((names, arrays, absent))

    def resolve(self, joints: tuple[str, ...], cables: tuple[str, ...], where: str,
                n_arrays: int) -> None:
        """Put the raw parts (kept until the cables were known) in cable order."""
        self.joints, self.cables, self.where = joints, cables, where
        parts, stamps = self.parts, self.stamps
        self.parts, self.stamps = [], []
        for (names, arrays, absent), stamp in zip(parts, stamps, strict=True):
            if names is None:
                self.parts.append((None, arrays, absent))
                self.stamps.append(stamp)
                continue
            perm = self.permutation(names)
            if perm is None:
                self.skipped += stamp.size
                continue
            self.parts.append((None, [None if a is None else a[:, perm] for a in arrays],
                               absent))
            self.stamps.append(stamp)

    def column(self, j: int, width: int) -> tuple[np.ndarray | None, np.ndarray]:
        """Array ``j`` of all parts (N, width), NaN where a part lacks it, and the (N,) rows
        whose message left it empty; the parts' arrays are released."""
        sizes = [s.size for s in self.stamps]
        arrays = []
        absent = []
        for (_n, arrs, abs_), s in zip(self.parts, sizes, strict=True):
            arrays.append(arrs[j])
            a = abs_[j] if j < len(abs_) else None
            absent.append(np.ones(s, dtype=bool) if arrs[j] is None
                          else (np.zeros(s, dtype=bool) if a is None else a))
            arrs[j] = None
        empty = np.concatenate(absent) if absent else np.zeros(0, dtype=bool)
        if all(a is None for a in arrays):
            return None, empty
        return _concat(arrays, sizes, width), empty


# -- the collector: one pass over the files ---------------------------------------------------
class _Collector:
    """Dispatches message batches to the decoders of the stream channels (and, when
    surveying, collects the facts of every other topic)."""

    def __init__(self, topics: TopicMap, cables: Sequence[str] | None, *,
                 survey: bool = False, keep_going: bool = False) -> None:
        self.topics = topics
        self.survey = survey
        self.keep_going = keep_going
        self.walk = WalkResult()
        self.walks: list[tuple[Path, WalkResult]] = []
        self.robot_cables = None if cables is None else tuple(cables)
        self.failed: dict[str, CableidError] = {}
        if self.robot_cables is not None:
            unknown = sorted(set(topics.cables) - set(self.robot_cables))
            if unknown:
                err = CableNameError(f"[cables] names {', '.join(unknown)}, not cable(s) of the "
                                     f"robot file (its cables: {', '.join(self.robot_cables)})")
                if not keep_going:
                    raise err
                self.failed["cable_state"] = err
            self.cables: tuple[str, ...] | None = self.robot_cables
            self.where = "the robot file"
        elif topics.cables:
            self.cables, self.where = tuple(topics.cables), "[cables]"
        else:
            self.cables, self.where = None, ""
        self.streams: dict[str, _Acc] = {}
        self.stats: dict[str, TopicStats] = {}
        self._decoders: dict[int, Any] = {}

    def begin(self, path: Path) -> WalkResult:
        """Start the next file: its channel ids are its own."""
        self.walk = WalkResult()
        self.walks.append((path, self.walk))
        self._decoders = {}
        return self.walk

    @property
    def joints(self) -> tuple[str, ...] | None:
        if self.cables is None:
            return None
        return tuple(self.topics.joint_of(c) for c in self.cables)

    # -- channel set-up -------------------------------------------------------------------
    def _decoder(self, cid: int):
        dec = self._decoders.get(cid)
        if dec is not None:
            return dec
        ch = self.walk.channels.get(cid)
        if ch is None:  # a channel not (yet) defined: skip its messages, look again later
            return (None, None)
        st = self.stats.setdefault(ch.topic, TopicStats(ch.topic))
        st.encodings.add(ch.message_encoding)
        schema = self.walk.schemas.get(ch.schema_id)
        name = cdr.normalize_type(schema.name) if schema is not None else ""
        if name:
            st.schemas.add(name)
        role = self.topics.role_of(ch.topic)
        fn = None
        if role is not None:
            try:
                fn = self._stream_decoder(role, ch, name)
            except CableidError as err:
                if not self.keep_going:
                    raise
                self.failed.setdefault(role, err)
        elif self.survey:
            fn = self._survey_decoder(ch, name)
        dec = (st, fn)
        self._decoders[cid] = dec
        return dec

    def _pose_acc(self, role: str, topic: str) -> _PoseAcc:
        acc = self.streams.get(role)
        if not isinstance(acc, _PoseAcc):
            acc = _PoseAcc(role, topic, self.topics.pose_settings.child_frame)
            self.streams[role] = acc
        return acc

    def _joint_acc(self, role: str, topic: str) -> _JointAcc:
        acc = self.streams.get(role)
        if not isinstance(acc, _JointAcc):
            acc = _JointAcc(role, topic, self.joints, self.cables, self.where)
            self.streams[role] = acc
        return acc

    def _stream_decoder(self, role: str, ch: ChannelInfo, name: str):
        enc = ch.message_encoding
        if enc not in ("cdr", "json"):
            raise LogError(f"topic {ch.topic}: unsupported message encoding {enc!r}; expected "
                           "cdr or json")
        if role == "pose":
            if enc == "cdr" and name not in cdr.POSE_TYPES:
                raise LogError(f"topic {ch.topic}: expected schema {_ACCEPTED['pose']} for the "
                               f"pose stream, got {name or 'no schema'!r}")
            pacc = self._pose_acc(role, ch.topic)
            pacc.encodings.add(enc)
            pacc.types.add(name)
            if enc == "cdr":
                return self._cdr_pose(pacc, name)
            return self._json_pose(pacc, name)
        acc = self._joint_acc(role, ch.topic)
        acc.encodings.add(enc)
        acc.types.add(name)
        if enc == "cdr":
            if name == cdr.JOINT_STATE:
                acc.kinds.add("joint")
                return self._cdr_joint(acc)
            if name in cdr.ARRAY_TYPES and role != "cable_state":
                return self._cdr_array(acc, name)
            raise LogError(f"topic {ch.topic}: expected schema {_ACCEPTED[role]} for the "
                           f"{role.replace('_', ' ')} stream, got {name or 'no schema'!r}")
        acc.kinds.add("joint")
        if len(acc.kinds) > 1:
            raise LogError(f"topic {ch.topic}: JointState and MultiArray messages on one "
                           "stream; expected one type")
        return self._json_joint(acc)

    # -- decoders ---------------------------------------------------------------------------
    def _cdr_pose(self, acc: _PoseAcc, msgtype: str) -> Callable[..., None]:
        many = msgtype == cdr.TF_MESSAGE

        def decode(buf, lt, off, sz) -> None:
            if many and acc.child_frame is None:
                layouts = cdr.decode_pose_batch(buf, off, sz, msgtype, values=False)
                self._adopt_child(acc, {c for d in layouts
                                        for c in d.layout.child_frames})  # type: ignore[union-attr]
            for d in cdr.decode_pose_batch(buf, off, sz, msgtype, acc.child_frame):
                layout = d.layout
                assert isinstance(layout, cdr.PoseLayout) and d.stamp_ns is not None
                for c in layout.child_frames:
                    acc.child_frames[c] += d.rows.size
                if not layout.matched:
                    acc.unmatched += d.rows.size
                    continue
                xyz, quat = d.values
                acc.add(d.stamp_ns, lt[d.rows], xyz, quat)  # type: ignore[arg-type]
        return decode

    @staticmethod
    def _adopt_child(acc: _PoseAcc, frames: set[str]) -> None:
        """No ``[pose] child_frame``: take the child frame when the topic has only one."""
        if len(frames) == 1:
            acc.child_frame = frames.pop()
            acc.adopted = True
        elif frames:
            raise LogError(f"topic {acc.topic} carries the transforms of several child frames "
                           f"({', '.join(sorted(frames))}); say which one is the platform "
                           "with [pose] child_frame in the topic map")

    def _json_pose(self, acc: _PoseAcc, name: str) -> Callable[..., None]:
        def decode(buf, lt, off, sz) -> None:
            msgs = jsonfmt.loads_batch(buf, off, sz, acc.topic)
            kind = name if name in jsonfmt.POSE_TYPES else _sniff_pose(msgs)
            if kind == jsonfmt.POSE_IN_FRAME:
                stamp, xyz, quat = jsonfmt.pose_columns(msgs, acc.topic)
                acc.add(stamp, lt, xyz, quat)
                return
            many = kind == jsonfmt.FRAME_TRANSFORMS
            if many and acc.child_frame is None:
                *_, frames = jsonfmt.frame_transform_columns(msgs, acc.topic, None, many=True)
                self._adopt_child(acc, set(frames))
            rows, stamp, xyz, quat, frames = jsonfmt.frame_transform_columns(
                msgs, acc.topic, acc.child_frame, many=many)
            for c in frames:
                acc.child_frames[c] += 1
            acc.unmatched += len(msgs) - rows.size
            if rows.size:
                acc.add(stamp, lt[rows], xyz, quat)
        return decode

    def _cdr_joint(self, acc: _JointAcc) -> Callable[..., None]:
        def decode(buf, lt, off, sz) -> None:
            for d in cdr.decode_joint_state_batch(buf, off, sz):
                layout = d.layout
                assert isinstance(layout, cdr.JointStateLayout)
                for j, arr in enumerate(d.values):
                    if arr is not None and arr.shape[1] != len(layout.names):
                        field_name = ("position", "velocity", "effort")[j]
                        raise LogError(f"topic {acc.topic}: field {field_name} has "
                                       f"{arr.shape[1]} values for {len(layout.names)} names")
                acc.add(layout.names, d.stamp_ns, lt[d.rows], list(d.values))
        return decode

    def _json_joint(self, acc: _JointAcc) -> Callable[..., None]:
        def decode(buf, lt, off, sz) -> None:
            msgs = jsonfmt.loads_batch(buf, off, sz, acc.topic)
            for rows, names, st, arrays, absent in jsonfmt.joint_state_columns(msgs, acc.topic):
                acc.add(names, st, lt[rows], list(arrays), list(absent))
        return decode

    def _cdr_array(self, acc: _JointAcc, msgtype: str) -> Callable[..., None]:
        def decode(buf, lt, off, sz) -> None:
            for d in cdr.decode_array_batch(buf, off, sz, msgtype):
                (data,) = d.values
                acc.add(None, None, lt[d.rows], [data])
        acc.kinds.add("array")
        return decode

    def _survey_decoder(self, ch: ChannelInfo, name: str):
        """Layouts only, for the facts ``log info`` lists (joint names, child frames ...)."""
        st = self.stats[ch.topic]
        enc = ch.message_encoding
        if enc == "cdr" and name == cdr.JOINT_STATE:
            def joints(buf, lt, off, sz) -> None:
                for d in cdr.decode_joint_state_batch(buf, off, sz, values=False):
                    layout = d.layout
                    assert isinstance(layout, cdr.JointStateLayout)
                    st.joint_sets[layout.names] += d.rows.size
                    for fname, (n, _o) in zip(("position", "velocity", "effort"),
                                              layout.arrays, strict=True):
                        if n:
                            st.fields[fname] += d.rows.size
            return joints
        if enc == "cdr" and name in cdr.POSE_TYPES and name != cdr.POSE_STAMPED \
                and name != cdr.POSE_WITH_COVARIANCE_STAMPED:
            def frames(buf, lt, off, sz) -> None:
                for d in cdr.decode_pose_batch(buf, off, sz, name, values=False):
                    for c in d.layout.child_frames:  # type: ignore[union-attr]
                        st.child_frames[c] += d.rows.size
            return frames
        if enc == "cdr" and name in cdr.ARRAY_TYPES:
            def lengths(buf, lt, off, sz) -> None:
                for d in cdr.decode_array_batch(buf, off, sz, name, values=False):
                    st.array_lengths[d.layout.count] += d.rows.size  # type: ignore[union-attr]
            return lengths
        if enc == "json" and name in (jsonfmt.JOINT_STATE, jsonfmt.FRAME_TRANSFORM,
                                      jsonfmt.FRAME_TRANSFORMS):
            def json_facts(buf, lt, off, sz) -> None:
                msgs = jsonfmt.loads_batch(buf, off, sz, ch.topic)
                if name == jsonfmt.JOINT_STATE:
                    for m in msgs:
                        names = m.get("name") if isinstance(m, dict) else None
                        if isinstance(names, list):
                            st.joint_sets[tuple(map(str, names))] += 1
                            for fname in ("position", "velocity", "effort"):
                                if m.get(fname):
                                    st.fields[fname] += 1
                    return
                for m in msgs:
                    group = (m.get("transforms") or [] if name == jsonfmt.FRAME_TRANSFORMS
                             else [m]) if isinstance(m, dict) else []
                    for tf in group:
                        if isinstance(tf, dict):
                            st.child_frames[str(tf.get("child_frame_id", ""))] += 1
            return json_facts
        return None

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
            st, fn = self._decoder(cid)
            if st is None:
                continue
            st.messages += lt.size
            lo, hi = int(lt.min()), int(lt.max())
            st.first_log_ns = lo if st.first_log_ns is None else min(st.first_log_ns, lo)
            st.last_log_ns = hi if st.last_log_ns is None else max(st.last_log_ns, hi)
            if fn is None:
                continue
            role = self.topics.role_of(st.topic)
            if role is not None and role in self.failed:
                continue
            acc = self.streams.get(role) if role is not None else None
            if acc is not None:
                acc.messages += lt.size
            if acc is None:  # a surveyed topic: its facts stay partial when it is damaged
                try:
                    fn(buf, lt, off, sz)
                except (CableidError, Exception) as err:  # noqa: BLE001 - damage, see _decode
                    if isinstance(err, MemoryError):
                        raise
                continue
            failure = self._decode(fn, acc, buf, lt, off, sz)
            if failure is not None:
                self._fail(role, st.topic, failure)

    def _decode(self, fn, acc: _Acc, buf, lt, off, sz) -> CableidError | None:
        """Decode a batch; when it fails, message by message: the messages that still fail
        are damaged (counted in ``acc.undecodable``), not the end of the stream.

        Returns the error to fail the stream with: the first message's when none of the
        stream's messages could be decoded after many tries (a systematic problem, such as a
        wrong type or a cable absent from every message), else None.
        """
        mark = acc.checkpoint()
        try:
            fn(buf, lt, off, sz)
            return None
        except MemoryError:
            raise
        except (CableidError, Exception) as err:  # noqa: BLE001 - damage, counted
            first = err
        acc.restore(mark)
        if lt.size == 1:
            self._damaged(acc, first)
        else:
            for k in range(lt.size):
                mark = acc.checkpoint()
                try:
                    fn(buf, lt[k:k + 1], off[k:k + 1], sz[k:k + 1])
                except MemoryError:
                    raise
                except (CableidError, Exception) as err:  # noqa: BLE001 - damage, counted
                    acc.restore(mark)
                    self._damaged(acc, err)
        if acc.role in _OPTIONAL:  # left out after the walk if unusable, never fatal
            return None
        if acc.samples == 0 and acc.undecodable >= _SYSTEMATIC and acc.damage_error is not None:
            return acc.damage_error
        return None

    @staticmethod
    def _damaged(acc: _Acc, err: BaseException) -> None:
        acc.undecodable += 1
        if acc.damage_error is None:
            acc.damage_error = _as_log_error(acc.topic, err)

    def _fail(self, role: str | None, topic: str, err: CableidError) -> None:
        if role is None:  # a surveyed topic cableid does not use: its facts stay partial
            return
        if not self.keep_going:
            raise err from None
        self.failed.setdefault(role, err)

    # -- after the walk ---------------------------------------------------------------------
    def resolve_cables(self) -> tuple[str, ...]:
        """The run's cables (robot, ``[cables]`` or, without either, the cable state's most
        common joint set); the joint streams' raw parts put in cable order."""
        cable = self.streams.get("cable_state")
        assert isinstance(cable, _JointAcc)
        if self.cables is None:
            if not cable.sets:
                raise LogError(f"topic {cable.topic}: no JointState message; the cable state "
                               "stream must be a sensor_msgs/msg/JointState")
            names, _count = max(cable.sets.items(), key=lambda kv: kv[1])
            if cable.first_names is not None and set(cable.first_names) == set(names):
                names = cable.first_names
            where = ("the stream's first message" if names == cable.first_names
                     else "the stream's most common joint set")
            self.cables, self.where = names, where
            for role in _JOINT_ROLES:
                acc = self.streams.get(role)
                if isinstance(acc, _JointAcc) and role in self.streams:
                    own = "cable_state" if acc is cable else role
                    label = where if own == "cable_state" else cable.topic
                    try:
                        acc.resolve(names, names, label, 3)
                    except CableNameError as err:
                        if acc is cable:
                            raise
                        theirs = acc.first_names or ()
                        raise CableNameError(
                            f"topic {acc.topic}: cable names {', '.join(theirs)} do not match "
                            f"those of {cable.topic} ({', '.join(names)})") from err
        return self.cables


def _undecodable(acc: _Acc) -> bool:
    """The stream's messages could not be decoded: none of them, or most (a systematic
    problem, not damage)."""
    return bool(acc.undecodable and acc.damage_error is not None and (
        acc.samples == 0 or acc.undecodable > _DAMAGED_FRACTION * acc.messages))


def _as_log_error(topic: str, err: BaseException) -> CableidError:
    """``err`` from a decoder as cableid's own error naming the topic."""
    if isinstance(err, cdr.CdrError):
        return LogError(f"topic {topic}: {err}")
    if isinstance(err, CableidError):
        return err
    if isinstance(err, RecursionError):
        return LogError(f"topic {topic}: message nested too deep to be a message of the type")
    return LogError(f"topic {topic}: message not of the expected type ({type(err).__name__})")


def _sniff_pose(msgs: list) -> str:
    """JSON pose type of a channel whose schema name is not one cableid knows."""
    m = msgs[0] if msgs else None
    if isinstance(m, dict):
        if "transforms" in m:
            return jsonfmt.FRAME_TRANSFORMS
        if "translation" in m:
            return jsonfmt.FRAME_TRANSFORM
    return jsonfmt.POSE_IN_FRAME


# -- cleaning ---------------------------------------------------------------------------------
def _main_cluster(stamp: np.ndarray) -> np.ndarray:
    """(m,) bool: stamps of the stream's bulk; those separated from it by more than an hour
    (a damaged stamp, e.g. 2**62 s or a wrapped int64) are False."""
    if stamp.size < 2:
        return np.ones(stamp.size, dtype=bool)
    order = np.argsort(stamp, kind="stable")
    s = stamp[order].astype(np.float64)
    cut = np.flatnonzero(np.diff(s) > _STAMP_GAP_NS)
    if cut.size == 0:
        return np.ones(stamp.size, dtype=bool)
    bounds = np.r_[0, cut + 1, stamp.size]
    sizes = np.diff(bounds)
    g = int(np.argmax(sizes))
    keep = np.zeros(stamp.size, dtype=bool)
    keep[order[bounds[g]:bounds[g + 1]]] = True
    return keep


@dataclass
class _Cleaned:
    stamp: np.ndarray
    arrays: list[np.ndarray | None]
    nonfinite: int
    outliers: int
    reordered: int
    duplicates: int


def _clean_rows(stamp: np.ndarray, arrays: list[np.ndarray | None],
                finite: np.ndarray) -> _Cleaned:
    """Drop rows that are not ``finite`` or whose stamps are far from the rest, sort by stamp
    (stable), drop repeated stamps."""
    def take(rows):
        return stamp[rows], [None if a is None else a[rows] for a in arrays]

    nonfinite = int(stamp.size - finite.sum())
    if nonfinite:
        stamp, arrays = take(finite)
    keep = _main_cluster(stamp)
    outliers = int(stamp.size - keep.sum())
    if outliers:
        stamp, arrays = take(keep)
    reordered = 0
    if stamp.size > 1:
        late = stamp[1:] < np.maximum.accumulate(stamp)[:-1]
        reordered = int(late.sum())
        if reordered:
            stamp, arrays = take(np.argsort(stamp, kind="stable"))
    duplicates = 0
    if stamp.size > 1:
        keep = np.r_[True, stamp[1:] != stamp[:-1]]
        duplicates = int(stamp.size - keep.sum())
        if duplicates:
            stamp, arrays = take(keep)
    return _Cleaned(stamp, arrays, nonfinite, outliers, reordered, duplicates)


def _optional_arrays(stamp: np.ndarray, velocity: np.ndarray | None,
                     effort: np.ndarray | None, absent: tuple[np.ndarray, np.ndarray],
                     cables: tuple[str, ...]
                     ) -> tuple[np.ndarray | None, np.ndarray | None, dict[str, int],
                                tuple[str, ...], dict[str, dict[int, str]]]:
    """Cable-state ``velocity`` / ``effort`` that some messages left empty (CONTRACT: "may be
    empty"), or whose column of one cable is dead (NaN in many messages: a broken load cell).

    A sample whose message has no such array (``absent``, (N,) bool each) is not damaged, its
    position stands: the gaps are filled by linear interpolation in time. An array empty in
    over half of the messages, or dead in every column, is left out of the run (the positions
    stay). A column not finite in more than :data:`_MASK_FRACTION` of the messages is masked
    for its cable (see :func:`_mask_columns`). Sporadic NaN values in the other columns stay
    NaN (damage: the caller drops and counts those samples).

    Returns velocity, effort, ``filled``, ``fields_dropped`` and the masked columns (array
    name: column index: why)."""
    filled: dict[str, int] = {}
    dropped: list[str] = []
    masked: dict[str, dict[int, str]] = {}
    out: list[np.ndarray | None] = []
    for name, arr, empty in (("velocity", velocity, absent[0]), ("effort", effort, absent[1])):
        if arr is None:
            out.append(None)
            continue
        k = int(empty.sum())
        if 2 * k > empty.size:
            dropped.append(name)
            out.append(None)
            continue
        present = ~empty
        cols, dead = _mask_columns(arr[present], cables)
        if dead:
            dropped.append(f"{name} ({dead})")
            out.append(None)
            continue
        if cols:
            masked[name] = cols
            arr = _nan_masked(arr, list(cols))
        if k:
            have = np.flatnonzero(present)
            order = have[np.argsort(stamp[have], kind="stable")]
            t = (stamp - stamp[order[0]]).astype(float)
            arr = arr.copy()
            for j in range(arr.shape[1]):
                src = order[np.isfinite(arr[order, j])]
                arr[empty, j] = (np.interp(t[empty], t[src], arr[src, j]) if src.size
                                 else np.nan)
            filled[name] = k
        out.append(arr)
    return out[0], out[1], filled, tuple(dropped), masked


def _mask_columns(arr: np.ndarray, cables: tuple[str, ...]) -> tuple[dict[int, str], str]:
    """The columns of ``arr`` (N, n) to mask for their cable (not finite in more than
    :data:`_MASK_FRACTION` of the rows), by index: ``"of c3 (not finite in 100% of
    messages)"``; and, when every column is dead (over :data:`_DEAD_FRACTION`), why the whole
    array is unusable (:func:`_dead_columns`), else ""."""
    if arr.shape[0] == 0:
        return {}, ""
    bad = (~np.isfinite(arr)).mean(axis=0)
    if np.all(bad > _DEAD_FRACTION):
        return {}, _dead_columns(arr, cables)
    return ({int(j): f"of {cables[j]} (not finite in {bad[j]:.0%} of messages)"
             for j in np.flatnonzero(bad > _MASK_FRACTION)}, "")


def _nan_masked(arr: np.ndarray, masked: Sequence[int]) -> np.ndarray:
    """``arr`` with the values of its ``masked`` columns that are not finite (inf too) NaN."""
    if not masked:
        return arr
    arr = arr.copy()
    for j in masked:
        arr[~np.isfinite(arr[:, j]), j] = np.nan
    return arr


def _finite_rows(arr: np.ndarray, masked: Sequence[int]) -> np.ndarray:
    """(N,) rows of ``arr`` finite in every column that is not ``masked``."""
    keep = np.ones(arr.shape[1], dtype=bool)
    keep[list(masked)] = False
    return np.isfinite(arr[:, keep]).all(axis=1)


def _dead_columns(arr: np.ndarray, cables: tuple[str, ...]) -> str:
    """``"c3 NaN in 100% of messages"`` for the columns not finite in most rows; else ""."""
    if arr.shape[0] == 0:
        return ""
    bad = (~np.isfinite(arr)).mean(axis=0)
    dead = np.flatnonzero(bad > _DEAD_FRACTION)
    return ", ".join(f"{cables[j]} not finite in {bad[j]:.0%} of messages" for j in dead)


def _frame_positions(xyz: np.ndarray, settings: PoseSettings) -> np.ndarray:
    """Positions (N, 3) from the motion-capture frame into the robot's: ``R p + t``.

    A component whose coefficient is zero does not enter (a NaN z stays out of x and y).
    """
    if settings.is_identity:
        return xyz
    r = settings.rotation_matrix
    out = np.zeros_like(xyz)
    for j in range(3):
        nz = r[:, j] != 0
        out[:, nz] += xyz[:, j:j + 1] * r[nz, j]
    return out + np.asarray(settings.translation)


def _frame_orientations(quat: np.ndarray, settings: PoseSettings) -> np.ndarray:
    """Orientations (N, 4) ``[x, y, z, w]`` (valid quaternions) into the robot frame.

    The platform frame turns with the base frame, so ``q`` becomes ``R q R^T``: a body that the
    motion-capture system sees aligned with its own axes is level in the robot frame.
    """
    r = settings.rotation_matrix
    if np.array_equal(r, np.eye(3)):
        return quat
    qr = matrix_to_quat(r)
    return quat_multiply(quat_multiply(qr, quat), quat_conjugate(qr))


def _valid_quaternions(quat: np.ndarray) -> np.ndarray:
    """(N,) bool: rows that are rotations (finite, not zero)."""
    with np.errstate(all="ignore"):  # 1e300 components overflow: not a rotation either
        norm = np.linalg.norm(quat, axis=1)
    return np.isfinite(norm) & (norm > 1e-9)


def _orientation(quat: np.ndarray | None) -> tuple[np.ndarray | None, int]:
    """Unit quaternions, sign-continuous in time (``q`` and ``-q`` are the same rotation;
    the first has ``w >= 0``); None, with the count, when some are not valid (zero or not
    finite)."""
    if quat is None or quat.shape[0] == 0:
        return None, 0
    bad = ~_valid_quaternions(quat)
    if bad.any():
        return None, int(bad.sum())
    q = quat / np.linalg.norm(quat, axis=1)[:, None]
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flip = np.r_[q[0, 3] < 0, dots < 0]
    sign = np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)
    return q * sign[:, None], 0


def _clean_pose(acc: _PoseAcc, dimension: int, settings: PoseSettings,
                orientation_required: bool = False) -> StreamData:
    stamp = np.concatenate(acc.stamps) if acc.stamps else np.empty(0, dtype=np.int64)
    sizes = [s.size for s in acc.stamps]
    xyz = _concat(acc.xyz, sizes, 3) if sizes else np.empty((0, 3))  # type: ignore[arg-type]
    quat = None
    if any(q is not None for q in acc.quat):
        quat = _concat(acc.quat, sizes, 4)
    acc.xyz, acc.quat = [], []
    xyz = _frame_positions(xyz, settings)
    finite = np.asarray(np.isfinite(xyz[:, :dimension]).all(axis=1))
    invalid = 0
    if orientation_required:  # a rigid platform: the orientation is a used value
        if quat is None:
            raise LogError(f"topic {acc.topic}: the robot's platform is rigid, so the pose "
                           "stream must carry the orientation; its messages have none")
        good = _valid_quaternions(quat)
        invalid = int((finite & ~good).sum())
        finite &= good
    c = _clean_rows(stamp, [xyz, quat], finite)
    kept, quat = c.arrays
    assert kept is not None
    xyz = kept
    if quat is not None and not settings.is_identity:
        valid = _valid_quaternions(quat)
        if valid.all():
            quat = _frame_orientations(quat, settings)
        else:
            quat = np.where(valid[:, None], quat, np.nan)
    orientation, dropped = _orientation(quat)
    invalid += dropped
    spread: tuple[float, ...] = ()
    if c.stamp.size:
        with warnings.catch_warnings():  # a column of NaN (a z the planar robot does not use)
            warnings.simplefilter("ignore", RuntimeWarning)
            lo, hi = np.nanpercentile(xyz, [2, 98], axis=0)
        spread = tuple(float(v) if np.isfinite(v) else 0.0 for v in hi - lo)
    latency = settings.latency
    if latency:
        c.stamp = c.stamp - int(round(latency * 1e9))
    report = StreamReport(
        topic=acc.topic, messages=acc.messages, kept=int(c.stamp.size),
        nonfinite=c.nonfinite - (invalid if orientation_required else 0),
        reordered=c.reordered, duplicates=c.duplicates, log_time_stamps=acc.log_time_stamps,
        encodings=tuple(sorted(acc.encodings)), stamp_outliers=c.outliers,
        types=tuple(sorted(acc.types)), skipped=acc.unmatched, undecodable=acc.undecodable,
        child_frame=acc.child_frame or "", orientation_invalid=invalid, axis_spread=spread,
    )
    if c.stamp.size == 0:
        raise MissingStreamError(_no_samples(acc, c))
    return StreamData(c.stamp, xyz, None, None, report, orientation)


def _no_samples(acc: _Acc, c: _Cleaned, extra: str = "") -> str:
    parts = [f"{acc.messages} messages"]
    if c.nonfinite:
        parts.append(f"{c.nonfinite} dropped with NaN/infinite values")
    if c.outliers:
        parts.append(f"{c.outliers} with stamps far from the rest")
    return (f"topic {acc.topic} ({acc.role.replace('_', ' ')} stream) has no valid samples: "
            f"{', '.join(parts)}{extra}")


def _clean_cable_state(acc: _JointAcc, cables: tuple[str, ...],
                       scale: np.ndarray | None, use_effort: bool) -> StreamData:
    n = len(cables)
    stamp = np.concatenate(acc.stamps) if acc.stamps else np.empty(0, dtype=np.int64)
    position, _ = acc.column(0, n)
    velocity, v_empty = acc.column(1, n)
    effort, e_empty = acc.column(2, n)
    acc.parts = []
    if not use_effort:
        effort = None
    if position is None:
        if stamp.size == 0:
            raise MissingStreamError(_no_cable_joints(acc))
        raise LogError(f"topic {acc.topic}: field position (encoder cable length) is empty "
                       "in every message")
    dead = _dead_columns(position, cables)
    if scale is not None:
        position *= scale
        if velocity is not None:
            velocity *= scale
    velocity, effort, filled, dropped, masked = _optional_arrays(
        stamp, velocity, effort, (v_empty, e_empty), cables)
    finite = np.isfinite(position).all(axis=1)
    for name, extra in (("velocity", velocity), ("effort", effort)):
        if extra is not None:
            finite &= _finite_rows(extra, list(masked.get(name, {})))
    c = _clean_rows(stamp, [position, velocity, effort], finite)
    position, velocity, effort = c.arrays
    report = StreamReport(
        topic=acc.topic, messages=acc.messages, kept=int(c.stamp.size), nonfinite=c.nonfinite,
        reordered=c.reordered, duplicates=c.duplicates, log_time_stamps=acc.log_time_stamps,
        encodings=tuple(sorted(acc.encodings)), filled=filled, fields_dropped=dropped,
        columns_masked=tuple(f"{name} {why}" for name, cols in masked.items()
                             for why in cols.values()),
        stamp_outliers=c.outliers, types=tuple(sorted(acc.types)), skipped=acc.skipped,
        ignored_joints=tuple(acc.ignored), undecodable=acc.undecodable,
    )
    if c.stamp.size == 0:
        raise MissingStreamError(_no_samples(acc, c, f" ({dead})" if dead else ""))
    assert position is not None
    return StreamData(c.stamp, position, velocity, effort, report)


def _no_cable_joints(acc: _JointAcc) -> str:
    joints = {n for names in acc.sets for n in names}
    mapped = ", ".join(c if j == c else f"{c} = {j}"
                       for c, j in zip(acc.cables or (), acc.joints or (), strict=True))
    return (f"topic {acc.topic}: no message carries the cables' joints ({mapped}); joints on "
            f"the topic: {', '.join(sorted(joints)) or 'none'} (map them with [cables] in the "
            "topic map)")


def _clean_optional(acc: _JointAcc, cables: tuple[str, ...], order: tuple[str, ...] | None
                    ) -> tuple[StreamData | None, str]:
    """A command or tension stream, or (None, why it is left out)."""
    n = len(cables)
    stamp = np.concatenate(acc.stamps) if acc.stamps else np.empty(0, dtype=np.int64)
    if len(acc.kinds) > 1:
        raise LogError(f"topic {acc.topic}: JointState and MultiArray messages on one stream; "
                       "expected one type")
    values: np.ndarray | None
    if acc.kinds == {"array"}:
        values = _array_columns(acc, cables, order)
    else:
        values, _ = acc.column(2, n)  # JointState effort
    if values is None:
        return None, ("field effort is empty in every message" if stamp.size
                      else "no message carries the cables' joints")
    acc.parts = []
    cols, dead = _mask_columns(values, cables)
    if dead:
        return None, dead
    finite = _finite_rows(values, list(cols))
    values = _nan_masked(values, list(cols))
    c = _clean_rows(stamp, [values], finite)
    (kept,) = c.arrays
    report = StreamReport(
        topic=acc.topic, messages=acc.messages, kept=int(c.stamp.size), nonfinite=c.nonfinite,
        reordered=c.reordered, duplicates=c.duplicates, log_time_stamps=acc.log_time_stamps,
        encodings=tuple(sorted(acc.encodings)), stamp_outliers=c.outliers,
        types=tuple(sorted(acc.types)), skipped=acc.skipped, ignored_joints=tuple(acc.ignored),
        undecodable=acc.undecodable,
        columns_masked=tuple(f"{'values' if acc.kinds == {'array'} else 'effort'} {why}"
                             for why in cols.values()),
    )
    if c.stamp.size == 0:
        return None, _no_samples(acc, c).split(": ", 1)[1]
    assert kept is not None
    return StreamData(c.stamp, kept, None, None, report), ""


def _array_columns(acc: _JointAcc, cables: tuple[str, ...], order: tuple[str, ...] | None
                   ) -> np.ndarray:
    """(N, n) cable values of MultiArray parts: element ``k`` is cable ``order[k]``."""
    names = order if order is not None else cables
    unknown = [c for c in names if c not in cables]
    missing = [c for c in cables if c not in names]
    if unknown or missing:
        parts = []
        if unknown:
            parts.append(f"names {', '.join(unknown)}, not cable(s) of the run")
        if missing:
            parts.append(f"lacks cable(s) {', '.join(missing)}")
        raise CableNameError(f"[arrays] {acc.role} {'; '.join(parts)} (cables: "
                             f"{', '.join(cables)})")
    counts = sorted({p[1][0].shape[1] for p in acc.parts if p[1][0] is not None})
    short = [k for k in counts if k < len(names)]
    if short:
        raise LogError(f"topic {acc.topic}: array of {short[0]} elements is shorter than the "
                       f"cable list ({len(names)}: {', '.join(names)}"
                       f"{' from [arrays] ' + acc.role if order is not None else ''})")
    if order is None and any(k > len(names) for k in counts):
        raise LogError(f"topic {acc.topic}: array of {max(counts)} elements for "
                       f"{len(names)} cables; say which element is which cable with "
                       f"[arrays] {acc.role} in the topic map")
    cols = np.array([names.index(c) for c in cables], dtype=np.intp)
    sizes = [s.size for s in acc.stamps]
    columns: list[np.ndarray | None] = [None if p[1][0] is None else p[1][0][:, cols]
                                        for p in acc.parts]
    return _concat(columns, sizes, len(cables))


@dataclass
class Scan:
    """Everything one pass over a log found: cleaned streams, per-topic counts, damage."""

    path: Path
    source: LogSource
    topics: TopicMap
    walk: WalkResult
    walks: list[tuple[Path, WalkResult]]
    stats: dict[str, TopicStats]
    streams: dict[str, StreamData]
    cable_names: tuple[str, ...]
    dimension: int
    dimension_from: str
    """Where the dimension came from: ``"robot"``, ``"attachment"`` (the robot file attached
    to the log) or ``"pose"`` (the pose data)."""
    report: DamageReport
    problems: dict[str, CableidError] = field(default_factory=dict)
    """Streams that could not be read (only when scanning with ``keep_going``)."""
    adopted_child_frame: bool = False


def _merge_walks(walks: list[tuple[Path, WalkResult]], bag: bool) -> WalkResult:
    if len(walks) == 1:
        return walks[0][1]
    out = WalkResult()
    out.footer = all(w.footer for _, w in walks)
    for path, w in walks:
        out.size += w.size
        out.chunks += w.chunks
        out.profile = out.profile or w.profile
        out.library = out.library or w.library
        out.metadata.update(w.metadata)
        out.attachments.update(w.attachments)
        out.messages += w.messages
        out.chunks_damaged += w.chunks_damaged
        out.messages_lost += w.messages_lost
        out.chunks_missing += w.chunks_missing
        out.messages_missing += w.messages_missing
        out.damage += [f"{path.name}: {d}" if bag else d for d in w.damage]
        if w.truncated and not out.truncated:
            out.truncated = True
            out.truncated_at = w.truncated_at
            out.truncated_reason = (f"{path.name}: {w.truncated_reason}" if bag
                                    else w.truncated_reason)
    return out


def _attached_dimension(walk: WalkResult) -> int | None:
    """``dimension`` of the robot file attached to the log (cableid's writer attaches it)."""
    raw = walk.attachments.get(ROBOT_ATTACHMENT)
    if raw is None:
        return None
    try:
        dim = tomllib.loads(raw.decode("utf-8")).get("dimension")
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError):
        return None
    return dim if dim in (2, 3) and not isinstance(dim, bool) else None


def _pose_dimension(acc: _PoseAcc, settings: PoseSettings) -> int:
    """3 when some pose sample has a finite, non-zero z (in the robot frame); else 2."""
    for xyz in acc.xyz:
        if xyz is None:
            continue
        z = _frame_positions(xyz, settings)[:, 2]
        if np.any(np.isfinite(z) & (z != 0)):
            return 3
    return 2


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
    survey: bool = False,
    keep_going: bool = False,
    orientation_required: bool = False,
) -> Scan:
    """Walk a log once and return its cleaned streams (see :func:`read_run`).

    ``cable_names=None`` takes the cables from ``[cables]`` or, without it, from the
    cable-state stream (its most common joint set, in the order of its first message);
    ``dimension=None`` takes it from the log as :func:`read_run` does without a robot.
    ``survey`` also collects the facts of the topics that are not streams (joint names, child
    frames, array lengths: what ``log info`` lists); ``keep_going`` collects the problems of
    the streams in :attr:`Scan.problems` instead of raising them (a missing default topic is
    not one). ``orientation_required`` (a rigid platform) makes the orientation a used value:
    samples without a valid one are dropped, a pose stream without orientations is an error.
    Raises the errors listed in :func:`read_run`.
    """
    tm = as_topic_map(topics)
    source = log_source(path)
    col = _Collector(tm, cable_names, survey=survey, keep_going=keep_going)
    status = None
    if progress and sys.stderr.isatty():
        from rich.console import Console

        status = Console(stderr=True).status(f"reading {source.path.name}")
        status.start()
    try:
        for f in source.files:
            try:
                walk(f, col, col.begin(f))
            except CableidError:
                raise
            except (OSError, struct.error, ValueError, IndexError, KeyError) as err:
                raise LogError(f"{f}: cannot read log ({type(err).__name__}: {err})") from err
    finally:
        if status is not None:
            status.stop()
    return _finish(source, tm, col, cable_names, dimension, orientation_required)


def _stream_facts(col: _Collector) -> None:
    """The facts ``log info`` lists (joint names, child frames ...) of the streams' topics."""
    for acc in col.streams.values():
        st = col.stats.get(acc.topic)
        if st is None:
            continue
        if isinstance(acc, _JointAcc):
            st.joint_sets.update(acc.sets)
            st.fields.update(acc.fields)
            st.array_lengths.update(acc.lengths)
        elif isinstance(acc, _PoseAcc):
            st.child_frames.update(acc.child_frames)


def _finish(source: LogSource, tm: TopicMap, col: _Collector,
            cable_names: Sequence[str] | None, dimension: int | None,
            orientation_required: bool = False) -> Scan:
    w = _merge_walks(col.walks, source.bag)
    _stream_facts(col)
    found = sorted(col.stats)
    problems: dict[str, CableidError] = dict(col.failed)

    def problem(role: str, err: CableidError) -> None:
        if not col.keep_going:
            raise err
        problems.setdefault(role, err)

    for role in _REQUIRED:  # a stream that could not be decoded: its first message says why
        acc = col.streams.get(role)
        if acc is not None and role not in problems and _undecodable(acc):
            assert acc.damage_error is not None
            problem(role, acc.damage_error)

    # self-calibration (#14): a log without a pose topic, when no topic map names one, is read
    # without a pose stream (the platform poses become unknowns of the fit)
    missing: list[str] = []
    required: list[str] = []
    for role in _REQUIRED:
        if role in problems:
            continue
        acc = col.streams.get(role)
        if acc is None or acc.messages == 0:
            what = "not in the log" if acc is None else "has no messages"
            missing.append(f"{role.replace('_', ' ')} topic {tm.topic_of(role)} {what}")
            if not (role == "pose" and acc is None and pose_optional(tm)):
                required.append(role)
    if required:
        listing = ", ".join(found) if found else "none"
        err = MissingStreamError(f"{' and '.join(missing)} (topics found: {listing})")
        for role in required:
            problem(role, err)
    pose = col.streams.get("pose")
    if isinstance(pose, _PoseAcc) and "pose" not in problems and pose.samples == 0 \
            and pose.messages and not pose.undecodable:
        frames = ", ".join(sorted(pose.child_frames)) or "none"
        problem("pose", LogError(f"topic {pose.topic}: no transform with child_frame_id "
                                 f"{pose.child_frame!r} (child frames on the topic: {frames})"))
    if isinstance(pose, _PoseAcc) and pose.adopted and len(pose.child_frames) > 1:
        problem("pose", LogError(
            f"topic {pose.topic} carries the transforms of several child frames "
            f"({', '.join(sorted(pose.child_frames))}); say which one is the platform with "
            "[pose] child_frame in the topic map"))
    settings = tm.pose_settings
    source_dim = "robot"
    if dimension is None:
        dimension = _attached_dimension(w)
        source_dim = "attachment"
        if dimension is None and not isinstance(pose, _PoseAcc):
            dimension, source_dim = 3, "default"  # no pose stream, no robot: spatial assumed
        elif dimension is None:
            source_dim = "pose"
            dimension = _pose_dimension(pose, settings) if isinstance(pose, _PoseAcc) else 2
    names: tuple[str, ...] = ()
    if "cable_state" not in problems:
        try:
            names = col.resolve_cables()
        except CableidError as err:
            problem("cable_state", err)
    streams: dict[str, StreamData] = {}
    dropped: dict[str, str] = {}
    for role in STREAMS:
        acc = col.streams.get(role)
        if acc is None or role in problems or acc.messages == 0:
            continue
        if role in _OPTIONAL and not names:
            continue
        if _undecodable(acc):
            dropped[role] = (f"topic {acc.topic} ({role} stream) not used: "
                             f"{acc.undecodable} of {acc.messages} messages cannot be "
                             f"decoded ({acc.damage_error})")
            continue
        try:
            if isinstance(acc, _PoseAcc):
                streams[role] = _clean_pose(acc, dimension, settings, orientation_required)
            elif role == "cable_state":
                assert isinstance(acc, _JointAcc)
                streams[role] = _clean_cable_state(acc, names, tm.scale_of(names),
                                                   use_effort=tm.tension is None)
            else:
                assert isinstance(acc, _JointAcc)
                data, why = _clean_optional(acc, names, tm.arrays.get(role))
                if data is None:
                    dropped[role] = f"topic {acc.topic} ({role} stream) not used: {why}"
                else:
                    streams[role] = data
        except CableidError as err:
            problem(role, err)
    _check_overlap(streams, dropped, problem)
    report = DamageReport(
        streams={role: s.report for role, s in streams.items()},
        truncated=w.truncated, truncated_at=w.truncated_at, truncated_reason=w.truncated_reason,
        streams_dropped=dropped, chunks_skipped=w.chunks_damaged,
        messages_lost=w.messages_lost, chunks_missing=w.chunks_missing,
        messages_missing=w.messages_missing, damage=list(w.damage),
    )
    adopted = isinstance(pose, _PoseAcc) and pose.adopted
    return Scan(source.path, source, tm, w, col.walks, col.stats, streams, tuple(names),
                dimension, source_dim, report, problems, adopted)


def _check_overlap(streams: dict[str, StreamData], dropped: dict[str, str], problem) -> None:
    """Streams hours apart come from different clocks (sim time vs wall time): the pose and
    cable state are an error, an optional stream is left out."""
    cable = streams.get("cable_state")
    if cable is None:
        return

    def apart(a: np.ndarray, b: np.ndarray) -> float:
        return max(float(a[0]) - float(b[-1]), float(b[0]) - float(a[-1]), 0.0) * 1e-9

    for role in ("pose", *_OPTIONAL):
        s = streams.get(role)
        if s is None:
            continue
        gap = apart(s.stamp_ns, cable.stamp_ns)
        if gap * 1e9 <= _STAMP_GAP_NS:
            continue
        what = (f"the {role.replace('_', ' ')} stream ({s.report.topic}) and the cable state "
                f"({cable.report.topic}) are {gap:.0f} s apart: their stamps come from "
                "different clocks")
        if role == "pose":
            problem(role, LogError(what))
        else:
            del streams[role]
            dropped[role] = f"topic {s.report.topic} ({role} stream) not used: {what}"


def read_run(
    path: str | os.PathLike[str],
    robot: Robot | str | os.PathLike[str] | None = None,
    topics: TopicMap | str | os.PathLike[str] | None = None,
    *,
    progress: bool = False,
) -> Run:
    """Read the pose, cable-state and (optional) command and tension streams of a log.

    Parameters
    ----------
    path : path-like
        An MCAP file or a rosbag2 directory (``metadata.yaml`` beside one or more ``.mcap``
        files, read as one run in time order); ROS 2 CDR and/or JSON channels (decided per
        channel by its encoding and schema).
    robot : Robot or path of a robot file, optional
        Gives the cables (joint names through ``[cables]``; extra joints in the messages are
        ignored; a cable absent from a stream is an error; arrays come out in the robot file's
        order) and the dimension (pose columns used). Without a robot the cables are those of
        ``[cables]`` or, without it, the cable-state stream's joints (its most common joint
        set, in the order of its first message; every other joint stream must carry them), and
        the dimension is that of the robot file attached to the log (cableid's writer attaches
        it) or, without one, taken from the pose data: 2 when z is 0 in every pose sample (not
        counting NaN or infinite z), else 3. For a rigid platform (``platform = "rigid"``) the
        orientation is a used value: pose samples without a valid quaternion are dropped
        (counted as ``orientation_invalid``), a pose stream without orientations is an error.
    topics : TopicMap or path of a topic-map TOML, optional
        Topics, joint names, array order, units, mocap frame and latency (see
        :class:`~cableid.io.topics.TopicMap`). Defaults to ``/platform/pose``,
        ``/cables/state``, ``/cables/command``.
    progress : bool
        Show a status line on a terminal while reading.

    Returns
    -------
    Run
        Without a pose topic in the log (and none named by ``topics``) the run has no pose
        samples (``pose_t`` empty): a log for self-calibration; without a robot its dimension
        is then that of the attached robot file, or 3.
        Times relative to ``t0_ns`` (earliest sample of any stream); the pose in the robot
        frame, its known latency taken out of ``pose_t``; ``orientation`` the platform's
        quaternions; ``velocity``/``tension`` None when the log has no usable such arrays;
        ``command`` None without a (usable) command stream; ``report`` says what was repaired
        or left out. ``Run.to_pandas()`` gives DataFrames.

    Raises
    ------
    InputFileNotFoundError
        Missing or unreadable file (the log, a file of the bag, or the robot file given as a
        path); a directory that is not a rosbag2 bag.
    RobotFileError
        The robot file given as a path is not a valid robot.
    NotMcapError
        Empty file or not MCAP.
    MissingStreamError
        Cable-state topic missing, or a pose topic that the topic map names (the message lists
        the topics found), or one of them left with no valid samples.
    CableNameError
        A robot cable absent from a stream (naming the joint ``[cables]`` maps it to), a
        ``[cables]`` or ``[arrays]`` entry that is not a cable.
    TopicMapError
        A ``length_scale`` table that does not list the run's cables.
    LogError
        A required field is missing or malformed, an unsupported encoding or message type, no
        transform of the ``[pose] child_frame``, an array shorter than the cable list.

    Examples
    --------
    >>> run = read_run("data/logs/thesis3_excitation.mcap")  # doctest: +SKIP
    >>> run.to_pandas("pose").head()                         # doctest: +SKIP
    """
    rob = None if robot is None else as_robot(robot)
    s = scan(path, topics, None if rob is None else rob.cable_names,
             None if rob is None else rob.dimension, progress=progress,
             orientation_required=rob is not None and rob.is_rigid)
    return run_from_scan(s)


def run_from_scan(s: Scan) -> Run:
    """The :class:`Run` of a :class:`Scan` (times relative to the earliest sample)."""
    starts = [int(d.stamp_ns[0]) for d in s.streams.values()]
    t0 = min(starts)

    def rel(stamp: np.ndarray) -> np.ndarray:
        return (stamp - t0).astype(np.float64) * 1e-9

    pose = s.streams.get("pose")  # None: no pose stream, a self-calibration log
    cable = s.streams["cable_state"]
    command = s.streams.get("command")
    tension = s.streams.get("tension")
    if tension is not None:
        tension_t, tension_v = rel(tension.stamp_ns), tension.values
    elif cable.effort is not None:
        tension_t, tension_v = None, cable.effort
    else:
        tension_t, tension_v = None, None
    return Run(
        t0_ns=t0,
        cable_names=s.cable_names,
        dimension=s.dimension,
        pose_t=np.empty(0) if pose is None else rel(pose.stamp_ns),
        pose=(np.empty((0, s.dimension)) if pose is None
              else np.ascontiguousarray(pose.values[:, : s.dimension])),
        cable_t=rel(cable.stamp_ns),
        length=cable.values,
        velocity=cable.velocity,
        tension=tension_v,
        tension_t=tension_t,
        command_t=None if command is None else rel(command.stamp_ns),
        command=None if command is None else command.values,
        orientation=None if pose is None else pose.orientation,
        pose_latency=s.topics.pose_settings.latency,
        source=str(s.path),
        report=s.report,
    )


def log_duration(path: str | os.PathLike[str]) -> float | None:
    """Time from the first to the last message of a log [s], from its MCAP summary.

    Cheap whatever the file size (the messages are not read); for an estimate before the log
    is read. The message log times are used, not the stamps :func:`read_run` takes, and all
    topics count. A rosbag2 directory: from the first to the last message of all its files.

    Returns
    -------
    float or None
        None when a file of the log has no summary statistics (a file cut off before its
        footer, or a writer that wrote no summary).

    Raises
    ------
    InputFileNotFoundError
        Missing or unreadable file.
    NotMcapError
        Empty file or not MCAP.
    """
    source = log_source(path)
    lo = hi = None
    for p in source.files:
        try:
            stats = read_statistics(p)
        except OSError as err:
            raise InputFileNotFoundError(f"log cannot be read: {p} ({err.strerror})") from err
        if stats is None:
            return None
        if stats.message_count == 0:
            continue
        lo = stats.message_start_time if lo is None else min(lo, stats.message_start_time)
        hi = stats.message_end_time if hi is None else max(hi, stats.message_end_time)
    if lo is None or hi is None:
        return None
    return (hi - lo) * 1e-9
