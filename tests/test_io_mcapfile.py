"""The record walker: message-index fast path agrees with walking, lying indexes are caught,
broken chunks end the walk; the summary statistics read from the end of a file."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_robot
from io_helpers import make_run, write_mcap_ros2

from cableid.errors import InputFileNotFoundError, NotMcapError
from cableid.io import log_duration, write_run
from cableid.io.mcapfile import (
    WalkResult,
    _indexed_positions,
    _message_indexes,
    read_statistics,
    walk,
    walk_records,
)

ROBOT4 = make_robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])


def _first_chunk(path):
    """(decompressed records, indexed offsets) of the first chunk of a file."""
    import zstandard

    from cableid.io.mcapfile import _REC, OP_CHUNK, _chunk_head

    data = path.read_bytes()
    pos = 8
    while True:
        op, length = _REC.unpack_from(data, pos)
        if op == OP_CHUNK:
            usize, comp, start, n = _chunk_head(data, pos + 9)
            raw = data[start:start + n]
            records = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
            return records, _message_indexes(data, pos + 9 + length, len(data))[0]
        pos += 9 + length


def test_index_fast_path_equals_walk(tmp_path):
    for path in (write_run(tmp_path / "a.mcap", make_run()),
                 write_mcap_ros2(tmp_path / "b.mcap", make_run())):  # channels inside chunks
        records, indexed = _first_chunk(path)
        assert indexed is not None
        arr = np.frombuffer(records, dtype=np.uint8)
        fast_res, slow_res = WalkResult(), WalkResult()
        fast = _indexed_positions(arr, indexed, fast_res)
        slow, _stop, reason = walk_records(records, 0, len(records), slow_res, in_chunk=True)
        assert reason == ""
        np.testing.assert_array_equal(fast, slow)
        assert fast_res.channels == slow_res.channels


def test_lying_index_is_rejected(tmp_path):
    records, indexed = _first_chunk(write_run(tmp_path / "a.mcap", make_run()))
    arr = np.frombuffer(records, dtype=np.uint8)
    assert _indexed_positions(arr, indexed + 1, WalkResult()) is None  # not message records
    assert _indexed_positions(arr, np.r_[indexed, len(records) + 10], WalkResult()) is None
    # an index that leaves messages out: the gaps are walked, so nothing is lost
    some = np.sort(indexed)[::2]
    got = _indexed_positions(arr, some, WalkResult())
    np.testing.assert_array_equal(got, np.sort(indexed))


def test_walk_counts_every_message(tmp_path):
    run = make_run(n_cable=3000, n_pose=300)
    path = write_run(tmp_path / "c.mcap", run)
    counts: dict[int, int] = {}

    def on_batch(batch):
        for c in batch.channel.tolist():
            counts[c] = counts.get(c, 0) + 1

    res = walk(path, on_batch)
    assert res.footer and res.chunks >= 1 and res.profile == "ros2"
    by_topic = {res.channels[c].topic: n for c, n in counts.items()}
    assert by_topic == {"/platform/pose": 300, "/cables/state": 3000, "/cables/command": 3000}


# -- the summary, read from the end of the file ----------------------------------------------
def _library_statistics(path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return make_reader(fh).get_summary().statistics


def _same_statistics(ours, theirs) -> None:
    assert ours is not None
    for name in ("message_count", "schema_count", "channel_count", "attachment_count",
                 "metadata_count", "chunk_count", "message_start_time", "message_end_time",
                 "channel_message_counts"):
        assert getattr(ours, name) == getattr(theirs, name), name


@pytest.mark.parametrize("writer", ["cableid", "mcap_ros2", "json_offsets", "json_no_offsets",
                                    "unchunked"])
def test_statistics_agree_with_the_mcap_library(tmp_path, writer):
    run = make_run(n_cable=800, n_pose=80)
    path = tmp_path / f"{writer}.mcap"
    if writer == "cableid":
        write_run(path, run, ROBOT4)
    elif writer == "mcap_ros2":
        write_mcap_ros2(path, run, chunk_size=4096)
    else:
        _write_json_with(path, run, summary_offsets=writer == "json_offsets",
                         chunked=writer != "unchunked")
    _same_statistics(read_statistics(path), _library_statistics(path))
    # pose from 0.3 ms to 490.3 ms, cables from 0 to 799 ms
    assert log_duration(path) == pytest.approx(run.duration, abs=1e-9)


def _write_json_with(path, run, *, summary_offsets: bool, chunked: bool):
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh, use_summary_offsets=summary_offsets, use_chunking=chunked)
        w.start()
        sid = w.register_schema("cableid.JointState", "jsonschema", b"{}")
        cid = w.register_channel("/cables/state", "json", sid)
        pid = w.register_channel("/platform/pose", "json", sid)
        for ns in (run.t0_ns + np.rint(run.cable_t * 1e9).astype(np.int64)).tolist():
            w.add_message(cid, log_time=ns, data=b"{}", publish_time=ns)
        for ns in (run.t0_ns + np.rint(run.pose_t * 1e9).astype(np.int64)).tolist():
            w.add_message(pid, log_time=ns, data=b"{}", publish_time=ns)
        w.finish()


def test_no_summary_gives_none(tmp_path):
    data = write_run(tmp_path / "a.mcap", make_run(), ROBOT4).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 5])  # the end magic cut off
    assert read_statistics(cut) is None and log_duration(cut) is None
    cut.write_bytes(data[:20])
    assert log_duration(cut) is None
    from mcap.writer import Writer

    with open(tmp_path / "bare.mcap", "wb") as fh:  # a writer that writes no statistics
        w = Writer(fh, use_statistics=False, use_summary_offsets=False)
        w.start()
        w.finish()
    assert read_statistics(tmp_path / "bare.mcap") is None


def test_log_duration_of_bad_files(tmp_path):
    with pytest.raises(InputFileNotFoundError, match="log not found"):
        log_duration(tmp_path / "nope.mcap")
    with pytest.raises(InputFileNotFoundError, match="directory"):
        log_duration(tmp_path)
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(NotMcapError, match="empty"):
        log_duration(tmp_path / "empty.mcap")
    (tmp_path / "notes.mcap").write_text("not a log, but long enough to have a footer " * 3)
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        log_duration(tmp_path / "notes.mcap")


def test_broken_chunk_costs_only_its_own_messages(tmp_path):
    path = write_run(tmp_path / "b.mcap", make_run(n_cable=20000, n_pose=2000), ROBOT4)
    whole = walk(path, lambda batch: None)
    data = bytearray(path.read_bytes())
    from cableid.io.mcapfile import _REC, OP_CHUNK, _chunk_head

    pos, chunks = 8, []
    while len(chunks) < 2:
        op, length = _REC.unpack_from(data, pos)
        if op == OP_CHUNK:
            chunks.append(pos)
        pos += 9 + length
    _usize, _comp, start, n = _chunk_head(data, chunks[1] + 9)
    data[start:start + n] = bytes(n)  # the second chunk's zstd frame zeroed
    path.write_bytes(bytes(data))
    res = walk(path, lambda batch: None)
    assert not res.truncated and res.footer
    assert res.chunks_damaged == 1 and res.chunks == whole.chunks - 1
    assert "cannot be decompressed" in res.damage[0] and f"byte {chunks[1]}" in res.damage[0]
    assert res.messages + res.messages_lost == whole.messages
    assert 0 < res.messages_lost < whole.messages / 2
