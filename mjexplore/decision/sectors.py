"""DME-DRL's decision (He et al. 2020): a robot picks one of ``n`` angular sectors around itself, and its goal is
the nearest frontier cell in that sector; a sector without one is masked.

Sectors are fixed in the world frame, not turned with the robot: sector k spans the directions from
``k * 360 / n`` degrees (counter-clockwise from +x) up to the next sector's start. The cells of the frontier
clusters in the robot's view (those whose centre it can reach) count, and nearness is straight-line distance; a
goal on a cell inside the inflated zone is snapped to a traversable one by the navigator, as every goal is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjexplore.decision.selectors.base import Goal, RobotView

N_SECTORS = 8
"""DME-DRL's action count: eight 45-degree sectors."""
SECTOR_FEATURES = 4
"""Per sector: has a frontier, distance to its goal, distance to its frontier cells' centroid, their count."""
FEATURE_DISTANCE_M = 25.0
"""Distances are fed in units of the LiDAR's range."""


@dataclass(frozen=True)
class SectorChoices:
    """A robot's sector actions at one decision.

    Attributes:
        goal_xy: (n, 2) float64 world goal of each sector: its nearest frontier cell's centre (NaN where masked).
        frontier: (n,) int64 index into the view's frontiers of that cell's cluster (-1 where masked).
        mask: (n,) bool, the sectors with a frontier cell.
        distance_m: (n,) float64 straight-line distance to each goal (inf where masked).
        centroid_distance_m: (n,) float64 distance to the centroid of the sector's frontier cells (inf where masked;
            the observation of DME-DRL's public code).
        cells: (n,) int64 frontier cells in each sector.
    """

    goal_xy: np.ndarray
    frontier: np.ndarray
    mask: np.ndarray
    distance_m: np.ndarray
    centroid_distance_m: np.ndarray
    cells: np.ndarray

    def features(self) -> np.ndarray:
        """(n, SECTOR_FEATURES) float32 inputs of the actor and the critic: mask, goal and centroid distances in
        LiDAR ranges, log cell count; zeros where masked."""
        out = np.zeros((len(self.mask), SECTOR_FEATURES), np.float32)
        m = self.mask
        out[m, 0] = 1.0
        out[m, 1] = np.minimum(self.distance_m[m] / FEATURE_DISTANCE_M, 4.0)
        out[m, 2] = np.minimum(self.centroid_distance_m[m] / FEATURE_DISTANCE_M, 4.0)
        out[m, 3] = np.log1p(self.cells[m]) / 5.0
        return out

    def goal(self, sector: int) -> Goal | None:
        """The goal of ``sector``, None where it is masked."""
        if not self.mask[sector]:
            return None
        return Goal(tuple(map(float, self.goal_xy[sector])), int(self.frontier[sector]))


def sector_of(dx: np.ndarray, dy: np.ndarray, n_sectors: int = N_SECTORS) -> np.ndarray:
    """(K,) int64 sector of each direction (dx, dy) (arrays of one shape); (0, 0) falls in sector 0."""
    angle = np.mod(np.arctan2(dy, dx), 2 * np.pi)
    return np.minimum((angle / (2 * np.pi / n_sectors)).astype(np.int64), n_sectors - 1)


def sector_choices(view: RobotView, n_sectors: int = N_SECTORS) -> SectorChoices:
    """The sector actions of ``view.index``: in each sector, the nearest cell of its reachable frontiers."""
    goal_xy = np.full((n_sectors, 2), np.nan)
    frontier = np.full(n_sectors, -1, dtype=np.int64)
    distance = np.full(n_sectors, np.inf)
    centroid = np.full(n_sectors, np.inf)
    cells = np.zeros(n_sectors, np.int64)
    if view.frontiers:
        rc = np.concatenate([f.cells for f in view.frontiers])
        owner = np.repeat(np.arange(len(view.frontiers)), [len(f.cells) for f in view.frontiers])
        x, y = view.frame.cell_to_world(rc[:, 0], rc[:, 1])
        dx, dy = np.atleast_1d(x) - view.pose[0], np.atleast_1d(y) - view.pose[1]
        d = np.hypot(dx, dy)
        sector = sector_of(dx, dy, n_sectors)
        order = np.lexsort((d, sector))  # by sector, then distance; ties: the view's cluster order, then raster
        first = order[np.r_[True, sector[order][1:] != sector[order][:-1]]]
        s = sector[first]
        goal_xy[s] = np.column_stack([np.atleast_1d(x)[first], np.atleast_1d(y)[first]])
        frontier[s] = owner[first]
        distance[s] = d[first]
        cells = np.bincount(sector, minlength=n_sectors)
        has = cells > 0
        cx = np.bincount(sector, weights=np.atleast_1d(x), minlength=n_sectors)[has] / cells[has]
        cy = np.bincount(sector, weights=np.atleast_1d(y), minlength=n_sectors)[has] / cells[has]
        centroid[has] = np.hypot(cx - view.pose[0], cy - view.pose[1])
    return SectorChoices(goal_xy, frontier, np.isfinite(distance), distance, centroid, cells)
