"""The robot drives straight, turns in place, stops at walls and stays upright."""

import numpy as np
import pytest

from mjexplore.robot import RobotParams
from mjexplore.simulation import Simulation
from mjexplore.spawn import Pose2D
from mjexplore.world import build_world


@pytest.fixture(scope="module")
def one_robot(box_grid):
    return build_world(box_grid, 1, poses=[Pose2D(2.0, 4.0, 0.0)])


def drive(sim, v, w, seconds):
    sim.step(np.array([sim.world.robot_params.wheel_speeds(v, w)]), seconds)
    return sim.true_poses()[0]


def test_wheel_speed_limits_and_inverse():
    p = RobotParams()
    for v, w in [(0.5, 0.0), (0.0, 1.5), (0.3, -0.7)]:
        assert p.twist(*p.wheel_speeds(v, w)) == pytest.approx((v, w))
    # Over the limits: the turn rate is capped, and the speed yields to keep the turn.
    v, w = p.twist(*p.wheel_speeds(5.0, 10.0))
    assert w == pytest.approx(p.max_turn_rate_radps)
    assert abs(v) + abs(w) * p.track_width_m / 2 <= p.max_speed_mps + 1e-9
    with pytest.raises(ValueError, match="wheel_radius_m"):
        RobotParams(wheel_radius_m=0.0)


def test_drives_two_metres_straight(one_robot):
    sim = Simulation(one_robot)
    for _ in range(100):
        x, y, yaw = drive(sim, 0.5, 0.0, 0.1)
        if x >= 4.0:
            break
    assert x == pytest.approx(4.0, abs=0.06)
    assert abs(y - 4.0) < 0.02 and abs(yaw) < 0.01  # no drift
    assert sim.time_s < 5.0  # ~4 s at 0.5 m/s plus the acceleration
    assert sim.collisions[0] == 0
    # Odometry from the wheels agrees with the truth when nothing slips.
    assert np.allclose(sim.odometry[0], sim.true_poses()[0], atol=0.02)


def test_turns_in_place(one_robot):
    sim = Simulation(one_robot)
    drive(sim, 0.0, 1.0, 1.0)
    x, y, yaw = drive(sim, 0.0, 1.0, 1.0)
    assert np.hypot(x - 2.0, y - 4.0) < 0.01
    assert yaw == pytest.approx(2.0, abs=0.15)  # 2 s at 1 rad/s, less the spin-up
    x, y, yaw = drive(sim, 0.0, -1.0, 2.0)
    assert np.hypot(x - 2.0, y - 4.0) < 0.01


def test_stops_at_a_wall_without_passing_or_flipping(one_robot):
    sim = Simulation(one_robot)
    x, y, yaw = drive(sim, 1.0, 0.0, 12.0)  # full speed into the wall at x = 11
    radius = one_robot.robot_params.body_radius_m
    assert 11.0 - radius - 0.05 < x < 11.0 - radius + 0.01
    assert sim.collisions[0] == 1  # one contact onset, however long it pushes
    tilt = np.degrees(np.arccos(sim.data.xmat[one_robot.robots[0].base_body, 8]))
    assert tilt < 5
