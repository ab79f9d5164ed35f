"""The one cable model: spools, elastic cables and their composition with the kinematics of
point-mass and rigid platforms with or without pulleys (closed forms, inverses, FD
derivatives, reduction to the point-mass functions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import REPO, THESIS_4_ACTUAL, make_robot
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.io.robotfile import load_robot
from cableid.model import elastic, spool
from cableid.model.cable_model import (
    cable_geometry,
    cable_model_lengths,
    encoder_lengths,
    encoder_positions,
    encoder_to_length,
    encoder_to_length_derivatives,
    length_to_encoder,
)
from cableid.model.kinematics import (
    cable_lengths,
    rigid_cable_lengths,
    rigid_wrench_matrix,
    structure_matrix,
)
from cableid.model.robot import Pulley, Spool
from cableid.model.rotation import quat_to_matrix, so3_exp, yaw_to_matrix

ROBOTS = REPO / "data" / "robots"


# -- spools ------------------------------------------------------------------------------------
def test_drum_closed_forms():
    # a drum (no buildup) of radius 5 cm: one turn pays out 2 pi r
    np.testing.assert_allclose(spool.payout(2 * np.pi, 0.05, 0.0), 2 * np.pi * 0.05)
    np.testing.assert_allclose(spool.payout_angle(2 * np.pi * 0.05, 0.05, 0.0), 2 * np.pi)
    # with buildup the radius shrinks linearly with the angle: r(phi) = r0 - b phi / 2
    r0, b = 0.065, 8e-6
    phi = 40.0
    assert spool.winding_radius(phi, r0, b) == pytest.approx(r0 - b * phi / 2)
    # payout is the integral of the winding radius over the angle
    grid = np.linspace(0, phi, 20001)
    integral = np.trapezoid(spool.winding_radius(grid, r0, b), grid)
    assert spool.payout(phi, r0, b) == pytest.approx(integral, rel=1e-10)
    # the area argument: r^2 = r0^2 - b * payout
    assert spool.winding_radius(phi, r0, b) ** 2 == pytest.approx(
        r0**2 - b * spool.payout(phi, r0, b), rel=1e-12)
    # beyond the wound line: NaN
    assert np.isnan(spool.payout(2 * r0 / b + 1, r0, b))
    assert np.isnan(spool.payout_angle(r0**2 / b * 1.01, r0, b))


@settings(max_examples=100, deadline=None)
@given(r0=st.floats(0.01, 0.2), b=st.floats(0.0, 5e-5), length=st.floats(-20.0, 20.0))
def test_spool_inverse_and_derivatives(r0, b, length):
    if b * length >= r0 * r0:
        return  # more line than is wound
    phi = spool.payout_angle(length, r0, b)
    assert spool.payout(phi, r0, b) == pytest.approx(length, abs=1e-12)
    h = 1e-7
    assert spool.d_payout_d_radius(phi) == pytest.approx(
        (spool.payout(phi, r0 + h, b) - spool.payout(phi, r0 - h, b)) / (2 * h), rel=1e-6,
        abs=1e-9)
    hb = 1e-9
    assert spool.d_payout_d_buildup(phi) == pytest.approx(
        (spool.payout(phi, r0, b + hb) - spool.payout(phi, r0, b - hb)) / (2 * hb), rel=1e-5,
        abs=1e-6)


def test_encoder_units_direction_and_line_count():
    s = Spool(radius=0.05, line_count=2, encoder="counts", counts_per_rev=4000, gear_ratio=10.0,
              direction=-1)
    robot = make_robot(THESIS_4_ACTUAL).with_spools([s, None, None, None])
    # -40000 counts = -10 motor turns = -1 drum turn backwards = one turn paid out (direction -1)
    pos = np.array([-40000.0, 1.0, 2.0, 3.0])
    e = encoder_lengths(robot, pos)
    np.testing.assert_allclose(e, [2 * np.pi * 0.05 / 2, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(encoder_positions(robot, e), pos)
    rad = Spool(radius=0.05, encoder="rad", gear_ratio=1.0)
    robot_rad = robot.with_spools([rad, None, None, None])
    np.testing.assert_allclose(encoder_lengths(robot_rad, [np.pi, 0, 0, 0])[0], 0.05 * np.pi)


# -- elastic cables ----------------------------------------------------------------------------
def test_elastic_closed_forms_and_inverse():
    l0, T, ea = 10.0, 500.0, 1e5
    assert elastic.stretched_length(l0, T, ea) == pytest.approx(10.05)
    assert elastic.unstretched_length(10.05, T, ea) == pytest.approx(l0)
    assert elastic.elastic_tension(10.05, l0, ea) == pytest.approx(T)
    assert elastic.elastic_tension(9.9, l0, ea) == 0.0  # slack
    assert elastic.stretched_length(l0, T, math.inf) == l0
    h = 1.0
    fd = (elastic.stretched_length(l0, T, ea + h) - elastic.stretched_length(l0, T, ea - h)) / 2
    assert elastic.d_length_d_stiffness(l0, T, ea) == pytest.approx(fd, rel=1e-8)
    assert elastic.d_length_d_tension(l0, ea) == pytest.approx(1e-4)
    assert elastic.d_length_d_unstretched(T, ea) == pytest.approx(1.005)


# -- the composition ---------------------------------------------------------------------------
def test_point_mass_geometry_is_the_kinematics_functions():
    robot = load_robot(ROBOTS / "spatial8_actual.toml")
    rng = np.random.default_rng(0)
    P = rng.uniform(-1, 1, (50, 3)) + [0, 0, 1.5]
    geo = cable_geometry(robot, P)
    np.testing.assert_array_equal(geo.lengths, cable_lengths(robot.anchors, P))
    np.testing.assert_array_equal(geo.wrench_matrix, structure_matrix(robot.anchors, P))
    np.testing.assert_array_equal(cable_model_lengths(robot, P[0]),
                                  cable_lengths(robot.anchors, P[0]))
    assert geo.length_jacobian.shape == (50, 8, 3)
    # a rotation is ignored for a point mass
    np.testing.assert_array_equal(cable_model_lengths(robot, P, np.tile(np.eye(3), (50, 1, 1))),
                                  geo.lengths)


def test_rigid_geometry_is_the_rigid_kinematics():
    robot = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
    rng = np.random.default_rng(1)
    P = rng.uniform(-0.5, 0.5, (40, 3))
    R = so3_exp(rng.uniform(-0.4, 0.4, (40, 3)))
    geo = cable_geometry(robot, P, R)
    np.testing.assert_allclose(geo.lengths, rigid_cable_lengths(robot.anchors, robot.attachments,
                                                                P, R), rtol=1e-15)
    np.testing.assert_allclose(geo.wrench_matrix,
                               rigid_wrench_matrix(robot.anchors, robot.attachments, P, R),
                               atol=1e-15)
    assert geo.wrench_matrix.shape == (40, 6, 8) and geo.length_jacobian.shape == (40, 8, 6)
    # level at the origin by default
    np.testing.assert_allclose(cable_model_lengths(robot, np.zeros(3)),
                               cable_model_lengths(robot, np.zeros(3), np.eye(3)))
    planar = load_robot(ROBOTS / "planar4_rigid_actual.toml")
    g2 = cable_geometry(planar, np.zeros((3, 2)), yaw_to_matrix(np.array([0.0, 0.2, -0.2])))
    assert g2.wrench_matrix.shape == (3, 3, 4)


def _pulley_rigid_robot():
    """The shipped rigid 8-cable robot with pulleys (axes given and guessed) on 5 cables."""
    robot = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
    cables = list(robot.cables)
    from dataclasses import replace

    for i in range(5):
        axis = None if i % 2 else np.array([0.0, 0.0, 1.0]) * np.sign(cables[i].anchor[2])
        cables[i] = replace(cables[i], pulley=Pulley(radius=0.03 + 0.005 * i, axis=axis))
    return replace(robot, cables=tuple(cables))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_rigid_pulley_jacobians_match_finite_differences(seed):
    guessed = _pulley_rigid_robot()
    # the starting guess of an absent axis depends on the anchors: freeze it, as identification
    # does before it moves the anchors
    robot = guessed.with_pulley_axes(guessed.pulley_axes)
    np.testing.assert_array_equal(cable_model_lengths(robot, np.zeros(3)),
                                  cable_model_lengths(guessed, np.zeros(3)))
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.4, 0.4, 3)
    R = so3_exp(rng.uniform(-0.3, 0.3, 3))
    geo = cable_geometry(robot, p, R)
    assert geo.valid.all()
    v, om = rng.normal(size=3), rng.normal(size=3)
    h = 1e-6

    def L(s):
        return cable_model_lengths(robot, p + s * v, so3_exp(s * om) @ R)

    fd = (L(h) - L(-h)) / (2 * h)
    np.testing.assert_allclose(geo.length_jacobian @ np.concatenate([v, om]), fd, atol=1e-7)
    # anchors (pulleys move with them) and attachments
    da, db = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    fa = (cable_model_lengths(robot.with_anchors(robot.anchors + h * da), p, R)
          - cable_model_lengths(robot.with_anchors(robot.anchors - h * da), p, R)) / (2 * h)
    np.testing.assert_allclose(np.sum(geo.d_anchor * da, -1), fa, atol=1e-7)
    fb = (cable_model_lengths(robot.with_attachments(robot.attachments + h * db), p, R)
          - cable_model_lengths(robot.with_attachments(robot.attachments - h * db), p, R)) / (2 * h)
    np.testing.assert_allclose(np.sum(geo.d_attachment * db, -1), fb, atol=1e-7)
    # the pulley radius and axis
    dr = np.zeros(8)
    dr[:5] = 1.0
    from dataclasses import replace

    def with_radii(delta):
        cables = tuple(replace(c, pulley=replace(c.pulley, radius=c.pulley.radius + delta))
                       if c.pulley is not None else c for c in robot.cables)
        return replace(robot, cables=cables)

    fr = (cable_model_lengths(with_radii(h), p, R) - cable_model_lengths(with_radii(-h), p, R)) / (
        2 * h)
    np.testing.assert_allclose(geo.d_pulley_radius, fr * dr, atol=1e-7)
    axes = robot.pulley_axes
    t = rng.normal(size=(8, 3))
    t -= np.sum(t * np.nan_to_num(axes), axis=1, keepdims=True) * np.nan_to_num(axes)
    fe = (cable_model_lengths(robot.with_pulley_axes(np.nan_to_num(axes) + h * t), p, R)
          - cable_model_lengths(robot.with_pulley_axes(np.nan_to_num(axes) - h * t), p, R)) / (
        2 * h)
    np.testing.assert_allclose(np.sum(geo.d_pulley_axis * t, -1), fe, atol=1e-6)
    # with the pulley radii -> 0 the plain rigid model comes back
    tiny = with_radii(0.0)
    tiny = replace(tiny, cables=tuple(replace(c, pulley=replace(c.pulley, radius=1e-12))
                                      if c.pulley is not None else c for c in tiny.cables))
    np.testing.assert_allclose(cable_model_lengths(tiny, p, R),
                               rigid_cable_lengths(robot.anchors, robot.attachments, p, R),
                               atol=1e-10)


def test_pulley_robot_force_directions_are_the_straight_parts():
    robot = load_robot(ROBOTS / "spatial4_pulleys_elastic_actual.toml")
    p = robot.start_position
    geo = cable_geometry(robot, p)
    plain = cable_geometry(robot.without_pulleys(), p)
    # the pulleys move the force directions by about r / l and lengthen the cables by ~ r
    ang = np.arccos(np.clip(np.sum(geo.unit_vectors * plain.unit_vectors, -1), -1, 1))
    assert np.all((ang > 1e-4) & (ang < 0.02)), ang
    assert np.all(np.abs(geo.lengths - plain.lengths) < 0.1)
    assert np.all(geo.wrap_angles > np.pi / 2)  # up the mast, over and down to the platform
    np.testing.assert_allclose(geo.wrench_matrix, np.swapaxes(geo.unit_vectors, 0, 1))


@pytest.mark.parametrize("stem", ["hangprinter4_actual", "spatial4_pulleys_elastic_actual"])
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_encoder_model_round_trip_and_derivatives(stem, seed):
    """Hangprinter spools and pulley-robot elasticity: inverse and FD derivatives."""
    rng = np.random.default_rng(seed)
    robot = load_robot(ROBOTS / f"{stem}.toml")
    p = robot.start_position + rng.uniform(-0.4, 0.4, 3) + [0, 0, 0.5]  # in the workspace
    geo_len = cable_model_lengths(robot, p)
    T = rng.uniform(5, 50, robot.n_cables) if stem.startswith("hang") else rng.uniform(
        100, 2000, robot.n_cables)
    pos = length_to_encoder(robot, geo_len, T)
    np.testing.assert_allclose(encoder_to_length(robot, pos, T), geo_len, rtol=1e-12)
    der = encoder_to_length_derivatives(robot, pos, T)
    h = 1e-6

    def fd(make):
        return (encoder_to_length(make(h), pos, T) - encoder_to_length(make(-h), pos, T)) / (
            2 * h)

    np.testing.assert_allclose(
        der.length_offset, fd(lambda s: robot.with_length_offsets(robot.length_offsets + s)),
        rtol=1e-7)
    ht = 1e-3
    np.testing.assert_allclose(
        der.tension, (encoder_to_length(robot, pos, T + ht)
                      - encoder_to_length(robot, pos, T - ht)) / (2 * ht), atol=1e-10)
    hp = 10.0  # lengths are quadratic (spools) or linear in the reading: central FD is exact
    np.testing.assert_allclose(
        der.position, (encoder_to_length(robot, pos + hp, T)
                       - encoder_to_length(robot, pos - hp, T)) / (2 * hp), rtol=1e-6)
    if robot.has_elastic_cables:
        ea = robot.axial_stiffness
        np.testing.assert_allclose(
            der.axial_stiffness, fd(lambda s: robot.with_stiffness(ea + s * 1e7)) / 1e7,
            rtol=1e-6)
    if robot.has_spools:
        def spools(dr, db):
            return robot.with_spools([s.with_values(radius=s.radius + dr,
                                                    buildup=s.buildup + db)
                                      for s in robot.spools])

        np.testing.assert_allclose(der.spool_radius, fd(lambda s: spools(s, 0.0)),
                                   rtol=1e-6, atol=8 * np.finfo(float).eps * np.max(geo_len) / h)
        hb = 1e-6  # the payout is linear in the buildup: no truncation error
        np.testing.assert_allclose(
            der.spool_buildup, (encoder_to_length(spools(0.0, hb), pos, T)
                                - encoder_to_length(spools(0.0, -hb), pos, T)) / (2 * hb),
            # rounding of the ~2 m lengths in the difference: eps * l / hb ~ 4e-10
            rtol=1e-5, atol=8 * np.finfo(float).eps * np.max(geo_len) / hb)


def test_without_tension_elastic_cables_are_unstretched():
    robot = load_robot(ROBOTS / "spatial4_pulleys_elastic_actual.toml")
    pos = np.array([9.0, 9.5, 10.0, 10.5])
    np.testing.assert_allclose(encoder_to_length(robot, pos), pos + robot.length_offsets)
    stretched = encoder_to_length(robot, pos, np.full(4, 500.0))
    np.testing.assert_allclose(stretched - (pos + robot.length_offsets),
                               (pos + robot.length_offsets) * 500.0 / 1e5)
    # a 10 m cable at 500 N stretches by 5 cm at EA = 100 kN
    assert 0.04 < (stretched - (pos + robot.length_offsets))[1] < 0.06
    der = encoder_to_length_derivatives(robot, pos)
    np.testing.assert_array_equal(der.axial_stiffness, 0.0)


def test_start_pose_quaternion():
    robot = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
    np.testing.assert_allclose(quat_to_matrix(robot.start_orientation), np.eye(3))


def test_blocked_runs_equal_one_block(monkeypatch):
    """Long runs are computed block by block; the result is the same as in one piece."""
    from cableid.model import cable_model, kinematics

    rng = np.random.default_rng(4)
    robot = _pulley_rigid_robot()
    P = rng.uniform(-0.4, 0.4, (1000, 3))
    R = so3_exp(rng.uniform(-0.3, 0.3, (1000, 3)))
    whole = cable_geometry(robot, P, R)
    W = rigid_wrench_matrix(robot.anchors, robot.attachments, P, R)
    monkeypatch.setattr(cable_model, "GEOMETRY_BLOCK", 64)
    monkeypatch.setattr(kinematics, "BLOCK", 64)
    parts = cable_geometry(robot, P, R)
    for name in ("lengths", "unit_vectors", "attachment_points", "moment_arms", "rotation"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name))
    np.testing.assert_array_equal(parts.pulleys.tangent_points, whole.pulleys.tangent_points)
    np.testing.assert_array_equal(parts.wrench_matrix, whole.wrench_matrix)
    np.testing.assert_allclose(rigid_wrench_matrix(robot.anchors, robot.attachments, P, R), W,
                               atol=1e-15)
    np.testing.assert_allclose(rigid_wrench_matrix(robot.anchors, robot.attachments, P, None),
                               rigid_wrench_matrix(robot.anchors, robot.attachments, P,
                                                   np.eye(3)), atol=1e-15)
    planar = load_robot(ROBOTS / "planar4_rigid_actual.toml")
    P2 = rng.uniform(-0.5, 0.5, (300, 2))
    R2 = yaw_to_matrix(rng.uniform(-0.3, 0.3, 300))
    np.testing.assert_allclose(rigid_wrench_matrix(planar.anchors, planar.attachments, P2, R2),
                               cable_geometry(planar, P2, R2).wrench_matrix, atol=1e-15)
