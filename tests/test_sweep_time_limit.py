"""Sweeps without --time-limit use each map's automatic limit, as `mjexplore explore` does."""

import json

import pytest

from mjexplore.errors import MjexploreError
from mjexplore.experiments.runs import run_episode
from mjexplore.experiments.sweep import RUNS_DIR, RunSpec, SweepConfig, load_results, run_sweep
from mjexplore.experiments.sweep import main as sweep_main


def one_run(tmp_path, **overrides) -> SweepConfig:
    fields = dict(maps=("tiny/room5",), planners=("nearest",), robots=(1,), comm_success=(0.8,), seeds=1, jobs=1,
                  out_dir=tmp_path / "sweep")
    fields.update(overrides)
    return SweepConfig(**fields)


def test_a_sweep_without_a_time_limit_runs_each_map_under_its_automatic_one(tmp_path):
    cfg = one_run(tmp_path)
    assert cfg.time_limit_s is None
    outcome = run_sweep(cfg, progress=False)
    assert (outcome.ran, outcome.failed) == (1, 0)
    rows, _ = load_results(cfg.out_dir)
    assert rows[0]["time_limit_s"] is None and rows[0]["completed"]
    (run,) = (cfg.out_dir / RUNS_DIR).glob("*.json")
    assert json.loads(run.read_text())["time_limit_s"] == 900.0  # the floor: a 9 m² room
    assert run_sweep(cfg, progress=False).skipped == 1  # resumes: "auto" matches "auto"
    with pytest.raises(MjexploreError, match="time limit auto, not 60 s"):
        run_sweep(one_run(tmp_path, time_limit_s=60.0), progress=False)


def test_the_benchmark_cli_defaults_to_the_automatic_limit(tmp_path, capsys):
    code = sweep_main(["--maps", "tiny/room5", "--planners", "nearest", "--robots", "1", "--comm-success", "0.8",
                       "--seeds", "1", "--out", str(tmp_path / "cli"), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    rows, _ = load_results(tmp_path / "cli")
    assert rows[0]["time_limit_s"] is None


def test_run_episode_passes_an_explicit_limit_on():
    m = run_episode(RunSpec("tiny/room5", "nearest", 1, 0.8, 0, 45.0))
    assert m["time_limit_s"] == 45.0 and m["config"]["time_limit_s"] == 45.0
