"""MR-SAC actor / critic and Table 1 students: shapes, masking, recurrence, gradients, configs, determinism."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from mjexplore.policies.networks import (MASKED_LOGIT, Actor, ActorConfig, Critic, CriticConfig, masked_policy,
                                         sample_masked)
from mjexplore.policies.student import Student, StudentConfig

N, B, T, S = 3, 2, 4, 100
A = S * S


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def random_inputs(gen: torch.Generator, b: int = B, t: int = T, n: int = N, density: float = 0.01):
    """Binary observation (b, t, 4 + n, S, S), scale (b, t, 1), mask (b, t, n, A) with >= 1 allowed pixel per robot."""
    obs = (torch.rand(b, t, 4 + n, S, S, generator=gen) < 0.3).float()
    scale = 0.05 + torch.rand(b, t, 1, generator=gen)
    mask = torch.rand(b, t, n, A, generator=gen) < density
    forced = torch.randint(A, (b, t, n, 1), generator=gen)
    mask.scatter_(-1, forced, True)
    return obs, scale, mask


@pytest.fixture(scope="module")
def actor() -> Actor:
    torch.manual_seed(0)
    return Actor(ActorConfig(n_robots=N))


@pytest.fixture(scope="module")
def critic() -> Critic:
    torch.manual_seed(1)
    return Critic(CriticConfig(n_robots=N))


def test_actor_shapes_and_distribution(actor):
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(0))
    logits, log_probs, probs, (h, c) = actor(obs, scale, mask)
    for x in (logits, log_probs, probs):
        assert x.shape == (B, T, N, A) and x.dtype == torch.float32
    assert h.shape == c.shape == (1, B, actor.config.lstm_hidden)
    assert torch.isfinite(log_probs).all() and torch.isfinite(logits).all()
    torch.testing.assert_close(probs.sum(-1), torch.ones(B, T, N))
    assert (probs[~mask] == 0).all()
    assert (logits[~mask] == MASKED_LOGIT).all()
    assert (probs[mask] > 0).all()
    torch.testing.assert_close(log_probs.exp(), probs)


def test_single_allowed_pixel_has_probability_one(actor):
    gen = torch.Generator().manual_seed(1)
    obs, scale, _ = random_inputs(gen)
    mask = torch.zeros(B, T, N, A, dtype=torch.bool)
    pixel = torch.randint(A, (B, T, N, 1), generator=gen)
    mask.scatter_(-1, pixel, True)
    _, log_probs, probs, _ = actor(obs, scale, mask)
    assert (probs.gather(-1, pixel) == 1).all()
    assert (log_probs.gather(-1, pixel) == 0).all()
    assert (probs.sum(-1) == 1).all()
    assert (probs * log_probs).sum().item() == 0.0  # entropy term stays finite


def test_masked_policy_empty_row_is_finite():
    logits = torch.randn(2, 5)
    mask = torch.tensor([[True, False, True, False, False], [False] * 5])
    _, log_probs, probs = masked_policy(logits, mask)
    assert torch.isfinite(log_probs).all()
    assert probs[0, 1] == 0 and probs[0, 3] == 0
    with pytest.raises(ValueError, match="at least one allowed"):
        sample_masked(log_probs, mask, deterministic=False, generator=None)


def test_act_returns_only_masked_in_actions(actor):
    actor.eval()
    gen = torch.Generator().manual_seed(2)
    batch = 16
    obs, scale, _ = random_inputs(gen, b=batch, t=1)
    densities = torch.tensor([1e-4, 1e-3, 0.05, 0.5]).repeat(batch // 4)[:, None, None]
    for _ in range(3):
        mask = torch.rand(batch, N, A, generator=gen) < densities
        mask.scatter_(-1, torch.randint(A, (batch, N, 1), generator=gen), True)
        for deterministic in (False, True):
            actions, (h, _) = actor.act(obs[:, 0], scale[:, 0], mask, None, deterministic, gen)
            assert actions.shape == (batch, N) and actions.dtype == torch.int64
            assert mask.gather(-1, actions[..., None]).all()
            assert h.shape == (1, batch, actor.config.lstm_hidden)
    # A step axis of length 1 is accepted too.
    actions, _ = actor.act(obs, scale, mask[:, None], None, True, None)
    assert actions.shape == (batch, N) and mask.gather(-1, actions[..., None]).all()
    actor.train()


def test_sampler_stays_in_mask_and_follows_probabilities():
    gen = torch.Generator().manual_seed(3)
    for density in (1e-4, 1e-2, 0.5):
        mask = torch.rand(200, A, generator=gen) < density
        mask.scatter_(-1, torch.randint(A, (200, 1), generator=gen), True)
        masked, _, _ = masked_policy(10 * torch.randn(200, A, generator=gen), mask)
        for deterministic in (False, True):
            assert mask.gather(-1, sample_masked(masked, mask, deterministic, gen)[:, None]).all()
    # Two allowed actions with probabilities 0.2 / 0.8: sampled frequencies match, argmax picks the likelier.
    mask = torch.zeros(4000, A, dtype=torch.bool)
    mask[:, [17, 4242]] = True
    logits = torch.zeros(4000, A)
    logits[:, 4242] = torch.log(torch.tensor(4.0))
    masked, _, probs = masked_policy(logits, mask)
    actions = sample_masked(masked, mask, False, gen)
    assert abs((actions == 17).float().mean().item() - 0.2) < 0.03
    assert (sample_masked(masked, mask, True, None) == 4242).all()


def test_critic_shapes_and_gradient_into_actor(actor, critic):
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(4))
    actor.zero_grad()
    critic.zero_grad()
    _, log_probs, probs, _ = actor(obs, scale, mask)
    q, (h, c) = critic(obs, scale, probs)
    assert q.shape == (B, T) and torch.isfinite(q).all()
    assert h.shape == c.shape == (1, B, critic.config.lstm_hidden)
    q.sum().backward()
    for name, p in actor.named_parameters():
        assert p.grad is not None, name
    assert actor.encoder.convs[0].weight.grad.abs().sum() > 0
    for head in actor.heads:
        assert head.up.convs[-1].weight.grad.abs().sum() > 0
    # Replayed one-hot actions are valid critic input too.
    one_hot = torch.nn.functional.one_hot(probs.argmax(-1), A).float()
    q_taken, _ = critic(obs, scale, one_hot)
    assert q_taken.shape == (B, T)


def test_twin_critics_differ():
    torch.manual_seed(5)
    q1, q2 = Critic(CriticConfig(n_robots=N)), Critic(CriticConfig(n_robots=N))
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(5))
    dists = mask.float() / mask.float().sum(-1, keepdim=True)
    assert not torch.equal(q1(obs, scale, dists)[0], q2(obs, scale, dists)[0])


def test_actor_hidden_state_carries_history(actor):
    actor.eval()
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(6), t=2)
    _, _, probs_seq, _ = actor(obs, scale, mask)
    _, _, probs_alone, _ = actor(obs[:, 1:], scale[:, 1:], mask[:, 1:])
    assert not torch.equal(probs_seq[:, 1], probs_alone[:, 0])  # eval mode is deterministic: any change is history
    # Stepping with the carried state reproduces the sequence.
    _, _, _, hidden = actor(obs[:, :1], scale[:, :1], mask[:, :1])
    _, _, probs_step, _ = actor(obs[:, 1:], scale[:, 1:], mask[:, 1:], hidden)
    torch.testing.assert_close(probs_step[:, 0], probs_seq[:, 1])
    # initial_hidden is the same as None.
    _, _, probs_zero, _ = actor(obs, scale, mask, actor.initial_hidden(B))
    torch.testing.assert_close(probs_zero, probs_seq)
    actor.train()


def test_critic_hidden_state_carries_history(critic):
    critic.eval()
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(7), t=2)
    dists = mask.float() / mask.float().sum(-1, keepdim=True)
    q_seq, _ = critic(obs, scale, dists)
    q_alone, _ = critic(obs[:, 1:], scale[:, 1:], dists[:, 1:])
    assert not torch.equal(q_seq[:, 1], q_alone[:, 0])
    critic.train()


def test_scale_is_an_input(actor):
    actor.eval()
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(8), t=1)
    p1 = actor(obs, scale, mask)[2]
    p2 = actor(obs, scale * 4, mask)[2]
    assert not torch.equal(p1, p2)
    actor.train()


@pytest.mark.parametrize("index", range(1, 13))
def test_student_variants(index):
    torch.manual_seed(index)
    config = StudentConfig.table1(index, n_obs_channels=4 + N)
    student = Student(config)
    gen = torch.Generator().manual_seed(index)
    obs, scale, mask = random_inputs(gen)
    mask = mask[:, :, 0]
    log_probs, hidden = student(obs, scale, mask)
    assert log_probs.shape == (B, T, A) and torch.isfinite(log_probs).all()
    probs = log_probs.exp()
    torch.testing.assert_close(probs.sum(-1), torch.ones(B, T))
    assert (probs[~mask] == 0).all()
    expected_hidden = (1, B, config.rnn_hidden)
    if config.rnn == "gru":
        assert isinstance(hidden, torch.Tensor) and hidden.shape == expected_hidden
    else:
        assert hidden[0].shape == hidden[1].shape == expected_hidden
    # Recurrent state matters, and act stays inside the mask.
    student.eval()
    log_seq, _ = student(obs, scale, mask)
    log_alone, _ = student(obs[:, 1:2], scale[:, 1:2], mask[:, 1:2])
    assert not torch.equal(log_seq[:, 1], log_alone[:, 0])  # eval mode is deterministic: any change is the history
    _, hidden = student(obs[:, :1], scale[:, :1], mask[:, :1])
    log_step, _ = student(obs[:, 1:2], scale[:, 1:2], mask[:, 1:2], hidden)
    torch.testing.assert_close(log_step[:, 0], log_seq[:, 1])
    for deterministic in (True, False):
        actions, _ = student.act(obs[:, 0], scale[:, 0], mask[:, 0], student.initial_hidden(B), deterministic, gen)
        assert actions.shape == (B,) and mask[:, 0].gather(-1, actions[:, None]).all()


def test_student_table1_and_sizes():
    assert StudentConfig.table1(6) == StudentConfig()
    assert (StudentConfig.table1(11).c1, StudentConfig.table1(11).rnn) == (4, "lstm")
    with pytest.raises(ValueError):
        StudentConfig.table1(13)
    counts = {i: n_params(Student(StudentConfig.table1(i))) for i in range(1, 13)}
    print("\nstudent parameters:", counts)
    sizes = {i: (c.c1, c.tc, c.c2, c.rnn == "lstm") for i in range(1, 13) if (c := StudentConfig.table1(i))}
    for i in range(1, 13):
        for j in range(1, 13):
            if i != j and all(a >= b for a, b in zip(sizes[j], sizes[i])):  # j is at least as large everywhere
                assert counts[j] > counts[i], (i, j)
    assert max(counts.values()) < n_params(Actor(ActorConfig(n_robots=N)))


def test_parameter_counts_are_reasonable(actor, critic):
    counts = {"actor": n_params(actor), "critic": n_params(critic)}
    counts.update({f"actor n={n}": n_params(Actor(ActorConfig(n_robots=n))) for n in (4, 5)})
    print("\nparameters:", counts)
    assert 2e5 < counts["actor"] < 3e6
    assert counts["actor n=5"] < 3e6
    assert 2e5 < counts["critic"] < 3e6


@pytest.mark.parametrize(
    "config",
    [
        ActorConfig(n_robots=4, encoder_channels=(8, 16, 16), head_tconv_channels=(32, 16, 8, 4)),
        CriticConfig(n_robots=5, feature_dim=128),
        StudentConfig.table1(9, n_obs_channels=9),
    ],
)
def test_config_round_trip(config):
    values = config.to_dict()
    assert json.loads(json.dumps(values)) == values
    assert type(config).from_dict(json.loads(json.dumps(values))) == config
    with pytest.raises(ValueError, match="unknown keys"):
        type(config).from_dict({**values, "bogus": 1})


def test_invalid_configs_fail_clearly():
    with pytest.raises(ValueError, match="head_tconv_channels"):
        ActorConfig(n_robots=3, head_tconv_channels=(8, 8))
    with pytest.raises(ValueError, match="rnn"):
        StudentConfig(rnn="transformer")  # type: ignore[arg-type]
    actor = Actor(ActorConfig(n_robots=2, encoder_channels=(4, 4, 4), feature_dim=8, lstm_hidden=8))
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(9), n=2, t=1)
    with pytest.raises(ValueError, match="Actor mask"):
        actor(obs, scale, mask[..., :-1])


def test_determinism_under_seed():
    gen = torch.Generator().manual_seed(10)
    obs, scale, mask = random_inputs(gen, t=2)

    def run():
        torch.manual_seed(123)
        actor = Actor(ActorConfig(n_robots=N))
        student = Student(StudentConfig(n_obs_channels=4 + N))
        probs = actor(obs, scale, mask)[2]
        actions, _ = actor.act(obs[:, :1], scale[:, :1], mask[:, :1], None, False, torch.Generator().manual_seed(7))
        log_probs, _ = student(obs, scale, mask[:, :, 0])
        return probs, actions, log_probs

    for a, b in zip(run(), run()):
        assert torch.equal(a, b)


def test_non_default_map_size():
    """Odd sizes on the upsampling chain come out exact (e.g. 64 -> 32 -> 16 -> 8 and back; 90 -> 45 -> 22 -> 11)."""
    for size in (64, 90):
        actor = Actor(ActorConfig(n_robots=2, map_size=size, feature_dim=32, lstm_hidden=32))
        obs = torch.zeros(1, 1, 6, size, size)
        mask = torch.ones(1, 1, 2, size * size, dtype=torch.bool)
        assert actor(obs, torch.ones(1, 1, 1), mask)[2].shape == (1, 1, 2, size * size)
        student = Student(StudentConfig(n_obs_channels=6, map_size=size, head_grid=size // 8, feature_grid=2))
        assert student(obs, torch.ones(1, 1, 1), mask[:, :, 0])[0].shape == (1, 1, size * size)


def test_robot_distances_measure_from_each_robot_layer():
    from mjexplore.policies.networks import robot_distances

    layers = torch.zeros(1, 3, 10, 10)
    layers[0, 0, 2, 3] = 1.0
    layers[0, 1, 7:9, 7:9] = 1.0  # a 2x2 blob: its centroid (7.5, 7.5)
    d = robot_distances(layers)
    assert d[0, 0, 2, 3] == 0 and d[0, 0, 2, 8] == pytest.approx(0.5)
    assert d[0, 1, 7, 7] == pytest.approx(np.hypot(0.5, 0.5) / 10)
    assert torch.all(d[0, 2] == 1.0)  # unknown position


def test_distance_features_change_the_heads_only_and_keep_the_mask():
    from mjexplore.policies.networks import Actor, ActorConfig

    cfg = ActorConfig(n_robots=2, encoder_channels=(4, 4, 4), feature_dim=8, lstm_hidden=8,
                      head_tconv_channels=(4, 4, 4), head_conv_channels=(4,), distance_features=True)
    actor = Actor(cfg).eval()
    obs = torch.zeros(1, 1, 6, 100, 100)
    obs[0, 0, 4, 10, 10] = 1
    obs[0, 0, 5, 90, 90] = 1
    mask = torch.zeros(1, 1, 2, 10000, dtype=torch.bool)
    mask[..., [5, 9999]] = True
    _, _, p, _ = actor(obs, torch.ones(1, 1, 1), mask)
    assert torch.allclose(p.sum(-1), torch.ones(1, 1, 2)) and (p[~mask] == 0).all()
    assert ActorConfig.from_dict({k: v for k, v in cfg.to_dict().items() if k != "distance_features"}) \
        == dataclasses.replace(cfg, distance_features=False)  # checkpoints from before the option still load


def test_student_distance_features_add_one_skip_layer_per_robot():
    from mjexplore.policies.student import Student, StudentConfig

    cfg = StudentConfig.table1(1, n_obs_channels=6, conv_channels=(4, 4), fc_dim=8, rnn_hidden=8,
                               tconv_channels=(4, 4, 4), conv_width=4, distance_features=True)
    student = Student(cfg).eval()
    obs = torch.zeros(1, 1, 6, 100, 100)
    obs[0, 0, 4, 50, 50] = 1
    mask = torch.zeros(1, 1, 10000, dtype=torch.bool)
    mask[..., [7, 5050]] = True
    logp, _ = student(obs, torch.ones(1, 1, 1), mask)
    assert torch.isfinite(logp).all() and torch.allclose(logp.exp().sum(-1), torch.ones(1, 1))


def test_conv_stacks_run_channels_last_with_the_same_values(actor, critic, monkeypatch):
    """The conv weights and inputs are channels-last (oneDNN's fast layout); the outputs are those of the default
    layout up to float rounding."""
    import copy

    import mjexplore.policies.networks as networks

    assert actor.encoder.convs[0].weight.is_contiguous(memory_format=torch.channels_last)
    obs, scale, mask = random_inputs(torch.Generator().manual_seed(5))
    for net, args in ((actor, (obs, scale, mask)), (critic, (obs, scale, torch.rand(B, T, N, A)))):
        training = net.training
        net.eval()
        with torch.no_grad():
            got = net(*args)
            monkeypatch.setattr(networks, "CONV_MEMORY_FORMAT", torch.contiguous_format)
            ref = copy.deepcopy(net).to(memory_format=torch.contiguous_format)(*args)
            monkeypatch.undo()
        net.train(training)
        i = 1 if net is actor else 0  # log-probabilities; Q
        torch.testing.assert_close(got[i], ref[i], rtol=1e-4, atol=1e-4)
