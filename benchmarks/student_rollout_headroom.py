"""How much a student-continued rollout expert gains over the students it continues with: the lead DAgger's
``rollout:K,end,...,students`` labels could pass on, and what a label costs.

Run: ``python benchmarks/student_rollout_headroom.py [--checkpoint mjexplore/checkpoints/student-v1-3robots.pt]
[--maps room-32-32-4 hall:7 ...] [--seeds 1] [--expert rollout:3,end,1,2,2,students]
[--out benchmarks/results/api/headroom.jsonl]``.

Each (map, seed) mission runs twice on the event world at 80 % links: the students alone, then the expert driving
(DAgger's selector with beta 1, so that the students' recurrent state steps along the mission as in training). A
row per mission is appended to ``OUT`` at once; a rerun skips the rows there. Benchmarks are not tests: this
prints figures and writes them.

Each expert row also lists its rolled-out decisions (``rolled``: time, robot, the robot's decision number,
the team's explored fraction, whether the label departs from the base's choice, the students' with ``,students``,
and how many seconds sooner the chosen goal's copies finished than the base's; null where the base's failed),
which shows where in a mission the labels differ.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from mjexplore.learning.dagger import DaggerSelector
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.comm import CommConfig
from mjexplore.mission.metrics import completion_or_limit_s
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.checkpoint import STUDENT_FORMAT, load_checkpoint, students_from_payload
from mjexplore.policies.planners import StudentPlanner
from mjexplore.policies.registry import make_selector
from mjexplore.world.builder import build_world


def mission_pair(networks: list, expert_spec: str, map_name: str, robots: int, seed: int) -> dict:
    """The students alone and the expert driving on one (map, seed) mission: completion times, wall times."""
    config = ExploreConfig(backend="event", comm=CommConfig(success_prob=0.8))
    row: dict = {"map": map_name, "seed": seed, "robots": robots, "expert": expert_spec}
    for name in ("students", "expert"):
        students = StudentPlanner(students=networks, commit=False)
        expert = make_selector(expert_spec) if name == "expert" else None
        selector = students if expert is None else DaggerSelector(expert, students, 1.0, np.random.default_rng(0), 0)
        rolled: list[list] = []
        if expert is not None:
            _record_rolled(expert, selector, rolled)
        t0 = time.perf_counter()
        m = explore(Exploration(build_world(resolve_map(map_name), robots, seed=seed), selector, config, seed=seed))
        row |= {f"{name}_s": completion_or_limit_s(m), f"{name}_completed": bool(m["completed"]),
                f"{name}_wall_s": round(time.perf_counter() - t0, 1)}
        if expert is not None:
            row["rollouts"] = expert.rollouts
            row["rolled"] = rolled
    return row


def _record_rolled(expert, selector: DaggerSelector, out: list[list]) -> None:
    """Append [t_s, robot, decision, explored, departs, gain_s] to ``out`` for each choice ``expert`` rolls out."""
    scored_choice = expert.scored_choice

    def recording(view, also=None, before=()):
        choice, scored = scored_choice(view, also, before)
        if scored:
            gain = max(s for g, s in scored if g is choice) - scored[0][1] if scored[0][1] > -np.inf else None
            out.append([round(view.time_s, 1), view.index, selector.decision_number(view.index),
                        round(expert._exp.explored_fraction(), 3), choice is not scored[0][0],
                        None if gain is None else round(gain, 1)])
        return choice, scored

    expert.scored_choice = recording


def _departures_by_decision(rows: list[dict]) -> str:
    """Where the labels depart: the share of rolled-out decisions that depart, by the robot's decision number."""
    bins = [(0, 5), (5, 10), (10, 20), (20, 10**9)]
    parts = []
    for lo, hi in bins:
        cell = [r for row in rows for r in row.get("rolled", []) if lo <= r[2] < hi]
        if cell:
            parts.append(f"decisions {lo}-{hi - 1 if hi < 10**9 else 'on'}: {sum(r[4] for r in cell)} of {len(cell)}")
    return "departures by the robot's decision number: " + "; ".join(parts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default="mjexplore/checkpoints/student-v1-3robots.pt")
    p.add_argument("--maps", nargs="+", default=["room-32-32-4", "hall:7"])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--expert", default="rollout:3,end,1,2,2,students")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/api/headroom.jsonl"))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    payload = load_checkpoint(args.checkpoint, STUDENT_FORMAT)
    robots = int(payload["n_robots"])
    networks = students_from_payload(payload, args.checkpoint, robots)
    rows = [json.loads(line) for line in args.out.read_text().splitlines()] if args.out.exists() else []
    done = {(r["map"], r["seed"], r["robots"], r["expert"], r.get("checkpoint")) for r in rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for seed in range(args.seeds):
        for map_name in args.maps:
            if (map_name, seed, robots, args.expert, args.checkpoint) in done:
                continue
            row = {"checkpoint": args.checkpoint} | mission_pair(networks, args.expert, map_name, robots, seed)
            with args.out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            rows.append(row)
            print(json.dumps(row), flush=True)
    mine = [r for r in rows if r["expert"] == args.expert and r.get("checkpoint") == args.checkpoint]
    if mine:
        ratio = np.exp(np.mean([np.log(r["expert_s"] / r["students_s"]) for r in mine]))
        print(f"{len(mine)} missions: the expert takes {ratio:.3f}x the students' time (geometric mean)")
        print(_departures_by_decision(mine))
    return 0


if __name__ == "__main__":
    sys.exit(main())
