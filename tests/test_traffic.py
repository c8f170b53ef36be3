"""Right of way between teammates (`give_way`) and standing teammates as obstacles (`blockers`)."""

import numpy as np
import pytest

from mjexplore.world.robot import RobotParams
from mjexplore.navigation.traffic import TrafficConfig, blockers, give_way, right_of_way

P = RobotParams()
GO = P.wheel_speeds(0.8, 0.0)


def poses(*rows):
    return np.array(rows, dtype=np.float64)


def run(p, moving=(True, True), config=TrafficConfig()):
    wheels = np.array([GO] * len(p))
    return give_way(p, wheels, np.array(moving), P, config)


def test_robots_far_apart_keep_their_commands():
    out = run(poses((0, 0, 0), (5, 0, 0)))
    np.testing.assert_allclose(out, [GO, GO])


def test_a_robot_waits_for_a_teammate_with_priority_ahead():
    # Robot 1 is 0.3 m behind robot 0 (gap between bodies 0.3 - 0.4 < 0), both heading +x; robot 0 goes first.
    out = run(poses((1.0, 0, 0), (0.3, 0, 0)))
    np.testing.assert_allclose(out[0], GO)
    np.testing.assert_allclose(out[1], 0.0)


def test_the_robot_with_priority_keeps_going_behind_a_teammate():
    """Priority alone decides: robot 0 right behind robot 1 keeps its command (in physics it nudges robot 1 on;
    in the kinematic backend it is blocked until robot 1 moves away)."""
    out = run(poses((0.0, 0, 0), (2 * P.body_radius_m + 0.1, 0, 0)))
    np.testing.assert_allclose(out, [GO, GO])


def test_nose_to_nose_the_lower_priority_robot_backs_off():
    out = run(poses((0.0, 0, 0), (2 * P.body_radius_m + 0.2, 0, np.pi)))
    np.testing.assert_allclose(out[0], GO)
    np.testing.assert_allclose(out[1], P.wheel_speeds(-TrafficConfig().back_off_mps, 0.0))


def test_a_standing_teammate_is_not_waited_for_but_planned_around():
    p = poses((0.0, 0, 0), (0.5, 0, 0), (2.0, 0, 0), (9.0, 0, 0))
    moving = np.array([True, False, False, True])
    out = give_way(p, np.array([GO] * 4), moving, P)
    np.testing.assert_allclose(out[0], GO)
    near = blockers(p, moving, 3.0)
    np.testing.assert_allclose(near[0], [[0.5, 0.0], [2.0, 0.0]])  # robots 1 and 2 stand within 3 m of robot 0
    assert near[3].shape == (0, 2)
    assert len(near[1]) == 1 and near[1][0] == pytest.approx([2.0, 0.0])  # a robot is never its own blocker


def test_nobody_blocks_while_every_robot_drives():
    poses = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.6, 0.0]])
    near = blockers(poses, np.ones(3, dtype=bool), 3.0)
    assert len(near) == 3 and all(b.shape == (0, 2) for b in near)
    near = blockers(poses, np.array([True, False, True]), 3.0)
    np.testing.assert_array_equal(near[0], [[0.5, 0.0]])
    assert near[1].shape == (0, 2)


def test_right_of_way_says_whom_each_robot_gave_way_to():
    p = poses((1.0, 0, 0), (0.3, 0, 0), (9.0, 0, 0))
    wheels, yielded = right_of_way(p, np.array([GO] * 3), np.ones(3, dtype=bool), P)
    assert yielded.tolist() == [-1, 0, -1]
    np.testing.assert_allclose(wheels, give_way(p, np.array([GO] * 3), np.ones(3, dtype=bool), P))
    nose_to_nose = poses((0.0, 0, 0), (2 * P.body_radius_m + 0.2, 0, np.pi))
    assert right_of_way(nose_to_nose, np.array([GO] * 2), np.ones(2, dtype=bool), P)[1].tolist() == [-1, 0]
    far = poses((0.0, 0, 0), (5.0, 0, 0))
    assert right_of_way(far, np.array([GO] * 2), np.ones(2, dtype=bool), P)[1].tolist() == [-1, -1]
