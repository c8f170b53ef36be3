"""Demonstrations: a classic planner drives the team environment, recorded as MR-SAC replay episodes.

Why: on a CPU budget MR-SAC from scratch spends most of its time rediscovering that going to the nearest
useful frontier beats wandering. Seeding the replay with episodes of a strong classic planner (MinPos by
default) and pre-training the actor to imitate it (behaviour cloning, `mjexplore.learning.sac.MrSac.bc_update`) starts
the learner where the classic planners are; the soft actor-critic updates then try to improve on it (the
"SAC from demonstrations" recipe). The paper trains from scratch; this is a documented deviation.

The expert's goals become the environment's actions by `mjexplore.policies.expert.expert_action`.
"""

from __future__ import annotations

import numpy as np

from mjexplore.envs import EnvConfig
from mjexplore.learning.replay import Episode
from mjexplore.learning.rollout import record_episode
from mjexplore.policies.expert import expert_action
from mjexplore.policies.registry import make_selector


def demo_episode(planner: str, env_config: EnvConfig, map_spec: str, seed: int
                 ) -> tuple[Episode, tuple[int, int], dict]:
    """One episode driven by the classic ``planner``; returns the record, the grid shape and the metrics."""
    selector = make_selector(planner)
    selector.reset(env_config.robots, np.random.default_rng(seed))
    return record_episode(env_config, map_spec, seed, lambda env, obs, info: expert_action(env, selector))
