"""Frontiers: clusters of known-free cells that border unknown space, the candidate goals of exploration."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from mjexplore.mapping.occupancy import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.grid import GridMap

_EIGHT = np.ones((3, 3), dtype=np.uint8)


@dataclass(frozen=True)
class Frontier:
    """One frontier cluster, shaped like m-explore's record (the robot-dependent cost is the selector's).

    Attributes:
        size: number of frontier cells.
        centroid_xy: world (x, y) mean of the cells' centres; may lie off the cluster (a curved frontier).
        centre_xy: world (x, y) of ``centre_cell``.
        centre_cell: (row, col) of the cluster cell nearest the centroid (among ``reachable`` cells when given):
            a free cell a planner can aim at.
        cells: (K, 2) int64 (row, col) of the cluster's cells, in raster order.
        info_gain_m2: unknown area visible from the centre within LiDAR range (rays stop at occupied cells);
            NaN when not computed (``n_rays=0``).
    """

    size: int
    centroid_xy: tuple[float, float]
    centre_xy: tuple[float, float]
    centre_cell: tuple[int, int]
    cells: np.ndarray
    info_gain_m2: float


def frontier_mask(classes: np.ndarray) -> np.ndarray:
    """(H, W) bool: free cells with an unknown cell among their 8 neighbours.

    Args:
        classes: (H, W) int8 of `UNKNOWN`, `FREE`, `OCCUPIED`.
    """
    near_unknown = cv2.dilate((classes == UNKNOWN).astype(np.uint8), _EIGHT, borderValue=0)
    return (classes == FREE) & (near_unknown != 0)


def find_frontiers(
    classes: np.ndarray,
    frame: GridMap,
    min_size_cells: int = 4,
    reachable: np.ndarray | None = None,
    max_range_m: float = 25.0,
    n_rays: int = 180,
) -> list[Frontier]:
    """Frontier clusters of a map, largest first (ties in raster order of their first cell).

    Args:
        classes: (H, W) int8 of `UNKNOWN`, `FREE`, `OCCUPIED` (`OccupancyMap.classes`).
        frame: the map's frame (`OccupancyMap.frame`), for world coordinates and the resolution.
        min_size_cells: smaller clusters are dropped (default 1 m at 0.25 m: a gap a robot cannot see through
            is not worth a trip).
        reachable: optional (H, W) bool; centres are chosen among these cells and clusters with none are dropped
            (e.g. the traversable cells connected to the robot in the inflated costmap).
        max_range_m: LiDAR range for the information gain.
        n_rays: rays cast from each centre for the information gain; 0 skips it (``info_gain_m2`` is NaN):
            only selectors that weigh gains need the casts.

    Returns:
        The clusters (8-connected frontier cells).
    """
    if classes.shape != frame.shape:
        raise ValueError(f"classes has shape {classes.shape}, the frame {frame.shape}")
    if reachable is not None and reachable.shape != classes.shape:
        raise ValueError(f"reachable has shape {reachable.shape}, classes {classes.shape}")
    frontier = frontier_mask(classes)
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(frontier.astype(np.uint8), connectivity=8)
    sizes = stats[:, cv2.CC_STAT_AREA]
    keep = sizes >= max(min_size_cells, 1)
    keep[0] = False  # background
    rows, cols = np.nonzero(frontier & keep[labels])
    if rows.size == 0:
        return []
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")  # raster order within each cluster
    rows, cols, lab = rows[order], cols[order], lab[order]
    kept, starts, counts = np.unique(lab, return_index=True, return_counts=True)
    mean_r = np.add.reduceat(rows.astype(np.float64), starts) / counts
    mean_c = np.add.reduceat(cols.astype(np.float64), starts) / counts

    # Centre: the (reachable) cluster cell nearest the centroid; ties go to the first in raster order.
    group = np.repeat(np.arange(kept.size), counts)
    dist2 = (rows - mean_r[group]) ** 2 + (cols - mean_c[group]) ** 2
    if reachable is not None:
        dist2 = np.where(reachable[rows, cols], dist2, np.inf)
    best = np.lexsort((np.arange(rows.size), dist2, group))[starts]
    has_centre = np.isfinite(dist2[best])
    centre_rc = np.stack([rows[best], cols[best]], axis=1).astype(np.int64)

    res = frame.cell_size_m
    gains = np.full(kept.size, np.nan)
    if n_rays > 0:
        gain_cells = _unknown_in_view(
            np.ascontiguousarray(classes, dtype=np.int8),
            np.ascontiguousarray(centre_rc[has_centre]),
            int(n_rays),
            float(max_range_m / res),
        )
        gains[has_centre] = gain_cells * res**2

    cx, cy = frame.cell_to_world(mean_r, mean_c)
    ex, ey = frame.cell_to_world(centre_rc[:, 0], centre_rc[:, 1])
    cells = np.split(np.stack([rows, cols], axis=1).astype(np.int64), starts[1:])
    frontiers = [
        Frontier(
            size=int(counts[k]),
            centroid_xy=(float(cx[k]), float(cy[k])),
            centre_xy=(float(ex[k]), float(ey[k])),
            centre_cell=(int(centre_rc[k, 0]), int(centre_rc[k, 1])),
            cells=cells[k],
            info_gain_m2=float(gains[k]),
        )
        for k in np.lexsort((kept, -counts))
        if has_centre[k]
    ]
    return frontiers


@njit(cache=True)
def _unknown_in_view(classes, centres, n_rays, max_range_cells):  # pragma: no cover - compiled
    """Distinct unknown cells that rays from each centre cross before an occupied cell or the range.

    The cell walk (Amanatides & Woo from a cell centre) is inlined: this is the hot loop of frontier detection.

    Args:
        classes: (H, W) int8.
        centres: (F, 2) int64 (row, col).
        max_range_cells: ray length in cells.

    Returns:
        (F,) int64 counts.
    """
    height, width = classes.shape
    stamp = np.full((height, width), -1, dtype=np.int32)
    counts = np.zeros(centres.shape[0], dtype=np.int64)
    step_r = np.empty(n_rays, dtype=np.int64)
    step_c = np.empty(n_rays, dtype=np.int64)
    delta_r = np.empty(n_rays)
    delta_c = np.empty(n_rays)
    for k in range(n_rays):
        angle = 2.0 * np.pi * k / n_rays
        dr = -np.sin(angle)  # rows grow downwards, y upwards
        dc = np.cos(angle)
        step_r[k] = 1 if dr > 0 else -1
        step_c[k] = 1 if dc > 0 else -1
        delta_r[k] = 1.0 / abs(dr) if dr != 0 else np.inf  # ray length per row crossed
        delta_c[k] = 1.0 / abs(dc) if dc != 0 else np.inf
    for f in range(centres.shape[0]):
        for k in range(n_rays):
            row = centres[f, 0]
            col = centres[f, 1]
            next_r = 0.5 * delta_r[k]  # from the centre, half a cell to the first boundary
            next_c = 0.5 * delta_c[k]
            t = 0.0
            while t <= max_range_cells:
                cls = classes[row, col]
                if cls == OCCUPIED:
                    break
                if cls == UNKNOWN and stamp[row, col] != f:
                    stamp[row, col] = f
                    counts[f] += 1
                if next_r < next_c:
                    t = next_r
                    next_r += delta_r[k]
                    row += step_r[k]
                else:
                    t = next_c
                    next_c += delta_c[k]
                    col += step_c[k]
                if row < 0 or row >= height or col < 0 or col >= width:
                    break
    return counts
