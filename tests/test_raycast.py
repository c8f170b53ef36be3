"""The grid ray caster reads what the MuJoCo rangefinders read, on several maps and poses."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjexplore.maps.catalog import resolve_map
from mjexplore.sim.raycast import GridLidar
from mjexplore.world.builder import build_world


def _free_poses(grid, rng, n):
    """Random poses at least half a metre inside free cells (a robot's centre is never in a wall)."""
    free = np.argwhere(~grid.occupied)
    out = []
    while len(out) < n:
        r, c = free[rng.integers(len(free))]
        x, y = grid.cell_to_world(int(r), int(c))
        x += rng.uniform(-0.4, 0.4) * grid.cell_size_m
        y += rng.uniform(-0.4, 0.4) * grid.cell_size_m
        out.append((x, y, rng.uniform(-np.pi, np.pi)))
    return np.array(out)


def _rangefinders(world, data, poses):
    """(R, B) readings of the whole world model's rangefinders (every wall box) with the robots at ``poses``."""
    for h, (x, y, yaw) in zip(world.robots, poses):
        a = h.qpos_adr
        data.qpos[a:a + 7] = [x, y, world.robot_params.wheel_radius_m, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    mujoco.mj_forward(world.model, data)
    return data.sensordata.reshape(len(poses), -1).copy()


@pytest.mark.parametrize("spec, cell_m", [("room-32-32-4", None), ("maze-32-32-2", None), ("random-32-32-10", None),
                                          ("tiny/four_rooms", None), ("rooms:3", None), ("Berlin_1_256", None),
                                          ("room-64-64-8", 0.5)])
def test_grid_rays_match_the_rangefinders(spec, cell_m):
    grid = resolve_map(spec, cell_size_m=cell_m)
    world = build_world(grid, 2, seed=0)
    data, grid_lidar = mujoco.MjData(world.model), GridLidar(world)
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(10):
        poses = _free_poses(grid, rng, 2)
        mujoco_raw = _rangefinders(world, data, poses)
        ours = grid_lidar.ranges(poses)
        for i in range(2):
            theirs = mujoco_raw[i]
            miss = theirs < 0
            np.testing.assert_array_equal(ours[i] < 0, miss)  # the same misses
            np.testing.assert_allclose(ours[i][~miss], theirs[~miss], atol=0.01)  # every hit within 1 cm
            hits += int((~miss).sum())
    assert hits > 0


def test_walls_beyond_the_range_read_the_cutoff():
    grid = resolve_map("empty-16-16")
    world = build_world(grid, 1, seed=0)
    short = GridLidar(world)
    short._max_range = 2.0  # the closed boundary is farther than 2 m from the centre
    r = short.ranges(np.array([[8.0, 8.0, 0.3]]))
    assert (r == 2.0).all()  # the walls beyond the cutoff read as the cutoff, as MuJoCo clamps them
    far = GridLidar(world).ranges(np.array([[8.0, 8.0, 0.0]]))
    assert (far > 0).all() and far.max() < 25.0
