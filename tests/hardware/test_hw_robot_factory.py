"""``hardware.robots.factory.make_robot``: the one place a robot is made by name."""

import numpy as np
import pytest

from hardware.robots.factory import make_robot
from hardware.robots.sim import LinearJoints
from hardware.robots.twin import OpenWristTwin
from lqrl.errors import InputError


def test_the_twin_takes_its_seed_period_and_options():
    robot = make_robot("twin", seed=3, dt=2e-3, options={"sensor": "current"})
    assert isinstance(robot, OpenWristTwin)
    assert robot.dt == 2e-3 and robot.sensor == "current"
    same = OpenWristTwin(seed=3, dt=2e-3, sensor="current")
    for r in (robot, same):
        r.enable()
        r.write(np.array([0.2, -0.1, 0.05]))
        r.advance()
    np.testing.assert_array_equal(robot.read().tau_h, same.read().tau_h)  # the seeded noise


def test_linear_is_the_plant_it_is_given():
    robot = make_robot("linear", seed=0, dt=1e-3, plant=([0.01, 0.02, 0.03], [0.1, 0.1, 0.1]))
    assert isinstance(robot, LinearJoints) and robot.n_joints == 3 and robot.dt == 1e-3
    with pytest.raises(InputError, match="needs its plant"):
        make_robot("linear", seed=0, dt=1e-3)


def test_an_unknown_robot_is_one_line():
    with pytest.raises(InputError) as info:
        make_robot("puma", seed=0, dt=1e-3)
    assert str(info.value) == "unknown robot 'puma'; choose 'twin' or 'openwrist'"
