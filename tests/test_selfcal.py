"""Self-calibration (CONTRACT "Self-calibration"): known-truth cases, the gauge, priors fixing
it, the force balance, spools, too few poses, and the command line on logs written with the
mcap library."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest
from conftest import assert_clean_error, make_robot, run_cli
from selfcal_helpers import kabsch_align, write_cable_log

from cableid.errors import TooFewPosesError
from cableid.identification import identify
from cableid.model.cable_model import cable_model_lengths
from cableid.model.robot import CablePrior, Spool
from cableid.simulation.rest_poses import rest_pose_run

HP = np.array([[0.0, -1.712, -0.118], [1.493, 0.861, -0.127], [-1.487, 0.874, -0.0755],
               [0.0, 0.0, 2.453]])
HP_OFFSETS = np.array([1.7, 1.75, 1.72, 2.45])
NOMINAL_ERROR = np.array([[0.02, -0.03, 0.01], [-0.04, 0.02, 0.03], [0.03, 0.04, -0.02],
                          [-0.01, 0.03, -0.04]])  # 2-5 cm


def hangprinter(anchors=HP, offsets=HP_OFFSETS, **kw):
    return make_robot(anchors, mass=1.2, gravity=[0.0, 0.0, -9.81], tmin=1.0, tmax=60.0,
                      offsets=offsets, name="hp", **kw)


def poses(k, seed, lo=(-0.8, -0.8, 0.0), hi=(0.8, 0.8, 1.2)):
    return np.random.default_rng(seed).uniform(lo, hi, (k, len(lo)))


def test_noise_free_rest_poses_give_the_truth_up_to_a_rigid_motion():
    truth = hangprinter()
    nominal = hangprinter(HP + NOMINAL_ERROR, np.zeros(4))
    run = rest_pose_run(truth, poses(30, 1), samples_per_pose=3, encoder_noise=1e-9)
    r = identify(run, nominal)
    a = r.robot.anchors
    assert np.max(np.abs(kabsch_align(a, HP) - HP)) < 1e-6
    assert np.max(np.abs(r.robot.length_offsets - HP_OFFSETS)) < 1e-6
    ident = r.robot.identification
    assert ident["gauge"] == "nominal" and ident["method"] == "selfcal"
    assert len(ident["gauge_free"]) == 6
    # of the geometries the lengths cannot tell apart, the one closest to the nominal anchors:
    # no rigid motion brings the estimate closer to them
    assert np.max(np.abs(kabsch_align(a, nominal.anchors) - a)) < 1e-7


def test_rough_nominal_reaches_the_same_optimum():
    truth = hangprinter()
    run = rest_pose_run(truth, poses(40, 2), samples_per_pose=2, encoder_noise=1e-4, seed=2)
    rng = np.random.default_rng(5)
    rough = HP + rng.uniform(-0.3, 0.3, HP.shape) * np.array([1, 1, 1])
    rough = HP + 0.25 * np.sign(rng.normal(size=HP.shape)) * rng.uniform(0.8, 1.2, HP.shape)
    fine = identify(run, hangprinter(HP + NOMINAL_ERROR, np.zeros(4)))
    coarse = identify(run, hangprinter(rough, np.zeros(4)))
    a1 = kabsch_align(fine.robot.anchors, HP)
    a2 = kabsch_align(coarse.robot.anchors, HP)
    assert np.max(np.abs(a1 - a2)) < 1e-6
    assert np.max(np.abs(fine.robot.length_offsets - coarse.robot.length_offsets)) < 1e-6


def test_reported_std_matches_the_spread_over_seeds():
    """Offsets are gauge-free: their errors over seeds against the reported std."""
    truth = hangprinter()
    nominal = hangprinter(HP + NOMINAL_ERROR, np.zeros(4))
    z = []
    for seed in range(6):
        run = rest_pose_run(truth, poses(40, 10 + seed), samples_per_pose=1,
                            encoder_noise=1e-4, seed=seed)
        r = identify(run, nominal)
        std = r.std[[f"{c}.length_offset" for c in truth.cable_names]].to_numpy()
        z.append((r.robot.length_offsets - HP_OFFSETS) / std)
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.5 < rms < 2.0, rms


def test_priors_fix_the_gauge():
    """Six coordinates known exactly (as a Hangprinter owner states them) fix every rigid
    motion: the estimate is the truth itself, no alignment needed, and the known values have
    std 0."""
    truth = hangprinter()
    known = {0: [0.0, 0.0, 0.0], 1: [0.05, 0.0, 0.0], 2: [0.05, 0.05, 0.0]}
    cables = []
    nominal = hangprinter(HP + NOMINAL_ERROR, np.zeros(4))
    for i, c in enumerate(nominal.cables):
        if i in known:
            std = np.array(known[i])
            anchor = np.where(std == 0, HP[i], c.anchor)
            c = replace(c, anchor=anchor, prior=CablePrior(anchor=np.where(std == 0, 0.0,
                                                                           np.inf)))
        cables.append(c)
    nominal = replace(nominal, cables=tuple(cables))
    run = rest_pose_run(truth, poses(40, 3), encoder_noise=1e-4, seed=3)
    r = identify(run, nominal)
    assert r.robot.identification["gauge"] == "priors"
    err = (r.robot.anchors - HP).ravel()
    std = r.std[[f"{c}.anchor_{x}" for c in truth.cable_names for x in "xyz"]].to_numpy()
    fixed = std == 0
    assert fixed.sum() == 6 and np.all(err[fixed] == 0)
    assert np.all(np.abs(err[~fixed]) < 4 * std[~fixed] + 1e-9)


def test_soft_priors_bound_what_the_data_leave_open():
    """Priors of 1 cm on every anchor: the gauge is fixed by them ("priors"), and the anchors'
    std in the directions the lengths cannot see is of the prior's size."""
    truth = hangprinter()
    nominal = hangprinter(HP + 0.002, np.zeros(4))
    nominal = replace(nominal, cables=tuple(replace(c, prior=CablePrior(anchor=np.full(3, 0.01)))
                                            for c in nominal.cables))
    run = rest_pose_run(truth, poses(40, 4), encoder_noise=1e-4, seed=4)
    r = identify(run, nominal)
    ident = r.robot.identification
    assert ident["gauge"] == "priors" and ident["gauge_fixed_by_priors"]
    std = r.std[[n for n in r.names if ".anchor_" in n]].to_numpy()
    assert np.all(std < 0.01) and np.max(std) > 1e-3


def test_too_few_poses_says_how_many_more():
    truth = hangprinter()
    run = rest_pose_run(truth, poses(6, 5), samples_per_pose=20, encoder_noise=1e-4)
    with pytest.raises(TooFewPosesError, match=r"has 6 distinct poses.*at least 15 distinct "
                                               r"poses: record 9 more"):
        identify(run, hangprinter(HP + NOMINAL_ERROR))


def test_force_balance_at_rest_fixes_the_tilt():
    """With tensions at the rest poses and gravity, only the translations and the rotation
    about the vertical stay open."""
    truth = hangprinter()
    P = poses(30, 6, lo=(-0.3, -0.3, 0.3), hi=(0.3, 0.3, 0.9))
    from cableid.simulation.synthetic import realising_tensions

    tension = realising_tensions(truth, P, np.zeros_like(P))
    run = rest_pose_run(truth, P, tension=tension, samples_per_pose=3, encoder_noise=1e-4,
                        seed=6)
    r = identify(run, hangprinter(HP + NOMINAL_ERROR))
    ident = r.robot.identification
    assert sorted(ident["gauge_free"]) == ["rotation about z", "translation x",
                                           "translation y", "translation z"]
    assert "force" in ident["residuals"]
    # one load cell dead (a column the reader masks): the force rows are left out, the lengths
    # alone calibrate (the tilt is a gauge direction again), nothing NaN
    dead = replace(run, tension=run.tension.copy())
    dead.tension[:, 2] = np.nan
    r = identify(dead, hangprinter(HP + NOMINAL_ERROR))
    ident = r.robot.identification
    assert "force" not in ident["residuals"]
    assert "rotation about x" in ident["gauge_free"]
    assert np.isfinite(r.robot.anchors).all()


def test_scale_is_a_gauge_direction_when_every_spool_radius_is_identified():
    spool = Spool(radius=0.03, line_count=1, encoder="rad", identify=("radius",))
    truth = hangprinter()
    truth = replace(truth, cables=tuple(replace(c, spool=replace(spool, identify=()))
                                        for c in truth.cables))
    nominal = hangprinter(HP + NOMINAL_ERROR)
    nominal = replace(nominal, cables=tuple(replace(c, spool=spool) for c in nominal.cables))
    run = rest_pose_run(truth, poses(40, 7), encoder_noise=1e-4, seed=7)
    r = identify(run, nominal)
    assert "scale" in r.robot.identification["gauge_free"]
    assert all(s.radius_std is not None for s in r.robot.spools)


def test_planar_rigid_platform_with_known_attachments():
    anchors = np.array([[-1.5, -1.0], [1.5, -1.0], [1.5, 1.0], [-1.5, 1.0]])
    att = np.array([[-0.15, -0.1], [0.15, -0.1], [0.15, 0.1], [-0.15, 0.1]])
    truth = make_robot(anchors, mass=3.0, gravity=[0.0, -9.81], tmin=5.0, tmax=200.0,
                       offsets=[0.3, 0.2, 0.1, 0.0]).as_rigid(att[[1, 0, 3, 2]], 0.03)
    rng = np.random.default_rng(8)
    P = rng.uniform([-0.6, -0.4], [0.6, 0.4], (30, 2))
    yaw = rng.uniform(-0.3, 0.3, 30)
    from cableid.model.rotation import yaw_to_matrix

    run = rest_pose_run(truth, P, rotations=yaw_to_matrix(yaw), encoder_noise=1e-9)
    nominal = truth.with_anchors(anchors + 0.02).with_length_offsets(np.zeros(4))
    r = identify(run, nominal)
    assert np.max(np.abs(kabsch_align(r.robot.anchors, anchors) - anchors)) < 1e-6
    assert r.robot.identification["gauge_free"] == ["translation x", "translation y",
                                                    "rotation about z"]


def test_spatial_rigid_platform_with_six_cables_is_refused_clearly():
    """Six cables for six pose coordinates: the lengths alone cannot tell the poses from the
    geometry; the refusal says why and what is needed."""
    a = np.array([[-2.0, -1.5, 1.5], [2.0, -1.5, 1.5], [2.0, 1.5, 1.5], [-2.0, 1.5, 1.5],
                  [0.0, -1.5, -1.5], [0.0, 1.5, -1.5]])
    b = 0.1 * np.sign(a)
    truth = make_robot(a, mass=2.0, gravity=[0.0, 0.0, -9.81], tmin=1.0, tmax=500.0,
                       offsets=np.zeros(6)).as_rigid(b, np.eye(3) * 0.05)
    run = rest_pose_run(truth, poses(30, 4, (-0.3, -0.3, -0.3), (0.3, 0.3, 0.3)),
                        encoder_noise=1e-5)
    with pytest.raises(TooFewPosesError, match="redundant cables.*6 cables for 6 pose"
                                               ".*at least 7 cables, or a pose stream"):
        identify(run, truth)


# -- the command line ----------------------------------------------------------------------------
def _robot_file(path, robot):
    from cableid.io.robotfile import save_robot

    save_robot(robot, path)
    return path


def test_cli_self_calibrates_a_log_without_poses(tmp_path):
    truth = hangprinter()
    run = rest_pose_run(truth, poses(40, 9), samples_per_pose=3, encoder_noise=1e-4, seed=9)
    log = write_cable_log(tmp_path / "rest.mcap", run.cable_t, truth.cable_names, run.length)
    nominal = _robot_file(tmp_path / "nominal.toml", hangprinter(HP + NOMINAL_ERROR))
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", nominal, "--output", out)
    assert proc.returncode == 0, proc.stderr
    cal = tomllib.loads(out.read_text())
    assert cal["identification"]["gauge"] == "nominal"
    assert cal["identification"]["distinct_poses"] == 40
    a = np.array([c["anchor"] for c in cal["cables"]])
    assert np.max(np.linalg.norm(kabsch_align(a, HP) - HP, axis=1)) < 5e-3
    assert all(len(c["anchor_std"]) == 3 for c in cal["cables"])


def test_cli_too_few_poses_is_one_line_and_writes_nothing(tmp_path):
    truth = hangprinter()
    run = rest_pose_run(truth, poses(4, 10), samples_per_pose=5, encoder_noise=1e-4)
    log = write_cable_log(tmp_path / "few.mcap", run.cable_t, truth.cable_names, run.length)
    nominal = _robot_file(tmp_path / "nominal.toml", hangprinter(HP + NOMINAL_ERROR))
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", nominal, "--output", out)
    assert_clean_error(proc, "4 distinct poses", "more")
    assert not out.exists()


def test_cli_topic_map_naming_an_absent_pose_topic_is_still_an_error(tmp_path):
    truth = hangprinter()
    run = rest_pose_run(truth, poses(30, 11), encoder_noise=1e-4)
    log = write_cable_log(tmp_path / "rest.mcap", run.cable_t, truth.cable_names, run.length)
    nominal = _robot_file(tmp_path / "nominal.toml", truth)
    (tmp_path / "map.toml").write_text('[topics]\npose = "/vicon/platform"\n')
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", nominal, "--output", out, "--topics",
                   tmp_path / "map.toml")
    assert_clean_error(proc, "/vicon/platform")
    assert not out.exists()


def test_cli_pose_based_method_on_a_pose_free_log_is_an_error(tmp_path):
    truth = hangprinter()
    run = rest_pose_run(truth, poses(30, 12), encoder_noise=1e-4)
    log = write_cable_log(tmp_path / "rest.mcap", run.cable_t, truth.cable_names, run.length)
    nominal = _robot_file(tmp_path / "nominal.toml", truth)
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", log, "--robot", nominal, "--output", out, "--method", "kinematic")
    assert_clean_error(proc, "pose stream", "selfcal")
    assert not out.exists()


def test_lengths_model_is_the_one_cable_model():
    """The residual at the truth is zero: the fit and the simulation share the cable model."""
    truth = hangprinter()
    P = poses(5, 13)
    run = rest_pose_run(truth, P, encoder_noise=0.0)
    assert np.allclose(run.length + truth.length_offsets, cable_model_lengths(truth, P))


def test_a_known_home_pose_fixes_the_translation():
    """A few poses in an otherwise pose-free log (home, where the encoders were zeroed) are
    known poses: the translations are no longer open, the rotations about home are."""
    from dataclasses import replace as dc_replace

    truth = hangprinter()
    P = np.r_[np.zeros((1, 3)), poses(30, 14)]
    run = rest_pose_run(truth, P, encoder_noise=1e-9)
    run = dc_replace(run, pose_t=run.cable_t[:1].copy(), pose=np.zeros((1, 3)))
    r = identify(run, hangprinter(HP + NOMINAL_ERROR))
    ident = r.robot.identification
    assert ident["gauge"] == "nominal"
    # three directions left (the rotations about home: combinations of the named generators)
    assert ident["gauge_free"] == ["3 combination(s) of translation x, translation y, "
                                   "translation z, rotation about x, rotation about y, "
                                   "rotation about z"]
    # the distances from home are frame-free: they come out exactly
    assert np.allclose(np.linalg.norm(r.robot.anchors, axis=1), np.linalg.norm(HP, axis=1),
                       atol=1e-6)


def test_pose_based_fit_reads_spools_and_is_the_posterior():
    """With a camera: counts through the spools, spool radius and buildup identified with std,
    values known exactly (prior 0) held at the nominal."""
    from cableid.io.robotfile import load_robot
    from cableid.io.run import Run
    from cableid.model.cable_model import length_to_encoder

    truth = load_robot("data/robots/hangprinter4_actual.toml")
    nominal = load_robot("data/robots/hangprinter4_nominal.toml")
    t = np.arange(0, 30, 0.01)
    P = np.stack([0.6 * np.sin(0.7 * t), 0.6 * np.sin(0.53 * t + 1), 0.6 + 0.5 * np.sin(
        0.31 * t)], axis=1)
    rng = np.random.default_rng(15)
    counts = np.round(length_to_encoder(truth, cable_model_lengths(truth, P)))
    run = Run(t0_ns=0, cable_names=truth.cable_names, dimension=3, pose_t=t,
              pose=P + rng.normal(0, 2e-4, P.shape), cable_t=t, length=counts)
    r = identify(run, nominal, method="kinematic")
    df = r.to_pandas()
    assert df.loc["A.anchor_x", "std"] == pytest.approx(0.0, abs=1e-8)
    assert df.loc["A.anchor_x", "estimate"] == pytest.approx(0.0, abs=1e-8)
    radius = df.loc[[f"{c}.spool_radius" for c in "ABCD"]]
    true_r = np.array([s.radius for s in truth.spools])
    assert np.all(np.abs(radius["estimate"] - true_r) < 4 * radius["std"] + 1e-6)
    assert all(s.radius_std is not None and s.buildup_std is not None for s in r.robot.spools)
