"""``cableid simulate`` through the real CLI: outputs, log read back, every bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import THESIS_3_ACTUAL, THESIS_3_INITIAL, assert_clean_error, make_robot, run_cli

from cableid.io import read_run
from cableid.io.robotfile import load_robot, save_robot

KEYS = ("l2_error", "max_error_first_5s", "max_error_last_5s", "energy", "tension_min",
        "tension_max", "final_anchor_error")


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("sim")
    out = {"plant": d / "plant.toml", "model": d / "model.toml", "four": d / "four.toml",
           "space": d / "space.toml", "bad": d / "bad.toml", "dir": d}
    save_robot(make_robot(THESIS_3_ACTUAL, name="plant"), out["plant"])
    save_robot(make_robot(THESIS_3_INITIAL, name="model"), out["model"])
    save_robot(make_robot([[-15, -14], [17, -13], [12, 14], [-13, 16]], tmin=50.0), out["four"])
    save_robot(make_robot([[-5, -5, 0], [5, -5, 0], [0, 5, 0], [0, 0, 8]], name="s"),
               out["space"])
    text = out["plant"].read_text().replace("tension_min = 200.0", "tension_min = 3000.0", 1)
    out["bad"].write_text(text)
    return out


def test_simulate_writes_a_contract_log_and_summary(files):
    d = files["dir"]
    log, summ = d / "run.mcap", d / "summary.json"
    proc = run_cli("simulate", "--plant", files["plant"], "--robot", files["model"],
                   "--controller", "pda", "--duration", "12", "--output", log,
                   "--summary", summ, "--encoding", "json")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(summ.read_text())
    for k in KEYS:
        assert math.isfinite(s[k]), k
    assert s["max_error_first_5s"] == pytest.approx(math.hypot(6, 10))
    assert s["estimator"] == "rls"
    plant = load_robot(files["plant"])
    run = read_run(log, plant)
    assert run.cable_names == plant.cable_names
    assert run.pose.shape[1] == 2
    assert run.pose_t.size == pytest.approx(1201, abs=2)         # 100 Hz
    assert run.cable_t.size == pytest.approx(12001, abs=2)       # 1 kHz
    assert run.command is not None and run.tension is not None
    # the log starts at the origin and the tensions are the summary's
    assert np.linalg.norm(run.pose[0]) < 5e-3
    assert run.tension.min() == pytest.approx(s["tension_min"], abs=2.0)
    assert "pda/rls" in proc.stdout


def test_pid_ignores_the_estimator_and_target_is_used(files):
    summ = files["dir"] / "pid.json"
    proc = run_cli("simulate", "--plant", files["plant"], "--robot", files["plant"],
                   "--controller", "pid", "--estimator", "kalman", "--target", "2,-3",
                   "--duration", "30", "--summary", summ, "-q")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(summ.read_text())
    assert s["estimator"] == "none"
    assert s["target"] == [2.0, -3.0]
    assert s["max_error_first_5s"] == pytest.approx(math.hypot(2, 3))
    assert proc.stdout == ""


BAD = [
    (["--robot", "{dir}/missing.toml"], "not found"),
    (["--robot", "{bad}"], "tension_min"),
    (["--robot", "{four}"], "different cable names"),
    (["--robot", "{space}"], "different dimensions"),
    (["--controller", "lqr"], "unknown controller"),
    (["--estimator", "lms"], "unknown estimator"),
    (["--target", "6,x"], "target"),
    (["--target", "1,2,3"], "target"),
    (["--duration", "0"], "duration"),
    (["--duration", "-5"], "duration"),
]


@pytest.mark.parametrize("change,needle", BAD)
def test_bad_input_is_one_clean_line_and_writes_nothing(files, change, needle):
    d = files["dir"]
    log, summ = d / "bad.mcap", d / "bad.json"
    summ.write_text("old")  # an existing output is left as it was
    args = {"--plant": str(files["plant"]), "--robot": str(files["model"]),
            "--controller": "pda", "--duration": "2"}
    for k, v in zip(change[::2], change[1::2], strict=True):
        args[k] = v.format(**{k2: str(v2) for k2, v2 in files.items()})
    flat = [x for kv in args.items() for x in kv]
    proc = run_cli("simulate", *flat, "--output", log, "--summary", summ)
    assert_clean_error(proc, needle)
    assert not log.exists()
    assert summ.read_text() == "old"
    assert not list(d.glob(".bad*.part"))
