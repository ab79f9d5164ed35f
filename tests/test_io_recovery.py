"""Recovery chunk by chunk, bounded allocations and damaged messages (issue 15).

Logs are written by the ``mcap`` library (tests/fuzzing.py ``write_raw``) with small chunks,
so that one damaged chunk is a small part of the file; what the reader returns is compared
with what the chunk held (counted with the ``mcap`` library on the intact file).
"""

from __future__ import annotations

import json
import struct
import time
import zlib

import numpy as np
import pytest
from fuzzing import (
    _chunk_parts,
    _chunks,
    _compress,
    _decompress,
    _rebuild_chunk,
    small_raw,
    write_raw,
)

from cableid.errors import LogError
from cableid.io import read_run
from cableid.io.mcapfile import MAX_CHUNK_BYTES, walk

ROBOT = "data/robots/thesis4_initial.toml"


@pytest.fixture(scope="module")
def raws():
    return {enc: small_raw(enc) for enc in ("cdr", "json")}


def _chunk_messages(data: bytes, pos: int) -> int:
    """Messages in the chunk at ``pos`` (its records walked)."""
    usize, _crc, comp, start, n = _chunk_parts(data, pos)
    inner = _decompress(comp, data[start:start + n], usize)
    count, p = 0, 0
    while p + 9 <= len(inner):
        op, length = struct.unpack_from("<BQ", inner, p)
        count += op == 0x05
        p += 9 + length
    return count


def _write(tmp_path, raws, enc="cdr", layout="zstd", **kw):
    path = write_raw(raws[enc], tmp_path / f"{enc}_{layout}.mcap", layout, **kw)
    return path, path.read_bytes()


def _walk(path):
    return walk(path, lambda batch: None)


@pytest.mark.parametrize("layout", ["zstd", "lz4", "none"])
def test_crc_mismatch_costs_only_that_chunk(tmp_path, raws, layout):
    path, data = _write(tmp_path, raws, layout=layout)
    whole = _walk(path)
    chunks = _chunks(data)
    assert len(chunks) >= 5
    pos = chunks[2][0]
    usize, crc, comp, start, n = _chunk_parts(data, pos)
    inner = bytearray(_decompress(comp, data[start:start + n], usize))
    inner[len(inner) // 2] ^= 0x04  # a flipped bit in a value: plausible, caught by the CRC
    assert crc == zlib.crc32(_decompress(comp, data[start:start + n], usize)) != 0
    path.write_bytes(_rebuild_chunk(data, pos, bytes(inner), crc=crc))
    res = _walk(path)
    held = _chunk_messages(data, pos)
    assert res.chunks_damaged == 1 and "CRC" in res.damage[0]
    assert res.messages == whole.messages - held
    assert res.messages_lost == held and not res.truncated and res.footer


def test_random_bytes_in_the_first_chunk_lose_only_it(tmp_path, raws):
    path, data = _write(tmp_path, raws, enc="json")
    pos = _chunks(data)[0][0]
    _u, _c, _comp, start, n = _chunk_parts(data, pos)
    rng = np.random.default_rng(1)
    path.write_bytes(data[:start] + rng.bytes(n) + data[start + n:])
    run = read_run(path, ROBOT)
    intact = read_run(write_raw(raws["json"], tmp_path / "ok.mcap", "zstd"), ROBOT)
    held = _chunk_messages(data, pos)
    lost = (intact.pose_t.size - run.pose_t.size) + (intact.cable_t.size - run.cable_t.size)
    assert 0 < lost <= held
    assert run.report.chunks_skipped == 1 and run.report.messages_lost == held
    d = run.report.to_dict()
    assert d["chunks_skipped"] == 1 and d["messages_lost"] == held
    assert any("damaged chunk(s) skipped" in line for line in run.report.lines())


def test_record_length_2_40_inside_a_chunk_costs_at_most_that_chunk(tmp_path, raws):
    path, data = _write(tmp_path, raws)
    whole = _walk(path)
    pos = _chunks(data)[0][0]
    usize, _crc, comp, start, n = _chunk_parts(data, pos)
    inner = bytearray(_decompress(comp, data[start:start + n], usize))
    p, msgs = 0, []
    while p + 9 <= len(inner):
        op, length = struct.unpack_from("<BQ", inner, p)
        if op == 0x05:
            msgs.append(p)
        p += 9 + length
    struct.pack_into("<Q", inner, msgs[3] + 1, 2**40)  # the 4th message's length
    path.write_bytes(_rebuild_chunk(data, pos, bytes(inner)))  # valid CRC: the walker sees it
    res = _walk(path)
    assert res.chunks_damaged == 1 and "broken record" in res.damage[0]
    # the message index after the chunk finds the messages beyond the broken one
    assert res.messages == whole.messages - 1 and res.messages_lost == 1


@pytest.mark.parametrize("indexed", [True, False])
def test_chunk_record_length_damaged_resyncs(tmp_path, raws, indexed):
    path, data = _write(tmp_path, raws, indexed=indexed)
    whole = _walk(path)
    chunks = _chunks(data)
    pos = chunks[1][0]
    b = bytearray(data)
    struct.pack_into("<Q", b, pos + 1, 2**40)
    path.write_bytes(bytes(b))
    res = _walk(path)
    held = _chunk_messages(data, pos)
    assert res.chunks_damaged == 1 and res.bytes_skipped > 0
    assert whole.messages - held <= res.messages <= whole.messages
    assert len(res.chunk_starts) == len(chunks)


def test_deleted_chunk_is_found_missing(tmp_path, raws):
    from fuzzing import m_chunk_delete

    path, data = _write(tmp_path, raws)
    whole = _walk(path)

    class _First:
        @staticmethod
        def choice(seq):
            return seq[1]

    path.write_bytes(m_chunk_delete(_First(), data))
    res = _walk(path)
    assert res.chunks_missing == 1
    assert res.messages_missing == whole.messages - res.messages > 0
    run = read_run(path, ROBOT)
    assert run.report.chunks_missing == 1 and run.report.damaged
    assert any("summary lists 1 chunk(s)" in line for line in run.report.lines())


@pytest.mark.parametrize("declared", [None, 1 << 30, 300 << 20])
def test_decompression_bomb_is_refused_fast(tmp_path, raws, declared):
    import zstandard

    path, data = _write(tmp_path, raws)
    whole = _walk(path)
    cobj = zstandard.ZstdCompressor(level=1).compressobj()
    blob = b"".join([cobj.compress(bytes(1 << 20)) for _ in range(1024)] + [cobj.flush()])
    assert len(blob) < 64 * 1024  # 1 GiB of zeros in a few tens of KB
    pos = _chunks(data)[2][0]
    path.write_bytes(_rebuild_chunk(data, pos, b"", crc=0, usize=declared or len(data),
                                    blob=blob))
    t = time.perf_counter()
    res = _walk(path)
    assert time.perf_counter() - t < 5.0
    assert res.chunks_damaged == 1
    assert res.messages == whole.messages - _chunk_messages(data, pos)
    assert MAX_CHUNK_BYTES < 1 << 30


def test_unsupported_compression_is_still_an_error(tmp_path, raws):
    path, data = _write(tmp_path, raws)
    pos = _chunks(data)[0][0]
    usize, _crc, _comp, start, n = _chunk_parts(data, pos)
    body = pos + 9
    rec = data[body:body + 28] + struct.pack("<I", 3) + b"bz2" + struct.pack("<Q", n) \
        + data[start:start + n]
    _op, length = struct.unpack_from("<BQ", data, pos)
    path.write_bytes(data[:pos] + struct.pack("<BQ", 6, len(rec)) + rec
                     + data[body + length:])
    with pytest.raises(LogError, match="unsupported chunk compression 'bz2'"):
        read_run(path, ROBOT)


def _json_log(tmp_path, raws, mutate):
    raw = raws["json"]
    cable = next(c[0] for c in raw.channels if c[1] == "/cables/state")
    msgs = list(raw.messages)
    k = [i for i, m in enumerate(msgs) if m[0] == cable][7]
    ch, lt, payload = msgs[k]
    msgs[k] = (ch, lt, mutate(payload))
    raw2 = type(raw)(raw.schemas, raw.channels, msgs)
    return write_raw(raw2, tmp_path / "j.mcap", "zstd")


def _set(key, value):
    def f(payload: bytes) -> bytes:
        m = json.loads(payload)
        m[key] = value
        return json.dumps(m).encode()
    return f


def _deep(payload: bytes) -> bytes:
    return b"[" * 5000 + b"]" * 5000


def _sec(payload: bytes) -> bytes:
    m = json.loads(payload)
    m["header"]["stamp"]["sec"] = 2**70
    return json.dumps(m).encode()


@pytest.mark.parametrize("mutate", [
    lambda p: b"\xef\xbb\xbf" + p,
    lambda p: p.decode().encode("utf-16"),
    _set("position", 3.0), _set("position", [[1.0]] * 4), _set("name", 7),
    _set("name", [1, 2, 3, 4]), _set("name", {"a": 1}), _set("velocity", True), _deep, _sec,
], ids=["bom", "utf16", "position_number", "position_nested", "name_number", "name_ints",
        "name_object", "velocity_bool", "deep", "sec_2_70"])
def test_one_damaged_json_message_costs_one_sample(tmp_path, raws, mutate):
    run = read_run(_json_log(tmp_path, raws, mutate), ROBOT)
    rep = run.report.streams["cable_state"]
    assert run.cable_t.size == rep.messages - 1
    assert rep.undecodable + rep.stamp_outliers + rep.nonfinite == 1
    assert run.report.damaged and run.report.lines()


def test_cdr_frame_id_length_damaged_costs_one_sample(tmp_path, raws):
    raw = raws["cdr"]
    cable = next(c[0] for c in raw.channels if c[1] == "/cables/state")
    msgs = list(raw.messages)
    k = [i for i, m in enumerate(msgs) if m[0] == cable][5]
    ch, lt, payload = msgs[k]
    b = bytearray(payload)
    struct.pack_into("<I", b, 12, 2**31)  # header.frame_id length
    msgs[k] = (ch, lt, bytes(b))
    path = write_raw(type(raw)(raw.schemas, raw.channels, msgs), tmp_path / "c.mcap", "lz4")
    run = read_run(path, ROBOT)
    assert run.report.streams["cable_state"].undecodable == 1
    assert run.cable_t.size == run.report.streams["cable_state"].messages - 1


def test_every_cable_state_message_broken_is_still_an_error(tmp_path, raws):
    raw = raws["json"]
    cable = next(c[0] for c in raw.channels if c[1] == "/cables/state")
    msgs = [(c, lt, b"{not json" if c == cable else p) for c, lt, p in raw.messages]
    path = write_raw(type(raw)(raw.schemas, raw.channels, msgs), tmp_path / "b.mcap", "zstd")
    with pytest.raises(LogError, match="/cables/state.*not valid JSON"):
        read_run(path, ROBOT)


def test_compress_helper_round_trips():
    for comp in ("zstd", "lz4", ""):
        raw = bytes(range(256)) * 10
        assert _decompress(comp, _compress(comp, raw), len(raw)) == raw
