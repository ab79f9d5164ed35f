"""The executor of a recursive :class:`~cableid.identification.plan.FitPlan`: one of the
estimators of :mod:`cableid.estimators` run over the whole run.

* ``blocks == ("kinematic",)`` (the run has encoder lengths): ``rls``, ``gradient``,
  ``kalman`` per cable on the kinematic model ``e_i = |p - a_i| - o_i`` linearised at the
  current estimate (an extended estimator: the rows of each stretch of the run are built at
  the estimate the stretches before left, the stretches doubling in length from
  :data:`RELINEARISE_FIRST` samples; unknowns ``[a_i, o_i]``, noise ``u . dp + de``, the same
  for every sample). The squared model ``|p|^2 - e^2 = [2p, 2e, 1] x`` used before has the
  noisy camera position in its regressor and in its measurement: their correlation
  (``4 sigma_p^2 (p - a)``) biased the anchors along the cables by 30-45 mm on the bundled
  lab log, 10 of its stds (issue 15);
  ``ukf``: :class:`~cableid.estimators.KinematicUKF` on decimated camera samples, two passes
  (the second from the first's estimate);
* ``blocks == ("force",)`` (tensions only): the normalised force balance
  (:func:`cableid.model.parametric.force_balance_regressor`), one estimator sharing ``phi``
  across the d coordinates (the thesis' arrangement), cable lengths from the current anchors.

* a robot the point-mass models would get wrong (rigid platform, pulleys, elastic cables;
  :func:`~cableid.identification.rigid.needs_cable_model`): ``rls``, ``gradient``, ``kalman``
  in their extended forms on the offline fit's
  :class:`~cableid.identification.rigid.CableModelBlock`
  (:mod:`cableid.identification.recursive_model`), checked by :func:`check_model_estimate`.

Camera glitches flagged by the smoother are left out (these estimators have no robust loss).

**Checked at the end**, whatever the estimator: the residual block of the measurement model
(:class:`~cableid.identification.blocks.KinematicBlock` or
:class:`~cableid.identification.blocks.ForceBlock`, as the offline fit uses) is evaluated at
the final estimate for the residual RMS, the samples used and the noise. The estimate's
covariance grows by the autocorrelation time of the residuals (the estimators take the samples
as independent). One Gauss-Newton step from the estimate measures how far it is from the
optimum of its own data, in its stds (for the per-cable estimators on their own noise model,
:func:`_cable_check`; for the UKF and the force balance on the block, :func:`check_estimate`;
the per-cable model leaves out that the camera noise is common to all cables, so it is
several times less precise than the offline fit, and honest about it): beyond
:data:`NOT_CONVERGED_STDS` (RMS over the parameters) the estimate is reported as not converged
(``success = false`` and a message), and the step itself is added to the covariance (a known
distance from the optimum is part of the estimate's error).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cableid.estimators import KinematicUKF, RecursiveEstimator, make_estimator
from cableid.identification.blocks import Block, ForceBlock, KinematicBlock, score_inflation
from cableid.identification.data import AlignedData
from cableid.identification.history import History
from cableid.identification.layout import Layout
from cableid.identification.models import autocorrelation_time
from cableid.identification.normal_equations import information
from cableid.identification.plan import FitPlan
from cableid.identification.priors import PriorBlock
from cableid.identification.recursive_model import fit_model_recursive, solve_step
from cableid.identification.result import Estimate
from cableid.identification.rigid import needs_cable_model
from cableid.model.kinematics import unit_vectors_and_lengths
from cableid.model.parametric import force_balance_regressor, squared_length_regressor
from cableid.model.robot import Robot

UKF_MAX_STEPS = 1000
"""The UKF runs on at most this many (evenly decimated) camera samples."""

UKF_ENCODER_RATIO = 1 / 20
"""The UKF's encoder noise, as a fraction of the camera noise."""

HISTORY_POINTS = 200
"""Rows kept in the estimate history of a recursive run."""

RELINEARISE_FIRST = 64
"""Samples of the first stretch linearised at the nominal estimate (the stretches double)."""

RELINEARISE_STD = 0.01
"""[m] The rows of the next stretch are linearised at the current estimate once its largest
std is below this (a linearisation error of ~ std^2 / length, 0.05 mm at 2 m); until then at
the start."""

MIN_COMPLIANCE = 1e-12
"""[1/N] A recursive estimate's compliance is kept above this (EA below 1e12 N): a far,
not-converged estimate may end below 0."""

NOT_CONVERGED_STDS = 3.0
"""A recursive estimate whose Gauss-Newton step to the optimum of its data is longer than this
many of the data's stds (RMS over the parameters) is reported as not converged."""


def _hyperparameters(estimator: str, dt: float, noise_var: float) -> dict[str, Any]:
    """Hyperparameters of the linear estimators as ``identify`` runs them."""
    if estimator == "rls":
        return {"forgetting": 1.0, "p0": 1e6}
    if estimator == "gradient":
        return {"gamma": 6.0, "alpha": 1.0, "dt": dt}
    # kalman: blocks that divide the stretches (RELINEARISE_FIRST * 2^k)
    return {"q": 0.0, "r": max(noise_var, 1e-18), "p0": 1e6, "block": 32}


def _linear(estimator: str, dt: float, noise_var: float) -> RecursiveEstimator:
    return make_estimator(estimator, **_hyperparameters(estimator, dt, noise_var))


def _thin(t: np.ndarray, hist: np.ndarray, layout: Layout) -> History:
    k = np.unique(np.linspace(0, t.shape[0] - 1, min(HISTORY_POINTS, t.shape[0])).astype(int))
    return History(t=t[k], theta=hist[k], std=np.full(hist[k].shape, np.nan),
                   names=layout.names, units=layout.units)


def fit_recursive(plan: FitPlan, data: AlignedData, robot: Robot) -> Estimate:
    """Carry out a recursive plan on the aligned run ``data`` of ``robot`` (the nominal one).

    Returns
    -------
    Estimate
        Estimate, covariance (the estimator's own, scaled by its noise estimate, grown by the
        residuals' autocorrelation time and the distance to the optimum of its data, see
        :func:`check_estimate`; the information is its pseudo-inverse), the residual block at
        the estimate (residual RMS, samples, noise of the ``[identification]`` table), the
        convergence verdict and the estimate history (thinned to :data:`HISTORY_POINTS`
        rows).
    """
    if needs_cable_model(robot):  # rigid platform, pulleys, elastic cables (#12)
        return _model(plan, data, robot)
    block: Block
    if plan.blocks == ("kinematic",):
        if plan.estimator == "ukf":
            theta, cov, t, hist, block = _ukf(plan, data, robot)
            cov, m2 = check_estimate(block, theta, cov)
        else:
            theta, cov, t, hist, m2 = _linearised_lengths(plan, data, robot)
            block = _kinematic_block(plan.layout, data, UKF_ENCODER_RATIO)
            block.set_whitening(theta)
            block.refine(theta)
    else:
        theta, cov, t, hist = _force_balance(plan, data, robot)
        block = _force_block(plan.layout, data, robot)
        cov, m2 = check_estimate(block, theta, cov)
    converged, message = verdict(m2, theta.shape[0], plan.estimator)
    return Estimate(theta=theta, cov=cov, info=np.linalg.pinv(cov, hermitian=True),
                    layout=plan.layout, estimator=plan.estimator, blocks=(block,),
                    history=_thin(t, hist, plan.layout), converged=converged,
                    message=message)


def _model(plan: FitPlan, data: AlignedData, robot: Robot) -> Estimate:
    """A recursive plan through the one cable model: the extended estimator's two passes
    (:func:`~cableid.identification.recursive_model.fit_model_recursive`), then the check of
    :func:`check_model_estimate` on the block and the nominal file's prior."""
    res, block, prior, settled = fit_model_recursive(plan.estimator, plan.layout, data, robot)
    theta = res.theta
    if "compliance" in plan.layout and np.any(theta[plan.layout.slice("compliance")]
                                              < MIN_COMPLIANCE):
        # a stiffness stays positive (a far estimate may not)
        sl = plan.layout.slice("compliance")
        theta = theta.copy()
        theta[sl] = np.maximum(theta[sl], MIN_COMPLIANCE)
        settled = False
    cov, info, m2 = check_model_estimate(block, prior.block, theta, res.cov,
                                         refined=settled)
    block.set_whitening(theta)
    converged, message = verdict(m2, int(prior.free.sum()), plan.estimator)
    blocks: tuple[Block, ...] = (block,) if prior.block is None else (
        block, prior.block)  # type: ignore[assignment]  # a Block too (as offline)
    notes = (f"{plan.estimator} in its extended form through the cable model (rows linearised "
             f"at the estimate, stretch by stretch; {res.passes} passes over the run)",)
    return Estimate(theta=theta, cov=cov, info=info, layout=plan.layout,
                    estimator=plan.estimator, blocks=blocks,
                    history=_thin(res.t, res.history, plan.layout), converged=converged,
                    message=message, notes=notes)


def check_model_estimate(block: KinematicBlock, prior: PriorBlock | None, theta: np.ndarray,
                         cov: np.ndarray, *, refined: bool = False
                         ) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`check_estimate` for the cable-model block with the nominal file's prior rows
    (values it holds stay held): the Gauss-Newton step ``s`` of both from ``theta`` with the
    noise the last pass ran with (``refined``: the block is refined at ``theta`` already, the
    passes having settled) and white residuals, then the block refined at ``theta`` (noise,
    outliers, autocorrelation time ``tau``) and ``cov tau + s s^T``. (Dividing the step's
    information by the ``tau`` of the residuals at a far estimate would hide the distance:
    they are as autocorrelated as the error they carry.)

    Returns the covariance, the information at ``theta`` after the refinement (the block's
    ``J^T J / tau`` plus the prior's: the identifiability diagnostics read it, as the offline
    fit's) and ``|J s|^2``.
    """
    if not refined:
        block.set_whitening(theta)
    tau, block.tau = block.tau, 1.0
    # the normal equations chunk by chunk (the cable-model block never forms its Jacobian)
    Ab, gb, _ = information([block], theta)
    Ap, gp = (0.0, 0.0) if prior is None else information([prior], theta)[:2]
    finite = bool(np.isfinite(Ab).all() and np.isfinite(gb).all())
    if not finite:
        Ab = np.zeros((theta.size, theta.size))
    step, m2 = solve_step(Ab + Ap, gb + gp) if finite else (np.zeros(theta.size),
                                                            float("inf"))
    block.tau = tau
    if not refined:
        block.refine(theta)  # noise, outliers and autocorrelation at the estimate
        tau, block.tau = block.tau, 1.0
        Ab = information([block], theta)[0]
        block.tau = tau
    tau = max(float(block.tau), 1.0)
    cov = np.asarray(cov) * tau + np.outer(step, step)
    return cov, Ab / tau + Ap, m2


def verdict(m2: float, n_params: int, estimator: str) -> tuple[bool, str]:
    """Converged unless the Gauss-Newton step from the estimate is, RMS over the ``n_params``
    parameters, beyond :data:`NOT_CONVERGED_STDS` stds (``m2``: the step's squared length in
    the information of the data). Returns the verdict and the message (empty if converged)."""
    if np.isfinite(m2) and m2 <= NOT_CONVERGED_STDS**2 * n_params:
        return True, ""
    far = "" if not np.isfinite(m2) else f"{np.sqrt(m2 / n_params):.3g} stds (RMS) "
    return False, (f"not converged: the {estimator} estimate is {far or 'far '}from the "
                   "optimum of its data; use the offline fit (--method auto) or a longer run")


def _step(J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
    """Gauss-Newton step ``s`` of whitened rows ``J`` (M, P), residuals ``r`` (M,) and its
    squared length in their information, ``|J s|^2`` (inf for non-finite rows)."""
    if not (np.isfinite(J).all() and np.isfinite(r).all()):
        return np.zeros(J.shape[1]), float("inf")
    s = np.linalg.lstsq(J, -r, rcond=None)[0]
    return s, float(np.sum((J @ s) ** 2))


def check_estimate(block: Block, theta: np.ndarray, cov: np.ndarray
                   ) -> tuple[np.ndarray, float]:
    """The covariance of a recursive estimate made honest against the residual ``block``.

    The Gauss-Newton step ``s`` of the block from ``theta`` is taken with the noise the block
    was made with (for the kinematic block the UKF's own noise model: noise estimated at a
    wrong estimate would make its residuals look like noise); then ``block`` is refined at
    ``theta`` (noise, outliers, autocorrelation time ``tau``) and ``cov`` grows by ``tau``,
    the step added: ``cov tau + s s^T`` (a known distance from the optimum is part of the
    error). The force block has no noise of its own: its noise comes from the residuals at
    ``theta``.

    Returns
    -------
    cov : ndarray, shape (P, P)
    m2 : float
        ``|J s|^2``, the step's squared length in the block's information (for
        :func:`verdict`).
    """
    block.set_whitening(theta)  # the noise the block was made with (kinematic: the filter's)
    step, m2 = _step(block.jacobian(theta), block.residual(theta))
    block.refine(theta)  # noise, outliers and autocorrelation at the estimate
    return np.asarray(cov) * max(float(block.tau), 1.0) + np.outer(step, step), m2


def _cable_check(p: np.ndarray, e: np.ndarray, x: np.ndarray, cov: np.ndarray, nv: float
                 ) -> tuple[np.ndarray, float]:
    """:func:`check_estimate` for one cable's estimator: its own noise model (the rows of
    :func:`linearised_rows` at ``x``, noise variance ``nv``, white); the residuals'
    autocorrelation time and the batch-means score inflation grow ``cov``."""
    H, z = linearised_rows(p, e, x)
    sigma = np.sqrt(nv)
    J, r = H / sigma, (H @ x - z) / sigma
    tau = max(autocorrelation_time(r[:, None]), score_inflation(J, r, r.shape[0]), 1.0)
    step, m2 = _step(J, r)
    return cov * tau + np.outer(step, step), m2


def _kinematic_block(layout: Layout, data: AlignedData, ratio: float,
                     sigma_p: float | None = None) -> KinematicBlock:
    """The kinematic block of ``data``: camera noise ``sigma_p`` (default the smoother's),
    encoder noise ``ratio`` of it (refined at the estimate later)."""
    assert data.encoder is not None  # the plan has lengths
    ok = data.encoder_ok & ~data.smooth.outlier
    sp = max(float(data.smooth.noise if sigma_p is None else sigma_p), 1e-7)
    return KinematicBlock(data.pose[ok], data.encoder[ok], layout, sp, sp * ratio, t=data.t[ok],
                          motion=(data.smooth.v[ok], data.smooth.a[ok]))


def _force_block(layout: Layout, data: AlignedData, robot: Robot) -> ForceBlock:
    assert data.tension is not None  # the plan has tensions
    ok = ~data.smooth.outlier & data.force_ok
    return ForceBlock(data.smooth.p[ok], data.smooth.a[ok], data.tension[ok], robot.mass,
                      robot.gravity, layout, t=data.t[ok])


Fit = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _length_samples(data: AlignedData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    assert data.encoder is not None  # the plan has lengths
    ok = ~data.smooth.outlier & data.encoder_ok
    return data.t[ok], data.pose[ok], data.encoder[ok]


def _ukf(plan: FitPlan, data: AlignedData, robot: Robot
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, KinematicBlock]:
    """The UKF's two passes; the second with the camera and encoder noise of the kinematic
    block at the first's estimate. Returns the fit and that block (its noise the filter's)."""
    t, p, e = _length_samples(data)
    step = max(1, int(np.ceil(t.shape[0] / UKF_MAX_STEPS)))
    t, p, e = t[::step], p[::step], e[::step]
    sp = max(data.smooth.noise, 1e-6)
    ukf = KinematicUKF(robot.n_cables, robot.dimension, sigma_p=sp, sigma_e=sp * UKF_ENCODER_RATIO,
                       p0=0.25)
    ukf.reset(plan.layout.pack(anchors=robot.anchors, offsets=robot.length_offsets))
    ukf.fit(p, e)
    # a second pass from the first pass's estimate: with encoders this precise, the first
    # updates linearise far from the truth and leave the filter overconfident; its noise is
    # the residuals' at the first estimate (the assumed sp / 20 made the stds 2-3x too large)
    block = _kinematic_block(plan.layout, data, UKF_ENCODER_RATIO)
    theta1 = np.asarray(ukf.theta_)
    block.set_whitening(theta1)
    block.refine(theta1)
    sp2, se2 = max(block.sigma_p, 1e-7), max(block.sigma_e, 1e-8)
    if not (np.isfinite(sp2) and np.isfinite(se2)):
        sp2, se2 = sp, sp * UKF_ENCODER_RATIO
    ukf = KinematicUKF(robot.n_cables, robot.dimension, sigma_p=sp2, sigma_e=se2, p0=0.01)
    ukf.reset(theta1, 0.01)
    ukf.fit(p, e)
    assert ukf.history_ is not None
    return ukf.theta_, ukf.cov_, t, ukf.history_, _kinematic_block(plan.layout, data,
                                                                    se2 / sp2, sp2)


def _stretches(n: int) -> list[tuple[int, int]]:
    """Stretches ``[start, stop)`` of ``n`` samples, doubling from :data:`RELINEARISE_FIRST`."""
    out, start, size = [], 0, RELINEARISE_FIRST
    while start < n:
        out.append((start, min(n, start + size)))
        start, size = start + size, 2 * size
    return out


def linearised_rows(p: np.ndarray, e: np.ndarray, x: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``e = |p - a| - o`` linearised at ``x = [a (d), o]``: ``H x' = z`` with
    ``H = [-u, -1]``, ``z = e - |p - a| - u . a`` (``u = (p - a) / |p - a|``), for samples
    ``p`` (N, d), ``e`` (N,). Returns ``H`` (N, d + 1) and ``z`` (N,)."""
    d = p.shape[1]
    diff = p - x[:d]
    length = np.linalg.norm(diff, axis=1)
    u = diff / np.maximum(length, 1e-12)[:, None]
    H = np.concatenate([-u, -np.ones((p.shape[0], 1))], axis=1)
    return H, e - length - u @ x[:d]


def _squared_start(estimator: str, dt: float, p: np.ndarray, e: np.ndarray,
                   x0: np.ndarray, nv: float) -> np.ndarray:
    """First pass of cable ``i``: ``estimator`` on the squared model ``|p|^2 - e^2 =
    [2 p, 2 e, 1] [a, o, o^2 - |a|^2]`` (linear in its unknowns, so no linearisation point:
    it gets from a far nominal file to within its bias, tens of mm). Returns ``[a, o]``."""
    d = p.shape[1]
    H, y = squared_length_regressor(e, p)
    o0 = float(x0[d])
    lin = _linear(estimator, dt, nv * (2 * float(np.mean(e + o0))) ** 2)
    lin.reset(np.concatenate([x0, [o0 * o0 - x0[:d] @ x0[:d]]]))
    lin.fit(H, y, every=max(1, H.shape[0]))
    return np.asarray(lin.theta_)[: d + 1]


def _linearised_lengths(plan: FitPlan, data: AlignedData, robot: Robot
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    t, p, e = _length_samples(data)
    layout, d = plan.layout, robot.dimension
    dt = float(np.median(np.diff(data.t)))
    P = layout.size
    theta = np.zeros(P)
    cov = np.zeros((P, P))
    hist = np.zeros((t.shape[0], P))
    anchors, offsets = layout.slice("anchors"), layout.slice("offsets")
    m2 = 0.0
    nv = max(data.smooth.noise, 1e-7) ** 2  # u . dp + de: sigma_p^2 (+ the far smaller encoder's)
    for i in range(robot.n_cables):
        x = _squared_start(plan.estimator, dt, p, e[:, i],
                           np.concatenate([robot.anchors[i], [robot.length_offsets[i]]]), nv)
        if not np.all(np.isfinite(x)):
            x = np.concatenate([robot.anchors[i], [robot.length_offsets[i]]])
        lin = _linear(plan.estimator, dt, nv).reset(x)
        idx = [*range(anchors.start + i * d, anchors.start + (i + 1) * d), offsets.start + i]
        for start, stop in _stretches(t.shape[0]):
            H, z = linearised_rows(p[start:stop], e[start:stop, i], x)
            lin.fit(H, z)
            assert lin.history_ is not None
            hist[start:stop, idx] = lin.history_
            std = np.asarray(lin.std_)
            if np.all(np.isfinite(std)) and std.max() < RELINEARISE_STD:
                x = np.asarray(lin.theta_)  # determined well enough to linearise at
        theta[idx] = lin.theta_
        cov[np.ix_(idx, idx)], m2_i = _cable_check(p, e[:, i], np.asarray(lin.theta_),
                                                   np.asarray(lin.cov_), nv)
        m2 += m2_i
    return theta, cov, t, hist, m2


def _force_balance(plan: FitPlan, data: AlignedData, robot: Robot) -> Fit:
    assert data.tension is not None  # the plan has tensions
    ok = ~data.smooth.outlier & data.force_ok
    t, p, acc, tau = data.t[ok], data.smooth.p[ok], data.smooth.a[ok], data.tension[ok]
    n, d = robot.n_cables, robot.dimension
    dt = float(np.median(np.diff(data.t)))
    anchors = robot.anchors.copy()
    est: RecursiveEstimator | None = None
    for _ in range(3):
        _, lengths = unit_vectors_and_lengths(anchors, p)
        W, Z = force_balance_regressor(tau, lengths, p, acc, robot.mass, robot.gravity)
        est = _linear(plan.estimator, dt, 1e-6).reset(robot.anchors.copy())
        est.fit(W, Z)
        anchors = np.asarray(est.theta_)
    assert est is not None and est.history_ is not None
    cov_cols = np.asarray(est.cov_)  # (d, n, n): one per coordinate
    P = plan.layout.size
    cov = np.zeros((P, P))
    for j in range(d):
        idx = [i * d + j for i in range(n)]
        cov[np.ix_(idx, idx)] = cov_cols[j]
    hist = np.asarray(est.history_).reshape(t.shape[0], n * d)
    return anchors.reshape(-1), cov, t, hist


__all__ = ["HISTORY_POINTS", "MIN_COMPLIANCE", "NOT_CONVERGED_STDS", "RELINEARISE_FIRST",
           "UKF_MAX_STEPS", "check_estimate", "check_model_estimate", "fit_recursive",
           "linearised_rows", "verdict"]
