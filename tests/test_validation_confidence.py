"""Validation with its confidence: model samples, the spread of a calibration, the pipeline."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from cableid.errors import SimulationInputError
from cableid.io.robotfile import load_robot
from cableid.simulation import simulate
from cableid.simulation.montecarlo import METRIC_COLUMNS, model_samples
from cableid.simulation.trajectories import named_trajectory
from cableid.simulation.validate import anchor_samples, validate

ROBOTS = REPO / "data" / "robots"


@pytest.fixture(scope="module")
def lab():
    return load_robot(ROBOTS / "lab4_vertical_actual.toml")


def test_model_samples_equal_one_simulation_each(lab):
    nominal = load_robot(ROBOTS / "lab4_vertical_nominal.toml")
    rng = np.random.default_rng(0)
    A = nominal.anchors[None] + 0.01 * rng.standard_normal((3, 4, 2))
    traj = named_trajectory("stopgo", lab, duration=8.0)
    mc = model_samples(lab, nominal, A, controller="pda", duration=8.0, trajectory=traj)
    assert mc.metrics.shape == (3, len(METRIC_COLUMNS))
    for r in range(3):
        s = simulate(lab, nominal.with_anchors(A[r]), controller="pda", estimator="none",
                     duration=8.0, trajectory=traj).summary
        # the same runs but for the internal-tension scale (alpha), fixed from the model's
        # anchors for all samples instead of each sample's (a 1e-4 relative effect here)
        for k in ("l2_error", "max_error_last_5s", "final_anchor_error"):
            assert mc.metrics[r, METRIC_COLUMNS.index(k)] == pytest.approx(s[k], rel=2e-3)
    with pytest.raises(SimulationInputError, match="shape"):
        model_samples(lab, nominal, A[:, :3], duration=1.0)


def test_anchor_samples_follow_the_stds(lab):
    assert anchor_samples(lab, 10) is None  # no anchor_std in the file
    std = np.array([[0.01, 0.02]] * 4)
    cal = lab.with_anchors(lab.anchors, std)
    draws = anchor_samples(cal, 4000, seed=1)
    np.testing.assert_allclose(draws.mean(axis=0), lab.anchors, atol=3e-3)
    np.testing.assert_allclose(draws.std(axis=0), std, rtol=0.05)


def test_validate_reports_the_spread_and_a_statement(lab):
    nominal = load_robot(ROBOTS / "lab4_vertical_nominal.toml")
    cal = lab.with_anchors(lab.anchors, np.full((4, 2), 1e-3))
    v = validate(lab, nominal, cal, duration=10.0, samples=6)
    assert v.info["reference"] == "StopGo" and v.info["compensation"] is True
    c = v.confidence
    assert c["samples"] == 6
    for k in ("l2_error", "max_error_last_5s"):
        assert c[f"{k}.p50"] <= c[f"{k}.p95"]
        assert 0.0 <= c[f"{k}.better_fraction"] <= 1.0
    # the calibrated model here is the truth (1 mm stds): clearly better than the nominal
    assert c["max_error_last_5s.better_fraction"] == 1.0
    assert c["max_error_last_5s.nominal_over_p95"] > 3
    assert "95th percentile" in v.statement()
    df = v.to_pandas()
    assert {"calibrated_p50", "calibrated_p95"} <= set(df.columns)
    assert v.summary["confidence.max_error_last_5s.p95"] == c["max_error_last_5s.p95"]
    with pytest.raises(SimulationInputError, match="samples"):
        validate(lab, nominal, cal, samples=-1)


def test_validate_a_rigid_platform():
    truth = load_robot(ROBOTS / "planar4_rigid_actual.toml")
    nominal = load_robot(ROBOTS / "planar4_rigid_nominal.toml")
    cal = truth.with_anchors(truth.anchors, np.full((4, 2), 5e-4))
    v = validate(truth, nominal, cal, duration=8.0, samples=3)
    assert v.nominal.controller == "pid" and v.nominal.gains.ki == 0.0
    assert v.confidence["samples"] == 3
    assert v.improvement["max_error_last_5s"] > 1
