"""Batch pipeline framework: spec parsing, gates, executors, error isolation, reports.

These tests use the small toy steps of ``tests/pipeline_toys.py`` (a seeded straight-line fit
and steps that fail on request), named with the ``module:function`` step syntax, so they check
the framework itself quickly; the science steps are tested in ``test_pipeline_real.py``.
"""

from __future__ import annotations

import json
import math
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cableid.errors import InputFileNotFoundError, PipelineError
from cableid.pipeline import (
    STEPS,
    evaluate_gates,
    expand_runs,
    load_pipeline,
    make_executor,
    run_batch,
    run_task,
)
from cableid.pipeline.gates import check_value
from cableid.pipeline.results import RunResult
from cableid.pipeline.spec import GateSpec, run_seed, slugify

TESTS = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _toys_importable(monkeypatch):
    """Worker processes import the toy steps too (spawned pool and Dask workers)."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])]))

TOY = """
name = "toy"
seed = 3

[[inputs]]
name = "a"
params = {{ count = 3, slope = 2.0, noise = 0.1 }}

[[inputs]]
name = "b"
params = {{ count = 2, slope = 5.0, noise = 0.1, fail_runs = {fail_runs}, exit_runs = {exit_runs} }}

[[steps]]
step = "pipeline_toys:toy_data"
[[steps]]
step = "pipeline_toys:toy_fail"
[[steps]]
step = "pipeline_toys:toy_exit"
[[steps]]
step = "pipeline_toys:toy_fit"
plot = {plot}

[[gates]]
name = "slope known"
metric = "slope_std"
max = {std_max}

[[gates]]
name = "steep"
metric = "slope"
min = 4.5
inputs = ["b"]
"""


def write_toy(tmp_path: Path, *, fail_runs=(), exit_runs=(), std_max=0.05,
              plot=False) -> Path:
    path = tmp_path / "toy.toml"
    path.write_text(TOY.format(fail_runs=json.dumps(list(fail_runs)),
                               exit_runs=json.dumps(list(exit_runs)), std_max=std_max,
                               plot=str(plot).lower()))
    return path


# -- spec -----------------------------------------------------------------------------------
def test_spec_expands_runs_with_names_seeds_and_dirs(tmp_path):
    spec = load_pipeline(write_toy(tmp_path))
    assert spec.name == "toy" and spec.seed == 3
    assert [s.step for s in spec.steps] == [f"pipeline_toys:toy_{s}" for s in
                                            ("data", "fail", "exit", "fit")]
    assert spec.steps[3].params == {"plot": False}
    tasks = expand_runs(spec, tmp_path / "out")
    assert [t.name for t in tasks] == ["a/00", "a/01", "a/02", "b/00", "b/01"]
    assert [t.index for t in tasks] == list(range(5))
    assert tasks[3].out_dir == tmp_path / "out" / "runs" / "b__00"
    assert len({t.seed for t in tasks}) == 5
    # the seed is a function of (pipeline seed, run name) only
    assert tasks[1].seed == run_seed(3, "a/01")
    assert run_seed(3, "a/01") != run_seed(4, "a/01")


def test_slugify_is_filesystem_safe():
    assert slugify("thesis3/run 01") == "thesis3__run_01"
    assert slugify("lab4/x.y-z") == "lab4__x.y-z"


def test_logs_globs_resolve_relative_to_the_pipeline_file(tmp_path, robot3):
    from cableid.io.robotfile import save_robot

    (tmp_path / "logs" / "sub").mkdir(parents=True)
    for name in ("r1.mcap", "r2.mcap", "sub/r3.mcap", "notes.txt"):
        (tmp_path / "logs" / name).write_bytes(b"x")
    save_robot(robot3, tmp_path / "nominal.toml")
    (tmp_path / "p").mkdir()
    pipe = tmp_path / "p" / "logs.toml"
    pipe.write_text(textwrap.dedent("""
        [[inputs]]
        name = "t3"
        robot = "../nominal.toml"
        logs = ["../logs", "../logs/**/*.mcap"]
        [[steps]]
        step = "identify"
    """))
    spec = load_pipeline(pipe)
    assert spec.name == "logs"
    logs = [p.relative_to(tmp_path).as_posix() for p in spec.inputs[0].logs]
    assert logs == ["logs/r1.mcap", "logs/r2.mcap", "logs/sub/r3.mcap"]
    assert spec.inputs[0].robot == (tmp_path / "nominal.toml").resolve()
    names = [t.name for t in expand_runs(spec, tmp_path / "out")]
    assert names == ["t3/r1", "t3/r2", "t3/r3"]


FIT = "[[steps]]\nstep='pipeline_toys:toy_fit'\n"
A = "[[inputs]]\nname='a'\n"
BAD_SPECS = [
    (FIT, "inputs"),
    (A, "steps"),
    (A + "[[steps]]\nstep='nope'\n", "unknown step 'nope'"),
    (A + "[[steps]]\nstep='no.such.module:f'\n", "cannot be imported"),
    ("colour='red'\n" + A + FIT, "unknown key 'colour'"),
    (A + A + FIT, "duplicate"),
    ("[[inputs]]\nname='a b'\n" + FIT, "name"),
    (A + FIT + "[[gates]]\nmetric='x'\n", "needs 'min' and/or 'max'"),
    (A + FIT + "[[gates]]\nmetric='x'\nmin=2\nmax=1\n", "min (2) is greater than max (1)"),
    (A + FIT + "[[gates]]\nmetric='x'\nmax=1\ninputs=['zz']\n", "unknown input 'zz'"),
    (A + "logs='nowhere/*.mcap'\nrobot='r.toml'\n" + FIT, "robot file not found"),
    ("[[inputs]]\nname='a'\nparams={count=0}\n" + FIT, "positive integer"),
    (A + FIT + "[outputs]\nplots='yes'\n", "outputs.plots"),
    ("seed=-1\n" + A + FIT, "seed"),
]


@pytest.mark.parametrize(("text", "needle"), BAD_SPECS)
def test_bad_pipeline_files_raise_naming_the_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PipelineError) as info:
        load_pipeline(path)
    assert needle in str(info.value)
    assert str(path) in str(info.value)


def test_glob_matching_nothing_and_invalid_robot_are_errors(tmp_path, robot3):
    from cableid.io.robotfile import save_robot

    save_robot(robot3, tmp_path / "nominal.toml")
    (tmp_path / "broken.toml").write_text("name = 'x'\ndimension = 2\nmass = -1.0\n")
    p = tmp_path / "p.toml"
    p.write_text("[[inputs]]\nname='a'\nrobot='nominal.toml'\nlogs='none/*.mcap'\n"
                 "[[steps]]\nstep='identify'\n")
    with pytest.raises(PipelineError, match=r"no log matches 'none/\*\.mcap'"):
        load_pipeline(p)
    p.write_text("[[inputs]]\nname='a'\nrobot='broken.toml'\nparams={}\n"
                 "[[steps]]\nstep='pipeline_toys:toy_fit'\n")
    with pytest.raises(PipelineError, match="missing key 'gravity'"):
        load_pipeline(p)


def test_missing_and_non_toml_pipeline_files(tmp_path):
    with pytest.raises(InputFileNotFoundError, match="pipeline file not found"):
        load_pipeline(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\x89PNG not toml [[[")
    with pytest.raises(PipelineError, match="not a valid TOML pipeline file"):
        load_pipeline(bad)


# -- gates ----------------------------------------------------------------------------------
finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(finite, st.one_of(st.none(), finite), st.one_of(st.none(), finite))
def test_check_value_is_the_closed_interval(v, lo, hi):
    expected = (lo is None or v >= lo) and (hi is None or v <= hi)
    assert check_value(v, lo, hi) is expected


def test_check_value_rejects_nan():
    assert not check_value(math.nan, None, 1.0)
    assert not check_value(math.nan, None, None)


def _result(name, inp, metrics, status="ok"):
    return RunResult(name=name, input=inp, index=0, seed=0, status=status,
                     error=None if status == "ok" else "SimulationError: boom",
                     failed_step=None if status == "ok" else "simulate", metrics=metrics)


def test_gates_pass_fail_not_applicable_and_typos():
    runs = [_result("a/0", "a", {"x": 1.0, "f": 3.0}), _result("a/1", "a", {"x": 2.5}),
            _result("b/0", "b", {"x": 0.1}), _result("b/1", "b", {}, status="error")]
    gates = [GateSpec("x small", "x", max=2.0), GateSpec("friction", "f", max=5.0),
             GateSpec("typo", "xx", max=1.0, inputs=("b",))]
    out = {(g.run, g.gate): g for g in evaluate_gates(runs, gates)}
    assert out[("a/0", "x small")].status == "pass"
    fail = out[("a/1", "x small")]
    assert fail.status == "fail" and fail.value == 2.5
    assert "run a/1" in fail.message and "'x small'" in fail.message and "2.5" in fail.message
    assert out[("a/1", "friction")].status == "n/a"  # produced by another run: not applicable
    assert out[("b/0", "typo")].status == "fail"      # produced by no run: a typo
    assert "no run produces metric 'xx'" in out[("b/0", "typo")].message
    assert ("a/0", "typo") not in out                  # gate restricted to input b
    assert out[("b/1", "completed")].status == "fail"
    assert "failed in step 'simulate'" in out[("b/1", "completed")].message
    assert ("b/1", "x small") not in out


# -- executors, results, isolation ----------------------------------------------------------
def test_toy_fit_recovers_the_line_with_the_closed_form_std(tmp_path):
    spec = load_pipeline(write_toy(tmp_path))
    task = expand_runs(spec, tmp_path / "out")[3]   # b/00: slope 5, noise 0.1, n 200
    res = run_task(task)
    assert res.ok, res.error
    # closed form: std(slope) = sigma / sqrt(sum (x - mean x)^2), x = linspace(0, 1, 200)
    x = np.linspace(0, 1, 200)
    std = 0.1 / math.sqrt(np.sum((x - x.mean()) ** 2))
    assert res.metrics["slope_std"] == pytest.approx(std, rel=0.15)
    assert abs(res.metrics["slope"] - 5.0) < 4 * std
    assert res.metrics["residual_rms"] == pytest.approx(0.1, rel=0.15)
    # a run is a pure function of its task
    assert run_task(task).metrics == res.metrics


def test_unknown_executor_and_bad_options():
    with pytest.raises(PipelineError, match="unknown executor 'threads'"):
        make_executor("threads")
    with pytest.raises(PipelineError, match="--scheduler needs --executor dask"):
        make_executor("process", scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(PipelineError, match="at least 1"):
        make_executor("process", workers=0)


def test_executors_give_identical_results_and_isolate_a_failing_run(tmp_path):
    """serial, process pool and a real Dask LocalCluster: same metrics, same failures."""
    path = write_toy(tmp_path, fail_runs=["b/01"])
    batches = {ex: run_batch(path, tmp_path / ex, executor=ex, workers=2)
               for ex in ("serial", "process", "dask")}
    ref = batches["serial"]
    assert [r.name for r in ref.runs] == ["a/00", "a/01", "a/02", "b/00", "b/01"]
    assert [r.status for r in ref.runs] == ["ok", "ok", "ok", "ok", "error"]
    assert "toy failure requested" in ref.run("b/01").error
    assert ref.run("b/01").failed_step == "pipeline_toys:toy_fail"
    assert not ref.passed
    assert [(g.run, g.gate) for g in ref.failures] == [("b/01", "completed")]
    for name, batch in batches.items():
        assert batch.executor == name
        assert [r.name for r in batch.runs] == [r.name for r in ref.runs]
        for a, b in zip(ref.runs, batch.runs, strict=True):
            assert (a.status, a.error, a.seed) == (b.status, b.error, b.seed)
            assert a.metrics == b.metrics       # bit-identical, whichever executor
        assert [g.to_dict() for g in batch.gates] == [g.to_dict() for g in ref.gates]


def test_a_worker_that_dies_is_reported_and_the_others_complete(tmp_path):
    path = write_toy(tmp_path, exit_runs=["b/00"])
    batch = run_batch(path, tmp_path / "out", executor="process", workers=2)
    status = {r.name: r.status for r in batch.runs}
    assert status == {"a/00": "ok", "a/01": "ok", "a/02": "ok", "b/00": "error", "b/01": "ok"}
    assert "worker process died" in batch.run("b/00").error
    ref = run_task(expand_runs(load_pipeline(path), tmp_path / "x")[4])
    assert batch.run("b/01").metrics == ref.metrics


def test_an_unexpected_exception_is_reported_with_its_location(tmp_path):
    path = tmp_path / "raise.toml"
    path.write_text("[[inputs]]\nname='a'\nparams={count=2, fail_runs=['a/00']}\n"
                    "[[steps]]\nstep='pipeline_toys:toy_data'\n[[steps]]\nstep='pipeline_toys:toy_raise'\n"
                    "[[steps]]\nstep='pipeline_toys:toy_fit'\n")
    batch = run_batch(path, tmp_path / "out", executor="serial")
    bad, good = batch.runs
    assert bad.status == "error" and bad.failed_step == "pipeline_toys:toy_raise"
    assert bad.error.startswith("ZeroDivisionError") and "pipeline_toys.py:" in bad.error
    assert good.ok and "slope" in good.metrics


def test_a_failing_gate_fails_the_batch(tmp_path):
    batch = run_batch(write_toy(tmp_path, std_max=0.01), tmp_path / "out", executor="serial")
    assert all(r.ok for r in batch.runs)
    assert not batch.passed
    failed = {(g.run, g.gate) for g in batch.failures}
    assert failed == {(f"{i}", "slope known") for i in
                      ("a/00", "a/01", "a/02", "b/00", "b/01")}
    ok = run_batch(write_toy(tmp_path, std_max=0.05), tmp_path / "out2", executor="serial")
    assert ok.passed and ok.failures == ()


def test_a_batch_without_output_directory_writes_and_prints_nothing(tmp_path, monkeypatch,
                                                                   capfd):
    """No ``out``: the results in memory only (no reports, plots, artifacts), the same
    metrics as with an output directory, nothing on stdout or stderr."""
    path = write_toy(tmp_path, fail_runs=["b/01"], plot=True)
    spec = load_pipeline(path)
    monkeypatch.chdir(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    batch = run_batch(spec, executor="serial")    # a loaded spec works as well as a path
    assert sorted(tmp_path.rglob("*")) == before
    assert capfd.readouterr() == ("", "")
    assert batch.out is None and batch.reports == {}
    assert [r.status for r in batch.runs] == ["ok"] * 4 + ["error"]
    assert all(r.artifacts == {} for r in batch.runs)
    assert batch.to_dict()["reports"] == {}
    written = run_batch(path, tmp_path / "out", executor="serial")
    assert [r.metrics for r in batch.runs] == [r.metrics for r in written.runs]
    assert [g.to_dict() for g in batch.gates] == [g.to_dict() for g in written.gates]
    assert written.runs[0].artifacts == {"residuals": "runs/a__00/residuals.png"}


def test_the_registry_holds_the_science_steps_only():
    """Test steps are not production steps: they come in through ``module:function``."""
    assert sorted(STEPS) == ["identify", "simulate", "validate"]
    with pytest.raises(TypeError):
        STEPS["toy"] = print  # type: ignore[index]
    import pipeline_toys

    from cableid.pipeline import resolve_step

    assert resolve_step("pipeline_toys:toy_fit") is pipeline_toys.toy_fit
    with pytest.raises(PipelineError, match="is not a function"):
        resolve_step("pipeline_toys:os")


# -- reports --------------------------------------------------------------------------------
def test_reports_json_markdown_html_png(tmp_path):
    batch = run_batch(write_toy(tmp_path, fail_runs=["b/01"], plot=True), tmp_path / "out",
                      executor="serial")
    out = tmp_path / "out"
    data = json.loads((out / "batch.json").read_text())
    assert data["name"] == "toy" and data["passed"] is False
    assert data["n_runs"] == 5 and data["n_failed_runs"] == 1
    assert [r["name"] for r in data["runs"]] == [r.name for r in batch.runs]
    assert data["runs"][0]["metrics"] == pytest.approx(dict(batch.runs[0].metrics))
    assert data["failures"][0]["run"] == "b/01"
    assert data["reports"]["markdown"] == "report.md"
    md = (out / "report.md").read_text()
    assert "# cableid batch `toy`: FAILED" in md
    for r in batch.runs:
        assert f"| {r.name} |" in md
    assert "| b/01 | error in pipeline_toys:toy_fail |" in md
    assert "slope_std" in md   # gated metrics get a column
    html = (out / "report.html").read_text()
    assert html.startswith("<!doctype html>") and "b/01" in html and "FAILED" in html
    png = out / "runs" / "a__00" / "residuals.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "![Identification residuals](runs/a__00/residuals.png)" in md
    run_md = (out / "runs" / "a__00" / "report.md").read_text()
    assert "![Identification residuals](residuals.png)" in run_md
    run_html = (out / "runs" / "a__00" / "report.html").read_text()
    assert "src='residuals.png'" in run_html and "slope known" in run_html
    one = batch.runs[0].to_pandas()
    assert one.loc["slope", "a/00"] == batch.runs[0].metrics["slope"]
    frame = batch.to_pandas()
    assert list(frame.index) == [r.name for r in batch.runs]
    assert frame.loc["b/01", "status"] == "error"
    assert frame.loc["a/00", "slope"] == batch.runs[0].metrics["slope"]


# -- throughput: timings, start order, the workers kept for the report --------------------
def test_timings_account_for_every_worker_second(tmp_path):
    """Diagnostics only (no timing thresholds): every run has a worker timing, and the
    worker-seconds split exactly into tasks and the four overheads."""
    batch = run_batch(write_toy(tmp_path), tmp_path / "out", executor="process", workers=2)
    t = batch.timings
    for phase in ("prepare", "execute", "report", "close"):
        assert t[f"{phase}.wall"] >= 0 and f"{phase}.cpu" in t
    timings = [r.timing for r in batch.runs]
    assert all(tt is not None and tt.end >= tt.start and tt.cpu >= 0 for tt in timings)
    assert t["executor.n_workers_used"] == len({tt.worker for tt in timings}) <= 2
    assert t["executor.task_wall"] == pytest.approx(sum(tt.end - tt.start for tt in timings))
    k = t["executor.n_workers_used"]
    parts = sum(t[f"executor.{p}"] for p in ("task_wall", "idle_before_first", "gaps",
                                              "tail_idle", "idle_after_last"))
    assert math.isclose(k * t["executor.wall"], parts, rel_tol=1e-9, abs_tol=1e-9)
    data = json.loads((tmp_path / "out" / "batch.json").read_text())
    assert "timings" not in data and "timing" not in data["runs"][0]


def test_runs_start_longest_first_and_report_in_pipeline_order(tmp_path, robot3):
    from cableid.pipeline.schedule import expected_cost, longest_first

    robot = tmp_path / "robot.toml"
    from cableid.io.robotfile import save_robot

    save_robot(robot3, robot)
    path = tmp_path / "p.toml"
    path.write_text(textwrap.dedent(f"""
        [[inputs]]
        name = "short"
        robot = "{robot}"
        truth = "{robot}"
        simulate = {{ count = 2, duration = 10.0 }}
        [[inputs]]
        name = "long"
        robot = "{robot}"
        truth = "{robot}"
        simulate = {{ count = 2, duration = 30.0 }}
        [[steps]]
        step = "simulate"
        [[steps]]
        step = "identify"
        [[steps]]
        step = "validate"
        duration = 5.0
    """))
    tasks = expand_runs(load_pipeline(path), tmp_path / "out")
    assert [t.name for t in tasks] == ["short/00", "short/01", "long/00", "long/01"]
    assert expected_cost(tasks[2]) > expected_cost(tasks[0]) > 0
    assert longest_first(tasks) == [2, 3, 0, 1]
    toy = expand_runs(load_pipeline(write_toy(tmp_path)), tmp_path / "toy")
    assert longest_first(toy) == list(range(len(toy)))   # no estimate: pipeline order


@pytest.mark.parametrize("name", ["serial", "process", "dask"])
def test_executors_keep_their_workers_for_map_inside_a_with_block(name):
    ex = make_executor(name, workers=2)
    with ex:
        pids = [r for _, r in ex.imap(os.getpid, [], lambda i, e: None)]
        assert pids == []
        got = ex.map(complex, [{"real": 3.0, "imag": 4.0}, {"real": 5.0}])
        assert got == [3 + 4j, 5 + 0j]
        remote = set(ex.map(os.getpid, [{}, {}]))
    assert (remote == {os.getpid()}) == (name == "serial")
