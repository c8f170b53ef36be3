"""Costmap: where the robot's centre may go, and what it costs to pass close to walls."""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass

import cv2
import numpy as np

from mjexplore.mapping.cells import OCCUPIED, UNKNOWN
from mjexplore.mapping.occupancy import OccupancyMap
from mjexplore.maps.grid import GridMap


MAX_EXTRA_COST = 1000.0
"""Largest finite extra cost a distance search accepts (its queue has a bucket per unit of step cost)."""


@dataclass(frozen=True)
class CostmapConfig:
    """Inflation of obstacles by the robot's footprint, and a soft cost that keeps paths off walls.

    Distances are from a cell's centre to the nearest obstacle cell's face (centre distance minus half a cell).
    """

    robot_radius_m: float = 0.2
    """Radius of the robot's footprint."""
    inflation_margin_m: float = 0.1
    """Extra clearance on top of the radius; cells closer than radius + margin to an obstacle are lethal."""
    clearance_cost_weight: float = 1.0
    """Extra cost per unit length at the edge of the lethal zone, falling linearly to 0 at
    ``clearance_cost_range_m``; 1 makes a step there cost twice its length."""
    clearance_cost_range_m: float = 1.0
    """Cells closer than this to an obstacle (and not lethal) cost extra."""
    unknown_is_free: bool = True
    """Plan through unknown cells as if free: exploration goals lie at the edge of the unknown, and the robot
    replans as the LiDAR reveals it. False treats unknown as obstacle (safe, for known-map navigation)."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_nonnegative

        require_nonnegative(self, "robot_radius_m", "inflation_margin_m", "clearance_cost_weight",
                            "clearance_cost_range_m")
        if self.clearance_cost_weight > MAX_EXTRA_COST:
            raise ValueError(f"CostmapConfig.clearance_cost_weight must be at most {MAX_EXTRA_COST:g}, "
                             f"got {self.clearance_cost_weight}")

    @property
    def lethal_radius_m(self) -> float:
        return self.robot_radius_m + self.inflation_margin_m


@dataclass(frozen=True)
class Costmap:
    """What the planner reads.

    Attributes:
        traversable: (H, W) bool, cells the robot's centre may occupy.
        cost: (H, W) float32 extra cost per unit length of entering a cell: >= 0 (at most `MAX_EXTRA_COST`),
            inf where not traversable.
        frame: the map's frame, for world coordinates.
    """

    traversable: np.ndarray
    cost: np.ndarray
    frame: GridMap

    def __post_init__(self) -> None:
        if self.traversable.shape != self.frame.shape or self.cost.shape != self.frame.shape:
            raise ValueError(
                f"traversable {self.traversable.shape} and cost {self.cost.shape} must both have the frame's shape "
                f"{self.frame.shape}"
            )
        # Read-only views (no copy): a costmap is a value, and the compiled planner then sees one array type.
        for name, dtype in (("traversable", np.bool_), ("cost", np.float32)):
            view = np.ascontiguousarray(getattr(self, name), dtype=dtype).view()
            view.setflags(write=False)
            object.__setattr__(self, name, view)

    @property
    def shape(self) -> tuple[int, int]:
        return self.traversable.shape  # type: ignore[return-value]

    @functools.cached_property
    def framed(self) -> tuple[np.ndarray, np.ndarray]:
        """(framed, offsets): the extra costs as a flat float32 grid framed by a row and a column of lethal
        cells on every side, and the flat offsets of the 8 neighbours there. Kept with the costmap (a value: the
        arrays it was built from must not change), so its searches (replans, a decision's rankings) step by
        fixed offsets, with no bounds test or division.

        Neighbour k = ``node + offsets[0, k]``: 0-3 straight (up, down, left, right), 4-7 diagonal (up-left,
        up-right, down-left, down-right); a diagonal's cells beside it are ``node + offsets[1, k]`` and
        ``node + offsets[2, k]``; ``offsets[3:5, k]`` is the step's (row, col) change. Cell (r, c) is flat
        ``(r + 1) * (W + 2) + c + 1``.

        The graph both searches walk, neighbours in this order: a step costs its length (1, or sqrt 2
        diagonally) times 1 + the entered cell's extra cost; lethal cells (inf) are never entered, and a diagonal
        step needs both cells beside it passable (no cutting past a lethal corner). Both searches write the step
        out: as a function numba leaves it uninlined, and its forced inlining is slower still (docs/performance.md).
        """
        return _framed(self.cost)

    @functools.cached_property
    def dearest_extra(self) -> float:
        """The largest finite extra cost (0 without any), for the distance search's bucket ring, which also
        needs every cost >= 0: a ValueError otherwise. Kept with the costmap, as a decision's searches share it."""
        cost = self.cost
        if np.isnan(cost).any() or (cost < 0).any():
            raise ValueError("costmap extra costs must be >= 0 (the bucket queue relies on it)")
        dearest = float(cost[np.isfinite(cost)].max(initial=0.0))
        if dearest > MAX_EXTRA_COST:
            raise ValueError("costmap extra costs above MAX_EXTRA_COST: a ring of buckets that long is a waste")
        return dearest


def _framed(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`Costmap.framed`: one pass over the grid (the frame is written alone, the inside copied row by row)."""
    height, width = cost.shape
    wp = width + 2
    framed = np.empty((height + 2, wp), dtype=np.float32)
    framed[0, :] = framed[-1, :] = np.inf
    framed[:, 0] = framed[:, -1] = np.inf
    framed[1:-1, 1:-1] = cost
    offsets = np.empty((5, 8), dtype=np.int64)
    for k, (dr, dc) in enumerate(((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))):
        offsets[:, k] = (dr * wp + dc, dr * wp, dc, dr, dc)
    framed.setflags(write=False)
    offsets.setflags(write=False)
    return framed.reshape(-1), offsets


def build_costmap(classes: np.ndarray, frame: GridMap, config: CostmapConfig | None = None) -> Costmap:
    """Inflate obstacles of a classified map into a `Costmap`.

    Args:
        classes: (H, W) int8 of `UNKNOWN`, `FREE`, `OCCUPIED` (`OccupancyMap.classes`).
        frame: the map's frame (`OccupancyMap.frame`); its cell size is the resolution.
        config: inflation and clearance cost.
    """
    config = config if config is not None else CostmapConfig()
    if classes.shape != frame.shape:
        raise ValueError(f"classes has shape {classes.shape}, the frame {frame.shape}")
    return _from_obstacles(_obstacles(classes, config), frame, config)


def _obstacles(classes: np.ndarray, config: CostmapConfig) -> np.ndarray:
    """(H, W) bool: what the costmap inflates (occupied cells, and unknown ones unless they count as free)."""
    obstacle = classes == OCCUPIED
    if not config.unknown_is_free:
        obstacle |= classes == UNKNOWN
    return obstacle


def _reach_cells(frame: GridMap, config: CostmapConfig) -> float:
    """How far (in cells) an obstacle's lethal zone and clearance cost reach."""
    return max(config.clearance_cost_range_m, config.lethal_radius_m) / frame.cell_size_m


def _from_obstacles(obstacle: np.ndarray, frame: GridMap, config: CostmapConfig) -> Costmap:
    cost = np.zeros(obstacle.shape, dtype=np.float32)
    lethal = np.zeros(obstacle.shape, dtype=bool)
    box = _obstacle_box(obstacle, _reach_cells(frame, config))
    if box is not None:
        # Beyond the box (the obstacles' bounding box grown by the reach of the cost) every cell is farther from
        # every obstacle than the cost reaches: cost 0, not lethal. Inside it the transforms give what they would
        # on the whole map (a shortest chamfer path stays within the bounding box of its two ends). While a
        # team explores a large building, its maps' walls cover a small part of the frame.
        r0, r1, c0, c1 = box
        sub_cost, sub_lethal = _costs(obstacle[r0:r1, c0:c1], frame.cell_size_m, config)
        cost[r0:r1, c0:c1] = sub_cost
        lethal[r0:r1, c0:c1] = sub_lethal
    cost[lethal] = np.inf
    return Costmap(traversable=~lethal, cost=cost, frame=frame)


class CostmapBuilder:
    """The costmaps of one map as it grows, each the same as `build_costmap`'s to the bit, recomputed only
    around the obstacle cells that changed since the previous one.

    A cell's cost and lethality depend on the obstacles within the cost's reach alone (the argument of
    `build_costmap`'s box), so cells farther than that from every changed cell keep their values, and the
    others are recomputed from a window one reach wider. Between two costmaps of a robot's map its sweeps
    change walls in a few percent of the frame (median 4 % of room-64-64-8's with that margin): the distance
    transform, most of a build, shrinks with the window.
    """

    WHOLE_MAP_ABOVE = 0.5
    """Windows larger than this fraction of the map are recomputed as a whole (no gain in windowing)."""
    MAX_REACH_CELLS = 30.0
    """Reaches longer than this are rebuilt whole: from a chamfer distance of about 32 cells on, OpenCV's float
    transform rounds differently with the window's column alignment (by an ulp), and the patch would differ."""

    def __init__(self, frame: GridMap, config: CostmapConfig | None = None):
        self.frame = frame
        self.config = config if config is not None else CostmapConfig()
        self._obstacle: np.ndarray | None = None
        self._costmap: Costmap | None = None

    def build(self, classes: np.ndarray) -> Costmap:
        """The costmap of ``classes`` ((H, W) int8, `OccupancyMap.classes`) of the builder's map."""
        frame, config = self.frame, self.config
        if classes.shape != frame.shape:
            raise ValueError(f"classes has shape {classes.shape}, the frame {frame.shape}")
        obstacle = _obstacles(classes, config)
        previous = self._costmap
        if previous is None or _reach_cells(frame, config) > self.MAX_REACH_CELLS:
            costmap = _from_obstacles(obstacle, frame, config)
        else:
            pad = _pad(_reach_cells(frame, config))
            changed = _box(obstacle != self._obstacle)
            if changed is None:
                return previous  # the same obstacles: the same costmap
            inner = _grown(changed, pad, obstacle.shape)  # the cells whose values may change
            outer = _grown(inner, pad, obstacle.shape)  # the obstacles they depend on
            if (outer[1] - outer[0]) * (outer[3] - outer[2]) > self.WHOLE_MAP_ABOVE * obstacle.size:
                costmap = _from_obstacles(obstacle, frame, config)
            else:
                costmap = _patched(previous, obstacle, inner, outer, config)
        self._obstacle, self._costmap = obstacle, costmap
        return costmap


def _patched(previous: Costmap, obstacle: np.ndarray, inner: tuple[int, int, int, int],
             outer: tuple[int, int, int, int], config: CostmapConfig) -> Costmap:
    """``previous`` with the ``inner`` window recomputed from the obstacles of the ``outer`` one."""
    cost = np.array(previous.cost, copy=True)
    traversable = np.array(previous.traversable, copy=True)
    r0, r1, c0, c1 = inner
    o0, o1, p0, p1 = outer
    window = obstacle[o0:o1, p0:p1]
    if window.any():
        sub_cost, sub_lethal = _costs(window, previous.frame.cell_size_m, config)
        sub_cost = sub_cost[r0 - o0:r1 - o0, c0 - p0:c1 - p0]
        sub_lethal = sub_lethal[r0 - o0:r1 - o0, c0 - p0:c1 - p0]
        sub_cost[sub_lethal] = np.inf
        cost[r0:r1, c0:c1] = sub_cost
        traversable[r0:r1, c0:c1] = ~sub_lethal
    else:  # no obstacle within reach of the window: free and cost 0, as beyond `build_costmap`'s box
        cost[r0:r1, c0:c1] = 0.0
        traversable[r0:r1, c0:c1] = True
    return Costmap(traversable=traversable, cost=cost, frame=previous.frame)


def _grown(box: tuple[int, int, int, int], pad: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    r0, r1, c0, c1 = box
    return max(r0 - pad, 0), min(r1 + pad, shape[0]), max(c0 - pad, 0), min(c1 + pad, shape[1])


def _box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1): the bounding box (end exclusive) of a bool map's True cells; None if none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0]:rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def _pad(reach_cells: float) -> int:
    """How far beyond an obstacle its cost and lethal zone can change cells (the reach, and a margin)."""
    return int(np.ceil(reach_cells)) + 2


def _obstacle_box(obstacle: np.ndarray, reach_cells: float) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1): the obstacle cells' bounding box grown by `_pad`, clipped to the map; None without
    obstacles."""
    box = _box(obstacle)
    return None if box is None else _grown(box, _pad(reach_cells), obstacle.shape)


def _costs(obstacle: np.ndarray, cell_size_m: float, config: CostmapConfig) -> tuple[np.ndarray, np.ndarray]:
    """(cost without the lethal zone, lethal) of a window holding obstacles."""
    # Distance between cell centres (in cells, float32) by the 5x5 chamfer: exact along rows and columns,
    # within 2 % elsewhere, and several times cheaper than the exact transform (docs/performance.md), which every
    # plan pays. It only shapes the soft clearance cost; the lethal zone is exact.
    # Turned in place into metres of clearance: a 1024 x 1024 costmap stays at a few temporaries.
    clearance_m = cv2.distanceTransform((~obstacle).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)
    clearance_m -= 0.5
    np.maximum(clearance_m, 0.0, out=clearance_m)
    clearance_m *= np.float32(cell_size_m)
    lethal = cv2.dilate(obstacle.view(np.uint8), _disc(config.lethal_radius_m / cell_size_m + 0.5)) != 0
    band = config.clearance_cost_range_m - config.lethal_radius_m
    if band > 0 and config.clearance_cost_weight > 0:
        cost = np.subtract(np.float32(config.clearance_cost_range_m), clearance_m, dtype=np.float32)
        cost *= np.float32(config.clearance_cost_weight / band)
        np.clip(cost, 0.0, config.clearance_cost_weight, out=cost)
    else:
        cost = np.zeros(obstacle.shape, dtype=np.float32)
    return cost, lethal


@functools.lru_cache(maxsize=16)
def _disc(radius_cells: float) -> np.ndarray:
    """uint8 kernel of the cell offsets closer than ``radius_cells`` (centre to centre): dilating obstacles
    with it marks exactly the cells whose face clearance is below the lethal radius."""
    k = int(np.ceil(radius_cells))
    dr, dc = np.mgrid[-k:k + 1, -k:k + 1]
    return ((dr * dr + dc * dc) < radius_cells * radius_cells).astype(np.uint8)


def coarsen(costmap: Costmap, factor: int) -> Costmap:
    """A ``factor`` times coarser costmap for fast approximate path costs (goal selection, not driving).

    A coarse cell is traversable when any of its fine cells is, at the cheapest of their costs: narrow
    doors stay open, and walls (lethal bands wider than ``factor`` fine cells) stay closed. Fine cell
    (r, c) lies in coarse cell (r // factor, c // factor); a side that is not a multiple of ``factor`` is
    padded with lethal cells at the bottom and right, and the coarse frame's origin moves down so that
    both frames still share their top-left corner.

    Raises:
        ValueError: ``factor`` < 1.
    """
    if factor < 1:
        raise ValueError(f"cannot coarsen a costmap by {factor}")
    if factor == 1:
        return costmap
    h, w = costmap.shape
    pad_rows, pad_cols = -h % factor, -w % factor
    fine = costmap.cost
    if pad_rows or pad_cols:
        fine = np.pad(fine, ((0, pad_rows), (0, pad_cols)), constant_values=np.inf)
    cost = np.array(fine[0::factor, 0::factor], dtype=np.float32)
    for dr in range(factor):  # the minimum over each block, as f*f strided slices (a 4-axis min is far slower)
        for dc in range(factor):
            if dr or dc:
                np.minimum(cost, fine[dr::factor, dc::factor], out=cost)
    traversable = np.isfinite(cost)
    cell = costmap.frame.cell_size_m
    ox, oy = costmap.frame.origin_xy_m
    frame = GridMap(np.zeros(traversable.shape, dtype=bool), cell * factor, (ox, oy - pad_rows * cell),
                    costmap.frame.name)
    traversable.setflags(write=False)
    cost.setflags(write=False)
    return Costmap(traversable=traversable, cost=cost, frame=frame)


def with_discs(costmap: Costmap, centres_xy: np.ndarray, radius_m: float) -> Costmap:
    """The costmap with discs made lethal (teammates standing still, which the maps do not hold)."""
    centres = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
    if len(centres) == 0:
        return costmap
    frame = costmap.frame
    res = frame.cell_size_m
    r_cells = int(np.ceil(radius_m / res))
    cost = np.array(costmap.cost, copy=True)
    h, w = cost.shape
    for x, y in centres:
        row, col = frame.world_to_cell(float(x), float(y))
        r0, r1 = max(row - r_cells, 0), min(row + r_cells + 1, h)
        c0, c1 = max(col - r_cells, 0), min(col + r_cells + 1, w)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        cx, cy = frame.cell_to_world(rr, cc)
        inside = (cx - x) ** 2 + (cy - y) ** 2 <= radius_m**2
        cost[r0:r1, c0:c1][inside] = np.inf
    traversable = np.isfinite(cost)
    traversable.setflags(write=False)
    cost.setflags(write=False)
    return Costmap(traversable=traversable, cost=cost, frame=frame)


class _Kept:
    """A map's latest costmap per config, and the builders that rebuild it around changed walls."""

    def __init__(self) -> None:
        self.latest: dict[CostmapConfig, tuple[tuple, Costmap]] = {}
        self.builders: dict[CostmapConfig, CostmapBuilder] = {}


_KEPT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def costmap_of(occ: OccupancyMap, config: CostmapConfig | None = None) -> Costmap:
    """`build_costmap` of ``occ``, kept until its obstacles change (a third of a team's sweeps leave every wall as
    it was, and a decision's view and the plan to the goal it picks read the same map at the same instant), and
    rebuilt around the changed walls alone (`CostmapBuilder`). Kept per map (weakly: a dropped map takes its
    costmaps with it) and per config; change the map only through `OccupancyMap`'s methods, which bump the
    revisions this keys on."""
    config = config if config is not None else CostmapConfig()
    kept = _KEPT.get(occ)
    if kept is None:
        kept = _KEPT[occ] = _Kept()
    # Built from the obstacles alone: occupied cells, and unknown ones unless they count as free.
    key = (occ.occupied_revision if config.unknown_is_free else occ.class_revision,)
    latest = kept.latest.get(config)
    if latest is None or latest[0] != key:
        builder = kept.builders.get(config)
        if builder is None:
            builder = kept.builders[config] = CostmapBuilder(occ.frame, config)
        latest = kept.latest[config] = (key, builder.build(occ.classes()))
    return latest[1]
