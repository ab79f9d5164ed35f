"""Known-truth runs without a pose stream, for self-calibration: rest poses and sensor noise.

:func:`rest_pose_run` holds the platform of a "truth" robot at each of a list of poses for a
number of cable-state samples (Hangprinter users' data collection), the encoder reading of every
cable through the robot's own cable model (pulleys, spools, elastic stretch) with white length
noise and, for counting encoders, the rounding to whole counts. The run has no pose stream.
:func:`without_poses` drops the pose stream of any run (a continuous synthetic run, say).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from cableid.io.run import Run
from cableid.model.cable_model import cable_model_lengths, length_to_encoder
from cableid.model.robot import Robot
from cableid.simulation.sensors import T0_NS


def without_poses(run: Run) -> Run:
    """``run`` with its pose stream removed (what a log without motion capture holds)."""
    return replace(run, pose_t=np.empty(0), pose=np.empty((0, run.dimension)))


def rest_pose_run(truth: Robot, positions: np.ndarray, *, rotations: np.ndarray | None = None,
                  samples_per_pose: int = 1, rate: float = 10.0, dwell: float | None = None,
                  encoder_noise: float = 1e-4, tension: np.ndarray | None = None,
                  quantise: bool = True, seed: int = 0) -> Run:
    """A pose-free run that rests at each of ``positions`` in turn.

    Parameters
    ----------
    truth : Robot
        The robot that produces the readings (its anchors, offsets, spools are the truth).
    positions : ndarray, shape (K, d)
        Rest positions [m].
    rotations : ndarray, shape (K, d, d), optional
        Orientations of a rigid platform (default level).
    samples_per_pose : int
        Cable-state messages at each pose.
    rate : float
        Message rate [Hz] while resting.
    dwell : float, optional
        Time between two poses [s] (default: ``samples_per_pose / rate`` plus one period).
    encoder_noise : float
        White noise of each reading, as cable length [m].
    tension : ndarray, shape (K, n), optional
        Tensions at each pose [N] (logged as ``effort``; they also stretch elastic cables).
    quantise : bool
        Round counting encoders to whole counts.
    seed : int

    Returns
    -------
    Run
        ``K * samples_per_pose`` cable-state samples, no pose stream.
    """
    rng = np.random.default_rng(seed)
    P = np.asarray(positions, dtype=float)
    K, n = P.shape[0], truth.n_cables
    L = cable_model_lengths(truth, P, rotations)
    m = int(samples_per_pose)
    Lm = np.repeat(L, m, axis=0) + rng.normal(0.0, encoder_noise, (K * m, n))
    T = None if tension is None else np.repeat(np.asarray(tension, dtype=float), m, axis=0)
    position = length_to_encoder(truth, Lm, T)
    if quantise:
        counts = np.array([s is not None and s.encoder == "counts" for s in truth.spools])
        position[:, counts] = np.round(position[:, counts])
    step = (m + 1) / rate if dwell is None else float(dwell)
    t = (np.repeat(np.arange(K) * step, m) + np.tile(np.arange(m) / rate, K))
    return Run(t0_ns=T0_NS, cable_names=truth.cable_names, dimension=truth.dimension,
               pose_t=np.empty(0), pose=np.empty((0, truth.dimension)), cable_t=t,
               length=position, tension=T)


__all__ = ["T0_NS", "rest_pose_run", "without_poses"]
