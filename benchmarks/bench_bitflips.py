"""Single-bit flips in chunks without a CRC: caught, harmless, or a silent wrong calibration?
(issue 15: "damage that leaves plausible-looking values is caught by the robust fit's outlier
rejection or the residual checks").

A bundled log is re-written with the ``mcap`` library in 64 KB zstd chunks. Each trial picks
a chunk and one bit of its decompressed bytes (uniformly: record headers, stamps, names and
values alike), flips it and re-compresses the chunk with CRC 0 (a writer that computes none, so
the reader cannot tell). The damaged file is read and identified (``--method auto``) and the
calibration compared with the intact file's, parameter by parameter (anchors, length offsets),
in units of the intact calibration's std. Outcomes:

- ``same read``: the flip changed no value the run uses (a bit of another topic's message, a
  mantissa bit below the float's use, a frame id ...);
- ``refused``: a clean ``CableidError`` (one line from the CLI);
- ``within std``: the calibration moved by at most its std (outlier rejection or the bulk of
  the data absorbed the damaged value);
- ``beyond std, warned``: moved by more than its std, and the result says something is wrong
  (damage report, absurd samples left out, not converged);
- ``beyond std, silent``: moved by more than its std without any warning: the figure.

With ``--only-changed`` the flips that leave every used value as it was are not counted:
trials go on until ``--flips`` flips changed what the run holds (at most 20 times as many
attempts).

    python benchmarks/bench_bitflips.py [--flips 200] [--log thesis3_excitation] [--only-changed]
"""

from __future__ import annotations

import argparse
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

from cableid.errors import CableidError  # noqa: E402
from cableid.identification import identify  # noqa: E402
from cableid.io import read_run  # noqa: E402

CHUNK = 64 * 1024


def _params(res) -> tuple[np.ndarray, np.ndarray]:
    rob = res.robot
    value = np.concatenate([rob.anchors.ravel(), [c.length_offset for c in rob.cables]])
    std = np.concatenate([np.ravel([c.anchor_std for c in rob.cables]),
                          [c.length_offset_std for c in rob.cables]])
    return value, std


def _same_read(a, b) -> bool:
    def eq(x, y) -> bool:
        if x is None or y is None:
            return x is None and y is None
        return x.shape == y.shape and bool(np.array_equal(x, y, equal_nan=True))

    return all(eq(getattr(a, k), getattr(b, k)) for k in (
        "pose_t", "pose", "cable_t", "length", "velocity", "tension", "command_t", "command"))


def _warned(res, intact) -> str:
    t = res.robot.identification
    why = []
    if res.damage is not None and res.damage.damaged:
        why.append("damage report")
    if t.get("absurd_samples_left_out"):
        why.append("absurd samples")
    if not res.success:
        why.append("not converged")
    if t.get("camera_glitches_rejected", 0) > intact.robot.identification.get(
            "camera_glitches_rejected", 0):
        why.append("more glitches rejected")
    return ", ".join(why)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flips", type=int, default=200)
    ap.add_argument("--log", default="thesis3_excitation", choices=sorted(BUNDLED))
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--only-changed", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    robot_name, enc = BUNDLED[args.log]
    robot = REPO / "data" / "robots" / f"{robot_name}.toml"
    counts = {k: 0 for k in ("same read", "refused", "within std", "beyond std, warned",
                             "beyond std, silent")}
    silent: list[str] = []
    worst_within = 0.0
    warned_within = 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        raw = read_raw(REPO / "data" / "logs" / f"{args.log}.mcap")
        path = write_raw(raw, Path(d) / "intact.mcap", "zstd", CHUNK)
        data = path.read_bytes()
        intact_run = read_run(path, robot)
        intact = identify(intact_run, robot)
        ref, std = _params(intact)
        chunks = [p for p, _n in _chunks(data)]
        bad = Path(d) / "bad.mcap"
        trial = attempts = 0
        while trial < args.flips and attempts < 20 * args.flips:
            attempts += 1
            trial += 1
            pos = chunks[int(rng.integers(len(chunks)))]
            usize, _crc, comp, start, n = _chunk_parts(data, pos)
            inner = bytearray(_decompress(comp, data[start:start + n], usize))
            k = int(rng.integers(len(inner)))
            bit = int(rng.integers(8))
            inner[k] ^= 1 << bit
            bad.write_bytes(_rebuild_chunk(data, pos, bytes(inner), crc=0))
            try:
                run = read_run(bad, robot)
                if _same_read(run, intact_run):
                    if args.only_changed:
                        trial -= 1
                    else:
                        counts["same read"] += 1
                    continue
                res = identify(run, robot)
            except CableidError:
                counts["refused"] += 1
                continue
            value, _ = _params(res)
            z = float(np.max(np.abs(value - ref) / std))
            why = _warned(res, intact)
            if z <= 1.0:
                counts["within std"] += 1
                warned_within += bool(why)
                worst_within = max(worst_within, z)
                continue
            if why:
                counts["beyond std, warned"] += 1
            else:
                counts["beyond std, silent"] += 1
                silent.append(f"trial {trial}: chunk at {pos}, byte {k} bit {bit}: "
                              f"{z:.2f} std")
    which = (f" that changed a used value (of {attempts} flips)" if args.only_changed else "")
    print(f"{args.log} ({enc}), {len(chunks)} chunks of 64 KB, {trial} single-bit flips "
          f"in chunks with CRC 0{which} (seed {args.seed}):")
    for k, v in counts.items():
        print(f"  {k:20s} {v:4d}")
    print(f"  largest move within std: {worst_within:.2f} std ({warned_within} of them with a "
          "warning)")
    for line in silent:
        print(f"  silent: {line}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
