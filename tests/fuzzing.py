"""A seeded mutation fuzzer over cableid's inputs (issue 15): logs, robot files, topic maps and
special paths.

Used by ``tests/test_fuzz.py`` (a brief run inside ``make test``) and by ``benchmarks/fuzz.py``
(the long campaign, ``make fuzz``). Every mutant is fed to the library's readers in-process;
the only exceptions allowed to escape are cableid's own (:class:`~cableid.errors.CableidError`).
Anything else is a *crash*; a mutant that runs past its time budget is a *hang*; a
``MemoryError`` (the campaign runs under an address-space limit) is a *blow-up*.

Mutants (each made from a seed, so any finding can be replayed with :func:`make_mutant`):

- logs, in both encodings (CDR and JSON), written here with the ``mcap`` library in four
  layouts (zstd, lz4 and uncompressed chunks, and no chunks), plus the bundled logs in
  ``data/logs``: byte mutators (bit flips, random bytes, cuts, deleted, duplicated or inserted
  ranges), record mutators (a record's length or opcode), chunk mutators (random compressed
  bytes, a zero CRC with damaged data, a wrong uncompressed size, a decompression bomb, a
  deleted chunk, a broken record inside a chunk re-compressed with a valid CRC) and message
  mutators (stamps of 2**62 s, CDR lengths, JSON with a BOM, UTF-16, numbers for arrays or
  names, deep nesting, ``sec`` beyond int64);
- robot files and topic maps: text mutators (bytes, deep nesting, huge integers, many cables,
  wrong types, cut off);
- special paths: a FIFO, a directory, a missing file, names past NAME_MAX / PATH_MAX, a
  device (read only), an empty file, a symlink loop.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import resource
import signal
import struct
import sys
import time
import traceback
import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
ROBOT = REPO / "data" / "robots" / "thesis4_initial.toml"
BUNDLED = {
    "thesis4_excitation": ("thesis4_initial", "json"),
    "lab4_vertical_multisine": ("lab4_vertical_nominal", "cdr"),
    "lab4_vertical_stopgo": ("lab4_vertical_nominal", "json"),
    "thesis3_excitation": ("thesis3_initial", "cdr"),
}
LAYOUTS = ("zstd", "lz4", "none", "unchunked")
TOPIC_MAP = """\
[topics]
pose = "/platform/pose"
cable_state = "/cables/state"
command = "/cables/command"

[units]
length = "m"
"""

_REC = struct.Struct("<BQ")


class Timeout(BaseException):  # noqa: N818 - not an error: the fuzzer's alarm
    """Raised by the alarm when a mutant runs past its budget (a BaseException, so that no
    ``except Exception`` in the code under test swallows it)."""


# -- base logs ---------------------------------------------------------------------------------
@dataclass
class RawLog:
    """A log's schemas, channels and messages, raw, to be written in any layout."""

    schemas: list[tuple[int, str, str, bytes]]
    channels: list[tuple[int, str, str, int]]
    messages: list[tuple[int, int, bytes]]  # (channel id, log time, data)


def read_raw(path: Path) -> RawLog:
    """The records of an MCAP file, read with the ``mcap`` library."""
    from mcap.reader import make_reader

    schemas: dict[int, tuple[int, str, str, bytes]] = {}
    channels: dict[int, tuple[int, str, str, int]] = {}
    messages = []
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            if schema is not None:
                schemas[schema.id] = (schema.id, schema.name, schema.encoding, schema.data)
            channels[channel.id] = (channel.id, channel.topic, channel.message_encoding,
                                    channel.schema_id)
            messages.append((channel.id, message.log_time, message.data))
    return RawLog(list(schemas.values()), list(channels.values()), messages)


def write_raw(raw: RawLog, path: Path, layout: str = "zstd", chunk_size: int = 8192, *,
              indexed: bool = True) -> Path:
    """Write ``raw`` with the ``mcap`` Writer: ``layout`` zstd / lz4 / none / unchunked;
    ``indexed=False`` writes no message or chunk indexes (a reader must scan)."""
    from mcap.writer import CompressionType, IndexType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE, "unchunked": CompressionType.NONE}[layout]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=comp,
                   use_chunking=layout != "unchunked",
                   index_types=IndexType.ALL if indexed else IndexType.NONE)
        w.start(profile="", library="cableid-fuzz")
        sid = {s[0]: w.register_schema(s[1], s[2], s[3]) for s in raw.schemas}
        cid = {c[0]: w.register_channel(c[1], c[2], sid.get(c[3], 0)) for c in raw.channels}
        for k, (ch, lt, data) in enumerate(raw.messages):
            w.add_message(cid[ch], log_time=lt, data=data, publish_time=lt, sequence=k)
        w.finish()
    return path


def small_raw(encoding: str) -> RawLog:
    """A small run (4 cables c1..c4, planar; 0.5 s at 1 kHz, 50 poses) in ``encoding``, written
    by third-party writers (``mcap_ros2`` for CDR, ``json.dumps`` for JSON) and read back raw."""
    import tempfile

    sys.path.insert(0, str(REPO / "tests"))
    from io_helpers import make_run, write_mcap_json, write_mcap_ros2

    run = make_run(n_cable=400, n_pose=40, seed=3)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "base.mcap"
        (write_mcap_ros2 if encoding == "cdr" else write_mcap_json)(p, run)
        return read_raw(p)


@dataclass
class Corpus:
    """The bases mutants are made from, written once into ``directory``."""

    directory: Path
    logs: dict[str, Path] = field(default_factory=dict)
    raws: dict[str, RawLog] = field(default_factory=dict)
    robots: dict[str, Path] = field(default_factory=dict)
    log_robot: dict[str, str] = field(default_factory=dict)
    robot_texts: dict[str, str] = field(default_factory=dict)

    @classmethod
    def build(cls, directory: Path, bundled: bool = True) -> Corpus:
        directory.mkdir(parents=True, exist_ok=True)
        c = cls(directory)
        for enc in ("cdr", "json"):
            raw = small_raw(enc)
            for layout in LAYOUTS:
                name = f"small_{enc}_{layout}"
                c.raws[name] = raw
                c.logs[name] = write_raw(raw, directory / f"{name}.mcap", layout)
                c.log_robot[name] = "thesis4_initial"
        if bundled:
            for name, (robot, _enc) in BUNDLED.items():
                c.logs[name] = REPO / "data" / "logs" / f"{name}.mcap"
                c.log_robot[name] = robot
        for robot in sorted(set(c.log_robot.values())):
            c.robots[robot] = REPO / "data" / "robots" / f"{robot}.toml"
            c.robot_texts[robot] = c.robots[robot].read_text()
        return c


# -- mutators ----------------------------------------------------------------------------------
def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the top-level records of an MCAP file (until a break)."""
    out = []
    pos = 8
    while pos + 9 <= len(data):
        op, length = _REC.unpack_from(data, pos)
        out.append((pos, op, length))
        if op == 0x02 or pos + 9 + length > len(data):
            break
        pos += 9 + length
    return out


def _chunks(data: bytes) -> list[tuple[int, int]]:
    return [(p, n) for p, op, n in _records(data) if op == 0x06]


def _chunk_parts(data: bytes, pos: int):
    """(usize, crc, compression, data start, compressed size) of the chunk record at pos."""
    body = pos + 9
    usize, crc = struct.unpack_from("<QI", data, body + 16)
    (k,) = struct.unpack_from("<I", data, body + 28)
    comp = data[body + 32:body + 32 + k].decode()
    at = body + 32 + k
    (n,) = struct.unpack_from("<Q", data, at)
    return usize, crc, comp, at + 8, n


def _compress(comp: str, raw: bytes) -> bytes:
    if comp == "zstd":
        import zstandard

        return zstandard.ZstdCompressor().compress(raw)
    if comp == "lz4":
        import lz4.frame

        return lz4.frame.compress(raw)
    return raw


def _decompress(comp: str, blob: bytes, usize: int) -> bytes:
    if comp == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(blob, max_output_size=usize)
    if comp == "lz4":
        import lz4.frame

        return lz4.frame.decompress(blob)
    return blob


def _rebuild_chunk(data: bytes, pos: int, inner: bytes, crc: int | None = None,
                   usize: int | None = None, blob: bytes | None = None) -> bytes:
    """The file with the chunk at ``pos`` holding ``inner`` (re-compressed, CRC recomputed)."""
    _op, length = _REC.unpack_from(data, pos)
    body = pos + 9
    start_t, end_t = struct.unpack_from("<QQ", data, body)
    _u, _c, comp, _d, _n = _chunk_parts(data, pos)
    blob = _compress(comp, inner) if blob is None else blob
    crc = zlib.crc32(inner) if crc is None else crc
    usize = len(inner) if usize is None else usize
    rec = struct.pack("<QQQI", start_t, end_t, usize, crc)
    rec += struct.pack("<I", len(comp)) + comp.encode() + struct.pack("<Q", len(blob)) + blob
    return data[:pos] + _REC.pack(0x06, len(rec)) + rec + data[body + length:]


def _u64_choice(rng: random.Random, near: int) -> int:
    return rng.choice([0, 1, 2**32 - 1, 2**40, 2**62, 2**64 - 1, near + rng.randint(-64, 64),
                       max(near - rng.randint(1, 200), 0), rng.getrandbits(64)])


def m_bitflip(rng, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice([1, 1, 2, 8, 64])):
        k = rng.randrange(8, len(b))
        b[k] ^= 1 << rng.randrange(8)
    return bytes(b)


def m_bytes(rng, data: bytes) -> bytes:
    b = bytearray(data)
    k = rng.randrange(8, len(b))
    n = rng.choice([1, 4, 8, 64, 1024])
    b[k:k + n] = bytes(rng.getrandbits(8) for _ in range(min(n, len(b) - k)))
    return bytes(b)


def m_truncate(rng, data: bytes) -> bytes:
    return data[:rng.randrange(0, len(data))]


def m_delete(rng, data: bytes) -> bytes:
    k = rng.randrange(8, len(data))
    return data[:k] + data[k + rng.choice([1, 7, 100, 5000]):]


def m_duplicate(rng, data: bytes) -> bytes:
    k = rng.randrange(8, len(data))
    n = rng.choice([9, 100, 5000])
    return data[:k] + data[k:k + n] + data[k:]


def m_insert(rng, data: bytes) -> bytes:
    k = rng.randrange(8, len(data))
    return data[:k] + bytes(rng.getrandbits(8) for _ in range(rng.choice([1, 9, 333]))) + data[k:]


def m_record_length(rng, data: bytes) -> bytes:
    recs = _records(data)
    pos, _op, length = rng.choice(recs)
    return data[:pos + 1] + struct.pack("<Q", _u64_choice(rng, length)) + data[pos + 9:]


def m_record_opcode(rng, data: bytes) -> bytes:
    pos, _op, _n = rng.choice(_records(data))
    return data[:pos] + bytes([rng.choice([0x00, 0x02, 0x05, 0x06, 0x08, 0x0F, 0x80, 0xFF])]) \
        + data[pos + 1:]


def _pick_chunk(rng, data: bytes) -> int | None:
    ch = _chunks(data)
    return rng.choice(ch)[0] if ch else None


def m_chunk_random(rng, data: bytes) -> bytes:
    pos = _pick_chunk(rng, data)
    if pos is None:
        return m_bytes(rng, data)
    _u, _c, _comp, start, n = _chunk_parts(data, pos)
    return data[:start] + bytes(rng.getrandbits(8) for _ in range(n)) + data[start + n:]


def m_chunk_flip_no_crc(rng, data: bytes) -> bytes:
    """One bit flipped in a chunk's compressed data, its CRC set to 0 (not checked)."""
    pos = _pick_chunk(rng, data)
    if pos is None:
        return m_bitflip(rng, data)
    b = bytearray(data)
    struct.pack_into("<I", b, pos + 9 + 24, 0)
    _u, _c, _comp, start, n = _chunk_parts(data, pos)
    k = start + rng.randrange(n)
    b[k] ^= 1 << rng.randrange(8)
    return bytes(b)


def m_chunk_usize(rng, data: bytes) -> bytes:
    pos = _pick_chunk(rng, data)
    if pos is None:
        return m_record_length(rng, data)
    usize = _chunk_parts(data, pos)[0]
    b = bytearray(data)
    struct.pack_into("<Q", b, pos + 9 + 16, _u64_choice(rng, usize))
    return bytes(b)


_BOMB: dict[str, bytes] = {}


BOMB_MIB = 256
"""Size of the decompression bombs [MiB] (the brief run in the tests uses less)."""


def _bomb(comp: str) -> bytes:
    """BOMB_MIB of zeros, compressed (zstd about 8 KB, lz4 about 1 MB for 256 MiB)."""
    if comp not in _BOMB:
        size = BOMB_MIB << 20
        if comp == "zstd":
            import zstandard

            cobj = zstandard.ZstdCompressor(level=1).compressobj()
            block = bytes(1 << 20)
            _BOMB[comp] = b"".join([cobj.compress(block) for _ in range(size >> 20)]
                                   + [cobj.flush()])
        else:
            import lz4.frame

            _BOMB[comp] = lz4.frame.compress(bytes(size))
    return _BOMB[comp]


def m_chunk_bomb(rng, data: bytes) -> bytes:
    ch = [p for p, _n in _chunks(data) if _chunk_parts(data, p)[2] in ("zstd", "lz4")]
    if not ch:
        return m_chunk_usize(rng, data)
    pos = rng.choice(ch)
    usize, _crc, comp, _s, _n = _chunk_parts(data, pos)
    declared = rng.choice([usize, 1 << 30, 256 << 20, 0])
    return _rebuild_chunk(data, pos, b"", crc=0, usize=declared, blob=_bomb(comp))


def m_chunk_delete(rng, data: bytes) -> bytes:
    recs = _records(data)
    idx = [k for k, r in enumerate(recs) if r[1] == 0x06]
    if not idx:
        return m_delete(rng, data)
    k = rng.choice(idx)
    start = recs[k][0]
    end = start + 9 + recs[k][2]
    for pos, op, n in recs[k + 1:]:  # its message indexes go with it
        if op != 0x07:
            break
        end = pos + 9 + n
    return data[:start] + data[end:]


def m_chunk_inner(rng, data: bytes) -> bytes:
    """A record inside a chunk broken (length, opcode or bytes), re-compressed with a valid
    CRC: the damage reaches the inner walker and the decoders."""
    pos = _pick_chunk(rng, data)
    if pos is None:
        return m_record_length(rng, data)
    usize, _crc, comp, start, n = _chunk_parts(data, pos)
    inner = bytearray(_decompress(comp, data[start:start + n], usize))
    recs = []
    p = 0
    while p + 9 <= len(inner):
        op, length = _REC.unpack_from(inner, p)
        recs.append((p, op, length))
        p += 9 + length
    if not recs:
        return m_chunk_random(rng, data)
    at, _op, length = rng.choice(recs)
    how = rng.randrange(4)
    if how == 0:
        struct.pack_into("<Q", inner, at + 1, _u64_choice(rng, length))
    elif how == 1:
        inner[at] = rng.choice([0x00, 0x03, 0x04, 0x05, 0x06, 0xFF])
    elif how == 2 and length > 31:  # a byte of the message data (a CDR length, a JSON char)
        k = at + 9 + rng.randrange(22, length)
        inner[k] = rng.choice([0x00, 0xFF, 0x7F, inner[k] ^ 0x10])
    else:
        k = at + 9 + rng.randrange(0, max(length, 1))
        struct.pack_into("<I", inner, min(k, len(inner) - 4), rng.getrandbits(32))
    return _rebuild_chunk(data, pos, bytes(inner))


BYTE_MUTATORS: dict[str, Callable[[random.Random, bytes], bytes]] = {
    "bitflip": m_bitflip, "bytes": m_bytes, "truncate": m_truncate, "delete": m_delete,
    "duplicate": m_duplicate, "insert": m_insert, "record_length": m_record_length,
    "record_opcode": m_record_opcode, "chunk_random": m_chunk_random,
    "chunk_flip_no_crc": m_chunk_flip_no_crc, "chunk_usize": m_chunk_usize,
    "chunk_bomb": m_chunk_bomb, "chunk_delete": m_chunk_delete, "chunk_inner": m_chunk_inner,
}


# message mutators: a few messages of a raw log changed, the file written anew (valid MCAP)
def _json_mutation(rng, data: bytes) -> bytes:
    try:
        msg = json.loads(data)
    except (ValueError, RecursionError):
        return data[: len(data) // 2]
    how = rng.randrange(12)
    if how == 0:
        return b"\xef\xbb\xbf" + data
    if how == 1:
        return data.decode().encode("utf-16")
    if how == 2:
        return b"[" * 5000 + b"]" * 5000
    if how == 3:
        return data[: rng.randrange(len(data))]
    if isinstance(msg, dict):
        key = rng.choice(sorted(msg)) if msg else "x"
        if how == 4:
            msg[key] = rng.choice([1.5, None, "x", [], {}, [[1]], True])
        elif how == 5 and "name" in msg:
            msg["name"] = rng.choice([7, {"a": 1}, [1, 2, 3, 4], ["c1"] * 4, None])
        elif how == 6 and "position" in msg:
            msg["position"] = rng.choice([3.0, "abc", [1e308, -1e308], [None] * 4, [[1]] * 4])
        elif how == 7:
            stamp = msg.get("header", {}).get("stamp") if isinstance(msg.get("header"), dict) \
                else msg.get("timestamp")
            if isinstance(stamp, dict):
                stamp["sec"] = rng.choice([2**62, 2**70, -2**63, 1e300, "1", 2**31])
        elif how == 8:
            nest: Any = 1
            for _ in range(rng.choice([50, 3000])):
                nest = {"a": nest}
            msg[key] = nest
        elif how == 9 and "pose" in msg:
            msg["pose"] = rng.choice([None, [], {"position": 1}, {"position": {"x": "1"}}])
        else:
            msg = rng.choice([[], 1, None, "x", [msg]])
    try:
        return json.dumps(msg, allow_nan=True).encode()
    except (ValueError, RecursionError):
        return data


def _cdr_mutation(rng, data: bytes) -> bytes:
    b = bytearray(data)
    how = rng.randrange(5)
    if how == 0 and len(b) >= 12:  # stamp sec (after the 4-byte encapsulation header)
        struct.pack_into("<i", b, 4, rng.choice([2**31 - 1, -2**31, 0, 1]))
    elif how == 1 and len(b) >= 16:  # the frame_id length, or another u32 (a sequence length)
        at = 4 * rng.randrange(3, max(len(b) // 4, 4))
        struct.pack_into("<I", b, min(at, len(b) - 4),
                         rng.choice([0, 1, 2**31, 2**32 - 1, 1000, rng.getrandbits(32)]))
    elif how == 2:
        k = rng.randrange(len(b))
        b[k] ^= 1 << rng.randrange(8)
    elif how == 3:
        return bytes(b[: rng.randrange(len(b))])
    else:
        b[0:2] = rng.choice([b"\x00\x00", b"\x01\x00", b"\xff\xff"])
    return bytes(b)


def mutate_messages(rng, raw: RawLog) -> RawLog:
    """A copy of ``raw`` with 1 to 40 messages changed, or stamps made absurd."""
    msgs = list(raw.messages)
    enc = {c[0]: c[2] for c in raw.channels}
    for _ in range(rng.choice([1, 3, 40])):
        k = rng.randrange(len(msgs))
        ch, lt, data = msgs[k]
        if rng.random() < 0.15:
            lt = rng.choice([2**62, 2**64 - 1, 0])
        data = _json_mutation(rng, data) if enc[ch] == "json" else _cdr_mutation(rng, data)
        msgs[k] = (ch, lt, data)
    return RawLog(raw.schemas, raw.channels, msgs)


# -- TOML files --------------------------------------------------------------------------------
def mutate_toml(rng, text: str, what: str) -> str | bytes:
    how = rng.randrange(11)
    lines = text.splitlines()
    if how == 0:
        return m_bitflip(rng, b"\0" * 8 + text.encode())[8:]
    if how == 1:
        return "x = " + "[" * rng.choice([40, 500, 5000]) + "]" * rng.choice([0, 40, 500, 5000])
    if how == 2:
        return text + f"\nhuge = {'9' * rng.choice([19, 400, 5000])}\n"
    if how == 3:
        k = rng.randrange(len(lines)) if lines else 0
        if lines and "=" in lines[k]:
            key = lines[k].split("=")[0]
            lines[k] = key + "= " + rng.choice(['"x"', "[]", "{}", "1e400", "-0.0", "nan", "inf",
                                                f"{2**63}", "[[1, 2], [3]]", "true", "1979-05-27"])
        return "\n".join(lines)
    if how == 4 and what == "robot":
        head = text.split("[[cables]]")[0]
        return head + "".join(f'[[cables]]\nname = "c{k}"\n'
                              for k in range(rng.choice([300, 20000])))
    if how == 5:
        return text[: rng.randrange(len(text) + 1)]
    if how == 6:
        return text.encode("utf-16")
    if how == 7:
        return "a = {" * 300 + "}" * 300
    if how == 8:
        return b"\xef\xbb\xbf" + text.encode()
    if how == 9 and lines:
        k = rng.randrange(len(lines))
        return "\n".join(lines[:k] + [lines[k]] * 2 + lines[k + 1:])
    return "# " + "x" * rng.choice([100, (1 << 20) + 10]) + "\n" + text


# -- special paths -----------------------------------------------------------------------------
SPECIAL = ("fifo", "directory", "missing", "name_max", "path_max", "device", "empty",
           "symlink_loop", "parent_is_file")


def special_path(kind: str, directory: Path) -> Path:
    """A hostile input path in ``directory`` (the device is only looked at, never written)."""
    p = directory / f"special_{kind}"
    if kind == "fifo":
        with contextlib.suppress(FileExistsError):
            os.mkfifo(p)
    elif kind == "directory":
        p.mkdir(exist_ok=True)
    elif kind == "name_max":
        p = directory / ("n" * 300)
    elif kind == "path_max":
        p = directory / "/".join(["d" * 250] * 18)
    elif kind == "device":
        p = Path("/dev/null")
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "symlink_loop":
        if not p.is_symlink():
            p.symlink_to(p)
    elif kind == "parent_is_file":
        (directory / "afile").write_text("x")
        p = directory / "afile" / "x.toml"
    return p


# -- a mutant and its run ----------------------------------------------------------------------
@dataclass
class Mutant:
    """One input to try: ``kind`` log / robot / topics / path, made by ``mutator`` from
    ``base`` with ``seed``; ``path`` the file written (or the special path)."""

    seed: int
    kind: str
    mutator: str
    base: str
    path: Path
    robot: Path
    role: str = ""


MUTANT_KINDS = (("log_bytes", 0.55), ("log_messages", 0.2), ("robot", 0.1), ("topics", 0.08),
                ("path", 0.07))


def make_mutant(corpus: Corpus, seed: int, directory: Path, small_only: bool = False) -> Mutant:
    """The mutant of ``seed`` (deterministic), written into ``directory``."""
    rng = random.Random(seed)
    r = rng.random()
    acc = 0.0
    kind = MUTANT_KINDS[-1][0]
    for name, weight in MUTANT_KINDS:
        acc += weight
        if r < acc:
            kind = name
            break
    logs = sorted(n for n in corpus.logs if not small_only or n.startswith("small"))
    base = rng.choice(logs)
    robot = corpus.robots[corpus.log_robot[base]]
    out = directory / f"m{seed}"
    if kind == "log_bytes":
        mut = rng.choice(sorted(BYTE_MUTATORS))
        data = corpus.logs[base].read_bytes()
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            data = BYTE_MUTATORS[mut](rng, data) if len(data) > 16 else data
        path = out.with_suffix(".mcap")
        path.write_bytes(data)
        return Mutant(seed, "log", mut, base, path, robot)
    if kind == "log_messages":
        small = [n for n in logs if n in corpus.raws]
        base = rng.choice(small)
        raw = mutate_messages(rng, corpus.raws[base])
        layout = base.rsplit("_", 1)[1]
        path = write_raw(raw, out.with_suffix(".mcap"), layout)
        return Mutant(seed, "log", "messages", base, path, corpus.robots["thesis4_initial"])
    if kind in ("robot", "topics"):
        text = corpus.robot_texts["thesis4_initial"] if kind == "robot" else TOPIC_MAP
        mutated = mutate_toml(rng, text, kind)
        path = out.with_suffix(".toml")
        if isinstance(mutated, bytes):
            path.write_bytes(mutated)
        else:
            path.write_text(mutated, encoding="utf-8", errors="surrogatepass")
        small = [n for n in logs if n.startswith("small")] or logs
        base = rng.choice(small)
        return Mutant(seed, kind, "toml", base, path, corpus.robots[corpus.log_robot[base]])
    special = rng.choice(SPECIAL)
    role = rng.choice(["log", "robot", "topics"])
    return Mutant(seed, "path", special, base, special_path(special, directory), robot, role)


def run_mutant(m: Mutant, corpus: Corpus) -> None:
    """Feed ``m`` to the library (raises what the library raises)."""
    from cableid.io import read_run
    from cableid.io.info import describe_log
    from cableid.io.robotfile import load_robot
    from cableid.io.topics import load_topic_map

    if m.kind == "log":
        if m.seed % 5 == 0:
            describe_log(m.path, robot=m.robot)
        else:
            read_run(m.path, m.robot)
    elif m.kind == "robot":
        robot = load_robot(m.path)
        read_run(corpus.logs[m.base], robot)
    elif m.kind == "topics":
        read_run(corpus.logs[m.base], m.robot, topics=load_topic_map(m.path))
    else:
        if m.role == "log":
            read_run(m.path, m.robot)
        elif m.role == "robot":
            load_robot(m.path)
        else:
            load_topic_map(m.path)


@dataclass
class Finding:
    seed: int
    kind: str
    mutator: str
    base: str
    outcome: str  # crash / hang / blowup
    error: str
    where: str


@dataclass
class Summary:
    """Counts of a fuzzing run."""

    mutants: int = 0
    ok: int = 0
    clean_errors: int = 0
    crashes: int = 0
    hangs: int = 0
    blowups: int = 0
    seconds: float = 0.0
    by_mutator: Counter = field(default_factory=Counter)
    errors: Counter = field(default_factory=Counter)
    findings: list[Finding] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"mutants": self.mutants, "ok": self.ok, "clean_errors": self.clean_errors,
                "crashes": self.crashes, "hangs": self.hangs, "blowups": self.blowups,
                "seconds": round(self.seconds, 1), "by_mutator": dict(self.by_mutator),
                "errors": dict(self.errors.most_common(30)),
                "findings": [vars(f) for f in self.findings[:50]]}


def _alarm(_signum, _frame) -> None:
    raise Timeout()


def _where(err: BaseException) -> str:
    tb = traceback.extract_tb(err.__traceback__)
    own = [f for f in tb if "/cableid/" in f.filename]
    f = (own or tb)[-1] if (own or tb) else None
    return f"{Path(f.filename).name}:{f.lineno} {f.name}" if f else "?"


def fuzz(corpus: Corpus, seeds: range | list[int], directory: Path, *, timeout: float = 20.0,
         budget: float | None = None, small_only: bool = False,
         progress: Callable[[int, Summary], None] | None = None) -> Summary:
    """Run the mutants of ``seeds`` in this process; count outcomes.

    A mutant longer than ``timeout`` seconds is a hang; the run stops after ``budget``
    seconds (when given). Memory is bounded by the caller (``limit_memory``).
    """
    from cableid.errors import CableidError

    s = Summary()
    t_start = time.perf_counter()
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for seed in seeds:
            if budget is not None and time.perf_counter() - t_start > budget:
                break
            m = make_mutant(corpus, seed, directory, small_only)
            s.mutants += 1
            s.by_mutator[m.mutator] += 1
            outcome, error, where = "", "", ""
            signal.setitimer(signal.ITIMER_REAL, timeout)
            try:
                run_mutant(m, corpus)
                s.ok += 1
            except Timeout:
                outcome, error = "hang", f"over {timeout} s"
            except CableidError as err:
                s.clean_errors += 1
                s.errors[type(err).__name__] += 1
            except MemoryError as err:
                outcome, error, where = "blowup", "MemoryError", _where(err)
            except Exception as err:  # noqa: BLE001 - what the fuzzer is for
                outcome, error, where = "crash", f"{type(err).__name__}: {err}"[:300], _where(err)
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            if outcome:
                setattr(s, {"hang": "hangs", "blowup": "blowups", "crash": "crashes"}[outcome],
                        getattr(s, {"hang": "hangs", "blowup": "blowups",
                                    "crash": "crashes"}[outcome]) + 1)
                s.findings.append(Finding(seed, m.kind, m.mutator, m.base, outcome, error,
                                          where))
            if m.kind != "path" and m.path.exists() and m.path.is_file():
                m.path.unlink()
            if progress is not None:
                progress(seed, s)
    finally:
        signal.signal(signal.SIGALRM, old)
    s.seconds = time.perf_counter() - t_start
    return s


def limit_memory(max_bytes: int) -> None:
    """Cap this process's address space: an allocation past it is a MemoryError."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = max_bytes if hard == resource.RLIM_INFINITY else min(max_bytes, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))


def main(argv: list[str] | None = None) -> int:
    """``python tests/fuzzing.py DIR --seed S --count N [--budget SECONDS] [--small]``: run a
    campaign slice in this process and print its summary as JSON (used under a memory cap)."""
    import argparse

    global BOMB_MIB  # noqa: PLW0603 - one setting for the run
    ap = argparse.ArgumentParser()
    ap.add_argument("directory", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--budget", type=float, default=None)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--memory", type=float, default=3.0, help="address-space cap [GiB]")
    ap.add_argument("--small", action="store_true", help="small logs only (no bundled logs)")
    ap.add_argument("--bomb-mib", type=int, default=BOMB_MIB)
    a = ap.parse_args(argv)
    BOMB_MIB = a.bomb_mib
    corpus = Corpus.build(a.directory / "corpus", bundled=not a.small)
    _bomb("zstd")
    _bomb("lz4")
    limit_memory(int(a.memory * (1 << 30)))
    work = a.directory / "mutants"
    work.mkdir(parents=True, exist_ok=True)
    s = fuzz(corpus, range(a.seed, a.seed + a.count), work, timeout=a.timeout,
             budget=a.budget, small_only=a.small)
    sys.stdout.write(json.dumps(s.to_dict()) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    raise SystemExit(main())


__all__ = ["BYTE_MUTATORS", "Corpus", "Mutant", "Summary", "fuzz", "make_mutant",
           "run_mutant", "special_path", "write_raw"]
