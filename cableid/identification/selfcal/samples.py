"""The samples of a pose-free run, arranged for self-calibration: rest poses and motion bins.

Every cable-state message is a sample, whether the platform moves or rests there (CONTRACT.md).
A static log holds a few to hundreds of rest poses, each seen by many messages whose noise is
often not independent (a counting encoder at rest reads the same count); a continuous run
holds thousands of distinct but strongly correlated poses. Both become *bins* of consecutive
samples, each with one unknown platform pose:

* a **rest bin** is a stretch of samples in which no cable length moves by more than
  ``rest_tol`` from one sample to the next (and the whole stretch stays within a few
  ``rest_tol``): one pose, its samples averaged;
* **motion bins** group consecutive moving samples, as many as keeps the number of bins within
  ``max_bins`` and the motion within a bin below :func:`bin_motion` (the mean of the lengths
  then differs from the lengths at the mean pose by far less than their noise).

The noise of a bin mean is ``sigma_w^2 / m + sigma_c^2`` per cable: ``sigma_w`` the scatter of
single samples inside bins (pooled, about the bin mean at rest and about a straight line in
time while moving), ``m`` the bin's sample count, and ``sigma_c`` a floor the fit estimates
from its residuals between poses (correlated noise, quantisation, model error). So averaging
100 quantised readings at one pose does not pretend to 10x the precision.

``distinct`` counts the distinct poses (cells of :data:`DISTINCT_RESOLUTION` in length space),
the number the "too few poses" rule counts. Bins at the stamps of a sparse pose stream (a few
poses measured by hand, or the home pose where the encoders were zeroed) have a known
position (``known``): their pose is not an unknown, and they fix the gauge they touch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cableid.io.run import Run
from cableid.model.cable_model import encoder_lengths
from cableid.model.robot import Robot

MAX_BINS = 40_000
"""At most this many bins (pose unknowns) for a continuous run."""

MAX_BIN_MOTION = 0.02
"""Largest length change [m] within a motion bin (see :func:`bin_motion`)."""

DISTINCT_RESOLUTION = 0.005
"""Two bins whose cable lengths all agree within this [m] count as one distinct pose."""


@dataclass(frozen=True)
class PoseSamples:
    """Bins of a pose-free run (B bins, n cables).

    Attributes
    ----------
    t : ndarray, shape (B,)
        Mean sample time of each bin [s].
    position : ndarray, shape (B, n)
        Mean cable-state ``position`` (encoder metres, or rad / counts through a spool).
    tension : ndarray, shape (B, n), or None
        Mean measured tension [N].
    count : ndarray of int, shape (B,)
        Samples per bin.
    rest : ndarray of bool, shape (B,)
        The bin is a rest pose (else a group of moving samples).
    sigma_within : ndarray, shape (n,)
        Scatter [m] of a single sample about its bin (0 where no bin has enough samples to
        tell).
    n_samples : int
        Cable-state samples of the run.
    distinct : int
        Distinct poses among the bins (:data:`DISTINCT_RESOLUTION`).
    rest_tol : float
        The sample-to-sample motion [m] below which the platform counted as resting.
    """

    t: np.ndarray
    position: np.ndarray
    tension: np.ndarray | None
    count: np.ndarray
    rest: np.ndarray
    sigma_within: np.ndarray
    n_samples: int
    distinct: int
    rest_tol: float
    known: np.ndarray | None = None
    """(B, d) positions [m] of bins whose pose a (sparse) pose stream gives, NaN elsewhere;
    None when no bin's pose is known."""

    @property
    def known_mask(self) -> np.ndarray:
        """(B,) bool: bins whose position is known."""
        if self.known is None:
            return np.zeros(self.n_bins, dtype=bool)
        return np.all(np.isfinite(self.known), axis=1)

    @property
    def n_bins(self) -> int:
        """Number of bins (platform poses to estimate)."""
        return int(self.t.shape[0])

    def subset(self, index: np.ndarray) -> PoseSamples:
        """The bins ``index`` (indices or mask), ``distinct`` recounted."""
        pos = self.position[index]
        return PoseSamples(
            t=self.t[index], position=pos,
            tension=None if self.tension is None else self.tension[index],
            count=self.count[index], rest=self.rest[index], sigma_within=self.sigma_within,
            n_samples=int(self.count[index].sum()), distinct=0, rest_tol=self.rest_tol,
            known=None if self.known is None else self.known[index])


def bin_motion(robot: Robot, sigma: float) -> float:
    """Largest length change [m] within a motion bin: the mean of the lengths over a bin that
    moves by ``rho`` differs from the lengths at its mean pose by about ``rho^2 / (8 l)``
    (``l`` a short cable, a quarter of the anchors' spread), kept below a fifth of the noise
    ``sigma`` of one sample; at least 1 mm, at most :data:`MAX_BIN_MOTION`."""
    a = robot.anchors
    short = 0.25 * float(np.max(np.ptp(a, axis=0)))
    return float(np.clip(np.sqrt(8.0 * short * 0.2 * max(sigma, 1e-7)), 1e-3, MAX_BIN_MOTION))


def distinct_poses(lengths: np.ndarray, resolution: float = DISTINCT_RESOLUTION) -> int:
    """Number of distinct poses among rows of cable lengths (B, n) [m]: occupied cells of a
    grid of ``resolution`` in length space."""
    if lengths.shape[0] == 0:
        return 0
    cells = np.floor(lengths / resolution).astype(np.int64)
    return int(np.unique(cells, axis=0).shape[0])


def _rest_tolerance(e: np.ndarray) -> float:
    """Sample-to-sample motion [m] below which the platform rests: 5 noise sigmas, the noise
    from the second differences of the lengths (robust), within 1 um and 2 mm."""
    if e.shape[0] < 3:
        return 1e-6
    d2 = np.abs(np.diff(e, 2, axis=0))
    sigma = float(np.max(np.median(d2, axis=0))) / (0.6745 * np.sqrt(6.0))
    return float(np.clip(5.0 * sigma, 1e-6, 2e-3))


def _segments(e: np.ndarray, tol: float) -> np.ndarray:
    """Start index of every run of samples whose consecutive lengths differ by <= ``tol``."""
    step = np.max(np.abs(np.diff(e, axis=0)), axis=1) if e.shape[0] > 1 else np.zeros(0)
    return np.flatnonzero(np.r_[True, step > tol])


def pose_samples(run: Run, robot: Robot, *, max_bins: int = MAX_BINS,
                 rest_tol: float | None = None) -> PoseSamples:
    """Bin the cable-state samples of ``run`` (see the module docstring).

    Parameters
    ----------
    run : Run
        Cable state in ``robot``'s cable order (its pose stream is not used).
    robot : Robot
        Nominal robot: converts spool readings to metres for the binning rules.
    max_bins : int
        Largest number of bins of a continuous run.
    rest_tol : float, optional
        Sample-to-sample motion [m] that still counts as resting (default: from the data).

    Returns
    -------
    PoseSamples
    """
    t, raw = run.cable_t, run.length
    N = t.shape[0]
    e = encoder_lengths(robot, raw)
    tol = _rest_tolerance(e) if rest_tol is None else float(rest_tol)
    starts = _segments(e, tol)
    ends = np.r_[starts[1:], N]
    size = ends - starts
    span = np.max(np.maximum.reduceat(e, starts, axis=0) - np.minimum.reduceat(e, starts, axis=0),
                  axis=1)
    rest_seg = (size >= 2) & (span <= 4.0 * tol)
    # samples that are not in a rest segment are moving: group them into motion bins
    moving = np.ones(N, dtype=bool)
    for s, n_s, r in zip(starts, size, rest_seg, strict=True):
        if r:
            moving[s:s + n_s] = False
    n_rest = int(rest_seg.sum())
    n_moving = int(moving.sum())
    budget = max(max_bins - n_rest, 1)
    group = max(1, int(np.ceil(n_moving / budget)))
    if group > 1 and n_moving > 1:
        mv = np.flatnonzero(moving)
        step = np.median(np.max(np.abs(np.diff(e[mv], axis=0)), axis=1))
        group = max(1, min(group, int(bin_motion(robot, tol / 5.0) / max(step, 1e-12))))
    # bin labels in time order: each rest segment one bin, moving stretches cut every `group`
    label = np.empty(N, dtype=np.int64)
    first = np.zeros(N, dtype=bool)
    first[starts[rest_seg]] = True
    mv_idx = np.flatnonzero(moving)
    if mv_idx.size:
        stretch_start = np.r_[True, np.diff(mv_idx) > 1]
        stretch_id = np.cumsum(stretch_start) - 1
        pos_in = np.arange(mv_idx.size) - np.flatnonzero(stretch_start)[stretch_id]
        first[mv_idx[pos_in % group == 0]] = True
    label = np.cumsum(first) - 1
    B = int(label[-1]) + 1 if N else 0
    count = np.bincount(label, minlength=B)
    bstart = np.flatnonzero(first)

    def mean(x: np.ndarray) -> np.ndarray:
        return np.add.reduceat(x, bstart, axis=0) / count[:, None]

    tb = np.add.reduceat(t, bstart) / count
    pos = mean(raw)
    em = mean(e)
    # a load cell the reader masked (dead): no force rows (the lengths stand alone)
    tension = (None if run.tension is None or not np.isfinite(run.tension).all()
               else mean(run.tension))
    rest = np.zeros(B, dtype=bool)
    rest[label[starts[rest_seg]]] = True
    # scatter of single samples inside bins: about the mean at rest, about a line in time
    # (the mean plus a slope) while moving
    dev = e - em[label]
    tt = t - tb[label]
    stt = np.add.reduceat(tt * tt, bstart)
    slope = (np.add.reduceat(tt[:, None] * dev, bstart, axis=0)
             / np.where(stt > 0, stt, 1.0)[:, None])
    fitted = np.where(rest[label][:, None], 0.0, slope[label] * tt[:, None])
    ss = np.add.reduceat((dev - fitted) ** 2, bstart, axis=0)
    dof = count - np.where(rest, 1, 2)
    use = dof >= 2
    if np.any(use):
        sigma_w = np.sqrt(ss[use].sum(axis=0) / dof[use].sum())
    else:
        sigma_w = np.zeros(e.shape[1])
    known = None
    if run.pose_t.size:
        # a sparse pose stream (a few known poses, e.g. home): the bin holding the cable sample
        # nearest to each pose stamp has that position
        dt = float(np.median(np.diff(t))) if N > 1 else 1.0
        k = np.clip(np.searchsorted(t, run.pose_t), 1, max(N - 1, 1))
        k = np.where(np.abs(t[k - 1] - run.pose_t) <= np.abs(t[k] - run.pose_t), k - 1, k)
        near = np.abs(t[k] - run.pose_t) <= 0.5 * dt
        known = np.full((B, run.dimension), np.nan)
        known[label[k[near]]] = run.pose[near]
    return PoseSamples(t=tb, position=pos, tension=tension, count=count, rest=rest,
                       sigma_within=sigma_w, n_samples=int(N), distinct=distinct_poses(em),
                       rest_tol=tol, known=known)


__all__ = ["DISTINCT_RESOLUTION", "MAX_BINS", "MAX_BIN_MOTION", "PoseSamples", "bin_motion",
           "distinct_poses",
           "pose_samples"]
