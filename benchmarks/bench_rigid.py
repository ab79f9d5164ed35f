"""Identification of rigid platforms, pulleys and elastic cables (#12): accuracy over seeds,
the Cramér-Rao bound, the cost of ignoring what is there, speed.

Prints the figures and writes them into ``docs/rigid.md`` between the markers
``<!-- bench:start -->`` and ``<!-- bench:end -->``. Run: ``python benchmarks/bench_rigid.py
[--seeds N] [--no-doc]``; ``python benchmarks/bench_rigid.py recursive [--seeds N]``: the
recursive methods through the cable model (accuracy, honesty over seeds, speed on 90-s and
10-minute runs), between ``<!-- bench-recursive:start -->`` and
``<!-- bench-recursive:end -->`` (BLAS threads are pinned to one: on a shared 2-core machine
the multi-threaded kernels are up to 100x slower).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from conftest import THESIS_4_ACTUAL, THESIS_4_INITIAL, make_robot  # noqa: E402

from cableid.identification import identify  # noqa: E402
from cableid.identification.data import align  # noqa: E402
from cableid.identification.plan import plan_for  # noqa: E402
from cableid.identification.priors import nominal_values  # noqa: E402
from cableid.identification.rigid import cable_model_block  # noqa: E402
from cableid.io.robotfile import load_robot  # noqa: E402
from cableid.model.robot import Pulley  # noqa: E402
from cableid.simulation.sensors import SensorNoise  # noqa: E402
from cableid.simulation.synthetic import synthetic_rigid_run, synthetic_run  # noqa: E402
from cableid.simulation.trajectories import MultiSine  # noqa: E402

DOC = REPO / "docs" / "rigid.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
ROBOTS = REPO / "data" / "robots"
NOISE = SensorNoise(pose=3e-4, orientation=np.radians(0.05), length=2e-5, tension=0.5)
"""The issue's sensors: pose 0.3 mm / 0.05 deg, encoders 20 um, load cells 0.5 N (1 % camera
glitches, 5 % stamp jitter as SensorNoise's defaults)."""
RADIUS = 0.5
"""[m] Size of the position motion (wrench-feasible with +-20 deg rotations on every seed)."""
ENCODER_AT_POSE = NOISE.length * np.sqrt(2.0 / 3.0)
"""The encoder noise at the pose stamps: the 1 kHz lengths are interpolated there, and a linear
interpolation at a uniform fraction w between two samples leaves ``(w^2 + (1 - w)^2)`` of the
variance, 2/3 on average."""


def robot(name: str):
    return load_robot(ROBOTS / f"{name}.toml")


def _truth_theta(names, truth) -> np.ndarray:
    axes = {"x": 0, "y": 1, "z": 2}
    out = np.full(len(names), np.nan)
    for k, name in enumerate(names):
        cable, _, key = name.partition(".")
        c = truth.cables[truth.cable_index(cable)]
        if key.startswith("anchor_"):
            out[k] = c.anchor[axes[key[-1]]]
        elif key.startswith("attachment_"):
            out[k] = c.attachment[axes[key[-1]]]
        elif key == "length_offset":
            out[k] = c.length_offset
    return out


def crb(run, truth, nominal) -> tuple[np.ndarray, tuple[str, ...]]:
    """Cramér-Rao std of every parameter: the inverse information of the kinematic block at
    the truth with the true sensor noise (encoders as interpolated at the pose stamps:
    :data:`ENCODER_AT_POSE`; glitches rejected by the block's chi-square test)."""
    data = align(run, orientation=True)
    plan = plan_for("kinematic", data, nominal)
    lay = plan.layout
    block = cable_model_block(data, nominal, lay)
    theta = nominal_values(lay, truth)
    block.set_whitening(theta)
    block.refine(theta)
    block.sigma_p, block.sigma_r, block.sigma_e = NOISE.pose, NOISE.orientation, ENCODER_AT_POSE
    block.set_whitening(theta)
    block.tau = 1.0
    J = block.jacobian(theta)
    cov = np.linalg.pinv(J.T @ J, hermitian=True)
    return np.sqrt(np.diag(cov)), lay.names


def accuracy(name: str, seeds: int, rotation: float) -> dict:
    truth, nominal = robot(f"{name}_rigid_actual"), robot(f"{name}_rigid_nominal")
    errs, stds, times = [], [], []
    names: tuple[str, ...] = ()
    method = ""
    crb_std = None
    for seed in range(seeds):
        run = synthetic_rigid_run(truth, duration=90, radius=RADIUS, rotation_deg=rotation,
                                  seed=seed, noise=NOISE)
        t = time.perf_counter()
        res = identify(run, nominal)
        times.append(time.perf_counter() - t)
        geo = [k for k, n in enumerate(res.names) if res.units[k] == "m"]
        names = tuple(res.names[k] for k in geo)
        method = res.method
        errs.append(res.theta[geo] - _truth_theta(names, truth))
        stds.append(res.std.to_numpy()[geo])
        if seed == 0:
            c, cn = crb(run, truth, nominal)
            crb_std = np.array([c[cn.index(n)] for n in names])
    E, S = np.array(errs), np.array(stds)
    z = np.abs(E) / S
    # a systematic bias shows as a mean signed error/std away from 0 over the seeds: with
    # honest stds sqrt(seeds) * mean is N(0, 1) per parameter
    bias = np.sqrt(seeds) * np.mean(E / S, axis=0)
    worst = np.unravel_index(int(np.argmax(z)), z.shape)
    spread = np.sqrt(np.mean(E**2, axis=0))
    reported = np.sqrt(np.mean(S**2, axis=0))
    ratio = reported / spread
    kinds = {"anchor": [k for k, n in enumerate(names) if ".anchor_" in n],
             "attachment": [k for k, n in enumerate(names) if ".attachment_" in n],
             "offset": [k for k, n in enumerate(names) if n.endswith("length_offset")]}
    out = {"robot": name, "seeds": seeds, "method": method, "rotation": rotation,
           "time_s": float(np.median(times)),
           "max_z": float(z.max()), "frac_within_4": float(np.mean(z < 4)),
           "pooled_z_rms": float(np.sqrt(np.mean(z**2))),
           "ratio_median": float(np.median(ratio)), "ratio_lo": float(np.percentile(ratio, 10)),
           "ratio_hi": float(np.percentile(ratio, 90)),
           "crb_ratio_median": float(np.median(S[0] / crb_std)) if crb_std is not None else 0.0,
           "crb_ratio_hi": float(np.max(S[0] / crb_std)) if crb_std is not None else 0.0,
           "worst": f"{names[worst[1]]} seed {worst[0]}", "n_estimates": int(z.size),
           "n_beyond_4": int(np.sum(z >= 4)),
           "bias_max": float(np.max(np.abs(bias))), "bias_worst": names[int(np.argmax(
               np.abs(bias)))], "bias_rms": float(np.sqrt(np.mean(bias**2)))}
    for kind, idx in kinds.items():
        out[f"{kind}_max_err_mm"] = float(np.abs(E[:, idx]).max() * 1e3)
        out[f"{kind}_std_mm"] = float(np.median(S[:, idx]) * 1e3)
    print(f"  {name}: {out}", flush=True)
    return out


def _anchor_error(res, truth) -> float:
    return float(np.abs(res.robot.anchors - truth.anchors).max() * 1e3)


def ignoring() -> list[tuple[str, str, float, float]]:
    """(case, model, max anchor error [mm], kinematic residual RMS [mm])."""
    rows = []
    for name in ("spatial8", "planar4"):
        truth, nominal = robot(f"{name}_rigid_actual"), robot(f"{name}_rigid_nominal")
        run = synthetic_rigid_run(truth, duration=90, radius=RADIUS, rotation_deg=20, seed=0,
                                  noise=NOISE)
        full = identify(run, nominal)
        # the point-mass model leaves directions undetermined here (max_std inf: report them)
        # (started where a point mass should be: the nominal anchors moved to the attachments)
        as_point = nominal.as_point_mass().with_anchors(nominal.anchors - nominal.attachments)
        point = identify(run, as_point, method="kinematic", max_std=np.inf)
        # a point-mass anchor stands for a - R b at the mean orientation: compare with the
        # anchors themselves (what the file means) and report the best any point would do
        rows.append((f"{name} rigid, +-20 deg", "full (rigid)", _anchor_error(full, truth),
                     full.residual_rms["kinematic"] * 1e3))
        eff = float(np.abs(point.robot.anchors - (truth.anchors - truth.attachments)).max()
                    * 1e3)
        rank = point.identifiability.rank
        label = (f"point mass, anchors started at a - b (error to a - b: {eff:.1f} mm; rank "
                 f"{rank}/{len(point.names)}{', diverged' if eff > 1e3 else ''})")
        rows.append((f"{name} rigid, +-20 deg", label, _anchor_error(point, truth),
                     point.residual_rms["kinematic"] * 1e3))
    truth = robot("spatial4_pulleys_elastic_actual")
    nominal = robot("spatial4_pulleys_elastic_nominal")
    # the two swivel axes the shipped nominal gives are held at a vertical 1.4 deg off the
    # truth (a model error of its own): give them as they are; the other two are identified
    # (identifying all four leaves a tilt confounded with its pulley's horizontal position)
    nominal = replace(nominal, cables=tuple(
        replace(c, pulley=Pulley(radius=c.pulley.radius, axis=t.pulley.axis))
        if c.pulley is not None and c.pulley.axis is not None and t.pulley is not None else c
        for c, t in zip(nominal.cables, truth.cables, strict=True)))
    rng = np.random.default_rng(0)
    traj = MultiSine(centre=np.array([0.0, 0.0, 2.5]),
                     amplitudes=np.array([[1.5, 1.2, 0.6], [0.8, 0.7, 0.4]]),
                     omegas=np.array([0.21, 0.37]), phases=rng.uniform(0, 6, (2, 3)), ramp=None)
    run = synthetic_rigid_run(truth, trajectory=traj, duration=90, seed=1, noise=NOISE)
    case = "suspended 50 kg, ~10 m cables, pulleys 25-50 mm, EA 100 kN"
    for label, rob in (("full (pulleys + elastic)", nominal),
                       ("pulleys ignored", nominal.without_pulleys()),
                       ("taken as rigid cables", nominal.without_elasticity()),
                       ("both ignored", nominal.without_pulleys().without_elasticity())):
        # a reduced model may leave directions undetermined: report what it gives
        res = identify(run, rob, method="kinematic", max_std=np.inf)
        extra = ""
        if "compliance" in res.robot.identification.get("identifiability", {}).get(
                "undetermined", []):
            extra = " (EA undetermined)"
        rows.append((case, label + extra, _anchor_error(res, truth),
                     res.residual_rms["kinematic"] * 1e3))
        if label.startswith("full"):
            ea = res.robot.axial_stiffness
            ea_std = np.array([c.axial_stiffness_std for c in res.robot.cables])
            print(f"  EA identified: {np.round(ea / 1e3, 2)} kN +- {np.round(ea_std / 1e3, 2)}")
            rows.append((case, "full: EA error / std (max)",
                         float(np.abs(ea - truth.axial_stiffness).max() / 1e3),
                         float(np.abs((ea - truth.axial_stiffness) / ea_std).max())))
    for r in rows:
        print(f"  {r}", flush=True)
    return rows


def speed() -> list[tuple[str, float, int, float]]:
    """identify() on 10-minute runs in memory: (run, time [s], pose samples, ratio to the
    point-mass figure). Point masses: the thesis' planar 4-cable robot (with friction from load
    cells; the figure of docs/identification.md) and the spatial 8-cable frame taken as a point
    mass; rigid: the planar and spatial platforms."""
    out = []
    t4 = make_robot(THESIS_4_ACTUAL, tmin=50.0, offsets=[0.3, -0.2, 0.5, 0.1])
    n4 = make_robot(THESIS_4_INITIAL, tmin=50.0)
    run = synthetic_run(t4, duration=600.0, seed=1)
    t = time.perf_counter()
    identify(run, n4)
    base_planar = time.perf_counter() - t
    out.append(("point mass, planar 4 cables (thesis robot)", base_planar, run.pose.shape[0],
                1.0))
    truth = robot("spatial8_rigid_actual").as_point_mass()
    nominal = robot("spatial8_rigid_nominal").as_point_mass()
    run = synthetic_run(truth, duration=600.0, radius=0.4, seed=1, noise=NOISE, friction=False,
                        command=False)
    t = time.perf_counter()
    identify(run, nominal)
    base_spatial = time.perf_counter() - t
    out.append(("point mass, spatial 8 cables (the spatial8 frame)", base_spatial,
                run.pose.shape[0], 1.0))
    for name, base in (("planar4", base_planar), ("spatial8", base_spatial)):
        truth, nominal = robot(f"{name}_rigid_actual"), robot(f"{name}_rigid_nominal")
        run = synthetic_rigid_run(truth, duration=600.0, radius=0.4, rotation_deg=20, seed=1,
                                  noise=NOISE)
        t = time.perf_counter()
        identify(run, nominal)
        took = time.perf_counter() - t
        out.append((f"rigid, {name}", took, run.pose.shape[0], took / base))
    for r in out:
        print(f"  {r}", flush=True)
    return out


RECURSIVE = ("rls", "kalman", "gradient")
"""The recursive methods through the cable model (``recursive`` section)."""
REC_START, REC_END = "<!-- bench-recursive:start -->", "<!-- bench-recursive:end -->"


def recursive(seeds: int, rotation: float = 20.0) -> tuple[list[dict], list[tuple]]:
    """The recursive methods on the accuracy section's 90-s runs (same robots, seeds, sensors):
    per robot and method the largest error, the median std, reported std / actual spread over
    seeds (seeds reported as not converged left out, counted), RMS and max of error/std, the
    time per fit; then the time of ``rls`` on a 10-minute run of each robot."""
    rows = []
    for name in ("spatial8", "planar4"):
        truth, nominal = robot(f"{name}_rigid_actual"), robot(f"{name}_rigid_nominal")
        runs = [synthetic_rigid_run(truth, duration=90, radius=RADIUS, rotation_deg=rotation,
                                    seed=seed, noise=NOISE) for seed in range(seeds)]
        for method in RECURSIVE:
            errs, stds, times, warned, worst = [], [], [], 0, 0.0
            names: tuple[str, ...] = ()
            for run in runs:
                t = time.perf_counter()
                res = identify(run, nominal, method=method, history_points=0)
                times.append(time.perf_counter() - t)
                geo = [k for k, n in enumerate(res.names) if res.units[k] == "m"]
                names = tuple(res.names[k] for k in geo)
                err = res.theta[geo] - _truth_theta(names, truth)
                worst = max(worst, float(np.abs(err).max()))
                if not res.success:
                    warned += 1
                    continue
                errs.append(err)
                stds.append(res.std.to_numpy()[geo])
            row = {"robot": name, "method": method, "seeds": seeds, "not_converged": warned,
                   "max_err_mm": worst * 1e3, "time_s": float(np.median(times))}
            if errs:
                E, S = np.array(errs), np.array(stds)
                z = np.abs(E) / S
                ratio = np.sqrt(np.mean(S**2, axis=0)) / np.sqrt(np.mean(E**2, axis=0))
                row.update({
                    "rms_z": float(np.sqrt(np.mean(z**2))), "max_z": float(z.max()),
                    "ratio_median": float(np.median(ratio)),
                    "ratio_lo": float(np.percentile(ratio, 10)),
                    "ratio_hi": float(np.percentile(ratio, 90)),
                    "anchor_std_mm": float(np.median(S[:, [k for k, n in enumerate(names)
                                                           if ".anchor_" in n]]) * 1e3),
                    "attachment_std_mm": float(np.median(S[:, [k for k, n in enumerate(names)
                                                               if ".attachment_" in n]]) * 1e3),
                    "converged_max_err_mm": float(np.abs(E).max() * 1e3)})
            rows.append(row)
            print(f"  {row}", flush=True)
    rows += pulleys(seeds)
    speed_rows = []
    for name in ("planar4", "spatial8"):
        truth, nominal = robot(f"{name}_rigid_actual"), robot(f"{name}_rigid_nominal")
        for duration in (90.0, 600.0):
            run = synthetic_rigid_run(truth, duration=duration, radius=0.4, rotation_deg=20,
                                      seed=1, noise=NOISE)
            for method in ("rls", "kalman", "auto"):
                t = time.perf_counter()
                res = identify(run, nominal, method=method, history_points=0)
                took = time.perf_counter() - t
                speed_rows.append((name, duration, method, run.pose.shape[0], took,
                                   bool(res.success)))
                print(f"  {speed_rows[-1]}", flush=True)
    return rows, speed_rows


def _pulley_case(seed: int):
    """The ``ignoring`` section's suspended pulley robot (two swivel axes free, EA 100 kN), a
    90-s run of seed ``seed``: (truth, nominal with the given axes as the truth's, run)."""
    truth = robot("spatial4_pulleys_elastic_actual")
    nominal = robot("spatial4_pulleys_elastic_nominal")
    nominal = replace(nominal, cables=tuple(
        replace(c, pulley=Pulley(radius=c.pulley.radius, axis=t.pulley.axis))
        if c.pulley is not None and c.pulley.axis is not None and t.pulley is not None else c
        for c, t in zip(nominal.cables, truth.cables, strict=True)))
    rng = np.random.default_rng(0)
    traj = MultiSine(centre=np.array([0.0, 0.0, 2.5]),
                     amplitudes=np.array([[1.5, 1.2, 0.6], [0.8, 0.7, 0.4]]),
                     omegas=np.array([0.21, 0.37]), phases=rng.uniform(0, 6, (2, 3)), ramp=None)
    return truth, nominal, synthetic_rigid_run(truth, trajectory=traj, duration=90,
                                               seed=seed, noise=NOISE)


def pulleys(seeds: int) -> list[dict]:
    """``rls`` and ``kalman`` on the pulley robot over seeds: anchor (pulley position) and
    offset errors against their stds, and the stiffnesses'."""
    rows = []
    cases = [_pulley_case(1 + s) for s in range(seeds)]
    for method in ("rls", "kalman"):
        errs, stds, times, warned, worst, ea_z = [], [], [], 0, 0.0, []
        for truth, nominal, run in cases:
            t = time.perf_counter()
            res = identify(run, nominal, method=method, history_points=0, max_std=np.inf)
            times.append(time.perf_counter() - t)
            geo = [k for k, n in enumerate(res.names) if res.units[k] == "m"]
            names = tuple(res.names[k] for k in geo)
            err = res.theta[geo] - _truth_theta(names, truth)
            worst = max(worst, float(np.abs(err).max()))
            if not res.success:
                warned += 1
                continue
            errs.append(err)
            stds.append(res.std.to_numpy()[geo])
            ea = res.robot.axial_stiffness
            ea_std = np.array([c.axial_stiffness_std for c in res.robot.cables])
            ea_z.append(np.abs(ea - truth.axial_stiffness) / ea_std)
        row = {"robot": "spatial4 pulleys + elastic", "method": method, "seeds": seeds,
               "not_converged": warned, "max_err_mm": worst * 1e3,
               "time_s": float(np.median(times))}
        if errs:
            E, S = np.array(errs), np.array(stds)
            z = np.abs(E) / S
            ratio = np.sqrt(np.mean(S**2, axis=0)) / np.sqrt(np.mean(E**2, axis=0))
            row.update({"rms_z": float(np.sqrt(np.mean(z**2))), "max_z": float(z.max()),
                        "ratio_median": float(np.median(ratio)),
                        "ratio_lo": float(np.percentile(ratio, 10)),
                        "ratio_hi": float(np.percentile(ratio, 90)),
                        "anchor_std_mm": float(np.median(S) * 1e3),
                        "attachment_std_mm": float("nan"),
                        "ea_max_z": float(np.max(ea_z))})
        rows.append(row)
        print(f"  {row}", flush=True)
    return rows


def recursive_table(rows: list[dict], speed_rows: list[tuple], load: float, cmd: str) -> str:
    lines = [f"Measured by `{cmd}` ({platform.machine()}, {os.cpu_count()} cores shared with "
             f"other work, load average {load:.1f} at the end; BLAS on one thread). The "
             "accuracy section's 90-s runs (+-20 deg, the issue's sensors), identified from the "
             "nominal file with `--method M`; anchors, attachments and offsets; seeds reported "
             "as not converged are counted and left out of the ratios:", "",
             "| robot | method | not converged | max error [mm] | median std anchor / "
             "attachment [mm] | reported std / actual spread (median, 10-90 %) | RMS, max "
             "abs(error)/std | time per fit |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "rms_z" in r:
            att = (f"{r['attachment_std_mm']:.3f}" if np.isfinite(r["attachment_std_mm"])
                   else f"(no platform; EA max abs(error)/std {r.get('ea_max_z', 0.0):.2f})")
            stats = (f"{r['anchor_std_mm']:.2f} / {att} | "
                     f"{r['ratio_median']:.2f} ({r['ratio_lo']:.2f}-{r['ratio_hi']:.2f}) | "
                     f"{r['rms_z']:.2f}, {r['max_z']:.2f}")
        else:
            stats = "— | — | —"
        label = r["robot"] if "pulleys" in r["robot"] else f"{r['robot']} rigid"
        lines.append(f"| {label} | `{r['method']}` | {r['not_converged']}/"
                     f"{r['seeds']} | {r['max_err_mm']:.3g} | {stats} | {r['time_s']:.1f} s |")
    lines += ["", "**Speed** (`identify()` in memory, pose 100 Hz, cable state 1 kHz, seed 1; "
              "`auto` is the offline fit for comparison):", "",
              "| robot | run | method | pose samples | time | converged |",
              "|---|---|---|---|---|---|"]
    for name, duration, method, n, took, ok in speed_rows:
        lines.append(f"| {name} rigid | {duration / 60:.3g} min | `{method}` | {n} | "
                     f"{took:.1f} s | {'yes' if ok else 'no'} |")
    return "\n".join(lines)


def _write(start: str, end: str, text: str) -> None:
    if DOC.exists():
        doc = DOC.read_text()
        if start in doc and end in doc:
            head, rest = doc.split(start, 1)
            _, tail = rest.split(end, 1)
            DOC.write_text(f"{head}{start}\n{text}\n{end}{tail}")
            print(f"updated {DOC}")


def table(acc: list[dict], ign: list, spd: list, load: float, cmd: str) -> str:
    lines = [f"Measured by `{cmd}` ({platform.machine()}, {os.cpu_count()} cores shared with "
             f"other work, load average {load:.1f} at the end; BLAS on one thread).", "",
             "**Accuracy** (90 s runs, rotation within +-20 deg about every axis / in yaw, "
             "`identify(run, nominal)` = `--method auto`; errors against the truth over "
             "seeds 0..S-1; the Cramér-Rao std is the inverse information of the kinematic "
             "model at the truth with the true noise, on seed 0):", "",
             "| robot | seeds | method | max error anchor / attachment / offset [mm] | "
             "median std anchor / attachment / offset [mm] | max abs(error)/std | within 4 std | "
             "reported std / actual spread (median, 10-90 %) | reported / Cramér-Rao std "
             "(median, max) | time per fit |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for a in acc:
        lines.append(
            f"| {a['robot']} rigid | {a['seeds']} | {a['method']} | "
            f"{a['anchor_max_err_mm']:.2f} / {a['attachment_max_err_mm']:.3f} / "
            f"{a['offset_max_err_mm']:.2f} | {a['anchor_std_mm']:.2f} / "
            f"{a['attachment_std_mm']:.3f} / {a['offset_std_mm']:.2f} | {a['max_z']:.2f} | "
            f"{a['frac_within_4']:.1%} | {a['ratio_median']:.2f} ({a['ratio_lo']:.2f}-"
            f"{a['ratio_hi']:.2f}) | {a['crb_ratio_median']:.2f}, {a['crb_ratio_hi']:.2f} | "
            f"{a['time_s']:.1f} s |")
    lines += ["", "**The cost of ignoring what is there** (same sensors, 90 s, seed 0; "
              "`--method kinematic` for the reduced models):", "",
              "| case | model | max anchor error [mm] | kinematic residual RMS [mm] |",
              "|---|---|---|---|"]
    for case, model, err, rms in ign:
        if model.startswith("full: EA"):
            lines.append(f"| {case} | EA identified: max error [kN], max abs(error)/std | "
                         f"{err:.2f} kN | {rms:.2f} |")
        else:
            shown = f"{err:.2f}" if err < 1e4 else f"{err:.2g}"
            lines.append(f"| {case} | {model} | {shown} | {rms:.3f} |")
    lines += ["", "**Speed** (`identify()` on a 10-minute run in memory, pose 100 Hz, cable "
              "state 1 kHz; the rigid planar platform against the thesis' planar point mass, "
              "the spatial one against its frame taken as a point mass):", "",
              "| run | pose samples | time | ratio to the point mass |", "|---|---|---|---|"]
    for name, t, n, ratio in spd:
        lines.append(f"| {name} | {n} | {t:.1f} s | {ratio:.2f} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--no-doc", action="store_true")
    ap.add_argument("sections", nargs="*", default=["accuracy", "ignoring", "speed"],
                    help="accuracy, ignoring, speed (the offline fit; the docs table needs "
                    "all three) and recursive (its own table)")
    args = ap.parse_args()
    if "recursive" in args.sections:
        print("== recursive", flush=True)
        rows, speed_rows = recursive(args.seeds)
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        text = recursive_table(rows, speed_rows, load,
                               f"python benchmarks/bench_rigid.py recursive --seeds {args.seeds}")
        print(text)
        if not args.no_doc:
            _write(REC_START, REC_END, text)
        args.sections = [s for s in args.sections if s != "recursive"]
        if not args.sections:
            return 0
    acc, ign, spd = [], [], []
    cache = Path(tempfile.gettempdir()) / "cableid_bench_rigid.json"
    saved = json.loads(cache.read_text()) if cache.exists() else {}
    if "accuracy" in args.sections:
        print("== accuracy", flush=True)
        acc = [accuracy("spatial8", args.seeds, 20.0), accuracy("planar4", args.seeds, 20.0)]
    if "ignoring" in args.sections:
        print("== ignoring", flush=True)
        ign = ignoring()
    if "speed" in args.sections:
        print("== speed", flush=True)
        spd = speed()
    # sections not run this time come from the last run's results (a tmp file)
    acc = acc or saved.get("accuracy", [])
    ign = ign or [tuple(r) for r in saved.get("ignoring", [])]
    spd = spd or [tuple(r) for r in saved.get("speed", [])]
    cache.write_text(json.dumps({"accuracy": acc, "ignoring": ign, "speed": spd}))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    if acc and ign and spd:
        cmd = f"python benchmarks/bench_rigid.py --seeds {args.seeds}"
        if len(args.sections) < 3:
            cmd += (f" {' '.join(args.sections)}`, the other sections from an earlier run of "
                    f"`{cmd}")
        text = table(acc, ign, spd, load, cmd)
        print(text)
        if not args.no_doc and DOC.exists():
            doc = DOC.read_text()
            if START in doc and END in doc:
                head, rest = doc.split(START, 1)
                _, tail = rest.split(END, 1)
                DOC.write_text(f"{head}{START}\n{text}\n{END}{tail}")
                print(f"updated {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
