"""Distillation: the comm replay withholds what it should, labels are the nearest local frontier to the teacher's
choice, chunked generation resumes, every Table 1 variant runs on dataset samples, a student learns the labels,
a student team explores, and a distillation run resumes (and refuses another variant)."""

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

import mjexplore.learning
from mjexplore.errors import MjexploreError
from mjexplore.mapping.cells import UNKNOWN
from mjexplore.mission.comm import CommConfig
from mjexplore.decision.observation import FREE_LAYER, N_MAP_LAYERS, OBSTACLE_LAYER, UNKNOWN_LAYER
from mjexplore.policies.checkpoint import load_actor, load_students
from mjexplore.policies.student import Student, StudentConfig
from mjexplore.learning.config import SacConfig, load_config
from mjexplore.learning.distill import (DistillConfig, distill, evaluation_env_config, main, plan_windows,
                                        run_students, window_loss)
from mjexplore.learning.distill_data import (CHUNKS, DistillDataset, build_dataset, global_observation,
                                             local_views, recorded_map, replay_knowledge, robot_view, teacher_actions, view_rng)
from mjexplore.learning.replay import Episode, EpisodeBuffer
from mjexplore.learning.rollout import episode_seed
from mjexplore.learning.train_sac import train

SLIM = dict(student_conv_channels=(4, 8, 8, 8), student_fc_dim=32, student_rnn_hidden=32,
            student_tconv_channels=(8, 8, 4, 4), student_conv_width=4)
"""Small students: the tests check the machinery, not the paper's sizes (the variants test uses those)."""


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def teacher_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mrsac")
    # The event backend: the records distillation reads are those of the training world.
    train(SacConfig(maps=("tiny/four_rooms",), validation_map="tiny/two_rooms", robots=2,
                    env={"explore": {"backend": "event", "time_limit_s": 120.0}, "max_decisions": 12}, total_env_steps=14, learning_starts=4, updates_per_step=0.25,
                    batch_size=2, seq_len=2, checkpoint_every=1, eval_every=0, encoder_channels=(4, 4, 4),
                    feature_dim=16, lstm_hidden=16, head_tconv_channels=(4, 4, 4), head_conv_channels=(4,), seed=3),
          out, progress=False)
    return out


@pytest.fixture(scope="module")
def records(teacher_run):
    return EpisodeBuffer.load(teacher_run / "replay.npz")


@pytest.fixture(scope="module")
def dataset(teacher_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("dataset")
    info = build_dataset(teacher_run / "checkpoint.pt", teacher_run, out, views_per_record=2, comm=CommConfig(success_prob=0.8), seed=5)
    return info, DistillDataset.load(out)


def _own_scans(buffer, ep):
    """(T + 1, n, H, W) cumulative own scans."""
    return np.logical_or.accumulate(np.stack([buffer.scanned(ep, t) for t in range(len(ep.obs))]), axis=0)


# --------------------------------------------------------------------------------------------------- comm replay
def test_without_links_a_robot_knows_only_its_own_scans(records, teacher_run, tmp_path):
    comm = CommConfig(success_prob=0.0)
    n = records.n
    for ep in records.episodes:
        world = recorded_map(ep.map, records.map_shapes[ep.map])
        own = _own_scans(records, ep)
        for know in replay_knowledge(records, ep, comm, np.random.default_rng(0)):
            assert np.array_equal(know.known, own[know.step])
            assert not know.links.any()
            off = ~np.eye(n, dtype=bool)
            assert np.isnan(know.known_xy[off]).all()
            for i in range(n):
                assert np.array_equal(robot_view(world, know, i, ep.poses[know.step][i]).classes != UNKNOWN,
                                      own[know.step, i])
            for i, local in enumerate(local_views(world, know, ep.poses[know.step], records.obs_shape[-1])):
                for j in range(n):
                    assert local.obs.layers[N_MAP_LAYERS + j].sum() == (1 if j == i else 0)
    # The same through the dataset: no sample shows a teammate.
    build_dataset(teacher_run / "checkpoint.pt", teacher_run, tmp_path, views_per_record=1, comm=CommConfig(success_prob=0.0))
    data = DistillDataset.load(tmp_path)
    assert len(data) > 0
    obs = data.observations(np.arange(len(data)))
    for k in range(len(data)):
        i = int(data.arrays["robot"][k])
        sums = obs[k, N_MAP_LAYERS:].reshape(n, -1).sum(axis=1)
        assert sums[i] == 1 and sums.sum() == 1


def test_with_sure_links_in_range_everyone_knows_everything_after_a_round(records):
    comm = CommConfig(success_prob=1.0)
    for ep in records.episodes:
        union = _own_scans(records, ep).any(axis=1)
        assert max(np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1).max() for p in ep.poses) < comm.range_m
        rounds = 0
        for know in replay_knowledge(records, ep, comm, np.random.default_rng(0)):
            if know.rounds:
                rounds += 1
                assert all(np.array_equal(k, union[know.step]) for k in know.known)
                heard = np.broadcast_to(ep.poses[know.step][None, :, :2], know.known_xy.shape)
                assert np.allclose(know.known_xy, heard)  # everyone's pose at this round
        assert rounds >= 1


def _synthetic(times, xs, shape=(4, 6)):
    """Two robots; robot 0 scans column 0 and robot 1 column 5 at the start, nothing later."""
    buffer = EpisodeBuffer(1, (6, 100, 100), 2, {"synthetic": shape})
    ep = Episode(map="synthetic", seed=0)
    for t, (time_s, x) in enumerate(zip(times, xs)):
        scanned = np.zeros((2, *shape), dtype=bool)
        if t == 0:
            scanned[0, :, 0] = scanned[1, :, 5] = True
        ep.scanned.append(np.packbits(scanned))
        ep.poses.append(np.array([[0.0, 0.0, 0.0], [x, 0.0, 0.0]], np.float32))
        ep.time_s.append(time_s)
        ep.obs.append(np.zeros(1, np.uint8))
    return buffer, ep


def test_rounds_follow_the_recorded_clock_range_and_outage():
    # Apart (40 m > 30 m) at 0 and 0.5 s; together at 3 s: the rounds at 1, 2, 3 s use the later step's poses.
    buffer, ep = _synthetic([0.0, 0.5, 3.0], [40.0, 40.0, 10.0])
    steps = list(replay_knowledge(buffer, ep, CommConfig(success_prob=1.0), np.random.default_rng(0)))
    assert [k.rounds for k in steps] == [1, 0, 3]
    assert not steps[0].known[0, :, 5].any() and not steps[1].known[1, :, 0].any()
    assert steps[2].known[0, :, 5].all() and steps[2].known[1, :, 0].all()
    assert np.allclose(steps[2].known_xy[0, 1], [10.0, 0.0]) and np.isnan(steps[1].known_xy[0, 1]).all()
    # A failed attempt silences a robot for 5 s: with p = 0.5, no link in the 4 rounds after a failure.
    times = np.arange(0.0, 60.0, 1.0)
    buffer, ep = _synthetic(list(times), [1.0] * len(times))
    from mjexplore.mission.comm import CommModel

    steps = list(replay_knowledge(buffer, ep, CommConfig(success_prob=0.5), view_rng(1, ep, 0)))
    model = CommModel(2, CommConfig(success_prob=0.5), view_rng(1, ep, 0))
    for k in steps:
        rnd = model.round(k.time_s, np.zeros((2, 2)))
        assert np.array_equal(k.links, rnd.links)
        failed = rnd.attempted & ~rnd.succeeded
        if failed.any():
            later = [s for s in steps if k.time_s < s.time_s < k.time_s + 5.0]
            assert not any(s.links[failed].any() for s in later)
    assert any(k.links.any() for k in steps) and not all(k.links.any() for k in steps)


# --------------------------------------------------------------------------------------------------------- labels
def test_rebuilt_team_observation_has_the_recorded_geometry(records, dataset):
    info, _ = dataset
    assert info.geometry_mismatches == 0
    n, size = records.n, records.obs_shape[-1]
    for ep in records.episodes:
        world = recorded_map(ep.map, records.map_shapes[ep.map])
        own = _own_scans(records, ep)
        for t in range(len(ep.obs)):
            glob = global_observation(world, own[t].any(axis=0), ep.poses[t][:, :2], size)
            rec = records.unpack_obs(ep.obs[t])
            assert glob.scale_m_per_px == pytest.approx(ep.scale[t], rel=1e-6)
            assert np.array_equal(glob.layers[N_MAP_LAYERS:], rec[N_MAP_LAYERS:])  # robot pixels: same crop
            for layer in (UNKNOWN_LAYER, FREE_LAYER, OBSTACLE_LAYER):  # truth vs log-odds: a few pixels at most
                assert (glob.layers[layer] != rec[layer]).mean() < 0.005
            assert glob.layers.shape == (N_MAP_LAYERS + n, size, size)


def test_label_is_the_local_frontier_nearest_the_teachers_choice(records, dataset, teacher_run):
    _, data = dataset
    actor = load_actor(teacher_run / "checkpoint.pt")
    size = records.obs_shape[-1]
    picked = np.linspace(0, len(data) - 1, 8).astype(int)
    checked = 0
    for k in picked:
        e, v, t, i = (int(data.arrays[f][k]) for f in ("episode", "view", "step", "robot"))
        ep = records.episodes[e]
        # The teacher, step by step as it acted (an independent path from the dataset's chunked LSTM pass).
        hidden = None
        for s in range(t + 1):
            obs = torch.from_numpy(records.unpack_obs(ep.obs[s])).float()[None]
            mask = torch.from_numpy(records.unpack_mask(ep.mask[s]))[None]
            a, hidden = actor.act(obs, torch.tensor([[ep.scale[s]]]), mask, hidden, deterministic=True)
        a_m = int(a[0, i])
        assert a_m == int(teacher_actions(actor, records, ep)[t, i]) == int(data.arrays["teacher_action"][k])
        know = next(kn for kn in replay_knowledge(records, ep, CommConfig(success_prob=0.8), view_rng(5, ep, v)) if kn.step == t)
        world = recorded_map(ep.map, records.map_shapes[ep.map])
        glob = global_observation(world, know.known.any(axis=0), ep.poses[t][:, :2], size)
        target = glob.world_of(np.array([[a_m // size, a_m % size]]))[0]
        local = local_views(world, know, ep.poses[t], size)[i]
        best = min(range(len(local.frontier_xy)), key=lambda f: float(np.hypot(*(local.frontier_xy[f] - target))))
        px = local.obs.frontier_px[best]
        label = int(data.arrays["label"][k])
        assert label == px[0] * size + px[1]
        assert data.masks([k])[0, label]
        assert np.array_equal(data.observations([k])[0], local.obs.layers)
        checked += 1
    assert checked == len(picked)


def test_chunked_generation_resumes(teacher_run, tmp_path):
    ckpt = teacher_run / "checkpoint.pt"
    info = build_dataset(ckpt, teacher_run, tmp_path, views_per_record=1, seed=2)
    chunks = sorted((tmp_path / CHUNKS).glob("*.npz"))
    assert info.written == len(chunks) == info.chunks >= 2
    before = {p.name: p.stat().st_mtime_ns for p in chunks}
    victim = chunks[1]
    original = dict(np.load(victim))
    victim.unlink()
    again = build_dataset(ckpt, teacher_run, tmp_path, views_per_record=1, seed=2)
    assert again.written == 1 and again.samples == info.samples
    after = {p.name: p.stat().st_mtime_ns for p in sorted((tmp_path / CHUNKS).glob("*.npz"))}
    assert after.keys() == before.keys()
    assert all(after[name] == before[name] for name in before if name != victim.name)
    regenerated = np.load(victim)
    assert all(np.array_equal(original[k], regenerated[k]) for k in original)
    with pytest.raises(MjexploreError, match="seed"):
        build_dataset(ckpt, teacher_run, tmp_path, views_per_record=1, seed=3)


# ------------------------------------------------------------------------------------------------------ students
def test_every_table1_variant_runs_on_dataset_samples(dataset):
    _, data = dataset
    seq = data.sequences(0)[-1][:3]
    obs = torch.from_numpy(data.observations(seq)).float()[None]
    scale = torch.from_numpy(data.arrays["scale"][seq])[None, :, None]
    mask = torch.from_numpy(data.masks(seq))[None]
    for v in range(1, 13):
        student = Student(StudentConfig.table1(v, n_obs_channels=data.obs_shape[0])).eval()
        log_probs, hidden = student(obs, scale, mask)
        assert log_probs.shape == (1, len(seq), 100 * 100)
        assert torch.all(log_probs.exp()[~mask] == 0) and torch.allclose(log_probs.exp().sum(-1), torch.ones(1))
        assert isinstance(hidden, tuple) == (v >= 7)  # 1..6 GRU, 7..12 LSTM


def test_student_learns_the_labels_far_above_chance(dataset):
    _, data = dataset
    seqs = data.sequences(0)
    n_samples = sum(len(s) for s in seqs)
    chance = float(np.mean([1.0 / data.masks([k]).sum() for s in seqs for k in s]))
    assert 20 <= n_samples <= 80 and chance < 0.5
    cfg = DistillConfig(batch_size=16, seq_len=3, **SLIM)
    torch.manual_seed(0)
    student = Student(cfg.student_config(1, data.n_robots, 100))
    opt = torch.optim.Adam(student.parameters(), lr=1e-2)
    rng = np.random.default_rng(0)
    for _ in range(15):  # epochs of two updates each
        hidden = None
        for w in plan_windows(seqs, cfg.batch_size, cfg.seq_len, rng):
            if hidden is None:
                hidden = student.initial_hidden(cfg.batch_size)
            loss, _, _, hidden = window_loss(student, data, w, hidden)
            opt.zero_grad()
            loss.backward()
            opt.step()
    student.eval()
    correct = total = 0
    with torch.no_grad():
        for s in seqs:  # whole sequences from a zero state, as a robot acts
            obs = torch.from_numpy(data.observations(s)).float()[None]
            lp, _ = student(obs, torch.from_numpy(data.arrays["scale"][s])[None, :, None],
                            torch.from_numpy(data.masks(s))[None])
            correct += int((lp[0].argmax(-1).numpy() == data.arrays["label"][s]).sum())
            total += len(s)
    assert correct / total > 0.8 > chance + 0.3


def test_window_plan_covers_every_sample_once_in_order():
    seqs = [np.arange(0, 5), np.arange(5, 7), np.arange(7, 16)]
    windows = plan_windows(seqs, lanes=2, seq_len=3, rng=np.random.default_rng(0))
    seen = np.concatenate([w.index[w.valid] for w in windows])
    assert sorted(seen.tolist()) == list(range(16))
    lanes: dict[int, list[int]] = {}
    for w in windows:
        for lane, idx, valid, reset in zip(w.lanes, w.index, w.valid, w.reset):
            assert reset == any(int(idx[0]) == int(s[0]) for s in seqs)
            lanes.setdefault(int(lane), []).extend(idx[valid].tolist())
    for played in lanes.values():  # each lane plays whole sequences in step order
        pos = 0
        while pos < len(played):
            s = next(s for s in seqs if s[0] == played[pos])
            assert played[pos : pos + len(s)] == s.tolist()
            pos += len(s)


def test_student_team_explores_four_rooms():
    cfg = DistillConfig(time_limit_s=120.0, max_decisions=60, comm={"success_prob": 0.8}, **SLIM)
    torch.manual_seed(1)
    students = [Student(cfg.student_config(6, 2, 100)).eval() for _ in range(2)]
    metrics = run_students(students, evaluation_env_config(cfg, "tiny/four_rooms", 2), "tiny/four_rooms", seed=4)
    assert metrics["completed"] and metrics["sim_time_s"] < 120.0 and metrics["coverage"] > 0.9


def test_a_student_team_whose_episode_ends_at_its_start_is_scored_without_acting(monkeypatch):
    # The default config's evaluation (3 robots on tiny/two_rooms, 3 episodes): the second episode's first scans
    # already cover the map, so it is over at reset while the agents are still listed.
    cfg = DistillConfig(**SLIM)
    students = [Student(cfg.student_config(6, 3, 100)).eval() for _ in range(3)]

    def no_decision(*args, **kwargs):
        raise AssertionError("a student acted in an episode that was already over")

    for s in students:
        monkeypatch.setattr(s, "act", no_decision)
    env_cfg = evaluation_env_config(cfg, "tiny/two_rooms", 3)
    metrics = run_students(students, env_cfg, "tiny/two_rooms", episode_seed(cfg.seed + 7919, 1))
    assert metrics["completed"] and metrics["decisions"] == 0 and metrics["sim_time_s"] == 0.0


def test_distill_configs_stored_with_flat_link_keys_read_as_nested():
    made = DistillConfig(comm={"success_prob": 0.6, "range_m": 20.0})
    assert made.comm == CommConfig(success_prob=0.6, range_m=20.0)
    nested = made.to_dict()
    flat = {k: v for k, v in nested.items() if k != "comm"} | {
        "comm_success": 0.6, "comm_range_m": 20.0, "comm_outage_s": 5.0, "comm_period_s": 1.0}
    assert DistillConfig.stored_dict(flat) == nested and DistillConfig.stored_dict(nested) == nested


@pytest.mark.parametrize("line, message", [
    ("lr: .nan", "key 'lr' must be a finite number, got nan"),
    ("validation_map: nowhere", "key 'validation_map' names a map that cannot be loaded (nowhere: no such"),
    ("batch_size: true", "key 'batch_size' must be an integer, got True"),
    ("comm: {outage_s: -1}", "key 'comm.outage_s' must be a finite number >= 0, got -1"),
    ("comm: {full: true}", "key 'comm.full' must be false: the students learn under limited links, got True"),
    ("comm_outage_s: 2", "key 'comm_outage_s' is now 'outage_s' under 'comm' (write `comm: {outage_s: 2}`)"),
    ("student_conv_channels: [4, -8]", "key 'student_conv_channels' must be a list of widths >= 1, got [4, -8]"),
    ("device: gpu", "key 'device' must be one of 'cpu', 'cuda', 'auto', got 'gpu'"),
])
def test_distill_config_values_are_checked_at_load_in_one_line(teacher_run, tmp_path, capsys, line, message):
    from mjexplore.app.cli import main as cli

    cfg = tmp_path / "bad.yaml"
    cfg.write_text(f"views_per_record: 1\n{line}\n")
    assert cli(["distill", "--teacher", str(teacher_run / "checkpoint.pt"), "--records", str(teacher_run),
                "--out", str(tmp_path / "run"), "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mjexplore: error: {cfg}:2: {message}") and err.count("\n") == 1
    assert not (tmp_path / "run").exists()


# ---------------------------------------------------------------------------------------------------------- runs
def test_distill_run_resumes_and_refuses_another_variant(teacher_run, tmp_path):
    ckpt = teacher_run / "checkpoint.pt"
    cfg = DistillConfig(views_per_record=1, batch_size=4, seq_len=3, max_epochs=2, patience=5, eval_episodes=1,
                        time_limit_s=60.0, max_decisions=20, **SLIM)
    straight = distill(ckpt, teacher_run, 7, tmp_path / "straight", cfg)
    assert straight.epochs == 2 and straight.stopped == "max_epochs"
    first = distill(ckpt, teacher_run, 7, tmp_path / "run", cfg, max_epochs_here=1)
    assert first.epochs == 1 and first.stopped == "interrupted"
    payload = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    assert payload["format"] == "mjexplore-student-1" and payload["variant"] == 7 and payload["epoch"] == 1
    assert payload["n_robots"] == 2 and len(payload["students"]) == 2
    before = (tmp_path / "run" / "checkpoint.pt").read_bytes()
    with pytest.raises(MjexploreError, match="holds a run .*pass --resume"):
        distill(ckpt, teacher_run, 7, tmp_path / "run", cfg)  # a fresh start would overwrite the run
    assert (tmp_path / "run" / "checkpoint.pt").read_bytes() == before
    with pytest.raises(MjexploreError, match="variant 7"):
        distill(ckpt, teacher_run, 6, tmp_path / "run", cfg, resume=True)
    with pytest.raises(MjexploreError, match="lr"):
        distill(ckpt, teacher_run, 7, tmp_path / "run", dataclasses.replace(cfg, lr=0.01), resume=True)
    resumed = distill(ckpt, teacher_run, 7, tmp_path / "run", cfg, resume=True)
    assert resumed.epochs == 2 and resumed.dataset.written == 0
    rows = {name: list(csv.DictReader((tmp_path / name / "distill_log.csv").read_text().splitlines()))
            for name in ("straight", "run")}
    assert [r["epoch"] for r in rows["run"]] == ["1", "2"]
    assert rows["run"][1]["train_loss"] == rows["straight"][1]["train_loss"]  # resuming changes nothing
    students = load_students(tmp_path / "run" / "best.pt", n_robots=2)
    assert len(students) == 2 and students[0].config.rnn == "lstm" and not students[0].training
    # Distilled students keep the rules they were trained under: no feature layers, goal commitment.
    from mjexplore.policies.registry import make_selector

    planner = make_selector(f"student={tmp_path / 'run' / 'best.pt'}")
    planner.reset(2, np.random.default_rng(0))
    assert planner.commit is True and planner.features is False and planner.uses_info_gain is False
    assert planner.students[0].config.n_feature_layers == 0
    scores = [float(r["val_completion_time_s"]) for r in rows["run"]]
    best = torch.load(tmp_path / "run" / "best.pt", weights_only=True)
    # best.pt: the best validation time, and of tied epochs the later (longer-trained) one
    assert best["epoch"] == max(i + 1 for i, v in enumerate(scores) if v == min(scores))
    with pytest.raises(MjexploreError, match="nothing to resume"):
        distill(ckpt, teacher_run, 7, tmp_path / "fresh", cfg, resume=True)


def test_cli_runs_the_smoke_config(teacher_run, tmp_path, capsys):
    config_path = str(Path(mjexplore.learning.__file__).parent / "configs" / "distill_smoke.yaml")
    cfg = load_config(config_path, DistillConfig)
    assert cfg.max_epochs >= 1
    assert main(["--teacher", str(teacher_run / "checkpoint.pt"), "--records", str(teacher_run), "--variant", "3",
                 "--out", str(tmp_path), "--config", config_path]) == 0
    assert '"variant": 3' in capsys.readouterr().out
    assert (tmp_path / "dataset" / "manifest.json").is_file() and (tmp_path / "best.pt").is_file()


def test_distill_cli_and_student_planner(teacher_run, tmp_path, capsys):
    from mjexplore.app.cli import main as cli

    out = tmp_path / "students"
    code = cli(["distill", "--teacher", str(teacher_run / "checkpoint.pt"), "--records", str(teacher_run),
                "--variant", "6", "--out", str(out), "--config", "mjexplore/learning/configs/distill_smoke.yaml"])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    explore_out = tmp_path / "explore"
    code = cli(["explore", "tiny/four_rooms", "--robots", "2", "--planner", "student", "--checkpoint",
                str(out / "best.pt"), "--seed", "2", "--time-limit", "150", "--out", str(explore_out)])
    assert code == 0, capsys.readouterr().err
    m = json.loads((explore_out / "metrics.json").read_text())
    assert m["planner"] == "student" and m["completed"]
    assert cli(["explore", "tiny/four_rooms", "--robots", "3", "--planner", "student", "--checkpoint",
                str(out / "best.pt"), "--out", str(explore_out)]) == 2
    assert "for 2 robots, not 3" in capsys.readouterr().err


def test_table1_script_writes_the_table(teacher_run, tmp_path):
    from mjexplore.learning.table1 import main as table1

    assert table1(["--teacher", f"2={teacher_run / 'checkpoint.pt'}", "--map", "tiny/four_rooms", "--runs", "1",
                   "--variants", "1", "6", "--config", "mjexplore/learning/configs/distill_smoke.yaml", "--time-limit", "150",
                   "--out", str(tmp_path)]) == 0
    text = (tmp_path / "table1.md").read_text()
    assert "| 1 | 2 | GRU | 3 | 2 |" in text and "| 6 | 4 | GRU | 4 | 3 |" in text
    rows = (tmp_path / "table1.csv").read_text().splitlines()
    assert len(rows) == 3  # header + one run per variant


def test_benchmark_sweep_takes_learned_planners(teacher_run, tmp_path, capsys):
    from mjexplore.app.cli import main as cli

    ckpt = teacher_run / "checkpoint.pt"
    code = cli(["benchmark", "--maps", "tiny/four_rooms", "--planners", "nearest", f"mrsac={ckpt}", "--robots", "2",
                "--comm-success", "0.8", "--seeds", "1", "--time-limit", "150", "--out", str(tmp_path), "--jobs", "1",
                "--no-progress"])
    assert code == 0, capsys.readouterr().err
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and any("mrsac=" in r for r in rows)
    assert cli(["benchmark", "--maps", "tiny/four_rooms", "--planners", "student=/nope.pt", "--robots", "2",
                "--seeds", "1", "--out", str(tmp_path / "x")]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def test_students_are_evaluated_in_the_world_their_teacher_trained_in(teacher_run):
    from mjexplore.policies.checkpoint import load_checkpoint
    from mjexplore.sim.event import EventConfig
    from mjexplore.sim.kinematic import KinematicConfig

    stored = load_checkpoint(teacher_run / "checkpoint.pt")["sac_config"]
    cfg = DistillConfig(backend="kinematic")
    plain = evaluation_env_config(cfg, "tiny/two_rooms", 2)
    assert plain.explore.kinematic == KinematicConfig()
    kinematic = {"scan_mode": "distance", "scan_distance_m": 0.25}
    taught = evaluation_env_config(cfg, "tiny/two_rooms", 2, stored | {"env": stored["env"] | {"kinematic": kinematic}})
    assert taught.explore.kinematic == KinematicConfig(scan_mode="distance", scan_distance_m=0.25)
    ev = stored | {"env": stored["env"] | {"event": {"scan_distance_m": 0.5}}}
    assert evaluation_env_config(cfg, "tiny/two_rooms", 2, ev).explore.event == EventConfig(scan_distance_m=0.5)
    older = {k: v for k, v in stored.items() if k != "env"} | {"kinematic": kinematic}  # stored before env nested
    assert evaluation_env_config(cfg, "tiny/two_rooms", 2, older).explore.kinematic == taught.explore.kinematic


def test_every_link_setting_of_the_students_reaches_their_evaluation_world():
    """Range, outage and period as well as the success rate (the env once took the rate alone)."""
    from mjexplore.mission.comm import CommConfig

    cfg = DistillConfig(comm=CommConfig(range_m=12.0, success_prob=0.6, outage_s=3.0, period_s=2.0))
    env = evaluation_env_config(cfg, "tiny/two_rooms", 2)
    assert env.explore.comm == CommConfig(range_m=12.0, success_prob=0.6, outage_s=3.0, period_s=2.0, full=False)
    assert env.explore.backend == cfg.backend and env.explore.time_limit_s == cfg.time_limit_s
