"""``cableid batch`` as a subprocess: exit codes, gate messages, bad input (CONTRACT.md)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from conftest import assert_clean_error, run_cli

TESTS = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _toys_importable(monkeypatch):
    """The toy steps (``pipeline_toys:...``) importable in the subprocess and its workers."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])]))

TOY = """
name = "cli-toy"
seed = 1
[[inputs]]
name = "a"
params = {{ count = 2, noise = 0.1, fail_runs = {fail} }}
[[steps]]
step = "pipeline_toys:toy_data"
[[steps]]
step = "pipeline_toys:toy_fail"
[[steps]]
step = "pipeline_toys:toy_fit"
[[gates]]
name = "slope known"
metric = "slope_std"
max = {std_max}
"""


def toy(tmp_path: Path, *, std_max: float = 0.05, fail: str = "[]") -> Path:
    path = tmp_path / "toy.toml"
    path.write_text(TOY.format(std_max=std_max, fail=fail))
    return path


def test_batch_passes_with_exit_0_and_reports(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("batch", toy(tmp_path), "--out", out, "--executor", "serial", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "report:" in proc.stdout and str(out / "report.md") in proc.stdout
    data = json.loads((out / "batch.json").read_text())
    assert data["passed"] is True and data["n_runs"] == 2
    assert proc.stderr == ""


def test_batch_exits_1_naming_the_run_and_the_gate(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("batch", toy(tmp_path, std_max=0.001), "--out", out, "--quiet",
                   "--executor", "serial")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2
    assert "run a/00" in lines[0] and "gate 'slope known' failed" in lines[0]
    assert "run a/01" in lines[1] and "slope_std" in lines[1]
    assert "Traceback" not in proc.stderr
    assert json.loads((out / "batch.json").read_text())["passed"] is False


def test_batch_reports_a_crashed_run_and_finishes_the_others(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("batch", toy(tmp_path, fail='["a/01"]'), "--out", out, "--quiet",
                   "--workers", "2")
    assert proc.returncode == 1
    assert "run a/01: failed in step 'pipeline_toys:toy_fail'" in proc.stderr
    runs = json.loads((out / "batch.json").read_text())["runs"]
    assert [r["status"] for r in runs] == ["ok", "error"]
    assert runs[0]["metrics"]["slope_std"] > 0


@pytest.mark.parametrize(
    ("setup", "args", "needles"),
    [
        ("missing", [], ["pipeline file not found"]),
        ("not_toml", [], ["not a valid TOML pipeline file"]),
        ("no_match", [], ["no log matches", "nowhere/*.mcap"]),
        ("bad_robot", [], ["robot", "mass must be positive"]),
        ("toy", ["--executor", "threads"], ["unknown executor 'threads'"]),
        ("toy", ["--scheduler", "tcp://127.0.0.1:1"], ["--scheduler needs --executor dask"]),
        ("toy", ["--workers", "0"], ["--workers must be at least 1"]),
        ("unknown_step", [], ["unknown step 'calibrate'"]),
        ("out_is_file", [], ["is not a directory"]),
    ],
)
def test_bad_input_is_one_clean_line_and_writes_nothing(tmp_path, robot3, setup, args, needles):
    from cableid.io.robotfile import robot_to_dict

    path = tmp_path / "p.toml"
    if setup == "toy":
        path = toy(tmp_path)
    elif setup == "not_toml":
        path.write_bytes(b"\x89MCAP0\r\n not [[ toml")
    elif setup == "no_match":
        (tmp_path / "r.toml").write_text("")
        import tomli_w

        (tmp_path / "r.toml").write_text(tomli_w.dumps(robot_to_dict(robot3)))
        path.write_text("[[inputs]]\nname='a'\nrobot='r.toml'\nlogs='nowhere/*.mcap'\n"
                        "[[steps]]\nstep='identify'\n")
    elif setup == "bad_robot":
        import tomli_w

        bad = robot_to_dict(robot3)
        bad["mass"] = -5.0
        (tmp_path / "r.toml").write_text(tomli_w.dumps(bad))
        path.write_text("[[inputs]]\nname='a'\nrobot='r.toml'\nparams={}\n"
                        "[[steps]]\nstep='pipeline_toys:toy_data'\n")
    elif setup == "unknown_step":
        path.write_text("[[inputs]]\nname='a'\n[[steps]]\nstep='calibrate'\n")
    out = tmp_path / "out"
    if setup == "out_is_file":
        path = toy(tmp_path)
        out.write_text("keep me")
    proc = run_cli("batch", path, "--out", out, "--quiet", *args)
    assert_clean_error(proc, *needles)
    assert proc.returncode == 2
    if setup == "out_is_file":
        assert out.read_text() == "keep me"   # left as it was
    else:
        assert not out.exists()


def test_unreachable_dask_scheduler_is_a_clean_error(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("batch", toy(tmp_path), "--out", out, "--quiet", "--executor", "dask",
                   "--scheduler", "tcp://127.0.0.1:9")
    assert_clean_error(proc, "cannot connect to the Dask scheduler")


def test_batch_through_typer_cli_runner(tmp_path):
    """The thin command in-process: the exit code is the pipeline's, the report is written."""
    from typer.testing import CliRunner

    from cableid.cli import app

    runner = CliRunner()
    out = tmp_path / "out"
    res = runner.invoke(app, ["batch", str(toy(tmp_path, std_max=0.001)), "--out", str(out),
                              "--executor", "serial", "--quiet"])
    assert res.exit_code == 1
    assert "report:" in res.stdout
    assert json.loads((out / "batch.json").read_text())["passed"] is False
    res = runner.invoke(app, ["batch", str(toy(tmp_path)), "--out", str(out),
                              "--executor", "serial", "--quiet"])
    assert res.exit_code == 0, res.output


def test_batch_timings_flag_prints_where_the_time_went(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("batch", toy(tmp_path), "--out", out, "--executor", "process",
                   "--workers", "2", "--quiet", "--timings")
    assert proc.returncode == 0, proc.stderr
    assert "cli-toy (process):" in proc.stderr
    for part in ("prepare", "worker-s: tasks", "before first task", "tail", "start-up:",
                 "worker CPU before it"):
        assert part in proc.stderr
    assert "Traceback" not in proc.stderr
