"""Where to move: a calibration run designed to minimise the predicted parameter std.

:func:`design_run` picks ``count`` rest poses from candidates in the static wrench-feasible
workspace (positive tensions within the bounds hold the platform at rest;
:func:`cableid.model.workspace.feasible_points`): uniform random positions in the anchors'
bounding box that are feasible, and as many points on the boundary of the feasible set
(found by bisection along rays from its centre, pulled 2 % inside), where lengths change most
with the anchors. The selection maximises ``log det`` of the information (D-optimal) or
minimises the sum of the variances relative to those of a random run (A-optimal on relative
stds), both in the gauge-fixed coordinates, at the nominal robot: a greedy start, then a
Fedorov exchange (each chosen pose swapped for the candidate that improves the criterion most,
until no swap does), from the greedy start and from random starts; the best wins.

* **pose-free** (self-calibration): the information of a pose is its Schur complement with the
  pose profiled out, ``M_k = Jt^T Jt - (Jp^T Jt)^T (Jp^T Jp)^-1 (Jp^T Jt)`` (the same reduced
  normal equations the fit uses), in the gauge-fixed coordinates ``Q`` (the null space of the
  gauge constraint of :mod:`cableid.identification.selfcal.gauge`): the covariance of the
  written parameters is ``Q (Q^T A Q)^-1 Q^T``;
* **pose-based** (a camera measures the pose): ``M_k = Jt^T Jt``.

The priors of the nominal file enter as information from the start; so does an existing log's
information (``prior_info``), so the design says what N more poses would add to it. The
predicted std is ``sqrt(diag(C))`` of the gauge-fixed covariance for an encoder noise
``noise`` (white; ``samples_per_pose`` averaged readings divide the variance). The baseline is a
random run of the same length: positions drawn uniformly in the feasible workspace (the
variances averaged over 8 draws). :func:`design_trajectory` joins the designed poses into a
continuous path (a nearest-neighbour tour, minimum-jerk segments at a top speed, every sample
checked feasible) and predicts the std of recording it at a rate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cableid.errors import DesignError
from cableid.identification.selfcal.gauge import (
    anchor_metric,
    basis,
    constrained_covariance,
    find_gauge,
)
from cableid.identification.selfcal.problem import Poses, Problem
from cableid.identification.selfcal.samples import PoseSamples
from cableid.identification.selfcal.solver import prior_terms
from cableid.model.cable_model import cable_model_lengths, length_to_encoder
from cableid.model.robot import Robot

MODES = ("selfcal", "pose")
CRITERIA = ("D", "A")
RANDOM_DRAWS = 8


@dataclass(frozen=True)
class Design:
    """A designed calibration run.

    Attributes
    ----------
    poses : ndarray, shape (K, d)
        Rest positions [m], in visiting order (a nearest-neighbour tour from the centre).
    names : tuple of str
        Parameter names.
    std : ndarray, shape (P,)
        Predicted std of every parameter after the run [m] (0 for known values).
    random_std : ndarray, shape (P,)
        Predicted std of a random run of the same length (positions uniform in the feasible
        workspace; RMS over draws).
    mode, criterion : str
    candidates : int
        Feasible candidate poses the design chose from (boundary ones included).
    noise : float
        Encoder noise [m] assumed.
    before_std : ndarray, shape (P,), or None
        With an existing log: the std it gives alone (inf where it leaves a value open).
    """

    poses: np.ndarray
    names: tuple[str, ...]
    std: np.ndarray
    random_std: np.ndarray
    mode: str
    criterion: str
    candidates: int
    noise: float
    before_std: np.ndarray | None = None

    def gain(self) -> float:
        """Median over the estimated parameters of random std / designed std."""
        ok = self.std > 0
        return float(np.median(self.random_std[ok] / self.std[ok])) if np.any(ok) else 1.0


@dataclass(frozen=True)
class Trajectory:
    """A continuous calibration trajectory through designed poses.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s] from 0.
    p : ndarray, shape (T, d)
        Positions [m] (every one wrench-feasible at rest).
    waypoints : ndarray, shape (K, d)
        The designed poses it visits, in order.
    names : tuple of str
    std : ndarray, shape (P,)
        Predicted std of recording the trajectory at ``rate`` [m].
    rate : float
        Sample rate [Hz].
    """

    t: np.ndarray
    p: np.ndarray
    waypoints: np.ndarray
    names: tuple[str, ...]
    std: np.ndarray
    rate: float


def _samples(robot: Robot, P: np.ndarray) -> PoseSamples:
    L = cable_model_lengths(robot, P)
    pos = length_to_encoder(robot, L)
    B, n = pos.shape
    return PoseSamples(t=np.arange(B, dtype=float), position=pos, tension=None,
                       count=np.ones(B, dtype=np.int64), rest=np.ones(B, dtype=bool),
                       sigma_within=np.zeros(n), n_samples=B, distinct=B, rest_tol=0.0)


def _level(robot: Robot, P: np.ndarray) -> Poses:
    """Positions ``P`` with the platform level (identity orientation for a rigid one)."""
    P = np.array(P, dtype=float)
    if not robot.is_rigid:
        return Poses(P)
    B = P.shape[0]
    if robot.dimension == 2:
        yaw = np.zeros(B)
        return Poses(P, np.broadcast_to(np.eye(2), (B, 2, 2)).copy(), yaw)
    return Poses(P, np.broadcast_to(np.eye(3), (B, 3, 3)).copy())


def pose_information(problem: Problem, P: np.ndarray, noise: float, mode: str,
                     *, chunk: int = 4000) -> np.ndarray:
    """Information of each pose (K, P_free, P_free) at the nominal robot, readings of std
    ``noise`` [m]."""
    robot = problem.robot
    out = np.zeros((P.shape[0], problem.n_free, problem.n_free))
    for s0 in range(0, P.shape[0], chunk):
        sub = P[s0:s0 + chunk]
        s = _samples(robot, sub)
        w = np.full((sub.shape[0], robot.n_cables), 1.0 / noise)
        _, Jp, Jt = problem.evaluate(problem.nominal, s, _level(robot, sub), w, None)
        assert Jt is not None
        M = np.einsum("krp,krq->kpq", Jt, Jt)
        if mode == "selfcal":
            Q = np.einsum("kra,krb->kab", Jp, Jp) + 1e-12 * np.eye(problem.dof)
            b = np.einsum("kra,krp->kap", Jp, Jt)
            M = M - np.einsum("kap,kaq->kpq", b, np.linalg.solve(Q, b))
        out[s0:s0 + chunk] = M
    return out


def _constraint(problem: Problem, mode: str) -> np.ndarray:
    """The gauge constraint ``H`` (P_free, k) of the written parameters (none pose-based)."""
    if mode == "pose":
        return np.zeros((problem.n_free, 0))
    gauge = find_gauge(problem, problem.nominal)
    return anchor_metric(problem)[:, None] * basis(gauge, problem, problem.nominal)


def _gauge_basis(H: np.ndarray) -> np.ndarray:
    """Orthonormal basis (P_free, r) of the gauge-fixed coordinates (null space of ``H^T``)."""
    from scipy import linalg

    return linalg.null_space(H.T) if H.shape[1] else np.eye(H.shape[0])


class _Criterion:
    """D (``-log det A``) or A (``trace(W A^-1)``) on information matrices (r, r), in
    coordinates scaled to unit mean pose information; ``value`` of a stack (K, r, r)."""

    def __init__(self, kind: str, W: np.ndarray | None):
        self.kind = kind
        self.W = W

    def value(self, A: np.ndarray) -> np.ndarray:
        A = np.atleast_3d(A) if A.ndim == 3 else A[None]
        if self.kind == "D":
            sign, ld = np.linalg.slogdet(A)
            return np.where(sign > 0, -ld, np.inf)
        try:
            inv = np.linalg.inv(A)
        except np.linalg.LinAlgError:
            return np.full(A.shape[0], np.inf)
        W = np.eye(A.shape[1]) if self.W is None else self.W
        return np.einsum("ij,kji->k", W, inv)


def _greedy(M: np.ndarray, A0: np.ndarray, count: int, crit: _Criterion) -> list[int]:
    """``count`` poses picked one at a time for the best criterion value."""
    A = A0.copy()
    chosen: list[int] = []
    left = np.ones(M.shape[0], dtype=bool)
    for _ in range(count):
        v = crit.value(A[None] + M)
        v[~left] = np.inf
        if not np.all(np.isfinite(v)) and not np.any(np.isfinite(v)):
            # nothing is yet estimable: take the largest information
            v = -np.trace(M, axis1=1, axis2=2)
            v[~left] = np.inf
        k = int(np.argmin(v))
        chosen.append(k)
        left[k] = False
        A = A + M[k]
    return chosen


def _exchange(M: np.ndarray, A0: np.ndarray, chosen: list[int], crit: _Criterion,
              passes: int = 6) -> tuple[list[int], float]:
    """Fedorov exchange: swap chosen poses for the candidates that improve the criterion,
    until a pass swaps none (or ``passes`` passes)."""
    chosen = list(chosen)
    A = A0 + M[chosen].sum(axis=0)
    best = float(crit.value(A)[0])
    for _ in range(passes):
        swapped = False
        for j in range(len(chosen)):
            A_minus = A - M[chosen[j]]
            v = crit.value(A_minus[None] + M)
            v[chosen] = np.inf
            k = int(np.argmin(v))
            if v[k] < best - 1e-9 * max(abs(best), 1.0):
                A = A_minus + M[k]
                chosen[j] = k
                best = float(v[k])
                swapped = True
        if not swapped:
            break
    return chosen, best


def select(M: np.ndarray, A0: np.ndarray, count: int, criterion: str = "D",
           W: np.ndarray | None = None, *, starts: int = 2, seed: int = 0) -> np.ndarray:
    """Indices of ``count`` of the poses of information ``M`` (K, r, r) that minimise the
    criterion with ``A0`` (r, r) already at hand: a greedy start and ``starts`` random ones,
    each improved by a Fedorov exchange; the best. ``W`` (r, r) weighs the A criterion."""
    d = np.sqrt(np.maximum(np.diag(M.mean(axis=0)), 1e-300))
    Ms = M / np.outer(d, d)
    As = A0 / np.outer(d, d) + 1e-9 * np.eye(A0.shape[0])
    Ws = None if W is None else W / np.outer(d, d)
    crit = _Criterion(criterion, Ws)
    rng = np.random.default_rng(seed)
    best_idx, best = _exchange(Ms, As, _greedy(Ms, As, count, crit), crit)
    for _ in range(starts):
        idx, v = _exchange(Ms, As, list(rng.choice(M.shape[0], count, replace=False)), crit)
        if v < best:
            best_idx, best = idx, v
    return np.array(best_idx)


def greedy(M: np.ndarray, A0: np.ndarray, count: int, criterion: str = "D") -> np.ndarray:
    """Indices of ``count`` poses picked one at a time (no exchange) for the best ``log det``
    (D) or trace of the inverse (A) of the information, starting from ``A0``."""
    d = np.sqrt(np.maximum(np.diag(M.mean(axis=0)), 1e-300))
    return np.array(_greedy(M / np.outer(d, d), A0 / np.outer(d, d)
                            + 1e-9 * np.eye(A0.shape[0]), count, _Criterion(criterion, None)))


def _tour(P: np.ndarray) -> np.ndarray:
    """Visiting order: nearest neighbour from the pose closest to the centroid."""
    left = list(range(P.shape[0]))
    k = int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))
    order = [k]
    left.remove(k)
    while left:
        d = np.linalg.norm(P[left] - P[order[-1]], axis=1)
        k = left[int(np.argmin(d))]
        order.append(k)
        left.remove(k)
    return np.array(order)


def _box(robot: Robot, box: np.ndarray | None) -> np.ndarray:
    if box is not None:
        box = np.asarray(box, dtype=float)
        if box.shape != (2, robot.dimension) or not np.all(box[1] > box[0]):
            raise DesignError(f"the workspace box must be [[lo...], [hi...]] with lo < hi in "
                              f"{robot.dimension} coordinates, got {box.tolist()}")
        return box
    a = robot.anchors
    return np.stack([a.min(axis=0), a.max(axis=0)])


def _feasible(robot: Robot, P: np.ndarray) -> np.ndarray:
    from cableid.model.workspace import feasible_points

    return feasible_points(robot, P)  # a rigid platform's positions, level, as a point mass


def random_poses(robot: Robot, count: int, *, seed: int = 0,
                 box: np.ndarray | None = None) -> np.ndarray:
    """``count`` positions (count, d) uniform in the static wrench-feasible workspace (rejection
    sampling in ``box``, default the anchors' bounding box).

    Raises
    ------
    DesignError
        Fewer than ``count`` feasible positions among ``400 count`` draws.
    """
    box = _box(robot, box)
    rng = np.random.default_rng(seed)
    got: list[np.ndarray] = []
    have, tried = 0, 0
    while have < count and tried < 400 * count:
        n = max(4 * (count - have), 256)
        P = rng.uniform(box[0], box[1], (n, robot.dimension))
        tried += n
        P = P[_feasible(robot, P)]
        got.append(P)
        have += P.shape[0]
    if have < count:
        raise DesignError(f"only {have} wrench-feasible positions among {tried} random ones in "
                          f"{np.round(box, 3).tolist()} for {count} poses (tension bounds too "
                          "tight, or the box outside the workspace?)")
    return np.concatenate(got)[:count]


def boundary_poses(robot: Robot, count: int, inside: np.ndarray, *, seed: int = 0,
                   box: np.ndarray | None = None, margin: float = 0.02) -> np.ndarray:
    """``count`` positions near the boundary of the feasible workspace: along random
    directions from the centre of the feasible points ``inside`` (the one nearest their mean),
    the last feasible point (bisection, 12 halvings) pulled ``margin`` of the ray inside;
    clipped to ``box``."""
    box = _box(robot, box)
    c = inside[int(np.argmin(np.linalg.norm(inside - inside.mean(axis=0), axis=1)))]
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, robot.dimension))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    # ray length to the box
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = np.where(u > 0, (box[1] - c) / u, np.where(u < 0, (box[0] - c) / u, np.inf))
    hi = np.min(t_hi, axis=1)
    lo = np.zeros(count)
    at_box = _feasible(robot, c + hi[:, None] * u)
    lo[at_box] = hi[at_box]
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        ok = _feasible(robot, c + mid[:, None] * u)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    P = c + ((1.0 - margin) * lo)[:, None] * u
    return P[_feasible(robot, P) & (lo > 0)]


def candidate_poses(robot: Robot, count: int, *, seed: int = 0,
                    box: np.ndarray | None = None) -> np.ndarray:
    """``count`` feasible candidate positions: uniform in the workspace, and as many near its
    boundary (:func:`random_poses`, :func:`boundary_poses`)."""
    inner = random_poses(robot, count, seed=seed, box=box)
    return np.concatenate([inner, boundary_poses(robot, count, inner, seed=seed + 1, box=box)])


def _check(mode: str, criterion: str, count: int, noise: float, samples_per_pose: int) -> None:
    if mode not in MODES:
        raise DesignError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if criterion not in CRITERIA:
        raise DesignError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if count < 1:
        raise DesignError(f"the number of poses must be >= 1, got {count}")
    if not noise > 0 or not np.isfinite(noise):
        raise DesignError(f"the encoder noise must be a number > 0 m, got {noise}")
    if samples_per_pose < 1:
        raise DesignError(f"the samples per pose must be >= 1, got {samples_per_pose}")


@dataclass(frozen=True)
class _Setup:
    problem: Problem
    H: np.ndarray
    A_extra: np.ndarray

    def std(self, info: np.ndarray) -> np.ndarray:
        C = constrained_covariance(self.A_extra + info, self.H)
        out = np.zeros(self.problem.layout.size)
        out[self.problem.free] = np.sqrt(np.clip(np.diag(C), 0, None))
        return out


def _setup(robot: Robot, mode: str, prior_info: np.ndarray | None) -> _Setup:
    problem = replace(Problem.of(robot, _samples(robot, robot.anchors.mean(axis=0)[None])),
                      force=False)
    p_info, _, _ = prior_terms(problem, problem.nominal[problem.free])
    if prior_info is not None and prior_info.shape != (problem.n_free, problem.n_free):
        raise DesignError(f"the existing information is {prior_info.shape}, the robot has "
                          f"{problem.n_free} free parameters")
    A_extra = np.diag(p_info) + (0.0 if prior_info is None else prior_info)
    return _Setup(problem, _constraint(problem, mode), A_extra)


def design_run(robot: Robot, count: int, *, mode: str = "selfcal", criterion: str = "D",
               noise: float = 1e-4, samples_per_pose: int = 1, candidates: int = 2000,
               prior_info: np.ndarray | None = None, box: np.ndarray | None = None,
               seed: int = 0, starts: int = 2) -> Design:
    """Design ``count`` rest poses for calibrating ``robot`` (see the module docstring).

    Parameters
    ----------
    robot : Robot
        The nominal robot (geometry, priors, spools, bounds).
    count : int
        Rest poses to design.
    mode : {"selfcal", "pose"}
        Pose-free self-calibration or a pose-based calibration (camera).
    criterion : {"D", "A"}
        D-optimal (log det of the information) or A-optimal (sum of the variances, each over
        that of a random run).
    noise : float
        Encoder noise of one reading [m].
    samples_per_pose : int
        Readings averaged at each pose.
    candidates : int
        Feasible random candidates inside the workspace (as many more on its boundary).
    prior_info : ndarray, shape (P_free, P_free), optional
        Information already at hand (an existing log's), added to the priors'.
    box : ndarray, shape (2, d), optional
        The workspace to draw in (default: the anchors' bounding box).
    seed : int
    starts : int
        Random starts of the exchange besides the greedy one.

    Raises
    ------
    DesignError
        Bad options, or too few feasible candidates.
    """
    _check(mode, criterion, count, noise, samples_per_pose)
    cand = candidate_poses(robot, max(candidates, count), seed=seed, box=box)
    su = _setup(robot, mode, prior_info)
    sigma = noise / np.sqrt(samples_per_pose)
    M = pose_information(su.problem, cand, sigma, mode)
    Q = _gauge_basis(su.H)
    Mq = np.einsum("pa,kpq,qb->kab", Q, M, Q)
    A0 = Q.T @ su.A_extra @ Q
    # the random baseline: uniform in the workspace, variances averaged over draws
    R = random_poses(robot, RANDOM_DRAWS * count, seed=seed + 2, box=box)
    MR = pose_information(su.problem, R, sigma, mode).reshape(RANDOM_DRAWS, count,
                                                              *M.shape[1:]).sum(axis=1)
    random_var = np.mean([su.std(m) ** 2 for m in MR], axis=0)
    W = None
    if criterion == "A":
        # relative variances: each over a random run's (known values weigh nothing)
        rv = random_var[su.problem.free]
        w = np.where(rv > 0, 1.0 / np.where(rv > 0, rv, 1.0), 0.0)
        W = Q.T @ np.diag(w) @ Q
    chosen = select(Mq, A0, count, criterion, W, starts=starts, seed=seed)
    P = cand[chosen]
    before = None
    if prior_info is not None:
        Aq = Q.T @ su.A_extra @ Q
        ev = np.linalg.eigvalsh(0.5 * (Aq + Aq.T))
        if ev[0] > 1e-10 * max(float(ev[-1]), 1e-300):
            before = su.std(np.zeros_like(su.A_extra))
        else:  # the log alone leaves some direction open
            before = np.where(np.isin(np.arange(su.problem.layout.size),
                                      np.flatnonzero(su.problem.free)), np.inf, 0.0)
    return Design(poses=P[_tour(P)], names=su.problem.layout.names,
                  std=su.std(M[chosen].sum(axis=0)), random_std=np.sqrt(random_var),
                  mode=mode, criterion=criterion, candidates=int(cand.shape[0]),
                  noise=float(noise), before_std=before)


def _min_jerk(a: np.ndarray, b: np.ndarray, speed: float, rate: float) -> np.ndarray:
    """Samples (m, d) from ``a`` to ``b`` (``b`` excluded) on a minimum-jerk profile whose top
    speed is ``speed`` (duration ``1.875 |b - a| / speed``)."""
    dist = float(np.linalg.norm(b - a))
    T = max(1.875 * dist / speed, 1.0 / rate)
    s = np.arange(0.0, T, 1.0 / rate) / T
    h = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return a + h[:, None] * (b - a)


def design_trajectory(robot: Robot, design: Design, *, speed: float = 0.1, rate: float = 100.0,
                      dwell: float = 0.0, noise: float | None = None,
                      prior_info: np.ndarray | None = None) -> Trajectory:
    """A continuous trajectory through ``design``'s poses (in its visiting order): minimum-jerk
    segments of top speed ``speed`` [m/s], ``dwell`` [s] at rest at each pose, sampled at
    ``rate`` [Hz]; a segment that leaves the feasible workspace goes through the first pose
    instead (both halves checked). Its predicted std: every sample one reading of ``noise``
    (default the design's) with its pose unknown (pose-free) or measured.

    Raises
    ------
    DesignError
        Bad speed or rate, or a segment that stays infeasible.
    """
    if not (speed > 0 and np.isfinite(speed)):
        raise DesignError(f"the speed must be a number > 0 m/s, got {speed}")
    if not (rate > 0 and np.isfinite(rate)):
        raise DesignError(f"the rate must be a number > 0 Hz, got {rate}")
    if not (dwell >= 0 and np.isfinite(dwell)):
        raise DesignError(f"the dwell must be a number >= 0 s, got {dwell}")
    W = design.poses
    hub = W[0]
    parts: list[np.ndarray] = []
    for k in range(W.shape[0]):
        parts.append(np.repeat(W[k:k + 1], max(int(round(dwell * rate)), 1), axis=0))
        if k + 1 == W.shape[0]:
            break
        seg = _min_jerk(W[k], W[k + 1], speed, rate)
        if not np.all(_feasible(robot, seg[:: max(1, int(rate // 20))])):
            seg = np.concatenate([_min_jerk(W[k], hub, speed, rate),
                                  _min_jerk(hub, W[k + 1], speed, rate)])
            if not np.all(_feasible(robot, seg[:: max(1, int(rate // 20))])):
                raise DesignError(f"no feasible path from pose {k} to pose {k + 1} (straight or "
                                  "through the first pose)")
        parts.append(seg)
    p = np.concatenate(parts)
    su = _setup(robot, design.mode, prior_info)
    sigma = design.noise if noise is None else noise
    info = np.zeros_like(su.A_extra)
    for s in range(0, p.shape[0], 4000):
        info += pose_information(su.problem, p[s:s + 4000], sigma, design.mode).sum(axis=0)
    return Trajectory(t=np.arange(p.shape[0]) / rate, p=p, waypoints=W,
                      names=su.problem.layout.names, std=su.std(info), rate=float(rate))


__all__ = ["CRITERIA", "MODES", "Design", "Trajectory", "boundary_poses", "candidate_poses",
           "design_run", "design_trajectory", "greedy", "pose_information", "random_poses",
           "select"]
