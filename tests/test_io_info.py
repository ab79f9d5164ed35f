"""``cableid log info`` through the real CLI: descriptions, damage reports, clean errors."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_clean_error, make_robot, run_cli
from io_helpers import make_run, pose_msgs, write_mcap_json

from cableid.io import Run, log_info_text, write_run
from cableid.io.robotfile import save_robot

ROBOT4 = make_robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])


@pytest.fixture
def files(tmp_path):
    robot = save_robot(ROBOT4, tmp_path / "robot.toml")
    log = write_run(tmp_path / "run.mcap", make_run(), ROBOT4)
    return tmp_path, robot, log


def test_info_describes_streams(files):
    tmp, robot, log = files
    proc = run_cli("log", "info", log, "--robot", robot)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "cable_state: /cables/state [cdr; sensor_msgs/msg/JointState]" in out
    assert "rate 1000.0 Hz" in out and "rate 100.0 Hz" in out
    assert "samples: 500 kept of 500 messages" in out
    assert "damage: none" in out and "footer: yes" in out
    assert "attachments: robot.toml" in out
    assert "dimension: 2 (from the robot file)" in out
    proc = run_cli("log", "info", log)
    assert proc.returncode == 0, proc.stderr
    assert "dimension: 2 (from the robot file attached to the log)" in proc.stdout


def test_info_reports_gaps_and_damage_in_process(tmp_path):
    run = make_run(command=False)
    keep = np.ones(500, bool)
    keep[200:260] = False  # 60 ms without cable messages
    run.length[5, 0] = np.nan
    gappy = Run(t0_ns=run.t0_ns, cable_names=run.cable_names, dimension=2, pose_t=run.pose_t,
                pose=run.pose, cable_t=run.cable_t[keep], length=run.length[keep],
                velocity=None, tension=None)
    text = log_info_text(write_run(tmp_path / "g.mcap", gappy))
    assert "gaps: 1 longer than 3x the median period (1.00 ms); longest 61.0 ms" in text
    assert "1 NaN/inf dropped" in text
    assert "velocity: no; tension: no" in text
    assert "command: /cables/command not in the log" in text
    assert "dimension: 2 (from the pose data)" in text


def test_info_truncated_log_is_usable(files):
    tmp, robot, _ = files
    big = write_run(tmp / "big.mcap", make_run(n_cable=20000, n_pose=2000), ROBOT4)
    data = big.read_bytes()
    cut = tmp / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    proc = run_cli("log", "info", cut, "--robot", robot)
    assert proc.returncode == 0, proc.stderr
    assert "footer: no; TRUNCATED at byte" in proc.stdout
    assert "cut in the middle" in proc.stdout


def test_info_with_topic_map(files):
    tmp, robot, _ = files
    from cableid.io import TopicMap

    tm = TopicMap("/mocap/platform", "/winch/joint_states", "/winch/command")
    log = write_run(tmp / "m.mcap", make_run(), topics=tm)
    (tmp / "map.toml").write_text('[topics]\npose = "/mocap/platform"\n'
                                  'cable_state = "/winch/joint_states"\n'
                                  'command = "/winch/command"\n')
    proc = run_cli("log", "info", log, "--topics", tmp / "map.toml", "--robot", robot)
    assert proc.returncode == 0, proc.stderr
    assert "pose: /mocap/platform" in proc.stdout
    # default topics not there (issue 11: the newcomer's first tool lists what is in the log
    # instead of refusing): every topic with its type, count, rate and joints; exit 0
    proc = run_cli("log", "info", log, "--robot", robot)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert ("  /winch/joint_states: sensor_msgs/msg/JointState [cdr]; 500 messages, 1000.0 Hz, "
            "0.000 to 0.499 s") in out
    assert "    joints: c1, c2, c3, c4" in out
    assert "  /mocap/platform: geometry_msgs/msg/PoseStamped [cdr]; 50 messages" in out
    assert "pose: /platform/pose not in the log (give its topic in a topic map" in out
    assert "cable_state: /cables/state not in the log" in out
    # a topic map that names a missing topic: the listing, then one clean error line
    (tmp / "bad_map.toml").write_text('[topics]\npose = "/vicon/platform"\n'
                                      'cable_state = "/winch/joint_states"\n')
    proc = run_cli("log", "info", log, "--topics", tmp / "bad_map.toml")
    assert_clean_error(proc, "/vicon/platform", "not in the log", "/winch/joint_states")
    assert "  /winch/joint_states: sensor_msgs/msg/JointState" in proc.stdout


# -- bad input: one clean line on stderr, non-zero exit -----------------------------------------
def test_missing_file(files):
    tmp, robot, _ = files
    assert_clean_error(run_cli("log", "info", tmp / "nope.mcap"), "not found", "nope.mcap")
    assert_clean_error(run_cli("log", "info", tmp), "directory")


def test_not_mcap_and_empty(files):
    tmp, robot, _ = files
    (tmp / "notes.mcap").write_text("not a log\n")
    (tmp / "empty.mcap").write_bytes(b"")
    assert_clean_error(run_cli("log", "info", tmp / "notes.mcap"), "not an MCAP file")
    assert_clean_error(run_cli("log", "info", tmp / "empty.mcap"), "empty")


def test_bad_topic_map(files):
    tmp, robot, log = files
    (tmp / "bad.toml").write_text('[topics]\ncamera = "/x"\n')
    assert_clean_error(run_cli("log", "info", log, "--topics", tmp / "bad.toml"),
                       "unknown key", "camera")


def test_cable_names_do_not_match(files):
    tmp, robot, log = files
    r5 = save_robot(make_robot(np.r_[ROBOT4.anchors, [[0.0, 25.0]]]), tmp / "r5.toml")
    assert_clean_error(run_cli("log", "info", log, "--robot", r5), "/cables/state", "c5")


def test_missing_field(files):
    tmp, robot, _ = files
    run = make_run(command=False)
    poses = [(ns, {"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "w"})
             for ns, _ in pose_msgs(run)]
    log = write_mcap_json(tmp / "f.mcap", run, pose_msgs_override=poses)
    assert_clean_error(run_cli("log", "info", log, "--robot", robot), "/platform/pose",
                       "pose.position.x")


def test_stream_without_valid_samples(files):
    tmp, robot, _ = files
    run = make_run(command=False)
    run.pose[:] = np.inf
    log = write_run(tmp / "inf.mcap", run)
    assert_clean_error(run_cli("log", "info", log, "--robot", robot), "/platform/pose",
                       "no valid samples")
