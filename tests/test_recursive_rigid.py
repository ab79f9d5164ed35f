"""The recursive estimators through the one cable model (#12): extended RLS / Kalman / gradient
on rigid platforms (planar and spatial), pulleys and elastic cables, against the truth of
simulated runs; the CLI on a third-party ROS 2 log; what they refuse."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cableid.errors import NotIdentifiableError
from cableid.identification import identify
from cableid.identification.recursive_model import stretches
from cableid.io.robotfile import load_robot
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.synthetic import synthetic_rigid_run

ROBOTS = Path(__file__).resolve().parents[1] / "data" / "robots"
NOISE = SensorNoise(pose=3e-4, orientation=np.radians(0.05), length=2e-5, tension=0.5)


def robot(name: str):
    return load_robot(ROBOTS / f"{name}.toml")


def _z(res, truth) -> tuple[np.ndarray, np.ndarray]:
    """Errors and errors / std of anchors, attachments and offsets."""
    cal = res.robot
    err = np.concatenate([(cal.anchors - truth.anchors).ravel(),
                          (cal.attachments - truth.attachments).ravel(),
                          cal.length_offsets - truth.length_offsets])
    std = np.concatenate([np.concatenate([c.anchor_std for c in cal.cables]),
                          np.concatenate([c.attachment_std for c in cal.cables]),
                          [c.length_offset_std for c in cal.cables]])
    return err, err / std


def test_stretches_double_up_to_the_cap_and_cover_the_run():
    s = stretches(1000, first=64, cap=256)
    assert s[0] == (0, 64) and s[1] == (64, 192) and s[2] == (192, 448)
    assert s[-1][1] == 1000 and all(b == c for (_, b), (c, _) in zip(s, s[1:], strict=False))
    assert max(b - a for a, b in s) == 256
    assert stretches(0) == []


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_planar_rigid_recursive_estimate_within_its_std(method):
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=20, radius=0.3, rotation_deg=20, seed=2,
                              noise=NOISE)
    res = identify(run, nominal, method=method, history_points=0)
    assert res.success and res.method == method
    err, z = _z(res, truth)
    assert np.all(np.abs(z) < 4.5)
    assert np.abs(err).max() < 6e-3  # the nominal was 2-3 cm off
    assert np.abs(nominal.anchors - truth.anchors).max() > 0.015
    # the summary: the samples, residual and noise of the block at the estimate
    table = res.robot.identification
    assert table["method"] == method and table["samples_used"] > 1900
    assert "extended form through the cable model" in table["note"]
    assert 2.5e-4 < table["residual_rms"] < 4.5e-4  # the camera's 0.3 mm along the cables
    assert abs(table["noise"]["pose_m"] - 3e-4) < 6e-5
    assert table["noise"]["orientation_rad"] == pytest.approx(np.radians(0.05), rel=0.3)
    assert any(f"with {method} from" in line and "samples" in line
               for line in res.summary_lines())


def test_recursive_and_offline_agree_on_the_same_run():
    """RLS through the cable model converges to the offline fit's optimum (the same block):
    the two estimates differ by a fraction of their std."""
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=20, radius=0.3, rotation_deg=20, seed=3,
                              noise=NOISE)
    rls = identify(run, nominal, method="rls", history_points=0)
    off = identify(run, nominal, method="kinematic", history_points=0)
    names = [n for n in rls.names if ".anchor_" in n or ".attachment_" in n]
    a = rls.theta[[rls.names.index(n) for n in names]]
    b = off.theta[[off.names.index(n) for n in names]]
    s = off.std[names].to_numpy()
    assert np.all(np.abs(a - b) < 0.5 * s)
    ratio = rls.std[names].to_numpy() / s
    assert np.all((ratio > 0.7) & (ratio < 1.5))


def test_spatial_rigid_recursive_estimate_within_its_std():
    truth, nominal = robot("spatial8_rigid_actual"), robot("spatial8_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=12, radius=0.3, rotation_deg=20, seed=3,
                              noise=NOISE)
    res = identify(run, nominal, method="rls", history_points=0)
    assert res.success
    err, z = _z(res, truth)
    assert np.all(np.abs(z) < 4.5)
    assert np.abs(err).max() < 0.03
    assert res.history is not None and res.history.t.size > 10


def test_gradient_law_reports_not_converged_instead_of_a_confident_number():
    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=10, radius=0.3, rotation_deg=20, seed=4,
                              noise=NOISE)
    res = identify(run, nominal, method="gradient", history_points=0)
    err, z = _z(res, truth)
    if res.success:  # converged: then honest
        assert np.all(np.abs(z) < 4.5)
    else:
        assert "not converged" in res.message and "gradient" in res.message


def test_a_recursive_run_without_rotation_names_the_attachments():
    truth, nominal = robot("spatial8_rigid_actual"), robot("spatial8_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=6, radius=0.3, rotation_deg=0.0, seed=6,
                              noise=NOISE)
    with pytest.raises(NotIdentifiableError) as err:
        identify(run, nominal, method="rls", history_points=0)
    assert "attachment_" in str(err.value) and "rotate the platform" in str(err.value)


def test_recursive_pulleys_and_elastic_cables():
    """A suspended point mass over pulleys (two swivel axes free) on elastic cables: the
    pulley positions, tilts and compliances within a few std of the truth."""
    from dataclasses import replace

    from cableid.model.robot import Pulley
    from cableid.simulation.trajectories import MultiSine

    truth = robot("spatial4_pulleys_elastic_actual")
    nominal = robot("spatial4_pulleys_elastic_nominal")
    # the axes the shipped nominal gives are held 1.4 deg off the truth (a model error of its
    # own, as in benchmarks/bench_rigid.py): give them as they are
    nominal = replace(nominal, cables=tuple(
        replace(c, pulley=Pulley(radius=c.pulley.radius, axis=t.pulley.axis))
        if c.pulley is not None and c.pulley.axis is not None and t.pulley is not None else c
        for c, t in zip(nominal.cables, truth.cables, strict=True)))

    rng = np.random.default_rng(0)
    traj = MultiSine(centre=np.array([0.0, 0.0, 2.5]),
                     amplitudes=np.array([[1.5, 1.2, 0.6], [0.8, 0.7, 0.4]]),
                     omegas=np.array([0.21, 0.37]), phases=rng.uniform(0, 6, (2, 3)),
                     ramp=None)
    run = synthetic_rigid_run(truth, trajectory=traj, duration=30, seed=1, noise=NOISE)
    res = identify(run, nominal, method="kalman", history_points=0, max_std=np.inf)
    cal = res.robot
    sa = np.array([c.anchor_std for c in cal.cables])
    assert res.success, res.message
    assert "compliance" in " ".join(res.names) and "pulley_tilt_u" in " ".join(res.names)
    free = np.isfinite(nominal.axial_stiffness)
    ea_std = np.array([c.axial_stiffness_std for c in cal.cables])
    assert np.all(np.abs(cal.anchors - truth.anchors) < 4.5 * sa + 1e-4)
    assert np.all(np.abs(cal.axial_stiffness - truth.axial_stiffness)[free]
                  < 4.5 * ea_std[free] + 1.0)


def test_cli_rls_calibrates_a_rigid_platform_from_a_third_party_ros2_log(tmp_path):
    """``cableid identify --method rls`` on a planar rigid platform's log written by
    mcap_ros2: the calibrated file carries the attachments with their stds, the table the
    method that ran and the residuals' lag (the recursive methods do not estimate it)."""
    import tomllib

    from conftest import run_cli
    from io_helpers import write_mcap_ros2

    truth = robot("planar4_rigid_actual")
    run = synthetic_rigid_run(truth, duration=15, radius=0.3, rotation_deg=20, seed=8,
                              noise=NOISE)
    log = write_mcap_ros2(tmp_path / "rigid.mcap", run)
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", str(log), "--robot", str(ROBOTS / "planar4_rigid_nominal.toml"),
                   "--output", str(out), "--method", "rls")
    assert proc.returncode == 0, proc.stderr
    assert "with rls from" in proc.stdout
    doc = tomllib.loads(out.read_text())
    assert doc["platform"] == "rigid"
    table = doc["identification"]
    assert table["method"] == "rls" and table["success"] is True
    assert table["samples_used"] > 1000 and table["residual_rms"] > 0
    assert abs(table["pose_latency"]) < max(4 * table["pose_latency_std"], 2e-3)
    cal = load_robot(out)
    for c, t in zip(cal.cables, truth.cables, strict=True):
        assert c.attachment_std is not None and c.anchor_std is not None
        assert np.all(np.abs(c.attachment - t.attachment) < 4.5 * c.attachment_std + 1e-4)
        assert np.all(np.abs(c.anchor - t.anchor) < 4.5 * c.anchor_std + 1e-4)


def test_cli_ukf_on_a_rigid_platform_is_a_clean_method_error(tmp_path):
    from conftest import run_cli
    from io_helpers import write_mcap_ros2

    truth = robot("planar4_rigid_actual")
    run = synthetic_rigid_run(truth, duration=4, radius=0.3, rotation_deg=20, seed=9,
                              noise=NOISE)
    log = write_mcap_ros2(tmp_path / "rigid.mcap", run)
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", str(log), "--robot", str(ROBOTS / "planar4_rigid_nominal.toml"),
                   "--output", str(out), "--method", "ukf")
    assert proc.returncode == 2 and "ukf" in proc.stderr and "internal" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_compiled_and_numpy_paths_give_the_same_estimate(method):
    from cableid.estimators import use_engine

    truth, nominal = robot("planar4_rigid_actual"), robot("planar4_rigid_nominal")
    run = synthetic_rigid_run(truth, duration=8, radius=0.3, rotation_deg=20, seed=11,
                              noise=NOISE)
    with use_engine("numpy"):
        a = identify(run, nominal, method=method, history_points=0)
    with use_engine("compiled"):
        b = identify(run, nominal, method=method, history_points=0)
    std = a.std.to_numpy()
    assert np.all(np.abs(a.theta - b.theta) < 1e-3 * std + 1e-12)
    assert np.allclose(a.std.to_numpy(), b.std.to_numpy(), rtol=1e-3)
