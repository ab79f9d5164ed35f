"""Where to move: a calibration run designed to minimise the predicted parameter std.

:func:`design_run` picks ``count`` rest poses from candidates inside the static wrench-feasible
workspace (positive tensions within the bounds; :func:`cableid.model.workspace.feasible_points`)
by greedy D- or A-optimal selection on the information matrix, at the nominal robot:

* **pose-free** (self-calibration): the information of a pose is its Schur complement with the
  pose profiled out, ``M_k = Jt^T Jt - (Jp^T Jt)^T (Jp^T Jp)^-1 (Jp^T Jt)`` (the same reduced
  normal equations the fit uses), in the gauge-fixed coordinates (the gauge constraint of
  :mod:`cableid.identification.selfcal.gauge`);
* **pose-based** (a camera measures the pose): ``M_k = Jt^T Jt``.

The priors of the nominal file enter as information from the start; so does an existing log's
information (``prior_info``), so the design says what N more poses would add to it. The
predicted std is ``sqrt(diag(C))`` of the gauge-fixed covariance for an encoder noise
``noise`` (white, one sample per pose; ``samples_per_pose`` averaged readings divide the
variance). A random selection of the same size from the same candidates is the baseline.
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
from cableid.identification.selfcal.problem import Problem
from cableid.identification.selfcal.samples import PoseSamples
from cableid.identification.selfcal.solver import Weights, prior_terms
from cableid.model.cable_model import cable_model_lengths, length_to_encoder
from cableid.model.robot import Robot

MODES = ("selfcal", "pose")
CRITERIA = ("D", "A")


@dataclass(frozen=True)
class Design:
    """A designed calibration run.

    Attributes
    ----------
    poses : ndarray, shape (K, d)
        Rest positions [m], in visiting order (a nearest-neighbour tour from the first).
    names : tuple of str
        Parameter names.
    std : ndarray, shape (P,)
        Predicted std of every parameter after the run [m] (0 for known values).
    random_std : ndarray, shape (P,)
        Predicted std of a random run of the same length (same candidates).
    mode, criterion : str
    candidates : int
        Feasible candidate poses the design chose from.
    noise : float
        Encoder noise [m] assumed.
    """

    poses: np.ndarray
    names: tuple[str, ...]
    std: np.ndarray
    random_std: np.ndarray
    mode: str
    criterion: str
    candidates: int
    noise: float

    def gain(self) -> float:
        """Median over the estimated parameters of random std / designed std."""
        ok = self.std > 0
        return float(np.median(self.random_std[ok] / self.std[ok])) if np.any(ok) else 1.0


def _samples(robot: Robot, P: np.ndarray) -> PoseSamples:
    L = cable_model_lengths(robot, P)
    pos = length_to_encoder(robot, L)
    B, n = pos.shape
    return PoseSamples(t=np.arange(B, dtype=float), position=pos, tension=None,
                       count=np.ones(B, dtype=np.int64), rest=np.ones(B, dtype=bool),
                       sigma_within=np.zeros(n), n_samples=B, distinct=B, rest_tol=0.0)


def pose_information(problem: Problem, P: np.ndarray, noise: float, mode: str) -> np.ndarray:
    """Information of each pose (K, P_free, P_free) at the nominal robot."""
    robot = problem.robot
    s = _samples(robot, P)
    from cableid.identification.selfcal.problem import Poses

    poses = Poses(np.array(P, dtype=float))
    w = Weights(np.full((P.shape[0], robot.n_cables), 1.0 / noise))
    r, Jp, Jt = problem.evaluate(problem.nominal, s, poses, w.length, None)
    assert Jt is not None
    M = np.einsum("krp,krq->kpq", Jt, Jt)
    if mode == "pose":
        return M
    Q = np.einsum("kra,krb->kab", Jp, Jp) + 1e-12 * np.eye(problem.dof)
    b = np.einsum("kra,krp->kap", Jp, Jt)
    X = np.linalg.solve(Q, b)
    return M - np.einsum("kap,kaq->kpq", b, X)


def _gauge_basis(problem: Problem, mode: str) -> np.ndarray:
    """Basis (P_free, r) of the gauge-fixed coordinates."""
    from scipy import linalg

    if mode == "pose":
        return np.eye(problem.n_free)
    gauge = find_gauge(problem, problem.nominal)
    U = basis(gauge, problem, problem.nominal)
    H = anchor_metric(problem)[:, None] * U
    return linalg.null_space(H.T) if H.shape[1] else np.eye(problem.n_free)


def greedy(M: np.ndarray, A0: np.ndarray, count: int, criterion: str = "D") -> np.ndarray:
    """Indices of ``count`` poses picked one at a time for the largest gain of
    ``log det(A)`` (D) or the largest drop of ``trace(A^-1)`` (A), starting from ``A0``."""
    from scipy.linalg import solve_triangular

    d = np.sqrt(np.maximum(np.diag(M.mean(axis=0)), 1e-300))
    M = M / np.outer(d, d)
    A = A0 / np.outer(d, d) + 1e-9 * np.eye(A0.shape[0])
    chosen: list[int] = []
    left = np.ones(M.shape[0], dtype=bool)
    eye = np.eye(A.shape[0])
    for _ in range(count):
        if criterion == "D":
            # log det(A + M_k) - log det(A) = log det(I + L^-1 M_k L^-T), A = L L^T
            L = np.linalg.cholesky(A)
            X = solve_triangular(L, M.reshape(-1, M.shape[2]).T.reshape(A.shape[0], -1),
                                 lower=True)
            S = solve_triangular(L, np.moveaxis(X.reshape(A.shape[0], M.shape[0], -1), 1, 0)
                                 .transpose(0, 2, 1).reshape(-1, A.shape[0]).T, lower=True)
            S = S.T.reshape(M.shape)
            gain = np.linalg.slogdet(eye[None] + S)[1]
        else:
            # trace(A^-1) - trace((A + M_k)^-1)
            gain = np.trace(np.linalg.inv(A)) - np.trace(np.linalg.inv(A[None] + M), axis1=1,
                                                         axis2=2)
        gain[~left] = -np.inf
        k = int(np.argmax(gain))
        chosen.append(k)
        left[k] = False
        A = A + M[k]
    return np.array(chosen)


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


def candidate_poses(robot: Robot, count: int, *, seed: int = 0, shrink: float = 0.8,
                    box: np.ndarray | None = None) -> np.ndarray:
    """Up to ``count`` random positions (M, d) in the static wrench-feasible workspace: drawn
    in ``box`` (2, d) (default: the anchors' bounding box shrunk by ``shrink`` about its
    centre), kept where tensions within the bounds hold the platform at rest (point mass;
    a rigid platform's candidates are not checked)."""
    from cableid.model.workspace import feasible_points

    a = robot.anchors
    if box is None:
        lo, hi = a.min(axis=0), a.max(axis=0)
        c = 0.5 * (lo + hi)
        box = np.stack([c + shrink * (lo - c), c + shrink * (hi - c)])
    rng = np.random.default_rng(seed)
    P = rng.uniform(box[0], box[1], (4 * count, robot.dimension))
    if not robot.is_rigid:
        P = P[feasible_points(robot, P)]
    if P.shape[0] == 0:
        raise DesignError(f"no wrench-feasible pose among {4 * count} random positions in "
                          f"{np.round(box, 3).tolist()} (tension bounds too tight?)")
    return P[:count]


def design_run(robot: Robot, count: int, *, mode: str = "selfcal", criterion: str = "D",
               noise: float = 1e-4, samples_per_pose: int = 1, candidates: int = 2000,
               prior_info: np.ndarray | None = None, box: np.ndarray | None = None,
               seed: int = 0) -> Design:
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
        D-optimal (log det of the information) or A-optimal (sum of variances).
    noise : float
        Encoder noise of one reading [m].
    samples_per_pose : int
        Readings averaged at each pose.
    candidates : int
        Feasible random candidates to choose from.
    prior_info : ndarray, shape (P_free, P_free), optional
        Information already at hand (an existing log's), added to the priors'.
    box : ndarray, shape (2, d), optional
        Where to draw candidates (default: 80 % of the anchors' bounding box).
    seed : int

    Raises
    ------
    DesignError
        Bad options, or no feasible candidate.
    """
    if mode not in MODES:
        raise DesignError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if criterion not in CRITERIA:
        raise DesignError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if count < 1:
        raise DesignError(f"the number of poses must be >= 1, got {count}")
    if not noise > 0:
        raise DesignError(f"the encoder noise must be > 0 m, got {noise}")
    cand = candidate_poses(robot, max(candidates, count), seed=seed, box=box)
    if cand.shape[0] < count:
        raise DesignError(f"only {cand.shape[0]} wrench-feasible candidate poses for {count} "
                          "poses; ask for fewer poses or more candidates")
    s = _samples(robot, cand[:1])
    problem = replace(Problem.of(robot, s), force=False)
    M = pose_information(problem, cand, noise / np.sqrt(samples_per_pose), mode)
    Q = _gauge_basis(problem, mode)
    p_info, _, _ = prior_terms(problem, problem.nominal[problem.free])
    A_extra = np.diag(p_info) + (0.0 if prior_info is None else prior_info)
    Mq = np.einsum("pa,kpq,qb->kab", Q, M, Q)
    A0 = Q.T @ A_extra @ Q
    chosen = greedy(Mq, A0, count, criterion)
    rng = np.random.default_rng(seed + 1)
    random = rng.choice(cand.shape[0], count, replace=False)

    def std(index: np.ndarray) -> np.ndarray:
        A = A_extra + M[index].sum(axis=0)
        H = np.zeros((problem.n_free, 0))
        if mode == "selfcal":
            gauge = find_gauge(problem, problem.nominal)
            H = anchor_metric(problem)[:, None] * basis(gauge, problem, problem.nominal)
        C = constrained_covariance(A, H)
        out = np.zeros(problem.layout.size)
        out[problem.free] = np.sqrt(np.clip(np.diag(C), 0, None))
        return out

    P = cand[chosen]
    return Design(poses=P[_tour(P)], names=problem.layout.names, std=std(chosen),
                  random_std=std(random), mode=mode, criterion=criterion,
                  candidates=int(cand.shape[0]), noise=float(noise))


__all__ = ["CRITERIA", "MODES", "Design", "candidate_poses", "design_run", "greedy",
           "pose_information"]
