"""A logged run as numpy arrays, and the report of what was repaired while reading it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.errors import RunError
from cableid.io.topics import STREAMS

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class StreamReport:
    """What happened to one stream while it was read.

    Attributes
    ----------
    topic : str
        Topic of the stream.
    messages : int
        Messages found on the topic.
    kept : int
        Samples kept in the run.
    nonfinite : int
        Samples dropped because a used value was NaN or infinite (or missing).
    reordered : int
        Samples whose stamp was earlier than the one before (the stream was sorted).
    duplicates : int
        Samples dropped because their stamp repeated an earlier one.
    log_time_stamps : int
        Samples whose stamp was zero, timed by the MCAP log time instead.
    encodings : tuple of str
        Message encodings seen on the topic (``"cdr"``, ``"json"``).
    filled : dict of str to int
        Optional arrays (``velocity``, ``effort``) that some messages left empty: how many
        samples had them filled by linear interpolation in time.
    fields_dropped : tuple of str
        Optional arrays left out of the run because most messages (over half) had them empty,
        or because one cable's column was not finite in most messages (a dead load cell:
        ``"effort (c3 not finite in 100% of messages)"``).
    stamp_outliers : int
        Samples dropped because their stamp was far (over an hour) from the rest of the stream
        (a damaged stamp; not taken as part of the run's time span).
    types : tuple of str
        Message types (schema names) seen on the topic.
    skipped : int
        Messages that are not samples of the stream: JointState messages without any of the
        cables' joints (another publisher on the topic), TFMessages without the platform's
        transform.
    ignored_joints : tuple of str
        Joints in the stream's messages that are not cables of the run (ignored).
    child_frame : str
        The platform's ``child_frame_id`` (pose from transforms).
    orientation_invalid : int
        Pose samples whose orientation was not a rotation (zero or not finite); when any, the
        run carries no orientation.
    axis_spread : tuple of 3 floats
        Pose stream: the motion along the robot frame's x, y and z (2nd to 98th percentile
        range of the kept samples, after ``[pose] rotation`` [m]), z included for a planar
        robot (which does not use it): a planar robot that moves along z is seen in another
        frame (the identification's diagnosis says so).
    undecodable : int
        Messages dropped because they could not be decoded (damaged bytes, JSON that is not an
        object of the type, values of the wrong type); the rest of the stream is used.
    columns_masked : tuple of str
        One cable's column of an optional array (velocity, effort, a command or tension
        stream's values) not finite in many messages (a dead load cell, a rate lost over long
        stretches): masked for that cable only (its values are NaN in the run where they were
        not finite), the samples and the other cables' columns kept
        (``"effort of c3 (not finite in 100% of messages)"``).
    """

    topic: str
    messages: int = 0
    kept: int = 0
    nonfinite: int = 0
    reordered: int = 0
    duplicates: int = 0
    log_time_stamps: int = 0
    encodings: tuple[str, ...] = ()
    filled: dict[str, int] = field(default_factory=dict)
    fields_dropped: tuple[str, ...] = ()
    stamp_outliers: int = 0
    types: tuple[str, ...] = ()
    skipped: int = 0
    ignored_joints: tuple[str, ...] = ()
    child_frame: str = ""
    orientation_invalid: int = 0
    axis_spread: tuple[float, ...] = ()
    undecodable: int = 0
    columns_masked: tuple[str, ...] = ()

    @property
    def damaged(self) -> bool:
        """True when samples were dropped, reordered or filled in, or a column masked."""
        return bool(self.nonfinite or self.reordered or self.duplicates or self.filled
                    or self.fields_dropped or self.stamp_outliers or self.orientation_invalid
                    or self.undecodable or self.columns_masked)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (TOML/JSON friendly)."""
        return {
            "topic": self.topic,
            "messages": self.messages,
            "kept": self.kept,
            "nonfinite_dropped": self.nonfinite,
            "reordered": self.reordered,
            "duplicate_stamps_dropped": self.duplicates,
            "log_time_stamps": self.log_time_stamps,
            "filled": dict(self.filled),
            "fields_dropped": list(self.fields_dropped),
            "stamp_outliers_dropped": self.stamp_outliers,
            "skipped": self.skipped,
            "ignored_joints": list(self.ignored_joints),
            "orientation_invalid": self.orientation_invalid,
            "undecodable_dropped": self.undecodable,
            "columns_masked": list(self.columns_masked),
        }


@dataclass(frozen=True)
class DamageReport:
    """Per-stream counts of repairs made while reading a log, and truncation.

    Attributes
    ----------
    streams : dict of str to StreamReport
        Keyed by stream role (``"pose"``, ``"cable_state"``, ``"command"``); absent streams
        are left out.
    truncated : bool
        True when the file ended before its footer (cut off mid-write) and was read up to the
        break.
    truncated_at : int or None
        Byte offset of the first record that could not be read, when truncated.
    truncated_reason : str
        What was found at the break (for a rosbag2 directory, naming the file).
    streams_dropped : dict of str to str
        Optional streams (command, tension) that were in the log but could not be used (no
        valid samples, a dead column, another clock), by role: why. They are left out of the
        run.
    chunks_skipped : int
        Damaged chunks (failed CRC, compression that does not inflate, a broken record inside)
        skipped or read in part; the walk went on with the next chunk.
    messages_lost : int
        Messages known lost with them (counted by the message indexes after the chunks).
    chunks_missing, messages_missing : int
        Chunks and messages the file's summary (chunk index, statistics) lists beyond those
        found in the file (a deleted chunk).
    damage : list of str
        What was found, with byte offsets (the first few).
    """

    streams: dict[str, StreamReport] = field(default_factory=dict)
    truncated: bool = False
    truncated_at: int | None = None
    truncated_reason: str = ""
    streams_dropped: dict[str, str] = field(default_factory=dict)
    chunks_skipped: int = 0
    messages_lost: int = 0
    chunks_missing: int = 0
    messages_missing: int = 0
    damage: list[str] = field(default_factory=list)

    @property
    def damaged(self) -> bool:
        """True when anything was repaired or left out, or the file was truncated."""
        return (self.truncated or bool(self.streams_dropped) or bool(self.chunks_skipped)
                or bool(self.chunks_missing) or bool(self.messages_missing)
                or any(s.damaged for s in self.streams.values()))

    def lines(self) -> list[str]:
        """One line per repair, for stderr; empty when the log was clean."""
        out = []
        if self.truncated:
            out.append(f"log truncated at byte {self.truncated_at} ({self.truncated_reason}); "
                       "read up to the break")
        if self.chunks_skipped:
            lost = (f"; {self.messages_lost} messages lost with them" if self.messages_lost
                    else "")
            first = f" (first: {self.damage[0]})" if self.damage else ""
            out.append(f"{self.chunks_skipped} damaged chunk(s) skipped{lost}; the rest of the "
                       f"log was read{first}")
        if self.chunks_missing or self.messages_missing:
            out.append(f"the log's summary lists {self.chunks_missing} chunk(s) and "
                       f"{self.messages_missing} message(s) more than the file holds (deleted "
                       "or unreadable)")
        for role in STREAMS:
            s = self.streams.get(role)
            if s is None:
                continue
            if s.undecodable:
                out.append(f"{s.topic}: dropped {s.undecodable} of {s.messages} messages that "
                           "could not be decoded (damaged)")
            if s.nonfinite:
                out.append(f"{s.topic}: dropped {s.nonfinite} of {s.messages} samples with NaN, "
                           "infinite or missing values")
            for name, k in s.filled.items():
                out.append(f"{s.topic}: {name} empty in {k} of {s.messages} messages; filled "
                           "by interpolation in time")
            for name in s.fields_dropped:
                why = "" if "(" in name else " empty in most messages"
                out.append(f"{s.topic}: {name}{why}; not used")
            for name in s.columns_masked:
                out.append(f"{s.topic}: {name}; masked for that cable, the other cables' "
                           "values kept")
            if s.stamp_outliers:
                out.append(f"{s.topic}: dropped {s.stamp_outliers} samples with stamps far "
                           "(over an hour) from the rest of the stream")
            if s.orientation_invalid:
                out.append(f"{s.topic}: orientation not a rotation in {s.orientation_invalid} "
                           "samples (zero or not finite); orientation not used")
            if s.reordered:
                out.append(f"{s.topic}: {s.reordered} samples out of order; sorted by stamp")
            if s.duplicates:
                out.append(f"{s.topic}: dropped {s.duplicates} samples with repeated stamps")
            if s.log_time_stamps:
                out.append(f"{s.topic}: {s.log_time_stamps} samples had a zero stamp; "
                           "used the log time")
        for role in STREAMS:
            if role in self.streams_dropped:
                out.append(self.streams_dropped[role])
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for the ``[identification]`` table of a calibrated robot file.

        Keys: ``truncated`` (bool), ``truncated_at`` (int, only when truncated),
        ``chunks_skipped``, ``messages_lost``, ``chunks_missing``, ``messages_missing`` (ints,
        only when not zero), ``damage_found`` (the first notes, only with damage),
        ``truncated_reason`` (only when truncated), ``streams_dropped`` (role: why, only when
        a stream was left out) and one sub-table per stream role with the counts of
        :meth:`StreamReport.to_dict`.
        """
        out: dict[str, Any] = {"truncated": self.truncated}
        if self.truncated:
            out["truncated_at"] = int(self.truncated_at or 0)
            out["truncated_reason"] = self.truncated_reason
        if self.streams_dropped:
            out["streams_dropped"] = dict(self.streams_dropped)
        for key in ("chunks_skipped", "messages_lost", "chunks_missing", "messages_missing"):
            value = int(getattr(self, key))
            if value:
                out[key] = value
        if self.damage:
            out["damage_found"] = list(self.damage)
        for role in STREAMS:
            if role in self.streams:
                out[role] = self.streams[role].to_dict()
        return out


def _array(value: Any, name: str, ndim: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != ndim:
        raise RunError(f"Run.{name} must be {ndim}-D, got shape {arr.shape}")
    return arr


@dataclass
class Run:
    """A logged run: one time base per stream, arrays in the robot file's cable order.

    Times are float seconds relative to ``t0_ns`` (UNIX-epoch nanoseconds of the earliest
    sample of any stream), so float64 keeps sub-microsecond resolution.

    Attributes
    ----------
    t0_ns : int
        Epoch ns of time 0.
    cable_names : tuple of str
        Cable names, in the order of the per-cable columns (the robot file's order).
    dimension : int
        2 or 3: number of pose coordinates used.
    pose_t : ndarray, shape (Np,)
        Pose sample times [s], increasing (with a known latency taken out: see
        ``pose_latency``).
    pose : ndarray, shape (Np, dimension)
        Platform position [m], in the robot's base frame.
    cable_t : ndarray, shape (Nc,)
        Cable-state sample times [s], increasing.
    length : ndarray, shape (Nc, n)
        Encoder cable lengths [m].
    velocity : ndarray, shape (Nc, n), or None
        Cable length rates [m/s]; None when the log has no velocity arrays.
    tension : ndarray, shape (Nt, n), or None
        Measured tensions [N] at ``tension_t``; None when the log has no load cells.
    command_t : ndarray, shape (Nk,), or None
        Command sample times [s]; None when the log has no command stream.
    command : ndarray, shape (Nk, n), or None
        Commanded tensions [N].
    tension_t : ndarray, shape (Nt,), or None
        Sample times of ``tension`` [s]: ``cable_t`` itself (the same array) when the tensions
        are the cable state's effort (the default when not given), the times of their own
        stream otherwise.
    orientation : ndarray, shape (Np, 4), or None
        Platform orientation per pose sample: unit quaternions ``[x, y, z, w]`` rotating
        platform-frame vectors into the robot's base frame, sign-continuous in time; None when
        the log carries none. (A planar robot's yaw is :attr:`yaw`.)
    pose_latency : float or None
        How far the pose stamps lag the cable streams [s], when it is known: a pose stamped t
        showed the platform at t - latency, and ``pose_t`` already has it taken out (the
        topic map's ``[pose] latency``). None when it is not known and is to be estimated
        (what :func:`cableid.io.read_run` gives by default, ``latency = "estimate"``). A run
        made in memory (a simulation) has exact stamps: 0.0 by default.
    source : str
        The log the run was read from (file or rosbag2 directory), empty for a run made in
        memory.
    report : DamageReport
        What was repaired while reading (empty for a run made in memory).
    """

    t0_ns: int
    cable_names: tuple[str, ...]
    dimension: int
    pose_t: np.ndarray
    pose: np.ndarray
    cable_t: np.ndarray
    length: np.ndarray
    velocity: np.ndarray | None = None
    tension: np.ndarray | None = None
    command_t: np.ndarray | None = None
    command: np.ndarray | None = None
    report: DamageReport = field(default_factory=DamageReport)
    tension_t: np.ndarray | None = None
    orientation: np.ndarray | None = None
    pose_latency: float | None = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        self.t0_ns = int(self.t0_ns)
        self.cable_names = tuple(str(c) for c in self.cable_names)
        n = len(self.cable_names)
        if self.dimension not in (2, 3):
            raise RunError(f"Run.dimension must be 2 or 3, got {self.dimension!r}")
        self.pose_t = _array(self.pose_t, "pose_t", 1)
        self.pose = _array(self.pose, "pose", 2)
        if self.pose.shape != (self.pose_t.shape[0], self.dimension):
            raise RunError(f"Run.pose must have shape {(self.pose_t.shape[0], self.dimension)}"
                             f", got {self.pose.shape}")
        self.cable_t = _array(self.cable_t, "cable_t", 1)
        nc = self.cable_t.shape[0]
        for name in ("length", "velocity"):
            value = getattr(self, name)
            if value is None and name != "length":
                continue
            arr = _array(value, name, 2)
            if arr.shape != (nc, n):
                raise RunError(f"Run.{name} must have shape {(nc, n)}, got {arr.shape}")
            setattr(self, name, arr)
        if self.tension is None:
            if self.tension_t is not None:
                raise RunError("Run.tension_t is given without Run.tension")
        else:
            self.tension = _array(self.tension, "tension", 2)
            if self.tension_t is None:
                self.tension_t = self.cable_t
            else:
                self.tension_t = _array(self.tension_t, "tension_t", 1)
            shape = (self.tension_t.shape[0], n)
            if self.tension.shape != shape:
                raise RunError(f"Run.tension must have shape {shape} (tension_t, cables), got "
                               f"{self.tension.shape}")
        if (self.command_t is None) != (self.command is None):
            raise RunError("Run.command_t and Run.command must both be given or both None")
        if self.command_t is not None:
            self.command_t = _array(self.command_t, "command_t", 1)
            self.command = _array(self.command, "command", 2)
            if self.command.shape != (self.command_t.shape[0], n):
                raise RunError(f"Run.command must have shape {(self.command_t.shape[0], n)}, "
                                 f"got {self.command.shape}")
        if self.orientation is not None:
            self.orientation = _array(self.orientation, "orientation", 2)
            if self.orientation.shape != (self.pose_t.shape[0], 4):
                raise RunError(f"Run.orientation must have shape {(self.pose_t.shape[0], 4)} "
                               f"(quaternions x, y, z, w), got {self.orientation.shape}")
        if self.pose_latency is not None:
            self.pose_latency = float(self.pose_latency)
        self.source = str(self.source)

    @property
    def n_cables(self) -> int:
        """Number of cables ``n``."""
        return len(self.cable_names)

    @property
    def duration(self) -> float:
        """Time from the first to the last sample of any stream [s]."""
        ends = [t[-1] for t in (self.pose_t, self.cable_t, self.command_t, self.tension_t)
                if t is not None and t.size]
        return float(max(ends)) if ends else 0.0

    @property
    def tension_on_cable_times(self) -> bool:
        """True when ``tension`` is sampled at ``cable_t`` (the cable state's effort)."""
        t = self.tension_t
        return t is not None and (t is self.cable_t or (
            t.shape == self.cable_t.shape and np.array_equal(t, self.cable_t)))

    @property
    def yaw(self) -> np.ndarray | None:
        """(Np,) rotation about the base z axis [rad] of ``orientation`` (a planar platform's
        yaw: the plane's normal is z), in ``[-pi, pi]``; None without orientation."""
        if self.orientation is None:
            return None
        from cableid.model.rotation import quat_to_yaw

        return quat_to_yaw(self.orientation)

    def to_pandas(self, stream: str | None = None) -> pd.DataFrame:
        """The run, or one of its streams, as a DataFrame indexed by time ``t`` [s].

        Parameters
        ----------
        stream : {"pose", "cable_state", "command", "tension"}, optional
            One stream, on its own sample times. Without it, all streams of the run in one
            frame (see Returns).

        Returns
        -------
        DataFrame
            With ``stream``: one row per sample, columns ``x, y[, z]`` [m] and, when the run
            has an orientation, ``qx, qy, qz, qw`` (and ``yaw`` [rad] for a planar robot)
            (``pose``); ``<cable>.length`` [m], and ``<cable>.velocity`` [m/s] /
            ``<cable>.tension`` [N] when the run has them on the cable-state times
            (``cable_state``); ``<cable>.command`` [N] (``command``); ``<cable>.tension`` [N]
            on ``tension_t`` (``tension``). A stream the run lacks gives an empty frame.

            Without ``stream``: the union of all sample times as the index and two column
            levels, ``(stream, signal)``, e.g. ``("pose", "x")`` or
            ``("cable_state", "c1.length")``; a stream's columns are NaN at the times of the
            other streams' samples (tensions of their own stream under ``"tension"``).
            ``df["pose"].dropna(how="all")`` gives back ``to_pandas("pose")``; streams of
            different rates are put on common times with
            :func:`cableid.io.align.interpolate`, not by this frame.

        Raises
        ------
        RunError
            For an unknown stream.

        Examples
        --------
        >>> df = run.to_pandas("cable_state")          # doctest: +SKIP
        >>> df.filter(like=".length").plot()           # doctest: +SKIP
        """
        import pandas as pd

        if stream is None:
            frames = {role: self.to_pandas(role) for role in STREAMS}
            if self.tension_on_cable_times:
                frames.pop("tension")
            frames = {role: f for role, f in frames.items() if f.shape[1]}
            t = np.unique(np.concatenate([f.index.to_numpy() for f in frames.values()]))
            index = pd.Index(t, name="t")
            out = pd.concat({role: f.reindex(index) for role, f in frames.items()}, axis=1)
            out.columns.names = ["stream", "signal"]
            return out
        if stream == "pose":
            cols = ["x", "y", "z"][: self.dimension]
            data = {c: self.pose[:, k] for k, c in enumerate(cols)}
            if self.orientation is not None:
                data.update({f"q{c}": self.orientation[:, k] for k, c in enumerate("xyzw")})
                if self.dimension == 2:
                    data["yaw"] = self.yaw  # type: ignore[assignment]
            return pd.DataFrame(data, index=pd.Index(self.pose_t, name="t"))
        if stream == "cable_state":
            parts = {"length": self.length, "velocity": self.velocity,
                     "tension": self.tension if self.tension_on_cable_times else None}
            return _cable_frame(self.cable_t, self.cable_names, parts)
        if stream == "command":
            if self.command is None or self.command_t is None:
                return pd.DataFrame(index=pd.Index([], dtype=float, name="t"))
            return _cable_frame(self.command_t, self.cable_names, {"command": self.command})
        if stream == "tension":
            if self.tension is None or self.tension_t is None:
                return pd.DataFrame(index=pd.Index([], dtype=float, name="t"))
            return _cable_frame(self.tension_t, self.cable_names, {"tension": self.tension})
        raise RunError(f"stream must be one of {', '.join(STREAMS)}, got {stream!r}")


def _cable_frame(t: np.ndarray, names: tuple[str, ...],
                 parts: dict[str, np.ndarray | None]) -> pd.DataFrame:
    """Columns ``<cable>.<quantity>``, grouped by quantity, of the (N, n) arrays in ``parts``."""
    import pandas as pd

    data = {f"{c}.{q}": arr[:, i] for q, arr in parts.items() if arr is not None
            for i, c in enumerate(names)}
    return pd.DataFrame(data, index=pd.Index(t, name="t"))
