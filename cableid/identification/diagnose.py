"""Diagnoses that name the real cause when the encoder lengths and the pose disagree.

A log read with the wrong units (encoder positions in rad, or mm) or in the wrong frame (a
Z-up motion-capture system seeing a robot in a vertical plane, two axes swapped, a sign) makes
the kinematic fit fail in ways that look like "too little motion". Before blaming the motion,
:func:`units_and_frame` compares how the encoder lengths and the pose move together:

- the changes of the encoder lengths (through the robot's spools where it has any) are
  regressed on the changes of the pose, ``de ~ dp M``
  (M is d x n). For a right set-up column ``M_i`` is close to ``-u_i`` (the cable's unit
  vector): its norm is about 1 whatever the geometry, so a norm of 33 says "rad on a 30 mm
  drum", 1000 "mm";
- the directions of the columns are compared with ``-s P^T u_i`` for every signed permutation
  ``P`` of the axes (the proper ones for a spatial robot) and a common sign ``s``: the best is
  the frame change (``[pose] rotation = P``) or sign (``[units] length_scale``) the topic map
  needs (where the changes cannot tell ``(P, s)`` from ``(-P, -s)``, the one that puts the mean
  pose nearest to where the nominal geometry puts the platform for the mean lengths);
- a planar robot whose pose moves along z (and hardly along x or y) is seen in a frame whose
  vertical is the robot's y (or x): the rotation is named (from the pose stream's
  ``axis_spread``, measured by the reader before z is dropped).

:func:`residual_lag` is the lag between pose and encoders the kinematic residuals show (one
Gauss-Newton step in the latency with every other parameter free), reported even when the
latency was taken as known.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cableid.identification.data import AlignedData
from cableid.identification.models import length_positions
from cableid.model.cable_model import encoder_lengths
from cableid.model.kinematics import unit_vectors_and_lengths
from cableid.model.robot import Robot

if TYPE_CHECKING:
    from cableid.identification.blocks import KinematicBlock

AXES = "xyz"
FRAME_CONFIRM = 3.0
"""A frame change or sign is named only when the nominal geometry fits the lengths with it at
least this many times better (RMS) than in the pose's own frame (:func:`_geometric_rms`)."""
_TO_PLANE = {
    # planar robot seen by a frame whose vertical is z: p_robot = R p_mocap
    1: ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)),  # robot y = mocap z (x-z plane)
    0: ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),   # robot x = mocap y, y = mocap z
}


@dataclass(frozen=True)
class Mismatch:
    """What is wrong between the encoder lengths and the pose, and the topic-map key to fix.

    Attributes
    ----------
    kind : str
        ``"scale"`` (units), ``"sign"``, ``"axes"`` (frame) or ``"plane"`` (a planar robot
        seen in a frame whose vertical is z).
    message : str
        One sentence naming the cause and the key to set.
    scale : float
        Encoder change per pose change (about 1 when right).
    agreement : float
        How well the right hypothesis explains the data (0 to 1).
    """

    kind: str
    message: str
    scale: float = 1.0
    agreement: float = 0.0


def _matrix(rows: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{v:.1f}" for v in r) + "]" for r in rows) + "]"


def _signed_permutations(d: int) -> list[np.ndarray]:
    """Signed permutation matrices of d axes (proper ones only for d = 3; for d = 2 every one
    is a proper rotation of the 3-D frame, with z flipped where needed)."""
    out = []
    for perm in itertools.permutations(range(d)):
        for signs in itertools.product((1.0, -1.0), repeat=d):
            m = np.zeros((d, d))
            for i, j in enumerate(perm):
                m[i, j] = signs[i]
            if d == 3 and np.linalg.det(m) < 0:
                continue
            out.append(m)
    return out


def _rotation_of(P: np.ndarray) -> np.ndarray:
    """The 3x3 ``[pose] rotation`` of a d x d signed permutation (p_robot = R p_mocap)."""
    if P.shape == (3, 3):
        return P
    R = np.eye(3)
    R[:2, :2] = P
    R[2, 2] = np.linalg.det(P)  # keep the frame right-handed
    return R


def _units_hint(c: float) -> str:
    a = abs(c)
    if 700 < a < 1400:
        return "the positions look like millimetres"
    if 70 < a < 140:
        return "the positions look like centimetres"
    if a > 3:
        return (f"the positions look like drum angles [rad] (a drum of about "
                f"{1000 / a:.0f} mm radius) or encoder counts")
    return "the encoder scale is off"


def _plane(robot: Robot, spread: tuple[float, ...] | None) -> Mismatch | None:
    if robot.dimension != 2 or not spread or len(spread) != 3:
        return None
    sx, sy, sz = spread
    flat = int(np.argmin([sx, sy]))
    if sz < 0.02 or sz < 5.0 * (sx, sy)[flat]:
        return None
    R = np.array(_TO_PLANE[flat])
    robot_axis, other = ("y", "x") if flat == 1 else ("x", "y")
    return Mismatch(
        "plane",
        f"the pose moves {sz * 1000:.0f} mm along z but only {(sx, sy)[flat] * 1000:.0f} mm "
        f"along {AXES[flat]}: the planar robot moves in x-y of its base frame, so the pose "
        f"is in another frame (a Z-up motion capture?); set [pose] rotation = {_matrix(R)} "
        f"in the topic map (robot {robot_axis} = mocap z; robot {other} from mocap "
        f"{'x' if flat == 1 else 'y'}), composed with any rotation it already has",
        agreement=float(sz / max(sx, sy, 1e-9)))


def _geometric_rms(P: np.ndarray, gain: float, pose: np.ndarray, encoder: np.ndarray,
                   robot: Robot, p_star: np.ndarray, iterations: int = 6) -> float:
    """RMS [m] of ``|a_i - (P p + t)| - gain e_i - o_i`` for the nominal anchors, with the
    translation ``t`` and offsets ``o`` fitted (Gauss-Newton from ``p_star`` and from its
    mirror through the anchors' centre: lengths alone do not tell a suspended platform from
    its mirror image above the anchors, and only one of them moves as the pose says)."""
    d, n = robot.dimension, robot.n_cables
    q = pose @ P.T
    e = gain * encoder
    best = float("inf")
    for start in (p_star, 2.0 * robot.anchors.mean(axis=0) - p_star):
        x = np.r_[start - q.mean(axis=0), robot.length_offsets]
        r = np.zeros_like(e)
        for _ in range(iterations):
            u, lengths = unit_vectors_and_lengths(robot.anchors, q + x[:d])
            r = lengths - e - x[d:]
            J = np.concatenate([-u, -np.broadcast_to(np.eye(n), (q.shape[0], n, n))], axis=2)
            step, *_ = np.linalg.lstsq(J.reshape(-1, d + n), -r.ravel(), rcond=None)
            x = x + step
            if not np.all(np.isfinite(x)):
                break
        if np.all(np.isfinite(x)):
            best = min(best, float(np.sqrt(np.mean(r**2))))
    return best


def units_and_frame(data: AlignedData, robot: Robot,
                    axis_spread: tuple[float, ...] | None = None, *,
                    strict: bool = True) -> Mismatch | None:
    """What makes the encoder lengths and the pose disagree, or None when they agree.

    Parameters
    ----------
    data : AlignedData
    robot : Robot
        The nominal robot (its anchors and offsets give the cable directions).
    axis_spread : tuple of 3 floats, optional
        The pose stream's motion along x, y, z of the robot frame (the reader's
        :attr:`~cableid.io.run.StreamReport.axis_spread`).
    strict : bool
        Only clear-cut cases (before fitting); False also names weaker evidence (after a fit
        that failed).

    Returns
    -------
    Mismatch or None
    """
    plane = _plane(robot, axis_spread)
    if plane is not None:
        return plane
    if data.encoder is None:
        return None
    ok = data.encoder_ok & ~data.smooth.outlier
    d = robot.dimension
    if ok.sum() < 20 * d:
        return None
    lengths = encoder_lengths(robot, data.encoder[ok])  # through the spools where it has any
    P = data.pose[ok] - data.pose[ok].mean(axis=0)
    E = lengths - lengths.mean(axis=0)
    if np.max(np.ptp(P, axis=0)) < 1e-3:
        return None
    M, *_ = np.linalg.lstsq(P, E, rcond=None)  # (d, n): de ~ dp M
    resid = E - P @ M
    r2 = 1.0 - np.sum(resid**2, axis=0) / np.maximum(np.sum(E**2, axis=0), 1e-300)
    follows = float(np.median(r2))
    if follows < (0.9 if strict else 0.6):
        return None  # the lengths do not follow the pose linearly: nothing clear to say
    norms = np.linalg.norm(M, axis=0)
    scale = float(np.median(norms))
    # the cable directions where the lengths put the platform (nominal geometry, scale fixed)
    e_mean = np.abs(lengths.mean(axis=0)) / (scale if scale > 0 else 1.0)
    centre = robot.anchors.mean(axis=0)
    try:
        p_star = length_positions(robot.anchors, robot.length_offsets, e_mean[None, :],
                                  centre[None, :], iterations=8)[0]
        if not np.all(np.isfinite(p_star)):
            p_star = centre
    except np.linalg.LinAlgError:
        p_star = centre
    u, _ = unit_vectors_and_lengths(robot.anchors, p_star[None, :])
    u = u[0]  # (n, d)
    Mhat = M / np.maximum(norms, 1e-300)
    candidates: list[tuple[float, bool, int, np.ndarray, float]] = []
    identity_score = 0.0
    for index, Pm in enumerate(_signed_permutations(d)):
        pred = -(u @ Pm).T  # columns -P^T u_i, (d, n)
        for s in (1.0, -1.0):
            score = float(np.mean(np.sum((Mhat - s * pred) ** 2, axis=0))) / 4.0
            if np.array_equal(Pm, np.eye(d)) and s == 1.0:
                identity_score = score
            # (-P, -s) explains the changes as well as (P, s) (planar robots): prefer no sign
            candidates.append((round(score, 9), s < 0, index, Pm, s))
    # the changes alone cannot tell (-P, -s) from (P, s) (a planar robot): of the hypotheses
    # that explain them about as well, the one whose lengths fit the nominal geometry best
    lowest = min(c[0] for c in candidates)
    near = [c for c in candidates if c[0] <= lowest + 0.02]
    if len(near) > 1:
        pick = slice(None, None, max(1, int(ok.sum()) // 500))
        pose_s, enc_s = data.pose[ok][pick], lengths[pick]
        fits = [_geometric_rms(c[3], c[4] / scale, pose_s, enc_s, robot, p_star) for c in near]
        near = [near[int(np.argmin(fits))]]
    score, _, _, Pm, s = near[0]
    agreement = 1.0 - score
    lo, hi = (0.4, 2.5) if strict else (0.6, 1.6)
    scaled = not lo < scale < hi
    gap = 0.25 if strict else 0.1
    framed = not np.array_equal(Pm, np.eye(d)) and identity_score - score > gap \
        and score < (0.1 if strict else 0.2)
    signed = np.array_equal(Pm, np.eye(d)) and s < 0 and identity_score - score > gap
    if framed or signed:
        # the regression is linear: a large motion on a short-cabled robot (the directions
        # turning over the run) or one that moves the axes together can fit a wrong frame or
        # sign better than the right one. Name one only where the nominal geometry fits the
        # lengths in it much better than in the pose's own frame, and take the hypothesis it
        # fits best
        pick = slice(None, None, max(1, int(ok.sum()) // 500))
        pose_s, enc_s = data.pose[ok][pick], lengths[pick]
        geo = [_geometric_rms(c[3], c[4] / scale, pose_s, enc_s, robot, p_star)
               for c in candidates]
        k = min(range(len(geo)), key=lambda j: (geo[j], candidates[j][1:3]))
        as_is = next(g for g, c in zip(geo, candidates, strict=True)
                     if np.array_equal(c[3], np.eye(d)) and c[4] > 0)
        _, _, _, Pm, s = candidates[k]
        if not as_is > FRAME_CONFIRM * geo[k]:
            framed = signed = False
        else:
            framed = not np.array_equal(Pm, np.eye(d))
            signed = not framed and s < 0
    if not (scaled or framed or signed):
        return None
    parts = []
    key = ""
    c = scale * (s if (signed or framed) else 1.0)
    if scaled:
        parts.append(f"the encoder lengths change {scale:.3g} times as much as the pose says "
                     f"({_units_hint(scale)})")
    if signed:
        parts.append("they shorten where the pose says the cables lengthen (a sign)")
    if scaled or signed:
        key = (f"set [units] length_scale = {1.0 / c:.2g} in the topic map, about (encoder "
               "length [m] = position * length_scale; check it against the drum or encoder)")
    if framed:
        R = _rotation_of(Pm)  # de = -U P dp: p_robot = P p_pose
        parts.append("they follow the pose with its axes swapped or flipped")
        key = (key + "; and " if key else "") + (
            f"set [pose] rotation = {_matrix(R)} in the topic map (composed with any rotation "
            "it already has)")
    kind = "axes" if framed else ("scale" if scaled else "sign")
    return Mismatch(kind, f"the encoder lengths and the pose disagree: {', and '.join(parts)}"
                          f"; {key}", scale=c, agreement=agreement)


def residual_lag(block: KinematicBlock, theta: np.ndarray) -> tuple[float, float]:
    """The lag [s] (and its std) between pose and encoders the kinematic residuals show.

    One Gauss-Newton step from ``theta`` in the latency, with every parameter of the block's
    layout free (so a lag that the geometry can absorb is not counted as precise); positive
    when the pose lags the encoders by more than the latency in ``theta`` (or 0). The block
    needs the smoothed motion (it has it when built by the offline fit).
    """
    if "latency" in block.layout:
        extra = None
        k = block.layout.slice("latency").start
    else:
        extra = block.latency_column(theta)[:, None]
        k = block.layout.size
    infos, grads, _ = block.normal_equations(theta, extra=extra)  # [J, j]^T [J, j], ^T r
    info, grad = infos[0], grads[0]
    scale = np.sqrt(np.maximum(np.diag(info), 1e-300))
    cov = np.linalg.pinv(info / np.outer(scale, scale), hermitian=True) / np.outer(scale, scale)
    step = -cov @ grad
    return float(step[k]), float(np.sqrt(max(cov[k, k], 0.0)))


__all__ = ["Mismatch", "residual_lag", "units_and_frame"]
