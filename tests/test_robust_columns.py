"""A NaN in one column drops that value, not the stream (issue 15): one dead load cell, one
cable's lost velocity or command is masked for that cable; the other cables' values are used.

Logs are written by third-party writers (``mcap`` / ``mcap_ros2``, ``acceptance_helpers``) from
a run simulated with numpy (truth known).
"""

from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest
from acceptance_helpers import (
    COMMAND,
    STATE,
    Friction,
    RobotSpec,
    joint_msgs,
    pose_msgs,
    robot_toml,
    simulate_run,
    write_mcap,
)
from conftest import run_cli

from cableid.errors import MethodError
from cableid.identification import identify
from cableid.io import read_run

ANCHORS = np.array([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
FRICTION = tuple(Friction(static_neg=-3.5 - 0.3 * i, coulomb_neg=-6.0 + 0.4 * i,
                          static_pos=2.5 + 0.5 * i, coulomb_pos=6.0 - 0.3 * i,
                          viscous=25.0 + 3.0 * i) for i in range(3))
TRUTH = RobotSpec("thesis-3cable", ANCHORS, 50.0, [0.0, 0.0], np.array([0.15, -0.10, 0.07]),
                  friction=FRICTION)
NOMINAL = replace(TRUTH, anchors=ANCHORS + np.array([[0.75, 0.25], [-0.5, 0.25], [0.25, 0.25]]),
                  offsets=np.zeros(3), friction=(Friction(),) * 3)


@pytest.fixture(scope="module")
def sim():
    return simulate_run(TRUTH, duration=12.0, center=[0.8, -3.0], amp=[3.5, 3.0],
                        freq=[0.11, 0.083], seed=4, cable_rate=500.0)


@pytest.fixture(scope="module")
def files(tmp_path_factory, sim):
    """Logs: c2's effort NaN throughout; c2's velocity NaN throughout; c2's command NaN after
    2 s; and the intact log. Returns {name: path} and the nominal robot file."""
    work = tmp_path_factory.mktemp("deadcol")
    robot = work / "nominal.toml"
    robot.write_text(robot_toml(NOMINAL))
    names = TRUTH.names
    out = {}
    dead_t = replace(sim, tension=sim.tension.copy())
    dead_t.tension[:, 1] = np.nan
    dead_v = replace(sim, velocity=sim.velocity.copy())
    dead_v.velocity[:, 1] = np.nan
    dead_c = replace(sim, command=sim.command.copy())
    dead_c.command[sim.cable_t > 2.0, 1] = np.nan
    for name, run in (("intact", sim), ("effort", dead_t), ("velocity", dead_v),
                      ("command", dead_c)):
        out[name] = write_mcap(work / f"{name}.mcap", pose_msgs(run, "cdr")
                               + joint_msgs(run, names, STATE, "cdr", seed=2, with_velocity=True)
                               + joint_msgs(run, names, COMMAND, "cdr", seed=3))
    # no load cells (friction from the dynamics), c2's velocity NaN throughout, JSON
    out["velocity_dynamics"] = write_mcap(
        work / "velocity_dynamics.mcap", pose_msgs(dead_v, "json")
        + joint_msgs(dead_v, names, STATE, "json", seed=2, with_velocity=True, with_effort=False)
        + joint_msgs(dead_v, names, COMMAND, "json", seed=3))
    return out, robot


def test_read_run_keeps_the_other_cables_tensions(files, sim):
    logs, robot = files
    run = read_run(logs["effort"], robot)
    assert run.tension is not None and run.length.shape == (sim.cable_t.size, 3)
    assert np.isnan(run.tension[:, 1]).all()
    np.testing.assert_allclose(run.tension[:, [0, 2]], sim.tension[:, [0, 2]], rtol=0,
                               atol=1e-9)
    rep = run.report.streams["cable_state"]
    assert rep.nonfinite == 0 and rep.fields_dropped == ()
    assert rep.columns_masked == ("effort of c2 (not finite in 100% of messages)",)
    run = read_run(logs["velocity"], robot)
    assert np.isnan(run.velocity[:, 1]).all() and run.tension is not None
    np.testing.assert_allclose(run.velocity[:, [0, 2]], sim.velocity[:, [0, 2]], atol=1e-12)
    run = read_run(logs["command"], robot)
    assert run.command is not None and np.isfinite(run.command[:, [0, 2]]).all()
    assert run.report.streams["command"].columns_masked == (
        "effort of c2 (not finite in 83% of messages)",)


def _friction_err(res, i: int) -> tuple[float, float]:
    """Largest |estimate - truth| / std of cable i's fitted friction terms, and whether its
    stds are finite (fitted)."""
    f = res.robot.cables[i].friction
    z = []
    for k in ("static_neg", "coulomb_neg", "static_pos", "coulomb_pos", "viscous"):
        std = getattr(f, f"{k}_std")
        if std is None:
            return np.nan, False
        z.append(abs(getattr(f, k) - getattr(FRICTION[i], k)) / std)
    return float(max(z)), True


@pytest.fixture(scope="module")
def intact(files):
    logs, robot = files
    return identify(logs["intact"], robot, method="auto")


def test_dead_load_cell_identifies_and_fits_the_other_cables_friction(files, intact):
    logs, robot = files
    for method in ("auto", "joint"):
        res = identify(logs["effort"], robot, method=method)
        table = res.robot.identification
        notes = " ".join(str(v) for k, v in table.items() if "note" in k)
        assert "force balance left out" in notes and "c2" in notes, table
        assert "friction of c2 kept from the nominal file" in notes
        # the kinematic fit stands: anchors within 4.5 std of the truth, stds honest
        a, s = res.robot.anchors, np.array([c.anchor_std for c in res.robot.cables])
        assert np.all(np.abs(a - ANCHORS) <= 4.5 * s), (a, s)
        # cables c1 and c3 fitted (within 4.5 of their std), c2 kept at the nominal values
        for i in (0, 2):
            z, fitted = _friction_err(res, i)
            assert fitted and z <= 4.5, (i, z)
        f2 = res.robot.cables[1].friction
        assert f2.static_pos == Friction().static_pos and f2.static_pos_std is None
        # the intact run fits c2 as well
        assert _friction_err(intact, 1)[1]
    damage = table["damage"] if "damage" in table else table
    assert "effort of c2 (not finite in 100% of messages)" in str(damage)
    with pytest.raises(MethodError, match="force balance left out"):
        identify(logs["effort"], robot, method="force")


def test_nan_velocity_of_one_cable_friction_from_the_encoders(files):
    logs, robot = files
    res = identify(logs["velocity"], robot, method="auto")
    notes = " ".join(str(v) for k, v in res.robot.identification.items() if "note" in k)
    assert "cable rates for friction from the encoder lengths" in notes
    for i in range(3):
        z, fitted = _friction_err(res, i)
        assert fitted and z <= 4.5, (i, z)


def test_dead_command_of_one_cable(files, intact):
    logs, robot = files
    res = identify(logs["command"], robot, method="auto")
    for i in (0, 2):
        z, fitted = _friction_err(res, i)
        assert fitted and z <= 4.5, (i, z)
    # c2's command is there for its first 2 s of 12 only: c2 fitted from those, its std
    # about sqrt(6) times the intact run's (the std reflects the data used)
    z, fitted = _friction_err(res, 1)
    assert fitted and z <= 4.5, z
    for k in ("static_pos", "coulomb_pos", "viscous"):
        ratio = (getattr(res.robot.cables[1].friction, f"{k}_std")
                 / getattr(intact.robot.cables[1].friction, f"{k}_std"))
        assert 1.8 < ratio < 4.0, (k, ratio)


def test_cli_reports_the_dead_column_on_stderr(files, tmp_path):
    logs, robot = files
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", logs["effort"], "--robot", robot, "--output", out,
                   "--method", "joint")
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if "effort of c2" in ln]
    assert len(lines) == 1 and "masked for that cable" in lines[0], proc.stderr
    with open(out, "rb") as fh:
        cal = tomllib.load(fh)
    ident = cal["identification"]
    assert "effort of c2 (not finite in 100% of messages)" in str(ident)
    assert "force balance left out" in str(ident)
    f1 = next(c for c in cal["cables"] if c["name"] == "c1")["friction"]
    assert "static_pos_std" in f1



def test_window_mean_leaves_out_masked_values():
    from cableid.identification.data import window_mean

    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 10.0, 400))
    v = rng.normal(size=(400, 3))
    v[:, 2] = np.nan  # dead throughout
    v[100:200, 1] = np.nan  # lost for a stretch
    td = np.linspace(0.5, 9.5, 50)
    mean, ok = window_mean(t, v, td, 0.2)
    assert ok.all() and np.isnan(mean[:, 2]).all()
    for k, x in enumerate(td):
        w = (t >= x - 0.2) & (t <= x + 0.2)
        np.testing.assert_allclose(mean[k, 0], v[w, 0].mean(), rtol=1e-12, atol=1e-12)
        f = w & np.isfinite(v[:, 1])
        if f.any():
            np.testing.assert_allclose(mean[k, 1], v[f, 1].mean(), rtol=1e-12, atol=1e-12)
        else:
            assert np.isnan(mean[k, 1])


def test_cli_nan_velocity_of_one_cable_friction_from_the_dynamics(files, tmp_path):
    logs, robot = files
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", logs["velocity_dynamics"], "--robot", robot, "--output", out,
                   "--method", "dynamics")
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if "velocity of c2" in ln]
    assert len(lines) == 1 and "not finite in 100% of messages" in lines[0], proc.stderr
    with open(out, "rb") as fh:
        cal = tomllib.load(fh)
    assert cal["identification"]["damage"]["cable_state"]["columns_masked"] == [
        "velocity of c2 (not finite in 100% of messages)"]
    # every cable's friction from the dynamics (c2's rates from the model), near the truth
    for i, c in enumerate(cal["cables"]):
        for k in ("static_pos", "coulomb_pos", "viscous"):
            truth = getattr(FRICTION[i], k)
            assert abs(c["friction"][k] - truth) <= 4.5 * c["friction"][f"{k}_std"], (i, k)
