"""Identification on simulated runs with known truth: models, smoother, estimators, honesty."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import THESIS_3_INITIAL, THESIS_4_INITIAL, make_robot
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.errors import CableNameError, NotIdentifiableError
from cableid.identification import METHODS, MethodError, identify
from cableid.identification.friction import fit_linear_friction
from cableid.identification.layout import Layout
from cableid.identification.models import (
    autocorrelation_time,
    force_jacobian,
    force_residuals,
    kinematic_jacobian,
    kinematic_noise,
    kinematic_residuals,
    length_position_jacobian,
    length_positions,
    whitening,
)
from cableid.identification.result import nominal_theta
from cableid.identification.smoothing import (
    kalman_smooth,
    smooth_pose,
    steady_state_smooth,
)
from cableid.model.kinematics import length_covariance
from cableid.model.kinematics import unit_vectors_and_lengths as cable_units
from cableid.model.robot import StribeckFriction
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.synthetic import synthetic_run, trajectory_states

FR = StribeckFriction(static_neg=-3.0, coulomb_neg=-5.0, static_pos=3.0, coulomb_pos=5.0,
                      viscous=20.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                      deadband=0.002)
FR0 = FR.with_theta([-1.0, -1.0, 1.0, 1.0, 5.0])


def truth4(robot4):
    return robot4.with_length_offsets(np.array([0.3, -0.2, 0.5, 0.1])).with_friction([FR] * 4)


def nominal4(robot4):
    return (robot4.with_anchors(np.array(THESIS_4_INITIAL))
            .with_length_offsets(np.zeros(4)).with_friction([FR0] * 4))


# -- models ----------------------------------------------------------------------------------
def _numjac(f, x, h=1e-6):
    f0 = f(x)
    J = np.empty((f0.size, x.size))
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        J[:, k] = (f(x + e) - f(x - e)).ravel() / (2 * h)
    return J


def test_kinematic_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    lay = Layout(("a", "b", "c"), 2, ("anchors", "offsets"))
    anchors = np.array([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
    p = rng.uniform(-3, 3, (5, 2))
    e = rng.uniform(10, 20, (5, 3))
    W = np.broadcast_to(np.eye(3), (5, 3, 3))
    theta = lay.pack(anchors=anchors, offsets=np.array([0.1, 0.2, 0.3]))

    def f(x):
        return kinematic_residuals(lay.get(x, "anchors"), lay.get(x, "offsets"), p, e)

    u, _ = cable_units(anchors, p)
    J = kinematic_jacobian(W, u, lay).reshape(-1, lay.size)
    assert np.allclose(J, _numjac(f, theta), atol=1e-7)


def test_force_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    lay = Layout(("a", "b", "c", "d"), 3, ("anchors",))
    anchors = np.array([[0, 0, 4], [6, 0, 4], [6, 5, 0], [0, 5, 1.0]])
    p = rng.uniform(2, 3, (4, 3))
    tau = rng.uniform(100, 500, (4, 4))
    acc = rng.normal(size=(4, 3))
    g = np.array([0, 0, -9.81])
    Wf = np.linalg.cholesky(np.array([[2, 0.3, 0], [0.3, 1, 0], [0, 0, 3.0]]))

    def f(x):
        return force_residuals(lay.get(x, "anchors"), p, acc, tau, 20.0, g) @ Wf.T

    J = force_jacobian(anchors, p, tau, Wf, lay).reshape(-1, lay.size)
    assert np.allclose(J, _numjac(f, anchors.ravel().astype(float)), atol=1e-6)


@pytest.mark.parametrize("anchors", [
    np.array([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0]]),
    np.array([[0, 0, 4], [6, 0, 4], [6, 5, 0], [0, 5, 1.0], [3, 2, 5]]),
], ids=["planar3", "spatial5"])
def test_force_jacobian_through_length_positions_matches_finite_differences(anchors):
    # the cable directions use the positions the lengths give, p*(anchors, offsets): the
    # Jacobian carries dp*/dtheta
    rng = np.random.default_rng(4)
    n, d = anchors.shape
    lay = Layout(tuple("abcde"[:n]), d, ("anchors", "offsets"))
    N = 5
    p_true = rng.uniform(1, 3, (N, d))
    offsets = rng.uniform(-0.3, 0.3, n)
    enc = np.linalg.norm(anchors[None] - p_true[:, None], axis=-1) - offsets
    enc = enc + rng.normal(0, 1e-3, enc.shape)  # lengths not exactly consistent
    p0 = p_true + rng.normal(0, 2e-3, p_true.shape)
    tau = rng.uniform(100, 500, (N, n))
    acc = rng.normal(size=(N, d))
    g = np.zeros(d)
    g[-1] = -9.81
    Wf = np.linalg.cholesky(np.eye(d) + 0.2)
    theta = lay.pack(anchors=anchors, offsets=offsets)

    def f(x):
        a, o = lay.get(x, "anchors"), lay.get(x, "offsets")
        ps = length_positions(a, o, enc, p0, iterations=8)
        return force_residuals(a, ps, acc, tau, 20.0, g) @ Wf.T

    ps = length_positions(anchors, offsets, enc, p0)
    # Gauss-Newton has converged: the length residuals are orthogonal to the directions
    u, lengths = cable_units(anchors, ps)
    assert np.abs(np.einsum("kid,ki->kd", u, lengths - enc - offsets)).max() < 1e-12
    J = length_position_jacobian(anchors, ps, tau, Wf, lay).reshape(-1, lay.size)
    # first order: dp*/dtheta neglects the curvature times the (1 mm) length residuals
    num = _numjac(f, theta)
    assert np.allclose(J, num, rtol=2e-3, atol=1e-3 * np.abs(num).max())
    # and it differs from the Jacobian at fixed positions (the chain term matters)
    J0 = force_jacobian(anchors, ps, tau, Wf, lay).reshape(-1, lay.size)
    assert not np.allclose(J0, num, rtol=2e-3, atol=1e-3 * np.abs(num).max())


def test_whitening_and_noise_decomposition():
    rng = np.random.default_rng(3)
    anchors = np.array([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])
    p = rng.uniform(-3, 3, (20000, 2))
    u, _ = cable_units(anchors, p)
    cov = length_covariance(u, 1e-3, 2e-5)
    W = whitening(cov)
    assert np.allclose(np.einsum("kji,kjl,klm->kim", W, W, cov)[0], np.eye(4), atol=1e-8)
    # residuals of the errors-in-variables model: r = -U dp + de
    dp = 1e-3 * rng.standard_normal((20000, 2))
    de = 2e-5 * rng.standard_normal((20000, 4))
    r = -np.einsum("kid,kd->ki", u, dp) + de
    sp, se = kinematic_noise(r, u)
    assert sp == pytest.approx(1e-3, rel=0.03)
    assert se == pytest.approx(2e-5, rel=0.03)


def test_autocorrelation_time_of_white_and_ar1():
    rng = np.random.default_rng(4)
    x = rng.standard_normal(20000)
    assert autocorrelation_time(x) == pytest.approx(1.0, abs=0.1)
    y = np.empty_like(x)
    y[0] = 0
    for k in range(1, x.size):  # AR(1), phi = 0.8: tau = (1 + phi)/(1 - phi) = 9
        y[k] = 0.8 * y[k - 1] + x[k]
    assert autocorrelation_time(y) == pytest.approx(9.0, rel=0.15)


# -- smoother ----------------------------------------------------------------------------------
def test_steady_state_smoother_agrees_with_filterpy(robot4):
    rng = np.random.default_rng(5)
    t = np.arange(1500) / 100.0
    p, _, _ = trajectory_states(robot4, t, duration=15.0)
    z = p + 1e-3 * rng.standard_normal(p.shape)
    a1 = kalman_smooth(t, z, q=1e-3, r=1e-3)
    a2 = steady_state_smooth(t, z, q=1e-3, r=1e-3)
    for x1, x2 in zip(a1, a2, strict=True):
        # identical away from the start-up transients of the two paths
        assert np.allclose(x1[300:-300], x2[300:-300], atol=1e-6 * max(1, np.abs(x1).max()))


def test_smoother_recovers_acceleration_and_flags_glitches(robot4):
    run = synthetic_run(robot4, duration=30.0, seed=6, cable_rate=100.0)
    sm = smooth_pose(run.pose_t, run.pose)
    p, v, a = trajectory_states(robot4, run.pose_t, duration=30.0)
    inner = slice(200, -200)
    assert sm.noise == pytest.approx(1e-3, rel=0.15)
    assert np.sqrt(np.mean((sm.a - a)[inner] ** 2)) < 0.01  # m/s^2, typical |a| ~ 0.6
    assert np.sqrt(np.mean((sm.v - v)[inner] ** 2)) < 1e-3
    err = np.linalg.norm(run.pose - p, axis=1)
    true = set(np.flatnonzero(err > 0.02))
    flagged = set(np.flatnonzero(sm.outlier))
    assert true <= flagged and len(flagged - true) <= 3


# -- identify ----------------------------------------------------------------------------------
def test_joint_identification_recovers_truth_and_friction(robot4):
    truth = truth4(robot4)
    run = synthetic_run(truth, duration=30.0, seed=1, cable_rate=500.0)
    res = identify(run, nominal4(robot4), method="joint")
    assert res.method == "joint" and res.info["force_birge_ratio"] >= 1.0
    tr = nominal_theta(truth, res.names)
    z = (res.theta - tr) / res.std
    assert np.all(np.abs(z) < 4.5)
    geo = 12
    assert np.abs(res.theta - tr)[:geo].max() < 2e-3  # m, anchors and offsets
    cal = res.robot
    for c in cal.cables:
        assert c.friction.viscous == pytest.approx(20.0, rel=0.15)
        assert c.friction.coulomb_pos == pytest.approx(5.0, rel=0.15)
        assert c.friction.viscous_std > 0
        assert c.anchor_std is not None and c.length_offset_std is not None
    table = cal.identification
    assert table["method"] == "joint" and table["samples_used"] > 0
    assert table["noise"]["pose_m"] == pytest.approx(1e-3, rel=0.2)
    assert table["noise"]["tension_N"] == pytest.approx(1.0, rel=0.2)
    assert table["damage"]["truncated"] is False
    # the 1 % of camera glitches were rejected
    assert res.info["kinematic_rejected"] == pytest.approx(0.01 * run.pose_t.size, abs=3)
    # history converges to the estimate, bands shrink
    h = res.history
    assert np.allclose(h.theta[-1], res.theta[:geo], atol=1e-9)
    assert np.nanmax(h.std[5]) > np.nanmax(h.std[-1])
    df = res.to_pandas()
    assert list(df.columns) == ["nominal", "estimate", "std", "change", "unit", "determined"]
    assert df.index.name == "parameter" and list(df.index) == list(res.names)
    assert df.loc["c1.anchor_x", "unit"] == "m" and df.loc["c1.viscous", "unit"] == "N s/m"
    assert df["determined"].all()
    np.testing.assert_array_equal(df["std"], res.std)
    assert res.std["c2.length_offset"] == res.estimate("c2.length_offset")[1]


def test_auto_fuses_force_only_where_it_adds_information(robot4):
    truth = truth4(robot4)
    run = synthetic_run(truth, duration=20.0, seed=2, cable_rate=200.0)
    res = identify(run, nominal4(robot4))
    # with encoders this precise the force balance adds little: lengths alone, and a note
    assert res.method == "kinematic"
    assert "force model not fused" in res.robot.identification["note"]
    assert "friction" in res.residual_rms  # load cells still give the friction


def test_kinematic_only_identifies_offsets(robot3):
    truth = robot3.with_length_offsets(np.array([0.4, -0.3, 0.2]))
    nominal = robot3.with_anchors(np.array(THESIS_3_INITIAL))
    run = synthetic_run(truth, duration=20.0, seed=2, tension=False, command=False,
                        cable_rate=200.0)
    res = identify(run, nominal)
    assert res.method == "kinematic"
    assert np.allclose(res.robot.anchors, truth.anchors, atol=2e-3)
    assert np.allclose(res.robot.length_offsets, truth.length_offsets, atol=2e-3)


def test_force_only(robot4):
    rng = np.random.default_rng(0)
    nominal = robot4.with_anchors(robot4.anchors + rng.uniform(-0.3, 0.3, (4, 2)))
    run = synthetic_run(robot4, duration=30.0, seed=3, cable_rate=500.0, command=False)
    res = identify(run, nominal, method="force")
    assert res.method == "force" and len(res.names) == 8  # no offsets without lengths
    assert np.abs(res.robot.anchors - robot4.anchors).max() < 0.05
    z = (res.theta - robot4.anchors.ravel()) / res.std
    assert np.all(np.abs(z) < 4.5)
    assert res.robot.cables[0].length_offset_std is None


def test_spatial_robot_with_gravity():
    cube = np.array([[x, y, z] for x in (0, 6) for y in (0, 5) for z in (0, 4)], float)
    truth = make_robot(cube, mass=20.0, gravity=[0, 0, -9.81], tmin=10.0, tmax=1500.0,
                       offsets=np.linspace(-0.2, 0.2, 8))
    rng = np.random.default_rng(0)
    nominal = truth.with_anchors(truth.anchors + rng.uniform(-0.1, 0.1, cube.shape))
    nominal = nominal.with_length_offsets(np.zeros(8))
    run = synthetic_run(truth, duration=8.0, seed=3, cable_rate=100.0, command=False)
    res = identify(run, nominal, method="joint", history_points=0)
    assert res.method == "joint"
    tr = nominal_theta(truth, res.names)
    assert np.abs(res.theta - tr).max() < 5e-3
    assert np.all(np.abs((res.theta - tr) / res.std) < 4.5)


def test_friction_from_dynamics_without_load_cells(robot4):
    truth = truth4(robot4)
    run = synthetic_run(truth, duration=20.0, seed=4, tension=False, cable_rate=250.0)
    auto = identify(run, nominal4(robot4), history_points=0)
    # CONTRACT: without load cells the nominal friction stays unless asked for
    assert "friction kept from the nominal file" in auto.robot.identification["note"]
    for c, c0 in zip(auto.robot.cables, nominal4(robot4).cables, strict=True):
        assert c.friction == c0.friction
    res = identify(run, nominal4(robot4), method="dynamics")
    assert "friction from the dynamics" in res.robot.identification["estimator"]
    for c in res.robot.cables:
        assert c.friction.viscous == pytest.approx(20.0, rel=0.15)
        assert c.friction.coulomb_pos == pytest.approx(5.0, rel=0.15)
        assert c.friction.coulomb_neg == pytest.approx(-5.0, rel=0.15)


@pytest.mark.parametrize("method", ["rls", "kalman", "ukf"])
def test_recursive_methods_converge(robot4, method):
    truth = truth4(robot4)
    run = synthetic_run(truth, duration=20.0, seed=5, cable_rate=200.0)
    res = identify(run, nominal4(robot4), method=method)
    assert res.method == method
    assert np.abs(res.robot.anchors - truth.anchors).max() < 0.02
    assert res.history.theta.shape[1] == 12
    err0 = np.abs(res.history.theta[0] - res.history.theta[-1]).max()
    assert err0 > np.abs(res.history.theta[-20] - res.history.theta[-1]).max()


def test_linear_friction_closed_form():
    rng = np.random.default_rng(7)
    v = rng.uniform(-1, 1, (5000, 1))
    from cableid.model.friction import stribeck_regressor

    phi, valid = stribeck_regressor(v, 0.01, 0.05, 0.002)
    theta = np.array([-3.0, -5.0, 3.0, 5.0, 20.0])
    z = phi @ theta + 0.5 * rng.standard_normal(v.shape)
    fit = fit_linear_friction(z, phi, valid, np.zeros((1, 5)))
    assert fit.fitted[0]
    assert np.all(np.abs(fit.theta[0] - theta) < 4 * fit.std[0])
    assert fit.noise[0] == pytest.approx(0.5, rel=0.05)


def test_covariance_is_honest_over_seeds(robot3):
    """Normalised errors over 20 seeds: RMS within [0.5, 2] (reported std matches spread)."""
    truth = robot3.with_length_offsets(np.array([0.4, -0.3, 0.2]))
    nominal = robot3.with_anchors(np.array(THESIS_3_INITIAL))
    zs, errs, stds = [], [], []
    for seed in range(20):
        run = synthetic_run(truth, duration=8.0, seed=seed, pose_rate=50.0, cable_rate=50.0,
                            tension=False, command=False)
        res = identify(run, nominal, method="kinematic", history_points=0)
        tr = nominal_theta(truth, res.names)
        zs.append((res.theta - tr) / res.std)
        errs.append(res.theta - tr)
        stds.append(res.std)
    z = np.array(zs)
    rms = np.sqrt(np.mean(z**2))
    assert 0.5 <= rms <= 2.0, rms
    spread = np.std(np.array(errs), axis=0)
    ratio = np.mean(np.array(stds), axis=0) / spread
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def test_too_little_motion_is_not_identifiable(robot3):
    still = synthetic_run(robot3, trajectory=lambda t: np.zeros((t.size, 2)) + [0.8, -4.3],
                          duration=5.0, cable_rate=100.0)
    with pytest.raises(NotIdentifiableError, match="too little motion"):
        identify(still, robot3)
    # a 40 cm circle: moves, but lengths alone leave anchor and offset along the cable unknown
    small = synthetic_run(robot3, duration=5.0, radius=0.2, cable_rate=100.0,
                          tension=False, command=False)
    with pytest.raises(NotIdentifiableError, match="determine c1.anchor_x"):
        identify(small, robot3)



def test_bad_method_and_cable_names(robot3):
    run = synthetic_run(robot3, duration=3.0, cable_rate=100.0)
    with pytest.raises(MethodError, match="unknown method"):
        identify(run, robot3, method="magic")
    other = make_robot([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
    other = other.with_anchors(other.anchors)
    import dataclasses

    renamed = dataclasses.replace(other, cables=tuple(
        dataclasses.replace(c, name=f"w{i}") for i, c in enumerate(other.cables)))
    with pytest.raises(CableNameError):
        identify(run, renamed)
    assert "ukf" in METHODS and "auto" in METHODS


def test_noise_free_run_gives_exact_anchors(robot4):
    truth = robot4.with_length_offsets(np.array([0.3, -0.2, 0.5, 0.1]))
    run = synthetic_run(truth, duration=10.0, noise=SensorNoise.ideal(), cable_rate=100.0,
                        tension=False, command=False)
    res = identify(run, robot4.with_anchors(np.array(THESIS_4_INITIAL)))
    assert np.allclose(res.robot.anchors, truth.anchors, atol=1e-6)
    assert np.allclose(res.robot.length_offsets, truth.length_offsets, atol=1e-6)


@settings(max_examples=5, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.integers(0, 1000))
def test_identification_is_frame_invariant(dx, dy, seed):
    """Shifting the base frame shifts the anchors by the same vector (offsets unchanged)."""
    base = make_robot([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
    shift = np.array([dx * 10, dy * 10])
    moved = base.with_anchors(base.anchors + shift)
    kw = dict(duration=4.0, seed=seed, cable_rate=100.0, pose_rate=50.0, tension=False,
              command=False, noise=SensorNoise(outlier_fraction=0.0))
    r1 = identify(synthetic_run(base, **kw), base, history_points=0)
    r2 = identify(synthetic_run(moved, **kw), moved, history_points=0)
    assert np.allclose(r2.robot.anchors - shift, r1.robot.anchors, atol=2e-5)
    assert np.allclose(r2.robot.length_offsets, r1.robot.length_offsets, atol=2e-5)
