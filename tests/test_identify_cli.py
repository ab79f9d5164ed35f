"""``cableid identify`` through the real command line, on logs from cableid and third parties."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from conftest import THESIS_4_ACTUAL, THESIS_4_INITIAL, assert_clean_error, make_robot, run_cli

from cableid.io import write_run
from cableid.io.robotfile import load_robot, save_robot
from cableid.model.robot import StribeckFriction
from cableid.simulation.synthetic import synthetic_run

FR = StribeckFriction(static_neg=-3.0, coulomb_neg=-5.0, static_pos=3.0, coulomb_pos=5.0,
                      viscous=20.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                      deadband=0.002)
OFFSETS = np.array([0.3, -0.2, 0.5, 0.1])


@pytest.fixture(scope="module")
def truth():
    return make_robot(THESIS_4_ACTUAL, tmin=50.0, offsets=OFFSETS).with_friction([FR] * 4)


@pytest.fixture(scope="module")
def files(tmp_path_factory, truth):
    """A ROS 2 log written by cableid, a nominal robot file, and the run."""
    d = tmp_path_factory.mktemp("ident")
    run = synthetic_run(truth, duration=15.0, seed=11, cable_rate=200.0)
    log = write_run(d / "run.mcap", run, truth, encoding="ros2")
    nominal = (truth.with_anchors(np.array(THESIS_4_INITIAL)).with_length_offsets(np.zeros(4))
               .with_friction([FR.with_theta([-1, -1, 1, 1, 5])] * 4))
    robot = save_robot(nominal, d / "nominal.toml")
    return d, log, robot, run


def _write_third_party_json(path, run, names, topics=("/platform/pose", "/cables/state",
                                                      "/cables/command"), order=None):
    """The contract's JSON encoding written with the mcap library only (no cableid code)."""
    from mcap.writer import Writer

    order = list(range(len(names))) if order is None else order
    items = []
    for t, p in zip(run.pose_t, run.pose, strict=True):
        ns = run.t0_ns + int(round(t * 1e9))
        msg = {"timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9}, "frame_id": "world",
               "pose": {"position": {"x": p[0], "y": p[1], "z": 0.0},
                        "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}}
        items.append((ns, 0, msg))
    for k, t in enumerate(run.cable_t):
        ns = run.t0_ns + int(round(t * 1e9))
        msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                          "frame_id": ""},
               "name": [names[i] for i in order],
               "position": [float(run.length[k, i]) for i in order],
               "velocity": [],
               "effort": [float(run.tension[k, i]) for i in order]}
        items.append((ns, 1, msg))
    for k, t in enumerate(run.command_t):
        ns = run.t0_ns + int(round(t * 1e9))
        msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                          "frame_id": ""},
               "name": [names[i] for i in order], "position": [], "velocity": [],
               "effort": [float(run.command[k, i]) for i in order]}
        items.append((ns, 2, msg))
    items.sort(key=lambda x: x[0])
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="third-party")
        s_pose = w.register_schema("foxglove.PoseInFrame", "jsonschema",
                                   json.dumps({"type": "object"}).encode())
        s_joint = w.register_schema("cableid.JointState", "jsonschema",
                                    json.dumps({"type": "object"}).encode())
        ch = [w.register_channel(topics[0], "json", s_pose),
              w.register_channel(topics[1], "json", s_joint),
              w.register_channel(topics[2], "json", s_joint)]
        for seq, (ns, c, msg) in enumerate(items):
            w.add_message(ch[c], log_time=ns, publish_time=ns, sequence=seq,
                          data=json.dumps(msg).encode())
        w.finish()
    return path


def _check_calibrated(path, truth, tol=3e-3):
    cal = load_robot(path)
    assert np.abs(cal.anchors - truth.anchors).max() < tol
    assert np.abs(cal.length_offsets - truth.length_offsets).max() < tol
    raw = tomllib.loads(path.read_text())
    c0 = raw["cables"][0]
    assert len(c0["anchor_std"]) == 2 and c0["length_offset_std"] > 0
    ident = raw["identification"]
    for key in ("log", "estimator", "samples_used", "residual_rms", "damage", "noise"):
        assert key in ident
    return cal, raw


def test_identify_cableid_ros2_log(files, truth):
    d, log, robot, _ = files
    out = d / "cal.toml"
    rep = d / "report"
    proc = run_cli("identify", log, "--robot", robot, "--output", out, "--report", rep)
    assert proc.returncode == 0, proc.stderr
    assert "wrote" in proc.stdout
    cal, raw = _check_calibrated(out, truth)
    assert raw["identification"]["method"] in ("joint", "kinematic")
    for c in cal.cables:  # friction from the load cells
        assert c.friction.viscous == pytest.approx(20.0, rel=0.15)
        assert c.friction.coulomb_neg == pytest.approx(-5.0, rel=0.15)
        assert c.friction.viscous_std > 0
    for name in ("history.png", "residuals.png", "anchors.png", "report.md", "estimates.mcap"):
        assert (rep / name).stat().st_size > 0
    from mcap.reader import make_reader

    with open(rep / "estimates.mcap", "rb") as fh:
        msgs = list(make_reader(fh).iter_messages(topics=["/identification/estimates"]))
    assert len(msgs) > 10
    last = json.loads(msgs[-1][2].data)
    assert last["estimate"]["c1_anchor_x"] == pytest.approx(-15.0, abs=3e-3)


def test_identify_third_party_json_log_with_topic_map(tmp_path, files, truth):
    _, _, robot, run = files
    topics = ("/mocap/platform", "/winch/joint_states", "/winch/command")
    log = _write_third_party_json(tmp_path / "tp.mcap", run, truth.cable_names, topics,
                                  order=[2, 0, 3, 1])
    tmap = tmp_path / "topics.toml"
    tmap.write_text('[topics]\npose = "/mocap/platform"\ncable_state = "/winch/joint_states"\n'
                    'command = "/winch/command"\n')
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", robot, "--output", out, "--topics", tmap,
                   "--quiet")
    assert proc.returncode == 0, proc.stderr
    cal, _ = _check_calibrated(out, truth)
    # no velocity arrays: cable rates come from the smoothed platform motion
    assert cal.cables[1].friction.viscous == pytest.approx(20.0, rel=0.15)


@pytest.mark.parametrize("method", ["rls"])
def test_identify_methods(tmp_path, files, truth, method):
    _, log, robot, _ = files
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", robot, "--output", out, "--method", method,
                   "-q")
    assert proc.returncode == 0, proc.stderr
    cal = load_robot(out)
    assert cal.identification["method"] == method
    assert np.abs(cal.anchors - truth.anchors).max() < 0.02


# -- damaged but usable ------------------------------------------------------------------------
def test_truncated_and_nonfinite_log_is_used_and_reported(tmp_path, truth, files):
    _, _, robot, _ = files
    run = synthetic_run(truth, duration=12.0, seed=12, cable_rate=200.0)
    run.pose[[5, 50]] = np.nan
    run.length[7, 2] = np.inf
    log = write_run(tmp_path / "dmg.mcap", run, truth, encoding="ros2")
    data = log.read_bytes()
    log.write_bytes(data[: int(len(data) * 0.8)])  # cut off mid-write: no summary, no footer
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", robot, "--output", out, "-q")
    assert proc.returncode == 0, proc.stderr
    assert "truncated" in proc.stderr and "NaN" in proc.stderr
    raw = tomllib.loads(out.read_text())
    dmg = raw["identification"]["damage"]
    assert dmg["truncated"] is True
    assert dmg["pose"]["nonfinite_dropped"] == 2
    assert dmg["cable_state"]["nonfinite_dropped"] == 1
    assert np.abs(load_robot(out).anchors - truth.anchors).max() < 5e-3


# -- bad input -----------------------------------------------------------------------------------
def test_missing_log(tmp_path, files):
    _, _, robot, _ = files
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", tmp_path / "nope.mcap", "--robot", robot, "--output", out)
    assert_clean_error(proc, "nope.mcap")
    assert not out.exists()


def test_not_mcap(tmp_path, files):
    _, _, robot, _ = files
    bad = tmp_path / "bad.mcap"
    bad.write_text("this is not an mcap file\n" * 10)
    out = tmp_path / "cal.toml"
    assert_clean_error(run_cli("identify", bad, "--robot", robot, "--output", out), "mcap")
    assert not out.exists()


def test_invalid_robot_fails_before_the_log(tmp_path):
    robot = tmp_path / "bad.toml"
    robot.write_text('name = "x"\ndimension = 2\nmass = -1.0\ngravity = [0.0, 0.0]\n')
    out = tmp_path / "cal.toml"
    # the log does not exist either: the robot file is reported, it is read first
    proc = run_cli("identify", tmp_path / "missing.mcap", "--robot", robot, "--output", out)
    assert_clean_error(proc, "bad.toml")
    assert not out.exists()


def test_wrong_vector_size_and_bounds_in_robot(tmp_path, files, truth):
    _, log, _, _ = files
    text = (tmp_path / "r.toml")
    save_robot(truth, text)
    raw = text.read_text().replace("tension_min = 50.0", "tension_min = 5000.0", 1)
    text.write_text(raw)
    proc = run_cli("identify", log, "--robot", text, "--output", tmp_path / "o.toml")
    assert_clean_error(proc, "tension_min")


def test_cable_names_do_not_match(tmp_path, files):
    _, log, _, _ = files
    other = make_robot(THESIS_4_ACTUAL, tmin=50.0)
    import dataclasses

    other = dataclasses.replace(other, cables=tuple(
        dataclasses.replace(c, name=f"winch{i}") for i, c in enumerate(other.cables)))
    robot = save_robot(other, tmp_path / "other.toml")
    out = tmp_path / "cal.toml"
    assert_clean_error(run_cli("identify", log, "--robot", robot, "--output", out), "winch")
    assert not out.exists()


def test_missing_topic(tmp_path, files, truth):
    _, _, robot, _ = files
    run = synthetic_run(truth, duration=3.0, cable_rate=100.0)
    log = _write_third_party_json(tmp_path / "tp.mcap", run, truth.cable_names,
                                  ("/platform/pose", "/other/state", "/cables/command"))
    out = tmp_path / "cal.toml"
    assert_clean_error(run_cli("identify", log, "--robot", robot, "--output", out),
                       "/cables/state")
    assert not out.exists()


def test_too_little_motion_leaves_existing_output(tmp_path, truth, files):
    _, _, robot, _ = files
    still = synthetic_run(truth, trajectory=lambda t: np.zeros((t.size, 2)) + [0.8, -4.3],
                          duration=5.0, cable_rate=100.0)
    log = write_run(tmp_path / "still.mcap", still, truth)
    out = tmp_path / "cal.toml"
    out.write_text("keep me\n")
    proc = run_cli("identify", log, "--robot", robot, "--output", out)
    assert_clean_error(proc, "too little motion")
    assert out.read_text() == "keep me\n"


def test_unknown_method(tmp_path, files):
    _, log, robot, _ = files
    proc = run_cli("identify", log, "--robot", robot, "--output", tmp_path / "o.toml",
                   "--method", "magic")
    assert_clean_error(proc, "magic")
    assert not (tmp_path / "o.toml").exists()


def test_cli_runner_in_process(tmp_path, files, truth):
    """The typer command through CliRunner (the thin CLI maps to identify_files)."""
    from typer.testing import CliRunner

    from cableid.cli import app

    _, log, robot, _ = files
    out = tmp_path / "cal.toml"
    res = CliRunner().invoke(app, ["identify", str(log), "--robot", str(robot), "--output",
                                   str(out), "--method", "kinematic"])
    assert res.exit_code == 0, res.output
    assert "identified" in res.output
    assert np.abs(load_robot(out).anchors - truth.anchors).max() < 3e-3
