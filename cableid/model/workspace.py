"""Wrench-feasible workspace (thesis eq. 2.31, Figs. 4.7 and 4.12): the maths, on grids.

The figure is :func:`cableid.plotting.workspace.plot_workspace`; ``cableid workspace`` (files,
text) is :mod:`cableid.cli.robot_cmds`.

A platform position ``p`` belongs to the static wrench-feasible workspace when some tension
vector within the cable bounds holds the platform at rest there::

    exists tension with  A(p) @ tension = w,   tmin <= tension <= tmax,
    w = -mass * gravity - f_ext

(``CONTRACT.md`` sign convention, ``f_ext`` an optional external force). The test is exact: it
is the feasibility of the bounded QP of :func:`cableid.model.tension.distribute` (``method="qp"``).

**Rigid platforms** (``robot.is_rigid``): ``A`` is the wrench matrix ``W(p, R)`` of the one cable
model (:func:`cableid.model.cable_model.cable_geometry`: attachments ``p + R b_i``, pulleys),
shape (dof, n), and ``w`` the full wrench (force and moment, :func:`static_wrench`; gravity acts
at the platform origin, the centre of mass, so its moment is zero). A position is in the
workspace *with an orientation range* ``r`` [rad] when the platform is held there at every
orientation of :func:`orientation_samples`: the base orientation (the robot's ``[start]``
orientation) turned by rotation vectors with components in ``[-r, r]`` (planar: yaw in
``[-r, r]``). ``r = 0`` is the constant-orientation workspace. The samples are the box's centre,
its axis ends and corners (spatial, 15; planar, 5 yaws): a necessary condition for the whole
box, exact for the sampled set.

Interpretation of eq. 2.31 for the thesis' robots (zero gravity, no external force): the wrench
is zero, so the tensions are purely internal, ``tension = N h`` in the nullspace of ``A``.
Eq. 2.31 asks for such a homogeneous solution that is non-negative and lies in
``0 < tmin <= tension <= tmax``. Since a nullspace vector can be scaled freely, this holds
exactly when ``A`` has a strictly positive nullspace vector whose largest-to-smallest
component ratio (cable by cable, relative to the bounds) fits in ``[tmin, tmax]``: for the
3-cable robot, when ``p`` is inside the anchor triangle and the ratio of the homogeneous tensions
of eq. 3.5 is at most ``tmax / tmin``. That is the general condition above with ``w = 0``; a
zero ``tmin`` would make ``tension = 0`` trivially "feasible", so for ``w = 0`` a cable with
``tmin = 0`` is required to carry at least ``1e-3 * tmax`` (1 N if ``tmax`` is infinite).

Anchor uncertainty (thesis: +-0.25 m): the "lower" and "upper" bound robots have *every*
anchor coordinate moved by ``-margin`` and ``+margin`` (as in the thesis' figures; for such a
uniform shift the workspace moves rigidly with the anchors). As an extra, the "robust"
workspace is the set of positions feasible for every robot whose anchors are each anywhere in
their ``+-margin`` box, approximated by the intersection over the box corners (all corner
combinations when there are at most :data:`MAX_CORNER_COMBINATIONS`, else that many seeded
random ones plus the uniform shifts).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cableid.errors import WorkspaceError
from cableid.model.cable_model import cable_geometry
from cableid.model.kinematics import cable_lengths, structure_matrix
from cableid.model.robot import Robot
from cableid.model.rotation import orientation_matrix, so3_exp, yaw_to_matrix
from cableid.model.tension import distribute

if TYPE_CHECKING:
    import pandas as pd

MAX_CORNER_COMBINATIONS = 256
"""Largest number of anchor-box corner combinations the robust workspace enumerates."""

MAX_GRID_POINTS = 4_000_000
"""Largest grid :func:`anchor_box_axes` gives (a finer resolution is refused)."""



@dataclass(frozen=True)
class WorkspaceGrid:
    """Feasibility of a static wrench on a regular grid.

    Attributes
    ----------
    axes : tuple of ndarray
        Grid coordinates [m] along x, y (and z), each shape (n_k,).
    mask : ndarray of bool, shape (n_x, n_y) or (n_x, n_y, n_z)
        True where a tension within the bounds holds the platform (``indexing="ij"``).
    wrench : ndarray, shape (d,) or (dof,)
        Force [N] (rigid platforms: force and moment [N, N m]) the cables must apply.
    anchors : ndarray, shape (n, d)
        Anchors [m] the grid was computed for.
    label : str
        Name of the region ("actual", "lower", "upper", "robust", ...).
    orientation_range : float
        Rigid platforms: the orientation range [rad] every position was checked over (0:
        constant orientation; point masses: 0).
    """

    axes: tuple[np.ndarray, ...]
    mask: np.ndarray
    wrench: np.ndarray
    anchors: np.ndarray
    label: str = "actual"
    orientation_range: float = 0.0

    @property
    def dimension(self) -> int:
        """2 or 3."""
        return len(self.axes)

    @property
    def cell(self) -> float:
        """Area [m^2] (or volume [m^3]) of one grid cell."""
        return float(np.prod([_spacing(a) for a in self.axes]))

    @property
    def measure(self) -> float:
        """Area [m^2] (planar) or volume [m^3] (spatial) of the feasible region."""
        return float(np.count_nonzero(self.mask)) * self.cell

    @property
    def fraction(self) -> float:
        """Feasible share of the grid points."""
        return float(np.count_nonzero(self.mask)) / max(self.mask.size, 1)

    def points(self) -> np.ndarray:
        """All grid points [m], shape (M, d), in ``mask.ravel()`` order."""
        return _grid_points(self.axes)

    def contains(self, p: np.ndarray) -> np.ndarray:
        """Whether positions (..., d) fall on a feasible cell (nearest grid point)."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        idx = []
        for k, ax in enumerate(self.axes):
            i = np.rint((p[:, k] - ax[0]) / _spacing(ax)).astype(int)
            inside = (i >= 0) & (i < ax.size)
            idx.append(np.clip(i, 0, ax.size - 1))
            if k == 0:
                ok = inside
            else:
                ok = ok & inside
        return ok & self.mask[tuple(idx)]

    def to_pandas(self) -> pd.DataFrame:
        """One row per grid point: ``x``, ``y`` (``z``) [m] and ``feasible``."""
        import pandas as pd
        pts = self.points()
        frame = pd.DataFrame(pts, columns=list("xyz"[: self.dimension]))
        frame["feasible"] = self.mask.ravel()
        return frame


@dataclass(frozen=True)
class WorkspaceSet:
    """Workspaces of one robot for its actual anchors and their uncertainty bounds.

    ``regions`` maps labels ("actual", "lower", "upper", "robust") to :class:`WorkspaceGrid`
    on the same grid; ``margin`` is the anchor uncertainty [m].
    """

    robot: Robot
    regions: dict[str, WorkspaceGrid] = field(default_factory=dict)
    margin: float = 0.0
    n_corner_combinations: int = 0

    @property
    def orientation_range(self) -> float:
        """Orientation range [rad] of the regions (rigid platforms; 0 otherwise)."""
        return next(iter(self.regions.values())).orientation_range if self.regions else 0.0

    def to_pandas(self) -> pd.DataFrame:
        """One row per grid point: coordinates and a bool column per region."""
        import pandas as pd
        first = next(iter(self.regions.values()))
        frame = pd.DataFrame(first.points(), columns=list("xyz"[: first.dimension]))
        for label, grid in self.regions.items():
            frame[label] = grid.mask.ravel()
        return frame


def _spacing(ax: np.ndarray) -> float:
    return float(ax[1] - ax[0]) if ax.size > 1 else 1.0


def _grid_points(axes: Sequence[np.ndarray]) -> np.ndarray:
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=-1)


def _check_axes(robot: Robot, xs, ys, zs) -> tuple[np.ndarray, ...]:
    axes = [np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)]
    if robot.dimension == 3:
        if zs is None:
            raise WorkspaceError("a spatial (3-D) robot needs grid coordinates zs")
        axes.append(np.asarray(zs, dtype=float))
    elif zs is not None:
        raise WorkspaceError("a planar (2-D) robot takes no zs")
    for name, ax in zip("xyz", axes, strict=False):
        if ax.ndim != 1 or ax.size == 0 or not np.all(np.isfinite(ax)):
            raise WorkspaceError(f"grid {name}s must be a non-empty finite vector")
        if ax.size > 1 and not np.all(np.diff(ax) > 0):
            raise WorkspaceError(f"grid {name}s must be increasing")
    return tuple(axes)


def static_wrench(robot: Robot, f_ext: np.ndarray | None = None) -> np.ndarray:
    """Wrench the cables must apply to hold the platform at rest, ``-m g - f_ext``.

    Point mass: the force [N], shape (d,). Rigid platform: the full wrench (dof,), force
    ``-m g - f`` [N] and moment ``-M`` [N m] (gravity acts at the platform origin, the centre
    of mass: no moment). ``f_ext`` is an external force (d,) or, for a rigid platform, an
    external wrench (dof,) (force and moment about the platform origin, world frame).
    """
    d, dof = robot.dimension, robot.dof
    w = np.zeros(dof)
    w[:d] = -robot.mass * np.asarray(robot.gravity, dtype=float)
    if f_ext is not None:
        f = np.asarray(f_ext, dtype=float)
        sizes = {d, dof}
        if f.ndim != 1 or f.size not in sizes:
            want = f"{d}" if dof == d else f"{d} (force) or {dof} (force and moment)"
            raise WorkspaceError(
                f"external wrench must have {want} components, got shape {f.shape}"
            )
        w[: f.size] -= f
    return w


def orientation_samples(robot: Robot, orientation_range: float = 0.0,
                        orientation: np.ndarray | None = None) -> np.ndarray | None:
    """Orientations (K, d, d) a rigid platform's position is checked at; None for a point mass.

    Parameters
    ----------
    robot : Robot
    orientation_range : float
        Half-width [rad] of the box of rotation vectors (planar: yaws) about the base
        orientation; 0 gives the base orientation only.
    orientation : ndarray, optional
        Base orientation: quaternion ``[x, y, z, w]`` (spatial) or yaw [rad] (planar); default
        the robot's ``start_orientation``.

    Returns
    -------
    ndarray, shape (K, d, d) or None
        ``exp(theta) R_0`` for the box's centre, axis ends and corners (spatial: K = 15 for
        ``orientation_range > 0``; planar: yaws ``0, +-r/2, +-r``, K = 5).

    Raises
    ------
    WorkspaceError
        For a negative or non-finite range, or a range for a point mass.
    """
    r = float(orientation_range)
    if not math.isfinite(r) or r < 0 or r > math.pi:
        raise WorkspaceError(
            "orientation range must be between 0 and pi rad (180 degrees), got "
            f"{orientation_range}")
    if not robot.is_rigid:
        if r > 0:
            raise WorkspaceError(
                f"robot {robot.name!r} is a point mass: an orientation range needs a rigid "
                "platform (platform = \"rigid\")")
        return None
    base = robot.start_orientation if orientation is None else np.asarray(orientation, float)
    R0 = orientation_matrix(base, robot.dimension)
    if robot.dimension == 2:
        yaws = np.array([0.0]) if r == 0 else np.array([0.0, -r, r, -0.5 * r, 0.5 * r])
        return np.einsum("kij,jl->kil", yaw_to_matrix(yaws), R0)
    if r == 0:
        return R0[None]
    eye = np.eye(3)
    vecs = [np.zeros(3), *(s * r * eye[k] for k in range(3) for s in (-1.0, 1.0)),
            *(r * np.array(c) for c in itertools.product((-1.0, 1.0), repeat=3))]
    return np.einsum("kij,jl->kil", so3_exp(np.array(vecs)), R0)


def _effective_bounds(robot: Robot, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = robot.tension_min, robot.tension_max
    if not np.any(w):
        floor = np.where(np.isfinite(hi), 1e-3 * np.where(np.isfinite(hi), hi, 0.0), 1.0)
        lo = np.where(lo > 0, lo, floor)
    return lo, hi


def feasible_points(
    robot: Robot, points: np.ndarray, wrench: np.ndarray | None = None,
    anchors: np.ndarray | None = None, *, orientation_range: float = 0.0,
    orientation: np.ndarray | None = None, chunk: int = 200_000,
) -> np.ndarray:
    """Whether each position (M, d) [m] is in the static wrench-feasible workspace, (M,) bool.

    ``wrench`` is an optional external force [N] (d,) (rigid platforms: or wrench (dof,)) on
    the platform; ``anchors`` (n, d) replaces the robot's anchors. Positions within 1 um of an
    anchor are infeasible. A rigid platform is checked at every orientation of
    :func:`orientation_samples` (``orientation_range`` [rad] about ``orientation``, default the
    robot's start orientation) through its wrench matrix (moment rows included); a position
    whose cables are invalid there (inside a pulley, on its axis) is infeasible.
    """
    a = robot.anchors if anchors is None else np.asarray(anchors, dtype=float)
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.ndim != 2 or pts.shape[1] != robot.dimension:
        raise WorkspaceError(
            f"positions must have shape (M, {robot.dimension}), got {np.shape(points)}")
    if robot.is_rigid and robot.n_cables < robot.dof:
        raise WorkspaceError(
            f"robot {robot.name!r} has {robot.n_cables} cables for {robot.dof} degrees of "
            "freedom (a suspended, under-constrained platform): it is held at rest only on a "
            "lower-dimensional set of poses, not over a grid; use robot.as_point_mass() for "
            "the positions its cables can hold")
    w = static_wrench(robot, wrench)
    lo, hi = _effective_bounds(robot, w)
    rotations = orientation_samples(robot, orientation_range, orientation)
    generic = robot.is_rigid or robot.has_pulleys
    model = robot if anchors is None else robot.with_anchors(a)
    out = np.zeros(pts.shape[0], dtype=bool)
    step = chunk if rotations is None else max(1, chunk // len(rotations))
    for start in range(0, pts.shape[0], step):
        p = pts[start:start + step]
        if not generic:
            ok = np.min(cable_lengths(a, p), axis=-1) > 1e-6
            if np.any(ok):
                A = structure_matrix(a, p[ok])
                res = distribute(A, np.broadcast_to(w, (A.shape[0], w.size)), lo, hi,
                                 method="qp")
                sub = np.zeros(p.shape[0], dtype=bool)
                sub[ok] = res.feasible
                out[start:start + step] = sub
            continue
        alive = np.ones(p.shape[0], dtype=bool)
        for R in ([None] if rotations is None else rotations):
            idx = np.flatnonzero(alive)
            if idx.size == 0:
                break
            geo = cable_geometry(model, p[idx], None if R is None else np.broadcast_to(
                R, (idx.size, *R.shape)))
            valid = np.all(geo.valid & (geo.lengths > 1e-6), axis=-1)
            keep = np.zeros(idx.size, dtype=bool)
            if np.any(valid):
                A = geo.wrench_matrix[valid]
                res = distribute(A, np.broadcast_to(w, (A.shape[0], w.size)), lo, hi,
                                 method="qp")
                keep[valid] = res.feasible
            alive[idx] = keep
        out[start:start + step] = alive
    return out


def wrench_feasible_grid(
    robot: Robot,
    xs: np.ndarray,
    ys: np.ndarray,
    zs: np.ndarray | None = None,
    wrench: np.ndarray | None = None,
    *,
    anchors: np.ndarray | None = None,
    label: str = "actual",
    orientation_range: float = 0.0,
    orientation: np.ndarray | None = None,
) -> WorkspaceGrid:
    """Static wrench-feasible workspace of ``robot`` on a grid (thesis eq. 2.31).

    Parameters
    ----------
    robot : Robot
    xs, ys : ndarray, shape (n_x,), (n_y,)
        Increasing grid coordinates [m].
    zs : ndarray, shape (n_z,), optional
        Required for a spatial robot.
    wrench : ndarray, shape (d,) or (dof,), optional
        External force [N] (rigid: or wrench) on the platform, besides gravity.
    anchors : ndarray, shape (n, d), optional
        Anchors to use instead of the robot's (uncertainty studies).
    label : str
        Name stored in the result.
    orientation_range : float
        Rigid platforms: held at every orientation of :func:`orientation_samples` [rad].
    orientation : ndarray, optional
        Rigid platforms: the base orientation (default the robot's start orientation).

    Returns
    -------
    WorkspaceGrid
        ``mask`` of shape (n_x, n_y[, n_z]).
    """
    axes = _check_axes(robot, xs, ys, zs)
    a = robot.anchors if anchors is None else np.asarray(anchors, dtype=float)
    mask = feasible_points(robot, _grid_points(axes), wrench, a,
                           orientation_range=orientation_range, orientation=orientation)
    return WorkspaceGrid(
        axes=axes, mask=mask.reshape([ax.size for ax in axes]),
        wrench=static_wrench(robot, wrench), anchors=a, label=label,
        orientation_range=float(orientation_range),
    )


def homogeneous_grid(
    robot: Robot,
    xs: np.ndarray,
    ys: np.ndarray,
    alpha: float,
    alpha2: float | None = None,
    *,
    anchors: np.ndarray | None = None,
    label: str = "homogeneous",
) -> WorkspaceGrid:
    """Where the thesis' internal tensions with fixed constants stay within the bounds.

    The thesis' controllers add the homogeneous solution of eq. 3.5 (3 cables, ``alpha``) or
    eq. 3.9 (4 cables, ``alpha1 = alpha``, ``alpha2``, default ``alpha``) to the control input;
    ``alpha`` is chosen "such that the bounded cable tensions are" respected (thesis Ch. 4). This
    grid marks the positions where that internal tension alone lies in ``[tmin, tmax]``.
    Planar 3- or 4-cable robots only.
    """
    from cableid.model.tension import homogeneous_3cable, homogeneous_4cable

    if robot.is_rigid:
        raise WorkspaceError(
            "the homogeneous-solution region (thesis eq. 3.5/3.9) is defined for point-mass "
            f"robots; {robot.name!r} has a rigid platform")
    if robot.dimension != 2 or robot.n_cables not in (3, 4):
        raise WorkspaceError(
            "the homogeneous-solution region is defined for planar 3- and 4-cable robots only, "
            f"got a {robot.dimension}-D robot with {robot.n_cables} cables"
        )
    if not math.isfinite(alpha) or (alpha2 is not None and not math.isfinite(alpha2)):
        raise WorkspaceError(f"alpha must be a finite number, got {alpha}")
    axes = _check_axes(robot, xs, ys, None)
    a = robot.anchors if anchors is None else np.asarray(anchors, dtype=float)
    pts = _grid_points(axes)
    if robot.n_cables == 3:
        tau0 = homogeneous_3cable(a, pts, alpha)
    else:
        tau0 = homogeneous_4cable(a, pts, alpha, alpha if alpha2 is None else alpha2)
    ok = np.all((tau0 >= robot.tension_min) & (tau0 <= robot.tension_max), axis=-1)
    return WorkspaceGrid(axes=axes, mask=ok.reshape([ax.size for ax in axes]),
                         wrench=static_wrench(robot), anchors=a, label=label)


def corner_combinations(
    n: int, d: int, margin: float, *, limit: int = MAX_CORNER_COMBINATIONS, seed: int = 0
) -> np.ndarray:
    """Anchor displacements (K, n, d) [m] at the corners of each anchor's ``+-margin`` box.

    All ``(2^d)^n`` combinations when they are at most ``limit``; otherwise the ``2^d`` uniform
    shifts plus random combinations (seeded) up to ``limit``.
    """
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=d)))  # (2^d, d)
    total = len(corners) ** n
    if total <= limit:
        idx = np.array(list(itertools.product(range(len(corners)), repeat=n)))
    else:
        rng = np.random.default_rng(seed)
        uniform = np.repeat(np.arange(len(corners))[:, None], n, axis=1)
        rand = rng.integers(0, len(corners), size=(limit - len(corners), n))
        idx = np.concatenate([uniform, rand])
    return margin * corners[idx]


def workspace_regions(
    robot: Robot,
    xs: np.ndarray,
    ys: np.ndarray,
    zs: np.ndarray | None = None,
    *,
    margin: float = 0.25,
    wrench: np.ndarray | None = None,
    robust: bool = True,
    alpha: float | None = None,
    orientation_range: float = 0.0,
) -> WorkspaceSet:
    """Workspaces for the actual anchors and the anchor uncertainty bounds (Figs. 4.7, 4.12).

    Regions: ``"actual"``; for ``margin > 0`` also ``"lower"`` (every anchor coordinate
    ``-margin``), ``"upper"`` (``+margin``) and, with ``robust``, ``"robust"`` (feasible for
    every corner combination of the anchors' ``+-margin`` boxes; a subset of ``"actual"``).
    With ``alpha`` (planar 3-/4-cable robots) also ``"homogeneous"``: where the thesis'
    internal tensions with that constant lie in the bounds (:func:`homogeneous_grid`).
    A rigid platform's positions are checked over ``orientation_range`` [rad]
    (:func:`feasible_points`).
    """
    if not math.isfinite(margin) or margin < 0:
        raise WorkspaceError(f"margin must be a non-negative number of metres, got {margin}")
    rng = float(orientation_range)
    regions = {"actual": wrench_feasible_grid(robot, xs, ys, zs, wrench,
                                              orientation_range=rng)}
    a = robot.anchors
    n_comb = 0
    if margin > 0:
        for label, sign in (("lower", -1.0), ("upper", 1.0)):
            regions[label] = wrench_feasible_grid(
                robot, xs, ys, zs, wrench, anchors=a + sign * margin, label=label,
                orientation_range=rng
            )
        if robust:
            actual = regions["actual"]
            pts = actual.points()
            alive = actual.mask.ravel().copy()
            shifts = corner_combinations(robot.n_cables, robot.dimension, margin)
            n_comb = len(shifts)
            for shift in shifts:
                if not np.any(alive):
                    break
                idx = np.nonzero(alive)[0]
                alive[idx] = feasible_points(robot, pts[idx], wrench, a + shift,
                                             orientation_range=rng)
            regions["robust"] = WorkspaceGrid(
                axes=actual.axes, mask=alive.reshape(actual.mask.shape),
                wrench=actual.wrench, anchors=a, label="robust",
                orientation_range=float(orientation_range),
            )
    if alpha is not None:
        if zs is not None:
            raise WorkspaceError("the homogeneous-solution region is defined for planar robots")
        regions["homogeneous"] = homogeneous_grid(robot, xs, ys, alpha)
    return WorkspaceSet(robot=robot, regions=regions, margin=margin, n_corner_combinations=n_comb)


def anchor_box_axes(robot: Robot, resolution: float) -> tuple[np.ndarray, ...]:
    """Grid coordinates [m] over the anchors' bounding box, ``resolution`` [m] apart.

    Returns
    -------
    tuple of ndarray
        ``(xs, ys)`` or ``(xs, ys, zs)``, each starting at the box's lower corner.

    Raises
    ------
    WorkspaceError
        For a non-positive resolution, or one giving more than :data:`MAX_GRID_POINTS` points.
    """
    if not math.isfinite(resolution) or resolution <= 0:
        raise WorkspaceError(f"resolution must be a positive number of metres, got {resolution}")
    a = robot.anchors
    lo, hi = a.min(axis=0), a.max(axis=0)
    counts = np.floor((hi - lo) / resolution + 1e-9).astype(int) + 1
    if int(np.prod(counts.astype(float))) > MAX_GRID_POINTS:
        raise WorkspaceError(
            f"resolution {resolution} m gives {int(np.prod(counts.astype(float)))} grid points, "
            f"more than {MAX_GRID_POINTS}; use a coarser resolution"
        )
    return tuple(lo[k] + resolution * np.arange(counts[k]) for k in range(robot.dimension))




__all__ = [
    "MAX_CORNER_COMBINATIONS",
    "MAX_GRID_POINTS",
    "WorkspaceGrid",
    "WorkspaceSet",
    "anchor_box_axes",
    "corner_combinations",
    "feasible_points",
    "homogeneous_grid",
    "orientation_samples",
    "static_wrench",
    "workspace_regions",
    "wrench_feasible_grid",
]
