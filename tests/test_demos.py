"""Demonstrations and imitation: a classic planner's episodes seed MR-SAC, and training resumes through them."""

import csv

import numpy as np
import pytest
import torch

from mjexplore.envs import TeamExploreEnv
from mjexplore.policies.registry import make_selector
from mjexplore.learning.demos import demo_episode
from mjexplore.policies.expert import expert_action
from mjexplore.learning.replay import EpisodeBuffer
from mjexplore.learning.sac import MrSac, build_networks
from mjexplore.learning.train_sac import train
from test_train_sac import tiny

DEMO = dict(demo_planner="minpos", demo_episodes=2, bc_updates=6, bc_weight=0.5,
            env={"explore": {"kinematic": {"scan_mode": "distance", "scan_distance_m": 0.25}}})


def test_an_expert_that_simulates_the_mission_is_refused_in_the_team_env():
    from mjexplore.errors import MjexploreError

    cfg = tiny()
    env = TeamExploreEnv(cfg.episode_env())
    env.reset(seed=1, options={"map": "tiny/four_rooms"})
    with pytest.raises(MjexploreError, match="labels DAgger"):
        expert_action(env, make_selector("rollout:2,30"))


def test_expert_actions_are_allowed_and_follow_the_planner():
    cfg = tiny()
    env = TeamExploreEnv(cfg.episode_env())
    env.reset(seed=1, options={"map": "tiny/four_rooms"})
    selector = make_selector("nearest")
    selector.reset(cfg.robots, np.random.default_rng(0))
    for _ in range(4):
        action = expert_action(env, selector)
        mask = env.action_mask()
        assert all(mask[i, a] for i, a in enumerate(action))
        _, _, terminated, truncated, info = env.step(action)
        assert np.array_equal(info["executed_action"], action)  # distinct allowed pixels: executed as given
        if terminated or truncated:
            break


def test_demo_episode_explores_the_map():
    ep, shape, metrics = demo_episode("minpos", tiny(env={"max_decisions": 40}).episode_env(), "tiny/four_rooms", seed=2)
    assert metrics["completed"] and metrics["coverage"] >= 0.99
    assert len(ep.obs) == len(ep) + 1 and len(ep.scanned) == len(ep) + 1 and len(shape) == 2
    assert sum(ep.done) == 1 and ep.done[-1]  # one terminal step, the last
    # A privileged demonstrator gets the truth in the team env too (the env's mission binds no selector).
    _, _, oracle = demo_episode("oracle:1,2,2", tiny(env={"max_decisions": 40}).episode_env(), "tiny/four_rooms", seed=2)
    assert oracle["completed"]


def test_behaviour_cloning_fits_the_demonstrations():
    cfg = tiny(lr_actor=3e-3)
    sac = MrSac(cfg, *build_networks(cfg))
    ep, shape, _ = demo_episode("minpos", cfg.episode_env(), "tiny/four_rooms", seed=2)
    buf = EpisodeBuffer(4, (4 + cfg.robots, 100, 100), cfg.robots)
    buf.add(ep, shape)
    batch = buf.sample(4, 2, np.random.default_rng(0))
    sac.actor.eval()
    with torch.no_grad():
        before = float(sac.bc_loss(batch))
    for _ in range(40):
        sac.bc_update(batch)
    sac.actor.eval()
    with torch.no_grad():
        after = float(sac.bc_loss(batch))
    assert np.isfinite(before) and after < 0.8 * before


def test_training_with_demonstrations_resumes_identically(tmp_path, monkeypatch):
    straight, split = tmp_path / "straight", tmp_path / "split"
    train(tiny(**DEMO), straight, progress=False)
    rows = list(csv.DictReader((straight / "bc_log.csv").read_text().splitlines()))
    assert rows and int(rows[-1]["bc_updates"]) == 6
    assert (straight / "best.pt").exists() and (straight / "demos.npz").exists()
    first_eval = (straight / "eval_log.csv").read_text().splitlines()[1]
    assert first_eval.startswith("0,0,0,")  # the imitated actor is evaluated before any MR-SAC update

    calls = {"n": 0}
    original = MrSac.bc_update

    def crash_on_fourth(self, batch):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return original(self, batch)

    monkeypatch.setattr(MrSac, "bc_update", crash_on_fourth)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(**DEMO), split, progress=False)
    monkeypatch.setattr(MrSac, "bc_update", original)
    train(tiny(**DEMO), split, resume=True, progress=False)
    a = torch.load(straight / "checkpoint.pt", weights_only=True)["sac"]["actor"]
    b = torch.load(split / "checkpoint.pt", weights_only=True)["sac"]["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    for name in ("train_log.csv", "eval_log.csv", "bc_log.csv"):
        assert (straight / name).read_text() == (split / name).read_text()


def test_a_crash_in_the_evaluation_after_imitation_resumes_cleanly(tmp_path, monkeypatch):
    import mjexplore.learning.train_sac as ts

    straight, split = tmp_path / "straight", tmp_path / "split"
    cfg = tiny(**(DEMO | dict(bc_updates=2, checkpoint_every=1)))  # the last imitation update checkpoints
    train(cfg, straight, progress=False)
    original = ts.run_episode
    calls = {"n": 0}

    def crash_in_first_evaluation(actor, env_cfg, map_spec, seed, deterministic=False):
        if deterministic:
            calls["n"] += 1
            if calls["n"] == 1:
                raise KeyboardInterrupt
        return original(actor, env_cfg, map_spec, seed, deterministic)

    monkeypatch.setattr(ts, "run_episode", crash_in_first_evaluation)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, split, progress=False)
    monkeypatch.setattr(ts, "run_episode", original)
    train(cfg, split, resume=True, progress=False)
    for name in ("eval_log.csv", "bc_log.csv", "train_log.csv"):
        assert (straight / name).read_text() == (split / name).read_text(), name
    assert (split / "best.pt").exists()


def test_the_expert_sees_the_views_its_own_selector_needs():
    """The team env's own selector is a stand-in that needs no information gains; an information-gain expert
    acting through the env must get them (without them it timed out on rooms:1999)."""
    from mjexplore.envs import EnvConfig, TeamExploreEnv
    from mjexplore.policies.registry import make_selector

    env = TeamExploreEnv(EnvConfig(maps=("tiny/four_rooms",), robots=2, backend="event"))
    env.reset(seed=0)
    infogain = make_selector("infogain")
    assert infogain.uses_info_gain and not env.exp.selector.uses_info_gain
    gains = [f.info_gain_m2 for f in env.exp.view(0, selector=infogain).frontiers]
    assert gains and max(gains) > 0
    assert all(np.isnan(f.info_gain_m2) for f in env.exp.view(0).frontiers)  # not computed
