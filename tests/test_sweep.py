"""The benchmark sweep: grid expansion, resumable results.csv, parallel determinism, error rows, report."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter

import pytest

from mjexplore.errors import MjexploreError
from mjexplore.experiments.runs import (COLUMNS, RESULTS_CSV, RUNS_DIR, WALL_CLOCK_COLUMNS, RunSpec, SweepConfig, expand,
                                        load_results)
from mjexplore.experiments.sweep import main, run_sweep

MAPS = ("tiny/two_rooms", "tiny/room5")
FREE_AREA_M2 = {"tiny/two_rooms": 46.0, "tiny/room5": 9.0}


def fake_runner(spec: RunSpec) -> dict:
    """Metrics computed from the spec alone: completion time 100 + 10 * robots + seed (+5 for 'slow')."""
    sim = 100.0 + 10 * spec.robots + spec.seed + (5.0 if spec.planner == "slow" else 0.0)
    free = FREE_AREA_M2[spec.map]
    t = [0.0, sim / 4, sim / 2, sim]
    explored = [0.0, 0.5 * free, 0.9 * free, free]
    return {
        "completed": True, "termination_reason": "explored", "coverage": 1.0, "sim_time_s": sim,
        "time_to_coverage_s": {"0.8": sim / 2, "0.9": sim / 2, "0.95": sim, "0.99": None},
        "distance_m": [10.0 + i for i in range(spec.robots)],
        "overlap": {"sum_minus_one": 0.25 * spec.comm_success, "multi_seen": 0.1},
        "decisions": 7 * spec.robots, "collisions": spec.seed % 2, "comm_messages": 20, "comm_bytes": 2000,
        "wall_time_s": time.perf_counter() % 1.0, "real_time_factor": 1.0 + time.perf_counter() % 1.0,
        "seed": spec.seed, "free_area_m2": free,
        "curve": {"t_s": t, "coverage": [a / free for a in explored], "explored_m2": explored},
    }


def failing_runner(spec: RunSpec) -> dict:
    if spec.seed == 1 and spec.planner == "slow":
        raise RuntimeError("planner exploded\nsecond line of the message")
    return fake_runner(spec)


def interrupted_runner(spec: RunSpec) -> dict:
    if spec.seed == 2:
        raise KeyboardInterrupt
    return fake_runner(spec)


def incomplete_runner(spec: RunSpec) -> dict:
    metrics = fake_runner(spec)
    if spec.seed == 0:
        del metrics["curve"]
    return metrics


def config(tmp_path, name="sweep", **overrides) -> SweepConfig:
    fields = dict(maps=MAPS, planners=("nearest", "slow"), robots=(2, 3), comm_success=(0.8, 0.6), seeds=3,
                  time_limit_s=60.0, jobs=1, out_dir=tmp_path / name)
    fields.update(overrides)
    return SweepConfig(**fields)


def raw_rows(out_dir) -> list[dict]:
    with open(out_dir / RESULTS_CSV, newline="") as f:
        return list(csv.DictReader(f))


def without_wall_clock(rows) -> set[tuple]:
    return {tuple(v for k, v in r.items() if k not in WALL_CLOCK_COLUMNS) for r in rows}


def test_expand_lists_the_grid_maps_outermost_seeds_innermost(tmp_path):
    specs = expand(config(tmp_path))
    assert len(specs) == 2 * 2 * 2 * 2 * 3
    assert len({s.key for s in specs}) == len(specs) and len({s.safe_key for s in specs}) == len(specs)
    assert specs[0] == RunSpec("tiny/two_rooms", "nearest", 2, 0.8, 0, 60.0)
    assert specs[0].key == "tiny/two_rooms|nearest|2|0.8|0"
    assert [s.seed for s in specs[:4]] == [0, 1, 2, 0] and specs[3].comm_success == 0.6
    assert specs[-1] == RunSpec("tiny/room5", "slow", 3, 0.6, 2, 60.0)
    assert expand(config(tmp_path)) == specs
    assert "/" not in specs[0].safe_key and "|" not in specs[0].safe_key


@pytest.mark.parametrize("overrides, needle", [
    ({"jobs": 0}, "jobs"), ({"seeds": 0}, "seeds"), ({"comm_success": (1.5,)}, "comm_success"),
    ({"robots": (0,)}, "robots"), ({"maps": ()}, "maps"), ({"planners": ("a", "a")}, "twice"),
    ({"planners": ("a|b",)}, "'|'"), ({"time_limit_s": -1.0}, "time_limit_s"),
])
def test_config_rejects_bad_values(tmp_path, overrides, needle):
    with pytest.raises(MjexploreError, match=needle):
        config(tmp_path, **overrides)


def test_a_sweep_writes_one_row_and_one_json_per_run_and_a_rerun_runs_nothing(tmp_path):
    cfg = config(tmp_path)
    outcome = run_sweep(cfg, runner=fake_runner, progress=False)
    specs = expand(cfg)
    assert (outcome.planned, outcome.ran, outcome.skipped, outcome.failed) == (len(specs), len(specs), 0, 0)
    rows = raw_rows(cfg.out_dir)
    assert list(rows[0]) == list(COLUMNS)
    assert sorted(r["key"] for r in rows) == sorted(s.key for s in specs)
    for spec in specs:
        saved = json.loads((cfg.out_dir / RUNS_DIR / f"{spec.safe_key}.json").read_text())
        assert saved["key"] == spec.key and saved["curve"]["explored_m2"][-1] == FREE_AREA_M2[spec.map]
    row = next(r for r in rows if r["key"] == "tiny/two_rooms|nearest|3|0.8|2")
    assert row["sim_time_s"] == "132.0" and row["completed"] == "True" and row["t99"] == ""
    assert row["distance_total_m"] == "33.0" and row["distance_max_m"] == "12.0" and row["t80"] == "66.0"

    before = (cfg.out_dir / RESULTS_CSV).read_bytes()
    again = run_sweep(cfg, runner=failing_runner, progress=False)
    assert (again.ran, again.skipped, again.dropped_rows) == (0, len(specs), 0)
    assert (cfg.out_dir / RESULTS_CSV).read_bytes() == before


def test_a_torn_last_line_and_a_missing_run_are_repaired_and_completed(tmp_path):
    cfg = config(tmp_path, robots=(2,), comm_success=(0.8,))
    run_sweep(cfg, runner=fake_runner, progress=False)
    path = cfg.out_dir / RESULTS_CSV
    lines = path.read_text().splitlines(keepends=True)
    header, body = lines[0], lines[1:]
    missing, torn = body[2], body[-1]
    path.write_text(header + "".join(l for l in body[:-1] if l is not missing) + torn[: len(torn) // 2])

    rows, dropped = load_results(cfg.out_dir)
    assert dropped == 1 and len(rows) == len(body) - 2
    outcome = run_sweep(cfg, runner=fake_runner, progress=False)
    assert (outcome.ran, outcome.dropped_rows) == (2, 1)
    keys = Counter(r["key"] for r in raw_rows(cfg.out_dir))
    assert set(keys) == {s.key for s in expand(cfg)} and set(keys.values()) == {1}
    assert path.read_text().endswith("\n")


def test_a_row_whose_json_is_gone_is_run_again(tmp_path):
    cfg = config(tmp_path, maps=MAPS[:1], planners=("nearest",), robots=(2,), comm_success=(0.8,))
    run_sweep(cfg, runner=fake_runner, progress=False)
    (cfg.out_dir / RUNS_DIR / f"{expand(cfg)[1].safe_key}.json").unlink()
    outcome = run_sweep(cfg, runner=fake_runner, progress=False)
    assert (outcome.ran, outcome.dropped_rows) == (1, 1)
    assert Counter(r["key"] for r in raw_rows(cfg.out_dir)) == Counter(s.key for s in expand(cfg))


def test_parallel_jobs_give_the_same_rows_as_one_job(tmp_path):
    serial = config(tmp_path, "serial", robots=(2,))
    parallel = config(tmp_path, "parallel", robots=(2,), jobs=2)
    run_sweep(serial, runner=fake_runner, progress=False)
    run_sweep(parallel, runner=fake_runner, progress=False)
    a, b = raw_rows(serial.out_dir), raw_rows(parallel.out_dir)
    assert len(a) == len(b) == len(expand(serial))
    assert without_wall_clock(a) == without_wall_clock(b)


def test_a_run_that_raises_is_an_error_row_and_the_others_complete(tmp_path):
    cfg = config(tmp_path, maps=MAPS[:1], robots=(2,), comm_success=(0.8,), jobs=2)
    outcome = run_sweep(cfg, runner=failing_runner, progress=False)
    assert (outcome.ran, outcome.failed) == (6, 1)
    rows = {r["key"]: r for r in raw_rows(cfg.out_dir)}
    bad = rows.pop("tiny/two_rooms|slow|2|0.8|1")
    assert bad["completed"] == "False" and bad["sim_time_s"] == ""
    assert bad["termination_reason"] == "error: RuntimeError: planner exploded second line of the message"
    assert all(r["completed"] == "True" for r in rows.values())
    assert run_sweep(cfg, runner=fake_runner, progress=False).ran == 0  # recorded, not silently retried
    retried = run_sweep(cfg, runner=fake_runner, progress=False, retry_errors=True)
    assert (retried.ran, retried.dropped_rows) == (1, 1)
    rows = raw_rows(cfg.out_dir)
    assert len(rows) == 6 and all(r["completed"] == "True" for r in rows)


def test_metrics_missing_a_field_become_an_error_row(tmp_path):
    cfg = config(tmp_path, maps=MAPS[:1], planners=("nearest",), robots=(2,), comm_success=(0.8,), seeds=2)
    assert run_sweep(cfg, runner=incomplete_runner, progress=False).failed == 1
    reason = {r["seed"]: r["termination_reason"] for r in raw_rows(cfg.out_dir)}
    assert "without curve" in reason["0"] and reason["1"] == "explored"


def test_an_interrupt_keeps_the_finished_rows_and_a_rerun_completes(tmp_path):
    cfg = config(tmp_path, maps=MAPS[:1], planners=("nearest",), robots=(2,), comm_success=(0.8,), seeds=4)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(cfg, runner=interrupted_runner, progress=False)
    assert [r["seed"] for r in raw_rows(cfg.out_dir)] == ["0", "1"]
    outcome = run_sweep(cfg, runner=fake_runner, progress=False)
    assert (outcome.ran, outcome.skipped) == (2, 2)
    assert sorted(r["seed"] for r in raw_rows(cfg.out_dir)) == ["0", "1", "2", "3"]


def test_resuming_with_another_time_limit_is_refused(tmp_path):
    cfg = config(tmp_path, maps=MAPS[:1], planners=("nearest",), robots=(2,), comm_success=(0.8,), seeds=1)
    run_sweep(cfg, runner=fake_runner, progress=False)
    with pytest.raises(MjexploreError, match="time limit"):
        run_sweep(config(tmp_path, maps=MAPS[:1], planners=("nearest",), robots=(2,), comm_success=(0.8,),
                         seeds=1, time_limit_s=90.0), runner=fake_runner, progress=False)


def test_the_report_has_the_tables_and_both_figures(tmp_path):
    cfg = config(tmp_path, robots=(2, 3, 4), comm_success=(0.8, 0.6))
    outcome = run_sweep(cfg, runner=failing_runner, progress=False)
    assert outcome.summary == cfg.out_dir / "summary.md"
    text = outcome.summary.read_text()
    # seeds 0, 1, 2: mean 100 + 10 * robots + 1, sample std 1; 'slow' is 5 s slower and fails seed 1 in every
    # cell, leaving seeds 0 and 2: mean 100 + 10 * robots + 6, std sqrt(2).
    assert "| tiny/two_rooms | **nearest** | 3 | 0.8 | 3 | 0 (0%) | 131.0 ± 1.0 | 100.0% | 33.0 |" in text
    assert "| tiny/two_rooms | slow | 3 | 0.6 | 3 | 1 (33%) | 136.0 ± 1.4 |" in text
    assert "| tiny/two_rooms | slow | 2 | 0.8 | 3 | 1 (33%) | 126.0 ± 1.4 |" in text
    assert "| tiny/room5 | 9.0 | 4 | nearest (141.0 s) | nearest (141.0 s) |" in text
    assert "| error: RuntimeError: planner exploded second line of the message | 12 |" in text
    assert "tiny/two_rooms, 3 robots, comm 0.8" in text  # Figure 9: largest free area, middle team size
    for name in ("fig8_completion_time.png", "fig9_explored_area.png"):
        data = (cfg.out_dir / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 5000


def test_the_command_line_reports_bad_input_in_one_line(tmp_path, capsys):
    base = ["--planners", "nearest", "--out", str(tmp_path / "cli"), "--seeds", "1"]
    assert main(["--maps", "tiny/two_rooms", "--jobs", "0", *base]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjexplore: error: jobs") and err.count("\n") == 1
    assert main(["--maps", "no-such-map", *base]) == 2
    assert "no such map" in capsys.readouterr().err
    assert not (tmp_path / "cli" / RESULTS_CSV).exists()


# Runs `python -m mjexplore.experiments.sweep`'s main with a slow fake in place of the real episode.
FAKE_EXPLORE_MAIN = """
import sys, time
sys.path.insert(0, {tests_dir!r})
from test_sweep import fake_runner
import mjexplore.experiments.runs as runs
runs.run_episode = lambda spec: (time.sleep(0.3), fake_runner(spec))[1]
from mjexplore.experiments.sweep import main
sys.exit(main(sys.argv[1:]))
"""


def kill_after_first_row_then_resume(command: list[str], out, seeds: int) -> None:
    """Start the sweep, SIGKILL it once results.csv has a row, run it again, check each run is there once."""
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / RESULTS_CSV).exists() and len(raw_rows(out)) >= 1:
                break
            time.sleep(0.02)
        assert (out / RESULTS_CSV).exists() and len(raw_rows(out)) >= 1
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    assert len(raw_rows(out)) < seeds, "the sweep finished before it could be killed"
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["skipped"] >= 1
    keys = Counter(r["key"] for r in raw_rows(out))
    assert keys == Counter(f"tiny/two_rooms|nearest|2|0.8|{s}" for s in range(seeds))
    assert (out / "summary.md").exists()


def sweep_flags(out, seeds: int) -> list[str]:
    return ["--maps", "tiny/two_rooms", "--planners", "nearest", "--robots", "2", "--comm-success", "0.8",
            "--seeds", str(seeds), "--out", str(out), "--jobs", "1", "--time-limit", "60", "--no-progress"]


def test_a_killed_sweep_resumes_with_each_run_once(tmp_path):
    out = tmp_path / "killed"
    script = FAKE_EXPLORE_MAIN.format(tests_dir=os.path.dirname(os.path.abspath(__file__)))
    kill_after_first_row_then_resume([sys.executable, "-c", script, *sweep_flags(out, 5)], out, seeds=5)


@pytest.mark.slow
def test_a_killed_real_sweep_resumes_with_each_run_once(tmp_path):
    out = tmp_path / "real"
    kill_after_first_row_then_resume([sys.executable, "-m", "mjexplore.experiments.sweep", *sweep_flags(out, 2)], out, seeds=2)


def test_a_noisy_sweep_records_its_noise_and_refuses_another(tmp_path):
    from mjexplore.experiments.runs import CONDITIONS_JSON, NoisyRunner

    cfg = SweepConfig(maps=("tiny/room5",), planners=("nearest",), robots=(1,), comm_success=(0.8,), seeds=1,
                      time_limit_s=60.0, out_dir=tmp_path / "noisy")
    outcome = run_sweep(cfg, NoisyRunner(range_sigma_m=0.05, dropout_prob=0.2), progress=False)
    assert outcome.ran == 1 and outcome.failed == 0
    assert json.loads((cfg.out_dir / CONDITIONS_JSON).read_text()) == {
        "lidar_noise": {"range_sigma_m": 0.05, "dropout_prob": 0.2}}
    run = json.loads(next((cfg.out_dir / RUNS_DIR).glob("*.json")).read_text())
    noise = run["config"]["sim"]["lidar_noise"]
    assert noise["range_sigma_m"] == 0.05 and noise["dropout_prob"] == 0.2  # the runs really were noisy
    with pytest.raises(MjexploreError, match="made under"):
        run_sweep(cfg, NoisyRunner(range_sigma_m=0.1), progress=False)
    with pytest.raises(MjexploreError, match="made under"):
        run_sweep(cfg, progress=False)  # noise-free runs do not join a noisy folder either
    assert NoisyRunner().conditions() == {}  # no noise: interchangeable with a plain sweep


def test_a_full_comm_sweep_links_every_planner_and_records_it(tmp_path):
    from mjexplore.experiments.runs import CONDITIONS_JSON, NoisyRunner

    cfg = SweepConfig(maps=("tiny/room5",), planners=("nearest",), robots=(2,), comm_success=(1.0,), seeds=1,
                      time_limit_s=60.0, out_dir=tmp_path / "full")
    assert run_sweep(cfg, NoisyRunner(full_comm=True), progress=False).failed == 0
    assert json.loads((cfg.out_dir / CONDITIONS_JSON).read_text()) == {"full_comm": True}
    run = json.loads(next((cfg.out_dir / RUNS_DIR).glob("*.json")).read_text())
    assert run["config"]["comm"]["full"] is True  # nearest frontier, not only the teacher, had full comm
    with pytest.raises(MjexploreError, match="made under"):
        run_sweep(cfg, progress=False)  # range-limited runs do not join it
    from mjexplore.experiments.sweep import main

    out = tmp_path / "cli"
    assert main(sweep_flags(out, 1) + ["--full-comm"]) == 0
    assert json.loads((out / CONDITIONS_JSON).read_text()) == {"full_comm": True}


def test_noisy_runs_do_not_join_a_plain_sweep_folder(tmp_path):
    from mjexplore.experiments.runs import NoisyRunner

    cfg = config(tmp_path, seeds=1, planners=("nearest",), robots=(2,), comm_success=(0.8,), maps=("tiny/room5",))
    run_sweep(cfg, fake_runner, progress=False)
    with pytest.raises(MjexploreError, match="made under"):
        run_sweep(cfg, NoisyRunner(dropout_prob=0.2), progress=False)
    with pytest.raises(MjexploreError, match="dropout"):
        NoisyRunner(dropout_prob=2.0)
