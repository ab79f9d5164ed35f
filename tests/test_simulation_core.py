"""Closed-loop simulator: plant sanity, regulation, thesis closed forms, adaptation, kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import (
    THESIS_3_ACTUAL,
    THESIS_3_INITIAL,
    THESIS_4_ACTUAL,
    make_robot,
)

from cableid.errors import SimulationError
from cableid.model.friction import CoulombViscous
from cableid.model.kinematics import unit_vectors
from cableid.simulation import (
    Excitation,
    SensorNoise,
    StopGo,
    monte_carlo,
    simulate,
    validate,
)
from cableid.simulation.controllers import ControllerError, Gains, command_tensions, control_wrench

CONTRACT_KEYS = ("l2_error", "max_error_first_5s", "max_error_last_5s", "energy",
                 "tension_min", "tension_max", "final_anchor_error")
E0 = math.hypot(6.0, 10.0)


@pytest.fixture(scope="module")
def p3():
    return make_robot(THESIS_3_ACTUAL, name="thesis-3cable")


@pytest.fixture(scope="module")
def m3():
    return make_robot(THESIS_3_INITIAL, name="thesis-3cable-initial")


@pytest.fixture(scope="module")
def p4():
    return make_robot(THESIS_4_ACTUAL, tmin=50.0)


def _cable_force(res):
    u = unit_vectors(res.plant.anchors, res.p)  # (N, n, d)
    return np.einsum("tnd,tn->td", u, res.tension)


def test_work_energy_and_impulse_momentum_of_the_plant():
    # vertical-plane robot with gravity, BA regulation for 6 s (moving at the end)
    plant = make_robot([[-5.0, 5.0], [5.0, 5.0], [0.0, -5.0]], gravity=[0.0, -9.81], tmin=10.0)
    res = simulate(plant, plant, controller="ba", estimator="none", target=(1.0, 1.0), duration=6.0,
                   gains=Gains(kb=1.0), friction="none")
    assert res.n_slack_samples == 0
    f = _cable_force(res)
    t, m, v = res.t, plant.mass, res.v
    # impulse = change of momentum
    impulse = np.trapezoid(f, t, axis=0) + m * plant.gravity * t[-1]
    np.testing.assert_allclose(impulse, m * (v[-1] - v[0]), atol=1e-4 * m)
    # work of cables and gravity = change of kinetic energy
    power = np.sum((f + m * plant.gravity) * v, axis=1)
    dke = 0.5 * m * (v[-1] @ v[-1] - v[0] @ v[0])
    assert np.trapezoid(power, t) == pytest.approx(dke, rel=1e-4, abs=1e-3)
    # cable power equals -sum tau_i l_dot_i (kinematics consistent)
    np.testing.assert_allclose(np.sum(f * v, axis=1),
                               -np.sum(res.tension * res.length_rate, axis=1), atol=1e-8)


def test_slack_cable_pulls_nothing_and_is_reported(p3):
    # a huge reeling-in friction drives a cable's tension negative: it goes slack instead
    fr = CoulombViscous(coulomb_pos=1.0, coulomb_neg=-900.0, viscous=0.0)
    res = simulate(p3, p3, controller="pda", estimator="none", friction=fr, duration=3.0)
    assert res.n_slack_samples > 0
    assert res.summary["slack_samples"] == res.n_slack_samples
    assert res.tension.min() >= 0.0
    slack = res.tension == 0.0
    assert slack.any()
    np.testing.assert_array_equal(slack.sum(axis=1), res.slack)


@pytest.mark.parametrize("controller", ["pid", "pda", "smsata", "ba"])
def test_each_controller_regulates_a_known_robot(p3, p4, controller):
    for plant in (p3, p4):
        res = simulate(plant, plant, controller=controller, estimator="none")
        s = res.summary
        assert s["max_error_first_5s"] == pytest.approx(E0, abs=1e-9)  # thesis 11.661
        tol = 0.2 if controller == "pid" else 0.02
        assert s["max_error_last_5s"] < tol
        assert np.all(res.tension >= plant.tension_min - 1e-9)
        assert np.all(res.tension <= plant.tension_max + 1e-9)
        assert s["slack_samples"] == 0 and s["saturated_samples"] == 0


def test_l2_matches_closed_forms_of_the_linear_closed_loops(p3):
    """Exact model: PD is e'' + (Kv/m) e' + (Kp/m) e = 0, BA a double pole at -K."""
    g = Gains()
    # int x^2 dt from rest for x'' + a1 x' + a0 x = 0 is x0^2 (1/(2 a1) + a1/(2 a0))
    pd = E0 * math.sqrt(50 / (2 * g.kv) + g.kv / (2 * g.kp))
    sm = E0 * math.sqrt(1 / (2 * (g.lam + g.k1 / g.eps)) +
                        (g.lam + g.k1 / g.eps) / (2 * g.k1 * g.lam / g.eps))
    ba = E0 * math.sqrt(1.25 / g.kb)
    for c, ref in (("pda", pd), ("smsata", sm), ("ba", ba)):
        s = simulate(p3, p3, controller=c, estimator="none").summary
        # infinite-horizon integrals: the 40 s run misses a tail below 1e-6 of them (SMSatA's
        # slow pole at -0.2 1/s); RK4 and the trapezoid rule are exact to ~1e-13 here
        assert s["l2_error"] == pytest.approx(ref, rel=1e-6), c
    assert ba == pytest.approx(16.3084, rel=1e-6)  # the K chosen to match thesis Table 4.2


def test_pid_keeps_the_thesis_offset_that_adaptive_pda_removes(p3, m3):
    # exact-model PID: the slow integral mode leaves ~0.135 m after 35 s (thesis: 0.137 m)
    pid = simulate(p3, p3, controller="pid").summary
    assert pid["max_error_last_5s"] == pytest.approx(0.137, rel=0.05)
    # wrong anchors, no adaptation: offset; with online RLS: nearly none
    fixed = simulate(p3, m3, controller="pda", estimator="none").summary
    adaptive = simulate(p3, m3, controller="pda", estimator="rls").summary
    assert fixed["max_error_last_5s"] > 0.5
    assert adaptive["max_error_last_5s"] < 0.05
    assert adaptive["max_error_last_5s"] < fixed["max_error_last_5s"] / 20


@pytest.mark.parametrize("estimator,horizon,tol", [("rls", 8.0, 1e-3), ("kalman", 15.0, 1e-2),
                                                   ("gradient", 30.0, 5e-3)])
def test_adaptive_estimates_converge_on_the_thesis_excitation(p3, m3, estimator, horizon, tol):
    res = simulate(p3, m3, controller="ba", estimator=estimator, trajectory=Excitation(),
                   duration=horizon)
    err = np.linalg.norm(res.anchors - p3.anchors, axis=-1).max(axis=-1)
    assert err[0] == pytest.approx(0.7906, abs=1e-3)
    assert err[-1] < tol
    assert res.summary["final_anchor_error"] == pytest.approx(err[-1])


def test_kernel_command_agrees_with_numpy_controller_reference(p3, m3):
    res = simulate(p3, m3, controller="smsata", estimator="rls", duration=4.0)
    k = np.array([0, 500, 1500, 3999])
    lengths = res.length[k] - p3.length_offsets + m3.length_offsets
    F = control_wrench("smsata", res.error[k], res.v[k], None, res.gains, 50.0)
    tau, _ = command_tensions(res.anchors[k], res.p[k], F, res.gains, m3.tension_min,
                              m3.tension_max, lengths)
    np.testing.assert_allclose(res.command[k], tau, rtol=1e-10)


def test_dormand_prince_agrees_with_rk4(p3, m3):
    a = simulate(p3, m3, controller="ba", estimator="gradient", duration=3.0)
    b = simulate(p3, m3, controller="ba", estimator="gradient", duration=3.0,
                 integrator="dopri", rtol=1e-7)
    np.testing.assert_allclose(b.p, a.p, atol=1e-5)
    np.testing.assert_allclose(b.anchors[-1], a.anchors[-1], atol=1e-5)


def test_summary_has_the_contract_keys_and_frame(p3, m3):
    res = simulate(p3, m3, controller="pda", duration=6.0)
    s = res.summary
    for key in CONTRACT_KEYS:
        assert isinstance(s[key], float) and math.isfinite(s[key]), key
    assert s["tension_min"] == pytest.approx(res.tension.min())
    assert s["final_anchor_error"] == pytest.approx(
        np.linalg.norm(res.anchors[-1] - p3.anchors, axis=1).max())
    df = res.to_pandas()
    assert len(df) == res.t.size == 6001
    assert {"position.x", "target.y", "tension.c1", "anchor.c3.y", "error.y"} <= set(df.columns)
    assert df.index.name == "t" and df.index[-1] == pytest.approx(6.0)
    np.testing.assert_array_equal(df["error.y"], res.error[:, 1])
    np.testing.assert_array_equal(df["anchor.c3.y"], res.anchors[:, 2, 1])


def test_model_cable_order_may_differ(p3, m3):
    from dataclasses import replace

    shuffled = replace(m3, cables=tuple(reversed(m3.cables)))
    a = simulate(p3, m3, controller="pda", duration=2.0)
    b = simulate(p3, shuffled, controller="pda", duration=2.0)
    np.testing.assert_allclose(a.p, b.p)


def test_bad_set_ups_raise(p3, p4):
    with pytest.raises(SimulationError, match="different cable names"):
        simulate(p3, p4)
    with pytest.raises(SimulationError, match="target must have 2"):
        simulate(p3, p3, target=(1, 2, 3))
    with pytest.raises(SimulationError, match="duration"):
        simulate(p3, p3, duration=0.0)
    with pytest.raises(SimulationError, match="unknown estimator"):
        simulate(p3, p3, controller="pda", estimator="lms")
    with pytest.raises(ControllerError):
        simulate(p3, p3, controller="mpc")


def test_sensor_streams_have_contract_rates_noise_and_dropouts(p3):
    sens = SensorNoise.clean().replace(pose=1e-3, tension=0.5, dropout=0.1, pose_latency=0.02)
    res = simulate(p3, p3, controller="pda", estimator="none", duration=4.0, sensors=sens, seed=3)
    run = res.to_run()
    assert 0.8 * 401 < run.pose_t.size < 401
    assert 0.8 * 4001 < run.cable_t.size < 4001
    assert np.all(np.diff(run.pose_t) >= 0.01 - 1e-9)
    # latency: the stamped pose is the true one 20 ms earlier (+ 1 mm noise)
    i = np.searchsorted(res.t, run.pose_t[50] - 0.02)
    assert np.linalg.norm(run.pose[50] - res.p[i]) < 5e-3
    k = np.searchsorted(res.t, run.cable_t)
    assert np.std(run.tension - res.tension[k]) == pytest.approx(0.5, rel=0.1)
    np.testing.assert_allclose(run.command, res.command[np.searchsorted(res.t, run.command_t)])


def test_friction_compensation_reduces_tracking_error_and_estimates_converge(p3):
    from cableid.model.robot import StribeckFriction

    fr = StribeckFriction(static_neg=-15.0, coulomb_neg=-25.0, static_pos=15.0, coulomb_pos=25.0,
                          viscous=60.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                          deadband=0.002)
    plant = p3.with_friction([fr] * 3)
    traj = StopGo(np.array([[0, 0], [3, -3], [-2, -4], [2, 2], [0, 0], [3, -3], [-2, -4]]),
                  move=3.0, dwell=1.0)
    g = Gains(kb=2.0)
    off = simulate(plant, p3, controller="ba", estimator="none", trajectory=traj, duration=24.0,
                   gains=g)
    on = simulate(plant, p3, controller="ba", estimator="none", trajectory=traj, duration=24.0,
                  gains=g,
                  compensation=True)
    s_off, s_on = off.summary, on.summary
    assert s_on["l2_error"] < 0.5 * s_off["l2_error"]
    np.testing.assert_allclose(on.friction_theta[-1], np.tile(fr.theta, (3, 1)), rtol=0.1,
                               atol=2.0)


def test_monte_carlo_matches_single_runs(p3):
    mc = monte_carlo(p3, controller="pda", estimator="rls", n_runs=3, anchor_std=0.2,
                     duration=6.0, seed=5)
    assert mc.metrics.shape == (3, 8)
    for r in range(3):
        model = p3.with_anchors(p3.anchors + mc.anchor_errors[r])
        s = simulate(p3, model, controller="pda", estimator="rls", duration=6.0).summary
        for q, key in enumerate(CONTRACT_KEYS):
            assert mc.metrics[r, q] == pytest.approx(s[key], rel=1e-9, abs=1e-9), key
    assert len(mc.to_pandas()) == 3


def test_calibrated_model_beats_nominal_in_closed_loop(p3, m3):
    # with the thesis' soft gains (Kp = 5 N/m) a 1 mm anchor error already leaks ~0.1 N of
    # internal tension: 2 cm of offset; the nominal 0.25-0.75 m errors give ~1 m
    calibrated = p3.with_anchors(p3.anchors + 0.001)
    v = validate(p3, m3, calibrated, duration=20.0)
    s = v.summary
    assert s["improvement.final_error"] > 10
    assert s["nominal.final_anchor_error"] == pytest.approx(0.7906, abs=1e-3)
    df = v.to_pandas()
    assert list(df.index)[0] == "l2_error"
    assert df.loc["final_error", "improvement"] == s["improvement.final_error"]


def test_specialised_rk4_loop_equals_the_generic_one(p3, m3):
    # the thesis' 3-cable robot runs a loop compiled with n, d constant; any other shape the
    # generic loop (which calls the right-hand side): both must give the same numbers
    from cableid.simulation import _kernel as K
    from cableid.simulation.core import _setup

    s = _setup(p3, m3, "smsata", "rls", duration=2.0, trajectory=Excitation())
    runs = []
    for loop in (K._rk4_loop_3x2, K._rk4_loop_any):
        X = s.X0.copy()
        S = np.zeros((4, X.size))
        S[0] = X
        Xs = np.empty((s.nsteps + 1, X.size))
        As = np.empty((s.nsteps + 1, s.layout.alg_size))
        out = np.empty(8)
        loop(X, s.nsteps, s.dt, *s.args, S, np.empty(K.ws_size(s.layout.n, s.layout.d)), Xs,
             As, out)
        runs.append((Xs, As, out))
    for a, b in zip(*runs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    Xs, As = K.run_rk4(s.X0, s.nsteps, s.dt, *s.args)
    np.testing.assert_array_equal(Xs, runs[0][0])
    np.testing.assert_array_equal(As, runs[0][1])


def test_monte_carlo_threads_do_not_change_results(p3):
    kw = dict(controller="pda", estimator="rls", n_runs=4, anchor_std=0.2, duration=2.0, seed=7)
    a = monte_carlo(p3, **kw)
    b = monte_carlo(p3, **kw, threads=1)
    np.testing.assert_array_equal(a.metrics, b.metrics)
    assert b.info["threads"] == 1 and a.info["threading_layer"] in ("tbb", "omp", "workqueue")
    with pytest.raises(SimulationError, match="threads"):
        monte_carlo(p3, n_runs=2, duration=1.0, threads=0)


def test_monte_carlo_on_numbas_bundled_threading_layer_from_two_threads():
    # a plain pip install may have neither TBB nor OpenMP: numba then uses its bundled
    # workqueue layer, which aborts on concurrent parallel launches unless they are serialised
    import subprocess
    import sys

    code = """
import threading, numpy as np
from conftest import make_robot, THESIS_3_ACTUAL
from cableid.simulation import monte_carlo
p3 = make_robot(THESIS_3_ACTUAL)
out = {}
def go(k):
    out[k] = monte_carlo(p3, n_runs=4, anchor_std=0.2, duration=1.0, seed=3)
ts = [threading.Thread(target=go, args=(k,)) for k in range(2)]
[t.start() for t in ts]
[t.join() for t in ts]
assert np.array_equal(out[0].metrics, out[1].metrics)
print(out[0].info["threading_layer"])
"""
    import os
    from pathlib import Path

    env = dict(os.environ, NUMBA_THREADING_LAYER="workqueue", NUMBA_NUM_THREADS="2")
    here = Path(__file__).resolve().parent
    env["PYTHONPATH"] = os.pathsep.join([str(here), env.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=600, cwd=here.parent)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "workqueue"


def test_compiled_dormand_prince_is_scipys_rk45(p3, m3):
    # same algorithm as solve_ivp(method="RK45"): equal up to rounding
    from scipy.integrate import solve_ivp

    from cableid.simulation import _kernel as K
    from cableid.simulation.core import _setup

    s = _setup(p3, m3, "ba", "rls", duration=2.0, integrator="dopri")
    T = np.arange(s.nsteps + 1) * s.dt
    sol = solve_ivp(lambda t, X: K.deriv_only(t, X, s.dt, *s.args), (0.0, T[-1]), s.X0,
                    method="RK45", t_eval=T, rtol=1e-6, atol=1e-8)
    Xs, status = K.run_dopri(s.X0, T, 1e-6, 1e-8, s.dt, *s.args)
    assert status == 0
    np.testing.assert_allclose(Xs[:, :2], sol.y.T[:, :2], atol=1e-9)
    np.testing.assert_allclose(Xs, sol.y.T, rtol=1e-6, atol=1e-8)
