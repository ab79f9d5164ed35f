"""Recursive estimators through the one cable model (#12): rigid platforms, pulleys, elastic
cables.

The kinematic model of :class:`~cableid.identification.rigid.CableModelBlock` (the offline
fit's block) is nonlinear in its parameters (anchors or pulley positions, attachments,
offsets, swivel-axis tilts, compliances, spools). ``rls``, ``gradient`` and ``kalman`` run on
it in their **extended** forms: the run is cut into stretches (doubling from
:data:`FIRST_STRETCH` pose samples, at most :data:`MAX_STRETCH`); the whitened residual rows of
a stretch (one row per cable and pose sample: ``n`` rows per pose at once) are linearised at
the linearisation point ``x`` as ``J theta = J x - r(x)`` and fed to the linear estimator of
:mod:`cableid.estimators` (:class:`~cableid.estimators.RLS`: recursive Gauss-Newton, extended
RLS; :class:`~cableid.estimators.KalmanRW`: the extended Kalman filter on constant parameters,
its measurement update linearised once per stretch; :class:`~cableid.estimators.NormalisedGradient`
on the same rows). In the first pass ``x`` is the current estimate once every parameter in
metres is determined to :data:`RELINEARISE_STD` (before that the nominal file: an estimate
along an undetermined direction is no place to linearise at); in the later passes ``x`` is the
last pass's estimate throughout (a recursive Gauss-Newton step: linearising at the estimate of
the first stretches, from a few seconds of data, left a pulley robot's estimate 4 stds from the
optimum of its data where the rows at the last estimate leave it at 0.1). The per-row work is
the estimators' compiled (numba) or vectorised kernels; the geometry and Jacobian of a stretch
are one vectorised call of the block.

Passes (the UKF of the point-mass plan makes two): the first from the nominal file with the
smoother's noise (camera) for every noise; then the block is refined at its estimate (camera
position, orientation and encoder noise from the residuals, glitches rejected) and the next
pass starts from the last one's estimate with the refined noise, until (from the third) the
Gauss-Newton step from the estimate is below :data:`SETTLED` stds (at most
:data:`MAX_PASSES`): the noise and the estimate converge together. Two passes were not enough:
the encoder noise refined at the first estimate was still 7x (planar rigid) to 20x (pulleys)
the true one (the residuals of the first estimate's error), which made the stds 20 % too large
and, for the pulleys, left the estimate 4 stds from the optimum of its data in the noise of
the next refinement. The planar and spatial rigid runs take three passes, the pulley robot
four. A pass that diverges
(non-finite) is dropped: the last finite estimate stands, and the check of
:func:`cableid.identification.recursive.check_model_estimate` says how far it is.

The nominal file's priors (``[cables.prior]``, held pulley axes, rigid cables' compliance) are
the estimators' starting information: values known exactly are held (the estimators run on
the other parameters; their variance is ``PIN^2``), finite priors enter as pseudo-measurement
rows ``(theta_k - nominal_k) / std_k`` before the data. The estimators run on the parameters
divided by their scales (the RMS of the whitened Jacobian's columns on the first stretch):
a compliance [1/N] and an anchor [m] differ by 10^4 and more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cableid.estimators import RecursiveEstimator, make_estimator
from cableid.identification.data import AlignedData
from cableid.identification.layout import Layout
from cableid.identification.normal_equations import information, information_covariance
from cableid.identification.priors import PIN, PriorBlock, nominal_values, prior_std
from cableid.identification.rigid import CableModelBlock, cable_model_block
from cableid.model.robot import Robot

FIRST_STRETCH = 64
"""Pose samples of the first stretch (the stretches double)."""

MAX_STRETCH = 2048
"""Pose samples of a stretch at most (bounds the memory of its Jacobian: 2048 x n x P)."""

RELINEARISE_STD = 0.01
"""[m] The rows of the next stretch are linearised at the current estimate once every
parameter in metres has a std below this; until then at the pass's start."""

MAX_PASSES = 5
"""Passes over the run at most: the first from the nominal file, each next from the last's
estimate with the noise of its residuals."""

SETTLED = 0.2
"""After the second pass, no further pass once the Gauss-Newton step from the estimate (with
the noise of its residuals) is shorter than this many stds, RMS over the free parameters."""

P0 = 1.0
"""Initial variance of a parameter without a prior [unit^2] (uninformative)."""

SCALED_P0_MAX = 1e8
"""Initial variance of a scaled parameter at most (one row's information is ~1 there: still
uninformative, and the recursions' covariance stays within 16 digits of the data's)."""

GRADIENT_GAIN = 6.0
"""Adaptive gain ``gamma`` of the normalised gradient law (the thesis' 6, as the point-mass
plan); with ``alpha = 1`` on whitened rows."""


def stretches(n: int, first: int = FIRST_STRETCH, cap: int | None = None
              ) -> list[tuple[int, int]]:
    """Stretches ``[start, stop)`` of ``n`` samples, doubling from ``first`` (at most ``cap``
    samples each when given)."""
    out, start, size = [], 0, first
    while start < n:
        out.append((start, min(n, start + size)))
        start = start + size
        size = 2 * size if cap is None else min(2 * size, cap)
    return out


@dataclass
class ModelPass:
    """What one extended pass left.

    Attributes
    ----------
    theta : ndarray, shape (P,)
    cov : ndarray, shape (P, P)
        The estimator's covariance (its ``P_`` times its noise estimate, whitened rows).
    t : ndarray, shape (H,)
    history : ndarray, shape (H, P)
        The estimate after each pose sample used.
    rows : int
        Data rows taken (cables times pose samples).
    passes : int
        Passes over the run that led to it (this one included).
    """

    theta: np.ndarray
    cov: np.ndarray
    t: np.ndarray
    history: np.ndarray
    rows: int
    passes: int = 1


def _estimator(name: str, dt: float) -> RecursiveEstimator:
    if name == "rls":
        return make_estimator("rls", forgetting=1.0, p0=P0)
    if name == "kalman":  # blocks folded into one update (exact for constant parameters)
        return make_estimator("kalman", q=0.0, r=1.0, p0=P0, block=32)
    return make_estimator("gradient", gamma=GRADIENT_GAIN, alpha=1.0, dt=dt, p0=P0)


@dataclass(frozen=True)
class Prior:
    """The nominal file's prior as the estimators' start: ``P0`` (P, P) diagonal, the
    pseudo-measurement rows of the finite priors ``H theta = z``, the mask of the free
    parameters (the others held) and the prior as a block (for the checks)."""

    P0: np.ndarray
    H: np.ndarray
    z: np.ndarray
    free: np.ndarray
    block: PriorBlock | None

    @classmethod
    def of(cls, layout: Layout, robot: Robot) -> Prior:
        nominal = nominal_values(layout, robot)
        std = prior_std(layout, robot)
        held = std <= PIN
        soft = np.isfinite(std) & ~held
        P0diag = np.where(held, PIN**2, P0)
        idx = np.flatnonzero(soft)
        H = np.zeros((idx.size, layout.size))
        H[np.arange(idx.size), idx] = 1.0 / std[idx]
        block = PriorBlock(layout, nominal, std) if np.isfinite(std).any() else None
        return cls(P0=np.diag(P0diag), H=H, z=nominal[idx] / std[idx], free=~held, block=block)


def _determined(cov: np.ndarray, metres: np.ndarray) -> bool:
    var = np.diagonal(cov)[metres]
    return bool(np.all(np.isfinite(var)) and np.sqrt(var.max(initial=0.0)) < RELINEARISE_STD)


def extended_pass(name: str, block: CableModelBlock, inlier: np.ndarray, start: np.ndarray,
                  prior: Prior, dt: float, *, follow: bool = True) -> ModelPass:
    """One pass of estimator ``name`` over the samples ``inlier`` of ``block`` from ``start``
    (see the module docstring). ``follow``: the rows are linearised at the current estimate
    once it is determined (else at ``start`` throughout). ``block.keep`` is left at
    ``inlier``."""
    layout = block.layout
    n = layout.n
    metres = np.asarray(layout.indices("m"), dtype=int)
    index = np.arange(inlier.size)
    parts = [inlier & (index >= lo) & (index < hi)
             for lo, hi in stretches(inlier.size, cap=MAX_STRETCH)]
    parts = [m for m in parts if m.any()]
    P = layout.size
    free = prior.free
    x = np.array(start, dtype=float)
    block.tau = 1.0
    # the estimator runs on the free parameters (the held ones stay at their values), scaled
    scale = (_scale(block, parts[0], x) if parts else np.ones(P))[free]
    est = _estimator(name, dt)
    P0s = prior.P0[np.ix_(free, free)] / np.outer(scale, scale)
    est.reset(x[free] / scale, np.minimum(P0s, SCALED_P0_MAX))
    if prior.H.shape[0]:
        est.fit(prior.H[:, free] * scale, prior.z, every=max(1, prior.H.shape[0]))
    ts, hs, rows = [], [], 0

    def full(theta_free: np.ndarray) -> np.ndarray:
        out = x.copy()
        out[free] = theta_free * scale
        return out

    for mask in parts:
        J, z = _rows(block, mask, x)
        z = z - J[:, ~free] @ x[~free]  # the held parameters' part, at their values
        est.fit(J[:, free] * scale, z, every=n)
        assert est.history_ is not None
        rows += J.shape[0]
        ts.append(block.t[mask][: est.history_.shape[0]])
        h = np.tile(x, (est.history_.shape[0], 1))
        h[:, free] = np.asarray(est.history_) * scale
        hs.append(h)
        if follow and _determined(np.asarray(est.cov_) * np.outer(scale, scale),
                       _positions(metres, free)):
            x = full(np.asarray(est.theta_, dtype=float))
    block.keep = inlier.copy()
    t = np.concatenate(ts) if ts else np.zeros(0)
    hist = np.concatenate(hs) if hs else np.zeros((0, P))
    cov_f = np.asarray(est.cov_, dtype=float)
    if not np.all(np.isfinite(cov_f)):  # no noise estimate (too few rows): the filter's own
        cov_f = np.asarray(est.P_, dtype=float)
    cov = np.diag(np.where(free, 0.0, PIN**2))
    cov[np.ix_(free, free)] = 0.5 * (cov_f + cov_f.T) * np.outer(scale, scale)
    return ModelPass(theta=full(np.asarray(est.theta_, dtype=float)), cov=cov, t=t,
                     history=hist, rows=rows)


def _positions(metres: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Positions among the free parameters of the free parameters in metres."""
    where = np.cumsum(free) - 1
    return where[metres[free[metres]]]


def _rows(block: CableModelBlock, mask: np.ndarray, x: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The whitened rows of the samples ``mask`` linearised at ``x``: ``J`` (M, P) and
    ``z = J x - r(x)`` (M,); rows the geometry cannot evaluate (a pose inside a pulley) out."""
    block.keep = mask
    block.set_whitening(x)
    J = block.jacobian(x)
    z = J @ x - block.residual(x)
    ok = np.all(np.isfinite(J), axis=1) & np.isfinite(z)
    return (J, z) if ok.all() else (J[ok], z[ok])


def _scale(block: CableModelBlock, mask: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Parameter scales (P,): ``1 / RMS`` of the whitened Jacobian's columns on the first
    stretch (1 for columns it leaves zero). The estimators run on ``theta / scale``: the
    columns differ by 10^4 (a compliance [1/N] against an anchor [m]), beyond what their
    recursions keep accurate."""
    J, _ = _rows(block, mask, x)
    c = np.sqrt(np.mean(J * J, axis=0)) if J.shape[0] else np.zeros(J.shape[1])
    return np.where(c > 0, 1.0 / np.where(c > 0, c, 1.0), 1.0)


def fit_model_recursive(name: str, layout: Layout, data: AlignedData, robot: Robot
                        ) -> tuple[ModelPass, CableModelBlock, Prior, bool]:
    """The extended passes of ``name`` (``rls``, ``gradient``, ``kalman``) on the aligned run
    ``data`` of ``robot`` (the nominal one). Returns the last pass, the block (``keep`` its
    inliers), the prior and whether the block is refined at the last pass's estimate (the
    passes settled; else its noise is the one the last pass ran with)."""
    block = cable_model_block(data, robot, layout)
    # the block's samples (encoder lengths at the pose stamps): the smoother's glitches out
    at = np.clip(np.searchsorted(data.t, block.t), 0, data.t.size - 1)
    inlier = ~data.smooth.outlier[at]
    prior = Prior.of(layout, robot)
    dt = float(np.median(np.diff(data.t))) if data.t.size > 1 else 1.0
    start = nominal_values(layout, robot)
    res = extended_pass(name, block, inlier, start, prior, dt)
    if not _finite(res):  # diverged: the nominal file stands (the check says how far off)
        res = ModelPass(theta=start, cov=np.diag(np.diagonal(prior.P0)), t=res.t[:0],
                        history=res.history[:0], rows=0)
    n_free = int(prior.free.sum())
    for k in range(2, MAX_PASSES + 1):
        theta = res.theta
        block.keep = inlier.copy()
        block.tau = 1.0
        block.set_whitening(theta)
        block.refine(theta)  # noise from the residuals, glitches the camera smoother let pass
        inlier = inlier & block.keep
        block.keep = inlier.copy()
        tau, block.tau = block.tau, 1.0
        if k > 2 and step_length(block, prior.block, theta) <= SETTLED**2 * n_free:
            # at the optimum of its data, with the noise of its residuals: the block stays
            # refined at the estimate (its autocorrelation time back)
            block.tau = tau
            block.set_whitening(theta)
            return res, block, prior, True
        nxt = extended_pass(name, block, inlier, theta, prior, dt, follow=False)
        if not _finite(nxt):
            break
        nxt.passes = k
        res = nxt
    block.keep = inlier.copy()
    return res, block, prior, False


def step_length(block: CableModelBlock, prior: PriorBlock | None, theta: np.ndarray) -> float:
    """``|J s|^2`` of the Gauss-Newton step ``s`` of the block (its current noise and samples)
    and the prior rows from ``theta``: the squared distance to the optimum of the data in its
    information (inf for rows that are not finite)."""
    parts: list[CableModelBlock | PriorBlock] = [block] if prior is None else [block, prior]
    block.set_whitening(theta)
    A, g, _ = information(parts, theta)  # the block's chunk by chunk: no whole Jacobian
    return solve_step(A, g)[1]


def solve_step(A: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, float]:
    """The Gauss-Newton step ``s`` of the normal equations ``A s = -g`` (the information
    scaled to a unit diagonal, pseudo-inverse: a direction the rows do not determine gets no
    step) and ``s^T A s``; a zero step and inf where ``A`` or ``g`` is not finite."""
    if not (np.isfinite(A).all() and np.isfinite(g).all()):
        return np.zeros(g.shape[0]), float("inf")
    step = -information_covariance(A, rcond=1e-12) @ g
    return step, float(step @ A @ step)


def _finite(res: ModelPass) -> bool:
    return bool(np.all(np.isfinite(res.theta)) and np.all(np.isfinite(res.cov)))


__all__ = ["FIRST_STRETCH", "MAX_STRETCH", "ModelPass", "Prior", "extended_pass",
           "fit_model_recursive", "solve_step", "step_length", "stretches"]
