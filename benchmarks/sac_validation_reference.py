"""Classic planners on an MR-SAC config's validation episodes: the reference its validation curve is read against.

Run: ``python benchmarks/sac_validation_reference.py CONFIG.yaml PLANNER [PLANNER ...] [--out FILE.json]``. Each
planner drives the team environment (`mjexplore.learning.demos.demo_episode`, as demonstrations do) on the
config's validation map, with its validation seeds and no decision cap, exactly as `train sac` validates its
actor; an unfinished episode counts at the time limit. Prints one JSON line per planner.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from mjexplore.fileio import atomic_write_json
from mjexplore.learning.config import load_config
from mjexplore.learning.demos import demo_episode
from mjexplore.learning.rollout import VALIDATION_SEED_OFFSET, episode_seed
from mjexplore.learning.train_sac import UNCAPPED_DECISIONS
from mjexplore.mission.metrics import completion_or_limit_s


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path)
    p.add_argument("planners", nargs="+")
    p.add_argument("--out", type=Path, default=None)
    ns = p.parse_args(argv)
    cfg = load_config(ns.config)
    env = dataclasses.replace(cfg.episode_env(cfg.validation_map), max_decisions=UNCAPPED_DECISIONS)
    out = {"config": str(ns.config), "map": cfg.validation_map, "completion_s": {}, "mean_s": {}}
    for planner in ns.planners:
        times = [completion_or_limit_s(demo_episode(planner, env, cfg.validation_map,
                                                    episode_seed(cfg.seed + VALIDATION_SEED_OFFSET, e))[2])
                 for e in range(cfg.eval_episodes)]
        out["completion_s"][planner] = [round(t, 1) for t in times]
        out["mean_s"][planner] = round(float(np.mean(times)), 1)
        print(json.dumps({"planner": planner, "completion_s": out["completion_s"][planner],
                          "mean_s": out["mean_s"][planner]}), flush=True)
    if ns.out is not None:
        atomic_write_json(ns.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
