"""Training DME-DRL's actors by MADDPG (Lowe et al. 2017): decentralised actors, a centralised critic.

Each decision of the exploration runner is one MADDPG step: every robot's actor picks a sector from its own,
communication-limited map (`mjexplore.policies.dmedrl`), the team drives until the runner's next decision, and
each robot earns DME-DRL's ``w1 * new area - w2 * time``: ``area_reward_per_m2`` per m² of its share of the newly
seen reachable free area (a cell seen by k robots counts 1/k to each) less ``time_penalty_per_s`` per simulated
second (DME-DRL counts steps; our steps last as long as the robots drive). The critic reads the last ``history``
frames of the team's merged map, every robot's sector features and action, and gives each robot's Q (MADDPG's
critic per agent, one network with a head per robot).

Discrete actions go through the critic as straight-through Gumbel-softmax samples (as MADDPG does for discrete
actions). The actor is shared by the robots; its loss scores each robot's sector from the policy against that
robot's Q with the others' sectors as executed (MADDPG's). Acting explores: with ``explore_epsilon`` a random
allowed sector, else a sample of the policy.

Training runs on the event world by default (physics for evaluation); ``--resume`` continues after the last
checkpoint (weights, targets, optimisers, replay, RNG states, counters), which is written after every episode,
so that an interrupted run goes on as an uninterrupted one would.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
import torch.nn.functional as F

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes, atomic_write_json, refuse_nonempty_run_folder
from mjexplore.learning.config import (SEED_RULE, ConfigKeyError, Rule, at_least, between, changed_keys, check_fields,
                                       load_config, merge_into, names, nest_components, one_of, positive,
                                       procedural_maps_list)
from mjexplore.learning.csvlog import append_rows, trim_rows
from mjexplore.learning.rollout import VALIDATION_SEED_OFFSET, episode_seed
from mjexplore.learning.sac import resolve_device
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.metrics import completion_or_limit_s
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.checkpoint import load_checkpoint, save_checkpoint
from mjexplore.policies.dmedrl import (ACTOR_CHANNELS, DMEDRL_FORMAT, FRAME_CHANNELS, DmeDrlConfig, DmeDrlPlanner,
                                       SectorActor, SectorCritic, actor_input, save_actor, sector_logits,
                                       team_frame)
from mjexplore.decision.sectors import SECTOR_FEATURES, sector_choices
from mjexplore.world.builder import build_world

CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
REPLAY = "replay.npz"
"""The replay of checkpoints that do not name theirs."""
LOG = "dmedrl_log.csv"
LOG_FIELDS = ["episode", "map", "decisions", "updates", "completion_s", "episode_return", "critic_loss",
              "actor_loss", "val_completion_s", "best_episode", "wall_time_s"]
_RESUMABLE_CHANGES = ("episodes", "device")


@dataclass(frozen=True)
class DmeDrlTrainConfig:
    """A DME-DRL training run: worlds, networks, MADDPG's schedule, reward."""

    MAP_KEYS: ClassVar[tuple[str, ...]] = ("maps", "validation_maps")

    maps: tuple[str, ...] = ("room-32-32-4", "maze-32-32-2", "random-32-32-10")
    procedural_maps: int = 0
    """Adds this many procedural maps, alternating ``rooms:`` and ``maze:`` with seeds from 10000."""
    robots: int = 3
    explore: ExploreConfig = field(default_factory=lambda: ExploreConfig(backend="event"))
    """The missions of training and validation (YAML: a mapping of the fields to change)."""
    network: DmeDrlConfig = field(default_factory=lambda: DmeDrlConfig(n_robots=3))
    """The networks (YAML: a mapping, e.g. ``network: {obs_size: 32}``); their team size is ``robots``."""
    episodes: int = 200
    buffer_decisions: int = 20000
    batch_size: int = 32
    learning_starts: int = 64
    """Decisions collected before the first update."""
    updates_per_decision: float = 1.0
    gamma: float = 0.95
    tau: float = 0.01
    lr_actor: float = 1e-4
    lr_critic: float = 1e-3
    gumbel_temperature: float = 1.0
    explore_epsilon: float = 0.1
    entropy_weight: float = 0.0
    """Weight of the policy's entropy in the actor loss (0: MADDPG's loss; more keeps the shared actor from
    settling on one sector before the critic can tell them apart)."""
    area_reward_per_m2: float = 0.1
    """w1: reward per m² of newly seen reachable free area."""
    time_penalty_per_s: float = 0.05
    """w2: penalty per simulated second of the step."""
    validation_maps: tuple[str, ...] = ("rooms:1999",)
    validation_every: int = 10
    """Episodes between validations (the actors as the planner acts: sectors drawn from the policy with the
    mission's seed, no epsilon); best.pt is the best."""
    validation_episodes: int = 1
    seed: int = 0
    device: str = "cpu"

    NESTED: ClassVar[dict[str, type]] = {"explore": ExploreConfig, "network": DmeDrlConfig}
    RULES: ClassVar[dict[str, Rule]] = {
        **{k: at_least(1) for k in ("robots", "episodes", "buffer_decisions", "batch_size", "validation_every",
                                    "validation_episodes")},
        "procedural_maps": at_least(0), "learning_starts": at_least(0), "updates_per_decision": at_least(0),
        "gamma": between(0, 1), "tau": ((lambda v: 0 < v <= 1), "must be in (0, 1]"), "lr_actor": positive(),
        "lr_critic": positive(), "gumbel_temperature": positive(), "explore_epsilon": between(0, 1),
        "entropy_weight": at_least(0), "area_reward_per_m2": at_least(0), "time_penalty_per_s": at_least(0),
        "seed": SEED_RULE,
        "device": one_of("cpu", "cuda", "auto"), "maps": names(allow_empty=True), "validation_maps": names(),
    }

    def __post_init__(self) -> None:
        nest_components(self)
        check_fields(self, self.RULES)
        object.__setattr__(self, "network", dataclasses.replace(self.network, n_robots=self.robots))
        if not self.training_maps():
            raise ConfigKeyError("maps", "must name at least one map (or set procedural_maps)", self.maps)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def training_maps(self) -> list[str]:
        return list(self.maps) + procedural_maps_list(self.procedural_maps)


def read_config(path: str | Path) -> DmeDrlTrainConfig:
    return load_config(path, DmeDrlTrainConfig)


# ------------------------------------------------------------------------------------------------------ replay
class SectorReplay:
    """A ring of MADDPG transitions, one per decision: every robot's input, mask and sector, the team frame, the
    reward; entry t's next state is entry t + 1 of the same episode. Map layers are stored bit-packed."""

    def __init__(self, capacity: int, n_robots: int, config: DmeDrlConfig):
        s, k = config.obs_size, config.n_sectors
        self.capacity, self.n, self.size, self.k = capacity, n_robots, s, k
        self.arrays = {
            "obs": np.zeros((capacity, n_robots, (ACTOR_CHANNELS * s * s + 7) // 8), np.uint8),
            "scale": np.zeros((capacity, n_robots), np.float32),
            "mask": np.zeros((capacity, n_robots, k), bool),
            "feat": np.zeros((capacity, n_robots, k, SECTOR_FEATURES), np.float32),
            "action": np.full((capacity, n_robots), -1, np.int64),
            "frame": np.zeros((capacity, (FRAME_CHANNELS * s * s + 7) // 8), np.uint8),
            "frame_scale": np.zeros(capacity, np.float32),
            "reward": np.zeros((capacity, n_robots), np.float32),
            "done": np.zeros(capacity, bool),
            "has_next": np.zeros(capacity, bool),
            "step": np.zeros(capacity, np.int64),
        }
        self.added = 0

    def __len__(self) -> int:
        return min(self.added, self.capacity)

    def add(self, obs: np.ndarray, scale: np.ndarray, feat: np.ndarray, mask: np.ndarray, action: np.ndarray,
            frame: np.ndarray, frame_scale: float, reward, done: bool, step: int, truncated: bool = False
            ) -> None:
        """Decision ``step`` of the current episode; ``done``: the mission ended after it, ``truncated``: at its
        time limit, which is no terminal state (the transition is kept as history, never sampled: nothing to
        bootstrap from)."""
        a, t = self.arrays, self.added % self.capacity
        a["obs"][t] = np.packbits(obs.reshape(self.n, -1), axis=1)
        a["scale"][t], a["feat"][t], a["mask"][t], a["action"][t] = scale, feat, mask, action
        a["frame"][t], a["frame_scale"][t] = np.packbits(frame.reshape(-1)), frame_scale
        terminal = done and not truncated
        a["reward"][t], a["done"][t], a["has_next"][t], a["step"][t] = reward, terminal, terminal, step
        if step > 0 and self.added > 0:
            a["has_next"][(t - 1) % self.capacity] = True
        self.added += 1

    def mark_last_done(self) -> None:
        """The episode ended at a decision (nothing left to explore): its last transition is terminal."""
        if self.added:
            t = (self.added - 1) % self.capacity
            self.arrays["done"][t] = self.arrays["has_next"][t] = True

    def sample(self, batch: int, history: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        valid = np.flatnonzero(self.arrays["has_next"][:len(self)])
        idx = valid[rng.integers(len(valid), size=batch)]
        nxt = (idx + 1) % self.capacity
        a = self.arrays
        out = {"reward": torch.from_numpy(a["reward"][idx]), "done": torch.from_numpy(a["done"][idx].astype(np.float32))}
        for name, at in (("", idx), ("next_", nxt)):
            out[name + "obs"] = torch.from_numpy(self._unpack(a["obs"][at], ACTOR_CHANNELS, (len(at), self.n)))
            out[name + "scale"] = torch.from_numpy(a["scale"][at])
            out[name + "feat"] = torch.from_numpy(a["feat"][at])
            out[name + "mask"] = torch.from_numpy(a["mask"][at])
            frames, scales = self._history(at, history)
            out[name + "frames"], out[name + "frame_scales"] = frames, scales
        out["action"] = torch.from_numpy(a["action"][idx])
        return out

    def _history(self, idx: np.ndarray, history: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, T, 5, S, S) frames t - T + 1 .. t of each entry's episode (its first frame repeated before it)."""
        # Never further back than the episode's start, nor than the oldest entry still in the ring.
        age = idx if self.added <= self.capacity else (idx - self.added) % self.capacity
        back = np.minimum(np.arange(history - 1, -1, -1)[None, :], np.minimum(self.arrays["step"][idx], age)[:, None])
        at = (idx[:, None] - back) % self.capacity
        frames = self._unpack(self.arrays["frame"][at.reshape(-1)], FRAME_CHANNELS, at.shape)
        return torch.from_numpy(frames), torch.from_numpy(self.arrays["frame_scale"][at][..., None])

    def _unpack(self, packed: np.ndarray, channels: int, lead: tuple) -> np.ndarray:
        bits = np.unpackbits(packed.reshape(-1, packed.shape[-1]), axis=1, count=channels * self.size * self.size)
        return bits.reshape(*lead, channels, self.size, self.size).astype(np.float32)

    def state(self) -> dict[str, np.ndarray]:
        return {**self.arrays, "added": np.array(self.added)}

    def load(self, arrays: dict[str, np.ndarray]) -> None:
        for k in self.arrays:
            self.arrays[k][...] = arrays[k]
        self.added = int(arrays["added"])


# ---------------------------------------------------------------------------------------------------- learning
@dataclass
class Learner:
    """The networks, their targets and optimisers."""

    actor: SectorActor
    critic: SectorCritic
    target_actor: SectorActor
    target_critic: SectorCritic
    actor_opt: torch.optim.Optimizer
    critic_opt: torch.optim.Optimizer

    @classmethod
    def fresh(cls, config: DmeDrlTrainConfig) -> Learner:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            actor, critic = SectorActor(config.network), SectorCritic(config.network)
            target_actor, target_critic = SectorActor(config.network), SectorCritic(config.network)
        target_actor.load_state_dict(actor.state_dict())
        target_critic.load_state_dict(critic.state_dict())
        return cls(actor, critic, target_actor, target_critic, torch.optim.Adam(actor.parameters(), lr=config.lr_actor),
                   torch.optim.Adam(critic.parameters(), lr=config.lr_critic))

    def state_dict(self) -> dict:
        return {k: getattr(self, k).state_dict() for k in ("actor", "critic", "target_actor", "target_critic",
                                                           "actor_opt", "critic_opt")}

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            getattr(self, k).load_state_dict(v)


def one_hot(action: torch.Tensor, k: int) -> torch.Tensor:
    """(B, n) sectors (-1: the robot had none) -> (B, n, k) one-hot (all zero for -1)."""
    return F.one_hot(action.clamp_min(0), k).float() * (action >= 0).unsqueeze(-1).float()


def team_logits(actor: SectorActor, obs: torch.Tensor, scale: torch.Tensor, feat: torch.Tensor, mask: torch.Tensor
                ) -> torch.Tensor:
    """(B, n, 6, S, S), (B, n), (B, n, K, F), (B, n, K) -> (B, n, K) masked logits of every robot (the shared
    actor)."""
    b, n = obs.shape[:2]
    return actor(obs.flatten(0, 1), scale.reshape(-1, 1), feat.flatten(0, 1), mask.flatten(0, 1)).view(b, n, -1)


def gumbel_softmax_hard(logits: torch.Tensor, temperature: float, generator: torch.Generator) -> torch.Tensor:
    """Straight-through Gumbel-softmax over the last axis with noise from ``generator`` (``F.gumbel_softmax`` draws
    from the global RNG, which a resumed run does not restore): one-hot forward, softmax gradients backward."""
    u = torch.rand(logits.shape, generator=generator).clamp(1e-10, 1.0 - 1e-7)
    soft = torch.softmax((logits - torch.log(-torch.log(u))) / temperature, dim=-1)
    hard = F.one_hot(soft.argmax(dim=-1), soft.shape[-1]).to(soft.dtype)
    return hard - soft.detach() + soft


def update(learner: Learner, batch: dict[str, torch.Tensor], config: DmeDrlTrainConfig,
           generator: torch.Generator) -> tuple[float, float]:
    """One MADDPG update of the critic (every robot's Q on its own reward) and the shared actor (each robot's
    sector against its own Q, the others' sectors as executed); returns (critic loss, actor loss)."""
    k, n = config.network.n_sectors, config.robots
    with torch.no_grad():
        nxt_logits = team_logits(learner.target_actor, batch["next_obs"], batch["next_scale"], batch["next_feat"],
                                 batch["next_mask"])
        has = batch["next_mask"].any(dim=-1, keepdim=True).float()
        nxt_action = F.one_hot(nxt_logits.argmax(dim=-1), k).float() * has
        q_next = learner.target_critic(batch["next_frames"], batch["next_frame_scales"], batch["next_feat"], nxt_action)
        target = batch["reward"] + config.gamma * (1.0 - batch["done"][:, None]) * q_next
    h = learner.critic.encode(batch["frames"], batch["frame_scales"])
    executed = one_hot(batch["action"], k)
    critic_loss = F.mse_loss(learner.critic.q(h, batch["feat"], executed), target)
    learner.critic_opt.zero_grad(set_to_none=True)
    critic_loss.backward()
    torch.nn.utils.clip_grad_norm_(learner.critic.parameters(), 10.0)
    learner.critic_opt.step()

    logits = team_logits(learner.actor, batch["obs"], batch["scale"], batch["feat"], batch["mask"])
    has = batch["mask"].any(dim=-1, keepdim=True).float()
    policy_action = gumbel_softmax_hard(logits, config.gumbel_temperature, generator) * has
    allowed = batch["mask"]
    regulariser = (logits[allowed] ** 2).mean() if allowed.any() else logits.sum() * 0
    # Copy i of the batch has robot i's sector from the policy and the others' as executed (MADDPG's actor loss);
    # the history's encoding is shared by the copies.
    b = executed.shape[0]
    own = torch.eye(n, dtype=torch.bool).view(1, n, n, 1)
    actions = torch.where(own, policy_action[:, None], executed[:, None])  # (B, copy i, robot, K)
    q_all = learner.critic.q(h.detach().repeat_interleave(n, 0), batch["feat"].repeat_interleave(n, 0),
                             actions.flatten(0, 1)).view(b, n, n)
    q_own = q_all.diagonal(dim1=1, dim2=2)  # (B, n): robot i's Q in copy i
    actor_loss = -(q_own * has.squeeze(-1)).sum() / has.sum().clamp_min(1.0) + 1e-3 * regulariser
    if config.entropy_weight > 0:
        log_p = torch.log_softmax(logits, dim=-1)
        entropy = -(torch.softmax(logits, dim=-1) * torch.where(allowed, log_p, torch.zeros_like(log_p))).sum(-1)
        actor_loss = actor_loss - config.entropy_weight * (entropy * has.squeeze(-1)).mean()
    learner.actor_opt.zero_grad(set_to_none=True)
    actor_loss.backward()
    torch.nn.utils.clip_grad_norm_(learner.actor.parameters(), 10.0)
    learner.actor_opt.step()
    for net, target_net in ((learner.actor, learner.target_actor), (learner.critic, learner.target_critic)):
        with torch.no_grad():
            for p, tp in zip(net.parameters(), target_net.parameters()):
                tp.lerp_(p, config.tau)
    return critic_loss.item(), actor_loss.item()


# ---------------------------------------------------------------------------------------------------- acting
class ExploringActors(GoalSelector):
    """The actors while training: each robot's sector from its own view (random with ``epsilon``, else sampled),
    with what a transition stores. Decides for the team at once, so that one decision is one MADDPG step."""

    name = "dmedrl-training"
    joint = True

    def __init__(self, actor: SectorActor, epsilon: float, rng: np.random.Generator, generator: torch.Generator):
        self.actor, self.epsilon, self.mix, self.generator = actor, epsilon, rng, generator
        self.redecide_after_new_m2 = actor.config.redecide_after_new_m2
        self.pending: dict | None = None

    def choose(self, view: RobotView) -> Goal | None:  # pragma: no cover - joint selector
        raise RuntimeError("the training actors decide for the team: use choose_team")

    def choose_team(self, views: list[RobotView]) -> list[Goal | None]:
        cfg = self.actor.config
        layers, scales, feats, masks, actions, goals, centres = [], [], [], [], [], [], []
        for v in views:
            choices = sector_choices(v, cfg.n_sectors)
            obs, scale = actor_input(v, cfg.obs_size)
            a = -1
            if choices.mask.any():
                if self.mix.random() < self.epsilon:
                    a = int(self.mix.choice(np.flatnonzero(choices.mask)))
                else:
                    logits = sector_logits(self.actor, obs, scale, choices)
                    a = int(torch.multinomial(torch.softmax(logits, 0), 1, generator=self.generator))
            layers.append(obs), scales.append(scale), feats.append(choices.features()), masks.append(choices.mask)
            actions.append(a)
            goals.append(choices.goal(a) if a >= 0 else None)
            centres.append(v.centres_xy)
        self.pending = {"obs": np.stack(layers), "scale": np.array(scales, np.float32), "feat": np.stack(feats),
                        "mask": np.stack(masks),
                        "action": np.array(actions), "centres": np.concatenate(centres)}
        return goals


# -------------------------------------------------------------------------------------------------------- run
@dataclass(frozen=True)
class DmeDrlResult:
    out_dir: Path
    checkpoint: Path
    best_checkpoint: Path
    episodes: int
    decisions: int
    updates: int
    best_episode: int
    best_completion_s: float | None
    """None until a validation ran."""
    wall_time_s: float


def validation_missions(config: DmeDrlTrainConfig, make_selector, on_mission=None) -> list[float]:
    """Completion times (unfinished: the time limit) of ``make_selector()`` on each validation mission (every
    validation map x ``validation_episodes`` seeds); ``on_mission(map, seed, time)`` hears each."""
    times = []
    for m in config.validation_maps:
        for e in range(config.validation_episodes):
            seed = episode_seed(config.seed + VALIDATION_SEED_OFFSET, e)
            world = build_world(resolve_map(m), config.robots, seed=seed)
            times.append(completion_or_limit_s(explore(Exploration(world, make_selector(), config.explore, seed=seed))))
            if on_mission is not None:
                on_mission(m, seed, times[-1])
    return times


def validate(actor: SectorActor, config: DmeDrlTrainConfig) -> float:
    """Mean completion time of the actors on the validation missions, acting as the ``dmedrl`` planner does
    (sampled sectors, seeded by the mission)."""
    return float(np.mean(validation_missions(config, lambda: DmeDrlPlanner(actor=actor))))


def train(config: DmeDrlTrainConfig, out_dir: str | Path, resume: bool = False,
          max_episodes_here: int | None = None) -> DmeDrlResult:
    """Run (or resume) a DME-DRL training run in ``out_dir``; ``max_episodes_here`` stops early (tests)."""
    out = Path(out_dir)
    if not resume:
        refuse_nonempty_run_folder(out, CHECKPOINT)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.device)
    if device.type != "cpu":
        raise MjexploreError("DME-DRL trains on the CPU for now (device: cpu)")
    learner = Learner.fresh(config)
    replay = SectorReplay(config.buffer_decisions, config.robots, config.network)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    counters = {"episodes": 0, "decisions": 0, "updates": 0, "best_score": math.inf, "best_episode": 0,
                "wall_time_s": 0.0}
    if resume:
        if not (out / CHECKPOINT).exists():
            raise MjexploreError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
        state = load_checkpoint(out / CHECKPOINT, DMEDRL_FORMAT)
        saved = DmeDrlTrainConfig().to_dict()  # keys added since the run started read as their defaults
        merge_into(saved, state["train_config"])
        saved = {k: v for k, v in saved.items() if k not in _RESUMABLE_CHANGES}
        now = {k: v for k, v in config.to_dict().items() if k not in _RESUMABLE_CHANGES}
        if saved != now:
            changed = changed_keys(saved, now)
            raise MjexploreError(f"{out / CHECKPOINT}: config differs from the run's ({', '.join(changed)}); "
                                 "resume with the same config")
        learner.load_state_dict(state["learner"])
        rng.bit_generator.state = state["numpy_rng"]
        generator.set_state(state["torch_rng"])
        counters = dict(state["counters"])
        replay_path = out / state.get("replay", REPLAY)
        with np.load(replay_path) as z:
            replay.load({k: z[k] for k in z.files})
    trim_rows(out / LOG, lambda rows: [r for r in rows if int(r["episode"]) <= counters["episodes"]])
    atomic_write_json(out / "config.json", config.to_dict())
    maps = config.training_maps()
    here, t_mark = 0, time.perf_counter()
    while counters["episodes"] < config.episodes and (max_episodes_here is None or here < max_episodes_here):
        e = counters["episodes"]
        seed = episode_seed(config.seed, e)
        map_spec = maps[e % len(maps)]
        world = build_world(resolve_map(map_spec), config.robots, seed=seed)
        actors = ExploringActors(learner.actor, config.explore_epsilon, rng, generator)
        exp = Exploration(world, actors, config.explore, seed=seed)
        ret, losses, step = 0.0, [], 0
        while not exp.done:
            exp.decide()
            if exp.done or actors.pending is None:
                replay.mark_last_done()
                break
            pending = actors.pending
            frame, frame_scale = team_frame(exp.team_map().classes(), exp.frame, pending["centres"],
                                            exp.sim.true_poses()[:, :2], config.network.obs_size)
            report = exp.run_until_decision()
            # Each robot's own reward, as DME-DRL's: its share of the newly seen free area, less the step's time.
            reward = (config.area_reward_per_m2 * report.new_free_m2_by_robot
                      - config.time_penalty_per_s * report.duration_s).astype(np.float32)
            replay.add(pending["obs"], pending["scale"], pending["feat"], pending["mask"], pending["action"], frame,
                       frame_scale, reward, exp.done, step, truncated=exp.termination_reason == "time_limit")
            ret += float(reward.sum())
            step += 1
            counters["decisions"] += 1
            if counters["decisions"] >= config.learning_starts and len(replay) > 1:
                owed = (int((counters["decisions"] - config.learning_starts + 1) * config.updates_per_decision)
                        - counters["updates"])
                for _ in range(max(owed, 0)):
                    losses.append(update(learner, replay.sample(config.batch_size, config.network.history, rng),
                                         config, generator))
                    counters["updates"] += 1
        counters["episodes"] += 1
        here += 1
        val = math.nan
        if counters["episodes"] % config.validation_every == 0 or counters["episodes"] == config.episodes:
            learner.actor.eval()
            val = validate(learner.actor, config)
            if val <= counters["best_score"]:
                counters["best_score"], counters["best_episode"] = val, counters["episodes"]
                save_actor(out / BEST, learner.actor, {"validation": {"mean_completion_time_s": val,
                                                                      "episode": counters["episodes"]}})
        counters["wall_time_s"] += time.perf_counter() - t_mark
        t_mark = time.perf_counter()
        mean = np.mean(losses, axis=0) if losses else (math.nan, math.nan)
        append_rows(out / LOG, [{
            "episode": counters["episodes"], "map": map_spec, "decisions": step, "updates": counters["updates"],
            "completion_s": round(completion_or_limit_s(exp.metrics()), 1), "episode_return": round(ret, 3),
            "critic_loss": round(float(mean[0]), 5), "actor_loss": round(float(mean[1]), 5),
            "val_completion_s": "" if math.isnan(val) else round(val, 1), "best_episode": counters["best_episode"],
            "wall_time_s": round(counters["wall_time_s"], 1)}], LOG_FIELDS)
        _save(out, config, learner, replay, rng, generator, counters)
    if not (out / CHECKPOINT).exists():
        _save(out, config, learner, replay, rng, generator, counters)
    if not (out / BEST).exists():
        save_actor(out / BEST, learner.actor, {"validation": None})
    best = counters["best_score"] if math.isfinite(counters["best_score"]) else None  # no validation yet
    result = DmeDrlResult(out, out / CHECKPOINT, out / BEST, counters["episodes"], counters["decisions"],
                          counters["updates"], counters["best_episode"], best, round(counters["wall_time_s"], 2))
    atomic_write_json(out / "summary.json", {k: str(v) if isinstance(v, Path) else v
                                             for k, v in dataclasses.asdict(result).items()})
    return result


def _save(out: Path, config: DmeDrlTrainConfig, learner: Learner, replay: SectorReplay, rng: np.random.Generator,
          generator: torch.Generator, counters: dict) -> None:
    """The replay under a name of its own episode count, then the checkpoint that names it, then older replays
    removed: a save interrupted anywhere leaves a checkpoint and the replay it was written with."""
    import io

    name = f"replay-{counters['episodes']:06d}.npz"
    buf = io.BytesIO()
    np.savez_compressed(buf, **replay.state())
    atomic_write_bytes(out / name, buf.getvalue())
    save_checkpoint(out / CHECKPOINT, {"format": DMEDRL_FORMAT, "config": config.network.to_dict(),
                                       "actor": learner.actor.state_dict(), "learner": learner.state_dict(),
                                       "train_config": config.to_dict(), "numpy_rng": rng.bit_generator.state,
                                       "torch_rng": generator.get_state(), "counters": counters, "replay": name})
    for old in out.glob("replay-*.npz"):
        if old.name != name:
            old.unlink()
