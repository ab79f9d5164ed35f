"""Self-calibration of a pose-free run: the stages, the noise, the covariance, the verdict.

:func:`self_calibrate` reads top to bottom::

    bins of samples (rest poses, motion bins)         samples.pose_samples
    enough redundant cables and distinct poses?       check_enough   -> TooFewPosesError
    offsets (and spools) with the anchors held        stage 0
    several starts on a spread subset of the poses    stage 1 (global: the best cost wins)
    all bins, noise re-estimated, outliers rejected   stage 2 (two passes)
    covariance of the gauge-fixed solution            gauge.constrained_covariance
    what the poses leave undetermined                 identifiability -> NotIdentifiableError

Noise: ``sigma^2 = sigma_w^2 / m + sigma_c^2`` per bin and cable (module
:mod:`~.samples`), ``sigma_c`` chosen so the weighted residuals' chi-square equals its degrees
of freedom (rows - pose coordinates - parameters the data determine). The covariance is
inflated by the residuals' autocorrelation time and a batch-means score estimate on
continuous runs, as in the pose-based fit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from cableid.errors import NotIdentifiableError, TooFewPosesError
from cableid.identification.chi2 import chi2_isf
from cableid.identification.identifiability import MAX_STD_M, Identifiability, analyse
from cableid.identification.models import autocorrelation_time
from cableid.identification.priors import PIN
from cableid.identification.selfcal.gauge import (
    Gauge,
    anchor_metric,
    basis,
    constrained_covariance,
)
from cableid.identification.selfcal.problem import Problem
from cableid.identification.selfcal.samples import PoseSamples, pose_samples
from cableid.identification.selfcal.solver import FitState, Weights, fit, normal_equations
from cableid.io.run import Run
from cableid.model.cable_model import encoder_lengths
from cableid.model.robot import Robot

SUBSET = 300
"""Bins of the spread subset the starts are compared on."""

STARTS = 6
"""Perturbed starts tried besides the nominal one."""

START_SPREAD = 0.1
"""Anchor perturbation of the extra starts, as a fraction of the anchors' RMS distance from
their centroid (0.25 m on a 2.5 m robot)."""

MIN_DOF = 5
"""Degrees of freedom left for the noise estimate: the poses must give at least this many more
equations than unknowns."""

REJECT_TAIL = 1e-4
"""Bins whose weighted squared residual is beyond this chi-square tail are outliers."""


@dataclass(frozen=True)
class SelfCalibration:
    """What :func:`self_calibrate` found (before it becomes an identification result).

    Attributes
    ----------
    problem : Problem
    samples : PoseSamples
        The bins used (outliers removed).
    state : FitState
        The final fit (poses, normal equations, gauge).
    theta : ndarray, shape (P,)
    cov : ndarray, shape (P, P)
        Covariance of the gauge-fixed solution (0 rows for values known exactly).
    info : ndarray, shape (P, P)
        Information of data and priors (with the gauge constraint as information, for the
        rank/condition report).
    sigma_c, sigma_f : float
        Between-pose length noise [m]; force-balance noise [N] (0 without force rows).
    inflation : float
        Factor the data's covariance was inflated by (correlated residuals).
    residuals : ndarray, shape (B, n)
        Length residuals [m] at the fitted poses.
    force_residuals : ndarray, shape (B_f, d), or None
    rejected : int
        Bins rejected as outliers.
    starts : int
        Starts tried.
    identifiability : Identifiability
    notes : tuple of str
    """

    problem: Problem
    samples: PoseSamples
    state: FitState
    theta: np.ndarray
    cov: np.ndarray
    info: np.ndarray
    sigma_c: float
    sigma_f: float
    inflation: float
    residuals: np.ndarray
    force_residuals: np.ndarray | None
    rejected: int
    starts: int
    identifiability: Identifiability
    notes: tuple[str, ...] = ()

    @property
    def gauge(self) -> Gauge:
        return self.state.gauge

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))


# -- how many poses -----------------------------------------------------------------------------
def unknowns(problem: Problem) -> tuple[int, int]:
    """Parameters the data must determine (free ones less the gauge directions that move no
    known value) and equations each distinct pose gives beyond its own unknowns."""
    from cableid.identification.selfcal.gauge import _null, generators

    G, _ = generators(problem, problem.nominal)
    fixed = G[~problem.free]
    k = _null(fixed / max(float(np.max(np.abs(G))), 1e-300), 1e-9).shape[1]
    redundancy = problem.robot.n_cables - problem.dof + (
        problem.robot.dimension if problem.force else 0)
    return problem.n_free - k, redundancy


def poses_needed(problem: Problem) -> int:
    """Distinct poses a self-calibration of ``problem`` needs at least."""
    p_eff, redundancy = unknowns(problem)
    return max(1, math.ceil((p_eff + MIN_DOF) / max(redundancy, 1)))


def check_enough(problem: Problem, samples: PoseSamples) -> None:
    """Raise :class:`TooFewPosesError` unless the cables are redundant and the run has enough
    distinct poses (saying how many more are needed)."""
    rob = problem.robot
    p_eff, redundancy = unknowns(problem)
    if redundancy <= 0:
        raise TooFewPosesError(
            f"self-calibration needs redundant cables: the robot has {rob.n_cables} cables for "
            f"{problem.dof} pose coordinates, so cable lengths alone cannot tell the poses "
            f"from the geometry (at least {problem.dof + 1} cables, or a pose stream, needed)")
    need = poses_needed(problem)
    if samples.distinct < need:
        raise TooFewPosesError(
            f"the log has {samples.distinct} distinct poses ({samples.n_samples} cable-state "
            f"samples); self-calibrating {p_eff} parameters needs at least {need} distinct "
            f"poses: record {need - samples.distinct} more rest poses (or move), spread over "
            f"the workspace (cableid plan suggests where)")


# -- weights and noise -------------------------------------------------------------------------
def weights(samples: PoseSamples, sigma_c: float, sigma_f: float | None,
            problem: Problem) -> Weights:
    """``1/sigma`` of every bin (see the module docstring)."""
    var = samples.sigma_within[None, :] ** 2 / samples.count[:, None] + sigma_c ** 2
    wf = None
    if problem.force and sigma_f is not None:
        wf = np.where(samples.rest, 1.0 / max(sigma_f, 1e-9), 0.0)
    return Weights(1.0 / np.sqrt(np.maximum(var, 1e-24)), wf)


def raw_residuals(problem: Problem, state: FitState, samples: PoseSamples
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """Unweighted length [m] (B, n) and force [N] (B, d) residuals at the fitted poses."""
    n = problem.robot.n_cables
    ones = Weights(np.ones((samples.n_bins, n)),
                   np.ones(samples.n_bins) if problem.force else None)
    r, _, _ = problem.evaluate(state.theta, samples, state.poses, ones.length, ones.force,
                               with_theta=False)
    return r[:, :n], (r[:, n:] if problem.force else None)


def _sigma_c(r: np.ndarray, samples: PoseSamples, dof: float) -> float:
    """``sigma_c`` with which the weighted chi-square of the length residuals is ``dof``."""
    within = samples.sigma_within[None, :] ** 2 / samples.count[:, None]
    rr = r * r
    dof = max(dof, 1.0)

    def chi2(s2: float) -> float:
        return float(np.sum(rr / np.maximum(within + s2, 1e-30)))

    if not np.any(within > 0):
        return float(np.sqrt(np.sum(rr) / dof))
    if chi2(0.0) <= dof:
        return 0.0
    lo, hi = 0.0, float(np.sum(rr) / dof)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if chi2(mid) > dof else (lo, mid)
    return float(np.sqrt(hi))


def _data_rank(state: FitState) -> int:
    """Directions the data determine: free parameters less the gauge the data leave open."""
    return int(state.x.size - state.gauge.data_null.shape[1])


def _initial_sigma(samples: PoseSamples) -> float:
    sw = samples.sigma_within[samples.sigma_within > 0]
    return float(np.median(sw)) if sw.size else 1e-4


# -- the stages ---------------------------------------------------------------------------------
def spread_subset(samples: PoseSamples, robot: Robot, size: int = SUBSET) -> np.ndarray:
    """Indices of up to ``size`` bins spread over length space (farthest-point sampling from
    the first bin), sorted."""
    B = samples.n_bins
    if B <= size:
        return np.arange(B)
    e = encoder_lengths(robot, samples.position)
    chosen = [0]
    dist = np.linalg.norm(e - e[0], axis=1)
    for _ in range(size - 1):
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(e - e[k], axis=1))
    return np.sort(np.array(chosen))


def _starts(problem: Problem, x: np.ndarray, count: int, seed: int = 0) -> list[np.ndarray]:
    """``x`` and ``count`` starts with the free anchor coordinates perturbed."""
    lay = problem.layout
    a = lay.get(problem.nominal, "anchors")
    spread = START_SPREAD * float(np.sqrt(np.mean(np.sum((a - a.mean(axis=0)) ** 2, axis=1))))
    rng = np.random.default_rng(seed)
    mask = anchor_metric(problem) > 0
    out = [x]
    for _ in range(count):
        y = x.copy()
        y[mask] += rng.normal(0.0, spread, int(mask.sum()))
        out.append(y)
    return out


def _held_anchors(problem: Problem) -> Problem:
    """The problem with the anchors held at their nominal values (offsets and spools free)."""
    free = problem.free.copy()
    free[problem.layout.slice("anchors")] = False
    return replace(problem, free=free)


def _global_start(problem: Problem, samples: PoseSamples, sigma: float,
                  say: Callable[[str], None]) -> tuple[np.ndarray, int]:
    """Free parameters to start the full fit from: offsets (and spools) fitted with the anchors
    held, then the best of several starts on a spread subset of the bins."""
    sub = samples.subset(spread_subset(samples, problem.robot))
    w = weights(sub, sigma, None, problem)
    w.force = None
    plain = replace(problem, force=False)
    held = _held_anchors(plain)
    say("self-calibration: offsets with the nominal anchors")
    x_held = held.nominal[held.free]
    st0 = fit(held, sub, x_held, held.initial_poses(held.nominal, sub), w, max_iterations=30)
    theta0 = st0.theta
    x0 = theta0[problem.free]
    best: FitState | None = None
    starts = _starts(plain, x0, STARTS)
    say(f"self-calibration: {len(starts)} starts on {sub.n_bins} spread poses")
    for x in starts:
        th = plain.full(x)
        st = fit(plain, sub, x, plain.initial_poses(th, sub), w, max_iterations=60)
        if best is None or st.cost < best.cost:
            best = st
    assert best is not None
    return best.x, len(starts)


def self_calibrate(run: Run, robot: Robot, *, max_std: float = MAX_STD_M,
                   say: Callable[[str], None] = lambda stage: None) -> SelfCalibration:
    """Calibrate ``robot`` from the cable state of a pose-free ``run`` (see the module
    docstring).

    Parameters
    ----------
    run : Run
        Cable state (and tensions) in ``robot``'s cable order; its pose stream is not used.
    robot : Robot
        The nominal robot: starting values, priors, spools, what is known.
    max_std : float
        Parameters in metres whose std is larger [m] are "not determined" (an error).
    say : callable
        Receives stage names.

    Raises
    ------
    TooFewPosesError
        Too few distinct poses, or no redundant cable (the message says how many more).
    NotIdentifiableError
        The poses leave a parameter undetermined beyond the gauge (the message names it and
        says how many more poses would determine it).
    """
    samples = pose_samples(run, robot)
    problem = Problem.of(robot, samples)
    check_enough(problem, samples)
    sigma = _initial_sigma(samples)
    x0, n_starts = _global_start(problem, samples, sigma, say)
    # stage 2: every bin, noise and outliers refined twice
    say(f"self-calibration: {samples.n_bins} poses")
    sigma_f = 1.0 if problem.force else None
    w = weights(samples, sigma, sigma_f, problem)
    theta = problem.full(x0)
    state = fit(problem, samples, x0, problem.initial_poses(theta, samples), w)
    rejected = 0
    used = samples
    sigma_c = sigma
    for _ in range(2):
        r_len, r_f = raw_residuals(problem, state, used)
        dof_len = used.n_bins * (robot.n_cables - problem.dof) - _data_rank(state)
        if problem.force and r_f is not None:
            rest = used.rest
            sigma_f = float(np.sqrt(np.mean(r_f[rest] ** 2))) if np.any(rest) else 1.0
        sigma_c = _sigma_c(r_len, used, dof_len)
        w = weights(used, sigma_c, sigma_f, problem)
        # outliers: bins whose weighted residual is beyond the chi-square tail
        r_w = r_len * w.length
        chi = np.sum(r_w * r_w, axis=1)
        k = robot.n_cables - problem.dof
        if k >= 1 and used.n_bins > 2 * poses_needed(problem):
            keep = chi < chi2_isf(REJECT_TAIL, k)
            if not np.all(keep):
                rejected += int((~keep).sum())
                idx = np.flatnonzero(keep)
                used = used.subset(idx)
                w = w.take(idx)
                state = replace(state, poses=state.poses.take(idx))
        state = fit(problem, used, state.x, state.poses, w, gauge=state.gauge)
    r_len, r_f = raw_residuals(problem, state, used)
    return _finish(problem, used, state, w, sigma_c, sigma_f or 0.0, r_len, r_f, rejected,
                   n_starts, max_std)


def _finish(problem: Problem, used: PoseSamples, state: FitState, w: Weights, sigma_c: float,
            sigma_f: float, r_len: np.ndarray, r_f: np.ndarray | None, rejected: int,
            n_starts: int, max_std: float) -> SelfCalibration:
    """Covariance of the gauge-fixed solution, identifiability, and the verdict."""
    normal = normal_equations(problem, state.theta, used, state.poses, w)
    state = replace(state, normal=normal)
    inflation = 1.0
    if np.mean(~used.rest) > 0.5 and used.n_bins >= 40:
        # continuous run: successive bins are neighbouring poses, slow model errors correlate
        inflation = max(1.0, autocorrelation_time(r_len * w.length))
    A = normal.A / inflation + np.diag(state.prior_info)
    U = basis(state.gauge, problem, state.theta)
    H = anchor_metric(problem)[:, None] * U
    C = constrained_covariance(A, H)
    P = problem.layout.size
    free = problem.free
    cov = np.zeros((P, P))
    cov[np.ix_(free, free)] = C
    info = np.zeros((P, P))
    scale = float(np.trace(A)) / max(A.shape[0], 1)
    Hn = H / np.maximum(np.linalg.norm(H, axis=0), 1e-300) if H.size else H
    info[np.ix_(free, free)] = A + scale * (Hn @ Hn.T)
    info[~free, ~free] = 1.0 / PIN ** 2
    ident = analyse(info, cov, problem.layout, max_std=max_std)
    notes = []
    if rejected:
        notes.append(f"{rejected} poses rejected as outliers")
    result = SelfCalibration(
        problem=problem, samples=used, state=state, theta=state.theta, cov=cov, info=info,
        sigma_c=sigma_c, sigma_f=sigma_f, inflation=inflation, residuals=r_len,
        force_residuals=r_f, rejected=rejected, starts=n_starts, identifiability=ident,
        notes=tuple(notes))
    require_determined(result, max_std)
    return result


def require_determined(sc: SelfCalibration, max_std: float) -> None:
    """Raise :class:`NotIdentifiableError` when the poses leave a parameter in metres with a
    std above ``max_std`` (gauge directions excepted: they are fixed to the nominal), saying how
    many more poses of the same spread would determine it."""
    ident = sc.identifiability
    lay = sc.problem.layout
    geometric = set(lay.indices("m"))
    bad = [nm for nm in ident.undetermined if lay.names.index(nm) in geometric]
    if not bad:
        return
    std = sc.std
    worst = max(float(std[lay.names.index(nm)]) for nm in bad)
    have = max(sc.samples.distinct, sc.samples.n_bins if sc.samples.distinct == 0 else 0, 1)
    shown = ", ".join(bad[:4]) + (f" (+{len(bad) - 4} more)" if len(bad) > 4 else "")
    if np.isfinite(worst) and worst < 1e3:
        more = math.ceil(have * ((worst / max_std) ** 2 - 1.0))
        hint = (f"about {more} more poses like these would bring the std under "
                f"{max_std * 1000:.0f} mm; poses that change the cable directions more (cableid "
                "plan) need fewer")
    else:
        hint = ("more poses of the same kind do not help: the poses must move in the "
                "directions these parameters change (cableid plan suggests where)")
    raise NotIdentifiableError(
        f"self-calibration from {have} distinct poses leaves {shown} undetermined (std "
        f"{worst * 1000:.3g} mm > {max_std * 1000:.0f} mm); {hint}")


__all__ = ["MIN_DOF", "SelfCalibration", "check_enough", "pose_samples", "poses_needed",
           "require_determined", "self_calibrate", "spread_subset", "unknowns"]
