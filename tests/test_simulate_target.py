"""``cableid simulate --target`` outside the plant's workspace: warned about, still simulated."""

from __future__ import annotations

import json

from conftest import REPO, run_cli

PLANT = REPO / "data" / "robots" / "thesis3_actual.toml"
MODEL = REPO / "data" / "robots" / "thesis3_initial.toml"


def test_target_outside_workspace_warns(tmp_path):
    out = tmp_path / "s.json"
    proc = run_cli("simulate", "--plant", PLANT, "--robot", MODEL, "--controller", "pda",
                   "--target", "100,100", "--duration", "1", "--summary", out)
    assert proc.returncode == 0, proc.stderr
    warn = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 1 and "100, 100" in warn[0] and "workspace" in warn[0]
    s = json.loads(out.read_text())
    assert s["target_feasible"] is False
    assert s["max_error_first_5s"] > 100  # it did not get there


def test_target_inside_workspace_no_warning(tmp_path):
    out = tmp_path / "s.json"
    proc = run_cli("simulate", "--plant", PLANT, "--robot", MODEL, "--controller", "pda",
                   "--target", "2,-3", "--duration", "1", "--summary", out)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr
    assert json.loads(out.read_text())["target_feasible"] is True
