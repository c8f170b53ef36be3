"""`DmTeamExploreEnv`: the team env (`TeamExploreEnv`) behind DeepMind's `dm_env.Environment` interface.

For users of DeepMind's stack (Acme, dm_control-style agents): the same episodes, rewards and actions as the
Gymnasium env, in dm_env's terms:

- ``reset()`` returns a FIRST `dm_env.TimeStep`; ``step(action)`` a MID one, or LAST at the episode's end, with
  ``discount`` 0 when the mission terminated (coverage reached, no frontier left) and 1 when it was cut off
  (time or decision limit, every frontier given up), dm_env's convention for truncation. ``step`` on a fresh
  env, or after LAST, starts a new episode (and returns its FIRST step), as dm_env asks.
- Observation: a dict of the Gymnasium observation (``"map"`` (4 + n, S, S) uint8 0/1, ``"scale"`` (1,)
  float32 metres per pixel) plus ``"action_mask"``, (n, S*S) int8, 1 where robot i may choose the pixel
  (``info["action_mask"]`` of the Gymnasium env), described by `observation_spec`.
- Action: (n,) int64 flat pixels (row * S + col), one per robot, a `specs.BoundedArray` in [0, S*S).
  Off-mask actions follow ``EnvConfig.invalid_action`` (snapped to the nearest allowed pixel by default).
- Seeding: dm_env's ``reset()`` takes no seed, so the seed is given once, to the constructor; the first
  reset uses it and later episodes continue the env's own generator, so a seed fixes the whole sequence.
- ``info`` holds the Gymnasium info of the latest step (reward terms, executed action, coverage, ...).
"""

from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs

from mjexplore.envs.team import MAX_SCALE_M_PER_PX, EnvConfig, TeamExploreEnv


class DmTeamExploreEnv(dm_env.Environment):
    """The team as one agent, as a `dm_env.Environment`; see the module docstring."""

    def __init__(self, config: EnvConfig | None = None, seed: int | None = None, **overrides):
        self._env = TeamExploreEnv(config, **overrides)
        self._seed = seed
        self._seeded = False
        self._reset_next_step = True
        self.info: dict = {}
        """The Gymnasium info of the latest reset or step."""

    @property
    def config(self) -> EnvConfig:
        return self._env.config

    @property
    def gym_env(self) -> TeamExploreEnv:
        """The wrapped Gymnasium env (for metrics, rendering and the running exploration)."""
        return self._env

    # ------------------------------------------------------------------------------------------- api
    def reset(self) -> dm_env.TimeStep:
        seed = None if self._seeded else self._seed
        self._seeded = True
        obs, self.info = self._env.reset(seed=seed)
        self._reset_next_step = False
        return dm_env.restart(self._observation(obs))

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next_step:
            return self.reset()
        obs, reward, terminated, truncated, self.info = self._env.step(np.asarray(action, dtype=np.int64))
        observation = self._observation(obs)
        if terminated:
            self._reset_next_step = True
            return dm_env.termination(reward, observation)
        if truncated:
            self._reset_next_step = True
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def observation_spec(self) -> dict[str, specs.BoundedArray]:
        n, s = self.config.robots, self.config.obs_size
        return {  # the Gymnasium observation space's boxes, and the mask
            "map": specs.BoundedArray(self._env.observation_space["map"].shape, np.uint8, 0, 1, name="map"),
            "scale": specs.BoundedArray((1,), np.float32, 0.0, MAX_SCALE_M_PER_PX, name="scale"),
            "action_mask": specs.BoundedArray((n, s * s), np.int8, 0, 1, name="action_mask"),
        }

    def action_spec(self) -> specs.BoundedArray:
        n, s = self.config.robots, self.config.obs_size
        return specs.BoundedArray((n,), np.int64, 0, s * s - 1, name="action")

    def metrics(self) -> dict:
        return self._env.metrics()

    def close(self) -> None:
        self._env.close()

    def _observation(self, obs: dict) -> dict[str, np.ndarray]:
        return {"map": obs["map"], "scale": obs["scale"], "action_mask": self.info["action_mask"]}
