"""Identification from simulated lab bags: the pose latency estimated with the geometry, frames,
units and message types as labs record them. Prints the figures of docs/identification.md
("A lab's bag").

Each bag is written by rosbags' ``Writer`` (mcap storage, split into two files) from the truth
of :func:`cableid.simulation.synthetic.synthetic_run`, read and identified through the topic
map a lab would write (the pose latency left to ``"estimate"``, the default):

1. ``vertical4``: ``data/robots/lab4_vertical_actual.toml`` (4 cables in a vertical plane,
   Stribeck friction), the camera 12 ms behind the encoders; PoseStamped, JointState with
   positions, rates and measured tensions, Float64MultiArray commands.
2. ``vicon``: the same robot seen by a Vicon in a Z-up frame (TransformStamped, the robot's
   plane is the mocap's x-z: ``[pose] rotation``), 8 ms latency, drum encoders reporting angles
   [rad] (``[units] length_scale = -0.03``) among two joints that are not cables, load cells on
   their own Float32MultiArray topic at 500 Hz, commands in another order (``[arrays]``).
3. ``spatial8``: ``data/robots/spatial8_actual.toml`` (8 cables, spatial) posed through
   ``/tf`` (TFMessage with two other frames), 5 ms latency.

Criteria (issue 11): anchors and offsets within 4 reported std and 1.5 mm of the truth (3 mm
for 8 cables), friction within 15 %, latency within 2 ms.
Usage: ``python benchmarks/bench_lab_identification.py [--duration S] [--seeds N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))  # bag_helpers: the third-party bag writer

from bag_helpers import array_topic, joint_topic, pose_topic, write_bag  # noqa: E402

from cableid.identification import identify  # noqa: E402
from cableid.io import load_robot  # noqa: E402
from cableid.model.robot import FRICTION_IDENTIFIED  # noqa: E402
from cableid.simulation.sensors import SensorNoise  # noqa: E402
from cableid.simulation.synthetic import synthetic_run  # noqa: E402

ROT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # robot = ROT @ mocap
DRUM = 0.03


def _ns(run, t):
    return run.t0_ns + np.rint(np.asarray(t) * 1e9).astype(np.int64)


def _xyz(pose):
    return pose if pose.shape[1] == 3 else np.c_[pose, np.zeros(pose.shape[0])]


def vertical4(run, truth, work: Path):
    names = truth.cable_names
    topics = [
        pose_topic("/mocap/platform/pose", "geometry_msgs/msg/PoseStamped",
                   _ns(run, run.pose_t), _xyz(run.pose)),
        joint_topic("/joint_states", _ns(run, run.cable_t), names, run.length, run.velocity,
                    run.tension),
        array_topic("/effort_controller/commands", _ns(run, run.command_t), run.command),
    ]
    tmap = ('[topics]\npose = "/mocap/platform/pose"\ncable_state = "/joint_states"\n'
            'command = "/effort_controller/commands"\n')
    return topics, tmap


def vicon(run, truth, work: Path):
    names = truth.cable_names
    order = [2, 0, 3, 1]
    joints = tuple(f"{c}_joint" for c in names) + ("camera_pan", "gripper")
    n = run.cable_t.size
    pos = np.c_[-run.length / DRUM, np.sin(run.cable_t), np.zeros(n)]
    vel = np.c_[-run.velocity / DRUM, np.cos(run.cable_t), np.zeros(n)]
    keep = slice(None, None, 2)  # load cells at half the encoders' rate
    topics = [
        pose_topic("/vicon/platform/platform", "geometry_msgs/msg/TransformStamped",
                   _ns(run, run.pose_t), _xyz(run.pose) @ ROT),
        joint_topic("/joint_states", _ns(run, run.cable_t), joints, pos, vel),
        array_topic("/effort_controller/commands", _ns(run, run.command_t),
                    run.command[:, order]),
        array_topic("/load_cells", _ns(run, run.cable_t[keep]) + 100_000, run.tension[keep],
                    float32=True),
    ]
    cables = "\n".join(f'{c} = "{c}_joint"' for c in names)
    arrays = ", ".join(f'"{names[i]}"' for i in order)
    tmap = (f'[topics]\npose = "/vicon/platform/platform"\ncable_state = "/joint_states"\n'
            f'command = "/effort_controller/commands"\ntension = "/load_cells"\n\n'
            f'[cables]\n{cables}\n\n[arrays]\ncommand = [{arrays}]\n\n'
            f'[units]\nlength_scale = {-DRUM}\n\n'
            '[pose]\nrotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]\n'
            'latency = "estimate"\n')
    return topics, tmap


def spatial8(run, truth, work: Path):
    names = truth.cable_names
    topics = [
        pose_topic("/tf", "tf2_msgs/msg/TFMessage", _ns(run, run.pose_t), run.pose,
                   child="platform", others=("camera_link", "table")),
        joint_topic("/joint_states", _ns(run, run.cable_t), names, run.length, run.velocity,
                    None),
    ]
    tmap = ('[topics]\npose = "/tf"\ncable_state = "/joint_states"\n\n'
            '[pose]\nchild_frame = "platform"\n')
    return topics, tmap


SCENARIOS = {
    # name: (truth, nominal, latency [s], writer, max anchor/offset error [m], duration scale)
    "vertical4": ("lab4_vertical_actual", "lab4_vertical_nominal", 0.012, vertical4, 1.5e-3, 1),
    "vicon": ("lab4_vertical_actual", "lab4_vertical_nominal", 0.008, vicon, 1.5e-3, 1),
    # 32 geometric parameters: twice the run (at 120 s one seed of three leaves an offset
    # 4.7 std off with or without a latency: the fit's own std on that run)
    "spatial8": ("spatial8_actual", "spatial8_nominal", 0.005, spatial8, 3e-3, 2),
}


def run_scenario(name: str, duration: float, seed: int, work: Path) -> dict:
    truth_name, nominal_name, latency, writer, limit, longer = SCENARIOS[name]
    duration *= longer
    truth = load_robot(REPO / f"data/robots/{truth_name}.toml")
    nominal = load_robot(REPO / f"data/robots/{nominal_name}.toml")
    run = synthetic_run(truth, duration=duration, seed=seed,
                        noise=SensorNoise(pose_latency=latency))
    topics, tmap = writer(run, truth, work)
    bag = write_bag(work / f"{name}_{seed}", topics, split=2)
    (work / f"{name}.toml").write_text(tmap)
    t = time.perf_counter()
    res = identify(bag, nominal, topics=work / f"{name}.toml")
    seconds = time.perf_counter() - t
    cal = res.robot
    ea = np.abs(cal.anchors - truth.anchors)
    sa = np.array([c.anchor_std for c in cal.cables])
    eo = np.abs(cal.length_offsets - truth.length_offsets)
    so = np.array([c.length_offset_std for c in cal.cables])
    fr = [abs(getattr(c.friction, k) / getattr(tc.friction, k) - 1)
          for c, tc in zip(cal.cables, truth.cables, strict=True) if tc.friction is not None
          for k in FRICTION_IDENTIFIED]
    table = cal.identification or {}
    lat, lat_std = table["pose_latency"], table["pose_latency_std"]
    out = {
        "scenario": name, "seed": seed, "seconds": seconds,
        "anchor_err_mm": float(ea.max() * 1e3), "anchor_z": float((ea / sa).max()),
        "offset_err_mm": float(eo.max() * 1e3), "offset_z": float((eo / so).max()),
        "friction_err": float(max(fr)) if fr else None,
        "latency_ms": lat * 1e3, "latency_std_ms": lat_std * 1e3,
        "latency_err_ms": abs(lat - latency) * 1e3,
    }
    out["ok"] = bool(out["anchor_z"] < 4 and out["offset_z"] < 4
                     and max(out["anchor_err_mm"], out["offset_err_mm"]) < limit * 1e3
                     and (out["friction_err"] is None or out["friction_err"] < 0.15)
                     and out["latency_err_ms"] < 2.0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            for seed in range(1, args.seeds + 1):
                r = run_scenario(name, args.duration, seed, Path(tmp))
                rows.append(r)
                fr = "-" if r["friction_err"] is None else f"{r['friction_err']:.1%}"
                print(f"{name:9s} seed {seed}: anchors {r['anchor_err_mm']:.2f} mm "
                      f"(z {r['anchor_z']:.1f}), offsets {r['offset_err_mm']:.2f} mm "
                      f"(z {r['offset_z']:.1f}), friction {fr}, latency "
                      f"{r['latency_ms']:.2f} +- {r['latency_std_ms']:.2f} ms "
                      f"(error {r['latency_err_ms']:.2f}), {r['seconds']:.1f} s "
                      f"{'ok' if r['ok'] else 'FAILS'}", flush=True)
    print(f"\n{args.duration:g} s runs ({2 * args.duration:g} s for spatial8), {args.seeds} "
          f"seeds each; load average "
          f"{os.getloadavg()[0]:.1f}")
    print("| bag | anchors: max error [mm] / max z | offsets [mm] / z | friction (max rel. "
          "error) | latency error [ms] (reported std) | all criteria |")
    print("|---|---|---|---|---|---|")
    for name in SCENARIOS:
        rs = [r for r in rows if r["scenario"] == name]
        fr = [r["friction_err"] for r in rs if r["friction_err"] is not None]
        print(f"| {name} | {max(r['anchor_err_mm'] for r in rs):.2f} / "
              f"{max(r['anchor_z'] for r in rs):.1f} | "
              f"{max(r['offset_err_mm'] for r in rs):.2f} / "
              f"{max(r['offset_z'] for r in rs):.1f} | "
              f"{(f'{max(fr):.1%}' if fr else '-')} | "
              f"{max(r['latency_err_ms'] for r in rs):.2f} "
              f"({max(r['latency_std_ms'] for r in rs):.2f}) | "
              f"{sum(r['ok'] for r in rs)}/{len(rs)} |")
    if args.json:
        print(json.dumps(rows))
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
