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
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cableid.errors import ChunkDamageError, LogError, NotMcapError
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

MAX_CHUNK_BYTES = 512 << 20
"""Largest uncompressed chunk inflated (writers make chunks of about 1 MiB)."""
MAX_CHUNK_RATIO = 1024
"""Largest compression ratio of a chunk declaring more than 16 MiB (a bomb declares more)."""
_RATIO_FLOOR = 16 << 20
MAX_ATTACHMENT_BYTES = 16 << 20
"""Largest attachment kept (cableid reads only the robot file attached to its logs)."""
MAX_DAMAGE_NOTES = 8
_MAX_SCAN = 1 << 20
OP_CHUNK_INDEX = 0x08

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
    messages: int = 0
    """Message records handed on."""
    chunks_damaged: int = 0
    """Chunks skipped (or read in part) because they are damaged."""
    messages_lost: int = 0
    """Messages of damaged chunks known lost (from the message indexes after them)."""
    bytes_skipped: int = 0
    """Damaged bytes jumped over to the next chunk."""
    damage: list[str] = field(default_factory=list)
    """What was found damaged, with byte offsets (the first few)."""
    chunk_starts: list[int] = field(default_factory=list)
    """Record offsets of the chunks met."""
    summary_messages: int | None = None
    """Messages the summary's statistics list (None without statistics)."""
    chunks_missing: int = 0
    """Chunks the summary's chunk index lists beyond those in the file (deleted ones)."""
    messages_missing: int = 0
    """Messages the statistics list beyond those read or known lost."""
    data_end: int | None = None
    """Offset just after the DataEnd record (where the summary starts)."""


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


def _string(buf, pos: int, end: int | None = None) -> tuple[str, int]:
    """A length-prefixed string at ``pos`` that must end by ``end`` (the record's end)."""
    limit = len(buf) if end is None else end
    if pos + 4 > limit:
        raise struct.error("string length runs past the end of the record")
    (n,) = _U32.unpack_from(buf, pos)
    stop = pos + 4 + n
    if stop > limit:
        raise struct.error("string runs past the end of the record")
    return bytes(buf[pos + 4:stop]).decode("utf-8", errors="replace"), stop


def _string_map(buf, pos: int, end: int | None = None) -> tuple[dict[str, str], int]:
    limit = len(buf) if end is None else end
    if pos + 4 > limit:
        raise struct.error("map length runs past the end of the record")
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    stop = pos + n
    if stop > limit:
        raise struct.error("map runs past the end of the record")
    out = {}
    while pos < stop:
        k, pos = _string(buf, pos, stop)
        v, pos = _string(buf, pos, stop)
        out[k] = v
    return out, stop


def chunk_limit(usize: int, compressed: int) -> int:
    """Most bytes a chunk of ``compressed`` bytes declaring ``usize`` may inflate to.

    Raises :class:`~cableid.errors.ChunkDamageError` when the declared size itself is past
    the limits (:data:`MAX_CHUNK_BYTES`, or :data:`MAX_CHUNK_RATIO` times the compressed size above
    16 MiB): a decompression bomb or a damaged header, not a chunk a writer makes.
    """
    if usize > MAX_CHUNK_BYTES:
        raise ChunkDamageError(f"declares {usize} bytes uncompressed, more than a chunk may hold "
                          f"({MAX_CHUNK_BYTES})")
    if usize > max(_RATIO_FLOOR, MAX_CHUNK_RATIO * compressed):
        raise ChunkDamageError(f"declares {usize} bytes uncompressed from {compressed} compressed "
                          f"bytes (over {MAX_CHUNK_RATIO}:1)")
    return usize


class _Decompressor:
    """Chunk decompression (zstd, lz4 or none) that never inflates past a limit, including the
    readable prefix of a cut chunk."""

    def __init__(self) -> None:
        self._zstd: Any = None

    def _dctx(self) -> Any:
        import zstandard

        if self._zstd is None:
            self._zstd = zstandard.ZstdDecompressor()
        return self._zstd

    def _inflate(self, compression: str, data, limit: int, partial: bool) -> bytes:
        """At most ``limit + 1`` bytes inflated from ``data`` (streamed: a bomb stops there)."""
        if compression == "zstd":
            out: list[bytes] = []
            got = 0
            try:
                with self._dctx().stream_reader(bytes(data), read_across_frames=True) as r:
                    while got <= limit:
                        block = r.read(min(limit + 1 - got, 1 << 22))
                        if not block:
                            break
                        out.append(block)
                        got += len(block)
            except Exception as err:  # noqa: BLE001 - zstd raises its own ZstdError
                if not partial:
                    raise ChunkDamageError(
                        f"cannot be decompressed ({type(err).__name__})") from None
            return b"".join(out)
        if compression == "lz4":
            import lz4.frame

            try:
                return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data),
                                                                  max_length=limit + 1)
            except Exception as err:  # noqa: BLE001 - lz4 raises RuntimeError
                if partial:
                    return b""
                raise ChunkDamageError(f"cannot be decompressed ({type(err).__name__})") from None
        raise LogError(f"unsupported chunk compression {compression!r}; expected zstd, lz4 or none")

    def full(self, compression: str, data, size: int) -> bytes:
        """The records of a whole chunk declaring ``size`` bytes;
        :class:`~cableid.errors.ChunkDamageError` when it cannot be inflated or inflates past
        ``size``."""
        if compression == "":
            return bytes(data)
        limit = chunk_limit(size, len(data))
        out = self._inflate(compression, data, limit, partial=False)
        if len(out) > limit:
            raise ChunkDamageError(f"inflates past its declared {size} bytes")
        return out

    def partial(self, compression: str, data, size: int | None = None) -> bytes:
        """What can be inflated of a chunk cut off (at most its declared size, or the limit)."""
        if compression == "":
            return bytes(data)
        if compression not in ("zstd", "lz4"):
            return b""
        try:
            limit = chunk_limit(size if size is not None else 0, len(data))
        except ChunkDamageError:
            return b""
        if size is None or size == 0:
            limit = max(_RATIO_FLOOR, min(MAX_CHUNK_BYTES, MAX_CHUNK_RATIO * len(data)))
        return self._inflate(compression, data, limit, partial=True)[:limit]


def _schema(buf, body: int, end: int, result: WalkResult) -> None:
    (sid,) = _U16.unpack_from(buf, body)
    name, p = _string(buf, body + 2, end)
    enc, p = _string(buf, p, end)
    if p + 4 > end:
        raise struct.error("schema data runs past the end of the record")
    (n,) = _U32.unpack_from(buf, p)
    if p + 4 + n > end:
        raise struct.error("schema data runs past the end of the record")
    result.schemas[sid] = SchemaInfo(sid, name, enc, bytes(buf[p + 4:p + 4 + n]))


def _channel(buf, body: int, end: int, result: WalkResult) -> None:
    if body + 4 > end:
        raise struct.error("channel record too short")
    cid, sid = struct.unpack_from("<HH", buf, body)
    topic, p = _string(buf, body + 4, end)
    enc, p = _string(buf, p, end)
    result.channels[cid] = ChannelInfo(cid, topic, enc, sid)


def walk_records(
    buf, start: int, end: int, result: WalkResult, in_chunk: bool
) -> tuple[list[int], int, str]:
    """Walk records in ``buf[start:end]``; return message positions, stop offset, break reason.

    Schema and channel records are stored in ``result``. The break reason is empty when the
    walk reached ``end`` (or a footer) cleanly. Every length is checked against the bytes
    left before it is used.
    """
    unpack = _REC.unpack_from
    positions: list[int] = []
    append = positions.append
    pos = start
    while pos < end:
        if pos + 9 > end:
            return positions, pos, "record header cut off"
        op, length = unpack(buf, pos)
        if op == 0:  # no record has opcode 0: zeroed or inflated garbage (a bomb of zeros)
            return positions, pos, "opcode 0x00 is not a record"
        if length > end - pos - 9:
            return positions, pos, f"record (opcode 0x{op:02x}) cut off"
        nxt = pos + 9 + length
        if op == OP_MESSAGE:
            if length < 22:
                return positions, pos, "malformed message record"
            append(pos)
        elif op == OP_SCHEMA or op == OP_CHANNEL:
            try:
                (_schema if op == OP_SCHEMA else _channel)(buf, pos + 9, nxt, result)
            except (struct.error, ValueError, IndexError):
                what = "schema" if op == OP_SCHEMA else "channel"
                return positions, pos, f"malformed {what} record"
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

    A damaged chunk (failed CRC, compression that does not inflate or inflates past its
    declared size, a broken record inside) costs only its own messages: the walk goes on with
    the next chunk, found through the chunk's own length, the summary's chunk index or by
    scanning for the next chunk record. What was skipped is counted in ``result``
    (``chunks_damaged``, ``messages_lost``, ``damage``), and what was read is compared with
    the summary's statistics and chunk index (``chunks_missing``, ``messages_missing``). A
    file cut off is read up to the break (``truncated``).

    Raises
    ------
    NotMcapError
        If the file is empty or does not start with the MCAP magic.
    InputFileNotFoundError
        If the file is not a readable regular file.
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
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            _walk_file(mm, size, result, on_batch)
            _compare_summary(mm, size, result)
        finally:
            try:
                mm.close()
            except BufferError:  # a batch still holds a view: closed when it is released
                pass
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


def _note(result: WalkResult, at: int, what: str) -> None:
    if len(result.damage) < MAX_DAMAGE_NOTES:
        result.damage.append(f"byte {at}: {what}")


_PLAUSIBLE = frozenset(range(0x01, 0x10))


def _plausible(mm, pos: int, size: int) -> bool:
    """A record could start at ``pos``: a known opcode whose length fits the file (or the
    file's end, or a chunk cut off by it)."""
    if pos == size:
        return True
    if pos + 9 > size:
        return False
    op, length = _REC.unpack_from(mm, pos)
    return op in _PLAUSIBLE and (length <= size - pos - 9 or op == OP_CHUNK)


def _counted(result: WalkResult, on_batch):
    def hand(batch: MessageBatch) -> None:
        result.messages += int(batch.channel.size)
        on_batch(batch)
    return hand


def _walk_file(mm, size: int, result: WalkResult, on_batch) -> None:
    whole = np.frombuffer(mm, dtype=np.uint8)
    hand = _counted(result, on_batch)
    dec = _Decompressor()
    index = _Resync(mm, size)
    pos = len(MAGIC)
    released = 0
    try:
        while True:
            if pos - released > _RELEASE:  # keep the mapped file out of the resident set
                released = _release(mm, released, pos)
            positions, stop, reason = walk_records(mm, pos, size, result, in_chunk=False)
            if positions:
                hand(make_batch(whole, positions))
            if reason:
                nxt = index.next_chunk(stop + 1)
                cut_chunk = stop + 9 <= size and _REC.unpack_from(mm, stop)[0] == OP_CHUNK
                if nxt is None:  # nothing readable after the break: the file was cut off
                    if cut_chunk:
                        _partial_chunk(mm, stop, size, result, dec, hand)
                    else:
                        _truncate(result, stop, reason)
                    return
                result.bytes_skipped += nxt - stop
                index.definitions(result)
                if cut_chunk:  # a chunk whose length is damaged: read what inflates of it
                    result.chunk_starts.append(stop)
                    got = _partial_chunk(mm, stop, nxt, result, dec, hand, cut=False)
                    result.chunks_damaged += 1
                    _note(result, stop, f"chunk record length damaged; {got} messages read from "
                                        f"it, resumed at byte {nxt}")
                else:
                    _note(result, stop, f"{reason}; skipped to the chunk at byte {nxt}")
                pos = nxt
                continue
            if stop >= size:
                _truncate(result, stop, "file ends without a footer")
                return
            op, length = _REC.unpack_from(mm, stop)
            body = stop + 9
            nxt = body + length
            if op == OP_FOOTER:
                result.footer = True
                return
            if op == OP_DATA_END:
                result.data_end = nxt
            if op == OP_CHUNK:
                result.chunk_starts.append(stop)
                indexed, listed = _message_indexes(mm, nxt, size)
                broken, got = _chunk(mm, body, nxt, result, dec, hand, indexed)
                if broken:
                    index.definitions(result)
                    result.chunks_damaged += 1
                    lost = max(listed - got, 0)
                    result.messages_lost += lost
                    known = f"{lost} messages lost" if listed else f"{got} messages read"
                    _note(result, stop, f"chunk skipped: {broken} ({known})")
            else:
                try:
                    _top_record(mm, op, body, nxt, result)
                except (struct.error, ValueError, IndexError):
                    _note(result, stop, f"malformed record (opcode 0x{op:02x}) skipped")
            if not _plausible(mm, nxt, size):
                again = index.next_chunk(nxt)
                if again is not None:
                    result.bytes_skipped += again - nxt
                    _note(result, nxt, f"no record where one should start; skipped to the "
                                       f"chunk at byte {again}")
                    nxt = again
            pos = nxt
    finally:
        del whole


def _top_record(mm, op: int, body: int, end: int, result: WalkResult) -> None:
    """Header, metadata and attachment records (outside chunks)."""
    if op == OP_HEADER:
        result.profile, p = _string(mm, body, end)
        result.library, _ = _string(mm, p, end)
    elif op == OP_METADATA:
        name, p = _string(mm, body, end)
        result.metadata[name], _ = _string_map(mm, p, end)
    elif op == OP_ATTACHMENT:
        name, p = _string(mm, body + 16, end)
        _media, p = _string(mm, p, end)
        if p + 8 > end:
            raise struct.error("attachment data runs past the end of the record")
        (n,) = _U64.unpack_from(mm, p)
        if p + 8 + n > end:
            raise struct.error("attachment data runs past the end of the record")
        if n <= MAX_ATTACHMENT_BYTES:
            result.attachments[name] = bytes(mm[p + 8:p + 8 + n])


def _chunk_head(mm, body: int, end: int | None = None):
    """(uncompressed size, compression, data start, compressed size) of a chunk body."""
    usize, _crc, compression, data_start, n = _chunk_fields(mm, body, end)
    return usize, compression, data_start, n


def _chunk_fields(mm, body: int, end: int | None = None):
    """(uncompressed size, CRC, compression, data start, compressed size); the data checked
    to lie within the record (``end``)."""
    limit = len(mm) if end is None else end
    if body + _CHUNK_HEAD.size > limit:
        raise struct.error("chunk header cut off")
    _start, _end, usize, crc = _CHUNK_HEAD.unpack_from(mm, body)
    compression, p = _string(mm, body + 28, limit)
    if p + 8 > limit:
        raise struct.error("chunk header cut off")
    (n,) = _U64.unpack_from(mm, p)
    return usize, crc, compression, p + 8, n


def _message_indexes(mm, pos: int, size: int) -> tuple[np.ndarray | None, int]:
    """Offsets listed by the message-index records that follow a chunk (None if there are
    none or they are malformed), and how many messages they list.

    Writers put one message index per channel right after each chunk; it lists every message
    record's offset in the chunk, which spares walking the chunk record by record (and tells
    how many messages a damaged chunk held).
    """
    found = []
    listed = 0
    bad = False
    while pos + 15 <= size:
        op, length = _REC.unpack_from(mm, pos)
        if op != 0x07 or length > size - pos - 9 or length < 6:
            break
        (n,) = _U32.unpack_from(mm, pos + 11)
        if 6 + n > length or n % 16:
            bad = True
        else:
            pairs = np.frombuffer(mm, dtype="<u8", count=n // 8, offset=pos + 15)
            found.append(pairs[1::2].astype(np.int64))
            listed += n // 16
        pos += 9 + length
    if not found or bad:
        return None, listed
    return np.concatenate(found), listed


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
    lengths = _gather(arr, pos + 1, 8, "<u8")
    if np.any(lengths > size) or np.any(lengths < 22):
        return None
    ends = pos + 9 + lengths.astype(np.int64)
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


def _salvage(arr: np.ndarray, indexed: np.ndarray | None, after: int) -> np.ndarray:
    """Message positions of a chunk's index beyond a broken record at ``after`` that are
    whole messages each (a damaged stretch costs only the messages in it)."""
    if indexed is None:
        return np.empty(0, dtype=np.int64)
    size = arr.size
    pos = np.unique(indexed[(indexed > after) & (indexed + MESSAGE_HEADER_SIZE <= size)])
    if pos.size == 0:
        return pos
    pos = pos[arr[pos] == OP_MESSAGE]
    lengths = _gather(arr, pos + 1, 8, "<u8") if pos.size else np.empty(0, np.uint64)
    ok = (lengths >= 22) & (lengths <= size)
    pos, lengths = pos[ok], lengths[ok].astype(np.int64)
    ends = pos + 9 + lengths
    keep = ends <= size
    keep[:-1] &= ends[:-1] <= pos[1:]
    return pos[keep]


def _inner(data: bytes, result: WalkResult, on_batch,
           indexed: np.ndarray | None = None) -> tuple[int, str]:
    arr = np.frombuffer(data, dtype=np.uint8)
    if indexed is not None:
        positions = _indexed_positions(arr, indexed, result)
        if positions is not None:
            if positions.size:
                on_batch(make_batch(arr, positions))
            return int(positions.size), ""
    found, stop, reason = walk_records(data, 0, len(data), result, in_chunk=True)
    if reason:
        more = _salvage(arr, indexed, stop)
        if more.size:
            found = sorted(set(found) | set(more.tolist()))
    if found:
        on_batch(make_batch(arr, found))
    return len(found), reason


def _chunk(mm, body: int, end: int, result: WalkResult, dec, on_batch,
           indexed: np.ndarray | None = None) -> tuple[str, int]:
    """Hand on the messages of the chunk whose body is ``mm[body:end]``.

    Returns what is wrong with the chunk (empty when it was read whole) and how many
    messages were handed on: a damaged chunk costs its own messages (or those after a
    broken record in it), the caller goes on with the next.
    """
    try:
        usize, crc, compression, data_start, n = _chunk_fields(mm, body, end)
    except struct.error as err:
        return f"chunk header malformed ({err})", 0
    if n > end - data_start:
        return "compressed data runs past the chunk record", 0
    if compression not in ("", "zstd", "lz4"):
        if compression.isascii() and compression.isprintable() and len(compression) <= 16 \
                and result.chunks == 0 and not result.chunks_damaged:
            raise LogError(f"unsupported chunk compression {compression!r}; expected zstd, "
                           "lz4 or none")
        return "unknown compression (a damaged chunk header)", 0
    try:
        data = dec.full(compression, mm[data_start:data_start + n], usize)
    except ChunkDamageError as err:
        return f"chunk {err}", 0
    if crc and zlib.crc32(data) != crc:
        return "chunk CRC does not match its records", 0
    result.chunks += 1
    count, reason = _inner(data, result, on_batch, indexed)
    return (f"chunk holds a broken record: {reason}" if reason else ""), count


def _partial_chunk(mm, at: int, size: int, result: WalkResult, dec, on_batch,
                   cut: bool = True) -> int:
    """Read what can be read of a chunk cut off by ``size`` (the end of the file, or where
    the next chunk starts when its length is damaged); the number of messages read."""
    try:
        usize, _crc, compression, data_start, n = _chunk_fields(mm, at + 9, size)
    except struct.error:
        if cut:
            _truncate(result, at, "chunk header cut off")
        return 0
    avail = mm[data_start:min(size, data_start + n)]
    data = dec.partial(compression, avail, usize)
    before, _reason = _inner(data, result, on_batch)
    result.chunks += 1
    if cut:
        _truncate(result, at, f"last chunk cut in the middle; {before} messages recovered "
                              "from it")
    return before


class _Resync:
    """Where the next chunk starts after damage: the summary's chunk index when the file has
    one, else the next chunk record found by scanning."""

    def __init__(self, mm, size: int) -> None:
        self.mm = mm
        self.size = size
        self._index: list[int] | None = None
        self._defined = False

    @property
    def index(self) -> list[int]:
        if self._index is None:
            self._index = sorted(summary_chunk_offsets(self.mm, self.size))
        return self._index

    def definitions(self, result: WalkResult) -> None:
        """Schemas and channels from the summary (writers repeat them there), for those a
        damaged chunk held: the messages of later chunks stay readable."""
        if self._defined:
            return
        self._defined = True
        summary, _start, _offsets = _summary_section(self.mm, self.size)
        pos = 0
        while pos + 9 <= len(summary):
            op, length = _REC.unpack_from(summary, pos)
            if length > len(summary) - pos - 9:
                break
            end = pos + 9 + length
            if op in (OP_SCHEMA, OP_CHANNEL):
                found = WalkResult()
                try:
                    (_schema if op == OP_SCHEMA else _channel)(summary, pos + 9, end, found)
                except (struct.error, ValueError, IndexError):
                    pass
                for sid, sch in found.schemas.items():
                    result.schemas.setdefault(sid, sch)
                for cid, ch in found.channels.items():
                    result.channels.setdefault(cid, ch)
            pos = end

    def _chunk_at(self, pos: int) -> bool:
        mm, size = self.mm, self.size
        if pos < len(MAGIC) or pos + 9 + _CHUNK_HEAD.size + 4 > size:
            return False
        op, length = _REC.unpack_from(mm, pos)
        if op != OP_CHUNK or length < _CHUNK_HEAD.size + 12:
            return False
        t0, t1, usize, _crc = _CHUNK_HEAD.unpack_from(mm, pos + 9)
        (k,) = _U32.unpack_from(mm, pos + 9 + 28)
        if t0 > t1 or k > 8 or usize > MAX_CHUNK_BYTES:
            return False
        name = bytes(mm[pos + 41:pos + 41 + k])
        return name in (b"", b"zstd", b"lz4")

    def next_chunk(self, start: int) -> int | None:
        """Offset of the first chunk record at or after ``start`` (None: there is none)."""
        for off in self.index:
            if off >= start and self._chunk_at(off):
                return off
        best: int | None = None
        for sig in (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4"):
            at = start + 37
            while True:
                hit = self.mm.find(sig, at)
                if hit < 0 or (best is not None and hit - 37 >= best):
                    break
                if self._chunk_at(hit - 37):
                    best = hit - 37
                    break
                at = hit + 1
        at = start
        limit = best if best is not None else self.size
        tries = 0
        while tries < _MAX_SCAN:  # uncompressed chunks: a chunk opcode with a sane header
            hit = self.mm.find(b"\x06", at, limit)
            if hit < 0:
                break
            tries += 1
            if self._chunk_at(hit) and self.mm[hit + 37:hit + 41] == b"\x00\x00\x00\x00" \
                    and hit + 50 <= self.size and self.mm[hit + 49] in (OP_SCHEMA, OP_CHANNEL,
                                                                         OP_MESSAGE):
                return hit
            at = hit + 1
        return best


def summary_chunk_offsets(mm, size: int, hint: int | None = None) -> list[int]:
    """Chunk start offsets listed by the summary's chunk index records (empty without one)."""
    summary, _start, _offsets = _summary_section(mm, size, hint)
    out = []
    pos = 0
    while pos + 9 <= len(summary):
        op, length = _REC.unpack_from(summary, pos)
        if length > len(summary) - pos - 9:
            break
        if op == OP_CHUNK_INDEX and length >= 32:
            (off,) = _U64.unpack_from(summary, pos + 9 + 16)
            out.append(int(off))
        pos += 9 + length
    return out


_DATA_END = b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00"
"""A DataEnd record's opcode and length (its 4-byte CRC follows)."""


def _after_data_end(mm, pos: int) -> bool:
    start = pos - len(_DATA_END) - 4
    return start >= len(MAGIC) and bytes(mm[start:start + len(_DATA_END)]) == _DATA_END


def _summary_section(mm, size: int, hint: int | None = None) -> tuple[bytes, int, int]:
    """(summary section bytes, its start, the summary-offset section's start); empty when the
    file has no readable footer. ``hint``: where the walk found the summary to start (after
    the DataEnd record), used when the footer's offset does not agree (bytes were deleted)."""
    footer_at = size - len(MAGIC) - _FOOTER.size
    if footer_at < len(MAGIC) or bytes(mm[size - len(MAGIC):size]) != MAGIC:
        return b"", 0, 0
    op, length, summary_start, offsets_start, _crc = _FOOTER.unpack_from(mm, footer_at)
    if op != OP_FOOTER or length != 20 or summary_start == 0:
        return b"", 0, 0
    if hint is None and not _after_data_end(mm, summary_start):
        # the footer's offset is off (bytes deleted or a chunk re-sized before it): the
        # summary starts after the DataEnd record
        at = mm.rfind(_DATA_END, len(MAGIC), footer_at)
        hint = at + len(_DATA_END) + 4 if at >= 0 else None
    if hint is not None and hint != summary_start and len(MAGIC) <= hint < footer_at:
        summary_start = hint
        offsets_start = 0  # its offsets are off too: the section is scanned whole
    if not len(MAGIC) <= summary_start < footer_at:
        return b"", 0, 0
    return bytes(mm[summary_start:footer_at]), summary_start, offsets_start


def _compare_summary(mm, size: int, result: WalkResult) -> None:
    """Compare what the walk read with the summary's statistics and chunk index."""
    if result.truncated or not result.footer:
        return
    try:
        summary, start, offsets_start = _summary_section(mm, size, result.data_end)
        stats = _statistics(summary, start, offsets_start) if summary else None
    except (struct.error, IndexError, ValueError):
        return
    listed = len(summary_chunk_offsets(mm, size, result.data_end))
    seen = len(result.chunk_starts)
    if listed > seen:
        result.chunks_missing = listed - seen
    if stats is not None:
        result.summary_messages = stats.message_count
        missing = stats.message_count - result.messages - result.messages_lost
        if missing > 0:
            result.messages_missing = missing
    if result.chunks_missing or result.messages_missing:
        _note(result, size, f"the summary lists {listed} chunks"
              + (f" and {stats.message_count} messages" if stats is not None else "")
              + f"; the file has {seen} chunks and {result.messages} readable messages")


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
