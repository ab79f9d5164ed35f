"""``read_run`` without a robot: cable names from the log, the dimension from the attached
robot file or the pose data; the checks that need a robot only when one is given."""

from __future__ import annotations

import numpy as np
import pytest
from acceptance_helpers import (
    COMMAND,
    STATE,
    T0_NS,
    RobotSpec,
    joint_msgs,
    pose_msgs,
    robot_toml,
    simulate_run,
    unrelated_msgs,
    write_mcap,
)
from conftest import make_robot
from io_helpers import assert_same_run, make_run, write_mcap_json, write_mcap_ros2
from io_helpers import joint_msgs as plain_joint_msgs
from io_helpers import pose_msgs as plain_pose_msgs

from cableid.errors import CableNameError, InputFileNotFoundError
from cableid.io import Run, read_run, save_robot, write_run
from cableid.io.reader import scan

ROBOT4 = make_robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])
ROBOT4_3D = make_robot([[0, 0, 5.0], [5, 0, 5], [0, 5, 5], [5, 5, 5]])


def _reordered(run: Run, order: list[int]) -> Run:
    """``run`` with its cable columns (and names) in ``order``."""
    def cols(a):
        return None if a is None else a[:, order]

    return Run(t0_ns=run.t0_ns, cable_names=tuple(run.cable_names[i] for i in order),
               dimension=run.dimension, pose_t=run.pose_t, pose=run.pose, cable_t=run.cable_t,
               length=cols(run.length), velocity=cols(run.velocity), tension=cols(run.tension),
               command_t=run.command_t, command=cols(run.command))


# -- logs cableid writes --------------------------------------------------------------------
@pytest.mark.parametrize("encoding", ["ros2", "json"])
@pytest.mark.parametrize("dimension", [2, 3])
def test_cableid_log_with_robot_attached(tmp_path, encoding, dimension):
    robot = ROBOT4 if dimension == 2 else ROBOT4_3D
    run = make_run(dimension=dimension)
    path = write_run(tmp_path / "a.mcap", run, robot, encoding=encoding)
    back = read_run(path)
    assert back.dimension == dimension and back.cable_names == ("c1", "c2", "c3", "c4")
    assert_same_run(run, back)
    assert scan(path).dimension_from == "attachment"


def test_attached_robot_gives_the_dimension_even_where_z_moves(tmp_path):
    """A spatial pose written with a planar robot attached reads as planar (z ignored), as
    it does with that robot given."""
    run = make_run(dimension=3)
    xy = Run(t0_ns=run.t0_ns, cable_names=run.cable_names, dimension=3, pose_t=run.pose_t,
             pose=run.pose, cable_t=run.cable_t, length=run.length)
    path = write_run(tmp_path / "z.mcap", xy, ROBOT4)
    back = read_run(path)
    assert back.dimension == 2
    np.testing.assert_array_equal(back.pose, run.pose[:, :2])
    assert_same_run(read_run(path, ROBOT4), back)


@pytest.mark.parametrize("dimension", [2, 3])
def test_without_attachment_the_pose_gives_the_dimension(tmp_path, dimension):
    run = make_run(dimension=dimension)
    path = write_run(tmp_path / "n.mcap", run)  # no robot: no attachment
    back = read_run(path)
    assert back.dimension == dimension
    assert_same_run(run, back)
    s = scan(path)
    assert (s.dimension, s.dimension_from) == (dimension, "pose")


def test_nan_z_does_not_make_a_planar_log_spatial(tmp_path):
    """z is 0 wherever it is finite: planar; the NaN sample's x, y are kept (z is not used)."""
    run = make_run()
    poses = [(ns, {"timestamp": {"sec": m["header"]["stamp"]["sec"],
                                 "nsec": m["header"]["stamp"]["nanosec"]},
                   "frame_id": "w", "pose": m["pose"]}) for ns, m in plain_pose_msgs(run)]
    poses[7][1]["pose"]["position"]["z"] = float("nan")
    back = read_run(write_mcap_json(tmp_path / "nan_z.mcap", run, pose_msgs_override=poses))
    assert back.dimension == 2 and not back.report.damaged
    assert_same_run(run, back)


def test_names_and_order_of_the_first_cable_state_message(tmp_path):
    run = make_run()
    order = [2, 0, 3, 1]
    path = write_run(tmp_path / "s.mcap", _reordered(run, order))
    back = read_run(path)
    assert back.cable_names == ("c3", "c1", "c4", "c2")
    assert_same_run(_reordered(run, order), back)
    assert_same_run(run, read_run(path, ROBOT4))  # a robot puts them in its order


@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_robot_and_topic_map_given_as_paths(tmp_path, encoding):
    from cableid.io import TopicMap

    tm = TopicMap("/mocap/platform", "/winch/joint_states", "/winch/command")
    run = make_run()
    path = write_run(tmp_path / "m.mcap", _reordered(run, [3, 2, 1, 0]), encoding=encoding,
                     topics=tm)
    (tmp_path / "map.toml").write_text('[topics]\npose = "/mocap/platform"\n'
                                       'cable_state = "/winch/joint_states"\n'
                                       'command = "/winch/command"\n')
    robot_file = save_robot(ROBOT4, tmp_path / "robot.toml")
    assert_same_run(run, read_run(path, robot_file, tmp_path / "map.toml"))
    assert_same_run(run, read_run(path, str(robot_file), tm))
    with pytest.raises(InputFileNotFoundError, match="robot file not found"):
        read_run(path, tmp_path / "nope.toml", tm)


# -- logs written by the mcap library -------------------------------------------------------
@pytest.mark.parametrize("order", [None, [3, 1, 0, 2]])
def test_mcap_ros2_writer_log(tmp_path, order):
    run = make_run()
    path = write_mcap_ros2(tmp_path / "third.mcap", run, order=order)
    back = read_run(path)
    expect = run if order is None else _reordered(run, order)
    assert back.dimension == 2
    assert_same_run(expect, back)


def test_command_in_another_order_follows_the_cable_state(tmp_path):
    """Each joint stream lists the cables its own way; the run's order is the cable state's."""
    run = make_run()
    cs = plain_joint_msgs(run, "cable_state", [1, 0, 3, 2])
    path = write_mcap_json(tmp_path / "o.mcap", run, order=[3, 2, 1, 0], joint_override=cs)
    back = read_run(path)
    assert back.cable_names == ("c2", "c1", "c4", "c3")
    assert_same_run(_reordered(run, [1, 0, 3, 2]), back)


def test_streams_naming_other_cables_are_an_error(tmp_path):
    run = make_run()
    msgs = plain_joint_msgs(run, "cable_state", None)
    msgs[40][1]["name"][2] = "winch9"
    with pytest.raises(CableNameError, match=r"/cables/state: cable name\(s\) winch9 not in "
                       r"the stream's first message.*c3 missing"):
        read_run(write_mcap_json(tmp_path / "bad.mcap", run, joint_override=msgs))
    renamed = make_run(names=("c1", "c2", "c3", "c5"), command=False)
    cs = plain_joint_msgs(renamed, "cable_state", None)
    path = write_mcap_json(tmp_path / "cmd.mcap", run, joint_override=cs)
    with pytest.raises(CableNameError, match=r"/cables/command: cable names c1, c2, c3, c4 do "
                       r"not match those of /cables/state \(c1, c2, c3, c5\)"):
        read_run(path)


# -- the acceptance tests' independent writer (mcap + mcap_ros2, random order per message) ----
PLANAR = RobotSpec("planar", np.array([[-15.0, -14.0], [17.0, -13.0], [1.0, 16.0]]), 50.0,
                   [0.0, 0.0], np.array([0.1, 0.0, -0.1]), cable_names=("w1", "w2", "w3"))
SPATIAL = RobotSpec("tetra", np.array([[6.0, 6.0, 6.0], [-6.0, -6.0, 6.0], [6.0, -6.0, -6.0],
                                       [-6.0, 6.0, -6.0]]), 20.0, [0.0, 0.0, -9.81],
                    np.zeros(4), tension_min=20.0, tension_max=3000.0)


@pytest.mark.parametrize(("spec", "encoding"), [(PLANAR, "cdr"), (PLANAR, "json"),
                                                (SPATIAL, "cdr")])
def test_independent_writer_log(tmp_path, spec, encoding):
    if spec.d == 2:
        sim = simulate_run(spec, duration=1.0, center=[0.8, -3.0], amp=[3.0, 2.5],
                           freq=[0.15, 0.12], seed=3, cable_rate=200.0)
    else:
        sim = simulate_run(spec, duration=1.0, center=[0.0, 0.0, 0.0], amp=[1.2, 1.2, 1.0],
                           freq=[0.13, 0.1, 0.17], seed=5, tension_level=60.0,
                           cable_rate=200.0)
    names = spec.names
    msgs = (pose_msgs(sim, encoding) + joint_msgs(sim, names, STATE, encoding, seed=1)
            + joint_msgs(sim, names, COMMAND, encoding, seed=2) + unrelated_msgs(0.0, 1.0))
    path = write_mcap(tmp_path / "ind.mcap", msgs)
    first = msgs[[m.stream for m in msgs].index(STATE)]  # the writer sorts by log time, stably
    back = read_run(path)
    assert back.cable_names == tuple(first.payload["name"])
    assert back.dimension == spec.d and back.t0_ns == T0_NS
    (tmp_path / "robot.toml").write_text(robot_toml(spec))
    with_robot = read_run(path, tmp_path / "robot.toml")
    assert with_robot.cable_names == names
    order = [back.cable_names.index(n) for n in names]
    expect = _reordered(back, order)
    assert expect.cable_names == names
    assert_same_run(with_robot, expect)
    np.testing.assert_array_equal(back.pose, sim.pose[:, : spec.d])
    np.testing.assert_allclose(with_robot.length, sim.position, rtol=0, atol=0)
