"""Reference trajectories: positions, derivatives by finite differences, thesis eq. 3.38, the
numpy maths against its compiled twin, the named trajectories sized to a robot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import THESIS_3_ACTUAL, make_robot

from cableid.errors import SimulationError, SimulationInputError
from cableid.simulation import Excitation, MultiSine, SetPoint, Spiral, StopGo
from cableid.simulation import _kernel as K
from cableid.simulation.trajectories import (
    as_trajectory,
    named_trajectory,
    workspace_centre,
    workspace_radius,
)

T = np.linspace(0.0, 20.0, 20001)
SPACE = make_robot([[-5, -5, 0], [5, -5, 0], [0, 5, 0], [0, 0, 8]], name="s")

KINDS = {
    "excitation": (Excitation(), 2),
    "excitation-3d": (Excitation(z=1.5), 3),
    "spiral": (Spiral(np.array([0.8, -4.3]), 2.0, 0.9, 30.0), 2),
    "spiral-3d": (Spiral(np.array([0.0, 0.0, 1.0]), 1.0, 1.2, 20.0, 0.6, 0.7), 3),
    "multisine": (MultiSine.default(np.array([0.0, -2.0]), radius=2.0, seed=3), 2),
    "multisine-plain": (named_trajectory("multisine", SPACE, duration=20.0, seed=4), 3),
    "stopgo": (StopGo(np.array([[0.0, 0.0], [3.0, -3.0], [-2.0, -4.0], [1.0, 1.0]]),
                      move=3.0, dwell=1.0), 2),
    "setpoint": (SetPoint(np.array([6.0, -10.0])), 2),
}


@pytest.mark.parametrize("name", list(KINDS))
def test_numpy_maths_equals_the_compiled_kernel(name):
    traj, d = KINDS[name]
    t = np.linspace(0.0, 25.0, 2501)  # past the stop-go's last way-point too
    kind, tp, wp = traj.kernel_params(d)
    for ours, kernels in zip(traj.evaluate(t, d), K.traj_many(t, kind, tp, wp, d), strict=True):
        np.testing.assert_allclose(ours, kernels, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("traj", [
    Excitation(),
    MultiSine.default(np.array([0.0, -2.0]), radius=2.0, seed=3),
    StopGo(np.array([[0.0, 0.0], [3.0, -3.0], [-2.0, -4.0], [1.0, 1.0]]), move=3.0, dwell=1.0),
    Spiral(np.array([0.8, -4.3]), 2.0, 0.9, 30.0),
], ids=["excitation", "multisine", "stopgo", "spiral"])
def test_derivatives_match_finite_differences(traj):
    p, v, a = traj.evaluate(T, 2)
    dt = T[1] - T[0]
    np.testing.assert_allclose(np.gradient(p, dt, axis=0)[2:-2], v[2:-2], atol=1e-4)
    np.testing.assert_allclose(np.gradient(v, dt, axis=0)[2:-2], a[2:-2], atol=5e-3)


def test_excitation_is_eq_3_38():
    p, _, _ = Excitation().evaluate(np.array([0.0, 0.5, 10.0]), 2)
    c = 0.024 * 9.0
    np.testing.assert_allclose(p[0], [0.83, -4.33])
    np.testing.assert_allclose(p[1], [0.83 + c * 0.5 * math.cos(math.pi / 2),
                                      -4.33 + c * 0.5 * math.sin(math.pi / 2)], atol=1e-12)
    np.testing.assert_allclose(p[2], [0.83 + c * 10.0, -4.33], atol=1e-12)


def test_stopgo_rests_at_every_waypoint_and_setpoint_is_constant():
    wp = np.array([[0.0, 0.0], [3.0, -3.0], [-2.0, -4.0]])
    tr = StopGo(wp, move=3.0, dwell=1.0)
    p, v, a = tr.evaluate(np.array([3.5, 7.5, 100.0]), 2)
    np.testing.assert_allclose(p, wp[[1, 2, 2]])
    assert np.abs(v).max() == 0.0 and np.abs(a).max() == 0.0
    assert tr.duration == 8.0
    p, v, _ = SetPoint(np.array([6.0, -10.0])).evaluate(np.array([0.0, 3.0]), 2)
    np.testing.assert_allclose(p, [[6.0, -10.0]] * 2)
    with pytest.raises(SimulationError, match="target has 3"):
        SetPoint(np.array([1.0, 2.0, 3.0])).kernel_params(2)


def test_named_trajectories_are_sized_to_the_robot():
    robot = make_robot(THESIS_3_ACTUAL)
    c, R = workspace_centre(robot), workspace_radius(robot)
    assert R == pytest.approx(0.2 * np.linalg.norm(robot.anchors[2] - c))  # 3.67 m
    for name, kind in (("excitation", Spiral), ("multisine", MultiSine), ("stopgo", StopGo)):
        traj = named_trajectory(name, robot, duration=60.0, seed=1)
        assert isinstance(traj, kind)
        p, _, _ = traj.evaluate(np.linspace(0, 60, 601), 2)
        # within the radius R (the multi-sine's amplitudes add up to 0.9 R per axis)
        assert np.linalg.norm(p - c, axis=1).max() < 1.25 * R
    with pytest.raises(SimulationInputError, match="trajectory must be one of"):
        named_trajectory("circle", robot, duration=10.0)
    with pytest.raises(SimulationInputError, match="trajectory must be one of"):
        as_trajectory(3.0, robot, duration=10.0)  # type: ignore[arg-type]
