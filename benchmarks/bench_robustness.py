"""One damaged chunk out of N costs at most that chunk's samples (issue 15).

Each bundled log is re-written with the ``mcap`` library in 64 KB zstd chunks (N of 12 to 35
per log). Then, for every chunk k and three kinds of damage --

- ``random``: the chunk's compressed bytes replaced by random bytes,
- ``crc``: one bit of a value flipped inside the chunk (re-compressed, the old CRC kept: the
  damage is plausible-looking, only the CRC tells),
- ``length``: one record's length inside the chunk set to 2**40 (re-compressed with a valid
  CRC: the inner walker meets it),

-- the damaged file is read with ``cableid.io.read_run`` and compared with the intact one:
per stream, the samples lost must be at most the messages chunk k held on that stream, and
every sample returned must equal the intact one at its stamp (nothing invented).

    python benchmarks/bench_robustness.py
"""

from __future__ import annotations

import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from fuzzing import (  # noqa: E402
    BUNDLED,
    _chunk_parts,
    _chunks,
    _decompress,
    _rebuild_chunk,
    read_raw,
    write_raw,
)

from cableid.io import read_run  # noqa: E402

CHUNK = 64 * 1024


def _inner(data: bytes, pos: int) -> bytes:
    usize, _crc, comp, start, n = _chunk_parts(data, pos)
    return _decompress(comp, data[start:start + n], usize)


def _held(inner: bytes, topic_of: dict[int, str]) -> dict[str, int]:
    out: dict[str, int] = {}
    p = 0
    while p + 9 <= len(inner):
        op, length = struct.unpack_from("<BQ", inner, p)
        if op == 0x05:
            (ch,) = struct.unpack_from("<H", inner, p + 9)
            out[topic_of[ch]] = out.get(topic_of[ch], 0) + 1
        p += 9 + length
    return out


def _damage(kind: str, data: bytes, pos: int, rng: np.random.Generator) -> bytes:
    usize, crc, _comp, start, n = _chunk_parts(data, pos)
    if kind == "random":
        return data[:start] + rng.bytes(n) + data[start + n:]
    inner = bytearray(_inner(data, pos))
    if kind == "crc":
        k = int(rng.integers(len(inner) // 4, len(inner)))
        inner[k] ^= 0x08
        return _rebuild_chunk(data, pos, bytes(inner), crc=crc)
    recs = []
    p = 0
    while p + 9 <= len(inner):
        op, length = struct.unpack_from("<BQ", inner, p)
        if op == 0x05:
            recs.append(p)
        p += 9 + length
    at = recs[int(rng.integers(len(recs)))]
    struct.pack_into("<Q", inner, at + 1, 2**40)
    return _rebuild_chunk(data, pos, bytes(inner))


def _streams(run) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    def ns(t: np.ndarray) -> np.ndarray:  # epoch ns as int64 (float64 would round to 256 ns)
        return int(run.t0_ns) + np.rint(t * 1e9).astype(np.int64)

    out = {"/platform/pose": (ns(run.pose_t), run.pose),
           "/cables/state": (ns(run.cable_t), run.length)}
    if run.command is not None:
        out["/cables/command"] = (ns(run.command_t), run.command)
    return out


def main() -> int:
    rng = np.random.default_rng(15)
    rows = []
    worst_excess = 0
    invented = 0
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        for name, (robot, enc) in BUNDLED.items():
            raw = read_raw(REPO / "data" / "logs" / f"{name}.mcap")
            path = write_raw(raw, Path(d) / f"{name}.mcap", "zstd", CHUNK)
            topic_of = {c[0]: c[1] for c in read_raw(path).channels}  # the written ids
            data = path.read_bytes()
            robot_path = REPO / "data" / "robots" / f"{robot}.toml"
            intact = _streams(read_run(path, robot_path))
            chunks = [p for p, _n in _chunks(data)]
            total = sum(s[0].size for s in intact.values())
            for kind in ("random", "crc", "length"):
                lost_frac = []
                excess = 0
                for pos in chunks:
                    held = _held(_inner(data, pos), topic_of)
                    bad = Path(d) / "bad.mcap"
                    bad.write_bytes(_damage(kind, data, pos, rng))
                    got = _streams(read_run(bad, robot_path))
                    lost = 0
                    for topic, (stamp, values) in intact.items():
                        g_stamp, g_values = got.get(topic, (np.empty(0), None))
                        miss = stamp.size - g_stamp.size
                        lost += miss
                        excess = max(excess, miss - held.get(topic, 0))
                        idx = np.searchsorted(stamp, g_stamp)
                        ok = (idx < stamp.size) & (stamp[np.minimum(idx, stamp.size - 1)]
                                                   == g_stamp)
                        if not ok.all() or (g_values is not None and not np.allclose(
                                g_values, values[idx], rtol=0, atol=1e-12, equal_nan=True)):
                            invented += 1
                    lost_frac.append(lost / max(sum(held.values()), 1))
                worst_excess = max(worst_excess, excess)
                rows.append((name, enc, len(chunks), kind, total, max(lost_frac),
                             float(np.mean(lost_frac)), excess))
    print(f"{'log':26s} {'enc':4s} {'N':>3s} {'damage':7s} {'samples':>8s} "
          f"{'worst lost/held':>15s} {'mean':>6s} {'excess':>6s}")
    for name, enc, n, kind, total, worst, mean, excess in rows:
        print(f"{name:26s} {enc:4s} {n:3d} {kind:7s} {total:8d} {worst:15.3f} {mean:6.3f} "
              f"{excess:6d}")
    print(f"one damaged chunk out of N: samples lost beyond that chunk's own: {worst_excess}; "
          f"reads returning a sample that differs from the intact file: {invented} "
          f"({time.perf_counter() - t_all:.0f} s)")
    return 0 if worst_excess == 0 and invented == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
