"""MR-SAC training loop: rollout rounds feed the replay, the learner updates, checkpoints, logs, evaluates.

Reads top to bottom: build the learner; (resume: restore weights, optimisers, counters, RNG and replay);
then repeat — collect ``episodes_per_round`` episodes with the current actor (in parallel rollout
processes when ``rollout_workers > 0``), store them, run the updates they pay for, log, evaluate and
checkpoint — until ``total_env_steps`` decisions are collected. `train` is that loop; `_Run` holds the state
a checkpoint saves, and each step (`_resume`, `_collect`, `_learn`, `_evaluate`, `_checkpoint`) is a function of it.

Everything random is keyed: episode k always runs with the env seed and sampling seed of k, and the batch
sampler's RNG state is checkpointed, so a resumed run continues exactly as the uninterrupted one would.
"""

from __future__ import annotations

import dataclasses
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

from mjexplore.errors import MjexploreError, error_line
from mjexplore.fileio import atomic_write_json, refuse_nonempty_run_folder
from mjexplore.decision.observation import N_MAP_LAYERS
from mjexplore.policies.networks import Actor, ActorConfig, CriticConfig
from mjexplore.policies.checkpoint import FORMAT, load_checkpoint, save_checkpoint
from mjexplore.learning.config import SacConfig, changed_keys, check_references
from mjexplore.mission.metrics import completion_or_limit_s
from mjexplore.learning.csvlog import append_rows, trim_rows
from mjexplore.learning.demos import demo_episode
from mjexplore.learning.replay import TERM_NAMES, EpisodeBuffer, ReplayError
from mjexplore.learning.rollout import VALIDATION_SEED_OFFSET, episode_seed, run_episode
from mjexplore.learning.workers import ray_workers, worker_demo, worker_episode
from mjexplore.learning.sac import MrSac, UpdateStats, build_networks

CHECKPOINT = "checkpoint.pt"
EXECUTION_KEYS = ("rollout_backend", "ray_address", "rollout_workers", "device", "torch_threads", "channels_last")
"""Config keys that change where rollouts and updates run, not what is learned: a run may resume with others."""
BUDGET_KEYS = ("total_env_steps", "bc_updates")
"""How long the run goes on: a run may resume with a larger or smaller budget (stop earlier, train longer)."""
BUFFER = "replay.npz"
DEMOS = "demos.npz"
BEST = "best.pt"
"""The actor alone, at its best validation completion time so far: what gets shipped."""
DEMO_SEED_OFFSET = 104_729
UNCAPPED_DECISIONS = 10**9
"""The decision cap of validation episodes: none in effect."""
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


@dataclass
class _Run:
    """What a training run carries from round to round: the learner, its replays and RNG, the counters its
    checkpoint saves and a resume restores."""

    config: SacConfig
    out: Path
    sac: MrSac
    actor_cfg: ActorConfig
    critic_cfg: CriticConfig
    buffer: EpisodeBuffer
    demo_buffer: EpisodeBuffer
    rng: np.random.Generator
    t_start: float
    logs: _Logs | None = None
    env_steps: int = 0
    updates: int = 0
    episodes: int = 0
    rounds: int = 0
    demos: int = 0
    bc_done: int = 0
    bc_evaluated: bool = False
    eval_rows: int | None = None
    """Evaluation rows of the checkpoint (rows logged after it are dropped on resume)."""
    wall_before: float = 0.0
    """Wall time of the run's earlier calls (a resumed run adds to it)."""
    best_score: float = math.inf
    last_ckpt: int = 0
    last_eval: int = 0
    empty_in_a_row: int = 0
    pending: _Pending | None = None
    """``overlap_rollouts``: the round the workers are collecting."""
    behaviour_state: dict | None = None
    """The weights that round acts with (kept in the checkpoint, so that a resumed run collects it alike)."""

    @property
    def ckpt_path(self) -> Path:
        return self.out / CHECKPOINT

    def wall_time_s(self) -> float:
        return round(self.wall_before + time.perf_counter() - self.t_start, 2)

    def counters(self) -> dict:
        return {"env_steps": self.env_steps, "updates": self.updates, "episodes": self.episodes,
                "rounds": self.rounds, "last_eval": self.last_eval, "demos": self.demos, "bc_updates": self.bc_done,
                "best_score": self.best_score, "bc_evaluated": self.bc_evaluated, "eval_rows": self.logs.eval_rows,
                "wall_time_s": self.wall_time_s()}


def _new_run(config: SacConfig, out: Path, t_start: float) -> _Run:
    """A fresh learner and empty replays, seeded by ``config.seed``."""
    torch.manual_seed(config.seed)
    actor_cfg, critic_cfg = build_networks(config)
    sac = MrSac(config, actor_cfg, critic_cfg)
    obs_shape = (N_MAP_LAYERS + config.robots, actor_cfg.map_size, actor_cfg.map_size)
    buffer = EpisodeBuffer(config.buffer_episodes, obs_shape, config.robots)
    rng = np.random.default_rng(config.seed)
    demo_buffer = EpisodeBuffer(max(config.demo_episodes, 1), obs_shape, config.robots)
    return _Run(config, out, sac, actor_cfg, critic_cfg, buffer, demo_buffer, rng, t_start)


def _resume(run: _Run) -> None:
    """Restore weights, optimisers, counters, RNG and replays from the run's checkpoint (same config only)."""
    config, ckpt_path = run.config, run.ckpt_path
    if not ckpt_path.exists():
        raise MjexploreError(f"{run.out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
    state = load_checkpoint(ckpt_path)
    if state["n_robots"] != config.robots:
        raise MjexploreError(f"{ckpt_path}: run was for {state['n_robots']} robots, the config says {config.robots}")
    free = EXECUTION_KEYS + BUDGET_KEYS
    learning = {k: v for k, v in config.to_dict().items() if k not in free}
    # Keys added to SacConfig after the run started read as their defaults; older flat keys as nested ones.
    saved = {k: v for k, v in SacConfig.stored_dict(state["sac_config"]).items() if k not in free}
    if saved != learning:
        changed = changed_keys(saved, learning)
        raise MjexploreError(f"{ckpt_path}: config differs from the run's ({', '.join(changed)}); "
                             "resume with the same config")
    run.sac.load_state_dict(state["sac"])
    counters = state["counters"]
    run.env_steps, run.updates, run.episodes, run.rounds = (
        counters[k] for k in ("env_steps", "updates", "episodes", "rounds"))
    run.demos, run.bc_done = counters.get("demos", 0), counters.get("bc_updates", 0)
    run.bc_evaluated, run.eval_rows = counters.get("bc_evaluated", False), counters.get("eval_rows")
    run.wall_before = counters.get("wall_time_s", 0.0)
    run.best_score = counters.get("best_score", math.inf)
    if (run.out / BEST).exists():  # an evaluation may have improved on it after the last checkpoint
        saved_best = load_checkpoint(run.out / BEST).get("validation", {}).get("mean_completion_time_s")
        run.best_score = min(run.best_score, saved_best if saved_best is not None else math.inf)
    run.last_ckpt, run.last_eval = run.updates, counters["last_eval"]
    run.behaviour_state = state.get("behaviour_actor")
    run.rng.bit_generator.state = state["numpy_rng"]
    torch.set_rng_state(state["torch_rng"])
    run.buffer = _load_replay(run.out / BUFFER, ckpt_path)
    # The replay is written first: it may hold episodes the checkpoint has not.
    run.buffer.truncate_to(run.episodes + run.demos)
    if run.demos:
        run.demo_buffer = _load_replay(run.out / DEMOS, ckpt_path)
        run.demo_buffer.truncate_to(run.demos)


def _checkpoint(run: _Run, save_demos: bool = False) -> None:
    run.buffer.save(run.out / BUFFER)  # first: a checkpoint never points at a replay older than itself
    if save_demos:
        run.demo_buffer.save(run.out / DEMOS)
    save_checkpoint(run.ckpt_path, {
        "format": FORMAT, "n_robots": run.config.robots, "actor_config": run.actor_cfg.to_dict(),
        "critic_config": run.critic_cfg.to_dict(), "sac_config": run.config.to_dict(), "sac": run.sac.state_dict(),
        "counters": run.counters(), "numpy_rng": run.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
        "behaviour_actor": run.behaviour_state,
    })


def _evaluate(run: _Run) -> None:
    """Deterministic episodes on the validation map; the best mean completion time so far is kept as best.pt
    (an unfinished episode counts as the time limit)."""
    config = run.config
    times = []
    # No decision cap: a validation episode ends at the coverage goal or the time limit, never cut short.
    validation = dataclasses.replace(config.episode_env(config.validation_map), max_decisions=UNCAPPED_DECISIONS)
    for e in range(config.eval_episodes):
        seed = episode_seed(config.seed + VALIDATION_SEED_OFFSET, e)
        _, _, m = run_episode(run.sac.actor, validation, config.validation_map, seed,
                              deterministic=True)
        times.append(completion_or_limit_s(m))
        run.logs.evaluation({"round": run.rounds, "env_steps": run.env_steps, "updates": run.updates, "episode": e,
                             "completion_time_s": _completion_time(m), "coverage": m["coverage"],
                             "sim_time_s": m["sim_time_s"], "completed": m["completed"]})
    score = float(np.mean(times))
    if score < run.best_score:
        run.best_score = score
        save_checkpoint(run.out / BEST, {
            "format": FORMAT, "n_robots": config.robots, "actor_config": run.actor_cfg.to_dict(),
            "actor": run.sac.actor_state(), "sac_config": config.to_dict(), "counters": run.counters(),
            "validation": {"map": config.validation_map, "episodes": config.eval_episodes,
                           "mean_completion_time_s": score},
        })


class _Rollouts:
    """Where episodes run: rollout worker processes, Ray actors, or this process."""

    def __init__(self, config: SacConfig):
        self.pool = self.ray = self.actors = None
        self.ray_started = False
        if config.rollout_backend == "ray":
            from mjexplore.ray_cluster import connect, require_ray

            self.ray = require_ray()
            self.ray_started = connect(self.ray, config.ray_address or None, max(config.rollout_workers, 1))
            self.actors = ray_workers(self.ray, max(config.rollout_workers, 1))
        elif config.rollout_workers > 0:
            self.pool = ProcessPoolExecutor(config.rollout_workers, mp_context=multiprocessing.get_context("spawn"))

    @property
    def remote(self) -> bool:
        return self.pool is not None or self.ray is not None

    def run(self, worker, local, args: list[tuple]) -> list:
        """Episodes in the rollout workers (or here), returned in index order whatever finished first."""
        return self.gather(self.submit(worker, local, args))

    def submit(self, worker, local, args: list[tuple]) -> list:
        """Start the episodes in the workers and return at once (here: run them now); `gather` collects them."""
        if self.pool is not None:
            return [self.pool.submit(worker, a) for a in args]
        if self.ray is not None:  # Ray actors (on a cluster, or a local Ray): same episodes, same order
            method = "run" if worker is worker_episode else "demo"
            return [getattr(self.actors[j % len(self.actors)], method).remote(a) for j, a in enumerate(args)]
        return [local(a) for a in args]

    def gather(self, handle: list) -> list:
        if self.pool is not None:
            done = [f.result() for f in handle]
        elif self.ray is not None:
            done = self.ray.get(handle)
        else:
            done = handle
        return sorted(done, key=lambda r: r[0])

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
        if self.ray_started:
            self.ray.shutdown()


def _demonstrations(run: _Run, rollouts: _Rollouts, progress: bool) -> None:
    """Seed the replay with the classic planner's episodes, then clone it (SAC from demonstrations)."""
    from tqdm import tqdm

    config, maps = run.config, run.config.training_maps()
    chunk = max(config.rollout_workers, 1) * 2
    while run.demos < config.demo_episodes:
        ks = range(run.demos, min(run.demos + chunk, config.demo_episodes))
        args = [(k, config.demo_planner, config.episode_env(), maps[k % len(maps)],
                 episode_seed(config.seed + DEMO_SEED_OFFSET, k)) for k in ks]
        for _, episode, shape, _ in rollouts.run(worker_demo, lambda a: (a[0], *demo_episode(*a[1:])), args):
            run.buffer.add(episode, shape)
            run.demo_buffer.add(episode, shape)
            run.demos += 1
        _checkpoint(run, save_demos=True)
    bc_bar = tqdm(total=config.bc_updates, initial=run.bc_done, unit="update", desc="imitation",
                  disable=not progress or None, leave=False)
    while run.bc_done < config.bc_updates:
        loss = run.sac.bc_update(run.demo_buffer.sample(config.batch_size, config.seq_len, run.rng))
        run.bc_done += 1
        bc_bar.update(1)
        run.logs.imitation({"bc_updates": run.bc_done, "bc_loss": round(loss, 5)})
        if run.bc_done % max(config.checkpoint_every, 1) == 0:
            _checkpoint(run)
    bc_bar.close()
    if config.eval_every and not run.bc_evaluated:
        _evaluate(run)  # where imitation left the actor: the validation curve's first point
    run.bc_evaluated = True
    _checkpoint(run)


@dataclass
class _Pending:
    """A round of episodes handed to the rollout workers."""

    handle: list
    state: dict | None
    """The actor weights they act with (a copy); None: the learner's own actor, which acted at once."""


def _submit(run: _Run, rollouts: _Rollouts, state: dict | None = None, snapshot: bool = False) -> _Pending:
    """Start the next round's episodes with ``state`` (default: the actor now; copied when the episodes run in
    workers or ``snapshot`` asks, so that updates made meanwhile do not reach them)."""
    config, maps = run.config, run.config.training_maps()
    indices = list(range(run.episodes, run.episodes + config.episodes_per_round))
    jobs = [(k, maps[k % len(maps)], episode_seed(config.seed, k)) for k in indices]
    env_cfg = config.episode_env()
    if state is None and (rollouts.remote or snapshot):
        state = {k: v.detach().clone() for k, v in run.sac.actor_state().items()}
    args = [(k, run.actor_cfg.to_dict(), state, env_cfg, m, s) for k, m, s in jobs]
    if state is None:  # in this process the learner's actor acts itself
        return _Pending(rollouts.submit(worker_episode, lambda a: (a[0], *run_episode(run.sac.actor, *a[3:])), args),
                        None)

    def local(a: tuple):
        with torch.random.fork_rng(devices=[]):  # building an actor draws initial weights: not from the run's RNG
            actor = Actor(run.actor_cfg)
        actor.load_state_dict(a[2])
        return a[0], *run_episode(actor, *a[3:])

    return _Pending(rollouts.submit(worker_episode, local, args), state)


def _receive(run: _Run, rollouts: _Rollouts, pending: _Pending, bar) -> list:
    """A round's episodes, stored in the replay; returns them in index order."""
    results = rollouts.gather(pending.handle)
    for k, episode, shape, metrics in results:
        run.buffer.add(episode, shape)
        run.env_steps += len(episode)
        run.episodes += 1
        bar.update(len(episode))
        run.empty_in_a_row = 0 if len(episode) else run.empty_in_a_row + 1
    if run.empty_in_a_row >= EMPTY_EPISODES_LIMIT:
        maps = run.config.training_maps()
        raise MjexploreError(f"the last {run.empty_in_a_row} episodes ended at their start, before any decision "
                             f"(the first scans already cover the maps {', '.join(maps)}): train on larger maps")
    return results


def _collect(run: _Run, rollouts: _Rollouts, bar) -> list:
    """One round's episodes: with the current actor, or (``overlap_rollouts``) the round that was started before
    the last updates; in the latter case the next round starts now, before this round's updates."""
    if not run.config.overlap_rollouts:
        return _receive(run, rollouts, _submit(run, rollouts), bar)
    pending = run.pending or _submit(run, rollouts, run.behaviour_state)
    results = _receive(run, rollouts, pending, bar)
    if run.env_steps < run.config.total_env_steps:
        run.pending = _submit(run, rollouts, snapshot=True)
        run.behaviour_state = run.pending.state
    else:  # the budget is spent; a resume with a larger one collects the next round with these weights
        run.pending = None
        run.behaviour_state = {k: v.detach().clone() for k, v in run.sac.actor_state().items()}
    return results


def _learn(run: _Run) -> UpdateStats | None:
    """The updates the collected decisions pay for (``updates_per_step`` each, after ``learning_starts``)."""
    config, stats = run.config, None
    if run.env_steps >= config.learning_starts:
        due = int((run.env_steps - config.learning_starts) * config.updates_per_step) + 1
        shape = (run.actor_cfg.lstm_layers, run.actor_cfg.lstm_hidden) if config.stored_hidden else None
        while run.updates < due:
            demo = (run.demo_buffer.sample(config.batch_size, config.seq_len, run.rng, shape)
                    if config.bc_weight > 0 and run.demo_buffer.episodes else None)
            stats = run.sac.update(run.buffer.sample(config.batch_size, config.seq_len, run.rng, shape), demo)
            run.updates += 1
    return stats


def _log_round(run: _Run, results: list, stats: UpdateStats | None, bar) -> None:
    """One training-log row: the round's last episode and the last update's losses and temperatures."""
    _, episode, _, metrics = results[-1]
    row = {"round": run.rounds, "env_steps": run.env_steps, "updates": run.updates, "episodes": run.episodes,
           "episode_reward": round(sum(episode.reward), 4), "completion_time_s": _completion_time(metrics),
           "coverage": metrics["coverage"]}
    for t in TERM_NAMES:
        row[f"term_{t}"] = round(sum(tr.get(t, 0.0) for tr in episode.terms), 4)
    if stats is not None:
        row |= {"critic_loss": stats.critic_loss, "actor_loss": stats.actor_loss, "q_mean": stats.q_mean}
        for i in range(run.config.robots):
            row |= {f"alpha_{i}": stats.alpha[i], f"entropy_{i}": stats.entropy[i],
                    f"target_entropy_{i}": stats.target_entropy[i]}
    run.logs.train(row)
    if stats is not None:
        bar.set_postfix(reward=f"{row['episode_reward']:.1f}", critic=f"{stats.critic_loss:.3f}", refresh=False)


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
    run = _new_run(config, out, t_start)
    if resume:
        _resume(run)
    elif config.init_checkpoint:
        _initialise(run.sac, config)
    atomic_write_json(out / "config.json", config.to_dict())
    run.logs = _Logs(out, config, run.rounds if resume else None, run.bc_done, run.eval_rows)
    rollouts = _Rollouts(config)
    from tqdm import tqdm

    bar = tqdm(total=config.total_env_steps, initial=run.env_steps, unit="decision", desc="MR-SAC",
               disable=not progress or None, leave=False)
    rounds_here = 0
    threads_before = torch.get_num_threads()
    if config.torch_threads:  # the learner's threads (rollout workers run one each)
        torch.set_num_threads(config.torch_threads)
    try:
        if config.demo_episodes and (run.demos < config.demo_episodes or run.bc_done < config.bc_updates
                                     or not run.bc_evaluated):
            _demonstrations(run, rollouts, progress)
        elif config.init_checkpoint and config.eval_every and not resume:
            _evaluate(run)  # the inherited actor on this stage's backend: the curve's first point
        while run.env_steps < config.total_env_steps and (max_rounds is None or rounds_here < max_rounds):
            results = _collect(run, rollouts, bar)
            stats = _learn(run)
            run.rounds += 1
            rounds_here += 1
            _log_round(run, results, stats, bar)
            if config.eval_every and run.updates - run.last_eval >= config.eval_every:
                run.last_eval = run.updates
                _evaluate(run)
            if run.updates - run.last_ckpt >= config.checkpoint_every:
                run.last_ckpt = run.updates
                _checkpoint(run)
        _checkpoint(run)
    finally:
        torch.set_num_threads(threads_before)
        bar.close()
        run.logs.close()
        rollouts.close()
    summary = {"env_steps": run.env_steps, "updates": run.updates, "episodes": run.episodes,
               "wall_time_s": run.wall_time_s()}  # all calls of the run
    atomic_write_json(out / "summary.json", summary)
    return TrainResult(out, run.ckpt_path, run.env_steps, run.updates, run.episodes, summary["wall_time_s"])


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
