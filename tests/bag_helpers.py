"""Lab bags written by third-party writers: rosbags' ``Writer`` (rosbag2 directories in mcap
storage, split into several files as ``ros2 bag record`` splits them) with rosbags' CDR
serialiser, and JSON logs written with the plain ``mcap`` library. Never by cableid.

(No tests here; the helpers are shared by the ``test_io_*`` modules and the benchmarks.)
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

T0 = 1_700_000_000_123_456_789

_TS = None


def typestore():
    """rosbags' ROS 2 Humble type store (cached)."""
    global _TS
    if _TS is None:
        from rosbags.typesys import Stores, get_typestore

        _TS = get_typestore(Stores.ROS2_HUMBLE)
    return _TS


@dataclass
class Topic:
    """Messages of one topic: message ``k`` has log time ``log_ns[k]`` and is ``make(k)`` (a
    rosbags message object, built when it is written, so long bags need no memory for them)."""

    name: str
    msgtype: str
    log_ns: np.ndarray
    make: Callable[[int], object]

    @property
    def messages(self) -> list[tuple[int, object]]:
        return [(int(ns), self.make(k)) for k, ns in enumerate(self.log_ns)]


def merge(*topics: Topic) -> Topic:
    """One topic holding the messages of several (several publishers on one topic)."""
    log_ns = np.concatenate([t.log_ns for t in topics])
    which = np.concatenate([np.full(t.log_ns.size, i) for i, t in enumerate(topics)])
    local = np.concatenate([np.arange(t.log_ns.size) for t in topics])
    return Topic(topics[0].name, topics[0].msgtype, log_ns,
                 lambda k: topics[which[k]].make(int(local[k])))


def _time(ns: int):
    t = typestore().types["builtin_interfaces/msg/Time"]
    return t(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _header(ns: int, frame: str):
    return typestore().types["std_msgs/msg/Header"](stamp=_time(ns), frame_id=frame)


def _q(q):
    return typestore().types["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]),
                                                              z=float(q[2]), w=float(q[3]))


def pose_topic(name: str, msgtype: str, stamp_ns: Sequence[int], xyz: np.ndarray,
               quat: np.ndarray | None = None, *, frame: str = "world",
               child: str = "platform", others: Sequence[str] = (),
               log_ns: Sequence[int] | None = None) -> Topic:
    """A pose topic of ``msgtype`` (PoseStamped, TransformStamped, TFMessage, Odometry,
    PoseWithCovarianceStamped). A TFMessage holds, besides the platform's transform, one of
    each of the ``others`` child frames (before it), each stamped 1 ms earlier."""
    m = typestore().types
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (stamp_ns.size, 1)) if quat is None else quat
    log_ns = stamp_ns if log_ns is None else np.asarray(log_ns, dtype=np.int64)
    vec3, point = m["geometry_msgs/msg/Vector3"], m["geometry_msgs/msg/Point"]
    zero = vec3(x=0.0, y=0.0, z=0.0)

    def make(k: int):
        ns = int(stamp_ns[k])
        x, y, z = (float(v) for v in xyz[k])
        pose = m["geometry_msgs/msg/Pose"](position=point(x=x, y=y, z=z), orientation=_q(quat[k]))
        tf = m["geometry_msgs/msg/Transform"](translation=vec3(x=x, y=y, z=z),
                                              rotation=_q(quat[k]))
        cov = m["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.eye(6).ravel()
                                                        * 1e-6)
        if msgtype == "geometry_msgs/msg/PoseStamped":
            return m[msgtype](header=_header(ns, frame), pose=pose)
        if msgtype == "geometry_msgs/msg/TransformStamped":
            return m[msgtype](header=_header(ns, frame), child_frame_id=child, transform=tf)
        if msgtype == "tf2_msgs/msg/TFMessage":
            ident = m["geometry_msgs/msg/Transform"](translation=vec3(x=1.0, y=2.0, z=3.0),
                                                     rotation=_q([0.0, 0.0, 0.0, 1.0]))
            tfs = [m["geometry_msgs/msg/TransformStamped"](
                header=_header(ns - 1_000_000, "base_link"), child_frame_id=o, transform=ident)
                for o in others]
            tfs.append(m["geometry_msgs/msg/TransformStamped"](
                header=_header(ns, frame), child_frame_id=child, transform=tf))
            return m[msgtype](transforms=tfs)
        if msgtype == "nav_msgs/msg/Odometry":
            twist = m["geometry_msgs/msg/TwistWithCovariance"](
                twist=m["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36))
            return m[msgtype](header=_header(ns, frame), child_frame_id=child, pose=cov,
                              twist=twist)
        if msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
            return m[msgtype](header=_header(ns, frame), pose=cov)
        raise AssertionError(msgtype)

    return Topic(name, msgtype, log_ns, make)


def joint_topic(name: str, stamp_ns: Sequence[int], names: Sequence[str],
                position: np.ndarray | None, velocity: np.ndarray | None = None,
                effort: np.ndarray | None = None) -> Topic:
    """``sensor_msgs/msg/JointState`` messages; arrays (N, len(names)) or None (empty)."""
    m = typestore().types
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    empty = np.zeros(0)
    names = list(names)

    def make(k: int):
        return m["sensor_msgs/msg/JointState"](
            header=_header(int(stamp_ns[k]), ""), name=names,
            position=empty if position is None else np.asarray(position[k], dtype=float),
            velocity=empty if velocity is None else np.asarray(velocity[k], dtype=float),
            effort=empty if effort is None else np.asarray(effort[k], dtype=float))

    return Topic(name, "sensor_msgs/msg/JointState", stamp_ns, make)


def array_topic(name: str, log_ns: Sequence[int], data: np.ndarray, *, float32=False,
                labels: Sequence[str] = ("cables",), data_offset: int = 0) -> Topic:
    """``std_msgs/msg/Float64MultiArray`` (or Float32) messages, one row of ``data`` each
    (with ``data_offset`` padding elements in front)."""
    m = typestore().types
    msgtype = "std_msgs/msg/Float32MultiArray" if float32 else "std_msgs/msg/Float64MultiArray"
    dims = [m["std_msgs/msg/MultiArrayDimension"](label=lab, size=data.shape[1],
                                                  stride=data.shape[1]) for lab in labels]
    layout = m["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=data_offset)
    dtype = np.float32 if float32 else np.float64
    pad = np.full(data_offset, -99.0)

    def make(k: int):
        return m[msgtype](layout=layout, data=np.r_[pad, data[k]].astype(dtype))

    return Topic(name, msgtype, np.asarray(log_ns, dtype=np.int64), make)


def _write_one(path: Path, topics: Sequence[Topic], lo: int, hi: int) -> int:
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for t in topics:  # several Topic objects may share a topic: one connection
            if t.name not in conns:
                conns[t.name] = w.add_connection(t.name, t.msgtype, typestore=ts)
        log_ns = np.concatenate([t.log_ns for t in topics])
        which = np.concatenate([np.full(t.log_ns.size, i) for i, t in enumerate(topics)])
        local = np.concatenate([np.arange(t.log_ns.size) for t in topics])
        sel = np.flatnonzero((log_ns >= lo) & (log_ns < hi))
        order = sel[np.argsort(log_ns[sel], kind="stable")]
        for j in order.tolist():
            t = topics[which[j]]
            w.write(conns[t.name], int(log_ns[j]),
                    ts.serialize_cdr(t.make(int(local[j])), t.msgtype))
    return int(order.size)


def write_bag(path: str | Path, topics: Sequence[Topic], *, split: int = 1,
              shuffle_metadata: bool = False) -> Path:
    """A rosbag2 directory in mcap storage written by rosbags' ``Writer``.

    With ``split > 1`` the messages are cut by log time into that many files (each written by
    its own ``Writer``, as ``ros2 bag record --max-bag-duration`` does), named
    ``<bag>_0.mcap`` ..., and ``metadata.yaml`` lists them all with their start times (in
    reverse order when ``shuffle_metadata``: the reader must order them by time).
    """
    import yaml

    path = Path(path)
    if path.exists():
        shutil.rmtree(path)
    times = np.concatenate([t.log_ns for t in topics])
    if split == 1:
        _write_one(path, topics, int(times.min()), int(times.max()) + 1)
        return path
    edges = np.linspace(times.min(), times.max() + 1, split + 1).astype(np.int64)
    path.mkdir(parents=True)
    files, metas = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(split):
            part = Path(tmp) / f"part{k}"
            _write_one(part, topics, int(edges[k]), int(edges[k + 1]))
            meta = yaml.safe_load((part / "metadata.yaml").read_text())
            info = meta["rosbag2_bagfile_information"]
            name = f"{path.name}_{k}.mcap"
            shutil.move(str(part / info["relative_file_paths"][0]), path / name)
            entry = dict(info["files"][0])
            entry["path"] = name
            files.append(name)
            metas.append((info, entry))
    info = dict(metas[0][0])
    entries = [e for _, e in metas]
    if shuffle_metadata:
        files, entries = files[::-1], entries[::-1]
    info["relative_file_paths"] = files
    info["files"] = entries
    info["message_count"] = sum(e["message_count"] for e in entries)
    (path / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))
    return path


# -- JSON channels with the plain mcap library --------------------------------------------------
def _ts(ns: int) -> dict:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def frame_transform_json(stamp_ns, xyz, quat, *, child="platform", many=False,
                         others: Sequence[str] = ()) -> list[tuple[int, dict]]:
    """foxglove ``FrameTransform`` (or ``FrameTransforms`` with ``others`` first) dicts."""
    out = []
    for k, ns in enumerate(map(int, stamp_ns)):
        def tf(c, p, q, stamp=ns):
            return {"timestamp": _ts(stamp), "parent_frame_id": "world", "child_frame_id": c,
                    "translation": dict(zip("xyz", map(float, p), strict=True)),
                    "rotation": dict(zip("xyzw", map(float, q), strict=True))}

        main = tf(child, xyz[k], quat[k])
        if many:
            msg = {"transforms": [tf(o, [1, 2, 3], [0, 0, 0, 1], ns - 1000) for o in others]
                   + [main]}
        else:
            msg = main
        out.append((ns, msg))
    return out


def write_json_mcap(path: str | Path, channels: dict[str, tuple[str, list[tuple[int, dict]]]]
                    ) -> Path:
    """``{topic: (schema name, [(log time, dict)])}`` as JSON channels, plain mcap Writer."""
    from mcap.writer import Writer

    path = Path(path)
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        ids = {}
        for topic, (schema, _msgs) in channels.items():
            sid = w.register_schema(schema, "jsonschema",
                                    json.dumps({"title": schema, "type": "object"}).encode())
            ids[topic] = w.register_channel(topic, "json", sid)
        items = sorted((ns, topic, msg) for topic, (_s, msgs) in channels.items()
                       for ns, msg in msgs)
        for ns, topic, msg in items:
            w.add_message(ids[topic], log_time=ns, publish_time=ns, data=json.dumps(msg).encode())
        w.finish()
    return path
