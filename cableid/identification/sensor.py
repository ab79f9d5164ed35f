"""The kinematic block of the pose-based fit for encoders behind spools (rad or counts).

:class:`EncoderKinematicBlock` is :class:`~cableid.identification.blocks.KinematicBlock` with
the encoder reading turned into cable length by the one cable model
(:func:`cableid.model.cable_model.encoder_to_length`) at the current ``theta``, whose layout may
hold the spool groups ``spool_radius`` / ``spool_buildup`` (:mod:`~.priors`): residual
``|a_i - p| - (payout_i(position; radius_i, buildup_i) / line_count_i + o_i)``, Jacobian columns
``-W dl/d radius`` and ``-W dl/d buildup`` beside the anchors' and offsets'.
"""

from __future__ import annotations

import numpy as np

from cableid.identification.blocks import KinematicBlock
from cableid.identification.layout import Layout
from cableid.identification.priors import robot_at
from cableid.model.cable_model import encoder_lengths, encoder_to_length_derivatives
from cableid.model.robot import Robot


class EncoderKinematicBlock(KinematicBlock):
    """Kinematic residuals with the encoder positions (rad / counts) through the spools.

    Parameters
    ----------
    p : ndarray, shape (N, d)
        Camera positions [m].
    position : ndarray, shape (N, n)
        Cable-state positions (m, or rad / counts for cables with a spool).
    layout : Layout
    sigma_p, sigma_e : float
    robot : Robot
        The nominal robot (its spools; the values ``theta`` does not hold).
    t : ndarray, optional
    """

    def __init__(self, p: np.ndarray, position: np.ndarray, layout: Layout, sigma_p: float,
                 sigma_e: float, robot: Robot, *, t: np.ndarray | None = None,
                 name: str = "kinematic",
                 motion: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__(p, encoder_lengths(robot, position), layout, sigma_p, sigma_e, t=t,
                         name=name, motion=motion)
        self.position = position
        self.robot = robot

    def _lengths(self, theta: np.ndarray, keep: np.ndarray):
        rob = robot_at(self.robot, self.layout, theta)
        return encoder_to_length_derivatives(rob, self.position[keep])

    def raw(self, theta: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        k = self.keep if keep is None else keep
        a = self.layout.get(theta, "anchors")
        geo = np.linalg.norm(a[None] - self.positions(theta)[k][:, None, :], axis=-1)
        return geo - self._lengths(theta, k).unstretched

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        J = super().jacobian(theta).reshape(-1, self.layout.n, self.layout.size)
        d = self._lengths(theta, self.keep)
        for g, deriv in (("spool_radius", d.spool_radius), ("spool_buildup", d.spool_buildup)):
            if g in self.layout:
                J[:, :, self.layout.slice(g)] = -self.W * deriv[:, None, :] / np.sqrt(self.tau)
        return J.reshape(-1, self.layout.size)


def kinematic_block(p: np.ndarray, position: np.ndarray, layout: Layout, sigma_p: float,
                    sigma_e: float, robot: Robot, *, t: np.ndarray | None = None,
                    motion: tuple[np.ndarray, np.ndarray] | None = None) -> KinematicBlock:
    """The kinematic block for ``robot``: through the spools where it has any (``motion``:
    the smoothed velocity and acceleration, for the pose latency)."""
    if robot.has_spools:
        return EncoderKinematicBlock(p, position, layout, sigma_p, sigma_e, robot, t=t,
                                     motion=motion)
    return KinematicBlock(p, position, layout, sigma_p, sigma_e, t=t, motion=motion)


__all__ = ["EncoderKinematicBlock", "kinematic_block"]
