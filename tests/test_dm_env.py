"""The dm_env view: dm_env's own contract tests, step types and discounts at the end, seeded episodes."""

import unittest

import dm_env
import numpy as np
from dm_env import test_utils

from mjexplore.envs import DmTeamExploreEnv, EnvConfig

TINY = dict(maps=("tiny/four_rooms",), robots=2, backend="kinematic")


def masked_action(timestep: dm_env.TimeStep, k: int = 0) -> np.ndarray:
    """Each robot's k-th allowed pixel (cycling), read from the observation's mask."""
    mask = timestep.observation["action_mask"]
    return np.array([np.flatnonzero(row)[k % np.count_nonzero(row)] for row in mask], dtype=np.int64)


class TestDmEnvironmentContract(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's interface checks; the action sequence crosses episode ends (LAST, then FIRST)."""

    def make_object_under_test(self):
        return DmTeamExploreEnv(EnvConfig(**TINY, max_decisions=2), seed=0)

    def make_action_sequence(self):
        for _ in range(5):  # spec-generated actions (pixel 0, off the mask): snapped by the default config
            yield self.make_action()


def test_specs_describe_the_team_env():
    env = DmTeamExploreEnv(EnvConfig(**TINY), seed=0)
    obs_spec, action_spec = env.observation_spec(), env.action_spec()
    assert obs_spec["map"].shape == (6, 100, 100) and obs_spec["map"].dtype == np.uint8
    assert obs_spec["action_mask"].shape == (2, 100 * 100) and obs_spec["action_mask"].dtype == np.int8
    assert action_spec.shape == (2,) and action_spec.minimum == 0 and action_spec.maximum == 100 * 100 - 1
    timestep = env.reset()
    for key, spec in obs_spec.items():
        spec.validate(timestep.observation[key])
    assert np.array_equal(timestep.observation["action_mask"], env.gym_env.action_mask())


def test_a_short_episode_ends_in_last_with_discount_zero_and_then_restarts():
    env = DmTeamExploreEnv(EnvConfig(**TINY), seed=1)
    timestep = env.reset()
    types = [timestep.step_type]
    while not timestep.last():
        timestep = env.step(masked_action(timestep, k=len(types)))
        types.append(timestep.step_type)
        assert timestep.reward == sum(env.info["reward_terms"].values())
        assert timestep.observation["action_mask"].dtype == np.int8
    assert types[0] == dm_env.StepType.FIRST and types[-1] == dm_env.StepType.LAST
    assert set(types[1:-1]) <= {dm_env.StepType.MID} and len(types) > 2
    assert env.info["termination_reason"] in ("coverage", "no_frontiers") and timestep.discount == 0.0
    assert env.metrics()["decisions"] == len(types) - 1
    assert env.step(masked_action(timestep)).first()  # the step after LAST starts a new episode


def test_a_decision_limit_ends_in_last_with_discount_one():
    env = DmTeamExploreEnv(EnvConfig(**TINY, max_decisions=1), seed=1)
    mid = env.step(np.zeros(2, dtype=np.int64))  # a fresh env's first step is a reset
    assert mid.first()
    end = env.step(masked_action(mid))
    assert end.last() and end.discount == 1.0 and env.info["termination_reason"] not in ("coverage", "no_frontiers")


def test_a_mission_that_ends_in_reset_ends_in_last_at_the_first_step():
    env = DmTeamExploreEnv(EnvConfig(**{**TINY, "maps": ("tiny/two_rooms",)}), seed=2)  # covered by the first scans
    first = env.reset()
    assert first.first() and env.gym_env.exp.done
    end = env.step(masked_action(first))
    assert end.last() and end.discount == 0.0 and end.reward == 0.0
    assert env.step(masked_action(end)).first()


def test_a_seed_fixes_every_episode():
    def episodes(seed):
        env = DmTeamExploreEnv(EnvConfig(**{**TINY, "maps": ("tiny/four_rooms", "tiny/two_rooms")}, max_decisions=1),
                               seed=seed)
        out = []
        for _ in range(2):
            first = env.reset()
            last = env.step(masked_action(first))
            out.append((first.observation["map"], last.observation["map"], last.reward, env.info["map"]))
        return out

    a, b = episodes(5), episodes(5)
    assert [x[3] for x in a] == ["tiny/four_rooms", "tiny/two_rooms"]
    for x, y in zip(a, b):
        assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) and x[2:] == y[2:]
