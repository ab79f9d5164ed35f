"""The gauge of a self-calibration: what cable lengths alone cannot fix, and how it is fixed.

Lengths do not change when the anchors and every platform pose move together rigidly (3
directions in the plane, 6 in space), nor — when every cable's spool radius (and buildup) is
identified — when the whole geometry and the spools scale together. The force balance breaks
the rotations that tilt gravity; what the nominal file knows (a prior, or a value known
exactly) breaks those that would change it. The *unbroken* directions leave the posterior flat:
of the geometries along them, the one closest to the nominal anchors in least squares is taken
(CONTRACT.md, ``gauge = "nominal"``), i.e. the fit keeps ``U^T M (theta - nominal) = 0`` with
``U`` the unbroken directions at ``theta`` and ``M`` selecting the anchor coordinates. Its
covariance is that of the gauge-fixed solution::

    C = Q (Q^T A Q)^-1 Q^T,   Q = a basis of the null space of (M U)^T

(``A`` the information of the data and the priors, poses profiled out), which is what the
spread of the written anchors over repeated runs is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from cableid.identification.selfcal.problem import Problem


@dataclass(frozen=True)
class Gauge:
    """The directions a self-calibration's data and priors leave open.

    Attributes
    ----------
    names : tuple of str
        The candidate generators (``translation x`` ..., ``rotation about z``, ``scale``).
    data_null : ndarray, shape (k_cand, k1)
        Combinations of them the data cannot see.
    combos : ndarray, shape (k_cand, k)
        Those the priors leave open too (the gauge fixed to the nominal anchors).
    """

    names: tuple[str, ...]
    data_null: np.ndarray
    combos: np.ndarray

    @property
    def k(self) -> int:
        """Number of open (gauge) directions."""
        return int(self.combos.shape[1])

    @property
    def kind(self) -> str:
        """``nominal`` when directions are open (fixed to the nominal anchors), ``priors`` when
        what the nominal file knows fixes every direction the data leave open, ``data`` when
        the data see them all (force balance and known attachments)."""
        if self.k:
            return "nominal"
        return "priors" if self.data_null.shape[1] else "data"

    def describe(self, combos: np.ndarray | None = None) -> list[str]:
        """Names of the directions spanned by ``combos`` (default: the open ones)."""
        c = self.combos if combos is None else combos
        if c.shape[1] == 0:
            return []
        proj = c @ np.linalg.pinv(c)
        named = [n for j, n in enumerate(self.names) if np.linalg.norm(proj[:, j] - np.eye(
            len(self.names))[:, j]) < 1e-3]
        if len(named) == c.shape[1]:
            return named
        return named + [f"{c.shape[1] - len(named)} combination(s) of "
                        f"{', '.join(n for n in self.names if n not in named)}"]

    def fixed_by_priors(self) -> list[str]:
        """The directions the data leave open and the priors fix."""
        if self.data_null.shape[1] == self.k:
            return []
        # the part of data_null orthogonal to combos
        if self.k:
            q, _ = np.linalg.qr(self.combos)
            rest = self.data_null - q @ (q.T @ self.data_null)
            u, s, _ = np.linalg.svd(rest, full_matrices=False)
            rest = u[:, s > 1e-8]
        else:
            rest = self.data_null
        return self.describe(rest)


def generators(problem: Problem, theta: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """Candidate gauge directions at ``theta``: columns (P, k_cand) in ``theta`` space and
    their names. Rotations turn about the anchors' centroid."""
    lay, rob = problem.layout, problem.robot
    d, n = rob.dimension, rob.n_cables
    a = lay.get(theta, "anchors")
    c = a - a.mean(axis=0)
    sl = lay.slice("anchors")
    cols, names = [], []
    axes = "xyz"
    for j in range(d):
        g = np.zeros(lay.size)
        da = np.zeros((n, d))
        da[:, j] = 1.0
        g[sl] = da.ravel()
        cols.append(g)
        names.append(f"translation {axes[j]}")
    if d == 2:
        g = np.zeros(lay.size)
        g[sl] = np.stack([-c[:, 1], c[:, 0]], axis=1).ravel()
        cols.append(g)
        names.append("rotation about z")
    else:
        for j in range(3):
            w = np.zeros(3)
            w[j] = 1.0
            g = np.zeros(lay.size)
            g[sl] = np.cross(w, c).ravel()
            cols.append(g)
            names.append(f"rotation about {axes[j]}")
    if _scales(problem):
        g = np.zeros(lay.size)
        g[sl] = c.ravel()
        g[lay.slice("offsets")] = lay.get(theta, "offsets")
        for grp in ("spool_radius", "spool_buildup"):
            if grp in lay:
                g[lay.slice(grp)] = lay.get(theta, grp)
        cols.append(g)
        names.append("scale")
    return np.stack(cols, axis=1), tuple(names)


def _scales(problem: Problem) -> bool:
    """True when scaling the geometry and the spools together leaves every length ratio: every
    cable has a spool whose radius is identified (and buildup too, unless 0), no known
    attachments or pulleys fix a length."""
    rob, lay = problem.robot, problem.layout
    if rob.is_rigid or np.any(rob.pulley_radii > 0) or "spool_radius" not in lay:
        return False
    for s in rob.spools:
        if s is None or "radius" not in s.identify:
            return False
        if s.buildup != 0 and "buildup" not in s.identify:
            return False
    return True


def _null(M: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of the (numerical) null space of ``M`` (rows x k)."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, vt = np.linalg.svd(M)
    top = s[0] if s.size else 0.0
    rank = int(np.sum(s > tol * max(top, 1e-300)))
    return vt[rank:].T


def data_symmetries(problem: Problem, names: tuple[str, ...]) -> np.ndarray:
    """Combinations (k_cand, k1) of the candidate generators that leave the data's cost
    unchanged, from the model's symmetries: lengths are blind to rigid motions (and to the
    scale where :func:`generators` offers it), but not to rotations once pulley axes are known
    in the base frame; the force balance with gravity sees rotations that tilt gravity, and
    only those (a rotation about the gravity direction turns the force residual without
    changing its size)."""
    rob = problem.robot
    d = rob.dimension
    k = len(names)
    rot = [j for j, nm in enumerate(names) if nm.startswith("rotation")]
    keep = [j for j in range(k) if j not in rot]
    cols = [np.eye(k)[:, j] for j in keep]
    if not np.any(rob.pulley_radii > 0):
        g = np.asarray(rob.gravity, dtype=float)
        if not problem.force or not np.any(g):
            cols += [np.eye(k)[:, j] for j in rot]
        elif d == 3:
            c = np.zeros(k)
            c[rot] = g / np.linalg.norm(g)
            cols.append(c)
    return np.stack(cols, axis=1) if cols else np.zeros((k, 0))


def point_motion(problem: Problem, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """How the candidate generators of :func:`generators` move the points ``q`` (k, d):
    (k * d, k_cand)."""
    _, names = generators(problem, theta)
    a = problem.layout.get(theta, "anchors")
    c = np.asarray(q, dtype=float) - a.mean(axis=0)
    k, d = c.shape
    cols = []
    for nm in names:
        if nm.startswith("translation"):
            m = np.zeros((k, d))
            m[:, "xyz".index(nm[-1])] = 1.0
        elif nm == "scale":
            m = c
        elif d == 2:
            m = np.stack([-c[:, 1], c[:, 0]], axis=1)
        else:
            w = np.zeros(3)
            w["xyz".index(nm[-1])] = 1.0
            m = np.cross(w, c)
        cols.append(m.ravel())
    return np.stack(cols, axis=1)


def find_gauge(problem: Problem, theta: np.ndarray,
               known: np.ndarray | None = None) -> Gauge:
    """The directions the data cannot see (:func:`data_symmetries`, less those that would move
    a ``known`` platform position (k, d)), and those of them the nominal file's known values
    and priors leave open."""
    G, names = generators(problem, theta)
    sym = data_symmetries(problem, names)
    if known is not None and known.shape[0] and sym.shape[1]:
        K = point_motion(problem, theta, known) @ sym
        sym = sym @ _null(K / max(float(np.max(np.abs(K))), 1e-300), 1e-9)
    data_null, _ = np.linalg.qr(sym) if sym.shape[1] else (sym, None)
    # a direction that moves a known value or one with a prior is fixed by the nominal file
    held = ~problem.free | np.isfinite(problem.prior)
    C = G[held] @ data_null
    scale = max(float(np.max(np.abs(G))), 1e-300)
    combos = data_null @ _null(C / scale, 1e-9) if data_null.shape[1] else data_null
    return Gauge(names=names, data_null=data_null, combos=combos)


def basis(gauge: Gauge, problem: Problem, theta: np.ndarray) -> np.ndarray:
    """The open gauge directions at ``theta`` over the free parameters (P_free, k)."""
    G, _ = generators(problem, theta)
    return G[problem.free] @ gauge.combos


def anchor_metric(problem: Problem) -> np.ndarray:
    """Diagonal (P_free,) selecting the free anchor coordinates."""
    m = np.zeros(problem.layout.size)
    m[problem.layout.slice("anchors")] = 1.0
    return m[problem.free]


def constrained_covariance(info: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Covariance of the solution constrained by ``H^T dtheta = 0`` (P, k):
    ``Q (Q^T info Q)^-1 Q^T`` with ``Q`` a basis of the null space of ``H^T`` (pseudo-inverse
    where ``Q^T info Q`` is singular)."""
    if H.shape[1] == 0:
        Q = np.eye(info.shape[0])
    else:
        Q = linalg.null_space(H.T)
    R = Q.T @ info @ Q
    d = np.sqrt(np.maximum(np.diag(R), 1e-300))
    inner = np.linalg.pinv(R / np.outer(d, d), rcond=1e-13, hermitian=True) / np.outer(d, d)
    return Q @ inner @ Q.T


__all__ = ["Gauge", "anchor_metric", "basis", "constrained_covariance", "data_symmetries",
           "find_gauge", "generators", "point_motion"]
