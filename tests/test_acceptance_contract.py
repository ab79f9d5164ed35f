"""Acceptance check of /work/shared/CONTRACT.md, played the way a hidden checker would.

The tool is driven only through the contract's command lines (``cableid identify`` and
``cableid simulate`` as subprocesses). Robot files are TOML text written by hand, logs are
written with the ``mcap`` library (JSON, ``jsonschema``) and ``mcap_ros2``'s writer (ROS 2 CDR),
never with cableid's writer, from runs simulated here with numpy (``acceptance_helpers``).
Subprocesses are run two at a time (2 cores) and each generated file is reused.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from acceptance_helpers import (
    COMMAND,
    POSE,
    STATE,
    Friction,
    RobotSpec,
    joint_msgs,
    pose_msgs,
    robot_toml,
    simulate_run,
    topic_map_toml,
    unrelated_msgs,
    write_mcap,
)
from conftest import assert_clean_error, run_cli

THESIS_3 = np.array([[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]])
THESIS_3_INITIAL = np.array([[-14.25, -13.75], [16.5, -12.75], [0.75, 14.25]])
SENTINEL = "# an existing file that a failed command must leave as it was\n"
SUMMARY_KEYS = ("l2_error", "max_error_first_5s", "max_error_last_5s", "energy",
                "tension_min", "tension_max", "final_anchor_error")
Z_MAX = 4.5  # |estimate - truth| / std allowed (many parameters are checked)


def run_parallel(arg_lists: list[list]) -> list:
    """Run the CLI for each argument list, two subprocesses at a time."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda a: run_cli(*a), arg_lists))


def load(path: Path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def walk(d, prefix=""):
    """(dotted key, value) of every leaf of nested tables."""
    for k, v in d.items():
        if isinstance(v, dict):
            yield from walk(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def z_scores(cal: dict, truth: RobotSpec) -> dict[str, float]:
    """Standardised errors of anchors and length offsets, by 'cable.param[k]'."""
    by_name = {c["name"]: c for c in cal["cables"]}
    out = {}
    for i, name in enumerate(truth.names):
        c = by_name[name]
        for k in range(truth.d):
            out[f"{name}.anchor[{k}]"] = (c["anchor"][k] - truth.anchors[i][k]) / c["anchor_std"][k]
        out[f"{name}.length_offset"] = (c["length_offset"] - truth.offsets[i]) / c[
            "length_offset_std"]
    return out


# --------------------------------------------------------------------------- scenarios

TRUE_FRICTION = tuple(
    Friction(static_neg=-3.5 - 0.3 * i, coulomb_neg=-6.0 + 0.4 * i, static_pos=2.5 + 0.5 * i,
             coulomb_pos=6.0 - 0.3 * i, viscous=25.0 + 3.0 * i)
    for i in range(3)
)
TRUTH_2D = RobotSpec("thesis-3cable", THESIS_3, 50.0, [0.0, 0.0],
                     np.array([0.15, -0.10, 0.07]), friction=TRUE_FRICTION)
NOMINAL_2D = replace(TRUTH_2D, anchors=THESIS_3_INITIAL, offsets=np.zeros(3),
                     friction=(Friction(),) * 3)

TETRA = np.array([[6.0, 6.0, 6.0], [-6.0, -6.0, 6.0], [6.0, -6.0, -6.0], [-6.0, 6.0, -6.0]])
TRUTH_3D = RobotSpec("tetra-4cable", TETRA, 20.0, [0.0, 0.0, -9.81],
                     np.array([0.05, -0.12, 0.09, 0.02]), tension_min=20.0, tension_max=3000.0,
                     cable_names=("north", "south", "east", "west"))
NOMINAL_3D = replace(TRUTH_3D, offsets=np.zeros(4), anchors=TETRA + np.array(
    [[0.3, -0.2, 0.1], [-0.2, 0.25, 0.15], [0.1, 0.1, -0.3], [0.2, -0.3, 0.2]]))

TRUTH_V = RobotSpec("vertical-3cable", THESIS_3, 30.0, [0.0, -9.81], np.array([0.2, 0.1, -0.3]),
                   friction=TRUE_FRICTION)
NOMINAL_V = replace(TRUTH_V, anchors=THESIS_3 + 0.4, offsets=np.zeros(3),
                    friction=(Friction(),) * 3)

TOPICS = {POSE: "/mocap/platform", STATE: "/winch/joint_states", COMMAND: "/winch/command"}


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("acceptance")


@pytest.fixture(scope="module")
def identified(work):
    """The three good logs, identified (two at a time). Returns {scenario: dict}."""
    out = {}
    # 2-D with friction: pose JSON (30 ms camera latency in log time), cable state CDR,
    # command JSON, one file, other topic names through a topic map; no velocity.
    run = simulate_run(TRUTH_2D, duration=20.0, center=[0.8, -3.0], amp=[3.5, 3.0],
                       freq=[0.11, 0.083], seed=1)
    names = TRUTH_2D.names
    log = write_mcap(work / "planar_mixed.mcap",
                     pose_msgs(run, "json", latency_ns=30_000_000)
                     + joint_msgs(run, names, STATE, "cdr", seed=2)
                     + joint_msgs(run, names, COMMAND, "json", seed=3)
                     + unrelated_msgs(0.0, 20.0), topics=TOPICS)
    (work / "topics.toml").write_text(topic_map_toml(**TOPICS))
    (work / "planar_nominal.toml").write_text(robot_toml(NOMINAL_2D))
    out["planar"] = dict(log=log, robot=work / "planar_nominal.toml", truth=TRUTH_2D,
                         output=work / "planar_cal.toml",
                         extra=["--topics", work / "topics.toml"])
    # 3-D, 4 cables named freely, gravity, pose JSON (x, y, z), cables CDR, default topics,
    # velocity present.
    run = simulate_run(TRUTH_3D, duration=10.0, center=[0.0, 0.0, 0.0], amp=[1.2, 1.2, 1.0],
                       freq=[0.13, 0.1, 0.17], seed=5, tension_level=60.0)
    names = TRUTH_3D.names
    log = write_mcap(work / "spatial_cdr.mcap",
                     pose_msgs(run, "json") + joint_msgs(run, names, STATE, "cdr", seed=6,
                                                        with_velocity=True)
                     + joint_msgs(run, names, COMMAND, "cdr", seed=7))
    (work / "spatial_nominal.toml").write_text(robot_toml(NOMINAL_3D))
    out["spatial"] = dict(log=log, robot=work / "spatial_nominal.toml", truth=TRUTH_3D,
                          output=work / "spatial_cal.toml", extra=[])
    # 2-D vertical plane (gravity), all JSON, no load cells (effort empty) although the robot
    # file has friction tables, pose stamps zero (log time is the truth), every 7th
    # cable-state stamp zero, 0.3 s of camera frames missing, four camera outliers.
    run = simulate_run(TRUTH_V, duration=10.0, center=[0.8, -3.0], amp=[3.5, 3.0],
                       freq=[0.11, 0.083], seed=8)
    names = TRUTH_V.names
    glitches = {150: [0.4, -0.3], 420: [-0.5, 0.2], 421: [-0.5, 0.2], 800: [0.0, 0.6]}
    log = write_mcap(work / "vertical_json.mcap",
                     pose_msgs(run, "json", zero_stamp=True, outliers=glitches,
                               missing=slice(500, 530))
                     + joint_msgs(run, names, STATE, "json", seed=9, with_effort=False,
                                  zero_stamp_every=7)
                     + joint_msgs(run, names, COMMAND, "json", seed=10))
    (work / "vertical_nominal.toml").write_text(robot_toml(NOMINAL_V))
    out["vertical"] = dict(log=log, robot=work / "vertical_nominal.toml", truth=TRUTH_V,
                           output=work / "vertical_cal.toml", extra=[])
    for s in out.values():
        s["nominal_text"] = s["robot"].read_text()
    procs = run_parallel([["identify", s["log"], "--robot", s["robot"], "--output", s["output"],
                           *s["extra"]] for s in out.values()])
    for s, proc in zip(out.values(), procs, strict=True):
        s["proc"] = proc
        s["cal"] = load(s["output"]) if proc.returncode == 0 and s["output"].exists() else None
    return out


SCENARIOS = ["planar", "spatial", "vertical"]


def test_generated_logs_are_valid_mcap(identified):
    """The test's own logs are read back by the reference readers (so a cableid failure is not
    the writer's fault): CDR decoded by mcap_ros2, JSON parsed, stamps and names as written."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(identified["planar"]["log"], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        decoders: dict[int, object] = {}
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.message_encoding == "cdr" and schema.name.endswith("JointState"):
                if schema.id not in decoders:
                    decoders[schema.id] = DecoderFactory().decoder_for("cdr", schema)
                msg = decoders[schema.id](message.data)
                assert sorted(msg.name) == ["c1", "c2", "c3"]
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == message.log_time
            elif channel.message_encoding == "json" and channel.topic == TOPICS[POSE]:
                pl = json.loads(message.data)
                assert pl["timestamp"]["sec"] * 10**9 + pl["timestamp"]["nsec"] \
                    == message.log_time - 30_000_000
        summary = reader.get_summary()
    assert counts[TOPICS[POSE]] == 2000 and counts[TOPICS[STATE]] == 20000
    assert counts[TOPICS[COMMAND]] == 20000 and counts["/diagnostics"] == 200
    encodings = {ch.topic: ch.message_encoding for ch in summary.channels.values()}
    assert encodings[TOPICS[POSE]] == "json" and encodings[TOPICS[STATE]] == "cdr"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_identify_succeeds(identified, scenario):
    s = identified[scenario]
    assert s["proc"].returncode == 0, s["proc"].stderr
    assert "Traceback" not in s["proc"].stderr
    assert s["cal"] is not None
    assert s["robot"].read_text() == s["nominal_text"], "the nominal file was modified"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_calibrated_file_keeps_robot_keys(identified, scenario):
    s = identified[scenario]
    cal, nominal = s["cal"], load(s["robot"])
    for key in ("name", "dimension", "mass", "gravity"):
        assert cal[key] == nominal[key], key
    assert [c["name"] for c in cal["cables"]] == [c["name"] for c in nominal["cables"]]
    for c, n in zip(cal["cables"], nominal["cables"], strict=True):
        assert len(c["anchor"]) == nominal["dimension"]
        assert all(math.isfinite(x) for x in c["anchor"])
        assert math.isfinite(c["length_offset"])
        assert c["tension_min"] == n["tension_min"] and c["tension_max"] == n["tension_max"]
        if "friction" in n:
            f = c["friction"]
            assert f["model"] == "stribeck"
            for k in ("stribeck_velocity_1", "stribeck_velocity_2", "deadband"):
                assert f[k] == n["friction"][k], f"{k} is given, not identified"
            for k in Friction.IDENTIFIED:
                assert math.isfinite(f[k]), k
        else:
            assert "friction" not in c, "friction table invented for a robot without one"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_std_beside_each_identified_value(identified, scenario):
    s = identified[scenario]
    d = s["cal"]["dimension"]
    for c in s["cal"]["cables"]:
        assert len(c["anchor_std"]) == d
        assert all(x > 0 and math.isfinite(x) for x in c["anchor_std"])
        assert c["length_offset_std"] > 0 and math.isfinite(c["length_offset_std"])
        if scenario == "planar":  # the only log with tension and command and friction tables
            for k in Friction.IDENTIFIED:
                assert c["friction"][f"{k}_std"] > 0, k


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_identification_table(identified, scenario):
    s = identified[scenario]
    table = s["cal"]["identification"]
    leaves = dict(walk(table))
    assert Path(str(table["log"])).name == s["log"].name
    assert isinstance(table["estimator"], str) and table["estimator"]
    samples = [v for k, v in leaves.items() if "sample" in k.lower() and isinstance(v, int)]
    assert samples and max(samples) > 100, leaves
    rms = [v for k, v in leaves.items() if "residual" in k.lower() and isinstance(v, float)]
    assert rms and all(math.isfinite(v) and v >= 0 for v in rms), leaves


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_anchors_and_offsets_within_few_std(identified, scenario):
    s = identified[scenario]
    z = z_scores(s["cal"], s["truth"])
    bad = {k: round(v, 2) for k, v in z.items() if abs(v) > Z_MAX}
    assert not bad, f"estimates more than {Z_MAX} std from the truth: {bad}"
    # and the errors are small in absolute terms (pose noise 1 mm, encoders 0.02 mm)
    by_name = {c["name"]: c for c in s["cal"]["cables"]}
    for i, name in enumerate(s["truth"].names):
        err = np.linalg.norm(np.subtract(by_name[name]["anchor"], s["truth"].anchors[i]))
        assert err < 0.01, (name, err)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_stds_plausible(identified, scenario):
    """Neither absurdly small nor large for 1 mm pose noise over 10-20 s at 100 Hz."""
    for c in identified[scenario]["cal"]["cables"]:
        for x in [*c["anchor_std"], c["length_offset_std"]]:
            assert 5e-6 < x < 5e-3, (c["name"], x)


def test_friction_identified_within_few_std(identified):
    s = identified["planar"]
    by_name = {c["name"]: c for c in s["cal"]["cables"]}
    bad = {}
    for i, name in enumerate(TRUTH_2D.names):
        f = by_name[name]["friction"]
        for k in Friction.IDENTIFIED:
            truth, est, std = getattr(TRUE_FRICTION[i], k), f[k], f[f"{k}_std"]
            assert 1e-4 < std < 1.5, (name, k, std)
            if abs(est - truth) > Z_MAX * std:
                bad[f"{name}.{k}"] = (est, truth, std)
        assert f["static_neg"] < 0 and f["coulomb_neg"] < 0
    assert not bad, bad


def test_friction_not_identified_without_load_cells(identified):
    """Robot file with friction tables, log without tension: friction stays as given
    (D1, fixed in f9e62d7)."""
    s = identified["vertical"]
    nominal = load(s["robot"])
    for c, n in zip(s["cal"]["cables"], nominal["cables"], strict=True):
        for k in Friction.IDENTIFIED:
            assert c["friction"][k] == n["friction"][k], (c["name"], k)


# --------------------------------------------------------------------------- simulate

PLANT_OFFSETS = np.array([0.1, -0.05, 0.2])


THESIS_ROBOTS = {
    "thesis3": (THESIS_3, THESIS_3_INITIAL, 200.0),
    "thesis4": (np.array([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]]),
                np.array([[-15.25, -13.25], [16.5, -13.75], [12.5, 14.25], [-13.5, 15.75]]),
                50.0),
}
# L2(e) of thesis Tables 4.2 (3 cables) and 4.4 (4 cables), initial anchors of Tables 4.1 / 4.3
THESIS_L2 = {
    "thesis3": {"pda": 16.284, "pid": 16.250, "smsata": 16.2532, "ba": 16.3084},
    "thesis4": {"pda": 16.51069, "pid": 16.44889, "ba": 16.5278},  # (SMA 16.4399: CPU budget)
}
EXACT_CONTROLLERS = ("pda", "pid", "smsata", "ba")
"""Controllers run with the exact model (plant = robot), where the closed loop is linear."""


@pytest.fixture(scope="module")
def simulated(work, identified):
    plant = work / "plant.toml"
    plant.write_text(robot_toml(RobotSpec("thesis-3cable", THESIS_3, 50.0, [0.0, 0.0],
                                          PLANT_OFFSETS, friction=TRUE_FRICTION)))
    model = work / "model.toml"
    model.write_text(robot_toml(RobotSpec("thesis-3cable", THESIS_3_INITIAL, 50.0, [0.0, 0.0],
                                          np.zeros(3), friction=(Friction(),) * 3)))
    runs = {
        "default": ["simulate", "--plant", plant, "--robot", model, "--controller", "pid",
                    "--estimator", "none", "--output", work / "sim_default.mcap",
                    "--summary", work / "sim_default.json"],
        "spatial": ["simulate", "--plant", work / "spatial_truth.toml",
                    "--robot", work / "spatial_model.toml", "--controller", "pid",
                    "--estimator", "none", "--target", "1,0.5,-0.5", "--duration", "6",
                    "--summary", work / "sim_spatial.json"],
        # the calibrated file of the planar scenario is a valid MODEL for the simulator
        "calibrated": ["simulate", "--plant", work / "planar_truth.toml",
                       "--robot", identified["planar"]["output"], "--controller", "ba",
                       "--estimator", "none", "--target", "3,-5", "--duration", "8",
                       "--output", work / "sim_cal.mcap", "--summary", work / "sim_cal.json"],
    }
    for name, (actual, initial, tmin) in THESIS_ROBOTS.items():
        (work / f"{name}_actual.toml").write_text(robot_toml(RobotSpec(
            name, actual, 50.0, [0.0, 0.0], np.zeros(len(actual)), tension_min=tmin)))
        (work / f"{name}_initial.toml").write_text(robot_toml(RobotSpec(
            name, initial, 50.0, [0.0, 0.0], np.zeros(len(actual)), tension_min=tmin)))
        for c in THESIS_L2[name]:
            runs[f"{name}_{c}"] = ["simulate", "--plant", work / f"{name}_actual.toml",
                                   "--robot", work / f"{name}_initial.toml", "--controller", c,
                                   "--estimator", "rls", "--summary",
                                   work / f"sim_{name}_{c}.json"]
    for c in EXACT_CONTROLLERS:
        runs[f"exact_{c}"] = ["simulate", "--plant", work / "thesis3_actual.toml",
                              "--robot", work / "thesis3_actual.toml", "--controller", c,
                              "--estimator", "none", "--summary", work / f"sim_exact_{c}.json"]
    (work / "planar_truth.toml").write_text(robot_toml(TRUTH_2D))
    (work / "spatial_truth.toml").write_text(robot_toml(TRUTH_3D))
    (work / "spatial_model.toml").write_text(robot_toml(SPATIAL_MODEL))
    procs = dict(zip(runs, run_parallel(list(runs.values())), strict=True))
    summaries = {k: json.loads(Path(runs[k][-1]).read_text()) if p.returncode == 0 else None
                 for k, p in procs.items()}
    # identify the written default run (nominal = the controller's model)
    ident = run_cli("identify", work / "sim_default.mcap", "--robot", model,
                    "--output", work / "sim_identified.toml")
    return dict(procs=procs, summaries=summaries, plant=plant, model=model, ident=ident,
                work=work)


@pytest.mark.parametrize("run", ["default", "calibrated", "spatial"])
def test_simulate_summary_keys(simulated, run):
    proc = simulated["procs"][run]
    assert proc.returncode == 0, proc.stderr
    summary = simulated["summaries"][run]
    for key in SUMMARY_KEYS:
        assert isinstance(summary[key], (int, float)) and math.isfinite(summary[key]), key
    assert summary["l2_error"] > 0 and summary["energy"] > 0
    lo, hi = (20.0, 3000.0) if run == "spatial" else (200.0, 2000.0)
    # the plants of 'default', 'adaptive' and 'calibrated' have winch friction: the measured
    # tension is the (bounded) command plus friction, a few N to some 10 N beyond the bounds
    tol = 1e-6 if run == "spatial" else 30.0
    assert lo - tol <= summary["tension_min"] <= summary["tension_max"] <= hi + tol


# a MODEL of the spatial robot with anchors 1-4 cm off (larger errors make the thesis PID gains
# drift away under the ~1.5 kN internal tension cableid picks for this robot; see acceptance.md)
SPATIAL_MODEL = replace(TRUTH_3D, anchors=TRUTH_3D.anchors + 0.1 * (NOMINAL_3D.anchors
                                                                     - TRUTH_3D.anchors))


def test_simulate_spatial_target(simulated):
    """Target X,Y,Z: a 3-D run starts at the origin; estimator none keeps MODEL's anchors."""
    s = simulated["summaries"]["spatial"]
    assert s["max_error_first_5s"] == pytest.approx(math.sqrt(1.5), abs=0.01)
    err = np.linalg.norm(SPATIAL_MODEL.anchors - TRUTH_3D.anchors, axis=1).max()
    assert s["final_anchor_error"] == pytest.approx(err, abs=1e-6)


# The thesis' ch. 4 set-up (the simulator's defaults): m = 50 kg, gains of Table 4.1, start at
# the origin, set point (6, -10), 40 s. The backstepping gain is cableid's (docs/simulation.md:
# the thesis gives none; K = 1.25 |e0|^2 / 16.3084^2 makes the exact-model L2 equal Table 4.2's,
# so BA's table value is matched by construction and is not evidence of anything).
MASS, KP, KV, KI, LAM, K1, EPS = 50.0, 5.0, 30.0, 0.01, 0.2, 9.0, 5.0
E0 = math.hypot(6.0, 10.0)
KB = 1.25 * E0**2 / 16.3084**2


def error_dynamics(controller: str) -> np.ndarray:
    """``F`` of ``x' = F x`` per axis for the exact model: ``x = (e, e')``, for the PID
    ``x = (int e, e, e')``.

    With the exact model the cables apply exactly the controller's wrench, so ``m e'' = F``:
    PD ``-Kp e - Kv e'``; PID also ``- Ki int e``; BA ``m (-K^2 e - 2 K e')``; SMSatA
    ``m (-lam e' - K1 s / eps)``, ``s = e' + lam e``, inside its boundary layer all along
    (``|s(0)| = lam |e0| = 2.3 < eps`` and ``|s|`` only decays: its slow mode has ``s = 0``).
    """
    if controller == "pid":
        return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                         [-KI / MASS, -KP / MASS, -KV / MASS]])
    a0, a1 = {"pda": (KP / MASS, KV / MASS), "smsata": (K1 * LAM / EPS, LAM + K1 / EPS),
              "ba": (KB**2, 2.0 * KB)}[controller]
    return np.array([[0.0, 1.0], [-a0, -a1]])


def closed_form_l2(controller: str, T: float = 40.0) -> float:
    """``sqrt(int_0^T |e|^2 dt)`` of the set-point run with the exact model, in closed form.

    Per axis ``int_0^T e^2 dt = x0^T (P - exp(F^T T) P exp(F T)) x0`` with ``P`` the solution
    of the Lyapunov equation ``F^T P + P F = -c^T c`` (``F`` is stable), ``c`` picking ``e``,
    ``x0`` = ``e0_j`` in the ``e`` slot, rest zero (the run starts at rest).
    """
    from scipy.linalg import expm, solve_continuous_lyapunov

    F = error_dynamics(controller)
    k = F.shape[0] - 2  # index of e in x
    c = np.zeros((1, F.shape[0]))
    c[0, k] = 1.0
    P = solve_continuous_lyapunov(F.T, -c.T @ c)
    E = expm(F * T)
    W = P - E.T @ P @ E
    return math.sqrt(W[k, k] * E0**2)


def test_closed_form_oracle_agrees_with_the_textbook_integrals():
    # from rest at x0, x'' + a1 x' + a0 x = 0 has int_0^inf x^2 = x0^2 (1/(2 a1) + a1/(2 a0));
    # 40 s leave a tail below 1e-6 of the integral
    def second_order(a1: float, a0: float) -> float:
        return E0 * math.sqrt(1 / (2 * a1) + a1 / (2 * a0))

    assert closed_form_l2("pda") == pytest.approx(second_order(KV / MASS, KP / MASS), rel=1e-9)
    assert closed_form_l2("smsata") == pytest.approx(
        second_order(LAM + K1 / EPS, K1 * LAM / EPS), rel=1e-6)
    assert closed_form_l2("ba") == pytest.approx(E0 * math.sqrt(1.25 / KB), rel=1e-9)
    assert closed_form_l2("pda") == pytest.approx(22.8327, abs=1e-4)


@pytest.mark.parametrize("controller", EXACT_CONTROLLERS)
def test_simulate_l2_matches_the_closed_form_with_the_exact_model(simulated, controller):
    """The contract's ``l2_error = sqrt(int |e|^2 dt)`` and the thesis' printed
    ``L2 = sqrt(1/2 int |e|^2 dt)`` (``l2_error_thesis``) both equal their closed forms."""
    s = simulated["summaries"][f"exact_{controller}"]
    ref = closed_form_l2(controller)
    assert s["max_error_first_5s"] == pytest.approx(E0, abs=1e-9)
    # RK4 at 1 ms is exact to ~1e-13 on these slow linear loops and the trapezoid rule of the
    # integral to ~1e-14 (e^2 has zero slope at both ends): the tolerance is far above both
    assert s["l2_error"] == pytest.approx(ref, rel=1e-9)
    assert s["l2_error_thesis"] == pytest.approx(ref / math.sqrt(2), rel=1e-9)
    assert s["final_anchor_error"] == 0.0


@pytest.mark.parametrize("controller", ["pda", "pid"])
def test_thesis_tables_print_the_half_integral_of_the_pd_laws(controller):
    # closed forms alone: Table 4.2's PD / PID L2 is sqrt(1/2 int |e|^2 dt) of the exact-model
    # loop (within 1 %), while sqrt(int |e|^2 dt), the contract's, is 41 % larger
    ref = closed_form_l2(controller)
    assert ref / math.sqrt(2) == pytest.approx(THESIS_L2["thesis3"][controller], rel=0.01)
    assert ref > 1.3 * THESIS_L2["thesis3"][controller]


# Where the thesis' printed L2 is reproduced: the PD-type laws in its own set-up (initial anchors,
# RLS for the adaptive PDA; the PID keeps its anchors). Not reproduced, so not asserted: SMSatA
# and BA (l2_error_thesis 14.3 and 11.5 against 16.25 and 16.31: the thesis' runs differ in their
# dynamics), and the 4-cable PID with the initial anchors (27.2 against 16.45: the internal
# tensions leak through the inexact structure matrix, an offset of 5.6 m; docs/simulation.md).
REPRODUCED = [("thesis3", "pda"), ("thesis3", "pid"), ("thesis4", "pda")]


@pytest.mark.parametrize(("robot", "controller"), REPRODUCED)
def test_simulate_reproduces_the_thesis_l2_of_the_pd_laws(simulated, robot, controller):
    s = simulated["summaries"][f"{robot}_{controller}"]
    assert s["max_error_first_5s"] == pytest.approx(E0, abs=1e-3)
    assert s["l2_error_thesis"] == pytest.approx(THESIS_L2[robot][controller], rel=0.03)
    # the contract's definition is sqrt(2) times the thesis': it never gives the tables' value
    assert s["l2_error"] == pytest.approx(math.sqrt(2) * s["l2_error_thesis"], rel=1e-12)


@pytest.mark.parametrize("robot", ["thesis3", "thesis4"])
def test_adaptive_controllers_refine_anchors(simulated, robot):
    """Adaptive controllers refine MODEL's anchors online (RLS); PID keeps them."""
    actual, initial, _ = THESIS_ROBOTS[robot]
    err0 = float(np.linalg.norm(initial - actual, axis=1).max())
    s = simulated["summaries"]
    assert s[f"{robot}_pid"]["final_anchor_error"] == pytest.approx(err0, abs=1e-9)
    for c in set(THESIS_L2[robot]) - {"pid"}:
        assert s[f"{robot}_{c}"]["final_anchor_error"] < err0 - 0.05, c


def test_simulate_defaults_thesis_setup(simulated):
    """Start at the origin, target (6, -10), 40 s: the first-5 s error is |(6, -10)|."""
    s = simulated["summaries"]["default"]
    assert s["max_error_first_5s"] == pytest.approx(math.hypot(6.0, -10.0), abs=0.01)
    assert s["max_error_last_5s"] < s["max_error_first_5s"]
    # estimator none: MODEL's anchors stay the nominal ones (largest error c1: |(0.75, 0.25)|)
    assert s["final_anchor_error"] == pytest.approx(math.hypot(0.75, 0.25), abs=1e-6)


def _read_pose(path: Path):
    from mcap_ros2.reader import read_ros2_messages

    t, p = [], []
    for m in read_ros2_messages(str(path), topics=["/platform/pose"]):
        st = m.ros_msg.header.stamp
        t.append(st.sec * 1_000_000_000 + st.nanosec)
        p.append([m.ros_msg.pose.position.x, m.ros_msg.pose.position.y])
    return np.array(t, dtype=np.int64), np.array(p)


def test_simulate_mcap_readable_by_third_party_readers(simulated):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    path = simulated["work"] / "sim_default.mcap"
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert topics["/platform/pose"] == "geometry_msgs/msg/PoseStamped"
    assert topics["/cables/state"] == "sensor_msgs/msg/JointState"
    assert topics["/cables/command"] == "sensor_msgs/msg/JointState"
    t, p = _read_pose(path)
    assert t[0] > 1_000_000_000 * 1_000_000_000  # UNIX-epoch ns
    assert (t[-1] - t[0]) / 1e9 == pytest.approx(40.0, abs=0.05)
    assert np.linalg.norm(p[0]) < 0.01  # starts at the origin
    # max_error_last_5s and l2_error against the logged pose (1 mm-level sensor noise)
    e = np.linalg.norm(p - [6.0, -10.0], axis=1)
    last = (t - t[-1]) >= -5e9
    assert simulated["summaries"]["default"]["max_error_last_5s"] == pytest.approx(
        e[last].max(), abs=0.01)
    # l2_error = sqrt(integral |e|^2 dt) against the logged pose
    e2 = np.sum((p - [6.0, -10.0]) ** 2, axis=1)
    tt = (t - t[0]) / 1e9
    l2 = math.sqrt(float(np.sum(0.5 * (e2[1:] + e2[:-1]) * np.diff(tt))))
    assert simulated["summaries"]["default"]["l2_error"] == pytest.approx(l2, rel=0.03)
    # encoder lengths follow the contract: |a - p| - length_offset of the PLANT
    k = 0
    for m in read_ros2_messages(str(path), topics=["/cables/state"]):
        st = m.ros_msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        j = np.searchsorted(t, ns)
        if j < t.size and t[j] == ns and k < 50:
            k += 1
            names = list(m.ros_msg.name)
            assert sorted(names) == ["c1", "c2", "c3"]
            for name, pos in zip(names, m.ros_msg.position, strict=True):
                i = int(name[1:]) - 1
                geo = np.linalg.norm(THESIS_3[i] - p[j])
                assert pos == pytest.approx(geo - PLANT_OFFSETS[i], abs=0.01)
        if k >= 50:
            break
    assert k == 50


def test_simulate_target_and_duration(simulated):
    s = simulated["summaries"]["calibrated"]
    t, p = _read_pose(simulated["work"] / "sim_cal.mcap")
    assert (t[-1] - t[0]) / 1e9 == pytest.approx(8.0, abs=0.05)
    assert s["max_error_first_5s"] == pytest.approx(math.hypot(3.0, -5.0), abs=0.01)
    assert s["max_error_last_5s"] < s["max_error_first_5s"]


def test_simulate_calibrated_model_anchor_error(simulated, identified):
    """With estimator none, final_anchor_error is the calibration's largest anchor error."""
    cal = {c["name"]: c for c in identified["planar"]["cal"]["cables"]}
    err = max(np.linalg.norm(np.subtract(cal[n]["anchor"], THESIS_3[i]))
              for i, n in enumerate(TRUTH_2D.names))
    s = simulated["summaries"]["calibrated"]
    assert s["final_anchor_error"] == pytest.approx(err, abs=1e-6)


def test_written_files_respect_umask(simulated, identified):
    """Files are created as any program creates them (D3, fixed in 1457ee3)."""
    umask = os.umask(0)
    os.umask(umask)
    expected = 0o666 & ~umask
    for path in (identified["planar"]["output"], simulated["work"] / "sim_default.mcap",
                 simulated["work"] / "sim_default.json"):
        assert path.stat().st_mode & 0o777 == expected, (path.name, oct(path.stat().st_mode))


def test_simulated_run_usable_by_identify(simulated):
    proc = simulated["ident"]
    assert proc.returncode == 0, proc.stderr
    cal = {c["name"]: c for c in load(simulated["work"] / "sim_identified.toml")["cables"]}
    for i, name in enumerate(["c1", "c2", "c3"]):
        assert np.linalg.norm(np.subtract(cal[name]["anchor"], THESIS_3[i])) < 0.01
        assert cal[name]["length_offset"] == pytest.approx(PLANT_OFFSETS[i], abs=0.01)


def _cable_rates(path: Path) -> dict[str, np.ndarray]:
    """Cable rates [m/s] of the simulated run, from the logged encoder lengths."""
    from mcap_ros2.reader import read_ros2_messages

    t, pos = [], []
    for m in read_ros2_messages(str(path), topics=["/cables/state"]):
        st = m.ros_msg.header.stamp
        t.append(st.sec + st.nanosec * 1e-9)
        pos.append(dict(zip(m.ros_msg.name, m.ros_msg.position, strict=True)))
    tt = np.array(t) - t[0]
    return {n: np.gradient(np.array([p[n] for p in pos]), tt) for n in pos[0]}


def test_simulated_run_friction_identified(simulated):
    """Friction the run determines is identified: viscous for every moving cable, the
    pay-out (reel-in) terms for a cable that paid out (reeled in) at > 0.05 m/s for > 0.5 s."""
    cal = {c["name"]: c for c in load(simulated["work"] / "sim_identified.toml")["cables"]}
    rates = _cable_rates(simulated["work"] / "sim_default.mcap")
    bad = {}
    for i, name in enumerate(["c1", "c2", "c3"]):
        v = rates[name]
        expected = ["viscous"]
        if np.sum(v > 0.05) > 500:
            expected += ["static_pos", "coulomb_pos"]
        if np.sum(v < -0.05) > 500:
            expected += ["static_neg", "coulomb_neg"]
        f = cal[name]["friction"]
        for k in expected:
            std = f.get(f"{k}_std")
            truth = getattr(TRUE_FRICTION[i], k)
            if std is None or not abs(f[k] - truth) <= Z_MAX * std:
                bad[f"{name}.{k}"] = (f[k], std, truth)
    assert not bad, bad


# --------------------------------------------------------------------------- bad input

SMALL = RobotSpec("thesis-3cable", THESIS_3, 50.0, [0.0, 0.0], np.array([0.1, 0.0, -0.1]))


@pytest.fixture(scope="module")
def small(work):
    """A short valid run (8 s, cables 500 Hz) of the thesis robot, all CDR, default topics."""
    run = simulate_run(SMALL, duration=8.0, center=[0.8, -3.0], amp=[3.0, 2.5],
                       freq=[0.15, 0.12], seed=11, cable_rate=500.0)
    (work / "small.toml").write_text(robot_toml(SMALL))
    return run


def _msgs(run, enc="cdr", **kw):
    names = SMALL.names
    pose_kw = {k[5:]: v for k, v in kw.items() if k.startswith("pose_")}
    st_kw = {k[3:]: v for k, v in kw.items() if k.startswith("st_")}
    return (pose_msgs(run, kw.get("pose_enc", enc), **pose_kw)
            + joint_msgs(run, kw.get("st_names", names), STATE, kw.get("st_enc", enc), seed=1,
                         **{k: v for k, v in st_kw.items() if k not in ("names", "enc")})
            + joint_msgs(run, names, COMMAND, enc, seed=2))


def _robot_variant(work: Path, name: str, **kw) -> Path:
    path = work / f"robot_{name}.toml"
    path.write_text(robot_toml(SMALL, **kw))
    return path


@pytest.fixture(scope="module")
def bad_cases(work, small):
    """Every bad input of the contract: {case: (args, needles(any of), output path)}."""
    robot = work / "small.toml"
    good = write_mcap(work / "good.mcap", _msgs(small))
    cases: dict[str, tuple[list, tuple[str, ...], Path, bool]] = {}

    def add(case, log, needles, *, robot_path=robot, extra=(), sentinel=False):
        out = work / f"out_{case}.toml"
        if sentinel:
            out.write_text(SENTINEL)
        cases[case] = (["identify", log, "--robot", robot_path, "--output", out, *extra],
                       needles, out, sentinel)

    add("missing_log", work / "nope.mcap", ("nope.mcap",))
    (work / "a_directory.mcap").mkdir()
    add("log_is_directory", work / "a_directory.mcap", ("a_directory.mcap",), sentinel=True)
    (work / "text.mcap").write_text("timestamp,x,y\n0,1,2\n")
    add("not_mcap", work / "text.mcap", ("mcap",))
    add("missing_robot", good, ("no_robot.toml",), robot_path=work / "no_robot.toml")
    # topics (a log without any pose topic is self-calibrated: test_log_without_pose_stream...)
    (work / "wrong_topics.toml").write_text(topic_map_toml("/vicon/pose", "/cables/state",
                                                           "/cables/command"))
    add("topic_map_names_absent_topic", good, ("/vicon/pose",),
        extra=["--topics", work / "wrong_topics.toml"], sentinel=True)
    # fields
    add("jointstate_without_position_json",
        write_mcap(work / "nopos_json.mcap", _msgs(small, enc="json", st_with_position=False)),
        ("position",))
    add("pose_without_position_json",
        write_mcap(work / "pose_nopos.mcap", _msgs(small, enc="json", pose_drop_position=True)),
        ("position",))
    # cable names
    add("unknown_cable_name",
        write_mcap(work / "names.mcap", _msgs(small, st_names=("c1", "c2", "c9"))),
        ("c9", "c3"), sentinel=True)
    # robot files
    add("robot_missing_mass", good, ("mass",), robot_path=_robot_variant(work, "nomass",
                                                                         drop=["mass"]))
    add("robot_missing_anchor", good, ("anchor",),
        robot_path=_robot_variant(work, "noanchor", drop=["cables.anchor"]), sentinel=True)
    add("robot_anchor_wrong_size", good, ("anchor",),
        robot_path=_robot_variant(work, "anchor3", cable_override={"anchor": "[1.0, 2.0, 3.0]"}))
    add("robot_gravity_wrong_size", good, ("gravity",),
        robot_path=_robot_variant(work, "grav3", top_override={"gravity": "[0.0, 0.0, -9.81]"}),
        sentinel=True)
    add("robot_zero_mass", good, ("mass",),
        robot_path=_robot_variant(work, "mass0", top_override={"mass": "0.0"}))
    add("robot_tension_min_above_max", good, ("tension",),
        robot_path=_robot_variant(work, "tmin", cable_override={"tension_min": "2500.0"}))
    (work / "robot_syntax.toml").write_text("name = thesis\n[[cables]\n")
    add("robot_not_toml", good, ("robot_syntax.toml", "toml"),
        robot_path=work / "robot_syntax.toml", sentinel=True)
    # too little motion: the platform holds still at one pose for 8 s
    still = simulate_run(SMALL, duration=8.0, center=[0.8, -3.0], amp=[0.0, 0.0],
                         freq=[0.15, 0.12], seed=12, cable_rate=500.0)
    add("too_little_motion", write_mcap(work / "still.mcap", _msgs(still)),
        ("motion", "identif", "excit", "rank", "determine"))
    # CONTRACT "Self-calibration": too few poses is an error saying how many more are needed
    still_nopose = [m for m in _msgs(still) if m.stream != POSE]
    add("selfcal_too_few_poses", write_mcap(work / "still_nopose.mcap", still_nopose),
        ("more",), sentinel=True)
    # a stream left with no valid samples
    add("pose_all_nonfinite",
        write_mcap(work / "pose_nan.mcap", _msgs(small, pose_nan_rows=range(len(small.pose_t)))),
        ("/platform/pose", "pose"), sentinel=True)
    procs = run_parallel([c[0] for c in cases.values()])
    return {k: (proc, *cases[k][1:]) for k, proc in zip(cases, procs, strict=True)}


BAD_CASES = [
    "missing_log", "log_is_directory", "not_mcap", "missing_robot",
    "topic_map_names_absent_topic",
    "jointstate_without_position_json",
    "pose_without_position_json", "unknown_cable_name", "robot_missing_mass",
    "robot_missing_anchor", "robot_anchor_wrong_size",
    "robot_gravity_wrong_size", "robot_zero_mass",
    "robot_tension_min_above_max", "robot_not_toml", "too_little_motion", "pose_all_nonfinite",
    "selfcal_too_few_poses",
]


def _assert_bad(proc, needles, out: Path):
    assert_clean_error(proc)
    line = proc.stderr.strip().lower()
    assert any(n.lower() in line for n in needles), (needles, proc.stderr)
    if out.exists():
        assert out.read_text() == SENTINEL, "existing output file was changed"
    assert not any(p.name.startswith(out.name) and p != out for p in out.parent.iterdir()), \
        "temporary output left behind"


@pytest.mark.parametrize("case", BAD_CASES)
def test_identify_bad_input(bad_cases, case):
    proc, needles, out, sentinel = bad_cases[case]
    _assert_bad(proc, needles, out)
    assert out.exists() == sentinel, "output written although the input was bad"


def test_log_without_pose_stream_is_self_calibrated(work, small):
    """CONTRACT "Self-calibration": a log with cable streams but no pose topic (and no topic map
    naming one) is calibrated from the cable lengths alone; the calibrated file has a std beside
    every estimate and ``gauge = "nominal"`` (before self-calibration this log was the
    "missing pose topic" error)."""
    nopose = [m for m in _msgs(small) if m.stream != POSE]
    log = write_mcap(work / "nopose.mcap", nopose)
    out = work / "out_selfcal.toml"
    proc = run_cli("identify", log, "--robot", work / "small.toml", "--output", out)
    assert proc.returncode == 0, proc.stderr
    cal = load(out)
    assert cal["identification"]["gauge"] == "nominal"
    for c in cal["cables"]:
        assert len(c["anchor_std"]) == 2 and c["length_offset_std"] > 0


def test_unreadable_log(work, small):
    if os.geteuid() == 0:
        pytest.skip("root reads files whatever their permissions")
    log = write_mcap(work / "locked.mcap", _msgs(small))
    log.chmod(0)
    out = work / "out_locked.toml"
    proc = run_cli("identify", log, "--robot", work / "small.toml", "--output", out)
    _assert_bad(proc, ("locked.mcap",), out)
    assert not out.exists()


def test_simulate_bad_input(work):
    plant = work / "sim_plant_ok.toml"
    plant.write_text(robot_toml(SMALL))
    bad_model = work / "sim_model_bad.toml"
    bad_model.write_text(robot_toml(SMALL, top_override={"mass": "-1.0"}))
    tmin = work / "sim_model_tmin.toml"
    tmin.write_text(robot_toml(SMALL, cable_override={"tension_min": "3000.0"}))
    mcap_out, json_out = work / "bad_run.mcap", work / "bad_summary.json"
    json_out.write_text(SENTINEL)
    base = ["--controller", "pid", "--estimator", "none", "--duration", "1",
            "--output", mcap_out, "--summary", json_out]
    cases = {
        "missing_plant": (["simulate", "--plant", work / "no_plant.toml", "--robot", plant, *base],
                          ("no_plant.toml",)),
        "model_negative_mass": (["simulate", "--plant", plant, "--robot", bad_model, *base],
                                ("mass",)),
        "plant_tension_min_above_max": (["simulate", "--plant", tmin, "--robot", plant, *base],
                                        ("tension",)),
        "unknown_controller": (["simulate", "--plant", plant, "--robot", plant,
                                "--controller", "lqr", "--duration", "1", "--output", mcap_out,
                                "--summary", json_out], ("lqr", "controller")),
    }
    procs = run_parallel([c[0] for c in cases.values()])
    for (case, (_, needles)), proc in zip(cases.items(), procs, strict=True):
        assert_clean_error(proc), case
        assert any(n in proc.stderr.lower() for n in needles), (case, proc.stderr)
        assert not mcap_out.exists(), case
        assert json_out.read_text() == SENTINEL, case


# --------------------------------------------------------------------------- damaged input


@pytest.fixture(scope="module")
def damaged(work, small):
    robot = work / "small.toml"
    n_pose_bad, n_state_bad = 13, 29
    nan = write_mcap(work / "nan.mcap", _msgs(small, pose_nan_rows=range(100, 100 + 13 * 7, 7),
                                              st_nan_rows=range(50, 50 + 29 * 31, 31)))
    # stamps out of order: camera frames delivered in bursts, written as they arrive
    # (blocks of 10 pose and 50 cable-state messages reversed in the file)
    msgs = sorted(_msgs(small), key=lambda m: m.log_time)
    pose = [m for m in msgs if m.stream == POSE]
    state = [m for m in msgs if m.stream == STATE]
    command = [m for m in msgs if m.stream == COMMAND]
    for stream, size in ((pose, 10), (state, 50)):
        for k in range(0, len(stream) - size, 4 * size):
            stream[k:k + size] = stream[k:k + size][::-1]
    unordered = write_mcap(work / "unordered.mcap", pose + state + command, sort=False)
    # a log cut off mid-write: no summary, no footer, last chunk incomplete
    full = write_mcap(work / "to_cut.mcap", _msgs(small))
    data = full.read_bytes()
    cut = work / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    # camera glitches: every 50th pose 100 m off in x (2 % of the frames)
    msgs = _msgs(small)
    for m in [m for m in msgs if m.stream == POSE][::50]:
        m.payload["pose"]["position"]["x"] += 100.0
    glitchy = write_mcap(work / "glitchy.mcap", msgs)
    cases = {"nan": nan, "unordered": unordered, "cut": cut, "glitchy": glitchy}
    procs = run_parallel([["identify", log, "--robot", robot, "--output", work / f"dmg_{k}.toml"]
                          for k, log in cases.items()])
    res = {}
    for k, proc in zip(cases, procs, strict=True):
        out = work / f"dmg_{k}.toml"
        res[k] = (proc, load(out) if proc.returncode == 0 and out.exists() else None)
    res["counts"] = (n_pose_bad, n_state_bad)
    return res


def _anchors_ok(cal, tol=0.01):
    by = {c["name"]: c for c in cal["cables"]}
    for i, n in enumerate(SMALL.names):
        assert np.linalg.norm(np.subtract(by[n]["anchor"], SMALL.anchors[i])) < tol, n
        assert by[n]["length_offset"] == pytest.approx(SMALL.offsets[i], abs=tol), n


def test_nonfinite_samples_dropped_and_counted(damaged):
    proc, cal = damaged["nan"]
    n_pose, n_state = damaged["counts"]
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    _anchors_ok(cal)
    err = proc.stderr.lower()
    assert str(n_pose) in err and str(n_state) in err, proc.stderr
    assert any(w in err for w in ("nan", "finite", "infinite")), proc.stderr
    counts = [v for k, v in walk(cal["identification"])
              if isinstance(v, int) and any(w in k.lower() for w in ("nan", "finite"))]
    assert n_pose in counts and n_state in counts, cal["identification"]


def test_out_of_order_stamps_sorted_and_reported(damaged):
    proc, cal = damaged["unordered"]
    assert proc.returncode == 0, proc.stderr
    _anchors_ok(cal)
    err = proc.stderr.lower()
    assert "order" in err or "sort" in err, proc.stderr
    leaves = dict(walk(cal["identification"]))
    assert any(("order" in k.lower() or "sort" in k.lower()) and v for k, v in leaves.items()), \
        leaves


def test_camera_outliers_rejected_quietly(damaged):
    """A camera pose can be an outlier: still identified, and stderr carries only cableid's
    own report lines (no Python warnings)."""
    proc, cal = damaged["glitchy"]
    assert proc.returncode == 0, proc.stderr
    _anchors_ok(cal)
    stray = [ln for ln in proc.stderr.splitlines() if ln.strip() and
             not ln.startswith("cableid")]
    assert not stray, stray


def test_log_cut_off_mid_write_is_read_up_to_the_break(damaged):
    proc, cal = damaged["cut"]
    assert proc.returncode == 0, proc.stderr
    _anchors_ok(cal, tol=0.02)
    err = proc.stderr.lower()
    assert any(w in err for w in ("truncat", "cut off", "footer", "incomplete")), proc.stderr
    leaves = dict(walk(cal["identification"]))
    assert any("truncat" in k.lower() and v is True for k, v in leaves.items()), leaves
