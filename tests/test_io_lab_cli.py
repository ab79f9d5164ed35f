"""A lab's bag through the real command line (subprocesses): ``identify`` and ``log info`` on
rosbag2 directories written by rosbags' Writer, ``--suggest-topics``, and the contract's bad
inputs for the new topic-map keys (one clear line, exit 2, nothing written)."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest
from acceptance_helpers import T0_NS, Friction, RobotSpec, robot_toml, simulate_run
from bag_helpers import array_topic, joint_topic, pose_topic, write_bag
from conftest import assert_clean_error, run_cli

from cableid.io import TopicMap, load_robot, load_topic_map, read_run
from cableid.io.topics import PoseSettings

THESIS_3 = np.array([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
FRICTION = tuple(Friction(static_neg=-3.5 - 0.3 * i, coulomb_neg=-6.0 + 0.4 * i,
                          static_pos=2.5 + 0.5 * i, coulomb_pos=6.0 - 0.3 * i,
                          viscous=25.0 + 3.0 * i) for i in range(3))
TRUTH = RobotSpec("vertical-3cable", THESIS_3, 30.0, [0.0, -9.81], np.array([0.2, 0.1, -0.3]),
                  friction=FRICTION)
NOMINAL = replace(TRUTH, anchors=THESIS_3 + 0.3, offsets=np.zeros(3),
                  friction=(Friction(),) * 3)
ROT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # robot = ROT @ mocap
JOINTS = ("winch_left_joint", "camera_pan_joint", "winch_right_joint", "winch_top_joint")
DRUM = 0.03  # m: the encoders report the drum angle [rad], growing while reeling in
SENTINEL = "# an existing file that a failed command must leave as it was\n"

MAP = f'''
[topics]
pose = "/vicon/platform/platform"
cable_state = "/joint_states"
command = "/effort_controller/commands"
tension = "/load_cells"

[cables]
c1 = "winch_left_joint"
c2 = "winch_right_joint"
c3 = "winch_top_joint"

[arrays]
command = ["c3", "c1", "c2"]
tension = ["c1", "c2", "c3"]

[units]
length_scale = {-DRUM}

[pose]
rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
latency = 0.0
'''


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A 12-s run of a vertical 3-cable robot as a lab records it: Vicon TransformStamped in a
    Z-up frame, drum angles in rad with two unrelated joints on /joint_states, load cells on
    their own Float32MultiArray topic, commands as Float64MultiArray in another order, /tf
    with two child frames; a rosbag2 directory split into three files."""
    work = tmp_path_factory.mktemp("lab")
    sim = simulate_run(TRUTH, duration=12.0, center=[0.8, -3.0], amp=[3.5, 3.0],
                       freq=[0.11, 0.083], seed=5)
    tp = T0_NS + np.round(sim.pose_t * 1e9).astype(np.int64)
    tc = T0_NS + np.round(sim.cable_t * 1e9).astype(np.int64)
    mocap = sim.pose @ ROT  # ROT.T @ p, row-wise: the Z-up mocap's coordinates
    angle = -sim.position / DRUM
    rate = -sim.velocity / DRUM
    k = tc.size
    pos = np.c_[angle[:, 0], np.sin(sim.cable_t), angle[:, 1], angle[:, 2]]
    vel = np.c_[rate[:, 0], np.cos(sim.cable_t), rate[:, 1], rate[:, 2]]
    topics = [
        pose_topic("/vicon/platform/platform", "geometry_msgs/msg/TransformStamped", tp, mocap),
        pose_topic("/tf", "tf2_msgs/msg/TFMessage", tp, mocap, others=("camera",)),
        joint_topic("/joint_states", tc, JOINTS, pos, vel, None),
        array_topic("/effort_controller/commands", tc + 300_000, sim.command[:, [2, 0, 1]]),
        array_topic("/short_commands", tc + 300_000, sim.command[:, :2]),
        array_topic("/load_cells", tc[::2] + 100_000, sim.tension[::2], float32=True),
    ]
    assert k == 12_000
    bag = write_bag(work / "lab_2024-05-01_run3", topics, split=3)
    (work / "robot.toml").write_text(robot_toml(NOMINAL))
    (work / "topics.toml").write_text(MAP)
    return work, bag


def _map(work, text, name):
    path = work / name
    path.write_text(text)
    return path


def test_identify_a_split_bag_as_recorded(lab):
    work, bag = lab
    out = work / "cal.toml"
    proc = run_cli("identify", bag, "--robot", work / "robot.toml", "--topics",
                   work / "topics.toml", "--output", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    cal = tomllib.loads(out.read_text())
    assert cal["identification"]["log"] == str(bag)
    # latency = 0.0 in the map: taken as known
    assert (cal["identification"]["pose_latency"], cal["identification"]["pose_latency_std"]) \
        == (0.0, 0.0)
    for i, c in enumerate(cal["cables"]):
        err = np.abs(np.array(c["anchor"]) - TRUTH.anchors[i])
        assert err.max() < 5e-3, (c["name"], err)
        assert abs(c["length_offset"] - TRUTH.offsets[i]) < 5e-3
        assert "viscous_std" in c["friction"]  # friction from the load cells' own stream
    streams = cal["identification"]["damage"]
    assert streams["cable_state"]["ignored_joints"] == ["camera_pan_joint"]


def test_log_info_on_the_bag(lab):
    work, bag = lab
    proc = run_cli("log", "info", bag)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "rosbag2 directory, 3 files in time order (start times in metadata.yaml)" in out
    assert ("/joint_states: sensor_msgs/msg/JointState [cdr]; 12000 messages, 1000.0 Hz, "
            "0.000 to 11.999 s") in out
    assert "joints: winch_left_joint, camera_pan_joint, winch_right_joint, winch_top_joint" in out
    assert "child frames: camera (" in out and "platform (" in out
    assert "/load_cells: std_msgs/msg/Float32MultiArray [cdr]; 6000 messages, 500.0 Hz" in out
    assert "elements: 3 in 6000 messages" in out
    assert "pose: /platform/pose not in the log" in out
    proc = run_cli("log", "info", bag, "--topics", work / "topics.toml", "--robot",
                   work / "robot.toml")
    assert proc.returncode == 0, proc.stderr
    assert "joints ignored (not cables): camera_pan_joint" in proc.stdout
    assert "tension: /load_cells [cdr; std_msgs/msg/Float32MultiArray]" in proc.stdout


def test_suggested_topic_map_reads_the_bag(lab):
    work, bag = lab
    proc = run_cli("log", "info", bag, "--suggest-topics", "--robot", work / "robot.toml")
    assert proc.returncode == 0, proc.stderr
    path = _map(work, proc.stdout, "suggested.toml")
    tm = load_topic_map(path)  # valid TOML and a valid topic map
    assert tm.cable_state == "/joint_states"
    assert tm.pose in ("/vicon/platform/platform", "/tf")
    assert tm.command == "/effort_controller/commands" and tm.tension == "/load_cells"
    assert dict(tm.cables) == {"c1": "winch_left_joint", "c2": "winch_right_joint",
                               "c3": "winch_top_joint"}
    assert "CHECK" in proc.stdout
    robot = load_robot(work / "robot.toml")
    guessed = read_run(bag, robot, replace(tm, arrays={"command": ("c3", "c1", "c2")},
                                           length_scale=-DRUM,
                                           pose_settings=PoseSettings(rotation=ROT.tolist(),
                                                                      child_frame="platform")))
    hand = read_run(bag, robot, load_topic_map(work / "topics.toml"))
    np.testing.assert_array_equal(guessed.length, hand.length)
    np.testing.assert_array_equal(guessed.tension, hand.tension)
    np.testing.assert_array_equal(guessed.command, hand.command)


# -- bad input for the new keys: one clear line, exit 2, nothing written ------------------------
BAD = {
    "child_frame": (MAP.replace('pose = "/vicon/platform/platform"', 'pose = "/tf"')
                    .replace("[pose]\n", '[pose]\nchild_frame = "platfrom"\n'),
                    ["/tf", "no transform with child_frame_id 'platfrom'", "camera, platform"]),
    "short_array": (MAP.replace('command = "/effort_controller/commands"',
                                'command = "/short_commands"'),
                    ["/short_commands", "array of 2 elements is shorter than the cable list"]),
    "absent_joint": (MAP.replace('c2 = "winch_right_joint"', 'c2 = "winch_rigth_joint"'),
                     ["/joint_states", "c2 (joint winch_rigth_joint) missing"]),
    "scale_shape": (MAP.replace(f"length_scale = {-DRUM}", "length_scale = [0.03, 0.03, 0.03]"),
                    ["length_scale must be a number or a table of one number per cable"]),
    "scale_cables": (MAP.replace(f"length_scale = {-DRUM}", "length_scale = {c1 = -0.03}"),
                     ["length_scale table lacks cable(s) c2, c3"]),
    "reflection": (MAP.replace("[0.0, -1.0, 0.0]]", "[0.0, 1.0, 0.0]]"),
                   ["rotation is not a rotation", "reflection"]),
    "not_orthonormal": (MAP.replace("[0.0, -1.0, 0.0]]", "[0.0, -1.0, 0.5]]"),
                        ["rotation is not a rotation", "orthonormal"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_new_keys_one_line_exit_2_nothing_written(lab, case):
    work, bag = lab
    text, needles = BAD[case]
    tmap = _map(work, text, f"bad_{case}.toml")
    out = work / f"cal_{case}.toml"
    out.write_text(SENTINEL)
    proc = run_cli("identify", bag, "--robot", work / "robot.toml", "--topics", tmap,
                   "--output", out)
    assert proc.returncode == 2, proc.stderr
    assert_clean_error(proc, *needles)
    assert out.read_text() == SENTINEL
    assert not list(work.glob(f".cal_{case}.toml.*"))  # no temporary file left


def test_a_directory_that_is_not_a_bag(lab, tmp_path):
    work, bag = lab
    (tmp_path / "copy.mcap").write_bytes(next(bag.glob("*.mcap")).read_bytes())
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", tmp_path, "--robot", work / "robot.toml", "--output", out)
    assert_clean_error(proc, "directory without metadata.yaml", "rosbag2")
    assert not out.exists()
    proc = run_cli("log", "info", tmp_path)
    assert_clean_error(proc, "directory without metadata.yaml")


def test_python_face_reads_the_bag_like_the_cli(lab):
    work, bag = lab
    tm = TopicMap(pose="/tf", cable_state="/joint_states",
                  cables={"c1": "winch_left_joint", "c2": "winch_right_joint",
                          "c3": "winch_top_joint"}, length_scale=-DRUM,
                  pose_settings=PoseSettings(child_frame="platform", rotation=ROT.tolist()))
    run = read_run(bag, work / "robot.toml", tm)
    assert run.cable_names == ("c1", "c2", "c3") and run.pose.shape[1] == 2
    sim = simulate_run(TRUTH, duration=12.0, center=[0.8, -3.0], amp=[3.5, 3.0],
                       freq=[0.11, 0.083], seed=5)
    np.testing.assert_allclose(run.pose, sim.pose[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.length, sim.position, rtol=1e-12, atol=1e-12)


# -- a wrong topic map: the diagnosis names the key, not "too little motion" --------------------
@pytest.mark.parametrize(("case", "needles"), [
    ("no_scale", ["encoder lengths and the pose disagree", "drum angles [rad]",
                  "[units] length_scale = -0.03"]),
    ("no_rotation", ["along z but only", "a Z-up motion capture",
                     "[pose] rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]"]),
])
def test_wrong_units_or_frame_named_on_the_command_line(lab, case, needles):
    work, bag = lab
    text = (MAP.replace(f"[units]\nlength_scale = {-DRUM}\n", "") if case == "no_scale"
            else MAP.replace("rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]\n",
                             ""))
    assert text != MAP
    tmap = _map(work, text, f"wrong_{case}.toml")
    out = work / f"cal_{case}.toml"
    proc = run_cli("identify", bag, "--robot", work / "robot.toml", "--topics", tmap,
                   "--output", out)
    assert proc.returncode == 2, proc.stderr
    assert_clean_error(proc, *needles)
    assert "too little motion" not in proc.stderr and not out.exists()


def test_latency_estimated_by_default_on_a_bag(lab):
    work, bag = lab
    tmap = _map(work, MAP.replace("latency = 0.0", 'latency = "estimate"'), "estimate.toml")
    out = work / "cal_estimate.toml"
    proc = run_cli("identify", bag, "--robot", work / "robot.toml", "--topics", tmap,
                   "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert "pose latency: " in proc.stdout and "(estimated)" in proc.stdout
    table = tomllib.loads(out.read_text())["identification"]
    assert abs(table["pose_latency"]) < max(4 * table["pose_latency_std"], 1e-3)


def test_batch_takes_a_directory_of_bags_as_runs_named_after_them(lab, tmp_path):
    """A pipeline's logs input over a directory holding a rosbag2 bag: the bag is one run named
    after the bag (not its split files), and the calibrated file names the bag as its log."""
    work, bag = lab
    (tmp_path / "p.toml").write_text(f'''
name = "lab-bags"
[[inputs]]
name = "lab"
robot = "{work / 'robot.toml'}"
topics = "{work / 'topics.toml'}"
logs = ["{work}"]
[[steps]]
step = "identify"
[outputs]
plots = false
html = false
robots = true
''')
    from cableid.pipeline import load_pipeline
    from cableid.pipeline.spec import expand_runs

    spec = load_pipeline(tmp_path / "p.toml")
    assert spec.inputs[0].logs == (bag.resolve(),)
    assert [t.name for t in expand_runs(spec)] == ["lab/lab_2024-05-01_run3"]
    proc = run_cli("batch", tmp_path / "p.toml", "--out", tmp_path / "out", "--executor",
                   "serial", "--quiet")
    assert proc.returncode == 0, proc.stderr
    cal = list((tmp_path / "out").rglob("*.toml"))
    assert len(cal) == 1
    assert tomllib.loads(cal[0].read_text())["identification"]["log"] == str(bag.resolve())
