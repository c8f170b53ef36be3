"""`ParallelTeamExploreEnv`: the PettingZoo Parallel view of a team exploration, one agent per robot (paper 3.4).

Each robot decides from its own, communication-limited knowledge (decentralized execution); ``state()`` is the
team view of `TeamExploreEnv` (centralized training: the teacher's observation). The two share one episode:
this env drives a `TeamExploreEnv`, handing it goals read robot by robot from each robot's own candidates
(`TeamExploreEnv.step_goals`), so reward terms, episode ends and the team view are the team env's own.

Local observation of robot i (same layout as the team observation, ``(4 + n, S, S)`` uint8 and a scale):
robot i's own map (``exp.maps[i]``: its scans plus what teammates sent it), the centres of the frontiers of
its own view (``exp.view(i)``: reachable on its map, minus the goals it gave up on), its own pose in its layer
and each teammate where robot i last heard it was (``exp.known_xy[i, j]``); a teammate never heard of has an
empty layer.

Actions: ``Discrete(S*S)`` per agent, a pixel of the agent's own observation. ``infos[agent]["action_mask"]``
((S*S,) int8, 1 where allowed: Gymnasium's mask dtype, so ``env.action_space(agent).sample(mask=m)`` takes it
as given; convert it, ``m != 0``, before indexing with it) allows its frontier centres' pixels, and its own
pixel (stay) when it has fewer frontier pixels than there are robots; inside, `LocalCandidates.mask` is bool.
An action off the mask snaps to the nearest allowed pixel (``invalid_action="nearest"``, the default) or
raises `InvalidActionError` (``"raise"``), as in `TeamExploreEnv`. Goals are not made distinct: robots
decide independently and may not know of each other, so two robots choosing the same frontier both keep it
(`TeamExploreEnv` re-assigns the later one because it decides for the whole team).

Rewards: the team reward of the step (paper 3.3.3, see `mjexplore.envs.team`) is given to every agent, a
shared (cooperative) reward; ``infos[agent]["reward_terms"]`` holds its terms. All agents end together; after
the end ``agents`` is empty.

Defaults differ from `TeamExploreEnv` in one place: communication is limited (`LOCAL_EXPLORE`: ``comm.full``
False, links at 80 %) unless the config says otherwise.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from mjexplore.decision.candidates import LocalCandidates, candidates_from_view, local_goals
from mjexplore.envs.team import (MAX_SCALE_M_PER_PX, TEAM_EXPLORE, EnvConfig, InvalidActionError, TeamExploreEnv,
                                  handed_out_mask)
from mjexplore.mission.runner import Exploration
from mjexplore.decision.observation import N_MAP_LAYERS

LOCAL_EXPLORE = dataclasses.replace(TEAM_EXPLORE, comm=dataclasses.replace(TEAM_EXPLORE.comm, full=False,
                                                                           success_prob=0.8))
"""The missions of this env where the caller does not give ``explore``: `TEAM_EXPLORE` with limited communication."""


def local_candidates(exp: Exploration, i: int, size: int) -> LocalCandidates:
    """Robot i's local observation and choices: its own map and frontiers, teammates where it last heard of them."""
    return candidates_from_view(exp.view(i), size)


class ParallelTeamExploreEnv(ParallelEnv):
    """One agent per robot ("robot_0" .. "robot_{n-1}"), each seeing only what it knows; see the module docstring."""

    metadata = {"name": "mjexplore_team_explore_parallel", "render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None, **overrides):
        if config is None:
            config = EnvConfig(**{"explore": LOCAL_EXPLORE, **overrides})
        elif overrides:
            raise TypeError("pass either an EnvConfig or keyword overrides, not both")
        self.config = config
        self.render_mode = render_mode
        self._team = TeamExploreEnv(config, render_mode=render_mode)
        self._local: list[LocalCandidates] = []
        """Each robot's own candidates at the current decision (refreshed after every reset and step)."""
        self.possible_agents = [f"robot_{i}" for i in range(config.robots)]
        self.agents: list[str] = []
        n, s = config.robots, config.obs_size
        # One space object per agent (PettingZoo asks for the same object on every call; separate ones seed apart).
        self.observation_spaces = {a: gym.spaces.Dict({
            "map": gym.spaces.Box(0, 1, shape=(N_MAP_LAYERS + n, s, s), dtype=np.uint8),
            "scale": gym.spaces.Box(0.0, MAX_SCALE_M_PER_PX, shape=(1,), dtype=np.float32),
        }) for a in self.possible_agents}
        self.action_spaces = {a: gym.spaces.Discrete(s * s) for a in self.possible_agents}
        self.state_space = self._team.observation_space["map"]
        """Box (4 + n, S, S) uint8 of `state`."""
        self._ended = True

    # ----------------------------------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> gym.spaces.Dict:
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> gym.spaces.Discrete:
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self.action_spaces:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    # ------------------------------------------------------------------------------------------- api
    @property
    def exp(self) -> Exploration | None:
        """The running exploration (for inspection and metrics)."""
        return self._team.exp

    @property
    def candidates(self) -> list[LocalCandidates]:
        """Each robot's own choices at the current decision (what its observation and action mask show)."""
        return self._local

    def reset(self, seed: int | None = None, options: dict | None = None):
        _, team_info = self._team.reset(seed=seed, options=options)
        self._local = self._local_candidates()
        self.agents = list(self.possible_agents)
        self._ended = False
        return self._observations(), self._infos(team_info, None)

    def step(self, actions: dict):
        if self._ended:
            raise RuntimeError("the episode has ended (or never started): call reset()")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise InvalidActionError(f"actions must hold one pixel for each of {self.agents}; "
                                     f"missing {missing}, unknown {extra}")
        joint = [int(np.asarray(actions[a]).reshape(())) for a in self.possible_agents]
        s, invalid = self.config.obs_size, self.config.invalid_action
        _, reward, terminated, truncated, team_info = self._team.step_goals(
            lambda: local_goals(joint, self._local, s, invalid))
        self._local = self._local_candidates()
        agents = self.agents
        observations = self._observations()
        rewards = {a: reward for a in agents}
        terminations = {a: bool(terminated) for a in agents}
        truncations = {a: bool(truncated) for a in agents}
        infos = self._infos(team_info, team_info["executed_action"])
        if terminated or truncated:
            self.agents = []
            self._ended = True
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """(4 + n, S, S) uint8: the team view (`TeamExploreEnv`'s observation "map"), built from the merged map."""
        return self._team.observation()["map"].copy()

    def render(self):
        return self._team.render()

    def metrics(self) -> dict:
        return self._team.metrics()

    def close(self) -> None:
        self._team.close()

    # ------------------------------------------------------------------------------------------ parts
    def _local_candidates(self) -> list[LocalCandidates]:
        return [local_candidates(self.exp, i, self.config.obs_size) for i in range(self.config.robots)]

    def _observations(self) -> dict[str, dict]:
        return {agent: {"map": c.obs.layers.copy(), "scale": np.array([c.obs.scale_m_per_px], dtype=np.float32)}
                for agent, c in zip(self.possible_agents, self._local)}

    def _infos(self, team_info: dict, executed: np.ndarray | None) -> dict[str, dict]:
        """Per agent: its mask, executed pixel and frontier count; the shared reward terms; monitoring values of
        the episode (coverage, time, end reason, map) that are not the robot's knowledge and not for its policy."""
        shared = {k: team_info[k] for k in ("coverage", "sim_time_s", "termination_reason", "map")}
        return {agent: {"action_mask": handed_out_mask(c.mask), "reward_terms": dict(team_info["reward_terms"]),
                        "executed_action": None if executed is None else int(executed[i]),
                        "frontiers": len(c.frontier_xy), **shared}
                for i, (agent, c) in enumerate(zip(self.possible_agents, self._local))}
