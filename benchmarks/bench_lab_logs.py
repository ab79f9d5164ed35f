"""A lab's bag: ``cableid identify`` on a 10-minute rosbag2 directory vs decoding it with the
mcap library and ``mcap_ros2``.

The bag is what a lab records (written by rosbags' ``Writer`` in mcap storage, split into four
files, from the simulator's truth of ``data/robots/lab4_vertical_actual.toml``):

- ``/vicon/platform/platform``: ``geometry_msgs/msg/TransformStamped`` at 100 Hz in a Z-up
  motion-capture frame (the robot moves in the mocap's x-z plane);
- ``/tf``: ``tf2_msgs/msg/TFMessage`` at 100 Hz (the platform and a camera);
- ``/joint_states``: ``sensor_msgs/msg/JointState`` at 1 kHz, the four winches' drum angles
  [rad] and rates, and two joints that are not cables;
- ``/effort_controller/commands``: ``std_msgs/msg/Float64MultiArray`` at 1 kHz (commanded
  tensions in another order than the robot file's);
- ``/load_cells``: ``std_msgs/msg/Float32MultiArray`` at 1 kHz (measured tensions).

Each measurement runs in a fresh process (wall time, imports included for the command):

- ``cableid identify``: the whole command line (read, identify anchors, offsets and friction,
  write the calibrated file);
- ``read_run``: :func:`cableid.io.read_run` alone;
- ``mcap_ros2``: the mcap library's reader with ``mcap_ros2``'s decoder over every file
  (decoding only, no arrays built);
- ``rosbags``: rosbags' ``AnyReader`` with its ``deserialize_cdr`` (decoding only).

The bag is cached in ``out/bench_cache`` (writing it takes a few minutes).
Usage: ``python benchmarks/bench_lab_logs.py [--minutes M] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # bag_helpers: the third-party bag writer

DRUM = 0.03  # m: encoders report drum angles [rad], growing while the cable is reeled in
ROT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # robot = ROT @ mocap
ORDER = [2, 0, 3, 1]  # command array order (indices into the robot's cables)


def topic_map(names: tuple[str, ...]) -> str:
    order = ", ".join(f'"{names[i]}"' for i in ORDER)
    cables = "\n".join(f'{c} = "{c}_joint"' for c in names)
    return f'''[topics]
pose = "/vicon/platform/platform"
cable_state = "/joint_states"
command = "/effort_controller/commands"
tension = "/load_cells"

[cables]
{cables}

[arrays]
command = [{order}]

[units]
length_scale = {-DRUM}

[pose]
rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
latency = "estimate"
'''


def build(minutes: float, out: Path) -> Path:
    """Write the lab bag (cached by its parameters)."""
    from bag_helpers import array_topic, joint_topic, pose_topic, write_bag

    from cableid.io import load_robot
    from cableid.simulation.synthetic import synthetic_run

    bag = out / f"lab4_{minutes:g}min"
    if (bag / "metadata.yaml").exists():
        return bag
    truth = load_robot(ROOT / "data/robots/lab4_vertical_actual.toml")
    run = synthetic_run(truth, duration=minutes * 60.0, seed=11)
    tp = run.t0_ns + np.rint(run.pose_t * 1e9).astype(np.int64)
    tc = run.t0_ns + np.rint(run.cable_t * 1e9).astype(np.int64)
    tk = run.t0_ns + np.rint(run.command_t * 1e9).astype(np.int64)
    xyz = np.c_[run.pose, np.zeros(run.pose_t.size)]
    mocap = xyz @ ROT  # ROT.T @ p, row-wise
    n = run.cable_t.size
    angle = -run.length / DRUM
    rate = -run.velocity / DRUM
    names = tuple(f"{c}_joint" for c in truth.cable_names) + ("camera_pan", "gripper")
    pos = np.c_[angle, np.sin(run.cable_t), np.zeros(n)]
    vel = np.c_[rate, np.cos(run.cable_t), np.zeros(n)]
    topics = [
        pose_topic("/vicon/platform/platform", "geometry_msgs/msg/TransformStamped", tp, mocap),
        pose_topic("/tf", "tf2_msgs/msg/TFMessage", tp, mocap, others=("camera",)),
        joint_topic("/joint_states", tc, names, pos, vel),
        array_topic("/effort_controller/commands", tk, run.command[:, ORDER]),
        array_topic("/load_cells", tc + 50_000, run.tension, float32=True),
    ]
    t = time.perf_counter()
    write_bag(bag.with_suffix(".part"), topics, split=4)
    os.replace(bag.with_suffix(".part"), bag)
    print(f"bag written by rosbags in {time.perf_counter() - t:.0f} s", flush=True)
    return bag


def measure(kind: str, bag: str, robot: str, tmap: str) -> dict:
    t = time.perf_counter()
    n = 0
    if kind == "read_run":
        from cableid.io import read_run

        run = read_run(bag, robot, tmap)
        n = sum(s.messages for s in run.report.streams.values())
    elif kind == "mcap_ros2":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        for f in sorted(Path(bag).glob("*.mcap")):
            with open(f, "rb") as fh:
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                for _m in reader.iter_decoded_messages():
                    n += 1
    elif kind == "rosbags":
        from rosbags.highlevel import AnyReader

        with AnyReader([Path(bag)]) as reader:
            for conn, _ts, raw in reader.messages():
                reader.deserialize(raw, conn.msgtype)
                n += 1
    return {"kind": kind, "seconds": time.perf_counter() - t, "messages": n}


def _subprocess(args: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(args, check=True, cwd=ROOT, capture_output=True, text=True)
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--measure", nargs=4, metavar=("KIND", "BAG", "ROBOT", "MAP"))
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure(*args.measure)))
        return 0
    from cableid.io import load_robot

    out = ROOT / "out" / "bench_cache"
    out.mkdir(parents=True, exist_ok=True)
    bag = build(args.minutes, out)
    nominal = ROOT / "data/robots/lab4_vertical_nominal.toml"
    tmap = out / "lab4_topics.toml"
    tmap.write_text(topic_map(load_robot(nominal).cable_names))
    size = sum(f.stat().st_size for f in bag.glob("*.mcap")) / 2**20
    print(f"bag: {bag.name}, {len(list(bag.glob('*.mcap')))} files, {size:.1f} MiB; "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    rows: dict[str, list[float]] = {}
    messages = 0
    for _ in range(args.repeat):
        cal = out / "lab4_cal.toml"
        rows.setdefault("cableid identify", []).append(_subprocess(
            [sys.executable, "-m", "cableid", "identify", str(bag), "--robot", str(nominal),
             "--topics", str(tmap), "--output", str(cal), "--quiet"]))
        print(f"  cableid identify {rows['cableid identify'][-1]:7.1f} s", flush=True)
        for kind in ("read_run", "mcap_ros2", "rosbags"):
            proc = subprocess.run([sys.executable, __file__, "--measure", kind, str(bag),
                                   str(nominal), str(tmap)], check=True, cwd=ROOT,
                                  capture_output=True, text=True)
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.setdefault(kind, []).append(r["seconds"])
            messages = max(messages, r["messages"])
            print(f"  {kind:16s} {r['seconds']:7.1f} s ({r['messages']:,} messages)", flush=True)
    base = min(rows["mcap_ros2"])
    print(f"\n{messages:,} messages; load average {os.getloadavg()[0]:.1f}")
    print("| what | time [s] (best of runs) | vs mcap + mcap_ros2 decode |")
    print("|---|---|---|")
    for kind, times in rows.items():
        print(f"| {kind} | {min(times):.1f} | {min(times) / base:.2f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
