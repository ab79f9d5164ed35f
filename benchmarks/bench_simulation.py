"""Simulator figures: thesis Tables 4.2 / 4.4, ch. 5 friction compensation, speed.

Run: ``python benchmarks/bench_simulation.py [--quick]`` (``make bench`` runs it). Prints
Markdown tables; the measured figures are copied into ``docs/simulation.md``.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from cableid.controllers import Gains
from cableid.robot import Cable, Robot, StribeckFriction
from cableid.simulation import StopGo, monte_carlo, simulate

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
              "L2 thesis | L2 contract | L2 axis-mean | e_f thesis | max e last 5 s | "
              "max e first 5 s | tension range N | final anchor err m |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for c in ("pda", "pid", "smsata", "ba"):
            for label, m in (("initial", model), ("exact", plant)):
                s = simulate(plant, m, c, "rls").summary()
                th = THESIS[n][c]
                print(f"| {c} | {label} | {th[0]:.1f} | {s['energy']:.0f} | "
                      f"{s['kinetic_work']:.1f} | {th[1]:.3f} | {s['l2_error']:.3f} | "
                      f"{s['l2_error'] / math.sqrt(2):.3f} | {th[2]:.4f} | "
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
            r = simulate(plant, model, "ba", "none", trajectory=traj, duration=60.0, gains=g,
                         compensation=comp, integrator=integ)
            s = r.summary()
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


def speed(quick: bool) -> None:
    plant3, model3 = robot(A3, 200.0), robot(I3, 200.0)
    plant4, model4 = robot(A4, 50.0), robot(I4, 50.0)
    simulate(plant3, model3, "pda", duration=1.0)
    ts = []
    for _ in range(3):
        t = time.perf_counter()
        simulate(plant3, model3, "pda", "rls")
        ts.append(time.perf_counter() - t)
    t = time.perf_counter()
    for p, m in ((plant3, model3), (plant4, model4)):
        for c in ("pid", "pda", "smsata", "ba"):
            simulate(p, m, c, "rls").summary()
    t8 = time.perf_counter() - t
    print("\n### Speed (40 s at 1 ms, RK4)\n")
    print("| task | wall time s |")
    print("|---|---|")
    print(f"| one run (PDA + RLS, 3 cables; best of 3) | {min(ts):.3f} |")
    print(f"| 4 controllers x 2 robots | {t8:.2f} |")
    monte_carlo(plant3, "pda", "rls", n_runs=2, duration=1.0)
    R = 100 if quick else 1000
    t = time.perf_counter()
    mc = monte_carlo(plant3, "pda", "rls", n_runs=R, anchor_std=0.25, seed=1)
    tm = time.perf_counter() - t
    print(f"| Monte Carlo, {R} runs (PDA + RLS, anchor std 0.25 m, 2 threads) | {tm:.1f} |")
    df = mc.to_frame()
    print("\nMonte Carlo: median / 95th percentile of max |e| in the last 5 s: "
          f"{df['max_error_last_5s'].median():.4f} / {df['max_error_last_5s'].quantile(0.95):.4f}"
          f" m; of final anchor error: {df['final_anchor_error'].median():.3f} / "
          f"{df['final_anchor_error'].quantile(0.95):.3f} m; slack runs: "
          f"{int((df['slack_samples'] > 0).sum())}")


def main() -> int:
    quick = "--quick" in sys.argv
    tables()
    friction()
    speed(quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
