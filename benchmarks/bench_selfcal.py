"""Self-calibration figures (docs/selfcal.md): known-truth runs without a pose stream.

    python benchmarks/bench_selfcal.py [hangprinter] [continuous] [scale] [plan] [real]
                                       [--seeds N]

* ``hangprinter`` — Hangprinter-like 4-cable spatial point mass (A, B, C low on a ~3 m
  triangle, D 2.45 m above home), 40 rest poses, encoder noise 0.1 mm, offsets unknown (nominal
  0, truth 1.7-2.5 m); nominal anchors 2-5 cm off and 20-30 cm off;
* ``continuous`` — spatial 8-cable (60 s at 200 Hz, 20 um) and planar 4-cable (thesis Table 3.3,
  60 s at 200 Hz, 20 um) continuous runs, pose stream dropped;
* ``scale`` — a 10-minute run at 1 kHz (planar 4-cable), ``identify`` on the run in memory;
* ``plan`` — ``cableid plan``'s design: predicted std vs the spread realised over seeds, and
  a random run of the same length;
* ``real`` — the public Hangprinter samples (data/hangprinter): estimates against the
  hand-measured anchors, leave-one-out prediction.

Anchors are compared after the best rigid alignment to the truth (the gauge); "z" is the error
over the reported std (the gauge-fixed std, in the nominal frame); "std/actual" the reported
std over the RMS error over seeds (offsets are gauge-free; anchors in the nominal gauge).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cableid.identification import identify  # noqa: E402
from cableid.identification.design import design_run  # noqa: E402
from cableid.io.robotfile import load_robot  # noqa: E402
from cableid.model.robot import Cable, Robot  # noqa: E402
from cableid.simulation.rest_poses import rest_pose_run, without_poses  # noqa: E402
from cableid.simulation.sensors import SensorNoise  # noqa: E402
from cableid.simulation.synthetic import synthetic_run  # noqa: E402

HP = np.array([[0.0, -1.712, -0.118], [1.493, 0.861, -0.127], [-1.487, 0.874, -0.0755],
               [0.0, 0.0, 2.453]])
HP_OFF = np.array([1.716, 1.728, 1.726, 2.453])


def robot(anchors, offsets, *, mass=1.2, gravity=(0.0, 0.0, -9.81), tmin=1.0, tmax=60.0,
          name="bench") -> Robot:
    anchors = np.asarray(anchors, dtype=float)
    cables = tuple(Cable(name=n, anchor=anchors[i], length_offset=float(offsets[i]),
                         tension_min=tmin, tension_max=tmax)
                   for i, n in enumerate("ABCDEFGH"[: anchors.shape[0]]))
    return Robot(name=name, dimension=anchors.shape[1], mass=mass,
                 gravity=np.asarray(gravity[: anchors.shape[1]]), cables=cables)


def align(a, b):
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    s = np.eye(a.shape[1])
    s[-1, -1] = np.sign(np.linalg.det(u @ vt))
    rot = (u @ s @ vt).T
    return (a - ca) @ rot.T + cb


def errors(r, truth):
    a = r.robot.anchors
    err_a = align(a, truth.anchors) - truth.anchors
    std_a = np.array([c.anchor_std for c in r.robot.cables])
    err_o = r.robot.length_offsets - truth.length_offsets
    std_o = np.array([c.length_offset_std for c in r.robot.cables])
    return err_a, std_a, err_o, std_o, a


def hangprinter(seeds: int) -> None:
    truth = robot(HP, HP_OFF)
    rng = np.random.default_rng(100)
    for label, lo, hi in (("2-5 cm", 0.02, 0.05), ("20-30 cm", 0.20, 0.30)):
        off = rng.uniform(lo, hi, HP.shape) * np.sign(rng.normal(size=HP.shape))
        nominal = robot(HP + off, np.zeros(4))
        rows, est = [], []
        t0 = time.perf_counter()
        for seed in range(seeds):
            P = np.random.default_rng(seed).uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2], (40, 3))
            run = rest_pose_run(truth, P, samples_per_pose=1, encoder_noise=1e-4, seed=seed)
            r = identify(run, nominal)
            ea, sa, eo, so, a = errors(r, truth)
            rows.append((np.max(np.linalg.norm(ea, axis=1)), np.max(np.abs(eo)),
                         np.max(np.abs(eo) / so)))
            est.append(np.r_[a.ravel(), r.robot.length_offsets, sa.ravel(), so])
        dt = (time.perf_counter() - t0) / seeds
        rows_a = np.array(rows)
        E = np.array(est)
        P12 = HP.size
        spread = E[:, : P12 + 4].std(axis=0, ddof=1)
        mean_std = E[:, P12 + 4:].mean(axis=0)
        ratio = mean_std / spread
        # aligned anchors over reported std (the std in the nominal gauge bounds them)
        print(f"hangprinter nominal {label}: max aligned anchor error "
              f"{rows_a[:, 0].max() * 1000:.2f} mm, max offset error "
              f"{rows_a[:, 1].max() * 1000:.2f} mm (max {rows_a[:, 2].max():.2f} std), "
              f"std/actual spread {ratio.min():.2f}-{ratio.max():.2f} (anchors in the nominal "
              f"gauge and offsets, {seeds} seeds), {dt:.2f} s per fit")
        if label == "2-5 cm":
            first = E[:, : P12 + 4]
        else:
            same = np.max(np.abs(np.array([align(e[:P12].reshape(4, 3), HP) for e in E]) -
                                 np.array([align(e[:P12].reshape(4, 3), HP) for e in first])))
            print(f"  same optimum as from the 2-5 cm nominal: largest difference after "
                  f"alignment {same * 1000:.2g} mm")


def continuous(seeds: int) -> None:
    s8 = load_robot(Path("data/robots/spatial8_actual.toml"))
    s8 = s8.with_length_offsets(np.linspace(0.05, 0.5, 8))
    thesis4 = robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]],
                    [0.1, 0.2, 0.3, 0.4], mass=50.0, gravity=(0.0, 0.0), tmin=50.0, tmax=2000.0)
    thesis4 = replace(thesis4, name="thesis4")
    for truth, off in ((s8, 0.04), (thesis4, 0.5)):
        rows = []
        z = []
        t0 = time.perf_counter()
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            nominal = truth.with_anchors(truth.anchors + rng.uniform(-off, off,
                                                                     truth.anchors.shape))
            nominal = nominal.with_length_offsets(np.zeros(truth.n_cables))
            run = synthetic_run(truth, duration=60.0, pose_rate=10.0, cable_rate=200.0,
                                noise=SensorNoise(length=2e-5, jitter=0.0), tension=False,
                                command=False, velocity=False, friction=False, seed=seed)
            r = identify(without_poses(run), nominal)
            ea, sa, eo, so, _ = errors(r, truth)
            rows.append((np.max(np.linalg.norm(ea, axis=1)), np.max(np.abs(eo))))
            z.append(eo / so)
        dt = (time.perf_counter() - t0) / seeds
        rows_a = np.array(rows)
        zr = float(np.sqrt(np.mean(np.square(z))))
        print(f"{truth.name} continuous 60 s at 200 Hz, 20 um: max aligned anchor error "
              f"{rows_a[:, 0].max() * 1000:.3f} mm, max offset error "
              f"{rows_a[:, 1].max() * 1000:.3f} mm, RMS offset error/std {zr:.2f} ({seeds} "
              f"seeds), {dt:.1f} s per fit")


def scale() -> None:
    truth = robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]],
                  [0.1, 0.2, 0.3, 0.4], mass=50.0, gravity=(0.0, 0.0), tmin=50.0, tmax=2000.0)
    run = synthetic_run(truth, duration=600.0, pose_rate=10.0, cable_rate=1000.0,
                        noise=SensorNoise(length=2e-5, jitter=0.0), tension=False, command=False,
                        velocity=False, friction=False, seed=1)
    nominal = truth.with_anchors(truth.anchors + 0.3).with_length_offsets(np.zeros(4))
    t0 = time.perf_counter()
    r = identify(without_poses(run), nominal)
    dt = time.perf_counter() - t0
    ea, *_ = errors(r, truth)
    print(f"scale: 10 min at 1 kHz ({run.cable_t.size} samples, {r.n_samples['kinematic']} "
          f"bins): identify {dt:.1f} s, max aligned anchor error "
          f"{np.max(np.linalg.norm(ea, axis=1)) * 1000:.3f} mm")


def plan(seeds: int) -> None:
    """The designed run against random runs of the same length (positions uniform in the
    feasible workspace, new ones per seed): predicted and realised (simulated with noise,
    self-calibrated, spread over seeds) std, for D and A, pose-free; pose-based predicted."""
    from cableid.identification.design import design_trajectory, random_poses

    truth = robot(HP, HP_OFF)
    nominal = robot(HP + 0.03, np.zeros(4))
    for crit in ("D", "A"):
        t0 = time.perf_counter()
        d = design_run(nominal, 40, noise=1e-4, candidates=2000, criterion=crit)
        dt = time.perf_counter() - t0
        ok = d.std > 0
        est: dict[str, list] = {"designed": [], "random": []}
        for seed in range(seeds):
            rand = random_poses(nominal, 40, seed=1000 + seed)
            for kind, P in (("designed", d.poses), ("random", rand)):
                run = rest_pose_run(truth, P, encoder_noise=1e-4, seed=seed)
                r = identify(run, nominal)
                est[kind].append(np.r_[r.robot.anchors.ravel(), r.robot.length_offsets])
        real = np.array(est["designed"]).std(axis=0, ddof=1)[ok]
        real_r = np.array(est["random"]).std(axis=0, ddof=1)[ok]
        ratio = real / d.std[ok]
        pred_gain = d.random_std[ok] / d.std[ok]
        print(f"plan {crit}-optimal, 40 rest poses, Hangprinter-like, 0.1 mm ({dt:.1f} s): "
              f"predicted gain over uniform random {np.median(pred_gain):.2f}x median "
              f"({pred_gain.min():.2f}-{pred_gain.max():.2f}); realised/predicted std "
              f"{ratio.min():.2f}-{ratio.max():.2f} (median {np.median(ratio):.2f}, {seeds} "
              f"seeds); realised random/designed {np.median(real_r / real):.2f}x median "
              f"({(real_r / real).min():.2f}-{(real_r / real).max():.2f}); realised random / "
              f"predicted random {np.median(real_r / d.random_std[ok]):.2f}")
    dp = design_run(nominal, 40, noise=1e-4, candidates=2000, mode="pose")
    okp = dp.std > 0
    print(f"plan D-optimal pose-based (camera), 40 poses: predicted gain "
          f"{np.median(dp.random_std[okp] / dp.std[okp]):.2f}x median")
    t0 = time.perf_counter()
    tr = design_trajectory(nominal, d, speed=0.1, rate=100.0)
    print(f"plan --trajectory through the 40 designed poses at 0.1 m/s, 100 Hz: "
          f"{tr.t[-1]:.0f} s, {tr.t.size} samples, predicted median std "
          f"{np.median(tr.std[ok]) * 1000:.3f} mm (rest poses: "
          f"{np.median(d.std[ok]) * 1000:.3f} mm) ({time.perf_counter() - t0:.1f} s)")


def real() -> None:
    """The Hangprinter samples (data/hangprinter, written by make_samples.py): self-calibrated
    as a user would (import, identify), the hand-measured anchors against the estimates and
    their std, and leave-one-out: each sample's lengths predicted by the calibration fitted
    without it (the platform position solved from the sample's four lengths, one redundant)."""
    from cableid.identification.selfcal.fit import self_calibrate
    from cableid.identification.selfcal.problem import Problem
    from cableid.identification.selfcal.samples import pose_samples
    from cableid.identification.selfcal.solver import Weights
    from cableid.io.csvimport import read_csv

    here = Path(__file__).resolve().parents[1] / "data" / "hangprinter"
    nominal = load_robot(here / "hp4_nominal.toml")
    run = read_csv(here / "hp4_odrive_degrees.csv", nominal).run
    sc = self_calibrate(run, nominal, max_std=1.0)
    lay = sc.problem.layout
    a, sa = lay.get(sc.theta, "anchors"), lay.get(sc.std, "anchors")
    hand = nominal.anchors
    z = np.where(sa > 0, (hand - a) / np.where(sa > 0, sa, 1.0), 0.0)
    print(f"real Hangprinter samples: {sc.samples.n_bins} poses (home known), residual RMS "
          f"{np.sqrt(np.mean(sc.residuals ** 2)) * 1000:.2f} mm, noise between poses "
          f"{sc.sigma_c * 1000:.2f} mm, gauge {sc.gauge.kind}")
    for i, c in enumerate(nominal.cable_names):
        print(f"  {c}: estimate {np.round(a[i] * 1000, 0).tolist()} mm, std "
              f"{np.round(sa[i] * 1000, 0).tolist()} mm, hand-measured "
              f"{np.round(hand[i] * 1000, 0).tolist()} mm, (hand - estimate)/std "
              f"{np.round(z[i], 2).tolist()}")
    print(f"  hand-measured anchors within 2 std: {int(np.sum((np.abs(z) <= 2) & (sa > 0)))} of "
          f"{int(np.sum(sa > 0))} estimated coordinates (largest |z| {np.max(np.abs(z)):.2f})")

    def predict(robot, k):
        s = pose_samples(run, robot)
        sub = s.subset(np.array([k]))
        sub = replace(sub, known=None)
        pr = replace(Problem.of(robot, sub), force=False)
        w = Weights(np.ones((1, robot.n_cables)))
        poses = pr.initial_poses(pr.nominal, sub)
        poses, _ = pr.solve_poses(pr.nominal, sub, poses, w.length, None, iterations=30)
        r, _, _ = pr.evaluate(pr.nominal, sub, poses, w.length, None, with_theta=False)
        return float(np.sqrt(np.mean(r ** 2)))

    from cableid.identification.selfcal.result import calibrated_robot

    loo, base = [], []
    for k in range(run.cable_t.size):
        if k == 8:
            continue  # the home sample fixes the frame
        keep = np.arange(run.cable_t.size) != k
        sub_run = replace(run, cable_t=run.cable_t[keep], length=run.length[keep],
                          pose_t=run.pose_t, pose=run.pose)
        fit = self_calibrate(sub_run, nominal, max_std=10.0)
        loo.append(predict(calibrated_robot(fit, nominal), k))
        base.append(predict(nominal, k))
    print(f"  leave-one-out over {len(loo)} samples: RMS length residual of the held-out "
          f"sample {np.sqrt(np.mean(np.square(loo))) * 1000:.2f} mm (median "
          f"{np.median(loo) * 1000:.2f} mm); with the hand-measured anchors and nominal spools "
          f"{np.sqrt(np.mean(np.square(base))) * 1000:.2f} mm")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    seeds = 8
    if "--seeds" in sys.argv:
        seeds = int(sys.argv[sys.argv.index("--seeds") + 1])
        args = [a for a in args if a != str(seeds)]
    todo = args or ["hangprinter", "continuous", "scale", "plan", "real"]
    print(f"# bench_selfcal ({time.strftime('%Y-%m-%d')}, {seeds} seeds)")
    for name in todo:
        {"hangprinter": lambda: hangprinter(seeds), "continuous": lambda: continuous(seeds),
         "scale": scale, "plan": lambda: plan(seeds), "real": real}[name]()
