"""Rigid platforms: full-wrench tension distribution and the workspace with an orientation range."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO
from scipy.optimize import linprog

from cableid.cli.robot_cmds import workspace_command
from cableid.errors import TensionInputError, WorkspaceError
from cableid.io.robotfile import load_robot
from cableid.model.cable_model import cable_geometry
from cableid.model.rotation import so3_exp, yaw_to_matrix
from cableid.model.tension import distribute, robot_tensions
from cableid.model.workspace import (
    feasible_points,
    orientation_samples,
    static_wrench,
    workspace_regions,
    wrench_feasible_grid,
)
from cableid.plotting.workspace import plot_workspace

ROBOTS = REPO / "data" / "robots"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def spatial():
    return load_robot(ROBOTS / "spatial8_rigid_actual.toml")


@pytest.fixture(scope="module")
def planar():
    return load_robot(ROBOTS / "planar4_rigid_actual.toml")


def _lp_feasible(W, w, lo, hi) -> bool:
    lp = linprog(np.zeros(W.shape[1]), A_eq=W, b_eq=w, bounds=list(zip(lo, hi, strict=True)))
    return lp.status == 0


def test_static_wrench_has_zero_moment(spatial, planar):
    w = static_wrench(spatial)
    np.testing.assert_allclose(w, [0.0, 0.0, 10.0 * 9.81, 0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(static_wrench(planar), [0.0, 3.0 * 9.81, 0.0], atol=1e-9)
    # an external wrench: force and moment subtract
    w2 = static_wrench(spatial, np.array([1.0, 0, 0, 0, 0, 2.0]))
    np.testing.assert_allclose(w2[[0, 5]], [-1.0, -2.0])
    with pytest.raises(WorkspaceError, match="components"):
        static_wrench(spatial, np.zeros(4))


def test_full_wrench_distribution_balances_force_and_moment(spatial):
    rng = np.random.default_rng(3)
    P = rng.uniform(-0.3, 0.3, (50, 3))
    R = so3_exp(rng.uniform(-0.2, 0.2, (50, 3)))
    W = cable_geometry(spatial, P, R).wrench_matrix
    w = static_wrench(spatial) + np.concatenate([rng.normal(0, 5, (50, 3)),
                                                 rng.normal(0, 1, (50, 3))], axis=1)
    lo, hi = spatial.tension_min, spatial.tension_max
    for method in ("qp", "improved", "closed_form"):
        res = distribute(W, w, lo, hi, method)
        t = res.tension
        assert np.all(t >= lo - 1e-9) and np.all(t <= hi + 1e-9)
        ok = res.feasible
        bal = np.einsum("kmn,kn->km", W, t) - w
        np.testing.assert_allclose(bal[ok], 0.0, atol=1e-6)
    qp = distribute(W, w, lo, hi, "qp")
    # the exact QP agrees with linear programming on every pose
    for k in range(50):
        assert qp.feasible[k] == _lp_feasible(W[k], w[k], lo, hi)
    # the one-pose path (a controller step, 6 x 6 system) equals the stacked one
    for k in range(5):
        one = distribute(W[k], w[k], lo, hi, "qp")
        np.testing.assert_allclose(one.tension, qp.tension[k], rtol=1e-6, atol=1e-6)
        assert bool(one.feasible) == bool(qp.feasible[k])


def test_distribution_shape_errors_name_the_rows():
    with pytest.raises(TensionInputError, match="wrench components"):
        distribute(np.ones((6, 4)), np.zeros(6), 1.0, 10.0)
    with pytest.raises(TensionInputError, match=r"\(6,\)"):
        distribute(np.ones((6, 8)), np.zeros(3), 1.0, 10.0)
    with pytest.raises(TensionInputError, match="poses"):
        distribute(np.ones((4, 6, 8)), np.zeros((3, 6)), 1.0, 10.0)


def test_robot_tensions_through_the_cable_model(spatial):
    res = robot_tensions(spatial, np.zeros((2, 3)))
    W = cable_geometry(spatial, np.zeros((2, 3))).wrench_matrix
    assert res.all_feasible
    np.testing.assert_allclose(np.einsum("kmn,kn->km", W, res.tension),
                               np.broadcast_to(static_wrench(spatial), (2, 6)), atol=1e-6)


def test_rigid_workspace_matches_linear_programming(spatial):
    rng = np.random.default_rng(5)
    P = rng.uniform(-1.2, 1.2, (60, 3))
    got = feasible_points(spatial, P)
    W = cable_geometry(spatial, P).wrench_matrix
    w = static_wrench(spatial)
    want = [_lp_feasible(W[k], w, spatial.tension_min, spatial.tension_max) for k in range(60)]
    assert got.tolist() == want
    assert 0 < got.sum() < 60


def test_orientation_range_is_the_intersection_over_the_samples(spatial, planar):
    rng = np.random.default_rng(6)
    r = np.radians(20.0)
    Rs = orientation_samples(spatial, r)
    assert Rs.shape == (15, 3, 3)
    np.testing.assert_allclose(Rs[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(Rs[2], so3_exp(np.array([r, 0, 0])), atol=1e-12)
    P = rng.uniform(-0.9, 0.9, (80, 3))
    ranged = feasible_points(spatial, P, orientation_range=r)
    w = static_wrench(spatial)
    lo, hi = spatial.tension_min, spatial.tension_max
    for k in range(0, 80, 4):
        want = all(_lp_feasible(cable_geometry(spatial, P[k], R).wrench_matrix, w, lo, hi)
                   for R in Rs)
        assert ranged[k] == want
    assert np.all(feasible_points(spatial, P)[ranged])  # a range only removes positions
    # planar: yaws 0, -r, r, -r/2, r/2
    Ry = orientation_samples(planar, r)
    np.testing.assert_allclose(Ry[2], yaw_to_matrix(r), atol=1e-12)
    Q = rng.uniform([-0.6, -0.4], [0.6, 0.4], (200, 2))
    assert feasible_points(planar, Q, orientation_range=r).mean() > 0.9  # docs/model.md


def test_orientation_range_refused_for_a_point_mass_and_out_of_range(spatial):
    lab = load_robot(ROBOTS / "lab4_vertical_actual.toml")
    assert orientation_samples(lab) is None
    with pytest.raises(WorkspaceError, match="point mass"):
        feasible_points(lab, np.zeros((1, 2)), orientation_range=0.1)
    with pytest.raises(WorkspaceError, match="orientation range"):
        orientation_samples(spatial, -0.1)


def test_rigid_grid_regions_plot_and_cli(spatial, planar, tmp_path):
    xs = ys = np.linspace(-1.0, 1.0, 5)
    zs = np.linspace(-1.0, 1.0, 5)
    g = wrench_feasible_grid(spatial, xs, ys, zs, orientation_range=np.radians(10))
    assert g.mask.shape == (5, 5, 5) and g.wrench.shape == (6,)
    assert g.contains(np.zeros(3))[0]
    assert g.orientation_range == pytest.approx(np.radians(10))
    ws = workspace_regions(planar, np.linspace(-1, 1, 9), np.linspace(-0.8, 0.8, 7),
                           margin=0.02, orientation_range=np.radians(10))
    assert set(ws.regions) == {"actual", "lower", "upper", "robust"}
    rob, act = ws.regions["robust"].mask, ws.regions["actual"].mask
    assert np.all(act[rob]) and rob.sum() > 0
    assert list(ws.to_pandas().columns) == ["x", "y", "actual", "lower", "upper", "robust"]
    out = plot_workspace(g, tmp_path / "slices.png", slices=3)
    assert out.read_bytes()[:8] == PNG
    with pytest.raises(WorkspaceError, match="slices"):
        plot_workspace(g, tmp_path / "bad.png", slices=0)
    text = workspace_command(ROBOTS / "planar4_rigid_actual.toml", plot=tmp_path / "p.png",
                             margin=0.0, resolution=0.25, orientation_range=15.0)
    assert "rigid platform" in text and "15 deg" in text and "N m" in text
    assert (tmp_path / "p.png").read_bytes()[:8] == PNG
    with pytest.raises(WorkspaceError, match="point mass"):
        workspace_command(ROBOTS / "lab4_vertical_actual.toml", orientation_range=5.0)
    with pytest.raises(WorkspaceError, match="180"):
        workspace_command(ROBOTS / "planar4_rigid_actual.toml", orientation_range=200.0)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_SPATIAL = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
_coord = st.floats(-0.3, 0.3, allow_nan=False)
_angle = st.floats(-0.25, 0.25, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(p=st.tuples(_coord, _coord, _coord), rv=st.tuples(_angle, _angle, _angle),
       f=st.tuples(*(st.floats(-20.0, 20.0, allow_nan=False),) * 6))
def test_property_rigid_tensions_realise_the_wrench(p, rv, f):
    """Inside the workspace the QP's tensions give W @ t = w exactly, within the bounds."""
    W = cable_geometry(_SPATIAL, np.array(p), so3_exp(np.array(rv))).wrench_matrix
    w = static_wrench(_SPATIAL) + 0.1 * np.array(f)
    res = distribute(W, w, _SPATIAL.tension_min, _SPATIAL.tension_max, "qp")
    t = res.tension
    assert np.all(t >= _SPATIAL.tension_min - 1e-9) and np.all(t <= _SPATIAL.tension_max + 1e-9)
    if res.feasible:
        np.testing.assert_allclose(W @ t, w, atol=1e-6 * (1.0 + np.abs(w).max()))
