"""MR-SAC: the update rule, a training smoke run, checkpoint/resume, and refused checkpoints."""

import csv
import dataclasses
import json

import numpy as np
import pytest
import torch

from mjexplore.app.cli import main
from mjexplore.errors import MjexploreError
from mjexplore.policies.checkpoint import load_actor
from mjexplore.learning.config import SacConfig, load_config
from mjexplore.learning.replay import Batch
from mjexplore.learning.sac import MrSac, build_networks
from mjexplore.learning.train_sac import train
from mjexplore.sim.kinematic import KinematicConfig

TINY = dict(maps=("tiny/four_rooms",), validation_map="tiny/two_rooms", robots=2,
            env=dict(explore=dict(backend="kinematic", time_limit_s=120.0), max_decisions=12), total_env_steps=14,
            learning_starts=4,
            updates_per_step=0.25, batch_size=2, seq_len=2, checkpoint_every=1, eval_every=3, encoder_channels=(4, 4, 4),
            feature_dim=16, lstm_hidden=16, head_tconv_channels=(4, 4, 4), head_conv_channels=(4,), seed=3)


def tiny(env: dict | None = None, **kw) -> SacConfig:
    """The tiny run, ``env`` merged into its env options."""
    env = env or {}
    merged = TINY["env"] | env | {"explore": TINY["env"]["explore"] | env.get("explore", {})}
    return SacConfig(**(TINY | kw | {"env": merged}))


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
    with pytest.raises(MjexploreError, match="bad.yaml:2: unknown key 'learning_rate'"):
        load_config(bad)
    bad.write_text("robots: three\n")
    with pytest.raises(MjexploreError, match="key 'robots'"):
        load_config(bad)
    smoke = load_config("mjexplore/learning/configs/smoke.yaml")
    assert smoke.robots == 3 and dataclasses.is_dataclass(smoke)


@pytest.mark.parametrize("line, message", [
    ("env: {explore: {comm: {success_prob: 7}}}", "key 'env.explore.comm.success_prob' must be a number in [0, 1]"),
    ("env: {explore: {backend: warp}}", "key 'env.explore.backend' must be 'physics', 'kinematic' or 'event', got 'warp'"),
    ("env: {backend: event}", "key 'env.backend' is now 'backend' under 'env.explore' "
     "(write `env: {explore: {backend: event}}`)"),
    ("env: {max_decisions: 0}", "key 'env.max_decisions' must be an integer >= 1, got 0"),
    ("env: {explore: {time_limit_s: fast}}", "key 'env.explore.time_limit_s' must be a finite number, got 'fast'"),
    ("env: {explore: {time_limit_s: true}}", "key 'env.explore.time_limit_s' must be a finite number, got True"),
    ("env: {maps: [a]}", "key 'env.maps' is the run's (its top-level 'maps' and 'robots', maps in turn), got ('a',)"),
    ("env: {obs_size: 64}", "key 'env.obs_size' is the networks' input, 100 px, got 64"),
    ("env: distance", "key 'env' must be a mapping of EnvConfig fields, got 'distance'"),
    ("lr_actor: .nan", "key 'lr_actor' must be a finite number, got nan"),
    ("validation_map: [a, b]", "key 'validation_map' must be a string, got ['a', 'b']"),
    ("validation_map: tiny/nowhere", "key 'validation_map' names a map that cannot be loaded (tiny/nowhere: no such"),
    ("maps: [tiny/four_rooms, nope]", "key 'maps' names a map that cannot be loaded (nope: no such map"),
    ("robots: true", "key 'robots' must be an integer, got True"),
    ("robots: 9", "key 'robots' must be in [1, 8], got 9"),
    ("gamma: 5", "key 'gamma' must be in [0, 1], got 5"),
    ("checkpoint_every: 0", "key 'checkpoint_every' must be >= 1, got 0"),
    ("rollout_workers: -3", "key 'rollout_workers' must be >= 0, got -3"),
    ("total_env_steps: 1.5", "key 'total_env_steps' must be an integer, got 1.5"),
    ("seed: -1", "key 'seed' must be a non-negative integer below 2**63, got -1"),
    ("distance_features: 1", "key 'distance_features' must be true or false, got 1"),
    ("encoder_channels: [8, 0]", "key 'encoder_channels' must be a list of widths >= 1, at least one, got [8, 0]"),
    ("maps: tiny/four_rooms", "key 'maps' must be a list of strings, got 'tiny/four_rooms'"),
    ("demo_planner: best\ndemo_episodes: 2", "key 'demo_planner' names no planner (unknown planner 'best'"),
    ("seed: 1\nseed: 2", "key 'seed' given twice (first on line 2)"),
    ("env: {explore: {kinematic: {scan_mode: sometimes}}}",
     "key 'env.explore.kinematic.scan_mode' must be one of ('rate', 'distance'), got 'sometimes'"),
    ("env:\n  explore:\n    kinematic:\n      scan_distance_m: -1",
     "key 'env.explore.kinematic.scan_distance_m' must be a number > 0 (inf allowed), got -1"),
    ("env: {explore: {kinematic: {scan_every: 2}}}",
     "key 'env.explore.kinematic.scan_every' is unknown; valid keys: contact_bisections"),
    ("env: {explore: {kinematic: {contact_bisections: 1.5}}}",
     "key 'env.explore.kinematic.contact_bisections' must be an integer, got 1.5"),
    ("env: {explore: {kinematic: distance}}",
     "key 'env.explore.kinematic' must be a mapping of KinematicConfig fields, got 'distance'"),
    ("kinematic_scan_mode: distance", "key 'kinematic_scan_mode' is now 'scan_mode' under 'env.explore.kinematic' "
     "(write `env: {explore: {kinematic: {scan_mode: distance}}}`)"),
    ("time_limit_s: 900", "key 'time_limit_s' is now 'time_limit_s' under 'env.explore' "
     "(write `env: {explore: {time_limit_s: 900}}`)"),
])
def test_every_config_value_is_checked_at_load_in_one_line(tmp_path, capsys, line, message):
    """Through the CLI: one line naming the file, the line and the key with its value, exit 2, before any training."""
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(f"# a run\n{line}\n")
    assert main(["train", "sac", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    where = f"{cfg}:{2 + line.count(chr(10)) if 'twice' in message or 'kinematic.' in message else 2}: "
    assert err.startswith(f"mjexplore: error: {where}{message}")
    assert err.count("\n") == 1 and "Traceback" not in err and not (tmp_path / "run").exists()


def test_configs_made_in_python_are_checked_too():
    with pytest.raises(MjexploreError, match="key 'robots' must be an integer, got True"):
        tiny(robots=True)
    with pytest.raises(MjexploreError, match="key 'tau' must be in"):
        tiny(tau=0.0)
    assert tiny(gamma=1).gamma == 1.0 and isinstance(tiny(gamma=1).gamma, float)
    assert tiny(encoder_channels=[4, 4, 4]).encoder_channels == (4, 4, 4)  # lists become tuples


def test_a_wrong_validation_map_fails_before_training(tmp_path):
    with pytest.raises(MjexploreError, match="key 'validation_map' names a map that cannot be loaded"):
        train(tiny(validation_map="tiny/nowhere"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_run_folder_in_use_is_not_overwritten_without_resume(tmp_path, capsys):
    run = tmp_path / "run"
    train(tiny(total_env_steps=4, learning_starts=2), run, progress=False)
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    cfg = tmp_path / "c.yaml"
    cfg.write_text("\n".join(f"{k}: {json.dumps(list(v) if isinstance(v, tuple) else v)}"
                             for k, v in (TINY | {"total_env_steps": 4, "learning_starts": 2}).items()))
    assert main(["train", "sac", "--config", str(cfg), "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mjexplore: error: {run} holds a run (") and err.count("\n") == 1
    assert "pass --resume to continue it, or choose another --out folder (or empty this one)" in err
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before  # nothing touched
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["train", "sac", "--config", str(cfg), "--out", str(other)]) == 2
    assert "is not empty (notes.txt) and holds no checkpoint.pt" in capsys.readouterr().err


def test_resume_with_a_damaged_replay_says_the_checkpoint_still_serves(tmp_path, capsys):
    run = tmp_path / "run"
    config = tiny(total_env_steps=4, learning_starts=2)
    train(config, run, progress=False)
    replay = run / "replay.npz"
    replay.write_bytes(replay.read_bytes()[: replay.stat().st_size // 2])  # a copy cut short
    cfg = tmp_path / "c.yaml"
    cfg.write_text("\n".join(f"{k}: {json.dumps(list(v) if isinstance(v, tuple) else v)}"
                             for k, v in (TINY | {"total_env_steps": 6, "learning_starts": 2}).items()))
    assert main(["train", "sac", "--config", str(cfg), "--out", str(run), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mjexplore: error: {replay}: the replay is damaged or not a replay (BadZipFile: ")
    assert f"{run / 'checkpoint.pt'} is intact: start a new run in another --out folder with `init_checkpoint: " in err
    assert err.count("\n") == 1
    # The advice works: a new run starts from the checkpoint.
    fresh = train(dataclasses.replace(config, init_checkpoint=str(run / "checkpoint.pt"), eval_every=0),
                  tmp_path / "fresh", progress=False)
    assert fresh.env_steps >= 4


def test_episodes_that_end_at_their_start_are_recorded_empty_and_never_hang_training(tmp_path):
    from mjexplore.learning.rollout import record_episode

    def never(env, obs, info):
        raise AssertionError("no decision is due in an episode that is already over")

    # tiny/room5 is seen whole from the start: the episode is over at reset.
    episode, _, metrics = record_episode(tiny(maps=("tiny/room5",)).episode_env(), "tiny/room5", 0, never)
    assert len(episode) == 0 and len(episode.obs) == 1 and metrics["completed"] and metrics["decisions"] == 0
    with pytest.raises(MjexploreError, match="the last 20 episodes ended at their start"):
        train(tiny(maps=("tiny/room5",)), tmp_path / "run", progress=False)


def test_train_cli(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("\n".join(f"{k}: {json.dumps(list(v) if isinstance(v, tuple) else v)}"
                             for k, v in (TINY | {"total_env_steps": 5, "learning_starts": 2}).items()))
    assert main(["train", "sac", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env_steps"] >= 5 and (tmp_path / "run" / "checkpoint.pt").exists()
    assert main(["train", "sac", "--config", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("backend", ["kinematic", "event"])
def test_rollout_workers_feed_the_same_learner(tmp_path, backend):
    """Episodes collected in worker processes are the ones the learner's process would have collected."""
    local = train(tiny(total_env_steps=8, learning_starts=3, episodes_per_round=2, env={"explore": {"backend": backend}}),
                  tmp_path / "local", progress=False)
    remote = train(tiny(total_env_steps=8, learning_starts=3, episodes_per_round=2, rollout_workers=2,
                        env={"explore": {"backend": backend}}), tmp_path / "remote", progress=False)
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
    from mjexplore.policies.registry import make_selector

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


def test_mrsac_planner_builds_its_candidates_by_the_missions_rules(tmp_path, monkeypatch):
    from mjexplore.decision import candidates
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.mission.comm import CommConfig
    from mjexplore.mission.runner import Exploration, ExploreConfig
    from mjexplore.navigation.navigator import NavigatorConfig
    from mjexplore.planning import CostmapConfig
    from mjexplore.policies.registry import make_selector
    from mjexplore.world.builder import build_world

    train(tiny(total_env_steps=6, learning_starts=2), tmp_path / "run", progress=False)
    cautious = CostmapConfig(unknown_is_free=False, robot_radius_m=0.25)
    used = []
    real = candidates.candidates_from_classes
    monkeypatch.setattr(candidates, "candidates_from_classes", lambda *a, **k: used.append(a[3:6]) or real(*a, **k))
    planner = make_selector("mrsac", checkpoint=tmp_path / "run" / "checkpoint.pt")
    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=0)
    config = ExploreConfig(time_limit_s=20.0, backend="kinematic", comm=CommConfig(full=True),
                           navigator=NavigatorConfig(costmap=cautious, snap_radius_m=0.75), frontier_min_size_cells=3)
    exp = Exploration(world, planner, config, seed=0)
    exp.decide()
    assert used and all(u == (cautious, 0.75, 3) for u in used)


def test_env_options_nest_with_the_training_defaults_and_reach_the_env():
    # as shipped, not 1 m
    assert SacConfig().env.explore.kinematic == KinematicConfig(scan_mode="rate", scan_distance_m=0.25)
    assert (SacConfig().env.explore.time_limit_s, SacConfig().env.max_decisions) == (300.0, 80)
    teacher = load_config("mjexplore/learning/configs/teacher.yaml")
    assert teacher.env.explore.kinematic == KinematicConfig(scan_mode="distance", scan_distance_m=0.25)
    env = teacher.episode_env()
    assert env.explore is teacher.env.explore and (env.maps, env.robots) == (teacher.training_maps(), 3)
    assert dataclasses.replace(env, maps=teacher.env.maps, robots=teacher.env.robots) == teacher.env
    assert teacher.episode_env("rooms:7").maps == ("rooms:7",)
    made = tiny(env={"explore": {"kinematic": {"scan_mode": "distance", "max_accel_mps2": float("inf")}}})
    # A mapping sets fields of the training default (0.25 m), not of KinematicConfig's own (1 m).
    assert made.env.explore.kinematic == KinematicConfig(scan_mode="distance", scan_distance_m=0.25)
    assert made.env.explore.time_limit_s == 120.0  # and keeps the env's other options
    assert SacConfig.stored_dict(made.to_dict()) == made.to_dict()
    assert "maps" not in made.to_dict()["env"]  # the run's own
    with pytest.raises(ValueError, match=r"env.robots.* is the run's"):
        tiny(env={"robots": 4})


def test_configs_stored_flat_read_as_nested_and_old_yaml_keys_say_where_they_went(tmp_path):
    """Runs made before the env options nested store ``backend``, ``time_limit_s``, ... at the top level; runs made
    before the env nested its missions store them in ``env`` itself."""
    made = tiny(env={"explore": {"backend": "event", "comm": {"success_prob": 0.6}}, "reward": "completion"})
    nested = made.to_dict()
    explore = nested["env"]["explore"]
    flat = {k: v for k, v in nested.items() if k != "env"} | {
        k: explore[k] for k in ("backend", "kinematic", "event", "time_limit_s")} | {
        "comm_success": 0.6} | {k: nested["env"][k] for k in ("max_decisions", "reward", "explore_bonus_s")}
    assert SacConfig.stored_dict(flat) == nested
    env_flat = {k: v for k, v in nested["env"].items() if k != "explore"} | {
        k: explore[k] for k in ("backend", "kinematic", "event", "time_limit_s")} | {
        "comm_success": 0.6, "full_comm": True, "lidar_noise": explore["sim"]["lidar_noise"]}
    assert SacConfig.stored_dict(nested | {"env": env_flat}) == nested
    old = tmp_path / "old.yaml"
    old.write_text("robots: 2\nbackend: event\n")
    with pytest.raises(MjexploreError, match=r"old.yaml:2: key 'backend' is now 'backend' under 'env.explore' "
                                             r"\(write `env: \{explore: \{backend: event\}\}`\)"):
        load_config(old)
    old.write_text("robots: 2\nkinematic_scan_mode: distance\n")
    with pytest.raises(MjexploreError, match=r"under 'env.explore.kinematic' "
                                             r"\(write `env: \{explore: \{kinematic: \{scan_mode: distance\}\}\}`"):
        load_config(old)


def test_a_checkpoint_stored_with_the_flat_kinematic_keys_resumes(tmp_path):
    """Runs made before the kinematic options nested store ``kinematic_scan_mode``/``_distance_m`` flat."""
    from mjexplore.policies.checkpoint import load_checkpoint, save_checkpoint

    config = tiny(total_env_steps=6, learning_starts=2,
                  env={"explore": {"kinematic": {"scan_mode": "distance", "scan_distance_m": 0.25}}})
    train(config, tmp_path, progress=False)
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    stored = state["sac_config"]
    env, explore = stored["env"], stored["env"]["explore"]  # as stored before the env options nested
    flat = {k: v for k, v in stored.items() if k != "env"} | {k: explore[k] for k in (
        "backend", "event", "time_limit_s")} | {k: env[k] for k in ("max_decisions", "reward", "explore_bonus_s")}
    state["sac_config"] = flat | {"comm_success": explore["comm"]["success_prob"], "kinematic_scan_mode": "distance",
                                  "kinematic_scan_distance_m": 0.25}
    save_checkpoint(tmp_path / "checkpoint.pt", state)
    moved = dataclasses.replace(config, env=dataclasses.replace(config.env, explore=dataclasses.replace(
        config.env.explore, kinematic=KinematicConfig(scan_mode="distance", scan_distance_m=0.5))))
    with pytest.raises(MjexploreError, match=r"config differs from the run's \(env.explore.kinematic.scan_distance_m\)"):
        train(moved, tmp_path, resume=True, progress=False)
    assert train(dataclasses.replace(config, total_env_steps=8), tmp_path, resume=True, progress=False).env_steps >= 8


def test_overlapped_rollouts_are_the_same_run_with_workers_or_without_and_resume_exactly(tmp_path):
    """``overlap_rollouts``: round r + 1 acts with the weights from before round r's updates, wherever it runs."""
    kw = dict(total_env_steps=10, learning_starts=3, episodes_per_round=1, overlap_rollouts=True, env={"explore": {"backend": "event"}})
    local = train(tiny(**kw), tmp_path / "local", progress=False)
    remote = train(tiny(**kw, rollout_workers=1), tmp_path / "remote", progress=False)
    assert (local.env_steps, local.updates) == (remote.env_steps, remote.updates)
    a, b = _weights(local.checkpoint), _weights(remote.checkpoint)
    assert all(torch.equal(a[k], b[k]) for k in a)
    split = tmp_path / "split"
    train(tiny(**kw, rollout_workers=1), split, progress=False, max_rounds=2)  # stops with a round in flight
    state = torch.load(split / "checkpoint.pt", weights_only=True)
    behind, now = state["behaviour_actor"], _weights(split / "checkpoint.pt")
    assert state["counters"]["updates"] > 0 and not all(torch.equal(behind[k], now[k]) for k in now)  # a round behind
    train(tiny(**kw), split, progress=False, resume=True)
    c = _weights(split / "checkpoint.pt")
    assert all(torch.equal(a[k], c[k]) for k in a)
    assert (tmp_path / "local" / "train_log.csv").read_text() == (split / "train_log.csv").read_text()


def test_validation_episodes_have_no_decision_cap(tmp_path, monkeypatch):
    """best.pt is chosen on episodes that end at the goal or the time limit, not at the training cap."""
    import mjexplore.learning.train_sac as ts

    seen = []
    real = ts.run_episode

    def spy(actor, env_cfg, *args, **kw):
        if kw.get("deterministic"):
            seen.append(env_cfg.max_decisions)
        return real(actor, env_cfg, *args, **kw)

    monkeypatch.setattr(ts, "run_episode", spy)
    train(tiny(total_env_steps=6, learning_starts=2, eval_every=1, env={"max_decisions": 3}), tmp_path, progress=False)
    assert seen and all(cap >= 10**6 for cap in seen)
