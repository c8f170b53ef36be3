"""Properties of the kinematic backend's step, checked on generated commands (hypothesis) against closed forms
and limits: free arcs, splitting a step, speed and acceleration limits, walls."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mjexplore.maps import parse_ascii
from mjexplore.sim.kinematic import KinematicConfig, KinematicSimulation, wall_clearance
from mjexplore.world.builder import build_world
from mjexplore.world.spawn import Pose2D

from conftest import BOX

PROPERTY = settings(max_examples=30, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
TICK_S = 0.01
"""The model timestep: a step lasts whole ticks."""
CENTRE = (6.0, 4.0)
"""The box's centre, 3 m from every wall: a robot driving at most 1.5 m from it never meets one."""

yaws = st.floats(-np.pi, np.pi)
accels = st.one_of(st.just(np.inf), st.floats(0.5, 8.0))


@pytest.fixture(scope="module")
def box_world():
    return build_world(parse_ascii(BOX, name="box"), 1, poses=[Pose2D(*CENTRE, 0.0)])


@pytest.fixture(scope="module")
def limits(box_world):
    return box_world.robot_params


def sim_at(world, yaw=0.0, xy=CENTRE, accel=np.inf, angular_accel=np.inf):
    kc = KinematicConfig(max_accel_mps2=accel, max_angular_accel_radps2=angular_accel)
    sim = KinematicSimulation(world, kinematic=kc)
    sim.reset(poses=[Pose2D(*xy, yaw)])
    return sim


def wrapped(a):
    return np.arctan2(np.sin(a), np.cos(a))


def within_wheel_limits(rp, v, w):
    return bool(np.all(np.abs(rp.wheel_speeds(v, w)) <= rp.max_wheel_speed_radps))


@PROPERTY
@given(v=st.floats(-0.7, 0.7), w=st.floats(-1.5, 1.5), yaw=yaws, ticks=st.integers(1, 200))
def test_a_free_arc_is_the_closed_form_circle(box_world, limits, v, w, yaw, ticks):
    assume(within_wheel_limits(limits, v, w))
    sim = sim_at(box_world, yaw)
    t = ticks * TICK_S
    sim.step(np.array([limits.wheel_speeds(v, w)]), t, lidar=False)
    x0, y0 = CENTRE
    if abs(w) < 1e-9:
        expected = [x0 + v * t * np.cos(yaw), y0 + v * t * np.sin(yaw)]
    else:
        expected = [x0 + v / w * (np.sin(yaw + w * t) - np.sin(yaw)), y0 - v / w * (np.cos(yaw + w * t) - np.cos(yaw))]
    pose = sim.true_poses()[0]
    assert pose[:2] == pytest.approx(expected, abs=1e-9)
    assert wrapped(pose[2] - yaw - w * t) == pytest.approx(0.0, abs=1e-9)
    assert sim.distance_m[0] == pytest.approx(abs(v) * t, abs=1e-9)
    assert sim.collisions[0] == 0


@PROPERTY
@given(commands=st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=1, max_size=4),
       ticks=st.integers(2, 60), cut=st.floats(0.0, 1.0), accel=accels, angular_accel=accels, yaw=yaws)
def test_a_step_split_in_two_ends_where_the_whole_step_ends(box_world, commands, ticks, cut, accel, angular_accel,
                                                           yaw):
    """Steps of one command compose: t1 then t2 ends where t1 + t2 does, substeps and acceleration ramps
    included. Exactly without acceleration limits; with them the heading exactly (the mean turn rate of a ramp is
    exact) and the position to a millimetre (a substep's arc uses its mean twist)."""
    whole, split = (sim_at(box_world, yaw, accel=accel, angular_accel=angular_accel) for _ in range(2))
    first = min(ticks - 1, max(1, int(cut * ticks)))
    xy_tol = 1e-9 if np.isinf(accel) and np.isinf(angular_accel) else 1e-3
    for cmd in commands:  # wheel speeds far beyond the motors' range too: at most 4 x 0.6 s at 1 m/s stays clear
        wheels = np.array([cmd])
        whole.step(wheels, ticks * TICK_S, lidar=False)
        split.step(wheels, first * TICK_S, lidar=False)
        split.step(wheels, (ticks - first) * TICK_S, lidar=False)
        np.testing.assert_allclose(split.true_poses()[:, :2], whole.true_poses()[:, :2], atol=xy_tol)
        assert wrapped(split.true_poses()[0, 2] - whole.true_poses()[0, 2]) == pytest.approx(0.0, abs=1e-9)
    assert whole.time_s == pytest.approx(split.time_s)


@PROPERTY
@given(commands=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.integers(1, 40)), min_size=1,
                         max_size=6), accel=accels, yaw=yaws)
def test_no_step_beats_the_robots_speed_and_turn_limits(box_world, limits, commands, accel, yaw):
    sim = sim_at(box_world, yaw, accel=accel)
    for left, right, ticks in commands:
        before, travelled = sim.true_poses()[0], sim.distance_m[0]
        t = ticks * TICK_S
        sim.step(np.array([[left, right]]), t, lidar=False)
        after = sim.true_poses()[0]
        chord = np.hypot(*(after[:2] - before[:2]))
        path = sim.distance_m[0] - travelled
        assert chord <= path + 1e-9  # a path is never shorter than its chord
        assert path <= limits.max_speed_mps * t + 1e-9
        assert abs(wrapped(after[2] - before[2])) <= limits.max_turn_rate_radps * t + 1e-9


@PROPERTY
@given(accel=st.floats(0.5, 8.0), substeps=st.integers(1, 40), yaw=yaws)
def test_from_rest_a_robot_covers_half_a_t_squared_until_it_reaches_its_speed(box_world, limits, accel, substeps,
                                                                            yaw):
    """Full speed ahead from rest under an acceleration limit: s = a t^2 / 2 until v = a t reaches the top speed
    at t_r, then v_max (t - t_r / 2); at whole integration steps, where a ramp's mean speed is exact."""
    sim = sim_at(box_world, yaw, accel=accel)
    t = substeps * sim.kinematic.integration_dt_s
    v_max = limits.max_speed_mps
    sim.step(np.array([limits.wheel_speeds(v_max, 0.0)]), t, lidar=False)
    t_ramp = v_max / accel
    s = 0.5 * accel * t**2 if t <= t_ramp else v_max * (t - 0.5 * t_ramp)
    assert sim.distance_m[0] == pytest.approx(s, abs=1e-9)
    assert np.hypot(*(sim.true_poses()[0, :2] - np.array(CENTRE))) == pytest.approx(s, abs=1e-9)  # straight


@PROPERTY
@given(start=st.tuples(st.floats(1.25, 10.75), st.floats(1.25, 6.75), yaws),
       commands=st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.integers(1, 100)), min_size=1,
                         max_size=8), accel=accels)
def test_a_robot_never_ends_a_step_inside_a_wall(box_world, limits, start, commands, accel):
    """Driven anywhere, into the box's walls too, the body never ends nearer a wall than its radius."""
    sim = sim_at(box_world, start[2], xy=start[:2], accel=accel)
    for left, right, ticks in commands:
        sim.step(np.array([[left, right]]), ticks * TICK_S, lidar=False)
        clearance = wall_clearance(box_world.grid, sim.true_poses()[:, :2], 1.0)
        assert clearance[0] >= limits.body_radius_m - 1e-6


@PROPERTY
@given(angular_accel=st.floats(0.5, 20.0), substeps=st.integers(1, 40))
def test_from_rest_a_turn_in_place_sweeps_half_alpha_t_squared(box_world, limits, angular_accel, substeps):
    sim = sim_at(box_world, 0.0, angular_accel=angular_accel)
    t = substeps * sim.kinematic.integration_dt_s
    w_max = limits.max_turn_rate_radps
    sim.step(np.array([limits.wheel_speeds(0.0, w_max)]), t, lidar=False)
    t_ramp = w_max / angular_accel
    swept = 0.5 * angular_accel * t**2 if t <= t_ramp else w_max * (t - 0.5 * t_ramp)
    assert wrapped(sim.true_poses()[0, 2] - swept) == pytest.approx(0.0, abs=1e-9)  # the ramp's mean is exact
    assert sim.true_poses()[0, :2] == pytest.approx(CENTRE, abs=1e-12)
