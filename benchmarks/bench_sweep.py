"""Sweep throughput, local processes vs Ray tasks, on the same small real grid on this machine.

Run: ``python benchmarks/bench_sweep.py [--maps ...] [--planners ...] [--robots N ...] [--seeds K] [--jobs J]``.
Each backend runs the whole grid into its own fresh folder with J concurrent runs:

- ``local``: ``--jobs J`` worker processes (spawned for the sweep);
- ``ray``: a local Ray with J CPUs started and stopped by the sweep (what ``--backend ray`` costs on one machine);
- ``ray_warm``: the same tasks on a Ray already running (what a sweep on a standing cluster costs).

Reports runs per minute end to end (start-up included) and checks that every backend gave the same rows
as ``local`` (wall-clock columns excluded). Prints JSON and writes ``benchmarks/results/sweep.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from mjexplore.fileio import atomic_write_json
from mjexplore.experiments.sweep import RESULTS_CSV, WALL_CLOCK_COLUMNS, SweepConfig, run_sweep

RESULTS = Path(__file__).parent / "results" / "sweep.json"


def _rows(out_dir: Path) -> set[tuple]:
    with open(out_dir / RESULTS_CSV, newline="") as f:
        return {tuple(v for k, v in r.items() if k not in WALL_CLOCK_COLUMNS) for r in csv.DictReader(f)}


def _timed(config: SweepConfig) -> dict:
    t0 = time.perf_counter()
    outcome = run_sweep(config, progress=False)
    wall = time.perf_counter() - t0
    return {"runs": outcome.ran, "failed": outcome.failed, "wall_s": round(wall, 2),
            "runs_per_min": round(60.0 * outcome.ran / wall, 2)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=["tiny/four_rooms"])
    parser.add_argument("--planners", nargs="+", default=["nearest", "minpos"])
    parser.add_argument("--robots", nargs="+", type=int, default=[2])
    parser.add_argument("--comm-success", nargs="+", type=float, default=[0.8])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="concurrent runs (default: all cores)")
    parser.add_argument("--time-limit", type=float, default=600.0)
    args = parser.parse_args(argv)
    try:
        import ray
    except ImportError:
        print("bench_sweep: needs ray (pip install 'mjexplore[ray]')", file=sys.stderr)
        return 1

    grid = dict(maps=args.maps, planners=args.planners, robots=args.robots, comm_success=args.comm_success,
                seeds=args.seeds, time_limit_s=args.time_limit, jobs=args.jobs)
    result: dict = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "ray": ray.__version__},
                    "grid": {**grid, "runs": len(args.maps) * len(args.planners) * len(args.robots)
                             * len(args.comm_success) * args.seeds}}
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        tmp = Path(tmp)
        backends = {}
        backends["local"] = _timed(SweepConfig(**grid, out_dir=tmp / "local"))
        backends["ray"] = _timed(SweepConfig(**grid, backend="ray", out_dir=tmp / "ray"))
        t0 = time.perf_counter()
        ray.init(num_cpus=args.jobs, include_dashboard=False, log_to_driver=False)
        ray_start_s = time.perf_counter() - t0
        try:
            backends["ray_warm"] = _timed(SweepConfig(**grid, backend="ray", out_dir=tmp / "ray_warm"))
        finally:
            ray.shutdown()
        reference = _rows(tmp / "local")
        for name, figures in backends.items():
            figures["same_rows_as_local"] = _rows(tmp / name) == reference
    result["backends"] = backends
    result["ray_start_s"] = round(ray_start_s, 2)
    result["ray_over_local"] = round(backends["ray"]["runs_per_min"] / backends["local"]["runs_per_min"], 3)
    result["ray_warm_over_local"] = round(backends["ray_warm"]["runs_per_min"] / backends["local"]["runs_per_min"], 3)
    print(json.dumps(result))
    RESULTS.parent.mkdir(exist_ok=True)
    atomic_write_json(RESULTS, result)
    return 0 if all(b["same_rows_as_local"] and not b["failed"] for b in backends.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
