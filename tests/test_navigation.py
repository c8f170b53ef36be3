"""Waypoint controller and closed-loop navigation in the physics world."""

import json

import numpy as np
import pytest

from mjexplore.app.cli import main
from mjexplore.navigation.control import ControllerConfig, Status, WaypointController
from mjexplore.errors import MjexploreError
from mjexplore.app.goto import goto
from mjexplore.maps import parse_ascii
from mjexplore.world.robot import RobotParams
from mjexplore.world.spawn import Pose2D
from mjexplore.world.builder import build_world

ROBOT = RobotParams()

# Start on the left; the goal is behind the dividing wall, through a door at the bottom.
BEHIND_A_WALL = """
############
#....#.....#
#....#.....#
#....#.....#
#....#.....#
#..........#
#..........#
############
"""

SEALED = """
#########
#...#...#
#...#...#
#...#...#
#########
"""


def test_controller_steers_towards_the_path_and_respects_limits():
    ctl = WaypointController(ROBOT)
    ctl.set_path(np.array([[5.0, 0.0]]), 0.0)
    straight = ctl.command(np.array([0.0, 0.0, 0.0]), 0.0)
    assert straight.status is Status.DRIVING and straight.linear_mps > 0.5 and abs(straight.angular_radps) < 1e-9
    left = ctl.command(np.array([0.0, 0.0, -0.5]), 0.1)  # heading right of the goal: turn left
    assert left.angular_radps > 0 and left.linear_mps > 0
    behind = ctl.command(np.array([0.0, 0.0, np.pi]), 0.2)  # facing away: turn in place
    assert behind.linear_mps == 0.0 and abs(behind.angular_radps) == pytest.approx(ROBOT.max_turn_rate_radps)
    for cmd in (straight, left, behind):
        wl, wr = cmd.wheels_radps
        assert max(abs(wl), abs(wr)) <= ROBOT.max_wheel_speed_radps + 1e-9


def test_controller_reaches_and_detects_stuck():
    cfg = ControllerConfig(goal_tolerance_m=0.3, stuck_time_s=2.0)
    ctl = WaypointController(ROBOT, cfg)
    ctl.set_path(np.array([[1.0, 0.0], [3.0, 0.0]]), 0.0)
    assert ctl.command(np.array([2.8, 0.05, 0.0]), 0.0).status is Status.REACHED
    ctl.set_path(np.array([[1.0, 0.0], [3.0, 0.0]]), 0.0)
    statuses = [ctl.command(np.array([0.0, 0.0, 0.0]), t).status for t in np.arange(0.0, 3.0, 0.1)]
    assert statuses[0] is Status.DRIVING and statuses[-1] is Status.STUCK
    assert WaypointController(ROBOT).command(np.zeros(3), 0.0).status is Status.IDLE


def test_robot_reaches_a_goal_behind_a_wall_without_collisions():
    grid = parse_ascii(BEHIND_A_WALL, name="behind")
    world = build_world(grid, 1, poses=[Pose2D(2.5, 5.5, 0.0)])
    result = goto(world, (8.5, 5.5), time_limit_s=60.0)
    assert result.reached and result.reason == "reached"
    assert result.collisions == 0
    assert result.sim_time_s < 40.0  # ~11 m of path at up to 0.8 m/s
    assert result.path_length_m > 9.0  # it went round the wall, not through it


def test_goto_is_deterministic():
    grid = parse_ascii(BEHIND_A_WALL, name="behind")
    world = build_world(grid, 1, poses=[Pose2D(2.5, 5.5, 0.0)])
    assert goto(world, (8.5, 5.5), seed=1).to_dict() | {"wall_time_s": 0} == goto(
        world, (8.5, 5.5), seed=1).to_dict() | {"wall_time_s": 0}


def test_invalid_and_unreachable_goals_are_clear_errors():
    world = build_world(parse_ascii(SEALED, name="sealed"), 1, poses=[Pose2D(2.5, 2.5, 0.0)])
    with pytest.raises(MjexploreError, match="unreachable"):
        goto(world, (6.5, 2.5))
    with pytest.raises(MjexploreError, match="inside a wall"):
        goto(world, (4.5, 2.5))
    with pytest.raises(MjexploreError, match="outside the map"):
        goto(world, (20.0, 2.5))


def test_goto_cli_prints_the_contract(capsys):
    assert main(["goto", "tiny/two_rooms", "--start", "2.5,4.5", "--goal", "9.5,4.5"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= {"reached", "sim_time_s", "path_length_m", "collisions", "reason"}
    assert result["reached"] is True
    assert main(["goto", "tiny/two_rooms", "--start", "2.5,4.5", "--goal", "nope"]) == 2
    assert "--goal must be X,Y" in capsys.readouterr().err


def test_speed_scale_reads_the_costmap_cell_the_robot_is_on():
    """The compiled lookup against `GridMap.world_to_cell` on cell edges, inside and outside the map."""
    from mjexplore.maps.grid import GridMap
    from mjexplore.navigation.navigator import _speed_scale_at
    from mjexplore.planning import Costmap

    rng = np.random.default_rng(0)
    frame = GridMap(np.zeros((7, 9), dtype=bool), 0.25, (-1.0, 2.0))
    cost = rng.uniform(0.0, 12.0, size=(7, 9)).astype(np.float32)
    cost[3, 4] = np.inf
    cm = Costmap(traversable=np.isfinite(cost), cost=cost, frame=frame)
    weight = 10.0
    xs = np.concatenate([-1.0 + 0.25 * np.arange(-2, 12), rng.uniform(-2.0, 2.5, 40)])
    ys = np.concatenate([2.0 + 0.25 * np.arange(-2, 12), rng.uniform(1.0, 4.5, 40)])
    for x, y in zip(xs, ys):
        row, col = frame.world_to_cell(float(x), float(y))
        if not frame.in_bounds(row, col):
            expected = 1.0
        elif not np.isfinite(cost[row, col]):
            expected = 0.4
        else:
            expected = 1.0 - 0.6 * min(float(cost[row, col]) / weight, 1.0)
        assert _speed_scale_at(cm.cost, -1.0, 2.0, 0.25, float(x), float(y), weight) == expected


def test_a_robot_going_back_and_forth_on_one_goal_is_stuck():
    """Dithering 1.2 m back and forth looks like progress to the controller (it leaves its 0.3 m disc each
    time); the navigator gives the goal up once the robot has not left a 2 m disc for dither_time_s."""
    from mjexplore.mapping.occupancy import OccupancyMap
    from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus

    grid = parse_ascii("\n".join(["#" * 30] + ["#" + "." * 28 + "#"] * 6 + ["#" * 30]), name="hall")
    occ = OccupancyMap.for_grid(grid)
    nav = Navigator(ROBOT, NavigatorConfig(dither_time_s=20.0))
    assert nav.set_goal((27.0, 4.0), occ, np.array([3.0, 4.0, 0.0]), 0.0) is NavStatus.DRIVING
    statuses = []
    for k in range(300):  # 30 s at 10 Hz, between x = 3 and 4.2
        x = 3.0 + 1.2 * abs(((k / 40.0) % 2.0) - 1.0)
        statuses.append(nav.update(np.array([x, 4.0, 0.0]), occ, 0.1 * k).status)
    first = statuses.index(NavStatus.STUCK)
    assert 20.0 < 0.1 * first < 21.0 and set(statuses[:first]) == {NavStatus.DRIVING}
    nav.set_goal((27.0, 4.0), occ, np.array([3.0, 4.0, 0.0]), 30.0)
    for k in range(280):  # a robot that really drives on is never stuck so
        assert nav.update(np.array([3.0 + 0.08 * k, 4.0, 0.0]), occ, 30.0 + 0.1 * k).status is NavStatus.DRIVING


def _known_hall():
    """A 28 x 6 m hall whose walls the robot's map already knows (0.25 m cells)."""
    from mjexplore.mapping.occupancy import OccupancyMap

    grid = parse_ascii("\n".join(["#" * 30] + ["#" + "." * 28 + "#"] * 6 + ["#" * 30]), name="hall")
    frame = OccupancyMap.for_grid(grid).frame
    fine = np.repeat(np.repeat(grid.occupied, 4, axis=0), 4, axis=1)
    return OccupancyMap(frame, logodds=np.where(fine, 3.0, -2.0).astype(np.float32))


def test_a_robot_jammed_against_a_wall_backs_off_towards_its_path():
    """Pressed on the hall's top wall (its face at y = 7) and nosed into it, the robot is told to drive on but
    does not move: after jam_time_s it reverses, turning towards its path, for unjam_s, then drives again;
    the fourth jam on one goal gives the goal up, stuck since that jam began."""
    from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus

    occ = _known_hall()
    cfg = NavigatorConfig(jam_time_s=2.0, unjam_s=1.5)
    nav = Navigator(ROBOT, cfg)
    pinned = np.array([5.0, 6.83, 0.16])
    assert nav.set_goal((20.0, 6.0), occ, pinned, 0.0) is NavStatus.DRIVING
    outs = [nav.update(pinned, occ, 0.1 * k) for k in range(36)]
    forward = [0.5 * (o.wheels_radps[0] + o.wheels_radps[1]) for o in outs]
    assert all(v > 0 for v in forward[:20])  # pushing on for 2 s
    assert all(v < 0 for v in forward[20:35])  # backing off for 1.5 s
    left, right = outs[25].wheels_radps
    assert right < left  # nose turned clockwise, away from the wall, towards the path below
    assert forward[35] > 0 and nav.stuck_count == 1
    statuses = [nav.update(pinned, occ, 3.6 + 0.1 * k).status for k in range(150)]
    first = statuses.index(NavStatus.STUCK)
    assert nav.stuck_count == 4 and set(statuses[:first]) == {NavStatus.DRIVING}
    assert first * 0.1 + 3.6 - nav.stuck_since_s == pytest.approx(2.0, abs=0.15)


def test_a_robot_moving_along_a_wall_or_turning_on_the_spot_is_not_jammed():
    from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus

    occ = _known_hall()
    nav = Navigator(ROBOT, NavigatorConfig(jam_time_s=2.0))
    nav.set_goal((20.0, 6.83), occ, np.array([5.0, 6.83, 0.0]), 0.0)
    for k in range(100):  # close to the wall but driving on at 0.3 m/s
        out = nav.update(np.array([5.0 + 0.03 * k, 6.83, 0.0]), occ, 0.1 * k)
        assert out.status is NavStatus.DRIVING and sum(out.wheels_radps) >= 0  # never backing off
    nav.set_goal((3.0, 6.5), occ, np.array([5.0, 6.83, 0.0]), 10.0)
    for k in range(30):  # the goal is behind it: it turns in place, which is no jam
        out = nav.update(np.array([5.0, 6.83, 0.0]), occ, 10.0 + 0.1 * k)
        assert out.wheels_radps[0] == pytest.approx(-out.wheels_radps[1])


def test_a_robot_waiting_for_a_teammate_near_a_wall_is_not_jammed():
    """Standing still because the right-of-way rule overrode its commands (`Navigator.held`) is no jam."""
    from mjexplore.navigation.navigator import Navigator, NavigatorConfig, NavStatus

    occ = _known_hall()
    nav = Navigator(ROBOT, NavigatorConfig(jam_time_s=2.0))
    pinned = np.array([5.0, 6.83, 0.16])
    nav.set_goal((20.0, 6.0), occ, pinned, 0.0)
    nav.held = True
    for k in range(50):
        out = nav.update(pinned, occ, 0.1 * k)
        assert out.status is NavStatus.DRIVING and sum(out.wheels_radps) > 0 and nav.stuck_count == 0
