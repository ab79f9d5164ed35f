"""Kinematics: closed-form cable vectors, lengths, structure matrix, length rates, invariances."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import THESIS_3_ACTUAL, THESIS_4_ACTUAL
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.model.kinematics import (
    cable_lengths,
    cable_vectors,
    jacobian,
    length_rates,
    structure_matrix,
    unit_vectors,
    wrench,
)

SQUARE = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])


def test_closed_form_planar_case():
    # platform at (1, 1) in a 4 m x 3 m frame
    p = np.array([1.0, 1.0])
    np.testing.assert_array_equal(cable_vectors(SQUARE, p), [[-1, -1], [3, -1], [3, 2], [-1, 2]])
    np.testing.assert_allclose(
        cable_lengths(SQUARE, p), [np.sqrt(2), np.sqrt(10), np.sqrt(13), np.sqrt(5)], rtol=1e-15
    )
    A = structure_matrix(SQUARE, p)
    assert A.shape == (2, 4)
    np.testing.assert_allclose(A[:, 0], [-1 / np.sqrt(2), -1 / np.sqrt(2)], rtol=1e-15)
    np.testing.assert_allclose(A[:, 2], [3 / np.sqrt(13), 2 / np.sqrt(13)], rtol=1e-15)


def test_closed_form_spatial_case():
    anchors = np.array([[1.0, 2.0, 2.0], [-2.0, 0.0, 0.0], [0.0, -3.0, 4.0], [0.0, 0.0, -7.0]])
    p = np.zeros(3)
    np.testing.assert_allclose(cable_lengths(anchors, p), [3.0, 2.0, 5.0, 7.0], rtol=1e-15)
    A = structure_matrix(anchors, p)
    np.testing.assert_allclose(
        A, [[1 / 3, -1, 0, 0], [2 / 3, 0, -0.6, 0], [2 / 3, 0, 0.8, -1]], atol=1e-15
    )
    # platform at the same place, anchors moved with it: translation invariance
    shift = np.array([10.0, -5.0, 2.0])
    np.testing.assert_allclose(structure_matrix(anchors + shift, p + shift), A, atol=1e-14)


def test_thesis_robot_at_origin():
    A = structure_matrix(np.array(THESIS_3_ACTUAL), np.zeros(2))
    l1 = np.hypot(15, 14)
    np.testing.assert_allclose(A[:, 0], [-15 / l1, -14 / l1])
    np.testing.assert_allclose(cable_lengths(THESIS_3_ACTUAL, [6.0, -10.0]),
                               [np.hypot(21, 4), np.hypot(11, 3), np.hypot(5.5, 24)])


def test_vectorised_over_run_equals_single_poses():
    rng = np.random.default_rng(3)
    anchors = np.array(THESIS_4_ACTUAL)
    P = rng.uniform(-10, 10, (50, 2))
    Pd = rng.normal(size=(50, 2))
    A = structure_matrix(anchors, P)
    L = cable_lengths(anchors, P)
    Ld = length_rates(anchors, P, Pd)
    assert A.shape == (50, 2, 4) and L.shape == (50, 4) and Ld.shape == (50, 4)
    for k in (0, 17, 49):
        np.testing.assert_array_equal(A[k], structure_matrix(anchors, P[k]))
        np.testing.assert_array_equal(L[k], cable_lengths(anchors, P[k]))
        np.testing.assert_allclose(Ld[k], length_rates(anchors, P[k], Pd[k]), rtol=1e-15)


def test_length_rate_sign_and_finite_difference():
    anchors = np.array(THESIS_3_ACTUAL)
    p = np.array([1.0, 2.0])
    # moving straight towards anchor 3 reels cable 3 in at the platform speed
    u3 = unit_vectors(anchors, p)[2]
    assert length_rates(anchors, p, 0.5 * u3)[2] == pytest.approx(-0.5)
    # l_dot matches the time derivative of the geometric length (eq. 2.17-2.18)
    v = np.array([0.3, -0.7])
    h = 1e-6
    fd = (cable_lengths(anchors, p + h * v) - cable_lengths(anchors, p - h * v)) / (2 * h)
    np.testing.assert_allclose(length_rates(anchors, p, v), fd, rtol=1e-8)
    np.testing.assert_allclose(jacobian(anchors, p) @ v, fd, rtol=1e-8)
    np.testing.assert_array_equal(jacobian(anchors, p), -structure_matrix(anchors, p).T)


def test_wrench_is_structure_matrix_times_tension():
    anchors = np.array(THESIS_4_ACTUAL)
    P = np.array([[0.0, 0.0], [3.0, -2.0]])
    T = np.array([[100.0, 200.0, 300.0, 400.0], [50.0, 60.0, 70.0, 80.0]])
    W = wrench(anchors, P, T)
    A = structure_matrix(anchors, P)
    np.testing.assert_allclose(W, np.einsum("kdn,kn->kd", A, T), rtol=1e-14)
    # equal tensions towards the four corners of a centred square cancel
    sq = SQUARE - SQUARE.mean(axis=0)
    np.testing.assert_allclose(wrench(sq, np.zeros(2), np.full(4, 100.0)), 0.0, atol=1e-12)


coords = st.floats(-20, 20, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), n=st.integers(3, 8),
       angle=st.floats(-np.pi, np.pi), shift=st.tuples(coords, coords, coords))
def test_frame_invariance_property(seed, d, n, angle, shift):
    """Rigid motion of the whole robot: lengths unchanged, A rotates, l_dot unchanged."""
    rng = np.random.default_rng(seed)
    anchors = rng.uniform(-10, 10, (n, d))
    P = rng.uniform(-3, 3, (5, d)) + 0.01
    Pd = rng.normal(size=(5, d))
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]]) if d == 2 else np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    t = np.array(shift[:d])
    a2, P2, Pd2 = anchors @ R.T + t, P @ R.T + t, Pd @ R.T
    np.testing.assert_allclose(cable_lengths(a2, P2), cable_lengths(anchors, P), rtol=1e-9)
    np.testing.assert_allclose(structure_matrix(a2, P2), R @ structure_matrix(anchors, P),
                               atol=1e-9)
    np.testing.assert_allclose(length_rates(a2, P2, Pd2), length_rates(anchors, P, Pd),
                               atol=1e-9)
    # columns of A are unit vectors
    np.testing.assert_allclose(np.linalg.norm(structure_matrix(anchors, P), axis=-2), 1.0)


# -- rigid platforms ---------------------------------------------------------------------------
from cableid.model.kinematics import (  # noqa: E402
    attachment_points,
    length_jacobian_anchors,
    length_jacobian_attachments,
    moment_arms,
    rigid_cable_lengths,
    rigid_cable_vectors,
    rigid_length_rates,
    rigid_unit_vectors,
    rigid_wrench_matrix,
    twist_jacobian,
    wrench_matrix,
)
from cableid.model.rotation import so3_exp, yaw_to_matrix  # noqa: E402

CUBE = np.array([[sx, sy, sz] for sz in (-1.0, 1.0) for sx, sy in
                 ((-1, -1), (1, -1), (1, 1), (-1, 1))], dtype=float)


def test_symmetric_rigid_platform_at_the_centre_moments_cancel():
    """Anchors on a cube's corners, attachments on a small cube's corners (same corners): at
    the centre, level, equal tensions give zero force and zero moment; each moment r x u is
    zero because b_i is parallel to a_i - b_i."""
    anchors = 2.0 * CUBE
    att = 0.2 * CUBE
    W = rigid_wrench_matrix(anchors, att, np.zeros(3), np.eye(3))
    assert W.shape == (6, 8)
    np.testing.assert_allclose(W @ np.full(8, 50.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(W[3:], 0.0, atol=1e-15)
    # crossed in x: moments no longer vanish cable by cable, but cancel in the sum
    crossed = att * [-1, 1, 1]
    Wc = rigid_wrench_matrix(anchors, crossed, np.zeros(3), np.eye(3))
    assert np.abs(Wc[3:]).max() > 0.05
    np.testing.assert_allclose(Wc @ np.full(8, 50.0), 0.0, atol=1e-12)
    # turned about any axis, the straight platform is pulled back by equal tensions
    for k in range(3):
        R = so3_exp(0.2 * np.eye(3)[k])
        assert (rigid_wrench_matrix(anchors, att, np.zeros(3), R) @ np.full(8, 50.0))[3 + k] < 0


def test_planar_rigid_wrench_matrix_by_hand():
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])
    att = np.array([[-0.1, 0.0], [0.1, 0.0], [0.0, 0.1], [0.0, -0.1]])
    p = np.array([2.0, 1.0])
    R = yaw_to_matrix(np.pi / 2)  # turns b = (x, y) into (-y, x)
    rb = np.array([[0.0, -0.1], [0.0, 0.1], [-0.1, 0.0], [0.1, 0.0]])
    np.testing.assert_allclose(moment_arms(att, R), rb, atol=1e-15)
    v = anchors - (p + rb)
    u = v / np.linalg.norm(v, axis=1)[:, None]
    expected = np.vstack([u.T, rb[:, 0] * u[:, 1] - rb[:, 1] * u[:, 0]])
    W = rigid_wrench_matrix(anchors, att, p, R)
    assert W.shape == (3, 4)
    np.testing.assert_allclose(W, expected, atol=1e-15)
    # cable 1 by hand: from (2, 0.9) to (0, 0): u = (-2, -0.9)/|.|, moment (0,-0.1) x u
    n1 = np.hypot(2.0, 0.9)
    np.testing.assert_allclose(W[:, 0], [-2 / n1, -0.9 / n1, -0.1 * 2 / n1], atol=1e-15)
    np.testing.assert_allclose(rigid_cable_lengths(anchors, att, p, R)[0], n1, rtol=1e-15)


def _rotation(d, angles):
    return yaw_to_matrix(angles[0]) if d == 2 else so3_exp(angles)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), n=st.integers(3, 8))
def test_rigid_with_zero_attachments_is_the_point_mass(seed, d, n):
    """b = 0: whatever the orientation, the rigid functions are the point-mass ones, with zero
    moment rows."""
    rng = np.random.default_rng(seed)
    anchors = rng.uniform(-10, 10, (n, d))
    P = rng.uniform(-5, 5, (20, d))
    k = 1 if d == 2 else 3
    R = np.stack([_rotation(d, rng.uniform(-3, 3, k)) for _ in range(20)])
    zero = np.zeros((n, d))
    np.testing.assert_array_equal(rigid_cable_vectors(anchors, zero, P, R),
                                  cable_vectors(anchors, P))
    np.testing.assert_array_equal(rigid_cable_lengths(anchors, zero, P, None),
                                  cable_lengths(anchors, P))
    W = rigid_wrench_matrix(anchors, zero, P, R)
    np.testing.assert_allclose(W[:, :d], structure_matrix(anchors, P), rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(W[:, d:], 0.0)
    Pd = rng.normal(size=(20, d))
    om = rng.normal(size=20) if d == 2 else rng.normal(size=(20, 3))
    np.testing.assert_allclose(rigid_length_rates(anchors, zero, P, R, Pd, om),
                               length_rates(anchors, P, Pd), rtol=1e-12, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), n=st.integers(3, 8))
def test_rigid_twist_jacobian_is_the_length_derivative(seed, d, n):
    """l(p + h v, exp(h omega) R) - l(p, R) = h J [v; omega] + O(h^2), J = -W^T."""
    rng = np.random.default_rng(seed)
    anchors = rng.uniform(-5, 5, (n, d)) + np.sign(rng.uniform(-1, 1, (n, d))) * 5.0
    att = rng.uniform(-0.3, 0.3, (n, d))
    p = rng.uniform(-1, 1, d)
    k = 1 if d == 2 else 3
    R = _rotation(d, rng.uniform(-0.5, 0.5, k))
    v, om = rng.normal(size=d), rng.normal(size=k)
    J = twist_jacobian(rigid_unit_vectors(anchors, att, p, R), moment_arms(att, R))
    h = 1e-6

    def lengths(s):
        Rs = (yaw_to_matrix(s * om[0]) if d == 2 else so3_exp(s * om)) @ R
        return rigid_cable_lengths(anchors, att, p + s * v, Rs)

    fd = (lengths(h) - lengths(-h)) / (2 * h)
    np.testing.assert_allclose(J @ np.concatenate([v, om]), fd, atol=1e-7)
    rates = rigid_length_rates(anchors, att, p, R, v, om if d == 3 else om[0])
    np.testing.assert_allclose(rates, fd, atol=1e-7)
    # anchors and attachments
    u = rigid_unit_vectors(anchors, att, p, R)
    da, db = rng.normal(size=(n, d)), rng.normal(size=(n, d))
    fa = (rigid_cable_lengths(anchors + h * da, att, p, R)
          - rigid_cable_lengths(anchors - h * da, att, p, R)) / (2 * h)
    fb = (rigid_cable_lengths(anchors, att + h * db, p, R)
          - rigid_cable_lengths(anchors, att - h * db, p, R)) / (2 * h)
    np.testing.assert_allclose(np.sum(length_jacobian_anchors(u) * da, -1), fa, atol=1e-7)
    np.testing.assert_allclose(np.sum(length_jacobian_attachments(u, R) * db, -1), fb,
                               atol=1e-7)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), n=st.integers(3, 8),
       shift=st.tuples(coords, coords, coords))
def test_rigid_frame_invariance_property(seed, d, n, shift):
    """Moving the whole robot (anchors and platform pose) by a rigid motion (Q, t): lengths are
    unchanged, forces rotate by Q, and moments rotate by Q too (planar: unchanged)."""
    rng = np.random.default_rng(seed)
    anchors = rng.uniform(-8, 8, (n, d))
    att = rng.uniform(-0.3, 0.3, (n, d))
    P = rng.uniform(-2, 2, (4, d))
    k = 1 if d == 2 else 3
    R = np.stack([_rotation(d, rng.uniform(-1, 1, k)) for _ in range(4)])
    Q = _rotation(d, rng.uniform(-3, 3, k))
    t = np.array(shift[:d])
    a2, P2, R2 = anchors @ Q.T + t, P @ Q.T + t, Q @ R
    np.testing.assert_allclose(rigid_cable_lengths(a2, att, P2, R2),
                               rigid_cable_lengths(anchors, att, P, R), rtol=1e-9)
    W, W2 = rigid_wrench_matrix(anchors, att, P, R), rigid_wrench_matrix(a2, att, P2, R2)
    np.testing.assert_allclose(W2[:, :d], Q @ W[:, :d], atol=1e-9)
    if d == 2:
        np.testing.assert_allclose(W2[:, 2], W[:, 2], atol=1e-9)
    else:
        np.testing.assert_allclose(W2[:, 3:], Q @ W[:, 3:], atol=1e-9)
    np.testing.assert_allclose(attachment_points(att, P2, R2),
                               attachment_points(att, P, R) @ Q.T + t, atol=1e-9)


def test_wrench_matrix_from_given_unit_vectors():
    u = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    r = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    W = wrench_matrix(u, r)
    np.testing.assert_array_equal(W[:, 0], [1, 0, 0, 0, 0, -1])  # y x x = -z
    np.testing.assert_array_equal(W[:, 1], [0, 1, 0, -1, 0, 0])  # z x y = -x
