"""The kinematic backend: commanded arcs, walls that stop it, MuJoCo's LiDAR, and the exploration runner on it."""

import numpy as np
import pytest

import mjexplore.mission.runner
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.sim.kinematic import KinematicConfig, KinematicSimulation, wall_clearance
from mjexplore.sim.lidar import LidarNoise
from mjexplore.maps import GridMap
from mjexplore.maps.catalog import resolve_map
from mjexplore.policies.registry import make_selector
from mjexplore.sim.physics import OdometryNoise, SimConfig, Simulation
from mjexplore.world.spawn import Pose2D
from mjexplore.navigation.wander import wander_wheel_speeds
from mjexplore.world.builder import build_world

# The conftest box: free interior x in [1, 11] m, y in [1, 7] m.
BOX_MAX_X_M = 11.0


def one_robot(box_grid, pose=(2.0, 4.0, 0.0), kinematic=KinematicConfig(), config=SimConfig()):
    world = build_world(box_grid, 1, poses=[Pose2D(*pose)])
    return KinematicSimulation(world, config, kinematic=kinematic)


def test_drives_straight_and_turns_in_place_as_commanded(box_grid):
    sim = one_robot(box_grid)
    rp = sim.world.robot_params
    sim.step(np.array([rp.wheel_speeds(1.0, 0.0)]), 2.0)
    assert sim.time_s == pytest.approx(2.0)
    assert sim.true_poses()[0] == pytest.approx([4.0, 4.0, 0.0], abs=1e-9)
    assert sim.distance_m[0] == pytest.approx(2.0)
    sim.step(np.array([rp.wheel_speeds(0.0, 1.0)]), np.pi / 2)
    assert sim.true_poses()[0] == pytest.approx([4.0, 4.0, np.pi / 2], abs=0.01)  # whole 10 ms ticks
    assert sim.distance_m[0] == pytest.approx(2.0)
    # MjData follows, so a renderer (or anything reading xpos) sees the robot where it is.
    base = sim.world.robots[0].base_body
    assert sim.data.xpos[base, :2] == pytest.approx([4.0, 4.0])
    assert sim.collisions[0] == 0


def test_arcs_are_exact_and_commands_respect_the_robot_limits(box_grid):
    sim = one_robot(box_grid, pose=(6.0, 2.0, 0.0))
    rp = sim.world.robot_params
    v, w, t = 0.5, 0.5, 2.0
    sim.step(np.array([rp.wheel_speeds(v, w)]), t)
    radius = v / w
    expected = [6.0 + radius * np.sin(w * t), 2.0 + radius * (1 - np.cos(w * t)), w * t]
    assert sim.true_poses()[0] == pytest.approx(expected, abs=1e-9)
    sim.reset(poses=[Pose2D(2.0, 4.0, 0.0)])
    sim.step(np.array([[1e3, 1e3]]), 1.0)  # far beyond the motors' range: clipped to full speed
    assert sim.true_poses()[0, 0] == pytest.approx(2.0 + rp.max_speed_mps)
    sim.reset(poses=[Pose2D(6.0, 4.0, 0.0)])
    sim.step(np.array([[-1e3, 1e3]]), 0.5)  # spinning is capped at the robot's turn rate
    assert sim.true_poses()[0, 2] == pytest.approx(0.5 * rp.max_turn_rate_radps)


def test_lidar_ranges_equal_the_physics_simulation_at_the_same_poses(box_grid, two_rooms_grid):
    for grid, poses in ((box_grid, [Pose2D(2.0, 4.0, 0.3), Pose2D(8.5, 2.5, -2.0)]),
                        (two_rooms_grid, [Pose2D(2.5, 3.5, 1.0), Pose2D(9.0, 6.0, 3.0)])):
        world = build_world(grid, 2, poses=poses)
        physics, kinematic = Simulation(world), KinematicSimulation(world)
        for p in (poses, [Pose2D(3.3, 2.2, -0.7), Pose2D(7.1, 5.4, 2.5)]):
            ref, got = physics.reset(poses=p), kinematic.reset(poses=p)
            for a, b in zip(ref, got):
                assert np.abs(a.ranges_m - b.ranges_m).max() < 1e-4
                assert np.array_equal(a.hit, b.hit) and a.pose == pytest.approx(b.pose)
    # Noise comes from make_scan with the same seeded RNG, so noisy scans agree too.
    noisy = SimConfig(lidar_noise=LidarNoise(range_sigma_m=0.05, dropout_prob=0.1, angle_sigma_rad=0.01))
    ref, got = Simulation(world, noisy, seed=5).scans, KinematicSimulation(world, noisy, seed=5).scans
    for a, b in zip(ref, got):
        assert np.abs(a.ranges_m - b.ranges_m).max() < 1e-4 and np.array_equal(a.valid, b.valid)


def test_a_robot_driven_into_a_wall_stops_at_it_and_counts_one_collision(box_grid):
    sim = one_robot(box_grid, pose=(8.0, 4.0, 0.0))
    rp = sim.world.robot_params
    full = np.array([[rp.max_wheel_speed_radps] * 2])
    for _ in range(100):
        sim.step(full, 0.1)
        clearance = wall_clearance(box_grid, sim.true_poses()[:, :2], 1.0)[0]
        assert clearance >= rp.body_radius_m - 1e-9
    assert sim.true_poses()[0, 0] == pytest.approx(BOX_MAX_X_M - rp.body_radius_m, abs=1e-3)
    assert sim.collisions[0] == 1
    # Pressing on, after a pause longer than the debounce, is a new collision; turning away is free.
    sim.step(np.zeros((1, 2)), 2 * sim.config.collision_gap_s)
    sim.step(full, 0.5)
    assert sim.collisions[0] == 2
    sim.step(np.array([rp.wheel_speeds(0.0, 2.0)]), np.pi / 4)  # a quarter turn
    sim.step(np.array([rp.wheel_speeds(1.0, 0.0)]), 1.0)
    assert sim.collisions[0] == 2 and sim.true_poses()[0, 1] > 4.9


def test_a_robot_slanting_into_a_wall_slides_along_it(box_grid):
    """Like a contact, a wall stops only the part of a move that goes into it: a robot pressed against the
    east wall at 45 degrees keeps moving north along it (it used to stick there for good)."""
    sim = one_robot(box_grid, pose=(10.0, 3.0, np.pi / 4))
    rp = sim.world.robot_params
    ys = []
    for _ in range(30):
        sim.step(np.array([rp.wheel_speeds(0.5, 0.0)]), 0.1)
        ys.append(sim.true_poses()[0, 1])
        assert wall_clearance(box_grid, sim.true_poses()[:, :2], 1.0)[0] >= rp.body_radius_m - 1e-9
    x, y, _ = sim.true_poses()[0]
    assert x == pytest.approx(BOX_MAX_X_M - rp.body_radius_m, abs=1e-3)  # against the wall ...
    assert ys[-1] - ys[-10] == pytest.approx(0.9 * 0.5 * np.sin(np.pi / 4), rel=0.05)  # ... sliding at v sin 45
    moved = np.hypot(x - 10.0, y - 3.0)
    assert moved - 1e-9 <= sim.distance_m[0] <= 0.5 * 3.0 + 1e-9  # what it slid counts as driven, no more


def test_a_robot_slanting_into_a_corner_never_overlaps_a_wall(box_grid):
    sim = one_robot(box_grid, pose=(9.0, 5.0, 0.6))
    rp = sim.world.robot_params
    for _ in range(60):
        sim.step(np.array([rp.wheel_speeds(1.0, 0.3)]), 0.1)
        assert wall_clearance(box_grid, sim.true_poses()[:, :2], 1.0)[0] >= rp.body_radius_m - 1e-9
    assert sim.collisions[0] >= 1


def test_teammates_driving_head_on_stop_apart(box_grid):
    world = build_world(box_grid, 2, poses=[Pose2D(3.0, 4.0, 0.0), Pose2D(5.0, 4.0, np.pi)])
    sim = KinematicSimulation(world)
    v = world.robot_params.wheel_speeds(0.5, 0.0)
    sim.step(np.array([v, v]), 4.0)
    xy = sim.true_poses()[:, :2]
    assert np.linalg.norm(xy[0] - xy[1]) >= 2 * world.robot_params.body_radius_m - 1e-9
    assert np.linalg.norm(xy[0] - xy[1]) < 2 * world.robot_params.body_radius_m + 0.1
    assert (sim.collisions == 1).all()


def run(world, seed, seconds=3.0, config=SimConfig(), kinematic=KinematicConfig()):
    sim = KinematicSimulation(world, config, seed=seed, kinematic=kinematic)
    scans = []
    for _ in range(int(seconds / 0.1)):
        sim.step(wander_wheel_speeds(sim.scans, world.robot_params), 0.1)
        scans.append(np.stack([s.ranges_m for s in sim.scans]))
    return sim.true_poses(), np.stack(scans), sim.collisions.copy(), sim.odometry.copy()


def test_same_seed_same_run():
    world = build_world(resolve_map("room-32-32-4"), 4, seed=11)
    noisy = SimConfig(lidar_noise=LidarNoise(range_sigma_m=0.02, dropout_prob=0.05), pose_source="odometry",
                      odometry_noise=OdometryNoise(0.05, 0.05))
    a, b, c = run(world, 3, config=noisy), run(world, 3, config=noisy), run(world, 4, config=noisy)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[1], c[1])  # the noise follows the seed
    start = np.array([p[:2] for p in world.start_poses])
    assert np.linalg.norm(a[0][:, :2] - start, axis=1).mean() > 0.5  # they did move
    assert 0.0 < np.abs(a[3][:, :2] - a[0][:, :2]).max() < 1.0  # noisy odometry drifts from the truth, a little


def test_scans_come_at_the_lidar_rate_in_rate_mode(box_grid):
    world = build_world(box_grid, 2, seed=0)
    sim = KinematicSimulation(world)
    sweeps = sim.step(np.zeros((2, 2)), 1.0)
    assert len(sweeps) == 10 and all(len(s) == 2 and None not in s for s in sweeps)
    assert [round(s[0].time_s, 3) for s in sweeps] == [round(0.1 * k, 3) for k in range(1, 11)]
    sweeps = sim.step(np.zeros((2, 2)), 0.25) + sim.step(np.zeros((2, 2)), 0.25)
    assert len(sweeps) == 5  # the scan clock carries over between calls
    assert sim.step(np.zeros((2, 2)), 1.0, lidar=False) == []


def test_distance_mode_scans_less_but_after_every_stretch_of_driving(box_grid):
    world = build_world(box_grid, 2, poses=[Pose2D(2.0, 4.0, 0.0), Pose2D(2.0, 2.0, 0.0)])
    drive = np.array([world.robot_params.wheel_speeds(1.0, 0.0), (0.0, 0.0)])  # robot 1 stands still
    counts = {}
    for mode in ("rate", "distance"):
        kc = KinematicConfig(scan_mode=mode, scan_distance_m=0.5, max_scan_interval_s=3.0)
        sim = KinematicSimulation(world, kinematic=kc)
        driving = sim.step(drive, 6.0)
        still = sim.step(np.zeros((2, 2)), 4.0)
        counts[mode] = sum(s is not None for sweep in driving + still for s in sweep)
        if mode == "rate":
            continue
        taken = [sweep[0] for sweep in driving]
        assert None not in taken  # a sweep is reported only when someone scanned ...
        assert any(sweep[1] is None for sweep in driving)  # ... and holds None for the others
        gaps = np.diff([2.0] + [s.pose[0] for s in taken])
        assert (gaps >= 0.5 - 1e-9).all() and (gaps <= 0.6 + 1e-9).all()  # one scan per half metre
        assert taken[-1].pose[0] > 8.0 - 0.6
        # Standing still, a robot scans when the longest interval has passed, and only then.
        assert [round(sweep[1].time_s, 3) for sweep in driving + still if sweep[1] is not None] == [3.0, 6.0, 9.0]
        late = [sweep[0] for sweep in still if sweep[0] is not None]
        assert len(late) == 1 and late[0].time_s == pytest.approx(taken[-1].time_s + 3.0)
        assert sim.scans[0] is late[0] and all(s is not None for s in sim.scans)  # each robot's latest scan
    assert counts["rate"] == 200 and 13 <= counts["distance"] <= 17


def test_config_is_checked():
    with pytest.raises(ValueError, match="scan_mode"):
        KinematicConfig(scan_mode="sometimes")
    with pytest.raises(ValueError, match="integration_dt_s"):
        KinematicConfig(integration_dt_s=0.0)


def test_wall_clearance_is_the_exact_distance_to_the_nearest_wall_cell():
    rng = np.random.default_rng(0)
    for trial in range(20):
        occ = rng.random((9, 13)) < 0.25
        grid = GridMap(occ, cell_size_m=float(rng.choice([0.25, 0.5, 1.0])), origin_xy_m=tuple(rng.normal(size=2)))
        xy = np.column_stack([grid.origin_xy_m[0] + rng.uniform(-1, grid.size_m[0] + 1, 200),
                              grid.origin_xy_m[1] + rng.uniform(-1, grid.size_m[1] + 1, 200)])
        # Brute force over every wall cell, with the map ringed by walls (outside counts as wall).
        ring = np.pad(occ, 1, constant_values=True)
        rows, cols = np.nonzero(ring)
        c = grid.cell_size_m
        x_lo = grid.origin_xy_m[0] + (cols - 1) * c
        y_lo = grid.origin_xy_m[1] + (grid.height - rows) * c
        gx = np.maximum(np.maximum(x_lo[None] - xy[:, :1], xy[:, :1] - (x_lo[None] + c)), 0)
        gy = np.maximum(np.maximum(y_lo[None] - xy[:, 1:], xy[:, 1:] - (y_lo[None] + c)), 0)
        expected = np.minimum(np.hypot(gx, gy).min(axis=1), 0.7)
        got = wall_clearance(grid, xy, 0.7)
        # Points beyond the ring may be farther from it than from the (infinite) outside: compare inside only.
        inside = (xy[:, 0] > x_lo.min() + c) & (xy[:, 0] < x_lo.max()) & (xy[:, 1] > y_lo.min() + c) & (
            xy[:, 1] < y_lo.max())
        assert np.allclose(got[inside], expected[inside]), trial
        assert (got[~grid.is_free_world(xy[:, 0], xy[:, 1])] == 0).all()


def test_the_exploration_runner_completes_on_the_kinematic_backend(monkeypatch):
    made = []

    def kinematic_factory(world, config, seed=0):
        made.append(KinematicSimulation(world, config, seed=seed, kinematic=KinematicConfig(scan_mode="rate")))
        return made[-1]

    monkeypatch.setattr(mjexplore.mission.runner, "Simulation", kinematic_factory)
    world = build_world(resolve_map("tiny/four_rooms"), 3, seed=2)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=120.0), seed=2)
    m = explore(exp)
    assert isinstance(exp.sim, KinematicSimulation) and exp.sim is made[-1]
    assert m["completed"] and m["termination_reason"] == "coverage" and m["coverage"] >= 0.99
    assert m["sim_time_s"] < 120.0 and sum(m["distance_m"]) > 1.0


def test_a_step_is_its_substeps_through_advance_discs(box_grid):
    """`step` runs its substeps in one compiled loop: the same arcs as `advance_discs` substep by substep."""
    from mjexplore.sim.kinematic import advance_discs

    world = build_world(box_grid, 2, poses=[Pose2D(2.0, 4.0, 0.0), Pose2D(9.0, 2.0, 2.0)])
    sim = KinematicSimulation(world, kinematic=KinematicConfig(integration_dt_s=0.05))
    rp, g = world.robot_params, world.grid
    pose = sim.true_poses()
    travelled, blocked = np.zeros(2), np.zeros(2, dtype=bool)
    rng = np.random.default_rng(3)
    for _ in range(60):  # into the walls and back, turning
        wheels = rng.uniform(0.2, 1.2, (2, 2)) * rp.max_wheel_speed_radps  # forwards, beyond the limits too
        sim.step(wheels, 0.2)
        v, w = rp.twist(*np.clip(wheels, -rp.max_wheel_speed_radps, rp.max_wheel_speed_radps).T)
        twist = np.column_stack([np.clip(v, -rp.max_speed_mps, rp.max_speed_mps),
                                 np.clip(w, -rp.max_turn_rate_radps, rp.max_turn_rate_radps)])
        for _ in range(4):
            advance_discs(pose, twist, 0.05, g.occupied, float(g.cell_size_m), *map(float, g.origin_xy_m),
                          rp.body_radius_m, 8, travelled, blocked)
            pose[:, 2] = np.arctan2(np.sin(pose[:, 2]), np.cos(pose[:, 2]))
        np.testing.assert_allclose(sim.true_poses(), pose, atol=1e-12)
    assert sim.collisions.sum() > 0  # the walls were met


def test_distance_mode_due_mask_follows_its_three_triggers(box_grid):
    world = build_world(box_grid, 3, poses=[Pose2D(2.0, 4.0, 0.0), Pose2D(2.0, 2.0, 0.0), Pose2D(6.0, 6.0, 0.0)])
    kc = KinematicConfig(scan_mode="distance", scan_distance_m=0.5, scan_turn_rad=0.5, max_scan_interval_s=2.0)
    sim = KinematicSimulation(world, kinematic=kc)
    rp = world.robot_params
    sim.step(np.array([rp.wheel_speeds(1.0, 0.0), rp.wheel_speeds(0.0, 2.0), (0.0, 0.0)]), 0.2, lidar=False)
    assert sim._due().tolist() == [False, False, False]
    sim.step(np.array([rp.wheel_speeds(1.0, 0.0), rp.wheel_speeds(0.0, 2.0), (0.0, 0.0)]), 0.4, lidar=False)
    assert sim._due().tolist() == [True, True, False]  # 0.6 m driven; 1.2 rad turned; the third stood
    sim.step(np.zeros((3, 2)), 1.4, lidar=False)
    assert sim._due().tolist() == [True, True, True]  # 2 s since anyone's last scan


def test_teammates_meeting_off_centre_slide_past_each_other(box_grid):
    """Nose to nose but 0.3 m apart sideways, two robots pass (as pushing discs would), where a disc that
    just stopped had left them facing each other for ever."""
    world = build_world(box_grid, 2, poses=[Pose2D(3.0, 4.15, 0.0), Pose2D(6.0, 3.85, np.pi)])
    sim = KinematicSimulation(world)
    v = world.robot_params.wheel_speeds(0.5, 0.0)
    sim.step(np.array([v, v]), 6.0)
    (x0, y0), (x1, y1) = sim.true_poses()[:, :2]
    assert x0 > 5.5 and x1 < 3.5  # past each other
    assert np.hypot(x0 - x1, y0 - y1) >= 2 * world.robot_params.body_radius_m - 1e-9
    assert (sim.collisions == 1).all()


def test_refresh_scans_brings_moved_robots_scans_to_where_they_are(box_grid):
    # The standing robot's heading is one whose rewrap each substep can change its last bit: still not moved.
    world = build_world(box_grid, 2, poses=[Pose2D(2.0, 4.0, 0.0), Pose2D(2.0, 2.0, 0.72)])
    rp = world.robot_params
    drive = np.array([rp.wheel_speeds(1.0, 0.0), (0.0, 0.0)])
    sim = KinematicSimulation(world, kinematic=KinematicConfig(scan_mode="distance", scan_distance_m=0.5))
    sim.step(drive, 0.3)  # robot 0 drove 0.3 m: not yet due
    assert sim.scans[0].pose[0] == pytest.approx(2.0)
    (sweep,) = sim.refresh_scans([0, 1])
    assert sweep[1] is None and sweep[0].pose[0] == pytest.approx(2.3) and sim.scans[0] is sweep[0]
    assert sim.refresh_scans([0, 1]) == []  # nobody moved since
    assert KinematicSimulation(world).refresh_scans([0, 1]) == []  # "rate" mode scans every period anyway
    assert Simulation(world).refresh_scans([0, 1]) == []


def test_decisions_read_scans_taken_where_the_robots_are():
    world = build_world(resolve_map("room-32-32-4"), 2, seed=3)
    config = ExploreConfig(time_limit_s=60.0, backend="kinematic",
                           kinematic=KinematicConfig(scan_mode="distance", scan_distance_m=2.0))
    exp = Exploration(world, make_selector("nearest"), config, seed=3)
    for _ in range(4):
        exp.decide()
        exp.run_until_decision()
        assert not exp.done
        scanned_at = np.array([s.pose[:2] for s in exp.sim.scans])
        np.testing.assert_allclose(scanned_at, exp.sim.true_poses()[:, :2])


def test_teammate_slides_never_end_closer_than_allowed():
    """Seeded clusters of 2-4 discs driven at random near walls: no pair ends closer than 2 radius (or than it
    was), and no disc nearer a wall than its radius (or than it was)."""
    from mjexplore.sim.kinematic import advance_discs

    rng = np.random.default_rng(7)
    occ = np.zeros((10, 10), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[4:6, 4:6] = True
    r = 0.2
    for trial in range(100):
        n = int(rng.integers(2, 5))
        pose = np.column_stack([rng.uniform(1.3, 2.6, n), rng.uniform(1.3, 2.6, n), rng.uniform(-np.pi, np.pi, n)])
        keep = [0]
        for i in range(1, n):  # start apart
            if all(np.hypot(*(pose[i, :2] - pose[j, :2])) >= 2 * r for j in keep):
                keep.append(i)
        pose = pose[keep].copy()
        n = len(pose)
        travelled, blocked = np.zeros(n), np.zeros(n, dtype=bool)
        for _ in range(60):
            twist = np.column_stack([rng.uniform(-0.5, 1.0, n), rng.uniform(-2, 2, n)])
            before = pose.copy()
            advance_discs(pose, twist, 0.05, occ, 1.0, 0.0, 0.0, r, 8, travelled, blocked)
            d0 = np.hypot(*(before[:, None, :2] - before[None, :, :2]).transpose(2, 0, 1))
            d1 = np.hypot(*(pose[:, None, :2] - pose[None, :, :2]).transpose(2, 0, 1))
            off = ~np.eye(n, dtype=bool)
            assert (d1[off] >= np.minimum(2 * r, d0[off]) - 1e-9).all()
            c0, c1 = wall_clearance_of(occ, before), wall_clearance_of(occ, pose)
            assert (c1 >= np.minimum(r, c0) - 1e-6).all()


def wall_clearance_of(occ, pose):
    grid = GridMap(occ, 1.0, (0.0, 0.0))
    return wall_clearance(grid, pose[:, :2], 1.0)
