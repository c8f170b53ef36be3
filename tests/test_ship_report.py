"""The ship pipeline (teacher -> physics stage -> students -> checkpoints + cards) and the results report, tiny."""

import dataclasses
import json

import pytest
import yaml

from mjexplore.errors import MjexploreError
from mjexplore.policies.checkpoint import load_actor, load_students
from mjexplore.experiments.sweep import load_results
from mjexplore.experiments.results import (ReportConfig, check_unseen, label, restore_all, run_all, sweeps,
                                          write_results)
from mjexplore.experiments import report_data
from mjexplore.experiments.runs import SweepConfig, read_results_csv, spec_of, write_results_csv
from mjexplore.learning.ship import ShipPlan, ship
from test_train_sac import TINY

TEACHER = {k: list(v) if isinstance(v, tuple) else v for k, v in TINY.items()} | dict(
    total_env_steps=8, demo_planner="nearest", demo_episodes=1, bc_updates=2, eval_every=2, eval_episodes=1,
    env=TINY["env"] | {"explore": TINY["env"]["explore"] | {"kinematic": {"scan_mode": "distance", "scan_distance_m": 0.25}}})
STUDENT = dict(views_per_record=1, batch_size=4, seq_len=2, max_epochs=1, patience=1, eval_episodes=1,
               time_limit_s=120, max_decisions=12, student_conv_channels=[4, 4, 4, 4], student_fc_dim=16,
               student_rnn_hidden=8, student_tconv_channels=[4, 4, 4, 4], student_conv_width=4)


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    root = tmp_path_factory.mktemp("ship")
    (root / "teacher.yaml").write_text(yaml.safe_dump(TEACHER))
    (root / "student.yaml").write_text(yaml.safe_dump(STUDENT))
    plan = ShipPlan(work=root / "work", out=root / "checkpoints", teams=(2,), variants=(1,),
                    teacher_config=root / "teacher.yaml", physics_steps=2, student_config=root / "student.yaml")
    cards = ship(plan)
    return root, plan, cards


def test_ship_writes_loadable_checkpoints_with_cards(shipped):
    root, plan, cards = shipped
    ck = plan.out
    assert load_actor(ck / "mrsac-2robots.pt", n_robots=2).config.n_robots == 2
    assert len(load_students(ck / "student-v1-2robots.pt", n_robots=2)) == 2
    card = json.loads((ck / "mrsac-2robots.json").read_text())
    assert [s["backend"] for s in card["stages"]] == ["kinematic", "physics"]  # physics is the final stage
    assert card["stages"][0]["maps"] == ["tiny/four_rooms"] and card["stages"][0]["imitation_updates"] == 2
    assert card["stages"][1]["validation_curve"], "the physics stage validates on physics"
    assert {"hardware", "validation"} <= set(card) and card["stages"][0]["seed"] == TINY["seed"]
    text = (ck / "MODEL_CARD.md").read_text()
    assert "mrsac-2robots.pt" in text and "student-v1-2robots.pt" in text
    # Everything is done: a second call trains nothing and ships the same files.
    before = (ck / "mrsac-2robots.pt").read_bytes()
    assert [c["file"] for c in ship(plan)] == [c["file"] for c in cards]
    assert (ck / "mrsac-2robots.pt").read_bytes() == before


def test_report_runs_every_part_and_writes_results(shipped, tmp_path):
    root, plan, _ = shipped
    ck = plan.out
    config = ReportConfig(
        maps=("tiny/offices",), robots=(2,), comm_success=(0.8,), seeds=1, time_limit_s=120.0,
        classic=("nearest", "infogain"), learned_baselines=(),
        students=(f"student={ck}/student-v1-{{n}}robots.pt",), teacher=f"mrsac={ck}/mrsac-{{n}}robots.pt",
        teacher_baselines=("nearest",), noise_map="tiny/offices", noise_robots=2, noise_seeds=1, range_noise_m=(0.05,), dropout=(0.2,), jobs=1,
        work=str(tmp_path / "work"), docs=str(tmp_path / "docs"), checkpoints=str(ck),
        table1={"robots": [2], "variants": [1], "map": "tiny/four_rooms", "runs": 2})
    # Table 1's cell trained and run already (tests/test_dagger.py trains them): the report reads it.
    (tmp_path / "work" / "table1").mkdir(parents=True)
    (tmp_path / "work" / "table1" / "table1.csv").write_text(
        "robots,variant,run,completed,sim_time_s,coverage\n2,1,0,True,50.0,0.99\n2,1,1,False,120.0,0.8\n")
    check_unseen(config)
    with pytest.raises(MjexploreError, match="Table 1's map 'tiny/offices' is a test map"):
        check_unseen(dataclasses.replace(config, table1=dataclasses.replace(config.table1, map="tiny/offices")))
    assert "dmedrl" in sweeps(ReportConfig())["main"][0].planners  # the paper's learned baseline, by default
    with pytest.raises(MjexploreError, match="used to train"):
        check_unseen(dataclasses.replace(config, maps=("tiny/four_rooms",)))
    run_all(config, progress=False)
    text = write_results(config).read_text()
    for needle in ("| 1 | 2 | GRU | 3 | 2 | 50.0 (1/2) |", "1 of 1 (team size, variant) cells are done",
                   "Each cell is one training run (seed 0) of 4 iterations of 8 episodes",
                   "| tiny/offices | 2 | 0.8 |", "student-v1", "mrsac (full comm)", "beats both in ", "σ = 0.05 m",
                   "dropout 20%", "## Learning curves", "## The MR-SAC teacher, with full communication",
                   "| student-v1 | 2 | ", "| mrsac (full comm) | all | ", "cells meeting every target"):
        assert needle in text, needle
    # The teacher has its own table (beside nearest with full comm), never the comm columns.
    completion_header = next(line for line in text.splitlines() if line.startswith("| map | robots | comm |"))
    assert "mrsac" not in completion_header
    assert "| tiny/offices | 2 | 0.8 | " not in text.split("## The MR-SAC teacher")[1]
    assert json.loads((tmp_path / "work" / "teacher" / "conditions.json").read_text()) == {"full_comm": True}
    assert (tmp_path / "docs" / "data" / "teacher.conditions.json").exists()
    full_comm, _ = load_results(tmp_path / "work" / "teacher")
    assert {r["planner"] for r in full_comm} == {config.teacher, "nearest"} and {r["comm_success"] for r in full_comm} == {1.0}
    assert "| tiny/offices | 2 | 0.8 | 1 |" in (tmp_path / "docs" / "data" / "paired-student-v1.md").read_text()
    assert (tmp_path / "docs" / "data" / "main.csv").read_text() == (tmp_path / "work" / "main" / "results.csv").read_text()
    rows, _ = load_results(tmp_path / "work" / "main")
    assert len(rows) == 3 and all(r["completed"] and r["sim_time_s"] > 5 for r in rows)  # the robots had to drive
    # Rewritten from the runs with a config that asks for more seeds: the text counts the runs made.
    text = write_results(dataclasses.replace(config, seeds=10, noise_seeds=10)).read_text()
    assert "(teacher: full comm), 1 seeds." in text and "seeds per cell: 1;" in text
    more = dataclasses.replace(config, table1=dataclasses.replace(config.table1, variants=(1, 4)))
    assert "1 of 2 (team size, variant) cells are done" in write_results(more).read_text()  # the missing counted
    # Table 1's runs remember what they were made with; a report with another protocol, or one that cannot run,
    # is refused before any sweep.
    for change, match in (({"map": "tiny/two_rooms"}, "another map"), ({"runs": 3}, "another runs"),
                          ({"dagger_config": str(tmp_path / "none.yaml")}, "cannot read config"),
                          ({"variants": (13,)}, "variants are 1-12")):
        with pytest.raises(MjexploreError, match=match):
            check_unseen(dataclasses.replace(config, table1=dataclasses.replace(config.table1, **change)))
    table1_csv = (tmp_path / "work" / "table1" / "table1.csv").read_text()
    assert (tmp_path / "docs" / "data" / "table1.csv").read_text() == table1_csv
    for fig in ("fig8_completion_time.png", "fig9_explored_area.png", "learning_curves.png"):
        assert (tmp_path / "docs" / "figures" / fig).stat().st_size > 1000
    # A fresh clone: its work folders, restored from docs/data, give the same report and run nothing again ...
    report = write_results(config).read_text()
    fresh = dataclasses.replace(config, work=str(tmp_path / "fresh"))
    restore_all(fresh)
    assert write_results(fresh).read_text() == report
    assert json.loads((tmp_path / "docs" / "data" / "main.figures.json").read_text())["curves"]  # Figure 9's runs
    run_all(fresh, progress=False)
    restored = [json.loads(p.read_text()) for p in (tmp_path / "fresh" / "main" / "runs").glob("*.json")]
    assert len(restored) == 3 and all("restored_from" in m for m in restored)
    # ... but the rows of a learned planner whose checkpoint changed since are run again, and only those.
    record = tmp_path / "fresh" / "main" / "checkpoints.json"
    hashes = json.loads(record.read_text())
    assert list(hashes) == [f"{config.students[0]}|2"]
    record.write_text(json.dumps({k: "0" * 64 for k in hashes}))
    run_all(fresh, progress=False)
    rows, _ = load_results(tmp_path / "fresh" / "main")
    again = {r["planner"]: "restored_from" not in json.loads(p.read_text()) for r in rows
             for p in [tmp_path / "fresh" / "main" / "runs" / f"{spec_of(r).safe_key}.json"]}
    assert again == {"nearest": False, "infogain": False, config.students[0]: True}
    assert json.loads(record.read_text()) == hashes
    # Committed without Figure 9's curves: the runs of its cell are left to run again, the other sweeps restored.
    (tmp_path / "docs" / "data" / "main.figures.json").unlink()
    bare = dataclasses.replace(config, work=str(tmp_path / "bare"))
    restore_all(bare)
    assert load_results(tmp_path / "bare" / "main")[0] == [] and load_results(tmp_path / "bare" / "teacher")[0]
    # Of two cells, only Figure 9's (the highest comm rate) is left to run again.
    two = tmp_path / "two-cells"
    rows = read_results_csv(tmp_path / "docs" / "data" / "main.csv")
    more = [dict(r, comm_success=0.6, key=r["key"].replace("|0.8|", "|0.6|")) for r in rows]
    write_results_csv(two / "main.csv", rows + more)
    sweep = dataclasses.replace(sweeps(config)["main"][0], out_dir=two / "work")
    assert report_data.restore(sweep, "main", two, figure9=True) == len(more)
    assert {r["comm_success"] for r in load_results(two / "work")[0]} == {0.6}
    assert report_data.restore(sweep, "main", two, figure9=True) == 0  # a folder with rows is never overwritten
    # A record that does not name a planner's checkpoint (or names another) has its rows run again.
    (two / "work" / "checkpoints.json").write_text("{}")
    assert report_data.drop_stale(sweep, "main") == sum(r["planner"] == config.students[0] for r in more)
    (two / "work" / "checkpoints.json").write_text("[1]")
    with pytest.raises(MjexploreError, match="not a checkpoint record"):
        report_data.drop_stale(sweep, "main")


def test_labels_name_the_variants():
    assert label("student") == "student-v1"
    assert label("student=checkpoints/student-v6-{n}robots.pt") == "student-v6"
    assert label("mrsac") == "mrsac (full comm)" and label("nearest") == "nearest"


def test_ship_refuses_a_finished_run_made_with_another_config(shipped):
    root, plan, _ = shipped
    changed = dict(TEACHER, lr_actor=1e-3)
    (root / "teacher2.yaml").write_text(yaml.safe_dump(changed))
    with pytest.raises(MjexploreError, match="finished with another config.*lr_actor"):
        ship(dataclasses.replace(plan, teacher_config=root / "teacher2.yaml"))


def test_a_finished_stage_stored_with_the_flat_kinematic_keys_is_reused(tmp_path):
    """Stage folders finished before the kinematic options nested hold ``kinematic_scan_*`` flat in config.json."""
    from mjexplore.learning.config import SacConfig
    from mjexplore.learning.ship import _done

    config = SacConfig(env={"explore": {"kinematic": {"scan_mode": "distance", "scan_distance_m": 0.25}}}).to_dict()
    env, explore = config["env"], config["env"]["explore"]  # as stored before the env options nested
    flat = {k: v for k, v in config.items() if k != "env"} | {k: explore[k] for k in (
        "backend", "event", "time_limit_s")} | {k: env[k] for k in ("max_decisions", "reward", "explore_bonus_s")} | {
        "comm_success": explore["comm"]["success_prob"], "kinematic_scan_mode": "distance",
        "kinematic_scan_distance_m": 0.25}
    (tmp_path / "summary.json").write_text("{}")
    (tmp_path / "config.json").write_text(json.dumps(flat))
    assert _done(tmp_path, config)
    (tmp_path / "config.json").write_text(json.dumps(flat | {"kinematic_scan_distance_m": 1.0}))
    with pytest.raises(MjexploreError, match=r"finished with another config \(env.explore.kinematic.scan_distance_m\)"):
        _done(tmp_path, config)


def test_the_learning_figure_draws_dme_drl_beside_the_teacher(tmp_path):
    from mjexplore.experiments.results import _learning_figure

    teacher = {"kind": "mrsac", "robots": 3, "stages": [
        {"backend": "event", "training_curve": [{"env_steps": "10", "episode_reward": "-5"}],
         "validation_curve": [{"env_steps": "10", "completion_time_s": "300"}]}]}
    dmedrl = {"kind": "dmedrl", "robots": 3, "validation_curve": [
        {"episode": "10", "updates": "5", "val_completion_time_s": "700"},
        {"episode": "20", "updates": "9", "val_completion_time_s": "650"}]}
    assert _learning_figure([teacher, dmedrl], tmp_path / "a.png") and _learning_figure([teacher], tmp_path / "b.png")
    import cv2

    assert cv2.imread(str(tmp_path / "a.png")).shape[1] > cv2.imread(str(tmp_path / "b.png")).shape[1]  # 4th panel


def test_a_teacher_trained_by_dagger_draws_with_the_imitation_runs(tmp_path, monkeypatch):
    from mjexplore.experiments.results import _learning_figure

    import matplotlib.pyplot as plt

    sac_teacher = {"kind": "mrsac", "robots": 3, "stages": [
        {"backend": "event", "training_curve": [{"env_steps": "10", "episode_reward": "-5"}],
         "validation_curve": [{"env_steps": "10", "completion_time_s": "300"}]}]}
    dagger_teacher = {"kind": "mrsac", "trainer": "dagger", "robots": 4, "dagger_config": {},
                      "validation_curve": [{"epoch": "1", "val_completion_time_s": "600"},
                                           {"epoch": "2", "val_completion_time_s": "450"}]}
    legends, close = [], plt.close

    def recording_close(fig):  # the legend of every panel, read as the figure is closed
        legends.append([[t.get_text() for t in ax.get_legend().get_texts()] if ax.get_legend() else []
                        for ax in fig.axes])
        close(fig)

    monkeypatch.setattr(plt, "close", recording_close)
    assert _learning_figure([sac_teacher, dagger_teacher], tmp_path / "a.png")
    assert legends[0][1] == ["3 robots, event"] and legends[0][2] == ["teacher, 4 robots, DAgger"]


def test_a_planners_rules_revision_is_part_of_its_record(monkeypatch, tmp_path):
    """Rows of a learned planner whose rules around the network changed (its `rules_revision`) run again, as when
    its checkpoint changes; a revision 0 keeps the bare checkpoint hash (records made before revisions hold)."""
    from mjexplore.fileio import sha256_file
    from mjexplore.policies.planners import MrSacPlanner, StudentPlanner, checkpoint_for

    sweep = SweepConfig(maps=("tiny/offices",), planners=("mrsac", "student"), robots=(3,), out_dir=tmp_path)
    hashes = report_data.checkpoint_hashes(sweep)
    assert hashes["student|3"] == sha256_file(checkpoint_for(None, "student", 3))
    assert StudentPlanner.rules_revision == 0
    assert hashes["mrsac|3"] == f"{sha256_file(checkpoint_for(None, 'mrsac', 3))}+rules={MrSacPlanner.rules_revision}"
    monkeypatch.setattr(MrSacPlanner, "rules_revision", MrSacPlanner.rules_revision + 1)
    after = report_data.checkpoint_hashes(sweep)
    assert after["mrsac|3"] != hashes["mrsac|3"] and after["student|3"] == hashes["student|3"]
