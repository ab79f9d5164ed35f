"""Parametric models: exact on noise-free data, thesis form equals the general form."""

from __future__ import annotations

import numpy as np
from conftest import THESIS_4_ACTUAL
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.model.kinematics import cable_lengths, unit_vectors
from cableid.model.parametric import (
    cable_triplets,
    force_balance_regressor,
    force_balance_scale,
    solve_squared_length,
    thesis_regressor,
)


def _balanced_tensions(anchors, p, f, rng):
    """Tensions with sum tau_i u_i = f at each pose (min-norm + positive nullspace shift)."""
    u = unit_vectors(anchors, p)  # (N, n, d)
    A = np.swapaxes(u, 1, 2)
    tau = np.einsum("nij,nj->ni", np.linalg.pinv(A), f)
    # add a positive homogeneous solution so that all tensions are positive
    _, _, vt = np.linalg.svd(A)
    null = vt[:, -1, :]
    null *= np.sign(null.sum(axis=1, keepdims=True))
    scale = (np.max((1.0 - tau) / np.clip(null, 1e-9, None), axis=1) + 50)[:, None]
    return tau + scale * null


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([2, 3]))
def test_force_balance_is_exact_with_true_anchors(seed, d):
    rng = np.random.default_rng(seed)
    n = d + 1
    anchors = rng.uniform(-5, 5, size=(n, d))
    # a platform inside the convex hull of the anchors
    w = rng.dirichlet(np.ones(n), size=20)
    p = w @ anchors
    mass = rng.uniform(1, 50)
    g = rng.normal(size=d)
    acc = rng.normal(size=(20, d))
    tau = _balanced_tensions(anchors, p, mass * (acc - g), rng)
    W, Z = force_balance_regressor(tau, cable_lengths(anchors, p), p, acc, mass, g)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    np.testing.assert_allclose(W @ anchors, Z, atol=1e-8)
    s = force_balance_scale(tau, cable_lengths(anchors, p))
    np.testing.assert_allclose(s, np.sum(tau / cable_lengths(anchors, p), axis=1))


def test_thesis_regressor_equals_general_static_form():
    rng = np.random.default_rng(0)
    tau = rng.uniform(200, 2000, size=(50, 3))
    L = rng.uniform(5, 30, size=(50, 3))
    W, _ = force_balance_regressor(tau, L, np.zeros((50, 2)))
    np.testing.assert_allclose(thesis_regressor(tau, L), W, rtol=1e-12)


def test_thesis_triplets_of_four_cables():
    anchors = np.array(THESIS_4_ACTUAL)
    trip = cable_triplets(4)
    assert trip == [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    rng = np.random.default_rng(1)
    tau = rng.uniform(50, 2000, size=(10, 4))
    L = cable_lengths(anchors, np.zeros((10, 2)))
    for t in trip:
        phi = thesis_regressor(tau, L, t)
        W, _ = force_balance_regressor(tau[:, list(t)], L[:, list(t)], np.zeros((10, 2)))
        np.testing.assert_allclose(phi, W, rtol=1e-12)


def test_squared_length_closed_form_recovers_anchor_and_offset():
    rng = np.random.default_rng(2)
    a = np.array([3.0, -2.0, 4.0])
    offset = 0.137
    p = rng.uniform(-1, 1, size=(200, 3))
    encoder = np.linalg.norm(a - p, axis=1) - offset
    a_hat, o_hat = solve_squared_length(encoder, p)
    np.testing.assert_allclose(a_hat, a, atol=1e-8)
    assert abs(o_hat - offset) < 1e-8
