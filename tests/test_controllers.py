"""Controller maths (thesis ch. 4): wrench laws, internal tensions, kernel vs numpy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import THESIS_3_ACTUAL, THESIS_3_INITIAL, THESIS_4_ACTUAL, THESIS_4_INITIAL
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.model.tension import homogeneous_3cable, homogeneous_4cable
from cableid.simulation.controllers import (
    ControllerError,
    Gains,
    check_controller,
    command_tensions,
    control_wrench,
    internal_tensions,
    thesis_ba_gain,
)

E = np.array([-6.0, 10.0])  # error at the start of the thesis run (origin - target)


def test_wrench_laws_closed_form():
    g = Gains()
    z = np.zeros(2)
    np.testing.assert_allclose(control_wrench("pda", E, z, z, g, 50.0), [30.0, -50.0])
    np.testing.assert_allclose(control_wrench("pid", E, z, np.ones(2), g, 50.0),
                               [30.0 - 0.01, -50.0 - 0.01])
    # smsata: s = lambda e = (-1.2, 2) inside the layer eps = 5 -> F = -m K1 s / eps
    np.testing.assert_allclose(control_wrench("smsata", E, z, z, g, 50.0),
                               -50.0 * 9.0 * np.array([-1.2, 2.0]) / 5.0)
    # outside the layer the switching term saturates at K1
    big = control_wrench("smsata", 100 * E, z, z, g, 50.0)
    np.testing.assert_allclose(big, -50.0 * 9.0 * np.sign(E))
    k = g.kb
    np.testing.assert_allclose(control_wrench("ba", E, z, z, g, 50.0), -50.0 * k * k * E)
    # gravity compensation and feed-forward
    np.testing.assert_allclose(
        control_wrench("pda", z, z, z, g, 2.0, gravity=np.array([0, -9.81]),
                       a_des=np.array([1.0, 0.0])), [2.0, 19.62])


def test_ba_gain_reproduces_thesis_l2():
    k = thesis_ba_gain()
    assert k == pytest.approx(1.25 * 136.0 / 16.3084**2)
    assert math.sqrt(1.25 * 136.0 / k) == pytest.approx(16.3084)


def test_unknown_controller_and_bad_gains():
    assert check_controller(" PDA ") == "pda"
    with pytest.raises(ControllerError, match="unknown controller 'lqr'"):
        check_controller("lqr")
    with pytest.raises(ControllerError, match="kp"):
        Gains(kp=-1.0)


def test_internal_tensions_match_foundation_homogeneous_solutions():
    p = np.array([[0.0, 0.0], [6.0, -10.0], [-3.0, 4.0]])
    np.testing.assert_allclose(
        internal_tensions(np.array(THESIS_3_ACTUAL), p, Gains(), 200, 2000),
        homogeneous_3cable(np.array(THESIS_3_ACTUAL), p, 0.1), rtol=1e-12)
    np.testing.assert_allclose(
        internal_tensions(np.array(THESIS_4_ACTUAL), p, Gains(), 50, 2000),
        homogeneous_4cable(np.array(THESIS_4_ACTUAL), p, 0.006, 0.006), rtol=1e-12)
    # thesis values at the origin: alpha l_i (b_j x b_k)
    t0 = internal_tensions(np.array(THESIS_3_ACTUAL), np.zeros(2), Gains(), 200, 2000)
    np.testing.assert_allclose(t0, 0.1 * np.array([math.hypot(15, 14) * 244.5,
                                                   math.hypot(17, 13) * 203.0,
                                                   math.hypot(0.5, 14) * 433.0]))


@settings(max_examples=40, deadline=None)
@given(st.floats(-12, 12), st.floats(-12, 12), st.sampled_from(["thesis", "closed_form"]),
       st.booleans(), st.floats(0.9, 1.1))
def test_internal_tensions_lie_in_the_models_nullspace(x, y, method, four, lscale):
    # A^ tau_0 = 0 at any pose of the frame (|p| <= 12 m stays > 1 m from every anchor), also
    # where tau_0 is not positive
    anchors = np.array(THESIS_4_INITIAL if four else THESIS_3_INITIAL)
    p = np.array([x, y])
    b = anchors - p
    lengths = np.linalg.norm(b, axis=1) * lscale  # measured lengths need not be |a^ - p|
    t0 = internal_tensions(anchors, p, Gains(tau0=method), 50, 2000, lengths)
    A = (b / lengths[:, None]).T
    assert np.abs(A @ t0).max() <= 1e-9 * np.abs(t0).max()


@settings(max_examples=40, deadline=None)
@given(st.floats(0, 1), st.floats(0, 1), st.sampled_from(["thesis", "closed_form"]),
       st.booleans(), st.floats(0.9, 1.1))
def test_internal_tensions_are_positive_inside_the_anchor_triangle(u, v, method, actual,
                                                                  lscale):
    # 3 cables: inside the triangle the b_j x b_k of eq. 3.5 share one sign and the nullspace
    # is spanned by a positive vector, so both methods pull on every cable. The pose is drawn
    # by barycentric weights >= 0.01 (inside, 1 % of the way from the edges at least).
    anchors = np.array(THESIS_3_ACTUAL if actual else THESIS_3_INITIAL)
    if u + v > 1:
        u, v = 1 - u, 1 - v
    w = 0.01 + 0.97 * np.array([u, v, 1 - u - v])
    p = w @ anchors
    lengths = np.linalg.norm(anchors - p, axis=1) * lscale
    t0 = internal_tensions(anchors, p, Gains(tau0=method), 200, 2000, lengths)
    assert np.all(t0 > 0)


@settings(max_examples=20, deadline=None)
@given(st.floats(0, 1), st.sampled_from(["thesis", "closed_form"]), st.booleans())
def test_four_cable_internal_tensions_are_positive_on_the_thesis_path(s, method, actual):
    # 4 cables: eq. 3.9 (alpha1 = alpha2) is positive only in part of the anchor hull, so the
    # claim is for the thesis' task, the straight path from the origin to (6, -10)
    anchors = np.array(THESIS_4_ACTUAL if actual else THESIS_4_INITIAL)
    t0 = internal_tensions(anchors, s * np.array([6.0, -10.0]), Gains(tau0=method), 50, 2000)
    assert np.all(t0 > 0)


def test_four_cable_thesis_internal_tensions_push_somewhere_inside_the_hull():
    # 2 m inside the hull of Table 4.3's initial anchors eq. 3.9 asks cable 4 to push with
    # ~740 N, where the closed form still pulls on every cable: the simulator refuses such a
    # start and clips to tension_min during a run
    anchors, p = np.array(THESIS_4_INITIAL), np.array([13.0, -3.5])
    t0 = internal_tensions(anchors, p, Gains(tau0="thesis"), 50, 2000)
    assert t0[3] < -700 and np.all(t0[:3] > 0)
    assert np.all(internal_tensions(anchors, p, Gains(tau0="closed_form"), 50, 2000) > 0)


@settings(max_examples=40, deadline=None)
@given(st.floats(-4, 4), st.floats(-4, 4), st.floats(-50, 50), st.floats(-50, 50))
def test_command_realises_the_wrench_in_the_model(x, y, fx, fy):
    anchors = np.array(THESIS_3_ACTUAL)
    p = np.array([x, y])
    F = np.array([fx, fy])
    tau, sat = command_tensions(anchors, p, F, Gains(), np.full(3, 1.0), np.full(3, 1e4))
    assert not sat.any()
    u = anchors - p
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    np.testing.assert_allclose(u.T @ tau, F, atol=1e-9)
