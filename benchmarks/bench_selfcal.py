"""Self-calibration figures (docs/selfcal.md): known-truth runs without a pose stream.

    python benchmarks/bench_selfcal.py [hangprinter] [continuous] [scale] [plan] [real]
                                       [start] [honest] [--seeds N]

* ``hangprinter`` — Hangprinter-like 4-cable spatial point mass (A, B, C low on a ~3 m
  triangle, D 2.45 m above home), 40 rest poses, encoder noise 0.1 mm, offsets unknown (nominal
  0, truth 1.7-2.5 m); nominal anchors 2-5 cm off and 20-30 cm off;
* ``continuous`` — spatial 8-cable (60 s at 200 Hz, 20 um) and planar 4-cable (thesis Table 3.3,
  60 s at 200 Hz, 20 um) continuous runs, pose stream dropped;
* ``scale`` — a 10-minute run at 1 kHz (planar 4-cable), ``identify`` on the run in memory;
* ``plan`` — ``cableid plan``'s design: predicted std vs the spread realised over seeds, and
  a random run of the same length;
* ``start`` — the nominal 20-30 cm off against 2-5 cm off on the same data (Hangprinter-like
  40 rest poses, spatial 8-cable continuous): the same optimum?
* ``honest`` — reported std vs actual spread over many seeds (Hangprinter-like);
* ``rigid`` — a spatial rigid platform, attachments known;
* ``author`` / ``real_given`` — the Hangprinter author's cost (reimplemented) on the real
  samples, and cableid with every position the repository gives;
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


def start(seeds: int) -> None:
    """Robustness of the start: for each seed one data set, fitted from a nominal 2-5 cm off
    and from one 20-30 cm off (every coordinate, random signs, a new draw per seed); the two
    fits compared after the best rigid alignment (the gauge follows the nominal) and the
    offsets directly. Hangprinter-like 40 rest poses and the spatial 8-cable continuous run."""
    s8 = load_robot(Path("data/robots/spatial8_actual.toml"))
    s8 = s8.with_length_offsets(np.linspace(0.05, 0.5, 8))
    hp = robot(HP, HP_OFF)
    for name, truth in (("hangprinter 40 rest poses", hp), ("spatial8 continuous 60 s", s8)):
        diffs, offs, errs, t_fit = [], [], [], []
        for seed in range(seeds):
            rng = np.random.default_rng(500 + seed)
            if truth is hp:
                P = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2], (40, 3))
                run = rest_pose_run(truth, P, samples_per_pose=1, encoder_noise=1e-4, seed=seed)
            else:
                run = without_poses(synthetic_run(
                    truth, duration=60.0, pose_rate=10.0, cable_rate=200.0,
                    noise=SensorNoise(length=2e-5, jitter=0.0), tension=False, command=False,
                    velocity=False, friction=False, seed=seed))
            fits = []
            for lo, hi in ((0.02, 0.05), (0.20, 0.30)):
                off = rng.uniform(lo, hi, truth.anchors.shape) * np.sign(
                    rng.normal(size=truth.anchors.shape))
                nominal = truth.with_anchors(truth.anchors + off).with_length_offsets(
                    np.zeros(truth.n_cables))
                t0 = time.perf_counter()
                fits.append(identify(run, nominal))
                t_fit.append(time.perf_counter() - t0)
            a0, a1 = (f.robot.anchors for f in fits)
            diffs.append(np.max(np.abs(align(a1, a0) - a0)))
            offs.append(np.max(np.abs(fits[1].robot.length_offsets
                                      - fits[0].robot.length_offsets)))
            errs.append(np.max(np.linalg.norm(align(a1, truth.anchors) - truth.anchors, axis=1)))
        print(f"start {name}: nominal 20-30 cm off vs 2-5 cm off, {seeds} seeds: largest "
              f"anchor difference after alignment {max(diffs) * 1000:.2g} mm, offsets "
              f"{max(offs) * 1000:.2g} mm; max aligned anchor error from 20-30 cm "
              f"{max(errs) * 1000:.3f} mm; {np.mean(t_fit):.1f} s per fit")


def honest(seeds: int) -> None:
    """Reported std vs actual spread over many seeds (Hangprinter-like, 40 rest poses, 0.1 mm,
    nominal 2-5 cm off, a new pose set per seed): per gauge-fixed value, the mean reported
    std over the spread of the estimates (the estimates in the nominal gauge, offsets
    gauge-free), and the z-scores' RMS (error over reported std, offsets)."""
    truth = robot(HP, HP_OFF)
    rng = np.random.default_rng(100)
    off = rng.uniform(0.02, 0.05, HP.shape) * np.sign(rng.normal(size=HP.shape))
    nominal = robot(HP + off, np.zeros(4))
    E, S, Z = [], [], []
    t0 = time.perf_counter()
    for seed in range(seeds):
        P = np.random.default_rng(seed).uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2], (40, 3))
        run = rest_pose_run(truth, P, samples_per_pose=1, encoder_noise=1e-4, seed=seed)
        r = identify(run, nominal)
        ea, sa, eo, so, a = errors(r, truth)
        E.append(np.r_[a.ravel(), r.robot.length_offsets])
        S.append(np.r_[sa.ravel(), so])
        Z.append(eo / so)
    E, S = np.array(E), np.array(S)
    ratio = S.mean(axis=0) / E.std(axis=0, ddof=1)
    # the spread of n samples is known to about 1/sqrt(2 (n - 1))
    print(f"honest stds, hangprinter 40 rest poses, {seeds} seeds: reported std / actual spread "
          f"{ratio.min():.2f}-{ratio.max():.2f} (median {np.median(ratio):.2f}; the spread "
          f"itself +-{100 / np.sqrt(2 * (seeds - 1)):.0f} %), offsets' RMS z "
          f"{np.sqrt(np.mean(np.square(Z))):.2f}; {(time.perf_counter() - t0) / seeds:.2f} s "
          f"per fit")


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


def rigid() -> None:
    """A rigid platform self-calibrated with its attachments taken as known (contract): the
    spatial 8-cable rigid robot (data/robots/spatial8_rigid_*.toml), 60 rest poses tilted up
    to 0.15 rad, 20 um, no pose stream, nominal anchors up to 3 cm off; attachments known
    exactly, and the nominal file's (3 mm off the truth's)."""
    from cableid.model.rotation import so3_exp

    truth = load_robot(Path("data/robots/spatial8_rigid_actual.toml"))
    nom = load_robot(Path("data/robots/spatial8_rigid_nominal.toml"))
    rng = np.random.default_rng(0)
    lo, hi = truth.anchors.min(axis=0), truth.anchors.max(axis=0)
    c = 0.5 * (lo + hi)
    P = rng.uniform(c + 0.3 * (lo - c), c + 0.3 * (hi - c), (60, 3))
    R = so3_exp(rng.uniform(-0.15, 0.15, (60, 3)))
    run = rest_pose_run(truth, P, rotations=R, encoder_noise=2e-5, seed=1)
    exact = replace(nom, cables=tuple(replace(c, attachment=t.attachment)
                                      for c, t in zip(nom.cables, truth.cables, strict=True)))
    for label, nominal in (("attachments known exactly", exact),
                           ("the nominal file's attachments (3 mm off)", nom)):
        t0 = time.perf_counter()
        r = identify(run, nominal.with_length_offsets(np.zeros(truth.n_cables)))
        dt = time.perf_counter() - t0
        ea, sa, eo, so, _ = errors(r, truth)
        print(f"rigid spatial8, 60 rest poses, 20 um, {label}: max aligned anchor error "
              f"{np.max(np.linalg.norm(ea, axis=1)) * 1000:.2f} mm, max offset error "
              f"{np.max(np.abs(eo)) * 1000:.2f} mm (max {np.max(np.abs(eo) / so):.1f} std), "
              f"gauge {r.robot.identification['gauge']}, {dt:.0f} s")


# -- the Hangprinter author's solver, reimplemented from reading simulation.py ---------------
# (tobbelobb/auto-calibration-simulation-for-hangprinter, commit 00be078): its cost is the sum
# over samples and cables of (|a_k - p_i| - |a_k| - dl_ik)^2 [mm^2], the line length relative to
# home from the motor angle through the HP4 spool with buildup (buildup factor 0.05 held, the
# four spool radii free in [74, 80] mm), the anchors and the unknown positions bounded by boxes
# (the frame: home at the origin; the rotation is left to the bounds), minimised from random
# starts in the bounds (the author: SLSQP, 20 starts, or Powell; here scipy's bounded
# least-squares, the same cost). Written here from the description, not copied.
HP_GEAR, HP_BUILDUP = 12.75, 0.05
HP_MECH = np.array([2.0, 2.0, 2.0, 4.0])
HP_ANCHOR_LO = np.array([-500, -4000, -300, 300, 0, -300, -4000, 0, -300, -500, -500, 1000.0])
HP_ANCHOR_HI = np.array([500, 500, 200, 4000, 4000, 200, -300, 4000, 200, 500, 500, 4000.0])
HP_POS_LO, HP_POS_HI = np.array([-3000.0, -3000.0, -100.0]), np.array([3000.0, 3000.0, 6000.0])


def hp_line(deg: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Line length relative to home [mm] from motor degrees: the spool turns by theta = deg /
    gear [rad]; it pays out theta (r - q theta / 4) of line (its radius shrinking with the line
    it gives), shared by the mechanical advantage."""
    theta = np.deg2rad(deg) / HP_GEAR
    return theta * (r - HP_BUILDUP * theta / 4.0) / HP_MECH


def hp_residuals(x: np.ndarray, deg: np.ndarray, known: np.ndarray) -> np.ndarray:
    u = deg.shape[0]
    free = ~np.all(np.isfinite(known), axis=1)
    a = x[:12].reshape(4, 3)
    p = known.copy()
    p[free] = x[12:12 + 3 * int(free.sum())].reshape(-1, 3)
    r = x[-4:]
    rel = np.linalg.norm(a[None] - p[:, None], axis=2) - np.linalg.norm(a, axis=1)[None]
    return (rel - hp_line(deg, r)[:u]).ravel()


def hp_jacobian(x: np.ndarray, deg: np.ndarray, known: np.ndarray) -> np.ndarray:
    """d residuals / d x of :func:`hp_residuals` (u*4, x.size)."""
    u = deg.shape[0]
    free = ~np.all(np.isfinite(known), axis=1)
    a = x[:12].reshape(4, 3)
    p = known.copy()
    p[free] = x[12:12 + 3 * int(free.sum())].reshape(-1, 3)
    v = a[None] - p[:, None]
    e = v / np.linalg.norm(v, axis=2, keepdims=True)
    J = np.zeros((u, 4, x.size))
    for k in range(4):
        J[:, k, 3 * k:3 * k + 3] = e[:, k] - a[k] / np.linalg.norm(a[k])
    col = 12 + 3 * np.cumsum(free) - 3
    for i in np.flatnonzero(free):
        J[i, :, col[i]:col[i] + 3] = -e[i]
    theta = np.deg2rad(deg) / HP_GEAR
    for k in range(4):
        J[:, k, x.size - 4 + k] = -theta[:, k] / HP_MECH[k]
    return J.reshape(u * 4, x.size)


def hp_solve(deg: np.ndarray, known: np.ndarray, starts: int, seed: int,
             warm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None):
    """The author's cost minimised from ``starts`` random starts (and from ``warm``: anchors,
    positions, radii); (anchors (4, 3) [mm], positions (u, 3), radii (4,), cost [mm^2])."""
    from scipy.optimize import least_squares

    free = ~np.all(np.isfinite(known), axis=1)
    k = int(free.sum())
    lo = np.r_[HP_ANCHOR_LO, np.tile(HP_POS_LO, k), np.full(4, 74.0)]
    hi = np.r_[HP_ANCHOR_HI, np.tile(HP_POS_HI, k), np.full(4, 80.0)]
    rng = np.random.default_rng(seed)
    best = None
    inits = [rng.uniform(lo, hi) for _ in range(starts)]
    if warm is not None:
        inits.append(np.clip(np.r_[warm[0].ravel(), warm[1][free].ravel(), warm[2]], lo, hi))
    for x0 in inits:
        sol = least_squares(hp_residuals, x0, jac=hp_jacobian, bounds=(lo, hi),
                            args=(deg, known), method="trf", x_scale="jac", max_nfev=500)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    x = best.x
    p = known.copy()
    p[free] = x[12:12 + 3 * k].reshape(-1, 3)
    return x[:12].reshape(4, 3), p, x[-4:], 2.0 * best.cost


def hp_predict(a: np.ndarray, r: np.ndarray, deg: np.ndarray, p: np.ndarray | None) -> float:
    """RMS [mm] of one sample's four length residuals: at its given position ``p``, or at the
    position that fits its lengths best (one redundant length)."""
    from scipy.optimize import least_squares

    dl = hp_line(deg[None], r)[0]

    def res(q):
        return np.linalg.norm(a - q, axis=1) - np.linalg.norm(a, axis=1) - dl

    if p is None:
        p = least_squares(res, np.zeros(3)).x
    return float(np.sqrt(np.mean(res(p) ** 2)))


def hp_frame(a: np.ndarray) -> np.ndarray:
    """Anchors rotated about home (the origin) into the author's frame: D on the z axis, then
    A in the y-z plane on the -y side."""
    from scipy.spatial.transform import Rotation

    d = a[3] / np.linalg.norm(a[3])
    axis = np.cross(d, [0.0, 0.0, 1.0])
    s = np.linalg.norm(axis)
    R = np.eye(3) if s < 1e-12 else Rotation.from_rotvec(
        axis / s * np.arctan2(s, d[2])).as_matrix()
    b = a @ R.T
    phi = np.arctan2(b[0, 0], -b[0, 1])
    Rz = Rotation.from_euler("z", phi).as_matrix()
    return b @ Rz.T


def author(starts: int = 10) -> None:
    """The author's cost on the same real samples as ``real``: home the one known position
    (as cableid), and every position the repository gives known (the author's usage); residual
    RMS, leave-one-out, anchors in the author's frame against the hand-measured ones."""
    import importlib.util

    here = Path(__file__).resolve().parents[1] / "data" / "hangprinter"
    spec = importlib.util.spec_from_file_location("hp_samples", here / "make_samples.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    deg = np.array(mod.MOTOR_DEGREES)
    xyz = np.array(mod.XYZ_MM)
    hand = np.array(mod.HAND_MEASURED_MM)
    u = deg.shape[0]
    home_only = np.full((u, 3), np.nan)
    home_only[mod.HOME] = 0.0
    for label, known in (("home known", home_only), ("all positions given", xyz)):
        t0 = time.perf_counter()
        a, p, r, cost = hp_solve(deg, known, starts, 0)
        dt = time.perf_counter() - t0
        res = hp_residuals(np.r_[a.ravel(), p[~np.all(np.isfinite(known), axis=1)].ravel(), r],
                           deg, known)
        af = hp_frame(a)
        loo = []
        for k in range(u):
            if k == mod.HOME:
                continue
            keep = np.arange(u) != k
            # one random start and the full fit's solution (the author restarts at random;
            # the warm start only saves time)
            ak, _, rk, _ = hp_solve(deg[keep], known[keep], 1, k + 1, (a, p[keep], r))
            given = None if label == "home known" else xyz[k]
            loo.append(hp_predict(ak, rk, deg[k], given))
        print(f"author's cost, {label} ({u} samples, {starts} starts, {dt:.1f} s): residual RMS "
              f"{np.sqrt(np.mean(res ** 2)):.2f} mm; radii {np.round(r, 2).tolist()} mm; "
              f"anchors (author's frame) {np.round(af, 0).tolist()} mm; minus hand-measured "
              f"{np.round(af - hand, 0).tolist()} mm; leave-one-out RMS "
              f"{np.sqrt(np.mean(np.square(loo))):.2f} mm (median {np.median(loo):.2f} mm)")


def real_given() -> None:
    """cableid on the samples with every position the repository gives known: the same
    self-calibration, the positions held; residual RMS, estimates and stds, and leave-one-out
    (each sample's lengths predicted at its given position by the fit without it)."""
    from cableid.identification.selfcal.fit import self_calibrate
    from cableid.identification.selfcal.result import calibrated_robot
    from cableid.io.csvimport import read_csv
    from cableid.model.cable_model import cable_model_lengths, encoder_lengths

    here = Path(__file__).resolve().parents[1] / "data" / "hangprinter"
    nominal = load_robot(here / "hp4_nominal.toml")
    run = read_csv(here / "hp4_odrive_degrees_xyz.csv", nominal).run
    t0 = time.perf_counter()
    sc = self_calibrate(run, nominal, max_std=1.0)
    dt = time.perf_counter() - t0
    lay = sc.problem.layout
    a, sa = lay.get(sc.theta, "anchors"), lay.get(sc.std, "anchors")
    hand = nominal.anchors
    z = np.where(sa > 0, (hand - a) / np.where(sa > 0, sa, 1.0), 0.0)

    def resid(robot, k):
        L = cable_model_lengths(robot, run.pose[k][None])[0]
        e = encoder_lengths(robot, run.length[k][None])[0] + robot.length_offsets
        return float(np.sqrt(np.mean((L - e) ** 2)))

    rob = calibrated_robot(sc, nominal)
    rms = np.sqrt(np.mean([resid(rob, k) ** 2 for k in range(run.cable_t.size)]))
    loo = []
    for k in range(run.cable_t.size):
        keep = np.arange(run.cable_t.size) != k
        sub = replace(run, cable_t=run.cable_t[keep], length=run.length[keep],
                      pose_t=run.pose_t[keep], pose=run.pose[keep])
        fit = self_calibrate(sub, nominal, max_std=10.0)
        loo.append(resid(calibrated_robot(fit, nominal), k))
    print(f"cableid, all positions given ({dt:.1f} s): residual RMS {rms * 1000:.2f} mm, gauge "
          f"{sc.gauge.kind}; anchors {np.round(a * 1000, 0).tolist()} mm, std "
          f"{np.round(sa * 1000, 0).tolist()} mm; hand-measured within 2 std: "
          f"{int(np.sum((np.abs(z) <= 2) & (sa > 0)))} of {int(np.sum(sa > 0))} (largest |z| "
          f"{np.max(np.abs(z)):.2f}); leave-one-out RMS "
          f"{np.sqrt(np.mean(np.square(loo))) * 1000:.2f} mm (median "
          f"{np.median(loo) * 1000:.2f} mm)")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    seeds = 8
    if "--seeds" in sys.argv:
        seeds = int(sys.argv[sys.argv.index("--seeds") + 1])
        args = [a for a in args if a != str(seeds)]
    todo = args or ["hangprinter", "continuous", "scale", "plan", "real", "real_given",
                    "author", "start", "honest", "rigid"]
    print(f"# bench_selfcal ({time.strftime('%Y-%m-%d')}, {seeds} seeds)")
    for name in todo:
        {"hangprinter": lambda: hangprinter(seeds), "continuous": lambda: continuous(seeds),
         "scale": scale, "plan": lambda: plan(seeds), "real": real,
         "start": lambda: start(seeds), "honest": lambda: honest(seeds), "author": author,
         "real_given": real_given, "rigid": rigid}[name]()
