"""Honesty of the reported stds (issue 15): the actual error against the reported std over
seeds, for the offline fit and each recursive method on the benchmark robots; and static
friction with a noisy logged velocity.

Usage: ``python benchmarks/bench_honesty.py [stds] [friction] [--seeds N] [--json]``
(both sections by default, 20 seeds).

``stds``: for each robot (``thesis3``, ``thesis4``, ``lab4``: the bundled logs' robots and
trajectories, 20 s runs simulated by ``synthetic_run`` from the truth file, identified from the
nominal file) and method, the RMS over seeds and anchor/offset parameters of
``z = (estimate - truth) / reported std``, its largest ``|z|``, the largest error, and how many
seeds were reported as not converged (those are left out of ``z``: the brief asks for honest
stds *or* a non-convergence warning). Honest: RMS ``z`` within [0.5, 2].

``friction``: static friction (``static_pos``, ``static_neg``) from the load cells on the
lab robot with 2 mm/s of white noise on the logged cable velocity: relative error and
``|error| / std`` over seeds.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cableid.identification import identify  # noqa: E402
from cableid.identification.result import nominal_theta  # noqa: E402
from cableid.io.robotfile import load_robot  # noqa: E402
from cableid.simulation.synthetic import synthetic_run  # noqa: E402

ROBOTS = REPO / "data" / "robots"
BENCH = {  # name: truth, nominal, trajectory (the bundled logs')
    "thesis3": ("thesis3_actual", "thesis3_initial", "excitation"),
    "thesis4": ("thesis4_actual", "thesis4_initial", "excitation"),
    "lab4": ("lab4_vertical_actual", "lab4_vertical_nominal", "multisine"),
}
METHODS = ("kinematic", "rls", "kalman", "gradient", "ukf")


def stds(seeds: int, robots: tuple[str, ...] = tuple(BENCH), methods: tuple[str, ...] = METHODS,
         duration: float = 20.0) -> dict:
    """RMS / max of error/std over seeds per robot and method (see the module docstring)."""
    out: dict = {}
    print(f"reported std vs actual error, {seeds} seeds, {duration:g} s runs "
          "(anchors and offsets)")
    print(f"  {'robot':8s} {'method':10s} {'RMS z':>7s} {'max|z|':>7s} {'max err':>9s} "
          f"{'not conv.':>9s} {'s/fit':>6s}")
    for name in robots:
        truth_file, nominal_file, traj = BENCH[name]
        truth, nominal = load_robot(ROBOTS / f"{truth_file}.toml"), \
            load_robot(ROBOTS / f"{nominal_file}.toml")
        runs = [synthetic_run(truth, trajectory=traj, duration=duration, cable_rate=100.0,  # type: ignore[arg-type]
                              seed=1000 + s) for s in range(seeds)]
        for method in methods:
            zs, errs, warned, t0 = [], [], 0, time.perf_counter()
            for run in runs:
                res = identify(run, nominal, method=method, history_points=0)
                geo = [k for k, u in enumerate(res.units) if u == "m"]
                tr = nominal_theta(truth, res.names)[geo]
                err = res.theta[geo] - tr
                errs.append(float(np.abs(err).max()))
                if not res.success:
                    warned += 1
                    continue
                zs.append(err / res.std.to_numpy()[geo])
            secs = (time.perf_counter() - t0) / len(runs)
            a = np.abs(np.concatenate(zs)) if zs else np.array([np.nan])
            row = {"rms_z": float(np.sqrt(np.mean(a**2))), "max_z": float(np.max(a)),
                   "max_err_m": max(errs), "not_converged": warned, "seeds": seeds,
                   "s_per_fit": secs}
            out.setdefault(name, {})[method] = row
            print(f"  {name:8s} {method:10s} {row['rms_z']:7.2f} {row['max_z']:7.2f} "
                  f"{row['max_err_m'] * 1000:7.2f}mm {warned:5d}/{seeds:<3d} {secs:6.2f}",
                  flush=True)
    return out


def friction(seeds: int, velocity_noise: float = 2e-3, duration: float = 60.0) -> dict:
    """Static friction from the load cells with ``velocity_noise`` [m/s] on the logged cable
    velocity (lab robot, multisine): relative error and |error|/std over seeds and cables."""
    truth = load_robot(ROBOTS / "lab4_vertical_actual.toml")
    nominal = load_robot(ROBOTS / "lab4_vertical_nominal.toml")
    out = {}
    for label, sigma in (("clean", 0.0), (f"{velocity_noise * 1000:g} mm/s", velocity_noise)):
        rel, z = [], []
        for s in range(seeds):
            run = synthetic_run(truth, trajectory="multisine", duration=duration,
                                cable_rate=200.0, seed=2000 + s)
            if sigma > 0 and run.velocity is not None:
                rng = np.random.default_rng(3000 + s)
                run = replace(run, velocity=run.velocity
                              + sigma * rng.standard_normal(run.velocity.shape))
            res = identify(run, nominal, history_points=0)
            for c in truth.cable_names:
                for key in ("static_pos", "static_neg"):
                    name = f"{c}.{key}"
                    est, std = res.estimate(name)
                    true = float(nominal_theta(truth, (name,))[0])
                    rel.append(abs(est - true) / abs(true))
                    z.append(abs(est - true) / std)
        za = np.array(z)
        out[label] = {"max_rel_err": float(np.max(rel)), "mean_rel_err": float(np.mean(rel)),
                      "rms_z": float(np.sqrt(np.mean(za**2))), "max_z": float(za.max())}
        print(f"static friction, velocity noise {label}: mean relative error "
              f"{out[label]['mean_rel_err'] * 100:.1f} %, max {out[label]['max_rel_err'] * 100:.1f}"
              f" %, RMS |error|/std {out[label]['rms_z']:.2f}, max {out[label]['max_z']:.2f}",
              flush=True)
    return out


def main() -> int:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    seeds = 20
    if "--seeds" in sys.argv:
        seeds = int(sys.argv[sys.argv.index("--seeds") + 1])
        args = [a for a in args if a != str(seeds)]
    sections = args or ["stds", "friction"]
    results: dict = {}
    if "stds" in sections:
        results["stds"] = stds(seeds)
    if "friction" in sections:
        results["friction"] = friction(seeds)
    if "--json" in sys.argv:
        print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
