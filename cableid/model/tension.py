"""Tension distribution: homogeneous (internal) tensions, bounded least-norm QP, closed forms.

The cables of a point-mass platform apply the force ``A @ tension`` (``A`` the structure matrix
of :func:`cableid.model.kinematics.structure_matrix`, shape (d, n), columns the unit vectors
``u_i = (a_i - p)/l_i``). A robot with ``n > d`` cables has an ``n - d`` dimensional family of
tension vectors producing the same force (thesis eq. 2.22): ``tension = tension_c + N h``.

What is here, all vectorised over a run of ``N`` poses:

- :func:`homogeneous_3cable`, :func:`homogeneous_4cable`: the thesis' closed-form nullspace
  vectors (eq. 3.5 and 3.9) scaled by the constants ``alpha`` (``alpha1``, ``alpha2``). These are
  the internal tensions the thesis' controllers add to keep every cable taut. Eq. 3.5 as printed
  has typos; the correct, derived form is given in :func:`homogeneous_3cable`.
- :func:`nullspace`: an orthonormal basis of the nullspace of ``A`` for any n and d.
- :func:`distribute`: tension vectors within ``[tmin, tmax]`` with ``A @ tension = wrench``:

  * ``"closed_form"`` - Pott's closed form ``t = t_m + A^+ (w - A t_m)``, ``t_m`` the mid tension;
  * ``"improved"`` - the improved closed form: cables that violate a bound are fixed at it one by
    one and the others recomputed (at most ``n - d`` times);
  * ``"qp"`` - the exact solution of ``min |t - t_ref|`` subject to ``A t = w`` and the bounds
    (thesis eq. 2.23 with a reference tension), solved per pose by a vectorised dual
    semismooth Newton method with exact line search; ``reference="mid"`` (default, the exact
    version of the closed forms, as the peer library cdpyr) or ``"zero"`` (the literal minimum
    2-norm of eq. 2.23);
  * ``"min_norm"`` - shorthand for ``"qp"`` with ``reference="zero"``.

  Infeasible poses are reported (``feasible`` False, ``residual`` the force error), never hidden:
  the returned tension is then the best bounded attempt of the method, clipped to the bounds.
- :func:`feasible`: whether a tension within the bounds produces the wrench (exact, by the QP).

Sign convention (``CONTRACT.md``): statics ``A @ tension + mass * gravity + f_ext = 0``, so the
wrench the cables must produce at rest is ``wrench = -mass * gravity - f_ext``.

**Rigid platforms.** Everything above takes any ``(m, n)`` matrix with ``n >= m``: for a rigid
platform ``A`` is the wrench matrix ``W`` (columns ``[u_i; r_i x u_i]``, shape (3, n) planar,
(6, n) spatial, :attr:`cableid.model.cable_model.CableGeometry.wrench_matrix`) and ``wrench``
the full wrench (force [N], then moment [N m] about the platform origin, world frame); the
nullspace then has ``n - dof`` dimensions and the closed forms fix at most ``n - dof`` cables.
:func:`robot_tensions` builds ``W`` and the static wrench from a robot and its poses. The
thesis' closed forms (eq. 3.5, 3.9) are point-mass only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from cableid.errors import TensionInputError
from cableid.model.cable_model import cable_geometry
from cableid.model.kinematics import cable_vectors
from cableid.model.robot import Robot

if TYPE_CHECKING:
    import pandas as pd

Method = Literal["closed_form", "improved", "qp", "min_norm"]
_METHODS = ("closed_form", "improved", "qp", "min_norm")
_RIDGE = 1e-12
_CHUNK = 1 << 15  # poses per block of the stacked solvers (keeps temporaries in cache)


# -- homogeneous solutions (thesis eq. 3.5 and 3.9) --------------------------------------------
def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z-component of the cross product of 2-D vectors (..., 2) x (..., 2) -> (...)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _planar_vectors(anchors: np.ndarray, p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    anchors = np.asarray(anchors, dtype=float)
    p = np.atleast_2d(np.asarray(p, dtype=float))
    if anchors.shape[-2:] != (n, 2):
        raise TensionInputError(
            f"anchors must have shape ({n}, 2) or (N, {n}, 2), got {anchors.shape}")
    if p.shape[-1] != 2:
        raise TensionInputError(f"p must have shape (2,) or (N, 2), got {p.shape}")
    b = cable_vectors(anchors, p) if anchors.ndim == 2 else anchors - p[..., None, :]
    return b, np.linalg.norm(b, axis=-1)


def homogeneous_3cable(
    anchors: np.ndarray, p: np.ndarray, alpha: float | np.ndarray, *, oriented: bool = True
) -> np.ndarray:
    """Internal tensions of the planar 3-cable robot (thesis eq. 3.5, corrected).

    With ``b_i = a_i - p`` and ``(i, j, k)`` the cyclic triples (1,2,3), (2,3,1), (3,1,2)::

        tau_0i = alpha * l_i * (b_j x b_k)

    (``x`` the scalar 2-D cross product), i.e. ``alpha * l_i`` times twice the signed area of the
    triangle ``(p, a_j, a_k)``. This vector lies in the nullspace of ``A`` (cofactor expansion of
    ``[u_1 u_2 u_3]`` scaled by ``l_1 l_2 l_3``), and is positive exactly when ``p`` lies inside
    the anchor triangle taken counter-clockwise. The thesis' printed eq. 3.5 matches for
    ``tau_01``; in ``tau_02`` the term ``a_3y p_y`` must read ``a_3y p_x`` and the whole bracket
    changes sign, in ``tau_03`` ``a_2y p_y`` must read ``a_2y p_x``.

    Parameters
    ----------
    anchors : ndarray, shape (3, 2) or (N, 3, 2)
        Anchor positions [m] (possibly estimated, per pose).
    p : ndarray, shape (2,) or (N, 2)
        Platform positions [m].
    alpha : float or ndarray, shape (N,)
        Scaling constant [N/m^3] (thesis Ch. 4: 0.1).
    oriented : bool
        Multiply by the sign of the anchor triangle's area ``(a_2 - a_1) x (a_3 - a_1)`` so that
        the tensions are positive inside the triangle whatever the cable order (no change for
        the thesis' counter-clockwise anchors, eq. 3.1). False gives the bare formula.

    Returns
    -------
    ndarray, shape (N, 3)
        Internal tensions [N]; ``A @ tau_0 = 0`` at every pose. A single pose gives (1, 3).
    """
    b, lengths = _planar_vectors(anchors, p, 3)
    cof = np.stack(
        [_cross2(b[..., 1, :], b[..., 2, :]), _cross2(b[..., 2, :], b[..., 0, :]),
         _cross2(b[..., 0, :], b[..., 1, :])],
        axis=-1,
    )
    alpha = np.asarray(alpha, dtype=float)
    if oriented:
        a = np.asarray(anchors, dtype=float)
        area = _cross2(a[..., 1, :] - a[..., 0, :], a[..., 2, :] - a[..., 0, :])
        alpha = alpha * np.where(area < 0, -1.0, 1.0)
    return alpha[..., None] * lengths * cof


def homogeneous_4cable(
    anchors: np.ndarray, p: np.ndarray, alpha1: float | np.ndarray, alpha2: float | np.ndarray
) -> np.ndarray:
    """Internal tensions of the planar 4-cable robot (thesis eq. 3.9).

    With ``C_ij = (a_i - p) x (a_j - p)`` (scalar 2-D cross product)::

        tau_0 = alpha1 * l_2 * [ l_1 C_34, 0, -l_3 C_14, l_4 C_13 ]
              + alpha2 * l_1 * [ 0, l_2 C_34, -l_3 C_24, l_4 C_23 ]

    The first vector is the 3-cable homogeneous solution of the triplet (1, 3, 4), the second that
    of the triplet (2, 3, 4), each scaled by the length of the cable left out; both lie in the
    nullspace of ``A``. This is eq. 3.9 as printed in the thesis (checked term by term).

    Parameters
    ----------
    anchors : ndarray, shape (4, 2) or (N, 4, 2)
        Anchor positions [m].
    p : ndarray, shape (2,) or (N, 2)
        Platform positions [m].
    alpha1, alpha2 : float or ndarray, shape (N,)
        Scaling constants [N/m^4] (thesis Ch. 4: 0.006 each).

    Returns
    -------
    ndarray, shape (N, 4)
        Internal tensions [N]. A single pose gives (1, 4).
    """
    b, ln = _planar_vectors(anchors, p, 4)
    c = {
        (i, j): _cross2(b[..., i, :], b[..., j, :])
        for i, j in ((0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
    }
    l1, l2, l3, l4 = ln[..., 0], ln[..., 1], ln[..., 2], ln[..., 3]
    zero = np.zeros_like(l1)
    v1 = l2[..., None] * np.stack([l1 * c[2, 3], zero, -l3 * c[0, 3], l4 * c[0, 2]], axis=-1)
    v2 = l1[..., None] * np.stack([zero, l2 * c[2, 3], -l3 * c[1, 3], l4 * c[1, 2]], axis=-1)
    a1 = np.asarray(alpha1, dtype=float)[..., None]
    a2 = np.asarray(alpha2, dtype=float)[..., None]
    return a1 * v1 + a2 * v2


def nullspace(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the nullspace of the structure matrix, per pose.

    For ``n - d == 1`` the single basis vector is signed so that its components sum to a
    non-negative number (so it is the positive internal tension where one exists).

    Parameters
    ----------
    A : ndarray, shape (d, n) or (N, d, n)

    Returns
    -------
    ndarray, shape (n, n - d) or (N, n, n - d)
        Columns span ``{t : A t = 0}`` (assuming ``A`` has full rank d).
    """
    A = np.asarray(A, dtype=float)
    d, n = A.shape[-2:]
    _, _, vt = np.linalg.svd(A, full_matrices=True)
    basis = np.swapaxes(vt[..., d:, :], -1, -2)
    if n - d == 1:
        sign = np.where(basis.sum(axis=-2, keepdims=True) < 0, -1.0, 1.0)
        basis = basis * sign
    return basis


# -- distribution ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TensionResult:
    """Tension distribution over a run of poses.

    Attributes
    ----------
    tension : ndarray, shape (N, n) or (n,)
        Cable tensions [N], always within ``[tmin, tmax]``.
    feasible : ndarray of bool, shape (N,) or ()
        True where ``A @ tension == wrench`` holds (to ``tol``) with the tension in bounds.
    residual : ndarray, shape (N,) or ()
        Force error ``|A @ tension - wrench|`` [N] (zero up to round-off where feasible).
    method : str
        The method used.
    iterations : int
        Iterations of the iterative methods (the largest over the poses); 0 for closed form.
    """

    tension: np.ndarray
    feasible: np.ndarray
    residual: np.ndarray
    method: str = "closed_form"
    iterations: int = 0

    @property
    def n_infeasible(self) -> int:
        """Number of poses with no tension found within the bounds."""
        return int(np.size(self.feasible) - np.count_nonzero(self.feasible))

    @property
    def all_feasible(self) -> bool:
        """True when every pose is feasible."""
        return bool(np.all(self.feasible))

    def to_pandas(self, cable_names: tuple[str, ...] | list[str] | None = None) -> pd.DataFrame:
        """One row per pose: a tension column per cable [N], ``feasible`` and ``residual``."""
        import pandas as pd
        t = np.atleast_2d(self.tension)
        names = list(cable_names) if cable_names else [f"c{i + 1}" for i in range(t.shape[1])]
        frame = pd.DataFrame(t, columns=[f"tension_{c}" for c in names])
        frame["feasible"] = np.atleast_1d(self.feasible)
        frame["residual"] = np.atleast_1d(self.residual)
        return frame


def _prepare(
    A: np.ndarray, wrench: np.ndarray, tmin: float | np.ndarray, tmax: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    A = np.asarray(A, dtype=float)
    if A.ndim not in (2, 3):
        raise TensionInputError(f"A must have shape (d, n) or (N, d, n), got {A.shape}")
    single = A.ndim == 2
    d, n = A.shape[-2:]
    if n < d:
        raise TensionInputError(
            f"A must have at least as many cables (columns) as wrench components (rows: "
            f"d for a point mass, 3 or 6 with the moment rows of a rigid platform), got shape "
            f"{A.shape}")
    w = np.asarray(wrench, dtype=float)
    if w.shape[-1:] != (d,):
        raise TensionInputError(
            f"wrench must have shape ({d},) or (N, {d}), one entry per row of A (force, then "
            f"moment for a rigid platform), got {w.shape}")
    if w.ndim > 2:
        raise TensionInputError(f"wrench must have shape ({d},) or (N, {d}), got {w.shape}")
    if A.ndim == 3 and w.ndim == 2 and w.shape[0] not in (1, A.shape[0]):
        raise TensionInputError(
            f"A has {A.shape[0]} poses but wrench has {w.shape[0]}; give one wrench or one "
            "per pose")
    single = single and w.ndim == 1
    A3 = A if A.ndim == 3 else A[None]
    w2 = np.atleast_2d(w)
    N = max(A3.shape[0], w2.shape[0])
    A3 = np.broadcast_to(A3, (N, d, n))
    w2 = np.broadcast_to(w2, (N, d))
    lo = np.broadcast_to(np.asarray(tmin, dtype=float), (N, n))
    hi = np.broadcast_to(np.asarray(tmax, dtype=float), (N, n))
    if np.any(lo > hi):
        raise TensionInputError("tmin must not exceed tmax")
    if not np.all(np.isfinite(lo)):
        raise TensionInputError("tmin must be finite")
    return A3, w2, lo, hi, single


def _mid(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mid tension ``(tmin + tmax)/2``; ``tmin`` where ``tmax`` is infinite."""
    return np.where(np.isfinite(hi), 0.5 * (lo + np.where(np.isfinite(hi), hi, 0.0)), lo)


def _tolerance(w: np.ndarray, lo: np.ndarray, hi: np.ndarray, rtol: float) -> np.ndarray:
    scale = np.linalg.norm(w, axis=-1) + np.max(np.abs(lo), axis=-1)
    scale = scale + np.max(np.where(np.isfinite(hi), np.abs(hi), 0.0), axis=-1)
    return rtol * (1.0 + scale)


def _solve_sym(H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``H x = rhs`` for stacks of small symmetric matrices (N, d, d), (N, d).

    Exact where ``H`` is regular; if any matrix of the stack is singular (a degenerate pose),
    a tiny ridge is added to the whole stack so that the solve still returns.
    """
    try:
        return np.linalg.solve(H, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        d = H.shape[-1]
        scale = np.maximum(np.trace(H, axis1=-2, axis2=-1), 1.0)[..., None, None]
        return np.linalg.solve(H + _RIDGE * scale * np.eye(d), rhs[..., None])[..., 0]


def _closed_form(A: np.ndarray, w: np.ndarray, ref: np.ndarray, free: np.ndarray | None):
    """``ref + A_F^+ (w - A ref)`` restricted to the free cables (mask (N, n) or None)."""
    AF = A if free is None else A * free[:, None, :]
    H = AF @ np.swapaxes(AF, -1, -2)
    lam = _solve_sym(H, w - np.einsum("kdn,kn->kd", A, ref))
    return ref + np.einsum("kdn,kd->kn", AF, lam)


def _residual(A: np.ndarray, t: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.einsum("kdn,kn->kd", A, t) - w, axis=-1)


def _improved(A, w, lo, hi, ref, tol):
    N, d, n = A.shape
    free = np.ones((N, n), dtype=bool)
    fixed_val = np.array(ref, copy=True)
    t = _closed_form(A, w, ref, None)
    done = np.zeros(N, dtype=bool)
    iterations = 0
    for _ in range(n - d + 1):
        viol = np.maximum(lo - t, t - hi)
        viol = np.where(free, viol, -np.inf)
        worst = np.argmax(viol, axis=-1)
        bad = viol[np.arange(N), worst] > tol
        done |= ~bad
        active = ~done & (free.sum(axis=-1) > d)
        if not np.any(active):
            break
        iterations += 1
        idx = np.nonzero(active)[0]
        k = worst[idx]
        tk = t[idx, k]
        fixed_val[idx, k] = np.where(tk < lo[idx, k], lo[idx, k], hi[idx, k])
        free[idx, k] = False
        # recompute the free cables with the fixed ones at their bounds
        Ai = A[idx]
        fi = free[idx]
        wi = w[idx] - np.einsum("kdn,kn->kd", Ai, np.where(fi, 0.0, fixed_val[idx]))
        refi = np.where(fi, ref[idx], 0.0)
        ti = _closed_form(Ai, wi, refi, fi)
        t[idx] = np.where(fi, ti, fixed_val[idx])
    return t, iterations


def _qp(A, w, lo, hi, ref, tol, max_iter):
    """Exact ``min |t - ref|^2, A t = w, lo <= t <= hi`` by dual semismooth Newton.

    The dual variable ``lam`` (N, d) gives ``t(lam) = clip(ref + A^T lam, lo, hi)``, always in
    bounds; the optimum solves ``A t(lam) = w``, the gradient of a convex piecewise-quadratic dual
    function. Newton steps use the generalized Hessian ``A_F A_F^T`` (F the free cables, small
    ridge); the step length is found exactly (the directional derivative is piecewise linear
    and monotone). A direction along which the dual decreases without bound proves that no
    tension in bounds gives the wrench (the pose is infeasible).
    """
    N, d, n = A.shape
    At = np.swapaxes(A, -1, -2)
    # start from the unconstrained solution (the closed form)
    lam = _solve_sym(A @ At, w - np.einsum("kdn,kn->kd", A, ref))
    tol = tol * 1e-3  # iterate to round-off; feasibility is judged on ``tol`` by the caller
    status = np.zeros(N, dtype=np.int8)  # 0 running, 1 converged, 2 infeasible certificate
    eye = np.eye(d)
    iterations = 0
    idx = np.arange(N)
    for _ in range(max_iter):
        Ai, Ati, wi, loi, hii, refi = A[idx], At[idx], w[idx], lo[idx], hi[idx], ref[idx]
        s = refi + np.einsum("knd,kd->kn", Ati, lam[idx])
        t = np.clip(s, loi, hii)
        F = np.einsum("kdn,kn->kd", Ai, t) - wi
        conv = np.linalg.norm(F, axis=-1) <= tol[idx]
        status[idx[conv]] = 1
        keep = ~conv
        if not np.any(keep):
            break
        iterations += 1
        idx, Ai, Ati, wi, loi, hii, s, F = (
            idx[keep], Ai[keep], Ati[keep], wi[keep], loi[keep], hii[keep], s[keep], F[keep]
        )
        free = ((s > loi) & (s < hii)).astype(float)
        AF = Ai * free[:, None, :]
        H = AF @ Ati + _RIDGE * eye
        step = -_solve_sym(H, F)
        # the exact line search is scale-free: a unit direction avoids cancellation in g
        step = step / np.maximum(np.linalg.norm(step, axis=-1, keepdims=True), 1e-300)
        q = np.einsum("knd,kd->kn", Ati, step)  # ds/dstep
        # exact line search on g(tau) = q . clip(s + tau q) - step . w, monotone in tau
        with np.errstate(divide="ignore", invalid="ignore"):
            bp = np.concatenate([(loi - s) / q, (hii - s) / q], axis=-1)
        bp = np.where(np.isfinite(bp) & (bp > 0), bp, np.inf)
        bp = np.sort(bp, axis=-1)
        M = len(idx)
        # candidates: 0, the sorted breakpoints, and a final +inf (open-ended last segment)
        cand = np.concatenate([np.zeros((M, 1)), bp, np.full((M, 1), np.inf)], axis=-1)
        K = cand.shape[-1] - 1
        cand_f = np.where(np.isfinite(cand), cand, 0.0)
        sw = np.einsum("kd,kd->k", step, wi)
        tt = np.clip(s[:, None, :] + cand_f[..., None] * q[:, None, :], loi[:, None], hii[:, None])
        g = np.einsum("kcn,kn->kc", tt, q) - sw[:, None]
        g = np.where(np.isfinite(cand), g, np.inf)
        first = np.clip(np.argmax(g >= 0, axis=-1), 1, K)  # first candidate with g >= 0
        r = np.arange(M)
        t0, t1 = cand_f[r, first - 1], cand[r, first]
        g0, g1 = g[r, first - 1], g[r, first]
        with np.errstate(divide="ignore", invalid="ignore"):
            # g is linear on [t0, t1]; on the open-ended last segment its slope is sum q_k^2
            # over the cables still free there (those with an infinite bound)
            beyond = s + (t0[:, None] + 1.0) * q
            slope_inf = np.einsum("kn,kn->k", q**2, (beyond > loi) & (beyond < hii))
            slope = np.where(np.isfinite(t1), (g1 - g0) / (t1 - t0), slope_inf)
            tau = np.where(slope > 0, t0 - g0 / slope, t0)
        tau = np.where(np.isfinite(tau) & (tau >= 0), tau, 0.0)
        # g < 0 and constant beyond the last breakpoint: the dual decreases without bound,
        # a certificate that no tension in bounds gives the wrench
        unbounded = ~np.isfinite(t1) & (slope_inf <= 0) & (g0 < -1e-12 * (1.0 + np.abs(sw)))
        status[idx[unbounded]] = 2
        lam[idx] = lam[idx] + tau[:, None] * step
        keep = ~unbounded
        idx = idx[keep]
        if idx.size == 0:
            break
    t = np.clip(ref + np.einsum("knd,kd->kn", At, lam), lo, hi)
    return t, iterations


def _solve_small(
    H: list[list[float]], b: list[float], rcond: float = 1e-12
) -> list[float] | None:
    """Solve a 1x1, 2x2 or 3x3 system by Cramer's rule (pure Python, for one pose).

    Returns None when the determinant is below ``rcond`` times its terms (singular).
    """
    d = len(b)
    if d == 1:
        return None if H[0][0] == 0.0 else [b[0] / H[0][0]]
    if d == 2:
        (a, c), (e, f) = H
        det = a * f - c * e
        if abs(det) <= rcond * (abs(a * f) + abs(c * e)) or det == 0.0:
            return None
        return [(b[0] * f - c * b[1]) / det, (a * b[1] - e * b[0]) / det]
    if d == 3:
        (a, bb, c), (dd, e, f), (g, h, k) = H
        co0, co1, co2 = e * k - f * h, f * g - dd * k, dd * h - e * g
        det = a * co0 + bb * co1 + c * co2
        if abs(det) <= rcond * (abs(a * co0) + abs(bb * co1) + abs(c * co2)) or det == 0.0:
            return None
        x0, x1, x2 = b
        return [
            (x0 * co0 + bb * (x2 * f - x1 * k) + c * (x1 * h - x2 * e)) / det,
            (a * (x1 * k - x2 * f) + x0 * co1 + c * (x2 * dd - x1 * g)) / det,
            (a * (x2 * e - x1 * h) + bb * (x1 * g - x2 * dd) + x0 * co2) / det,
        ]
    # larger systems (the 6 x 6 of a spatial rigid platform): LU, refused when ill-conditioned
    Hm = np.array(H)
    if not np.all(np.isfinite(Hm)) or np.linalg.cond(Hm) > 1.0 / rcond:
        return None
    return np.linalg.solve(Hm, np.array(b)).tolist()


def _as_list(value: float | np.ndarray, n: int) -> list[float] | None:
    if isinstance(value, int | float):
        return [float(value)] * n
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return [float(arr)] * n
    if arr.shape != (n,):
        return None
    return arr.tolist()


def _single_pose(A, wrench, tmin, tmax, method, rtol, zero_ref=False, max_iter=50):
    """Cheap path for one pose (a controller step), all four methods.

    Plain Python on floats (n and d are small): tens of microseconds instead of the overhead of
    the stacked path. Returns None when the generic path must be taken (a singular pose, or
    input the generic path reports).
    """
    A = np.asarray(A, dtype=float)
    w = np.asarray(wrench, dtype=float)
    if A.ndim != 2 or w.shape != (A.shape[0],):
        return None
    d, n = A.shape
    if n < d or d > 6:
        return None
    rows: list[list[float]] = A.tolist()
    wl: list[float] = w.tolist()
    lo = _as_list(tmin, n)
    hi = _as_list(tmax, n)
    if lo is None or hi is None:
        return None
    inf = math.inf
    ref = []
    for a, b in zip(lo, hi, strict=True):
        if not (-inf < a <= b) or a != a:
            return None
        ref.append(0.5 * (a + b) if b < inf else a)
    qp = method in ("qp", "min_norm")
    if qp and zero_ref:
        ref = [0.0] * n
    scale = math.sqrt(sum(x * x for x in wl)) + max(abs(x) for x in lo)
    scale += max((abs(x) for x in hi if x < inf), default=0.0)
    tol = rtol * (1.0 + scale)
    free = [True] * n
    t = list(ref)
    iterations = 0
    lam0: list[float] = []
    for sweep in range(n - d + 1):
        # closed form over the free cables, the others fixed at t
        rhs = [wl[r] - sum(rows[r][k] * t[k] for k in range(n)) for r in range(d)]
        H = [[sum(rows[r][k] * rows[c][k] for k in range(n) if free[k]) for c in range(d)]
             for r in range(d)]
        lam = _solve_small(H, rhs)
        if lam is None:
            return None
        if sweep == 0:
            lam0 = lam
        for k in range(n):
            if free[k]:
                t[k] += sum(rows[r][k] * lam[r] for r in range(d))
        if method != "improved" or sweep == n - d:
            break
        worst, kw = tol, -1
        for k in range(n):
            if free[k]:
                v = max(lo[k] - t[k], t[k] - hi[k])
                if v > worst:
                    worst, kw = v, k
        if kw < 0:
            break
        iterations += 1
        bound = lo[kw] if t[kw] < lo[kw] else hi[kw]
        t = [ref[k] if free[k] else t[k] for k in range(n)]
        t[kw] = bound
        free[kw] = False
    ok = all(lo[k] - tol <= t[k] <= hi[k] + tol for k in range(n))
    if qp and not ok:
        found = _ssn_single(rows, wl, lo, hi, ref, lam0, tol * 1e-3, max_iter)
        if found is None:
            return None
        t, iterations = found
        ok = True
    tc = [min(max(t[k], lo[k]), hi[k]) for k in range(n)]
    res = math.sqrt(sum(
        (sum(rows[r][k] * tc[k] for k in range(n)) - wl[r]) ** 2 for r in range(d)))
    ok = ok and res <= 10 * tol
    return TensionResult(np.array(tc), np.asarray(ok), np.asarray(res), method, iterations)


def _ssn_single(rows, w, lo, hi, ref, lam, tol, max_iter):
    """One-pose version of :func:`_qp` in plain Python; returns (tension, iterations) or None."""
    d, n = len(rows), len(ref)
    lam = list(lam)
    iterations = 0
    for _ in range(max_iter + 1):
        s = [ref[k] + sum(rows[r][k] * lam[r] for r in range(d)) for k in range(n)]
        t = [min(max(s[k], lo[k]), hi[k]) for k in range(n)]
        F = [sum(rows[r][k] * t[k] for k in range(n)) - w[r] for r in range(d)]
        if math.sqrt(sum(f * f for f in F)) <= tol:
            return t, iterations
        if iterations == max_iter:
            return t, iterations
        iterations += 1
        free = [lo[k] < s[k] < hi[k] for k in range(n)]
        H = [[sum(rows[r][k] * rows[c][k] for k in range(n) if free[k]) for c in range(d)]
             for r in range(d)]
        # ridge as in the stacked solver: with fewer than d free cables H is singular and the
        # step is dominated by its nullspace direction, whose length the line search fixes;
        # LU with pivoting (numpy) is stable there, Cramer's rule is not
        Hn = np.array(H) + _RIDGE * np.eye(d)
        step = (-np.linalg.solve(Hn, np.array(F))).tolist()
        # the exact line search is scale-free: a unit direction avoids cancellation in g
        norm = math.sqrt(sum(x * x for x in step))
        if not 0.0 < norm < math.inf:
            return t, iterations
        step = [x / norm for x in step]
        q = [sum(rows[r][k] * step[r] for r in range(d)) for k in range(n)]
        sw = sum(step[r] * w[r] for r in range(d))

        def g(tau: float, s=s, q=q, sw=sw) -> float:
            return sum(q[k] * min(max(s[k] + tau * q[k], lo[k]), hi[k]) for k in range(n)) - sw

        bps = sorted(
            b for k in range(n) if q[k] != 0.0
            for b in ((lo[k] - s[k]) / q[k], (hi[k] - s[k]) / q[k])
            if 0.0 < b < math.inf
        )
        prev, gprev = 0.0, g(0.0)
        if not gprev < 0.0:  # not a descent direction (round-off): stalled
            return t, iterations
        tau = None
        for b in bps:
            gb = g(b)
            if gb >= 0.0:
                tau = prev - gprev * (b - prev) / (gb - gprev) if gb != gprev else prev
                break
            prev, gprev = b, gb
        if tau is None:
            # beyond the last breakpoint g is linear; its slope is sum q_k^2 over the cables
            # still free there (unbounded ones); zero slope with g < 0: the dual is unbounded
            beyond = prev + 1.0
            slope = sum(q[k] * q[k] for k in range(n) if lo[k] < s[k] + beyond * q[k] < hi[k])
            if slope <= 0.0:
                return t, iterations
            tau = prev - gprev / slope
        lam = [lam[r] + tau * step[r] for r in range(d)]
    return None


def distribute(
    A: np.ndarray,
    wrench: np.ndarray,
    tmin: float | np.ndarray,
    tmax: float | np.ndarray,
    method: Method = "closed_form",
    *,
    reference: Literal["mid", "zero"] | np.ndarray = "mid",
    rtol: float = 1e-9,
    max_iter: int = 50,
) -> TensionResult:
    """Cable tensions within bounds that produce a wrench, for a run of poses.

    Parameters
    ----------
    A : ndarray, shape (d, n) or (N, d, n)
        Structure matrix (unit vectors as columns), or a rigid platform's wrench matrix
        (``d`` = dof rows: force, then moment).
    wrench : ndarray, shape (d,) or (N, d)
        Wrench the cables must apply [N] (rigid: then [N m]); at rest ``-mass * gravity``
        (minus external forces; zero moment for gravity at the centre of mass).
    tmin, tmax : float or ndarray, shape (n,) or (N, n)
        Tension bounds [N]; ``tmax`` may be ``inf``.
    method : {"closed_form", "improved", "qp", "min_norm"}
        See the module docstring. ``"qp"`` is exact; the closed forms are cheaper but may report
        feasible poses as infeasible.
    reference : {"mid", "zero"} or ndarray, shape (n,) or (N, n)
        Tension the solution is closest to (``"qp"`` only; closed forms use ``"mid"``).
    rtol : float
        Relative tolerance of the force balance and the bounds.
    max_iter : int
        Iteration limit of ``"qp"`` (it normally needs a handful).

    Returns
    -------
    TensionResult
        ``tension`` (N, n) [N], ``feasible`` (N,), ``residual`` (N,) [N]; without the leading N
        axis for a single pose (``A`` (d, n) and ``wrench`` (d,)).

    Raises
    ------
    TensionInputError
        On inconsistent shapes, ``tmin > tmax`` or an unknown method (a ``ValueError``).
    """
    if method not in _METHODS:
        raise TensionInputError(f"method must be one of {_METHODS}, got {method!r}")
    if (
        isinstance(reference, str)
        and reference in ("mid", "zero")
        and np.ndim(A) == 2
        and np.ndim(wrench) == 1
    ):
        fast = _single_pose(A, wrench, tmin, tmax, method, rtol,
                            zero_ref=reference == "zero" or method == "min_norm",
                            max_iter=max_iter)
        if fast is not None:
            return fast
    A3, w2, lo, hi, single = _prepare(A, wrench, tmin, tmax)
    N, d, n = A3.shape
    if method == "min_norm":
        method, reference, label = "qp", "zero", "min_norm"
    else:
        label = method
    if isinstance(reference, str):
        if reference == "mid":
            ref = _mid(lo, hi)
        elif reference == "zero":
            ref = np.zeros((N, n))
        else:
            raise TensionInputError(
                f"reference must be 'mid', 'zero' or an array, got {reference!r}")
    else:
        ref = np.array(np.broadcast_to(np.asarray(reference, dtype=float), (N, n)))
    if N > _CHUNK:
        parts = [
            distribute(A3[k:k + _CHUNK], w2[k:k + _CHUNK], lo[k:k + _CHUNK], hi[k:k + _CHUNK],
                       method, reference=ref[k:k + _CHUNK], rtol=rtol, max_iter=max_iter)
            for k in range(0, N, _CHUNK)
        ]
        return TensionResult(
            np.concatenate([p.tension for p in parts]),
            np.concatenate([p.feasible for p in parts]),
            np.concatenate([p.residual for p in parts]),
            label, max(p.iterations for p in parts),
        )
    tol = _tolerance(w2, lo, hi, rtol)
    iterations = 0
    if method == "closed_form":
        t = _closed_form(A3, w2, _mid(lo, hi), None)
    elif method == "improved":
        t, iterations = _improved(A3, w2, lo, hi, _mid(lo, hi), tol)
    else:
        t, iterations = _qp(A3, w2, lo, hi, ref, tol, max_iter)
    in_bounds = np.all((t >= lo - tol[:, None]) & (t <= hi + tol[:, None]), axis=-1)
    t = np.clip(t, lo, hi)
    res = _residual(A3, t, w2)
    ok = in_bounds & (res <= tol * 10)
    if single:
        return TensionResult(t[0], np.asarray(ok[0]), np.asarray(res[0]), label, iterations)
    return TensionResult(t, ok, res, label, iterations)


def feasible(
    A: np.ndarray,
    wrench: np.ndarray,
    tmin: float | np.ndarray,
    tmax: float | np.ndarray,
) -> np.ndarray:
    """Whether some tension in ``[tmin, tmax]`` gives ``A @ tension = wrench`` (exact).

    Parameters as :func:`distribute`. Returns a bool array of shape (N,) (or () for one pose).
    """
    return distribute(A, wrench, tmin, tmax, method="qp").feasible


def robot_tensions(
    robot: Robot,
    position: np.ndarray,
    rotation: np.ndarray | None = None,
    wrench: np.ndarray | None = None,
    method: Method = "qp",
    **kwargs: object,
) -> TensionResult:
    """Tensions within the robot's bounds that hold it at poses, through the one cable model.

    Parameters
    ----------
    robot : Robot
        Point mass or rigid platform (pulleys included).
    position : ndarray, shape (d,) or (N, d)
        Platform positions [m].
    rotation : ndarray, shape (d, d) or (N, d, d), optional
        Rigid platforms: orientations (default level). Ignored for a point mass.
    wrench : ndarray, shape (dof,) or (N, dof), optional
        The wrench the cables must apply (force [N], then moment [N m]); default the static
        one, ``-mass * gravity`` with zero moment.
    method : str
        As :func:`distribute`; further keywords go to it.

    Returns
    -------
    TensionResult
        Poses whose cables are invalid (inside a pulley, zero length) are infeasible.
    """
    geo = cable_geometry(robot, position, rotation)
    W = geo.wrench_matrix
    if wrench is None:
        w = np.zeros(robot.dof)
        w[: robot.dimension] = -robot.mass * np.asarray(robot.gravity, dtype=float)
    else:
        w = np.asarray(wrench, dtype=float)
    res = distribute(W, w, robot.tension_min, robot.tension_max, method, **kwargs)  # type: ignore[arg-type]
    valid = np.all(geo.valid, axis=-1)
    if np.all(valid):
        return res
    return TensionResult(res.tension, res.feasible & valid, res.residual, res.method,
                         res.iterations)


__all__ = [
    "TensionResult",
    "distribute",
    "feasible",
    "robot_tensions",
    "homogeneous_3cable",
    "homogeneous_4cable",
    "nullspace",
]

