"""The team env's two rewards: the paper's, and "completion", whose return is minus the completion time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mjexplore.envs import TEAM_EXPLORE, EnvConfig, TeamExploreEnv
from mjexplore.policies.expert import expert_action
from mjexplore.policies.registry import make_selector


def _episode(reward: str, seed: int = 1):
    env = TeamExploreEnv(EnvConfig(maps=("tiny/four_rooms",), robots=2, backend="event", reward=reward,
                                   explore=dataclasses.replace(TEAM_EXPLORE, time_limit_s=300.0), max_decisions=200))
    selector = make_selector("nearest")
    selector.reset(2, np.random.default_rng(seed))
    env.reset(seed=seed)
    rewards, terms, done = [], [], False
    start_cov = env.exp.coverage()
    while not done:
        _, r, terminated, truncated, info = env.step(expert_action(env, selector))
        rewards.append(r)
        terms.append(info["reward_terms"])
        done = terminated or truncated
    return env, rewards, terms, start_cov


def test_the_completion_return_is_minus_the_time_plus_the_coverage_gained():
    env, rewards, terms, start_cov = _episode("completion")
    m = env.metrics()
    assert m["completed"]
    for r, t in zip(rewards, terms):
        assert r == pytest.approx(sum(t.values())) and t["distance"] == 0.0 and t["decision"] == 0.0
        assert t["overlap"] <= 0.0 <= t["explored_m2"]
    assert sum(t["time"] for t in terms) == pytest.approx(-m["sim_time_s"])
    bonus = sum(t["explored_m2"] for t in terms)  # new free area over the reachable area, times 300 s
    assert bonus == pytest.approx(300.0 * (m["coverage"] - start_cov), abs=300.0 * 0.03)


def test_the_paper_reward_stays_the_default_and_its_terms_sum_to_the_reward():
    assert EnvConfig().reward == "paper"
    env, rewards, terms, _ = _episode("paper")
    for r, t in zip(rewards, terms):
        assert r == pytest.approx(sum(t.values())) and t["decision"] == -5.0


def test_reward_options_are_checked(tmp_path):
    from mjexplore.errors import MjexploreError
    from mjexplore.learning.config import SacConfig, load_config

    with pytest.raises(ValueError, match="EnvConfig.reward must be one of"):
        EnvConfig(reward="coverage")
    with pytest.raises(ValueError, match="explore_bonus_s"):
        EnvConfig(explore_bonus_s=-1.0)
    cfg = SacConfig(env={"reward": "completion", "explore_bonus_s": 100.0})
    assert (cfg.episode_env().reward, cfg.episode_env().explore_bonus_s) == ("completion", 100.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: 2\nenv:\n  reward: fast\n")
    with pytest.raises(MjexploreError, match=r"bad.yaml:3: .*env.reward"):
        load_config(bad)


def test_a_mission_that_stops_short_of_the_goal_is_charged_the_rest_of_the_time_limit():
    from mjexplore.mission.runner import StepReport

    env = TeamExploreEnv(EnvConfig(maps=("tiny/four_rooms",), robots=2, backend="event", reward="completion",
                                   explore=dataclasses.replace(TEAM_EXPLORE, time_limit_s=300.0)))
    env.reset(seed=0)
    exp = env.exp
    exp.finish("frontiers_given_up")  # as the env ends a mission whose robots gave up every frontier left
    if exp.termination_reason == "coverage":
        pytest.skip("the first scans met the goal")
    report = StepReport(2.0, np.zeros(2), 0.0, np.zeros((2, *exp.frame.shape), dtype=bool), ["done"])
    terms = env._reward_terms(report)
    assert terms["time"] == pytest.approx(-2.0 - (300.0 - exp.sim.time_s))


def test_new_overlap_counts_only_newly_seen_free_cells_scanned_twice():
    from mjexplore.mission.runner import Exploration, ExploreConfig
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.world.builder import build_world

    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=1)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=300.0, backend="event"), seed=1)
    exp.decide()
    report = exp.run_until_decision()
    counts = report.scanned.reshape(2, -1).sum(0)
    every_pair = float(((counts * (counts - 1)) // 2).sum()) * exp.cell_area_m2  # the paper's overlap
    assert 0.0 <= report.new_overlap_m2 <= min(every_pair, report.new_free_m2) + 1e-9
    assert report.new_free_m2 <= report.new_area_m2
    exp.apply_goals([None, None])  # standing still: the step's scans (if any) see nothing new
    report = exp.run_until_decision()
    assert report.new_free_m2 == 0.0 and report.new_overlap_m2 == 0.0
