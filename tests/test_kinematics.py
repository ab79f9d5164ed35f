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
