"""``cableid plan``: check the inputs, design the run (:mod:`~.design`), write the CSV of
poses (``pose, x, y[, z]`` [m]) or, with ``trajectory``, the time series (``t, x, y[, z]``
[s, m]), the predicted std per parameter beside it (``<output stem>_std.csv``: ``parameter,
std_m, random_std_m``, and ``log_std_m`` — the existing log's alone — with a log) and the
plot."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cableid.io.files import atomic_output, check_readable, check_writable
from cableid.io.robotfile import load_robot

PathLike = str | os.PathLike[str]


def plan_files(robot: PathLike, output: PathLike, *, poses: int = 40, mode: str = "selfcal",
               criterion: str = "D", noise: float = 1e-4, samples_per_pose: int = 1,
               log: PathLike | None = None, plot: PathLike | None = None,
               seed: int = 0, candidates: int = 2000, trajectory: bool = False, speed: float = 0.1,
               rate: float = 100.0, dwell: float = 0.0) -> list[str]:
    """What ``cableid plan`` does; returns the summary lines. Nothing is written on error."""
    from cableid.errors import DesignError
    from cableid.identification.design import CRITERIA, MODES, design_run, design_trajectory

    nominal = load_robot(Path(robot))
    if mode not in MODES:
        raise DesignError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
    if criterion not in CRITERIA:
        raise DesignError(f"--criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if candidates < 1:
        raise DesignError(f"--candidates must be >= 1, got {candidates}")
    if trajectory:
        for flag, v, lo in (("--speed", speed, 0.0), ("--rate", rate, 0.0)):
            if not (np.isfinite(v) and v > lo):
                raise DesignError(f"{flag} must be a number > 0, got {v}")
        if not (np.isfinite(dwell) and dwell >= 0):
            raise DesignError(f"--dwell must be a number >= 0, got {dwell}")
    if log is not None:
        check_readable(log, "log")
    out = check_writable(output, "output")
    std_path = check_writable(out.with_name(out.stem + "_std.csv"), "output")
    png = check_writable(plot, "plot") if plot is not None else None
    prior = None
    lines = []
    if log is not None:
        prior, nominal, have = _log_information(Path(log), nominal, noise)
        lines.append(f"{log}: {have} poses self-calibrated; designing {poses} more")
    design = design_run(nominal, poses, mode=mode, criterion=criterion, noise=noise,
                        samples_per_pose=samples_per_pose, prior_info=prior, seed=seed,
                        candidates=candidates)
    d = nominal.dimension
    traj = None
    if trajectory:
        traj = design_trajectory(nominal, design, speed=speed, rate=rate, dwell=dwell,
                                 prior_info=prior)
    with atomic_output(out, "output") as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            if traj is None:
                fh.write("pose," + ",".join("xyz"[:d]) + "\n")
                for k, p in enumerate(design.poses):
                    fh.write(f"{k}," + ",".join(f"{v:.6f}" for v in p) + "\n")
            else:
                fh.write("t," + ",".join("xyz"[:d]) + "\n")
                for t, p in zip(traj.t, traj.p, strict=True):
                    fh.write(f"{t:.6f}," + ",".join(f"{v:.6f}" for v in p) + "\n")
    std = design.std if traj is None else traj.std
    with atomic_output(std_path, "output") as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write("parameter,std_m,random_std_m"
                     + (",log_std_m" if design.before_std is not None else "") + "\n")
            for k, (n, s, r) in enumerate(zip(design.names, std, design.random_std,
                                              strict=True)):
                extra = ("" if design.before_std is None else f",{design.before_std[k]:.6g}")
                fh.write(f"{n},{s:.6g},{r:.6g}{extra}\n")
    if png is not None:
        from cableid.plotting.design import plot_design

        plot_design(design, nominal, png, trajectory=traj)
    est = design.std > 0
    lines.append(f"designed {poses} rest poses ({criterion}-optimal, {mode}) from "
                 f"{design.candidates} wrench-feasible candidates")
    worst = design.names[int(np.argmax(design.std))]
    lines.append(f"predicted std: median {np.median(design.std[est]) * 1000:.3g} mm, largest "
                 f"{np.max(design.std[est]) * 1000:.3g} mm ({worst}); a random run of the same "
                 f"length (uniform in the workspace): median "
                 f"{np.median(design.random_std[est]) * 1000:.3g} mm ({design.gain():.2f}x)")
    if design.before_std is not None:
        b = design.before_std[est]
        lines.append("the log alone: " + (f"median {np.median(b) * 1000:.3g} mm" if np.all(
            np.isfinite(b)) else "some values undetermined") + f"; after {poses} more poses "
            f"at the suggested positions: median {np.median(design.std[est]) * 1000:.3g} mm")
    if traj is not None:
        lines.append(f"trajectory through them: {traj.t[-1]:.1f} s at {speed:g} m/s, "
                     f"{traj.t.size} samples at {rate:g} Hz; predicted std median "
                     f"{np.median(traj.std[est]) * 1000:.3g} mm")
    lines.append(f"wrote {out}, {std_path}" + (f", {png}" if png is not None else ""))
    return lines


def _log_information(log: Path, nominal, noise: float):
    """Information of an existing pose-free log at its self-calibrated robot (free parameters
    of the nominal's layout), the calibrated robot (priors kept) and its pose count."""
    from dataclasses import replace

    from cableid.identification.selfcal.fit import self_calibrate
    from cableid.identification.selfcal.result import calibrated_robot
    from cableid.identification.selfcal.solver import normal_equations
    from cableid.io.reader import read_run

    run = read_run(log, nominal)
    sc = self_calibrate(run, nominal)
    from cableid.identification.selfcal.fit import weights

    del noise  # the log's own noise estimate weighs its poses
    w = weights(sc.samples, sc.sigma_c, None,
                replace(sc.problem, force=False))
    A = normal_equations(replace(sc.problem, force=False), sc.theta, sc.samples,
                         sc.state.poses, w).A
    robot = calibrated_robot(sc, nominal)
    robot = replace(robot, cables=tuple(replace(c, prior=n.prior) for c, n in
                                        zip(robot.cables, nominal.cables, strict=True)))
    return A, robot, sc.samples.n_bins


__all__ = ["plan_files"]
