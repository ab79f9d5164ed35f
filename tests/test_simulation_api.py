"""The simulator's Python face: simulate / validate on robots or robot files, results as
DataFrames and runs, nothing written or printed; the state layout; the compile notice."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, THESIS_3_ACTUAL, THESIS_3_INITIAL, make_robot

from cableid.errors import SimulationInputError
from cableid.io.robotfile import load_robot
from cableid.model.kinematics import unit_vectors
from cableid.simulation import (
    THESIS_TARGET,
    FunctionTrajectory,
    SensorNoise,
    simulate,
    validate,
)
from cableid.simulation import _kernel as K
from cableid.simulation import core as C
from cableid.simulation.controllers import Gains, command_tensions, control_wrench

ACTUAL = REPO / "data" / "robots" / "thesis3_actual.toml"
INITIAL = REPO / "data" / "robots" / "thesis3_initial.toml"


def test_simulate_on_robot_files_writes_nothing_and_gives_a_frame(tmp_path, monkeypatch,
                                                                   capsys):
    monkeypatch.chdir(tmp_path)
    res = simulate(plant=load_robot(ACTUAL), robot=load_robot(INITIAL), controller="pid",
                   duration=2.0)
    df = res.to_pandas()
    assert os.listdir(tmp_path) == []
    assert capsys.readouterr() == ("", "")
    assert df.index.name == "t" and len(df) == 2001 and df.index[-1] == pytest.approx(2.0)
    # the thesis' task: from the origin to (6, -10); the PID keeps the initial anchors
    np.testing.assert_array_equal(df[["target.x", "target.y"]].to_numpy(),
                                  np.tile(THESIS_TARGET, (2001, 1)))
    assert (df["error.x"].iloc[0], df["error.y"].iloc[0]) == (-6.0, 10.0)
    initial = np.array(THESIS_3_INITIAL)
    for i, c in enumerate(("c1", "c2", "c3")):
        assert np.all(df[f"anchor.{c}.x"] == initial[i, 0])
        assert np.all(df[f"anchor.{c}.y"] == initial[i, 1])
    # at t = 0 the command is the thesis' law on the initial anchors and the measured cable
    # lengths (numpy reference), the plant has no friction, and the platform accelerates by
    # the actual cables' pull / m
    t0 = np.array([df[f"tension.{c}"].iloc[0] for c in ("c1", "c2", "c3")])
    F = control_wrench("pid", np.array([-6.0, 10.0]), np.zeros(2), np.zeros(2), Gains(), 50.0)
    lengths = np.linalg.norm(THESIS_3_ACTUAL, axis=1)
    np.testing.assert_allclose([df[f"length.{c}"].iloc[0] for c in ("c1", "c2", "c3")],
                               lengths, rtol=1e-15)
    tau, sat = command_tensions(initial, np.zeros(2), F, Gains(), np.full(3, 200.0),
                                np.full(3, 2000.0), lengths)
    assert not sat.any()
    np.testing.assert_allclose(t0, tau, rtol=1e-12)
    a0 = unit_vectors(np.array(THESIS_3_ACTUAL), np.zeros(2)).T @ t0 / 50.0
    np.testing.assert_allclose(df[["acceleration.x", "acceleration.y"]].iloc[0], a0,
                               rtol=1e-12)
    s = res.summary
    assert s["max_error_first_5s"] == pytest.approx(math.hypot(6.0, 10.0))
    assert s["controller"] == "pid" and s["estimator"] == "none"
    # the log a robot would have recorded, without a file
    run = res.to_run()
    assert run.pose_t.size == 201 and run.cable_t.size == 2001
    assert os.listdir(tmp_path) == []


def test_paths_and_robots_give_the_same_run():
    a = simulate(ACTUAL, str(INITIAL), controller="pda", duration=1.0)
    b = simulate(load_robot(ACTUAL), load_robot(INITIAL), controller="pda", duration=1.0)
    np.testing.assert_array_equal(a.p, b.p)
    with pytest.raises(SimulationInputError, match="robot must be a Robot"):
        simulate(ACTUAL, 3.0, duration=1.0)  # type: ignore[arg-type]


def test_exact_model_pid_follows_its_closed_form():
    # plant = robot: the cables apply the PID's wrench exactly, m e''' + Kv e'' + Kp e' + Ki e
    # = 0 in int e; its solution from rest at e0 = (-6, 10) is exp(F t) x0
    from scipy.linalg import expm

    g = Gains()
    res = simulate(ACTUAL, ACTUAL, controller="pid", duration=3.0)
    F = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-g.ki / 50, -g.kp / 50, -g.kv / 50]])
    for k in (500, 1500, 3000):
        for j, e0 in enumerate((-6.0, 10.0)):
            x = expm(F * res.t[k]) @ np.array([0.0, e0, 0.0])
            assert res.error[k, j] == pytest.approx(x[1], abs=1e-10)
            assert res.v[k, j] == pytest.approx(x[2], abs=1e-10)


def test_validate_on_files_compares_the_models():
    v = validate(ACTUAL, INITIAL, ACTUAL, duration=20.0)
    assert v.nominal.controller == "pda" and v.calibrated.estimator == "none"
    s = v.summary
    df = v.to_pandas()
    assert list(df.columns) == ["nominal", "calibrated", "improvement"]
    assert df.loc["final_anchor_error", "calibrated"] == 0.0
    assert df.loc["final_anchor_error", "nominal"] == pytest.approx(math.hypot(0.75, 0.25))
    assert s["improvement.max_error_last_5s"] == v.improvement["max_error_last_5s"] > 1


def test_state_layout_tiles_the_state_and_is_the_kernels():
    for n, d in ((3, 2), (4, 2), (4, 3), (8, 3)):
        lay = K.Layout.of(n, d)
        blocks = [lay.p, lay.v, lay.e_int, lay.anchors, lay.anchor_cov, lay.friction_state,
                  lay.friction_theta, lay.friction_cov]
        assert blocks[0].start == 0 and blocks[-1].stop == lay.size
        assert all(a.stop == b.start for a, b in zip(blocks, blocks[1:], strict=False))
        assert [b.stop - b.start for b in blocks] == [d, d, d, n * d, n * n, n, 5 * n, 25 * n]
        assert lay.active == lay.friction_theta.start
        alg = [lay.command, lay.tension, lay.friction, lay.length, lay.length_rate,
               lay.acceleration]
        assert all(a.stop == b.start for a, b in zip(alg, alg[1:], strict=False))
        assert (lay.acceleration.stop, lay.slack, lay.saturated, lay.p_des.start,
                lay.p_des.stop) == (5 * n + d, 5 * n + d, 5 * n + d + 1, 5 * n + d + 2,
                                    lay.alg_size)
    # the simulator lays X0 out by it and the kernel integrates that: the anchors and the
    # covariance start where the layout says
    s = C._setup(make_robot(THESIS_3_ACTUAL), make_robot(THESIS_3_INITIAL), "pda", "rls")
    lay = s.layout
    np.testing.assert_array_equal(s.X0[lay.anchors].reshape(3, 2), THESIS_3_INITIAL)
    np.testing.assert_array_equal(s.X0[lay.anchor_cov].reshape(3, 3), 100.0 * np.eye(3))
    Xs, As = K.run_rk4(s.X0, 2, s.dt, *s.args)
    assert Xs.shape == (3, lay.size) and As.shape == (3, lay.alg_size)


def test_a_function_trajectory_cannot_run_in_the_closed_loop():
    fn = FunctionTrajectory(lambda t: np.stack([np.sin(t), np.cos(t)], -1))
    with pytest.raises(SimulationInputError, match="synthetic runs only"):
        simulate(ACTUAL, ACTUAL, trajectory=fn, duration=1.0)


def test_named_trajectories_run_in_the_closed_loop():
    res = simulate(ACTUAL, ACTUAL, controller="ba", trajectory="stopgo", duration=4.0, seed=2)
    assert res.info["trajectory"] == "StopGo"
    assert np.linalg.norm(res.p[0] - res.p_des[0]) == 0.0  # starts on the reference
    assert np.abs(res.error).max() < 0.05


def test_closed_loop_log_has_the_sensors_glitches_and_jitter():
    sens = SensorNoise(pose=0.0, length=0.0, velocity=0.0, tension=0.0, outlier_fraction=0.05,
                       outlier_size=0.1, jitter=0.2)
    res = simulate(ACTUAL, ACTUAL, controller="pda", duration=4.0, sensors=sens)
    run = res.to_run()
    gaps = np.diff(run.pose_t)
    assert gaps.min() < 0.009 and gaps.max() > 0.011 and np.all(gaps > 0)
    truth = np.stack([np.interp(run.pose_t, res.t, res.p[:, j]) for j in range(2)], -1)
    off = np.linalg.norm(run.pose - truth, axis=1)
    assert np.sum(off > 0.05) == round(0.05 * run.pose_t.size)
    np.testing.assert_allclose(off[off > 0.05], 0.1)
    assert off[off <= 0.05].max() < 1e-9
    # and the defaults of the closed loop are the clean sensors: exact stamps, no glitches
    clean = simulate(ACTUAL, ACTUAL, controller="pda", duration=1.0).to_run()
    np.testing.assert_allclose(np.diff(clean.pose_t), 0.01, atol=1e-12)


def test_progress_announces_a_compile_only_when_one_is_coming(monkeypatch, capsys):
    monkeypatch.setattr(K, "needs_compiling", lambda dispatcher, args: True)
    simulate(ACTUAL, ACTUAL, duration=0.01, progress=True)
    err = capsys.readouterr().err.splitlines(keepends=True)
    # the notice with the point-mass kernel's measured estimate, then the time it took
    assert err[0] == C.COMPILE_NOTICE.format(estimate=C.COMPILE_SECONDS["rk4"])
    assert len(err) == 2 and err[1].startswith("cableid: compiled in ")
    monkeypatch.setattr(C, "PROGRESS_EVERY", 0.01)  # the ticker runs while compiling
    rigid = REPO / "data" / "robots" / "planar4_rigid_actual.toml"
    monkeypatch.setattr(C.RK, "run_rigid_rk4", _slow(C.RK.run_rigid_rk4, 0.05))
    simulate(rigid, rigid, duration=0.01, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert err[0].rstrip() == C.COMPILE_NOTICE.format(
        estimate=C.COMPILE_SECONDS["rigid"]).rstrip()
    assert any(ln.startswith("cableid: compiling... ") for ln in err[1:-1])
    assert err[-1].startswith("cableid: compiled in ")
    simulate(ACTUAL, ACTUAL, duration=0.01)  # the face says nothing unless asked
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(K, "needs_compiling", lambda dispatcher, args: False)
    simulate(ACTUAL, ACTUAL, duration=0.01, progress=True)
    assert capsys.readouterr().err == ""


def _slow(f, seconds):
    def wrapped(*args):
        import time

        time.sleep(seconds)
        return f(*args)

    return wrapped


def test_needs_compiling_reads_numbas_cache(tmp_path):
    # a cached function: cold in a fresh cache, compiled in memory after a call, and warm in a
    # new process (loaded from the cache index, not compiled)
    (tmp_path / "cachedmod.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n")
    code = (
        "import sys\nsys.path.insert(0, sys.argv[1])\nimport cachedmod\n"
        "from cableid.simulation._kernel import needs_compiling\n"
        "before = needs_compiling(cachedmod.f, (1.0,))\ncachedmod.f(1.0)\n"
        "print(before, needs_compiling(cachedmod.f, (1.0,)), needs_compiling(cachedmod.f, (1,)))"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    outs = [subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                           text=True, env=env, timeout=300, check=True).stdout.split()
            for _ in range(2)]
    assert outs[0] == ["True", "False", "True"]    # cold; in memory; int64 not compiled yet
    assert outs[1] == ["False", "False", "True"]   # float64 from the disk cache now


def test_plot_of_a_run_has_labelled_axes_with_units(tmp_path, monkeypatch):
    from cableid.plotting import simulation as P

    res = simulate(ACTUAL, INITIAL, controller="pda", duration=1.0)
    out = P.plot_simulation(res, tmp_path / "run.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    seen = {}

    def keep(plt, fig, path):
        seen["labels"] = [(a.get_xlabel(), a.get_ylabel()) for a in fig.axes]
        plt.close(fig)
        return path

    monkeypatch.setattr(P, "save", keep)
    P.plot_simulation(res, tmp_path / "again.png")
    assert seen["labels"] == [("t [s]", "position [m]"), ("t [s]", "tension [N]"),
                              ("t [s]", "anchor error [m]")]
