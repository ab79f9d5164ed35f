"""Reported stds against actual errors on simulated runs with known truth (issue 15): the
recursive methods and the offline fit, static friction under velocity noise; the pieces they
rest on (the linearised kinematic rows, the encoder-rate filter). The full figures (20 seeds,
three robots) are ``benchmarks/bench_honesty.py``; these few seeds catch a return to
over-confidence (the old recursive stds were 10-20x too small, the friction stds 3-5x)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cableid.identification import identify
from cableid.identification.recursive import RELINEARISE_FIRST, _stretches, linearised_rows
from cableid.identification.result import nominal_theta
from cableid.identification.smoothing import (
    rate_from_positions,
    rate_window,
    white_noise_from_differences,
)
from cableid.io.robotfile import load_robot
from cableid.simulation.synthetic import synthetic_run

REPO = Path(__file__).resolve().parents[1]
TRUTH = load_robot(REPO / "data/robots/lab4_vertical_actual.toml")
NOMINAL = load_robot(REPO / "data/robots/lab4_vertical_nominal.toml")
SEEDS = (11, 12, 13, 14)


@pytest.fixture(scope="module")
def runs():
    return [synthetic_run(TRUTH, trajectory="multisine", duration=15.0, cable_rate=100.0,
                          seed=s) for s in SEEDS]


def _z(res) -> np.ndarray:
    geo = [k for k, u in enumerate(res.units) if u == "m"]
    err = res.theta[geo] - nominal_theta(TRUTH, res.names)[geo]
    return err / res.std.to_numpy()[geo]


@pytest.mark.parametrize("method", ["kinematic", "rls", "kalman"])
def test_reported_std_follows_the_error_over_seeds(runs, method):
    z = np.concatenate([_z(identify(run, NOMINAL, method=method, history_points=0))
                        for run in runs])
    # 4 seeds x 12 parameters: the RMS of honest z-scores is 1 within ~0.2 (the parameters of
    # a run are correlated); over-confidence by 2x or more would give an RMS of 2 or more
    rms = float(np.sqrt(np.mean(z**2)))
    assert 0.4 < rms < 1.8, rms
    assert np.abs(z).max() < 5.0


def test_recursive_summary_counts_samples_and_residuals(runs):
    res = identify(runs[0], NOMINAL, method="kalman", history_points=0)
    assert res.method == "kalman" and res.success
    assert res.n_samples["kinematic"] > 0.9 * runs[0].pose_t.shape[0]
    assert res.residual_rms["kinematic"] == pytest.approx(1e-3, rel=0.3)  # 1 mm camera
    table = res.robot.identification
    assert table["samples_used"] == res.n_samples["kinematic"]
    assert table["residual_rms"] == pytest.approx(res.residual_rms["kinematic"])
    assert table["success"] is True
    line = res.summary_lines()[0]
    assert line.startswith("identified 12 parameters with kalman from ") and " 0 samples" \
        not in line


def test_gradient_that_has_not_converged_says_so(runs):
    res = identify(runs[0], NOMINAL, method="gradient", history_points=0)
    assert not res.success and res.message.startswith("not converged: the gradient estimate")
    assert res.robot.identification["success"] is False
    assert any(ln.startswith("warning: not converged") for ln in res.summary_lines())


def test_static_friction_under_velocity_noise_is_honest():
    z, rel = [], []
    for seed in (21, 22):
        run = synthetic_run(TRUTH, trajectory="multisine", duration=30.0, cable_rate=200.0,
                            seed=seed)
        rng = np.random.default_rng(seed)
        noisy = replace(run, velocity=run.velocity
                        + 2e-3 * rng.standard_normal(run.velocity.shape))
        res = identify(noisy, NOMINAL, history_points=0)
        assert "cable rates for friction from the encoder lengths" in \
            res.robot.identification["note"]
        for c in TRUTH.cable_names:
            for key in ("static_pos", "static_neg"):
                est, std = res.estimate(f"{c}.{key}")
                true = float(nominal_theta(TRUTH, (f"{c}.{key}",))[0])
                z.append((est - true) / std)
                rel.append(abs(est - true) / abs(true))
    # with the log's noisy velocity this was 13 % off at RMS z 3.5 (bench_honesty, 3 seeds)
    assert float(np.sqrt(np.mean(np.square(z)))) < 2.2
    assert float(np.mean(rel)) < 0.08


def test_clean_logged_velocity_is_kept():
    run = synthetic_run(TRUTH, trajectory="multisine", duration=20.0, cable_rate=200.0, seed=3)
    res = identify(run, NOMINAL, history_points=0)
    assert "cable rates for friction" not in res.robot.identification.get("note", "")


def test_linearised_rows_are_the_tangent_of_the_kinematic_model():
    rng = np.random.default_rng(0)
    a, o = np.array([2.0, 1.5]), 0.2
    p = rng.uniform(-0.5, 0.5, (50, 2))
    e = np.linalg.norm(p - a, axis=1) - o
    H, z = linearised_rows(p, e, np.array([*a, o]))
    np.testing.assert_allclose(H @ np.array([*a, o]), z, atol=1e-12)  # exact at the truth
    # at another point: the first-order Taylor expansion of |p - a| - o
    x = np.array([2.01, 1.49, 0.19])
    H, z = linearised_rows(p, e, x)
    for k in range(3):
        dx = np.zeros(3)
        dx[k] = 1e-6
        model = lambda xx: np.linalg.norm(p - xx[:2], axis=1) - xx[2]  # noqa: E731
        np.testing.assert_allclose(-H[:, k], -(model(x + dx) - model(x - dx)) / 2e-6,
                                   rtol=1e-6, atol=1e-9)
    # the rows' prediction at x is the model's: z - H x = e - model(x)
    np.testing.assert_allclose(z - H @ x, e - (np.linalg.norm(p - x[:2], axis=1) - x[2]),
                               atol=1e-12)


def test_stretches_double_and_cover_the_run():
    s = _stretches(1000)
    assert s[0] == (0, RELINEARISE_FIRST) and s[-1][1] == 1000
    assert all(b == c for (_, b), (c, _) in zip(s, s[1:], strict=False))
    assert [b - a for a, b in s[:-1]] == [RELINEARISE_FIRST * 2**k for k in range(len(s) - 1)]


def test_rate_from_positions_exact_on_quadratics_and_noise_as_predicted():
    t = np.arange(2000) * 0.005
    x = (0.3 + 0.2 * t - 0.05 * t**2)[:, None]
    v, ok = rate_from_positions(t, x, np.array([2e-5]), 5e-4)
    np.testing.assert_allclose(v[ok, 0], 0.2 - 0.1 * t[ok], atol=1e-10)
    rng = np.random.default_rng(1)
    sigma = 2e-5
    noisy = x + sigma * rng.standard_normal(x.shape)
    noise = white_noise_from_differences(noisy)
    assert noise[0] == pytest.approx(sigma, rel=0.1)
    v, ok = rate_from_positions(t, noisy, noise, 5e-4)
    M = rate_window(float(noise[0]), 0.005, 5e-4)
    predicted = noise[0] / 0.005 * np.sqrt(12 / (M * (M * M - 1)))
    assert predicted <= 5e-4
    assert np.std(v[ok, 0] - (0.2 - 0.1 * t[ok])) == pytest.approx(predicted, rel=0.15)
    # a gap: samples whose window spans it are masked
    tg = t.copy()
    tg[1000:] += 0.5
    _, okg = rate_from_positions(tg, x, np.array([2e-5]), 5e-4)
    assert not okg[1000 - M // 2: 1000 + M // 2].any()
    assert okg[M // 2: 1000 - M // 2].all() and not okg[: M // 2].any()  # edges too


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("block", [16, 50])
def test_block_kalman_noise_estimate_equals_the_per_sample_one(engine, block):
    from cableid.estimators import KalmanRW, use_engine

    rng = np.random.default_rng(0)
    H = rng.standard_normal((32, 3))
    z = H @ np.array([1.0, 2.0, 3.0]) + 0.01 * rng.standard_normal(32)
    with use_engine(engine):
        ref = KalmanRW(r=1e-4).reset(np.zeros(3)).fit(H, z)
        blk = KalmanRW(r=1e-4, block=block).reset(np.zeros(3)).fit(H, z)
    # constant parameters (q = 0): the same posterior, and the same residual variance (the
    # least-squares one); the old block statistic gave 4e-10 for one block of 32 samples
    np.testing.assert_allclose(blk.noise_var_, ref.noise_var_, rtol=1e-6)
    np.testing.assert_allclose(blk.std_, ref.std_, rtol=1e-6)
    r = z - H @ np.linalg.lstsq(H, z, rcond=None)[0]
    assert float(blk.noise_var_) == pytest.approx(float(r @ r) / (32 - 3), rel=1e-3)
