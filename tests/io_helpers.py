"""Helpers for the log tests: runs with known values and logs written by third-party libraries.

(No tests here; the helpers are shared by the ``test_io_*`` modules.)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cableid.io import Run
from cableid.io.cdr import JOINT_STATE_MSGDEF, POSE_STAMPED_MSGDEF
from cableid.io.jsonfmt import JOINT_STATE_SCHEMA, POSE_IN_FRAME_SCHEMA

T0 = 1_700_000_000_123_456_789  # epoch ns: large, as real logs are


def random_quaternions(rng, k: int, dimension: int = 3) -> np.ndarray:
    """(k, 4) unit quaternions [x, y, z, w], sign-continuous in time, first with w >= 0 (as the
    reader gives them); about z only for a planar robot."""
    if dimension == 2:
        yaw = np.cumsum(rng.normal(0, 0.2, k))
        q = np.c_[np.zeros(k), np.zeros(k), np.sin(yaw / 2), np.cos(yaw / 2)]
    else:
        q = rng.normal(size=(k, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    flip = np.r_[q[0, 3] < 0, np.einsum("ij,ij->i", q[1:], q[:-1]) < 0]
    return q * np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)[:, None]


def make_run(names=("c1", "c2", "c3", "c4"), dimension=2, n_cable=500, n_pose=50, *,
             velocity=True, tension=True, command=True, orientation=False, seed=0) -> Run:
    """A run with random values: cables at 1 kHz, pose at 100 Hz (offset by 0.3 ms)."""
    rng = np.random.default_rng(seed)
    n = len(names)
    tc = np.arange(n_cable) * 1e-3
    tp = np.arange(n_pose) * 1e-2 + 3e-4
    quat = random_quaternions(np.random.default_rng(seed + 1), n_pose, dimension)
    return Run(
        t0_ns=T0, cable_names=tuple(names), dimension=dimension,
        pose_t=tp, pose=rng.normal(size=(n_pose, dimension)) * 5,
        cable_t=tc, length=10 + rng.random((n_cable, n)),
        velocity=rng.normal(size=(n_cable, n)) if velocity else None,
        tension=200 + 100 * rng.random((n_cable, n)) if tension else None,
        command_t=tc if command else None,
        command=200 + 100 * rng.random((n_cable, n)) if command else None,
        orientation=quat if orientation else None,
    )


def stamps(run: Run, t) -> list[int]:
    return (run.t0_ns + np.rint(np.asarray(t) * 1e9).astype(np.int64)).tolist()


def _ros_time(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_msgs(run: Run, which: str, order=None):
    """(stamp, dict) of JointState messages of ``which`` in ``run`` ("cable_state"/"command")."""
    names = list(run.cable_names)
    order = list(range(len(names))) if order is None else list(order)
    if which == "cable_state":
        t, pos, vel, eff = run.cable_t, run.length, run.velocity, run.tension
    else:
        t, pos, vel, eff = run.command_t, None, None, run.command
    out = []
    for k, ns in enumerate(stamps(run, t)):
        out.append((ns, {
            "header": {"stamp": _ros_time(ns), "frame_id": "winch"},
            "name": [names[i] for i in order],
            "position": [] if pos is None else [float(pos[k, i]) for i in order],
            "velocity": [] if vel is None else [float(vel[k, i]) for i in order],
            "effort": [] if eff is None else [float(eff[k, i]) for i in order],
        }))
    return out


def pose_msgs(run: Run):
    out = []
    for k, ns in enumerate(stamps(run, run.pose_t)):
        p = list(run.pose[k]) + [0.0] * (3 - run.dimension)
        q = [0.0, 0.0, 0.0, 1.0] if run.orientation is None else [
            float(v) for v in run.orientation[k]]
        out.append((ns, {
            "header": {"stamp": _ros_time(ns), "frame_id": "world"},
            "pose": {"position": {"x": p[0], "y": p[1], "z": p[2]},
                     "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
        }))
    return out


def write_mcap_ros2(path: Path, run: Run, *, order=None, topics=None, compression=None,
                    chunk_size=1024 * 1024) -> Path:
    """Write ``run`` with ``mcap_ros2.writer.Writer`` (a third-party CDR writer)."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    topics = topics or {"pose": "/platform/pose", "cable_state": "/cables/state",
                        "command": "/cables/command"}
    comp = compression or CompressionType.ZSTD
    with open(path, "wb") as fh:
        w = Writer(fh, compression=comp, chunk_size=chunk_size)
        ps = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED_MSGDEF)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF)
        items = [(ns, 0, topics["pose"], ps, m) for ns, m in pose_msgs(run)]
        items += [(ns, 1, topics["cable_state"], js, m)
                  for ns, m in joint_msgs(run, "cable_state", order)]
        if run.command is not None:
            items += [(ns, 2, topics["command"], js, m)
                      for ns, m in joint_msgs(run, "command", order)]
        for ns, _k, topic, schema, msg in sorted(items, key=lambda x: (x[0], x[1])):
            w.write_message(topic, schema, msg, log_time=ns, publish_time=ns)
        w.finish()
    return path


def write_mcap_json(path: Path, run: Run, *, order=None, use_chunking=True,
                    pose_msgs_override=None, joint_override=None) -> Path:
    """Write ``run`` as JSON channels with the plain ``mcap`` Writer and ``json.dumps``."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh, use_chunking=use_chunking)
        w.start()
        sp = w.register_schema("foxglove.PoseInFrame", "jsonschema",
                               json.dumps(POSE_IN_FRAME_SCHEMA).encode())
        sj = w.register_schema("cableid.JointState", "jsonschema",
                               json.dumps(JOINT_STATE_SCHEMA).encode())
        cp = w.register_channel("/platform/pose", "json", sp)
        cs = w.register_channel("/cables/state", "json", sj)
        cc = w.register_channel("/cables/command", "json", sj)
        items = []
        poses = pose_msgs_override or [
            (ns, {"timestamp": {"sec": m["header"]["stamp"]["sec"],
                                "nsec": m["header"]["stamp"]["nanosec"]},
                  "frame_id": "world", "pose": m["pose"]}) for ns, m in pose_msgs(run)]
        items += [(ns, cp, m) for ns, m in poses]
        items += [(ns, cs, m) for ns, m in (joint_override or joint_msgs(run, "cable_state",
                                                                          order))]
        if run.command is not None:
            items += [(ns, cc, m) for ns, m in joint_msgs(run, "command", order)]
        for ns, ch, m in sorted(items, key=lambda x: (x[0], x[1])):
            w.add_message(ch, log_time=ns, data=json.dumps(m).encode(), publish_time=ns)
        w.finish()
    return path


def assert_same_run(a: Run, b: Run, *, atol=0.0) -> None:
    """Every array of two runs equal (times to 1 ns)."""
    assert a.t0_ns == b.t0_ns
    assert a.cable_names == b.cable_names
    for f in ("pose_t", "cable_t", "command_t", "tension_t"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, err_msg=f)
    for f in ("pose", "length", "velocity", "tension", "command"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=f)
    if a.orientation is not None and b.orientation is not None:
        # (a run without one is written with the identity); unit quaternions normalised
        # again on reading: equal to the last bits
        np.testing.assert_allclose(b.orientation, a.orientation, rtol=0, atol=4e-16)
