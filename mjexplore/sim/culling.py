"""Which walls a LiDAR sweep can hit, so MuJoCo's rays are cast against those alone.

MuJoCo's ray casting has no spatial index: every ray tests every geom (~20 ns per box it meets, ~1 ns per
hidden one), so a robot's 360 beams against a building's hundred or thousand wall boxes cost more than the
physics. But a beam only ever ends on the first wall it meets. `WallCuller` walks every beam over the truth
grid first (a numba grid traversal, tens of microseconds per sweep) and marks the wall boxes covering the
first wall cell each beam meets (and its 8 neighbours' for a beam that enters it at a corner);
`mjexplore.sim.rig` puts those walls alone into the robot's ring model and reads its rangefinders there.
The readings are the same.

Why it is exact: walls are the grid's wall cells extruded, covered by boxes of whole cells. A horizontal beam
enters its first wall cell c through c's boundary and no earlier wall cell; every box covering c holds c and
no cell the beam crossed before, so the beam's first contact with any wall box is at that boundary, which a
box covering c provides; only at a corner of c can a neighbour's box be met at the same distance (there the
neighbours' walls are marked too). A robot tilted so far that a beam clears the first wall's top is the only
case that reads differently.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjexplore.world.builder import World


def cell_wall_index(world: World) -> np.ndarray:
    """(H, W) int32 over the world's grid: the index (into ``world.wall_rects``) of a wall box covering each
    cell, -1 on free cells."""
    h, w = world.grid.occupied.shape
    index = np.full((h, w), -1, dtype=np.int32)
    for k, (r, c, nr, nc) in enumerate(np.asarray(world.wall_rects, dtype=np.int64)):
        index[r:r + nr, c:c + nc] = k
    return index


CORNER_EPS_CELLS = 1e-4
"""A beam entering its first wall cell closer than this (in cells) to a corner of the cell also marks the walls
of the cells around it: there a neighbour's box may be met at the same distance, and the traversal's rounding
may have picked either cell."""


@njit(cache=True)
def traversal_start(x0, u0, dx, du):  # pragma: no cover - compiled
    """Amanatides & Woo's start for a beam from (x0, u0) along (dx, du), in cells (u counted from the bottom):
    the first cell (c, u), the steps, the beam length per cell crossed in each axis, and the lengths to the first
    column and row lines."""
    c, u = int(np.floor(x0)), int(np.floor(u0))
    step_c = 1 if dx > 0 else -1
    step_u = 1 if du > 0 else -1
    t_dc = abs(1.0 / dx) if dx != 0 else np.inf
    t_du = abs(1.0 / du) if du != 0 else np.inf
    t_c = ((c + 1 - x0) if dx > 0 else (x0 - c)) * t_dc if dx != 0 else np.inf
    t_u = ((u + 1 - u0) if du > 0 else (u0 - u)) * t_du if du != 0 else np.inf
    return c, u, step_c, step_u, t_dc, t_du, t_c, t_u


@njit(cache=True)
def _mark_first_walls(cell_wall, cell, ox, oy, origins, dirs, max_range, mark):
    """Grid traversal (Amanatides & Woo) of each beam up to ``max_range``; marks in ``mark`` (bool, one per wall
    box) the wall covering the first wall cell of every beam, and the walls covering the 3x3 cells around it
    when the beam enters that cell within `CORNER_EPS_CELLS` of a corner (or starts inside it)."""
    h, w = cell_wall.shape
    for r in range(origins.shape[0]):
        x0 = (origins[r, 0] - ox) / cell
        u0 = (origins[r, 1] - oy) / cell  # rows counted from the bottom
        limit = max_range / cell + 1.5
        for b in range(dirs.shape[1]):
            dx, du = dirs[r, b, 0], dirs[r, b, 1]
            norm = np.sqrt(dx * dx + du * du)
            if norm == 0.0:
                continue  # a vertical beam meets no wall
            dx, du = dx / norm, du / norm
            c, u, step_c, step_u, t_dc, t_du, t_c, t_u = traversal_start(x0, u0, dx, du)
            t = 0.0
            across = -1  # how the beam entered the cell: 0 over a column line, 1 over a row line, -1 it starts there
            while t <= limit:
                row = h - 1 - u
                if row < 0 or row >= h or c < 0 or c >= w:
                    break
                if cell_wall[row, c] >= 0:
                    # Where the beam enters the cell, along the edge it crosses (0..1): away from the corners
                    # only this cell's box holds the entry point, so only it can end the beam there.
                    f = 0.0
                    if across == 0:
                        f = u0 + du * t - u
                    elif across == 1:
                        f = x0 + dx * t - c
                    if CORNER_EPS_CELLS < f < 1.0 - CORNER_EPS_CELLS:
                        mark[cell_wall[row, c]] = True
                    else:
                        for rr in range(max(row - 1, 0), min(row + 2, h)):
                            for cc in range(max(c - 1, 0), min(c + 2, w)):
                                g = cell_wall[rr, cc]
                                if g >= 0:
                                    mark[g] = True
                    break
                if t_c < t_u:
                    t = t_c
                    t_c += t_dc
                    c += step_c
                    across = 0
                else:
                    t = t_u
                    t_u += t_du
                    u += step_u
                    across = 1


@njit(cache=True)
def _site_beams(site_xpos, site_xmat, sites):
    """(R, 2) origins (each robot's first beam site) and (R, B, 2) planar directions (the sites' z axes)."""
    n, b = sites.shape
    origins = np.empty((n, 2))
    dirs = np.empty((n, b, 2))
    for r in range(n):
        origins[r, 0] = site_xpos[sites[r, 0], 0]
        origins[r, 1] = site_xpos[sites[r, 0], 1]
        for k in range(b):
            dirs[r, k, 0] = site_xmat[sites[r, k], 2]
            dirs[r, k, 1] = site_xmat[sites[r, k], 5]
    return origins, dirs


class WallCuller:
    """Marks the wall boxes the beams of a sweep can end on."""

    def __init__(self, world: World):
        self._cell_wall = cell_wall_index(world)
        self._mark = np.zeros(len(world.wall_rects), dtype=np.bool_)
        g = world.grid
        self._frame = (float(g.cell_size_m), float(g.origin_xy_m[0]), float(g.origin_xy_m[1]))
        self.max_range_m = float(world.lidar.max_range_m)

    def visible_from_sites(self, data, sites: np.ndarray) -> np.ndarray:
        """`visible` for beams along the z axes of ``sites`` ((R, B) ids, after ``mj_kinematics``)."""
        origins, dirs = _site_beams(data.site_xpos, data.site_xmat, sites)
        return self.visible(origins, dirs)

    def visible(self, origins_xy: np.ndarray, dirs_xy: np.ndarray) -> np.ndarray:
        """(n_walls,) bool over ``world.wall_rects``: the walls the beams can end on (a buffer reused by the
        next call).

        Args:
            origins_xy: (R, 2) beam origins of R robots.
            dirs_xy: (R, B, 2) beam directions in the plane (any length).
        """
        self._mark[:] = False
        _mark_first_walls(self._cell_wall, *self._frame, np.ascontiguousarray(origins_xy, dtype=np.float64),
                          np.ascontiguousarray(dirs_xy, dtype=np.float64), self.max_range_m, self._mark)
        return self._mark
