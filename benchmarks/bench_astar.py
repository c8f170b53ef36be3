"""Planning and frontier throughput on seeded random maps of 256, 512 and 1024 cells a side at 0.25 m.

Two kinds of map, each 64, 128 or 256 m a side at 1 m truth cells (upsampled x4): ``rooms``, labmaze room
layouts whose corridors form a tree, so a plan from corner to corner searches most of the map (the worst case);
and ``blocks``, open floors strewn with random boxes (a warehouse, where the heuristic guides well). A* runs on
the default inflated costmap of the fully known map, between seeded random traversable cells and from corner to
corner. Frontiers are found on a partial map built from a few perfect scans. Prints JSON and writes
``benchmarks/results/astar.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from bench_mapping import random_poses, truth_scan

from mjexplore.mapping.frontiers import find_frontiers
from mjexplore.world.lidar import LidarConfig
from mjexplore.mapping import FREE, OCCUPIED, OccupancyMap
from mjexplore.maps import GridMap, rooms_map
from mjexplore.planning import astar, build_costmap, nearest_traversable

RESULTS = Path(__file__).resolve().parent / "results"


@dataclass(frozen=True)
class PlanBenchResult:
    kind: str
    map: str
    map_cells: tuple[int, int]
    costmap_ms: float
    random_plans: int
    random_plan_ms_median: float
    random_plan_ms_max: float
    random_path_cells_median: float
    corner_plan_ms: float
    corner_path_cells: int
    corner_waypoints: int
    frontier_ms: float
    """`find_frontiers` (info gain included) on the partial map."""
    frontiers: int
    partial_map_scans: int


def blocks_map(seed: int, side_cells: int, density: float = 0.15) -> GridMap:
    """A walled square floor with random boxes of 1-4 m covering about ``density`` of it."""
    rng = np.random.default_rng(seed)
    occupied = np.zeros((side_cells, side_cells), dtype=bool)
    n_boxes = int(density * side_cells**2 / 6.25)
    corners = rng.integers(0, side_cells, size=(n_boxes, 2))
    sizes = rng.integers(1, 5, size=(n_boxes, 2))
    for (r, c), (h, w) in zip(corners, sizes):
        occupied[r : r + h, c : c + w] = True
    occupied[[0, -1], :] = True
    occupied[:, [0, -1]] = True
    return GridMap(occupied, 1.0, (0.0, 0.0), f"blocks-s{seed}")


def bench_size(
    kind: str, cells_per_side: int, seed: int = 0, n_plans: int = 20, n_scans: int = 8
) -> PlanBenchResult:
    side = cells_per_side // 4
    grid = rooms_map(seed, side, side) if kind == "rooms" else blocks_map(seed, side)
    occ = OccupancyMap.for_grid(grid)
    walls = np.repeat(np.repeat(grid.occupied, 4, axis=0), 4, axis=1)
    classes = np.where(walls, OCCUPIED, FREE).astype(np.int8)
    rng = np.random.default_rng(seed)

    t0 = time.perf_counter()
    costmap = build_costmap(classes, occ.frame)
    costmap_s = time.perf_counter() - t0
    free = np.argwhere(costmap.traversable)
    pairs = free[rng.integers(len(free), size=(n_plans, 2))]
    times, lengths = [], []
    for start, goal in pairs:
        t0 = time.perf_counter()
        path = astar(costmap, tuple(start), tuple(goal))
        times.append(time.perf_counter() - t0)
        lengths.append(0 if path is None else len(path.cells))
    h, w = costmap.shape
    radius = max(h, w) // 4
    corner_a = nearest_traversable(costmap, (0, 0), radius)
    corner_b = nearest_traversable(costmap, (h - 1, w - 1), radius)
    t0 = time.perf_counter()
    corner = astar(costmap, corner_a, corner_b)
    corner_s = time.perf_counter() - t0

    lidar = LidarConfig()
    for pose in random_poses(grid, n_scans, rng):
        occ.update(truth_scan(grid, pose, lidar))
    partial = occ.classes()
    t0 = time.perf_counter()
    repeats = 20
    for _ in range(repeats):
        frontiers = find_frontiers(partial, occ.frame, max_range_m=lidar.max_range_m)
    frontier_s = (time.perf_counter() - t0) / repeats
    return PlanBenchResult(
        kind=kind, map=grid.name, map_cells=costmap.shape, costmap_ms=round(costmap_s * 1e3, 3), random_plans=n_plans,
        random_plan_ms_median=round(float(np.median(times)) * 1e3, 3),
        random_plan_ms_max=round(float(np.max(times)) * 1e3, 3),
        random_path_cells_median=float(np.median(lengths)), corner_plan_ms=round(corner_s * 1e3, 3),
        corner_path_cells=0 if corner is None else len(corner.cells),
        corner_waypoints=0 if corner is None else len(corner.waypoints_xy),
        frontier_ms=round(frontier_s * 1e3, 3), frontiers=len(frontiers), partial_map_scans=n_scans,
    )


def main() -> None:
    bench_size("rooms", 256, n_plans=2, n_scans=1)  # numba load / compile, not timed below
    results = {"runs": [asdict(bench_size(kind, size)) for kind in ("rooms", "blocks") for size in (256, 512, 1024)]}
    text = json.dumps(results, indent=2)
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "astar.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
