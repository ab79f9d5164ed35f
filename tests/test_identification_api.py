"""``identify`` as a notebook calls it: a log path or a run, a robot path or a Robot, a result
that writes nothing unless asked."""

from __future__ import annotations

import subprocess

import numpy as np
import pandas as pd
import pytest
from conftest import REPO

from cableid.errors import MethodError, TopicMapError
from cableid.io import read_run
from cableid.io.robotfile import load_robot, robots_equal

LOG = "data/logs/thesis3_excitation.mcap"
NOMINAL = "data/robots/thesis3_initial.toml"
ACTUAL = "data/robots/thesis3_actual.toml"


def _files_git_sees() -> dict[str, float]:
    """Modified and untracked (not ignored) files of the repository, with their mtimes."""
    out = subprocess.run(["git", "ls-files", "-mo", "--exclude-standard"], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout.split()
    return {p: (REPO / p).stat().st_mtime for p in out if (REPO / p).exists()}


@pytest.fixture(scope="module")
def result():
    import cableid.identification as I

    return I.identify(REPO / LOG, REPO / NOMINAL)


def test_identify_from_the_repository_root_writes_and_prints_nothing(monkeypatch, capfd):
    monkeypatch.chdir(REPO)
    before = _files_git_sees()
    # exactly the notebook lines of the issue
    import cableid.identification as I

    r = I.identify("data/logs/thesis3_excitation.mcap", "data/robots/thesis3_initial.toml")
    df = r.to_pandas()
    std = r.std
    robot = r.robot
    assert _files_git_sees() == before
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    # the anchors lie within a few standard deviations of the robot the log was made with
    actual = load_robot(ACTUAL)
    a_std = np.array([c.anchor_std for c in robot.cables])
    assert np.all(np.abs(robot.anchors - actual.anchors) < 4 * a_std)
    assert a_std.max() < 1e-3  # m
    assert isinstance(std, pd.Series) and std.index.name == "parameter"
    assert std["c1.anchor_x"] == pytest.approx(robot.cables[0].anchor_std[0])
    assert list(df.index) == list(r.names) and df["determined"].all()
    np.testing.assert_allclose(df.loc[[f"c{i}.anchor_x" for i in (1, 2, 3)], "nominal"],
                               load_robot(NOMINAL).anchors[:, 0])
    assert robot.identification["log"] == "data/logs/thesis3_excitation.mcap"


def test_a_run_and_a_robot_object_give_the_same_result(result):
    import cableid.identification as I

    nominal = load_robot(REPO / NOMINAL)
    run = read_run(REPO / LOG, nominal)
    r = I.identify(run, nominal)
    np.testing.assert_array_equal(r.theta, result.theta)
    np.testing.assert_array_equal(r.cov, result.cov)
    assert r.names == result.names and r.method == result.method
    # the run was read from the log and says so (Run.source): batch runs name their log too
    assert r.robot.identification["log"] == str(REPO / LOG)
    assert r.t0_ns == run.t0_ns and r.damage == run.report
    with pytest.raises(TopicMapError, match="already read"):
        I.identify(run, nominal, topics=REPO / "pipelines")


def test_save_writes_the_calibrated_robot_and_the_report_on_request(result, tmp_path):
    path = result.save(tmp_path / "cal.toml")
    assert robots_equal(load_robot(path), result.robot, atol=1e-12)
    rep = result.write_report(tmp_path / "report")
    for name in ("history.png", "residuals.png", "anchors.png", "report.md", "estimates.mcap"):
        assert (rep / name).stat().st_size > 0
    text = (rep / "report.md").read_text()
    assert "| c1.anchor_x |" in text and "## Log repairs" in text
    # anchors (6), offsets (3) and the pose latency: the log's latency is estimated (CONTRACT,
    # [pose] latency = "estimate" is the default when a pose stream is read from a log)
    assert result.summary_lines()[0].startswith("identified 10 parameters with kinematic")


def test_progress_goes_where_it_is_asked(capfd):
    import cableid.identification as I

    stages: list[str] = []
    I.identify(REPO / LOG, REPO / NOMINAL, method="rls", progress=stages.append)
    assert stages == ["aligning streams", "running rls"]
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    I.identify(REPO / LOG, REPO / NOMINAL, method="rls", progress=True)
    out, err = capfd.readouterr()
    assert out == "" and "cableid: running rls..." in err


def test_bad_method_fails_before_the_log_is_read(tmp_path):
    import cableid.identification as I

    with pytest.raises(MethodError, match="unknown method 'magic'"):
        I.identify(tmp_path / "missing.mcap", REPO / NOMINAL, method="magic")
