"""Levenberg-Marquardt on accumulated normal equations (identification/normal_equations.py):
the chunked normal equations equal those of the whole Jacobian, the solver finds known optima,
and on a rigid and a point-mass run it gives MINPACK's estimates and stds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cableid.identification import offline, rigid
from cableid.identification.data import align
from cableid.identification.layout import Layout
from cableid.identification.normal_equations import (
    dense_normal_equations,
    information_covariance,
    levenberg_marquardt,
)
from cableid.identification.plan import plan_for
from cableid.identification.priors import nominal_values
from cableid.io.robotfile import load_robot
from cableid.simulation.sensors import SensorNoise
from cableid.simulation.synthetic import orientation_states, synthetic_rigid_run, synthetic_run

ROBOTS = Path(__file__).resolve().parents[1] / "data" / "robots"
NOISE = SensorNoise(pose=3e-4, orientation=np.radians(0.05), length=2e-5, tension=0.5)


class _Residuals:
    """A block of explicit residuals ``f(theta)`` with Jacobian ``jac(theta)``."""

    def __init__(self, f, jac) -> None:
        self.f, self.jac = f, jac

    def residual(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(self.f(theta), dtype=float)

    def normal_equations(self, theta, edges=None):
        r = self.residual(theta)
        return dense_normal_equations(np.atleast_2d(self.jac(theta)), r, r.size, edges)


def test_rosenbrock_minimum_found():
    blk = _Residuals(lambda x: [10 * (x[1] - x[0] ** 2), 1 - x[0]],
                     lambda x: [[-20 * x[0], 10.0], [-1.0, 0.0]])
    res = levenberg_marquardt([blk], np.array([-1.2, 1.0]))
    assert res.success
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-8)
    assert res.cost < 1e-16


def test_linear_problem_gives_the_least_squares_solution_and_its_information():
    rng = np.random.default_rng(3)
    H = rng.normal(size=(200, 5)) * np.array([1.0, 10.0, 1e-3, 100.0, 1.0])
    y = rng.normal(size=200)
    blk = _Residuals(lambda x: H @ x - y, lambda x: H)
    res = levenberg_marquardt([blk], np.zeros(5))
    x_ls = np.linalg.lstsq(H, y, rcond=None)[0]
    assert res.success
    np.testing.assert_allclose(res.x, x_ls, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.info, H.T @ H, rtol=1e-12)
    np.testing.assert_allclose(information_covariance(res.info), np.linalg.inv(H.T @ H),
                               rtol=1e-8)


def test_an_undetermined_direction_is_left_alone():
    # x0 + x1 is determined, x0 - x1 is not: the step moves only the determined direction
    H = np.array([[1.0, 1.0], [2.0, 2.0], [-1.0, -1.0]])
    y = np.array([2.0, 4.0, -2.0])
    blk = _Residuals(lambda x: H @ x - y, lambda x: H)
    res = levenberg_marquardt([blk], np.array([3.0, 0.0]))
    assert res.success and res.cost < 1e-20
    np.testing.assert_allclose(res.x, [2.5, -0.5], atol=1e-12)


def _rigid_block(rob, N=300, seed=0, groups=("anchors", "attachments", "offsets", "latency")):
    rng = np.random.default_rng(seed)
    d = rob.dimension
    t = np.linspace(0.0, 4.0, N)
    R, w, wd = orientation_states(t, d, 15.0, seed)
    lay = Layout(rob.cable_names, d, groups)
    block = rigid.CableModelBlock(0.2 * rng.uniform(-1, 1, (N, d)),
                                  rng.uniform(2, 6, (N, rob.n_cables)), lay, 3e-4, 2e-5, rob,
                                  t=t, motion=(rng.normal(0, 0.3, (N, d)),
                                               rng.normal(0, 1, (N, d))),
                                  rotation=R, angular=(w, wd), sigma_r=1e-3)
    theta = nominal_values(lay, rob)
    if "latency" in lay:
        theta[lay.slice("latency")] = 0.02
    block.set_whitening(theta)
    block.keep[::7] = False  # a few rejected samples: chunks index the kept ones
    block.W = block.W[block.keep]
    block.tau = 2.5
    return block, theta


@pytest.mark.parametrize("name", ["spatial8_rigid_nominal", "planar4_rigid_nominal"])
def test_chunked_normal_equations_equal_the_whole_jacobians(name, monkeypatch):
    block, theta = _rigid_block(load_robot(ROBOTS / f"{name}.toml"))
    monkeypatch.setattr(rigid, "CHUNK_VALUES", 1)  # 64 samples per chunk: several chunks
    J, r = block.jacobian(theta), block.residual(theta)
    edges = np.array([0, 10, 10, 100, block.n_used])
    A, g, c = block.normal_equations(theta, edges)
    Ad, gd, cd = dense_normal_equations(J, r, block.n_used, edges)
    scale = np.abs(J.T @ J).max()
    np.testing.assert_allclose(A, Ad, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(g, gd, rtol=0, atol=1e-12 * np.abs(gd).max())
    np.testing.assert_allclose(c, cd, rtol=1e-12)
    G, info = block.scores(theta)
    rows = J.shape[0] // block.n_used
    Gd = np.einsum("krp,kr->kp", J.reshape(block.n_used, rows, -1),
                   r.reshape(block.n_used, rows))
    np.testing.assert_allclose(G, Gd, rtol=0, atol=1e-12 * np.abs(Gd).max())
    np.testing.assert_allclose(info, A.sum(axis=0), rtol=0, atol=1e-12 * scale)


def _fit(run, nominal, solver):
    data = align(run, orientation=nominal.is_rigid)
    plan = plan_for("kinematic", data, nominal)
    blocks = offline.build_blocks(plan, data, nominal)
    theta0 = offline.starting_point(plan, blocks, data, nominal)
    return offline.fit_nls(blocks, theta0, solver=solver)


@pytest.mark.parametrize("case", ["planar4_rigid", "thesis4_point_mass"])
def test_same_estimates_and_stds_as_minpack(case):
    """Both solvers reach the same minimum: estimates within 1e-4 of their std, stds within
    the rounding the information's conditioning allows."""
    if case == "planar4_rigid":
        truth = load_robot(ROBOTS / "planar4_rigid_actual.toml")
        nominal = load_robot(ROBOTS / "planar4_rigid_nominal.toml")
        run = synthetic_rigid_run(truth, duration=20.0, radius=0.4, rotation_deg=20, seed=2,
                                  noise=NOISE)
    else:
        from conftest import THESIS_4_ACTUAL, THESIS_4_INITIAL, make_robot

        truth = make_robot(THESIS_4_ACTUAL, tmin=50.0, offsets=[0.3, -0.2, 0.5, 0.1])
        nominal = make_robot(THESIS_4_INITIAL, tmin=50.0)
        run = synthetic_run(truth, duration=20.0, seed=2)
    lm, ne = _fit(run, nominal, "lm"), _fit(run, nominal, "normal")
    assert lm.success and ne.success
    std = np.sqrt(np.diag(lm.cov))
    assert np.max(np.abs(ne.theta - lm.theta) / std) < 1e-4
    s = np.sqrt(np.diag(lm.info))
    cond = np.linalg.cond(lm.info / np.outer(s, s))
    assert np.max(np.abs(np.sqrt(np.diag(ne.cov)) / std - 1)) < 1e-6 + 1e3 * cond * 2.2e-16
    np.testing.assert_allclose(ne.cost, lm.cost, rtol=1e-6)  # (noise re-estimated per pass)
    assert [b.n_used for b in ne.blocks] == [b.n_used for b in lm.blocks]


def test_rigid_fits_pick_the_normal_equations_and_point_masses_minpack():
    nominal = load_robot(ROBOTS / "planar4_rigid_nominal.toml")
    block, _ = _rigid_block(nominal, N=40)
    assert offline.pick_solver([block]) == "normal"
    from conftest import THESIS_4_INITIAL, make_robot

    pm = make_robot(THESIS_4_INITIAL, tmin=50.0)
    data = align(synthetic_run(pm, duration=5.0, seed=0))
    blocks = offline.build_blocks(plan_for("kinematic", data, pm), data, pm)
    assert offline.pick_solver(blocks) == "lm"


@pytest.mark.parametrize("latency", [True, False])
def test_residual_lag_from_the_chunks_equals_the_whole_jacobians(latency, monkeypatch):
    from cableid.identification.diagnose import residual_lag

    groups = ("anchors", "attachments", "offsets") + (("latency",) if latency else ())
    block, theta = _rigid_block(load_robot(ROBOTS / "planar4_rigid_nominal.toml"),
                                groups=groups)
    monkeypatch.setattr(rigid, "CHUNK_VALUES", 1)
    lag, std = residual_lag(block, theta)
    J = block.jacobian(theta)
    A = J if latency else np.column_stack([J, block.latency_column(theta)])
    k = block.layout.slice("latency").start if latency else A.shape[1] - 1
    N = A.T @ A
    cov = information_covariance(N)
    step = -cov @ (A.T @ block.residual(theta))
    # the chunks sum J^T J in another order: the solve amplifies that rounding by the scaled
    # condition number (about 4e8 here; measured differences 7e-9 to 5e-8 relative, by BLAS)
    d = np.sqrt(np.diag(N))
    rel = 10 * np.linalg.cond(N / np.outer(d, d)) * np.finfo(float).eps
    assert lag == pytest.approx(step[k], rel=rel, abs=1e-12)
    assert std == pytest.approx(np.sqrt(cov[k, k]), rel=rel)
