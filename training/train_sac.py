"""MR-SAC training loop: rollout rounds feed the replay, the learner updates, checkpoints, logs, evaluates.

Reads top to bottom: build the learner; (resume: restore weights, optimisers, counters, RNG and replay);
then repeat — collect ``episodes_per_round`` episodes with the current actor (in parallel rollout
processes when ``rollout_workers > 0``), store them, run the updates they pay for, log, evaluate and
checkpoint — until ``total_env_steps`` decisions are collected.

Everything random is keyed: episode k always runs with the env seed and sampling seed of k, and the batch
sampler's RNG state is checkpointed, so a resumed run continues exactly as the uninterrupted one would.
"""

from __future__ import annotations

import csv
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjexplore.envs import EnvConfig
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_json
from mjexplore.observation import N_MAP_LAYERS
from mjexplore.policies.checkpoint import FORMAT, load_checkpoint, save_checkpoint
from training.config import SacConfig
from training.replay import TERM_NAMES, EpisodeBuffer
from training.rollout import episode_seed, ray_workers, run_episode, worker_episode
from training.sac import MrSac, UpdateStats, build_networks

CHECKPOINT = "checkpoint.pt"
EXECUTION_KEYS = ("rollout_backend", "ray_address", "rollout_workers")
"""Config keys that change where rollouts run, not what is learned: a run may resume with others."""
BUFFER = "replay.npz"
LOG = "train_log.csv"
EVAL_LOG = "eval_log.csv"


@dataclass(frozen=True)
class TrainResult:
    out_dir: Path
    checkpoint: Path
    env_steps: int
    updates: int
    episodes: int
    wall_time_s: float


def env_config(config: SacConfig, map_spec: str | None = None) -> EnvConfig:
    return EnvConfig(maps=(map_spec,) if map_spec else config.training_maps(), robots=config.robots,
                     backend=config.backend, full_comm=True, comm_success=config.comm_success,
                     time_limit_s=config.time_limit_s, max_decisions=config.max_decisions)


class _Logs:
    """CSV (always) and TensorBoard (when installed) logs; on resume, rows past the checkpoint are dropped."""

    def __init__(self, out: Path, config: SacConfig, resume_round: int | None):
        self.out = out
        self.fields = (["round", "env_steps", "updates", "episodes", "episode_reward", "completion_time_s",
                        "coverage", "critic_loss", "actor_loss", "q_mean"]
                       + [f"term_{t}" for t in TERM_NAMES]
                       + [f"alpha_{i}" for i in range(config.robots)] + [f"entropy_{i}" for i in range(config.robots)]
                       + [f"target_entropy_{i}" for i in range(config.robots)])
        for name in (LOG, EVAL_LOG):
            path = out / name
            if resume_round is not None and path.exists():
                # Rows logged after the checkpoint's round will be logged again by the resumed run.
                with path.open() as f:
                    reader = csv.DictReader(f)
                    fields = reader.fieldnames or []
                    rows = [r for r in reader if int(float(r["round"])) <= resume_round]
                if rows:
                    with path.open("w", newline="") as f:
                        w = csv.DictWriter(f, fieldnames=fields)
                        w.writeheader()
                        w.writerows(rows)
                else:
                    path.unlink()
            elif resume_round is None and path.exists():
                path.unlink()
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(out / "tensorboard"))
        except ImportError:  # pragma: no cover - tensorboard is a dependency, but keep training without it
            self.tb = None

    def _append(self, name: str, row: dict, fields: list[str]) -> None:
        path = self.out / name
        new = not path.exists()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            if new:
                w.writeheader()
            w.writerow(row)

    def train(self, row: dict) -> None:
        self._append(LOG, row, self.fields)
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and k not in ("round", "updates"):
                    self.tb.add_scalar(f"train/{k}", v, row["env_steps"])

    def evaluation(self, row: dict) -> None:
        self._append(EVAL_LOG, row, list(row))
        if self.tb is not None:
            for k in ("completion_time_s", "coverage"):
                self.tb.add_scalar(f"eval/{k}", row[k], row["env_steps"])

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def _completion_time(metrics: dict) -> float:
    return float(metrics["sim_time_s"]) if metrics.get("completed") else float("nan")


def train(config: SacConfig, out_dir: str | Path, resume: bool = False, progress: bool = True,
          max_rounds: int | None = None) -> TrainResult:
    """Run (or resume) an MR-SAC training run in ``out_dir``.

    Args:
        max_rounds: stop after this many rounds in this call (tests use it to simulate an interruption).
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(config.seed)
    actor_cfg, critic_cfg = build_networks(config)
    sac = MrSac(config, actor_cfg, critic_cfg)
    obs_shape = (N_MAP_LAYERS + config.robots, actor_cfg.map_size, actor_cfg.map_size)
    buffer = EpisodeBuffer(config.buffer_episodes, obs_shape, config.robots)
    rng = np.random.default_rng(config.seed)
    env_steps = updates = episodes = rounds = 0
    last_ckpt = last_eval = 0
    ckpt_path = out / CHECKPOINT
    if resume:
        if not ckpt_path.exists():
            raise MjexploreError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
        state = load_checkpoint(ckpt_path)
        if state["n_robots"] != config.robots:
            raise MjexploreError(f"{ckpt_path}: run was for {state['n_robots']} robots, the config says {config.robots}")
        learning = {k: v for k, v in config.to_dict().items() if k not in EXECUTION_KEYS}
        saved = {k: v for k, v in state["sac_config"].items() if k not in EXECUTION_KEYS}
        if saved != learning:
            changed = sorted(k for k, v in learning.items() if saved.get(k) != v)
            raise MjexploreError(f"{ckpt_path}: config differs from the run's ({', '.join(changed)}); "
                                 "resume with the same config")
        sac.load_state_dict(state["sac"])
        env_steps, updates, episodes, rounds = (state["counters"][k] for k in ("env_steps", "updates", "episodes", "rounds"))
        last_ckpt, last_eval = updates, state["counters"]["last_eval"]
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        buffer = EpisodeBuffer.load(out / BUFFER)
        buffer.truncate_to(episodes)  # the replay is written first: it may hold episodes the checkpoint has not
    atomic_write_json(out / "config.json", config.to_dict())
    logs = _Logs(out, config, rounds if resume else None)
    maps = config.training_maps()
    pool = ray = ray_actors = None
    ray_started = False
    if config.rollout_backend == "ray":
        from mjexplore.sweep_ray import connect, require_ray

        ray = require_ray()
        ray_started = connect(ray, config.ray_address or None, max(config.rollout_workers, 1))
        ray_actors = ray_workers(ray, max(config.rollout_workers, 1))
    elif config.rollout_workers > 0:
        pool = ProcessPoolExecutor(config.rollout_workers, mp_context=multiprocessing.get_context("spawn"))
    from tqdm import tqdm

    bar = tqdm(total=config.total_env_steps, initial=env_steps, unit="decision", desc="MR-SAC", disable=not progress
               or None, leave=False)
    rounds_here = 0

    def checkpoint() -> None:
        buffer.save(out / BUFFER)  # first: a checkpoint never points at a replay older than itself
        save_checkpoint(ckpt_path, {
            "format": FORMAT, "n_robots": config.robots, "actor_config": actor_cfg.to_dict(),
            "critic_config": critic_cfg.to_dict(), "sac_config": config.to_dict(), "sac": sac.state_dict(),
            "counters": {"env_steps": env_steps, "updates": updates, "episodes": episodes, "rounds": rounds,
                         "last_eval": last_eval},
            "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
        })

    try:
        while env_steps < config.total_env_steps and (max_rounds is None or rounds_here < max_rounds):
            # ---- collect
            indices = list(range(episodes, episodes + config.episodes_per_round))
            jobs = [(k, maps[k % len(maps)], episode_seed(config.seed, k)) for k in indices]
            env_cfg = env_config(config)
            if pool is None and ray is None:
                results = [(k, *run_episode(sac.actor, env_cfg, m, s)) for k, m, s in jobs]
            else:
                state = {k: v.detach().clone() for k, v in sac.actor.state_dict().items()}
                args = [(k, actor_cfg.to_dict(), state, env_cfg, m, s) for k, m, s in jobs]
                if ray is not None:  # Ray actors (on a cluster, or a local Ray): same episodes, same order
                    done = ray.get([ray_actors[j % len(ray_actors)].run.remote(a) for j, a in enumerate(args)])
                else:
                    done = [f.result() for f in [pool.submit(worker_episode, a) for a in args]]
                results = sorted(done, key=lambda r: r[0])
            stats: UpdateStats | None = None
            for k, episode, shape, metrics in results:
                buffer.add(episode, shape)
                env_steps += len(episode)
                episodes += 1
                bar.update(len(episode))
            # ---- learn
            if env_steps >= config.learning_starts:
                due = int((env_steps - config.learning_starts) * config.updates_per_step) + 1
                while updates < due:
                    stats = sac.update(buffer.sample(config.batch_size, config.seq_len, rng))
                    updates += 1
            rounds += 1
            rounds_here += 1
            # ---- log (the last episode of the round)
            _, episode, _, metrics = results[-1]
            row = {"round": rounds, "env_steps": env_steps, "updates": updates, "episodes": episodes,
                   "episode_reward": round(sum(episode.reward), 4), "completion_time_s": _completion_time(metrics),
                   "coverage": metrics["coverage"]}
            for t in TERM_NAMES:
                row[f"term_{t}"] = round(sum(tr.get(t, 0.0) for tr in episode.terms), 4)
            if stats is not None:
                row |= {"critic_loss": stats.critic_loss, "actor_loss": stats.actor_loss, "q_mean": stats.q_mean}
                for i in range(config.robots):
                    row |= {f"alpha_{i}": stats.alpha[i], f"entropy_{i}": stats.entropy[i],
                            f"target_entropy_{i}": stats.target_entropy[i]}
            logs.train(row)
            if stats is not None:
                bar.set_postfix(reward=f"{row['episode_reward']:.1f}", critic=f"{stats.critic_loss:.3f}", refresh=False)
            # ---- evaluate
            if config.eval_every and updates - last_eval >= config.eval_every:
                last_eval = updates
                for e in range(config.eval_episodes):
                    _, _, m = run_episode(sac.actor, env_config(config, config.validation_map), config.validation_map,
                                          episode_seed(config.seed + 7919, e), deterministic=True)
                    logs.evaluation({"round": rounds, "env_steps": env_steps, "updates": updates, "episode": e,
                                     "completion_time_s": _completion_time(m), "coverage": m["coverage"],
                                     "sim_time_s": m["sim_time_s"], "completed": m["completed"]})
            # ---- checkpoint
            if updates - last_ckpt >= config.checkpoint_every:
                last_ckpt = updates
                checkpoint()
        checkpoint()
    finally:
        bar.close()
        logs.close()
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        if ray_started:
            ray.shutdown()
    summary = {"env_steps": env_steps, "updates": updates, "episodes": episodes,
               "wall_time_s": round(time.perf_counter() - t_start, 2)}
    atomic_write_json(out / "summary.json", summary)
    return TrainResult(out, ckpt_path, env_steps, updates, episodes, summary["wall_time_s"])


def main(argv: list[str] | None = None) -> int:
    import argparse

    from training.config import load_config

    ap = argparse.ArgumentParser(description="MR-SAC training")
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--resume", action="store_true")
    ns = ap.parse_args(argv)
    result = train(load_config(ns.config), ns.out, resume=ns.resume)
    print(json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in result.__dict__.items()}))
    return 0
