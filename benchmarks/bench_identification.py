"""Identification benchmarks: accuracy against the Cramer-Rao bound, friction, thesis
comparison, speed. Prints the figures quoted in docs/identification.md.

Usage: ``python benchmarks/bench_identification.py [accuracy] [friction] [thesis] [speed]
[recursive]``
(all sections by default). ``--seeds N`` sets the Monte Carlo size (default 6); ``--json``
also prints the figures as JSON; ``BENCH_ROBOTS=0,3`` picks robots for the accuracy section,
``BENCH_METHOD=joint`` the ``identify`` method (default ``auto``).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from conftest import (  # noqa: E402
    THESIS_3_ACTUAL,
    THESIS_3_INITIAL,
    THESIS_4_ACTUAL,
    THESIS_4_INITIAL,
    make_robot,
)

from cableid.identification import identify  # noqa: E402
from cableid.identification.data import window_mean  # noqa: E402
from cableid.identification.layout import Layout  # noqa: E402
from cableid.identification.models import (  # noqa: E402
    cable_stiffness,
    force_jacobian,
    whitening,
)
from cableid.identification.result import nominal_theta  # noqa: E402
from cableid.model.kinematics import unit_vectors_and_lengths  # noqa: E402
from cableid.model.robot import StribeckFriction  # noqa: E402
from cableid.simulation.sensors import SensorNoise  # noqa: E402
from cableid.simulation.synthetic import synthetic_run, trajectory_states  # noqa: E402

FR = StribeckFriction(static_neg=-3.0, coulomb_neg=-5.0, static_pos=3.0, coulomb_pos=5.0,
                      viscous=20.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                      deadband=0.002)


def robots():
    """(label, truth, nominal) for the four robots of the figures."""
    rng = np.random.default_rng(42)
    out = []
    t3 = make_robot(THESIS_3_ACTUAL, offsets=[0.4, -0.3, 0.2]).with_friction([FR] * 3)
    out.append(("planar 3-cable (thesis Table 3.2)", t3,
                t3.with_anchors(np.array(THESIS_3_INITIAL)).with_length_offsets(np.zeros(3))))
    t4 = make_robot(THESIS_4_ACTUAL, tmin=50.0, offsets=[0.3, -0.2, 0.5, 0.1])
    t4 = t4.with_friction([FR] * 4)
    out.append(("planar 4-cable (thesis Table 3.3)", t4,
                t4.with_anchors(np.array(THESIS_4_INITIAL)).with_length_offsets(np.zeros(4))))
    lab = make_robot([[0, 0], [4, 0], [4, 3], [0, 3]], mass=10.0, gravity=[0, -9.81],
                     tmin=5.0, tmax=500.0, offsets=[0.1, 0.2, -0.1, 0.05])
    lab = lab.with_friction([FR] * 4)
    out.append(("vertical 4-cable lab robot, gravity", lab,
                lab.with_anchors(lab.anchors + rng.uniform(-0.05, 0.05, (4, 2)))
                .with_length_offsets(np.zeros(4))))
    cube = np.array([[x, y, z] for x in (0, 6) for y in (0, 5) for z in (0, 4)], float)
    sp = make_robot(cube, mass=20.0, gravity=[0, 0, -9.81], tmin=10.0, tmax=1500.0,
                    offsets=np.linspace(-0.2, 0.2, 8)).with_friction([FR] * 8)
    out.append(("spatial 8-cable, gravity", sp,
                sp.with_anchors(sp.anchors + rng.uniform(-0.1, 0.1, (8, 3)))
                .with_length_offsets(np.zeros(8))))
    return out


def crb(truth, run, noise: SensorNoise, duration: float, force: bool = True) -> np.ndarray:
    """Cramer-Rao bound (covariance) of anchors and offsets for the run's sampling.

    Every camera sample ``k`` measures the platform position ``p_k`` (camera noise), the cable
    lengths ``|a_i - p_k| - o_i`` (encoder noise; interpolated between two encoder samples, 2/3
    of its variance on average) and, with tensions, the force balance
    ``sum_i tau_i u_i(a, p_k) - m (p_ddot_k - g)`` (load-cell noise averaged over the camera
    interval). The positions ``p_k`` are unknown nuisance parameters: the Fisher information of
    the anchors and offsets is the Schur complement over each sample's ``p_k``. Accelerations
    are taken as known, so the bound is still optimistic where the force model matters.
    """
    lay = Layout(truth.cable_names, truth.dimension, ("anchors", "offsets"))
    P = lay.size
    n, d = truth.n_cables, truth.dimension
    p, _, a = trajectory_states(truth, run.pose_t, duration=duration, seed=0)
    N = p.shape[0]
    u, _ = unit_vectors_and_lengths(truth.anchors, p)
    sp, se = noise.pose, noise.length * np.sqrt(2 / 3)
    # rows: camera (d), lengths (n), force (d); columns: theta (P) and p_k (d)
    A = [np.zeros((N, d, P))]
    B = [np.broadcast_to(np.eye(d) / sp, (N, d, d))]
    Jl = np.zeros((N, n, P))
    for i in range(n):
        Jl[:, i, i * d:(i + 1) * d] = u[:, i] / se
        Jl[:, i, lay.slice("offsets").start + i] = -1.0 / se
    A.append(Jl)
    B.append(-u / se)
    if run.tension is not None and force:
        dtp = float(np.median(np.diff(run.pose_t)))
        pc, _, ac = trajectory_states(truth, run.cable_t, duration=duration, seed=0)
        from cableid.simulation.synthetic import realising_tensions

        tau, _ = window_mean(run.cable_t, realising_tensions(truth, pc, ac), run.pose_t,
                             dtp / 2)
        per = max(1.0, dtp * float(1 / np.median(np.diff(run.cable_t))))
        cov = noise.tension**2 / per * np.einsum("kid,kie->kde", u, u)
        W = whitening(cov)  # (N, d, d)
        Ja = force_jacobian(truth.anchors, p, tau, np.eye(d), lay)  # (N, d, P)
        K = cable_stiffness(truth.anchors, p, tau)  # d(residual)/dp = -K
        A.append(np.einsum("kef,kfp->kep", W, Ja))
        B.append(-np.einsum("kef,kfg->keg", W, K))
    A = np.concatenate(A, axis=1)
    B = np.concatenate(B, axis=1)
    AtB = np.einsum("krp,krq->kpq", A, B)
    BtB = np.einsum("krp,krq->kpq", B, B)
    info = np.einsum("krp,krq->pq", A, A) - np.einsum(
        "kpd,kdq->pq", AtB, np.linalg.solve(BtB, np.transpose(AtB, (0, 2, 1))))
    return np.linalg.inv(info)


def accuracy(seeds: int) -> dict:
    print("== accuracy near the physical limit (joint fit, 60 s runs, "
          f"{seeds} seeds per noise level)")
    out = {}
    levels = [SensorNoise(pose=1e-3, tension=1.0), SensorNoise(pose=2e-3, tension=2.0),
              SensorNoise(pose=0.5e-3, tension=0.5)]
    pick = [int(a) for a in os.environ.get("BENCH_ROBOTS", "0,1,2,3").split(",")]
    for label, truth, nominal in [r for k, r in enumerate(robots()) if k in pick]:
        rows = []
        for noise in levels:
            z, zk, errs, stds, bounds = [], [], [], [], []
            t_fit = 0.0
            for seed in range(seeds):
                run = synthetic_run(truth, duration=60.0, seed=seed, noise=noise,
                                    command=False)
                t = time.perf_counter()
                res = identify(run, nominal, history_points=0,
                               method=os.environ.get("BENCH_METHOD", "auto"))
                t_fit += time.perf_counter() - t
                P = len(truth.cable_names) * (truth.dimension + 1)
                tr = nominal_theta(truth, res.names)[:P]
                bound = np.sqrt(np.diag(crb(truth, run, noise, 60.0)))
                bound_k = np.sqrt(np.diag(crb(truth, run, noise, 60.0, force=False)))
                err = res.theta[:P] - tr
                z.append(err / bound)
                zk.append(err / bound_k)
                errs.append(err)
                stds.append(res.std.to_numpy()[:P])
                bounds.append(bound)
            z = np.array(z)
            zk = np.array(zk)
            spread = np.sqrt(np.mean(np.array(errs) ** 2, axis=0))
            ratio = np.mean(np.array(stds), axis=0) / spread
            eff = np.mean(np.array(stds), axis=0) / np.mean(np.array(bounds), axis=0)
            row = {
                "pose_mm": noise.pose * 1e3, "tension_N": noise.tension,
                "max_abs_err_over_crb": float(np.abs(z).max()),
                "rms_err_over_crb": float(np.sqrt(np.mean(z**2))),
                "max_abs_err_over_crb_lengths": float(np.abs(zk).max()),
                "rms_err_over_crb_lengths": float(np.sqrt(np.mean(zk**2))),
                "std_over_actual_min": float(ratio.min()),
                "std_over_actual_max": float(ratio.max()),
                "std_over_crb_median": float(np.median(eff)),
                "max_abs_err_mm": float(np.abs(np.array(errs)).max() * 1e3),
                "crb_anchor_mm_median": float(np.median(np.array(bounds)) * 1e3),
                "fit_s": t_fit / seeds,
            }
            rows.append(row)
            print(f"  {label:40s} pose {row['pose_mm']:.1f} mm, tension {noise.tension:.1f} N:"
                  f" max|err|/CRB {row['max_abs_err_over_crb']:.2f}, "
                  f"RMS {row['rms_err_over_crb']:.2f} (lengths-only CRB: max "
                  f"{row['max_abs_err_over_crb_lengths']:.2f}, RMS "
                  f"{row['rms_err_over_crb_lengths']:.2f})"
                  f"; std/actual {row['std_over_actual_min']:.2f}-{row['std_over_actual_max']:.2f}"
                  f"; std/CRB {row['std_over_crb_median']:.2f}; max|err| "
                  f"{row['max_abs_err_mm']:.3f} mm; CRB {row['crb_anchor_mm_median']:.3f} mm; "
                  f"{row['fit_s']:.1f} s/fit", flush=True)
        out[label] = rows
    return out


def friction(seeds: int) -> dict:
    print("== friction (60 s runs): relative error of viscous and Coulomb terms")
    out = {}
    for label, truth, nominal in robots():
        nominal = nominal.with_friction([FR.with_theta([-1, -1, 1, 1, 5])] * truth.n_cables)
        for mode in ("load cells", "dynamics"):
            rel = []
            for seed in range(max(2, seeds // 3)):
                run = synthetic_run(truth, duration=60.0, seed=100 + seed,
                                    tension=mode == "load cells")
                res = identify(run, nominal, history_points=0)
                for c in res.robot.cables:
                    f = c.friction
                    rel.append([abs(f.viscous - 20) / 20, abs(f.coulomb_pos - 5) / 5,
                                abs(f.coulomb_neg + 5) / 5])
            rel = np.array(rel)
            out[f"{label} / {mode}"] = {"viscous_max": float(rel[:, 0].max()),
                                        "coulomb_max": float(rel[:, 1:].max())}
            print(f"  {label:40s} {mode:10s}: viscous max {rel[:, 0].max() * 100:.2f} %, "
                  f"Coulomb max {rel[:, 1:].max() * 100:.2f} %", flush=True)
    return out


def thesis() -> dict:
    """Thesis Sec. 3.5: excitation eq. 3.38 with Table 3.1, robots of Tables 3.2 / 3.3."""
    from cableid.estimators import RLS, NormalisedGradient
    from cableid.model.kinematics import structure_matrix
    from cableid.model.parametric import force_balance_regressor

    print("== thesis comparison (Sec. 3.5): convergence time of RLS vs gradient")
    out = {}
    cases = [("3-cable", THESIS_3_ACTUAL, THESIS_3_INITIAL, 9.0, 0.024),
             ("4-cable", THESIS_4_ACTUAL, THESIS_4_INITIAL, 10.0, 0.03)]
    dt = 1e-3
    t = np.arange(0, 45.0, dt)
    for name, actual, initial, w0, d in cases:
        truth = make_robot(actual, tmin=50.0)

        def traj(tt, w0=w0, d=d):
            return np.stack([0.83 + d * w0 * tt * np.cos(np.pi * tt),
                             -4.33 + d * w0 * tt * np.sin(np.pi * tt)], -1)

        p = traj(t)
        # quasi-static internal tensions (the thesis' homogeneous solutions): A tau = 0, the
        # projection of a uniform tension on the null space of A; the spiral of eq. 3.38 leaves
        # the force-closure region once a tension turns negative: stop there
        A = structure_matrix(truth.anchors, p)
        one = np.full(truth.n_cables, 1000.0)
        AAt = np.einsum("ndk,nek->nde", A, A)
        tau = one - np.einsum("ndk,nd->nk", A, np.linalg.solve(
            AAt, np.einsum("ndk,k->nd", A, one)[..., None])[..., 0])
        bad = np.flatnonzero(np.any(tau <= 1.0, axis=1))
        stop = bad[0] if bad.size else t.size
        p, tau, tt = p[:stop], tau[:stop], t[:stop]
        lengths = np.linalg.norm(truth.anchors[None] - p[:, None], axis=-1)
        W, Z = force_balance_regressor(tau, lengths, p)
        theta0 = np.array(initial, dtype=float)
        res = {}
        for est_name, est in (("RLS", RLS(forgetting=1.0, p0=1e3)),
                              ("gradient", NormalisedGradient(gamma=6.0, alpha=0.0, dt=dt))):
            est.reset(theta0.copy())
            est.fit(W, Z)
            err = np.abs(est.history_ - truth.anchors[None]).max(axis=(1, 2))
            for pct in (5, 1):
                thr = pct / 100 * np.abs(theta0 - truth.anchors).max()  # of the initial error
                above = np.flatnonzero(err > thr)
                tc = float(tt[above[-1] + 1]) if above.size and above[-1] + 1 < tt.size else (
                    0.0 if not above.size else float("inf"))
                res[est_name if pct == 1 else f"{est_name}_5pct"] = tc
            res[f"{est_name}_final_error_mm"] = float(err[-1] * 1e3)
        res["run_s"] = float(tt[-1])
        out[name] = res
        print(f"  {name} (spiral feasible for {tt[-1]:.1f} s): error below 5 % / 1 % of the "
              f"initial error: RLS at {res['RLS_5pct']:.2f} / {res['RLS']:.2f} s (thesis: "
              f"< 15 s); gradient at {res['gradient_5pct']:.1f} / {res['gradient']:.1f} s "
              f"(thesis: > 30 s); final errors "
              f"{res['RLS_final_error_mm']:.2g} / {res['gradient_final_error_mm']:.3g} mm",
              flush=True)
    return out


def speed() -> dict:
    """10-minute, 1 kHz log: identify vs decoding with the mcap library and json.loads."""
    from mcap.reader import make_reader

    from cableid.io import write_run

    print("== speed (10-minute log, pose 100 Hz, cables 1 kHz, JSON encoding)")
    truth = robots()[1][1]
    nominal = robots()[1][2]
    d = Path(tempfile.mkdtemp())
    run = synthetic_run(truth, duration=600.0, seed=1)
    log = write_run(d / "long.mcap", run, truth, encoding="json")
    from cableid.io.robotfile import save_robot

    robot = save_robot(nominal, d / "nominal.toml")
    t = time.perf_counter()
    n = 0
    with open(log, "rb") as fh:
        for _, _, msg in make_reader(fh).iter_messages():
            json.loads(msg.data)
            n += 1
    t_decode = time.perf_counter() - t
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "cableid", "identify", str(log), "--robot", str(robot),
           "--output", str(d / "cal.toml"), "-q"]
    timer = Path("/usr/bin/time")
    if timer.exists():  # the child's own peak resident set (GNU time, KiB)
        cmd = [str(timer), "-f", "PEAK_KIB %M", *cmd]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    t_ident = time.perf_counter() - t
    peak_lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("PEAK_KIB")]
    if peak_lines:
        peak = int(peak_lines[-1].split()[1]) / 1024
    else:
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    ok = proc.returncode == 0
    print(f"  decode {n} messages (mcap + json.loads): {t_decode:.1f} s; cableid identify: "
          f"{t_ident:.1f} s (ratio {t_ident / t_decode:.2f}, exit {proc.returncode}); "
          f"peak memory {peak:.0f} MiB", flush=True)
    if not ok:
        print(proc.stderr)
    # recursive estimators' throughput
    from cableid.estimators import RLS, KalmanRW

    rng = np.random.default_rng(0)
    N = 1_000_000
    Phi = rng.standard_normal((N, 5))
    Z = Phi @ np.arange(5.0) + 0.1 * rng.standard_normal(N)
    rates = {}
    for name, est in (("RLS", RLS()), ("KalmanRW(block=1000)", KalmanRW(r=0.01, block=1000))):
        est.reset(np.zeros(5))
        t = time.perf_counter()
        est.fit(Phi, Z)
        rates[name] = N / (time.perf_counter() - t)
    from cableid.estimators import KinematicUKF

    ukf = KinematicUKF(4, 2).reset(np.concatenate([truth.anchors.ravel(), np.zeros(4)]))
    t = time.perf_counter()
    ukf.fit(run.pose[:500], run.length[:5000:10])
    rates["UKF (per step)"] = 500 / (time.perf_counter() - t)
    for k, v in rates.items():
        print(f"  {k}: {v:,.0f} samples/s")
    return {"decode_s": t_decode, "identify_s": t_ident, "ratio": t_ident / t_decode,
            "peak_mib": peak, "rates": rates, "messages": n}


def recursive(seeds: int) -> dict:
    """Honesty of the recursive methods' std: normalised errors of anchors and offsets on
    20 s runs of the planar 4-cable robot (seeds 5, 6, ...), next to the offline fit."""
    t4 = make_robot(THESIS_4_ACTUAL, tmin=50.0, offsets=[0.3, -0.2, 0.5, 0.1])
    nominal = t4.with_anchors(np.array(THESIS_4_INITIAL)).with_length_offsets(np.zeros(4))
    z: dict[str, list[np.ndarray]] = {}
    err: dict[str, list[float]] = {}
    for seed in range(5, 5 + seeds):
        run = synthetic_run(t4, duration=20.0, seed=seed, cable_rate=200.0)
        for method in ("kinematic", "rls", "kalman", "ukf", "gradient"):
            res = identify(run, nominal, method=method, history_points=0)
            tr = nominal_theta(t4, res.names)
            geo = slice(0, 12)
            z.setdefault(method, []).append(((res.theta - tr) / res.std.to_numpy())[geo])
            err.setdefault(method, []).append(float(np.abs(res.theta - tr)[geo].max()))
    print(f"recursive methods, {seeds} seeds: RMS and max |error / reported std|, max error")
    out = {}
    for method, zs in z.items():
        a = np.abs(np.array(zs))
        out[method] = {"rms_z": float(np.sqrt(np.mean(a**2))), "max_z": float(a.max()),
                       "max_err_m": max(err[method])}
        print(f"  {method:10s} RMS z {out[method]['rms_z']:6.2f}  max |z| "
              f"{out[method]['max_z']:6.2f}  max error {out[method]['max_err_m'] * 1000:7.1f} mm",
              flush=True)
    return out


def main() -> int:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    seeds = 6
    if "--seeds" in sys.argv:
        seeds = int(sys.argv[sys.argv.index("--seeds") + 1])
        args = [a for a in args if a != str(seeds)]
    sections = args or ["accuracy", "friction", "thesis", "speed", "recursive"]
    results = {}
    if "thesis" in sections:
        results["thesis"] = thesis()
    if "accuracy" in sections:
        results["accuracy"] = accuracy(seeds)
    if "friction" in sections:
        results["friction"] = friction(seeds)
    if "speed" in sections:
        results["speed"] = speed()
    if "recursive" in sections:
        results["recursive"] = recursive(seeds)
    if "--json" in sys.argv:
        print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
