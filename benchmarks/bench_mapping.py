"""Occupancy mapping throughput: 360-beam 25 m scans into a 64 m x 64 m building at 0.25 m (256 x 256 cells).

Scans are ray-marched on the truth map beforehand (1 cm steps), so only `OccupancyMap.update` is timed.
Prints JSON and writes ``benchmarks/results/mapping.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mjexplore.sim.lidar import Scan

from mjexplore.world.lidar import LidarConfig
from mjexplore.mapping import OccupancyMap, merge
from mjexplore.maps import GridMap, rooms_map

RESULTS = Path(__file__).resolve().parent / "results"


@dataclass(frozen=True)
class MappingBenchResult:
    map: str
    map_cells: tuple[int, int]
    beams: int
    max_range_m: float
    scans: int
    ms_per_scan: float
    scans_per_s: float
    classes_ms: float
    """`OccupancyMap.classes` on the whole map (computed, not the cached result)."""
    merge_4_maps_ms: float
    """`merge` of four robots' maps."""
    first_call_s: float
    """First update, numba load from cache (or compilation on a fresh checkout) included."""


def truth_scan(grid: GridMap, pose: tuple[float, float, float], lidar: LidarConfig, step_m: float = 0.01) -> Scan:
    """A perfect scan of the truth map, by marching each beam in ``step_m`` steps (vectorised)."""
    x, y, yaw = pose
    angles = lidar.angles_rad
    d = np.arange(step_m, lidar.max_range_m + step_m / 2, step_m)
    a = yaw + angles
    free = grid.is_free_world(x + np.cos(a)[:, None] * d, y + np.sin(a)[:, None] * d)
    hit = ~free.all(axis=1)
    ranges = np.where(hit, d[np.argmin(free, axis=1)] - step_m / 2, lidar.max_range_m)
    n = angles.size
    return Scan(ranges.astype(np.float32), angles.astype(np.float32), hit, np.ones(n, dtype=bool), pose, 0.0,
                lidar.max_range_m)


def random_poses(grid: GridMap, n: int, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """Poses at free truth cells (away from walls by at least a cell), random heading and sub-cell offset."""
    free = np.argwhere(grid.free)
    rows, cols = free[rng.integers(len(free), size=n)].T
    x, y = grid.cell_to_world(rows, cols)
    jitter = rng.uniform(-0.3, 0.3, size=(2, n)) * grid.cell_size_m
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    return [(float(a), float(b), float(c)) for a, b, c in zip(x + jitter[0], y + jitter[1], yaw)]


def bench_mapping(seed: int = 0, n_poses: int = 40, repeats: int = 25) -> MappingBenchResult:
    grid = rooms_map(seed, 64, 64)
    lidar = LidarConfig()
    rng = np.random.default_rng(seed)
    scans = [truth_scan(grid, pose, lidar) for pose in random_poses(grid, n_poses, rng)]

    occ = OccupancyMap.for_grid(grid)
    t0 = time.perf_counter()
    occ.update(scans[0])
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        for scan in scans:
            occ.update(scan)
    per_scan = (time.perf_counter() - t0) / (repeats * len(scans))

    fresh = [OccupancyMap(occ.frame, occ.config, occ.logodds) for _ in range(100)]  # no cached classes
    t0 = time.perf_counter()
    for m in fresh:
        m.classes()
    classes_s = (time.perf_counter() - t0) / 100

    maps = [OccupancyMap.for_grid(grid) for _ in range(4)]
    for i, scan in enumerate(scans):
        maps[i % 4].update(scan)
    t0 = time.perf_counter()
    for _ in range(100):
        merge(maps)
    merge_s = (time.perf_counter() - t0) / 100
    return MappingBenchResult(
        map=grid.name, map_cells=occ.shape, beams=lidar.n_beams, max_range_m=lidar.max_range_m,
        scans=repeats * len(scans), ms_per_scan=round(per_scan * 1e3, 4), scans_per_s=round(1.0 / per_scan, 1),
        classes_ms=round(classes_s * 1e3, 4), merge_4_maps_ms=round(merge_s * 1e3, 4), first_call_s=round(first, 3),
    )


def main() -> None:
    result = asdict(bench_mapping())
    text = json.dumps(result, indent=2)
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "mapping.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
