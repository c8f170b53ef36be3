"""MR-SAC training loop: rollout rounds feed the replay, the learner updates, checkpoints, logs, evaluates.

Reads top to bottom: build the learner; (resume: restore weights, optimisers, counters, RNG and replay);
then repeat — collect ``episodes_per_round`` episodes with the current actor (in parallel rollout
processes when ``rollout_workers > 0``), store them, run the updates they pay for, log, evaluate and
checkpoint — until ``total_env_steps`` decisions are collected.

Everything random is keyed: episode k always runs with the env seed and sampling seed of k, and the batch
sampler's RNG state is checkpointed, so a resumed run continues exactly as the uninterrupted one would.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjexplore.envs import EnvConfig
from mjexplore.errors import MjexploreError, error_line
from mjexplore.fileio import atomic_write_json, refuse_nonempty_run_folder
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.decision.observation import N_MAP_LAYERS
from mjexplore.policies.networks import ActorConfig
from mjexplore.policies.checkpoint import FORMAT, load_checkpoint, save_checkpoint
from mjexplore.learning.config import SacConfig, check_references
from mjexplore.learning.csvlog import append_rows, trim_rows
from mjexplore.learning.demos import demo_episode
from mjexplore.learning.replay import TERM_NAMES, EpisodeBuffer, ReplayError
from mjexplore.learning.rollout import episode_seed, run_episode
from mjexplore.learning.workers import ray_workers, worker_demo, worker_episode
from mjexplore.learning.sac import MrSac, UpdateStats, build_networks

CHECKPOINT = "checkpoint.pt"
EXECUTION_KEYS = ("rollout_backend", "ray_address", "rollout_workers")
"""Config keys that change where rollouts run, not what is learned: a run may resume with others."""
BUDGET_KEYS = ("total_env_steps", "bc_updates")
"""How long the run goes on: a run may resume with a larger or smaller budget (stop earlier, train longer)."""
BUFFER = "replay.npz"
DEMOS = "demos.npz"
BEST = "best.pt"
"""The actor alone, at its best validation completion time so far: what gets shipped."""
DEMO_SEED_OFFSET = 104_729
"""Demonstration k runs with ``episode_seed(seed + DEMO_SEED_OFFSET, k)``: other starts than the learner's."""
LOG = "train_log.csv"
EVAL_LOG = "eval_log.csv"
BC_LOG = "bc_log.csv"
EMPTY_EPISODES_LIMIT = 20
"""Episodes in a row that end at their start (no decision) before training gives up: nothing would be learned."""


@dataclass(frozen=True)
class TrainResult:
    out_dir: Path
    checkpoint: Path
    env_steps: int
    updates: int
    episodes: int
    wall_time_s: float


def env_config(config: SacConfig, map_spec: str | None = None) -> EnvConfig:
    kinematic = KinematicConfig(scan_mode=config.kinematic_scan_mode, scan_distance_m=config.kinematic_scan_distance_m)
    return EnvConfig(maps=(map_spec,) if map_spec else config.training_maps(), robots=config.robots,
                     backend=config.backend, full_comm=True, comm_success=config.comm_success,
                     time_limit_s=config.time_limit_s, max_decisions=config.max_decisions, kinematic=kinematic,
                     invalid_action="raise")  # the actor samples inside the mask: an off-mask action is a bug


class _Logs:
    """CSV (always) and TensorBoard (when installed) logs; on resume, rows past the checkpoint are dropped."""

    def __init__(self, out: Path, config: SacConfig, resume_round: int | None, resume_bc: int = 0,
                 resume_eval_rows: int | None = None):
        self.out = out
        self.eval_rows = 0
        self.fields = (["round", "env_steps", "updates", "episodes", "episode_reward", "completion_time_s",
                        "coverage", "critic_loss", "actor_loss", "q_mean"]
                       + [f"term_{t}" for t in TERM_NAMES]
                       + [f"alpha_{i}" for i in range(config.robots)] + [f"entropy_{i}" for i in range(config.robots)]
                       + [f"target_entropy_{i}" for i in range(config.robots)])
        for name, key, last in ((LOG, "round", resume_round), (EVAL_LOG, "round", resume_round),
                                (BC_LOG, "bc_updates", resume_bc)):
            path = out / name
            if resume_round is None:
                path.unlink(missing_ok=True)
                continue

            def keep(rows: list[dict], key=key, last=last, name=name) -> list[dict]:
                # Rows logged after the checkpoint will be logged again by the resumed run.
                rows = [r for r in rows if int(float(r[key])) <= last]
                if name == EVAL_LOG and resume_eval_rows is not None:
                    rows = rows[:resume_eval_rows]
                return rows

            kept = trim_rows(path, keep)
            if name == EVAL_LOG:
                self.eval_rows = len(kept)
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(out / "tensorboard"))
        except ImportError:  # pragma: no cover - tensorboard is a dependency, but keep training without it
            self.tb = None

    def _append(self, name: str, row: dict, fields: list[str]) -> None:
        append_rows(self.out / name, [row], fields)

    def train(self, row: dict) -> None:
        self._append(LOG, row, self.fields)
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and k not in ("round", "updates"):
                    self.tb.add_scalar(f"train/{k}", v, row["env_steps"])

    def imitation(self, row: dict) -> None:
        self._append(BC_LOG, row, ["bc_updates", "bc_loss"])
        if self.tb is not None:
            self.tb.add_scalar("imitation/bc_loss", row["bc_loss"], row["bc_updates"])

    def evaluation(self, row: dict) -> None:
        self._append(EVAL_LOG, row, list(row))
        self.eval_rows += 1
        if self.tb is not None:
            for k in ("completion_time_s", "coverage"):
                self.tb.add_scalar(f"eval/{k}", row[k], row["env_steps"])

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def _completion_time(metrics: dict) -> float:
    return float(metrics["sim_time_s"]) if metrics.get("completed") else float("nan")


def _initialise(sac: MrSac, config: SacConfig) -> None:
    """Start from another run's learner (a later stage, e.g. physics after kinematic): all of it when the file
    is a training checkpoint, the actor alone when it holds only an actor (best.pt)."""
    state = load_checkpoint(config.init_checkpoint)
    if state["n_robots"] != config.robots:
        raise MjexploreError(f"{config.init_checkpoint}: init checkpoint is for {state['n_robots']} robots, "
                             f"the config says {config.robots}")
    actor_cfg, critic_cfg = build_networks(config)
    if ActorConfig.from_dict(state["actor_config"]) != actor_cfg:
        raise MjexploreError(f"{config.init_checkpoint}: init checkpoint's actor differs from the config's network")
    if "sac" in state:
        sac.load_state_dict(state["sac"])
    else:
        sac.actor.load_state_dict(state["actor"])


def _load_replay(path: Path, ckpt_path: Path) -> EpisodeBuffer:
    """A run's replay for resuming; a damaged one is one line that says the checkpoint is still good."""
    try:
        return EpisodeBuffer.load(path)
    except ReplayError as exc:
        raise MjexploreError(f"{exc}; cannot resume without it. {ckpt_path} is intact: start a new run in another "
                             f"--out folder with `init_checkpoint: {ckpt_path}` in the config (weights, temperatures "
                             "and optimisers carry over; the replay refills)") from None


def train(config: SacConfig, out_dir: str | Path, resume: bool = False, progress: bool = True,
          max_rounds: int | None = None) -> TrainResult:
    """Run (or resume) an MR-SAC training run in ``out_dir``.

    Args:
        max_rounds: stop after this many rounds in this call (tests use it to simulate an interruption).
    """
    t_start = time.perf_counter()
    check_references(config)  # a wrong map or planner name fails here, not in a worker or at the first evaluation
    out = Path(out_dir)
    if not resume:
        refuse_nonempty_run_folder(out, CHECKPOINT)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(config.seed)
    actor_cfg, critic_cfg = build_networks(config)
    sac = MrSac(config, actor_cfg, critic_cfg)
    obs_shape = (N_MAP_LAYERS + config.robots, actor_cfg.map_size, actor_cfg.map_size)
    buffer = EpisodeBuffer(config.buffer_episodes, obs_shape, config.robots)
    rng = np.random.default_rng(config.seed)
    demo_buffer = EpisodeBuffer(max(config.demo_episodes, 1), obs_shape, config.robots)
    env_steps = updates = episodes = rounds = 0
    demos = bc_done = 0
    bc_evaluated, eval_rows, wall_before = False, None, 0.0
    best_score = math.inf
    last_ckpt = last_eval = 0
    ckpt_path = out / CHECKPOINT
    if resume:
        if not ckpt_path.exists():
            raise MjexploreError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
        state = load_checkpoint(ckpt_path)
        if state["n_robots"] != config.robots:
            raise MjexploreError(f"{ckpt_path}: run was for {state['n_robots']} robots, the config says {config.robots}")
        free = EXECUTION_KEYS + BUDGET_KEYS
        learning = {k: v for k, v in config.to_dict().items() if k not in free}
        # Keys added to SacConfig after the run started read as their defaults.
        saved = {k: v for k, v in (SacConfig().to_dict() | state["sac_config"]).items() if k not in free}
        if saved != learning:
            changed = sorted(k for k, v in learning.items() if saved.get(k) != v)
            raise MjexploreError(f"{ckpt_path}: config differs from the run's ({', '.join(changed)}); "
                                 "resume with the same config")
        sac.load_state_dict(state["sac"])
        counters = state["counters"]
        env_steps, updates, episodes, rounds = (counters[k] for k in ("env_steps", "updates", "episodes", "rounds"))
        demos, bc_done = counters.get("demos", 0), counters.get("bc_updates", 0)
        bc_evaluated, eval_rows = counters.get("bc_evaluated", False), counters.get("eval_rows")
        wall_before = counters.get("wall_time_s", 0.0)
        best_score = counters.get("best_score", math.inf)
        if (out / BEST).exists():  # an evaluation may have improved on it after the last checkpoint
            saved_best = load_checkpoint(out / BEST).get("validation", {}).get("mean_completion_time_s")
            best_score = min(best_score, saved_best if saved_best is not None else math.inf)
        last_ckpt, last_eval = updates, counters["last_eval"]
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        buffer = _load_replay(out / BUFFER, ckpt_path)
        # The replay is written first: it may hold episodes the checkpoint has not.
        buffer.truncate_to(episodes + demos)
        if demos:
            demo_buffer = _load_replay(out / DEMOS, ckpt_path)
            demo_buffer.truncate_to(demos)
    elif config.init_checkpoint:
        _initialise(sac, config)
    atomic_write_json(out / "config.json", config.to_dict())
    logs = _Logs(out, config, rounds if resume else None, bc_done, eval_rows)
    maps = config.training_maps()
    pool = ray = ray_actors = None
    ray_started = False
    if config.rollout_backend == "ray":
        from mjexplore.ray_cluster import connect, require_ray

        ray = require_ray()
        ray_started = connect(ray, config.ray_address or None, max(config.rollout_workers, 1))
        ray_actors = ray_workers(ray, max(config.rollout_workers, 1))
    elif config.rollout_workers > 0:
        pool = ProcessPoolExecutor(config.rollout_workers, mp_context=multiprocessing.get_context("spawn"))
    from tqdm import tqdm

    bar = tqdm(total=config.total_env_steps, initial=env_steps, unit="decision", desc="MR-SAC", disable=not progress
               or None, leave=False)
    rounds_here = 0
    empty_in_a_row = 0

    def counters() -> dict:
        return {"env_steps": env_steps, "updates": updates, "episodes": episodes, "rounds": rounds,
                "last_eval": last_eval, "demos": demos, "bc_updates": bc_done, "best_score": best_score,
                "bc_evaluated": bc_evaluated, "eval_rows": logs.eval_rows,
                "wall_time_s": round(wall_before + time.perf_counter() - t_start, 2)}

    def checkpoint(save_demos: bool = False) -> None:
        buffer.save(out / BUFFER)  # first: a checkpoint never points at a replay older than itself
        if save_demos:
            demo_buffer.save(out / DEMOS)
        save_checkpoint(ckpt_path, {
            "format": FORMAT, "n_robots": config.robots, "actor_config": actor_cfg.to_dict(),
            "critic_config": critic_cfg.to_dict(), "sac_config": config.to_dict(), "sac": sac.state_dict(),
            "counters": counters(), "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
        })

    def evaluate() -> None:
        """Deterministic episodes on the validation map; the best mean completion time so far is kept as best.pt
        (an unfinished episode counts as the time limit)."""
        nonlocal best_score
        times = []
        for e in range(config.eval_episodes):
            _, _, m = run_episode(sac.actor, env_config(config, config.validation_map), config.validation_map,
                                  episode_seed(config.seed + 7919, e), deterministic=True)
            times.append(float(m["sim_time_s"]) if m["completed"] else config.time_limit_s)
            logs.evaluation({"round": rounds, "env_steps": env_steps, "updates": updates, "episode": e,
                             "completion_time_s": _completion_time(m), "coverage": m["coverage"],
                             "sim_time_s": m["sim_time_s"], "completed": m["completed"]})
        score = float(np.mean(times))
        if score < best_score:
            best_score = score
            save_checkpoint(out / BEST, {
                "format": FORMAT, "n_robots": config.robots, "actor_config": actor_cfg.to_dict(),
                "actor": sac.actor.state_dict(), "sac_config": config.to_dict(), "counters": counters(),
                "validation": {"map": config.validation_map, "episodes": config.eval_episodes,
                               "mean_completion_time_s": score},
            })

    def run_jobs(worker, local, args: list[tuple]) -> list:
        """Episodes in the rollout workers (or here), returned in index order whatever finished first."""
        if pool is not None:
            done = [f.result() for f in [pool.submit(worker, a) for a in args]]
        elif ray is not None:  # Ray actors (on a cluster, or a local Ray): same episodes, same order
            method = "run" if worker is worker_episode else "demo"
            done = ray.get([getattr(ray_actors[j % len(ray_actors)], method).remote(a) for j, a in enumerate(args)])
        else:
            done = [local(a) for a in args]
        return sorted(done, key=lambda r: r[0])

    def demonstrations() -> None:
        """Seed the replay with the classic planner's episodes, then clone it (SAC from demonstrations)."""
        nonlocal demos, bc_done, bc_evaluated
        chunk = max(config.rollout_workers, 1) * 2
        while demos < config.demo_episodes:
            ks = range(demos, min(demos + chunk, config.demo_episodes))
            args = [(k, config.demo_planner, env_config(config), maps[k % len(maps)],
                     episode_seed(config.seed + DEMO_SEED_OFFSET, k)) for k in ks]
            for _, episode, shape, _ in run_jobs(worker_demo, lambda a: (a[0], *demo_episode(*a[1:])), args):
                buffer.add(episode, shape)
                demo_buffer.add(episode, shape)
                demos += 1
            checkpoint(save_demos=True)
        bc_bar = tqdm(total=config.bc_updates, initial=bc_done, unit="update", desc="imitation",
                      disable=not progress or None, leave=False)
        while bc_done < config.bc_updates:
            loss = sac.bc_update(demo_buffer.sample(config.batch_size, config.seq_len, rng))
            bc_done += 1
            bc_bar.update(1)
            logs.imitation({"bc_updates": bc_done, "bc_loss": round(loss, 5)})
            if bc_done % max(config.checkpoint_every, 1) == 0:
                checkpoint()
        bc_bar.close()
        if config.eval_every and not bc_evaluated:
            evaluate()  # where imitation left the actor: the validation curve's first point
        bc_evaluated = True
        checkpoint()

    try:
        if config.demo_episodes and (demos < config.demo_episodes or bc_done < config.bc_updates or not bc_evaluated):
            demonstrations()
        elif config.init_checkpoint and config.eval_every and not resume:
            evaluate()  # the inherited actor on this stage's backend: the curve's first point
        while env_steps < config.total_env_steps and (max_rounds is None or rounds_here < max_rounds):
            # ---- collect
            indices = list(range(episodes, episodes + config.episodes_per_round))
            jobs = [(k, maps[k % len(maps)], episode_seed(config.seed, k)) for k in indices]
            env_cfg = env_config(config)
            # Workers rebuild the actor from a copy of its weights; in this process it acts itself.
            state = ({k: v.detach().clone() for k, v in sac.actor.state_dict().items()}
                if pool is not None or ray is not None else None)
            args = [(k, actor_cfg.to_dict(), state, env_cfg, m, s) for k, m, s in jobs]
            results = run_jobs(worker_episode, lambda a: (a[0], *run_episode(sac.actor, *a[3:])), args)
            stats: UpdateStats | None = None
            for k, episode, shape, metrics in results:
                buffer.add(episode, shape)
                env_steps += len(episode)
                episodes += 1
                bar.update(len(episode))
                empty_in_a_row = 0 if len(episode) else empty_in_a_row + 1
            if empty_in_a_row >= EMPTY_EPISODES_LIMIT:
                raise MjexploreError(f"the last {empty_in_a_row} episodes ended at their start, before any decision "
                                     f"(the first scans already cover the maps {', '.join(maps)}): train on larger maps")
            # ---- learn
            if env_steps >= config.learning_starts:
                due = int((env_steps - config.learning_starts) * config.updates_per_step) + 1
                while updates < due:
                    demo = (demo_buffer.sample(config.batch_size, config.seq_len, rng)
                            if config.bc_weight > 0 and demo_buffer.episodes else None)
                    stats = sac.update(buffer.sample(config.batch_size, config.seq_len, rng), demo)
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
                evaluate()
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
               "wall_time_s": round(wall_before + time.perf_counter() - t_start, 2)}  # all calls of the run
    atomic_write_json(out / "summary.json", summary)
    return TrainResult(out, ckpt_path, env_steps, updates, episodes, summary["wall_time_s"])


def main(argv: list[str] | None = None) -> int:
    import argparse

    from mjexplore.learning.config import load_config

    ap = argparse.ArgumentParser(description="MR-SAC training")
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--resume", action="store_true")
    ns = ap.parse_args(argv)
    try:
        result = train(load_config(ns.config), ns.out, resume=ns.resume)
    except MjexploreError as exc:
        print(f"mjexplore.learning.train_sac: error: {error_line(exc)}", file=sys.stderr)
        return 2
    print(json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in result.__dict__.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
