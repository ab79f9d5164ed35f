"""Specialised ROS 2 CDR decoding and encoding of ``PoseStamped`` and ``JointState``.

A general CDR deserializer builds a Python object per message, which is what makes plain
libraries slow. Here each distinct *layout* (endianness, frame id, cable names and array
lengths, i.e. every byte that determines where the numbers are) is parsed once from one
message; all messages of a batch whose layout bytes are identical are then decoded together
with numpy at fixed byte offsets. Messages with another layout get their own template, so the
result is the same as decoding each message on its own, only faster.

Layout (classic CDR / XCDR1, as ROS 2 writes it): a 4-byte encapsulation header (``00 01`` =
little endian, ``00 00`` = big endian), then the fields, each aligned to its own size relative to
the end of the encapsulation header.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from cableid.errors import CdrError
from cableid.io.mcapfile import rows_at

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"

POSE_STAMPED_MSGDEF = """\
std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""
"""ROS 2 message definition (``ros2msg`` schema) of ``geometry_msgs/msg/PoseStamped``."""

JOINT_STATE_MSGDEF = """\
std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
"""ROS 2 message definition (``ros2msg`` schema) of ``sensor_msgs/msg/JointState``."""

_LE_HEADER = b"\x00\x01\x00\x00"



def _align(pos: int, a: int) -> int:
    """Align absolute offset ``pos`` to ``a`` bytes, relative to the payload start (byte 4)."""
    rel = pos - 4
    return 4 + (rel + a - 1) // a * a


def _endian(msg) -> str:
    if len(msg) < 4:
        raise CdrError("message shorter than the CDR encapsulation header")
    rep = msg[1]
    if msg[0] != 0 or rep not in (0, 1):
        raise CdrError(f"unsupported CDR encapsulation 0x{msg[0]:02x}{rep:02x}; "
                       "expected plain CDR (0x0000 or 0x0001)")
    return "<" if rep == 1 else ">"


def _string(msg, pos: int, e: str) -> tuple[str, int]:
    pos = _align(pos, 4)
    (n,) = struct.unpack_from(e + "I", msg, pos)
    end = pos + 4 + n
    if n == 0 or end > len(msg):
        raise CdrError("string length runs past the end of the message")
    return bytes(msg[pos + 4:end - 1]).decode("utf-8", errors="replace"), end


@dataclass(frozen=True)
class PoseLayout:
    """Where the numbers of a ``PoseStamped`` message are.

    Attributes
    ----------
    endian : str
        ``"<"`` or ``">"``.
    size : int
        Message length [bytes].
    frame_id : str
    position : int
        Byte offset of ``pose.position.x`` (then y, z as float64).
    const : ndarray of intp
        Byte indices whose values determine the layout.
    """

    endian: str
    size: int
    frame_id: str
    position: int
    const: np.ndarray


@dataclass(frozen=True)
class JointStateLayout:
    """Where the numbers of a ``JointState`` message are.

    Attributes
    ----------
    endian : str
        ``"<"`` or ``">"``.
    size : int
        Message length [bytes].
    frame_id : str
    names : tuple of str
        ``name`` field, in message order.
    arrays : tuple of (int, int)
        ``(count, byte offset of the first value)`` of ``position``, ``velocity``, ``effort``.
    const : ndarray of intp
        Byte indices whose values determine the layout.
    """

    endian: str
    size: int
    frame_id: str
    names: tuple[str, ...]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
    const: np.ndarray


def pose_layout(msg) -> PoseLayout:
    """Parse the layout of one ``PoseStamped`` CDR message (bytes-like)."""
    e = _endian(msg)
    try:
        frame, pos = _string(msg, 12, e)
    except struct.error as err:
        raise CdrError(f"PoseStamped message too short ({len(msg)} bytes)") from err
    position = _align(pos, 8)
    if position + 56 > len(msg):
        raise CdrError(f"PoseStamped message too short ({len(msg)} bytes, need {position + 56})")
    const = np.r_[0:2, 12:pos].astype(np.intp)
    return PoseLayout(e, len(msg), frame, position, const)


def joint_state_layout(msg) -> JointStateLayout:
    """Parse the layout of one ``JointState`` CDR message (bytes-like)."""
    e = _endian(msg)
    try:
        frame, pos = _string(msg, 12, e)
        const = [np.arange(0, 2), np.arange(12, pos)]
        pos = _align(pos, 4)
        (count,) = struct.unpack_from(e + "I", msg, pos)
        if count > len(msg):
            raise CdrError("name count runs past the end of the message")
        start = pos
        pos += 4
        names = []
        for _ in range(count):
            name, pos = _string(msg, pos, e)
            names.append(name)
        const.append(np.arange(start, pos))
        arrays = []
        for _ in range(3):
            pos = _align(pos, 4)
            (n,) = struct.unpack_from(e + "I", msg, pos)
            const.append(np.arange(pos, pos + 4))
            pos += 4
            if n:
                pos = _align(pos, 8)
            arrays.append((n, pos))
            pos += 8 * n
            if pos > len(msg):
                raise CdrError("array runs past the end of the message")
    except struct.error as err:
        raise CdrError(f"JointState message too short ({len(msg)} bytes)") from err
    return JointStateLayout(e, len(msg), frame, tuple(names), tuple(arrays),  # type: ignore[arg-type]
                            np.concatenate(const).astype(np.intp))


def _stamp_ns(rows: np.ndarray, e: str) -> np.ndarray:
    sec = np.ascontiguousarray(rows[:, 4:8]).view(e + "i4").reshape(-1).astype(np.int64)
    nsec = np.ascontiguousarray(rows[:, 8:12]).view(e + "u4").reshape(-1).astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _doubles(rows: np.ndarray, offset: int, count: int, e: str) -> np.ndarray:
    block = np.ascontiguousarray(rows[:, offset:offset + 8 * count])
    return block.view(e + "f8").reshape(rows.shape[0], count).astype(np.float64)


@dataclass
class Decoded:
    """Decoded messages of one layout.

    Attributes
    ----------
    rows : ndarray of intp, shape (m,)
        Indices of the messages in the batch that was decoded.
    layout : PoseLayout or JointStateLayout
    stamp_ns : ndarray of int64, shape (m,)
        ``header.stamp`` [epoch ns].
    values : tuple of (ndarray or None)
        Pose: ``(xyz (m, 3),)``; JointState: ``(position, velocity, effort)``, each (m, count)
        or None when the array is empty.
    """

    rows: np.ndarray
    layout: PoseLayout | JointStateLayout
    stamp_ns: np.ndarray
    values: tuple[np.ndarray | None, ...]


_MAX_TEMPLATES = 16


def _decode_batch(buf, offset, size, layout_of, decode_rows) -> list[Decoded]:
    out: list[Decoded] = []
    offset = np.asarray(offset, dtype=np.int64)
    size = np.asarray(size, dtype=np.int64)
    if size.size and size.min() == size.max():  # the usual case: one message length
        sizes, inverse = size[:1], np.zeros(size.size, dtype=np.intp)
    else:
        sizes, inverse = np.unique(size, return_inverse=True)
    for g, length in enumerate(sizes):
        idx = np.flatnonzero(inverse == g)
        length = int(length)
        rows = rows_at(buf, offset[idx], length)
        remaining = np.arange(idx.size)
        templates = 0
        while remaining.size:
            first = rows[remaining[0]]
            layout = layout_of(first)
            templates += 1
            if templates > _MAX_TEMPLATES:  # pathological: decode one by one
                mask = np.zeros(remaining.size, dtype=bool)
                mask[0] = True
            else:
                sub = rows[remaining][:, layout.const]
                mask = (sub == first[layout.const]).all(axis=1)
            take = remaining[mask]
            stamp, values = decode_rows(rows[take], layout)
            out.append(Decoded(idx[take], layout, stamp, values))
            remaining = remaining[~mask]
    return out


def _pose_rows(rows: np.ndarray, layout: PoseLayout):
    e = layout.endian
    return _stamp_ns(rows, e), (_doubles(rows, layout.position, 3, e),)


def _joint_rows(rows: np.ndarray, layout: JointStateLayout):
    e = layout.endian
    values = tuple(_doubles(rows, off, n, e) if n else None for n, off in layout.arrays)
    return _stamp_ns(rows, e), values


def decode_pose_batch(buf: np.ndarray, offset: np.ndarray, size: np.ndarray) -> list[Decoded]:
    """Decode ``PoseStamped`` messages ``buf[offset[k]:offset[k] + size[k]]``.

    Returns one :class:`Decoded` per distinct layout; ``values[0]`` is the position (m, 3) [m].
    """
    return _decode_batch(buf, offset, size, pose_layout, _pose_rows)


def decode_joint_state_batch(
    buf: np.ndarray, offset: np.ndarray, size: np.ndarray
) -> list[Decoded]:
    """Decode ``JointState`` messages ``buf[offset[k]:offset[k] + size[k]]``.

    Returns one :class:`Decoded` per distinct layout (frame id, names, array lengths).
    """
    return _decode_batch(buf, offset, size, joint_state_layout, _joint_rows)


# -- encoding ------------------------------------------------------------------------------
class _Builder:
    def __init__(self) -> None:
        self.buf = bytearray(_LE_HEADER)

    def pad(self, a: int) -> None:
        self.buf.extend(b"\x00" * (_align(len(self.buf), a) - len(self.buf)))

    def u32(self, v: int) -> None:
        self.pad(4)
        self.buf.extend(struct.pack("<I", v))

    def string(self, s: str) -> None:
        raw = s.encode("utf-8") + b"\x00"
        self.u32(len(raw))
        self.buf.extend(raw)

    def doubles(self, n: int) -> int:
        self.u32(n)
        if not n:
            return len(self.buf)
        self.pad(8)
        at = len(self.buf)
        self.buf.extend(b"\x00" * (8 * n))
        return at


def _stamp_bytes(stamp_ns: np.ndarray) -> np.ndarray:
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    out = np.empty((stamp_ns.size, 8), dtype=np.uint8)
    out[:, 0:4] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    out[:, 4:8] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    return out


def _put_doubles(rows: np.ndarray, at: int, values: np.ndarray) -> None:
    v = np.ascontiguousarray(values, dtype="<f8")
    rows[:, at:at + 8 * v.shape[1]] = v.view(np.uint8).reshape(v.shape[0], -1)


def encode_pose(stamp_ns: np.ndarray, xyz: np.ndarray, frame_id: str = "base") -> np.ndarray:
    """Encode ``PoseStamped`` messages (identity orientation), little-endian CDR.

    Parameters
    ----------
    stamp_ns : ndarray of int, shape (N,)
        ``header.stamp`` [epoch ns].
    xyz : ndarray, shape (N, 3)
        Positions [m].
    frame_id : str

    Returns
    -------
    ndarray of uint8, shape (N, L)
        One row per message (all messages have the same length ``L``).
    """
    b = _Builder()
    b.buf.extend(b"\x00" * 8)
    b.string(frame_id)
    b.pad(8)
    at = len(b.buf)
    b.buf.extend(np.array([0, 0, 0, 0, 0, 0, 1.0], dtype="<f8").tobytes())
    rows = np.tile(np.frombuffer(bytes(b.buf), dtype=np.uint8), (len(stamp_ns), 1))
    rows[:, 4:12] = _stamp_bytes(stamp_ns)
    _put_doubles(rows, at, np.asarray(xyz, dtype=float).reshape(-1, 3))
    return rows


def encode_joint_state(
    stamp_ns: np.ndarray,
    names: tuple[str, ...],
    position: np.ndarray,
    velocity: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    frame_id: str = "",
) -> np.ndarray:
    """Encode ``JointState`` messages with the same names, little-endian CDR.

    Parameters
    ----------
    stamp_ns : ndarray of int, shape (N,)
        ``header.stamp`` [epoch ns].
    names : tuple of str, length n
    position : ndarray, shape (N, n), or None (empty arrays)
    velocity, effort : ndarray, shape (N, n), or None (empty arrays)
    frame_id : str

    Returns
    -------
    ndarray of uint8, shape (N, L)
    """
    b = _Builder()
    b.buf.extend(b"\x00" * 8)
    b.string(frame_id)
    b.u32(len(names))
    for name in names:
        b.string(name)
    n = len(names)
    fields = (position, velocity, effort)
    offsets = [b.doubles(0 if v is None else n) for v in fields]
    rows = np.tile(np.frombuffer(bytes(b.buf), dtype=np.uint8), (len(stamp_ns), 1))
    rows[:, 4:12] = _stamp_bytes(stamp_ns)
    for v, at in zip(fields, offsets, strict=True):
        if v is not None:
            _put_doubles(rows, at, np.asarray(v, dtype=float).reshape(-1, n))
    return rows


_HEADER_MSGDEF = JOINT_STATE_MSGDEF[JOINT_STATE_MSGDEF.index("=" * 80):]
"""The ``std_msgs/Header`` and ``builtin_interfaces/Time`` definitions (with the separator)."""


def encode_series(stamp_ns: np.ndarray, columns: list[tuple[str, np.ndarray | str]],
                  frame_id: str = "") -> tuple[str, np.ndarray]:
    """Encode time-series messages ``std_msgs/Header header`` + one field per column.

    Parameters
    ----------
    stamp_ns : ndarray of int, shape (N,)
        ``header.stamp`` [epoch ns].
    columns : list of (field name, ndarray (N,) or str)
        A ``float64`` field per array, a ``string`` field per str (the same in every message,
        so that every message has the same layout).
    frame_id : str

    Returns
    -------
    msgdef : str
        The ROS 2 message definition (``ros2msg`` schema data).
    rows : ndarray of uint8, shape (N, L)
        One little-endian CDR payload per message.
    """
    b = _Builder()
    b.buf.extend(b"\x00" * 8)
    b.string(frame_id)
    lines = ["std_msgs/Header header"]
    at: list[tuple[int, np.ndarray]] = []
    for name, col in columns:
        if isinstance(col, str):
            lines.append(f"string {name}")
            b.string(col)
        else:
            lines.append(f"float64 {name}")
            b.pad(8)
            at.append((len(b.buf), np.asarray(col, dtype=float).reshape(-1, 1)))
            b.buf.extend(b"\x00" * 8)
    rows = np.tile(np.frombuffer(bytes(b.buf), dtype=np.uint8), (len(stamp_ns), 1))
    rows[:, 4:12] = _stamp_bytes(stamp_ns)
    for offset, values in at:
        _put_doubles(rows, offset, values)
    return "\n".join(lines) + "\n" + _HEADER_MSGDEF, rows
