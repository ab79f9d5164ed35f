"""``cableid plan``: a designed run inside the feasible workspace, better than random runs
uniform in the workspace, the exchange no worse than the greedy start, boundary candidates on
the boundary, a feasible trajectory, the std after more poses for an existing log, and bad
input (one line, exit 2, nothing written)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from conftest import assert_clean_error, run_cli
from selfcal_helpers import write_cable_log

from cableid.identification.design import (
    boundary_poses,
    design_run,
    design_trajectory,
    greedy,
    random_poses,
    select,
)
from cableid.io.robotfile import load_robot, save_robot
from cableid.model.cable_model import cable_model_lengths, length_to_encoder
from cableid.model.workspace import feasible_points

HP = "data/robots/hangprinter4_nominal.toml"


def plain_hp():
    robot = load_robot(HP)
    return replace(robot, cables=tuple(replace(c, spool=None, prior=None) for c in robot.cables))


def test_design_is_feasible_and_beats_uniform_random():
    plain = plain_hp()
    d = design_run(plain, 30, candidates=600, starts=0)
    assert d.poses.shape == (30, 3)
    assert np.all(feasible_points(plain, d.poses))
    assert np.unique(d.poses, axis=0).shape[0] == 30
    est = d.std > 0
    assert np.all(np.isfinite(d.std)) and est.sum() == 16
    # the benchmark measures 2.56x with 2000 candidates; fewer here
    assert d.gain() > 1.8
    a = design_run(plain, 30, candidates=600, criterion="A", starts=0)
    assert np.all(feasible_points(plain, a.poses)) and a.gain() > 1.8
    # the A design has the smaller sum of relative variances, the D design the larger log det
    rel = (a.std[est] / a.random_std[est]) ** 2
    rel_d = (d.std[est] / d.random_std[est]) ** 2
    assert rel.sum() <= rel_d.sum() * 1.05


def test_exchange_never_worse_than_greedy_and_finds_the_d_optimum():
    """Rank-one informations ``x x^T`` of a linear model: the exchange's log det is no smaller
    than the greedy's, and for a line fit (x = [1, s], s in [-1, 1]) the D-optimal design of
    2m points puts m at each end."""
    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 4))
    M = np.einsum("ka,kb->kab", X, X)
    A0 = 1e-6 * np.eye(4)
    g = greedy(M, A0, 8)
    e = select(M, A0, 8, starts=2)
    assert np.linalg.slogdet(A0 + M[e].sum(0))[1] >= np.linalg.slogdet(A0 + M[g].sum(0))[1] - 1e-9
    s = np.linspace(-1, 1, 41)
    X = np.stack([np.ones_like(s), s], axis=1)
    M = np.einsum("ka,kb->kab", X, X)
    idx = select(M, 1e-9 * np.eye(2), 2, starts=0)
    assert sorted(np.abs(s[idx]).round(9).tolist()) == [1.0, 1.0]
    assert sorted(s[idx].tolist()) == [-1.0, 1.0]


def test_boundary_candidates_lie_on_the_boundary():
    plain = plain_hp()
    inner = random_poses(plain, 200, seed=1)
    assert np.all(feasible_points(plain, inner))
    lo, hi = plain.anchors.min(axis=0), plain.anchors.max(axis=0)
    assert np.all((inner >= lo) & (inner <= hi))
    B = boundary_poses(plain, 60, inner, seed=2, margin=0.02)
    assert B.shape[0] >= 50 and np.all(feasible_points(plain, B))
    c = inner[int(np.argmin(np.linalg.norm(inner - inner.mean(axis=0), axis=1)))]
    out = c + (B - c) * 1.06  # 2 % inside, so 6 % further out is past the boundary or the box
    past = ~feasible_points(plain, out) | np.any((out < lo - 1e-9) | (out > hi + 1e-9), axis=1)
    assert past.mean() > 0.9


def test_trajectory_is_feasible_passes_the_poses_and_is_smooth():
    plain = plain_hp()
    d = design_run(plain, 12, candidates=300, starts=0)
    tr = design_trajectory(plain, d, speed=0.2, rate=50.0)
    assert np.all(feasible_points(plain, tr.p[::5]))
    for w in d.poses:  # every designed pose is a sample
        assert np.min(np.linalg.norm(tr.p - w, axis=1)) < 1e-12
    v = np.linalg.norm(np.diff(tr.p, axis=0), axis=1) * 50.0
    assert v.max() <= 0.2 * 1.001
    assert np.allclose(np.diff(tr.t), 1 / 50.0)
    est = d.std > 0
    # many more readings than the rest poses: smaller std everywhere
    assert np.all(tr.std[est] < d.std[est])


def test_more_poses_for_an_existing_log_lower_the_std(tmp_path):
    plain = plain_hp()
    P = random_poses(plain, 25, seed=5)
    L = cable_model_lengths(plain, P)
    rng = np.random.default_rng(0)
    pos = length_to_encoder(plain, L) + rng.normal(0, 1e-4, L.shape)
    log = write_cable_log(tmp_path / "log.mcap", np.arange(25) * 2.0, plain.cable_names, pos)
    rob = tmp_path / "plain.toml"
    save_robot(plain, rob)
    out = tmp_path / "more.csv"
    proc = run_cli("plan", rob, "--output", out, "--poses", "20", "--candidates", "300", "--log",
                   log)
    assert proc.returncode == 0, proc.stderr
    rows = (tmp_path / "more_std.csv").read_text().splitlines()
    assert rows[0] == "parameter,std_m,random_std_m,log_std_m"
    vals = np.array([[float(v) for v in r.split(",")[1:]] for r in rows[1:]])
    est = vals[:, 0] > 0
    assert np.all(vals[est, 0] < vals[est, 2])  # after 20 more < the log alone
    assert "the log alone" in proc.stdout


def test_cli_plan_writes_poses_std_and_plot(tmp_path):
    out = tmp_path / "run.csv"
    proc = run_cli("plan", HP, "--output", out, "--poses", "25", "--candidates", "300",
                   "--plot", tmp_path / "p.png")
    assert proc.returncode == 0, proc.stderr
    rows = out.read_text().splitlines()
    assert rows[0] == "pose,x,y,z" and len(rows) == 26
    std = (tmp_path / "run_std.csv").read_text().splitlines()
    assert std[0] == "parameter,std_m,random_std_m" and len(std) == 25
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_plan_trajectory(tmp_path):
    out = tmp_path / "traj.csv"
    proc = run_cli("plan", HP, "--output", out, "--poses", "10", "--candidates", "200",
                   "--trajectory", "--rate", "20", "--speed", "0.3", "--criterion", "A",
                   "--plot", tmp_path / "t.png")
    assert proc.returncode == 0, proc.stderr
    rows = out.read_text().splitlines()
    assert rows[0] == "t,x,y,z" and len(rows) > 11
    t = np.array([float(r.split(",")[0]) for r in rows[1:]])
    assert t[0] == 0.0 and np.allclose(np.diff(t), 0.05, atol=2e-6)
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_plan_bad_input(tmp_path):
    out = tmp_path / "run.csv"
    assert_clean_error(run_cli("plan", tmp_path / "nope.toml", "--output", out), "nope.toml")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--mode", "camera"), "--mode")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--criterion", "E"), "--criterion")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--poses", "0"), "poses")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--noise", "-1"), "noise")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--candidates", "0"),
                       "--candidates")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--samples-per-pose", "0"),
                       "samples")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--trajectory", "--speed", "0"),
                       "--speed")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--trajectory", "--rate", "nan"),
                       "--rate")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--log", tmp_path / "x.mcap"),
                       "x.mcap")
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello\n")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--log", bad, "--candidates", "50",
                               "--poses", "5"), "bad.mcap", "not an mcap")
    assert not out.exists() and not (tmp_path / "run_std.csv").exists()


def test_design_for_a_rigid_platform_uses_level_poses():
    """A rigid platform's candidates are level positions (its attachments known): the design
    runs, stays feasible as a point mass and beats random runs."""
    robot = load_robot("data/robots/planar4_rigid_nominal.toml")
    d = design_run(robot, 20, candidates=300, starts=0)
    assert np.all(feasible_points(robot, d.poses))
    assert np.all(np.isfinite(d.std)) and d.gain() > 1.5
