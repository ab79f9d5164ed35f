"""Identification of rigid platforms, pulleys and elastic cables (#12): the kinematic block
through the one cable model, its Jacobian, the plans, and calibration from simulated runs with
known truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cableid.errors import MethodError, NotIdentifiableError
from cableid.identification import identify
from cableid.identification.layout import Layout
from cableid.identification.priors import nominal_values, prior_std
from cableid.identification.rigid import AxisChart, CableModelBlock
from cableid.io.robotfile import load_robot
from cableid.model.rotation import so3_exp, so3_left_jacobian
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.synthetic import orientation_states, synthetic_rigid_run

ROBOTS = Path(__file__).resolve().parents[1] / "data" / "robots"
NOISE = SensorNoise(pose=3e-4, orientation=np.radians(0.05), length=2e-5, tension=0.5)


def robot(name: str):
    return load_robot(ROBOTS / f"{name}.toml")


def _fd_jacobian(block: CableModelBlock, theta: np.ndarray, h: np.ndarray) -> np.ndarray:
    cols = []
    for k in range(theta.size):
        up, down = theta.copy(), theta.copy()
        up[k] += h[k]
        down[k] -= h[k]
        cols.append((block.residual(up) - block.residual(down)) / (2 * h[k]))
    return np.stack(cols, axis=1)


def _block(rob, groups, *, seed=0, N=40, tension=False):
    rng = np.random.default_rng(seed)
    d = rob.dimension
    t = np.linspace(0.0, 4.0, N)
    p = 0.2 * rng.uniform(-1, 1, (N, d)) + (np.array([0, 0, 2.0]) if rob.gravity[-1] and
                                             d == 3 and not rob.is_rigid else 0.0)
    R, w, wd = orientation_states(t, d, 15.0, seed) if rob.is_rigid else (None, None, None)
    lay = Layout(rob.cable_names, d, groups)
    T = rng.uniform(100, 2000, (N, rob.n_cables)) if tension else None
    block = CableModelBlock(p, rng.uniform(2, 6, (N, rob.n_cables)), lay, 3e-4, 2e-5, rob,
                            t=t, motion=(rng.normal(0, 0.3, (N, d)), rng.normal(0, 1, (N, d))),
                            rotation=R, angular=None if w is None else (w, wd), sigma_r=1e-3,
                            tension=T)
    theta = nominal_values(lay, rob)
    if "latency" in lay:
        theta[lay.slice("latency")] = 0.02
    if "pulley_axes" in lay:
        theta[lay.slice("pulley_axes")] = 0.05
    block.set_whitening(theta)
    return block, theta, lay


@pytest.mark.parametrize("name", ["spatial8_rigid_nominal", "planar4_rigid_nominal"])
def test_rigid_jacobian_matches_finite_differences(name):
    rob = robot(name)
    block, theta, lay = _block(rob, ("anchors", "attachments", "offsets", "latency"))
    J = block.jacobian(theta)
    h = np.where(np.array(lay.units) == "s", 1e-6, 1e-6)
    Jn = _fd_jacobian(block, theta, h)
    scale = np.abs(Jn).max(axis=0) + 1e-12
    assert np.max(np.abs(J - Jn) / scale) < 1e-5


def test_pulley_and_compliance_jacobian_matches_finite_differences():
    rob = robot("spatial4_pulleys_elastic_nominal")
    assert not rob.pulley_axis_given.all()
    block, theta, lay = _block(rob, ("anchors", "offsets", "pulley_axes", "compliance",
                                     "latency"), tension=True)
    J = block.jacobian(theta)
    units = np.array(lay.units)
    h = np.where(units == "1/N", 1e-8, 1e-6)
    Jn = _fd_jacobian(block, theta, h)
    scale = np.abs(Jn).max(axis=0) + 1e-12
    used = np.abs(Jn).max(axis=0) > 0
    assert np.max((np.abs(J - Jn) / scale)[:, used]) < 1e-4
    # the axes the file gives are held by the prior (std 0), the others free
    std = prior_std(lay, rob)[lay.slice("pulley_axes")]
    given = np.repeat(rob.pulley_axis_given, 2)
    assert np.all(std[given] == 0) and np.all(std[~given] > 0)


def test_axis_chart_round_trip():
    e0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.6, 0.0, 0.8]])
    chart = AxisChart(e0)
    assert np.allclose(chart.axes(np.zeros((3, 2))), e0)
    tilt = np.array([[0.1, -0.2], [0.0, 0.3], [0.05, 0.05]])
    h = 1e-7
    D = chart.d_tilt(tilt)
    for k in range(2):
        dt = np.zeros_like(tilt)
        dt[:, k] = h
        num = (chart.axes(tilt + dt) - chart.axes(tilt - dt)) / (2 * h)
        assert np.allclose(D[:, :, k], num, atol=1e-7)


def test_left_jacobian_turns_the_rotation_vector_rate_into_angular_velocity():
    rng = np.random.default_rng(3)
    phi = rng.normal(0, 0.5, 3)
    dphi = rng.normal(0, 1, 3)
    h = 1e-6
    Rdot = (so3_exp(phi + h * dphi) - so3_exp(phi - h * dphi)) / (2 * h)
    W = Rdot @ so3_exp(phi).T
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    assert np.allclose(so3_left_jacobian(phi) @ dphi, omega, atol=1e-7)
    assert np.allclose(so3_left_jacobian(np.zeros(3)), np.eye(3))


def _errors(res, truth):
    cal = res.robot
    ea = cal.anchors - truth.anchors
    eb = cal.attachments - truth.attachments
    eo = cal.length_offsets - truth.length_offsets
    sa = np.array([c.anchor_std for c in cal.cables])
    sb = np.array([c.attachment_std for c in cal.cables])
    so = np.array([c.length_offset_std for c in cal.cables])
    return (ea, eb, eo), (sa, sb, so)


def test_planar_rigid_calibration_within_its_std(tmp_path):
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=40, radius=0.3, rotation_deg=20, seed=2,
                              noise=NOISE)
    res = identify(run, nominal)
    (ea, eb, eo), (sa, sb, so) = _errors(res, truth)
    assert np.all(np.abs(ea) < 4.5 * sa) and np.all(np.abs(eb) < 4.5 * sb)
    assert np.all(np.abs(eo) < 4.5 * so)
    assert np.abs(ea).max() < 3e-3 and np.abs(eb).max() < 5e-4
    # the nominal was 2-3 cm off: the calibration moved it
    assert np.abs(nominal.anchors - truth.anchors).max() > 0.015
    out = res.save(tmp_path / "cal.toml")
    back = load_robot(out)
    assert back.is_rigid
    assert np.allclose(back.attachments, res.robot.attachments)
    assert all(c.attachment_std is not None for c in back.cables)
    assert "attachment_std" in out.read_text()


def test_spatial_rigid_calibration_within_its_std():
    truth, nominal = robot("spatial8_rigid_actual"), robot("spatial8_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=15, radius=0.4, rotation_deg=20, seed=3,
                              noise=NOISE)
    res = identify(run, nominal)
    (ea, eb, eo), (sa, sb, so) = _errors(res, truth)
    assert np.all(np.abs(ea) < 4.5 * sa) and np.all(np.abs(eb) < 4.5 * sb)
    assert np.all(np.abs(eo) < 4.5 * so)
    assert np.abs(eb).max() < 5e-4
    assert res.noise["pose_m"] == pytest.approx(3e-4, rel=0.25)


def test_rigid_latency_estimated():
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=30, radius=0.3, rotation_deg=20, seed=4,
                              noise=NOISE.replace(pose_latency=0.012))
    run.pose_latency = None  # unknown, as read from a log
    res = identify(run, nominal)
    tau, std = res.estimate("pose_latency")
    assert abs(tau - 0.012) < max(4 * std, 1e-3)


def test_the_ukf_and_recursive_methods_without_lengths_refuse_rigid_platforms():
    """The recursive methods run through the cable model (tests/test_recursive_rigid.py);
    the UKF (point-mass model) and a run without encoder lengths stay refused."""
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=5, radius=0.3, seed=5, noise=NOISE)
    with pytest.raises(MethodError, match="ukf.*rls, kalman or gradient"):
        identify(run, nominal, method="ukf")
    from cableid.identification.plan import Carries, make_plan

    tensions_only = Carries(lengths=False, tension=True, command=False, orientation=True)
    for method in ("rls", "kalman", "gradient"):
        with pytest.raises(MethodError, match="needs encoder lengths"):
            make_plan(method, tensions_only, nominal)
        for rob in (nominal, robot("spatial4_pulleys_elastic_nominal")):
            plan = make_plan(method, Carries(lengths=True, tension=True, command=False,
                                             latency=True, orientation=True), rob)
            assert plan.recursive and plan.blocks[0] == "kinematic"
            assert "latency" not in plan.layout  # the recursive methods report its lag


def test_rigid_platform_needs_the_orientation():
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=5, radius=0.3, seed=5, noise=NOISE)
    run.orientation = None
    with pytest.raises(NotIdentifiableError, match="orientation"):
        identify(run, nominal)


def test_a_run_without_rotation_names_the_attachments_and_the_motion_to_fix_it():
    truth, nominal = robot("spatial8_rigid_actual"), robot("spatial8_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=6, radius=0.3, rotation_deg=0.0, seed=6,
                              noise=NOISE)
    with pytest.raises(NotIdentifiableError) as err:
        identify(run, nominal)
    msg = str(err.value)
    assert "attachment_" in msg and "rotate the platform by +-10 deg about x and y and z" in msg
    assert "weakest directions" in msg


def test_planar_run_without_yaw_asks_for_yaw():
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=10, radius=0.3, rotation_deg=0.0, seed=6,
                              noise=NOISE)
    with pytest.raises(NotIdentifiableError, match="about the plane's normal"):
        identify(run, nominal)


def test_rotation_about_z_only_leaves_honest_attachment_z_std():
    truth, nominal = robot("spatial8_rigid_actual"), robot("spatial8_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=8, radius=0.3,
                              rotation_deg=np.array([0.0, 0.0, 20.0]), seed=7, noise=NOISE)
    with pytest.raises(NotIdentifiableError, match="about x and y") as err:
        identify(run, nominal)
    assert "attachment_z" in str(err.value)


def test_cli_calibrates_a_rigid_platform_from_a_third_party_ros2_log(tmp_path):
    """A planar rigid platform's log written by mcap_ros2 (PoseStamped with quaternions,
    JointState), read with the default topics (pose latency estimated), calibrated by
    ``cableid identify``; the calibrated file carries the attachments with their stds."""
    import tomllib

    from conftest import run_cli
    from io_helpers import write_mcap_ros2

    truth = robot("planar4_rigid_actual")
    run = synthetic_rigid_run(truth, duration=20, radius=0.3, rotation_deg=20, seed=8,
                              noise=NOISE.replace(pose_latency=0.008))
    log = write_mcap_ros2(tmp_path / "rigid.mcap", run)
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", str(log), "--robot", str(ROBOTS / "planar4_rigid_nominal.toml"),
                   "--output", str(out))
    assert proc.returncode == 0, proc.stderr
    doc = tomllib.loads(out.read_text())
    assert doc["platform"] == "rigid"
    cal = load_robot(out)
    for c, t in zip(cal.cables, truth.cables, strict=True):
        assert c.attachment_std is not None and c.anchor_std is not None
        assert np.all(np.abs(c.attachment - t.attachment) < 4.5 * c.attachment_std + 1e-4)
        assert np.all(np.abs(c.anchor - t.anchor) < 4.5 * c.anchor_std + 1e-4)
    table = doc["identification"]
    assert abs(table["pose_latency"] - 0.008) < max(4 * table["pose_latency_std"], 1e-3)
    assert table["rotation_span_deg"][0] > 20


def test_joint_fit_fuses_the_force_and_moment_balance():
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=30, radius=0.3, rotation_deg=20, seed=9,
                              noise=NOISE)
    kin = identify(run, nominal, method="kinematic")
    res = identify(run, nominal, method="joint")
    assert res.method == "joint" and "force" in res.residual_rms
    (ea, eb, eo), (sa, sb, so) = _errors(res, truth)
    assert np.all(np.abs(ea) < 4.5 * sa) and np.all(np.abs(eb) < 4.5 * sb)
    # the load cells (0.5 N) add information: the anchors' stds shrink
    assert res.std.filter(like="anchor_").sum() < kin.std.filter(like="anchor_").sum()
    # the wrench residual is the load cells' noise averaged over a camera interval
    assert res.noise["force_N"] < 0.5
    with pytest.raises(MethodError, match="joint or auto"):
        identify(run, nominal, method="force")


def test_newton_euler_wrench_balances_the_simulated_tensions():
    from cableid.model.cable_model import cable_geometry, platform_wrench

    truth = robot("spatial8_rigid_actual")
    t = np.linspace(0, 10, 5001)
    R, w, wd = orientation_states(t, 3, 20.0, 1)
    p = np.zeros((5001, 3))
    a = np.zeros((5001, 3))
    wrench = platform_wrench(truth, R, a, w, wd)
    # at rest with zero angular velocity the wrench is the weight, no moment
    rest = platform_wrench(truth, R, a)
    assert np.allclose(rest[:, :3], truth.mass * -truth.gravity) and np.allclose(rest[:, 3:], 0)
    # the moment is d/dt of the world-frame angular momentum I_w omega
    Iw = np.einsum("kij,jl,kml->kim", R, truth.inertia_matrix, R)
    L = np.einsum("kij,kj->ki", Iw, w)
    dL = np.gradient(L, t, axis=0)
    assert np.allclose(wrench[2:-2, 3:], dL[2:-2], atol=2e-3 * np.abs(dL).max())
    geo = cable_geometry(truth, p, R)
    assert geo.wrench_matrix.shape == (5001, 6, 8)


def test_attachments_known_from_a_prior_need_no_rotation():
    from dataclasses import replace

    from cableid.model.robot import CablePrior

    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    # the nominal file knows the attachments to 0.1 mm: no rotation needed for them
    nominal = replace(nominal, cables=tuple(
        replace(c, attachment=t.attachment, prior=CablePrior(attachment=[1e-4, 1e-4]))
        for c, t in zip(nominal.cables, truth.cables, strict=True)))
    run = synthetic_rigid_run(truth, duration=20, radius=0.3, rotation_deg=0.0, seed=10,
                              noise=NOISE)
    res = identify(run, nominal, method="kinematic")
    (ea, eb, _), (sa, sb, _) = _errors(res, truth)
    assert np.all(sb <= 1.01e-4) and np.all(np.abs(ea) < 4.5 * sa)


def test_pulley_axes_and_stiffness_identified_with_their_stds(tmp_path):
    """The suspended robot with pulleys and elastic cables: the swivel axes the nominal does
    not give and EA are identified (EA from the tension variation); the calibrated file
    carries ``pulley.axis_std`` and ``axial_stiffness_std``."""
    from dataclasses import replace

    from cableid.model.robot import Pulley
    from cableid.simulation.trajectories import MultiSine

    truth = robot("spatial4_pulleys_elastic_actual")
    nominal = robot("spatial4_pulleys_elastic_nominal")
    # the axes the nominal gives, as they are (a given axis is taken as exact)
    nominal = replace(nominal, cables=tuple(
        replace(c, pulley=Pulley(radius=c.pulley.radius, axis=t.pulley.axis))
        if c.pulley is not None and c.pulley.axis is not None and t.pulley is not None else c
        for c, t in zip(nominal.cables, truth.cables, strict=True)))
    traj = MultiSine(centre=np.array([0.0, 0.0, 2.5]),
                     amplitudes=np.diag([1.0, 0.8, 0.4]), omegas=np.array([0.61, 0.83, 1.07]),
                     phases=np.zeros((3, 3)), ramp=None)
    run = synthetic_rigid_run(truth, trajectory=traj, duration=20, seed=11,
                              noise=NOISE.replace(outlier_fraction=0.0))
    res = identify(run, nominal, method="kinematic")
    cal = res.robot
    ea = cal.axial_stiffness
    ea_std = np.array([c.axial_stiffness_std for c in cal.cables])
    assert np.all(np.abs(ea - truth.axial_stiffness) < 4.5 * ea_std)
    assert np.all(ea_std < 5e3)  # 80 kN +- 40 kN nominal: the tensions determine it
    free = ~nominal.pulley_axis_given
    for i in np.flatnonzero(free):
        c = cal.cables[i]
        assert c.pulley.axis_std is not None
        # the tilt is weakly determined (it trades with the pulley's horizontal position):
        # honest when the error is within its std
        err = np.arccos(np.clip(c.pulley.axis @ truth.pulley_axes[i], -1, 1))
        assert err < 4.5 * np.linalg.norm(c.pulley.axis_std)
        assert np.all(np.abs(cal.anchors[i] - truth.anchors[i])
                      < 4.5 * np.asarray(c.anchor_std) + 1e-4)
    out = res.save(tmp_path / "cal.toml")
    text = out.read_text()
    assert "axial_stiffness_std" in text and "axis_std" in text
    back = load_robot(out)
    assert np.allclose(back.axial_stiffness, ea)
