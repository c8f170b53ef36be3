"""DME-DRL: MADDPG's losses on a toy problem, cut-short moves in the runner, and a smoke run that trains, resumes
exactly and explores."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mjexplore.decision.sectors import SECTOR_FEATURES
from mjexplore.errors import MjexploreError
from mjexplore.learning.maddpg import (DmeDrlTrainConfig, Learner, SectorReplay, gumbel_softmax_hard, read_config,
                                       train, update)
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.runner import Exploration, ExploreConfig
from mjexplore.policies.dmedrl import ACTOR_CHANNELS, FRAME_CHANNELS, DmeDrlConfig, load_actor
from mjexplore.policies.registry import make_selector
from mjexplore.world.builder import build_world

SMOKE = Path("mjexplore/learning/configs/dmedrl_smoke.yaml")


def test_gumbel_samples_are_one_hot_on_allowed_sectors_and_reproducible():
    logits = torch.tensor([[0.0, 2.0, -1e9, 1.0]]).repeat(500, 1)
    a = gumbel_softmax_hard(logits, 1.0, torch.Generator().manual_seed(0))
    b = gumbel_softmax_hard(logits, 1.0, torch.Generator().manual_seed(0))
    assert torch.equal(a, b) and torch.all(a.sum(dim=1) == 1) and a[:, 2].sum() == 0
    counts = a.sum(dim=0)
    assert counts[1] > counts[3] > counts[0]  # softmax order: 2 > 1 > 0


def test_the_replay_ring_never_mixes_in_newer_frames_and_never_samples_a_truncated_end():
    """A 14-decision episode in a ring of 10: each sampled entry's history is its own episode's earlier frames,
    oldest first, never frames written after it; the time-limit step is kept as history but never sampled."""
    config = DmeDrlConfig(n_robots=1, obs_size=4, channels=(1,), hidden=4, history=4)
    replay = SectorReplay(10, 1, config)
    obs, frame = np.zeros((1, ACTOR_CHANNELS, 4, 4), np.uint8), np.zeros((FRAME_CHANNELS, 4, 4), np.uint8)
    for step in range(14):
        replay.add(obs, np.ones(1, np.float32), np.zeros((1, 8, SECTOR_FEATURES), np.float32), np.ones((1, 8), bool),
                   np.zeros(1, np.int64), frame, float(step + 1), 0.0, step == 13, step, truncated=step == 13)
    batch = replay.sample(200, 4, np.random.default_rng(0))
    steps = batch["frame_scales"][..., 0].numpy()  # the frame scale holds step + 1
    assert (np.diff(steps, axis=1) >= 0).all() and (steps[:, -1] <= 13).all()
    assert (steps[:, 0] >= 5).all()  # frames 1-4 left the ring
    assert not (steps[:, -1] == 14).any() and (batch["done"] == 0).all()  # the truncated end is never sampled
    nxt = batch["next_frame_scales"][..., 0].numpy()
    assert (nxt[:, -1] == steps[:, -1] + 1).all()  # next is the following decision of the same episode


def test_maddpg_gives_each_robot_the_sector_it_is_paid_for_in_a_one_step_game(one_torch_thread):
    """Every decision is terminal; robot 0 earns 1 for sector 5 and robot 1 for sector 2, whatever the other does.
    Each robot's Q learns its own payoff, and the shared actor, told the robots apart by their sector features,
    moves each robot's mass to its own sector."""
    net = dict(obs_size=8, channels=(4,), hidden=16, history=2)
    config = DmeDrlTrainConfig(maps=("tiny/four_rooms",), robots=2, network=net, batch_size=32, lr_actor=3e-3,
                               lr_critic=3e-3, tau=0.1, seed=1)
    learner = Learner.fresh(config)
    replay = SectorReplay(256, 2, config.network)
    rng = np.random.default_rng(0)
    obs = np.zeros((2, ACTOR_CHANNELS, 8, 8), np.uint8)
    frame = np.zeros((FRAME_CHANNELS, 8, 8), np.uint8)
    mask = np.ones((2, 8), bool)
    feat = np.zeros((2, 8, SECTOR_FEATURES), np.float32)
    feat[1, :, 3] = 1.0  # robot 1 looks different to the actor
    for _ in range(256):
        action = rng.integers(0, 8, size=2)
        reward = np.array([action[0] == 5, action[1] == 2], np.float32)
        replay.add(obs, np.ones(2, np.float32), feat, mask, action, frame, 1.0, reward, True, 0)
    gen = torch.Generator().manual_seed(0)
    first = [update(learner, replay.sample(32, 2, rng), config, gen) for _ in range(5)]
    for _ in range(400):
        last = update(learner, replay.sample(32, 2, rng), config, gen)
    assert last[0] < np.mean([c for c, _ in first])  # the critic fits the payoffs
    with torch.no_grad():
        logits = learner.actor(torch.zeros(2, ACTOR_CHANNELS, 8, 8), torch.ones(2, 1), torch.from_numpy(feat),
                               torch.ones(2, 8, dtype=bool))
        frames, scales, feats = torch.zeros(1, 2, FRAME_CHANNELS, 8, 8), torch.ones(1, 2, 1), torch.from_numpy(feat)[None]
        q0 = [float(learner.critic(frames, scales, feats, F.one_hot(torch.tensor([[k, 0]]), 8).float())[0, 0])
              for k in range(8)]
        q1 = [float(learner.critic(frames, scales, feats, F.one_hot(torch.tensor([[0, k]]), 8).float())[0, 1])
              for k in range(8)]
    assert int(np.argmax(q0)) == 5 and q0[5] > 0.5 > max(q0[:5] + q0[6:])
    assert int(np.argmax(q1)) == 2 and q1[2] > 0.5 > max(q1[:2] + q1[3:])
    assert logits.argmax(dim=1).tolist() == [5, 2]


def test_the_entropy_term_keeps_the_actor_spread_where_no_sector_pays_more(one_torch_thread):
    """All sectors pay the same: with ``entropy_weight`` the shared actor stays near uniform over its sectors."""
    net = dict(obs_size=8, channels=(4,), hidden=16, history=2)
    replay = SectorReplay(64, 2, DmeDrlConfig(n_robots=2, **net))
    rng = np.random.default_rng(0)
    obs, frame = np.zeros((2, ACTOR_CHANNELS, 8, 8), np.uint8), np.zeros((FRAME_CHANNELS, 8, 8), np.uint8)
    feat = rng.random((2, 8, SECTOR_FEATURES)).astype(np.float32)
    for _ in range(64):
        replay.add(obs, np.ones(2, np.float32), feat, np.ones((2, 8), bool), rng.integers(0, 8, size=2), frame, 1.0,
                   1.0, True, 0)

    def entropy_after(weight):
        config = DmeDrlTrainConfig(maps=("tiny/four_rooms",), robots=2, network=net, lr_actor=1e-2,
                                   entropy_weight=weight, seed=1)
        learner, gen = Learner.fresh(config), torch.Generator().manual_seed(0)
        for _ in range(150):
            update(learner, replay.sample(32, 2, rng), config, gen)
        with torch.no_grad():
            p = torch.softmax(learner.actor(torch.zeros(1, ACTOR_CHANNELS, 8, 8), torch.ones(1, 1),
                                            torch.from_numpy(feat[:1]), torch.ones(1, 8, dtype=bool)), -1)
        return float(-(p * p.log()).sum())

    assert entropy_after(1.0) > 0.95 * np.log(8)


def test_a_selector_that_cuts_moves_short_redecides_when_it_revealed_enough():
    world = build_world(resolve_map("room-32-32-4"), 2, seed=0)

    def triggers_of(limit):
        selector = make_selector("nearest")
        selector.redecide_after_new_m2 = limit
        exp = Exploration(world, selector, ExploreConfig(backend="event", time_limit_s=120.0), seed=0)
        seen = []
        while not exp.done and len(seen) < 15:
            exp.decide()
            seen += exp.run_until_decision().triggers
        return seen

    assert not any("revealed" in t for t in triggers_of(np.inf))
    assert any(t.endswith(":revealed") for t in triggers_of(5.0))


def test_training_config_checks_and_the_team_size_set_by_the_run(tmp_path):
    config = read_config(SMOKE)
    assert config.network.n_robots == config.robots == 2
    assert DmeDrlTrainConfig(robots=4).network.n_robots == 4
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: 2\nnetwork: {channels: []}\n")
    with pytest.raises(MjexploreError, match=r"bad.yaml:2: .*network"):
        read_config(bad)
    with pytest.raises(MjexploreError, match="no shipped dmedrl checkpoint for 7 robots"):
        make_selector("dmedrl").reset(7, np.random.default_rng(0))


def test_a_smoke_run_trains_resumes_exactly_and_explores(tmp_path, capsys, one_torch_thread):
    from mjexplore.app.cli import main

    config = read_config(SMOKE)
    whole = train(config, tmp_path / "whole")
    assert whole.episodes == 3 and whole.updates > 0 and (tmp_path / "whole" / "best.pt").exists()
    train(config, tmp_path / "split", max_episodes_here=1)
    with pytest.raises(MjexploreError, match="config differs .*batch_size"):
        train(DmeDrlTrainConfig(**{**config.__dict__, "batch_size": 8}), tmp_path / "split", resume=True)
    assert main(["train", "dmedrl", "--config", str(SMOKE), "--out", str(tmp_path / "split"), "--resume"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["episodes"] == 3 and out["updates"] == whole.updates
    a, b = (torch.load(tmp_path / d / "checkpoint.pt", weights_only=True) for d in ("whole", "split"))
    assert all(torch.equal(a["learner"]["critic"][k], b["learner"]["critic"][k]) for k in a["learner"]["critic"])
    rows = [[r.split(",")[:10] for r in (tmp_path / d / "dmedrl_log.csv").read_text().splitlines()]
            for d in ("whole", "split")]
    assert rows[0] == rows[1] and len(rows[0]) == 4
    with pytest.raises(MjexploreError, match="holds a run"):
        train(config, tmp_path / "whole")
    actor = load_actor(tmp_path / "whole" / "best.pt", n_robots=2)
    assert isinstance(actor.config, DmeDrlConfig) and actor.config.redecide_after_new_m2 == 10.0
    assert main(["explore", "tiny/four_rooms", "--robots", "2", "--planner", "dmedrl", "--checkpoint",
                 str(tmp_path / "whole" / "best.pt"), "--explore-backend", "event", "--out", str(tmp_path / "ex")]) == 0
    metrics = json.loads((tmp_path / "ex" / "metrics.json").read_text())
    assert metrics["decisions"] > 0 and metrics["termination_reason"] in ("coverage", "time_limit", "no_frontiers",
                                                                          "frontiers_given_up")
    from mjexplore.learning.ship import ship_dmedrl

    (card,) = ship_dmedrl([tmp_path / "whole"], tmp_path / "shipped")
    assert card["kind"] == "dmedrl" and card["episodes"] == 3 and card["updates"] == whole.updates
    assert load_actor(tmp_path / "shipped" / "dmedrl-2robots.pt", n_robots=2).config == actor.config
    assert json.loads((tmp_path / "shipped" / "dmedrl-2robots.json").read_text()) == card
    assert "dmedrl-2robots.pt — DME-DRL" in (tmp_path / "shipped" / "MODEL_CARD.md").read_text()


def test_the_planner_draws_sectors_from_its_policy_repeatably_for_a_seed(one_torch_thread):
    """As DME-DRL's evaluation, the actors sample their sectors; the mission's seed makes it repeatable."""
    from mjexplore.decision.sectors import sector_choices
    from mjexplore.policies.dmedrl import DmeDrlPlanner, SectorActor, act

    torch.manual_seed(0)
    actor = SectorActor(DmeDrlConfig(n_robots=2, obs_size=16, channels=(4,), hidden=8)).eval()
    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=0)

    def run(greedy):
        exp = Exploration(world, DmeDrlPlanner(actor=actor, greedy=greedy),
                          ExploreConfig(backend="event", time_limit_s=60.0), seed=3)
        exp.decide()
        return exp, [tuple(g.xy) if g else None for g in exp.goals]

    (exp, first), (_, again) = run(False), run(False)
    assert first == again
    view = exp.view(0)
    greedy_sector, choices = act(actor, view)
    assert choices.mask.any() and choices.mask[greedy_sector]
    draws = {act(actor, view, np.random.default_rng(k))[0] for k in range(40)}
    assert draws <= set(np.flatnonzero(sector_choices(view).mask)) and len(draws) > 1


def test_each_robots_share_of_the_new_free_area_sums_to_the_teams():
    world = build_world(resolve_map("room-32-32-4"), 3, seed=0)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(backend="event", time_limit_s=120.0), seed=0)
    for _ in range(6):
        exp.decide()
        report = exp.run_until_decision()
        share = report.new_free_m2_by_robot
        assert share.shape == (3,) and (share >= 0).all()
        assert share.sum() == pytest.approx(report.new_free_m2, abs=1e-9)
        if exp.done:
            break
