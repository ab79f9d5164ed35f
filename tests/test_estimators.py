"""Contract tests over every recursive estimator, plus closed-form checks."""

from __future__ import annotations

import numpy as np
import pytest

from cableid.estimators import (
    RLS,
    ContinuousRLS,
    EstimatorInputError,
    KalmanRW,
    NormalisedGradient,
    kalman_rw_step,
    make_estimator,
)

ESTIMATORS = [
    lambda: RLS(),
    lambda: RLS(forgetting=0.995, normalise=0.1),
    lambda: ContinuousRLS(beta=1.0, alpha=0.1, dt=1e-3, p0=1e3),
    lambda: NormalisedGradient(gamma=6.0, alpha=0.0, dt=1e-2),
    lambda: KalmanRW(q=1e-8, r=1e-4),
    lambda: KalmanRW(q=0.0, r=1e-4, block=7),
]
IDS = ["rls", "rls-forget-norm", "crls", "gradient", "kalman", "kalman-block"]


def _data(rng, n=400, p=3, m=2, noise=1e-2):
    theta = rng.normal(size=(p, m))
    Phi = rng.normal(size=(n, p))
    Z = Phi @ theta + noise * rng.normal(size=(n, m))
    return theta, Phi, Z


@pytest.mark.parametrize("make", ESTIMATORS, ids=IDS)
def test_fit_equals_looped_update(make):
    rng = np.random.default_rng(0)
    _, Phi, Z = _data(rng)
    theta0 = np.zeros((3, 2))
    a = make().reset(theta0).fit(Phi, Z)
    b = make().reset(theta0)
    hist = []
    for k in range(Phi.shape[0]):
        b.update(Phi[k], Z[k])
        hist.append(b.theta_.copy())
    if isinstance(a, KalmanRW) and a.block > 1:
        # block path folds samples; it agrees with the looped filter at q = 0
        np.testing.assert_allclose(a.theta_, b.theta_, rtol=1e-6, atol=1e-8)
        return
    np.testing.assert_allclose(a.theta_, b.theta_, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(a.history_, np.array(hist), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(a.P_, b.P_, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(a.noise_var_, b.noise_var_, rtol=1e-6)
    assert a.n_updates_ == b.n_updates_ == Phi.shape[0]


@pytest.mark.parametrize("make", ESTIMATORS, ids=IDS)
def test_scalar_and_matrix_outputs_agree(make):
    rng = np.random.default_rng(1)
    _, Phi, Z = _data(rng, m=2)
    full = make().reset(np.zeros((3, 2))).fit(Phi, Z)
    col = make().reset(np.zeros(3)).fit(Phi, Z[:, 1])
    np.testing.assert_allclose(full.theta_[:, 1], col.theta_, rtol=1e-9, atol=1e-12)
    assert col.theta_.shape == (3,) and col.std_.shape == (3,)
    assert full.std_.shape == (3, 2) and full.cov_.shape == (2, 3, 3)


@pytest.mark.parametrize("make", ESTIMATORS[:3] + ESTIMATORS[4:], ids=IDS[:3] + IDS[4:])
def test_converges_to_truth(make):
    rng = np.random.default_rng(2)
    theta, Phi, Z = _data(rng, n=3000, noise=1e-3)
    est = make().reset(np.zeros((3, 2))).fit(Phi, Z)
    np.testing.assert_allclose(est.theta_, theta, atol=5e-3)


def test_gradient_converges_slowly_but_surely():
    rng = np.random.default_rng(3)
    theta, Phi, Z = _data(rng, n=20000, noise=0.0)
    est = NormalisedGradient(gamma=6.0, alpha=1.0, dt=1e-2).reset(np.zeros((3, 2))).fit(Phi, Z)
    err = np.abs(est.history_ - theta).max(axis=(1, 2))
    assert err[100] > 1e-2  # not converged after 100 samples
    assert err[-1] < 1e-6


def test_rls_equals_batch_least_squares_with_honest_covariance():
    rng = np.random.default_rng(4)
    theta = np.array([1.0, -2.0, 0.5])
    sigma = 0.05
    errs, stds = [], []
    for _ in range(200):
        Phi = rng.normal(size=(60, 3))
        z = Phi @ theta + sigma * rng.normal(size=60)
        est = RLS(p0=1e9).reset(np.zeros(3)).fit(Phi, z)
        ls, *_ = np.linalg.lstsq(Phi, z, rcond=None)
        np.testing.assert_allclose(est.theta_, ls, rtol=1e-6, atol=1e-8)
        cov_ls = np.sum((z - Phi @ ls) ** 2) / 57 * np.linalg.inv(Phi.T @ Phi)
        np.testing.assert_allclose(est.cov_, cov_ls, rtol=1e-4)
        errs.append(est.theta_ - theta)
        stds.append(est.std_)
    z_scores = np.array(errs) / np.array(stds)
    assert 0.85 < np.sqrt(np.mean(z_scores**2)) < 1.15


def test_continuous_rls_forgets_a_parameter_jump():
    rng = np.random.default_rng(5)
    Phi = rng.normal(size=(8000, 2))
    theta = np.where(np.arange(8000)[:, None] < 4000, [1.0, 2.0], [1.5, 1.0])
    z = np.einsum("np,np->n", Phi, theta)
    forget = ContinuousRLS(beta=5.0, dt=1e-3).reset(np.zeros(2)).fit(Phi, z)
    keep = RLS().reset(np.zeros(2)).fit(Phi, z)
    np.testing.assert_allclose(forget.theta_, [1.5, 1.0], atol=1e-6)
    assert np.abs(keep.theta_ - [1.5, 1.0]).max() > 0.2


def test_kalman_filterpy_path_matches_pure_function():
    rng = np.random.default_rng(6)
    _, Phi, Z = _data(rng, n=50, m=1)
    kf = KalmanRW(q=1e-3, r=0.1, p0=10.0).reset(np.zeros(3))
    theta, P = np.zeros(3), 10.0 * np.eye(3)
    for k in range(50):
        kf.update(Phi[k], Z[k, 0])
        theta, P, _, _ = kalman_rw_step(theta, P, Phi[k], Z[k, 0], 1e-3, 0.1)
    np.testing.assert_allclose(kf.theta_, theta, rtol=1e-10)
    np.testing.assert_allclose(kf.P_, P, rtol=1e-8, atol=1e-14)


def test_bad_shapes_raise_clear_errors():
    est = RLS().reset(np.zeros((3, 2)))
    with pytest.raises(EstimatorInputError, match=r"phi must have shape \(3,\)"):
        est.update(np.zeros(4), np.zeros(2))
    with pytest.raises(EstimatorInputError, match=r"z must have shape \(2,\)"):
        est.update(np.zeros(3), 1.0)
    with pytest.raises(EstimatorInputError, match="reset"):
        RLS().update(np.zeros(3), 0.0)
    with pytest.raises(EstimatorInputError, match="forgetting"):
        RLS(forgetting=1.5)
    with pytest.raises(EstimatorInputError, match="unknown estimator"):
        make_estimator("nope")
