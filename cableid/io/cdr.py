"""Specialised ROS 2 CDR decoding of the message types a lab's log carries, and encoding.

Decoded: the pose types (``PoseStamped``, ``TransformStamped``, ``tf2_msgs/TFMessage``,
``nav_msgs/Odometry``, ``PoseWithCovarianceStamped``), ``JointState`` and the
``std_msgs`` ``Float64MultiArray`` / ``Float32MultiArray``. Encoded: ``PoseStamped``,
``JointState`` and time series.

A general CDR deserializer builds a Python object per message, which is what makes plain
libraries slow. Here each distinct *layout* (endianness, frame ids, child frames, cable names
and array lengths, i.e. every byte that determines where the numbers are) is parsed once from
one message; all messages of a batch whose layout bytes are identical are then decoded together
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

TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
FLOAT32_MULTI_ARRAY = "std_msgs/msg/Float32MultiArray"

POSE_TYPES = (POSE_STAMPED, TRANSFORM_STAMPED, TF_MESSAGE, ODOMETRY,
              POSE_WITH_COVARIANCE_STAMPED)
"""ROS 2 message types a pose stream may have."""
ARRAY_TYPES = (FLOAT64_MULTI_ARRAY, FLOAT32_MULTI_ARRAY)
"""ROS 2 message types a command or tension stream may have besides ``JointState``."""
_HAS_CHILD = {TRANSFORM_STAMPED, ODOMETRY}
"""Pose types with a ``child_frame_id`` string between the header and the pose."""

_LE_HEADER = b"\x00\x01\x00\x00"


def normalize_type(name: str) -> str:
    """``pkg/msg/Type`` for a schema name written as ``pkg/Type`` (ROS 1 style); else as is."""
    parts = name.split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    return name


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


class _Cursor:
    """Walks one CDR message field by field, noting the bytes that fix the layout."""

    def __init__(self, msg, what: str) -> None:
        self.msg = msg
        self.what = what
        self.e = _endian(msg)
        self.pos = 4
        self.const: list[np.ndarray] = [np.arange(0, 2)]

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.msg):
            raise CdrError(f"{self.what} message too short ({len(self.msg)} bytes, need "
                           f"{self.pos + n})")

    def u32(self) -> int:
        self.pos = _align(self.pos, 4)
        self._need(4)
        (n,) = struct.unpack_from(self.e + "I", self.msg, self.pos)
        self.const.append(np.arange(self.pos, self.pos + 4))
        self.pos += 4
        return int(n)

    def string(self) -> str:
        start = _align(self.pos, 4)
        n = self.u32()
        if n == 0 or self.pos + n > len(self.msg):
            raise CdrError("string length runs past the end of the message")
        text = bytes(self.msg[self.pos:self.pos + n - 1]).decode("utf-8", errors="replace")
        self.const.append(np.arange(start + 4, self.pos + n))
        self.pos += n
        return text

    def stamp(self) -> int:
        """Offset of a ``builtin_interfaces/Time`` (sec int32, nanosec uint32)."""
        self.pos = _align(self.pos, 4)
        self._need(8)
        at = self.pos
        self.pos += 8
        return at

    def numbers(self, count: int, width: int) -> int:
        """Offset of ``count`` fixed numbers of ``width`` bytes (aligned to ``width``)."""
        if count:
            self.pos = _align(self.pos, width)
        self._need(width * count)
        at = self.pos
        self.pos += width * count
        return at

    def sequence_length(self, element_bytes: int) -> int:
        n = self.u32()
        if n * element_bytes > len(self.msg) - self.pos:
            raise CdrError(f"{self.what}: sequence of {n} elements runs past the end of the "
                           "message")
        return n

    def const_bytes(self) -> np.ndarray:
        return np.concatenate(self.const).astype(np.intp)


@dataclass(frozen=True)
class PoseLayout:
    """Where the numbers of a pose message (any of :data:`POSE_TYPES`) are.

    Attributes
    ----------
    endian : str
        ``"<"`` or ``">"``.
    size : int
        Message length [bytes].
    frame_id : str
        ``header.frame_id`` (of the platform's transform, for a TFMessage).
    position : int
        Byte offset of the position (translation) x, y, z (float64); the orientation
        (rotation) x, y, z, w follows at ``position + 24``. -1 when ``matched`` is False.
    const : ndarray of intp
        Byte indices whose values determine the layout.
    stamp : int
        Byte offset of the stamp (``header.stamp``; the platform transform's own for a
        TFMessage).
    child_frame : str
        ``child_frame_id`` (TransformStamped, Odometry, TFMessage); empty for other types.
    matched : bool
        False for a message without the platform: a TFMessage without a transform whose
        ``child_frame_id`` is the one asked for (or a TransformStamped/Odometry with another
        child frame). Such messages are not pose samples.
    child_frames : tuple of str
        Every ``child_frame_id`` in the message (one for TransformStamped/Odometry).
    """

    endian: str
    size: int
    frame_id: str
    position: int
    const: np.ndarray
    stamp: int = 4
    child_frame: str = ""
    matched: bool = True
    child_frames: tuple[str, ...] = ()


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


@dataclass(frozen=True)
class ArrayLayout:
    """Where the numbers of a ``Float64MultiArray`` / ``Float32MultiArray`` message are.

    Attributes
    ----------
    endian : str
    size : int
    count : int
        Elements of ``data`` after ``layout.data_offset``.
    start : int
        Byte offset of the first of them.
    width : int
        8 (float64) or 4 (float32).
    labels : tuple of str
        ``layout.dim[k].label``.
    const : ndarray of intp
    """

    endian: str
    size: int
    count: int
    start: int
    width: int
    labels: tuple[str, ...]
    const: np.ndarray


def pose_layout(msg, msgtype: str = POSE_STAMPED, child_frame: str | None = None) -> PoseLayout:
    """Parse the layout of one pose CDR message (bytes-like) of type ``msgtype``.

    ``child_frame``: the platform's ``child_frame_id`` (a TFMessage's transform to take; for
    TransformStamped/Odometry, when given, the child frame the message must have).
    """
    if msgtype == TF_MESSAGE:
        return _tf_layout(msg, child_frame)
    c = _Cursor(msg, msgtype.rsplit("/", 1)[-1])
    stamp = c.stamp()
    frame = c.string()
    child = c.string() if msgtype in _HAS_CHILD else ""
    position = c.numbers(7, 8)
    if msgtype in (ODOMETRY, POSE_WITH_COVARIANCE_STAMPED):
        c.numbers(36, 8)  # pose.covariance: the message must hold it
    matched = child_frame is None or msgtype not in _HAS_CHILD or child == child_frame
    return PoseLayout(c.e, len(msg), frame, position if matched else -1, c.const_bytes(),
                      stamp, child, matched, (child,) if child else ())


def _tf_layout(msg, child_frame: str | None) -> PoseLayout:
    c = _Cursor(msg, "TFMessage")
    count = c.sequence_length(64)  # a TransformStamped has at least 64 bytes
    frames: list[str] = []
    hit: tuple[int, str, str, int] | None = None
    for _ in range(count):
        stamp = c.stamp()
        frame = c.string()
        child = c.string()
        position = c.numbers(7, 8)
        frames.append(child)
        if hit is None and child_frame is not None and child == child_frame:
            hit = (stamp, frame, child, position)
    if hit is None:
        return PoseLayout(c.e, len(msg), "", -1, c.const_bytes(), 4, "", False, tuple(frames))
    stamp, frame, child, position = hit
    return PoseLayout(c.e, len(msg), frame, position, c.const_bytes(), stamp, child, True,
                      tuple(frames))


def joint_state_layout(msg) -> JointStateLayout:
    """Parse the layout of one ``JointState`` CDR message (bytes-like)."""
    c = _Cursor(msg, "JointState")
    c.stamp()
    frame = c.string()
    count = c.sequence_length(5)  # a name takes at least 5 bytes
    names = tuple(c.string() for _ in range(count))
    arrays = []
    for _ in range(3):
        n = c.sequence_length(8)
        arrays.append((n, c.numbers(n, 8)))
    return JointStateLayout(c.e, len(msg), frame, names, tuple(arrays),  # type: ignore[arg-type]
                            c.const_bytes())


def array_layout(msg, msgtype: str = FLOAT64_MULTI_ARRAY) -> ArrayLayout:
    """Parse the layout of one ``Float64MultiArray`` / ``Float32MultiArray`` CDR message."""
    width = 4 if msgtype == FLOAT32_MULTI_ARRAY else 8
    c = _Cursor(msg, msgtype.rsplit("/", 1)[-1])
    dims = c.sequence_length(12)
    labels = []
    for _ in range(dims):
        labels.append(c.string())
        c.u32()
        c.u32()
    data_offset = c.u32()
    n = c.sequence_length(width)
    start = c.numbers(n, width)
    if data_offset > n:
        raise CdrError(f"{msgtype}: layout.data_offset {data_offset} beyond the {n} elements "
                       "of data")
    return ArrayLayout(c.e, len(msg), n - data_offset, start + width * data_offset, width,
                       tuple(labels), c.const_bytes())


def _stamp_ns(rows: np.ndarray, e: str, at: int = 4) -> np.ndarray:
    sec = np.ascontiguousarray(rows[:, at:at + 4]).view(e + "i4").reshape(-1).astype(np.int64)
    nsec = np.ascontiguousarray(rows[:, at + 4:at + 8]).view(e + "u4").reshape(-1)
    return sec * 1_000_000_000 + nsec.astype(np.int64)


def _numbers(rows: np.ndarray, offset: int, count: int, e: str, width: int = 8) -> np.ndarray:
    block = np.ascontiguousarray(rows[:, offset:offset + width * count])
    kind = "f8" if width == 8 else "f4"
    return block.view(e + kind).reshape(rows.shape[0], count).astype(np.float64)


def _doubles(rows: np.ndarray, offset: int, count: int, e: str) -> np.ndarray:
    return _numbers(rows, offset, count, e, 8)


@dataclass
class Decoded:
    """Decoded messages of one layout.

    Attributes
    ----------
    rows : ndarray of intp, shape (m,)
        Indices of the messages in the batch that was decoded.
    layout : PoseLayout, JointStateLayout or ArrayLayout
    stamp_ns : ndarray of int64, shape (m,), or None
        ``header.stamp`` [epoch ns]; None for a type without a header (the MultiArrays), or
        when only the layouts were asked for.
    values : tuple of (ndarray or None)
        Pose: ``(position (m, 3), orientation (m, 4) [x, y, z, w])``, empty for messages
        without the platform (``layout.matched`` False); JointState: ``(position, velocity,
        effort)``, each (m, count) or None when the array is empty; MultiArray: ``(data
        (m, count),)`` (after ``data_offset``, as float64). Empty when only the layouts were
        asked for.
    """

    rows: np.ndarray
    layout: PoseLayout | JointStateLayout | ArrayLayout
    stamp_ns: np.ndarray | None
    values: tuple[np.ndarray | None, ...]


_MAX_TEMPLATES = 16


def _decode_batch(buf, offset, size, layout_of, decode_rows) -> list[Decoded]:
    """Group the messages of a batch by layout and decode each group at fixed offsets.

    ``decode_rows(rows, layout) -> (stamp or None, values)``, or None for layouts only.
    """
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
            if decode_rows is None:
                out.append(Decoded(idx[take], layout, None, ()))
            else:
                stamp, values = decode_rows(rows[take], layout)
                out.append(Decoded(idx[take], layout, stamp, values))
            remaining = remaining[~mask]
    return out


def _pose_rows(rows: np.ndarray, layout: PoseLayout):
    e = layout.endian
    stamp = _stamp_ns(rows, e, layout.stamp)
    if not layout.matched:
        return stamp, ()
    both = _doubles(rows, layout.position, 7, e)
    return stamp, (both[:, :3], both[:, 3:])


def _joint_rows(rows: np.ndarray, layout: JointStateLayout):
    e = layout.endian
    values = tuple(_doubles(rows, off, n, e) if n else None for n, off in layout.arrays)
    return _stamp_ns(rows, e), values


def _array_rows(rows: np.ndarray, layout: ArrayLayout):
    return None, (_numbers(rows, layout.start, layout.count, layout.endian, layout.width),)


def decode_pose_batch(buf: np.ndarray, offset: np.ndarray, size: np.ndarray,
                      msgtype: str = POSE_STAMPED, child_frame: str | None = None, *,
                      values: bool = True) -> list[Decoded]:
    """Decode pose messages ``buf[offset[k]:offset[k] + size[k]]`` of type ``msgtype``.

    Parameters
    ----------
    msgtype : str
        One of :data:`POSE_TYPES`.
    child_frame : str, optional
        The platform's ``child_frame_id`` (see :func:`pose_layout`).
    values : bool
        False: only the layouts (frame ids, child frames), no numbers.

    Returns
    -------
    list of Decoded
        One per distinct layout; ``values`` is ``(position (m, 3) [m], orientation (m, 4))``,
        empty for messages without the platform.
    """
    def layout_of(msg):
        return pose_layout(msg, msgtype, child_frame)

    return _decode_batch(buf, offset, size, layout_of, _pose_rows if values else None)


def decode_joint_state_batch(
    buf: np.ndarray, offset: np.ndarray, size: np.ndarray, *, values: bool = True
) -> list[Decoded]:
    """Decode ``JointState`` messages ``buf[offset[k]:offset[k] + size[k]]``.

    Returns one :class:`Decoded` per distinct layout (frame id, names, array lengths);
    ``values=False`` gives the layouts only.
    """
    return _decode_batch(buf, offset, size, joint_state_layout,
                         _joint_rows if values else None)


def decode_array_batch(buf: np.ndarray, offset: np.ndarray, size: np.ndarray,
                       msgtype: str = FLOAT64_MULTI_ARRAY, *, values: bool = True
                       ) -> list[Decoded]:
    """Decode ``Float64MultiArray`` / ``Float32MultiArray`` messages.

    Returns one :class:`Decoded` per distinct layout; ``values`` is ``(data (m, count),)``
    as float64; ``stamp_ns`` is None (the type has no header: the log time is the sample
    time).
    """
    def layout_of(msg):
        return array_layout(msg, msgtype)

    return _decode_batch(buf, offset, size, layout_of, _array_rows if values else None)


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


def encode_pose(stamp_ns: np.ndarray, xyz: np.ndarray, frame_id: str = "base",
                orientation: np.ndarray | None = None) -> np.ndarray:
    """Encode ``PoseStamped`` messages, little-endian CDR.

    Parameters
    ----------
    stamp_ns : ndarray of int, shape (N,)
        ``header.stamp`` [epoch ns].
    xyz : ndarray, shape (N, 3)
        Positions [m].
    frame_id : str
    orientation : ndarray, shape (N, 4), optional
        Quaternions ``[x, y, z, w]``; identity when not given.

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
    if orientation is not None:
        _put_doubles(rows, at + 24, np.asarray(orientation, dtype=float).reshape(-1, 4))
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
