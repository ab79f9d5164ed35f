"""``identify`` (a log or a run in memory -> a result) and ``identify_files`` (the
``cableid identify`` command: checks, identify, save, report).

The way of one log::

    identify(log, robot)
      read the robot file and the log (once each)   cableid.io
      align the streams on the pose stamps          data.align
      plan: method + what the run carries + robot   plan.make_plan -> FitPlan
      enough motion?                                identifiability.check_motion
      carry out the plan                            offline.fit_offline, recursive.fit_recursive
      what does the run determine?                  identifiability.analyse
      friction from the load cells (if planned)     friction.friction_from_load_cells
      calibrated robot, [identification] table      -> IdentificationResult

This module imports only light modules at its top (the CLI checks its inputs before numpy's
numerical stack is loaded); :func:`identify` imports the fitting modules when it runs.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid._version import __version__
from cableid.errors import (
    CableNameError,
    IdentificationError,
    LengthPoseMismatchError,
    NotIdentifiableError,
    TopicMapError,
)
from cableid.identification.diagnose import units_and_frame
from cableid.identification.identifiability import (
    MAX_STD_M,
    Identifiability,
    analyse,
    check_motion,
    rotation_advice,
)
from cableid.identification.layout import Layout
from cableid.identification.plan import METHODS, FitPlan, check_method, describe
from cableid.io.bag import check_log
from cableid.io.files import check_readable, check_writable
from cableid.io.robotfile import load_robot
from cableid.io.run import Run
from cableid.io.topics import TopicMap, load_topic_map
from cableid.model.robot import FRICTION_IDENTIFIED, Robot

if TYPE_CHECKING:
    from cableid.identification.data import AlignedData
    from cableid.identification.friction import LoadCellFriction
    from cableid.identification.result import Estimate, IdentificationResult

MIN_POSE_SAMPLES = 8
"""A run with fewer pose samples is self-calibrated, those poses taken as known."""

Progress = bool | Callable[[str], None]
PathLike = str | os.PathLike[str]


def identify(
    log_or_run: PathLike | Run,
    robot: PathLike | Robot,
    *,
    topics: PathLike | TopicMap | None = None,
    method: str = "auto",
    progress: Progress = False,
    log_name: str | None = None,
    max_std: float = MAX_STD_M,
    history_points: int = 40,
) -> IdentificationResult:
    """Identify anchors, length offsets and friction of ``robot`` from a log or a run.

    Writes nothing and prints nothing unless ``progress`` asks for stage names.

    Parameters
    ----------
    log_or_run : path or Run
        An MCAP log (file or rosbag2 directory), read once, or a run already in memory
        (:func:`cableid.io.read_run`, a simulation), cables in the robot's order.
    robot : path or Robot
        Nominal robot (file or object): names, mass, gravity, bounds, friction constants,
        initial guesses.
    topics : path or TopicMap, optional
        Topic map for reading the log (only with a log path).
    method : str
        One of :data:`~cableid.identification.plan.METHODS` (the plan's rules are in
        :mod:`cableid.identification.plan`). ``auto``: joint kinematic + force fit when the
        run has lengths and tensions, kinematic with lengths only, force with tensions only;
        friction from the load cells (``measured - command``) when the robot has friction
        tables and the run tensions and commands (CONTRACT.md). ``dynamics``: the kinematic
        fit plus friction from the dynamics, for runs with commands but no load cells.
    progress : bool or callable
        ``True`` prints stage names on stderr; a callable receives them.
    log_name : str, optional
        Recorded as ``log`` in the ``[identification]`` table (default: the log path, or for
        a run the log it was read from, ``Run.source``: "" for a run made in memory).
    max_std : float
        Anchors/offsets with a larger standard deviation [m] make the run "not identifiable".
    history_points : int
        Points of the estimate history (growing-window re-fits) of the offline methods.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    MethodError
        Unknown method or one the run lacks the data for.
    RobotFileError, InputFileNotFoundError, LogError
        A bad robot file or log (see :func:`cableid.io.read_run`).
    CableNameError
        The run's cables are not the robot's.
    NotIdentifiableError
        Too little motion: the run does not determine the anchors / offsets.
    """
    from cableid.identification.data import align, drop_absurd
    from cableid.identification.friction import friction_from_load_cells
    from cableid.identification.normal_equations import information_covariance
    from cableid.identification.offline import fit_offline
    from cableid.identification.plan import plan_for
    from cableid.identification.recursive import fit_recursive

    check_method(method)
    nominal = robot if isinstance(robot, Robot) else load_robot(Path(robot))
    say = progress_printer(progress)
    run, log_name = _read(log_or_run, nominal, topics, progress is True, log_name)
    check_run(run, nominal)
    run, absurd = drop_absurd(run, nominal)  # damaged values (1e300): left out, reported
    if method == "selfcal" or run.pose_t.size < MIN_POSE_SAMPLES:
        # CONTRACT "Self-calibration": no pose stream -> the poses are unknowns (#14); a few
        # poses (too few for a pose-based fit: home, hand-measured ones) are known poses
        from cableid.identification.selfcal.result import identify_selfcal

        return identify_selfcal(run, nominal, method=method, log_name=log_name,
                                max_std=max_std, say=say)
    say("aligning streams")
    data = align(run, orientation=nominal.is_rigid)
    plan = plan_for(method, data, nominal)
    pose_report = run.report.streams.get("pose")
    spread = pose_report.axis_spread if pose_report is not None else None
    mismatch = units_and_frame(data, nominal, spread, strict=True)
    if mismatch is not None:  # clear-cut: say so before a fit that cannot succeed
        raise LengthPoseMismatchError(mismatch.message)
    try:
        check_motion(data.pose[~data.smooth.outlier], data.smooth.noise)
        if plan.recursive:
            say(f"running {plan.estimator}")
            est = fit_recursive(plan, data, nominal)
        else:
            est = fit_offline(plan, data, nominal, say=say, history_points=history_points)
        ident = analyse(est.info, est.cov, est.layout, max_std=max_std)
        # attachments need rotation: say which, and what motion (#12); a recursive estimate
        # that has not converged says so instead (its noise, refined at a far estimate, makes
        # every direction look weak)
        if nominal.is_rigid and (not plan.recursive or est.converged):
            span = None if data.orientation is None else data.orientation.span_deg
            noise_r = 0.0 if data.orientation is None else data.orientation.noise
            from cableid.identification.priors import prior_std

            held = frozenset(n for n, s in zip(est.layout.names,
                                               prior_std(est.layout, nominal), strict=True)
                             if np.isfinite(s))
            # what the run determines: the data's information (a recursive estimate's cov
            # also holds its distance from the optimum, which is not the motion's fault)
            data_ident = ident if not plan.recursive else analyse(
                est.info, information_covariance(est.info), est.layout, max_std=max_std)
            advice = rotation_advice(data_ident, est.info, est.layout, span, noise_r, held)
            if advice is not None:
                raise NotIdentifiableError(advice)
        require_determined(ident, est.layout, recursive=plan.recursive, max_std=max_std)
    except NotIdentifiableError as err:
        # "too little motion" is often wrong units or a wrong frame: name those instead
        found = units_and_frame(data, nominal, spread, strict=False)
        if found is not None:
            raise LengthPoseMismatchError(f"{found.message} (the fit alone said: {err})") \
                from err
        raise
    load_cells = None
    if plan.friction == "load_cells":
        say("fitting friction")
        load_cells = friction_from_load_cells(data, nominal, est.layout.get(est.theta, "anchors"))
    return _result(plan, est, ident, load_cells, run, data, nominal, log_name, absurd)


def identify_files(
    log: PathLike,
    robot: PathLike,
    output: PathLike,
    *,
    topics: PathLike | None = None,
    method: str = "auto",
    report: PathLike | None = None,
    progress: bool = True,
) -> IdentificationResult:
    """Read a log and a nominal robot file, identify, write the calibrated robot file.

    Every input is checked before the log is read (the robot file first: a bad robot file
    fails before the log is touched); nothing is written on error (an existing output file is
    left as it was). A short summary goes to stdout and the repairs made to a damaged log to
    stderr (unless ``progress`` is False, when only the repairs are printed).

    Parameters
    ----------
    log : path
        MCAP log, or a rosbag2 directory.
    robot : path
        Nominal robot file (TOML).
    output : path
        Calibrated robot file to write (TOML).
    topics : path, optional
        Topic map (TOML).
    method : str
        One of :data:`~cableid.identification.plan.METHODS`.
    report : path, optional
        Directory for the report (PNG plots, Markdown, estimate-history MCAP).
    progress : bool
        Progress on stderr and summary on stdout.

    Returns
    -------
    IdentificationResult
    """
    nominal = load_robot(Path(robot))
    check_log(log)
    if topics is not None:
        check_readable(topics, "topic map")
    check_method(method)
    tmap = load_topic_map(topics) if topics is not None else None
    out = check_writable(output, "output")
    live = progress and sys.stderr.isatty()
    result = identify(log, nominal, topics=tmap, method=method, progress=live,
                      log_name=str(log))
    if report is not None:
        result.write_report(report)
    result.save(out)
    if live:
        sys.stderr.write("\r\033[K")
    if result.damage is not None:
        for line in result.damage.lines():
            sys.stderr.write(f"cableid: warning: {line}\n")
    if result.info.get("absurd_samples"):
        from cableid.identification.data import absurd_note

        sys.stderr.write(f"cableid: warning: {absurd_note(result.info['absurd_samples'])}\n")
    if not result.success:  # not converged: also when the summary is not printed
        sys.stderr.write(f"cableid: warning: {result.message}\n")
    if progress:
        for line in result.summary_lines():
            sys.stdout.write(line + "\n")
        sys.stdout.write(f"wrote {out}\n")
    return result


# ---------------------------------------------------------------------------------------------
# the steps of identify
# ---------------------------------------------------------------------------------------------
def progress_printer(progress: Progress) -> Callable[[str], None]:
    """The stage-name sink of ``progress``: the callable itself, a stderr printer (``True``:
    one line per stage, or one updated line on a terminal) or nothing."""
    if callable(progress):
        return progress
    if progress:
        def say(stage: str) -> None:
            sys.stderr.write(f"cableid: {stage}...\n" if not sys.stderr.isatty()
                             else f"\rcableid: {stage}...\033[K")
            sys.stderr.flush()
        return say
    return lambda stage: None


def _read(log_or_run: PathLike | Run, robot: Robot, topics: PathLike | TopicMap | None,
          live: bool, log_name: str | None) -> tuple[Run, str]:
    if isinstance(log_or_run, Run):
        if topics is not None:
            raise TopicMapError("a topic map applies to reading a log; the run is already read")
        # a run read from a log knows it (Run.source); one made in memory has ""
        return log_or_run, log_or_run.source if log_name is None else log_name
    from cableid.io.reader import read_run

    run = read_run(log_or_run, robot, topics, progress=live and sys.stderr.isatty())
    return run, str(log_or_run) if log_name is None else log_name


def check_run(run: Run, robot: Robot) -> None:
    """Raise unless ``run`` has ``robot``'s cables (in its order) and dimension."""
    if tuple(run.cable_names) != robot.cable_names:
        raise CableNameError(
            f"the run's cables {list(run.cable_names)} do not match the robot file's "
            f"{list(robot.cable_names)}"
        )
    if run.dimension != robot.dimension:
        raise IdentificationError(
            f"the run is {run.dimension}-D but the robot file has dimension {robot.dimension}"
        )


def require_determined(ident: Identifiability, layout: Layout, *, recursive: bool,
                       max_std: float) -> None:
    """Raise :class:`NotIdentifiableError` when the run leaves an anchor or offset (a
    parameter in metres) undetermined; for a recursive estimate only when its std is not
    finite (a large one may just mean it has not converged yet, which the result reports)."""
    geometric = set(layout.indices("m"))
    names = layout.names
    bad = [n for n in ident.undetermined if names.index(n) in geometric]
    if recursive:
        bad = [n for n in bad if not np.isfinite(ident.std[names.index(n)])]
    if bad:
        shown = ", ".join(bad[:4]) + (f" (+{len(bad) - 4} more)" if len(bad) > 4 else "")
        raise NotIdentifiableError(
            f"the run has too little motion to determine {shown} (std above "
            f"{max_std * 1000:.0f} mm; {ident.summary().split(', not determined')[0]})"
        )


def _join(notes: list[str]) -> str:
    return "; ".join(notes)


def _block_summaries(est: Estimate, data: AlignedData
                     ) -> tuple[dict[str, Any], dict[str, Any], dict[str, float],
                                dict[str, int], dict[str, float], dict[str, Any]]:
    """Residuals, their times, RMS, samples used, noise and diagnostics of the fitted blocks."""
    from cableid.identification.blocks import ForceBlock, KinematicBlock
    from cableid.identification.rigid import CableModelBlock

    residuals: dict[str, np.ndarray] = {}
    residual_t: dict[str, np.ndarray] = {}
    rms: dict[str, float] = {}
    n_samples: dict[str, int] = {}
    noise: dict[str, float] = {"pose_m": float(data.smooth.noise)}
    info: dict[str, Any] = {"camera_glitches": int(data.smooth.outlier.sum())}
    for b in est.blocks:
        if b.name == "prior":  # not a measurement model
            continue
        residuals[b.name] = b.raw(est.theta)
        residual_t[b.name] = b.t[b.keep]
        rms[b.name] = b.rms(est.theta)
        n_samples[b.name] = b.n_used
        info[f"{b.name}_autocorrelation_time"] = float(b.tau)
        info[f"{b.name}_rejected"] = int((~b.keep).sum())
        if isinstance(b, ForceBlock):
            info[f"{b.name}_birge_ratio"] = float(b.inflation)
        if isinstance(b, KinematicBlock):
            noise["pose_m"] = float(b.sigma_p)
            noise["encoder_m"] = float(b.sigma_e)
            if isinstance(b, CableModelBlock) and b.rigid:
                noise["orientation_rad"] = float(b.sigma_r)
        elif b.name == "force":
            noise["force_N"] = float(np.sqrt(np.trace(b.cov) / b.cov.shape[0]))
    return residuals, residual_t, rms, n_samples, noise, info


LAG_REPORTED = 1e-3
"""[s] A lag of the residuals this large (and beyond 4 std) is reported although the latency
was taken as known."""
LATENCY_PLAUSIBLE = 0.2
"""[s] An estimated pose latency beyond this is reported as implausible."""


def _latency(est: Estimate, data: AlignedData, run: Run, nominal: Robot
             ) -> tuple[dict[str, Any], list[str]]:
    """``pose_latency`` / ``pose_latency_std`` [s] of the ``[identification]`` table (and the
    residuals' lag when the latency was known), with the notes they call for."""
    from cableid.identification.blocks import KinematicBlock
    from cableid.identification.diagnose import residual_lag

    layout = est.layout
    notes: list[str] = []
    kin = next((b for b in est.blocks if isinstance(b, KinematicBlock)), None)
    if "latency" in layout:
        k = layout.slice("latency").start
        tau = float(est.theta[k])
        std = float(np.sqrt(max(est.cov[k, k], 0.0)))
        if abs(tau) > LATENCY_PLAUSIBLE:
            notes.append(f"pose latency estimated at {tau * 1000:.0f} ms: not plausible for a "
                         "camera or motion capture; check the stamps of the streams")
        return {"pose_latency": tau, "pose_latency_std": std}, notes
    if run.pose_latency is not None:
        table: dict[str, Any] = {"pose_latency": float(run.pose_latency),
                                 "pose_latency_std": 0.0}
        if kin is not None and kin.smooth_motion is not None:
            lag, lag_std = residual_lag(kin, est.theta)
            table["residual_lag"] = lag
            table["residual_lag_std"] = lag_std
            if abs(lag) > max(4.0 * lag_std, LAG_REPORTED):
                notes.append(
                    f"the residuals show the pose lagging the encoders by {lag * 1000:.1f} ms "
                    f"(+- {lag_std * 1000:.1f} ms) beyond the latency taken as known "
                    f"({run.pose_latency * 1000:.1f} ms): set [pose] latency = \"estimate\" "
                    "in the topic map, or correct it")
        return table, notes
    # unknown and not estimated (a recursive method): the residuals' lag at the estimate
    if data.has_lengths and data.encoder is not None and "offsets" in layout:
        block = kin  # the recursive executor's block at its estimate, refined there
        if block is None or block.smooth_motion is None:
            ok = data.encoder_ok
            block = KinematicBlock(data.pose[ok], data.encoder[ok], layout, data.smooth.noise,
                                   data.smooth.noise, t=data.t[ok],
                                   motion=(data.smooth.v[ok], data.smooth.a[ok]))
            block.set_whitening(est.theta)
            block.refine(est.theta)
        lag, lag_std = residual_lag(block, est.theta)
        notes.append(f"pose latency from the kinematic residuals at the {est.estimator} "
                     "estimate (the recursive methods do not estimate it)")
        return {"pose_latency": lag, "pose_latency_std": lag_std}, notes
    notes.append("pose latency not estimated (no encoder lengths): taken as 0")
    return {"pose_latency": 0.0, "pose_latency_std": float("nan")}, notes


def _model_values(calibrated: Robot, nominal: Robot, est: Estimate) -> Robot:
    """``calibrated`` with the rigid platform's attachments, the swivel axes and the axial
    stiffnesses ``est`` holds, each with its std (#12)."""
    layout, theta, cov = est.layout, est.theta, est.cov
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    if "attachments" in layout:
        calibrated = calibrated.with_attachments(layout.get(theta, "attachments"),
                                                 layout.get(std, "attachments"))
    if "pulley_axes" in layout:
        from cableid.identification.rigid import AxisChart

        chart = AxisChart(nominal.pulley_axes)
        tilt = layout.get(theta, "pulley_axes")
        sl = layout.slice("pulley_axes")
        k = tilt.shape[1]
        blocks = np.stack([cov[sl, sl][i * k:(i + 1) * k, i * k:(i + 1) * k]
                           for i in range(layout.n)])
        free = (nominal.pulley_radii > 0) & ~nominal.pulley_axis_given
        axes_std = np.where(free[:, None], chart.std(tilt, blocks), 0.0)
        given = calibrated.with_pulley_axes(chart.axes(tilt), axes_std)
        # a given axis stays as the file wrote it (no std)
        cables = [g if f else c for c, g, f in zip(calibrated.cables, given.cables, free,
                                                   strict=True)]
        calibrated = replace(calibrated, cables=tuple(cables))
    if "compliance" in layout:
        c, c_std = layout.get(theta, "compliance"), layout.get(std, "compliance")
        elastic = np.isfinite(nominal.axial_stiffness)
        safe = np.where(elastic & (c > 0), c, 1.0)
        ea = np.where(elastic & (c > 0), 1.0 / safe, np.inf)
        calibrated = calibrated.with_stiffness(ea, np.where(elastic, c_std / safe**2, 0.0))
    return calibrated


def _result(plan: FitPlan, est: Estimate, ident: Identifiability,
            load_cells: LoadCellFriction | None, run: Run, data: AlignedData, nominal: Robot,
            log_name: str, absurd: dict[str, int] | None = None) -> IdentificationResult:
    """The calibrated robot, its ``[identification]`` table and the result."""
    from cableid.identification.layout import group
    from cableid.identification.result import IdentificationResult

    layout, theta, cov = est.layout, est.theta, est.cov
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    calibrated = nominal.with_anchors(layout.get(theta, "anchors"), layout.get(std, "anchors"))
    if "offsets" in layout:
        calibrated = calibrated.with_length_offsets(layout.get(theta, "offsets"),
                                                    layout.get(std, "offsets"))
    if "spool_radius" in layout or "spool_buildup" in layout:  # spools identified (#14)
        from cableid.identification.selfcal.result import spools_with

        calibrated = calibrated.with_spools(spools_with(calibrated, layout, theta, std))
    calibrated = _model_values(calibrated, nominal, est)
    residuals, residual_t, rms, n_samples, noise, info = _block_summaries(est, data)
    frictions = [c.friction for c in nominal.cables]
    names, units, theta_all, cov_all = layout.names, layout.units, theta, cov
    notes = list(est.notes)
    if "friction" in layout:
        fr, f_std = layout.get(theta, "friction"), layout.get(std, "friction")
        frictions = [f.with_theta(fr[i], f_std[i]) if f is not None else None
                     for i, f in enumerate(frictions)]
    elif load_cells is not None:
        fit = load_cells.fit
        if load_cells.note:
            notes.append(load_cells.note)
        frictions = [f.with_theta(fit.theta[i], fit.std[i]) if f is not None and fit.fitted[i]
                     else f for i, f in enumerate(frictions)]
        residuals["friction"], residual_t["friction"] = load_cells.residuals, load_cells.t
        rms["friction"] = float(np.sqrt(np.nanmean(fit.rms**2)))
        n_samples["friction"] = int(fit.samples.sum())
        noise["tension_N"] = float(np.sqrt(np.nanmean(fit.noise**2)))
        dead = sorted({*data.missing.get("tension", ()), *data.missing.get("command", ())},
                      key=nominal.cable_names.index)
        if dead:
            notes.append(f"friction of {', '.join(dead)} kept from the nominal file: the "
                         "cable's load cell or command is dead (masked by the reader); the "
                         "other cables' friction fitted")
        kept = [f"{c}.{k}" for i, c in enumerate(nominal.cable_names) if c not in dead
                for j, k in enumerate(FRICTION_IDENTIFIED) if not np.isfinite(fit.std[i, j])]
        if kept:
            notes.append("friction not determined by the run (cable moved one way only or too "
                         f"little), nominal kept: {', '.join(kept)}")
        # the friction parameters join theta, with a block of the covariance per cable
        extra = Layout(nominal.cable_names, nominal.dimension, ("friction",))
        names = names + extra.names
        units = units + extra.units
        theta_all = np.concatenate([theta, fit.theta.ravel()])
        P, k = cov.shape[0], len(group("friction", nominal.dimension).keys)
        cov_all = np.zeros((P + k * nominal.n_cables,) * 2)
        cov_all[:P, :P] = cov
        for i in range(nominal.n_cables):
            s = P + k * i
            cov_all[s : s + k, s : s + k] = np.nan_to_num(fit.cov[i], nan=np.inf)
    if any(f is not None for f in frictions):
        calibrated = calibrated.with_friction(frictions)
    primary = "kinematic" if "kinematic" in rms else next(iter(rms), "")
    table: dict[str, Any] = {
        "log": log_name,
        "estimator": describe(est.estimator, plan.friction),
        "method": est.estimator,
        "samples_used": int(sum(n_samples.values())) if n_samples else int(data.t.shape[0]),
        "residual_rms": float(rms.get(primary, 0.0)),
        "residual_rms_unit": "m" if primary == "kinematic" else "N",
        "residuals": {k: float(v) for k, v in rms.items()},
        "samples": {k: int(v) for k, v in n_samples.items()},
        "noise": noise,
        "damage": run.report.to_dict(),
        "identifiability": ident.to_dict(),
        "duration_s": float(run.duration),
        "camera_glitches_rejected": int(info["camera_glitches"]),
        "cableid_version": __version__,
    }
    if data.orientation is not None:
        table["rotation_span_deg"] = [float(x) for x in data.orientation.span_deg]
    from cableid.identification.data import absurd_note

    info["absurd_samples"] = dict(absurd or {})
    if absurd:
        table["absurd_samples_left_out"] = dict(absurd)
        lat_absurd = [absurd_note(absurd)]
    else:
        lat_absurd = []
    lat_table, lat_notes = _latency(est, data, run, nominal)
    lat_notes = lat_absurd + lat_notes
    table.update(lat_table)
    notes += lat_notes
    if est.converged is not None:
        table["success"] = est.converged
    if notes and (not plan.recursive or lat_notes or est.notes):
        table["note"] = _join(notes)
    if est.converged is None:
        success = ident.ok
        message = "" if ident.ok else "not converged: " + ident.summary()
    else:
        success, message = est.converged, est.message
    return IdentificationResult(
        robot=replace(calibrated, identification=table), nominal=nominal, theta=theta_all,
        cov=cov_all, names=names, method=est.estimator, residuals=residuals,
        residual_t=residual_t, residual_rms=rms, n_samples=n_samples, noise=noise,
        identifiability=ident, history=est.history, success=success, message=message,
        info=info, units=units, damage=run.report, t0_ns=int(run.t0_ns),
    )


__all__ = ["METHODS", "check_method", "check_run", "identify", "identify_files",
           "progress_printer", "require_determined"]
