"""Wall culling for the LiDAR: the rangefinders read exactly what they read against every geom."""

import mujoco
import numpy as np
import pytest

from mjexplore.kinematic import KinematicSimulation
from mjexplore.maps.catalog import resolve_map
from mjexplore.ray_culling import cell_geom_index
from mjexplore.simulation import Simulation
from mjexplore.world import build_world


def _no_return_as_range(raw, max_range=25.0):
    return np.where((raw < 0) | (raw >= max_range), max_range, raw)


@pytest.mark.parametrize("map_name, min_hidden", [("Berlin_1_256", 0.9), ("room-64-64-8", 0.5), ("arena", 0.0)])
def test_culled_sweeps_read_what_unculled_ones_do(map_name, min_hidden):
    world = build_world(resolve_map(map_name), 3, seed=4)
    sim = Simulation(world)
    rig = sim.lidar_rig
    m, d = rig.model, rig.data
    rng = np.random.default_rng(0)
    hidden_fraction = []
    for _ in range(12):  # robots driving about: corners, doorways, walls at every angle and range
        sim.step(rng.uniform(-5, 15, size=(3, 2)), 0.5, lidar=False)
        culled = np.concatenate([s.ranges_m for s in sim.scan()])
        walls = slice(world.wall_geom_adr, world.wall_geom_adr + len(world.wall_rects))
        assert (m.geom_rgba[walls, 3] == 1).all()  # restored after the sweep
        hidden_fraction.append(1 - rig._culler.visible_from_sites(d, rig._sites)[walls].mean())
        mujoco.mj_sensorPos(m, d)  # every sensor against every geom
        full = _no_return_as_range(d.sensordata[: 3 * world.lidar.n_beams])
        np.testing.assert_allclose(culled, full, atol=1e-5)
    assert np.mean(hidden_fraction) >= min_hidden  # in buildings most walls are out of every beam's way


def test_kinematic_backend_culls_per_robot_and_reads_the_same():
    world = build_world(resolve_map("room-64-64-8"), 2, seed=1)
    sim = KinematicSimulation(world)
    scans = sim.scan()
    rig = sim.lidar_rig
    m, d = rig.model, rig.data
    for i, scan in enumerate(scans):
        sites = rig._sites[i]
        vec = d.site_xmat[sites][:, 2::3].reshape(-1)
        geom, dist = np.zeros(len(sites), np.int32), np.zeros(len(sites))
        mujoco.mj_multiRay(m, d, d.site_xpos[sites[0]].copy(), vec, None, 1, int(rig._base[i]), geom, dist, None,
                           len(sites), 25.0)
        np.testing.assert_allclose(scan.ranges_m, _no_return_as_range(dist), atol=1e-5)


def test_cell_index_covers_exactly_the_wall_cells():
    world = build_world(resolve_map("maze-32-32-2"), 1, seed=0)
    index = cell_geom_index(world)
    np.testing.assert_array_equal(index >= 0, world.grid.occupied)
    assert set(np.unique(index[index >= 0])) == set(range(world.wall_geom_adr,
                                                         world.wall_geom_adr + len(world.wall_rects)))
