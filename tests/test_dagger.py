"""Imitation by DAgger: the frontier feature layers say what the classic planners weigh, labels are the expert's
frontier on the robot's own candidates, the sparse dataset gives back the inputs the students saw, a run trains,
resumes exactly, refuses a changed config, and its students explore through ``--planner student``."""

import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from mjexplore.app.cli import main as cli_main
from mjexplore.decision.features import FEATURE_LAYERS, feature_layers, frontier_values
from mjexplore.decision.observation import FRONTIER_LAYER
from mjexplore.decision.selectors.infogain import InformationGain
from mjexplore.errors import MjexploreError
from mjexplore.learning.config import load_config
from mjexplore.learning.csvlog import read_rows
from mjexplore.learning.dagger import (DaggerConfig, DaggerSelector, dagger, expert_pixel, iteration_checkpoint,
                                      labels_collected)
from mjexplore.learning.imitation_data import ImitationData, chunk_arrays, load_chunk, save_chunk
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.checkpoint import load_students
from mjexplore.policies.planners import StudentPlanner
from mjexplore.policies.registry import make_selector
from mjexplore.policies.student import Student, StudentConfig
from mjexplore.world.builder import build_world

SMOKE = load_config("mjexplore/learning/configs/dagger_smoke.yaml", DaggerConfig)
SLIM3 = dataclasses.replace(SMOKE, robots=3).student_config()
"""Slim students for a team of 3."""


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _view_with_frontiers(robots: int = 3, map_name: str = "tiny/offices"):
    """A mid-mission view of robot 0 with several frontiers and a teammate's goal known."""
    world = build_world(resolve_map(map_name), robots, seed=1)
    exp = Exploration(world, InformationGain(), ExploreConfig(backend="event", time_limit_s=60.0), seed=1)
    exp.decide()
    exp.run_until_decision()
    exp.decide()
    return exp, exp.view(0)


def test_feature_values_rank_as_the_planners_weigh():
    exp, view = _view_with_frontiers()
    assert len(view.frontiers) >= 2
    values = frontier_values(view, 2.0)
    assert values.shape == (len(view.frontiers), len(FEATURE_LAYERS))
    assert ((values >= 0) & (values <= 1)).all()
    cost, mate, gain, sep, claimed = values.T
    # Normalised by the largest: the farthest frontier at 1, the order of the path costs kept.
    assert cost.max() == pytest.approx(1.0)
    assert (np.argsort(cost, kind="stable") == np.argsort(view.path_cost_m, kind="stable")).all()
    assert gain.max() == pytest.approx(1.0)
    np.testing.assert_array_equal(claimed, view.claimed(2.0))
    # The teammates' costs are those of the nearest known teammate, on the robot's own scale.
    known = [j for j in view.others() if np.isfinite(view.teammate_xy[j]).all()]
    expect = np.minimum(view.costs_from(view.teammate_xy[known]) / np.max(view.path_cost_m), 1.0)
    np.testing.assert_allclose(mate, expect, rtol=1e-3)  # float16
    anchors = view.teammate_anchors()
    d = np.linalg.norm(view.centres_xy[:, None] - anchors[None], axis=-1).min(axis=1)
    np.testing.assert_allclose(sep, np.minimum(d / view.max_range_m, 1.0), rtol=1e-3)


def test_feature_layers_sit_on_frontier_pixels_only():
    exp, view = _view_with_frontiers()
    planner = StudentPlanner(students=[Student(SLIM3)] * 3, commit=False)
    cand = planner.candidates(view)
    assert cand.features.shape == (len(FEATURE_LAYERS), 100, 100)
    off = cand.obs.layers[FRONTIER_LAYER] == 0
    assert not cand.features[:, off].any()
    # Of several frontiers in one pixel the first (largest) one's values, as the action mask takes it.
    values = frontier_values(view, 2.0)
    for px, k in cand.pixel_to_frontier.items():
        np.testing.assert_allclose(cand.features[:, px // 100, px % 100], values[k])
    np.testing.assert_array_equal(feature_layers(view, cand.obs, 2.0), cand.features)


def test_labels_are_the_experts_frontier_and_the_dataset_gives_back_the_inputs():
    exp, view = _view_with_frontiers()
    students = StudentPlanner(students=[Student(SLIM3)] * 3, commit=False)
    students.reset(3, np.random.default_rng(0))
    expert = InformationGain()
    sel = DaggerSelector(expert, students, beta=1.0, rng=np.random.default_rng(0), episode=5)
    sel.reset(3, np.random.default_rng(0))
    goal = sel.choose(view)
    assert goal == expert.choose(view)  # beta 1: the expert's goal is executed
    (sample,) = sel.decisions
    cand = students.candidates(view)
    assert sample.label == expert_pixel(cand, goal) and sample.weight == 1.0
    k = cand.pixel_to_frontier[sample.label]
    assert np.linalg.norm(cand.frontier_xy[k] - np.asarray(goal.xy)) < 1.0
    data = ImitationData.concat([chunk_arrays(sel.decisions)] * 2, 3)
    x = data.observations(np.array([1]))[0]
    np.testing.assert_array_equal(x[:7], cand.obs.layers)
    np.testing.assert_array_equal(x[7:], cand.features)  # float16 values, as acting computes them
    assert data.masks(np.array([0]))[0].tolist() == cand.mask.tolist()
    assert [s.tolist() for s in data.sequences([0])] == [[0, 1]]  # one (episode, robot) sequence, in step order
    assert data.sequences([1]) == []


def test_chunks_round_trip(tmp_path):
    exp, view = _view_with_frontiers()
    students = StudentPlanner(students=[Student(SLIM3)] * 3, commit=False)
    students.reset(3, np.random.default_rng(0))
    sel = DaggerSelector(InformationGain(), students, 1.0, np.random.default_rng(0), 0)
    sel.reset(3, np.random.default_rng(0))
    for i in range(3):
        sel.choose(exp.view(i))
    arrays = chunk_arrays(sel.decisions)
    save_chunk(tmp_path / "c.npz", arrays)
    back = load_chunk(tmp_path / "c.npz")
    for key, value in arrays.items():
        np.testing.assert_array_equal(back[key], value)


def test_smoke_run_resumes_exactly_and_its_students_explore(tmp_path):
    whole = dagger(SMOKE, tmp_path / "whole")
    assert whole.iterations == 2 and whole.samples > 0
    part = dagger(SMOKE, tmp_path / "part", max_iterations_here=1)
    assert part.iterations == 1
    # Resumed with its missions on two worker processes: the same data, weights and scores as in one process.
    resumed = dagger(dataclasses.replace(SMOKE, workers=2), tmp_path / "part", resume=True)
    assert resumed.iterations == 2 and resumed.samples == whole.samples
    a = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=True)
    for key in a["students"][0]:
        torch.testing.assert_close(a["students"][0][key], b["students"][0][key], rtol=0, atol=0)
    # The resumed run kept each iteration's weights, as the uninterrupted one did.
    for k in (1, 2):
        kept_a = torch.load(iteration_checkpoint(tmp_path / "whole", k), weights_only=True)["students"][0]
        kept_b = torch.load(iteration_checkpoint(tmp_path / "part", k), weights_only=True)["students"][0]
        assert all(torch.equal(kept_a[key], kept_b[key]) for key in kept_a)
    rows = (tmp_path / "part" / "dagger_log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2"]
    scores = ["collect_completion_s", "samples", "train_loss", "val_completion_s", "val_completed"]
    assert ([{k: r[k] for k in scores} for r in read_rows(tmp_path / "part" / "dagger_log.csv")]
            == [{k: r[k] for k in scores} for r in read_rows(tmp_path / "whole" / "dagger_log.csv")])
    # Every iteration's weights are kept, the best iteration's equal to best.pt, each loadable as a planner.
    kept = sorted(p.name for p in (tmp_path / "whole" / "iterations").iterdir())
    assert kept == ["it_001.pt", "it_002.pt"]
    best = torch.load(tmp_path / "whole" / "best.pt", weights_only=True)
    same = torch.load(iteration_checkpoint(tmp_path / "whole", whole.best_iteration), weights_only=True)
    for key in best["students"][0]:
        torch.testing.assert_close(best["students"][0][key], same["students"][0][key], rtol=0, atol=0)
    assert len(load_students(iteration_checkpoint(tmp_path / "whole", 1), n_robots=2)) == 2
    # Shared: one network, stored once, handed to every robot by the student loader.
    students = load_students(tmp_path / "whole" / "best.pt", n_robots=2)
    assert len(students) == 2 and students[0] is students[1]
    assert students[0].config.n_feature_layers == len(FEATURE_LAYERS)
    stored = torch.load(tmp_path / "whole" / "best.pt", weights_only=True)
    assert stored["shared"] is True and len(stored["students"]) == 1
    planner = make_selector(f"student={tmp_path / 'whole' / 'best.pt'}")
    world = build_world(resolve_map("tiny/offices"), 2, seed=0)
    m = explore(Exploration(world, planner, ExploreConfig(backend="event", time_limit_s=120.0), seed=0))
    assert planner.commit is False and planner.uses_info_gain
    assert m["decisions"] > 0 and m["coverage"] > 0.5
    # Shipped with a card that says how it was trained.
    from mjexplore.learning.ship import ship_dagger

    (card,) = ship_dagger([tmp_path / "whole"], tmp_path / "ck")
    assert card["trainer"] == "dagger" and card["file"] == "student-v1-2robots.pt" and card["iterations"] == 2
    assert 0 < card["decisions_labelled"] <= whole.samples and len(card["validation_curve"]) == 2
    assert "imitates `infogain` by DAgger" in (tmp_path / "ck" / "MODEL_CARD.md").read_text()
    assert len(load_students(tmp_path / "ck" / "student-v1-2robots.pt", n_robots=2)) == 2
    # RUN@N ships the weights the run kept after iteration N, and the card says so.
    (card,) = ship_dagger([f"{tmp_path / 'whole'}@1"], tmp_path / "ck1")
    assert card["shipped_iteration"] == 1 and card["best_iteration"] == whole.best_iteration
    log = read_rows(tmp_path / "whole" / "dagger_log.csv")
    assert card["shipped_validation_completion_time_s"] == float(log[0]["val_completion_s"])
    # The card says what iteration 1's weights learned from, beside the whole run's totals.
    assert card["shipped_updates"] == int(log[0]["updates"]) < card["updates"]
    first_labels = labels_collected(tmp_path / "whole", 1)
    assert 0 < card["shipped_decisions_labelled"] == first_labels < card["decisions_labelled"]
    assert f"trained on {first_labels} decisions" in (tmp_path / "ck1" / "MODEL_CARD.md").read_text()
    first = torch.load(iteration_checkpoint(tmp_path / "whole", 1), weights_only=True)["students"][0]
    shipped = torch.load(tmp_path / "ck1" / "student-v1-2robots.pt", weights_only=True)["students"][0]
    assert all(torch.equal(first[k], shipped[k]) for k in first)
    assert "shipped: iteration 1, " in (tmp_path / "ck1" / "MODEL_CARD.md").read_text()
    (last,) = ship_dagger([f"{tmp_path / 'whole'}@2/"], tmp_path / "ck1")
    assert last["shipped_iteration"] == 2 and last["shipped_updates"] == last["updates"]
    assert last["shipped_decisions_labelled"] == last["decisions_labelled"]
    # Weights past the log's iterations (left by an interrupted process) are refused.
    shutil.copy(iteration_checkpoint(tmp_path / "whole", 2), iteration_checkpoint(tmp_path / "whole", 3))
    for bad, match in ((f"{tmp_path / 'whole'}@3", "kept no weights of iteration 3"),
                       (f"{tmp_path / 'whole'}@x", "RUN@N names iteration N"),
                       (f"{tmp_path / 'whole'}@\u00b2", "RUN@N names iteration N")):
        with pytest.raises(MjexploreError, match=match):
            ship_dagger([bad], tmp_path / "ck2")


def test_missions_on_two_worker_processes_are_those_of_one():
    from mjexplore.learning.dagger import make_networks, validate
    from mjexplore.learning.dagger_missions import Mission, MissionRunner

    config = dataclasses.replace(SMOKE, validation_episodes=2)
    nets = make_networks(config)
    with MissionRunner(config, 2, make_networks) as runner:
        assert runner.pool is not None
        two = [validate(nets, config, runner), validate(None, config, runner)]
    assert runner.pool is None
    assert two == [validate(nets, config), validate(None, config)]
    with pytest.raises(ValueError, match="mission kind 'students'"):
        Mission("students", "tiny/offices", 0)


def test_a_run_can_start_from_trained_students_and_refuses_other_networks(tmp_path):
    first = dagger(SMOKE, tmp_path / "first", max_iterations_here=1)
    start = torch.load(first.checkpoint, weights_only=True)["students"][0]
    # No iteration made: the run's students are the ones it started from, not the seed's random ones.
    dagger(dataclasses.replace(SMOKE, init_students=str(first.checkpoint)), tmp_path / "tuned", max_iterations_here=0)
    tuned = torch.load(tmp_path / "tuned" / "checkpoint.pt", weights_only=True)
    assert tuned["iteration"] == 0 and tuned["dagger_config"]["init_students"] == str(first.checkpoint)
    # Recorded by hash as it was at the start: a resumed run keeps that record though the file has changed since.
    record = {"path": str(first.checkpoint), "sha256": hashlib.sha256(first.checkpoint.read_bytes()).hexdigest()}
    assert json.loads((tmp_path / "tuned" / "config.json").read_text())["starts_from"] == record
    dagger(SMOKE, tmp_path / "first", resume=True)  # its checkpoint.pt changes
    dagger(dataclasses.replace(SMOKE, init_students=str(first.checkpoint), iterations=1), tmp_path / "tuned",
           resume=True)
    assert json.loads((tmp_path / "tuned" / "config.json").read_text())["starts_from"] == record
    from mjexplore.learning.ship import dagger_card

    assert dagger_card(tmp_path / "tuned", tmp_path / "s.pt")["starts_from"] == record
    for key in start:
        torch.testing.assert_close(tuned["students"][0][key], start[key], rtol=0, atol=0)
    with pytest.raises(MjexploreError, match="init_students holds other students"):
        dagger(dataclasses.replace(SMOKE, init_students=str(first.checkpoint), variant=2), tmp_path / "other")


class _Counting(InformationGain):
    """Information gain that counts its calls."""

    calls = 0

    def choose(self, view):
        self.calls += 1
        return super().choose(view)


def _dagger_episode(label_fraction: float, beta: float = 0.0, seed: int = 3,
                    label_first_decisions: int = 0) -> tuple[DaggerSelector, _Counting]:
    from mjexplore.learning.dagger_missions import run_episode

    torch.manual_seed(0)
    expert = _Counting()
    students = StudentPlanner(students=[Student(SMOKE.student_config())] * 2, commit=False)
    sel = DaggerSelector(expert, students, beta, np.random.default_rng(seed), 0, label_fraction, seed,
                         label_first_decisions=label_first_decisions)
    run_episode(sel, "tiny/four_rooms", SMOKE, seed)
    return sel, expert


def test_a_label_fraction_asks_the_expert_less_and_leaves_the_students_states_as_they_were():
    full, full_expert = _dagger_episode(1.0)
    part, part_expert = _dagger_episode(0.4)
    # The students drove both episodes alike: the same decisions, in the same states.
    assert len(part.decisions) == len(full.decisions) >= 10
    for a, b in zip(full.decisions, part.decisions):
        np.testing.assert_array_equal(a.obs, b.obs)
        assert (a.robot, a.step) == (b.robot, b.step)
    labelled = [b.weight > 0 for b in part.decisions]
    assert 0 < sum(labelled) < len(labelled)
    # A labelled decision carries the label the expert gave with every decision labelled; the rest none.
    assert all(a.label == b.label for a, b, on in zip(full.decisions, part.decisions, labelled) if on)
    assert all(b.label == 0 for b, on in zip(part.decisions, labelled) if not on)
    # The expert was asked only for the labelled decisions (and for the decisions that record none).
    assert part_expert.calls < full_expert.calls and part_expert.calls >= sum(labelled)
    # The decisions the expert executes are all labelled, whatever the fraction.
    driven, _ = _dagger_episode(1.0, beta=1.0)
    driven_part, _ = _dagger_episode(0.1, beta=1.0)
    assert [(d.label, d.weight) for d in driven.decisions] == [(d.label, d.weight) for d in driven_part.decisions]


def test_labelling_only_the_first_decisions_labels_each_robots_opening_and_nothing_after():
    full, full_expert = _dagger_episode(1.0)
    opening, opening_expert = _dagger_episode(1.0, label_first_decisions=3)
    assert len(opening.decisions) == len(full.decisions) >= 10  # the students drove both alike
    for a, b in zip(full.decisions, opening.decisions):
        np.testing.assert_array_equal(a.obs, b.obs)
        assert (b.weight > 0) == (b.step < 3)  # each robot's first 3 decisions, whatever the other's count
        if b.step < 3:
            assert a.label == b.label
    assert {d.robot for d in opening.decisions if d.weight > 0} == {0, 1}
    assert opening_expert.calls < full_expert.calls
    # The expert's executed decisions stay labelled after the opening.
    driven, _ = _dagger_episode(1.0, beta=1.0)
    driven_opening, _ = _dagger_episode(1.0, beta=1.0, label_first_decisions=2)
    assert [(d.label, d.weight) for d in driven.decisions] == [(d.label, d.weight) for d in driven_opening.decisions]

    # An expert with a state of its own is still asked at every decision, its later answers unused.
    _Counting.stateless = False
    try:
        stateful, stateful_expert = _dagger_episode(1.0, label_first_decisions=3)
    finally:
        del _Counting.stateless
    assert stateful_expert.calls == full_expert.calls
    assert [(d.label, d.weight) for d in stateful.decisions] == [(d.label, d.weight) for d in opening.decisions]


@pytest.mark.parametrize("text, error", [
    ("label_first_decisions: -1\n", r"bad.yaml:1: .*label_first_decisions"),
    ("rehearse: runs/x\nrehearse_share: 0\n", r"bad.yaml:2: .*rehearse_share"),
    ("rehearse: runs/x\nrehearse_share: 1.5\n", r"bad.yaml:2: .*rehearse_share"),
    ("network: teacher\nlabel_first_decisions: 4\n", r"label_first_decisions.*is for students"),
])
def test_label_first_decisions_and_rehearse_share_are_refused_where_they_cannot_hold(tmp_path, text, error):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(MjexploreError, match=error):
        load_config(bad, DaggerConfig)


def test_a_run_without_the_experts_validation_logs_none_and_bad_fractions_are_refused(tmp_path):
    from mjexplore.learning.csvlog import read_rows
    from mjexplore.learning.ship import ship_dagger

    cheap = dataclasses.replace(SMOKE, iterations=1, beta0=0.0, label_fraction=0.5, validate_expert=False)
    run = dagger(cheap, tmp_path / "r")
    assert run.expert_completion_s is None and not (tmp_path / "r" / "expert_validation.json").exists()
    meta = json.loads((tmp_path / "r" / "data" / "iter_000.json").read_text())
    assert 0 < meta["labels"] < meta["samples"]
    assert read_rows(tmp_path / "r" / "dagger_log.csv")[0]["expert_val_completion_s"] == ""
    (card,) = ship_dagger([tmp_path / "r"], tmp_path / "ck")
    assert card["expert_validation_completion_time_s"] is None and card["decisions_labelled"] == meta["labels"]
    assert "the expert's: not scored" in (tmp_path / "ck" / "MODEL_CARD.md").read_text()
    # A score stored by the run is kept when a resumed run stops scoring the expert.
    dagger(dataclasses.replace(cheap, validate_expert=True), tmp_path / "s")
    dagger(dataclasses.replace(cheap, iterations=2), tmp_path / "s", resume=True)
    assert all(r["expert_val_completion_s"] != "" for r in read_rows(tmp_path / "s" / "dagger_log.csv"))
    bad = tmp_path / "bad.yaml"
    for value in ("0", "1.5", ".nan"):
        bad.write_text(f"label_fraction: {value}\n")
        with pytest.raises(MjexploreError, match=r"bad.yaml:1: .*label_fraction"):
            load_config(bad, DaggerConfig)
    bad.write_text("expert: random\nlabel_fraction: 0.5\n")  # its labels would shift with the calls it missed
    with pytest.raises(MjexploreError, match=r"label_fraction.*must be 1 for expert 'random'"):
        load_config(bad, DaggerConfig)


def test_a_run_from_before_the_newer_fields_resumes_with_their_defaults(tmp_path):
    whole = dagger(SMOKE, tmp_path / "whole")
    dagger(SMOKE, tmp_path / "run", max_iterations_here=1)
    ckpt = tmp_path / "run" / "checkpoint.pt"
    state = torch.load(ckpt, weights_only=True)
    for key in ("label_fraction", "validate_expert", "network", "teacher"):
        del state["dagger_config"][key]
    torch.save(state, ckpt)
    meta_path = tmp_path / "run" / "data" / "iter_000.json"
    meta = json.loads(meta_path.read_text())
    del meta["config"]["label_fraction"], meta["config"]["network"], meta["config"]["teacher"], meta["labels"]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(MjexploreError, match="config differs.*label_fraction"):
        dagger(dataclasses.replace(SMOKE, label_fraction=0.5, iterations=3), tmp_path / "run", resume=True)
    assert dagger(SMOKE, tmp_path / "run", resume=True).samples == whole.samples
    a = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)["students"][0]
    b = torch.load(ckpt, weights_only=True)["students"][0]
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
    from mjexplore.learning.dagger import labels_collected

    assert labels_collected(tmp_path / "run", 2) == labels_collected(tmp_path / "whole", 2)  # counted in the chunk
    # A chunk whose record says nothing of its config is another run's.
    (tmp_path / "fresh").mkdir()
    (tmp_path / "run" / "data").rename(tmp_path / "fresh" / "data")
    del meta["config"]
    (tmp_path / "fresh" / "data" / "iter_000.json").write_text(json.dumps(meta))
    with pytest.raises(MjexploreError, match="another config"):
        dagger(SMOKE, tmp_path / "fresh")


def test_soft_labels_spread_over_the_scored_candidates_by_their_completion_times():
    from mjexplore.learning.imitation_data import SOFT_WIDTH, soft_label

    px, p = soft_label([(9, -102.0), (5, -100.0), (7, -float("inf")), (None, -90.0)], tau=2.0)
    assert px.tolist() == [5, 9] and p.sum() == pytest.approx(1.0)  # the best first; no pixel, no probability
    assert p[0] / p[1] == pytest.approx(np.e)  # 2 s worse at tau 2 s: e times less likely
    assert soft_label([(5, -100.0), (9, -float("inf"))], 2.0) is None  # nothing to compare
    many = soft_label([(k, -float(k)) for k in range(12)], 1.0)
    assert many[0].tolist() == list(range(SOFT_WIDTH))  # the best ones kept
    # Two frontiers in one pixel: the pixel counts once, at its better score.
    px, p = soft_label([(3, -50.0), (4, -49.0), (3, -48.0)], tau=1.0)
    assert px.tolist() == [3, 4] and p[0] / p[1] == pytest.approx(np.e)


def test_a_dagger_run_with_rollout_soft_labels_trains_and_an_old_chunk_reads_as_hard(tmp_path):
    from mjexplore.learning.distill import plan_windows, window_loss
    from mjexplore.learning.imitation_data import SOFT_FIELDS

    cfg = dataclasses.replace(SMOKE, expert="rollout:2,end", soft_label_tau_s=5.0, iterations=1,
                              episodes_per_iteration=1, beta0=0.0, validate_expert=False)
    run = dagger(cfg, tmp_path / "r")
    chunk = load_chunk(tmp_path / "r" / "data" / "iter_000.npz")
    soft = chunk["soft_p"].sum(axis=1) > 0
    assert soft.any() and run.samples == len(soft)
    np.testing.assert_allclose(chunk["soft_p"][soft].sum(axis=1), 1.0, rtol=1e-5)
    # The hard label is the soft label's most likely pixel.
    best = chunk["soft_px"][soft, chunk["soft_p"][soft].argmax(axis=1)]
    assert (best == chunk["label"][soft]).all() and (chunk["weight"][soft] == 1).all()
    # Soft labels whose mass is all on the hard label give the hard labels' loss and gradients exactly.
    data = ImitationData.concat([chunk], 2)
    student = Student(SMOKE.student_config())
    window = next(w for w in plan_windows(data.sequences([0, 1]), 4, 4, np.random.default_rng(0))
                  if soft[w.index[w.valid]].any())

    def loss_and_grads(arrays):
        student.zero_grad()
        loss, *_ = window_loss(student, ImitationData.concat([arrays], 2), window, None)
        loss.backward()
        return loss.item(), [q.grad.clone() for q in student.parameters() if q.grad is not None]

    hard = loss_and_grads(dict(chunk, soft_p=np.zeros_like(chunk["soft_p"])))
    assert np.isfinite(loss_and_grads(chunk)[0]) and loss_and_grads(chunk)[0] != hard[0]
    halves = dict(chunk, soft_px=np.zeros_like(chunk["soft_px"]), soft_p=np.zeros_like(chunk["soft_p"]))
    halves["soft_px"][:, :2], halves["soft_p"][:, :2] = chunk["label"][:, None], 0.5  # the soft branch, same target
    same = loss_and_grads(halves)
    assert same[0] == hard[0] and all(torch.equal(a, b) for a, b in zip(same[1], hard[1]))
    # A chunk stored before soft labels reads as hard labels.
    old = tmp_path / "old.npz"
    save_chunk(old, {k: v for k, v in chunk.items() if k not in SOFT_FIELDS})
    assert not load_chunk(old)["soft_p"].any() and load_chunk(old)["soft_px"].shape == chunk["soft_px"].shape
    bad = tmp_path / "bad.yaml"
    for text, match in (("soft_label_tau_s: 5\n", r"bad.yaml:1: .*soft_label_tau_s.*scores its candidates"),
                        ("expert: rollout:3,60\nsoft_label_tau_s: 5\n", r"bad.yaml:2: .*soft_label_tau_s.*rollout"),
                        ("expert: rollout:2,end\nsoft_label_tau_s: -1\n", r"bad.yaml:2: .*soft_label_tau_s")):
        bad.write_text(text)
        with pytest.raises(MjexploreError, match=match):
            load_config(bad, DaggerConfig)


def test_a_run_rehearses_another_runs_labels_beside_its_own(tmp_path):
    from mjexplore.learning.csvlog import read_rows

    first = dagger(dataclasses.replace(SMOKE, iterations=1), tmp_path / "first")
    cfg = dataclasses.replace(SMOKE, iterations=1, expert="nearest", rehearse=str(tmp_path / "first"))
    second = dagger(cfg, tmp_path / "second")
    own = json.loads((tmp_path / "second" / "data" / "iter_000.json").read_text())["samples"]
    assert second.samples == own  # the run's own labels...
    assert int(read_rows(tmp_path / "second" / "dagger_log.csv")[0]["samples"]) == first.samples + own  # ...trained
    resumed = dagger(dataclasses.replace(cfg, iterations=2), tmp_path / "second", resume=True)
    assert int(read_rows(tmp_path / "second" / "dagger_log.csv")[1]["samples"]) == first.samples + resumed.samples
    with pytest.raises(MjexploreError, match="rehearse needs a DAgger run of 3 robots"):
        dagger(dataclasses.replace(cfg, robots=3), tmp_path / "third")
    with pytest.raises(MjexploreError, match="rehearse names no DAgger run folder"):
        dagger(dataclasses.replace(cfg, rehearse=str(tmp_path / "none")), tmp_path / "fourth")


def test_a_rehearse_share_keeps_that_share_of_the_rehearsed_labels_and_every_sequence(tmp_path):
    from mjexplore.learning.dagger import _rehearsal_chunks

    dagger(dataclasses.replace(SMOKE, iterations=1), tmp_path / "first")
    cfg = dataclasses.replace(SMOKE, iterations=1, expert="nearest", rehearse=str(tmp_path / "first"))
    (whole,) = _rehearsal_chunks(cfg)
    (part,) = _rehearsal_chunks(dataclasses.replace(cfg, rehearse_share=0.5))
    (again,) = _rehearsal_chunks(dataclasses.replace(cfg, rehearse_share=0.5))
    labelled, kept = whole["weight"] > 0, part["weight"] > 0
    assert labelled.sum() >= 8 and 0 < kept.sum() < labelled.sum() and not (kept & ~labelled).any()
    np.testing.assert_array_equal(part["weight"], again["weight"])  # drawn from the run's seed
    assert (part["label"][~kept] == 0).all() and (part["label"][kept] == whole["label"][kept]).all()
    for key in ("obs", "episode", "step"):  # the unlabelled ones still step the recurrent state in their sequences
        np.testing.assert_array_equal(part[key], whole[key])
    with pytest.raises(MjexploreError, match="rehearse_share.*needs a run to rehearse"):
        dataclasses.replace(SMOKE, rehearse_share=0.5)


def test_resume_refuses_a_changed_config_and_a_fresh_run_refuses_a_used_folder(tmp_path):
    dagger(SMOKE, tmp_path / "run", max_iterations_here=1)
    with pytest.raises(MjexploreError, match="config differs"):
        dagger(dataclasses.replace(SMOKE, lr=0.5), tmp_path / "run", resume=True)
    with pytest.raises(MjexploreError, match="--resume"):
        dagger(SMOKE, tmp_path / "run")
    with pytest.raises(MjexploreError, match="nothing to resume"):
        dagger(SMOKE, tmp_path / "empty", resume=True)


def test_cli_trains_and_bad_configs_are_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    smoke = Path("mjexplore/learning/configs/dagger_smoke.yaml").read_text()
    cfg.write_text(smoke.replace("iterations: 2", "iterations: 1"))
    assert cli_main(["train", "dagger", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["iterations"] == 1 and out["samples"] > 0
    bad = tmp_path / "bad.yaml"
    bad.write_text("expert: infogain:1,x\n")
    assert cli_main(["train", "dagger", "--config", str(bad), "--out", str(tmp_path / "r2")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "expert" in err
    bad.write_text("beta0: 2\n")
    assert cli_main(["train", "dagger", "--config", str(bad), "--out", str(tmp_path / "r3")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "beta0" in err and "bad.yaml:1:" in err
    assert cli_main(["train", "dagger", "--config", str(cfg), "--out", str(tmp_path / "r4"), "--workers", "0"]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "workers" in err


def test_weighted_infogain_by_name():
    sel = make_selector("infogain:1,2,0.5")
    assert (sel.weights.gain, sel.weights.distance, sel.weights.coordination, sel.weights.teammate) == \
        (1.0, 2.0, 0.5, 0.0)
    assert make_selector("infogain:1,2,0.5,4").weights.teammate == 4.0
    assert make_selector("rollout:3,end,1,2,2,4").base.weights.teammate == 4.0
    for bad in ("infogain:1,2", "infogain:1,2,3,4,5", "infogain:1,2,inf"):
        with pytest.raises(MjexploreError, match="three or four numbers"):
            make_selector(bad)


def test_explore_config_nests_with_lines_named(tmp_path):
    cfg = load_config("mjexplore/learning/configs/dagger.yaml", DaggerConfig)
    assert cfg.explore.backend == "event" and cfg.explore.comm.success_prob == 0.8
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: 3\nexplore:\n  backend: event\n  comm: {success_prob: 1.5}\n")
    with pytest.raises(MjexploreError, match=r"bad.yaml:4: .*explore.comm.success_prob"):
        load_config(bad, DaggerConfig)
    bad.write_text("explore:\n  comm: {sucess_prob: 0.5}\n")
    with pytest.raises(MjexploreError, match=r"explore.comm.sucess_prob.*unknown"):
        load_config(bad, DaggerConfig)


def test_an_interruption_inside_an_iteration_resumes_with_the_chunk_it_collected(tmp_path, monkeypatch):
    import mjexplore.learning.dagger as dg

    whole = dagger(SMOKE, tmp_path / "whole")
    real = dg.train_epoch
    calls = {"n": 0}

    def crash_in_iteration(k):
        def train(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] == k:
                raise KeyboardInterrupt
            return real(*args, **kwargs)
        return train

    # In iteration 0, before any checkpoint: a fresh start continues the folder and reuses the chunk.
    monkeypatch.setattr(dg, "train_epoch", crash_in_iteration(1))
    with pytest.raises(KeyboardInterrupt):
        dagger(SMOKE, tmp_path / "run")
    assert (tmp_path / "run" / "data" / "iter_000.npz").exists() and not (tmp_path / "run" / "checkpoint.pt").exists()
    collected = (tmp_path / "run" / "data" / "iter_000.npz").stat().st_mtime_ns
    # In iteration 1, after its collection: resume.
    calls["n"] = 0
    monkeypatch.setattr(dg, "train_epoch", crash_in_iteration(2))
    with pytest.raises(KeyboardInterrupt):
        dagger(SMOKE, tmp_path / "run")
    assert (tmp_path / "run" / "data" / "iter_000.npz").stat().st_mtime_ns == collected  # reused, not collected again
    assert (tmp_path / "run" / "data" / "iter_001.npz").exists()
    # A log row past the checkpoint (written by a later, lost iteration) is dropped on resume.
    log = tmp_path / "run" / "dagger_log.csv"
    row = log.read_text().splitlines()[1]
    log.write_text(log.read_text() + "2" + row[row.index(","):] + "\n")
    monkeypatch.setattr(dg, "train_epoch", real)
    resumed = dagger(SMOKE, tmp_path / "run", resume=True)
    assert resumed.samples == whole.samples and resumed.iterations == 2
    a = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    for key in a["students"][0]:
        torch.testing.assert_close(a["students"][0][key], b["students"][0][key], rtol=0, atol=0)
    assert a["numpy_rng"] == b["numpy_rng"] and a["best"] == b["best"]
    # The log as the uninterrupted run's, up to its wall-clock columns (collect_s onwards).
    rows_a = [r.split(",")[:12] for r in (tmp_path / "whole" / "dagger_log.csv").read_text().splitlines()]
    rows_b = [r.split(",")[:12] for r in log.read_text().splitlines()]
    assert rows_a == rows_b and len(rows_b) == 3
    # A chunk of another config is never mixed in.
    other = dataclasses.replace(SMOKE, expert="nearest")
    (tmp_path / "run" / "checkpoint.pt").unlink()
    for name in ("best.pt", "dagger_log.csv", "summary.json"):
        (tmp_path / "run" / name).unlink()
    with pytest.raises(MjexploreError, match="another config"):
        dagger(other, tmp_path / "run")


def test_explore_mapping_changes_only_what_it_names_and_joint_experts_are_refused(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("explore: {comm: {success_prob: 0.6}}\n")
    loaded = load_config(cfg, DaggerConfig)
    assert loaded.explore.backend == "event" and loaded.explore.comm.success_prob == 0.6
    assert loaded.explore.comm.range_m == 30.0
    cfg.write_text("expert: mrsac\n")
    with pytest.raises(MjexploreError, match="c.yaml:1: .*expert.*whole team"):
        load_config(cfg, DaggerConfig)


def test_table1_trains_its_variants_by_dagger_and_resumes(tmp_path, capsys):
    import yaml

    from mjexplore.learning.table1 import main as table1

    cfg = yaml.safe_load(Path("mjexplore/learning/configs/dagger_smoke.yaml").read_text()) | {
        "iterations": 1, "episodes_per_iteration": 1}
    (tmp_path / "d.yaml").write_text(yaml.safe_dump(cfg))
    args = ["--dagger", str(tmp_path / "d.yaml"), "--robots", "2", "--map", "tiny/four_rooms", "--runs", "1",
            "--variants", "1", "2", "--time-limit", "120", "--out", str(tmp_path / "t")]
    assert table1(args) == 0
    text = (tmp_path / "t" / "table1.md").read_text()
    assert "| 1 | 2 | GRU | 3 | 2 |" in text and "| 2 |" in text
    (student,) = set(load_students(tmp_path / "t" / "2robots" / "variant2" / "best.pt", n_robots=2))
    v2 = StudentConfig.table1(2)
    assert (student.config.c1, student.config.rnn, student.config.tc, student.config.c2) == (v2.c1, v2.rnn, v2.tc, v2.c2)
    before = (tmp_path / "t" / "table1.csv").read_text()
    assert table1(args) == 0 and (tmp_path / "t" / "table1.csv").read_text() == before  # all done: nothing rerun
    capsys.readouterr()
    assert table1(["--teacher", "x", "--map", "tiny/four_rooms", "--out", str(tmp_path / "u")]) == 2
    assert "expected N=CHECKPOINT" in capsys.readouterr().err


def test_table1_finishes_a_variant_whose_training_was_interrupted(tmp_path):
    import yaml

    from mjexplore.learning.table1 import dagger_trainers, run_table1

    cfg = yaml.safe_load(Path("mjexplore/learning/configs/dagger_smoke.yaml").read_text()) | {"episodes_per_iteration": 1}
    (tmp_path / "d.yaml").write_text(yaml.safe_dump(cfg))
    run_dir = tmp_path / "t" / "2robots" / "variant1"
    dagger(load_config(tmp_path / "d.yaml", DaggerConfig), run_dir, max_iterations_here=1)  # stopped: best.pt exists
    trainers, comm = dagger_trainers(tmp_path / "d.yaml", [2])
    rows = run_table1(trainers, comm, [1], "tiny/four_rooms", 1, 60.0, tmp_path / "t")
    assert len(rows) == 1
    assert torch.load(run_dir / "checkpoint.pt", weights_only=True)["iteration"] == 2  # trained to the end first


_CONFIGS = Path(__file__).resolve().parents[1] / "mjexplore" / "learning" / "configs"
_DAGGER_CONFIGS = sorted([*_CONFIGS.glob("dagger*.yaml"), _CONFIGS / "table1_dagger.yaml"])


def test_the_dagger_configs_are_found():
    assert len(_DAGGER_CONFIGS) >= 10


@pytest.mark.parametrize("path", _DAGGER_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_dagger_config_loads_with_its_maps_and_expert(path):
    config = load_config(path, DaggerConfig)
    assert config.iterations >= 1 and config.training_maps()
    make_selector(config.expert)


def test_a_cards_wall_time_adds_up_the_processes_of_a_resumed_run():
    from mjexplore.learning.ship import _wall_time_over_resumes

    def rows(*clock_and_phases):
        return [{"wall_time_s": c, "collect_s": p, "train_s": 0.0, "validate_s": 0.0} for c, p in clock_and_phases]

    # Each process's clock starts at zero: 200 s until the interruption, then 150 s more.
    assert _wall_time_over_resumes(rows((100.0, 90.0), (200.0, 100.0), (50.0, 40.0), (150.0, 100.0))) == 350.0
    # A first iteration after the resume longer than all before it is still seen as a new process.
    assert _wall_time_over_resumes(rows((245.0, 240.0), (551.0, 300.0), (600.0, 590.0))) == 1151.0
    assert _wall_time_over_resumes(rows((100.0, 90.0), (200.0, 100.0))) == 200.0 and _wall_time_over_resumes([]) == 0.0
