"""Reference trajectories: positions, derivatives by finite differences, thesis eq. 3.38."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cableid.errors import SimulationError
from cableid.simulation import Excitation, MultiSine, SetPoint, StopGo

T = np.linspace(0.0, 20.0, 20001)


@pytest.mark.parametrize("traj", [
    Excitation(),
    MultiSine.default(np.array([0.0, -2.0]), radius=2.0, seed=3),
    StopGo(np.array([[0.0, 0.0], [3.0, -3.0], [-2.0, -4.0], [1.0, 1.0]]), move=3.0, dwell=1.0),
], ids=["excitation", "multisine", "stopgo"])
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
