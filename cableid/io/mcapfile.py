"""Low-level MCAP record walking, without a Python object per message.

The walker reads a file from the start, record by record (``mmap`` + ``struct``), so it needs
no summary or footer: a file cut off mid-write (power loss) is read up to the break, including
the readable part of a chunk cut in the middle. Messages are handed on in batches (one per
chunk, or per run of un-chunked message records) as numpy arrays of record positions into a
byte buffer, so that decoders can work on whole batches at once.
"""

from __future__ import annotations

import mmap
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import LogError, NotMcapError
from cableid.io.files import open_input

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_ATTACHMENT = 0x09
OP_METADATA = 0x0C
OP_DATA_END = 0x0F

_REC = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")
MESSAGE_HEADER_SIZE = 9 + 22
"""Bytes before a message's data: opcode, record length, channel, sequence, log/publish time."""

ROBOT_ATTACHMENT = "robot.toml"
"""Name of the attachment holding the robot file in a log cableid writes."""
METADATA_NAME = "cableid.run"
"""Name of the metadata record holding the run facts in a log cableid writes."""


@dataclass(frozen=True)
class SchemaInfo:
    """A schema record: ``id``, ``name``, ``encoding`` and the raw ``data``."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelInfo:
    """A channel record: ``id``, ``topic``, ``message_encoding``, ``schema_id``."""

    id: int
    topic: str
    message_encoding: str
    schema_id: int


@dataclass
class MessageBatch:
    """Messages found together (one chunk, or a run of un-chunked records).

    Attributes
    ----------
    buffer : ndarray of uint8
        The bytes holding the records.
    channel : ndarray of uint16, shape (k,)
    log_time : ndarray of uint64, shape (k,)
        MCAP log time [epoch ns].
    offset : ndarray of int64, shape (k,)
        Start of each message's data in ``buffer``.
    size : ndarray of int64, shape (k,)
        Length of each message's data [bytes].
    """

    buffer: np.ndarray
    channel: np.ndarray
    log_time: np.ndarray
    offset: np.ndarray
    size: np.ndarray


@dataclass
class WalkResult:
    """What a walk over a file found besides the messages."""

    schemas: dict[int, SchemaInfo] = field(default_factory=dict)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    profile: str = ""
    library: str = ""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    chunks: int = 0
    footer: bool = False
    truncated: bool = False
    truncated_at: int | None = None
    truncated_reason: str = ""
    size: int = 0


def rows_at(buf: np.ndarray, pos: np.ndarray, width: int) -> np.ndarray:
    """Copy of ``buf[pos[k]:pos[k] + width]`` for every k, shape (k, width) uint8."""
    if width == 0:
        return np.empty((pos.size, 0), dtype=np.uint8)
    view = np.lib.stride_tricks.sliding_window_view(buf, width)
    return view[pos]


def _gather(buf: np.ndarray, pos: np.ndarray, width: int, dtype: str) -> np.ndarray:
    """Little-endian integers of ``width`` bytes read at byte positions ``pos`` of ``buf``."""
    return np.ascontiguousarray(rows_at(buf, pos, width)).view(dtype).reshape(-1)


def make_batch(buf: np.ndarray, positions: list[int] | np.ndarray) -> MessageBatch:
    """Message batch from the record start positions of message records in ``buf``."""
    pos = np.asarray(positions, dtype=np.int64)
    length = _gather(buf, pos + 1, 8, "<u8").astype(np.int64)
    return MessageBatch(
        buffer=buf,
        channel=_gather(buf, pos + 9, 2, "<u2"),
        log_time=_gather(buf, pos + 15, 8, "<u8"),
        offset=pos + MESSAGE_HEADER_SIZE,
        size=length - 22,
    )


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise struct.error("string runs past the end of the record")
    return bytes(buf[pos + 4:end]).decode("utf-8", errors="replace"), end


def _string_map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


class _Decompressor:
    """Chunk decompression (zstd, lz4 or none), including the readable prefix of a cut chunk."""

    def __init__(self) -> None:
        self._zstd: Any = None

    def full(self, compression: str, data, size: int) -> bytes:
        if compression == "":
            return bytes(data)
        if compression == "zstd":
            import zstandard

            if self._zstd is None:
                self._zstd = zstandard.ZstdDecompressor()
            return self._zstd.decompress(data, max_output_size=max(size, 1))
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.decompress(bytes(data))
        raise LogError(f"unsupported chunk compression {compression!r}; expected zstd, lz4 or none")

    def partial(self, compression: str, data) -> bytes:
        if compression == "":
            return bytes(data)
        if compression == "zstd":
            import zstandard

            obj = zstandard.ZstdDecompressor().decompressobj()
            return obj.decompress(bytes(data))
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data))
        return b""


def walk_records(
    buf, start: int, end: int, result: WalkResult, in_chunk: bool
) -> tuple[list[int], int, str]:
    """Walk records in ``buf[start:end]``; return message positions, stop offset, break reason.

    Schema and channel records are stored in ``result``. The break reason is empty when the
    walk reached ``end`` (or a footer) cleanly.
    """
    unpack = _REC.unpack_from
    positions: list[int] = []
    append = positions.append
    pos = start
    while pos < end:
        if pos + 9 > end:
            return positions, pos, "record header cut off"
        op, length = unpack(buf, pos)
        nxt = pos + 9 + length
        if nxt > end:
            return positions, pos, f"record (opcode 0x{op:02x}) cut off"
        if op == OP_MESSAGE:
            if length < 22:
                return positions, pos, "malformed message record"
            append(pos)
        elif op == OP_SCHEMA:
            (sid,) = _U16.unpack_from(buf, pos + 9)
            name, p = _string(buf, pos + 11)
            enc, p = _string(buf, p)
            (n,) = _U32.unpack_from(buf, p)
            result.schemas[sid] = SchemaInfo(sid, name, enc, bytes(buf[p + 4:p + 4 + n]))
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, pos + 9)
            topic, p = _string(buf, pos + 13)
            enc, p = _string(buf, p)
            result.channels[cid] = ChannelInfo(cid, topic, enc, sid)
        elif in_chunk:
            pass  # only schemas, channels and messages live in chunks
        elif op in (OP_CHUNK, OP_FOOTER, OP_HEADER, OP_METADATA, OP_ATTACHMENT, OP_DATA_END):
            return positions, pos, ""  # the caller handles it
        pos = nxt
    return positions, pos, ""


def walk(
    path: str | os.PathLike[str],
    on_batch: Callable[[MessageBatch], None],
    result: WalkResult | None = None,
) -> WalkResult:
    """Walk an MCAP file from the start and hand every batch of messages to ``on_batch``.

    Schemas and channels are stored in ``result`` (a new :class:`WalkResult` by default) as
    they are met, so ``on_batch`` can look up the channels of its messages there.

    Raises
    ------
    NotMcapError
        If the file is empty or does not start with the MCAP magic.
    LogError
        For an unsupported chunk compression.
    """
    p = Path(path)
    result = WalkResult() if result is None else result
    with open_input(p, "log") as fh:
        size = os.fstat(fh.fileno()).st_size
        result.size = size
        if size == 0:
            raise NotMcapError(f"{p}: empty file, expected an MCAP log")
        if size < len(MAGIC) or fh.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f"{p}: not an MCAP file (no MCAP magic at the start)")
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            _walk_file(mm, size, result, on_batch)
    return result


_RELEASE = 1 << 24


def _release(mm: mmap.mmap, start: int, end: int) -> int:
    """Drop the pages of ``mm[start:end]`` already read from the resident set; new start."""
    page = mmap.PAGESIZE
    end = end // page * page
    if end > start and hasattr(mm, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            mm.madvise(mmap.MADV_DONTNEED, start, end - start)
        except OSError:
            return start
    return max(start, end)


def _truncate(result: WalkResult, at: int, reason: str) -> None:
    result.truncated = True
    result.truncated_at = at
    result.truncated_reason = reason


def _walk_file(mm, size: int, result: WalkResult, on_batch) -> None:
    whole = np.frombuffer(mm, dtype=np.uint8)
    dec = _Decompressor()
    pos = len(MAGIC)
    released = 0
    try:
        while True:
            if pos - released > _RELEASE:  # keep the mapped file out of the resident set
                released = _release(mm, released, pos)
            positions, stop, reason = walk_records(mm, pos, size, result, in_chunk=False)
            if positions:
                on_batch(make_batch(whole, positions))
            if reason:
                if stop + 9 <= size and _REC.unpack_from(mm, stop)[0] == OP_CHUNK:
                    _partial_chunk(mm, stop, size, result, dec, on_batch)
                else:
                    _truncate(result, stop, reason)
                return
            if stop >= size:
                _truncate(result, stop, "file ends without a footer")
                return
            op, length = _REC.unpack_from(mm, stop)
            body = stop + 9
            nxt = body + length
            if op == OP_FOOTER:
                result.footer = True
                return
            if op == OP_CHUNK:
                broken = _chunk(mm, body, result, dec, on_batch, _message_indexes(mm, nxt, size))
                if broken:
                    _truncate(result, stop, broken)
                    return
            elif op == OP_HEADER:
                result.profile, p = _string(mm, body)
                result.library, _ = _string(mm, p)
            elif op == OP_METADATA:
                name, p = _string(mm, body)
                result.metadata[name], _ = _string_map(mm, p)
            elif op == OP_ATTACHMENT:
                name, p = _string(mm, body + 16)
                _media, p = _string(mm, p)
                (n,) = _U64.unpack_from(mm, p)
                result.attachments[name] = bytes(mm[p + 8:p + 8 + n])
            pos = nxt
    finally:
        del whole


def _chunk_head(mm, body: int):
    start, end, usize, _crc = _CHUNK_HEAD.unpack_from(mm, body)
    compression, p = _string(mm, body + 28)
    (n,) = _U64.unpack_from(mm, p)
    return usize, compression, p + 8, n


def _message_indexes(mm, pos: int, size: int) -> np.ndarray | None:
    """Offsets listed by the message-index records that follow a chunk (None if there are none).

    Writers put one message index per channel right after each chunk; it lists every message
    record's offset in the chunk, which spares walking the chunk record by record.
    """
    found = []
    while pos + 15 <= size:
        op, length = _REC.unpack_from(mm, pos)
        if op != 0x07 or pos + 9 + length > size:
            break
        (n,) = _U32.unpack_from(mm, pos + 11)
        if 6 + n > length or n % 16:
            return None
        pairs = np.frombuffer(mm, dtype="<u8", count=n // 8, offset=pos + 15)
        found.append(pairs[1::2].astype(np.int64))
        pos += 9 + length
    if not found:
        return None
    return np.concatenate(found)


def _indexed_positions(arr: np.ndarray, indexed: np.ndarray, result: WalkResult):
    """Message record positions from a chunk's message indexes, checked; None if they lie.

    The stretches between indexed messages (schema and channel records, or messages the index
    left out) are walked record by record.
    """
    size = arr.size
    pos = np.sort(indexed)
    if pos.size > 1 and np.any(pos[1:] == pos[:-1]):
        pos = np.unique(pos)
    if pos.size == 0 or pos[0] < 0 or pos[-1] + MESSAGE_HEADER_SIZE > size:
        return None
    if np.any(arr[pos] != OP_MESSAGE):
        return None
    ends = pos + 9 + _gather(arr, pos + 1, 8, "<u8").astype(np.int64)
    if ends[-1] > size or np.any(ends[:-1] > pos[1:]):
        return None
    starts = np.r_[0, ends]
    stops = np.r_[pos, size]
    extra: list[int] = []
    for a, b in zip(starts[stops > starts].tolist(), stops[stops > starts].tolist(),
                    strict=True):
        more, stop, reason = walk_records(arr, a, b, result, in_chunk=True)
        if reason or stop != b:
            return None
        extra.extend(more)
    if extra:
        pos = np.union1d(pos, np.asarray(extra, dtype=np.int64))
    return pos


def _inner(data: bytes, result: WalkResult, on_batch,
           indexed: np.ndarray | None = None) -> tuple[int, str]:
    arr = np.frombuffer(data, dtype=np.uint8)
    if indexed is not None:
        positions = _indexed_positions(arr, indexed, result)
        if positions is not None:
            if positions.size:
                on_batch(make_batch(arr, positions))
            return int(positions.size), ""
    found, _stop, reason = walk_records(data, 0, len(data), result, in_chunk=True)
    if found:
        on_batch(make_batch(arr, found))
    return len(found), reason


def _chunk(mm, body: int, result: WalkResult, dec, on_batch,
           indexed: np.ndarray | None = None) -> str:
    """Hand on the messages of the chunk whose body starts at ``body``.

    Returns what is wrong with the chunk (empty when it was read whole): a corrupt chunk is
    damage, and the walk stops at it like at a truncation.
    """
    usize, compression, data_start, n = _chunk_head(mm, body)
    try:
        data = dec.full(compression, mm[data_start:data_start + n], usize)
    except LogError:
        raise
    except Exception as err:  # noqa: BLE001 - a corrupt chunk is damage, read up to it
        return f"chunk cannot be decompressed ({type(err).__name__})"
    result.chunks += 1
    _count, reason = _inner(data, result, on_batch, indexed)
    return f"chunk holds a broken record: {reason}" if reason else ""


def _partial_chunk(mm, at: int, size: int, result: WalkResult, dec, on_batch) -> None:
    """Read what can be read of a chunk cut off by the end of the file."""
    try:
        usize, compression, data_start, n = _chunk_head(mm, at + 9)
    except (struct.error, IndexError):
        _truncate(result, at, "chunk header cut off")
        return
    avail = mm[data_start:min(size, data_start + n)]
    try:
        data = dec.partial(compression, avail)
    except LogError:
        raise
    except Exception:  # noqa: BLE001 - nothing readable in the cut chunk
        data = b""
    before, _reason = _inner(data, result, on_batch)
    result.chunks += 1
    _truncate(result, at, f"last chunk cut in the middle; {before} messages recovered from it")


# -- summary ---------------------------------------------------------------------------------
OP_STATISTICS = 0x0B
OP_SUMMARY_OFFSET = 0x0E
_FOOTER = struct.Struct("<BQQQI")
_STATISTICS = struct.Struct("<QHIIIIQQ")
_SUMMARY_OFFSET = struct.Struct("<BQQ")


@dataclass(frozen=True)
class SummaryStatistics:
    """The Statistics record of an MCAP summary (field names as in the MCAP specification).

    Attributes
    ----------
    message_count, schema_count, channel_count, attachment_count, metadata_count, chunk_count
        : int
    message_start_time, message_end_time : int
        Log times of the earliest and latest message [epoch ns].
    channel_message_counts : dict of int to int
        Messages per channel id.
    """

    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int]


def read_statistics(path: str | os.PathLike[str]) -> SummaryStatistics | None:
    """The summary statistics of an MCAP file, read from its end (the messages are not read).

    Cheap whatever the file size: the footer gives the summary section, the summary offsets
    (when the writer wrote them) the statistics record in it.

    Returns
    -------
    SummaryStatistics or None
        None when the file has no footer (cut off), no summary or no statistics record in it,
        or when they cannot be parsed.

    Raises
    ------
    NotMcapError
        If the file is empty or does not start with the MCAP magic.
    OSError
        If the file cannot be read.
    """
    p = Path(path)
    with open_input(p, "log") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size == 0:
            raise NotMcapError(f"{p}: empty file, expected an MCAP log")
        if fh.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f"{p}: not an MCAP file (no MCAP magic at the start)")
        footer_at = size - len(MAGIC) - _FOOTER.size
        if footer_at < len(MAGIC):
            return None
        fh.seek(footer_at)
        tail = fh.read(_FOOTER.size + len(MAGIC))
        if tail[-len(MAGIC):] != MAGIC:
            return None
        op, length, summary_start, offsets_start, _crc = _FOOTER.unpack_from(tail)
        if op != OP_FOOTER or length != 20 or not len(MAGIC) <= summary_start < footer_at:
            return None
        fh.seek(summary_start)
        summary = fh.read(footer_at - summary_start)
    try:
        return _statistics(summary, summary_start, offsets_start)
    except (struct.error, IndexError):
        return None


def _statistics(summary: bytes, start: int, offsets_start: int) -> SummaryStatistics | None:
    """The statistics record in ``summary`` (the summary section, starting at byte ``start``)."""
    lo, hi = 0, len(summary)
    if start < offsets_start <= start + len(summary):
        pos = offsets_start - start  # summary offsets: go straight to the statistics group
        while pos + 9 + _SUMMARY_OFFSET.size <= len(summary):
            op, length = _REC.unpack_from(summary, pos)
            if op != OP_SUMMARY_OFFSET:
                break
            group, g_start, g_length = _SUMMARY_OFFSET.unpack_from(summary, pos + 9)
            if group == OP_STATISTICS:
                lo, hi = g_start - start, g_start - start + g_length
                break
            pos += 9 + length
        hi = min(hi, offsets_start - start)
    pos = lo
    while 0 <= pos and pos + 9 <= hi:
        op, length = _REC.unpack_from(summary, pos)
        if op == OP_STATISTICS:
            counts = _STATISTICS.unpack_from(summary, pos + 9)
            (n,) = _U32.unpack_from(summary, pos + 9 + _STATISTICS.size)
            at = pos + 9 + _STATISTICS.size + 4
            pairs = [struct.unpack_from("<HQ", summary, at + 10 * k) for k in range(n // 10)]
            return SummaryStatistics(
                message_count=counts[0], schema_count=counts[1], channel_count=counts[2],
                attachment_count=counts[3], metadata_count=counts[4], chunk_count=counts[5],
                message_start_time=counts[6], message_end_time=counts[7],
                channel_message_counts=dict(pairs))
        pos += 9 + length
    return None
