"""``identify`` (a run in memory) and ``identify_files`` (the ``cableid identify`` command)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from cableid._version import __version__
from cableid.errors import (
    CableNameError,
    IdentificationError,
    MethodError,
    NotIdentifiableError,
)
from cableid.identification.data import AlignedData, align, interp_columns
from cableid.identification.identifiability import MAX_STD_M, analyse, check_motion
from cableid.identification.models import Layout, cable_units, friction_phi
from cableid.identification.offline import (
    ForceBlock,
    FrictionFit,
    KinematicBlock,
    NLSFit,
    birge_ratio,
    fit_linear_friction,
    fit_nls,
)
from cableid.identification.result import History, IdentificationResult
from cableid.io.run import Run
from cableid.model.robot import FRICTION_IDENTIFIED, Robot

METHODS = ("auto", "kinematic", "force", "joint", "dynamics", "rls", "gradient", "kalman", "ukf")
"""Estimators of ``--method``: ``auto`` fuses everything the run carries; ``dynamics`` is the
kinematic fit plus friction from the dynamics (commands without load cells)."""

OFFLINE = ("kinematic", "force", "joint")

FORCE_GAIN = 0.5
"""``auto`` fuses the force model with the lengths only if it shrinks some anchor/offset
standard deviation by at least this fraction."""
RECURSIVE = ("rls", "gradient", "kalman", "ukf")



def check_method(method: str) -> str:
    """Return ``method`` if it is one of :data:`METHODS`; raise :class:`MethodError` otherwise."""
    if method not in METHODS:
        raise MethodError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return method


def resolve_method(method: str, data: AlignedData) -> str:
    """The estimator ``auto`` stands for on this run, or ``method`` if the run supports it."""
    check_method(method)
    lengths, tension = data.has_lengths, data.has_tension
    if method == "dynamics":
        if not lengths:
            raise MethodError("method 'dynamics' needs encoder lengths; the run has none")
        if not data.has_command:
            raise MethodError("method 'dynamics' needs the command stream; the run has none")
        return "kinematic"
    if method == "auto":
        if lengths and tension:
            return "joint"
        if lengths:
            return "kinematic"
        if tension:
            return "force"
        raise IdentificationError("the run has neither encoder lengths nor tensions to identify")
    need_len = method in ("kinematic", "joint", "ukf")
    need_t = method in ("force", "joint")
    if need_len and not lengths:
        raise MethodError(f"method {method!r} needs encoder lengths; the run has none")
    if need_t and not tension:
        raise MethodError(
            f"method {method!r} needs measured tensions (effort in the cable state); the run "
            "has none"
        )
    if method in ("rls", "gradient", "kalman") and not (lengths or tension):
        raise MethodError(f"method {method!r} needs encoder lengths or tensions")
    return method


def _check_run(run: Run, robot: Robot) -> None:
    if tuple(run.cable_names) != robot.cable_names:
        raise CableNameError(
            f"the run's cables {list(run.cable_names)} do not match the robot file's "
            f"{list(robot.cable_names)}"
        )
    if run.dimension != robot.dimension:
        raise IdentificationError(
            f"the run is {run.dimension}-D but the robot file has dimension {robot.dimension}"
        )


def _squared_start(data: AlignedData, robot: Robot) -> tuple[np.ndarray, np.ndarray] | None:
    """Closed-form anchors and offsets from the squared-length model, or None if ill-posed."""
    from cableid.model.parametric import squared_length_regressor

    ok = data.encoder_ok & ~data.smooth.outlier
    if ok.sum() < 3 * (robot.dimension + 2) or data.encoder is None:
        return None
    anchors = np.empty((robot.n_cables, robot.dimension))
    offsets = np.empty(robot.n_cables)
    for i in range(robot.n_cables):
        H, y = squared_length_regressor(data.encoder[ok, i], data.smooth.p[ok])
        s = np.linalg.svd(H / np.linalg.norm(H, axis=0), compute_uv=False)
        if s[-1] < 1e-6 * s[0]:
            return None
        x, *_ = np.linalg.lstsq(H, y, rcond=None)
        anchors[i], offsets[i] = x[: robot.dimension], x[robot.dimension]
    return anchors, offsets


def _force_start(data: AlignedData, robot: Robot) -> np.ndarray | None:
    """Anchors from the linear force-balance model (lengths from the current anchors, three
    fixed-point iterations), or None if ill-posed."""
    from cableid.model.parametric import force_balance_regressor

    ok = data.force_ok
    if data.tension is None or ok.sum() < 3 * robot.n_cables:
        return None
    p, acc, tau = data.smooth.p[ok], data.smooth.a[ok], data.tension[ok]
    anchors = robot.anchors.copy()
    for _ in range(3):
        _, lengths = cable_units(anchors, p)
        W, Z = force_balance_regressor(tau, lengths, p, acc, robot.mass, robot.gravity)
        s = np.linalg.svd(W, compute_uv=False)
        if s[-1] < 1e-9 * s[0]:
            return None
        anchors, *_ = np.linalg.lstsq(W, Z, rcond=None)
    return np.asarray(anchors)


def _force_cost(blocks: list[Any], theta: np.ndarray) -> float:
    """Robust size of the raw force residuals at ``theta`` (to pick a starting point)."""
    for b in blocks:
        if isinstance(b, ForceBlock):
            return float(np.median(np.linalg.norm(b.raw(theta), axis=1)))
    return 0.0


def _ldot_at(anchors: np.ndarray, t_src: np.ndarray, v: np.ndarray, p: np.ndarray,
             t_dst: np.ndarray) -> np.ndarray:
    """Cable rates ``-u . p_dot`` [m/s] at ``t_dst`` from the smoothed platform state."""
    vi, _ = interp_columns(t_src, v, t_dst, np.inf)
    pi, _ = interp_columns(t_src, p, t_dst, np.inf)
    u, _ = cable_units(anchors, pi)
    return -np.einsum("kid,kd->ki", u, vi)


def identify(
    run: Run,
    robot: Robot,
    *,
    method: str = "auto",
    progress: bool | Callable[[str], None] = False,
    log_name: str | None = None,
    max_std: float = MAX_STD_M,
    history_points: int = 40,
) -> IdentificationResult:
    """Identify anchors, length offsets and friction of ``robot`` from ``run``.

    Parameters
    ----------
    run : Run
        The logged (or simulated) run, cables in the robot's order.
    robot : Robot
        Nominal robot: names, mass, gravity, bounds, friction constants, initial guesses.
    method : str
        One of :data:`METHODS`. ``auto``: joint kinematic + force fit when the run has lengths
        and tensions, kinematic with lengths only, force with tensions only; friction from the
        load cells (``measured - command``) when the robot has friction tables and the run
        tensions and commands (CONTRACT.md). ``dynamics``: the kinematic fit plus friction from
        the dynamics, for runs with commands but no load cells.
    progress : bool or callable
        ``True`` prints stage names on stderr; a callable receives them.
    log_name : str, optional
        Recorded as ``log`` in the ``[identification]`` table.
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
    CableNameError
        The run's cables are not the robot's.
    NotIdentifiableError
        Too little motion: the run does not determine the anchors / offsets.
    """
    check_method(method)
    _check_run(run, robot)
    say = _progress(progress)
    say("aligning streams")
    data = align(run)
    resolved = resolve_method(method, data)
    inl = ~data.smooth.outlier
    check_motion(data.pose[inl], data.smooth.noise)
    friction_tables = robot.has_friction
    fr_mode = None
    if friction_tables and data.has_command:
        fr_mode = "load_cells" if data.has_tension else "dynamics"
    force_note = ""
    if resolved in RECURSIVE:
        from cableid.identification.recursive import run_recursive

        say(f"running {resolved}")
        rec = run_recursive(resolved, data, robot)
        theta, cov, layout = rec.theta, rec.cov, rec.layout
        hist: History | None = rec.history
        fit = None
        blocks: list[Any] = []
        fr_in_nls = False
    else:
        use_kin = resolved in ("kinematic", "joint")
        use_force = resolved in ("force", "joint")
        # CONTRACT: friction is identified where the log carries tension and command; from the
        # dynamics (no load cells) only on request, since the static terms are often weak there
        fr_in_nls = fr_mode == "dynamics" and method == "dynamics" and data.has_lengths
        if fr_mode == "dynamics" and not fr_in_nls:
            force_note = _join_note(force_note, (
                "friction kept from the nominal file: the log has no measured tensions "
                "(--method dynamics estimates it from the dynamics)"))
        layout = Layout(robot.cable_names, robot.dimension, offsets=use_kin,
                        friction=fr_in_nls)
        fr0 = None
        if fr_in_nls:
            fr0 = np.stack([c.friction.theta for c in robot.cables])  # type: ignore[union-attr]
        theta0 = layout.pack(robot.anchors, robot.length_offsets, fr0)
        blocks = []
        if use_kin:
            ok = data.encoder_ok
            assert data.encoder is not None
            blocks.append(KinematicBlock(data.pose[ok], data.encoder[ok], layout,
                                         data.smooth.noise, data.smooth.noise))
            blocks[-1].t = data.t[ok]
        fo = data.force_ok
        enc_f = None
        if use_kin:
            # cable directions from the positions the lengths give (see ForceBlock)
            assert data.encoder is not None
            fo = fo & data.encoder_ok
            enc_f = data.encoder[fo]
        if use_force:
            assert data.tension is not None
            blocks.append(ForceBlock(data.smooth.p[fo], data.smooth.a[fo], data.tension[fo],
                                     robot.mass, robot.gravity, layout, encoder=enc_f))
            blocks[-1].t = data.t[fo]
        if fr_in_nls:
            assert data.command is not None
            if data.ldot is not None:
                ld = data.ldot[fo]
            else:
                u, _ = cable_units(robot.anchors, data.smooth.p[fo])
                ld = -np.einsum("kid,kd->ki", u, data.smooth.v[fo])
            phi, valid = friction_phi(robot, ld)
            phi = phi * valid[..., None]
            blocks.append(ForceBlock(data.smooth.p[fo], data.smooth.a[fo], data.command[fo],
                                     robot.mass, robot.gravity, layout, phi=phi,
                                     encoder=enc_f))
            blocks[-1].name = "dynamics"
            blocks[-1].t = data.t[fo]
        if use_force and not use_kin:
            start_a = _force_start(data, robot)
            if start_a is not None:
                alt = layout.pack(start_a, None, fr0)
                if _force_cost(blocks, alt) < _force_cost(blocks, theta0):
                    theta0 = alt
        if use_kin:
            start = _squared_start(data, robot)
            if start is not None:
                alt = layout.pack(start[0], start[1], fr0)
                if _start_cost(blocks, alt) < _start_cost(blocks, theta0):
                    theta0 = alt
        pre_fitted = use_kin and len(blocks) > 1
        if pre_fitted:
            # lengths first; then the force model, weighted by its noise and by how well it
            # agrees with the lengths (Birge ratio), refines the fit
            say("fitting (kinematic)")
            kin_fit = fit_nls([blocks[0]], theta0, callback=say)
            theta0 = kin_fit.theta
            for b in blocks[1:]:
                if b.name == "force":  # (friction from the dynamics is unknown here yet)
                    b.set_whitening(theta0)
                    b.refine(theta0)
                    b.inflation = birge_ratio(b, theta0, kin_fit.cov, layout.n_anchor)
            force = next((b for b in blocks if b.name == "force"), None)
            if method == "auto" and force is not None:
                # the force model rests on smoothed accelerations whose slow errors the noise
                # model cannot fully see: fuse it only where it adds information
                Jf = force.jacobian(theta0)
                geo = layout.n_anchor + layout.n
                joint_cov = np.linalg.pinv(kin_fit.info + Jf.T @ Jf, hermitian=True)
                gain = np.sqrt(np.diag(joint_cov)[:geo] / np.diag(kin_fit.cov)[:geo])
                if np.min(gain) > 1.0 - FORCE_GAIN:
                    blocks = [b for b in blocks if b is not force]
                    force_note = _join_note(force_note, (
                        f"force model not fused: it would shrink no anchor/offset std "
                        f"by {FORCE_GAIN:.0%} (best {1 - np.min(gain):.1%})"))
                    resolved = "kinematic"
        say(f"fitting ({resolved})")
        fit = fit_nls(blocks, theta0, callback=say, robust=not pre_fitted)
        theta, cov = fit.theta, fit.cov
        hist = _history(blocks, fit, layout, history_points)
    ident = analyse(np.linalg.pinv(cov, hermitian=True) if fit is None else fit.info, cov,
                    layout.names, robot.n_cables, robot.dimension, layout.offsets,
                    max_std=max_std)
    geometric = layout.n_anchor + (layout.n if layout.offsets else 0)
    bad_geo = [n for n in ident.undetermined if layout.names.index(n) < geometric]
    if resolved in RECURSIVE:
        # a recursive estimate can be far off because it has not converged yet: report it
        bad_geo = [n for n in bad_geo if not np.isfinite(ident.std[layout.names.index(n)])]
    if bad_geo:
        shown = ", ".join(bad_geo[:4]) + (f" (+{len(bad_geo) - 4} more)" if len(bad_geo) > 4
                                          else "")
        raise NotIdentifiableError(
            f"the run has too little motion to determine {shown} (std above "
            f"{max_std * 1000:.0f} mm; {ident.summary().split(', not determined')[0]})"
        )
    anchors, offsets, fr = layout.unpack(theta)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    a_std, o_std, f_std = layout.unpack(std)
    calibrated = robot.with_anchors(anchors, a_std)
    if layout.offsets:
        calibrated = calibrated.with_length_offsets(offsets, o_std)
    residuals: dict[str, np.ndarray] = {}
    residual_t: dict[str, np.ndarray] = {}
    rms: dict[str, float] = {}
    n_samples: dict[str, int] = {}
    noise: dict[str, float] = {"pose_m": float(data.smooth.noise)}
    info: dict[str, Any] = {"camera_glitches": int(data.smooth.outlier.sum())}
    for b in blocks:
        residuals[b.name] = b.raw(theta)
        residual_t[b.name] = b.t[b.keep]
        rms[b.name] = b.rms(theta)
        n_samples[b.name] = b.n_used
        info[f"{b.name}_autocorrelation_time"] = float(b.tau)
        info[f"{b.name}_rejected"] = int((~b.keep).sum())
        if isinstance(b, ForceBlock):
            info[f"{b.name}_birge_ratio"] = float(b.inflation)
        if isinstance(b, KinematicBlock):
            noise["pose_m"] = float(b.sigma_p)
            noise["encoder_m"] = float(b.sigma_e)
        elif b.name == "force":
            noise["force_N"] = float(np.sqrt(np.trace(b.cov) / b.cov.shape[0]))
    frictions = [c.friction for c in robot.cables]
    names, theta_all, cov_all = layout.names, theta, cov
    fr_fit: FrictionFit | None = None
    if fr_in_nls and fr is not None and f_std is not None:
        frictions = [f.with_theta(fr[i], f_std[i]) if f is not None else None
                     for i, f in enumerate(frictions)]
    elif fr_mode == "load_cells" and resolved not in RECURSIVE:
        say("fitting friction")
        fr_fit, z_t, z_r = _friction_from_load_cells(data, robot, anchors)
        if fr_fit is not None:
            frictions = [f.with_theta(fr_fit.theta[i], fr_fit.std[i])
                         if f is not None and fr_fit.fitted[i] else f
                         for i, f in enumerate(frictions)]
            residuals["friction"], residual_t["friction"] = z_r, z_t
            rms["friction"] = float(np.sqrt(np.nanmean(fr_fit.rms**2)))
            n_samples["friction"] = int(fr_fit.samples.sum())
            noise["tension_N"] = float(np.sqrt(np.nanmean(fr_fit.noise**2)))
            kept = [f"{c}.{k}" for i, c in enumerate(robot.cable_names)
                    for j, k in enumerate(FRICTION_IDENTIFIED)
                    if not np.isfinite(fr_fit.std[i, j])]
            if kept:
                force_note = _join_note(force_note, (
                    "friction not determined by the run (cable moved one way only or too "
                    f"little), nominal kept: {', '.join(kept)}"))
            extra = [f"{c}.{k}" for c in robot.cable_names for k in FRICTION_IDENTIFIED]
            names = names + tuple(extra)
            theta_all = np.concatenate([theta, fr_fit.theta.ravel()])
            P = cov.shape[0]
            cov_all = np.zeros((P + 5 * robot.n_cables,) * 2)
            cov_all[:P, :P] = cov
            for i in range(robot.n_cables):
                s = P + 5 * i
                cov_all[s : s + 5, s : s + 5] = np.nan_to_num(fr_fit.cov[i], nan=np.inf)
    if any(f is not None for f in frictions):
        calibrated = calibrated.with_friction(frictions)
    primary = "kinematic" if "kinematic" in rms else next(iter(rms), "")
    table: dict[str, Any] = {
        "log": log_name or "",
        "estimator": _describe(resolved, fr_mode if resolved not in RECURSIVE else None,
                               fr_in_nls),
        "method": resolved,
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
    if fit is not None:
        table["success"] = fit.success
    if resolved not in RECURSIVE and force_note:
        table["note"] = force_note
    calibrated = replace(calibrated, identification=table)
    return IdentificationResult(
        robot=calibrated, nominal=robot, theta=theta_all, cov=cov_all, names=names,
        method=resolved, residuals=residuals, residual_t=residual_t, residual_rms=rms,
        n_samples=n_samples, noise=noise, identifiability=ident, history=hist,
        success=ident.ok if fit is None else fit.success,
        message=(("" if ident.ok else "not converged: " + ident.summary()) if fit is None
                 else fit.message), info=info,
    )


def _join_note(a: str, b: str) -> str:
    return f"{a}; {b}" if a else b


def _describe(method: str, fr_mode: str | None, fr_in_nls: bool) -> str:
    base = {
        "joint": "joint kinematic + force nonlinear least squares (robust, noise-weighted)",
        "kinematic": "kinematic nonlinear least squares (robust, noise-weighted)",
        "force": "force-balance nonlinear least squares (robust, noise-weighted)",
        "rls": "recursive least squares",
        "gradient": "normalised gradient law",
        "kalman": "Kalman filter on random-walk parameters",
        "ukf": "unscented Kalman filter on the kinematic model",
    }[method]
    if fr_in_nls:
        base += "; friction from the dynamics"
    elif fr_mode == "load_cells":
        base += "; friction by weighted linear least squares on measured - command"
    return base


def _start_cost(blocks: list[Any], theta: np.ndarray) -> float:
    """Robust size of the raw kinematic residuals at ``theta`` (to pick a starting point)."""
    for b in blocks:
        if isinstance(b, KinematicBlock):
            return float(np.median(np.abs(b.raw(theta))))
    return 0.0


def _friction_from_load_cells(data: AlignedData, robot: Robot, anchors: np.ndarray
                              ) -> tuple[FrictionFit | None, np.ndarray, np.ndarray]:
    assert data.cable_tension is not None and data.cable_command is not None
    ok = data.cable_command_ok
    t = data.cable_t[ok]
    if t.shape[0] < 20:
        return None, t, np.zeros((0, robot.n_cables))
    z = data.cable_tension[ok] - data.cable_command[ok]
    if data.cable_velocity is not None:
        ld = data.cable_velocity[ok]
    else:
        ld = _ldot_at(anchors, data.t, data.smooth.v, data.smooth.p, t)
    phi, valid = friction_phi(robot, ld)
    theta0 = np.stack([c.friction.theta for c in robot.cables])  # type: ignore[union-attr]
    fit = fit_linear_friction(z, phi, valid, theta0)
    resid = np.where(valid, z - np.einsum("kim,im->ki", phi, fit.theta), np.nan)
    return fit, t, resid


def _history(blocks: list[Any], fit: NLSFit, layout: Layout, points: int) -> History | None:
    """Growing-window estimates: one Gauss-Newton step from the final estimate on the data
    up to each time, with its covariance (``(sum J^T J)^-1`` of the window)."""
    if points < 2 or not blocks:
        return None
    theta = fit.theta
    rows_t, Js, rs = [], [], []
    for b in blocks:
        J = b.jacobian(theta)
        r = b.residual(theta)
        per = J.shape[0] // max(b.n_used, 1)
        rows_t.append(np.repeat(b.t[b.keep], per))
        Js.append(J)
        rs.append(r)
    t_all = np.concatenate(rows_t)
    J = np.concatenate(Js)
    r = np.concatenate(rs)
    order = np.argsort(t_all, kind="stable")
    t_all, J, r = t_all[order], J[order], r[order]
    t_end = np.linspace(t_all[0], t_all[-1], points + 1)[1:]
    idx = np.searchsorted(t_all, t_end, side="right")
    P = layout.size
    hist = np.full((points, P), np.nan)
    hstd = np.full((points, P), np.nan)
    info = np.zeros((P, P))
    grad = np.zeros(P)
    lo = 0
    for k, hi in enumerate(idx):
        Jk = J[lo:hi]
        info += Jk.T @ Jk
        grad += Jk.T @ r[lo:hi]
        lo = hi
        diag = np.diag(info)
        if np.any(diag <= 0):
            continue
        s = np.sqrt(diag)
        S = info / np.outer(s, s)
        if np.linalg.cond(S) > 1e12:
            continue
        c = np.linalg.inv(S) / np.outer(s, s)
        hist[k] = theta - c @ grad
        hstd[k] = np.sqrt(np.clip(np.diag(c), 0, None))
    return History(t=t_end, theta=hist, std=hstd, names=layout.names)


def _progress(progress: bool | Callable[[str], None]) -> Callable[[str], None]:
    if callable(progress):
        return progress
    if progress:
        def say(stage: str) -> None:
            sys.stderr.write(f"cableid: {stage}...\n" if not sys.stderr.isatty()
                             else f"\rcableid: {stage}...\033[K")
            sys.stderr.flush()
        return say
    return lambda stage: None


def identify_files(
    log: str | os.PathLike[str],
    robot: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    topics: str | os.PathLike[str] | None = None,
    method: str = "auto",
    report: str | os.PathLike[str] | None = None,
    progress: bool = True,
) -> IdentificationResult:
    """Read a log and a nominal robot file, identify, write the calibrated robot file.

    The robot file is loaded first (a bad robot file fails before the log is touched); nothing
    is written on error (an existing output file is left as it was). A short summary goes to
    stdout and the repairs made to a damaged log to stderr (unless ``progress`` is False, when
    only the repairs are printed).

    Parameters
    ----------
    log : path
        MCAP log.
    robot : path
        Nominal robot file (TOML).
    output : path
        Calibrated robot file to write (TOML).
    topics : path, optional
        Topic map (TOML).
    method : str
        One of :data:`METHODS`.
    report : path, optional
        Directory for the report (PNG plots, Markdown, estimate-history MCAP).
    progress : bool
        Progress on stderr and summary on stdout.

    Returns
    -------
    IdentificationResult
    """
    from cableid.io import load_topic_map, read_run
    from cableid.io.files import check_writable
    from cableid.io.robotfile import load_robot, save_robot

    nominal = load_robot(Path(robot))
    check_method(method)
    tmap = load_topic_map(topics) if topics is not None else None
    out = check_writable(output, "output")
    run = read_run(log, nominal, tmap, progress=progress and sys.stderr.isatty())
    result = identify(run, nominal, method=method, progress=progress and sys.stderr.isatty(),
                      log_name=str(log))
    if report is not None:
        from cableid.identification.report import write_report

        write_report(result, run, report)
    save_robot(result.robot, out)
    if progress and sys.stderr.isatty():
        sys.stderr.write("\r\033[K")
    for line in run.report.lines():
        sys.stderr.write(f"cableid: warning: {line}\n")
    if progress:
        for line in result.summary_lines():
            sys.stdout.write(line + "\n")
        sys.stdout.write(f"wrote {out}\n")
    return result


__all__ = ["METHODS", "MethodError", "check_method", "identify", "identify_files",
           "resolve_method"]
