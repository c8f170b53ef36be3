"""A planar LiDAR cast on the truth grid: what the MuJoCo rangefinders read, without MuJoCo.

The walls of a world are the grid's wall cells extruded into boxes of whole cells, and the scan plane is
horizontal, so a beam's first contact with a wall is where it enters its first wall cell: a grid traversal
(Amanatides & Woo) gives that distance exactly, in one pass over the cells the beam crosses. This is the event
backend's sensor (no MjData to pose, no geoms to test); `mjexplore.sim.culling` walks the same cells to choose
the boxes the MuJoCo rangefinders test. Readings follow the rangefinders' convention: the distance from the
beam's site, clamped to the cutoff, -1 where the beam meets no wall at all. Teammates are not seen, as the scan plane is above every
robot geom (`world/assets/diffdrive.xml`).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from mjexplore.sim.culling import traversal_start
from mjexplore.world import names
from mjexplore.world.builder import World


@njit(cache=True)
def cast_grid_rays(occupied, cell, ox, oy, poses, offset, angles, max_range, out):  # pragma: no cover - compiled
    """Fill ``out[r, b]`` with the distance (m) from robot r's beam origin along beam b to the first occupied
    cell: ``max_range`` when that is farther (the rangefinder's clamp), -1 when the beam leaves the grid first.

    Args:
        occupied: (H, W) bool truth grid, row 0 at the top (`GridMap.occupied`).
        cell, ox, oy: cell side and the grid's lower-left corner in world metres.
        poses: (R, 3) float64 (x, y, yaw) of the robot bases.
        offset: (2,) the beam origin in the base frame (the LiDAR site's x, y).
        angles: (B,) float64 beam angles in the base frame.
        max_range: the rangefinders' cutoff.
        out: (R, B) float64, written.
    """
    h, w = occupied.shape
    for r in range(poses.shape[0]):
        cy, sy = np.cos(poses[r, 2]), np.sin(poses[r, 2])
        px = poses[r, 0] + cy * offset[0] - sy * offset[1]
        py = poses[r, 1] + sy * offset[0] + cy * offset[1]
        x0 = (px - ox) / cell
        u0 = (py - oy) / cell  # rows counted from the bottom
        limit = max_range / cell
        for b in range(angles.shape[0]):
            a = poses[r, 2] + angles[b]
            dx, du = np.cos(a), np.sin(a)
            c, u, step_c, step_u, t_dc, t_du, t_c, t_u = traversal_start(x0, u0, dx, du)
            t = 0.0
            reading = -1.0
            while True:
                row = h - 1 - u
                if row < 0 or row >= h or c < 0 or c >= w:
                    break
                if occupied[row, c]:
                    reading = t * cell if t <= limit else max_range  # MuJoCo clamps a farther hit to the cutoff
                    break
                if t_c < t_u:
                    t = t_c
                    t_c += t_dc
                    c += step_c
                else:
                    t = t_u
                    t_u += t_du
                    u += step_u
            out[r, b] = reading


class GridLidar:
    """Every robot's LiDAR ring of a world, cast on its truth grid (`LidarRig.rangefinders`' readings)."""

    def __init__(self, world: World):
        grid = world.grid
        self._occupied = np.ascontiguousarray(grid.occupied, dtype=np.bool_)
        self._frame = (float(grid.cell_size_m), float(grid.origin_xy_m[0]), float(grid.origin_xy_m[1]))
        self._angles = np.ascontiguousarray(world.lidar.angles_rad, dtype=np.float64)
        self._max_range = float(world.lidar.max_range_m)
        self._offset = _site_offset(world)

    def ranges(self, poses: np.ndarray) -> np.ndarray:
        """(R, B) float64 readings (-1: no hit) of robots at ``poses`` ((R, 3) x, y, yaw), upright."""
        poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
        out = np.empty((poses.shape[0], self._angles.shape[0]))
        cast_grid_rays(self._occupied, *self._frame, poses, self._offset, self._angles, self._max_range, out)
        return out


def _site_offset(world: World) -> np.ndarray:
    """(2,) the LiDAR site's (x, y) in robot 0's base frame (the team is identical)."""
    m = world.model
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, names.robot_prefix(0) + names.LIDAR_SITE)
    if site < 0:
        return np.zeros(2)
    return np.ascontiguousarray(m.site_pos[site, :2], dtype=np.float64)
