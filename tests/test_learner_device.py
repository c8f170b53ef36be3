"""Where the MR-SAC learner runs (device, threads, conv layout) changes where the numbers are computed, not what
they are: updates agree within float tolerance, and checkpoints come out on the CPU."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import torch

from mjexplore.decision.observation import N_MAP_LAYERS, OBS_SIZE
from mjexplore.errors import MjexploreError
from mjexplore.learning.config import ConfigKeyError, SacConfig, load_config
from mjexplore.learning.replay import Batch
from mjexplore.learning.sac import MrSac, build_networks, resolve_device
from mjexplore.policies.networks import conv_layout

TINY = SacConfig(robots=2, batch_size=2, seq_len=3, encoder_channels=(4, 4, 4), feature_dim=8, lstm_hidden=8,
                 head_tconv_channels=(4, 4, 2), head_conv_channels=(2,), distance_features=True, device="cpu")


def tiny_batch(config: SacConfig, seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    b, t, n, s = config.batch_size, config.seq_len, config.robots, OBS_SIZE
    obs = (rng.random((b, t + 1, N_MAP_LAYERS + n, s, s)) < 0.3).astype(np.float32)
    allowed = np.argsort(rng.random((b, t + 1, n, s * s)), axis=-1)[..., :5]
    mask = np.zeros((b, t + 1, n, s * s), bool)
    np.put_along_axis(mask, allowed, True, axis=-1)
    valid = np.ones((b, t), np.float32)
    valid[0, -1] = 0.0  # one sequence ends early
    f = torch.from_numpy
    return Batch(f(obs), f(rng.uniform(0.05, 0.2, (b, t + 1, 1)).astype(np.float32)), f(mask),
                 f(allowed[:, :t, :, 0].astype(np.int64)), f(rng.random((b, t)).astype(np.float32)),
                 f((rng.random((b, t)) < 0.2).astype(np.float32)), f(valid))


def run_updates(config: SacConfig, batch: Batch, n: int = 2, share_actor_pass: bool = True) -> tuple[list, dict]:
    torch.manual_seed(0)
    sac = MrSac(config, *build_networks(config))
    sac.share_actor_pass = share_actor_pass
    stats = [sac.update(batch) for _ in range(n)]
    return stats, sac.state_dict()


def assert_same_learning(a: tuple[list, dict], b: tuple[list, dict], rtol: float, atol: float) -> None:
    """Losses, temperatures and entropies within float tolerance; weights within what Adam may move a weight
    whose gradient is rounding noise (a logit bias: softmax ignores a shift), about lr per update."""
    for sa, sb in zip(a[0], b[0]):
        for field in ("critic_loss", "actor_loss", "q_mean", "alpha", "entropy"):
            np.testing.assert_allclose(getattr(sa, field), getattr(sb, field), rtol=rtol, atol=atol, err_msg=field)
    noise = 2.5 * len(a[0]) * max(TINY.lr_actor, TINY.lr_critic)
    for part in ("actor", "critics", "targets"):
        for key, value in a[1][part].items():
            if value.is_floating_point():
                torch.testing.assert_close(value, b[1][part][key], rtol=0, atol=noise, msg=f"{part}.{key}")


def test_auto_is_cuda_exactly_when_torch_sees_a_gpu():
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_device("cpu").type == "cpu"
    assert SacConfig().device == "cpu"  # bit-exact runs by default; teacher_cpu.yaml asks for auto


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_a_gpu_is_one_line_that_says_what_to_use():
    with pytest.raises(MjexploreError, match=r"device.*no CUDA GPU.*auto or cpu") as err:
        MrSac(dataclasses.replace(TINY, device="cuda"), *build_networks(TINY))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("key, value, message", [
    ("device", "gpu", "must be one of 'auto', 'cpu', 'cuda'"),
    ("device", 0, "must be a string"),
    ("torch_threads", -1, "must be >= 0"),
    ("torch_threads", 1.5, "must be an integer"),
    ("channels_last", "yes", "must be true or false"),
])
def test_bad_execution_options_are_one_line_errors(key, value, message):
    with pytest.raises(ConfigKeyError, match=message) as err:
        SacConfig(**{key: value})
    assert key in str(err.value) and "\n" not in str(err.value)


def test_a_bad_device_in_yaml_names_the_file_and_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("robots: 3\ndevice: tpu\n")
    with pytest.raises(MjexploreError, match=r"c.yaml:2: key 'device' must be one of"):
        load_config(path)


def test_the_cpu_teacher_config_ships_and_is_sized_for_one_core():
    from importlib.resources import files

    config = load_config(files("mjexplore.learning") / "configs" / "teacher_cpu.yaml")
    teacher = load_config(files("mjexplore.learning") / "configs" / "teacher.yaml")
    assert config.env.explore.backend == "event" and config.device == "auto" and config.torch_threads == 1
    assert config.batch_size * config.seq_len >= 32
    assert (config.maps, config.robots, config.encoder_channels) == (teacher.maps, teacher.robots,
                                                                     teacher.encoder_channels)


def test_checkpoints_are_cpu_tensors_that_load_with_weights_only():
    torch.manual_seed(0)
    sac = MrSac(TINY, *build_networks(TINY))
    sac.update(tiny_batch(TINY))
    state = sac.state_dict()

    def tensors(x):
        if isinstance(x, torch.Tensor):
            yield x
        elif isinstance(x, dict):
            for v in x.values():
                yield from tensors(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                yield from tensors(v)

    assert all(t.device.type == "cpu" for t in tensors(state))
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    other = MrSac(TINY, *build_networks(TINY))
    other.load_state_dict(torch.load(buf, weights_only=True))
    for k, v in sac.actor.state_dict().items():
        assert torch.equal(v, other.actor.state_dict()[k])
    assert all(v.device.type == "cpu" for v in sac.actor_state().values())


def test_conv_layout_keeps_values_and_makes_flattening_free():
    x = torch.rand(2, 3, 5, 8, 8)
    y = conv_layout(x, torch.channels_last)
    assert torch.equal(x, y)
    flat = y.flatten(0, 1)
    assert flat.is_contiguous(memory_format=torch.channels_last) and flat.data_ptr() == y.data_ptr()


def test_threads_and_layout_change_no_update_beyond_float_tolerance():
    batch = tiny_batch(TINY)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        reference = run_updates(TINY, batch)
        nchw = run_updates(dataclasses.replace(TINY, channels_last=False), batch)
        torch.set_num_threads(2)
        two_threads = run_updates(TINY, batch)
    finally:
        torch.set_num_threads(before)
    assert_same_learning(reference, nchw, rtol=1e-4, atol=1e-5)
    assert_same_learning(reference, two_threads, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("head", ["pixel", "scalar"])
def test_one_actor_pass_for_targets_and_actor_loss_learns_as_two(head):
    # Without batch norm a step's policy is the same in a pass over T + 1 steps as over the first T.
    config = dataclasses.replace(TINY, norm="layer", critic_head=head, stored_hidden=True)
    batch = tiny_batch(config)
    h = torch.randn(config.batch_size, 2, 1, config.lstm_hidden, generator=torch.Generator().manual_seed(1))
    batch = batch._replace(actor_hidden=h)
    shared = run_updates(config, batch, n=3)
    separate = run_updates(config, batch, n=3, share_actor_pass=False)
    assert_same_learning(shared, separate, rtol=1e-4, atol=1e-5)
    # The two arms did take different paths: one actor pass an update against two, and two under batch norm.
    batch_norm = dataclasses.replace(config, norm="batch")
    for cfg, share, passes in ((config, True, 1), (config, False, 2), (batch_norm, True, 2)):
        sac = MrSac(cfg, *build_networks(cfg))
        sac.share_actor_pass = share
        calls = []
        sac.actor.register_forward_hook(lambda *_: calls.append(1))
        sac.update(batch)
        assert len(calls) == passes, (cfg.norm, share)


@pytest.mark.parametrize("head", ["pixel", "scalar"])
def test_td_error_is_the_critic_loss_an_update_reports_before_its_step(head):
    config = dataclasses.replace(TINY, norm="layer", critic_head=head)
    batch = tiny_batch(config)
    torch.manual_seed(0)
    sac = MrSac(config, *build_networks(config))
    before = sac.td_error(batch)
    stats = sac.update(batch)
    np.testing.assert_allclose(before, stats.critic_loss, rtol=1e-5)
    assert sac.td_error(batch) != before  # the step moved the critics


def test_td_error_leaves_batch_norm_statistics_as_they_were():
    config = dataclasses.replace(TINY, norm="batch")
    sac = MrSac(config, *build_networks(config))
    before = {k: v.clone() for k, v in sac.state_dict()["critics"].items()}
    sac.td_error(tiny_batch(config))
    after = sac.state_dict()["critics"]
    assert any("running_mean" in k for k in before)
    assert all(torch.equal(before[k], after[k]) for k in before)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_updates_on_cuda_agree_with_the_cpu(monkeypatch):
    # TF32 convolutions and matmuls differ from float32 by about 1e-3: compare float32 with float32.
    monkeypatch.setattr(torch.backends.cudnn, "allow_tf32", False)
    monkeypatch.setattr(torch.backends.cuda.matmul, "allow_tf32", False)
    batch = tiny_batch(TINY)
    cpu = run_updates(TINY, batch, n=3)
    cuda = run_updates(dataclasses.replace(TINY, device="cuda"), batch, n=3)
    assert_same_learning(cpu, cuda, rtol=1e-3, atol=1e-4)
