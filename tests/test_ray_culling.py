"""Wall culling for the LiDAR: the rangefinders read exactly what they read against every geom."""

import mujoco
import numpy as np
import pytest

from mjexplore.sim.kinematic import KinematicSimulation
from mjexplore.maps.catalog import resolve_map
from mjexplore.sim.culling import cell_wall_index
from mjexplore.sim.physics import Simulation
from mjexplore.world.builder import build_world


def _no_return_as_range(raw, max_range=25.0):
    return np.where((raw < 0) | (raw >= max_range), max_range, raw)


def _unculled(world, qpos):
    """Every robot's rangefinders in the world model as built (teammates and every wall present, nothing hidden)."""
    d = mujoco.MjData(world.model)
    d.qpos[:] = qpos
    mujoco.mj_forward(world.model, d)
    n = world.lidar.n_beams
    return np.concatenate([_no_return_as_range(d.sensordata[h.beam_adr:h.beam_adr + n]) for h in world.robots])


@pytest.mark.parametrize("map_name, min_hidden", [("Berlin_1_256", 0.9), ("room-64-64-8", 0.5), ("arena", 0.0)])
def test_culled_sweeps_read_what_unculled_ones_do(map_name, min_hidden):
    world = build_world(resolve_map(map_name), 3, seed=4)
    sim = Simulation(world)
    rig = sim.lidar_rig
    rng = np.random.default_rng(0)
    hidden_fraction = []
    for _ in range(12):  # robots driving about: corners, doorways, walls at every angle and range
        sim.step(rng.uniform(-5, 15, size=(3, 2)), 0.5, lidar=False)
        culled = np.concatenate([s.ranges_m for s in sim.scan()])
        for i in range(3):
            ring = rig.ring(i)
            hidden_fraction.append(1 - ring.culler.visible_from_sites(ring.data, ring.sites).mean())
        np.testing.assert_allclose(culled, _unculled(world, sim.data.qpos), atol=1e-5)
    assert np.mean(hidden_fraction) >= min_hidden  # in buildings most walls are out of every beam's way


def test_kinematic_backend_reads_what_the_world_model_reads():
    world = build_world(resolve_map("room-64-64-8"), 2, seed=1)
    sim = KinematicSimulation(world)
    sim.step(np.array([[8.0, 12.0], [12.0, 8.0]]), 1.5)
    scans = sim.scan()
    np.testing.assert_allclose(np.concatenate([s.ranges_m for s in scans]), _unculled(world, sim.data.qpos), atol=1e-5)


def test_cell_index_covers_exactly_the_wall_cells():
    world = build_world(resolve_map("maze-32-32-2"), 1, seed=0)
    index = cell_wall_index(world)
    np.testing.assert_array_equal(index >= 0, world.grid.occupied)
    assert set(np.unique(index[index >= 0])) == set(range(len(world.wall_rects)))


def test_walls_that_do_not_fit_the_slots_are_read_in_several_passes(monkeypatch):
    """Tiny slot tiers force every sweep through tier choice and multi-pass reads; nothing may change."""
    import mjexplore.sim.rig as lidar_rig

    monkeypatch.setattr(lidar_rig, "WALL_SLOT_TIERS", (1, 3))
    world = build_world(resolve_map("room-64-64-8"), 2, seed=2)
    sim = Simulation(world)
    rng = np.random.default_rng(1)
    passes = []
    for _ in range(4):
        sim.step(rng.uniform(-5, 15, size=(2, 2)), 0.5, lidar=False)
        scans = sim.scan()
        for i in range(2):
            ring = sim.lidar_rig.ring(i)
            passes.append(int(ring.culler.visible_from_sites(ring.data, ring.sites).sum()))
        np.testing.assert_allclose(np.concatenate([s.ranges_m for s in scans]), _unculled(world, sim.data.qpos),
                                   atol=1e-5)
    assert max(passes) > 3  # more walls than the largest tier holds


def test_robots_share_ring_models_and_keep_their_own_data():
    """One compile per slot tier for the team; each robot's sweep still reads where that robot is."""
    world = build_world(resolve_map("room-64-64-8"), 3, seed=5)
    sim = Simulation(world)
    sim.step(np.array([[10.0, 12.0], [12.0, 10.0], [11.0, 11.0]]), 1.0)
    rings = [sim.lidar_rig.ring(i) for i in range(3)]
    assert rings[0].model is rings[1].model is rings[2].model
    assert len({id(r.data) for r in rings}) == 3
    for i, ring in enumerate(rings):
        np.testing.assert_allclose(ring.data.site_xpos[ring.sites[0, 0], :2], sim.true_poses()[i, :2], atol=1e-3)


def test_worlds_on_one_map_rectangle_share_ring_models_and_read_their_own_walls(two_rooms_grid):
    """Ring models are kept per process by what makes them (no walls in them), so two maps of one rectangle
    share them; sweeps taken in turn still read each world's own walls."""
    from mjexplore.maps import parse_ascii
    from mjexplore.world.spawn import Pose2D

    door_at_top = parse_ascii("\n".join(["############", "#..........#", "#..........#"] + ["#....#.....#"] * 4
                                        + ["############"]))
    pose = [Pose2D(3.0, 4.0, 0.0)]
    a, b = (Simulation(build_world(g, 1, poses=pose)) for g in (two_rooms_grid, door_at_top))
    assert len(a.world.wall_rects) == len(b.world.wall_rects)
    assert a.lidar_rig.ring(0).model is b.lidar_rig.ring(0).model
    for _ in range(3):
        for sim in (a, b):
            np.testing.assert_allclose(sim.scan()[0].ranges_m, _unculled(sim.world, sim.data.qpos), atol=1e-5)
    assert not np.allclose(a.scan()[0].ranges_m, b.scan()[0].ranges_m)  # the door moved


@pytest.mark.parametrize("map_name", ["room-64-64-8", "maze-32-32-2"])
def test_beams_through_cell_corners_read_what_unculled_ones_do(map_name):
    """From cell centres, beams at 45 degrees pass exactly through wall corners: there the culler marks the
    neighbours' walls too, which a neighbour's box may end the beam on at the same distance."""
    from mjexplore.world.spawn import Pose2D

    world = build_world(resolve_map(map_name), 1, seed=0)
    g = world.grid
    free = np.argwhere(~g.occupied)
    sim = Simulation(world)
    for k in np.random.default_rng(1).choice(len(free), 20, replace=False):
        x, y = g.cell_to_world(*free[k])
        for yaw in (0.0, np.pi / 4):
            sim.reset(poses=[Pose2D(float(x), float(y), yaw)])
            np.testing.assert_allclose(sim.scan()[0].ranges_m, _unculled(world, sim.data.qpos), atol=1e-5)
