"""Unbounded cables (tension_max = inf) round-trip; non-numeric bounds raise RobotFileError."""

from __future__ import annotations

import math

import pytest

from cableid.errors import RobotFileError
from cableid.io.robotfile import load_robot, robots_equal, save_robot
from cableid.model.robot import Cable, Robot


def test_unbounded_tension_max_round_trips(tmp_path):
    cables = tuple(Cable(name=f"c{i}", anchor=a) for i, a in enumerate([[0, 0], [1, 0], [0, 1]]))
    robot = Robot(name="x", dimension=2, mass=1.0, gravity=[0.0, 0.0], cables=cables)
    path = save_robot(robot, tmp_path / "r.toml")
    assert "tension_max = inf" in path.read_text()
    back = load_robot(path)
    assert all(math.isinf(t) for t in back.tension_max)
    assert robots_equal(robot, back)


@pytest.mark.parametrize("bad", ["abc", float("nan"), -math.inf, True])
def test_tension_max_must_be_a_number_or_inf(bad):
    with pytest.raises(RobotFileError, match="tension_max"):
        Cable(name="a", anchor=[0.0, 0.0], tension_max=bad)
