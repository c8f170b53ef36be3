"""Encoder normalisation of the MR-SAC networks: batch norm as shipped, layer norm or none for the critics."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from mjexplore.learning.config import ConfigKeyError, SacConfig
from mjexplore.learning.replay import Batch
from mjexplore.learning.sac import MrSac, build_networks
from mjexplore.policies.networks import ActorConfig, Critic, CriticConfig

SMALL = dict(encoder_channels=(4, 4, 4), feature_dim=16, lstm_hidden=16)


def _inputs(n=2, b=2, t=3):
    g = torch.Generator().manual_seed(0)
    obs = (torch.rand(b, t, 4 + n, 100, 100, generator=g) > 0.5).float()
    dists = torch.softmax(torch.randn(b, t, n, 100 * 100, generator=g), dim=-1)
    return obs, torch.ones(b, t, 1), dists


def _batch(n=2, b=2, t=2):
    g = torch.Generator().manual_seed(0)
    obs = (torch.rand(b, t + 1, 4 + n, 100, 100, generator=g) > 0.5).float()
    mask = torch.zeros(b, t + 1, n, 10000, dtype=torch.bool)
    mask[..., :50] = True
    return Batch(obs, torch.ones(b, t + 1, 1), mask, torch.zeros(b, t, n, dtype=torch.int64),
                 torch.randn(b, t, generator=g), torch.zeros(b, t), torch.ones(b, t))


@pytest.mark.parametrize("norm", ["layer", "none"])
def test_a_critic_without_batch_norm_gives_the_same_values_in_training_and_in_eval_mode(norm):
    torch.manual_seed(0)
    critic = Critic(CriticConfig(n_robots=2, norm=norm, **SMALL))
    kinds = {type(m) for m in critic.modules()}
    assert nn.BatchNorm2d not in kinds and (nn.GroupNorm in kinds) == (norm == "layer")
    obs, scale, dists = _inputs()
    q_train, _ = critic.train()(obs, scale, dists)
    q_eval, _ = critic.eval()(obs, scale, dists)
    torch.testing.assert_close(q_train, q_eval)
    batch = Critic(CriticConfig(n_robots=2, norm="batch", **SMALL))
    q1, _ = batch.train()(obs, scale, dists)
    q2, _ = batch.eval()(obs, scale, dists)
    assert not torch.allclose(q1, q2)  # the bias the issue names: online on batch statistics, targets on running


def test_updates_run_with_every_norm_and_old_configs_read_as_batch_norm():
    for norm in ("batch", "layer", "none"):
        cfg = SacConfig(robots=2, norm=norm, head_tconv_channels=(4, 4, 4), head_conv_channels=(4,), **SMALL)
        sac = MrSac(cfg, *build_networks(cfg))
        stats = sac.update(_batch())
        assert torch.isfinite(torch.tensor([stats.critic_loss, stats.actor_loss])).all()
    assert ActorConfig.from_dict({"n_robots": 3}).norm == "batch"  # checkpoints stored before the option
    assert CriticConfig.from_dict({"n_robots": 3}).norm == "batch"
    with pytest.raises(ValueError, match="norm must be one of"):
        CriticConfig(n_robots=2, norm="group")
    with pytest.raises(Exception, match="norm"):
        SacConfig(norm="instance")


def _expectation_gap(head: str, shared_head: bool = False) -> float:
    """|E_{a ~ p}[Q(s, one-hot a)] - Q(s, p)| for two robots on an 8 x 8 map, the expectation enumerated."""
    torch.manual_seed(0)
    cfg = CriticConfig(n_robots=2, map_size=8, encoder_channels=(4, 4), feature_dim=8, lstm_hidden=8, head=head,
                       head_tconv_channels=(4, 4), head_conv_channels=(), norm="layer", shared_head=shared_head)
    critic = Critic(cfg).eval()
    obs = (torch.rand(1, 1, 6, 8, 8) > 0.5).float()
    p = torch.softmax(3 * torch.randn(1, 1, 2, 64), dim=-1)
    a0, a1 = torch.meshgrid(torch.arange(64), torch.arange(64), indexing="ij")
    joint = torch.stack([a0.flatten(), a1.flatten()], dim=-1)  # (4096, 2)
    one_hot = torch.nn.functional.one_hot(joint, 64).float()[:, None]  # (4096, 1, 2, 64)
    with torch.no_grad():
        q_each, _ = critic(obs.expand(4096, -1, -1, -1, -1), torch.ones(4096, 1, 1), one_hot)
        weight = p[0, 0, 0][joint[:, 0]] * p[0, 0, 1][joint[:, 1]]
        expected = (weight * q_each[:, 0]).sum()
        q_dist, _ = critic(obs, torch.ones(1, 1, 1), p)
    return float((expected - q_dist[0, 0]).abs())


def test_a_pixel_critic_gives_the_exact_expectation_of_q_under_the_policy_the_scalar_one_does_not():
    assert _expectation_gap("pixel") < 1e-5
    assert _expectation_gap("pixel", shared_head=True) < 1e-5
    assert _expectation_gap("scalar") > 1e-4


def test_a_shared_q_map_head_gives_each_robot_its_own_map_with_a_third_of_the_head_weights():
    kw = dict(n_robots=3, encoder_channels=(4, 4, 4), feature_dim=16, lstm_hidden=16, head="pixel", norm="layer",
              head_tconv_channels=(4, 4, 4), head_conv_channels=())
    torch.manual_seed(0)
    shared, own = Critic(CriticConfig(shared_head=True, **kw)), Critic(CriticConfig(**kw))
    assert len(shared.heads) == 1 and len(own.heads) == 3
    head_weights = [sum(p.numel() for p in c.heads.parameters()) for c in (shared, own)]
    assert head_weights[0] < 0.4 * head_weights[1]
    obs, scale, _ = _inputs(n=3)
    maps, _ = shared.q_maps(obs, scale)
    assert maps.shape == (2, 3, 3, 10000)
    # Robot i's map is output channel i of the one head: a change of that channel's weights moves map i alone.
    with torch.no_grad():
        shared.heads[0].up.convs[-1].bias[1] += 1.0
        moved, _ = shared.q_maps(obs, scale)
    delta = (moved - maps).abs().amax(dim=(0, 1, 3))
    torch.testing.assert_close(delta, torch.tensor([0.0, 1.0, 0.0]), rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="shared_head needs head 'pixel'"):
        CriticConfig(n_robots=2, shared_head=True)
    with pytest.raises(ConfigKeyError, match="critic_shared_head"):
        SacConfig(critic_shared_head=True)


@pytest.mark.parametrize("shared_head", [False, True])
def test_updates_run_with_a_pixel_critic(shared_head):
    cfg = SacConfig(robots=2, critic_head="pixel", norm="layer", head_tconv_channels=(4, 4, 4), head_conv_channels=(),
                    critic_shared_head=shared_head, **SMALL)
    sac = MrSac(cfg, *build_networks(cfg))
    before = [p.detach().clone() for p in sac.critics.parameters()]
    stats = sac.update(_batch())
    assert torch.isfinite(torch.tensor([stats.critic_loss, stats.actor_loss, stats.q_mean])).all()
    assert any(not torch.equal(a, b) for a, b in zip(before, sac.critics.parameters()))
    state = sac.state_dict()
    again = MrSac(cfg, *build_networks(cfg))
    again.load_state_dict(state)
    with pytest.raises(ValueError, match="head must be one of"):
        CriticConfig(n_robots=2, head="map")


def test_stored_actor_states_start_training_windows_where_the_actor_acted(tmp_path):
    from mjexplore.envs import EnvConfig
    from mjexplore.learning.replay import EpisodeBuffer
    from mjexplore.learning.rollout import run_episode
    from mjexplore.policies.networks import Actor

    torch.manual_seed(0)
    acfg = ActorConfig(n_robots=2, encoder_channels=(4, 4, 4), feature_dim=16, lstm_hidden=16,
                       head_tconv_channels=(4, 4, 4), head_conv_channels=(), norm="layer")
    actor = Actor(acfg)
    env = EnvConfig(maps=("tiny/four_rooms",), robots=2, backend="event", max_decisions=6, invalid_action="raise")
    episode, shape, _ = run_episode(actor, env, "tiny/four_rooms", seed=3)
    assert len(episode.hidden) == len(episode) >= 3 and not episode.hidden[0].any() and episode.hidden[2].any()
    buf = EpisodeBuffer(4, (6, 100, 100), 2)
    buf.add(episode, shape)
    buf.save(tmp_path / "replay.npz")
    again = EpisodeBuffer.load(tmp_path / "replay.npz")
    np.testing.assert_array_equal(again.episodes[0].hidden[2], episode.hidden[2])
    # The actor run over the first k + 1 observations from zeros and over the k-th alone from its stored state
    # give the same policy at step k.
    k = 2
    obs = torch.from_numpy(np.stack([buf.unpack_obs(o) for o in episode.obs[:k + 1]])).float()[None]
    scale = torch.tensor(episode.scale[:k + 1]).float()[None, :, None]
    mask = torch.from_numpy(np.stack([buf.unpack_mask(m) for m in episode.mask[:k + 1]]))[None]
    actor.eval()
    with torch.no_grad():
        full, _, _, _ = actor(obs, scale, mask)
        h = torch.from_numpy(episode.hidden[k])
        alone, _, _, _ = actor(obs[:, k:], scale[:, k:], mask[:, k:], (h[0][:, None], h[1][:, None]))
    torch.testing.assert_close(full[:, k], alone[:, 0])
    batch = again.sample(2, 2, np.random.default_rng(0), hidden_shape=(1, 16))
    assert batch.actor_hidden.shape == (2, 2, 1, 16)
    cfg = SacConfig(robots=2, stored_hidden=True, norm="layer", critic_head="pixel", head_tconv_channels=(4, 4, 4),
                    head_conv_channels=(), **SMALL)
    sac = MrSac(cfg, *build_networks(cfg))
    stats = sac.update(batch)
    assert np.isfinite(stats.critic_loss) and np.isfinite(stats.actor_loss)
