"""Does an episode's return order planners as their completion times do? Both rewards of the team env.

Run: ``python benchmarks/reward_order.py [--maps ...] [--planners ...] [--seeds K] [--backend event]``. Every
(map, seed) runs each classic planner through the team environment (`expert_action`) once per reward, and
compares, over every pair of planners of that (map, seed), the order of their returns with the order of their
completion times (an episode that ends at the time limit counts at the limit). Prints one JSON line per
episode and the concordance per reward (the fraction of planner pairs ordered alike, ties left out); writes
``benchmarks/results/reward_order.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
from pathlib import Path

import numpy as np

from mjexplore.app.bench import one_core
from mjexplore.envs import TEAM_EXPLORE, EnvConfig, TeamExploreEnv
from mjexplore.envs.team import REWARDS
from mjexplore.mission.metrics import completion_or_limit_s
from mjexplore.fileio import atomic_write_json
from mjexplore.policies.expert import expert_action
from mjexplore.policies.registry import make_selector


def episode(config: EnvConfig, planner: str, seed: int) -> dict:
    env = TeamExploreEnv(config)
    selector = make_selector(planner)
    selector.reset(config.robots, np.random.default_rng(seed))
    env.reset(seed=seed)
    ret, terms, done = 0.0, {}, False
    while not done:
        _, reward, terminated, truncated, info = env.step(expert_action(env, selector))
        ret += reward
        for k, v in info["reward_terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        done = terminated or truncated
    m = env.metrics()
    time_s = completion_or_limit_s(m)
    return {"return": round(ret, 3), "completion_time_s": round(time_s, 2), "completed": m["completed"],
            "decisions": m["decisions"], "terms": {k: round(v, 2) for k, v in terms.items()}}


def concordance(rows: list[dict]) -> dict:
    """Over the planner pairs of each (map, seed): the fraction whose return order is their time order."""
    agree = total = 0
    for (_, _), group in itertools.groupby(sorted(rows, key=lambda r: (r["map"], r["seed"])),
                                           key=lambda r: (r["map"], r["seed"])):
        group = list(group)
        for a, b in itertools.combinations(group, 2):
            dt = a["completion_time_s"] - b["completion_time_s"]
            dr = a["return"] - b["return"]
            if abs(dt) < 1e-6 or abs(dr) < 1e-9:
                continue
            total += 1
            agree += (dt < 0) == (dr > 0)  # faster should mean a higher return
    return {"pairs": total, "concordance": round(agree / total, 3) if total else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="+", default=["room-32-32-4", "maze-32-32-2", "random-32-32-10", "rooms:1000",
                                                  "arena"])
    ap.add_argument("--planners", nargs="+", default=["nearest", "infogain", "minpos", "random"])
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--backend", default="event")
    ap.add_argument("--time-limit", type=float, default=900.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "reward_order.json")
    args = ap.parse_args(argv)
    rows = []
    for map_spec in args.maps:
        for seed in range(args.seeds):
            for planner in args.planners:
                for reward in REWARDS:
                    explore = dataclasses.replace(TEAM_EXPLORE, backend=args.backend, time_limit_s=args.time_limit)
                    config = EnvConfig(maps=(map_spec,), robots=args.robots, explore=explore, reward=reward,
                                       max_decisions=100_000)
                    row = {"map": map_spec, "seed": seed, "planner": planner, "reward": reward,
                           **episode(config, planner, seed)}
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    summary = {r: concordance([row for row in rows if row["reward"] == r]) for r in REWARDS}
    print(json.dumps({"concordance": summary}))
    atomic_write_json(args.out, {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
                                 "concordance": summary, "runs": rows})
    return 0


if __name__ == "__main__":
    with one_core():
        sys.exit(main())
