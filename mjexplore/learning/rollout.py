"""Collect episodes with an actor in the team environment (in the learner's process or in workers)."""

from __future__ import annotations

import numpy as np
import torch

from mjexplore.envs import EnvConfig, TeamExploreEnv
from mjexplore.policies.networks import Actor
from mjexplore.learning.replay import Episode


VALIDATION_SEED_OFFSET = 7919
"""Validation episode e of a run seeded s has seed ``episode_seed(s + this, e)``: apart from its training episodes'."""


def episode_seed(base_seed: int, index: int) -> int:
    """The env seed of episode ``index``: fixed by the index, so workers and resumes agree."""
    return int(np.random.SeedSequence([base_seed, index]).generate_state(1)[0] % (2**31 - 1))


def run_episode(actor: Actor, env_config: EnvConfig, map_spec: str, seed: int, deterministic: bool = False
                ) -> tuple[Episode, tuple[int, int], dict]:
    """One episode on ``map_spec``; returns the record, the occupancy grid shape and the metrics."""
    generator = torch.Generator().manual_seed(seed)
    actor.eval()
    hidden = None
    states: list[np.ndarray] = []  # the LSTM state each decision was taken in (zeros at the first)
    cfg = actor.config

    def act(env: TeamExploreEnv, obs: dict, info: dict) -> np.ndarray:
        nonlocal hidden
        o = torch.from_numpy(obs["map"]).float()[None]
        s = torch.from_numpy(obs["scale"]).float()[None]
        m = torch.from_numpy(info["action_mask"])[None]
        states.append(np.zeros((2, cfg.lstm_layers, cfg.lstm_hidden), np.float32) if hidden is None else
                      torch.stack([hidden[0][:, 0], hidden[1][:, 0]]).float().cpu().numpy())
        actions, hidden = actor.act(o, s, m, hidden, deterministic=deterministic, generator=generator)
        return actions[0].numpy()

    episode, shape, metrics = record_episode(env_config, map_spec, seed, act)
    episode.hidden = states
    return episode, shape, metrics


def record_episode(env_config: EnvConfig, map_spec: str, seed: int, act) -> tuple[Episode, tuple[int, int], dict]:
    """One episode of the team env with ``act(env, obs, info) -> actions``, recorded for the replay."""
    env = TeamExploreEnv(env_config)
    obs, info = env.reset(seed=seed, options={"map": map_spec})
    episode = Episode(map=map_spec, seed=seed)
    episode.add_obs(obs, info)
    done = env.exp.done  # the start's scans may already meet the coverage goal: an episode of no decision
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(env, obs, info))
        done = terminated or truncated
        episode.add_step(info["executed_action"], reward, terminated, info["reward_terms"])
        episode.add_obs(obs, info)
    episode.metrics = env.metrics()
    return episode, env.exp.frame.shape, episode.metrics
