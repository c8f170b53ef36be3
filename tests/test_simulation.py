import numpy as np
import pytest

from mjexplore.errors import PhysicsError
from mjexplore.sim.lidar import LidarNoise
from mjexplore.maps.catalog import resolve_map
from mjexplore.sim.physics import OdometryNoise, SimConfig, Simulation
from mjexplore.world.spawn import Pose2D
from mjexplore.navigation.wander import wander_wheel_speeds
from mjexplore.world.builder import build_world


@pytest.fixture(scope="module")
def four_robot_world():
    return build_world(resolve_map("room-32-32-4"), 4, seed=11)


def run(world, seed, seconds=3.0, config=SimConfig()):
    sim = Simulation(world, config, seed=seed)
    scans = []
    for _ in range(int(seconds / 0.1)):
        sim.step(wander_wheel_speeds(sim.scans, world.robot_params), 0.1)
        scans.append(np.stack([s.ranges_m for s in sim.scans]))
    return sim.true_poses(), np.stack(scans), sim.collisions.copy()


def test_four_robots_step_deterministically(four_robot_world):
    noisy = SimConfig(lidar_noise=LidarNoise(range_sigma_m=0.02, dropout_prob=0.05))
    a = run(four_robot_world, seed=3, config=noisy)
    b = run(four_robot_world, seed=3, config=noisy)
    c = run(four_robot_world, seed=4, config=noisy)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert not np.array_equal(a[1], c[1])  # the noise follows the seed
    start = np.array([p[:2] for p in four_robot_world.start_poses])
    assert np.linalg.norm(a[0][:, :2] - start, axis=1).mean() > 0.5  # they did move


def test_reset_restores_the_start(four_robot_world):
    sim = Simulation(four_robot_world, seed=0)
    first = [s.ranges_m.copy() for s in sim.scans]
    sim.step(np.full((4, 2), 5.0), 1.0)
    sim.reset()
    assert sim.time_s == 0.0 and sim.distance_m.sum() == 0.0
    assert all(np.array_equal(f, s.ranges_m) for f, s in zip(first, sim.scans))


def test_scans_come_at_the_lidar_rate(box_grid):
    world = build_world(box_grid, 2, seed=0)
    sim = Simulation(world)
    sweeps = sim.step(np.zeros((2, 2)), 1.0)
    assert len(sweeps) == 10 and all(len(s) == 2 for s in sweeps)
    assert [round(s[0].time_s, 3) for s in sweeps] == [round(0.1 * k, 3) for k in range(1, 11)]
    sweeps = sim.step(np.zeros((2, 2)), 0.25) + sim.step(np.zeros((2, 2)), 0.25)
    assert len(sweeps) == 5  # the scan clock carries over between calls
    assert sim.step(np.zeros((2, 2)), 1.0, lidar=False) == []


def test_odometry_pose_source_drifts_with_noise(box_grid):
    world = build_world(box_grid, 1, poses=[Pose2D(2.0, 4.0, 0.0)])
    cfg = SimConfig(pose_source="odometry", odometry_noise=OdometryNoise(trans_sigma_frac=0.1, rot_sigma_frac=0.1))
    sim = Simulation(world, cfg, seed=0)
    sweeps = sim.step(np.array([world.robot_params.wheel_speeds(0.5, 0.3)]), 4.0)
    truth = sim.true_poses()[0]
    assert sweeps[-1][0].pose == pytest.approx(tuple(sim.odometry[0]))
    assert 0.001 < np.hypot(*(sim.odometry[0, :2] - truth[:2])) < 1.0
    with pytest.raises(ValueError, match="pose_source"):
        SimConfig(pose_source="gps")


@pytest.mark.parametrize("trouble", ["nan", "flip", "in_wall"])
def test_physics_trouble_is_a_clear_error(box_grid, trouble):
    world = build_world(box_grid, 1, poses=[Pose2D(3.0, 4.0, 0.0)])
    sim = Simulation(world)
    adr = world.robots[0].qpos_adr
    if trouble == "nan":
        sim.data.qvel[0] = np.nan
        match = "NaN"
    elif trouble == "flip":
        sim.data.qpos[adr + 2] = 0.3
        sim.data.qpos[adr + 3 : adr + 7] = (0.0, 1.0, 0.0, 0.0)  # upside down
        match = "flipped|left the floor"
    else:
        sim.data.qpos[adr : adr + 2] = (0.5, 4.0)  # in the boundary wall
        match = "inside a wall|left the floor|flipped"
    with pytest.raises(PhysicsError, match=match):
        sim.step(np.zeros((1, 2)), 0.5)


def test_non_finite_commands_are_refused(box_grid):
    sim = Simulation(build_world(box_grid, 1, seed=0))
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([[np.nan, 0.0]]), 0.1)


def test_robot_robot_contact_counts_as_a_collision(box_grid):
    world = build_world(box_grid, 2, poses=[Pose2D(3.0, 4.0, 0.0), Pose2D(5.0, 4.0, np.pi)])
    sim = Simulation(world)
    v = world.robot_params.wheel_speeds(0.5, 0.0)
    sim.step(np.array([v, v]), 4.0)
    assert (sim.collisions >= 1).all()


def test_poses_and_scans_belong_to_the_state_after_the_step(four_robot_world):
    """Truth, scan poses and the rays must all describe the state qpos holds after the step, not the one
    ``mj_step`` started its last step from (a 10 ms lag smears every wall seen while turning)."""
    sim = Simulation(four_robot_world, seed=0)
    sim.step(np.tile(four_robot_world.robot_params.wheel_speeds(0.0, 2.0), (4, 1)), 0.3)  # all turning fast
    q = np.array([sim.data.qpos[h.qpos_adr:h.qpos_adr + 7] for h in four_robot_world.robots])
    yaw = 2 * np.arctan2(q[:, 6], q[:, 3])
    truth = sim.true_poses()
    np.testing.assert_allclose(truth[:, :2], q[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (truth[:, 2] - yaw))), 0.0, atol=1e-9)
    for scan, pose in zip(sim.scans, truth):
        assert scan.pose == pytest.approx(tuple(pose), abs=1e-9)
    for i in range(4):  # each ring is where its robot is
        ring = sim.lidar_rig.ring(i)
        np.testing.assert_allclose(ring.data.site_xpos[ring.sites[0, 0], :2], q[i, :2], atol=1e-6)


def test_noise_free_odometry_is_odometry_step_on_the_wheel_motion(four_robot_world):
    """The compiled dead-reckoning against `odometry_step` fed the same wheel-angle changes, chunk by chunk."""
    from mjexplore.sim.physics import odometry_step

    sim = Simulation(four_robot_world, seed=3)
    rp = four_robot_world.robot_params
    reference = sim.odometry.copy()
    wheel_q = np.array([h.wheel_qpos_adr for h in four_robot_world.robots]).reshape(4, 2)
    last = sim.data.qpos[wheel_q].copy()
    rng = np.random.default_rng(3)
    for _ in range(15):
        sim.step(rng.uniform(-4, 12, size=(4, 2)), 0.1, lidar=False)
        wheels = sim.data.qpos[wheel_q]
        dl, dr = (wheels - last).T * rp.wheel_radius_m
        last = wheels.copy()
        odometry_step(reference, 0.5 * (dl + dr), (dr - dl) / rp.track_width_m, OdometryNoise(), sim.rng)
        np.testing.assert_allclose(sim.odometry, reference, rtol=0, atol=1e-12)


def test_true_poses_are_a_copy_of_the_latest_state(four_robot_world):
    sim = Simulation(four_robot_world, seed=0)
    poses = sim.true_poses()
    poses[:] = 0.0
    assert not np.allclose(sim.true_poses(), 0.0)
    sim.step(np.full((4, 2), 8.0), 0.5, lidar=False)
    q = np.array([sim.data.qpos[h.qpos_adr:h.qpos_adr + 2] for h in four_robot_world.robots])
    np.testing.assert_allclose(sim.true_poses()[:, :2], q, atol=1e-9)
