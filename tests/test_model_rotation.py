"""Rotations: quaternion <-> matrix, yaw, SO(3) exp/log, orientation error (vs scipy, closed
forms, Hypothesis round trips)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cableid.model.rotation import (
    matrix_to_quat,
    matrix_to_yaw,
    orientation_error,
    orientation_matrix,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    quat_to_yaw,
    rotvec_from_quat,
    skew,
    so3_exp,
    so3_log,
    wrap_angle,
    yaw_to_matrix,
    yaw_to_quat,
)

quats = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 1e-3)
rotvecs = st.lists(st.floats(-np.pi, np.pi, allow_nan=False), min_size=3, max_size=3)


def test_matches_scipy_over_a_run():
    q = Rotation.random(500, random_state=3).as_quat()  # scipy orders [x, y, z, w] too
    R = quat_to_matrix(q)
    assert R.shape == (500, 3, 3)
    np.testing.assert_allclose(R, Rotation.from_quat(q).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(so3_log(R), Rotation.from_quat(q).as_rotvec(), atol=1e-12)
    w = Rotation.from_quat(q).as_rotvec()
    np.testing.assert_allclose(so3_exp(w), R, atol=1e-13)


def test_closed_forms():
    # 90 degrees about z: x -> y
    q = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    np.testing.assert_allclose(quat_to_matrix(q) @ [1.0, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(quat_to_yaw(q), np.pi / 2)
    np.testing.assert_allclose(yaw_to_matrix(np.pi / 2), [[0, -1], [1, 0]], atol=1e-15)
    np.testing.assert_allclose(yaw_to_quat(np.pi / 2), q, atol=1e-15)
    np.testing.assert_allclose(so3_exp([0, 0, np.pi / 2]), quat_to_matrix(q), atol=1e-15)
    np.testing.assert_array_equal(skew([1.0, 2.0, 3.0]) @ [4.0, 5.0, 6.0],
                                  np.cross([1, 2, 3], [4, 5, 6]))
    # unnormalised input is normalised; w >= 0 on output
    np.testing.assert_allclose(quat_normalize([0, 0, 0, -2.0]), [0, 0, 0, 1])
    np.testing.assert_allclose(quat_to_matrix([0, 0, 0, 5.0]), np.eye(3))
    # orientation_matrix picks the representation by dimension
    assert orientation_matrix(np.zeros(7), 2).shape == (7, 2, 2)
    assert orientation_matrix(np.tile([0, 0, 0, 1.0], (7, 1)), 3).shape == (7, 3, 3)


def test_near_zero_and_near_pi():
    for theta in (0.0, 1e-12, 1e-7, 1e-3, np.pi - 1e-9, np.pi):
        for axis in (np.array([1.0, 0, 0]), np.array([1.0, -2.0, 0.5]) / np.sqrt(5.25)):
            w = theta * axis
            R = so3_exp(w)
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
            np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
            back = so3_log(R)
            if theta < np.pi - 1e-6:
                np.testing.assert_allclose(back, w, atol=1e-12)
            else:  # at pi, +axis and -axis are the same rotation
                assert np.allclose(back, w, atol=1e-6) or np.allclose(back, -w, atol=1e-6)
            np.testing.assert_allclose(rotvec_from_quat(quat_from_rotvec(w)), back, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(q=quats)
def test_quaternion_matrix_round_trip(q):
    R = quat_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    q2 = matrix_to_quat(R)
    qn = quat_normalize(q)
    # q and -q are the same rotation; both are put at w >= 0 (at w = 0 either sign may come)
    assert np.allclose(q2, qn, atol=1e-9) or np.allclose(q2, -qn, atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(q2), R, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(w=rotvecs)
def test_exp_log_round_trip(w):
    w = np.asarray(w)
    if np.linalg.norm(w) >= np.pi - 1e-6:  # log returns the angle in [0, pi]
        w = w * (np.pi - 1e-3) / np.linalg.norm(w)
    np.testing.assert_allclose(so3_log(so3_exp(w)), w, atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(quat_from_rotvec(w)), so3_exp(w), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(a=quats, b=quats)
def test_hamilton_product_composes_rotations(a, b):
    np.testing.assert_allclose(quat_to_matrix(quat_multiply(a, b)),
                               quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12)
    ident = quat_normalize(quat_multiply(quat_normalize(a), quat_conjugate(quat_normalize(a))))
    np.testing.assert_allclose(ident, [0, 0, 0, 1], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(yaw=st.floats(-10, 10, allow_nan=False))
def test_yaw_round_trips(yaw):
    wrapped = wrap_angle(yaw)
    assert -np.pi <= wrapped < np.pi
    np.testing.assert_allclose(np.cos(matrix_to_yaw(yaw_to_matrix(yaw)) - yaw), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cos(quat_to_yaw(yaw_to_quat(yaw)) - yaw), 1.0, atol=1e-12)
    R3 = quat_to_matrix(yaw_to_quat(yaw))
    np.testing.assert_allclose(R3[:2, :2], yaw_to_matrix(yaw), atol=1e-12)


def test_orientation_error_turns_into_the_target():
    rng = np.random.default_rng(1)
    R = Rotation.random(50, random_state=4).as_matrix()
    T = Rotation.random(50, random_state=5).as_matrix()
    e = orientation_error(R, T)
    assert e.shape == (50, 3)
    np.testing.assert_allclose(so3_exp(e) @ R, T, atol=1e-12)
    # the angle between them
    ang = Rotation.from_matrix(T @ np.swapaxes(R, 1, 2)).magnitude()
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), ang, atol=1e-12)
    # small error: to first order the world-frame rotation vector
    d = rng.normal(size=3) * 1e-4
    np.testing.assert_allclose(orientation_error(R[0], so3_exp(d) @ R[0]), d, atol=1e-15)
    np.testing.assert_allclose(orientation_error(R[0], R[0]), 0.0, atol=1e-15)
