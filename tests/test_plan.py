"""``cableid plan``: a designed run inside the feasible workspace, better than random, and bad
input (one line, exit 2, nothing written)."""

from __future__ import annotations

import numpy as np
from conftest import assert_clean_error, run_cli

from cableid.identification.design import design_run
from cableid.io.robotfile import load_robot
from cableid.model.workspace import feasible_points

HP = "data/robots/hangprinter4_nominal.toml"


def test_design_is_feasible_and_beats_random():
    from dataclasses import replace

    robot = load_robot(HP)
    plain = replace(robot, cables=tuple(replace(c, spool=None, prior=None) for c in robot.cables))
    d = design_run(plain, 30, candidates=600)
    assert d.poses.shape == (30, 3)
    assert np.all(feasible_points(plain, d.poses))
    est = d.std > 0
    assert np.all(np.isfinite(d.std)) and est.sum() == 16
    assert d.gain() > 1.3


def test_cli_plan_writes_poses_std_and_plot(tmp_path):
    out = tmp_path / "run.csv"
    proc = run_cli("plan", HP, "--output", out, "--poses", "25", "--plot", tmp_path / "p.png")
    assert proc.returncode == 0, proc.stderr
    rows = out.read_text().splitlines()
    assert rows[0] == "pose,x,y,z" and len(rows) == 26
    std = (tmp_path / "run_std.csv").read_text().splitlines()
    assert std[0] == "parameter,std_m,random_std_m" and len(std) == 25
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_plan_bad_input(tmp_path):
    out = tmp_path / "run.csv"
    assert_clean_error(run_cli("plan", tmp_path / "nope.toml", "--output", out), "nope.toml")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--mode", "camera"), "--mode")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--poses", "0"), "poses")
    assert_clean_error(run_cli("plan", HP, "--output", out, "--log", tmp_path / "x.mcap"),
                       "x.mcap")
    assert not out.exists()
