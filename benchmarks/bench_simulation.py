"""Simulator figures: thesis Tables 4.2 / 4.4, ch. 5 friction compensation, speed.

Run: ``python benchmarks/bench_simulation.py [--quick] [--speed | --validation | --rigid |
--lab | --compile]`` (``make bench`` runs it; ``--quick``: 100 Monte Carlo runs instead of 1000,
``--speed``: only the speed table, ``--validation``: only the calibration-validation figures,
``--rigid``: the rigid-platform figures, ``--lab``: the lab robot's validation with its
confidence, ``--compile``: cold compile times in fresh processes). Prints
Markdown tables; the measured figures are copied into ``docs/simulation.md``. CPU times are
this process's (all threads); on a shared machine they are steadier than wall times.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from cableid.model.robot import Cable, Robot, StribeckFriction
from cableid.simulation import StopGo, monte_carlo, simulate, validate
from cableid.simulation.controllers import Gains

A3 = [[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]]
I3 = [[-14.25, -13.75], [16.5, -12.75], [0.75, 14.25]]
A4 = [[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]]
I4 = [[-15.25, -13.25], [16.5, -13.75], [12.5, 14.25], [-13.5, 15.75]]
THESIS = {  # (W_k, L2, e_f = max |e| last 5 s, e_l = first 5 s)
    3: {"pda": (1835.265, 16.284, 0.0018, 11.661), "pid": (1804.566, 16.250, 0.137, 11.661),
        "smsata": (1813.381, 16.2532, 0.021, 11.661), "ba": (1808.488, 16.3084, 0.0051, 11.661)},
    4: {"pda": (1679.224, 16.51069, 0.005104, 11.6619),
        "pid": (1685.163, 16.44889, 0.135, 11.6619),
        "smsata": (1645.779, 16.4399, 0.025, 11.6619), "ba": (1653.089, 16.5278, 0.0094, 11.6619)},
}


def robot(anchors, tmin, name="r") -> Robot:
    return Robot(name=name, dimension=2, mass=50.0, gravity=np.zeros(2), cables=tuple(
        Cable(name=f"c{i + 1}", anchor=np.array(a), tension_min=tmin, tension_max=2000.0)
        for i, a in enumerate(anchors)))


def tables() -> None:
    for n, (act, ini, tmin) in {3: (A3, I3, 200.0), 4: (A4, I4, 50.0)}.items():
        plant, model = robot(act, tmin), robot(ini, tmin)
        print(f"\n### {n}-cable robot (initial anchors of Table 4.{1 if n == 3 else 3})\n")
        print("| controller | model | W_k thesis | actuator work J | m int abs(a.v) J | "
              "L2 thesis | L2 contract | L2 half-integral | e_f thesis | max e last 5 s | "
              "max e first 5 s | tension range N | final anchor err m |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for c in ("pda", "pid", "smsata", "ba"):
            for label, m in (("initial", model), ("exact", plant)):
                s = simulate(plant, m, controller=c, estimator="rls").summary
                th = THESIS[n][c]
                print(f"| {c} | {label} | {th[0]:.1f} | {s['energy']:.0f} | "
                      f"{s['kinetic_work']:.1f} | {th[1]:.3f} | {s['l2_error']:.3f} | "
                      f"{s['l2_error_thesis']:.3f} | {th[2]:.4f} | "
                      f"{s['max_error_last_5s']:.4f} | {s['max_error_first_5s']:.3f} | "
                      f"{s['tension_min']:.0f}-{s['tension_max']:.0f} | "
                      f"{s['final_anchor_error']:.3f} |")


def friction() -> None:
    fr = StribeckFriction(static_neg=-15.0, coulomb_neg=-25.0, static_pos=15.0, coulomb_pos=25.0,
                          viscous=60.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                          deadband=0.002)
    base = robot(A3, 200.0)
    plant = base.with_friction([fr] * 3)
    plant = Robot(name="p", dimension=2, mass=30.0, gravity=np.zeros(2), cables=plant.cables)
    model = Robot(name="m", dimension=2, mass=30.0, gravity=np.zeros(2), cables=base.cables)
    wp = np.array([[0, 0], [3, -3], [-2, -4], [2, 2], [0, 0]] * 3 + [[0, 0]], dtype=float)
    traj = StopGo(wp, move=3.0, dwell=1.0)
    g = Gains(kb=2.0)
    print("\n### Friction compensation (thesis ch. 5: BA, m = 30 kg, stop-and-go, 60 s)\n")
    print("| scenario | integrator | L2 contract | max e last 5 s | RMS e after 20 s | "
          "friction estimates within 10 % after |")
    print("|---|---|---|---|---|---|")
    for comp in (False, True):
        for integ in ("rk4",):
            r = simulate(plant, model, controller="ba", estimator="none", trajectory=traj,
                         duration=60.0, gains=g,
                         compensation=comp, integrator=integ)
            s = r.summary
            late = r.t >= 20.0
            rms = float(np.sqrt(np.mean(np.sum(r.error[late] ** 2, axis=1))))
            conv = "-"
            if comp:
                rel = np.abs(r.friction_theta - fr.theta) / np.abs(fr.theta)
                bad = np.any(rel > 0.1, axis=(1, 2))
                idx = np.nonzero(bad)[0]
                conv = f"{r.t[idx[-1] + 1]:.1f} s" if idx.size < r.t.size else "never"
            print(f"| {'with' if comp else 'without'} compensation | {integ} | "
                  f"{s['l2_error']:.3f} | {s['max_error_last_5s']:.4f} | {rms:.4f} | {conv} |")
        if comp:
            th = r.friction_theta[-1]
            print("\nfinal friction estimates (s-, c-, s+, c+, viscous) per cable; truth "
                  f"{fr.theta.tolist()}:")
            for i in range(3):
                print(f"  c{i + 1}: {np.round(th[i], 2).tolist()}")


def _best(f, repeat: int = 3) -> tuple[float, float]:
    """(best wall s, best CPU s of this process) of ``repeat`` calls of ``f``."""
    walls, cpus = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        f()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def speed(quick: bool) -> None:
    plant3, model3 = robot(A3, 200.0), robot(I3, 200.0)
    plant4, model4 = robot(A4, 50.0), robot(I4, 50.0)
    for p, m in ((plant3, model3), (plant4, model4)):  # compile (or load the cache)
        simulate(p, m, controller="pda", duration=0.01)
    monte_carlo(plant3, controller="pda", estimator="rls", n_runs=2, duration=0.01)
    load = os.getloadavg()
    w1, c1 = _best(lambda: simulate(plant3, model3, controller="pda", estimator="rls"))
    w4, c4 = _best(lambda: simulate(plant4, model4, controller="pda", estimator="rls"))

    def comparison() -> None:
        for p, m in ((plant3, model3), (plant4, model4)):
            for c in ("pid", "pda", "smsata", "ba"):
                _ = simulate(p, m, controller=c, estimator="rls").summary

    w8, c8 = _best(comparison, 1)
    # CPU per Monte Carlo run: one thread, so process time is the run's own cost
    wm, cm = _best(lambda: monte_carlo(plant3, controller="pda", estimator="rls", n_runs=20,
                                       anchor_std=0.25, seed=1, threads=1))
    R = 100 if quick else 1000
    w, c = time.perf_counter(), time.process_time()
    mc = monte_carlo(plant3, controller="pda", estimator="rls", n_runs=R, anchor_std=0.25, seed=1)
    tm, cpu_mc = time.perf_counter() - w, time.process_time() - c
    wd, cd = _best(lambda: simulate(plant3, model3, controller="ba", estimator="gradient",
                                    duration=4.0,
                                    integrator="dopri"), 1)
    print(f"\n### Speed (40 s at 1 ms, RK4; load average {load[0]:.1f} before, "
          f"{os.getloadavg()[0]:.1f} after, {os.cpu_count()} cores)\n")
    print("| task | wall time s | CPU time s |")
    print("|---|---|---|")
    print(f"| one run (PDA + RLS, 3 cables, full history; best of 3) | {w1:.3f} | {c1:.3f} |")
    print(f"| one run (PDA + RLS, 4 cables, full history; best of 3) | {w4:.3f} | {c4:.3f} |")
    print(f"| 4 controllers x 2 robots | {w8:.2f} | {c8:.2f} |")
    print(f"| Monte Carlo, per run (3 cables, metrics only, 1 thread; best of 3 x 20 runs) | "
          f"{wm / 20:.4f} | {cm / 20:.4f} |")
    print(f"| Monte Carlo, {R} runs (PDA + RLS, anchor std 0.25 m, "
          f"{mc.info['threads']} threads, {mc.info['threading_layer']}) | {tm:.1f} | "
          f"{cpu_mc:.1f} |")
    print(f"| Dormand-Prince, 4 s (BA + gradient) | {wd:.2f} | {cd:.2f} |")
    df = mc.to_pandas()
    print("\nMonte Carlo: median / 95th percentile of max |e| in the last 5 s: "
          f"{df['max_error_last_5s'].median():.4f} / {df['max_error_last_5s'].quantile(0.95):.4f}"
          f" m; of final anchor error: {df['final_anchor_error'].median():.3f} / "
          f"{df['final_anchor_error'].quantile(0.95):.3f} m; slack runs: "
          f"{int((df['slack_samples'] > 0).sum())}")


def validation() -> None:
    plant, nominal = robot(A3, 200.0), robot(I3, 200.0)
    calibrated = plant.with_anchors(plant.anchors + 0.001)  # every anchor 1 mm off
    print("\n### Validation of a calibration (PD without estimator, 3 cables, Table 4.1)\n")
    print("| duration s | final error nominal m | final error calibrated m | improvement |")
    print("|---|---|---|---|")
    for duration in (20.0, 40.0):
        s = validate(plant, nominal, calibrated, duration=duration).summary
        print(f"| {duration:.0f} | {s['nominal.final_error']:.3f} | "
              f"{s['calibrated.final_error']:.3f} | {s['improvement.final_error']:.1f} |")


ROBOTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "robots")


def rigid() -> None:
    from cableid.io.robotfile import load_robot
    from cableid.model.cable_model import cable_geometry
    from cableid.model.rotation import quat_to_matrix

    print("\n### Rigid platforms (exact model, PID with the default gains, RK4 1 ms)\n")
    print(f"load average {os.getloadavg()[0]:.1f}\n")
    print("| robot | 40-s run wall s (best of 3) | CPU s | target distance m | "
          "error after 10 s m | max e last 5 s m | orientation error last 5 s deg | "
          "logged lengths vs abs(a - p - R b) - offset, max mm |")
    print("|---|---|---|---|---|---|---|---|")
    for name in ("spatial8_rigid_actual", "planar4_rigid_actual"):
        r8 = load_robot(os.path.join(ROBOTS, f"{name}.toml"))
        simulate(r8, r8, duration=0.01)  # compile or load the cache
        wall, cpu = _best(lambda r8=r8: simulate(r8, r8, duration=40.0))
        res = simulate(r8, r8, duration=40.0)
        s = res.summary
        dist = float(np.linalg.norm(res.p_des[-1] - res.p[0]))
        e10 = float(np.linalg.norm(res.error[res.t.searchsorted(10.0)]))
        run = res.to_run()
        L = np.stack([np.interp(run.pose_t, run.cable_t, run.length[:, i])
                      for i in range(run.n_cables)], axis=1)
        R = quat_to_matrix(run.orientation)
        if r8.dimension == 2:
            R = R[:, :2, :2]
        model = cable_geometry(r8, run.pose, R).lengths - r8.length_offsets
        dev = 1e3 * float(np.max(np.abs(L - model)))
        print(f"| {r8.name} | {wall:.3f} | {cpu:.3f} | {dist:.3f} | {e10:.4f} | "
              f"{s['max_error_last_5s']:.5f} | {s['max_orientation_error_last_5s_deg']:.4f} | "
              f"{dev:.3f} |")


def lab() -> None:
    from dataclasses import replace

    import cableid as ci
    from cableid.io.robotfile import load_robot
    from cableid.simulation.synthetic import synthetic_run

    truth = load_robot(os.path.join(ROBOTS, "lab4_vertical_actual.toml"))
    nom0 = load_robot(os.path.join(ROBOTS, "lab4_vertical_nominal.toml"))
    # the issue's lab robot: 3.5 kg in a 3 x 2 m frame (lab4's 4 x 3 m anchors scaled)
    truth = replace(truth.with_anchors(truth.anchors * np.array([0.75, 2.0 / 3.0])), mass=3.5)
    print("\n### Lab robot: validation of a calibration with its confidence\n")
    print("vertical 4-cable point mass, 3.5 kg, 3 x 2 m, stribeck winch friction; nominal "
          "anchors 3-5 cm off (random directions), offsets 0, friction tables 60 % of the "
          "truth; calibrated by `ci.identify` on a 60-s synthetic excitation log; validation "
          "`ci.validate(truth, nominal, calibrated)` with its defaults (PD without estimator, "
          "default gains, stop-and-go trajectory, friction compensation with each model's "
          "tables, 64 calibrated models drawn from anchor_std).\n")
    print("| seed | nominal anchor error cm | calibrated anchor error mm | "
          "max e last 5 s nominal m | calibrated m | calibrated p95 m | nominal / calibrated "
          "| nominal / p95 | samples better than nominal |")
    print("|---|---|---|---|---|---|---|---|---|")
    for seed in (3, 4, 5):
        rng = np.random.default_rng(seed)
        ang = rng.uniform(0.0, 2.0 * np.pi, truth.n_cables)
        mag = rng.uniform(0.03, 0.05, truth.n_cables)
        nom = replace(nom0.with_anchors(truth.anchors + np.stack(
            [mag * np.cos(ang), mag * np.sin(ang)], axis=1)), mass=3.5)
        cal = ci.identify(synthetic_run(truth, duration=60.0, seed=seed), nom).robot
        v = ci.validate(truth, nom, cal)
        a, b = v.nominal.summary, v.calibrated.summary
        c = v.confidence
        k = "max_error_last_5s"
        print(f"| {seed} | {100 * mag.min():.1f}-{100 * mag.max():.1f} | "
              f"{1e3 * np.linalg.norm(cal.anchors - truth.anchors, axis=1).max():.2f} | "
              f"{a[k]:.4f} | {b[k]:.4f} | {c[k + '.p95']:.4f} | {a[k] / b[k]:.1f} | "
              f"{c[k + '.nominal_over_p95']:.1f} | {100 * c[k + '.better_fraction']:.0f} % |")
    print(f"\n{v.statement()}")


def compile_times() -> None:
    import subprocess
    import tempfile

    cases = {
        "point mass, RK4 (warm_up)": "from cableid.simulation import warm_up; warm_up()",
        "rigid platform, RK4": (
            "from cableid.simulation import simulate; "
            f"r = {os.path.join(ROBOTS, 'spatial8_rigid_actual.toml')!r}; "
            "simulate(r, r, duration=0.01)"),
    }
    print(f"\n### Cold compile (empty NUMBA_CACHE_DIR, fresh process; load "
          f"{os.getloadavg()[0]:.1f}, {os.cpu_count()} cores)\n")
    import resource

    print("| kernel | cold: wall s | cold: CPU s | then loading the cache: wall s |")
    print("|---|---|---|---|")
    for label, code in cases.items():
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            times, cpus = [], []
            for _ in range(2):
                t0 = time.perf_counter()
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                subprocess.run([sys.executable, "-c", code], env=env, check=True)
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                times.append(time.perf_counter() - t0)
                cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        print(f"| {label} | {times[0]:.1f} | {cpus[0]:.1f} | {times[1]:.1f} |")


def main() -> int:
    quick = "--quick" in sys.argv
    if "--validation" in sys.argv:
        validation()
        return 0
    if "--rigid" in sys.argv:
        rigid()
        return 0
    if "--lab" in sys.argv:
        lab()
        return 0
    if "--compile" in sys.argv:
        compile_times()
        return 0
    if "--speed" not in sys.argv:
        tables()
        friction()
        validation()
        rigid()
        lab()
    speed(quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
