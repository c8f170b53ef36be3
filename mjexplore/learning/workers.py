"""Rollout worker processes and Ray actors: the entry points that run a policy's or a demonstrator's episodes
away from the learner (`mjexplore.learning.train_sac` hands them out)."""

from __future__ import annotations

import torch

from mjexplore.learning.demos import demo_episode
from mjexplore.learning.replay import Episode
from mjexplore.learning.rollout import run_episode
from mjexplore.policies.networks import Actor, ActorConfig


def worker_episode(args: tuple) -> tuple[int, Episode, tuple[int, int], dict]:
    """Entry point of a rollout process: rebuild the actor from its weights and run one episode."""
    index, actor_config, actor_state, env_config, map_spec, seed = args
    torch.set_num_threads(1)
    actor = Actor(ActorConfig.from_dict(actor_config))
    actor.load_state_dict(actor_state)
    episode, shape, metrics = run_episode(actor, env_config, map_spec, seed)
    return index, episode, shape, metrics


class RolloutWorker:
    """A long-lived rollout worker (wrapped as a Ray actor by `ray_workers`): runs episodes on request."""

    def __init__(self) -> None:
        torch.set_num_threads(1)

    def run(self, args: tuple) -> tuple[int, Episode, tuple[int, int], dict]:
        return worker_episode(args)

    def demo(self, args: tuple) -> tuple[int, Episode, tuple[int, int], dict]:
        return worker_demo(args)


def ray_workers(ray, n: int) -> list:
    """``n`` Ray actors running `RolloutWorker`; a dead one is restarted and its call retried."""
    remote = ray.remote(num_cpus=1, max_restarts=3, max_task_retries=3)(RolloutWorker)
    return [remote.remote() for _ in range(n)]


def worker_demo(args: tuple) -> tuple[int, Episode, tuple[int, int], dict]:
    """Entry point of a rollout process for a classic planner's demonstration (the shape of `worker_episode`)."""
    index, planner, env_config, map_spec, seed = args
    torch.set_num_threads(1)
    return (index, *demo_episode(planner, env_config, map_spec, seed))
