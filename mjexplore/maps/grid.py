"""`GridMap`: ground-truth occupancy and the single cell <-> world convention."""

from __future__ import annotations

import functools
import math

from dataclasses import dataclass, field

import numpy as np

from mjexplore.errors import MapError

MAX_SIDE = 16384
"""Longest side, in cells, that a map loader accepts; larger files are refused before the grid is allocated."""
MAX_CELLS = 8192 * 8192
"""Most cells a loader accepts (64 Mi cells: 64 MiB as bool)."""


@dataclass(frozen=True)
class GridMap:
    """Occupancy truth of a building, as ROS map_server lays it out.

    The world frame has x along columns and y up the rows; cell ``(row, col)`` of an ``H``-row map has its
    centre at ``x = origin_x + (col + 0.5) * cell``, ``y = origin_y + (H - row - 0.5) * cell``. Row 0 is the
    top row of the file. ``origin_xy_m`` is the world position of the lower-left corner (0, 0 unless a ROS
    YAML says otherwise, or the loader padded an open boundary, which keeps the file's cells where they were).

    Attributes:
        occupied: (H, W) bool, True where a wall is. Stored read-only.
        cell_size_m: side of one cell in metres.
        origin_xy_m: world (x, y) of the map's lower-left corner.
        name: a label for logs and file names (usually the file stem).
    """

    occupied: np.ndarray
    cell_size_m: float = 1.0
    origin_xy_m: tuple[float, float] = (0.0, 0.0)
    name: str = ""
    _free_count: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise MapError(f"occupancy must be a non-empty 2D array, got shape {occ.shape}", self.name or None)
        if not (np.isfinite(self.cell_size_m) and self.cell_size_m > 0):
            raise MapError(f"cell size must be a positive number of metres, got {self.cell_size_m}", self.name or None)
        occ = np.array(occ, dtype=bool, copy=True)
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "origin_xy_m", (float(self.origin_xy_m[0]), float(self.origin_xy_m[1])))
        object.__setattr__(self, "_free_count", int((~occ).sum()))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridMap):
            return NotImplemented
        return (
            self.cell_size_m == other.cell_size_m
            and self.origin_xy_m == other.origin_xy_m
            and np.array_equal(self.occupied, other.occupied)
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in cells."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def height(self) -> int:
        return self.occupied.shape[0]

    @property
    def width(self) -> int:
        return self.occupied.shape[1]

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool, True where a robot may drive (a new array)."""
        return ~self.occupied

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the map in metres."""
        return self.width * self.cell_size_m, self.height * self.cell_size_m

    @property
    def free_count(self) -> int:
        return self._free_count

    @property
    def free_area_m2(self) -> float:
        return self._free_count * self.cell_size_m**2

    def cell_to_world(self, row, col):
        """World (x, y) in metres of the centres of cells; scalars or arrays of any matching shape."""
        row = np.asarray(row, dtype=float)
        col = np.asarray(col, dtype=float)
        x = self.origin_xy_m[0] + (col + 0.5) * self.cell_size_m
        y = self.origin_xy_m[1] + (self.height - row - 0.5) * self.cell_size_m
        if x.ndim == 0:
            return float(x), float(y)
        return x, y

    def world_to_cell(self, x, y):
        """(row, col) int indices of the cells holding world points (may fall outside the map)."""
        if isinstance(x, (float, int)) and isinstance(y, (float, int)) and math.isfinite(x) and math.isfinite(y):
            # the per-tick scalar case, without numpy
            return (self.height - 1 - math.floor((y - self.origin_xy_m[1]) / self.cell_size_m),
                    math.floor((x - self.origin_xy_m[0]) / self.cell_size_m))
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        col = np.floor((x - self.origin_xy_m[0]) / self.cell_size_m).astype(np.int64)
        row = self.height - 1 - np.floor((y - self.origin_xy_m[1]) / self.cell_size_m).astype(np.int64)
        if col.ndim == 0:
            return int(row), int(col)
        return row, col

    def in_bounds(self, row, col):
        """True where (row, col) indexes a cell of the map."""
        if isinstance(row, int) and isinstance(col, int):
            return 0 <= row < self.height and 0 <= col < self.width
        row = np.asarray(row)
        col = np.asarray(col)
        ok = (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)
        return bool(ok) if ok.ndim == 0 else ok

    def is_free_world(self, x, y):
        """True where world points lie on free cells inside the map."""
        row, col = self.world_to_cell(x, y)
        row = np.asarray(row)
        col = np.asarray(col)
        ok = self.in_bounds(row, col)
        ok = np.asarray(ok)
        out = np.zeros(ok.shape, dtype=bool)
        out[ok] = ~self.occupied[row[ok], col[ok]]
        return bool(out) if out.ndim == 0 else out

    def boundary_is_closed(self) -> bool:
        occ = self.occupied
        return bool(occ[0].all() and occ[-1].all() and occ[:, 0].all() and occ[:, -1].all())

    def closed(self) -> "GridMap":
        """This map with a one-cell wall ring added if any boundary cell is free.

        The origin moves one cell down-left, so every original cell keeps its world position.
        """
        if self.boundary_is_closed():
            return self
        padded = np.pad(self.occupied, 1, constant_values=True)
        ox, oy = self.origin_xy_m
        return GridMap(padded, self.cell_size_m, (ox - self.cell_size_m, oy - self.cell_size_m), self.name)

    def with_cell_size(self, cell_size_m: float) -> "GridMap":
        return GridMap(self.occupied, cell_size_m, self.origin_xy_m, self.name)


def nearest_true_cell(mask: np.ndarray, rc: tuple[int, int], max_radius_cells: int) -> tuple[int, int] | None:
    """The True cell of ``mask`` ((H, W) bool) nearest cell ``rc`` (Euclidean between cell centres, ties in raster
    order) within ``max_radius_cells``, or None: where a point that landed on a blocked cell snaps to."""
    r, c = int(rc[0]), int(rc[1])
    height, width = mask.shape
    r_lo, r_hi = max(r - max_radius_cells, 0), min(r + max_radius_cells + 1, height)
    c_lo, c_hi = max(c - max_radius_cells, 0), min(c + max_radius_cells + 1, width)
    if r_lo >= r_hi or c_lo >= c_hi:
        return None
    rows, cols = np.nonzero(mask[r_lo:r_hi, c_lo:c_hi])
    dist2 = (rows + r_lo - r) ** 2 + (cols + c_lo - c) ** 2
    ok = dist2 <= max_radius_cells**2
    if not ok.any():
        return None
    best = np.flatnonzero(ok)[np.argmin(dist2[ok])]  # nonzero is raster order; argmin takes the first
    return int(rows[best] + r_lo), int(cols[best] + c_lo)


def world_to_cell_affine(frame: GridMap) -> tuple[np.ndarray, np.ndarray]:
    """(p00, inverse basis) of ``frame``'s world -> cell map: fractional (row, col) = inverse @ (xy - p00) + 0.5,
    and ``floor`` of it is `GridMap.world_to_cell`. Read off `GridMap.cell_to_world`, so compiled kernels that
    convert points in bulk (beam ends, robot health checks) keep the one convention."""
    return _affine(frame.cell_size_m, tuple(frame.origin_xy_m), frame.height, frame.width)


@functools.lru_cache(maxsize=64)
def _affine(cell_size_m: float, origin_xy_m: tuple[float, float], height: int, width: int):
    frame = GridMap(np.zeros((height, width), dtype=bool), cell_size_m, origin_xy_m)
    p00 = np.array(frame.cell_to_world(0, 0))
    basis = np.stack([np.array(frame.cell_to_world(1, 0)) - p00, np.array(frame.cell_to_world(0, 1)) - p00], axis=1)
    inverse = np.linalg.inv(basis)
    p00.setflags(write=False)
    inverse.setflags(write=False)
    return p00, inverse
