"""How good is a DME-DRL policy? Reference policies over the same sector actions, on its validation missions.

Run: ``python benchmarks/sector_references.py [--config F] [--robots N] [--episodes K] [--checkpoint CKPT ...]``.
On the missions that ``mjexplore train dmedrl`` validates on (the config's ``validation_maps`` and mission
settings, ``--episodes`` seeds each), it runs two policies over `sector_choices` that need no learning: a random
allowed sector (the floor a learned policy must clear) and the nearest sector's goal (nearest frontier cell by
straight line), then each checkpoint given as the ``dmedrl`` planner acts. Prints one JSON line per mission and
writes the completion times (the time limit for an unfinished mission) and their means to
``benchmarks/results/dmedrl/sector_references_{n}robots.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from mjexplore.decision.sectors import sector_choices
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.fileio import atomic_write_json
from mjexplore.learning.maddpg import read_config, validation_missions
from mjexplore.policies.dmedrl import DmeDrlPlanner, load_actor

ROOT = Path(__file__).resolve().parents[1]


class SectorReference(GoalSelector):
    """A sector policy without learning: "random" (an allowed sector drawn with the mission's rng) or "nearest"."""

    def __init__(self, mode: str, redecide_after_new_m2: float):
        self.name = f"sector-{mode}"
        self.mode = mode
        self.redecide_after_new_m2 = redecide_after_new_m2

    def choose(self, view: RobotView) -> Goal | None:
        choices = sector_choices(view)
        if not choices.mask.any():
            return None
        if self.mode == "random":
            return choices.goal(int(self.rng.choice(np.flatnonzero(choices.mask))))
        return choices.goal(int(np.argmin(choices.distance_m)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=ROOT / "mjexplore/learning/configs/dmedrl.yaml")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=3, help="seeds per validation map")
    ap.add_argument("--checkpoint", type=Path, nargs="*", default=[], help="DME-DRL checkpoints to score too")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = ROOT / f"benchmarks/results/dmedrl/sector_references_{args.robots}robots.json"
    config = dataclasses.replace(read_config(args.config), robots=args.robots, validation_episodes=args.episodes)
    revealed = config.network.redecide_after_new_m2
    policies = {"sector-random": lambda: SectorReference("random", revealed),
                "sector-nearest": lambda: SectorReference("nearest", revealed)}
    for ckpt in args.checkpoint:
        actor = load_actor(ckpt, n_robots=args.robots)
        policies[f"dmedrl={ckpt}"] = lambda actor=actor: DmeDrlPlanner(actor=actor)
    results = {}
    for name, make in policies.items():
        times = validation_missions(config, make, lambda m, seed, t, name=name: print(json.dumps(
            {"policy": name, "map": m, "seed": seed, "completion_s": t}), flush=True))
        results[name] = {"completion_s": times, "mean_completion_s": float(np.mean(times))}
    summary = {k: round(v["mean_completion_s"], 1) for k, v in results.items()}
    print(json.dumps({"mean_completion_s": summary}))
    atomic_write_json(args.out, {"args": {k: str(v) for k, v in vars(args).items()}, "robots": args.robots,
                                 "validation_maps": list(config.validation_maps), "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
