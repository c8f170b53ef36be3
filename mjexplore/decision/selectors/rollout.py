"""A demonstrator that looks ahead: each robot's best few frontiers (by information gain's utility) scored by
simulating the team on in a copy of the mission.

Information gain, and its oracle twin that knows the true gain, rank a frontier by what can be seen from it.
What completion time rewards is what the team will have explored soon after: a pocket next to the robot is
worth more than a hall behind it. So for robot i this expert copies the mission at the decision, gives robot
i the candidate, lets information gain decide for everyone else from there on, runs the copy for
``horizon_s`` of simulated time (to its next decision after that), and keeps the candidate whose copy explored
fastest (reachable coverage gained per second; a copy that completed counts the time it took, one that ended
otherwise the whole horizon). The rest of the decision in the copy skips the runner's second pass that ignores
stale claims. The copy shares the mission's future link draws and sensor noise (unless ``fresh_draws``, below):
it is privileged, an expert to imitate, never a planner to compare. On the event backend a copy costs a few
milliseconds; each rollout costs what ``horizon_s`` of the mission does.

With an infinite horizon (``rollout:K,end``) the copies run to the mission's end and the score is the
completion time that information gain would reach from there: this is Bertsekas's rollout algorithm, which is
never slower than its base planner while the copies replay the mission exactly (the base's own choice is
always a candidate). A short horizon is cheaper but myopic: it favours open space now over the pockets that
completion waits for. A robot whose information-gain choice is the goal it already drives to (within
``keep_course_m``) keeps it without rollouts: most decisions are another robot's, and following the base there
keeps the guarantee.

With ``fresh_draws = M`` each candidate is rolled out in M copies that draw their own future links, sensor
noise and odometry noise instead of replaying the mission's, and scores the mean. Every candidate of one choice
sees the same M futures (common random numbers, seeded by the mission's seed, the time and the robot), so their
scores differ by the choice, not by the draw. A candidate whose copy fails in any future scores minus infinity:
failing is worse than any delay. What is left of the expert's lead then comes from what the copy knows of the
present (the true map, every teammate's map, pose and goal) and the look ahead, not from knowing which messages
will fail, which no student can learn. The guarantee is lost. docs/imitation.md, "Where the rollout's lead
comes from".

With ``by_students`` (``rollout:K,end,...,students``) the copies continue with the students DAgger trains, not
with information gain: each copy takes a copy of their recurrent state, and the students' own choice is always a
candidate (DAgger passes it as ``also``). The label is then one step of policy improvement over the students
themselves (approximate policy iteration; "expert iteration"): it departs from their choice only where a copy
finished sooner with another goal, so a student learns corrections of its own policy rather than another
planner's. Information gain's utility still names the other K candidates.

Most rolled-out choices are near-ties that one sampled future decides (a median gap of 2-3 s between the best two
copies in a DAgger iteration of `dagger_v1_api.yaml`). With ``margin_s`` another goal replaces the base's choice
only when its copy finished at least that much sooner, so a label departs from the base only where the rollouts
say it clearly should (the guarantee still holds: the choice is the base's or a faster one). Only the choice
counts then, not the scores, so a candidate's copies stop as soon as their times so far rule it out (more than the
base's mean less the margin, or no less than the best mean so far, summed over the futures): the choice is the
same as with every copy run to its end (``prune``), and a candidate ruled out so scores minus infinity.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence

import numpy as np

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView, goal_at
from mjexplore.decision.selectors.infogain import InfoGainWeights, InformationGain


class RolloutExpert(GoalSelector):
    name = "rollout"
    stateless = True
    uses_info_gain = True
    privileged = True
    needs_mission = True
    """It decides on the mission itself, so only a runner's mission can drive it (not the team env's actions)."""

    def __init__(self, candidates: int = 3, horizon_s: float = 60.0, weights: InfoGainWeights = InfoGainWeights(),
                 keep_course_m: float = 1.0, fresh_draws: int = 0, by_students: bool = False, margin_s: float = 0.0):
        if candidates < 1 or not horizon_s > 0:
            raise ValueError(f"rollout: candidates >= 1 and horizon_s > 0, got {candidates}, {horizon_s}")
        self.candidates, self.horizon_s = int(candidates), float(horizon_s)
        self.base = InformationGain(weights)
        self._exp = None  # the mission (`mjexplore.mission.runner.Exploration`, a later stage: not imported)
        self.rollouts = 0
        self.keep_course_m = float(keep_course_m)
        if fresh_draws != int(fresh_draws) or fresh_draws < 0:
            raise ValueError(f"rollout: fresh_draws is a whole number >= 0, got {fresh_draws}")
        self.fresh_draws = int(fresh_draws)
        self.needs_students = bool(by_students)
        if self.needs_students and horizon_s != float("inf"):
            raise ValueError("rollout: continuing with the students scores completion times: the horizon is 'end'")
        self._students = None  # the students' planner (`StudentPlanner`), bound by DAgger
        if not 0 <= margin_s < float("inf"):
            raise ValueError(f"rollout: margin_s is a finite number >= 0, got {margin_s}")
        if margin_s > 0 and horizon_s != float("inf"):
            raise ValueError("rollout: a margin is in seconds of completion time: the horizon is 'end'")
        self.margin_s = float(margin_s)
        self.prune = self.margin_s > 0
        """Stop a candidate's copies once they cannot change the choice (see the module); with a margin only."""

    def bind_students(self, students) -> None:
        self._students = students

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        super().reset(n_robots, rng)
        self.base.reset(n_robots, rng)

    def bind_exploration(self, exp) -> None:
        self._exp = exp

    def choose(self, view: RobotView) -> Goal | None:
        self._refuse_without_base_choice()
        return self.scored_choice(view)[0]

    def choose_after(self, view: RobotView, goals_before: Sequence[Goal | None]) -> Goal | None:
        """Its copies start from ``goals_before``, not the mission's goals: labelling a team so is Bertsekas's
        one-robot-at-a-time multiagent rollout."""
        self._refuse_without_base_choice()
        return self.scored_choice(view, before=goals_before)[0]

    def _refuse_without_base_choice(self) -> None:
        if self.needs_students:  # its base choice is the students', which only the caller knows
            raise RuntimeError("RolloutExpert continued by the students needs their choice: scored_choice(view, also)")

    def scored_choice(self, view: RobotView, also: Goal | None = None, before: Sequence[Goal | None] = ()
                      ) -> tuple[Goal | None, list[tuple[Goal, float]]]:
        """The choice and the (goal, score) of every candidate rolled out (none where the base's choice stands
        without rollouts; minus infinity for one whose copies failed or were stopped, `prune`). ``also`` (e.g. a
        student's goal) joins the candidates where it is another frontier: its score tells a student how much its
        own choice costs, and the choice stays at least the base's. With
        ``by_students``, ``also`` is the base's choice: it is ranked first, and a ``also`` of None (stay) stands.
        ``before``: goals robots 0.. take in each copy first (`choose_after`)."""
        if len(before) not in (0, view.index):
            raise ValueError(f"rollout: {len(before)} goals before robot {view.index} (none, or one per robot before)")
        if self._exp is None:
            raise RuntimeError("RolloutExpert simulates the mission ahead: the runner binds it (bind_exploration)")
        if self.needs_students and self._students is None:
            raise RuntimeError("RolloutExpert continues with the students: DAgger binds them (bind_students)")
        if self.needs_students and (also is None or also.frontier is None):
            return also, []  # the students stay: nothing to improve on
        open_, utility = self.base.utilities(view)
        if open_.size == 0:
            return (also if self.needs_students else None), []
        ranked = [int(k) for k in open_[np.argsort(-utility, kind="stable")[: self.candidates]]]
        if self.needs_students:  # the students' choice is the base: it comes first, and a kept course keeps it
            ranked = [int(also.frontier)] + [k for k in ranked if k != also.frontier]
        elif also is not None and also.frontier is not None and also.frontier not in ranked:
            ranked.append(int(also.frontier))
        if len(ranked) == 1 or self._keeps_course(view.index, goal_at(view, ranked[0])):
            return goal_at(view, ranked[0]), []
        futures = self._futures(view)
        scored = []
        for k in ranked:
            goal = goal_at(view, k)
            scored.append((goal, self._score(view.index, goal, futures, before, scored)))
        scores = np.array([s for _, s in scored])
        best = int(np.argmax(scores))
        if scores[best] == -np.inf or not scores[best] - scores[0] >= self.margin_s:
            best = 0  # the base's choice (ranked first) stands within the margin, and where every copy failed
        return scored[best][0], scored

    def _score(self, i: int, goal: Goal, futures: list, before: Sequence[Goal | None],
               scored: list[tuple[Goal, float]]) -> float:
        """The mean score of robot i taking ``goal`` over ``futures``; with `prune`, minus infinity as soon as the
        copies' times so far rule it out against the candidates ``scored`` before it (the base's first)."""
        if not (self.prune and scored):
            return float(np.mean([self._rollout(i, goal, f, before) for f in futures]))
        n = len(futures)
        # Chosen only with a mean time <= the base's less the margin, and < the best mean so far (argmax: the first).
        most = n * (-scored[0][1] - self.margin_s)
        below = n * min(-s for _, s in scored)
        times: list[float] = []
        for f in futures:
            spent = sum(times)
            elapsed = -self._rollout(i, goal, f, before, stop=lambda t: spent + t > most or spent + t >= below)
            if not np.isfinite(elapsed):
                return -float("inf")
            times.append(elapsed)
        return float(np.mean([-t for t in times]))  # as the unpruned score sums them, to the last bit

    def _futures(self, view: RobotView) -> list[tuple[np.random.SeedSequence, ...] | None]:
        """The futures every candidate of this choice is rolled out in: the mission's own (None), or the seeds of
        ``fresh_draws`` futures' (links, noise) draws, fixed here so that every candidate replays them. They are
        seeded by the mission's seed, the decision's time and the robot, so the choice still depends on the view
        and the bound mission alone (``stateless``)."""
        if not self.fresh_draws:
            return [None]
        root = np.random.SeedSequence([int(self._exp.seed), round(view.time_s * 1000), view.index])
        return [tuple(f.spawn(2)) for f in root.spawn(self.fresh_draws)]

    def _keeps_course(self, i: int, best: Goal) -> bool:
        """Whether information gain would keep robot i on the goal it drives to (the same frontier, its centre
        moved less than ``keep_course_m`` as the map grew): then its choice stands without rollouts."""
        current = self._exp.goals[i]
        return (self.keep_course_m > 0 and current is not None
                and np.hypot(best.xy[0] - current.xy[0], best.xy[1] - current.xy[1]) < self.keep_course_m)

    def _rollout(self, i: int, goal: Goal, future: tuple[np.random.SeedSequence, ...] | None = None,
                 before: Sequence[Goal | None] = (), stop: Callable[[float], bool] | None = None) -> float:
        """Reachable coverage gained per simulated second when robot i takes ``goal`` now (with the horizon to the
        end: minus the time to completion); with ``future``, in a copy whose random draws are seeded by it; with
        ``before``, robots 0.. take those goals first. ``stop(elapsed_s)``: with the horizon to the end, a copy
        that it stops at one of its decisions scores minus infinity (it could no longer win)."""
        exp = self._exp
        # The world is read-only; the copy decides with information gain (or the students, their state copied),
        # records nothing and films nothing.
        policy = self._students_copy() if self.needs_students else self.base
        memo = {id(exp.world): exp.world, id(exp.selector): policy, id(exp.tick_hooks): []}
        sim = copy.deepcopy(exp, memo)
        self.rollouts += 1
        if future is not None:
            sim.comm.rng, sim.sim.rng = (np.random.default_rng(seq) for seq in future)
        start_s, start_cov = sim.sim.time_s, sim.explored_fraction()
        for k, g in enumerate(before):
            sim.set_goal(k, g)
        sim.set_goal(i, goal)
        for j in range(i + 1, exp.world.n_robots):  # the rest of this decision, as the runner would make it
            sim.set_goal(j, policy.choose(sim.view(j)))
        sim.end_decision()
        end_s = start_s + self.horizon_s
        while not sim.done:
            sim.run_until_decision()
            if sim.done or sim.sim.time_s >= end_s:
                break
            if stop is not None and stop(sim.sim.time_s - start_s):
                return -float("inf")
            sim.decide()
        elapsed = sim.sim.time_s - start_s
        completed = sim.termination_reason == "coverage"
        if self.horizon_s == float("inf"):  # to the end: the completion time, exactly (a copy that failed: worst)
            return -elapsed if completed else -float("inf")
        if not completed:  # an early end (given up, time limit) is no quicker exploration
            elapsed = max(elapsed, self.horizon_s)
        return (sim.explored_fraction() - start_cov) / max(elapsed, 1e-6)

    def _students_copy(self) -> GoalSelector:
        """The bound students' planner with its own copy of their recurrent state and goals; the networks (and
        their random generator, unused by deterministic students) are shared, not copied."""
        st = self._students
        if not st.deterministic:
            raise RuntimeError("RolloutExpert continues with deterministic students only (their generator is shared)")
        memo = {id(net): net for net in st.students}
        memo[id(st.generator)] = st.generator
        return copy.deepcopy(st, memo)
