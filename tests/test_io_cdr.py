"""The specialised CDR decoder checked field by field against mcap_ros2, and property tests."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.io import cdr
from cableid.io.mcapfile import walk


def _ros_time(ns):
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def _varied_file(path, rng):
    """JointState/PoseStamped messages with many layouts: frame ids, name orders, empty arrays."""
    from mcap_ros2.writer import Writer

    base = 1_700_000_000 * 10**9
    names = ["c1", "cable_two", "c3", "a-long-cable-name-4"]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=2048)
        ps = w.register_msgdef(cdr.POSE_STAMPED, cdr.POSE_STAMPED_MSGDEF)
        js = w.register_msgdef(cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF)
        for k in range(400):
            ns = base + k * 1_000_003
            order = rng.permutation(4) if k % 7 == 0 else np.arange(4)
            frame = "w" * int(rng.integers(0, 6)) if k % 5 == 0 else "base"
            w.write_message("/cables/state", js, {
                "header": {"stamp": _ros_time(ns), "frame_id": frame},
                "name": [names[i] for i in order],
                "position": rng.normal(size=4).tolist(),
                "velocity": rng.normal(size=4).tolist() if k % 3 else [],
                "effort": rng.normal(size=4).tolist() if k % 4 else [],
            }, log_time=ns)
            if k % 2 == 0:
                w.write_message("/platform/pose", ps, {
                    "header": {"stamp": _ros_time(ns), "frame_id": frame},
                    "pose": {"position": dict(zip("xyz", rng.normal(size=3).tolist(),
                                                  strict=True)),
                             "orientation": dict(zip("xyzw", rng.normal(size=4).tolist(),
                                                     strict=True))}},
                    log_time=ns)
        w.finish()


def test_decoder_matches_mcap_ros2_field_by_field(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "varied.mcap"
    _varied_file(path, np.random.default_rng(4))
    expected: dict[str, list] = {"/cables/state": [], "/platform/pose": []}
    with open(path, "rb") as fh:
        for _s, ch, _m, msg in make_reader(
                fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            expected[ch.topic].append(msg)

    got: dict[str, list] = {"/cables/state": [], "/platform/pose": []}
    res = None

    def on_batch(batch):
        for cid in np.unique(batch.channel).tolist():
            sel = batch.channel == cid
            topic = res.channels[cid].topic
            dec = (cdr.decode_pose_batch if topic == "/platform/pose"
                   else cdr.decode_joint_state_batch)
            k = int(sel.sum())
            rows: list = [None] * k
            for d in dec(batch.buffer, batch.offset[sel], batch.size[sel]):
                for j, r in enumerate(d.rows.tolist()):
                    rows[r] = (d.layout, int(d.stamp_ns[j]),
                               [None if v is None else v[j] for v in d.values])
            got[topic].extend(rows)

    from cableid.io.mcapfile import WalkResult

    res = WalkResult()
    walk(path, on_batch, res)
    assert len(got["/cables/state"]) == len(expected["/cables/state"]) == 400
    layouts = set()
    for (layout, stamp, (pos, vel, eff)), msg in zip(got["/cables/state"],
                                                      expected["/cables/state"], strict=True):
        layouts.add(layout.size)
        assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert layout.frame_id == msg.header.frame_id
        assert list(layout.names) == list(msg.name)
        np.testing.assert_array_equal(pos, msg.position)
        assert (vel is None) == (len(msg.velocity) == 0)
        assert (eff is None) == (len(msg.effort) == 0)
        if vel is not None:
            np.testing.assert_array_equal(vel, msg.velocity)
        if eff is not None:
            np.testing.assert_array_equal(eff, msg.effort)
    assert len(layouts) > 4  # the file really had many layouts
    assert len(got["/platform/pose"]) == 200
    for (layout, stamp, (xyz, quat)), msg in zip(got["/platform/pose"],
                                                  expected["/platform/pose"], strict=True):
        assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert layout.frame_id == msg.header.frame_id
        p, q = msg.pose.position, msg.pose.orientation
        np.testing.assert_array_equal(xyz, [p.x, p.y, p.z])
        np.testing.assert_array_equal(quat, [q.x, q.y, q.z, q.w])


def test_encoder_matches_mcap_ros2_encoder():
    from mcap_ros2._dynamic import serialize_dynamic

    enc = serialize_dynamic(cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF)[cdr.JOINT_STATE]
    stamp = np.array([1_700_000_000_123_456_789])
    pos, eff = np.array([[1.5, -2.0, 3.25]]), np.array([[200.0, 300.0, 400.0]])
    ours = cdr.encode_joint_state(stamp, ("a", "bb", "ccc"), pos, None, eff, frame_id="f1")
    theirs = enc({"header": {"stamp": _ros_time(int(stamp[0])), "frame_id": "f1"},
                  "name": ["a", "bb", "ccc"], "position": pos[0].tolist(), "velocity": [],
                  "effort": eff[0].tolist()})
    assert ours[0].tobytes() == bytes(theirs)
    penc = serialize_dynamic(cdr.POSE_STAMPED, cdr.POSE_STAMPED_MSGDEF)[cdr.POSE_STAMPED]
    ours = cdr.encode_pose(stamp, np.array([[1.0, 2.0, 3.0]]), frame_id="world")
    theirs = penc({"header": {"stamp": _ros_time(int(stamp[0])), "frame_id": "world"},
                   "pose": {"position": {"x": 1.0, "y": 2.0, "z": 3.0},
                            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}})
    assert ours[0].tobytes() == bytes(theirs)


def test_big_endian_joint_state():
    """Hand-built big-endian CDR (encapsulation 0x0000): ``name=[c1], position=[2.5]``."""
    msg = bytearray(b"\x00\x00\x00\x00")
    msg += struct.pack(">iI", 12, 345)  # stamp
    msg += struct.pack(">I", 1) + b"\x00" + b"\x00" * 3  # frame_id "" + pad
    msg += struct.pack(">I", 1) + struct.pack(">I", 3) + b"c1\x00" + b"\x00"  # names + pad
    msg += struct.pack(">I", 1) + struct.pack(">d", 2.5)  # position: byte 36 is 8-aligned
    msg += struct.pack(">I", 0) + struct.pack(">I", 0)  # velocity, effort empty
    buf = np.frombuffer(bytes(msg), dtype=np.uint8)
    (d,) = cdr.decode_joint_state_batch(buf, np.array([0]), np.array([len(msg)]))
    assert d.layout.endian == ">" and d.layout.names == ("c1",)
    assert d.stamp_ns[0] == 12 * 10**9 + 345
    assert d.values[0][0, 0] == 2.5 and d.values[1] is None and d.values[2] is None


@pytest.mark.parametrize("bad", [b"\x00\x01", b"\x00\x03\x00\x00" + b"\x00" * 40,
                                 b"\x00\x01\x00\x00" + b"\x00" * 8 + b"\xff\xff\x00\x00"])
def test_malformed_messages_raise_cdr_error(bad):
    buf = np.frombuffer(bad, dtype=np.uint8)
    with pytest.raises(cdr.CdrError):
        cdr.decode_joint_state_batch(buf, np.array([0]), np.array([len(bad)]))


names_st = st.lists(st.text(min_size=1, max_size=9), min_size=1, max_size=6, unique=True)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None)
@given(names=names_st, frame=st.text(max_size=7), data=st.data())
def test_encode_decode_joint_state_round_trip(names, frame, data):
    n = len(names)
    k = data.draw(st.integers(1, 5))
    stamp = np.array(data.draw(st.lists(st.integers(0, 2**31 * 10**9 - 1), min_size=k,
                                        max_size=k)), dtype=np.int64)
    arrs = []
    for _ in range(3):
        present = data.draw(st.booleans())
        arrs.append(np.array(data.draw(st.lists(finite, min_size=n * k, max_size=n * k)))
                    .reshape(k, n) if present else None)
    rows = cdr.encode_joint_state(stamp, tuple(names), *arrs, frame_id=frame)
    buf = rows.reshape(-1)
    size = rows.shape[1]
    (d,) = cdr.decode_joint_state_batch(buf, np.arange(k) * size, np.full(k, size))
    assert d.layout.names == tuple(names) and d.layout.frame_id == frame
    np.testing.assert_array_equal(d.stamp_ns, stamp)
    for a, b in zip(arrs, d.values, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)


# -- the types a lab's log carries, written by rosbags, checked against mcap_ros2 ---------------
def _lab_file(tmp_path, rng):
    """TFMessage (varying frame sets), TransformStamped, Odometry, PoseWithCovarianceStamped and
    Float64/Float32MultiArray messages with many layouts, written by rosbags' Writer."""
    from bag_helpers import array_topic, merge, pose_topic, write_bag

    k = 300
    stamps = 1_700_000_000 * 10**9 + np.arange(k) * 1_000_003
    xyz = rng.normal(size=(k, 3))
    quat = rng.normal(size=(k, 4))
    topics = []
    for j in range(3):  # TF messages with 0, 1 or 2 other frames before the platform's
        sel = slice(j, k, 3)
        topics.append(pose_topic("/tf", "tf2_msgs/msg/TFMessage", stamps[sel], xyz[sel],
                                 quat[sel], others=("cam", "gripper_finger")[:j],
                                 frame="w" * (j + 1)))
    out = [merge(*topics)]
    for name, msgtype in (("/ts", "geometry_msgs/msg/TransformStamped"),
                          ("/odom", "nav_msgs/msg/Odometry"),
                          ("/pwc", "geometry_msgs/msg/PoseWithCovarianceStamped")):
        out.append(pose_topic(name, msgtype, stamps, xyz, quat, child="body_" + name[1:]))
    data = rng.normal(size=(k, 5))
    for j in range(3):
        sel = slice(j, k, 3)
        out.append(array_topic("/a64", stamps[sel], data[sel], labels=("x",) * j,
                               data_offset=j))
        out.append(array_topic("/a32", stamps[sel], data[sel], float32=True,
                               labels=("cables", "y")[:j], data_offset=j))
    bag = write_bag(tmp_path / "lab", out)
    return next(bag.glob("*.mcap"))


def test_lab_types_match_mcap_ros2_field_by_field(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from cableid.io.mcapfile import WalkResult

    path = _lab_file(tmp_path, np.random.default_rng(7))
    expected: dict[str, list] = {}
    with open(path, "rb") as fh:
        for _s, ch, _m, msg in make_reader(
                fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            expected.setdefault(ch.topic, []).append(msg)
    got: dict[str, list] = {}
    res = WalkResult()

    def on_batch(batch):
        for cid in np.unique(batch.channel).tolist():
            sel = batch.channel == cid
            ch = res.channels[cid]
            msgtype = res.schemas[ch.schema_id].name
            args = (batch.buffer, batch.offset[sel], batch.size[sel], msgtype)
            k = int(sel.sum())
            rows: list = [None] * k
            if msgtype in cdr.ARRAY_TYPES:
                decoded = cdr.decode_array_batch(*args)
            else:
                decoded = cdr.decode_pose_batch(*args, child_frame="platform"
                                                if ch.topic == "/tf" else None)
            for d in decoded:
                for j, r in enumerate(d.rows.tolist()):
                    rows[r] = (d.layout, None if d.stamp_ns is None else int(d.stamp_ns[j]),
                               [v[j] for v in d.values])
            got.setdefault(ch.topic, []).extend(rows)

    walk(path, on_batch, res)
    for topic in ("/tf", "/ts", "/odom", "/pwc"):
        assert len(got[topic]) == len(expected[topic]) == 300
        layouts = set()
        for (layout, stamp, (xyz, quat)), msg in zip(got[topic], expected[topic], strict=True):
            layouts.add(layout.const.tobytes())
            if topic == "/tf":
                assert layout.child_frames == tuple(t.child_frame_id for t in msg.transforms)
                msg = msg.transforms[-1]  # the platform's
            assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert layout.frame_id == msg.header.frame_id
            if topic in ("/tf", "/ts"):
                p, q = msg.transform.translation, msg.transform.rotation
            else:
                p, q = msg.pose.pose.position, msg.pose.pose.orientation
            if topic in ("/tf", "/ts", "/odom"):
                assert layout.child_frame == msg.child_frame_id
            np.testing.assert_array_equal(xyz, [p.x, p.y, p.z])
            np.testing.assert_array_equal(quat, [q.x, q.y, q.z, q.w])
        if topic == "/tf":
            assert len(layouts) == 3  # the file really had several layouts
    for topic in ("/a64", "/a32"):
        assert len(got[topic]) == 300
        for (layout, stamp, (data,)), msg in zip(got[topic], expected[topic], strict=True):
            assert stamp is None
            off = msg.layout.data_offset
            np.testing.assert_array_equal(data, np.asarray(msg.data, dtype=float)[off:])
            assert layout.labels == tuple(d.label for d in msg.layout.dim)


def test_tf_message_without_the_platform_is_not_a_sample(tmp_path):
    path = _lab_file(tmp_path, np.random.default_rng(3))
    from cableid.io.mcapfile import WalkResult

    res = WalkResult()
    seen: dict[tuple, int] = {}

    def on_batch(batch):
        for cid in np.unique(batch.channel).tolist():
            if res.channels[cid].topic != "/tf":
                continue
            sel = batch.channel == cid
            for d in cdr.decode_pose_batch(batch.buffer, batch.offset[sel], batch.size[sel],
                                           cdr.TF_MESSAGE, child_frame="cam"):
                key = (d.layout.matched, d.layout.child_frames)
                seen[key] = seen.get(key, 0) + d.rows.size
                assert d.layout.matched == ("cam" in d.layout.child_frames)
                assert (d.values == ()) == (not d.layout.matched)

    walk(path, on_batch, res)
    assert seen == {(False, ("platform",)): 100, (True, ("cam", "platform")): 100,
                    (True, ("cam", "gripper_finger", "platform")): 100}


@pytest.mark.parametrize("bad", [
    b"\x00\x01\x00\x00" + b"\xff\xff\xff\x7f" + b"\x00" * 16,  # 2**31 transforms
    b"\x00\x01\x00\x00" + b"\x01\x00\x00\x00" + b"\x00" * 8,  # one transform, cut off
])
def test_malformed_tf_messages_raise_cdr_error(bad):
    buf = np.frombuffer(bad, dtype=np.uint8)
    with pytest.raises(cdr.CdrError):
        cdr.decode_pose_batch(buf, np.array([0]), np.array([len(bad)]), cdr.TF_MESSAGE, "p")


def test_array_data_offset_beyond_the_data_is_an_error():
    msg = bytearray(b"\x00\x01\x00\x00") + (0).to_bytes(4, "little")  # no dims
    msg += (3).to_bytes(4, "little") + (1).to_bytes(4, "little")  # data_offset 3, one value
    msg += b"\x00" * 4 + np.array([1.0]).tobytes()  # aligned to 8 after the header
    buf = np.frombuffer(bytes(msg), dtype=np.uint8)
    with pytest.raises(cdr.CdrError, match="data_offset 3 beyond the 1 elements"):
        cdr.decode_array_batch(buf, np.array([0]), np.array([len(msg)]))
