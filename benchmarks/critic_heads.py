"""Does one shared Q-map head fit the critics as well as a head per robot? Policy evaluation on demonstrations.

Run: ``python benchmarks/critic_heads.py [--episodes 24] [--held-out 8] [--updates 400] [--every 50]``. Prints
one JSON line per evaluation and writes ``benchmarks/results/critic_heads.json``.

The question is the critic's alone, so the actor is held fixed: the demo planner of configs/teacher_cpu.yaml
drives ``--episodes`` episodes on its maps (event backend), the first ``--held-out`` of them are kept out, and an
actor is behaviour-cloned on the rest once. Each variant (teacher_cpu's pixel critic with a Q-map head per
robot, and with one shared head) starts from the same seed with that actor, whose learning rate and the
temperatures' are then 0: each MR-SAC update fits the twin critics to the soft value of one fixed policy. Both
variants see the same batches. Every ``--every`` updates the held-out critic loss (the TD residual,
`MrSac.td_error`) is taken on fixed held-out batches. Wall times are the updates' own (compare the update cost
in ``bench_learner.py``, which times only that).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
import time
from importlib.resources import files
from pathlib import Path

import numpy as np
import torch

from mjexplore.decision.observation import N_MAP_LAYERS, OBS_SIZE
from mjexplore.fileio import atomic_write_json
from mjexplore.learning.config import SacConfig, load_config
from mjexplore.learning.demos import demo_episode
from mjexplore.learning.replay import EpisodeBuffer
from mjexplore.learning.sac import MrSac, build_networks

VARIANTS = {"a Q-map head per robot": False, "one shared Q-map head": True}


def demonstrations(config: SacConfig, episodes: int, seed: int) -> list[tuple]:
    """``episodes`` (episode, grid shape) pairs of the config's demo planner, its training maps in turn."""
    maps = config.training_maps()
    env = config.episode_env()
    out = []
    for k in range(episodes):
        episode, shape, _ = demo_episode(config.demo_planner, env, maps[k % len(maps)], seed + k)
        out.append((episode, shape))
    return out


def buffer_of(config: SacConfig, pairs: list[tuple]) -> EpisodeBuffer:
    buffer = EpisodeBuffer(len(pairs), (N_MAP_LAYERS + config.robots, OBS_SIZE, OBS_SIZE), config.robots)
    for episode, shape in pairs:
        buffer.add(episode, shape)
    return buffer


def frozen_actor(sac: MrSac) -> None:
    """Only the critics learn: the actor's and the temperatures' learning rates to 0."""
    for opt in (sac.actor_opt, sac.alpha_opt):
        for group in opt.param_groups:
            group["lr"] = 0.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--held-out", type=int, default=8)
    ap.add_argument("--updates", type=int, default=400)
    ap.add_argument("--every", type=int, default=50)
    ap.add_argument("--bc-updates", type=int, default=200)
    ap.add_argument("--held-out-batches", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "critic_heads.json")
    args = ap.parse_args(argv)
    if not 0 < args.held_out < args.episodes:
        ap.error("--held-out must be at least 1 and less than --episodes")
    torch.set_num_threads(1)
    config = load_config(files("mjexplore.learning") / "configs" / "teacher_cpu.yaml")
    config = dataclasses.replace(config, device="cpu", seed=args.seed)
    t0 = time.perf_counter()
    pairs = demonstrations(config, args.episodes, args.seed)
    held, train = buffer_of(config, pairs[:args.held_out]), buffer_of(config, pairs[args.held_out:])
    demo_s = time.perf_counter() - t0
    rng = np.random.default_rng(args.seed)
    held_batches = [held.sample(config.batch_size, config.seq_len, rng) for _ in range(args.held_out_batches)]
    train_batches = [train.sample(config.batch_size, config.seq_len, rng) for _ in range(args.updates)]

    torch.manual_seed(args.seed)
    cloner = MrSac(config, *build_networks(config))
    for k in range(args.bc_updates):
        cloner.bc_update(train_batches[k % len(train_batches)])
    actor_state = copy.deepcopy(cloner.actor.state_dict())

    rows = []
    for name, shared in VARIANTS.items():
        cfg = dataclasses.replace(config, critic_shared_head=shared)
        torch.manual_seed(args.seed)
        sac = MrSac(cfg, *build_networks(cfg))
        sac.actor.load_state_dict(actor_state)
        frozen_actor(sac)
        wall = 0.0
        for k in range(args.updates + 1):
            if k % args.every == 0:
                row = {"variant": name, "critic_shared_head": shared, "updates": k,
                       "held_out_td_error": round(float(np.mean([sac.td_error(b) for b in held_batches])), 4),
                       "update_wall_s": round(wall, 1),
                       "critic_params": sum(p.numel() for p in sac.critics.parameters())}
                rows.append(row)
                print(json.dumps(row), flush=True)
            if k < args.updates:
                t = time.perf_counter()
                sac.update(train_batches[k])
                wall += time.perf_counter() - t
    command = "python benchmarks/critic_heads.py " + " ".join(argv if argv is not None else sys.argv[1:])
    atomic_write_json(args.out, {"command": command.strip(), "demo_planner": config.demo_planner,
                                 "maps": list(config.training_maps()), "episodes": args.episodes,
                                 "held_out": args.held_out, "demos_wall_s": round(demo_s, 1),
                                 "decisions_train": train.steps, "decisions_held_out": held.steps, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
