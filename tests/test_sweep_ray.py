"""The sweep's Ray backend on a local 2-CPU Ray: same rows as local processes, worker deaths, resuming."""

import functools
import os
import sys
from collections import Counter
from pathlib import Path

import pytest
import ray  # a test dependency (the "all" extra): a broken install fails here, it is not skipped

import mjexplore.experiments.ray_backend
from mjexplore.errors import MjexploreError
from mjexplore.experiments.sweep import RESULTS_CSV, RunSpec, SweepConfig, expand, main, run_sweep
from test_sweep import fake_runner, raw_rows, without_wall_clock

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::FutureWarning")

# Ray workers cannot import the tests folder: send the fake runners by value, not by module name.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
ray.cloudpickle.register_pickle_by_value(sys.modules[fake_runner.__module__])


def dies_once_runner(spec: RunSpec, marker: Path) -> dict:
    """The fake runner, except that the first worker to run seed 1 dies without a word (as if killed)."""
    if spec.seed == 1 and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(1)
    return fake_runner(spec)


def config(tmp_path, name, **overrides) -> SweepConfig:
    fields = dict(maps=("tiny/two_rooms", "tiny/room5"), planners=("nearest",), robots=(2,), comm_success=(0.8,),
                  seeds=2, time_limit_s=60.0, jobs=2, out_dir=tmp_path / name)
    fields.update(overrides)
    return SweepConfig(**fields)


@pytest.fixture(scope="module")
def shared_ray():
    """One local Ray for the tests that do not check starting and stopping it (starting takes seconds)."""
    assert not ray.is_initialized()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_gives_the_same_rows_as_local_processes_and_stops_the_ray_it_started(tmp_path):
    local = config(tmp_path, "local")
    on_ray = config(tmp_path, "ray", backend="ray")
    run_sweep(local, runner=fake_runner, progress=False)
    assert not ray.is_initialized()
    outcome = run_sweep(on_ray, runner=fake_runner, progress=False)
    assert (outcome.planned, outcome.ran, outcome.failed) == (4, 4, 0)
    assert not ray.is_initialized()
    a, b = raw_rows(local.out_dir), raw_rows(on_ray.out_dir)
    assert len(b) == 4 and sorted(r["key"] for r in b) == sorted(s.key for s in expand(on_ray))
    assert without_wall_clock(a) == without_wall_clock(b)
    assert (on_ray.out_dir / "summary.md").exists()
    assert run_sweep(on_ray, runner=fake_runner, progress=False).ran == 0  # resumes without starting Ray


def test_a_worker_that_dies_is_retried_without_losing_or_duplicating_rows(tmp_path, shared_ray):
    marker = tmp_path / "died"
    cfg = config(tmp_path, "crash", maps=("tiny/two_rooms",), seeds=4, backend="ray")
    outcome = run_sweep(cfg, runner=functools.partial(dies_once_runner, marker=marker), progress=False)
    assert marker.exists(), "the worker never died: the test proves nothing"
    assert (outcome.ran, outcome.failed) == (4, 0)
    rows = raw_rows(cfg.out_dir)
    assert Counter(r["key"] for r in rows) == Counter(s.key for s in expand(cfg))
    assert all(r["completed"] == "True" for r in rows)
    run_sweep(local := config(tmp_path, "local", maps=("tiny/two_rooms",), seeds=4), runner=fake_runner,
              progress=False)
    assert without_wall_clock(rows) == without_wall_clock(raw_rows(local.out_dir))


def test_a_worker_that_keeps_dying_is_an_error_row_and_a_retry_completes_it(tmp_path, shared_ray, monkeypatch):
    monkeypatch.setattr(mjexplore.experiments.ray_backend, "MAX_RETRIES", 0)
    cfg = config(tmp_path, "dead", maps=("tiny/two_rooms",), seeds=3, backend="ray")
    outcome = run_sweep(cfg, runner=functools.partial(dies_once_runner, marker=tmp_path / "died"), progress=False)
    assert (outcome.ran, outcome.failed) == (3, 1)
    reasons = {r["seed"]: r["termination_reason"] for r in raw_rows(cfg.out_dir)}
    assert reasons["1"].startswith("error: WorkerCrashedError") and reasons["0"] == reasons["2"] == "explored"
    retried = run_sweep(cfg, runner=fake_runner, progress=False, retry_errors=True)
    assert (retried.ran, retried.failed, retried.dropped_rows) == (1, 0, 1)
    rows = raw_rows(cfg.out_dir)
    assert sorted(r["seed"] for r in rows) == ["0", "1", "2"] and all(r["completed"] == "True" for r in rows)


def test_ray_resumes_a_sweep_that_local_processes_left_torn(tmp_path, shared_ray):
    local = config(tmp_path, "torn", seeds=3)
    run_sweep(local, runner=fake_runner, progress=False)
    path = local.out_dir / RESULTS_CSV
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:3]) + lines[3][:10])  # header, two rows, a torn third
    outcome = run_sweep(config(tmp_path, "torn", seeds=3, backend="ray"), runner=fake_runner, progress=False)
    assert (outcome.skipped, outcome.ran, outcome.dropped_rows) == (2, 4, 1)
    assert Counter(r["key"] for r in raw_rows(local.out_dir)) == Counter(s.key for s in expand(local))


def test_without_ray_the_backend_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(MjexploreError, match=r"^the Ray backend needs ray: pip install 'mjexplore\[ray\]'$"):
        run_sweep(config(tmp_path, "noray", backend="ray"), runner=fake_runner, progress=False)
    out = tmp_path / "cli"
    assert main(["--maps", "tiny/room5", "--planners", "nearest", "--seeds", "1", "--out", str(out),
                 "--backend", "ray", "--no-progress"]) == 2
    assert capsys.readouterr().err == "mjexplore: error: the Ray backend needs ray: pip install 'mjexplore[ray]'\n"
    assert not out.exists()


def test_an_address_needs_the_ray_backend(tmp_path):
    with pytest.raises(MjexploreError, match="--backend ray"):
        config(tmp_path, "addr", address="head:6379")


def test_mrsac_rollouts_on_ray_feed_the_same_learner(tmp_path):
    import torch

    from mjexplore.learning.config import SacConfig
    from mjexplore.learning.train_sac import train

    base = dict(maps=("tiny/four_rooms",), validation_map="tiny/two_rooms", robots=2,
                env={"explore": {"backend": "event", "time_limit_s": 120.0}, "max_decisions": 12}, total_env_steps=8, learning_starts=3, updates_per_step=0.25,
                batch_size=2, seq_len=2, checkpoint_every=1, eval_every=0, encoder_channels=(4, 4, 4),
                feature_dim=16, lstm_hidden=16, head_tconv_channels=(4, 4, 4), head_conv_channels=(4,), seed=3,
                episodes_per_round=2)
    local = train(SacConfig(**base), tmp_path / "local", progress=False)
    remote = train(SacConfig(**base, rollout_backend="ray", rollout_workers=2), tmp_path / "ray", progress=False)
    assert (local.env_steps, local.updates) == (remote.env_steps, remote.updates)
    a = torch.load(local.checkpoint, weights_only=True)["sac"]["actor"]
    b = torch.load(remote.checkpoint, weights_only=True)["sac"]["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)
