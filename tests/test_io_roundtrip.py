"""Write-then-read round trips over both encodings, and logs written by other libraries."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import THESIS_3_ACTUAL, make_robot
from io_helpers import (
    T0,
    assert_same_run,
    make_run,
    write_mcap_json,
    write_mcap_ros2,
)

from cableid.errors import RunError
from cableid.io import Run, TopicMap, load_topic_map, read_run, write_run
from cableid.io.mcapfile import walk

ROBOT4 = make_robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])


@pytest.mark.parametrize("encoding", ["ros2", "json"])
@pytest.mark.parametrize(
    ("velocity", "tension", "command"),
    [(True, True, True), (False, True, True), (True, False, False), (False, False, False)],
)
def test_round_trip_exact(tmp_path, encoding, velocity, tension, command):
    run = make_run(velocity=velocity, tension=tension, command=command)
    path = write_run(tmp_path / "run.mcap", run, ROBOT4, encoding=encoding)
    back = read_run(path, ROBOT4)
    assert_same_run(run, back)  # float64 survives both encodings bit for bit
    assert back.velocity is None if not velocity else back.velocity.shape == (500, 4)
    assert not back.report.damaged
    assert back.report.streams["cable_state"].kept == 500
    assert ("command" in back.report.streams) == command


@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_shuffled_names_come_out_in_robot_order(tmp_path, encoding):
    run = make_run()
    order = [2, 0, 3, 1]
    shuffled = Run(
        t0_ns=run.t0_ns, cable_names=tuple(run.cable_names[i] for i in order), dimension=2,
        pose_t=run.pose_t, pose=run.pose, cable_t=run.cable_t, length=run.length[:, order],
        velocity=run.velocity[:, order], tension=run.tension[:, order],
        command_t=run.command_t, command=run.command[:, order])
    path = write_run(tmp_path / "s.mcap", shuffled, encoding=encoding)
    back = read_run(path, ROBOT4)
    assert back.cable_names == ("c1", "c2", "c3", "c4")
    assert_same_run(run, back)


def test_topic_map_round_trip(tmp_path):
    tm_file = tmp_path / "map.toml"
    tm_file.write_text('[topics]\npose = "/mocap/platform"\ncable_state = "/winch/joint_states"'
                       '\ncommand = "/winch/command"\n')
    tm = load_topic_map(tm_file)
    assert tm == TopicMap("/mocap/platform", "/winch/joint_states", "/winch/command")
    run = make_run()
    path = write_run(tmp_path / "m.mcap", run, encoding="ros2", topics=tm)
    assert_same_run(run, read_run(path, ROBOT4, topics=tm_file))
    assert_same_run(run, read_run(path, ROBOT4, topics=tm))
    path = write_run(tmp_path / "f.mcap", run, encoding="json", topics=tm_file)
    assert_same_run(run, read_run(path, ROBOT4, topics=tm))


def test_three_dimensional_pose(tmp_path):
    robot = make_robot([[0, 0, 5.0], [5, 0, 5], [0, 5, 5], [5, 5, 5]])
    run = make_run(dimension=3)
    back = read_run(write_run(tmp_path / "3d.mcap", run, robot), robot)
    assert back.pose.shape == (50, 3)
    assert_same_run(run, back)


def test_planar_robot_ignores_z(tmp_path):
    run = make_run(names=("c1", "c2", "c3"))
    robot = make_robot(THESIS_3_ACTUAL)
    back = read_run(write_run(tmp_path / "p.mcap", run, robot), robot)
    assert back.pose.shape == (50, 2)
    np.testing.assert_array_equal(back.pose, run.pose)


def test_times_relative_to_earliest_stamp(tmp_path):
    run = make_run()
    back = read_run(write_run(tmp_path / "t.mcap", run), ROBOT4)
    assert back.t0_ns == T0
    assert back.cable_t[0] == 0.0
    assert back.pose_t[0] == pytest.approx(3e-4, abs=1e-12)  # 300 us resolved at epoch scale
    assert back.duration == pytest.approx(0.499)


def test_writer_stores_robot_attachment_and_metadata(tmp_path):
    import tomllib

    from cableid.io.robotfile import robot_from_dict

    run = make_run()
    path = write_run(tmp_path / "a.mcap", run, ROBOT4, metadata={"controller": "pda", "k": 3})
    res = walk(path, lambda batch: None)
    assert res.footer and not res.truncated
    robot = robot_from_dict(tomllib.loads(res.attachments["robot.toml"].decode()))
    np.testing.assert_array_equal(robot.anchors, ROBOT4.anchors)
    meta = res.metadata["cableid.run"]
    assert meta["t0_ns"] == str(T0)
    assert meta["controller"] == "pda" and meta["k"] == "3"
    assert meta["cables"] == "c1,c2,c3,c4"


def test_writer_is_atomic(tmp_path):
    target = tmp_path / "keep.mcap"
    target.write_bytes(b"old")
    with pytest.raises(RunError, match="encoding"):
        write_run(target, make_run(), encoding="protobuf")
    bad = make_run()
    bad.pose = np.ones((3, 3, 3))  # breaks while writing
    with pytest.raises(Exception):  # noqa: B017 - any failure must leave the file alone
        write_run(target, bad)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.mcap"]


def test_to_pandas_one_stream(tmp_path):
    run = make_run()
    back = read_run(write_run(tmp_path / "f.mcap", run), ROBOT4)
    cs = back.to_pandas("cable_state")
    assert list(cs.columns[:5]) == ["c1.length", "c2.length", "c3.length", "c4.length",
                                    "c1.velocity"]
    assert cs.shape == (500, 12) and cs.index.name == "t"
    np.testing.assert_array_equal(cs.index.to_numpy(), back.cable_t)
    np.testing.assert_array_equal(cs["c3.tension"].to_numpy(), run.tension[:, 2])
    pose = back.to_pandas("pose")
    # the log's pose carries an orientation (identity here): quaternion and planar yaw
    assert list(pose.columns) == ["x", "y", "qx", "qy", "qz", "qw", "yaw"]
    assert pose.index.name == "t"
    np.testing.assert_array_equal(pose[["x", "y"]].to_numpy(), run.pose)
    np.testing.assert_array_equal(pose[["qx", "qy", "qz", "qw"]].to_numpy(),
                                  np.tile([0.0, 0.0, 0.0, 1.0], (len(pose), 1)))
    np.testing.assert_array_equal(pose["yaw"].to_numpy(), 0.0)
    command = back.to_pandas("command")
    assert list(command.columns) == ["c1.command", "c2.command", "c3.command", "c4.command"]
    np.testing.assert_array_equal(command.to_numpy(), run.command)
    with pytest.raises(RunError, match="stream must be one of pose, cable_state, command"):
        back.to_pandas("camera")


def test_to_pandas_without_optional_arrays():
    run = make_run(velocity=False, tension=False, command=False, dimension=3)
    assert list(run.to_pandas("cable_state").columns) == ["c1.length", "c2.length",
                                                          "c3.length", "c4.length"]
    assert list(run.to_pandas("pose").columns) == ["x", "y", "z"]
    empty = run.to_pandas("command")
    assert empty.shape == (0, 0) and empty.index.name == "t"
    frame = run.to_pandas()
    assert sorted(set(frame.columns.get_level_values("stream"))) == ["cable_state", "pose"]


def test_to_pandas_all_streams_on_the_union_of_times():
    run = make_run()
    frame = run.to_pandas()
    assert frame.columns.names == ["stream", "signal"]
    assert frame.index.name == "t" and frame.index.is_monotonic_increasing
    # cables and command at 1 kHz share their times, the pose at 100 Hz (+0.3 ms) does not
    assert len(frame) == 500 + 50
    assert ("pose", "x") in frame.columns and ("command", "c4.command") in frame.columns
    for stream in ("pose", "cable_state", "command"):
        one = frame[stream].dropna(how="all").rename_axis(columns=None)
        pd.testing.assert_frame_equal(one, run.to_pandas(stream))


# -- logs written by third-party libraries ----------------------------------------------------
@pytest.mark.parametrize("order", [None, [3, 1, 0, 2]])
def test_reads_mcap_ros2_writer(tmp_path, order):
    run = make_run()
    path = write_mcap_ros2(tmp_path / "third.mcap", run, order=order)
    assert_same_run(run, read_run(path, ROBOT4))


def test_reads_mcap_ros2_writer_lz4_and_uncompressed(tmp_path):
    from mcap.writer import CompressionType

    run = make_run(command=False)
    for comp in (CompressionType.LZ4, CompressionType.NONE):
        path = write_mcap_ros2(tmp_path / f"{comp.name}.mcap", run, compression=comp,
                               chunk_size=4096)
        assert_same_run(run, read_run(path, ROBOT4))


@pytest.mark.parametrize("use_chunking", [True, False])
def test_reads_plain_mcap_json_writer(tmp_path, use_chunking):
    run = make_run()
    path = write_mcap_json(tmp_path / "j.mcap", run, order=[1, 0, 3, 2],
                           use_chunking=use_chunking)
    assert_same_run(run, read_run(path, ROBOT4))


def test_reads_rosbags_rosbag2_mcap(tmp_path):
    """A rosbag2 MCAP written by the rosbags library, not by cableid nor mcap."""
    from io_helpers import stamps
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    PoseStamped = ts.types["geometry_msgs/msg/PoseStamped"]
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Pose = ts.types["geometry_msgs/msg/Pose"]
    Point = ts.types["geometry_msgs/msg/Point"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    run = make_run(velocity=False)
    order = [1, 3, 0, 2]
    names = [run.cable_names[i] for i in order]

    def header(ns):
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="w")

    bag = tmp_path / "bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cp = w.add_connection("/platform/pose", PoseStamped.__msgtype__, typestore=ts)
        cs = w.add_connection("/cables/state", JointState.__msgtype__, typestore=ts)
        cc = w.add_connection("/cables/command", JointState.__msgtype__, typestore=ts)
        items = []
        for k, ns in enumerate(stamps(run, run.pose_t)):
            msg = PoseStamped(header=header(ns), pose=Pose(
                position=Point(x=run.pose[k, 0], y=run.pose[k, 1], z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
            items.append((ns, 0, cp, msg))
        empty = np.empty(0)
        for k, ns in enumerate(stamps(run, run.cable_t)):
            items.append((ns, 1, cs, JointState(
                header=header(ns), name=names, position=run.length[k, order],
                velocity=empty, effort=run.tension[k, order])))
            items.append((ns, 2, cc, JointState(
                header=header(ns), name=names, position=empty, velocity=empty,
                effort=run.command[k, order])))
        for ns, _k, conn, msg in sorted(items, key=lambda x: (x[0], x[1])):
            w.write(conn, ns, ts.serialize_cdr(msg, conn.msgtype))
    (path,) = bag.glob("*.mcap")
    back = read_run(path, ROBOT4)
    assert back.velocity is None
    assert_same_run(run, back)


@pytest.mark.parametrize("encoding", ["ros2"])
def test_rosbags_anyreader_reads_cableid_log(tmp_path, encoding):
    from rosbags.highlevel import AnyReader

    run = make_run(n_cable=60, n_pose=6)
    path = write_run(tmp_path / "c.mcap", run, ROBOT4, encoding=encoding)
    got: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, ts, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            got.setdefault(conn.topic, []).append((ts, msg))
    assert {k: len(v) for k, v in got.items()} == {
        "/platform/pose": 6, "/cables/state": 60, "/cables/command": 60}
    ts0, pose0 = got["/platform/pose"][0]
    assert pose0.header.stamp.sec * 10**9 + pose0.header.stamp.nanosec == ts0 == T0 + 300_000
    assert pose0.pose.position.x == run.pose[0, 0]
    _, js = got["/cables/state"][7]
    assert list(js.name) == ["c1", "c2", "c3", "c4"]
    np.testing.assert_array_equal(js.position, run.length[7])
    np.testing.assert_array_equal(js.effort, run.tension[7])


def test_mixed_encodings_in_one_file(tmp_path):
    """Pose as JSON (foxglove.PoseInFrame), cables as CDR, in one file."""
    import json

    from io_helpers import stamps
    from mcap.writer import Writer

    from cableid.io import cdr
    from cableid.io.jsonfmt import dumps_pose

    run = make_run(command=False)
    ps, cs = np.array(stamps(run, run.pose_t)), np.array(stamps(run, run.cable_t))
    xyz = np.c_[run.pose, np.zeros(len(ps))]
    with open(tmp_path / "mix.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="")
        s1 = w.register_schema("foxglove.PoseInFrame", "jsonschema", json.dumps({}).encode())
        s2 = w.register_schema(cdr.JOINT_STATE, "ros2msg", cdr.JOINT_STATE_MSGDEF.encode())
        c1 = w.register_channel("/platform/pose", "json", s1)
        c2 = w.register_channel("/cables/state", "cdr", s2)
        for ns, data in zip(ps.tolist(), dumps_pose(ps, xyz), strict=True):
            w.add_message(c1, log_time=ns, data=data, publish_time=ns)
        rows = cdr.encode_joint_state(cs, run.cable_names, run.length, run.velocity,
                                      run.tension)
        for ns, row in zip(cs.tolist(), rows, strict=True):
            w.add_message(c2, log_time=ns, data=row.tobytes(), publish_time=ns)
        w.finish()
    back = read_run(tmp_path / "mix.mcap", ROBOT4)
    assert back.report.streams["pose"].encodings == ("json",)
    assert back.report.streams["cable_state"].encodings == ("cdr",)
    assert_same_run(run, back)


@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_third_party_validator_finds_nothing(tmp_path, encoding):
    """``pymcap-cli doctor`` (strict message order): no errors, warnings or infos."""
    import json
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("pymcap-cli")
    exe = exe if exe.exists() else shutil.which("pymcap-cli")
    if exe is None:
        pytest.skip("pymcap-cli not installed")
    path = write_run(tmp_path / "v.mcap", make_run(n_cable=300, n_pose=30), ROBOT4,
                     encoding=encoding)
    proc = subprocess.run([str(exe), "doctor", str(path), "--strict-message-order",
                           "--format", "jsonl"], capture_output=True, text=True, timeout=120)
    lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
    summary = [x for x in lines if x["type"] == "summary"][0]
    assert proc.returncode == 0, proc.stdout
    assert (summary["errors"], summary["warnings"], summary["info"]) == (0, 0, 0)
    assert summary["messages"] == 300 + 30 + 300


def test_run_checks_shapes():
    run = make_run()
    with pytest.raises(RunError, match=r"Run.length must have shape \(500, 4\)"):
        Run(t0_ns=0, cable_names=run.cable_names, dimension=2, pose_t=run.pose_t,
            pose=run.pose, cable_t=run.cable_t, length=run.length[:, :3])
    with pytest.raises(RunError, match="both"):
        Run(t0_ns=0, cable_names=run.cable_names, dimension=2, pose_t=run.pose_t,
            pose=run.pose, cable_t=run.cable_t, length=run.length, command_t=run.cable_t)
    with pytest.raises(RunError, match="dimension"):
        Run(t0_ns=0, cable_names=run.cable_names, dimension=4, pose_t=run.pose_t,
            pose=run.pose, cable_t=run.cable_t, length=run.length)


def test_progress_flag_off_a_terminal(tmp_path):
    run = make_run()
    assert_same_run(run, read_run(write_run(tmp_path / "p.mcap", run), ROBOT4, progress=True))
