"""The science steps end to end: simulate -> identify -> validate, bundled data, the demo.

Reference values: the thesis' initial vs actual anchors (Tables 4.1 and 4.3) give the nominal
anchor errors exactly; the calibrated errors must be at the sensor-noise level; a PID
controller that believes the calibrated model must end much closer to the set point than one
that believes the nominal model (thesis ch. 4: the PID keeps an offset under anchor errors).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cableid.io.robotfile import load_robot
from cableid.pipeline import expand_runs, load_pipeline, run_batch, run_task

REPO = Path(__file__).resolve().parents[1]
ROBOTS = REPO / "data" / "robots"

SMALL = f"""
name = "small"
seed = 5

[[inputs]]
name = "thesis3"
robot = "{ROBOTS}/thesis3_initial.toml"
truth = "{ROBOTS}/thesis3_actual.toml"
[inputs.simulate]
count = 1
duration = 15.0
encoding = "ros2"
cable_rate = 100.0

[[inputs]]
name = "lab4"
robot = "{ROBOTS}/lab4_vertical_nominal.toml"
truth = "{ROBOTS}/lab4_vertical_actual.toml"
[inputs.simulate]
count = 1
duration = 20.0
trajectory = "multisine"
encoding = "json"
cable_rate = 100.0
[inputs.steps.validate]
target = [0.5, -0.4]
gains = {{ kp = 20.0, kv = 30.0, ki = 1.0 }}
compensation = true
friction_estimation = false

[[steps]]
step = "simulate"
[[steps]]
step = "identify"
[[steps]]
step = "validate"
controller = "pid"
estimator = "none"
duration = 30.0

[[gates]]
name = "anchors found"
metric = "anchor_error_calibrated"
max = 0.005
[[gates]]
name = "closed loop improved"
metric = "ratio.max_error_last_5s"
max = 0.5
[[gates]]
name = "tensions within bounds"
metric = "calibrated.tension_violation"
max = 0.0
"""


def _thesis_nominal_error(nominal: str, actual: str) -> float:
    a = load_robot(ROBOTS / f"{nominal}.toml").anchors
    b = load_robot(ROBOTS / f"{actual}.toml").anchors
    return float(np.max(np.linalg.norm(a - b, axis=1)))


@pytest.fixture(scope="module")
def small_batch(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("small")
    path = tmp / "small.toml"
    path.write_text(SMALL)
    batch = run_batch(path, tmp / "out", executor="process", workers=2)
    return path, batch


def test_simulate_identify_validate_meets_the_gates(small_batch):
    _, batch = small_batch
    assert [r.name for r in batch.runs] == ["thesis3/00", "lab4/00"]
    assert all(r.ok for r in batch.runs), [r.error for r in batch.runs]
    assert batch.passed, [g.message for g in batch.failures]
    t3, lab = batch.runs
    # thesis Table 4.1: initial vs actual anchors, largest error |(0.75, 0.25)| = 0.7906 m
    assert t3.metrics["anchor_error_nominal"] == pytest.approx(math.hypot(0.75, 0.25), abs=1e-12)
    assert t3.metrics["anchor_error_calibrated"] < 0.005
    assert t3.metrics["anchor_std_max"] < 0.002
    assert t3.metrics["residual_rms.kinematic"] == pytest.approx(1e-3, rel=0.3)  # 1 mm camera
    # PID on the truth plant: the nominal model leaves a large offset, the calibrated a small one
    assert t3.metrics["nominal.max_error_last_5s"] > 0.5
    assert t3.metrics["ratio.max_error_last_5s"] < 0.5
    assert t3.metrics["calibrated.l2_error"] < t3.metrics["nominal.l2_error"]
    # the lab robot: friction identified, compensation with it beats the nominal guesses
    assert lab.metrics["friction_error_max"] < 1.0
    assert lab.metrics["anchor_error_calibrated"] < lab.metrics["anchor_error_nominal"]
    assert lab.metrics["calibrated.tension_violation"] == 0.0


def test_run_files_and_reports(small_batch):
    from cableid.io import read_run

    _, batch = small_batch
    out = batch.out
    t3 = batch.runs[0]
    for kind in ("log", "calibrated_robot", "convergence", "residuals", "workspace",
                 "validation"):
        assert kind in t3.artifacts, kind
        assert (out / t3.artifacts[kind]).is_file()
    run = read_run(out / t3.artifacts["log"], load_robot(ROBOTS / "thesis3_initial.toml"))
    assert run.pose_t[-1] == pytest.approx(15.0, abs=0.05)
    cal = load_robot(out / t3.artifacts["calibrated_robot"])
    truth = load_robot(ROBOTS / "thesis3_actual.toml")
    assert np.max(np.abs(cal.anchors - truth.anchors)) < 0.005
    assert all(c.anchor_std is not None for c in cal.cables)
    md = (out / "report.md").read_text()
    assert "| thesis3/00 | ok |" in md and "| lab4/00 | ok |" in md
    assert "![anchor_error](plots/anchor_error.png)" in md
    run_md = (out / "runs" / "thesis3__00" / "report.md").read_text()
    assert "### Anchors and length offsets [m]" in run_md
    assert "![Closed-loop validation (nominal vs calibrated model)](validation.png)" in run_md
    lab_md = (out / "runs" / "lab4__00" / "report.md").read_text()
    assert "### Friction (stribeck)" in lab_md
    data = json.loads((out / "batch.json").read_text())
    assert data["passed"] is True
    assert data["runs"][0]["info"]["validation"]["controller"] == "pid"


def test_real_steps_are_identical_in_a_worker_and_without_output(small_batch, tmp_path):
    """The run in this process and without an output directory (its simulated log in a
    temporary directory, no plots, no files kept) gives the worker's results exactly."""
    path, batch = small_batch
    task = expand_runs(load_pipeline(path))[0]
    assert task.out_dir is None
    here = run_task(task)
    assert here.ok, here.error
    assert here.metrics == batch.runs[0].metrics
    assert here.info == batch.runs[0].info   # details too (no timings in them)
    assert here.artifacts == {} and batch.runs[0].artifacts


def _log_structure(path: Path) -> dict:
    """The deterministic parts of an MCAP log, read with the ``mcap`` library (not cableid's
    reader): header profile, schemas, channels, message counts, every message's topic, log
    time, publish time and sequence, the metadata (but the writer's version) and attachments."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        channels = {c.id: (c.topic, c.message_encoding, dict(c.metadata),
                           summary.schemas[c.schema_id].name,
                           summary.schemas[c.schema_id].encoding,
                           bytes(summary.schemas[c.schema_id].data))
                    for c in summary.channels.values()}
        counts = {channels[k][0]: n
                  for k, n in summary.statistics.channel_message_counts.items()}
        messages = [(channel.topic, m.log_time, m.publish_time, m.sequence)
                    for _, channel, m in reader.iter_messages(log_time_order=False)]
        metadata = {m.name: {k: v for k, v in m.metadata.items() if k != "writer"}
                    for m in reader.iter_metadata()}
        attachments = [(a.name, a.media_type, a.log_time, bytes(a.data))
                       for a in reader.iter_attachments()]
    return {"profile": header.profile, "library": header.library.split()[0],
            "channels": sorted(channels.values()), "counts": counts, "messages": messages,
            "metadata": metadata, "attachments": attachments}


def test_bundled_logs_are_what_the_generator_writes(tmp_path):
    """``data/generate.py`` rewrites the bundled logs: the same files, up to rounding.

    Exact: everything that does not depend on floating-point rounding (schemas, channels,
    message counts, every stamp and sequence number, metadata, the robot attachment, the cable
    names). The decoded values are compared with tolerances that follow the computation, so
    that another CPU (other BLAS kernels, numpy's SIMD sin/exp) still agrees: the kinematic
    streams (pose, lengths, rates) are closed-form functions of time, correct to a few ulp of
    their magnitude, allowed 1000 eps relative; the tensions and commands solve
    ``A A^T x = r`` (``realising_tensions``), whose rounding error grows with the condition
    number of ``A A^T`` along the path, allowed 1000 eps kappa relative. Both are some nine
    orders of magnitude below the sensor noise (1 mm, 1 N), so any change to what the
    generator writes (seed, trajectory, noise, rates, robot) still fails this test.
    """
    sys.path.insert(0, str(REPO / "data"))
    try:
        import generate
    finally:
        sys.path.pop(0)
    from cableid.io import read_run
    from cableid.model.kinematics import structure_matrix

    generate.generate(tmp_path)
    eps = np.finfo(float).eps
    for spec in generate.LOGS:
        bundled = REPO / "data" / "logs" / f"{spec.name}.mcap"
        fresh = tmp_path / f"{spec.name}.mcap"
        assert _log_structure(fresh) == _log_structure(bundled), spec.name
        truth = load_robot(ROBOTS / f"{spec.truth}.toml")
        a, b = read_run(bundled, truth), read_run(fresh, truth)
        assert (a.t0_ns, a.cable_names, a.dimension) == (b.t0_ns, b.cable_names, b.dimension)
        for key in ("pose_t", "cable_t", "command_t"):   # integer stamps: exact
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
        A = structure_matrix(truth.anchors, a.pose)
        kappa = float(np.max(np.linalg.cond(np.einsum("ndk,nek->nde", A, A))))
        for key, k in (("pose", 1.0), ("length", 1.0), ("velocity", 1.0),
                       ("tension", kappa), ("command", kappa)):
            x, y = getattr(a, key), getattr(b, key)
            assert x.shape == y.shape, (spec.name, key)
            tol = 1000 * k * eps * float(np.max(np.abs(x)))
            err = float(np.max(np.abs(x - y)))
            assert err <= tol, f"{spec.name}: {key} differs by {err:.3g} > {tol:.3g}"
    total = sum(p.stat().st_size for p in (REPO / "data" / "logs").glob("*.mcap"))
    assert total < 8e6   # "a few MB in all"
    assert {s.encoding for s in generate.LOGS} == {"ros2", "json"}


def test_default_pipeline_identifies_a_bundled_log(tmp_path):
    """The demo's pipeline file, its thesis-4 input only: the glob finds the bundled log and
    identification recovers the Table 4.3 anchors."""
    spec = load_pipeline(REPO / "pipelines" / "default.toml")
    assert [i.name for i in spec.inputs] == ["thesis3", "thesis4", "lab4"]
    tasks = [t for t in expand_runs(spec, tmp_path) if t.input.name == "thesis4"]
    assert [t.name for t in tasks] == ["thesis4/thesis4_excitation"]
    from dataclasses import replace

    task = replace(tasks[0], steps=spec.steps[:1])   # identify only
    res = run_task(task)
    assert res.ok, res.error
    assert res.metrics["anchor_error_nominal"] == pytest.approx(
        _thesis_nominal_error("thesis4_initial", "thesis4_actual"), abs=1e-12)
    assert res.metrics["anchor_error_nominal"] == pytest.approx(math.hypot(0.5, 0.75), abs=1e-12)
    assert res.metrics["anchor_error_calibrated"] < 0.005


def test_ci_pipeline_is_valid():
    spec = load_pipeline(REPO / "pipelines" / "ci.toml")
    assert [s.step for s in spec.steps] == ["simulate", "identify", "validate"]
    assert {i.name for i in spec.inputs} == {"thesis3", "thesis4", "lab4"}
    assert {g.metric for g in spec.gates} >= {"anchor_std_max", "ratio.max_error_last_5s",
                                               "calibrated.tension_violation"}


def test_makefile_demo_passes_the_repository_pipeline():
    """The demo reads no file from inside the package: ``make demo`` names the pipeline."""
    demo = [ln for ln in (REPO / "Makefile").read_text().splitlines()
            if "cableid.demo" in ln]
    assert demo == ["\t$(BIN)/python -m cableid.demo pipelines/default.toml --out out"]
    assert "pipelines" not in (REPO / "cableid" / "demo.py").read_text().split('"""')[2]


def test_demo_prints_the_report_and_exits_0_even_if_a_gate_fails(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(REPO / "tests"))   # the toy steps
    pipe = tmp_path / "p.toml"
    pipe.write_text("[[inputs]]\nname='a'\nparams={count=1}\n"
                    "[[steps]]\nstep='pipeline_toys:toy_data'\n"
                    "[[steps]]\nstep='pipeline_toys:toy_fit'\n"
                    "[[gates]]\nmetric='slope_std'\nmax=1e-9\n")
    proc = subprocess.run([sys.executable, "-m", "cableid.demo", str(pipe), "--out",
                           str(tmp_path / "o"), "--executor", "serial", "--quiet"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"report: {tmp_path / 'o' / 'demo' / 'report.md'}" in proc.stdout
    assert "1 gate failures" in proc.stdout and "gate 'slope_std' failed" in proc.stdout
    assert (tmp_path / "o" / "demo" / "report.html").is_file()
    assert proc.stdout.splitlines()[0].split() == [
        "run", "anchor", "err", "nominal", "[m]", "calibrated", "[m]", "anchor", "std", "[m]",
        "e_l", "nominal", "[m]", "e_l", "calibrated", "[m]", "gates"]   # the summary table
