"""Exploration throughput on room-64-64-8 with 4 robots (360 beams, 10 Hz, mapping, planning; no rendering).

Run: ``python benchmarks/bench_explore.py [--planners ...] [--seeds K] [--repeats R]``. Prints one JSON line per
run with the real-time factor and the wall-time split per stage (physics, LiDAR, mapping, comm, frontiers,
planning, control), and writes ``benchmarks/results/explore.json``. Single process, pinned to one core: the
figures are per core. A seed gives the same mission every time, so each is run ``--repeats`` times and the
fastest is reported (this VM's speed swings by up to 1.5x between runs of the same code); the rows also say
how much slower the slowest repeat was, and how fast the machine was just before: ``pace_ms_per_sim_s``, bare
MuJoCo stepping of the same world with the robots standing (no LiDAR, no mapping), fastest of 3 simulated
seconds; about 2.5 ms when this VM is at its fastest.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import mjexplore  # noqa: F401
from mjexplore.app.bench import one_core
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.fileio import atomic_write_json
from mjexplore.maps.catalog import resolve_map
from mjexplore.policies.registry import make_selector
from mjexplore.sim.physics import Simulation
from mjexplore.world.builder import World, build_world


def pace_ms_per_sim_s(world: World, seconds: float = 1.0, repeats: int = 3) -> float:
    """Wall ms per simulated second of bare physics (robots standing, no LiDAR): the machine's speed of the moment."""
    sim = Simulation(world)
    still = np.zeros((world.n_robots, 2))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step(still, seconds, lidar=False)
        best = min(best, time.perf_counter() - t0)
    return round(1e3 * best / seconds, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="room-64-64-8")
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--planners", nargs="+", default=["nearest", "infogain", "minpos"])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=900.0)
    ap.add_argument("--repeats", type=int, default=1, help="runs of each mission; the fastest is reported")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "explore.json")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    rows = []
    for planner in args.planners:
        for seed in range(args.seeds):
            runs = []
            pace = pace_ms_per_sim_s(build_world(resolve_map(args.map), args.robots, seed=seed))
            for _ in range(args.repeats):
                world = build_world(resolve_map(args.map), args.robots, seed=seed)
                exp = Exploration(world, make_selector(planner), ExploreConfig(time_limit_s=args.time_limit),
                                  seed=seed)
                runs.append(explore(exp))
            m = min(runs, key=lambda r: r["wall_time_s"])
            split = m["time_split_s"]
            wall = m["wall_time_s"]
            row = {
                "map": args.map, "robots": args.robots, "planner": planner, "seed": seed,
                "termination_reason": m["termination_reason"], "coverage": m["coverage"],
                "sim_time_s": m["sim_time_s"], "wall_time_s": wall, "real_time_factor": m["real_time_factor"],
                "repeats": args.repeats,
                "slowest_repeat_ratio": round(max(r["wall_time_s"] for r in runs) / wall, 3),
                "pace_ms_per_sim_s": pace,
                "time_split_s": split | {"other": round(wall - sum(split.values()), 4)},
                "time_split_share": {k: round(v / wall, 3) for k, v in split.items()},
                "ms_per_sim_s": {k: round(1e3 * v / m["sim_time_s"], 2) for k, v in split.items()},
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    atomic_write_json(args.out, {"machine": platform.processor() or platform.machine(), "results": rows})
    return 0


if __name__ == "__main__":
    with one_core():  # the figures are per core
        sys.exit(main())
