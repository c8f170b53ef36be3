"""Where a robot can get to on a costmap: its start snapped onto a traversable cell, and the region around it.

One home for both, because the runner (each robot's view), the navigator (plan starts and goals) and the
learned planners' candidates must agree on which cell a robot stands on and what it can reach.
"""

from __future__ import annotations

import cv2
import numpy as np

from mjexplore.planning.astar import nearest_traversable
from mjexplore.planning.costmap import Costmap


def snap_radius_cells(costmap: Costmap, radius_m: float) -> int:
    """``radius_m`` in whole cells of ``costmap``, rounded up (a snap never falls short of the radius)."""
    return int(np.ceil(radius_m / costmap.frame.cell_size_m))


def snap_to_traversable(costmap: Costmap, xy, radius_m: float) -> tuple[int, int] | None:
    """The cell of world point ``xy`` if traversable, else the nearest traversable cell within ``radius_m``.

    None off the map or with no traversable cell that close: a robot whose inflated footprint covers its own
    cell (pushed against a wall) still plans from the nearest free cell instead of from nowhere.
    """
    frame = costmap.frame
    rc = frame.world_to_cell(float(xy[0]), float(xy[1]))
    if not frame.in_bounds(*rc):
        return None
    if costmap.traversable[rc]:
        return rc
    return nearest_traversable(costmap, rc, snap_radius_cells(costmap, radius_m))


def reachable_from(costmap: Costmap, start_rc: tuple[int, int] | None) -> np.ndarray:
    """(H, W) bool: traversable cells 4-connected to ``start_rc`` (all False without a start, or from a cell
    that is not traversable).

    4-connectivity never joins cells that only A*'s forbidden corner cuts would connect. A flood fill from the
    start touches its region alone, which is cheaper than labelling every component of the map.
    """
    if start_rc is None or not costmap.traversable[start_rc]:
        return np.zeros(costmap.shape, dtype=bool)
    image = costmap.traversable.astype(np.uint8)
    border = np.zeros((image.shape[0] + 2, image.shape[1] + 2), dtype=np.uint8)  # floodFill's own mask
    cv2.floodFill(image, border, (int(start_rc[1]), int(start_rc[0])), 2, 0, 0, 4 | cv2.FLOODFILL_FIXED_RANGE)
    return image == 2


def reachable_from_any(costmap: Costmap, starts_xy: np.ndarray, snap_radius_m: float) -> np.ndarray:
    """(H, W) bool: the cells `reachable_from` some start ((N, 2) world positions, each snapped to a traversable
    cell within ``snap_radius_m``; one that does not snap reaches nothing)."""
    out = np.zeros(costmap.shape, dtype=bool)
    for xy in np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2):
        rc = snap_to_traversable(costmap, xy, snap_radius_m)
        if rc is not None and not out[rc]:  # a start inside a region already filled adds nothing
            out |= reachable_from(costmap, rc)
    return out


def nearest_index(points: np.ndarray, xy) -> int | None:
    """The row of ``points`` ((K, 2) world) nearest the point ``xy`` (the first on a tie), None when K is 0."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not len(p):
        return None
    return int(np.argmin(np.linalg.norm(p - np.asarray(xy, dtype=np.float64).reshape(1, 2), axis=1)))


def within_radius(points: np.ndarray, centres: np.ndarray, radius_m: float, closed: bool = True) -> np.ndarray:
    """(P,) bool: which of ``points`` ((P, 2)) lie within ``radius_m`` of any of ``centres`` ((C, 2)); at exactly
    ``radius_m`` too unless not ``closed`` (grid points are often exactly that far apart, so the two differ).

    All False when there are no centres. The one test of "near a given-up goal / a claimed goal / a kept goal".
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    if not len(p) or not len(c):
        return np.zeros(len(p), dtype=bool)
    d = np.linalg.norm(p[:, None, :] - c[None, :, :], axis=-1)
    return ((d <= radius_m) if closed else (d < radius_m)).any(axis=1)
