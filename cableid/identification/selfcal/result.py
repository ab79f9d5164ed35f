"""A self-calibration as an :class:`~cableid.identification.result.IdentificationResult`: the
calibrated robot (estimates, ``*_std``) and its ``[identification]`` table (``gauge``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from cableid._version import __version__
from cableid.errors import MethodError
from cableid.identification.identifiability import MAX_STD_M
from cableid.identification.layout import Layout
from cableid.identification.result import IdentificationResult
from cableid.identification.selfcal.fit import SelfCalibration, self_calibrate
from cableid.io.run import Run
from cableid.model.robot import Robot, Spool

METHODS = ("auto", "selfcal")
"""Methods that self-calibrate (``auto`` on a log without a pose stream)."""

DESCRIPTION = ("self-calibration: cable lengths alone, platform poses as unknowns "
               "(variable projection, noise-weighted)")


def spools_with(robot: Robot, lay: Layout, theta: np.ndarray, std: np.ndarray
                ) -> list[Spool | None]:
    """``robot``'s spools with the values (and std) of the parameters their ``identify`` lists
    taken from ``theta`` (layout ``lay``)."""
    spools: list[Spool | None] = []
    for i, s in enumerate(robot.spools):
        if s is None:
            spools.append(None)
            continue
        kw: dict[str, float] = {}
        for key in s.identify:
            g = f"spool_{key}"
            if g in lay:
                kw[key] = float(lay.get(theta, g)[i])
                kw[f"{key}_std"] = float(lay.get(std, g)[i])
        spools.append(s.with_values(**kw))
    return spools


def calibrated_robot(sc: SelfCalibration, nominal: Robot) -> Robot:
    """``nominal`` with the estimates and their std (anchors, offsets, spools identified)."""
    lay, theta, std = sc.problem.layout, sc.theta, sc.std
    robot = nominal.with_anchors(lay.get(theta, "anchors"), lay.get(std, "anchors"))
    robot = robot.with_length_offsets(lay.get(theta, "offsets"), lay.get(std, "offsets"))
    if "spool_radius" in lay or "spool_buildup" in lay:
        robot = robot.with_spools(spools_with(robot, lay, theta, std))
    return robot


def table(sc: SelfCalibration, run: Run, log_name: str) -> dict[str, Any]:
    """The ``[identification]`` table of a self-calibration."""
    samples = sc.samples
    rms = float(np.sqrt(np.mean(sc.residuals ** 2))) if sc.residuals.size else 0.0
    noise: dict[str, float] = {"encoder_m": float(np.sqrt(sc.sigma_c ** 2 + float(np.max(
        samples.sigma_within ** 2 / np.median(samples.count))))),
        "encoder_between_poses_m": float(sc.sigma_c),
        "encoder_sample_m": float(np.max(samples.sigma_within))}
    residuals = {"kinematic": rms}
    counts = {"kinematic": samples.n_bins}
    if sc.force_residuals is not None:
        rest = samples.rest
        residuals["force"] = float(np.sqrt(np.mean(sc.force_residuals[rest] ** 2)))
        counts["force"] = int(rest.sum())
        noise["force_N"] = float(sc.sigma_f)
    out: dict[str, Any] = {
        "log": log_name,
        "estimator": DESCRIPTION + ("; force balance at the rest poses"
                                    if sc.problem.force else ""),
        "method": "selfcal",
        "gauge": sc.gauge.kind,
        "gauge_free": sc.gauge.describe(),
        "gauge_fixed_by_priors": sc.gauge.fixed_by_priors(),
        "samples_used": int(samples.count.sum()),
        "poses": samples.n_bins,
        "distinct_poses": int(samples.distinct),
        "rest_poses": int(samples.rest.sum()),
        "residual_rms": rms,
        "residual_rms_unit": "m",
        "residuals": residuals,
        "samples": counts,
        "noise": noise,
        "damage": run.report.to_dict(),
        "identifiability": sc.identifiability.to_dict(),
        "covariance_inflation": float(sc.inflation),
        "starts": int(sc.starts),
        "duration_s": float(run.duration),
        "cableid_version": __version__,
        "success": bool(sc.state.converged),
    }
    if sc.notes:
        out["note"] = "; ".join(sc.notes)
    return out


def identify_selfcal(run: Run, nominal: Robot, *, method: str = "auto",
                     log_name: str = "", max_std: float = MAX_STD_M,
                     say: Callable[[str], None] = lambda stage: None) -> IdentificationResult:
    """Self-calibrate ``nominal`` from a pose-free run (see :mod:`~.fit`) and return the result
    as :func:`cableid.identification.identify` does.

    Raises
    ------
    MethodError
        A method other than ``auto`` or ``selfcal`` (they need a pose stream).
    TooFewPosesError, NotIdentifiableError
        See :func:`~.fit.self_calibrate`.
    """
    if method not in METHODS:
        raise MethodError(
            f"method {method!r} needs a pose stream and the log has none; a log without poses "
            f"is self-calibrated (method auto or selfcal)")
    sc = self_calibrate(run, nominal, max_std=max_std, say=say)
    lay = sc.problem.layout
    ident = table(sc, run, log_name)
    robot = replace(calibrated_robot(sc, nominal), identification=ident)
    samples = sc.samples
    residuals = {"kinematic": sc.residuals}
    residual_t = {"kinematic": samples.t}
    residual_rms = {"kinematic": float(ident["residual_rms"])}
    n_samples = {"kinematic": samples.n_bins}
    if sc.force_residuals is not None:
        rest = samples.rest
        residuals["force"] = sc.force_residuals[rest]
        residual_t["force"] = samples.t[rest]
        residual_rms["force"] = float(ident["residuals"]["force"])
        n_samples["force"] = int(rest.sum())
    info = {"poses": sc.state.poses.p, "pose_t": samples.t, "gauge": sc.gauge.kind,
            "starts": sc.starts, "iterations": sc.state.iterations,
            "rejected": sc.rejected, "covariance_inflation": sc.inflation}
    return IdentificationResult(
        robot=robot, nominal=nominal, theta=sc.theta, cov=sc.cov, names=lay.names,
        method="selfcal", residuals=residuals, residual_t=residual_t,
        residual_rms=residual_rms, n_samples=n_samples,
        noise=dict(ident["noise"]), identifiability=sc.identifiability,
        history=None, success=bool(sc.state.converged), message=sc.state.message, info=info,
        units=lay.units, damage=run.report, t0_ns=int(run.t0_ns))


__all__ = ["DESCRIPTION", "METHODS", "calibrated_robot", "identify_selfcal", "spools_with",
           "table"]
