"""Pose latency identified with the other parameters, the residuals' lag when it was taken as
known, and the diagnoses that name wrong units or a wrong frame instead of "too little
motion"."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cableid.errors import LengthPoseMismatchError
from cableid.identification import identify
from cableid.io import load_robot
from cableid.io.run import DamageReport, StreamReport
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.synthetic import synthetic_run

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]
TRUTH = load_robot(REPO / "data/robots/lab4_vertical_actual.toml")
NOMINAL = load_robot(REPO / "data/robots/lab4_vertical_nominal.toml")


@pytest.fixture(scope="module")
def late():
    """60 s of multisine motion, the camera 12 ms behind the encoders; latency unknown."""
    run = synthetic_run(TRUTH, duration=60.0, seed=3, trajectory="multisine",
                        noise=SensorNoise(pose_latency=0.012))
    return replace(run, pose_latency=None)


@pytest.fixture(scope="module")
def estimated(late):
    return identify(late, NOMINAL)


def test_latency_is_a_parameter_group_estimated_with_the_geometry(estimated):
    r = estimated
    assert r.names[-1 - 5 * 4] == "pose_latency"  # last of the fit's groups, before friction
    table = r.robot.identification
    tau, std = table["pose_latency"], table["pose_latency_std"]
    assert abs(tau - 0.012) < 4 * std and abs(tau - 0.012) < 5e-4
    assert 0 < std < 2e-4
    assert r.std["pose_latency"] == pytest.approx(std)
    err = np.abs(r.robot.anchors - TRUTH.anchors)
    stds = np.array([c.anchor_std for c in r.robot.cables])
    assert np.all(err < 4 * stds) and err.max() < 1.5e-3
    (line,) = [ln for ln in r.summary_lines() if ln.startswith("pose latency: ")]
    assert line.endswith("ms (estimated)") and abs(float(line.split()[2]) - 12.0) < 0.5


def test_a_known_latency_is_taken_and_written_with_std_zero(late):
    known = replace(late, pose_t=late.pose_t - 0.012, pose_latency=0.012)
    r = identify(known, NOMINAL)
    assert "pose_latency" not in r.names
    table = r.robot.identification
    assert table["pose_latency"] == 0.012 and table["pose_latency_std"] == 0.0
    assert abs(table["residual_lag"]) < max(4 * table["residual_lag_std"], 1e-3)
    assert "lagging" not in table.get("note", "")


def test_a_wrong_known_latency_shows_in_the_residuals(late):
    r = identify(replace(late, pose_latency=0.0), NOMINAL)  # the 12 ms taken as 0
    table = r.robot.identification
    assert table["pose_latency"] == 0.0 and table["pose_latency_std"] == 0.0
    assert table["residual_lag"] == pytest.approx(0.012, abs=2e-3)
    assert "the residuals show the pose lagging the encoders by 1" in table["note"]
    assert 'set [pose] latency = "estimate"' in table["note"]


def test_recursive_methods_report_the_lag_of_their_residuals(late):
    r = identify(late, NOMINAL, method="rls")
    table = r.robot.identification
    assert table["pose_latency"] == pytest.approx(0.012, abs=3e-3)
    assert table["pose_latency_std"] > 0
    assert "kinematic residuals at the rls estimate" in table["note"]


def test_simulated_runs_have_exact_stamps():
    run = synthetic_run(TRUTH, duration=20.0, seed=1, cable_rate=200.0)
    assert run.pose_latency == 0.0
    r = identify(run, NOMINAL, method="kinematic")
    assert "pose_latency" not in r.names and r.robot.identification["pose_latency"] == 0.0


# -- diagnoses ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plain():
    return synthetic_run(TRUTH, duration=30.0, seed=2, trajectory="multisine", cable_rate=200.0)


@pytest.mark.parametrize(("change", "needles"), [
    ("rad", ["change 33.3 times as much as the pose says", "drum angles [rad]",
             "a drum of about 30 mm radius", "a sign", "[units] length_scale = -0.03"]),
    ("mm", ["times as much as the pose says", "millimetres", "[units] length_scale = 0.001"]),
    ("sign", ["shorten where the pose says the cables lengthen", "length_scale = -1"]),
    ("swap", ["axes swapped or flipped",
              "[pose] rotation = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]"]),
    ("flip", ["axes swapped or flipped",
              "[pose] rotation = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]"]),
    ("z_up", ["moves", "along z but only 1 mm along y", "a Z-up motion capture",
              "[pose] rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]"]),
])
def test_wrong_units_or_frame_are_named(plain, change, needles):
    r = plain
    if change == "rad":
        r = replace(r, length=-r.length / 0.03, velocity=-r.velocity / 0.03)
    elif change == "mm":
        r = replace(r, length=r.length * 1000, velocity=r.velocity * 1000)
    elif change == "sign":
        r = replace(r, length=-r.length, velocity=-r.velocity)
    elif change == "swap":
        r = replace(r, pose=r.pose[:, ::-1].copy())
    elif change == "flip":
        r = replace(r, pose=r.pose * np.array([-1.0, 1.0]))
    else:  # the reader saw the motion in x-z (y constant), as a Z-up mocap shows it
        report = DamageReport(streams={"pose": StreamReport("/vicon", axis_spread=(2.1, 0.001,
                                                                                   1.7))})
        r = replace(r, pose=np.c_[r.pose[:, 0], np.full(r.pose_t.size, 0.3)], report=report)
    with pytest.raises(LengthPoseMismatchError) as err:
        identify(r, NOMINAL)
    msg = str(err.value)
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert "too little motion" not in msg


def test_a_right_run_is_not_diagnosed(plain):
    r = identify(plain, NOMINAL)  # nominal anchors 28 mm off: no false alarm
    assert r.success and np.abs(r.robot.anchors - TRUTH.anchors).max() < 2e-3


def test_a_spatial_robot_seen_with_its_axes_turned():
    truth = load_robot(REPO / "data/robots/spatial8_actual.toml")
    nominal = load_robot(REPO / "data/robots/spatial8_nominal.toml")
    run = synthetic_run(truth, duration=20.0, seed=1, trajectory="multisine", cable_rate=200.0)
    turn = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # mocap = turn @ robot
    with pytest.raises(LengthPoseMismatchError,
                       match=r"set \[pose\] rotation = \[\[0.0, 0.0, 1.0\], \[1.0, 0.0, 0.0\], "
                             r"\[0.0, 1.0, 0.0\]\]"):  # turn.T: robot = turn^T mocap
        identify(replace(run, pose=run.pose @ turn.T), nominal)


def _suspended_run(amplitudes, omegas, duration=40.0):
    from cableid.simulation.synthetic import synthetic_rigid_run
    from cableid.simulation.trajectories import MultiSine

    truth = load_robot(REPO / "data/robots/spatial4_pulleys_elastic_actual.toml")
    traj = MultiSine(centre=np.array([0.0, 0.0, 2.5]), amplitudes=amplitudes, omegas=omegas,
                     phases=np.random.default_rng(1).uniform(0, 6, amplitudes.shape), ramp=None)
    return synthetic_rigid_run(truth, trajectory=traj, duration=duration, seed=1)


SAME_FREQUENCIES = (np.array([[1.5, 1.2, 0.6], [0.8, 0.7, 0.4]]), np.array([0.21, 0.37]))


@pytest.mark.parametrize("strict", [True, False])
def test_a_large_motion_with_the_axes_moving_together_is_not_named_a_frame(strict):
    """+-1.5 m on ~10 m cables, the same two frequencies on every axis: the linear regression
    of the length changes on the pose changes is far from -u (it once named a 180 deg turn
    about z); the nominal geometry fits best in the pose's own frame, so nothing is named."""
    from cableid.identification.data import align
    from cableid.identification.diagnose import units_and_frame

    nominal = load_robot(REPO / "data/robots/spatial4_pulleys_elastic_nominal.toml")
    data = align(_suspended_run(*SAME_FREQUENCIES))
    assert units_and_frame(data, nominal, None, strict=strict) is None


@pytest.mark.parametrize("turn", [
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],   # 90 deg about z
    [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],  # 180 deg about z
    [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],   # y and z swapped
])
def test_the_same_motion_truly_turned_is_named_with_its_rotation(turn):
    from cableid.identification.data import align
    from cableid.identification.diagnose import units_and_frame

    nominal = load_robot(REPO / "data/robots/spatial4_pulleys_elastic_nominal.toml")
    run = _suspended_run(*SAME_FREQUENCIES)
    R = np.array(turn)
    turned = replace(run, pose=(run.pose - [0.0, 0.0, 2.5]) @ R.T)  # mocap = R robot
    found = units_and_frame(align(turned), nominal, None, strict=True)
    assert found is not None and found.kind == "axes"
    assert f"set [pose] rotation = {_matrix_text(R.T)}" in found.message


def _matrix_text(m):
    return "[" + ", ".join("[" + ", ".join(f"{v:.1f}" for v in r) + "]" for r in m) + "]"
