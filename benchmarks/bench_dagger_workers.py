"""Wall time of one DAgger iteration's collection on 1 and on W worker processes, side by side in one run.

Run: ``python benchmarks/bench_dagger_workers.py [CONFIG.yaml] [--episodes E] [--workers W] [--out FILE.json]``.
The same missions (iteration 0 of the config, its networks at their initial weights) are collected once in this
process and once on W spawned workers (their start-up counted); the decisions must be the same, and the ratio of
the wall times is the figure (an absolute time says little: machines differ by 3x). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch

from mjexplore.fileio import atomic_write_json
from mjexplore.learning.dagger import collect, make_networks, read_config
from mjexplore.learning.dagger_missions import MissionRunner


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path, nargs="?", default=Path("mjexplore/learning/configs/dagger_teacher_conv.yaml"))
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    ns = p.parse_args(argv)
    torch.set_num_threads(1)
    config = dataclasses.replace(read_config(ns.config), episodes_per_iteration=ns.episodes)
    nets = make_networks(config)
    walls, results = {}, {}
    for workers in (1, ns.workers):
        t0 = time.perf_counter()
        with MissionRunner(config, workers, make_networks) as runner:
            decisions, times = collect(config, 0, nets, runner)
        walls[workers] = time.perf_counter() - t0
        results[workers] = ([d.label for d in decisions], times)
    out = {"config": str(ns.config), "episodes": ns.episodes, "workers": ns.workers,
           "wall_s": {str(k): round(v, 2) for k, v in walls.items()},
           "speedup": round(walls[1] / walls[ns.workers], 2), "same_decisions": results[1] == results[ns.workers]}
    print(json.dumps(out))
    if ns.out:
        atomic_write_json(ns.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
