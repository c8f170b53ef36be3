"""Encoder normalisation of the MR-SAC networks: batch norm as shipped, layer norm or none for the critics."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from mjexplore.learning.config import SacConfig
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
