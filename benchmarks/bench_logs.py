"""Log I/O benchmark: decoding speed and peak memory on a 10-minute 1 kHz log.

The log has cable state and command at 1 kHz and pose at 100 Hz (about 1.26 million
messages), written once per encoding by cableid's writer. Every reader runs in a fresh
subprocess so that its peak RSS (``ru_maxrss``) is its own:

- ``cableid`` — :func:`cableid.io.read_run` (whole pipeline: decode, name matching, cleaning);
- ``mcap+json`` — ``mcap``'s reader with ``json.loads`` per message (plain-library baseline);
- ``mcap_ros2`` — ``mcap``'s reader with ``mcap_ros2``'s decoder (plain-library baseline);
- ``rosbags`` — ``mcap``'s reader with rosbags' ``deserialize_cdr``.

Peak memory is the reader process's ``VmHWM``; "after imports" is the same before reading.

The baselines only decode (they build no arrays), which favours them.
Usage: ``python benchmarks/bench_logs.py [--minutes M]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _robot():
    from cableid.model.robot import Cable, Robot

    anchors = [[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]]
    cables = tuple(Cable(name=f"c{i + 1}", anchor=np.array(a), length_offset=0.0,
                         tension_min=50.0, tension_max=2000.0) for i, a in enumerate(anchors))
    return Robot(name="bench", dimension=2, mass=50.0, gravity=np.zeros(2), cables=cables)


def make_run(minutes: float):
    from cableid.io import Run

    rng = np.random.default_rng(0)
    robot = _robot()
    tc = np.arange(int(minutes * 60 * 1000)) * 1e-3
    tp = np.arange(int(minutes * 60 * 100)) * 1e-2 + 2e-4
    pose = np.c_[5 * np.sin(0.3 * tp), 4 * np.cos(0.2 * tp)] + rng.normal(0, 1e-3, (tp.size, 2))
    pc = np.c_[5 * np.sin(0.3 * tc), 4 * np.cos(0.2 * tc)]
    length = np.linalg.norm(robot.anchors[None] - pc[:, None], axis=2)
    return robot, Run(
        t0_ns=1_700_000_000_000_000_000, cable_names=robot.cable_names, dimension=2,
        pose_t=tp, pose=pose, cable_t=tc, length=length + rng.normal(0, 1e-4, length.shape),
        velocity=np.gradient(length, tc, axis=0), tension=500 + 50 * rng.random(length.shape),
        command_t=tc, command=500 + 50 * rng.random(length.shape))


def _vm(key: str) -> float:
    """``VmHWM`` (peak) or ``VmRSS`` of this process [MiB] (per process, unlike ru_maxrss)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return float(line.split()[1]) / 1024
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 1024


def measure(kind: str, path: str) -> dict:
    base = _vm("VmHWM")
    n = 0
    if kind == "cableid":
        from cableid.io import read_run

        robot = _robot()
        t = time.perf_counter()
        run = read_run(path, robot)
        dt = time.perf_counter() - t
        n = sum(s.messages for s in run.report.streams.values())
        numeric = sum(a.nbytes for a in (run.pose_t, run.pose, run.cable_t, run.length,
                                         run.velocity, run.tension, run.command_t, run.command)
                      if a is not None) / 2**20
    else:
        from mcap.reader import make_reader

        numeric = 0.0
        t = time.perf_counter()
        with open(path, "rb") as fh:
            if kind == "mcap+json":
                for _s, _c, m in make_reader(fh).iter_messages(log_time_order=True):
                    json.loads(m.data)
                    n += 1
            elif kind == "mcap_ros2":
                from mcap_ros2.decoder import DecoderFactory

                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                for _m in reader.iter_decoded_messages():
                    n += 1
            elif kind == "rosbags":
                from rosbags.typesys import Stores, get_typestore

                ts = get_typestore(Stores.ROS2_HUMBLE)
                for s, _c, m in make_reader(fh).iter_messages():
                    ts.deserialize_cdr(m.data, s.name)
                    n += 1
        dt = time.perf_counter() - t
    peak = _vm("VmHWM")
    return {"kind": kind, "messages": n, "seconds": dt, "rate": n / dt, "peak_mb": peak,
            "base_mb": base, "numeric_mb": numeric}


def _run_measure(kind: str, path: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--measure", kind, str(path)],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--measure", nargs=2, metavar=("KIND", "PATH"))
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure(*args.measure)))
        return 0
    from cableid.io import write_run

    robot, sim = make_run(40 / 60)  # a simulated run: 40 s at 1 kHz
    with tempfile.TemporaryDirectory() as tmp:
        for enc in ("ros2", "json"):
            best = np.inf
            for _ in range(3):
                t = time.perf_counter()
                write_run(Path(tmp) / "sim.mcap", sim, robot, encoding=enc)
                best = min(best, time.perf_counter() - t)
            n_sim = sim.pose_t.size + 2 * sim.cable_t.size
            print(f"write 40 s run ({n_sim:,} messages), {enc}: {best:.3f} s (best of 3)")
    robot, run = make_run(args.minutes)
    total = run.pose_t.size + run.cable_t.size + run.command_t.size
    print(f"log: {args.minutes:g} min, {total:,} messages (cables+command 1 kHz, pose 100 Hz)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for enc, kinds in (("ros2", ["cableid", "mcap_ros2", "rosbags"]),
                           ("json", ["cableid", "mcap+json"])):
            path = Path(tmp) / f"bench_{enc}.mcap"
            t = time.perf_counter()
            write_run(path, run, robot, encoding=enc)
            wdt = time.perf_counter() - t
            size = path.stat().st_size / 2**20
            print(f"{enc}: written in {wdt:.2f} s ({total / wdt:,.0f} msg/s), {size:.1f} MiB",
                  flush=True)
            for kind in kinds:
                r = _run_measure(kind, path)
                rows.append((enc, r))
                print(f"  {kind:10s} {r['messages']:>9,} msgs {r['seconds']:7.2f} s "
                      f"{r['rate']:>10,.0f} msg/s  peak RSS {r['peak_mb']:6.0f} MiB "
                      f"(after imports {r['base_mb']:.0f}; arrays {r['numeric_mb']:.0f})",
                      flush=True)
    print("\n| encoding | reader | messages/s | time [s] | peak RSS [MiB] | speed-up |")
    print("|---|---|---|---|---|---|")
    for enc in ("ros2", "json"):
        mine = [r for e, r in rows if e == enc and r["kind"] == "cableid"][0]
        for e, r in rows:
            if e == enc:
                print(f"| {enc} | {r['kind']} | {r['rate']:,.0f} | {r['seconds']:.2f} | "
                      f"{r['peak_mb']:.0f} | {mine['rate'] / r['rate']:.1f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
