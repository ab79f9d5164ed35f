"""Samples of a run arranged for identification: streams aligned onto the camera's time base.

The camera is the slowest stream (say 100 Hz) and the only one that measures the platform, so
every model is evaluated at the pose stamps: encoder lengths are interpolated there (they are
smooth and sampled ten times faster), tensions, commands and cable rates are averaged over the
camera interval around each stamp (which keeps the averaging gain of the fast load cells), and
the platform velocity and acceleration come from the Kalman/RTS smoother
(:mod:`cableid.identification.smoothing`). Friction with load cells is fitted on the fast cable
time base itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from cableid.errors import IdentificationError
from cableid.identification.smoothing import SmoothedPose, smooth_pose
from cableid.io.run import Run
from cableid.model.robot import Robot
from cableid.model.rotation import (
    orientation_matrix,
    so3_exp,
    so3_left_jacobian,
    so3_log,
    yaw_to_matrix,
)

ABSURD_FACTOR = 100.0
"""A sample further from its stream's median than this many times the larger of the stream's
spread (interquartile range) and the robot's scale (anchor span [m] for positions, lengths and
rates, ``tension_max`` [N] for tensions) is absurd: damaged, left out and reported."""

MIN_FORCE_SAMPLES = 20
"""Fewer pose samples than this (or than three per cable) with every cable's tension: the run
carries no force balance (a load cell dead throughout, see :func:`align`)."""


def interp_columns(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray,
                   max_gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of every column of ``values`` (Ns, m) at ``t_dst`` (N,).

    Returns the values (N, m) and a mask (N,) of destination times inside the source range and
    not inside a gap longer than ``max_gap`` [s] (missing messages).
    """
    out = np.empty((t_dst.shape[0], values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(t_dst, t_src, values[:, j])
    k = np.clip(np.searchsorted(t_src, t_dst), 1, max(t_src.shape[0] - 1, 1))
    gap = t_src[k] - t_src[k - 1] if t_src.shape[0] > 1 else np.full(t_dst.shape, np.inf)
    ok = (t_dst >= t_src[0]) & (t_dst <= t_src[-1]) & (gap <= max_gap)
    return out, ok


def window_mean(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray,
                half: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` (Ns, m) over ``[t - half, t + half]`` around each ``t_dst`` (N,).

    Cumulative sums make it O(N). Returns the means (N, m) and a mask (N,) of windows holding at
    least one sample. A value that is not finite (a column masked for one cable by the reader:
    a dead load cell) is left out of its column's mean; a window without a finite value of a
    column has a NaN mean there.
    """
    finite = np.isfinite(values)
    lo = np.searchsorted(t_src, t_dst - half, side="left")
    hi = np.searchsorted(t_src, t_dst + half, side="right")
    cnt = hi - lo
    ok = cnt > 0
    if finite.all():
        cs = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)])
        mean = (cs[hi] - cs[lo]) / np.maximum(cnt, 1)[:, None]
        return mean, ok
    cs = np.concatenate([np.zeros((1, values.shape[1])),
                         np.cumsum(np.where(finite, values, 0.0), axis=0)])
    cf = np.concatenate([np.zeros((1, values.shape[1]), dtype=np.int64),
                         np.cumsum(finite, axis=0)])
    k = cf[hi] - cf[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(k > 0, (cs[hi] - cs[lo]) / np.maximum(k, 1), np.nan)
    return mean, ok


@dataclass(frozen=True)
class SmoothedOrientation:
    """The platform orientation at the pose stamps (rigid platforms).

    Attributes
    ----------
    rotation : ndarray, shape (N, d, d)
        The camera's orientations (platform -> world), raw.
    angle : ndarray, shape (N, k)
        Smoothed rotation vector relative to ``reference`` (``k = 1``: yaw [rad], unwrapped;
        ``k = 3``: world-frame rotation vector, ``R = exp(angle) reference``).
    omega, omega_dot : ndarray, shape (N, k)
        Smoothed world-frame angular velocity [rad/s] and acceleration [rad/s^2].
    reference : ndarray, shape (d, d)
        The run's mean orientation.
    noise : float
        Camera orientation noise per axis [rad] (robust, from the smoother).
    outlier : ndarray of bool, shape (N,)
        Orientation glitches.
    """

    rotation: np.ndarray
    angle: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    reference: np.ndarray
    noise: float
    outlier: np.ndarray

    @property
    def smoothed(self) -> np.ndarray:
        """Smoothed orientations (N, d, d)."""
        if self.angle.shape[1] == 1:
            return yaw_to_matrix(self.angle[:, 0]) @ self.reference
        return so3_exp(self.angle) @ self.reference

    def turned(self, rotation: np.ndarray, step: np.ndarray) -> np.ndarray:
        """``rotation`` (N, d, d) turned by the world-frame rotation ``step`` (N, k)."""
        if step.shape[1] == 1:
            return yaw_to_matrix(step[:, 0]) @ rotation
        return so3_exp(step) @ rotation

    @property
    def span_deg(self) -> np.ndarray:
        """The 2nd-98th percentile range of the rotation about each world axis [deg], (k,)."""
        lo, hi = np.percentile(self.angle[~self.outlier] if np.any(~self.outlier)
                               else self.angle, [2, 98], axis=0)
        return np.degrees(hi - lo)


def smooth_orientation(t: np.ndarray, quaternions: np.ndarray, dimension: int,
                       *, method: str = "auto") -> SmoothedOrientation:
    """Smoothed orientation, angular velocity and acceleration from the camera's quaternions
    (planar robots: the yaw about the plane's normal)."""
    q = np.asarray(quaternions, dtype=float)
    if dimension == 2:
        yaw = np.unwrap(np.arctan2(2.0 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]),
                                   1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)))
        R = orientation_matrix(yaw, 2)
        ref = np.eye(2)
        sm = smooth_pose(t, yaw[:, None], method=method)
        omega, omega_dot = sm.v, sm.a
    else:
        R = orientation_matrix(q, 3)
        U, _, Vt = np.linalg.svd(R.mean(axis=0))
        ref = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
        phi = so3_log(R @ ref.T)
        sm = smooth_pose(t, phi, method=method)
        Jl = so3_left_jacobian(sm.p)
        omega = np.einsum("kij,kj->ki", Jl, sm.v)
        omega_dot = np.einsum("kij,kj->ki", Jl, sm.a)
    return SmoothedOrientation(rotation=R, angle=sm.p, omega=omega, omega_dot=omega_dot,
                               reference=ref, noise=float(sm.noise), outlier=sm.outlier)


@dataclass(frozen=True)
class AlignedData:
    """Samples at the camera stamps (N of them) and the fast cable streams.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Pose stamps [s].
    pose : ndarray, shape (N, d)
        Raw camera positions [m].
    smooth : SmoothedPose
        Smoothed position, velocity, acceleration and glitch flags at ``t``.
    encoder : ndarray, shape (N, n), or None
        Encoder lengths at ``t`` [m].
    encoder_ok : ndarray of bool, shape (N,)
    tension : ndarray, shape (N, n), or None
        Window-mean measured tensions [N].
    command : ndarray, shape (N, n), or None
        Window-mean commanded tensions [N].
    ldot : ndarray, shape (N, n), or None
        Window-mean cable rates [m/s] from the log's velocity arrays.
    force_ok : ndarray of bool, shape (N,)
        Samples usable in the force model (windows filled, away from smoother edges).
    cable_t : ndarray, shape (Nc,)
    cable_tension, cable_velocity : ndarray, shape (Nc, n), or None
        At ``cable_t`` (tensions of their own stream interpolated there).
    cable_command : ndarray, shape (Nc, n), or None
        Command interpolated at ``cable_t``.
    cable_command_ok : ndarray of bool, shape (Nc,)
        Cable samples where the command (and tensions of their own stream) could be
        interpolated.
    latency : float or None
        The run's pose latency when it is known (already taken out of ``t``); None when it is
        to be estimated.
    orientation : SmoothedOrientation or None
        The platform orientation (a run with orientations, aligned for a rigid platform).
    cable_length : ndarray, shape (Nc, n), or None
        Encoder lengths at ``cable_t`` (the rates for friction can come from them).
    missing : dict of str to tuple of str
        Cables whose column of ``tension`` / ``command`` the reader masked (a dead load cell),
        by stream, with why the force balance is left out (``"force"``) when too few samples
        carry every cable's tension: ``tension`` is then None (no force block), while
        ``cable_tension`` keeps the other cables' for their friction. NaN values stay NaN in
        ``cable_tension``, ``cable_velocity``, ``cable_command``, ``ldot`` and ``command``.
    """

    t: np.ndarray
    pose: np.ndarray
    smooth: SmoothedPose
    encoder: np.ndarray | None
    encoder_ok: np.ndarray
    tension: np.ndarray | None
    command: np.ndarray | None
    ldot: np.ndarray | None
    force_ok: np.ndarray
    cable_t: np.ndarray
    cable_tension: np.ndarray | None
    cable_velocity: np.ndarray | None
    cable_command: np.ndarray | None
    cable_command_ok: np.ndarray
    latency: float | None = 0.0
    orientation: SmoothedOrientation | None = None
    cable_length: np.ndarray | None = None
    missing: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def estimates_latency(self) -> bool:
        """True when the pose latency is to be estimated (unknown) and the run has lengths."""
        return self.latency is None and self.has_lengths

    @property
    def has_lengths(self) -> bool:
        return self.encoder is not None and bool(np.any(self.encoder_ok))

    @property
    def has_tension(self) -> bool:
        return self.tension is not None

    @property
    def has_command(self) -> bool:
        return self.command is not None

    @property
    def has_load_cells(self) -> bool:
        """Some cable's measured tension at the cable samples (its friction can be fitted)."""
        return self.cable_tension is not None and bool(np.isfinite(self.cable_tension).any())

    def force_note(self) -> str:
        """Why the force balance is left out (a load cell dead throughout), or ""."""
        return self.missing.get("force", ("",))[0]


def _median_dt(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0


def align(run: Run, *, smoother: str = "auto", orientation: bool = False) -> AlignedData:
    """Align a run's streams on the pose stamps (see module docstring); with
    ``orientation`` (a rigid platform) and a run that carries orientations, those too.

    Raises
    ------
    IdentificationError
        If the run has fewer than 8 pose samples or no cable samples.
    """
    t = run.pose_t
    if t.shape[0] < 8:
        raise IdentificationError(
            f"the run has {t.shape[0]} pose samples, at least 8 are needed to identify"
        )
    if run.cable_t.shape[0] < 2:
        raise IdentificationError(
            f"the run has {run.cable_t.shape[0]} cable-state samples, at least 2 are needed"
        )
    sm = smooth_pose(t, run.pose, method=smoother)
    dtp = _median_dt(t)
    dtc = _median_dt(run.cable_t)
    gap = max(5 * dtc, 1.5 * dtp)
    encoder = None
    enc_ok = np.zeros(t.shape[0], dtype=bool)
    length = run.length
    if length is not None and np.all(np.isfinite(length)):
        encoder, enc_ok = interp_columns(run.cable_t, length, t, gap)
    half = 0.5 * dtp
    force_ok = np.ones(t.shape[0], dtype=bool)
    edge = min(t.shape[0] // 10, 50) if sm.method == "steady" else min(t.shape[0] // 20, 3)
    if edge:
        force_ok[:edge] = False
        force_ok[-edge:] = False
    tension = command = ldot = None
    cable_tension = run.tension
    cable_tension_ok = np.ones(run.cable_t.shape[0], dtype=bool)
    missing: dict[str, tuple[str, ...]] = {}
    if run.tension is not None and run.tension_t is not None:
        tt = run.tension_t  # the cable state's times, or those of the load cells' own stream
        tension, ok = window_mean(tt, run.tension, t, half)
        ok &= (t >= tt[0]) & (t <= tt[-1])
        # the force balance of a sample needs every cable's tension (a column the reader
        # masked, a dead load cell, leaves its samples out; dead throughout, the force block)
        complete = np.isfinite(tension).all(axis=1)
        dead = _dead_cables(run.tension, run.cable_names)
        if dead:
            missing["tension"] = dead
        usable = int((force_ok & ok & complete).sum())
        masked = ~np.isfinite(run.tension).all(axis=0)
        if masked.any() and usable < max(MIN_FORCE_SAMPLES, 3 * run.n_cables):
            which = dead or tuple(run.cable_names[j] for j in np.flatnonzero(masked))
            missing["force"] = (
                f"force balance left out: {usable} pose samples carry every cable's tension "
                f"(the load cell of {', '.join(which)} is dead or masked); the other cables' "
                "tensions are used for their friction",)
            tension = None
        else:
            force_ok &= ok & complete
        if not run.tension_on_cable_times:
            cable_tension, cable_tension_ok = interp_columns(
                tt, run.tension, run.cable_t, max(5 * _median_dt(tt), 5 * dtc))
    if run.velocity is not None:
        ldot, ok = window_mean(run.cable_t, run.velocity, t, half)
    cable_cmd = None
    cable_cmd_ok = np.zeros(run.cable_t.shape[0], dtype=bool)
    if run.command is not None and run.command_t is not None and run.command_t.shape[0] > 1:
        command, ok = window_mean(run.command_t, run.command, t, half)
        cmd_ok = ok & (t >= run.command_t[0]) & (t <= run.command_t[-1])
        dead = _dead_cables(run.command, run.cable_names)
        if dead:
            missing["command"] = dead
        if tension is None and run.tension is None:
            # the dynamics' force balance: every cable's command
            force_ok &= cmd_ok & np.isfinite(command).all(axis=1)
        dtk = _median_dt(run.command_t)
        cable_cmd, cable_cmd_ok = interp_columns(run.command_t, run.command, run.cable_t,
                                                 max(5 * dtk, 5 * dtc))
        cable_cmd_ok &= cable_tension_ok
    return AlignedData(
        t=t, pose=run.pose, smooth=sm, encoder=encoder, encoder_ok=enc_ok, tension=tension,
        command=command, ldot=ldot, force_ok=force_ok & ~sm.outlier, cable_t=run.cable_t,
        cable_tension=cable_tension, cable_velocity=run.velocity, cable_command=cable_cmd,
        cable_command_ok=cable_cmd_ok, latency=run.pose_latency, cable_length=run.length,
        missing=missing,
        orientation=smooth_orientation(t, run.orientation, run.dimension, method=smoother)
        if orientation and run.orientation is not None else None,
    )


def _dead_cables(values: np.ndarray, names: tuple[str, ...]) -> tuple[str, ...]:
    """Cables whose column of ``values`` (N, n) is not finite at every sample."""
    if values.shape[0] == 0:
        return ()
    return tuple(names[j] for j in np.flatnonzero(~np.isfinite(values).any(axis=0)))


def _absurd_rows(values: np.ndarray, scale: float) -> np.ndarray:
    """Rows (N,) of ``values`` (N, m) holding a finite value beyond :data:`ABSURD_FACTOR` times
    the larger of its column's interquartile range and ``scale`` from the column's median
    (NaN is left to the streams' own checks)."""
    bad = np.zeros(values.shape[0], dtype=bool)
    for j in range(values.shape[1]):
        col = values[:, j]
        finite = np.isfinite(col)
        if not finite.any():  # NaN is not a value (align leaves such a stream out)
            continue
        lo, med, hi = np.percentile(col[finite], [25, 50, 75])
        spread = float(hi - lo) if np.isfinite(hi - lo) else 0.0
        with np.errstate(over="ignore", invalid="ignore"):
            bad[finite] |= ~(np.abs(col[finite] - med) <= ABSURD_FACTOR * max(spread, scale))
    return bad


def drop_absurd(run: Run, robot: Robot) -> tuple[Run, dict[str, int]]:
    """``run`` without its samples of absurd value (see :data:`ABSURD_FACTOR`; a 1e300 in a
    float field, a flipped exponent bit), and how many were left out per stream (``pose``,
    ``cable`` (lengths or rates), ``tension``, ``command``; only the nonzero ones).

    Bounds relative to the stream itself keep a log in other units (millimetres) whole: the
    units diagnosis names that, not a rejection of every sample. A sample is a row: a pose
    with one absurd coordinate, a cable state with one absurd length, is left out whole.
    """
    span = float(np.linalg.norm(np.ptp(robot.anchors, axis=0))) or 1.0
    force = max((c.tension_max for c in robot.cables), default=1.0)
    dropped: dict[str, int] = {}
    changes: dict[str, object] = {}
    bad = _absurd_rows(run.pose, span)
    if bad.any():
        dropped["pose"] = int(bad.sum())
        changes.update(pose_t=run.pose_t[~bad], pose=run.pose[~bad])
        if run.orientation is not None:
            changes["orientation"] = run.orientation[~bad]
    bad = _absurd_rows(run.length, span)
    if run.velocity is not None:
        bad |= _absurd_rows(run.velocity, span)
    own_tension = run.tension is not None and not run.tension_on_cable_times
    if run.tension is not None and not own_tension:
        bad |= _absurd_rows(run.tension, force)
    if bad.any():
        dropped["cable"] = int(bad.sum())
        changes.update(cable_t=run.cable_t[~bad], length=run.length[~bad])
        if run.velocity is not None:
            changes["velocity"] = run.velocity[~bad]
        if run.tension is not None and not own_tension:
            changes.update(tension=run.tension[~bad], tension_t=None)
    if own_tension and run.tension is not None and run.tension_t is not None:
        bad = _absurd_rows(run.tension, force)
        if bad.any():
            dropped["tension"] = int(bad.sum())
            changes.update(tension=run.tension[~bad], tension_t=run.tension_t[~bad])
    if run.command is not None and run.command_t is not None:
        bad = _absurd_rows(run.command, force)
        if bad.any():
            dropped["command"] = int(bad.sum())
            changes.update(command=run.command[~bad], command_t=run.command_t[~bad])
    return (replace(run, **changes) if changes else run), dropped  # type: ignore[arg-type]


def absurd_note(absurd: dict[str, int]) -> str:
    """The note on samples of absurd value left out by :func:`drop_absurd` (its counts,
    ``{"pose": 1, "cable": 2}``)."""
    counts = ", ".join(f"{n} {k}" for k, n in absurd.items())
    return (f"samples with absurd values left out as damaged ({counts}): more than "
            f"{ABSURD_FACTOR:g} times the stream's spread (or the robot's size) from its median")


__all__ = ["ABSURD_FACTOR", "MIN_FORCE_SAMPLES", "AlignedData", "SmoothedOrientation",
           "absurd_note", "align", "drop_absurd", "interp_columns", "smooth_orientation",
           "window_mean"]
