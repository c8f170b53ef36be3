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


@dataclass(frozen=True)
class SectorChoices:
    """A robot's sector actions at one decision.

    Attributes:
        goal_xy: (n, 2) float64 world goal of each sector: its nearest frontier cell's centre (NaN where masked).
        frontier: (n,) int64 index into the view's frontiers of that cell's cluster (-1 where masked).
        mask: (n,) bool, the sectors with a frontier cell.
        distance_m: (n,) float64 straight-line distance to each goal (inf where masked).
    """

    goal_xy: np.ndarray
    frontier: np.ndarray
    mask: np.ndarray
    distance_m: np.ndarray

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
    return SectorChoices(goal_xy, frontier, np.isfinite(distance), distance)
