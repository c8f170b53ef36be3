"""The robot drives straight, turns in place, stops at walls and stays upright."""

import numpy as np
import pytest

from mjexplore.world.robot import RobotParams
from mjexplore.sim.physics import Simulation
from mjexplore.world.spawn import Pose2D
from mjexplore.world.builder import build_world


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


def _collide(m, g1, g2) -> bool:
    """MuJoCo's contype/conaffinity rule for a geom pair."""
    return bool((m.geom_contype[g1] & m.geom_conaffinity[g2]) or (m.geom_contype[g2] & m.geom_conaffinity[g1]))


def test_only_chassis_meet_walls_and_teammates_and_wheels_only_the_floor(box_grid):
    import mujoco

    world = build_world(box_grid, 2, poses=[Pose2D(2.0, 4.0, 0.0), Pose2D(5.0, 4.0, 0.0)])
    m = world.physics_model

    def gid(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)

    floor, wall = gid("floor"), world.wall_geom_adr
    for r, other in (("r0/", "r1/"), ("r1/", "r0/")):
        chassis, other_chassis = gid(r + "chassis"), gid(other + "chassis")
        assert _collide(m, chassis, wall) and _collide(m, chassis, other_chassis) and _collide(m, chassis, floor)
        for part in ("left_wheel", "right_wheel", "caster_front", "caster_rear"):
            g = gid(r + part)
            assert _collide(m, g, floor)
            assert not _collide(m, g, wall) and not _collide(m, g, other_chassis) and not _collide(m, g, gid(other + part))
        for drawn in ("left_wheel_visual", "right_wheel_visual", "nose"):
            assert not any(_collide(m, gid(r + drawn), g) for g in range(m.ngeom))


def test_wandering_teammates_stay_upright_on_a_crowded_map():
    """Four wanderers bumping into each other on Berlin: a wheel sphere once rode up a teammate's chassis
    here and flipped its robot at 13.5 s (PhysicsError); the collision bits keep wheels off chassis."""
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.navigation.wander import wander_wheel_speeds

    world = build_world(resolve_map("Berlin_1_256"), 4, seed=0)
    sim = Simulation(world)
    for _ in range(200):
        sim.step(wander_wheel_speeds(sim.scans, world.robot_params), 0.1)  # raises PhysicsError on a flip
    tilt = np.degrees(np.arccos(sim.data.xmat[[h.base_body for h in world.robots], 8]))
    assert (tilt < 10).all()
