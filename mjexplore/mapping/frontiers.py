"""Frontiers: clusters of known-free cells that border unknown space, the candidate goals of exploration."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.grid import GridMap

GAIN_RAYS = 180
"""Rays cast from each frontier centre for its information gain (selectors with ``uses_info_gain``)."""
ROUGH_GAIN_RAYS = 8
"""Rays for callers that do not score frontiers by their gain (the team env, the video, distillation records): a
cheap, rough ``info_gain_m2``."""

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


def frontier_near(logodds: np.ndarray, row: int, col: int, radius_cells: int, free_below: float,
                  occupied_above: float) -> bool:
    """Whether a frontier cell lies within ``radius_cells`` (a square) of cell (row, col) of a log-odds map.

    Reads the log-odds around the cell only (a goal check runs for every robot twice a simulated second;
    classifying the whole map for it would cost more than the check). A frontier cell is a free one with an
    unknown 8-neighbour inside the square grown by one cell; cells off the map are not unknown.
    """
    return bool(_frontier_near(logodds, int(row), int(col), int(radius_cells), float(free_below),
                               float(occupied_above)))


@njit(cache=True)
def _frontier_near(logodds, row, col, r, free_below, occupied_above):  # pragma: no cover - compiled
    h, w = logodds.shape
    r0, r1 = max(row - r - 1, 0), min(row + r + 2, h)  # the square grown by one: the neighbours looked at
    c0, c1 = max(col - r - 1, 0), min(col + r + 2, w)
    for i in range(r0 + 1, r1 - 1):
        for j in range(c0 + 1, c1 - 1):
            if not logodds[i, j] < free_below:
                continue
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    v = logodds[i + di, j + dj]
                    if not (v < free_below or v > occupied_above):  # unknown
                        return True
    return False


def find_frontiers(
    classes: np.ndarray,
    frame: GridMap,
    min_size_cells: int = 4,
    reachable: np.ndarray | None = None,
    max_range_m: float = 25.0,
    n_rays: int = GAIN_RAYS,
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
    if reachable is None:
        reachable = np.ones(classes.shape, dtype=bool)
    cells, starts, counts, means, centre_idx = _clusters(frontier, np.ascontiguousarray(reachable, dtype=np.bool_),
                                                         max(min_size_cells, 1))
    if counts.size == 0:
        return []
    mean_r, mean_c = means[:, 0], means[:, 1]
    has_centre = centre_idx >= 0
    centre_rc = np.ascontiguousarray(cells[np.maximum(centre_idx, 0)])
    gains = np.full(counts.size, np.nan)
    if n_rays > 0:
        gains[has_centre] = visible_unknown_m2(classes, frame, centre_rc[has_centre], max_range_m, n_rays)

    cx, cy = frame.cell_to_world(mean_r, mean_c)
    ex, ey = frame.cell_to_world(centre_rc[:, 0], centre_rc[:, 1])
    cells = np.split(cells, starts[1:])
    frontiers = [
        Frontier(
            size=int(counts[k]),
            centroid_xy=(float(cx[k]), float(cy[k])),
            centre_xy=(float(ex[k]), float(ey[k])),
            centre_cell=(int(centre_rc[k, 0]), int(centre_rc[k, 1])),
            cells=cells[k],
            info_gain_m2=float(gains[k]),
        )
        for k in np.argsort(-counts, kind="stable")  # clusters come in raster order of their first cell
        if has_centre[k]
    ]
    return frontiers


@njit(cache=True)
def _clusters(frontier, reachable, min_size):  # pragma: no cover - compiled
    """8-connected clusters of frontier cells with at least ``min_size`` cells, in raster order of their first
    cell, each cluster's cells in raster order, and each one's centre: the reachable cell nearest the
    centroid (ties to the first in raster order; -1 when none is reachable).

    One flood fill over the frontier cells alone (a few thousand of a map's cells), where labelling the whole
    image cost most of frontier detection.

    Returns:
        cells (K, 2) int64 grouped by cluster, starts (C,) and counts (C,) of each cluster's rows in ``cells``,
        means (C, 2) float64 fractional (row, col) of the centroids (sums of whole numbers: exact), centre (C,)
        int64 row index into ``cells``.
    """
    height, width = frontier.shape
    seen = np.zeros((height, width), dtype=np.bool_)
    n_front = 0
    for r in range(height):
        for c in range(width):
            if frontier[r, c]:
                n_front += 1
    cells = np.empty((n_front, 2), dtype=np.int64)
    starts = np.empty(n_front, dtype=np.int64)
    counts = np.empty(n_front, dtype=np.int64)
    centre = np.empty(n_front, dtype=np.int64)
    means = np.empty((n_front, 2))
    stack = np.empty(n_front, dtype=np.int64)
    members = np.empty(n_front, dtype=np.int64)
    used = 0
    n_clusters = 0
    for r0 in range(height):
        for c0 in range(width):
            if not frontier[r0, c0] or seen[r0, c0]:
                continue
            seen[r0, c0] = True
            stack[0] = r0 * width + c0
            top = 1
            size = 0
            while top > 0:
                top -= 1
                node = stack[top]
                members[size] = node
                size += 1
                r = node // width
                c = node % width
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        rr = r + dr
                        cc = c + dc
                        if 0 <= rr < height and 0 <= cc < width and frontier[rr, cc] and not seen[rr, cc]:
                            seen[rr, cc] = True
                            stack[top] = rr * width + cc
                            top += 1
            if size < min_size:
                continue
            order = np.sort(members[:size])
            sum_r = 0.0
            sum_c = 0.0
            for k in range(size):
                sum_r += order[k] // width
                sum_c += order[k] % width
            mean_r = sum_r / size
            mean_c = sum_c / size
            best = -1
            best_d2 = np.inf
            for k in range(size):
                r = order[k] // width
                c = order[k] % width
                cells[used + k, 0] = r
                cells[used + k, 1] = c
                if reachable[r, c]:
                    d2 = (r - mean_r) ** 2 + (c - mean_c) ** 2
                    if d2 < best_d2:
                        best_d2 = d2
                        best = used + k
            starts[n_clusters] = used
            counts[n_clusters] = size
            means[n_clusters, 0] = mean_r
            means[n_clusters, 1] = mean_c
            centre[n_clusters] = best
            n_clusters += 1
            used += size
    return cells[:used], starts[:n_clusters], counts[:n_clusters], means[:n_clusters], centre[:n_clusters]


def visible_unknown_m2(classes: np.ndarray, frame: GridMap, centres_rc: np.ndarray, max_range_m: float,
                       n_rays: int) -> np.ndarray:
    """(F,) float64 unknown area that rays from each centre cell ((F, 2) row, col) cross before an occupied cell or
    ``max_range_m``: the information gain of `find_frontiers`, for any classes (a privileged demonstrator's view of
    the truth, for example)."""
    centres = np.ascontiguousarray(np.asarray(centres_rc, dtype=np.int64).reshape(-1, 2))
    if centres.shape[0] == 0:
        return np.zeros(0)
    cells = _unknown_in_view(np.ascontiguousarray(classes, dtype=np.int8), centres, int(n_rays),
                             float(max_range_m / frame.cell_size_m))
    return cells * frame.cell_size_m**2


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
