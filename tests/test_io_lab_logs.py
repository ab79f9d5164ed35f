"""A lab's log as it was recorded: rosbag2 directories (split too), the pose and array message
types labs publish, joint maps, units, the mocap frame and latency; bags written by rosbags'
Writer and JSON logs by the mcap library (never by cableid)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from bag_helpers import (
    T0,
    array_topic,
    frame_transform_json,
    joint_topic,
    merge,
    pose_topic,
    write_bag,
    write_json_mcap,
)
from conftest import make_robot
from io_helpers import random_quaternions

from cableid.errors import CableNameError, InputFileNotFoundError, LogError, TopicMapError
from cableid.io import (
    PoseSettings,
    Run,
    TopicMap,
    describe_log,
    is_log,
    log_duration,
    log_name,
    read_run,
    write_run,
)

ROBOT4 = make_robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])
ROBOT3D = make_robot([[6.0, 6.0, 6.0], [-6.0, -6.0, 6.0], [6.0, -6.0, -6.0], [-6.0, 6.0, -6.0]])
CABLES = ("c1", "c2", "c3", "c4")
POSE_TYPES = ["geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped",
              "tf2_msgs/msg/TFMessage", "nav_msgs/msg/Odometry",
              "geometry_msgs/msg/PoseWithCovarianceStamped"]


class Truth:
    """A 0.6 s run: cables at 1 kHz, pose at 100 Hz with orientation."""

    def __init__(self, seed=0, n_cable=600, n_pose=60, dimension=3):
        rng = np.random.default_rng(seed)
        self.tc = T0 + np.arange(n_cable) * 1_000_000
        self.tp = T0 + 300_000 + np.arange(n_pose) * 10_000_000
        self.xyz = rng.normal(size=(n_pose, 3)) * 3
        if dimension == 2:
            self.xyz[:, 2] = 0.0
        self.quat = random_quaternions(rng, n_pose, dimension)
        self.length = 10 + rng.random((n_cable, 4))
        self.velocity = rng.normal(size=(n_cable, 4))
        self.tension = 200 + 100 * rng.random((n_cable, 4))
        self.command = 200 + 100 * rng.random((n_cable, 4))

    def t(self, ns):
        return (np.asarray(ns) - T0) * 1e-9


def _joints(tr: Truth, name="/joint_states", effort=True, names=CABLES):
    return joint_topic(name, tr.tc, names, tr.length, tr.velocity, tr.tension if effort else None)


# -- pose types ---------------------------------------------------------------------------------
@pytest.mark.parametrize("msgtype", POSE_TYPES)
def test_every_ros_pose_type(tmp_path, msgtype):
    tr = Truth()
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/mocap", msgtype, tr.tp, tr.xyz, tr.quat, others=("camera", "gripper")),
        _joints(tr)])
    tm = TopicMap(pose="/mocap", cable_state="/joint_states",
                  pose_settings=PoseSettings(child_frame="platform"))
    run = read_run(bag, ROBOT3D, tm)
    np.testing.assert_array_equal(run.pose, tr.xyz)
    np.testing.assert_allclose(run.orientation, tr.quat, rtol=0, atol=4e-16)
    np.testing.assert_allclose(run.pose_t + (run.t0_ns - T0) * 1e-9, tr.t(tr.tp), atol=1e-9)
    np.testing.assert_array_equal(run.length, tr.length)
    np.testing.assert_array_equal(run.tension, tr.tension)
    assert run.tension_on_cable_times and run.source == str(bag)
    rep = run.report.streams["pose"]
    assert rep.types == (msgtype,) and not run.report.damaged
    if msgtype == "tf2_msgs/msg/TFMessage":
        assert rep.child_frame == "platform"


def test_tf_child_frame_chosen_unknown_or_ambiguous(tmp_path):
    tr = Truth()
    several = write_bag(tmp_path / "tf", [
        pose_topic("/tf", "tf2_msgs/msg/TFMessage", tr.tp, tr.xyz, tr.quat, others=("cam",)),
        _joints(tr)])
    tm = TopicMap(pose="/tf", cable_state="/joint_states")
    with pytest.raises(LogError, match=r"/tf carries the transforms of several child frames "
                                       r"\(cam, platform\).*\[pose\] child_frame"):
        read_run(several, ROBOT3D, tm)
    bad = TopicMap(pose="/tf", cable_state="/joint_states",
                   pose_settings=PoseSettings(child_frame="platfrom"))
    with pytest.raises(LogError, match=r"no transform with child_frame_id 'platfrom' \(child "
                                       r"frames on the topic: cam, platform\)"):
        read_run(several, ROBOT3D, bad)
    only = write_bag(tmp_path / "tf1", [
        pose_topic("/tf", "tf2_msgs/msg/TFMessage", tr.tp, tr.xyz, tr.quat), _joints(tr)])
    run = read_run(only, ROBOT3D, tm)  # one child frame on the topic: it is the platform
    np.testing.assert_array_equal(run.pose, tr.xyz)


@pytest.mark.parametrize("kind", ["foxglove.PoseInFrame", "foxglove.FrameTransform",
                                  "foxglove.FrameTransforms"])
def test_json_pose_types(tmp_path, kind):
    tr = Truth()
    if kind == "foxglove.PoseInFrame":
        poses = [(int(ns), {"timestamp": {"sec": int(ns) // 10**9, "nsec": int(ns) % 10**9},
                            "frame_id": "world",
                            "pose": {"position": dict(zip("xyz", p.tolist(), strict=True)),
                                     "orientation": dict(zip("xyzw", q.tolist(), strict=True))}})
                 for ns, p, q in zip(tr.tp, tr.xyz, tr.quat, strict=True)]
    else:
        poses = frame_transform_json(tr.tp, tr.xyz, tr.quat, many=kind.endswith("s"),
                                     others=("camera",))
    joints = [(int(ns), {"header": {"stamp": {"sec": int(ns) // 10**9,
                                              "nanosec": int(ns) % 10**9}, "frame_id": ""},
                         "name": list(CABLES), "position": tr.length[k].tolist(),
                         "velocity": [], "effort": []})
              for k, ns in enumerate(tr.tc)]
    log = write_json_mcap(tmp_path / "j.mcap", {"/pose": (kind, poses),
                                                "/cables": ("cableid.JointState", joints)})
    tm = TopicMap(pose="/pose", cable_state="/cables",
                  pose_settings=PoseSettings(child_frame="platform"))
    run = read_run(log, ROBOT3D, tm)
    np.testing.assert_array_equal(run.pose, tr.xyz)
    np.testing.assert_allclose(run.orientation, tr.quat, rtol=0, atol=4e-16)
    assert run.tension is None and run.velocity is None


# -- command and tension arrays, tension on its own stream ---------------------------------------
def test_float64_command_and_float32_tension_in_array_order(tmp_path):
    tr = Truth()
    order = ("c3", "c1", "c4", "c2")
    cols = [CABLES.index(c) for c in order]
    t_cmd = tr.tc + 200_000
    t_ten = tr.tc[::2] + 400_000  # load cells at 500 Hz
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/pose", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz, tr.quat),
        _joints(tr),  # its effort is not used: the tension stream replaces it
        array_topic("/forward_effort_controller/commands", t_cmd, tr.command[:, cols],
                    data_offset=2),
        array_topic("/load_cells", t_ten, tr.tension[::2][:, cols] + 5.0, float32=True)])
    tm = TopicMap(pose="/pose", cable_state="/joint_states",
                  command="/forward_effort_controller/commands", tension="/load_cells",
                  arrays={"command": order, "tension": order})
    run = read_run(bag, ROBOT3D, tm)
    np.testing.assert_array_equal(run.command, tr.command)
    np.testing.assert_allclose(run.command_t, tr.t(t_cmd) - (run.t0_ns - T0) * 1e-9, atol=1e-9)
    expect = (tr.tension[::2] + 5.0).astype(np.float32).astype(float)
    np.testing.assert_array_equal(run.tension, expect)
    assert run.tension_t.shape == (300,) and not run.tension_on_cable_times
    np.testing.assert_allclose(run.tension_t, tr.t(t_ten) - (run.t0_ns - T0) * 1e-9, atol=1e-9)
    assert list(run.to_pandas("tension").columns) == [f"{c}.tension" for c in CABLES]
    assert "c1.tension" not in run.to_pandas("cable_state").columns
    frame = run.to_pandas()
    assert ("tension", "c4.tension") in frame.columns
    # without [arrays], the elements are in the robot's cable order
    plain = TopicMap(pose="/pose", cable_state="/joint_states",
                     command="/forward_effort_controller/commands")
    run = read_run(bag, ROBOT3D, plain)
    np.testing.assert_array_equal(run.command, tr.command[:, cols])


def test_array_errors(tmp_path):
    tr = Truth()
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/pose", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr),
        array_topic("/cmd", tr.tc, tr.command[:, :3]),
        array_topic("/wide", tr.tc, np.c_[tr.command, tr.command])])
    tm = TopicMap(pose="/pose", cable_state="/joint_states", command="/cmd")
    with pytest.raises(LogError, match=r"/cmd: array of 3 elements is shorter than the cable "
                                       r"list \(4: c1, c2, c3, c4\)"):
        read_run(bag, ROBOT3D, tm)
    wide = TopicMap(pose="/pose", cable_state="/joint_states", command="/wide")
    with pytest.raises(LogError, match=r"array of 8 elements for 4 cables; say which element "
                                       r"is which cable with \[arrays\] command"):
        read_run(bag, ROBOT3D, wide)
    picked = TopicMap(pose="/pose", cable_state="/joint_states", command="/wide",
                      arrays={"command": ("c4", "c3", "c2", "c1")})
    run = read_run(bag, ROBOT3D, picked)  # the first four elements, named by [arrays]
    np.testing.assert_array_equal(run.command, tr.command[:, ::-1])
    missing = TopicMap(pose="/pose", cable_state="/joint_states", command="/wide",
                       arrays={"command": ("c4", "c3", "c9")})
    with pytest.raises(CableNameError, match=r"\[arrays\] command names c9, not cable\(s\) of "
                                             r"the run; lacks cable\(s\) c1, c2"):
        read_run(bag, ROBOT3D, missing)


# -- rosbag2 directories -----------------------------------------------------------------------
def test_split_bag_is_one_run_in_time_order(tmp_path):
    tr = Truth(n_cable=3000, n_pose=300)
    topics = [pose_topic("/tf", "tf2_msgs/msg/TFMessage", tr.tp, tr.xyz, tr.quat),
              _joints(tr), array_topic("/cmd", tr.tc, tr.command)]
    tm = TopicMap(pose="/tf", cable_state="/joint_states", command="/cmd")
    whole = read_run(write_bag(tmp_path / "whole", topics), ROBOT3D, tm)
    split = write_bag(tmp_path / "rec_2024", topics, split=3, shuffle_metadata=True)
    files = yaml.safe_load((split / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["relative_file_paths"]
    assert files == ["rec_2024_2.mcap", "rec_2024_1.mcap", "rec_2024_0.mcap"]  # listed backwards
    run = read_run(split, ROBOT3D, tm)
    for name in ("pose_t", "pose", "orientation", "cable_t", "length", "velocity", "tension",
                 "command_t", "command"):
        np.testing.assert_array_equal(getattr(run, name), getattr(whole, name), err_msg=name)
    assert run.report.streams["cable_state"].reordered == 0  # files read in time order
    assert not run.report.damaged
    assert log_name(split) == "rec_2024" and log_name(tmp_path / "x" / "a.mcap") == "a"
    assert is_log(split) and not is_log(tmp_path)
    duration = log_duration(split)
    assert duration == pytest.approx(2.9993, abs=1e-3)
    text = describe_log(split, tm, ROBOT3D).text
    assert ("rosbag2 directory, 3 files in time order (start times in metadata.yaml): "
            "rec_2024_0.mcap, rec_2024_1.mcap, rec_2024_2.mcap") in text


def test_bag_without_start_times_is_read_in_name_order(tmp_path):
    tr = Truth(n_cable=2000, n_pose=200)
    topics = [pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr)]
    bag = write_bag(tmp_path / "b", topics, split=2)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"].pop("files")
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    run = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states"))
    assert run.length.shape == (2000, 4) and run.report.streams["cable_state"].reordered == 0


def test_bad_bag_directories(tmp_path):
    tr = Truth()
    topics = [pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr)]
    bag = write_bag(tmp_path / "b", topics, split=2)
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "a.mcap").write_bytes((bag / "b_0.mcap").read_bytes())
    with pytest.raises(InputFileNotFoundError, match="directory without metadata.yaml"):
        read_run(plain)
    (bag / "b_1.mcap").rename(bag / "moved.mcap")
    with pytest.raises(InputFileNotFoundError, match=r"bag file listed in metadata.yaml not "
                                                     r"found: .*b_1.mcap"):
        read_run(bag)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["storage_identifier"] = "sqlite3"
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(LogError, match=r"storage 'sqlite3'.*ros2 bag convert"):
        read_run(bag)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(LogError, match="metadata.yaml: not valid YAML"):
        read_run(bag)


# -- joints: extra joints, other publishers, [cables] maps ---------------------------------------
def test_extra_joints_ignored_other_publishers_skipped_and_cables_mapped(tmp_path):
    tr = Truth()
    joints = ("winch_fl", "camera_pan_joint", "winch_fr", "winch_rl", "gripper", "winch_rr")
    cols = [0, 1, 2, 3]
    pos = np.c_[tr.length[:, 0], np.zeros(600), tr.length[:, 1:3], np.ones(600),
                tr.length[:, 3]]
    main = joint_topic("/joint_states", tr.tc, joints, pos)
    other = joint_topic("/joint_states", tr.tc[::10] + 5000, ("head_tilt", "head_pan"),
                        np.zeros((60, 2)))
    main = merge(main, other)
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), main])
    tm = TopicMap(pose="/p", cable_state="/joint_states",
                  cables={"c1": "winch_fl", "c2": "winch_fr", "c3": "winch_rl",
                          "c4": "winch_rr"})
    run = read_run(bag, ROBOT3D, tm)
    np.testing.assert_array_equal(run.length, tr.length[:, cols])
    rep = run.report.streams["cable_state"]
    assert rep.ignored_joints == ("camera_pan_joint", "gripper") and rep.skipped == 60
    assert rep.messages == 660 and rep.kept == 600 and not run.report.damaged
    # without a robot, the cables are those of [cables]
    assert read_run(bag, topics=tm).cable_names == CABLES
    # a [cables] entry naming a joint that is not there
    wrong = TopicMap(pose="/p", cable_state="/joint_states",
                     cables={"c1": "winch_front_left", "c2": "winch_fr", "c3": "winch_rl",
                             "c4": "winch_rr"})
    with pytest.raises(CableNameError, match=r"robot cable\(s\) c1 \(joint winch_front_left\) "
                                             r"missing from the message"):
        read_run(bag, ROBOT3D, wrong)
    with pytest.raises(CableNameError, match=r"\[cables\] names c9, not cable\(s\) of the robot"):
        read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states",
                                        cables={"c9": "winch_fl"}))
    none = TopicMap(pose="/p", cable_state="/joint_states")
    with pytest.raises(LogError, match=r"no message carries the cables' joints \(c1, c2, c3, "
                                       r"c4\); joints on the topic: camera_pan_joint"):
        read_run(bag, ROBOT3D, none)


def test_without_a_robot_the_most_common_joint_set_is_the_cables(tmp_path):
    tr = Truth()
    main = joint_topic("/js", tr.tc, CABLES, tr.length)
    other = joint_topic("/js", tr.tc[::10] - 1000, ("camera_pan", "gripper"), np.zeros((60, 2)))
    main = merge(other, main)  # a camera message is the first on the topic
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), main])
    run = read_run(bag, topics=TopicMap(pose="/p", cable_state="/js"))
    assert run.cable_names == CABLES and run.report.streams["cable_state"].skipped == 60


# -- units, frames, latency ----------------------------------------------------------------------
def test_length_scale_number_and_table(tmp_path):
    tr = Truth()
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr)])
    tm = TopicMap(pose="/p", cable_state="/joint_states", length_scale=-0.03)
    run = read_run(bag, ROBOT3D, tm)
    np.testing.assert_array_equal(run.length, tr.length * -0.03)
    np.testing.assert_array_equal(run.velocity, tr.velocity * -0.03)
    np.testing.assert_array_equal(run.tension, tr.tension)  # not a length
    scale = {"c1": 0.001, "c2": 0.002, "c3": -0.03, "c4": 1.0}
    tm = TopicMap(pose="/p", cable_state="/joint_states", length_scale=scale)
    run = read_run(bag, ROBOT3D, tm)
    np.testing.assert_array_equal(run.length, tr.length * np.array(list(scale.values())))
    short = TopicMap(pose="/p", cable_state="/joint_states", length_scale={"c1": 0.001})
    with pytest.raises(TopicMapError, match=r"length_scale table lacks cable\(s\) c2, c3, c4"):
        read_run(bag, ROBOT3D, short)


def test_vertical_robot_seen_by_a_z_up_mocap(tmp_path):
    """Robot frame = R mocap + t: the mocap sees the robot's vertical x-y plane as its x-z."""
    tr = Truth(dimension=2)
    rot = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    t = np.array([0.5, -1.0, 0.25])
    mocap_xyz = (tr.xyz - t) @ rot  # R^T (p - t), row-wise
    from scipy.spatial.transform import Rotation

    r = Rotation.from_matrix(rot)
    mocap_q = (r.inv() * Rotation.from_quat(tr.quat) * r).as_quat()
    mocap_xyz[7, 1] = np.nan  # a NaN depth (mocap y) only spoils robot z: not used
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/vicon/platform/platform", "geometry_msgs/msg/TransformStamped", tr.tp,
                   mocap_xyz, mocap_q), _joints(tr)])
    tm = TopicMap(pose="/vicon/platform/platform", cable_state="/joint_states",
                  pose_settings=PoseSettings(rotation=rot.tolist(), translation=t.tolist()))
    run = read_run(bag, ROBOT4, tm)
    np.testing.assert_allclose(run.pose, tr.xyz[:, :2], rtol=0, atol=1e-12)
    assert run.report.streams["pose"].nonfinite == 0
    yaw = np.arctan2(2 * tr.quat[:, 2] * tr.quat[:, 3], 1 - 2 * tr.quat[:, 2] ** 2)
    np.testing.assert_allclose(run.yaw, yaw, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(run.orientation * tr.quat, axis=1)), 1.0,
                               atol=1e-12)
    assert list(run.to_pandas("pose").columns) == ["x", "y", "qx", "qy", "qz", "qw", "yaw"]
    # without the rotation the robot's plane would be the mocap's x-y: wrong (and the NaN
    # depth now a NaN robot y)
    wrong = read_run(bag, ROBOT4, TopicMap(pose="/vicon/platform/platform",
                                           cable_state="/joint_states"))
    assert wrong.report.streams["pose"].nonfinite == 1
    assert np.abs(wrong.pose[:, 1] - np.delete(tr.xyz[:, 1], 7)).max() > 1.0


def test_known_latency_is_taken_out_of_the_pose_times(tmp_path):
    tr = Truth()
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr)])
    late = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states",
                                           pose_settings=PoseSettings(latency=0.012)))
    plain = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states"))
    assert late.pose_latency == 0.012 and plain.pose_latency is None
    shift = (late.pose_t + late.t0_ns * 1e-9) - (plain.pose_t + plain.t0_ns * 1e-9)
    np.testing.assert_allclose(shift, -0.012, atol=1e-6)


# -- writing and reading back what is new in a Run -----------------------------------------------
@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_round_trip_orientation_and_tension_of_its_own(tmp_path, encoding):
    tr = Truth()
    t0 = int(tr.tc[0])
    run = Run(t0_ns=t0, cable_names=CABLES, dimension=3, pose_t=tr.t(tr.tp), pose=tr.xyz,
              orientation=tr.quat, cable_t=tr.t(tr.tc), length=tr.length,
              tension=tr.tension[::3], tension_t=tr.t(tr.tc[::3]) + 2e-4)
    tm = TopicMap(tension="/cables/tension")
    with pytest.raises(Exception, match="give a topic map with a tension topic"):
        write_run(tmp_path / "no.mcap", run, encoding=encoding)
    back = read_run(write_run(tmp_path / "r.mcap", run, encoding=encoding, topics=tm),
                    ROBOT3D, tm)
    np.testing.assert_allclose(back.orientation, tr.quat, rtol=0, atol=4e-16)
    np.testing.assert_array_equal(back.tension, run.tension)
    np.testing.assert_allclose(back.tension_t, run.tension_t, atol=1e-9)
    assert back.velocity is None and not back.tension_on_cable_times


# -- damage that belongs to the reader -------------------------------------------------------------
def test_dead_load_cell_leaves_the_positions(tmp_path):
    tr = Truth()
    tension = tr.tension.copy()
    tension[:, 2] = np.nan  # load cell of c3 dead
    velocity = tr.velocity.copy()
    velocity[5:, 1] = np.nan  # the rate of c2 lost after 5 samples
    velocity[40, 3] = np.nan  # and one sporadic NaN of c4: that sample is dropped
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz),
        joint_topic("/js", tr.tc, CABLES, tr.length, velocity, tension)])
    run = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/js"))
    keep = np.arange(600) != 40
    np.testing.assert_array_equal(run.length, tr.length[keep])
    # only the dead columns are masked: the other cables' tensions and rates are kept
    assert run.tension is not None and run.velocity is not None
    assert np.isnan(run.tension[:, 2]).all() and np.isnan(run.velocity[5:, 1]).all()
    np.testing.assert_array_equal(run.tension[:, [0, 1, 3]], tr.tension[keep][:, [0, 1, 3]])
    np.testing.assert_array_equal(run.velocity[:, [0, 2, 3]], tr.velocity[keep][:, [0, 2, 3]])
    np.testing.assert_array_equal(run.velocity[:5, 1], tr.velocity[:5, 1])
    rep = run.report.streams["cable_state"]
    assert rep.kept == 599 and rep.nonfinite == 1 and rep.fields_dropped == ()
    assert rep.columns_masked == ("velocity of c2 (not finite in 99% of messages)",
                                  "effort of c3 (not finite in 100% of messages)")
    assert rep.to_dict()["columns_masked"] == list(rep.columns_masked)
    lines = run.report.lines()
    assert ("/js: effort of c3 (not finite in 100% of messages); masked for that cable, the "
            "other cables' values kept") in lines
    # every cable's column dead: the array is left out (the positions stay)
    bag2 = write_bag(tmp_path / "bag2", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz),
        joint_topic("/js", tr.tc, CABLES, tr.length, tr.velocity,
                    np.full_like(tr.tension, np.nan))])
    run = read_run(bag2, ROBOT3D, TopicMap(pose="/p", cable_state="/js"))
    assert run.tension is None and run.velocity is not None
    assert run.report.streams["cable_state"].fields_dropped[0].startswith(
        "effort (c1 not finite in 100% of messages")


def test_dead_column_of_a_command_stream_is_masked(tmp_path):
    tr = Truth()
    cmd = tr.tension.copy()
    cmd[100:, 1] = np.nan  # c2's command lost after 100 of 600 samples
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr),
        array_topic("/cmd", tr.tc, cmd)])
    run = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states",
                                          command="/cmd"))
    assert run.command is not None and run.command.shape == (600, 4)
    np.testing.assert_array_equal(run.command[:, [0, 2, 3]], cmd[:, [0, 2, 3]])
    assert np.isnan(run.command[100:, 1]).all()
    assert run.report.streams["command"].columns_masked == (
        "values of c2 (not finite in 83% of messages)",)
    assert not run.report.streams_dropped


def test_a_long_nan_stretch_is_masked_a_sporadic_nan_drops_its_sample(tmp_path):
    tr = Truth()
    tension = tr.tension.copy()
    tension[200:320, 0] = np.nan  # c1's load cell out for 20 % of the run
    tension[300:320, 0] = np.inf  # (saturated at its end)
    tension[[50, 450], 3] = np.nan  # two sporadic NaN of c4 (0.3 %)
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz),
        joint_topic("/js", tr.tc, CABLES, tr.length, tr.velocity, tension)])
    run = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/js"))
    keep = ~np.isin(np.arange(600), [50, 450])
    rep = run.report.streams["cable_state"]
    assert rep.nonfinite == 2 and rep.kept == 598
    assert rep.columns_masked == ("effort of c1 (not finite in 20% of messages)",)
    expect = tension[keep]
    expect[~np.isfinite(expect[:, 0]), 0] = np.nan
    np.testing.assert_array_equal(run.tension, expect)  # NaN where c1 was out


def test_unusable_command_stream_is_left_out_and_reported(tmp_path):
    tr = Truth()
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz), _joints(tr),
        array_topic("/cmd", tr.tc, np.full((600, 4), np.nan))])
    run = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states",
                                          command="/cmd"))
    assert run.command is None and run.report.damaged
    assert run.report.streams_dropped == {
        "command": "topic /cmd (command stream) not used: c1 not finite in 100% of messages, "
                   "c2 not finite in 100% of messages, c3 not finite in 100% of messages, c4 "
                   "not finite in 100% of messages"}
    assert run.report.to_dict()["streams_dropped"]["command"].startswith("topic /cmd")


def test_absurd_stamps_are_damaged_samples_not_the_time_span(tmp_path):
    tr = Truth()
    stamps = tr.tp.copy()
    stamps[10] = (2**31 - 1) * 10**9  # pose stamp changed to the largest CDR time
    stamps[20] = 5 * 10**9  # and one near the epoch
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", stamps, tr.xyz, log_ns=tr.tp),
        _joints(tr)])
    run = read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states"))
    assert run.report.streams["pose"].stamp_outliers == 2
    assert run.pose.shape == (58, 3) and run.duration < 1.0
    assert any("stamps far (over an hour) from the rest" in ln for ln in run.report.lines())
    # JSON: a sec of 2**62 would wrap int64
    joints = [(int(ns), {"header": {"stamp": {"sec": int(ns) // 10**9, "nanosec":
                                              int(ns) % 10**9}, "frame_id": ""},
                         "name": list(CABLES), "position": tr.length[k].tolist()})
              for k, ns in enumerate(tr.tc)]
    joints[3][1]["header"]["stamp"]["sec"] = 2**62
    joints[4][1]["header"]["stamp"]["sec"] = 2**70  # beyond int64
    joints[5][1]["header"]["stamp"]["sec"] = "soon"
    poses = frame_transform_json(tr.tp, tr.xyz, tr.quat)
    log = write_json_mcap(tmp_path / "j.mcap", {"/p": ("foxglove.FrameTransform", poses),
                                                "/js": ("cableid.JointState", joints)})
    run = read_run(log, ROBOT3D, TopicMap(pose="/p", cable_state="/js"))
    assert run.report.streams["cable_state"].stamp_outliers == 3
    assert run.length.shape == (597, 4) and run.duration < 1.0


def test_streams_of_different_clocks(tmp_path):
    tr = Truth()
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp - T0 + 10**9, tr.xyz,
                   log_ns=tr.tp), _joints(tr)])
    with pytest.raises(LogError, match=r"pose stream \(/p\) and the cable state "
                                       r"\(/joint_states\) are \d+ s apart: their stamps come "
                                       r"from different clocks"):
        read_run(bag, ROBOT3D, TopicMap(pose="/p", cable_state="/joint_states"))


def test_a_rigid_platform_needs_the_orientation(tmp_path):
    from dataclasses import replace as dc_replace

    tr = Truth()
    quat = tr.quat.copy()
    quat[4] = 0.0  # not a rotation: for a rigid platform the sample is damaged
    bag = write_bag(tmp_path / "bag", [
        pose_topic("/p", "geometry_msgs/msg/PoseStamped", tr.tp, tr.xyz, quat), _joints(tr)])
    tm = TopicMap(pose="/p", cable_state="/joint_states")
    point = read_run(bag, ROBOT3D, tm)  # a point mass does not need it: left out whole
    assert point.orientation is None and point.pose.shape == (60, 3)
    assert point.report.streams["pose"].orientation_invalid == 1
    att = np.array([[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [-0.1, -0.1, 0.0], [0.1, -0.1, 0.0]])
    rigid = dc_replace(ROBOT3D, platform="rigid", inertia=np.eye(3) * 0.1,
                       gravity=np.array([0.0, 0.0, -9.81]), cables=tuple(
        dc_replace(c, attachment=att[i]) for i, c in enumerate(ROBOT3D.cables)))
    run = read_run(bag, rigid, tm)
    assert run.pose.shape == (59, 3) and run.orientation.shape == (59, 4)
    rep = run.report.streams["pose"]
    assert rep.orientation_invalid == 1 and rep.nonfinite == 0
    same = np.abs(np.sum(run.orientation * np.delete(tr.quat, 4, axis=0), axis=1))
    np.testing.assert_allclose(same, 1.0, atol=1e-15)  # the same rotations (q or -q)
    joints = [(int(ns), {"header": {"stamp": {"sec": int(ns) // 10**9, "nanosec":
                                              int(ns) % 10**9}, "frame_id": ""},
                         "name": list(CABLES), "position": tr.length[k].tolist()})
              for k, ns in enumerate(tr.tc)]
    poses = [(int(ns), {"timestamp": {"sec": int(ns) // 10**9, "nsec": int(ns) % 10**9},
                        "pose": {"position": {"x": 1.0, "y": 2.0, "z": 3.0}}})
             for ns in tr.tp]
    log = write_json_mcap(tmp_path / "j.mcap", {"/p": ("foxglove.PoseInFrame", poses),
                                                "/js": ("cableid.JointState", joints)})
    with pytest.raises(LogError, match="platform is rigid, so the pose stream must carry the "
                                       "orientation"):
        read_run(log, rigid, TopicMap(pose="/p", cable_state="/js"))
