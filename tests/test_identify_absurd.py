"""Absurd but finite values in a log (issue 15): a coordinate that never moves (exactly 0 or a
constant), one 1e300 pose or encoder sample. Each is a clean cableid error or a sample left out
and reported, never a traceback or a numpy RuntimeWarning (CLI as a subprocess, logs written
with the project's writer into tmp_path)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cableid.identification.data import ABSURD_FACTOR, drop_absurd
from cableid.io import read_run, write_run
from cableid.io.robotfile import load_robot

REPO = Path(__file__).resolve().parents[1]
LOG = REPO / "data/logs/thesis4_excitation.mcap"
NOMINAL = REPO / "data/robots/thesis4_initial.toml"


@pytest.fixture(scope="module")
def run():
    return read_run(LOG, load_robot(NOMINAL))


def _pose(run, f):
    p = run.pose.copy()
    f(p)
    return replace(run, pose=p)


def _length(run, f):
    e = run.length.copy()
    f(e)
    return replace(run, length=e)


def _cli(tmp_path: Path, run, *args: str) -> tuple[subprocess.CompletedProcess[str], Path]:
    log = write_run(tmp_path / "absurd.mcap", run, load_robot(NOMINAL), encoding="json")
    out = tmp_path / "out.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "cableid", "identify", str(log), "--robot", str(NOMINAL),
         "--output", str(out), *args], capture_output=True, text=True, timeout=300)
    return proc, out


def _set_x0(p):
    p[:, 0] = 0.0


def _set_y_const(p):
    p[:, 1] = 0.5


@pytest.mark.parametrize("change", [_set_x0, _set_y_const], ids=["x exactly 0", "y constant"])
def test_a_coordinate_that_never_moves_is_a_clean_error(tmp_path, run, change):
    proc, out = _cli(tmp_path, _pose(run, change))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cableid: error: ")
    assert "too little motion" in lines[0]
    assert "Warning" not in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def _pose_1e300(p):
    p[p.shape[0] // 2, 0] = 1e300


def _encoder_1e300(e):
    e[e.shape[0] // 2, 1] = 1e300


@pytest.mark.parametrize(("where", "change", "stream"), [
    ("pose", _pose_1e300, "1 pose"), ("encoder", _encoder_1e300, "1 cable")])
def test_one_absurd_sample_is_left_out_and_reported(tmp_path, run, where, change, stream):
    bad = _pose(run, change) if where == "pose" else _length(run, change)
    proc, out = _cli(tmp_path, bad)
    assert proc.returncode == 0, proc.stderr
    assert f"absurd values left out as damaged ({stream})" in proc.stderr
    assert "Warning" not in proc.stderr and "Traceback" not in proc.stderr
    calibrated, truth = load_robot(out), load_robot(REPO / "data/robots/thesis4_actual.toml")
    # the 1e300 sample cost nothing: the bundled log's calibration (offline ~1 mm)
    assert np.abs(calibrated.anchors - truth.anchors).max() < 0.01
    assert calibrated.identification["absurd_samples_left_out"] == {
        "pose" if where == "pose" else "cable": 1}


def test_drop_absurd_counts_and_keeps_other_units(run):
    robot = load_robot(NOMINAL)
    bad = _length(_pose(run, _pose_1e300), _encoder_1e300)
    kept, dropped = drop_absurd(bad, robot)
    assert dropped == {"pose": 1, "cable": 1}
    assert kept.pose.shape[0] == run.pose.shape[0] - 1
    assert kept.length.shape[0] == run.length.shape[0] - 1
    assert np.all(np.abs(kept.pose) < 1e3) and np.all(np.abs(kept.length) < 1e3)
    # a log in millimetres is not absurd (the bounds follow the stream): nothing dropped
    mm = replace(run, pose=run.pose * 1000, length=run.length * 1000)
    assert drop_absurd(mm, robot)[1] == {}
    # a sample a bit under the bound stays, one a bit beyond goes
    span = float(np.linalg.norm(np.ptp(robot.anchors, axis=0)))
    scale = max(span, float(np.subtract(*np.percentile(run.pose[:, 0], [75, 25]))))
    med = float(np.median(run.pose[:, 0]))
    for factor, gone in ((0.9, 0), (1.1, 1)):
        p = run.pose.copy()
        p[5, 0] = med + factor * ABSURD_FACTOR * scale
        assert drop_absurd(replace(run, pose=p), robot)[1].get("pose", 0) == gone


def test_drop_absurd_leaves_nan_to_the_streams_checks(run):
    import warnings

    nan = replace(run, length=np.full(run.length.shape, np.nan))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "All-NaN slice" RuntimeWarning
        kept, dropped = drop_absurd(nan, load_robot(NOMINAL))
    assert dropped == {} and kept.length.shape == run.length.shape
