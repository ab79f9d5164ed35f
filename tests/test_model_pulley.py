"""Swivelling pulleys: closed forms, an independent tangent-point oracle, the r -> 0 limit,
finite-difference derivatives and frame invariance (Hypothesis on valid geometry)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from cableid.model.pulley import default_pulley_axes, pulley_cables
from cableid.model.rotation import so3_exp, yaw_to_matrix


def _perpendicular(e, rng):
    v = rng.normal(size=e.shape)
    v -= np.sum(v * e, axis=-1, keepdims=True) * e
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def valid_geometry(seed: int, d: int, n: int = 4):
    """Anchors, unit axes, radii 10-80 mm and attachments well outside the pulleys and off
    their axes: in-plane coordinates b_e in [-4, 4] m, b_w in [0.2, 4] m."""
    rng = np.random.default_rng(seed)
    A = rng.uniform(-5, 5, (n, d))
    e = rng.normal(size=(n, d))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    w = _perpendicular(e, rng)
    r = rng.uniform(0.01, 0.08, n)
    b_e = rng.uniform(-4, 4, n)
    b_w = rng.uniform(0.2, 4, n)
    B = A + b_e[:, None] * e + b_w[:, None] * w
    return A, e, r, B, rng


def test_quarter_wrap_closed_form():
    """Cable enters along +x at the origin; the attachment straight below the pulley's
    far side: it wraps exactly 90 degrees, l = r pi/2 + (h - r)."""
    r, h = 0.05, 2.0
    A = np.zeros((1, 3))
    e = np.array([[1.0, 0.0, 0.0]])
    B = np.array([[r, 0.0, -h]])
    pc = pulley_cables(A, e, np.array([r]), B)
    np.testing.assert_allclose(pc.wrap_angle, np.pi / 2, rtol=1e-14)
    np.testing.assert_allclose(pc.length, r * np.pi / 2 + (h - r), rtol=1e-14)
    np.testing.assert_allclose(pc.tangent_points, [[r, 0.0, -r]], atol=1e-16)
    np.testing.assert_allclose(pc.centres, [[0.0, 0.0, -r]], atol=1e-16)
    np.testing.assert_allclose(pc.unit_vectors, [[0.0, 0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(pc.d_radius, np.pi / 2 - 1.0, rtol=1e-14)
    # straight ahead on the axis line's side: no wrap, the plain length
    B2 = np.array([[3.0, 0.0, -1e-9]])
    pc2 = pulley_cables(A, e, np.array([r]), B2)
    np.testing.assert_allclose(pc2.length, 3.0, atol=1e-8)
    # doubling back: more than half a turn, beyond what arccos of two radii could give
    B3 = np.array([[-2.0, 0.0, -0.02]])  # behind, closer to the axis line than r
    pc3 = pulley_cables(A, e, np.array([r]), B3)
    assert np.pi < pc3.wrap_angle[0] < 1.5 * np.pi


def _oracle(A, e, r, B):
    """Tangent angle by root finding in the pulley plane (independent of the atan2 formula)."""
    s = B - A
    b_e = s @ e
    b_w = np.linalg.norm(s - b_e * e)

    def cross(theta):  # straight direction (cos, sin) x (B - P(theta)), P on the circle
        px, py = r * np.sin(theta), r - r * np.cos(theta)
        return np.cos(theta) * (b_w - py) - np.sin(theta) * (b_e - px)

    grid = np.linspace(0.0, 2 * np.pi, 4001)
    vals = np.array([cross(t) for t in grid])
    for k in range(len(grid) - 1):
        if vals[k] == 0 or vals[k] * vals[k + 1] < 0:
            t = brentq(cross, grid[k], grid[k + 1], xtol=1e-15)
            px, py = r * np.sin(t), r - r * np.cos(t)
            along = np.cos(t) * (b_e - px) + np.sin(t) * (b_w - py)
            if along > 0:  # B ahead of T along the leaving direction
                return t, r * t + along
    raise AssertionError("no tangent found")


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]))
def test_agrees_with_a_root_finding_oracle(seed, d):
    A, e, r, B, _ = valid_geometry(seed, d)
    pc = pulley_cables(A, e, r, B)
    assert pc.valid.all()
    for i in range(len(r)):
        beta, length = _oracle(A[i], e[i], r[i], B[i])
        assert pc.wrap_angle[i] == pytest.approx(beta, abs=1e-9)
        assert pc.length[i] == pytest.approx(length, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]))
def test_tangent_geometry(seed, d):
    A, e, r, B, _ = valid_geometry(seed, d)
    pc = pulley_cables(A, e, r, B)
    CT = pc.tangent_points - pc.centres
    np.testing.assert_allclose(np.linalg.norm(CT, axis=1), r, rtol=1e-12)
    np.testing.assert_allclose(np.sum(CT * pc.unit_vectors, axis=1), 0.0, atol=1e-12)  # tangent
    np.testing.assert_allclose(np.linalg.norm(B - pc.tangent_points, axis=1),
                               pc.straight_length, rtol=1e-10)
    np.testing.assert_allclose((pc.tangent_points - B) / pc.straight_length[:, None],
                               pc.unit_vectors, atol=1e-10)
    np.testing.assert_allclose(pc.length, r * pc.wrap_angle + pc.straight_length, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(pc.centres - A, axis=1), r, rtol=1e-12)
    np.testing.assert_allclose(np.sum((pc.centres - A) * e, axis=1), 0.0, atol=1e-14)
    if d == 3:  # T, C, A and B lie in the pulley plane spanned by e and w
        normal = np.cross(e, pc.plane_directions)
        for pts in (pc.tangent_points, pc.centres, B):
            np.testing.assert_allclose(np.sum((pts - A) * normal, axis=1), 0.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]))
def test_derivatives_match_finite_differences(seed, d):
    A, e, r, B, rng = valid_geometry(seed, d)
    pc = pulley_cables(A, e, r, B)
    h = 1e-6

    def fd(f):
        return (f(h) - f(-h)) / (2 * h)

    v = rng.normal(size=B.shape)
    # attachment point: l_dot = -u . v_B to first order (the force direction, not the anchor's)
    np.testing.assert_allclose(fd(lambda s: pulley_cables(A, e, r, B + s * v).length),
                               np.sum(-pc.unit_vectors * v, axis=1), atol=1e-7)
    np.testing.assert_allclose(pc.d_point, -pc.unit_vectors)
    np.testing.assert_allclose(fd(lambda s: pulley_cables(A + s * v, e, r, B).length),
                               np.sum(pc.d_anchor * v, axis=1), atol=1e-7)
    np.testing.assert_allclose(fd(lambda s: pulley_cables(A, e, r + s, B).length),
                               pc.d_radius, atol=1e-7)
    t = _perpendicular(e, rng)

    def turned(s):
        ee = e + s * t
        return pulley_cables(A, ee / np.linalg.norm(ee, axis=1, keepdims=True), r, B).length

    np.testing.assert_allclose(fd(turned), np.sum(pc.d_axis * t, axis=1), atol=1e-6)
    np.testing.assert_allclose(np.sum(pc.d_axis * e, axis=1), 0.0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]))
def test_zero_radius_limit_is_the_plain_model(seed, d):
    A, e, r, B, _ = valid_geometry(seed, d)
    plain = np.linalg.norm(A - B, axis=1)
    u_plain = (A - B) / plain[:, None]
    pc0 = pulley_cables(A, e, np.zeros_like(r), B)
    np.testing.assert_allclose(pc0.length, plain, rtol=1e-14)
    np.testing.assert_allclose(pc0.unit_vectors, u_plain, atol=1e-14)
    np.testing.assert_allclose(pc0.tangent_points, A, atol=1e-14)
    for scale in (1e-3, 1e-6):
        pc = pulley_cables(A, e, r * scale, B)
        np.testing.assert_allclose(pc.length, plain, atol=10 * scale)
        np.testing.assert_allclose(pc.unit_vectors, u_plain, atol=10 * scale)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]),
       shift=st.tuples(*[st.floats(-20, 20, allow_nan=False)] * 3))
def test_frame_invariance(seed, d, shift):
    A, e, r, B, rng = valid_geometry(seed, d)
    Q = yaw_to_matrix(rng.uniform(-3, 3)) if d == 2 else so3_exp(rng.uniform(-3, 3, 3))
    t = np.array(shift[:d])
    pc = pulley_cables(A, e, r, B)
    pc2 = pulley_cables(A @ Q.T + t, e @ Q.T, r, B @ Q.T + t)
    np.testing.assert_allclose(pc2.length, pc.length, rtol=1e-10)
    np.testing.assert_allclose(pc2.unit_vectors, pc.unit_vectors @ Q.T, atol=1e-9)
    np.testing.assert_allclose(pc2.tangent_points, pc.tangent_points @ Q.T + t, atol=1e-9)


def test_vectorised_over_a_run():
    A, e, r, B, rng = valid_geometry(11, 3)
    run = B + rng.normal(scale=0.05, size=(30, *B.shape))
    pc = pulley_cables(A, e, r, run)
    assert pc.length.shape == (30, 4) and pc.tangent_points.shape == (30, 4, 3)
    for k in (0, 29):
        np.testing.assert_allclose(pulley_cables(A, e, r, run[k]).length, pc.length[k],
                                   rtol=1e-15)


def test_invalid_geometry_is_marked():
    A = np.zeros((2, 3))
    e = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    r = np.array([0.05, 0.05])
    B = np.array([[0.0, 0.0, -0.06], [2.0, 0.0, 0.0]])  # inside the pulley; on the axis
    pc = pulley_cables(A, e, r, B)
    assert pc.valid.tolist() == [False, False]


@pytest.mark.parametrize("d", [2, 3])
def test_default_axes_wrap_a_quarter_turn_at_the_centre(d):
    rng = np.random.default_rng(2)
    A = rng.uniform(-5, 5, (6, d))
    centre = A.mean(axis=0)
    for gravity in (np.zeros(d), -9.81 * np.eye(d)[-1]):
        e = default_pulley_axes(A, centre, gravity)
        np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0)
        np.testing.assert_allclose(np.sum(e * (centre - A), axis=1), 0.0, atol=1e-12)
        pc = pulley_cables(A, e, np.full(6, 1e-9), np.broadcast_to(centre, A.shape))
        np.testing.assert_allclose(pc.wrap_angle, np.pi / 2, atol=1e-6)
    # "up" pointing at the centre still gives a perpendicular axis
    A1 = np.array([[0.0, 0.0, 5.0]])
    e1 = default_pulley_axes(A1, np.zeros(3), np.array([0, 0, -9.81]))
    np.testing.assert_allclose(e1 @ [0, 0, 1.0], 0.0, atol=1e-12)
