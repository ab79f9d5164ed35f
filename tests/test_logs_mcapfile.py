"""The record walker: message-index fast path agrees with walking, and lying indexes are caught."""

from __future__ import annotations

import numpy as np
from test_logs_helpers import make_run, write_mcap_ros2

from cableid.io import write_run
from cableid.io.mcapfile import (
    WalkResult,
    _indexed_positions,
    _message_indexes,
    walk,
    walk_records,
)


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
            return records, _message_indexes(data, pos + 9 + length, len(data))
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
