"""The learned planners' observation (paper 3.3.3, Figure 2): crop, scale, pad a map into a fixed tensor.

Layers (each binary): unknown, free, obstacle, frontier centres, then one layer per robot position.
The smallest rectangle holding known information (and every robot) is cropped, scaled so its long side
is ``size`` pixels, and padded to a square with unknown. The scale (metres per pixel) goes with it, since
the crop hides the map's true size. One function builds it for training, evaluation and distillation.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.mapping.occupancy import world_to_fractional_cell
from mjexplore.maps.grid import GridMap

OBS_SIZE = 100
UNKNOWN_LAYER, FREE_LAYER, OBSTACLE_LAYER, FRONTIER_LAYER = 0, 1, 2, 3
N_MAP_LAYERS = 4


@dataclass(frozen=True)
class Observation:
    """A built observation and the geometry that maps its pixels back to the world.

    Attributes:
        layers: (4 + n, S, S) uint8 in {0, 1}.
        scale_m_per_px: metres per pixel side.
        origin_cell: (row, col) in map cells of the crop's top-left corner, after centring in the square.
        cells_per_px: map cells per pixel side.
        frame: the map's frame.
        frontier_px: (F, 2) int (row, col) pixel of each frontier centre given (in order).
        robot_px: (n, 2) int pixel of each robot.
    """

    layers: np.ndarray
    scale_m_per_px: float
    origin_cell: tuple[float, float]
    cells_per_px: float
    frame: GridMap
    frontier_px: np.ndarray
    robot_px: np.ndarray
    content: tuple[int, int, int, int] = (0, OBS_SIZE, 0, OBS_SIZE)
    """(top, bottom, left, right) pixel box holding the map (exclusive ends); the rest is padding."""

    @property
    def size(self) -> int:
        return self.layers.shape[-1]

    def pixel_of(self, xy: np.ndarray) -> np.ndarray:
        """(K, 2) int pixels of world points (clipped into the image)."""
        rc = world_to_fractional_cell(self.frame, np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        fr, fc = rc[:, 0], rc[:, 1]
        pr = np.floor((fr - self.origin_cell[0]) / self.cells_per_px)
        pc = np.floor((fc - self.origin_cell[1]) / self.cells_per_px)
        top, bottom, left, right = self.content
        # Rounding the image size can lose the last partial pixel: keep points on the map, not the padding.
        return np.stack([np.clip(pr, top, bottom - 1), np.clip(pc, left, right - 1)], axis=1).astype(np.int64)

    def world_of(self, pixels: np.ndarray) -> np.ndarray:
        """(K, 2) world (x, y) of pixel centres."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        fr = self.origin_cell[0] + (px[:, 0] + 0.5) * self.cells_per_px
        fc = self.origin_cell[1] + (px[:, 1] + 0.5) * self.cells_per_px
        x0, y0 = self.frame.cell_to_world(0, 0)  # centre of cell (0, 0) is at fractional (0.5, 0.5)
        res = self.frame.cell_size_m
        return np.stack([x0 + (fc - 0.5) * res, y0 - (fr - 0.5) * res], axis=1)


def _crop_box(classes: np.ndarray, points_rc: np.ndarray) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1) of the smallest box holding every known cell and every point (exclusive ends)."""
    known = classes != UNKNOWN
    rows = np.flatnonzero(known.any(axis=1))
    cols = np.flatnonzero(known.any(axis=0))
    r = np.concatenate([rows[[0, -1]] if rows.size else [], points_rc[:, 0]]).astype(np.int64)
    c = np.concatenate([cols[[0, -1]] if cols.size else [], points_rc[:, 1]]).astype(np.int64)
    if r.size == 0:
        h, w = classes.shape
        return 0, h, 0, w
    return int(r.min()), int(r.max()) + 1, int(c.min()), int(c.max()) + 1


def build_observation(
    classes: np.ndarray,
    frame: GridMap,
    frontier_xy: np.ndarray,
    robot_xy: np.ndarray,
    size: int = OBS_SIZE,
) -> Observation:
    """Build the (4 + n, size, size) observation of a map.

    Args:
        classes: (H, W) int8 of UNKNOWN / FREE / OCCUPIED.
        frame: the map's frame.
        frontier_xy: (F, 2) world frontier centres.
        robot_xy: (n, 2) world robot positions (the layer order follows the rows).
        size: side of the square image.

    Downscaling keeps thin walls: a pixel is an obstacle if any of its cells is, free if at least half
    of them are free, unknown otherwise; upscaling repeats cells (nearest).
    """
    frontier_xy = np.asarray(frontier_xy, dtype=np.float64).reshape(-1, 2)
    robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)
    pts = np.concatenate([frontier_xy, robot_xy])
    pr, pc = frame.world_to_cell(pts[:, 0], pts[:, 1])
    points_rc = np.clip(np.stack([np.atleast_1d(pr), np.atleast_1d(pc)], axis=1), 0, np.array(classes.shape) - 1)
    r0, r1, c0, c1 = _crop_box(classes, points_rc.reshape(-1, 2))
    crop = classes[r0:r1, c0:c1]
    long_side = max(crop.shape)
    cells_per_px = long_side / size
    out_h = max(1, int(round(crop.shape[0] / cells_per_px)))
    out_w = max(1, int(round(crop.shape[1] / cells_per_px)))
    if cells_per_px > 1:
        frac = lambda mask: cv2.resize(mask.astype(np.float32), (out_w, out_h), interpolation=cv2.INTER_AREA)  # noqa: E731
        obstacle = frac(crop == OCCUPIED) > 1e-6
        free = (frac(crop == FREE) >= 0.5) & ~obstacle
    else:
        near = lambda mask: cv2.resize(mask.astype(np.uint8), (out_w, out_h), interpolation=cv2.INTER_NEAREST) > 0  # noqa: E731
        obstacle = near(crop == OCCUPIED)
        free = near(crop == FREE) & ~obstacle
    n = robot_xy.shape[0]
    layers = np.zeros((N_MAP_LAYERS + n, size, size), dtype=np.uint8)
    layers[UNKNOWN_LAYER] = 1
    top = (size - out_h) // 2
    left = (size - out_w) // 2
    layers[FREE_LAYER, top : top + out_h, left : left + out_w] = free
    layers[OBSTACLE_LAYER, top : top + out_h, left : left + out_w] = obstacle
    layers[UNKNOWN_LAYER, top : top + out_h, left : left + out_w] = ~(free | obstacle)
    obs = Observation(
        layers=layers, scale_m_per_px=float(cells_per_px * frame.cell_size_m),
        origin_cell=(r0 - top * cells_per_px, c0 - left * cells_per_px), cells_per_px=float(cells_per_px),
        frame=frame, frontier_px=np.zeros((0, 2), np.int64), robot_px=np.zeros((0, 2), np.int64),
        content=(top, top + out_h, left, left + out_w),
    )
    fpx = obs.pixel_of(frontier_xy) if len(frontier_xy) else np.zeros((0, 2), np.int64)
    rpx = obs.pixel_of(robot_xy)
    layers[FRONTIER_LAYER, fpx[:, 0], fpx[:, 1]] = 1
    for i in range(n):
        layers[N_MAP_LAYERS + i, rpx[i, 0], rpx[i, 1]] = 1
    return Observation(layers, obs.scale_m_per_px, obs.origin_cell, obs.cells_per_px, frame, fpx, rpx, obs.content)
