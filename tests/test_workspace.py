"""Wrench-feasible workspace: analytic cases, uncertainty bounds, plots, the CLI."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, THESIS_3_ACTUAL, assert_clean_error, make_robot, run_cli
from scipy.optimize import linprog

from cableid.cli.robot_cmds import workspace_command
from cableid.errors import WorkspaceError
from cableid.io.robotfile import load_robot
from cableid.model.kinematics import structure_matrix
from cableid.model.tension import homogeneous_3cable
from cableid.model.workspace import (
    anchor_box_axes,
    corner_combinations,
    feasible_points,
    homogeneous_grid,
    workspace_regions,
    wrench_feasible_grid,
)
from cableid.plotting.workspace import plot_workspace

ROBOTS = REPO / "data" / "robots"
PNG = b"\x89PNG\r\n\x1a\n"


def test_thesis3_zero_gravity_matches_homogeneous_condition(robot3):
    """Eq. 2.31 for 3 cables: inside the triangle and max/min of tau_0 within tmax/tmin."""
    rng = np.random.default_rng(0)
    P = rng.uniform([-15, -14], [17, 14], (4000, 2))
    tau0 = homogeneous_3cable(robot3.anchors, P, 1.0)
    ratio = tau0.max(axis=1) / tau0.min(axis=1)
    analytic = np.all(tau0 > 0, axis=1) & (ratio <= 2000.0 / 200.0)
    margin = np.abs(ratio - 10.0) > 1e-6  # skip points on the boundary
    got = feasible_points(robot3, P)
    np.testing.assert_array_equal(got[margin], analytic[margin])
    assert 0.3 < got.mean() < 0.6


def test_gravity_robot_against_linear_programming():
    lab = load_robot(ROBOTS / "lab4_vertical_actual.toml")
    rng = np.random.default_rng(1)
    P = rng.uniform([-2, -1.5], [2, 1.5], (200, 2))
    got = feasible_points(lab, P)
    w = -lab.mass * lab.gravity
    for p, ok in zip(P, got, strict=True):
        A = structure_matrix(lab.anchors, p)
        lp = linprog(np.zeros(4), A_eq=A, b_eq=w,
                     bounds=list(zip(lab.tension_min, lab.tension_max, strict=True)))
        assert ok == (lp.status == 0)
    assert feasible_points(lab, np.zeros((1, 2)))[0]
    assert not feasible_points(lab, np.array([[0.0, 5.0]]))[0]  # above the frame


def test_external_force_cancelling_gravity_equals_zero_gravity():
    lab = load_robot(ROBOTS / "lab4_vertical_actual.toml")
    xs, ys = np.linspace(-2, 2, 21), np.linspace(-1.5, 1.5, 16)
    g = wrench_feasible_grid(lab, xs, ys, wrench=lab.mass * lab.gravity * -1.0)
    zero = make_robot(lab.anchors, mass=lab.mass, tmin=5.0, tmax=300.0)
    np.testing.assert_array_equal(g.mask, wrench_feasible_grid(zero, xs, ys).mask)
    np.testing.assert_allclose(g.wrench, 0.0)


def test_lower_upper_bounds_shift_the_workspace(robot3):
    xs = np.arange(-15.0, 17.01, 0.5)
    ys = np.arange(-14.0, 14.01, 0.5)
    ws = workspace_regions(robot3, xs, ys, margin=0.5)
    act, low, up, rob = (ws.regions[k].mask for k in ("actual", "lower", "upper", "robust"))
    # lower anchors = a - 0.5: feasible at p exactly where the actual robot is at p + 0.5
    np.testing.assert_array_equal(low[:-1, :-1], act[1:, 1:])
    np.testing.assert_array_equal(up[1:, 1:], act[:-1, :-1])
    # robust: every corner combination (uniform shifts among them) => subset of all three
    assert ws.n_corner_combinations == 64
    assert np.all(act[rob] & low[rob] & up[rob])
    assert 0.8 * act.sum() < rob.sum() < act.sum()
    frame = ws.to_pandas()
    assert list(frame.columns) == ["x", "y", "actual", "lower", "upper", "robust"]
    assert len(frame) == xs.size * ys.size


def test_grid_measure_contains_and_frame(robot3):
    xs, ys = np.arange(-15.0, 17.01, 1.0), np.arange(-14.0, 14.01, 1.0)
    g = wrench_feasible_grid(robot3, xs, ys)
    assert g.mask.shape == (33, 29) and g.cell == 1.0
    assert g.measure == float(g.mask.sum())
    # the anchor triangle has area 433 m^2; the feasible region is a large part of it
    assert 250 < g.measure < 433
    assert g.contains(np.array([[0.0, 0.0], [16.0, 13.0], [100.0, 0.0]])).tolist() == [
        True, False, False]
    frame = g.to_pandas()
    assert isinstance(frame, pd.DataFrame) and frame["feasible"].sum() == g.mask.sum()


def test_spatial_robot_workspace(tmp_path):
    sp = load_robot(ROBOTS / "spatial8_actual.toml")
    xs = ys = np.linspace(-2, 2, 9)
    zs = np.linspace(0, 3, 7)
    g = wrench_feasible_grid(sp, xs, ys, zs)
    assert g.mask.shape == (9, 9, 7) and g.dimension == 3
    assert g.contains(np.array([0.0, 0.0, 1.5]))[0]
    assert 0 < g.measure < 48.0
    with pytest.raises(WorkspaceError, match="zs"):
        wrench_feasible_grid(sp, xs, ys)
    out = plot_workspace(g, tmp_path / "slice.png", z=1.5)
    assert out.read_bytes()[:8] == PNG


def test_corner_combinations():
    c = corner_combinations(3, 2, 0.25)
    assert c.shape == (64, 3, 2) and set(np.unique(c)) == {-0.25, 0.25}
    assert len({tuple(x.ravel()) for x in c}) == 64
    big = corner_combinations(8, 3, 0.1, limit=100)
    assert big.shape == (100, 8, 3)
    # the uniform shifts come first
    assert np.all(big[:8] == big[:8, :1])


def test_bad_grid_arguments(robot3):
    with pytest.raises(WorkspaceError, match="increasing"):
        wrench_feasible_grid(robot3, [1.0, 0.0], [0.0])
    with pytest.raises(WorkspaceError, match="margin"):
        workspace_regions(robot3, [0.0], [0.0], margin=-1.0)
    with pytest.raises(WorkspaceError, match="positive"):
        anchor_box_axes(robot3, 0.0)
    with pytest.raises(WorkspaceError, match="coarser"):
        anchor_box_axes(robot3, 1e-3)


def test_anchor_box_axes_span_the_anchors(robot3):
    xs, ys = anchor_box_axes(robot3, 1.0)
    assert (xs[0], ys[0]) == (-15.0, -14.0)
    assert (xs.size, ys.size) == (33, 29)   # 32 m x 28 m at 1 m
    np.testing.assert_allclose(np.diff(xs), 1.0)


def test_model_workspace_is_maths_only():
    """No file, plot or robot-file access in the model layer (they live in cli/plotting/io)."""
    import ast

    import cableid.model.workspace as mod

    tree = ast.parse(open(mod.__file__, encoding="utf-8").read())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(m and (m.startswith(("cableid.io", "cableid.plotting", "matplotlib"))
                          or m == "pathlib") for m in imported), imported


def test_one_workspace_figure_with_regions_anchors_and_paths(tmp_path, robot3):
    """The batch report's use of the figure: a region, three anchor sets and paths."""
    xs, ys = np.linspace(-15, 17, 30), np.linspace(-14, 14, 30)
    grid = wrench_feasible_grid(robot3, xs, ys, label="truth")
    anchors = {"nominal": robot3.anchors + 0.5, "calibrated": robot3.anchors + 0.01,
               "truth": robot3.anchors}
    t = np.linspace(0, 6, 200)
    paths = {"logged run": np.c_[3 * np.cos(t), 3 * np.sin(t)]}
    out = plot_workspace(grid, tmp_path / "ws.png", anchors=anchors, paths=paths, title="x")
    assert out.read_bytes()[:8] == PNG
    out = plot_workspace(None, tmp_path / "bare.png", anchors=anchors)   # no region
    assert out.read_bytes()[:8] == PNG


def test_workspace_command_text_and_files(tmp_path):
    png, csv = tmp_path / "ws.png", tmp_path / "ws.csv"
    text = workspace_command(ROBOTS / "thesis3_actual.toml", plot=png, margin=0.25,
                             resolution=1.0, csv=csv)
    lines = text.splitlines()
    assert lines[0].startswith("thesis-3cable: wrench-feasible workspace")
    assert "200, 2000" in lines[0]
    assert any(ln.strip().startswith("robust") and "64 corner" in ln for ln in lines)
    assert png.read_bytes()[:8] == PNG
    frame = pd.read_csv(csv)
    assert list(frame.columns) == ["x", "y", "actual", "lower", "upper", "robust"]
    area = float(lines[2].split()[1])
    assert area == pytest.approx(frame["actual"].sum() * 1.0)


def test_cli_workspace(tmp_path):
    png = tmp_path / "out.png"
    proc = run_cli("workspace", ROBOTS / "thesis4_actual.toml", "--plot", png,
                   "--margin", "0.5", "--resolution", "2")
    assert proc.returncode == 0, proc.stderr
    assert "anchors -0.5 m" in proc.stdout and "anchors +0.5 m" in proc.stdout
    assert png.read_bytes()[:8] == PNG


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--resolution", "0"], ["resolution", "positive"]),
        (["--margin", "-0.1"], ["margin", "-0.1"]),
        (["--resolution", "0.0001"], ["grid points", "coarser"]),
    ],
)
def test_cli_workspace_bad_options_leave_output(tmp_path, args, needles):
    png = tmp_path / "out.png"
    png.write_bytes(b"old")
    proc = run_cli("workspace", ROBOTS / "thesis3_actual.toml", "--plot", png, *args)
    assert_clean_error(proc, *needles)
    assert png.read_bytes() == b"old"


def test_cli_workspace_bad_robot(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ndimension = 2\nmass = -1.0\ngravity = [0.0, 0.0]\n'
                   + "".join(f'[[cables]]\nname = "c{i}"\nanchor = [{a[0]}, {a[1]}]\n'
                             'length_offset = 0.0\ntension_min = 1.0\ntension_max = 2.0\n'
                             for i, a in enumerate(THESIS_3_ACTUAL)))
    png = tmp_path / "out.png"
    assert_clean_error(run_cli("workspace", bad, "--plot", png), "bad.toml", "mass", "-1")
    assert not png.exists()
    assert_clean_error(run_cli("workspace", tmp_path / "none.toml"), "not found")


def test_homogeneous_region_with_thesis_alpha(robot3, robot4):
    """Where the thesis' internal tension (alpha = 0.1, 0.006) alone is in bounds."""
    xs, ys = np.arange(-15.0, 17.01, 1.0), np.arange(-14.0, 16.01, 1.0)
    for robot, alpha in ((robot3, 0.1), (robot4, 0.006)):
        ws = workspace_regions(robot, xs, ys, margin=0.0, alpha=alpha)
        h, act = ws.regions["homogeneous"].mask, ws.regions["actual"].mask
        assert 0 < h.sum() < act.sum()
        assert np.all(act[h])  # an internal tension in bounds makes the pose feasible
    g = homogeneous_grid(robot3, xs, ys, 0.1)
    pts = g.points()
    tau0 = homogeneous_3cable(robot3.anchors, pts, 0.1)
    expected = np.all((tau0 >= 200.0) & (tau0 <= 2000.0), axis=1)
    np.testing.assert_array_equal(g.mask.ravel(), expected)
    assert g.contains(np.zeros(2))[0]  # the thesis' start position
    with pytest.raises(WorkspaceError, match="planar 3- and 4-cable"):
        homogeneous_grid(load_robot(ROBOTS / "spatial8_actual.toml"), xs, ys, 0.1)


def test_cli_workspace_in_process_csv(tmp_path):
    from typer.testing import CliRunner

    from cableid.cli import app

    csv = tmp_path / "grid.csv"
    result = CliRunner().invoke(app, ["workspace", str(ROBOTS / "lab4_vertical_actual.toml"),
                                      "--resolution", "0.5", "--margin", "0.1", "--csv", str(csv),
                                      "--no-robust"])
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(csv)
    assert list(frame.columns) == ["x", "y", "actual", "lower", "upper"]
    assert len(frame) == 9 * 7
    assert "robust" not in result.output
