"""The MR-SAC teacher by DAgger: each head reads its robot's feature layers, a team decision is stored as one row
per robot and trained as one joint step, the expert labels the robots one after another, a run resumes exactly
and its actor explores through ``--planner mrsac=PATH``."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from mjexplore.decision.features import feature_layers_on, frontier_values
from mjexplore.errors import MjexploreError
from mjexplore.learning.config import load_config
from mjexplore.learning.dagger import DaggerConfig, dagger
from mjexplore.learning.imitation_data import ImitationData, load_chunk
from mjexplore.learning.teacher_dagger import TeacherDaggerSelector, check_team_rows
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.mission.comm import CommConfig
from mjexplore.policies.checkpoint import load_actor
from mjexplore.policies.expert import goal_pixels
from mjexplore.policies.networks import Actor, ActorConfig, claimed_in_turn
from mjexplore.policies.planners import MrSacPlanner
from mjexplore.policies.registry import make_selector
from mjexplore.world.builder import build_world

SMOKE = load_config("mjexplore/learning/configs/dagger_teacher_smoke.yaml", DaggerConfig)
FULL = ExploreConfig(backend="event", time_limit_s=120.0, comm=CommConfig(full=True))

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_each_head_reads_its_own_robots_feature_layers_and_they_are_required():
    cfg = ActorConfig(n_robots=2, map_size=16, encoder_channels=(4, 4), feature_dim=8, lstm_hidden=8,
                      head_tconv_channels=(4, 4), head_conv_channels=(), n_feature_layers=5, norm="layer")
    torch.manual_seed(0)
    actor = Actor(cfg).eval()
    obs = (torch.rand(1, 1, cfg.obs_channels, 16, 16) > 0.5).float()
    scale, mask = torch.ones(1, 1, 1), torch.ones(1, 1, 2, 256, dtype=torch.bool)
    feats = torch.rand(1, 1, 2, 5, 16, 16)
    with torch.no_grad():
        a = actor(obs, scale, mask, None, feats)[0]
        other = feats.clone()
        other[:, :, 1] = torch.rand(1, 1, 5, 16, 16)
        b = actor(obs, scale, mask, None, other)[0]
    torch.testing.assert_close(a[:, :, 0], b[:, :, 0], rtol=0, atol=0)  # robot 0's head never sees robot 1's layers
    assert not torch.equal(a[:, :, 1], b[:, :, 1])
    with pytest.raises(ValueError, match="feature layers"):
        actor(obs, scale, mask)
    with pytest.raises(ValueError, match="n_feature_layers"):
        ActorConfig(n_robots=2, n_feature_layers=-1)


def test_robots_acting_in_turn_never_take_an_earlier_robots_pixel():
    cfg = ActorConfig(n_robots=3, map_size=8, encoder_channels=(4,), feature_dim=8, lstm_hidden=8,
                      head_tconv_channels=(4,), head_conv_channels=(), norm="layer")
    torch.manual_seed(1)
    actor = Actor(cfg).eval()
    obs = (torch.rand(4, cfg.obs_channels, 8, 8) > 0.5).float()
    scale = torch.ones(4, 1)
    mask = torch.zeros(4, 3, 64, dtype=torch.bool)
    mask[:, :, [3, 9, 20, 41]] = True
    mask[3, :, :] = False
    mask[3, :, [3, 9]] = True  # fewer pixels than robots: the last falls back to its own mask
    with torch.no_grad():
        logits = actor(obs[:, None], scale[:, None], mask[:, None])[0][:, 0]
    together, _ = actor.act(obs, scale, mask, deterministic=True)
    in_turn = torch.cat([actor.act_in_turn(obs[b:b + 1], scale[b:b + 1], mask[b:b + 1], deterministic=True)[0]
                         for b in range(4)])
    for b in range(4):
        taken = set()
        for i in range(3):
            free = [p for p in torch.nonzero(mask[b, i]).flatten().tolist() if p not in taken] or \
                torch.nonzero(mask[b, i]).flatten().tolist()
            best = max(free, key=lambda p: logits[b, i, p].item())
            assert in_turn[b, i].item() == best
            taken.add(best)
    assert (in_turn[:, 0] == together[:, 0]).all()  # the first robot chooses as before
    assert all(len(set(in_turn[b].tolist())) == 3 for b in range(3))
    # Training masks: the labels of the robots before take their pixels, an unlabelled robot takes none.
    m = torch.ones(1, 3, 10, dtype=torch.bool)
    out = claimed_in_turn(m, torch.tensor([[2, 7, 4]]), torch.tensor([[True, True, True]]))
    assert out[0, 0].all() and not out[0, 1, 2] and out[0, 1].sum() == 9
    assert not out[0, 2, 2] and not out[0, 2, 7] and out[0, 2, 4] and out[0, 2].sum() == 8
    out = claimed_in_turn(m, torch.tensor([[2, 7, 4]]), torch.tensor([[False, True, True]]))
    assert out[0, 1].all() and not out[0, 2, 7] and out[0, 2, 2]


def _team_views(robots: int = 3):
    """Views mid-mission on a map with more frontiers than robots (no robot finds every frontier claimed)."""
    world = build_world(resolve_map("room-32-32-4"), robots, seed=1)
    exp = Exploration(world, make_selector("infogain"), FULL, seed=1)
    exp.decide()
    exp.run_until_decision()
    return exp, [exp.view(i) for i in range(robots)]


def test_feature_layers_draw_each_robots_values_on_the_team_observation_and_hear_earlier_goals():
    exp, views = _team_views()
    planner = MrSacPlanner(actor=Actor(ActorConfig(n_robots=3, n_feature_layers=5)), commit=False)
    planner.reset(3, np.random.default_rng(0))
    cand, mask = planner.team_candidates(views)
    feats = np.stack([planner.features_for(views, cand, i, []) for i in range(3)])
    assert feats.shape == (3, 5, cand.obs.size, cand.obs.size)
    for i, view in enumerate(views):
        px = cand.obs.pixel_of(view.centres_xy)
        values = frontier_values(view, planner.claim_radius_m)
        # The first (largest) frontier of a pixel wins, as the action mask takes it.
        first = {}
        for k, (r, c) in enumerate(px):
            first.setdefault((int(r), int(c)), k)
        for (r, c), k in first.items():
            np.testing.assert_array_equal(feats[i, :, r, c], values[k])
    assert not np.array_equal(feats[0, 0], feats[1, 0])  # path costs from each robot's own position
    np.testing.assert_array_equal(feature_layers_on(views[2], cand.obs, planner.claim_radius_m), feats[2])
    # Robot 2 hears robots 0 and 1 take two frontiers: those (and the frontiers near them) become claimed.
    px = cand.obs.pixel_of(cand.frontier_xy)
    free = [k for k, (r, c) in enumerate(px) if feats[2, 3, r, c] > 0 and feats[2, 4, r, c] == 0]
    goals = [tuple(cand.frontier_xy[free[0]]), None]  # robot 0 takes an unclaimed frontier, robot 1 stays
    heard = planner.features_for(views, cand, 2, goals)
    r, c = px[free[0]]
    assert heard[4, r, c] == 1.0 and feats[2, 4, r, c] == 0.0
    assert heard[3, r, c] == 0.0  # no separation from a teammate's goal on it
    np.testing.assert_array_equal(heard[:3], feats[2, :3])  # costs and gains do not depend on the goals
    for in_turn in (False, True):  # both acting rules give every robot a distinct frontier here
        planner.in_turn = in_turn
        goals = planner.choose_team(views)
        assert len({g.xy for g in goals if g is not None}) == 3


def test_the_team_never_sends_a_robot_to_a_frontier_it_gave_up_on():
    """As the training env's mask: a robot that gave up a frontier (reached it, and it stayed) is not sent again;
    a teammate that did not give it up may be (a 5-robot teacher once sent two robots back and forth until the time
    limit while three idled beside the last frontiers)."""
    exp, views = _team_views()
    planner = MrSacPlanner(actor=Actor(ActorConfig(n_robots=3, n_feature_layers=5)), commit=False)
    planner.reset(3, np.random.default_rng(0))
    cand, _ = planner.team_candidates(views)
    gone = cand.frontier_xy[:2]
    exp.blacklist[0] += list(gone)
    assert views[0].given_up_xy.shape == (0, 2)
    views = [exp.view(i) for i in range(3)]
    np.testing.assert_array_equal(views[0].given_up_xy, gone)
    after, mask = planner.team_candidates(views)
    gone_px = [p for p, k in cand.pixel_to_frontier.items() if k < 2]
    assert gone_px and not mask[0, gone_px].any() and mask[1, gone_px].all() and mask[2, gone_px].all()
    np.testing.assert_array_equal(after.frontier_xy, cand.frontier_xy)  # the teammates' choices are unchanged
    exp.blacklist[0] += list(cand.frontier_xy)  # robot 0 gave up on every frontier: it may only stay
    _, mask = planner.team_candidates([exp.view(i) for i in range(3)])
    assert mask[0].sum() == 1 and mask[0, cand.robot_pixel[0]]
    goals = planner.choose_team([exp.view(i) for i in range(3)])
    assert goals[0] is None and goals[1] is not None and goals[2] is not None


def test_robots_left_without_a_frontier_share_the_nearest_one_unless_the_papers_rule_is_asked_for():
    """With fewer frontiers than robots the team's rule (paper 3.3.3) lets the extra robots stand; ``share`` sends
    each to the nearest frontier of its own view instead, as the classic planners share claimed frontiers, and
    leaves every other robot's goal as it was."""
    from mjexplore.policies.planners import shared_goal

    torch.manual_seed(0)
    planner = MrSacPlanner(actor=Actor(ActorConfig(n_robots=4, n_feature_layers=5)), in_turn=True)
    assert planner.share
    acting, sent = planner.goals_from, []

    def both_rules(views, cand, mask):
        before = planner.hidden
        planner.share = False
        standing = acting(views, cand, mask)
        planner.hidden, planner.share = before, True
        goals = acting(views, cand, mask)
        for g, s, v in zip(goals, standing, views):
            if s is None and v.frontiers:
                assert g.xy == shared_goal(v).xy
                sent.append(g.xy)
            else:
                assert (g is None) == (s is None) and (g is None or g.xy == s.xy)
        return goals

    planner.goals_from = both_rules
    world = build_world(resolve_map("tiny/offices"), 4, seed=0)
    explore(Exploration(world, planner, dataclasses.replace(FULL, time_limit_s=60.0), seed=0))
    assert sent  # the paper's rule would have left robots standing here


def test_a_shared_goal_is_the_frontier_nearest_by_path_and_there_is_none_without_a_reachable_one():
    from mjexplore.policies.planners import shared_goal

    _, views = _team_views()
    view = views[0]
    f = len(view.frontiers)
    assert f >= 3
    costs = np.full(f, np.inf)
    costs[[0, 2]] = [9.0, 4.0]  # the nearest by path, not the first nor the nearest in a straight line
    goal = shared_goal(dataclasses.replace(view, path_cost_m=costs))
    assert goal.xy == tuple(view.frontiers[2].centre_xy) and goal.frontier == 2
    assert shared_goal(dataclasses.replace(view, path_cost_m=np.full(f, np.inf))) is None
    assert shared_goal(dataclasses.replace(view, frontiers=[], path_cost_m=np.zeros(0))) is None


def test_the_expert_labels_robot_by_robot_each_hearing_the_goals_before_it():
    exp, views = _team_views()
    teacher = MrSacPlanner(actor=Actor(ActorConfig(n_robots=3, n_feature_layers=5)), commit=False)
    sel = TeacherDaggerSelector(make_selector("infogain"), teacher, beta=1.0, rng=np.random.default_rng(0),
                                episode=0)
    sel.reset(3, np.random.default_rng(0))
    heard = []

    class Recording:
        claim_radius_m = sel.expert.claim_radius_m

        def choose_after(self, view, goals_before):
            heard.append(view.teammate_goal_xy.copy())
            return sel_expert.choose_after(view, goals_before)

    sel_expert, sel.expert = sel.expert, Recording()
    goals = sel.choose_team(views)
    assert len(heard) == 3 and all(g is not None for g in goals)
    np.testing.assert_array_equal(heard[1][0], goals[0].xy)
    np.testing.assert_array_equal(heard[2][:2], np.array([goals[0].xy, goals[1].xy]))
    # One row per robot, robot 0 first, all at step 0; labels on the team's frontier pixels.
    assert [d.robot for d in sel.decisions] == [0, 1, 2] and {d.step for d in sel.decisions} == {0}
    assert all(d.weight == 1.0 for d in sel.decisions)
    assert len({d.label for d in sel.decisions}) == 3  # distinct frontiers, as the expert spread them
    # Teacher forcing: each row's layers are what acting builds had the earlier robots taken the labelled pixels.
    from mjexplore.learning.imitation_data import chunk_arrays
    from mjexplore.policies.planners import pixel_goal

    stored = ImitationData(chunk_arrays(sel.decisions), 3).features(np.arange(3))
    cand, _ = teacher.team_candidates(views)
    labels = [d.label for d in sel.decisions]
    for i in range(3):
        acting = teacher.features_for(views, cand, i, [pixel_goal(cand, a) for a in labels[:i]])
        np.testing.assert_array_equal(stored[i], acting)


def test_a_rollout_expert_labels_each_robot_from_the_goals_given_before_it():
    from mjexplore.decision.selectors.rollout import RolloutExpert

    exp, views = _team_views()
    seen = []

    class Recording(RolloutExpert):
        def choose_after(self, view, goals_before):
            seen.append(list(goals_before))
            return super().choose_after(view, goals_before)

    expert = Recording(candidates=2, horizon_s=20.0)
    teacher = MrSacPlanner(actor=Actor(ActorConfig(n_robots=3, n_feature_layers=5)), commit=False)
    sel = TeacherDaggerSelector(expert, teacher, beta=1.0, rng=np.random.default_rng(0), episode=0)
    sel.reset(3, np.random.default_rng(0))
    sel.bind_exploration(exp)
    goals = sel.choose_team(views)
    assert seen == [[], goals[:1], goals[:2]] and expert.rollouts > 0
    assert [d.label for d in sel.decisions] == list(goal_pixels(goals, *teacher.team_candidates(views)))


def test_a_teacher_run_resumes_exactly_and_its_actor_explores(tmp_path):
    whole = dagger(SMOKE, tmp_path / "whole")
    assert whole.iterations == 2 and whole.samples > 0
    dagger(SMOKE, tmp_path / "part", max_iterations_here=1)
    resumed = dagger(dataclasses.replace(SMOKE, workers=2), tmp_path / "part", resume=True)  # same result on 2
    assert resumed.samples == whole.samples
    a = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=True)
    for key in a["actor"]:
        torch.testing.assert_close(a["actor"][key], b["actor"][key], rtol=0, atol=0)
    chunk = load_chunk(tmp_path / "whole" / "data" / "iter_000.npz")
    data = ImitationData.concat([chunk], 2)
    check_team_rows(data, 2)  # whole team decisions, robot 0 first
    assert (data.arrays["weight"] > 0).mean() > 0.5
    actor = load_actor(tmp_path / "whole" / "best.pt", n_robots=2)
    assert actor.config.n_feature_layers == 5
    planner = make_selector(f"mrsac={tmp_path / 'whole' / 'best.pt'}")
    world = build_world(resolve_map("tiny/offices"), 2, seed=0)
    m = explore(Exploration(world, planner, FULL, seed=0))
    assert planner.commit is False and planner.in_turn is True and planner.uses_info_gain
    assert m["decisions"] > 0 and m["coverage"] > 0.5
    from mjexplore.paths import CHECKPOINT_DIR

    for n in (3, 4, 5):  # the shipped teachers act as they were trained (SAC: committing, heads at once)
        shipped = make_selector("mrsac")
        shipped.reset(n, np.random.default_rng(0))
        payload = torch.load(CHECKPOINT_DIR / f"mrsac-{n}robots.pt", weights_only=True)
        assert (shipped.in_turn, shipped.commit) == (payload.get("in_turn", False), payload.get("commit", True))
        assert shipped.actor.config.n_feature_layers == (5 if payload.get("trainer") == "dagger" else 0)
    # Shipped as the team's MR-SAC checkpoint, never under a student's name.
    from mjexplore.learning.ship import ship_dagger

    (card,) = ship_dagger([tmp_path / "whole"], tmp_path / "ck")
    assert card["kind"] == "mrsac" and card["trainer"] == "dagger" and card["file"] == "mrsac-2robots.pt"
    assert card["actor_config"]["n_feature_layers"] == 5 and "variant" not in card
    assert "MR-SAC teacher (the centralised actor)" in (tmp_path / "ck" / "MODEL_CARD.md").read_text()
    assert load_actor(tmp_path / "ck" / "mrsac-2robots.pt", n_robots=2).config == actor.config
    assert not list((tmp_path / "ck").glob("student-*"))
    # A costlier expert's run may start from it: its first iteration acts with these weights.
    from mjexplore.learning.dagger import make_networks

    nets = make_networks(dataclasses.replace(SMOKE, init_teacher=str(tmp_path / "whole" / "best.pt")))
    nets.start()
    for key, value in actor.state_dict().items():
        torch.testing.assert_close(nets.actor.state_dict()[key], value, rtol=0, atol=0)
    wider = dataclasses.replace(SMOKE, teacher=dataclasses.replace(SMOKE.teacher, lstm_hidden=8),
                                init_teacher=str(tmp_path / "whole" / "best.pt"))
    with pytest.raises(MjexploreError, match="init_teacher: .*differs from the requested"):
        make_networks(wider).start()


def test_teacher_data_out_of_team_order_is_refused():
    arrays = {"robot": np.array([0, 1, 1, 0]), "episode": np.zeros(4, np.int64), "step": np.array([0, 0, 1, 1]),
              "label": np.zeros(4, np.int64)}
    with pytest.raises(MjexploreError, match="grouped by team decision"):
        check_team_rows(ImitationData(arrays, 2), 2)
    with pytest.raises(MjexploreError, match="whole decisions"):
        check_team_rows(ImitationData({k: v[:3] for k, v in arrays.items()}, 2), 2)


@pytest.mark.parametrize("change, key", [({"soft_label_tau_s": 5.0}, "soft_label_tau_s"),
                                         ({"rehearse": "runs/x"}, "rehearse"), ({"robots": 1}, "robots"),
                                         ({"network": "critic"}, "network"),
                                         ({"network": "students", "init_teacher": "x.pt"}, "init_teacher"),
                                         ({"expert": "rollout:2,end", "explore": {"backend": "event"}}, "expert")])
def test_a_teacher_config_refuses_what_only_students_take(tmp_path, change, key):
    import yaml

    cfg = yaml.safe_load(Path("mjexplore/learning/configs/dagger_teacher_smoke.yaml").read_text()) | change
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(MjexploreError, match=key):
        load_config(path, DaggerConfig)


def test_shipped_teacher_config_loads():
    cfg = load_config("mjexplore/learning/configs/dagger_teacher.yaml", DaggerConfig)
    assert cfg.network == "teacher" and cfg.explore.comm.full
    assert cfg.teacher.actor_config(cfg.robots).n_feature_layers == 5
    assert dataclasses.replace(cfg, network="students").student_config().n_feature_layers == 5
    cloned = load_config("mjexplore/learning/configs/teacher_infogain.yaml")  # the cloning it is compared with
    assert cloned.demo_planner == "infogain:1,2,2" and cloned.bc_updates == 3000
