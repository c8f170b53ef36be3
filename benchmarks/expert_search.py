"""Which classic planner makes the strongest demonstrator: information gain's weights searched on training maps.

Run: ``python benchmarks/expert_search.py [--maps ...] [--robots 3] [--seeds 2] [--backend event]
[--full-comm | --comm-success 0.6] [--variants infogain:1,1,0.5 infogain:1,2,0.5 minpos ...]
[--out benchmarks/results/expert_search.json]``.

A variant is a planner name as ``--planner`` takes it; ``infogain:G,D,C`` is information gain with weights
gain G, distance D, coordination C. Every variant runs the same (map, seed) missions; the maps default to
training maps only (none of the report's unseen maps). Each finished mission is appended to ``OUT.jsonl``
at once, so a run that dies keeps its missions and a rerun skips them. The summary per variant: completed
missions, mean completion time (unfinished missions counted at their time limit) and the geometric mean,
with a 95 % interval, of its completion time over the reference variant's (the first listed) on the same
missions; the same per map family (`family`). Benchmarks are not tests: this prints figures and writes them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch

from mjexplore.errors import ConfigError
from mjexplore.fileio import atomic_write_json
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.metrics import completion_or_limit_s
from mjexplore.mission.comm import CommConfig
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.registry import make_selector
from mjexplore.validation import probability
from mjexplore.world.builder import build_world

TRAINING_MAPS = ("rooms:101", "rooms:102", "rooms:103", "maze:201", "maze:202", "room-64-64-8",
                 "random-32-32-10", "maze-32-32-2")
VARIANTS = ("infogain:1,1,0.5", "infogain:1,0.5,0.5", "infogain:1,2,0.5", "infogain:1,1,0",
            "infogain:1,1,1", "infogain:1,1,2", "infogain:1,2,1", "infogain:1,0.5,1", "infogain:1,2,2",
            "minpos", "nearest")


def run_one(spec: str, map_name: str, robots: int, seed: int, backend: str, full_comm: bool = False,
            comm_success: float = CommConfig.success_prob) -> dict:
    world = build_world(resolve_map(map_name), robots, seed=seed)
    config = ExploreConfig(backend=backend, comm=CommConfig(success_prob=comm_success, full=full_comm))
    m = explore(Exploration(world, make_selector(spec), config, seed=seed))
    return {"variant": spec, "map": map_name, "robots": robots, "seed": seed, "backend": backend,
            "full_comm": full_comm, "comm_success": comm_success,
            "completed": m["completed"], "termination_reason": m["termination_reason"],
            "completion_s": completion_or_limit_s(m),
            "sim_time_s": m["sim_time_s"], "wall_time_s": m["wall_time_s"]}


def family(map_name: str) -> str:
    """The map's kind: rooms and mazes (procedural and MAPF), or open (halls, cluttered and game maps), the two
    kinds on which the classic planners rank differently."""
    return "rooms/maze" if map_name.startswith(("rooms:", "maze:", "room-", "maze-")) else "open/game"


def summarise(rows: list[dict], reference: str) -> dict:
    by_key = {(r["variant"], r["map"], r["seed"]): r for r in rows}
    out = {}
    for spec in dict.fromkeys(r["variant"] for r in rows):
        mine = [r for r in rows if r["variant"] == spec]
        # Missions that the start's scans finish (0 s for every planner) have no ratio.
        logs = [math.log(max(r["completion_s"], 1.0) / max(by_key[(reference, r["map"], r["seed"])]["completion_s"], 1.0))
                for r in mine if (reference, r["map"], r["seed"]) in by_key]
        entry = {"missions": len(mine), "completed": sum(r["completed"] for r in mine),
                 "mean_completion_s": round(float(np.mean([r["completion_s"] for r in mine])), 1)}
        if len(logs) > 1:
            mean, half = float(np.mean(logs)), 1.96 * float(np.std(logs, ddof=1)) / math.sqrt(len(logs))
            entry |= {"ratio_to_reference": round(math.exp(mean), 3),
                      "ratio_ci95": [round(math.exp(mean - half), 3), round(math.exp(mean + half), 3)]}
        out[spec] = entry
    return out


def _probability(text: str) -> float:
    try:
        return probability(float(text), "--comm-success")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", nargs="+", default=list(TRAINING_MAPS))
    p.add_argument("--variants", nargs="+", default=list(VARIANTS))
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--backend", default="event", choices=("physics", "kinematic", "event"))
    links = p.add_mutually_exclusive_group()
    links.add_argument("--full-comm", action="store_true", help="every link succeeds (the teacher's condition)")
    links.add_argument("--comm-success", type=_probability, default=CommConfig.success_prob,
                       help="a link attempt's success probability (the students' condition)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/expert_search.json"))
    args = p.parse_args(argv)
    # One mission at a time through small networks: more torch threads only contend with other jobs (a 4-robot
    # teacher mission took 40-70 s beside a training run with torch's default threads, 2.3 s with one).
    torch.set_num_threads(1)
    log = args.out.with_suffix(".jsonl")
    rows = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    comm = 1.0 if args.full_comm else args.comm_success  # full comm ignores the probability
    # Rows from before the flags had 80 % links; full-comm rows count as 1.0 whatever they stored.
    rows = [{"full_comm": False, "comm_success": CommConfig.success_prob} | r for r in rows]
    rows = [r | {"comm_success": 1.0} if r["full_comm"] else r for r in rows]

    def key(r: dict) -> tuple:
        return r["variant"], r["map"], r["robots"], r["seed"], r["backend"], r["full_comm"], r["comm_success"]

    done = {key(r) for r in rows}
    log.parent.mkdir(parents=True, exist_ok=True)
    for seed in range(args.seeds):
        for map_name in args.maps:
            for spec in args.variants:
                if (spec, map_name, args.robots, seed, args.backend, args.full_comm, comm) in done:
                    continue
                row = run_one(spec, map_name, args.robots, seed, args.backend, args.full_comm, comm)
                with log.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                rows.append(row)
                print(json.dumps(row), flush=True)
    mine = [r for r in rows if r["robots"] == args.robots and r["backend"] == args.backend
            and r["full_comm"] == args.full_comm and r["comm_success"] == comm and r["map"] in args.maps
            and r["variant"] in args.variants and r["seed"] < args.seeds]
    summary = {"robots": args.robots, "backend": args.backend, "full_comm": args.full_comm, "comm_success": comm,
               "maps": args.maps,
               "seeds": args.seeds,
               "reference": args.variants[0], "variants": summarise(mine, args.variants[0]),
               "by_family": {fam: summarise([r for r in mine if family(r["map"]) == fam], args.variants[0])
                             for fam in dict.fromkeys(family(m) for m in args.maps)}}
    atomic_write_json(args.out, summary)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
