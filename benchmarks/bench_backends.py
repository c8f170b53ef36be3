"""Physics vs the training backends: the same explorations on each, wall time and completion-time gap.

Run: ``python benchmarks/bench_backends.py [--maps ...] [--planners ...] [--seeds K]``. For every (map, planner,
seed) the mission runs once per backend: ``physics`` (`Simulation`, the reference), ``kinematic-rate`` and
``kinematic-distance`` (`KinematicSimulation` with that scan mode; ``--kinematic-*`` flags set the rest of its
`KinematicConfig`) and ``event`` (`EventSimulation`, default `EventConfig`). Prints one JSON line per run and per (map, planner) summary, writes
``benchmarks/results/backends.json`` and ends with a markdown table. Single process: the figures are per core.

Summary fields per backend: mean wall time and process CPU time (steadier on a shared machine), real-time
factor, the sim stage's own wall time (physics or kinematics, plus LiDAR), speed ratios over physics (end to
end by wall and by CPU time, and of the sim stage alone), and the completion-time gap
(backend minus physics simulated time to the end of the mission, mean over seeds, and relative to physics).
The issue's targets: kinematic >= 10x faster than physics, completion within 10 %.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from mjexplore.app.bench import one_core
from mjexplore.app.cli_args import add_dataclass_args, dataclass_from_args
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.fileio import atomic_write_json
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.maps.catalog import resolve_map
from mjexplore.policies.registry import make_selector
from mjexplore.world.builder import build_world

BACKENDS = ("physics", "kinematic-rate", "kinematic-distance", "event")
TARGET_SPEEDUP = 10.0
TARGET_GAP_PCT = 10.0


class _CountingExploration(Exploration):
    """Counts the scans it maps (the "distance" sweeps leave some robots out)."""

    def integrate(self, scans) -> None:
        self.scans_mapped = getattr(self, "scans_mapped", 0) + sum(scan is not None for scan in scans)
        super().integrate(scans)


def run_one(map_name: str, robots: int, planner: str, seed: int, backend: str, config: ExploreConfig,
            kinematic: KinematicConfig) -> dict:
    """One mission on one backend; the kinematic backend replaces the runner's `Simulation` for its duration."""
    world = build_world(resolve_map(map_name), robots, seed=seed)
    selector = make_selector(planner)
    if backend == "event":
        config = dataclasses.replace(config, backend="event")
    elif backend != "physics":
        kc = dataclasses.replace(kinematic, scan_mode=backend.removeprefix("kinematic-"))
        config = dataclasses.replace(config, backend="kinematic", kinematic=kc)
    exp = _CountingExploration(world, selector, config, seed=seed)
    cpu0 = time.process_time()
    m = explore(exp)
    cpu = time.process_time() - cpu0
    split = m["time_split_s"]
    return {
        "map": map_name, "robots": robots, "planner": planner, "seed": seed, "backend": backend,
        "completed": m["completed"], "termination_reason": m["termination_reason"], "coverage": m["coverage"],
        "sim_time_s": m["sim_time_s"], "time_to_coverage_s": m["time_to_coverage_s"],
        "wall_time_s": m["wall_time_s"], "real_time_factor": m["real_time_factor"],
        "cpu_time_s": round(cpu, 3), "sim_stage_wall_s": round(split["physics"] + split["lidar"], 4),
        "scans_mapped": getattr(exp, "scans_mapped", 0),
        "distance_m": round(float(sum(m["distance_m"])), 2), "collisions": m["collisions"],
        "time_split_s": split,
    }


def summarise(rows: list[dict]) -> dict:
    """Per backend means over seeds, and ratios and gaps against the physics runs of the same seeds."""
    base = {r["seed"]: r for r in rows if r["backend"] == "physics"}
    out = {"map": rows[0]["map"], "planner": rows[0]["planner"], "robots": rows[0]["robots"], "seeds": len(base),
           "backends": {}}
    for backend in BACKENDS:
        mine = [r for r in rows if r["backend"] == backend]
        if not mine:
            continue
        wall = float(np.mean([r["wall_time_s"] for r in mine]))
        cpu = float(np.mean([r["cpu_time_s"] for r in mine]))
        sim_t = float(np.mean([r["sim_time_s"] for r in mine]))
        stage = float(np.mean([r["sim_stage_wall_s"] for r in mine]))
        entry = {
            "completed": sum(r["completed"] for r in mine), "wall_time_s": round(wall, 3), "cpu_time_s": round(cpu, 3),
            "sim_time_s": round(sim_t, 2), "real_time_factor": round(sim_t / wall, 2),
            "sim_stage_wall_s": round(stage, 3), "sim_stage_real_time_factor": round(sim_t / stage, 1),
            "scans_mapped": round(float(np.mean([r["scans_mapped"] for r in mine])), 1),
        }
        if base and backend != "physics":
            ref = [base[r["seed"]] for r in mine]
            gap = [r["sim_time_s"] - b["sim_time_s"] for r, b in zip(mine, ref)]
            ref_wall = float(np.mean([b["wall_time_s"] for b in ref]))
            ref_cpu = float(np.mean([b["cpu_time_s"] for b in ref]))
            ref_stage = float(np.mean([b["sim_stage_wall_s"] for b in ref]))
            ref_time = float(np.mean([b["sim_time_s"] for b in ref]))
            entry |= {
                "speedup": round(ref_wall / wall, 2), "cpu_speedup": round(ref_cpu / cpu, 2),
                "sim_stage_speedup": round(ref_stage / stage, 2),
                "completion_gap_s": round(float(np.mean(gap)), 2),
                "completion_gap_pct": round(100 * float(np.mean(gap)) / ref_time, 1),
                # A mission is chaotic (one seed alone swings by +-35 %): the standard error of the paired gap
                # says how far the mean can be trusted.
                "completion_gap_pct_se": round(100 * float(np.std(gap, ddof=1) / np.sqrt(len(gap))) / ref_time, 1)
                if len(gap) > 1 else None,
                "completion_gap_pct_per_seed": [round(100 * g / b["sim_time_s"], 1) for g, b in zip(gap, ref)],
            }
        out["backends"][backend] = entry
    return out


def pooled(summaries: list[dict]) -> dict:
    """Per backend, the relative completion gap of every (map, planner, seed) pooled: mean and standard error."""
    out = {}
    for backend in BACKENDS:
        gaps = [g for s in summaries for g in s["backends"].get(backend, {}).get("completion_gap_pct_per_seed", [])]
        if len(gaps) > 1:
            out[backend] = {"runs": len(gaps), "completion_gap_pct": round(float(np.mean(gaps)), 2),
                            "completion_gap_pct_se": round(float(np.std(gaps, ddof=1) / np.sqrt(len(gaps))), 2),
                            "mean_abs_pair_gap_pct": round(float(np.mean(
                                [abs(s["backends"][backend]["completion_gap_pct"]) for s in summaries
                                 if backend in s["backends"]])), 2)}
    return out


def markdown(summaries: list[dict]) -> str:
    lines = ["| map | planner | backend | done | sim time s | wall s | RTF | speedup | CPU speedup "
             "| sim-stage speedup | gap s | gap % (± s.e.) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        for backend, e in s["backends"].items():
            lines.append(
                f"| {s['map']} | {s['planner']} | {backend} | {e['completed']}/{s['seeds']} | {e['sim_time_s']} "
                f"| {e['wall_time_s']} | {e['real_time_factor']} | {e.get('speedup', '-')} "
                f"| {e.get('cpu_speedup', '-')} "
                f"| {e.get('sim_stage_speedup', '-')} | {e.get('completion_gap_s', '-')} "
                f"| {e.get('completion_gap_pct', '-')}"
                + (f" ± {e['completion_gap_pct_se']}" if e.get("completion_gap_pct_se") is not None else "") + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="+", default=["room-32-32-4", "room-64-64-8"])
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--planners", nargs="+", default=["nearest", "infogain", "minpos"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=BACKENDS)
    ap.add_argument("--time-limit", type=float, default=900.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "backends.json")
    add_dataclass_args(ap, KinematicConfig, "kinematic", exclude=("scan_mode",))
    args = ap.parse_args(argv)
    kinematic = dataclass_from_args(args, KinematicConfig, "kinematic")
    config = ExploreConfig(time_limit_s=args.time_limit)
    runs, summaries = [], []
    for map_name in args.maps:
        for planner in args.planners:
            rows = []
            for seed in range(args.seeds):
                for backend in args.backends:
                    row = run_one(map_name, args.robots, planner, seed, backend, config, kinematic)
                    rows.append(row)
                    print(json.dumps(row), flush=True)
            summaries.append(summarise(rows))
            print(json.dumps({"summary": summaries[-1]}), flush=True)
            runs += rows
            write(args.out, kinematic, summaries, runs)  # a sweep that dies keeps the pairs it finished
    print(json.dumps({"pooled": pooled(summaries)}))
    print(markdown(summaries))
    return 0


def write(path: Path, kinematic: KinematicConfig, summaries: list[dict], runs: list[dict]) -> None:
    atomic_write_json(path, {
        "machine": platform.processor() or platform.machine(), "python": platform.python_version(),
        "kinematic_config": {k: v if np.isfinite(v) else str(v) if isinstance(v, float) else v
                             for k, v in dataclasses.asdict(kinematic).items() if k != "scan_mode"},
        "targets": {"speedup": TARGET_SPEEDUP, "completion_gap_pct": TARGET_GAP_PCT},
        "pooled": pooled(summaries), "summaries": summaries, "runs": runs,
    })


if __name__ == "__main__":
    with one_core():  # the figures are per core
        sys.exit(main())
