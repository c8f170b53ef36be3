"""MR-SAC throughput on CPU: env decisions/s on both backends, learner updates/s, one training episode.

Run: ``python benchmarks/bench_training.py [--decisions N] [--updates K]``. Prints JSON lines and writes
``benchmarks/results/training.json``. Network sizes: the library defaults (mjexplore/learning/configs/default.yaml).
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
import torch

import mjexplore  # noqa: F401
from mjexplore.envs import TEAM_EXPLORE, EnvConfig, TeamExploreEnv
from mjexplore.fileio import atomic_write_json
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.learning.config import SacConfig, load_config
from mjexplore.learning.replay import EpisodeBuffer
from mjexplore.learning.rollout import run_episode
from mjexplore.learning.sac import MrSac, build_networks


ROOT = Path(__file__).resolve().parents[1]


def decisions_per_s(backend: str, map_spec: str, robots: int, n: int, seed: int = 0) -> dict:
    """``backend``: "physics", "kinematic" (LiDAR at 10 Hz) or "kinematic-distance" (scanning by distance)."""
    kinematic = KinematicConfig(scan_mode="distance") if backend == "kinematic-distance" else KinematicConfig()
    explore = dataclasses.replace(TEAM_EXPLORE, backend=backend.split("-")[0], kinematic=kinematic)
    env = TeamExploreEnv(EnvConfig(maps=(map_spec,), robots=robots, explore=explore))
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    t0, done_steps, sim_s = time.perf_counter(), 0, 0.0
    while done_steps < n:
        mask = info["action_mask"]
        action = [int(rng.choice(np.flatnonzero(mask[i]))) for i in range(robots)]
        obs, _, term, trunc, info = env.step(action)
        done_steps += 1
        if term or trunc:
            sim_s += info["sim_time_s"]
            obs, info = env.reset(seed=int(rng.integers(1 << 30)))
    sim_s += info["sim_time_s"]
    wall = time.perf_counter() - t0
    return {"bench": "env_decisions", "backend": backend, "map": map_spec, "robots": robots, "decisions": n,
            "wall_time_s": round(wall, 3), "decisions_per_s": round(n / wall, 3), "sim_s_per_wall_s": round(sim_s / wall, 2)}


def updates_per_s(config: SacConfig, k: int) -> dict:
    actor_cfg, critic_cfg = build_networks(config)
    sac = MrSac(config, actor_cfg, critic_cfg)
    episode, shape, _ = run_episode(sac.actor, config.episode_env("tiny/four_rooms"), "tiny/four_rooms", 0)
    buf = EpisodeBuffer(10, (4 + config.robots, 100, 100), config.robots)
    buf.add(episode, shape)
    rng = np.random.default_rng(0)
    sac.update(buf.sample(config.batch_size, config.seq_len, rng))  # warm-up
    t0 = time.perf_counter()
    for _ in range(k):
        sac.update(buf.sample(config.batch_size, config.seq_len, rng))
    wall = time.perf_counter() - t0
    return {"bench": "learner_updates", "batch_size": config.batch_size, "seq_len": config.seq_len,
            "torch_threads": torch.get_num_threads(), "updates": k, "updates_per_s": round(k / wall, 4),
            "s_per_update": round(wall / k, 3),
            "actor_params": sum(p.numel() for p in sac.actor.parameters())}


def training_episode(config: SacConfig, map_spec: str) -> dict:
    actor_cfg, critic_cfg = build_networks(config)
    sac = MrSac(config, actor_cfg, critic_cfg)
    t0 = time.perf_counter()
    episode, _, metrics = run_episode(sac.actor, config.episode_env(map_spec), map_spec, 0)
    rollout = time.perf_counter() - t0
    n_updates = int(len(episode) * config.updates_per_step)
    per_update = updates_per_s(config, 2)["s_per_update"]
    return {"bench": "training_episode", "map": map_spec, "robots": config.robots, "backend": config.env.explore.backend,
            "decisions": len(episode), "rollout_wall_s": round(rollout, 2), "updates": n_updates,
            "estimated_update_wall_s": round(n_updates * per_update, 2),
            "episode_wall_s": round(rollout + n_updates * per_update, 2), "sim_time_s": metrics["sim_time_s"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="room-64-64-8")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--decisions", type=int, default=30)
    ap.add_argument("--updates", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "training.json")
    args = ap.parse_args(argv)
    config = load_config(ROOT / "mjexplore" / "learning" / "configs" / "default.yaml")
    rows = [decisions_per_s(b, args.map, args.robots, args.decisions)
            for b in ("physics", "kinematic", "kinematic-distance")]
    rows.append(updates_per_s(config, args.updates))
    rows.append(training_episode(config, args.map))
    for r in rows:
        print(json.dumps(r), flush=True)
    atomic_write_json(args.out, {"machine": platform.processor() or platform.machine(), "results": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
