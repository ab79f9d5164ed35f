"""Contract tests over every recursive estimator, plus closed-form checks."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from cableid.estimators import (
    ESTIMATORS as REGISTRY,
)
from cableid.estimators import (
    RLS,
    ContinuousRLS,
    EstimatorInputError,
    KalmanRW,
    KinematicUKF,
    NormalisedGradient,
    get_engine,
    kalman_rw_step,
    make_estimator,
    set_engine,
    use_engine,
)
from cableid.estimators import base as estimators_base

ESTIMATORS = [
    lambda: RLS(),
    lambda: RLS(forgetting=0.995, normalise=0.1),
    lambda: ContinuousRLS(beta=1.0, alpha=0.1, dt=1e-3, p0=1e3),
    lambda: NormalisedGradient(gamma=6.0, alpha=0.0, dt=1e-2),
    lambda: KalmanRW(q=1e-8, r=1e-4),
    lambda: KalmanRW(q=0.0, r=1e-4, block=7),
]
IDS = ["rls", "rls-forget-norm", "crls", "gradient", "kalman", "kalman-block"]


def assert_cov_close(a, b, rtol):
    """Covariance matrices agree entry by entry relative to ``sqrt(P_ii P_jj)``: variances to
    ``rtol`` relative, correlations to ``rtol`` absolute.

    Why not an rtol on each entry: the first updates from ``P0 = 1e6 I`` cancel entries of
    size 1e6 down to the final ~2.5e-3 (a condition of ~4e8), so every entry of ``P`` carries
    an absolute rounding error of about ``eps * p0`` (3e-11 here, ~1e-8 of the diagonal), and
    how it rounds depends on the BLAS kernels (OpenBLAS SkylakeX, Haswell, Prescott differ).
    An off-diagonal entry 600x smaller than the diagonal then differs by ~1e-5 of itself
    between paths that are both right; measured against the diagonal it is the 1e-8 it is.
    """
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    d = np.sqrt(np.abs(np.diagonal(b, axis1=-2, axis2=-1)))
    scale = d[..., :, None] * d[..., None, :]
    worst = float(np.max(np.abs(a - b) / scale))
    assert worst <= rtol, f"covariance differs by {worst:.3g} of sqrt(P_ii P_jj) > {rtol}"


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
    assert_cov_close(a.P_, b.P_, 1e-6)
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


@pytest.mark.parametrize("block", [1, 10])
@pytest.mark.parametrize("r", [0.05**2, 1.0])
def test_kalman_covariance_is_the_least_squares_covariance(r, block):
    # q = 0: the filter is least squares with prior P0, whatever r; P_ carries r, and cov_
    # rescales it by the estimated noise (or takes it as it is when r is known)
    rng = np.random.default_rng(8)
    theta, sigma = np.array([1.0, -2.0, 0.5]), 0.05
    Phi = rng.normal(size=(600, 3))
    z = Phi @ theta + sigma * rng.normal(size=600)
    ls = RLS(p0=1e6).reset(np.zeros(3)).fit(Phi, z)
    est = KalmanRW(q=0.0, r=r, p0=1e6, block=block).reset(np.zeros(3)).fit(Phi, z)
    # the block filter takes each sample's innovation under its block's prior: a slightly
    # different (still consistent) noise estimate; per sample, the first innovations (under
    # P0 = 1e6 I, i.e. 4e8 r for the small r) round to a few 1e-6 of the sum
    np.testing.assert_allclose(est.noise_var_, ls.noise_var_, rtol=3e-5 if block == 1 else 0.02)
    assert_cov_close(est.cov_ / est.noise_var_, ls.cov_ / ls.noise_var_, 1e-6)
    known = KalmanRW(q=0.0, r=r, p0=1e6, block=block, estimate_noise=False)
    known.reset(np.zeros(3)).fit(Phi, z)
    assert_cov_close(known.cov_, r * np.linalg.inv(Phi.T @ Phi), 1e-6)
    np.testing.assert_array_equal(known.cov_, known.P_)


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


# ---------------------------------------------------------------------------------------------
# compiled (numba) batch paths against the per-sample recursion and the numpy fallback
# ---------------------------------------------------------------------------------------------
def _makers(p):
    """Every estimator with forgetting < 1 and normalisation on where it has them."""
    return {
        "rls": lambda: RLS(),
        "rls-forget-norm": lambda: RLS(forgetting=0.995, normalise=0.1, p0=1e3),
        "crls": lambda: ContinuousRLS(beta=2.0, alpha=0.5, dt=1e-3, p0=1e3),
        "gradient": lambda: NormalisedGradient(gamma=6.0, alpha=0.5, dt=1e-2),
        "gradient-matrix": lambda: NormalisedGradient(
            gamma=np.diag(np.linspace(2.0, 8.0, p)) + 0.1, alpha=0.5, dt=1e-2),
        "kalman": lambda: KalmanRW(q=1e-6, r=1e-2, p0=1e3),
        "kalman-block": lambda: KalmanRW(q=1e-6, r=1e-2, p0=1e3, block=2 * p + 1),
    }


NAMES = list(_makers(3))


@pytest.fixture(params=["compiled", "numpy"])
def engine(request):
    """Run a test with the compiled batch paths and again with the numpy fallback."""
    with use_engine(request.param):
        yield request.param


def _fit(make, Phi, Z, theta0, compiled, every=1):
    with use_engine("compiled" if compiled else "numpy"):
        return make().reset(theta0).fit(Phi, Z, every=every)


def _close(a, b, rtol):
    """Max difference relative to the largest entry of ``b``."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    scale = max(float(np.max(np.abs(b))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= rtol * scale, float(np.max(np.abs(a - b))) / scale


@pytest.mark.parametrize("p", [3, 5, 12])
@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("name", NAMES)
def test_compiled_fit_equals_looped_update(name, p, m):
    rng = np.random.default_rng(10 + p + m)
    theta, Phi, Z = _data(rng, n=600, p=p, m=2)
    if m == 1:
        Z, theta0 = Z[:, 0], np.zeros(p)
    else:
        theta0 = np.zeros((p, m))
    make = _makers(p)[name]
    a = _fit(make, Phi, Z, theta0, compiled=True)
    b = make().reset(theta0)
    hist = []
    for k in range(Phi.shape[0]):
        b.update(Phi[k], Z[k])
        hist.append(b.theta_.copy())
    hist = np.array(hist)
    if isinstance(a, KalmanRW) and a.block > 1:
        # the block filter differs from the per-sample one by the process noise only
        _close(a.theta_, b.theta_, 1e-3)
        return
    _close(a.theta_, b.theta_, 1e-9)
    _close(a.history_, hist, 1e-8)
    # the compiled P_ is exactly symmetric; the per-sample covariance update drifts from
    # symmetry by rounding (~1e-8 relative here), so compare with its symmetric part
    _close(a.P_, 0.5 * (b.P_ + b.P_.T), 1e-8)
    if not isinstance(a, NormalisedGradient):  # there P_ = inv(inv(P0) + sum) as in numpy
        np.testing.assert_array_equal(a.P_, a.P_.T)
    _close(a.noise_var_, b.noise_var_, 1e-8)
    assert a.n_updates_ == b.n_updates_ == Phi.shape[0]
    assert a.theta_.shape == theta0.shape and a.history_.shape == (Phi.shape[0], *theta0.shape)


@pytest.mark.parametrize("p", [3, 5, 12])
@pytest.mark.parametrize("name", NAMES)
def test_compiled_fit_equals_numpy_path(name, p):
    rng = np.random.default_rng(20 + p)
    _, Phi, Z = _data(rng, n=3000, p=p, m=2)
    make = _makers(p)[name]
    theta0 = np.zeros((p, 2))
    for every in (1, 7):
        a = _fit(make, Phi, Z, theta0, compiled=True, every=every)
        b = _fit(make, Phi, Z, theta0, compiled=False, every=every)
        _close(a.theta_, b.theta_, 1e-9)
        # the first few estimates (fewer samples than parameters, P0 large) are ill-conditioned
        _close(a.history_[p:], b.history_[p:], 1e-8)
        _close(a.P_, b.P_, 1e-9)
        _close(a.noise_var_, b.noise_var_, 1e-9)
        assert a.history_.shape == b.history_.shape == (3000 // every, p, 2)
        assert a._neff == pytest.approx(b._neff, rel=1e-12)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("name", NAMES)
def test_every_thins_history_only(name, compiled):
    rng = np.random.default_rng(30)
    _, Phi, Z = _data(rng, n=250, p=4, m=2)
    make = _makers(4)[name]
    full = _fit(make, Phi, Z, np.zeros((4, 2)), compiled)
    thin = _fit(make, Phi, Z, np.zeros((4, 2)), compiled, every=10)
    np.testing.assert_allclose(thin.theta_, full.theta_, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(thin.history_, full.history_[9::10], rtol=1e-9, atol=1e-12)
    assert thin.history_.shape == (25, 4, 2)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("name", NAMES)
def test_fit_in_two_parts_equals_one_fit(name, compiled):
    rng = np.random.default_rng(31)
    _, Phi, Z = _data(rng, n=700, p=5, m=2)
    make = _makers(5)[name]
    whole = _fit(make, Phi, Z, np.zeros((5, 2)), compiled)
    with use_engine("compiled" if compiled else "numpy"):
        # 385 = 35 blocks of 11: the block filter's blocks line up
        parts = make().reset(np.zeros((5, 2))).fit(Phi[:385], Z[:385]).fit(Phi[385:], Z[385:])
    np.testing.assert_allclose(parts.theta_, whole.theta_, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(parts.P_, whole.P_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(parts.noise_var_, whole.noise_var_, rtol=1e-8)
    assert parts.n_updates_ == 700


@pytest.mark.parametrize("p", [3, 12])
def test_compiled_kalman_matches_filterpy_and_pure_function(p):
    rng = np.random.default_rng(40 + p)
    _, Phi, Z = _data(rng, n=300, p=p, m=1)
    q, r = 1e-4, 0.05
    fit = KalmanRW(q=q, r=r, p0=10.0).reset(np.zeros(p)).fit(Phi, Z[:, 0])
    kf = KalmanRW(q=q, r=r, p0=10.0).reset(np.zeros(p))  # update: filterpy KalmanFilter
    theta, P = np.zeros(p), 10.0 * np.eye(p)
    for k in range(300):
        kf.update(Phi[k], Z[k, 0])
        theta, P, _, _ = kalman_rw_step(theta, P, Phi[k], Z[k, 0], q, r)
        if k in (0, p, 299):
            np.testing.assert_allclose(fit.history_[k], kf.theta_, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fit.theta_, kf.theta_, rtol=1e-10)
    np.testing.assert_allclose(fit.theta_, theta, rtol=1e-10)
    np.testing.assert_allclose(fit.P_, kf.P_, rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(fit.P_, P, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize("block", [3, 10, 40])
def test_block_filter_equals_per_sample_filter_for_constant_parameters(block, engine):
    # q = 0: folding a block is exact, so the block-end estimates are the per-sample filter's,
    # also for blocks shorter than p
    rng = np.random.default_rng(50 + block)
    p = 12
    _, Phi, Z = _data(rng, n=400, p=p, m=2)
    a = KalmanRW(q=0.0, r=1e-2, p0=1e3, block=block).reset(np.zeros((p, 2))).fit(Phi, Z)
    b = KalmanRW(q=0.0, r=1e-2, p0=1e3).reset(np.zeros((p, 2))).fit(Phi, Z)  # numpy: filterpy
    ends = np.minimum(np.arange(400) // block * block + block - 1, 399)
    _close(a.history_, b.history_[ends], 1e-9)
    _close(a.P_, b.P_, 1e-9)


def test_numpy_fallback_when_numba_is_missing(monkeypatch):
    rng = np.random.default_rng(60)
    _, Phi, Z = _data(rng, n=300, p=4, m=2)
    compiled = [_fit(make, Phi, Z, np.zeros((4, 2)), True) for make in _makers(4).values()]
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba fails
    monkeypatch.setattr(estimators_base, "_KERNELS", {})
    with use_engine("compiled"):
        assert estimators_base.kernel("rls_loop", 1e9) is None
        for make, c in zip(_makers(4).values(), compiled, strict=True):
            est = make().reset(np.zeros((4, 2))).fit(Phi, Z)
            np.testing.assert_allclose(est.theta_, c.theta_, rtol=1e-8, atol=1e-10)
            np.testing.assert_allclose(est.history_[4:], c.history_[4:], rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("make", ESTIMATORS, ids=IDS)
def test_each_path_fit_equals_looped_update(make, engine):
    test_fit_equals_looped_update(make)


def test_auto_engine_takes_numpy_for_short_runs_until_numba_is_imported(monkeypatch):
    kernel = estimators_base.kernel
    monkeypatch.setattr(estimators_base, "_numba_imported", lambda: False)
    with use_engine("auto"):
        assert kernel("rls_loop", 10_000) is None
        assert kernel("rls_loop", 10**6) is not None
        monkeypatch.setattr(estimators_base, "_numba_imported", lambda: True)
        assert kernel("rls_loop", 10) is not None
    with use_engine("numpy"):
        assert kernel("rls_loop", 10**6) is None


def test_engine_choice_is_checked_and_restored():
    before = get_engine()
    with use_engine("numpy"):
        assert get_engine() == "numpy"
    assert get_engine() == before
    with pytest.raises(EstimatorInputError, match="engine must be"):
        set_engine("gpu")


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_empty_run(compiled):
    for make in _makers(3).values():
        est = _fit(make, np.empty((0, 3)), np.empty((0, 2)), np.zeros((3, 2)), compiled)
        assert est.history_.shape == (0, 3, 2) and est.n_updates_ == 0
        np.testing.assert_array_equal(est.theta_, np.zeros((3, 2)))


# ---------------------------------------------------------------------------------------------
# the interface over the whole registry, and the unscented filter (no compiled path)
# ---------------------------------------------------------------------------------------------
ANCHORS3 = np.array([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
OFFSETS3 = np.array([0.1, -0.2, 0.3])


def _ukf_data(rng, n=60):
    """Camera positions (n, 2) and encoder lengths (n, 3) of a planar 3-cable robot, and a
    starting point 0.3 m off the truth."""
    p = rng.uniform(-3, 3, (n, 2))
    lengths = np.linalg.norm(ANCHORS3[None] - p[:, None], axis=-1) - OFFSETS3
    z = lengths + 2e-5 * rng.normal(size=lengths.shape)
    camera = p + 1e-3 * rng.normal(size=p.shape)
    theta0 = np.concatenate([(ANCHORS3 + 0.3).ravel(), np.zeros(3)])
    return camera, z, theta0


def _interface_case(name, rng):
    if name == "ukf":
        Phi, Z, theta0 = _ukf_data(rng, n=50)
        return make_estimator(name, n_cables=3, dimension=2), Phi, Z, theta0
    _, Phi, Z = _data(rng, n=50)
    return make_estimator(name), Phi, Z, np.zeros((3, 2))


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_every_registered_estimator_follows_the_interface(name):
    est, Phi, Z, theta0 = _interface_case(name, np.random.default_rng(70))
    assert isinstance(est, REGISTRY[name])
    assert repr(est).startswith(f"{type(est).__name__}(")
    assert set(est.get_params()) == set(type(est)._param_names)
    with pytest.raises(EstimatorInputError, match="reset"):
        est.update(Phi[0], Z[0])
    assert est.reset(theta0) is est
    assert est.n_updates_ == 0 and est.history_ is None
    with pytest.raises(EstimatorInputError, match="phi must have shape"):
        est.update(np.zeros(Phi.shape[1] + 1), Z[0])
    with pytest.raises(EstimatorInputError, match="Phi must have shape"):
        est.fit(Phi[:, :-1], Z)
    assert est.fit(Phi, Z, every=5) is est
    assert est.n_updates_ == 50 and est.history_.shape == (10, *theta0.shape)
    np.testing.assert_array_equal(est.history_[-1], est.theta_)
    assert est.theta_.shape == est.std_.shape == theta0.shape
    m = () if name == "ukf" else (2,)
    assert est.cov_.shape == (*m, theta0.shape[0], theta0.shape[0])


def test_ukf_fit_equals_looped_update():
    camera, z, theta0 = _ukf_data(np.random.default_rng(71))
    a = KinematicUKF(3, 2).reset(theta0).fit(camera, z)
    b = KinematicUKF(3, 2).reset(theta0)
    hist = []
    for k in range(camera.shape[0]):
        b.update(camera[k], z[k])
        hist.append(b.theta_.copy())
    np.testing.assert_allclose(a.theta_, b.theta_, rtol=1e-12)
    np.testing.assert_allclose(a.history_, np.array(hist), rtol=1e-12)
    assert_cov_close(a.P_, b.P_, 1e-12)
    thin = KinematicUKF(3, 2).reset(theta0).fit(camera, z, every=7)
    np.testing.assert_allclose(thin.history_, a.history_[6::7], rtol=1e-12)
    # given noise: cov_ is P_ itself, nothing is estimated
    np.testing.assert_array_equal(a.cov_, a.P_)
    assert np.isnan(a.noise_var_)


def test_ukf_converges_to_the_truth_within_its_std():
    camera, z, theta0 = _ukf_data(np.random.default_rng(72), n=400)
    ukf = KinematicUKF(3, 2, sigma_p=1e-3, sigma_e=2e-5, p0=0.25).reset(theta0).fit(camera, z)
    truth = np.concatenate([ANCHORS3.ravel(), OFFSETS3])
    assert np.abs(ukf.theta_ - truth).max() < 0.02
    assert ukf.std_.max() < 0.05


def test_ukf_rejects_bad_hyperparameters_and_start():
    with pytest.raises(EstimatorInputError, match="sigma_p"):
        KinematicUKF(3, 2, sigma_p=0.0)
    with pytest.raises(EstimatorInputError, match=r"theta0 must have shape \(9,\)"):
        KinematicUKF(3, 2).reset(np.zeros(6))
