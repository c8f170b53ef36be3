"""Which geoms a LiDAR sweep can hit, so MuJoCo's rays are cast against those alone.

MuJoCo's ray casting has no spatial index: every ray tests every geom (~5.5 ns per geom per ray here), so
4 robots x 360 beams against a building's hundred wall boxes cost more than the physics. But a beam only
ever ends on the first wall it meets. `WallCuller` walks every beam over the truth grid first (a numba
grid traversal, tens of microseconds per sweep), keeps the wall boxes covering the first wall cell each
beam meets (and its 8 neighbours, for beams through a corner), and hides every other wall and the sweeping
robot's own geoms (alpha 0, which MuJoCo's rays skip) while the rangefinders are evaluated; the readings are
the same.

Why it is exact: walls are the grid's wall cells extruded, covered by boxes of whole cells. A horizontal beam
enters its first wall cell c through c's boundary and no earlier wall cell; every box covering c holds c and
no cell the beam crossed before, so the beam's first contact with any wall box is at that boundary, which a
box covering c (or, at a corner, a neighbour's) provides. Robot geoms lie below the scan plane (see
``assets/diffdrive.xml``), so no level beam can hit one; the floor stays visible. A robot tilted so far that
a beam clears the first wall's top is the only case that reads differently.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjexplore.world import World


def cell_geom_index(world: World) -> np.ndarray:
    """(H, W) int32 over the world's grid: the id of a wall geom covering each cell, -1 on free cells."""
    h, w = world.grid.occupied.shape
    index = np.full((h, w), -1, dtype=np.int32)
    if world.wall_geom_adr < 0:
        return index
    for k, (r, c, nr, nc) in enumerate(np.asarray(world.wall_rects, dtype=np.int64)):
        index[r:r + nr, c:c + nc] = world.wall_geom_adr + k
    return index


@njit(cache=True)
def _mark_first_walls(cell_geom, cell, ox, oy, origins, dirs, max_range, mark):
    """Grid traversal (Amanatides & Woo) of each beam up to ``max_range``; marks the geoms covering the 3x3
    cells around the first wall cell of every beam in ``mark`` (bool, one per model geom)."""
    h, w = cell_geom.shape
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
            c, u = int(np.floor(x0)), int(np.floor(u0))
            step_c = 1 if dx > 0 else -1
            step_u = 1 if du > 0 else -1
            t_dc = abs(1.0 / dx) if dx != 0 else np.inf
            t_du = abs(1.0 / du) if du != 0 else np.inf
            t_c = ((c + 1 - x0) if dx > 0 else (x0 - c)) * t_dc if dx != 0 else np.inf
            t_u = ((u + 1 - u0) if du > 0 else (u0 - u)) * t_du if du != 0 else np.inf
            t = 0.0
            while t <= limit:
                row = h - 1 - u
                if row < 0 or row >= h or c < 0 or c >= w:
                    break
                if cell_geom[row, c] >= 0:
                    for rr in range(max(row - 1, 0), min(row + 2, h)):
                        for cc in range(max(c - 1, 0), min(c + 2, w)):
                            g = cell_geom[rr, cc]
                            if g >= 0:
                                mark[g] = True
                    break
                if t_c < t_u:
                    t = t_c
                    t_c += t_dc
                    c += step_c
                else:
                    t = t_u
                    t_u += t_du
                    u += step_u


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
    """Hides, for the duration of a sweep, the geoms no beam of the given robots can hit."""

    def __init__(self, world: World, robot_geoms: np.ndarray, model):
        """``model``: the model whose rays are culled (a `World.ring_model`); its wall geoms must have the ids
        they have in ``world.model`` (they do: floor and walls come before any robot)."""
        self.model = model
        self._cell_geom = cell_geom_index(world)
        walls = np.unique(self._cell_geom[self._cell_geom >= 0]).astype(np.int64)
        self._cullable = np.union1d(walls, np.asarray(robot_geoms, dtype=np.int64))
        self._alpha = self.model.geom_rgba[self._cullable, 3].copy()
        self._mark = np.zeros(self.model.ngeom, dtype=np.bool_)
        g = world.grid
        self._frame = (float(g.cell_size_m), float(g.origin_xy_m[0]), float(g.origin_xy_m[1]))
        self.max_range_m = float(world.lidar.max_range_m)

    def visible_from_sites(self, data, sites: np.ndarray) -> np.ndarray:
        """`visible` for beams along the z axes of ``sites`` ((R, B) ids, after ``mj_kinematics``)."""
        origins, dirs = _site_beams(data.site_xpos, data.site_xmat, sites)
        return self.visible(origins, dirs)

    def visible(self, origins_xy: np.ndarray, dirs_xy: np.ndarray) -> np.ndarray:
        """(ngeom,) bool: the wall geoms the beams can end on (robots' and non-wall geoms are not marked).

        Args:
            origins_xy: (R, 2) beam origins of R robots.
            dirs_xy: (R, B, 2) beam directions in the plane (any length).
        """
        self._mark[:] = False
        _mark_first_walls(self._cell_geom, *self._frame, np.ascontiguousarray(origins_xy, dtype=np.float64),
                          np.ascontiguousarray(dirs_xy, dtype=np.float64), self.max_range_m, self._mark)
        return self._mark

    def hide(self, visible: np.ndarray) -> None:
        """Alpha 0 on the cullable geoms not ``visible``; `restore` undoes it."""
        self.model.geom_rgba[self._cullable, 3] = np.where(visible[self._cullable], self._alpha, 0.0)

    def restore(self) -> None:
        self.model.geom_rgba[self._cullable, 3] = self._alpha
