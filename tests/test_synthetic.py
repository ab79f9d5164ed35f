"""Synthetic runs: the truth they claim is the truth they contain."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import THESIS_4_ACTUAL, make_robot
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.errors import InfeasibleTensionError
from cableid.model.friction import stribeck_force
from cableid.model.kinematics import cable_lengths, length_rates, wrench
from cableid.model.robot import StribeckFriction
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.synthetic import realising_tensions, synthetic_run, trajectory_states
from cableid.simulation.trajectories import workspace_centre

FR = StribeckFriction(static_neg=-3.0, coulomb_neg=-5.0, static_pos=3.0, coulomb_pos=5.0,
                      viscous=20.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                      deadband=0.002)


def test_workspace_centre_is_thesis_omega(robot3):
    # thesis Table 3.1: Omega = (0.83, -4.33) for the 3-cable robot of Table 3.2
    assert np.allclose(workspace_centre(robot3), [0.8333, -4.3333], atol=1e-3)


@pytest.mark.parametrize("traj", ["excitation", "multisine", "stopgo"])
def test_trajectory_derivatives_match_finite_differences(robot4, traj):
    t = np.linspace(1.0, 20.0, 4001)
    p, v, a = trajectory_states(robot4, t, traj, duration=30.0, seed=2)
    h = t[1] - t[0]
    assert np.allclose(np.gradient(p, h, axis=0)[2:-2], v[2:-2], atol=2e-3)
    if traj != "stopgo":  # stop-go acceleration jumps at the dwell boundaries
        assert np.allclose(np.gradient(v, h, axis=0)[2:-2], a[2:-2], atol=2e-3)


def test_noise_free_run_holds_the_truth(robot4):
    truth = robot4.with_length_offsets(np.array([0.3, -0.2, 0.5, 0.1]))
    truth = truth.with_friction([FR] * 4)
    run = synthetic_run(truth, duration=10.0, noise=SensorNoise.ideal(), cable_rate=200.0)
    # regular stamps, time 0 at the first sample, epoch t0
    assert run.pose_t[0] == 0.0 and np.allclose(np.diff(run.pose_t), 0.01)
    assert run.t0_ns > 1_700_000_000 * 10**9
    p, v, a = trajectory_states(truth, run.cable_t, duration=10.0)
    # encoder = geometric - offset
    assert np.allclose(run.length, cable_lengths(truth.anchors, p) - truth.length_offsets,
                       atol=1e-12)
    assert np.allclose(run.velocity, length_rates(truth.anchors, p, v), atol=1e-12)
    # tensions realise m (p_ddot - g) within bounds
    assert np.allclose(wrench(truth.anchors, p, run.tension), truth.mass * a, atol=1e-8)
    assert run.tension.min() >= truth.tension_min.min()
    # measured = command + friction(l_dot)
    f = stribeck_force(FR, run.velocity)
    assert np.allclose(run.tension - run.command, f, atol=1e-9)


def test_noise_levels_and_outliers(robot3):
    noise = SensorNoise(pose=2e-3, tension=1.5, length=2e-5, outlier_fraction=0.02,
                  outlier_size=0.05, jitter=0.0)
    run = synthetic_run(robot3, duration=20.0, noise=noise, seed=4, friction=False)
    p, _, _ = trajectory_states(robot3, run.pose_t, duration=20.0)
    err = np.linalg.norm(run.pose - p, axis=1)
    out = err > 0.03
    assert out.sum() == round(0.02 * run.pose_t.size)
    assert np.allclose(err[out], 0.05)
    assert np.std(run.pose[~out] - p[~out]) == pytest.approx(2e-3, rel=0.05)


def test_infeasible_trajectory_raises(robot3):
    with pytest.raises(InfeasibleTensionError, match="wrench-feasible"):
        synthetic_run(robot3, duration=5.0, radius=25.0, accel=1.0)


def test_ten_minute_run_is_fast(robot4):
    import time

    t = time.perf_counter()
    run = synthetic_run(robot4, duration=600.0, seed=1, command=False)
    assert run.cable_t.size > 599_000
    assert time.perf_counter() - t < 10.0


@settings(max_examples=15, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-2, 2), st.floats(-2, 2))
def test_realising_tensions_property(x, y, ax, ay):
    robot = make_robot(THESIS_4_ACTUAL, tmin=50.0)
    p = workspace_centre(robot)[None] + np.array([[x, y]])
    acc = np.array([[ax, ay]])
    tau = realising_tensions(robot, p, acc)
    assert np.allclose(wrench(robot.anchors, p, tau), robot.mass * acc, atol=1e-8)
    assert np.all(tau >= 50.0) and np.all(tau <= 2000.0)


def test_one_sensor_type_latency_and_dropouts(robot3):
    # the closed loop's sensor options act on synthetic runs too: the stamped pose is the true
    # one 30 ms earlier, and 20 % of the messages of each stream are lost
    sens = SensorNoise.ideal().replace(pose_latency=0.03, dropout=0.2)
    run = synthetic_run(robot3, duration=20.0, noise=sens, seed=5, cable_rate=200.0)
    p, _, _ = trajectory_states(robot3, run.pose_t - 0.03, duration=20.0)
    np.testing.assert_allclose(run.pose[run.pose_t >= 0.03], p[run.pose_t >= 0.03], atol=1e-12)
    assert 0.75 * 2001 < run.pose_t.size < 0.85 * 2001
    assert 0.75 * 4001 < run.cable_t.size < 0.85 * 4001
    assert run.command_t is not None and run.command_t.size != run.cable_t.size


def test_bad_runs_raise_cableid_errors(robot3):
    from cableid.errors import SimulationInputError

    with pytest.raises(SimulationInputError, match="duration"):
        synthetic_run(robot3, duration=0.0)
    with pytest.raises(SimulationInputError, match="cable_rate"):
        synthetic_run(robot3, duration=1.0, cable_rate=-1.0)
    with pytest.raises(SimulationInputError, match="trajectory must be one of"):
        synthetic_run(robot3, duration=1.0, trajectory="circle")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="outlier_fraction"):  # also a ValueError
        SensorNoise(outlier_fraction=1.0)
