"""The offline fit: weighted (nonlinear) least squares with robust loss, outlier rejection and
an honest covariance, and the executor that carries out an offline :class:`FitPlan`.

:func:`fit_nls` fits ``theta`` to residual blocks (:mod:`cableid.identification.blocks`), each
whitened by its noise model, with ``scipy.optimize.least_squares``:

1. a robust pass (``soft_l1`` loss) from the starting point, with isotropic length noise;
2. noise re-estimated from the residuals (camera and encoder noise from the kinematic
   residuals, a robust covariance of the force residuals), samples whose whitened residual is
   beyond the 1e-4 tail of its chi-square distribution rejected (camera glitches), the
   information of each block divided by the integrated autocorrelation time of its residuals
   (smoothed accelerations are not white);
3. plain least squares on the inliers, twice, the covariance ``(J^T J)^-1`` of the whitened
   Jacobian at the solution. The solver (:func:`pick_solver`): MINPACK's Levenberg-Marquardt
   on the stacked Jacobian, or, for blocks that accumulate their normal equations chunk by
   chunk (a rigid platform's), :func:`~cableid.identification.normal_equations.
   levenberg_marquardt` on ``J^T J`` and ``J^T r`` (the same minimum and covariance; the
   whole Jacobian is never formed).

:func:`fit_offline` carries out a plan: it builds the plan's blocks, picks the starting point,
fits the lengths first when the plan is staged (then weighs the force model against them and,
under the ``informative`` rule, drops it when it adds too little), fits, and records the
growing-window history.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cableid.identification.blocks import Block, ForceBlock, KinematicBlock
from cableid.identification.data import AlignedData
from cableid.identification.history import History
from cableid.identification.layout import Layout
from cableid.identification.models import friction_phi
from cableid.identification.normal_equations import (
    information_covariance,
    levenberg_marquardt,
)
from cableid.identification.plan import FORCE_GAIN, FitPlan
from cableid.identification.priors import PriorBlock, nominal_values
from cableid.identification.result import Estimate
from cableid.identification.rigid import (
    cable_model_block,
    cable_model_force_block,
    needs_cable_model,
)
from cableid.identification.sensor import kinematic_block
from cableid.model.cable_model import encoder_lengths
from cableid.model.kinematics import length_rates, unit_vectors_and_lengths
from cableid.model.parametric import force_balance_regressor, squared_length_regressor
from cableid.model.robot import Robot

if TYPE_CHECKING:
    from scipy import optimize

ROBUST_SAMPLES = 1000
"""At most this many samples per block enter the first, robust pass."""


@dataclass
class NLSFit:
    """Result of :func:`fit_nls`.

    Attributes
    ----------
    theta : ndarray, shape (P,)
    cov : ndarray, shape (P, P)
        Covariance of ``theta`` from the whitened Jacobian at the solution.
    info : ndarray, shape (P, P)
        Information matrix ``J^T J``.
    blocks : list of Block
        The residual blocks (noise estimates, inlier masks, autocorrelation times).
    success : bool
    message : str
    nfev : int
    cost : float
        Half the sum of squared whitened residuals at the solution.
    """

    theta: np.ndarray
    cov: np.ndarray
    info: np.ndarray
    blocks: list[Block]
    success: bool
    message: str
    nfev: int
    cost: float
    history: list[np.ndarray] = field(default_factory=list)


def _stack(blocks: list[Block], theta: np.ndarray) -> np.ndarray:
    return np.concatenate([b.residual(theta) for b in blocks])


def _stack_jac(blocks: list[Block], theta: np.ndarray) -> np.ndarray:
    return np.concatenate([b.jacobian(theta) for b in blocks], axis=0)


def _solve(blocks: list[Block], theta: np.ndarray, loss: str,
           solver: str = "lm") -> optimize.OptimizeResult:
    # plain least squares on every sample: "lm" (MINPACK, QR of the stacked Jacobian) or
    # "normal" (Levenberg-Marquardt on the blocks' accumulated normal equations); "trf" (robust
    # loss) runs on a subset, where its dense SVD per iteration is cheap
    kw: dict[str, Any]
    if loss == "linear" and solver == "normal":
        return levenberg_marquardt(blocks, theta, ftol=1e-12, xtol=1e-12, gtol=1e-12,
                                   max_nfev=100)
    if loss == "linear":
        kw = {"method": "lm", "ftol": 1e-12, "xtol": 1e-12, "gtol": 1e-12}
    else:
        kw = {"method": "trf", "loss": loss, "f_scale": 3.0, "ftol": 1e-8, "xtol": 1e-8,
              "gtol": 1e-8}
    from scipy import optimize  # on use: scipy.optimize costs a CLI call 0.3 s

    return optimize.least_squares(
        lambda x: _stack(blocks, x),
        theta,
        jac=lambda x: _stack_jac(blocks, x),
        x_scale="jac",
        max_nfev=100,
        **kw,
    )


def covariance(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Covariance ``(J^T J)^-1`` (pseudo-inverse where singular) and information ``J^T J``."""
    info = J.T @ J
    return information_covariance(info), info


def pick_solver(blocks: list[Block]) -> str:
    """``normal`` when a block accumulates its normal equations chunk by chunk (the cable-model
    blocks: many parameters per sample), else ``lm`` (MINPACK on the stacked Jacobian)."""
    return "normal" if any(b.accumulates for b in blocks) else "lm"


def fit_nls(
    blocks: list[Block],
    theta0: np.ndarray,
    *,
    robust: bool = True,
    passes: int = 2,
    callback: Callable[[str], None] | None = None,
    solver: str = "auto",
) -> NLSFit:
    """Fit ``theta`` to the whitened residual blocks (see module docstring).

    Parameters
    ----------
    blocks : list of KinematicBlock / ForceBlock
        Their noise settings at entry are the starting assumptions.
    theta0 : ndarray, shape (P,)
        Starting point (nominal robot or a closed-form estimate).
    robust : bool
        Start with a ``soft_l1`` pass and reject outliers.
    passes : int
        Number of noise-refinement + least-squares passes after the first.
    callback : callable, optional
        Called with a short stage name as the fit proceeds (progress reporting).
    solver : str
        The least-squares passes on all inliers: ``lm`` (MINPACK's Levenberg-Marquardt on the
        stacked Jacobian), ``normal`` (Levenberg-Marquardt on the normal equations the blocks
        accumulate chunk by chunk, :mod:`~cableid.identification.normal_equations`; the same
        minimum and covariance) or ``auto`` (:func:`pick_solver`).

    Returns
    -------
    NLSFit
    """
    theta = np.asarray(theta0, dtype=float).copy()
    if solver == "auto":
        solver = pick_solver(blocks)
    # the robust pass only has to find the basin and expose the glitches: run it on a
    # regular subset of at most ROBUST_SAMPLES samples per block
    for b in blocks:
        stride = max(1, int(np.ceil(b.keep.size / ROBUST_SAMPLES)))
        sub = np.zeros_like(b.keep)
        sub[::stride] = True
        b.keep = b.keep & sub
        b.set_whitening(theta)
    history = [theta.copy()]
    res = _solve(blocks, theta, "soft_l1" if robust else "linear")
    theta = res.x
    for b in blocks:
        b.keep = np.ones_like(b.keep)
    history.append(theta.copy())
    nfev = int(res.nfev)
    if callback:
        callback("robust fit")
    for _ in range(passes):
        for b in blocks:
            b.refine(theta)
        res = _solve(blocks, theta, "linear", solver)
        theta = res.x
        nfev += int(res.nfev)
        history.append(theta.copy())
        if callback:
            callback("refined fit")
    if solver == "normal" and passes > 0:
        info = res.info  # J^T J at res.x, accumulated
        cov = information_covariance(info)
    else:
        cov, info = covariance(_stack_jac(blocks, theta))
    return NLSFit(theta=theta, cov=cov, info=info, blocks=blocks, success=bool(res.success),
                  message=str(res.message), nfev=nfev, cost=float(res.cost), history=history)


# ---------------------------------------------------------------------------------------------
# the executor of an offline plan
# ---------------------------------------------------------------------------------------------
def _quiet(stage: str) -> None:
    del stage


def fit_offline(plan: FitPlan, data: AlignedData, robot: Robot, *,
                say: Callable[[str], None] = _quiet, history_points: int = 40) -> Estimate:
    """Carry out an offline plan on the aligned run ``data`` of ``robot`` (the nominal one).

    Parameters
    ----------
    plan : FitPlan
        An offline plan (:func:`~cableid.identification.plan.make_plan`).
    data : AlignedData
    robot : Robot
        Nominal robot: starting values, mass, gravity, friction constants.
    say : callable
        Receives stage names (progress).
    history_points : int
        Points of the growing-window estimate history (0: none).

    Returns
    -------
    Estimate
    """
    layout = plan.layout
    blocks = build_blocks(plan, data, robot)
    theta0 = starting_point(plan, blocks, data, robot)
    estimator, notes = plan.estimator, list(plan.notes)
    if plan.staged:
        # lengths first; then the force model, weighted by its noise and by how well it
        # agrees with the lengths (Birge ratio), refines the fit
        say("fitting (kinematic)")
        kin_fit = fit_nls([blocks[0]], theta0, callback=say)
        theta0 = kin_fit.theta
        for b in blocks[1:]:
            if b.name == "force" and isinstance(b, ForceBlock):
                b.weigh(theta0, kin_fit.cov)  # (friction from the dynamics is unknown here yet)
        if plan.fusion == "informative":
            force = next(b for b in blocks if b.name == "force")
            gain = std_gain(force, kin_fit, theta0, layout)
            if np.min(gain) > 1.0 - FORCE_GAIN:
                # the force model rests on smoothed accelerations whose slow errors the noise
                # model cannot fully see: fuse it only where it adds information
                blocks = [b for b in blocks if b is not force]
                notes.append(f"force model not fused: it would shrink no anchor/offset std "
                             f"by {FORCE_GAIN:.0%} (best {1 - np.min(gain):.1%})")
                estimator = "kinematic"
    say(f"fitting ({estimator})")
    fit = fit_nls(blocks, theta0, callback=say, robust=not plan.staged)
    return Estimate(theta=fit.theta, cov=fit.cov, info=fit.info, layout=layout,
                    estimator=estimator, blocks=tuple(blocks),
                    history=growing_window_history(blocks, fit, layout, history_points),
                    converged=fit.success, message=fit.message, notes=tuple(notes))


def build_blocks(plan: FitPlan, data: AlignedData, robot: Robot) -> list[Block]:
    """The plan's residual blocks on the aligned run, complete (samples, times, names)."""
    layout = plan.layout
    blocks: list[Block] = []
    kinematic = "kinematic" in plan.blocks
    latency = "latency" in layout
    if kinematic and needs_cable_model(robot):  # rigid platform, pulleys, elastic cables
        blocks.append(cable_model_block(data, robot, layout))
    elif kinematic:
        ok = data.encoder_ok
        assert data.encoder is not None  # the plan has lengths
        blocks.append(kinematic_block(data.pose[ok], data.encoder[ok], layout,
                                      data.smooth.noise, data.smooth.noise, robot, t=data.t[ok],
                                      motion=(data.smooth.v[ok], data.smooth.a[ok])))
    fo = data.force_ok
    enc_f = None
    if kinematic:
        # cable directions from the positions the lengths give (see ForceBlock)
        assert data.encoder is not None
        fo = fo & data.encoder_ok
        enc_f = encoder_lengths(robot, data.encoder[fo])  # spools at their nominal values
    p, acc = data.smooth.p[fo], data.smooth.a[fo]
    motion = (data.t, data.smooth.a) if latency else None  # p_ddot at t + latency

    if "force" in plan.blocks and needs_cable_model(robot):  # Newton-Euler, the cable model
        blocks.append(cable_model_force_block(data, robot, layout, fo))
    elif "force" in plan.blocks:
        assert data.tension is not None  # the plan has tensions
        blocks.append(ForceBlock(p, acc, data.tension[fo], robot.mass, robot.gravity, layout,
                                 encoder=enc_f, t=data.t[fo], name="force",
                                 acceleration=motion))
    if "dynamics" in plan.blocks:
        assert data.command is not None  # the plan has commands
        ld = length_rates(robot.anchors, p, data.smooth.v[fo])
        if data.ldot is not None:  # the log's rates; a column the reader masked: the model's
            ld = np.where(np.isfinite(data.ldot[fo]), data.ldot[fo], ld)
        phi, valid = friction_phi(robot, ld)
        blocks.append(ForceBlock(p, acc, data.command[fo], robot.mass, robot.gravity, layout,
                                 phi=phi * valid[..., None], encoder=enc_f, t=data.t[fo],
                                 name="dynamics", acceleration=motion))
    if "prior" in plan.blocks:  # the nominal file's priors (#14): the fit is the posterior
        blocks.append(PriorBlock.of(layout, robot))  # type: ignore[arg-type]  # a Block too
    return blocks


def starting_point(plan: FitPlan, blocks: list[Block], data: AlignedData,
                   robot: Robot) -> np.ndarray:
    """``theta`` to start from: the nominal robot, replaced by each of the plan's other starts
    that exists and leaves smaller residuals (its block's robust size)."""
    theta0 = nominal_values(plan.layout, robot)
    for start in plan.starts[1:]:
        if start == "squared_lengths":
            sq = squared_lengths_start(data, robot)
            if sq is None:
                continue
            alt = theta0.copy()
            alt[plan.layout.slice("anchors")] = sq[0].ravel()
            alt[plan.layout.slice("offsets")] = sq[1]
            cost = _kinematic_cost
        else:
            a = force_balance_start(data, robot)
            if a is None:
                continue
            alt = theta0.copy()
            alt[plan.layout.slice("anchors")] = a.ravel()
            cost = _force_cost
        if cost(blocks, alt) < cost(blocks, theta0):
            theta0 = alt
    return theta0


def squared_lengths_start(data: AlignedData, robot: Robot
                          ) -> tuple[np.ndarray, np.ndarray] | None:
    """Closed-form anchors (n, d) and offsets (n,) from the squared-length model, or None if
    ill-posed."""
    ok = data.encoder_ok & ~data.smooth.outlier
    if ok.sum() < 3 * (robot.dimension + 2) or data.encoder is None:
        return None
    anchors = np.empty((robot.n_cables, robot.dimension))
    offsets = np.empty(robot.n_cables)
    for i in range(robot.n_cables):
        H, y = squared_length_regressor(data.encoder[ok, i], data.smooth.p[ok])
        norm = np.linalg.norm(H, axis=0)
        if not (np.all(np.isfinite(H)) and np.all(norm > 0)):
            return None  # a coordinate that never moves (or is exactly 0): no closed form
        s = np.linalg.svd(H / norm, compute_uv=False)
        if s[-1] < 1e-6 * s[0]:
            return None
        x, *_ = np.linalg.lstsq(H, y, rcond=None)
        anchors[i], offsets[i] = x[: robot.dimension], x[robot.dimension]
    return anchors, offsets


def force_balance_start(data: AlignedData, robot: Robot) -> np.ndarray | None:
    """Anchors (n, d) from the linear force-balance model (lengths from the current anchors,
    three fixed-point iterations), or None if ill-posed."""
    ok = data.force_ok
    if data.tension is None or ok.sum() < 3 * robot.n_cables:
        return None
    p, acc, tau = data.smooth.p[ok], data.smooth.a[ok], data.tension[ok]
    anchors = robot.anchors.copy()
    for _ in range(3):
        _, lengths = unit_vectors_and_lengths(anchors, p)
        W, Z = force_balance_regressor(tau, lengths, p, acc, robot.mass, robot.gravity)
        s = np.linalg.svd(W, compute_uv=False)
        if s[-1] < 1e-9 * s[0]:
            return None
        anchors, *_ = np.linalg.lstsq(W, Z, rcond=None)
    return np.asarray(anchors)


def _kinematic_cost(blocks: list[Block], theta: np.ndarray) -> float:
    """Robust size of the raw kinematic residuals at ``theta``."""
    for b in blocks:
        if isinstance(b, KinematicBlock):
            return float(np.median(np.abs(b.raw(theta))))
    return 0.0


def _force_cost(blocks: list[Block], theta: np.ndarray) -> float:
    """Robust size of the raw force residuals at ``theta``."""
    for b in blocks:
        if isinstance(b, ForceBlock):
            return float(np.median(np.linalg.norm(b.raw(theta), axis=1)))
    return 0.0


def std_gain(force: Block, kin_fit: NLSFit, theta: np.ndarray, layout: Layout) -> np.ndarray:
    """Ratio of each anchor/offset std with the force block fused to its std from the lengths
    alone (a first-order estimate at ``theta``)."""
    Jf = force.jacobian(theta)
    geo = layout.indices("m")
    joint_cov = np.linalg.pinv(kin_fit.info + Jf.T @ Jf, hermitian=True)
    return np.asarray(np.sqrt(np.diag(joint_cov)[geo] / np.diag(kin_fit.cov)[geo]))


def growing_window_history(blocks: list[Block], fit: NLSFit, layout: Layout,
                           points: int) -> History | None:
    """Growing-window estimates: one Gauss-Newton step from the final estimate on the data
    up to each time, with its covariance (``(sum J^T J)^-1`` of the window); each block's
    normal equations per stretch of time (its samples after the previous window's end up to
    this one's)."""
    if points < 2 or not blocks:
        return None
    theta = fit.theta
    times = [b.t[b.keep] for b in blocks]
    if not any(t.size for t in times):
        return None
    t_end = np.linspace(min(float(t.min()) for t in times if t.size),
                        max(float(t.max()) for t in times if t.size), points + 1)[1:]
    P = layout.size
    info_k, grad_k = np.zeros((points, P, P)), np.zeros((points, P))
    for b, t in zip(blocks, times, strict=True):
        if t.size and np.any(np.diff(t) < 0):
            return None  # windows of samples out of time order are not stretches of the run
        edges = np.concatenate([[0], np.searchsorted(t, t_end, side="right")])
        edges[-1] = t.size  # the last window holds everything
        A, g, _ = b.normal_equations(theta, edges)
        info_k += A
        grad_k += g
    hist = np.full((points, P), np.nan)
    hstd = np.full((points, P), np.nan)
    info = np.zeros((P, P))
    grad = np.zeros(P)
    for k in range(points):
        info += info_k[k]
        grad += grad_k[k]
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
    return History(t=t_end, theta=hist, std=hstd, names=layout.names, units=layout.units)


__all__ = [
    "ROBUST_SAMPLES",
    "NLSFit",
    "build_blocks",
    "covariance",
    "fit_nls",
    "fit_offline",
    "force_balance_start",
    "growing_window_history",
    "pick_solver",
    "squared_lengths_start",
    "starting_point",
    "std_gain",
]
