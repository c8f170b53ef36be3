"""The rollout expert: it simulates the mission ahead in a copy, never touches the mission itself, reduces to
information gain with one candidate, and is a demonstrator only (it needs the runner to bind the mission)."""

import copy
import dataclasses

import numpy as np
import pytest

from mjexplore.decision.selectors.infogain import InformationGain
from mjexplore.decision.selectors.rollout import RolloutExpert
from mjexplore.errors import MjexploreError
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.registry import make_selector
from mjexplore.world.builder import build_world

CONFIG = ExploreConfig(backend="event", time_limit_s=200.0)


def _mission(selector, seed=1, robots=2):
    return Exploration(build_world(resolve_map("tiny/offices"), robots, seed=seed), selector, CONFIG, seed=seed)


def test_one_candidate_is_information_gain_and_a_rollout_leaves_the_mission_alone():
    a = explore(_mission(InformationGain()))
    expert = make_selector("rollout:1,30")
    b = explore(_mission(expert))
    assert expert.rollouts == 0 and a["sim_time_s"] == b["sim_time_s"] and a["decisions"] == b["decisions"]
    # Mid-mission, scoring candidates copies the mission: its time, poses, maps and link draws stay as they were.
    expert = RolloutExpert(candidates=3, horizon_s=20.0)
    exp = _mission(expert)
    exp.decide()
    exp.run_until_decision()
    before = (exp.sim.time_s, exp.sim.estimated_poses().copy(), [m.classes().copy() for m in exp.maps],
              copy.deepcopy(exp.comm.rng.bit_generator.state))
    goal = expert.choose(exp.view(0))
    assert goal is not None and expert.rollouts >= 2
    assert exp.sim.time_s == before[0] and np.array_equal(exp.sim.estimated_poses(), before[1])
    assert all(np.array_equal(m.classes(), c) for m, c in zip(exp.maps, before[2]))
    assert exp.comm.rng.bit_generator.state == before[3]


def test_a_rollout_expert_explores_deterministically():
    runs = [explore(_mission(make_selector("rollout:2,20"), seed=3)) for _ in range(2)]
    assert runs[0]["completed"] and runs[0]["sim_time_s"] == runs[1]["sim_time_s"]


def _copies_seen(monkeypatch) -> list:
    """Every mission copy the rollout expert makes, kept (its generators then tell which seeds it drew from)."""
    from mjexplore.decision.selectors import rollout

    made = []

    class Copier:
        @staticmethod
        def deepcopy(obj, memo):
            made.append(copy.deepcopy(obj, memo))
            return made[-1]

    monkeypatch.setattr(rollout, "copy", Copier)
    return made


def _seed_of(gen: np.random.Generator) -> tuple:
    seq = gen.bit_generator.seed_seq
    return seq.entropy, seq.spawn_key


def test_fresh_draws_roll_every_candidate_out_in_the_same_fresh_futures(monkeypatch):
    from mjexplore.mission.comm import CommConfig

    config = dataclasses.replace(CONFIG, comm=CommConfig(success_prob=0.3))

    def one_choice(fresh: int):
        expert = RolloutExpert(candidates=3, horizon_s=float("inf"), fresh_draws=fresh)
        exp = Exploration(build_world(resolve_map("tiny/offices"), 2, seed=1), expert, config, seed=1)
        exp.decide()
        exp.run_until_decision()
        return expert, exp

    expert, exp = one_choice(2)
    before = [copy.deepcopy(g.bit_generator.state) for g in (exp.comm.rng, exp.sim.rng, exp.rng)]
    made = _copies_seen(monkeypatch)
    view = exp.view(0)
    _, scored = expert.scored_choice(view)
    # The mission's own generators are untouched.
    assert [g.bit_generator.state for g in (exp.comm.rng, exp.sim.rng, exp.rng)] == before
    # Candidate c's k-th copy draws its links and noise from future k's seeds, whatever the candidate.
    futures = expert._futures(view)
    assert len(scored) >= 2 and len(made) == 2 * len(scored)
    for c in range(len(scored)):
        for k, (links, noise) in enumerate(futures):
            sim = made[2 * c + k]
            assert _seed_of(sim.comm.rng) == (links.entropy, links.spawn_key)
            assert _seed_of(sim.sim.rng) == (noise.entropy, noise.spawn_key)
    assert futures[0][0].spawn_key != futures[1][0].spawn_key
    assert expert._futures(exp.view(1))[0][0].entropy != futures[0][0].entropy  # another robot: other futures
    # Without fresh draws the copies replay the mission's own generators' states.
    expert, exp = one_choice(0)
    made.clear()
    state = copy.deepcopy(exp.comm.rng.bit_generator.state)
    expert.scored_choice(exp.view(0))
    assert made and all(_seed_of(sim.comm.rng) == _seed_of(exp.comm.rng) for sim in made)
    assert exp.comm.rng.bit_generator.state == state
    # Deterministic: the same mission, the same scores.
    monkeypatch.undo()
    scores = [[s for _, s in one_choice(1)[0].scored_choice(one_choice(1)[1].view(0))[1]] for _ in range(2)]
    assert scores[0] == scores[1]
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="fresh_draws"):
            RolloutExpert(fresh_draws=bad)


def test_it_needs_the_mission_and_bad_specs_are_one_line():
    expert = RolloutExpert()
    assert expert.privileged and not InformationGain.privileged
    exp = _mission(InformationGain())
    with pytest.raises(RuntimeError, match="bind_exploration"):
        expert.choose(exp.view(0))
    for bad in ("rollout:3", "rollout:0,60", "rollout:2.5,60", "rollout:3,-1", "rollout:3,60,1", "rollout:inf,60",
                "rollout:3,inf", "rollout:3,nan", "rollout:end,60", "rollout:3,60,1,end,2", "rollout:3,end,futures=0",
                "rollout:3,end,futures=x", "rollout:futures=2", "rollout:3,futures=2,end"):
        with pytest.raises(MjexploreError, match="rollout takes K,H"):
            make_selector(bad)
    assert make_selector("rollout:4,90,1,2,2").base.weights.distance == 2.0
    assert make_selector("rollout:3,end,1,2,2").horizon_s == float("inf")
    assert make_selector("rollout:3,end,1,2,2").fresh_draws == 0
    fresh = make_selector("rollout:3,end,1,2,2,futures=3")
    assert fresh.fresh_draws == 3 and fresh.base.weights.distance == 2.0
    assert make_selector("rollout:2,60,futures=1").fresh_draws == 1


def test_dagger_hands_the_mission_to_its_expert():
    from types import SimpleNamespace

    from mjexplore.learning.dagger import DaggerSelector

    expert = RolloutExpert(candidates=2, horizon_s=10.0)
    sel = DaggerSelector(expert, SimpleNamespace(claim_radius_m=2.0), beta=1.0, rng=np.random.default_rng(0),
                         episode=0)
    assert sel.privileged
    exp = object()
    sel.bind_exploration(exp)
    assert expert._exp is exp


@pytest.mark.parametrize("map_name,robots,seeds", [("tiny/offices", 2, (1, 2, 3)), ("tiny/four_rooms", 3, (1, 2))])
def test_rolled_out_to_the_end_it_is_never_slower_than_its_base(map_name, robots, seeds):
    """Bertsekas's cost improvement: each choice is the candidate whose exact continuation by the base completes
    first, and the base's own choice is a candidate."""
    config = ExploreConfig(backend="event", time_limit_s=300.0)
    times = []
    for seed in seeds:
        pair = [explore(Exploration(build_world(resolve_map(map_name), robots, seed=seed), make_selector(spec), config,
                                    seed=seed)) for spec in ("infogain:1,2,2", "rollout:3,end,1,2,2")]
        assert all(m["termination_reason"] == "coverage" for m in pair)
        times.append([m["sim_time_s"] for m in pair])
    assert all(expert <= base for base, expert in times), times
    assert any(expert < base for base, expert in times), times  # and it does look ahead


def test_a_robot_that_keeps_its_course_costs_no_rollouts():
    """Where information gain would keep a robot on its goal, the expert follows it without scoring candidates."""
    counts = {}
    for keep in (0.0, 1.0):
        expert = RolloutExpert(candidates=3, horizon_s=20.0, keep_course_m=keep)
        m = explore(Exploration(build_world(resolve_map("tiny/four_rooms"), 3, seed=3), expert, CONFIG, seed=3))
        counts[keep] = (expert.rollouts, m["completed"])
    assert counts[1.0][1] and counts[0.0][1] and counts[1.0][0] < counts[0.0][0], counts


def test_scored_choice_rolls_out_an_extra_goal_and_keeps_the_best():
    from mjexplore.decision.selectors.base import Goal, goal_at

    expert = RolloutExpert(candidates=2, horizon_s=float("inf"), keep_course_m=0.0)
    exp = Exploration(build_world(resolve_map("tiny/four_rooms"), 2, seed=1), expert, CONFIG, seed=1)
    view = exp.view(0)  # the first decision: five open frontiers
    open_, utility = expert.base.utilities(view)
    assert open_.size >= 3
    worst = goal_at(view, int(open_[np.argmin(utility)]))  # outside the base's top 2
    choice, scored = expert.scored_choice(view, also=worst)
    assert [g.frontier for g, _ in scored][-1] == worst.frontier and len(scored) == 3 and expert.rollouts == 3
    assert choice == max(scored, key=lambda gs: gs[1])[0]
    # `choose` rolls out the base's top 2 only, and picks among them as the scores say.
    before = expert.rollouts
    two = dict((g.frontier, s) for g, s in scored[:2])
    assert expert.choose(view).frontier == max(two, key=two.get) and expert.rollouts == before + 2
    # An extra that is already a candidate, or no frontier, adds nothing.
    assert len(expert.scored_choice(view, also=scored[0][0])[1]) == 2
    assert len(expert.scored_choice(view, also=Goal(worst.xy, None))[1]) == 2


def test_a_robot_labelled_after_others_rolls_out_from_their_new_goals():
    """`choose_after` scores robot 1's candidates as a mission in which robot 0 had just taken ``g0`` would."""
    from mjexplore.decision.selectors.base import goal_at
    from mjexplore.mission.comm import CommConfig
    from mjexplore.policies.planners import hearing

    full = dataclasses.replace(CONFIG, comm=CommConfig(full=True))
    expert = RolloutExpert(candidates=3, horizon_s=30.0)
    exp = Exploration(build_world(resolve_map("room-32-32-4"), 3, seed=1), expert, full, seed=1)
    exp.decide()
    exp.run_until_decision()
    view0, view1 = exp.view(0), exp.view(1)
    g0 = goal_at(view0, int(np.argmax([f.centre_xy[0] for f in view0.frontiers])))  # the easternmost frontier
    after = expert.scored_choice(hearing(view1, [g0.xy], expert.claim_radius_m), before=[g0])
    twin_expert = RolloutExpert(candidates=3, horizon_s=30.0)
    twin = copy.deepcopy(exp, {id(exp.world): exp.world, id(exp.selector): twin_expert})
    twin_expert.bind_exploration(twin)
    twin.set_goal(0, g0)
    reference = twin_expert.scored_choice(twin.view(1))
    assert after[1] and [s for _, s in after[1]] == [s for _, s in reference[1]]
    assert after[0].xy == reference[0].xy
    assert [s for _, s in expert.scored_choice(view1)[1]] != [s for _, s in after[1]]  # robot 0's goal matters
    assert expert.choose_after(hearing(view1, [g0.xy], expert.claim_radius_m), [g0]).xy == after[0].xy
    with pytest.raises(ValueError, match="goals before robot 1"):
        expert.scored_choice(view1, before=[g0, g0])
    with pytest.raises(ValueError, match="goals before robot 2"):
        expert.scored_choice(exp.view(2), before=[g0])


def _students(robots: int):
    """DAgger's acting students (slim, untrained: a fixed deterministic policy) for a team of ``robots``."""
    from mjexplore.learning.config import load_config
    from mjexplore.learning.dagger import DaggerConfig, StudentNets

    import torch

    smoke = load_config("mjexplore/learning/configs/dagger_smoke.yaml", DaggerConfig)
    return StudentNets(dataclasses.replace(smoke, robots=robots), torch.device("cpu"))


@pytest.mark.usefixtures("one_torch_thread")
def test_continued_with_the_students_it_is_never_slower_than_they_are():
    """With ``students`` the copies continue with the students themselves (their recurrent state copied) and their
    own choice is a candidate: the expert driving is never slower than the students alone (one step of policy
    improvement), and the students' planner in the mission is left as it was."""
    import torch

    from mjexplore.learning.dagger import DaggerSelector

    config = ExploreConfig(backend="event", time_limit_s=300.0)
    nets = _students(2)
    times = []
    for seed in (1, 2, 3):
        world = lambda: build_world(resolve_map("tiny/offices"), 2, seed=seed)  # noqa: E731
        alone = explore(Exploration(world(), nets.acting(), config, seed=seed))
        expert = make_selector("rollout:3,end,1,2,2,students")
        sel = DaggerSelector(expert, nets.acting(), beta=1.0, rng=np.random.default_rng(0), episode=0)
        assert expert._students is sel.students
        exp = Exploration(world(), sel, config, seed=seed)
        if seed == 1:  # scoring a choice mid-mission leaves the mission's students as they were
            exp.decide()
            exp.run_until_decision()
            view = exp.view(0)
            mine = sel.students.goal_from(view, sel.students.candidates(view))
            before = (copy.deepcopy(sel.students.hidden), list(sel.students._goals))
            _, scored = expert.scored_choice(view, mine)
            assert len(scored) >= 2 and scored[0][0].frontier == mine.frontier  # the students' choice comes first
            assert list(sel.students._goals) == before[1]
            assert all(torch.equal(a, b) for a, b in zip(sel.students.hidden, before[0]) if a is not None)
            with pytest.raises(RuntimeError, match="needs their choice"):
                expert.choose(view)
            exp = Exploration(world(), sel, config, seed=seed)
        driven = explore(exp)
        assert sel.decisions and expert.rollouts > 0
        times.append((alone["sim_time_s"] if alone["completed"] else np.inf,
                      driven["sim_time_s"] if driven["completed"] else np.inf))
    assert all(e <= s for s, e in times), times
    assert any(e < s for s, e in times), times  # and it does look ahead


def test_continued_with_the_students_it_needs_them_and_dagger_checks_its_use():
    from mjexplore.decision.selectors.base import goal_at
    from mjexplore.learning.config import ConfigKeyError, load_config
    from mjexplore.learning.dagger import DaggerConfig

    expert = make_selector("rollout:2,end,students")
    assert expert.needs_students and not make_selector("rollout:2,end").needs_students
    exp = _mission(InformationGain())
    expert.bind_exploration(exp)
    view = exp.view(0)
    with pytest.raises(RuntimeError, match="bind_students"):
        expert.scored_choice(view, goal_at(view, 0))
    with pytest.raises(RuntimeError, match="needs their choice"):
        expert.choose(view)
    for bad in ("rollout:3,60,students", "rollout:3,end,students,students", "rollout:3,end,futures=1,futures=2"):
        with pytest.raises(MjexploreError, match="rollout takes K,H"):
            make_selector(bad)
    assert make_selector("rollout:3,end,1,2,2,futures=2,students").fresh_draws == 2
    assert make_selector("rollout:3,end,1,2,2,students,futures=2").needs_students
    smoke = load_config("mjexplore/learning/configs/dagger_smoke.yaml", DaggerConfig)
    spec = "rollout:2,end,1,2,2,students"
    assert dataclasses.replace(smoke, expert=spec, validate_expert=False).expert == spec
    with pytest.raises(ConfigKeyError, match="validate_expert"):
        dataclasses.replace(smoke, expert=spec)
    with pytest.raises(ConfigKeyError, match="labels students, not a teacher"):
        dataclasses.replace(smoke, expert=spec, validate_expert=False, network="teacher")
    with pytest.raises(ConfigKeyError, match="soft_label_tau_s"):
        dataclasses.replace(smoke, expert=spec + ",margin=5", validate_expert=False, soft_label_tau_s=5.0)


def test_within_the_margin_the_base_choice_stands():
    """``margin=S``: another goal replaces the base's choice only when its copy finished S seconds sooner, so with a
    margin no copy can clear the expert drives the base's mission exactly; a zero margin is the plain expert."""
    config = ExploreConfig(backend="event", time_limit_s=300.0)

    def run(spec: str) -> dict:
        return explore(Exploration(build_world(resolve_map("tiny/four_rooms"), 3, seed=1), make_selector(spec), config,
                                   seed=1))

    base, wide = run("infogain:1,2,2"), run("rollout:3,end,1,2,2,margin=1000")
    assert (wide["sim_time_s"], wide["decisions"]) == (base["sim_time_s"], base["decisions"])
    plain, zero = run("rollout:3,end,1,2,2"), run("rollout:3,end,1,2,2,margin=0")
    assert plain["sim_time_s"] == zero["sim_time_s"] and plain["sim_time_s"] < base["sim_time_s"]
    assert make_selector("rollout:3,end,margin=2.5,students").margin_s == 2.5
    for bad in ("rollout:3,end,margin=-1", "rollout:3,end,margin=inf", "rollout:3,end,margin=1,margin=2",
                "rollout:3,60,margin=5"):
        with pytest.raises(MjexploreError, match="rollout takes K,H"):
            make_selector(bad)


@pytest.mark.parametrize("spec", ["rollout:3,end,1,2,2,margin=2", "rollout:3,end,1,2,2,futures=2,margin=2"])
def test_with_a_margin_pruned_copies_change_no_choice(spec):
    """Copies stopped once they can no longer win leave every choice as it was with every copy run to its end."""
    config = ExploreConfig(backend="event", time_limit_s=300.0)

    def run(prune: bool) -> tuple[dict, list]:
        expert = make_selector(spec)
        expert.prune = prune
        choices = []
        scored_choice = expert.scored_choice

        def recording(view, also=None, before=()):
            choice, scored = scored_choice(view, also, before)
            choices.append((None if choice is None else choice.xy, [s for _, s in scored]))
            return choice, scored

        expert.scored_choice = recording
        m = explore(Exploration(build_world(resolve_map("tiny/four_rooms"), 3, seed=2), expert, config, seed=2))
        return m, choices

    (full, full_choices), (pruned, pruned_choices) = run(False), run(True)
    assert (pruned["sim_time_s"], pruned["decisions"]) == (full["sim_time_s"], full["decisions"])
    assert [c for c, _ in pruned_choices] == [c for c, _ in full_choices]
    cut = [(a, b) for (_, fs), (_, ps) in zip(full_choices, pruned_choices) for a, b in zip(fs, ps) if a != b]
    assert cut and all(b == -np.inf and a > -np.inf for a, b in cut)  # some copies were stopped, only losing ones
    # The first candidate (the base's choice) is always scored in full.
    assert all(fs[0] == ps[0] for (_, fs), (_, ps) in zip(full_choices, pruned_choices) if fs)


@pytest.mark.parametrize("futures", [0, 1, 2, 3, 8])
def test_pruning_keeps_every_choice_on_random_completion_times(monkeypatch, futures):
    """Against stub copies with times on the 0.5 s grid (ties and exact margins frequent) and failures: the pruned
    choice is the unpruned one, and a pruned score is either the full one or minus infinity."""
    from mjexplore.decision.selectors.base import Goal

    rng = np.random.default_rng(futures)
    goals = [Goal((float(k), 0.0), k) for k in range(4)]  # the base's choice first
    draws = list(range(futures)) or [None]  # None: the mission's own future
    for _ in range(300):
        times = rng.integers(10, 40, size=(len(goals), len(draws))) * 0.5
        times[rng.random(times.shape) < 0.05] = np.inf  # a failed copy
        margin = float(rng.choice([0.5, 2.0, 5.0]))

        def fake(self, i, goal, future=None, before=(), stop=None, table=times):
            total = table[goal.frontier, 0 if future is None else future]
            if stop is not None:  # the copy's decisions: every 0.5 s before its end
                for t in np.arange(0.5, min(total, 100.0), 0.5):
                    if stop(t):
                        return -np.inf
            return -total

        monkeypatch.setattr(RolloutExpert, "_rollout", fake)
        picks, scores = [], []
        for prune in (False, True):
            expert = RolloutExpert(3, float("inf"), margin_s=margin)
            expert.prune = prune
            scored = []
            for g in goals:
                scored.append((g, expert._score(0, g, draws, (), scored)))
            s = np.array([x for _, x in scored])
            best = int(np.argmax(s))
            picks.append(best if s[best] > -np.inf and s[best] - s[0] >= margin else 0)
            scores.append(s)
        assert picks[0] == picks[1]
        assert all(b == a or b == -np.inf for a, b in zip(*scores))
