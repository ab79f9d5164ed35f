"""Writing runs as MCAP logs (``ros2``: CDR with ROS 2 message definitions; ``json``).

Message records are built with numpy for whole streams at once (fixed-layout CDR payloads from
:mod:`cableid.io.cdr`), interleaved in log-time order and cut into zstd-compressed chunks with
message indexes; the summary (schemas, channels, statistics, chunk/attachment/metadata indexes,
summary offsets) and footer are written with the ``mcap`` library's record classes. The robot
file is stored as an attachment and run facts as a metadata record.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import time
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from cableid._version import __version__
from cableid.errors import RunError
from cableid.io import cdr, jsonfmt
from cableid.io.files import atomic_output
from cableid.io.mcapfile import MAGIC, METADATA_NAME, OP_CHUNK, ROBOT_ATTACHMENT
from cableid.io.run import Run
from cableid.io.topics import TopicMap, as_topic_map

if TYPE_CHECKING:
    from cableid.model.robot import Robot

ENCODINGS = ("ros2", "json")
"""Log encodings :func:`write_run` and :func:`write_series` write."""
CHUNK_SIZE = 1 << 20


@dataclass
class _Stream:
    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    stamp_ns: np.ndarray  # (N,) int64
    records: np.ndarray  # uint8, concatenated message records (with placeholders for channel)
    rec_start: np.ndarray  # (N,) int64
    rec_size: np.ndarray  # (N,) int64


def _headers(n: int, sizes: np.ndarray, stamp_ns: np.ndarray) -> np.ndarray:
    """Message record headers (N, 31): opcode, length, channel 0, sequence, log/publish time."""
    h = np.zeros((n, 31), dtype=np.uint8)
    h[:, 0] = 0x05
    h[:, 1:9] = (sizes + 22).astype("<u8").view(np.uint8).reshape(n, 8)
    h[:, 11:15] = np.arange(n, dtype="<u4").view(np.uint8).reshape(n, 4)
    t = stamp_ns.astype("<u8").view(np.uint8).reshape(n, 8)
    h[:, 15:23] = t
    h[:, 23:31] = t
    return h


def _fixed_records(payload: np.ndarray, stamp_ns: np.ndarray):
    n, length = payload.shape
    rec = np.empty((n, 31 + length), dtype=np.uint8)
    rec[:, :31] = _headers(n, np.full(n, length, dtype=np.int64), stamp_ns)
    rec[:, 31:] = payload
    size = np.full(n, 31 + length, dtype=np.int64)
    return rec.reshape(-1), np.arange(n, dtype=np.int64) * (31 + length), size


def _variable_records(payloads: Iterable[bytes], stamp_ns: np.ndarray, batch: int = 4096):
    n = stamp_ns.size
    it = iter(payloads)
    blobs: list[bytes] = []
    all_sizes = [np.empty(0, dtype=np.int64)]
    for a in range(0, n, batch):
        part = list(itertools.islice(it, batch))
        sizes = np.fromiter((len(p) for p in part), dtype=np.int64, count=len(part))
        heads = _headers(len(part), sizes, stamp_ns[a:a + len(part)])
        heads[:, 11:15] = np.arange(a, a + len(part), dtype="<u4").view(np.uint8).reshape(-1, 4)
        hb = heads.tobytes()
        pieces: list[bytes] = []
        for k, p in enumerate(part):
            pieces.append(hb[31 * k:31 * k + 31])
            pieces.append(p)
        del part
        blobs.append(b"".join(pieces))
        all_sizes.append(sizes + 31)
    blob = np.frombuffer(b"".join(blobs), dtype=np.uint8)
    size = np.concatenate(all_sizes)
    return blob, np.cumsum(size) - size, size


def _cdr_stream(topic: str, schema_name: str, msgdef: str, stamp: np.ndarray,
                payload: np.ndarray) -> _Stream:
    """A stream of fixed-layout CDR payloads (N, L) with a ``ros2msg`` schema."""
    return _Stream(topic, schema_name, "ros2msg", msgdef.encode(), "cdr", stamp,
                   *_fixed_records(payload, stamp))


def _json_stream(topic: str, schema_name: str, schema: Mapping[str, Any], stamp: np.ndarray,
                 payloads: Iterable[bytes]) -> _Stream:
    """A stream of JSON payloads with a ``jsonschema`` schema."""
    return _Stream(topic, schema_name, "jsonschema", json.dumps(schema).encode(), "json", stamp,
                   *_variable_records(payloads, stamp))


def _stamps(t0_ns: int, t: np.ndarray) -> np.ndarray:
    """Epoch-ns stamps ``t0_ns + round(t * 1e9)`` of times ``t`` [s]."""
    return int(t0_ns) + np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _streams(run: Run, encoding: str, topics: TopicMap) -> list[_Stream]:
    names = run.cable_names
    xyz = np.zeros((run.pose.shape[0], 3))
    xyz[:, : run.dimension] = run.pose
    own_tension = run.tension is not None and not run.tension_on_cable_times
    if own_tension and topics.tension is None:
        raise RunError("the run's tensions have sample times of their own (Run.tension_t); "
                       "give a topic map with a tension topic to write them")
    jobs: list[tuple[str, str, np.ndarray, dict[str, Any]]] = [
        ("pose", topics.pose, _stamps(run.t0_ns, run.pose_t),
         {"xyz": xyz, "orientation": run.orientation}),
        ("joint", topics.cable_state, _stamps(run.t0_ns, run.cable_t),
         {"position": run.length, "velocity": run.velocity,
          "effort": None if own_tension else run.tension}),
    ]
    if run.pose_t.size == 0:  # a run without poses (self-calibration) has no pose topic
        jobs = jobs[1:]
    if run.command is not None and run.command_t is not None:
        jobs.append(("joint", topics.command, _stamps(run.t0_ns, run.command_t),
                     {"position": None, "velocity": None, "effort": run.command}))
    if own_tension and run.tension_t is not None and topics.tension is not None:
        jobs.append(("joint", topics.tension, _stamps(run.t0_ns, run.tension_t),
                     {"position": None, "velocity": None, "effort": run.tension}))
    out = []
    for kind, topic, stamp, data in jobs:
        if encoding == "ros2" and kind == "pose":
            out.append(_cdr_stream(topic, cdr.POSE_STAMPED, cdr.POSE_STAMPED_MSGDEF, stamp,
                                   cdr.encode_pose(stamp, data["xyz"],
                                                   orientation=data["orientation"])))
        elif encoding == "ros2":
            out.append(_cdr_stream(topic, cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF, stamp,
                                   cdr.encode_joint_state(stamp, names, **data)))
        elif kind == "pose":
            out.append(_json_stream(topic, jsonfmt.POSE_IN_FRAME, jsonfmt.POSE_IN_FRAME_SCHEMA,
                                    stamp, jsonfmt.dumps_pose(stamp, data["xyz"],
                                                              orientation=data["orientation"])))
        else:
            out.append(_json_stream(topic, jsonfmt.JOINT_STATE, jsonfmt.JOINT_STATE_SCHEMA,
                                    stamp, jsonfmt.dumps_joint_state(stamp, names, **data)))
    return out


def _message_index(channel: int, log_time: np.ndarray, offset: np.ndarray) -> bytes:
    pairs = np.stack([log_time.astype("<u8"), offset.astype("<u8")], axis=1).tobytes()
    body = len(pairs)
    head = np.zeros(1, dtype=[("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("n", "<u4")])
    head[0] = (0x07, 2 + 4 + body, channel, body)
    return head.tobytes() + pairs


def _chunk_record(data: bytes, start: int, end: int, compressor) -> tuple[bytes, str, int]:
    if compressor is not None:
        comp, name = compressor.compress(data), "zstd"
    else:
        comp, name = data, ""
    b = RecordBuilder()
    b.start_record(OP_CHUNK)  # type: ignore[arg-type]
    b.write8(start)
    b.write8(end)
    b.write8(len(data))
    b.write4(zlib.crc32(data))
    b.write_prefixed_string(name)
    b.write8(len(comp))
    b.write(comp)
    b.finish_record()
    return b.end(), name, len(comp)


def write_mcap(
    fh: io.BufferedWriter,
    streams: list[_Stream],
    *,
    profile: str,
    metadata: Mapping[str, str],
    attachment: bytes | None,
    metadata_name: str = METADATA_NAME,
    chunk_size: int = CHUNK_SIZE,
    compression: str = "zstd",
) -> None:
    """Write ``streams`` as a complete, indexed MCAP file to the open binary file ``fh``."""
    compressor = None
    if compression == "zstd":
        import zstandard

        compressor = zstandard.ZstdCompressor(level=3)
    b = RecordBuilder()
    fh.write(MAGIC)
    Header(profile=profile, library=f"cableid {__version__}").write(b)
    schemas, channels = [], []
    for i, s in enumerate(streams, start=1):
        schemas.append(Schema(id=i, name=s.schema_name, encoding=s.schema_encoding,
                              data=s.schema_data))
        channels.append(Channel(id=i, topic=s.topic, message_encoding=s.message_encoding,
                                schema_id=i, metadata={}))
    for record in (*schemas, *channels):
        record.write(b)
    fh.write(b.end())
    pos = fh.tell()

    # all messages in log-time order (ties: stream order), records from one shared blob
    blob = np.concatenate([s.records for s in streams]) if streams else np.empty(0, np.uint8)
    base = np.cumsum([0] + [s.records.size for s in streams])[:-1]
    times = np.concatenate([s.stamp_ns for s in streams])
    chan = np.concatenate([np.full(s.stamp_ns.size, i, dtype=np.int64)
                           for i, s in enumerate(streams, start=1)])
    src = np.concatenate([s.rec_start + base[i] for i, s in enumerate(streams)])
    size = np.concatenate([s.rec_size for s in streams])
    order = np.lexsort((chan, times))
    times, chan, src, size = times[order], chan[order], src[order], size[order]
    # channel ids into the record headers (bytes 9-10 of each record)
    cid = chan.astype("<u2").view(np.uint8).reshape(-1, 2)
    blob[src[:, None] + np.array([9, 10])] = cid

    ends = np.cumsum(size)
    chunk_of = (ends - 1) // chunk_size
    bounds = np.flatnonzero(np.r_[True, chunk_of[1:] != chunk_of[:-1], True])
    if not times.size:
        bounds = bounds[:0]  # no messages: no chunk
    chunk_indexes = []
    for a, z in zip(bounds[:-1], bounds[1:], strict=True):
        sz = size[a:z]
        local = np.concatenate([[0], np.cumsum(sz)[:-1]])
        total = int(sz.sum())
        gather = np.repeat(src[a:z] - local, sz) + np.arange(total)
        data = blob[gather].tobytes()
        t_lo, t_hi = int(times[a:z].min()), int(times[a:z].max())
        rec, comp_name, comp_size = _chunk_record(data, t_lo, t_hi, compressor)
        chunk_start = pos
        fh.write(rec)
        pos += len(rec)
        index_start = pos
        offsets: dict[int, int] = {}
        parts: list[bytes] = []
        for c in np.unique(chan[a:z]).tolist():
            sel = chan[a:z] == c
            offsets[c] = index_start + sum(len(p) for p in parts)
            parts.append(_message_index(c, times[a:z][sel], local[sel]))
        idx = b"".join(parts)
        fh.write(idx)
        pos += len(idx)
        chunk_indexes.append(ChunkIndex(
            message_start_time=t_lo, message_end_time=t_hi, chunk_start_offset=chunk_start,
            chunk_length=len(rec), message_index_offsets=offsets,
            message_index_length=len(idx), compression=comp_name, compressed_size=comp_size,
            uncompressed_size=len(data)))

    attachment_indexes = []
    if attachment is not None:
        now = time.time_ns()
        start_t = int(times.min()) if times.size else 0
        Attachment(create_time=now, log_time=start_t, name=ROBOT_ATTACHMENT,
                   media_type="application/toml", data=attachment).write(b)
        rec = b.end()
        attachment_indexes.append(AttachmentIndex(
            offset=pos, length=len(rec), log_time=start_t, create_time=now,
            data_size=len(attachment), name=ROBOT_ATTACHMENT, media_type="application/toml"))
        fh.write(rec)
        pos += len(rec)
    Metadata(name=metadata_name, metadata=dict(metadata)).write(b)
    rec = b.end()
    metadata_index = MetadataIndex(offset=pos, length=len(rec), name=metadata_name)
    fh.write(rec)
    pos += len(rec)
    DataEnd(data_section_crc=0).write(b)
    rec = b.end()
    fh.write(rec)
    pos += len(rec)

    summary_start = pos
    counts = {i: int(s.stamp_ns.size) for i, s in enumerate(streams, start=1)}
    stats = Statistics(
        message_count=int(times.size), schema_count=len(schemas), channel_count=len(channels),
        attachment_count=len(attachment_indexes), metadata_count=1,
        chunk_count=len(chunk_indexes),
        message_start_time=int(times.min()) if times.size else 0,
        message_end_time=int(times.max()) if times.size else 0,
        channel_message_counts=counts)
    groups: list[tuple[int, Sequence[McapRecord]]] = [
        (0x03, schemas), (0x04, channels), (0x0B, [stats]), (0x08, chunk_indexes),
        (0x0A, attachment_indexes), (0x0D, [metadata_index])]
    sb = RecordBuilder()
    offsets_list = []
    for opcode, records in groups:
        if not records:
            continue  # no empty groups: validators flag them
        g0 = sb.count
        for r in records:
            r.write(sb)
        offsets_list.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                          group_length=sb.count - g0))
    summary_offset_start = summary_start + sb.count
    for so in offsets_list:
        so.write(sb)
    summary = sb.end()
    crc = zlib.crc32(summary)
    crc = zlib.crc32(np.array([(0x02, 20, summary_start, summary_offset_start)], dtype=[
        ("op", "u1"), ("len", "<u8"), ("a", "<u8"), ("b", "<u8")]).tobytes(), crc)
    fh.write(summary)
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
           summary_crc=crc).write(b)
    fh.write(b.end())
    fh.write(MAGIC)


def write_run(
    path: str | os.PathLike[str],
    run: Run,
    robot: Robot | None = None,
    *,
    encoding: str = "ros2",
    metadata: Mapping[str, Any] | None = None,
    topics: TopicMap | str | os.PathLike[str] | None = None,
) -> Path:
    """Write ``run`` as an MCAP log in the contract's format, atomically.

    Parameters
    ----------
    path : path-like
        Output file; replaced only when writing succeeded.
    run : Run
        Streams to write. Stamps (and log times) are ``t0_ns + t * 1e9`` ns. The pose carries
        ``run.orientation`` (identity without one); tensions on the cable-state times are its
        effort, tensions with times of their own (``run.tension_t``) go to the topic map's
        ``tension`` topic as JointState effort.
    robot : Robot, optional
        Stored as the attachment ``robot.toml`` (the robot file text).
    encoding : {"ros2", "json"}
        ``ros2``: ``geometry_msgs/msg/PoseStamped`` and ``sensor_msgs/msg/JointState`` in CDR
        with ``ros2msg`` schemas (profile ``ros2``); ``json``: ``foxglove.PoseInFrame`` and
        ``cableid.JointState`` with ``jsonschema`` schemas.
    metadata : mapping, optional
        Extra run facts for the ``cableid.run`` metadata record (values stringified).
    topics : TopicMap or path of a topic-map TOML, optional
        Topic names (defaults of the contract).

    Returns
    -------
    Path

    Raises
    ------
    RunError
        Unknown encoding; tensions with times of their own and no tension topic.
    TopicMapError, InputFileNotFoundError
        A bad topic map (given as a path).
    OutputPathError
        The file cannot be written.
    """
    _check_encoding(encoding)
    tm = as_topic_map(topics)
    streams = _streams(run, encoding, tm)
    facts: dict[str, str] = {
        "t0_ns": str(run.t0_ns),
        "dimension": str(run.dimension),
        "cables": ",".join(run.cable_names),
        "duration_s": f"{run.duration:.9g}",
        "encoding": encoding,
        "writer": f"cableid {__version__}",
    }
    if robot is not None:
        facts["robot"] = robot.name
    for k, v in (metadata or {}).items():
        facts[str(k)] = v if isinstance(v, str) else json.dumps(v, default=str)
    attachment = None
    if robot is not None:
        from cableid.io.robotfile import dumps_robot

        attachment = dumps_robot(robot).encode("utf-8")
    target = Path(path)
    with atomic_output(target, "log") as tmp, open(tmp, "wb") as fh:
        write_mcap(fh, streams, profile="ros2" if encoding == "ros2" else "",
                   metadata=facts, attachment=attachment)
    return target


def _check_encoding(encoding: str) -> None:
    if encoding not in ENCODINGS:
        raise RunError(f"encoding must be one of {', '.join(ENCODINGS)}, got {encoding!r}")


SeriesColumns = Mapping[str, "np.ndarray | Sequence[float] | str"]
"""Columns of one topic for :func:`write_series`: name -> (N,) numbers, or a str (constant)."""


def write_series(
    path: str | os.PathLike[str],
    t0_ns: int,
    series: Mapping[str, tuple[np.ndarray | Sequence[float], SeriesColumns]],
    *,
    encoding: str = "json",
    schema_names: Mapping[str, str] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write time series (estimate histories, residuals ...) as an MCAP file, atomically.

    One channel per topic, one message per sample time, each message holding every column of
    its topic at that time; the file has the same chunks, indexes and summary as a log that
    :func:`write_run` writes, so Foxglove plots it and ``pymcap-cli doctor`` finds nothing.

    Parameters
    ----------
    path : path-like
        Output file; replaced only when writing succeeded.
    t0_ns : int
        Epoch ns of time 0: message stamps (and log times) are ``t0_ns + round(t * 1e9)``.
    series : mapping of topic to (t, columns)
        ``t`` (N,) [s] from ``t0_ns``, increasing or not; ``columns`` maps a column name to
        (N,) numbers, or to a str that is the same in every message (a label such as the
        estimator's name).
    encoding : {"json", "ros2"}
        ``json``: each message ``{"timestamp": {"sec", "nsec"}, <columns>}``, where a dotted
        column name nests (``"estimate.x"`` -> ``{"estimate": {"x": ...}}``) and a number that
        is not finite is left out of its message (JSON has no NaN); a ``jsonschema`` schema.
        ``ros2``: CDR ``std_msgs/Header header`` followed by one ``float64`` (or ``string``)
        field per column, with a generated ``ros2msg`` schema; field names are the column
        names lowercased with every run of other characters than ``a-z0-9`` made one ``_``
        (``"estimate.c1_x"`` -> ``estimate_c1_x``); NaN stays NaN.
    schema_names : mapping of topic to str, optional
        Schema (message type) name per topic; default ``cableid.Series`` (json) or
        ``cableid_msgs/msg/Series`` (ros2).
    metadata : mapping, optional
        Extra facts for the ``cableid.series`` metadata record (values stringified).

    Returns
    -------
    Path

    Raises
    ------
    RunError
        Unknown encoding; a ``t`` that is not 1-D; a column whose length differs from its
        ``t``; two columns of a topic with the same ros2 field name.
    OutputPathError
        The file cannot be written.
    """
    _check_encoding(encoding)
    streams = []
    for topic, (t, cols) in series.items():
        t_arr = np.asarray(t, dtype=np.float64)
        if t_arr.ndim != 1:
            raise RunError(f"series {topic}: t must be 1-D, got shape {t_arr.shape}")
        stamp = _stamps(t0_ns, t_arr)
        columns = _series_columns(topic, cols, t_arr.size, encoding)
        name = (schema_names or {}).get(topic)
        if encoding == "json":
            name = name or "cableid.Series"
            streams.append(_json_stream(topic, name, jsonfmt.series_schema(name, columns),
                                        stamp, jsonfmt.dumps_series(stamp, columns)))
        else:
            msgdef, rows = cdr.encode_series(stamp, columns)
            streams.append(_cdr_stream(topic, name or "cableid_msgs/msg/Series", msgdef, stamp,
                                       rows))
    facts = {"t0_ns": str(int(t0_ns)), "encoding": encoding, "writer": f"cableid {__version__}"}
    for k, v in (metadata or {}).items():
        facts[str(k)] = v if isinstance(v, str) else json.dumps(v, default=str)
    target = Path(path)
    with atomic_output(target) as tmp, open(tmp, "wb") as fh:
        write_mcap(fh, streams, profile="ros2" if encoding == "ros2" else "", metadata=facts,
                   attachment=None, metadata_name=SERIES_METADATA_NAME)
    return target


SERIES_METADATA_NAME = "cableid.series"
"""Name of the metadata record of a file :func:`write_series` writes."""


def _series_columns(topic: str, cols: SeriesColumns, n: int, encoding: str
                    ) -> list[tuple[str, np.ndarray | str]]:
    """The columns of one topic checked, as (name, (n,) float array or str) pairs."""
    out: list[tuple[str, np.ndarray | str]] = []
    for name, col in cols.items():
        if not isinstance(col, str):
            col = np.asarray(col, dtype=np.float64)
            if col.shape != (n,):
                raise RunError(f"series {topic}: column {name!r} must have shape ({n},) like "
                               f"its t, got {col.shape}")
        if encoding == "ros2":
            field = re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")
            name = field if field[:1].isalpha() else f"f_{field}"
        out.append((name, col))
    names = [name for name, _ in out]
    repeated = sorted({x for x in names if names.count(x) > 1})
    if repeated:
        raise RunError(f"series {topic}: columns give the same field name "
                       f"{', '.join(repeated)}")
    return out
