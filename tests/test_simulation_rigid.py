"""Rigid-platform closed loop: Newton-Euler plant on SO(3), the one cable model, PID."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from cableid.errors import SimulationInputError
from cableid.io.robotfile import load_robot
from cableid.model.cable_model import cable_geometry
from cableid.model.rotation import quat_to_matrix, skew
from cableid.simulation import simulate
from cableid.simulation.controllers import default_gains
from cableid.simulation.trajectories import default_target

ROBOTS = REPO / "data" / "robots"


@pytest.fixture(scope="module")
def spatial():
    return load_robot(ROBOTS / "spatial8_rigid_actual.toml")


@pytest.fixture(scope="module")
def planar():
    return load_robot(ROBOTS / "planar4_rigid_actual.toml")


@pytest.fixture(scope="module")
def run8(spatial):
    # a turn and a move: target 0.3 m away, 10 degrees about a tilted axis
    qd = np.array([0.05, -0.04, 0.06, 1.0])
    return simulate(spatial, spatial, controller="pid", duration=12.0, dt=1e-3,
                    target_orientation=qd / np.linalg.norm(qd))


def test_newton_euler_balances_the_logged_tensions(run8, spatial):
    r = run8
    R = quat_to_matrix(r.orientation)
    geo = cable_geometry(spatial, r.p, R)
    np.testing.assert_allclose(geo.lengths, r.length, atol=1e-12)
    W = geo.wrench_matrix
    wrench = np.einsum("kmn,kn->km", W, r.tension)
    # force: m a = W_f t + m g
    np.testing.assert_allclose(spatial.mass * r.a, wrench[:, :3] + spatial.mass * spatial.gravity,
                               atol=1e-8)
    # moment: I_w alpha + w x I_w w = W_m t (finite-difference alpha from the logged omega)
    k = slice(100, 11000, 97)
    Iw = R @ spatial.inertia_matrix @ np.swapaxes(R, 1, 2)
    alpha = np.gradient(r.omega, r.t, axis=0)
    lhs = (np.einsum("kij,kj->ki", Iw, alpha)
           + np.cross(r.omega, np.einsum("kij,kj->ki", Iw, r.omega)))
    np.testing.assert_allclose(lhs[k], wrench[k, 3:], atol=2e-3 * np.abs(wrench[:, 3:]).max()
                               + 1e-6)


def test_orientation_integrates_the_world_angular_velocity(run8):
    r = run8
    R = quat_to_matrix(r.orientation)
    np.testing.assert_allclose(np.linalg.norm(r.orientation, axis=1), 1.0, atol=1e-12)
    Rdot = np.gradient(R, r.t, axis=0)
    k = slice(50, 11000, 101)
    want = skew(r.omega[k]) @ R[k]   # R_dot = [w]x R (world-frame w)
    np.testing.assert_allclose(Rdot[k], want, atol=1e-4)


def test_exact_model_pid_reaches_target_and_orientation(run8):
    r = run8
    dist = np.linalg.norm(r.p_des[-1] - r.p[0])
    assert dist == pytest.approx(0.3, rel=1e-6)  # default target: 0.1 of the smallest extent
    assert np.linalg.norm(r.error[r.t.searchsorted(10.0)]) < 0.05
    ang = np.degrees(np.linalg.norm(r.orientation_error, axis=1))
    assert ang[0] == pytest.approx(np.degrees(2 * np.arcsin(np.linalg.norm(
        np.array([0.05, -0.04, 0.06]) / np.linalg.norm([0.05, -0.04, 0.06, 1.0])))), rel=1e-6)
    assert ang[-1] < 0.03 * ang[0]  # the integral's slow pole (w / 10) leaves a tail
    assert r.summary["slack_samples"] == 0
    assert r.summary["max_orientation_error_last_5s_deg"] < 0.1 * ang[0]


def test_logged_lengths_follow_the_logged_poses(run8, spatial):
    run = run8.to_run()
    assert run.orientation is not None and run.orientation.shape == (run.pose.shape[0], 4)
    # encoder = |a_i - p - R b_i| - offset, at the pose stamps (cable stream interpolated)
    L = np.stack([np.interp(run.pose_t, run.cable_t, run.length[:, i])
                  for i in range(run.n_cables)], axis=1)
    model = cable_geometry(spatial, run.pose, quat_to_matrix(run.orientation)).lengths
    assert np.max(np.abs(L + spatial.length_offsets - model)) < 1e-3


def test_planar_rigid_stays_planar_and_tracks(planar):
    r = simulate(planar, planar, controller="pid", duration=10.0, target_orientation=0.1)
    assert r.p.shape[1] == 2
    np.testing.assert_allclose(r.orientation[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.omega[:, :2], 0.0, atol=1e-12)
    assert np.linalg.norm(r.error[-1]) < 0.01
    yaw = 2 * np.arctan2(r.orientation[-1, 2], r.orientation[-1, 3])
    assert yaw == pytest.approx(0.1, abs=5e-3)  # 5 % of the step: the integral's tail
    geo = cable_geometry(planar, r.p, quat_to_matrix(r.orientation)[:, :2, :2])
    np.testing.assert_allclose(geo.lengths, r.length, atol=1e-12)


def test_pulleys_and_elastic_cables_in_the_rigid_kernel_follow_the_cable_model(spatial):
    from dataclasses import replace

    from cableid.model.cable_model import length_to_encoder
    from cableid.model.pulley import default_pulley_axes
    from cableid.model.robot import Pulley

    axes = default_pulley_axes(spatial.anchors, np.zeros(3), spatial.gravity)
    cables = tuple(replace(c, pulley=Pulley(radius=0.04, axis=axes[i]),
                           axial_stiffness=2e4)
                   for i, c in enumerate(spatial.cables))
    robot = replace(spatial, cables=cables)
    r = simulate(robot, robot, controller="pid", duration=2.0)
    geo = cable_geometry(robot, r.p, quat_to_matrix(r.orientation))
    np.testing.assert_allclose(geo.lengths, r.length, atol=1e-10)
    assert np.any(np.abs(geo.lengths - cable_geometry(spatial, r.p, quat_to_matrix(
        r.orientation)).lengths) > 1e-3)  # the pulleys matter
    f = np.einsum("kmn,kn->km", geo.wrench_matrix, r.tension)
    np.testing.assert_allclose(robot.mass * r.a, f[:, :3] + robot.mass * robot.gravity,
                               atol=1e-7)
    assert np.linalg.norm(r.error[-1]) < np.linalg.norm(r.error[0])
    # elastic cables: the log's encoder reads unstretched cable (the one cable model)
    run = r.sensors.replace(length=0.0, tension=0.0)
    log = r.to_run(run)
    k = np.searchsorted(r.t, log.cable_t)
    want = length_to_encoder(robot, r.length[k], r.tension[k])
    np.testing.assert_allclose(log.length, want, atol=1e-12)


def test_rigid_refusals(spatial):
    with pytest.raises(SimulationInputError, match="'pid' or 'pda'"):
        simulate(spatial, spatial, controller="smsata", duration=0.01)
    with pytest.raises(SimulationInputError, match="kalman"):
        simulate(spatial, spatial, controller="pda", estimator="kalman", duration=0.01)
    with pytest.raises(SimulationInputError, match="rigid model"):
        simulate(spatial, spatial.as_point_mass(), duration=0.01)
    with pytest.raises(SimulationInputError, match="point mass"):
        simulate(spatial.as_point_mass(), spatial, duration=0.01)
    with pytest.raises(SimulationInputError, match="quaternion"):
        simulate(spatial, spatial, duration=0.01, target_orientation=[1.0, 0.0])


def test_default_gains_place_the_poles():
    g = default_gains(2.0, np.diag([0.1, 0.2, 0.4]), bandwidth=3.0, damping=0.7)
    assert (g.kp, g.kv, g.ki) == pytest.approx((18.0, 8.4, 5.4))
    assert (g.kr, g.kw) == pytest.approx((0.4 * 9.0, 2 * 0.7 * 0.4 * 3.0))
    # the exact-model PD loop m e'' + kv e' + kp e = 0 has its poles at w (zeta)
    poles = np.roots([2.0, g.kv, g.kp])
    assert np.abs(poles) == pytest.approx([3.0, 3.0])
    # the sliding mode inside its boundary layer: e'' + (lam + K1/eps) e' + K1 lam/eps e = 0
    g1 = default_gains(2.0, bandwidth=3.0)
    poles = np.roots([1.0, g1.lam + g1.k1 / g1.eps, g1.k1 * g1.lam / g1.eps])
    np.testing.assert_allclose(poles, [-3.0, -3.0], atol=1e-6)


def test_default_target_is_feasible_and_away(spatial, planar):
    from cableid.model.workspace import feasible_points

    for robot in (spatial, planar):
        tgt = default_target(robot)
        assert feasible_points(robot, tgt[None])[0]
        assert np.linalg.norm(tgt - robot.start_position) > 0.1


def test_kernel_controller_is_the_reference_maths(spatial):
    """The commanded tensions realise rigid_control_wrench through the model's W (no clipping
    here), with the model's wrong anchors."""
    from cableid.simulation.controllers import rigid_control_wrench

    nominal = load_robot(ROBOTS / "spatial8_rigid_nominal.toml")
    g = default_gains(nominal.mass, nominal.inertia_matrix).replace(ki=0.0, kri=0.0)
    qd = np.array([0.0, 0.05, 0.0, 1.0])
    r = simulate(spatial, nominal, controller="pid", duration=3.0, gains=g,
                 target_orientation=qd / np.linalg.norm(qd))
    assert r.summary["saturated_samples"] == 0
    k = slice(0, 3000, 37)
    R = quat_to_matrix(r.orientation[k])
    Iw = R @ nominal.inertia_matrix @ np.swapaxes(R, 1, 2)
    want = rigid_control_wrench(r.error[k], r.v[k], np.zeros((R.shape[0], 3)),
                                r.orientation_error[k], r.omega[k], np.zeros((R.shape[0], 3)),
                                g, nominal.mass, Iw, nominal.gravity)
    W = cable_geometry(nominal, r.p[k], R).wrench_matrix
    got = np.einsum("kmn,kn->km", W, r.command[k])
    np.testing.assert_allclose(got, want, atol=1e-8 * np.abs(want).max())
    # the orientation error is log(R R_d^T)
    from cableid.model.rotation import orientation_error

    np.testing.assert_allclose(orientation_error(quat_to_matrix(qd / np.linalg.norm(qd)), R),
                               r.orientation_error[k], atol=1e-12)


def test_rigid_pda_estimates_the_anchors_from_the_force_balance(spatial):
    """PDA with RLS on the force balance with the attachments: with the nominal anchors
    (3.6-4.1 cm off) on an exciting trajectory the estimates approach the truth, and the
    tracking beats the same PD with the nominal anchors fixed; started at the truth they stay
    there."""
    from cableid.simulation.trajectories import named_trajectory

    nominal = load_robot(ROBOTS / "spatial8_rigid_nominal.toml")
    # exact attachments and length offsets in the model (the offsets enter the measured
    # lengths of the force balance): the estimator identifies the anchors only
    model = nominal.with_attachments(spatial.attachments).with_length_offsets(
        spatial.length_offsets)
    traj = named_trajectory("excitation", spatial, duration=30.0)
    fixed = simulate(spatial, model, controller="pda", estimator="none", trajectory=traj,
                     duration=30.0)
    adapt = simulate(spatial, model, controller="pda", estimator="rls", trajectory=traj,
                     duration=30.0)
    err0 = np.linalg.norm(model.anchors - spatial.anchors, axis=1).max()
    assert fixed.summary["final_anchor_error"] == pytest.approx(err0, abs=1e-12)
    assert adapt.summary["final_anchor_error"] < 0.15 * err0  # 2.4 mm after 30 s
    assert adapt.summary["max_error_last_5s"] < fixed.summary["max_error_last_5s"]
    exact = simulate(spatial, spatial, controller="pda", estimator="rls", trajectory=traj,
                     duration=5.0)
    assert exact.summary["final_anchor_error"] < 1e-9
