"""Physics + LiDAR throughput for 1/4/8 robots on room-64-64-8 and a 256-cell map.

Run: ``python benchmarks/bench_sim.py [--seconds S]``. Prints one JSON line per case and writes
``benchmarks/results/sim.json``. Single process, single thread: the numbers are per core.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import mjexplore  # noqa: F401
from mjexplore.app.bench import bench_sim, one_core
from mjexplore.fileio import atomic_write_json
from mjexplore.maps.catalog import resolve_map
from mjexplore.world.builder import build_world

CASES = [("room-64-64-8", 1), ("room-64-64-8", 4), ("room-64-64-8", 8), ("Berlin_1_256", 1), ("Berlin_1_256", 4),
         ("Berlin_1_256", 8)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sim.json")
    args = ap.parse_args(argv)
    rows = []
    for name, robots in CASES:
        world = build_world(resolve_map(name), robots, seed=0)
        row = bench_sim(world, seconds=args.seconds, seed=0).to_dict()
        rows.append(row)
        print(json.dumps(row), flush=True)
    atomic_write_json(args.out, {"machine": platform.processor() or platform.machine(), "python": sys.version.split()[0],
                                 "results": rows})
    return 0


if __name__ == "__main__":
    with one_core():  # the figures are per core
        sys.exit(main())
