"""MR-SAC: the update rule, a training smoke run, checkpoint/resume, and refused checkpoints."""

import csv
import dataclasses
import json

import numpy as np
import pytest
import torch

from mjexplore.cli import main
from mjexplore.errors import MjexploreError
from mjexplore.policies import load_actor
from training.config import SacConfig, load_config
from training.replay import Batch
from training.sac import MrSac, build_networks
from training.train_sac import train

TINY = dict(maps=("tiny/four_rooms",), validation_map="tiny/two_rooms", robots=2, backend="kinematic",
            time_limit_s=120.0, max_decisions=12, total_env_steps=14, learning_starts=4, updates_per_step=0.25,
            batch_size=2, seq_len=2, checkpoint_every=1, eval_every=3, encoder_channels=(4, 4, 4), feature_dim=16,
            lstm_hidden=16, head_tconv_channels=(4, 4, 4), head_conv_channels=(4,), seed=3)


def tiny(**kw) -> SacConfig:
    return SacConfig(**(TINY | kw))


def _batch(n=2, b=2, t=2, allowed=None, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = (torch.rand(b, t + 1, 4 + n, 100, 100, generator=g) > 0.5).float()
    mask = torch.zeros(b, t + 1, n, 10000, dtype=torch.bool)
    allowed = allowed or [50] * n
    for i, k in enumerate(allowed):
        mask[:, :, i, :k] = True
    action = torch.zeros(b, t, n, dtype=torch.int64)
    return Batch(obs, torch.ones(b, t + 1, 1), mask, action, torch.randn(b, t, generator=g), torch.zeros(b, t),
                 torch.ones(b, t))


def test_each_temperature_follows_its_own_robot():
    # Robot 0 may choose among 2 actions, robot 1 among 5000: different targets H_d, and each temperature
    # moves by the sign of its own robot's entropy gap.
    cfg = tiny(target_entropy_ratio=0.3, lr_alpha=0.05, init_alpha=0.1)
    sac = MrSac(cfg, *build_networks(cfg))
    batch = _batch(allowed=[2, 5000])
    before = sac.alpha.detach().clone()
    stats = sac.update(batch)
    after = sac.alpha.detach()
    assert all(np.isfinite([stats.critic_loss, stats.actor_loss, stats.q_mean]))
    assert stats.entropy[1] > stats.target_entropy[1] and after[1] < before[1]  # too random: colder
    # Robot 0's entropy vs its own target decides its own temperature, whatever robot 1 does.
    assert (stats.entropy[0] > stats.target_entropy[0]) == bool(after[0] < before[0])
    assert stats.target_entropy[0] == pytest.approx(0.3 * np.log(2), rel=1e-5)
    assert stats.target_entropy[1] == pytest.approx(0.3 * np.log(5000), rel=1e-5)


def test_smoke_training_run(tmp_path):
    result = train(tiny(), tmp_path, progress=False)
    assert result.env_steps >= 14 and result.updates >= 2
    rows = list(csv.DictReader((tmp_path / "train_log.csv").read_text().splitlines()))
    trained = [r for r in rows if r["critic_loss"]]
    assert trained and all(np.isfinite(float(r[k])) for r in trained for k in ("critic_loss", "actor_loss"))
    alphas = np.array([[float(r["alpha_0"]), float(r["alpha_1"])] for r in trained])
    assert np.all(alphas != 0.1)  # the temperatures moved from their start
    assert (tmp_path / "eval_log.csv").exists() and (tmp_path / "tensorboard").is_dir()
    actor = load_actor(tmp_path / "checkpoint.pt", n_robots=2)
    assert actor.config.n_robots == 2
    with pytest.raises(MjexploreError, match="trained for 2 robots, not 4"):
        load_actor(tmp_path / "checkpoint.pt", n_robots=4)


def _weights(path):
    return torch.load(path, weights_only=True)["sac"]["actor"]


def test_resume_continues_identically(tmp_path):
    straight, split = tmp_path / "straight", tmp_path / "split"
    train(tiny(), straight, progress=False)
    train(tiny(), split, progress=False, max_rounds=2)  # "interrupted" after two rounds
    saved = (split / "checkpoint.pt").read_bytes()
    # One more round, then a crash that loses its checkpoint but keeps its logs and its newer replay.
    train(tiny(), split, progress=False, resume=True, max_rounds=1)
    (split / "checkpoint.pt").write_bytes(saved)
    train(tiny(), split, resume=True, progress=False)
    assert (straight / "eval_log.csv").read_text().splitlines() == (split / "eval_log.csv").read_text().splitlines()
    a, b = _weights(straight / "checkpoint.pt"), _weights(split / "checkpoint.pt")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    log_a = (straight / "train_log.csv").read_text()
    log_b = (split / "train_log.csv").read_text()
    assert log_a.splitlines() == log_b.splitlines()  # no duplicated or lost rows either


def test_resume_refuses_another_config(tmp_path):
    train(tiny(total_env_steps=6, learning_starts=2), tmp_path, progress=False)
    with pytest.raises(MjexploreError, match="config differs"):
        train(tiny(total_env_steps=6, learning_starts=2, lr_actor=1e-3), tmp_path, resume=True, progress=False)
    with pytest.raises(MjexploreError, match="nothing to resume"):
        train(tiny(), tmp_path / "fresh", resume=True, progress=False)


def test_config_file_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: 3\nlearning_rate: 0.1\n")
    with pytest.raises(MjexploreError, match="unknown key 'learning_rate'"):
        load_config(bad)
    bad.write_text("robots: three\n")
    with pytest.raises(MjexploreError, match="key 'robots'"):
        load_config(bad)
    smoke = load_config("training/configs/smoke.yaml")
    assert smoke.robots == 3 and dataclasses.is_dataclass(smoke)


def test_train_cli(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("\n".join(f"{k}: {json.dumps(list(v) if isinstance(v, tuple) else v)}"
                             for k, v in (TINY | {"total_env_steps": 5, "learning_starts": 2}).items()))
    assert main(["train", "sac", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env_steps"] >= 5 and (tmp_path / "run" / "checkpoint.pt").exists()
    assert main(["train", "sac", "--config", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2


def test_rollout_workers_feed_the_same_learner(tmp_path):
    """Episodes collected in worker processes are the ones the learner's process would have collected."""
    local = train(tiny(total_env_steps=8, learning_starts=3, episodes_per_round=2), tmp_path / "local",
                  progress=False)
    remote = train(tiny(total_env_steps=8, learning_starts=3, episodes_per_round=2, rollout_workers=2),
                   tmp_path / "remote", progress=False)
    assert (local.env_steps, local.updates) == (remote.env_steps, remote.updates)
    a, b = _weights(local.checkpoint), _weights(remote.checkpoint)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_mrsac_planner_runs_a_trained_actor(tmp_path, capsys):
    train(tiny(total_env_steps=6, learning_starts=2), tmp_path / "run", progress=False)
    ckpt = tmp_path / "run" / "checkpoint.pt"
    out = tmp_path / "explore"
    code = main(["explore", "tiny/four_rooms", "--robots", "2", "--planner", "mrsac", "--checkpoint", str(ckpt),
                 "--full-comm", "--seed", "1", "--time-limit", "150", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    assert m["planner"] == "mrsac" and m["completed"] and m["decisions"] >= 1
    capsys.readouterr()
    assert main(["explore", "tiny/four_rooms", "--robots", "3", "--planner", "mrsac", "--checkpoint", str(ckpt),
                 "--out", str(out)]) == 2
    assert "trained for 2 robots, not 3" in capsys.readouterr().err
    assert main(["explore", "tiny/four_rooms", "--planner", "nearest", "--checkpoint", str(ckpt), "--out", str(out)]) == 2


def test_a_checkpoint_path_names_the_team_size_with_n(tmp_path):
    from mjexplore.selectors import make_selector

    train(tiny(total_env_steps=6, learning_starts=2), tmp_path / "run-2robots", progress=False)
    planner = make_selector(f"mrsac={tmp_path}/run-{{n}}robots/checkpoint.pt")
    planner.reset(2, np.random.default_rng(0))
    assert planner.actor.config.n_robots == 2
    with pytest.raises(MjexploreError, match="run-3robots"):
        planner.reset(3, np.random.default_rng(0))


def test_a_run_resumes_with_another_budget(tmp_path):
    train(tiny(total_env_steps=6, learning_starts=2), tmp_path, progress=False)
    longer = train(tiny(total_env_steps=12, learning_starts=2), tmp_path, resume=True, progress=False)
    assert longer.env_steps >= 12
