"""``cableid simulate``: targets outside the plant's workspace are refused; defaults that fit
the robot; ``--gains FILE.toml``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO, assert_clean_error, run_cli

from cableid.errors import ControllerError
from cableid.io.robotfile import load_robot
from cableid.simulation import simulate
from cableid.simulation.controllers import Gains, default_gains, gains_from_mapping
from cableid.simulation.core import thesis_setup

ROBOTS = REPO / "data" / "robots"
PLANT = ROBOTS / "thesis3_actual.toml"
MODEL = ROBOTS / "thesis3_initial.toml"
LAB = ROBOTS / "lab4_vertical_actual.toml"


def test_target_outside_workspace_is_an_error(tmp_path):
    out = tmp_path / "s.json"
    proc = run_cli("simulate", "--plant", PLANT, "--robot", MODEL, "--controller", "pda",
                   "--target", "100,100", "--duration", "1", "--summary", out)
    assert_clean_error(proc, "outside")
    assert "100, 100" in proc.stderr and "workspace" in proc.stderr and "e.g." in proc.stderr
    assert not out.exists()


def test_target_inside_workspace_no_warning(tmp_path):
    out = tmp_path / "s.json"
    proc = run_cli("simulate", "--plant", PLANT, "--robot", MODEL, "--controller", "pda",
                   "--target", "2,-3", "--duration", "1", "--summary", out)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr
    assert json.loads(out.read_text())["target_feasible"] is True


def test_thesis_robots_keep_the_thesis_defaults_others_fit_the_robot():
    thesis, lab = load_robot(PLANT), load_robot(LAB)
    assert thesis_setup(thesis) and thesis_setup(load_robot(ROBOTS / "thesis4_actual.toml"))
    assert not thesis_setup(lab)
    r = simulate(thesis, thesis, controller="pid", duration=0.01)
    assert r.gains == Gains() and r.p_des[-1].tolist() == [6.0, -10.0]
    r = simulate(lab, lab, controller="pid", duration=12.0)
    assert (r.gains.kp, r.gains.kv, r.gains.ki) == pytest.approx(
        (default_gains(lab.mass).kp, default_gains(lab.mass).kv, default_gains(lab.mass).ki))
    tgt = r.p_des[-1]
    assert 0.1 < np.linalg.norm(tgt) < 0.5  # a tenth of the 3 x 2 m frame from the origin
    assert np.linalg.norm(r.error[-1]) < 0.01  # exact model, default gains: it gets there


def test_gains_file_keys(tmp_path):
    base = default_gains(3.5)
    g = gains_from_mapping({"bandwidth": 4.0, "kv": 1.0}, base, 3.5)
    assert g.kp == pytest.approx(3.5 * 16.0) and g.kv == 1.0
    with pytest.raises(ControllerError, match="unknown gains key.*kpp"):
        gains_from_mapping({"kpp": 1.0}, base, 3.5)
    with pytest.raises(ControllerError, match="kp"):
        gains_from_mapping({"kp": "x"}, base, 3.5)
    f = tmp_path / "g.toml"
    f.write_text("[gains]\nkp = 40.0\nkv = 20.0\nki = 0.0\n")
    out = tmp_path / "s.json"
    proc = run_cli("simulate", "--plant", LAB, "--robot", LAB, "--controller", "pid",
                   "--duration", "2", "--gains", f, "--summary", out)
    assert proc.returncode == 0, proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("kq = 1\n")
    proc = run_cli("simulate", "--plant", LAB, "--robot", LAB, "--controller", "pid",
                   "--duration", "2", "--gains", bad, "--summary", tmp_path / "t.json")
    assert_clean_error(proc, "kq")
    assert not (tmp_path / "t.json").exists()
