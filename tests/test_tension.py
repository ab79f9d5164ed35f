"""Tension distribution: thesis homogeneous solutions, peer values, exact QP, properties."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import THESIS_3_ACTUAL, THESIS_4_ACTUAL
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, minimize

from cableid.model.kinematics import cable_lengths, structure_matrix
from cableid.model.tension import (
    TensionResult,
    distribute,
    feasible,
    homogeneous_3cable,
    homogeneous_4cable,
    nullspace,
)

A3 = np.array(THESIS_3_ACTUAL)
A4 = np.array(THESIS_4_ACTUAL)
PEER = np.array([49.244, 58.304, 35.256])
"""cdpyr: closed-form, improved closed-form and Dykstra tensions [N] of the peer check."""


def Aw(anchors, P, w):
    A = structure_matrix(anchors, P)
    return np.einsum("...dn,...n->...d", A, w)


# -- homogeneous solutions --------------------------------------------------------------------
def test_homogeneous_3cable_in_nullspace_and_positive_inside():
    rng = np.random.default_rng(0)
    # points inside the anchor triangle (barycentric sampling)
    bary = rng.dirichlet(np.ones(3), size=500)
    P = bary @ A3
    tau0 = homogeneous_3cable(A3, P, 0.1)
    assert tau0.shape == (500, 3)
    np.testing.assert_allclose(Aw(A3, P, tau0), 0.0, atol=1e-9 * np.abs(tau0).max())
    assert np.all(tau0 > 0)
    # outside the triangle one homogeneous tension is negative
    out = np.array([[20.0, 0.0], [-20.0, 0.0], [0.0, -20.0]])
    assert np.all(np.min(homogeneous_3cable(A3, out, 0.1), axis=1) < 0)


def test_homogeneous_3cable_thesis_values_at_origin():
    """alpha = 0.1 (thesis Ch. 4): tau_0i = alpha l_i (b_j x b_k), within 200-2000 N."""
    ln = cable_lengths(A3, np.zeros(2))
    expected = 0.1 * ln * np.array([17 * 14 + 13 * 0.5, 0.5 * -14 + 15 * 14, 15 * 13 + 14 * 17])
    np.testing.assert_allclose(homogeneous_3cable(A3, np.zeros(2), 0.1)[0], expected)
    np.testing.assert_allclose(expected, [501.672, 434.439, 606.586], atol=1e-3)
    assert np.all((expected > 200) & (expected < 2000))


def test_printed_eq_3_5_typos_are_not_in_the_nullspace():
    """The thesis' eq. 3.5 as printed fails A tau_0 = 0; the corrected form passes."""
    p = np.array([3.0, -2.0])
    px, py = p
    (a1x, a1y), (a2x, a2y), (a3x, a3y) = A3
    l1, l2, l3 = cable_lengths(A3, p)
    printed = np.array([
        l1 * (a2x * a3y - a2x * py - a2y * a3x + a2y * px + a3x * py - a3y * px),
        l2 * (a1x * a3y - a1x * py - a1y * a3x + a1y * px + a3x * py - a3y * py),
        l3 * (a1x * a2y - a1x * py - a1y * a2x + a1y * px + a2x * py - a2y * py),
    ])
    assert np.linalg.norm(Aw(A3, p, printed)) > 1.0
    corrected = homogeneous_3cable(A3, p, 1.0)[0]
    assert corrected[0] == pytest.approx(printed[0])  # tau_01 is printed correctly
    np.testing.assert_allclose(Aw(A3, p, corrected), 0.0, atol=1e-10)


def test_homogeneous_4cable_in_nullspace_thesis_alphas():
    rng = np.random.default_rng(1)
    P = rng.uniform(-10, 10, (400, 2))
    for alphas in ((0.006, 0.006), (0.01, -0.003), (0.0, 1.0)):
        tau0 = homogeneous_4cable(A4, P, *alphas)
        assert tau0.shape == (400, 4)
        np.testing.assert_allclose(Aw(A4, P, tau0), 0.0, atol=1e-9 * np.abs(tau0).max())
    # thesis set-up: alpha1 = alpha2 = 0.006, at the origin within 50-2000 N
    t0 = homogeneous_4cable(A4, np.zeros(2), 0.006, 0.006)[0]
    assert np.all((t0 > 50) & (t0 < 2000)), t0
    # the first two components share the factor l1 l2 C_34
    assert t0[0] == pytest.approx(t0[1])


def test_homogeneous_per_pose_anchors_and_alpha():
    """Adaptive controllers pass estimated anchors per pose."""
    P = np.array([[0.0, 0.0], [1.0, 1.0]])
    anchors = np.stack([A3, A3 + 0.25])
    t = homogeneous_3cable(anchors, P, np.array([0.1, 0.2]))
    np.testing.assert_allclose(t[0], homogeneous_3cable(A3, P[0], 0.1)[0])
    np.testing.assert_allclose(t[1], homogeneous_3cable(A3 + 0.25, P[1], 0.2)[0])
    with pytest.raises(ValueError, match="anchors"):
        homogeneous_3cable(A4, P, 0.1)


def test_nullspace_basis():
    rng = np.random.default_rng(2)
    for anchors, d in ((A3, 2), (A4, 2), (rng.uniform(-5, 5, (8, 3)), 3)):
        n = anchors.shape[0]
        P = rng.uniform(-1, 1, (20, d))
        A = structure_matrix(anchors, P)
        N = nullspace(A)
        assert N.shape == (20, n, n - d)
        np.testing.assert_allclose(A @ N, 0.0, atol=1e-12)
        np.testing.assert_allclose(np.swapaxes(N, -1, -2) @ N,
                                   np.broadcast_to(np.eye(n - d), (20, n - d, n - d)), atol=1e-12)
    # 3 cables: the basis vector is the positive homogeneous direction inside the triangle
    v = nullspace(structure_matrix(A3, np.zeros(2)))[:, 0]
    h = homogeneous_3cable(A3, np.zeros(2), 1.0)[0]
    np.testing.assert_allclose(v, h / np.linalg.norm(h), rtol=1e-12)


# -- distribution: peer values ----------------------------------------------------------------
@pytest.mark.parametrize("method", ["closed_form", "improved", "qp"])
def test_peer_library_values(method):
    """cdpyr: anchors of Table 3.2, p = (6, -10), 1 kg under gravity, bounds 1-100 N."""
    A = structure_matrix(A3, np.array([6.0, -10.0]))
    w = -1.0 * np.array([0.0, -9.81])  # the cables hold -m g
    r = distribute(A, w, 1.0, 100.0, method=method)
    np.testing.assert_allclose(r.tension, PEER, atol=5e-4)
    assert bool(r.feasible) and float(r.residual) < 1e-9
    np.testing.assert_allclose(A @ r.tension, w, atol=1e-10)


def test_min_norm_is_the_literal_eq_2_23():
    A = structure_matrix(A3, np.array([6.0, -10.0]))
    w = np.array([0.0, 9.81])
    r = distribute(A, w, 1.0, 100.0, method="min_norm")
    ref = minimize(lambda t: t @ t, np.full(3, 50.0), jac=lambda t: 2 * t, method="SLSQP",
                   constraints=[{"type": "eq", "fun": lambda t: A @ t - w, "jac": lambda t: A}],
                   bounds=[(1, 100)] * 3, options={"ftol": 1e-14})
    np.testing.assert_allclose(r.tension, ref.x, atol=1e-6)
    assert r.tension[0] == pytest.approx(1.0)  # the smallest cable sits on its bound
    np.testing.assert_allclose(r.tension, [1.0, 3.619089, 11.233194], atol=1e-6)


# -- exact QP against scipy -------------------------------------------------------------------
def _scipy_qp(A, w, lo, hi, ref, x0):
    res = minimize(lambda t: (t - ref) @ (t - ref), x0, jac=lambda t: 2 * (t - ref),
                   method="SLSQP", bounds=list(zip(lo, hi, strict=True)),
                   constraints=[{"type": "eq", "fun": lambda t: A @ t - w, "jac": lambda t: A}],
                   options={"ftol": 1e-15, "maxiter": 500})
    return res.x


def test_qp_matches_scipy_and_lp_feasibility():
    rng = np.random.default_rng(7)
    agree = 0
    for _ in range(60):
        d = int(rng.choice([2, 3]))
        n = int(rng.integers(d + 1, 9))
        anchors = rng.uniform(-5, 5, (n, d))
        A = structure_matrix(anchors, rng.uniform(-2, 2, d))
        lo = rng.uniform(0, 10, n)
        hi = lo + rng.uniform(1, 100, n)
        w = rng.normal(0, 30, d)
        lp = linprog(np.zeros(n), A_eq=A, b_eq=w, bounds=list(zip(lo, hi, strict=True)))
        for ref_name in ("mid", "zero"):
            r = distribute(A, w, lo, hi, method="qp", reference=ref_name)
            assert bool(r.feasible) == (lp.status == 0)
            if lp.status != 0:
                assert float(r.residual) > 1e-6
                continue
            ref = (lo + hi) / 2 if ref_name == "mid" else np.zeros(n)
            x = _scipy_qp(A, w, lo, hi, ref, lp.x)
            cost, cost_scipy = np.sum((r.tension - ref) ** 2), np.sum((x - ref) ** 2)
            assert cost <= cost_scipy * (1 + 1e-7) + 1e-9
            np.testing.assert_allclose(r.tension, x, atol=1e-4 * (1 + hi.max()))
            agree += 1
    assert agree > 30


def test_infeasible_is_reported_not_hidden():
    # thesis 3-cable robot outside its triangle, zero wrench: no positive internal tension
    A = structure_matrix(A3, np.array([[20.0, 0.0], [0.0, 0.0]]))
    w = np.zeros((2, 2))
    for method in ("closed_form", "improved", "qp"):
        r = distribute(A, w, 200.0, 2000.0, method=method)
        assert r.feasible.tolist() == [False, True], method
        assert r.residual[0] > 1.0 and r.residual[1] < 1e-6
        assert np.all((r.tension >= 200.0) & (r.tension <= 2000.0))
        assert r.n_infeasible == 1 and not r.all_feasible
    # a wrench beyond the upper bounds
    A1 = structure_matrix(A3, np.zeros(2))
    assert not feasible(A1, np.array([1e5, 0.0]), 200.0, 2000.0)
    assert feasible(A1, np.zeros(2), 200.0, 2000.0)


def test_improved_recovers_what_closed_form_misses():
    """4-cable robot near anchor 2 pushing right: the closed form leaves the bounds."""
    A = structure_matrix(A4, np.array([14.0, 0.0]))
    w = np.array([300.0, 0.0])
    cf = distribute(A, w, 50.0, 2000.0, method="closed_form")
    imp = distribute(A, w, 50.0, 2000.0, method="improved")
    qp = distribute(A, w, 50.0, 2000.0, method="qp")
    assert not cf.feasible
    assert bool(imp.feasible) == bool(qp.feasible)
    rng = np.random.default_rng(4)
    P = rng.uniform(-14, 14, (3000, 2))
    A = structure_matrix(A4, P)
    W = np.tile([200.0, -100.0], (3000, 1))
    res = {m: distribute(A, W, 50.0, 2000.0, method=m) for m in ("closed_form", "improved", "qp")}
    # closed form feasible => improved feasible => qp feasible (qp is exact)
    assert np.all(res["improved"].feasible[res["closed_form"].feasible])
    assert np.all(res["qp"].feasible[res["improved"].feasible])
    assert res["qp"].feasible.sum() > res["closed_form"].feasible.sum()


def test_single_pose_matches_batch_and_shapes():
    rng = np.random.default_rng(5)
    P = rng.uniform(-8, 8, (40, 2))
    A = structure_matrix(A4, P)
    W = rng.normal(0, 200, (40, 2))
    for method in ("closed_form", "improved", "qp", "min_norm"):
        batch = distribute(A, W, 50.0, 2000.0, method=method)
        assert batch.tension.shape == (40, 4) and batch.feasible.shape == (40,)
        for k in range(0, 40, 7):
            one = distribute(A[k], W[k], 50.0, 2000.0, method=method)
            assert one.tension.shape == (4,) and np.ndim(one.feasible) == 0
            assert bool(one.feasible) == bool(batch.feasible[k])
            np.testing.assert_allclose(one.tension, batch.tension[k], rtol=1e-9, atol=1e-9)


def test_per_cable_bounds_infinite_tmax_and_frame():
    A = structure_matrix(A4, np.zeros(2))
    lo = np.array([10.0, 20.0, 30.0, 40.0])
    r = distribute(A, np.array([0.0, 50.0]), lo, np.inf, method="qp")
    assert r.feasible and np.all(r.tension >= lo - 1e-12)
    np.testing.assert_allclose(A @ r.tension, [0.0, 50.0], atol=1e-9)
    frame = distribute(A[None], np.array([[0.0, 50.0]]), lo, np.inf, "qp").to_pandas(
        ["a", "b", "c", "d"])
    assert list(frame.columns) == ["tension_a", "tension_b", "tension_c", "tension_d",
                                   "feasible", "residual"]
    assert isinstance(r, TensionResult)


def test_bad_arguments():
    A = structure_matrix(A3, np.zeros(2))
    with pytest.raises(ValueError, match="method"):
        distribute(A, np.zeros(2), 1, 10, method="dykstra")
    with pytest.raises(ValueError, match="wrench"):
        distribute(A, np.zeros(3), 1, 10)
    with pytest.raises(ValueError, match="tmin"):
        distribute(A[None], np.zeros((1, 2)), 10, 1)


# -- properties -------------------------------------------------------------------------------
@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), extra=st.integers(1, 5),
       ref=st.sampled_from(["mid", "zero"]))
def test_property_feasible_robots(seed, d, extra, ref):
    """Random robots in 2-D/3-D with a wrench made by tensions in bounds: the QP finds a
    tension with A t = w inside the bounds, no farther from the reference than the maker's;
    every method that reports feasible satisfies A t = w and the bounds."""
    rng = np.random.default_rng(seed)
    n = d + extra
    anchors = rng.uniform(-10, 10, (n, d))
    P = rng.uniform(-2, 2, (8, d))
    A = structure_matrix(anchors, P)
    lo = rng.uniform(1, 50, n)
    hi = lo + rng.uniform(10, 500, n)
    maker = rng.uniform(lo, hi, (8, n))
    w = np.einsum("kdn,kn->kd", A, maker)
    r = distribute(A, w, lo, hi, method="qp", reference=ref)
    assert r.feasible.all()
    np.testing.assert_allclose(np.einsum("kdn,kn->kd", A, r.tension), w,
                               atol=1e-7 * (1 + hi.max()))
    assert np.all((r.tension >= lo) & (r.tension <= hi))
    target = (lo + hi) / 2 if ref == "mid" else np.zeros(n)
    assert np.all(np.sum((r.tension - target) ** 2, axis=1)
                  <= np.sum((maker - target) ** 2, axis=1) * (1 + 1e-9) + 1e-9)
    for method in ("closed_form", "improved"):
        c = distribute(A, w, lo, hi, method=method)
        ok = c.feasible
        np.testing.assert_allclose(np.einsum("kdn,kn->kd", A[ok], c.tension[ok]), w[ok],
                                   atol=1e-7 * (1 + hi.max()))
        assert np.all((c.tension >= lo) & (c.tension <= hi))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), extra=st.integers(1, 5))
def test_property_infeasible_wrench(seed, d, extra):
    """A wrench larger than all cables can pull is never reported feasible."""
    rng = np.random.default_rng(seed)
    n = d + extra
    A = structure_matrix(rng.uniform(-10, 10, (n, d)), rng.uniform(-1, 1, d))
    hi = rng.uniform(10, 100, n)
    direction = rng.normal(size=d)
    w = direction / np.linalg.norm(direction) * (hi.sum() * 1.01)
    for method in ("closed_form", "improved", "qp"):
        r = distribute(A, w, 0.0, hi, method=method)
        assert not r.feasible
        assert float(r.residual) > 0.001 * hi.sum()


def test_long_runs_are_processed_in_blocks_with_the_same_answer():
    rng = np.random.default_rng(9)
    N = 70_000  # more than one block of the stacked solvers
    A = structure_matrix(A4, rng.uniform(-12, 12, (N, 2)))
    W = rng.normal(0, 300, (N, 2))
    for method in ("improved", "min_norm"):
        full = distribute(A, W, 50.0, 2000.0, method=method)
        assert full.method == method and full.tension.shape == (N, 4)
        idx = np.r_[0:50, N - 50:N]
        part = distribute(A[idx], W[idx], 50.0, 2000.0, method=method)
        np.testing.assert_allclose(full.tension[idx], part.tension, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(full.feasible[idx], part.feasible)


def test_qp_with_unbounded_cables_single_and_batch_against_lp():
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(40):
        d = int(rng.choice([2, 3]))
        n = int(rng.integers(d + 1, 7))
        A = structure_matrix(rng.uniform(-5, 5, (n, d)), rng.uniform(-1, 1, d))
        lo = rng.uniform(0, 20, n)
        hi = np.where(rng.random(n) < 0.5, np.inf, lo + rng.uniform(5, 50, n))
        w = rng.normal(0, 60, d)
        bounds = [(a, None if np.isinf(b) else b) for a, b in zip(lo, hi, strict=True)]
        lp = linprog(np.zeros(n), A_eq=A, b_eq=w, bounds=bounds)
        for ref in ("mid", "zero"):
            one = distribute(A, w, lo, hi, method="qp", reference=ref)
            many = distribute(A[None], w[None], lo, hi, method="qp", reference=ref)
            assert bool(one.feasible) == bool(many.feasible[0]) == (lp.status == 0)
            if lp.status == 0:
                np.testing.assert_allclose(one.tension, many.tension[0], rtol=1e-7, atol=1e-7)
                np.testing.assert_allclose(A @ one.tension, w, atol=1e-7)
                checked += 1
    assert checked > 10


def test_single_pose_qp_finds_every_feasible_point():
    """Regression: the one-pose QP once stalled when fewer than d cables were free."""
    misses = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        d = int(rng.choice([2, 3]))
        n = d + int(rng.integers(1, 6))
        A = structure_matrix(rng.uniform(-10, 10, (n, d)), rng.uniform(-2, 2, d))
        lo = rng.uniform(1, 50, n)
        hi = lo + rng.uniform(10, 500, n)
        w = A @ rng.uniform(lo, hi)
        for ref in ("mid", "zero"):
            r = distribute(A, w, lo, hi, method="qp", reference=ref)
            misses += not bool(r.feasible)
            assert np.all((r.tension >= lo) & (r.tension <= hi))
    assert misses == 0


def test_homogeneous_3cable_orientation_independent_of_cable_order():
    rng = np.random.default_rng(12)
    P = rng.dirichlet(np.ones(3), size=50) @ A3
    order = [0, 2, 1]  # clockwise
    t = homogeneous_3cable(A3[order], P, 0.1)
    np.testing.assert_allclose(t, homogeneous_3cable(A3, P, 0.1)[:, order], rtol=1e-12)
    assert np.all(t > 0)
    assert np.all(homogeneous_3cable(A3[order], P, 0.1, oriented=False) < 0)
