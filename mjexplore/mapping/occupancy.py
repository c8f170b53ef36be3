"""Log-odds occupancy grid built from `Scan`s, merged between teammates, scored against ground truth.

The map's cells are about 0.25 m whatever the truth's: finer than a 1 m Moving AI grid, so that the LiDAR's
view of a wall is not quantised to whole metres, and coarser than a 0.05 m SLAM map, whose cells would make
every sweep, merge and plan 25 times dearer for nothing the robots need (`OccupancyConfig.mode` says how the
two grids lie on each other). Its cell <-> world convention is that of `GridMap`: the map holds a `GridMap`
of its own shape as ``frame`` and every conversion goes through it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from mjexplore.errors import MapError
from mjexplore.sim.lidar import Scan
from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.grid import GridMap, nearest_true_cell, world_to_cell_affine


_SURFACE_EPS_CELLS = 1e-2
"""A hit lies on the obstacle's surface, which in a grid-aligned building is a cell boundary; the end point is
pushed this far (in cells) along the beam so that it falls into the obstacle's cell, not the free one before it."""
HIT_PUSH_SIGMAS = 2.0
"""With range noise, a hit's end is also pushed this many of the scan's stated sigmas along the beam. Half of
all returns fall short of the surface: unpushed, each marks the free cell in front of the wall with a hit, and
since one hit outweighs two misses, every wall grows by a cell (measured: 5 cm of noise left ~14 % of a small
map unknown and ended every mission with its frontiers given up). Pushed, only the ~2 % of returns shorter
than 2 sigma do, and the misses of the other sweeps keep those cells free; walls are thick, so a return
pushed past the surface still ends inside the obstacle (as long as 2 sigma stays well under the walls'
thickness: 1 m walls here, sigma up to ~0.2 m)."""
OCCUPANCY_MODES = ("map", "fixed")
"""`OccupancyConfig.mode` values."""
MAX_OCCUPANCY_SIDE = 16384
"""Longest side, in cells, of an occupancy grid."""
MAX_OCCUPANCY_CELLS = 4096 * 4096
"""Most cells of an occupancy grid (16 Mi: 64 MiB of log-odds per robot, a square kilometre at 0.25 m)."""
START_SNAP_CELLS = 2
"""A start whose own occupancy cell is not wholly free (a wall pixel reaches into it) seeds the reachable
truth from the nearest wholly free cell within this many cells."""
_EDGE_EPS_CELLS = 1e-9
"""Cell edges of two grids closer than this (in truth cells) coincide: 120 cells of 0.03 m are 15 of 0.24 m,
not 14.999999999999998."""


@dataclass(frozen=True)
class OccupancyConfig:
    """Resolution and the inverse sensor model of the occupancy map (log-odds ``l = log(p / (1 - p))``)."""

    resolution_m: float = 0.25
    """Side of an occupancy cell: exactly this with mode "fixed"; with mode "map", the size nearest to it that
    is a whole number of the truth map's cells or a whole fraction of one (`resolution_for`)."""
    mode: str = "map"
    """How the occupancy grid lies on the truth map (both share its lower-left corner). "map": it follows the
    map's cells, an occupancy cell being a block of k x k of them (0.05 m maps: 5 x 5, at 0.25 m; 0.03 m maps:
    8 x 8, at 0.24 m) or a k-th of one (1 m maps: 0.25 m), so that cell edges coincide. "fixed": exactly
    ``resolution_m`` whatever the map; edges need not coincide. Either way the truth is resampled onto the
    occupancy grid by `free_truth`."""
    l_hit: float = 0.85
    """Added to the cell a beam ended on (p = 0.7)."""
    l_miss: float = -0.4
    """Added to each cell a beam passed through (p = 0.4)."""
    l_min: float = -2.0
    """Lower clamp (p = 0.12): a cell seen free many times still flips after a few hits (moving teammates)."""
    l_max: float = 3.5
    """Upper clamp (p = 0.97)."""
    occupied_above: float = 0.5
    """Cells with log-odds above this are `OCCUPIED`: one hit suffices, a hit then a miss does not."""
    free_below: float = -0.2
    """Cells with log-odds below this are `FREE`: one miss suffices."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise ValueError(f"OccupancyConfig.resolution_m must be a positive length (m), got {self.resolution_m}")
        if self.mode not in OCCUPANCY_MODES:
            raise ValueError(f"OccupancyConfig.mode must be one of {', '.join(OCCUPANCY_MODES)}, got {self.mode!r}")
        from mjexplore.validation import require_finite

        require_finite(self, "l_hit", "l_miss", "l_min", "l_max", "occupied_above", "free_below")
        if not self.l_miss < 0 < self.l_hit:
            raise ValueError(f"OccupancyConfig needs l_miss < 0 < l_hit, got l_miss={self.l_miss}, l_hit={self.l_hit}")
        if not self.l_min < self.free_below < self.occupied_above < self.l_max:
            raise ValueError(
                "OccupancyConfig needs l_min < free_below < occupied_above < l_max, got "
                f"{self.l_min} < {self.free_below} < {self.occupied_above} < {self.l_max}"
            )

    def resolution_for(self, cell_size_m: float) -> float:
        """The occupancy resolution over a truth map of ``cell_size_m`` cells (see ``mode``).

        With mode "map": ``cell / k`` for maps coarser than ``resolution_m``, ``cell * k`` for finer ones, k the
        whole number (at least 1) nearest the ratio of the two.
        """
        if self.mode == "fixed":
            return self.resolution_m
        if cell_size_m >= self.resolution_m:
            resolution = cell_size_m / max(1, math.floor(cell_size_m / self.resolution_m + 0.5))
        else:
            resolution = cell_size_m * max(1, math.floor(self.resolution_m / cell_size_m + 0.5))
        return float(f"{resolution:.12g}")  # 0.3, not 0.30000000000000004 (edges within _EDGE_EPS_CELLS agree)


class OccupancyMap:
    """One robot's belief about a building: a log-odds grid over the truth map's rectangle.

    Attributes:
        frame: a `GridMap` of the map's shape, resolution and origin; only its cell <-> world conversion is used
            (its ``occupied`` is all False and means nothing).
        config: the sensor model and thresholds.
        logodds: (H, W) float32, 0 where nothing is known. Change it only through the methods (`update_cells`,
            `absorb`): they bump the revisions that key the cached `classes` (and planning's costmaps, `costmap_of`).
    """

    def __init__(self, frame: GridMap, config: OccupancyConfig | None = None, logodds: np.ndarray | None = None):
        self.frame = frame
        self.config = config if config is not None else OccupancyConfig()
        if self.config.mode == "fixed" and not math.isclose(frame.cell_size_m, self.config.resolution_m,
                                                             rel_tol=1e-9):  # per comm message
            raise ValueError(
                f"frame cell size {frame.cell_size_m} m differs from OccupancyConfig.resolution_m "
                f"{self.config.resolution_m} m"
            )
        self._mark: np.ndarray | None = None  # `update_cells` scratch
        self.class_revision = 0
        """Bumped by the changes that turn some cell's class (unknown / free / occupied); keys `classes`."""
        self.occupied_revision = 0
        """Bumped by the changes that make a cell occupied or not; keys planning's `costmap_of`."""
        self._classes: tuple | None = None
        if logodds is None:
            self.logodds = np.zeros(frame.shape, dtype=np.float32)
        else:
            logodds = np.asarray(logodds)
            if logodds.shape != frame.shape:
                raise ValueError(f"logodds has shape {logodds.shape}, the frame {frame.shape}")
            self.logodds = np.array(logodds, dtype=np.float32, copy=True)

    @classmethod
    def for_grid(cls, grid: GridMap, config: OccupancyConfig | None = None) -> "OccupancyMap":
        """An empty map over ``grid``'s rectangle at ``config.resolution_for(grid.cell_size_m)`` (`occupancy_frame`).

        Raises:
            MapError: the grid would have too many cells.
        """
        config = config if config is not None else OccupancyConfig()
        return cls(occupancy_frame(grid, config.resolution_for(grid.cell_size_m)), config)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in map cells."""
        return self.frame.shape

    @property
    def resolution_m(self) -> float:
        return self.frame.cell_size_m

    def copy(self) -> "OccupancyMap":
        return OccupancyMap(self.frame, self.config, self.logodds)

    def update(self, scan: Scan) -> np.ndarray:
        """Integrate one sweep; return the (H, W) bool mask of cells it observed (free or hit).

        See `update_cells`, which returns the same cells as flat indices.
        """
        mask = np.zeros(self.shape, dtype=bool)
        mask.reshape(-1)[self.update_cells(scan)] = True
        return mask

    def update_cells(self, scan: Scan) -> np.ndarray:
        """Integrate one sweep; return the flat indices (int64, each once) of the cells it observed.

        Each cell changes at most once per sweep: by ``l_hit`` if any beam ended on it with a hit, else by
        ``l_miss`` if any beam passed through it (or ended on it without a hit). That keeps a wall cell that
        grazing beams also cross from being cleared by its own sweep, and makes the result independent of beam
        order. A hit's end is pushed 1% of a cell along its beam, into the obstacle whose surface it lies on,
        plus `HIT_PUSH_SIGMAS` times the scan's stated range noise.
        Dropped beams (``valid`` False) and non-finite ranges are skipped; end cells off the map are not marked.
        A sweep touches a few thousand of the map's cells, so callers that track what was seen (the explorer,
        every sweep of every robot) update those alone rather than whole-map masks.
        """
        f = self.frame
        p00, inverse = world_to_cell_affine(f)
        start, ends, hit = _beam_ends(p00, inverse, float(scan.pose[0]), float(scan.pose[1]), float(scan.pose[2]),
                                      np.asarray(scan.ranges_m), np.asarray(scan.angles_rad),
                                      np.asarray(scan.valid, dtype=np.bool_), np.asarray(scan.hit, dtype=np.bool_),
                                      float(scan.range_sigma_m), float(scan.range_sigma_frac), float(f.cell_size_m),
                                      _SURFACE_EPS_CELLS, HIT_PUSH_SIGMAS)
        c = self.config
        if self._mark is None:
            self._mark = np.zeros(self.shape, dtype=np.uint8)  # all zero between sweeps
        cells, change = _integrate_scan(self.logodds, start, ends, hit, c.l_hit, c.l_miss, c.l_min, c.l_max,
                                        c.free_below, c.occupied_above, self._mark)
        self._changed(change)
        return cells

    def _changed(self, change: int) -> None:
        """Bump the revisions after a change with these `_class_change` bits."""
        if change & CLASS_CHANGED:
            self.class_revision += 1
        if change & OCCUPIED_CHANGED:
            self.occupied_revision += 1

    def classes(self) -> np.ndarray:
        """(H, W) int8 of `UNKNOWN`, `FREE`, `OCCUPIED`; read-only, kept until some cell changes class (a
        decision's view, its costmap and its frontiers classify the same map)."""
        if self._classes is None or self._classes[0] != self.class_revision:
            out = np.full(self.shape, UNKNOWN, dtype=np.int8)
            out[self.logodds < self.config.free_below] = FREE
            out[self.logodds > self.config.occupied_above] = OCCUPIED
            out.setflags(write=False)
            self._classes = (self.class_revision, out)
        return self._classes[1]

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool."""
        return self.logodds < self.config.free_below

    @property
    def occupied(self) -> np.ndarray:
        """(H, W) bool."""
        return self.logodds > self.config.occupied_above

    @property
    def unknown(self) -> np.ndarray:
        """(H, W) bool."""
        return ~self.known_mask

    @property
    def known_mask(self) -> np.ndarray:
        """(H, W) bool, free or occupied."""
        return (self.logodds < self.config.free_below) | (self.logodds > self.config.occupied_above)

    def explored_free_area_m2(self) -> float:
        return float(np.count_nonzero(self.free)) * self.resolution_m**2

    def absorb(self, other: "OccupancyMap") -> None:
        """Take in a teammate's map, in place, with the rule of `merge`."""
        exchange_maps([self, other], [[1], []])

    @property
    def nbytes(self) -> int:
        """Size of `to_bytes`, what a map message costs a communication model."""
        return self.logodds.nbytes

    def to_bytes(self) -> bytes:
        """The log-odds grid, float32 row-major (the frame and config travel out of band)."""
        return self.logodds.tobytes()

    @classmethod
    def from_bytes(cls, data: bytes, frame: GridMap, config: OccupancyConfig | None = None) -> "OccupancyMap":
        """Inverse of `to_bytes` for a map of ``frame``'s shape."""
        logodds = np.frombuffer(data, dtype=np.float32)
        if logodds.size != frame.height * frame.width:
            raise ValueError(f"{len(data)} bytes do not hold a float32 grid of shape {frame.shape}")
        return cls(frame, config, logodds.reshape(frame.shape))


def merge(maps: Sequence[OccupancyMap]) -> OccupancyMap:
    """Fuse maps of the same frame and config into a new one.

    Per cell, the log-odds of largest magnitude wins (the larger value on a tie): it is a maximum under a total
    order, so it is commutative, associative and idempotent. Idempotence matters because teammates exchange
    maps again and again: receiving the same evidence twice must not count it twice, as summing would.
    """
    if not maps:
        raise ValueError("merge needs at least one map")
    _check_same_frame(maps)
    if len(maps) == 1:
        return OccupancyMap(maps[0].frame, maps[0].config, maps[0].logodds)
    flat = [np.ascontiguousarray(m.logodds, dtype=np.float32).reshape(-1) for m in maps]
    out = np.empty(maps[0].shape, dtype=np.float32)
    c = maps[0].config
    _merge_all(flat[0], tuple(flat[1:]), out.reshape(-1), c.free_below, c.occupied_above)
    return OccupancyMap(maps[0].frame, c, out)


def exchange_maps(maps: Sequence[OccupancyMap], partners: Sequence[Sequence[int]]) -> None:
    """Every map takes in, with the rule of `merge`, the maps of its ``partners`` as they were before the
    exchange (a comm round: each robot gets what its linked teammates knew, not what they just received).

    One pass per map that takes anything in, reading all its partners at once; the merged arrays are new
    (nothing any map handed out is written to) and replace the old ones when every map is done.

    Args:
        partners: for each map, the indices of the maps it takes in (possibly none).
    """
    if len(partners) != len(maps):
        raise ValueError(f"{len(partners)} partner lists for {len(maps)} maps")
    _check_same_frame(maps)
    flat = [np.ascontiguousarray(m.logodds, dtype=np.float32).reshape(-1) for m in maps]
    c = maps[0].config
    merged = []
    for a, ps in enumerate(partners):
        if len(ps) == 0:
            continue
        out = np.empty(maps[a].shape, dtype=np.float32)
        change = _merge_all(flat[a], tuple(flat[int(b)] for b in ps), out.reshape(-1), c.free_below,
                            c.occupied_above)
        merged.append((a, out, change))
    for a, out, change in merged:
        maps[a].logodds = out
        maps[a]._changed(change)


def union_team_free(maps: Sequence[OccupancyMap], ever_free: np.ndarray, reachable: np.ndarray,
                    cells: np.ndarray | None = None) -> tuple[int, int]:
    """``ever_free |= merge(maps).free``, without building the merged map (the explorer samples the team's
    coverage a few times a simulated second), at ``cells`` (flat indices, repeats allowed) or everywhere.

    Only cells some robot scanned since the last call can have turned free in the merge: exchanges between
    teammates do not change it (a robot that takes in a teammate's map holds the merge of values the team
    already had). So the explorer passes the cells its sweeps observed meanwhile.

    Args:
        ever_free: (H, W) bool, updated in place.
        reachable: (H, W) bool.

    Returns:
        How many cells turned True in ``ever_free`` here: (of them reachable, all of them).
    """
    _check_same_frame(maps)
    flat = tuple(np.ascontiguousarray(m.logodds, dtype=np.float32).reshape(-1) for m in maps)
    if ever_free.shape != maps[0].shape or reachable.shape != maps[0].shape:
        raise ValueError(f"masks of shape {ever_free.shape} and {reachable.shape} for maps of shape {maps[0].shape}")
    if ever_free.dtype != np.bool_ or not ever_free.flags.c_contiguous:
        raise ValueError("ever_free must be a C-contiguous bool array (it is updated in place)")
    if cells is None:
        cells = np.arange(ever_free.size, dtype=np.int64)
    return _union_free(flat, maps[0].config.free_below, ever_free.reshape(-1), reachable.reshape(-1),
                       np.ascontiguousarray(cells, dtype=np.int64))


@njit(cache=True)
def _union_free(logodds, free_below, ever_free, reachable, cells):  # pragma: no cover - compiled
    known = 0
    ever = 0
    for k in cells:
        if ever_free[k]:
            continue
        best = logodds[0][k]
        for j in range(1, len(logodds)):
            if _wins(best, logodds[j][k]):
                best = logodds[j][k]
        if best < free_below:
            ever_free[k] = True
            ever += 1
            if reachable[k]:
                known += 1
    return known, ever


def fine_factor(cell_size_m: float, resolution_m: float) -> int:
    """How many map cells span one truth cell, for callers that need a whole number (training records of the
    bundled 1 m maps); `occupancy_frame` and `free_truth` take any two sizes.

    Raises:
        ValueError: ``cell_size_m`` is not an integer multiple of ``resolution_m``.
    """
    ratio = cell_size_m / resolution_m
    factor = int(round(ratio))
    if factor < 1 or abs(ratio - factor) > 1e-9 * max(ratio, 1.0):
        raise ValueError(
            f"the map's cell size {cell_size_m} m is not an integer multiple of the occupancy resolution "
            f"{resolution_m} m; pick a resolution that divides it (e.g. {cell_size_m / max(factor, 1)} m)"
        )
    return factor


def occupancy_frame(grid: GridMap, resolution_m: float) -> GridMap:
    """The frame of an occupancy map over ``grid`` at ``resolution_m``: same lower-left corner and name, as many
    cells as cover the map's rectangle (a strip beyond its top and right edges when its sides are not whole
    numbers of cells; the map's closed wall ring keeps robots and beams out of it).

    Raises:
        MapError: more than `MAX_OCCUPANCY_SIDE` cells a side or `MAX_OCCUPANCY_CELLS` in all.
    """
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise MapError(f"occupancy resolution must be a positive number of metres, got {resolution_m}",
                       grid.name or None)
    width_m, height_m = grid.size_m
    h, w = _cells_covering(height_m, resolution_m), _cells_covering(width_m, resolution_m)
    if max(h, w) > MAX_OCCUPANCY_SIDE or h * w > MAX_OCCUPANCY_CELLS:
        raise MapError(
            f"an occupancy grid of {resolution_m:g} m cells over this {width_m:g} x {height_m:g} m map would have "
            f"{h} x {w} cells (at most {MAX_OCCUPANCY_SIDE} a side, {MAX_OCCUPANCY_CELLS} in all); choose a "
            "coarser --occupancy-resolution-m or a smaller --cell-size", grid.name or None)
    return GridMap(np.zeros((h, w), dtype=bool), resolution_m, grid.origin_xy_m, grid.name)


def _cells_covering(length_m: float, resolution_m: float) -> int:
    ratio = length_m / resolution_m
    return max(1, math.ceil(ratio - _EDGE_EPS_CELLS * max(ratio, 1.0)))


def free_truth(grid: GridMap, frame: GridMap) -> np.ndarray:
    """The truth resampled onto ``frame``: (H, W) bool, True where the frame's cell lies wholly on free map cells.

    Why wholly: a cell that a wall pixel reaches into holds that wall's surface, so the beams that meet the
    wall end in it and the LiDAR marks it occupied, however little of it the wall fills. Cells the team can
    never see free must not count as free truth, or coverage could never reach its goal. The free area lost
    is a rim of less than one occupancy cell along every wall; where the map's cells split into whole
    occupancy cells (1 m maps at 0.25 m) nothing is lost and this is the map's cells repeated. Cells beyond
    the map's rectangle are not free. Vectorised over an integral image of the walls: each occupancy cell's
    block of map cells is counted in four look-ups.
    """
    cell, res = grid.cell_size_m, frame.cell_size_m
    k = _subdivision(grid, frame)
    if k:
        return np.repeat(np.repeat(grid.free, k, axis=0), k, axis=1)
    c_lo, c_hi = _spans(frame.width, res, frame.origin_xy_m[0] - grid.origin_xy_m[0], cell)
    u_lo, u_hi = _spans(frame.height, res, frame.origin_xy_m[1] - grid.origin_xy_m[1], cell)  # from the bottom
    inside = (((u_lo >= 0) & (u_hi < grid.height))[:, None]) & (((c_lo >= 0) & (c_hi < grid.width))[None, :])
    c_lo, c_hi = np.clip(c_lo, 0, grid.width - 1), np.clip(c_hi, 0, grid.width - 1) + 1
    u_lo, u_hi = np.clip(u_lo, 0, grid.height - 1), np.clip(u_hi, 0, grid.height - 1) + 1
    walls = cv2.integral(np.ascontiguousarray(grid.occupied[::-1], dtype=np.uint8))  # (H + 1, W + 1) int32
    count = (walls[np.ix_(u_hi, c_hi)] - walls[np.ix_(u_lo, c_hi)] - walls[np.ix_(u_hi, c_lo)]
             + walls[np.ix_(u_lo, c_lo)])
    return np.ascontiguousarray(((count == 0) & inside)[::-1])


def _subdivision(grid: GridMap, frame: GridMap) -> int:
    """k when each cell of ``grid`` is exactly k x k cells of ``frame`` (1 m maps at 0.25 m), else 0."""
    ratio = grid.cell_size_m / frame.cell_size_m
    k = round(ratio)
    exact = k >= 1 and abs(ratio - k) <= _EDGE_EPS_CELLS * k
    same = frame.origin_xy_m == grid.origin_xy_m and frame.shape == (grid.height * k, grid.width * k)
    return k if exact and same else 0


def _spans(n: int, resolution_m: float, offset_m: float, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """First and last (inclusive) map cell that each of ``n`` occupancy cells along an axis overlaps; the
    occupancy axis starts ``offset_m`` after the map's. Edges within `_EDGE_EPS_CELLS` count as the same."""
    lo_m = offset_m + np.arange(n, dtype=np.float64) * resolution_m
    lo = np.floor(lo_m / cell_m + _EDGE_EPS_CELLS).astype(np.int64)
    hi = np.ceil((lo_m + resolution_m) / cell_m - _EDGE_EPS_CELLS).astype(np.int64) - 1
    return lo, np.maximum(hi, lo)


def reachable_free_truth(
    grid: GridMap, starts_xy: np.ndarray, resolution_m: float = 0.25, connectivity: int = 4
) -> np.ndarray:
    """Free truth cells a robot can drive to from any start, on the occupancy grid of ``resolution_m``.

    Coverage counts only these: a sealed-off room is not something a team fails to explore. The default
    4-connectivity keeps robots from squeezing between two walls that only touch at a corner. Connectivity is
    that of `free_truth`, at the occupancy resolution: a crack narrower than a cell (a SLAM map's one-pixel
    gap in a closed door) connects nothing, as no robot passes it either. A start whose own cell is not wholly
    free seeds from the nearest one that is (`START_SNAP_CELLS`).

    Args:
        grid: ground truth.
        starts_xy: (N, 2) float world positions of the robots.
        resolution_m: the occupancy map's resolution (`OccupancyMap.resolution_m`).
        connectivity: 4 or 8.

    Returns:
        (H, W) bool on ``occupancy_frame(grid, resolution_m)``, the frame of ``OccupancyMap.for_grid(grid)``.

    Raises:
        ValueError: a start lies outside the map or on a wall (`MapError`: or has no wholly free cell near it).
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity}")
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    rows, cols = grid.world_to_cell(starts[:, 0], starts[:, 1])
    inside = grid.in_bounds(rows, cols)
    if not np.all(inside) or np.any(grid.occupied[rows, cols]):
        raise ValueError(f"every start must lie on a free cell of map {grid.name!r}, got {starts.tolist()}")
    frame = occupancy_frame(grid, resolution_m)
    k = _subdivision(grid, frame)
    if k:  # the map's own components, repeated: the same cells, a k * k times smaller labelling
        _, labels = cv2.connectedComponents(grid.free.view(np.uint8), connectivity=connectivity)
        reach = np.isin(labels, np.unique(labels[rows, cols]))
        return np.repeat(np.repeat(reach, k, axis=0), k, axis=1)
    free = free_truth(grid, frame)
    seeds = np.array([_free_cell_near(frame, free, x, y) for x, y in starts], dtype=np.int64).reshape(-1, 2)
    _, labels = cv2.connectedComponents(free.view(np.uint8), connectivity=connectivity)
    return np.isin(labels, np.unique(labels[seeds[:, 0], seeds[:, 1]]))


def _free_cell_near(frame: GridMap, free: np.ndarray, x: float, y: float) -> tuple[int, int]:
    """The cell of ``frame`` holding (x, y) if ``free`` there, else the free one within `START_SNAP_CELLS` of it
    whose centre is nearest that cell's (the first in raster order on a tie)."""
    rc = nearest_true_cell(free, frame.world_to_cell(float(x), float(y)), START_SNAP_CELLS)
    if rc is None:
        raise MapError(f"the start ({x:g}, {y:g}) has no occupancy cell of {frame.cell_size_m:g} m wholly on free "
                       f"space within {START_SNAP_CELLS} cells; choose a finer occupancy resolution",
                       frame.name or None)
    return rc


def coverage(occ_free_mask: np.ndarray, reachable_truth: np.ndarray) -> float:
    """Fraction of the reachable free truth that the map knows to be free.

    Args:
        occ_free_mask: (H, W) bool, `OccupancyMap.free`.
        reachable_truth: (H, W) bool, from `reachable_free_truth`.
    """
    if occ_free_mask.shape != reachable_truth.shape:
        raise ValueError(f"mask shapes differ: {occ_free_mask.shape} vs {reachable_truth.shape}")
    total = np.count_nonzero(reachable_truth)
    if total == 0:
        raise ValueError("reachable_truth has no cell; coverage is undefined")
    return np.count_nonzero(occ_free_mask & reachable_truth) / total


def world_to_fractional_cell(frame: GridMap, xy: np.ndarray) -> np.ndarray:
    """Continuous (row, col) of world points: ``floor`` gives ``frame.world_to_cell``; cell centres are at +0.5.

    Ray traversal needs sub-cell positions. The affine map is read off ``frame.cell_to_world`` rather than
    restated, so the convention stays on `GridMap`.

    Args:
        xy: (N, 2) float64 world points.

    Returns:
        (N, 2) float64.
    """
    p00, inverse = world_to_cell_affine(frame)
    return (np.asarray(xy, dtype=np.float64) - p00) @ inverse.T + 0.5


@njit(cache=True)
def _mark_beam(r0, c0, r1, c1, mark, touched, n_touched):  # pragma: no cover - compiled
    """Mark the cells a beam crosses as passed, in order (Amanatides & Woo traversal); cells off the grid are
    skipped.

    Where the beam passes exactly through a cell corner it steps diagonally: it only touches the cells beside.

    Args:
        r0, c0, r1, c1: float64 fractional (row, col) of the ends (see `world_to_fractional_cell`).
        mark: (H, W) uint8 per-sweep marks; touched: flat indices of the cells marked so far this sweep, of
            which there are ``n_touched``.

    Returns:
        (new n_touched, end_inside): ``end_inside`` when the end's cell is on the grid (it is marked last).
    """
    height, width = mark.shape
    row = int(np.floor(r0))
    col = int(np.floor(c0))
    end_row = int(np.floor(r1))
    end_col = int(np.floor(c1))
    dr = r1 - r0
    dc = c1 - c0
    inf = np.inf
    step_r = 1 if dr > 0 else -1
    step_c = 1 if dc > 0 else -1
    t_delta_r = 1.0 / abs(dr) if dr != 0 else inf
    t_delta_c = 1.0 / abs(dc) if dc != 0 else inf
    if dr > 0:
        t_max_r = (row + 1 - r0) * t_delta_r
    elif dr < 0:
        t_max_r = (r0 - row) * t_delta_r
    else:
        t_max_r = inf
    if dc > 0:
        t_max_c = (col + 1 - c0) * t_delta_c
    elif dc < 0:
        t_max_c = (c0 - col) * t_delta_c
    else:
        t_max_c = inf
    if 0 <= row < height and 0 <= col < width and mark[row, col] == 0:
        mark[row, col] = 1
        touched[n_touched] = row * width + col
        n_touched += 1
    # Each step moves row or col (or both) towards the end cell, so the loop ends exactly there.
    while row != end_row or col != end_col:
        if row == end_row:
            col += step_c
            t_max_c += t_delta_c
        elif col == end_col:
            row += step_r
            t_max_r += t_delta_r
        elif abs(t_max_r - t_max_c) <= 1e-12 * max(t_max_r, 1.0):
            row += step_r
            col += step_c
            t_max_r += t_delta_r
            t_max_c += t_delta_c
        elif t_max_r < t_max_c:
            row += step_r
            t_max_r += t_delta_r
        else:
            col += step_c
            t_max_c += t_delta_c
        if 0 <= row < height and 0 <= col < width and mark[row, col] == 0:
            mark[row, col] = 1  # a first mark this sweep: the cell joins those observed
            touched[n_touched] = row * width + col
            n_touched += 1
    end_inside = 0 <= end_row < height and 0 <= end_col < width
    return n_touched, end_inside


@njit(cache=True)
def _trace_buffer_size(r0, c0, r1, c1):  # pragma: no cover - compiled
    """How many cells `_mark_beam` may visit on this segment."""
    return abs(int(np.floor(r1)) - int(np.floor(r0))) + abs(int(np.floor(c1)) - int(np.floor(c0))) + 1


@njit(cache=True)
def _beam_ends(p00, inverse, x, y, yaw, ranges, angles, valid, hit, sigma_m, sigma_frac, cell_m, eps_cells,
               push_sigmas):  # pragma: no cover - compiled
    """Fractional (row, col) of the sensor and of each usable beam's end, hit ends pushed into their obstacle.

    A beam is usable when valid with a finite range >= 0. A hit's end moves along the beam by ``eps_cells``
    plus ``push_sigmas`` times the scan's stated range noise (in cells).

    Returns:
        start (2,), ends (M, 2) float64, and hit (M,) bool of the M usable beams.
    """
    start = np.empty(2)
    start[0] = inverse[0, 0] * (x - p00[0]) + inverse[0, 1] * (y - p00[1]) + 0.5
    start[1] = inverse[1, 0] * (x - p00[0]) + inverse[1, 1] * (y - p00[1]) + 0.5
    n = ranges.shape[0]
    ends = np.empty((n, 2))
    used_hit = np.empty(n, dtype=np.bool_)
    m = 0
    for b in range(n):
        r = np.float64(ranges[b])
        if not valid[b] or not np.isfinite(r) or r < 0:
            continue
        a = yaw + np.float64(angles[b])
        dx = r * np.cos(a)
        dy = r * np.sin(a)
        er = inverse[0, 0] * (x + dx - p00[0]) + inverse[0, 1] * (y + dy - p00[1]) + 0.5
        ec = inverse[1, 0] * (x + dx - p00[0]) + inverse[1, 1] * (y + dy - p00[1]) + 0.5
        if hit[b]:
            ar, ac = er - start[0], ec - start[1]
            length = np.sqrt(ar * ar + ac * ac)
            if length > 0:
                push = (eps_cells + push_sigmas * (sigma_m + sigma_frac * r) / cell_m) / max(length, 1e-12)
                er += ar * push
                ec += ac * push
        ends[m, 0] = er
        ends[m, 1] = ec
        used_hit[m] = hit[b]
        m += 1
    return start, ends[:m], used_hit[:m]


CLASS_CHANGED = 1
"""Change bit: some cell changed class (unknown / free / occupied)."""
OCCUPIED_CHANGED = 2
"""Change bit: some cell became or stopped being occupied (what a costmap depends on)."""


@njit(cache=True)
def _class_change(before, after, free_below, occupied_above):  # pragma: no cover - compiled
    """`CLASS_CHANGED` | `OCCUPIED_CHANGED` bits for one cell's log-odds going from ``before`` to ``after``."""
    was_occupied = before > occupied_above
    is_occupied = after > occupied_above
    if was_occupied != is_occupied:
        return CLASS_CHANGED | OCCUPIED_CHANGED
    if (before < free_below) != (after < free_below):
        return CLASS_CHANGED
    return 0


@njit(cache=True)
def _integrate_scan(logodds, start, ends, hit, l_hit, l_miss, l_min, l_max, free_below, occupied_above,
                    mark):  # pragma: no cover - compiled
    """Trace all beams into a per-cell mark (1 passed, 2 hit), then update each marked cell once.

    Args:
        logodds: (H, W) float32, updated in place.
        start: (2,) float64 fractional (row, col) of the sensor.
        ends: (B, 2) float64 fractional (row, col) of the beam ends.
        hit: (B,) bool.
        l_hit, l_miss, l_min, l_max, free_below, occupied_above: the `OccupancyConfig` values.
        mark: (H, W) uint8 scratch, all zero; left all zero.

    Returns:
        (K,) int64 flat indices of the cells observed, each once; and the `_class_change` bits of the sweep.
    """
    height, width = logodds.shape
    size = 1
    for b in range(ends.shape[0]):
        size = max(size, _trace_buffer_size(start[0], start[1], ends[b, 0], ends[b, 1]))
    touched = np.empty(min(ends.shape[0] * size, height * width), dtype=np.int64)  # a cell at most once
    n_touched = 0
    for b in range(ends.shape[0]):
        n_touched, end_inside = _mark_beam(start[0], start[1], ends[b, 0], ends[b, 1], mark, touched, n_touched)
        if end_inside and hit[b]:
            mark[int(np.floor(ends[b, 0])), int(np.floor(ends[b, 1]))] = 2
    change = 0
    for k in range(n_touched):
        r = touched[k] // width
        c = touched[k] % width
        delta = l_hit if mark[r, c] == 2 else l_miss
        before = logodds[r, c]
        after = min(max(before + delta, l_min), l_max)
        logodds[r, c] = after
        mark[r, c] = 0
        change |= _class_change(before, after, free_below, occupied_above)
    return touched[:n_touched].copy(), change


@njit(cache=True)
def _wins(x, y):  # pragma: no cover - compiled
    """Whether log-odds ``y`` beats ``x`` in a merge: larger magnitude, the larger value on a tie."""
    ax, ay = abs(x), abs(y)
    return ay > ax or (ay == ax and y > x)


@njit(cache=True)
def _merge_all(a, others, out, free_below, occupied_above):  # pragma: no cover - compiled
    """``out`` = `merge` of ``a`` and the arrays of the tuple ``others`` (all flat float32); returns the
    `_class_change` bits of the cells where ``out`` differs from ``a``."""
    change = 0
    for k in range(a.shape[0]):
        x = a[k]
        best = x
        for j in range(len(others)):
            if _wins(best, others[j][k]):
                best = others[j][k]
        out[k] = best
        if best != x:
            change |= _class_change(x, best, free_below, occupied_above)
    return change


def _check_same_frame(maps: Sequence[OccupancyMap]) -> None:
    first = maps[0]
    for other in maps[1:]:
        same = (
            other.shape == first.shape
            and other.frame.cell_size_m == first.frame.cell_size_m
            and other.frame.origin_xy_m == first.frame.origin_xy_m
        )
        if not same:
            raise ValueError(
                f"cannot merge maps of different frames: shape {other.shape} at {other.frame.origin_xy_m}, "
                f"{other.frame.cell_size_m} m vs shape {first.shape} at {first.frame.origin_xy_m}, "
                f"{first.frame.cell_size_m} m"
            )
        if other.config != first.config:
            raise ValueError(f"cannot merge maps of different configs: {other.config} vs {first.config}")
