"""A demonstrator that looks ahead: each robot's best few frontiers (by information gain's utility) scored by
simulating the team on in a copy of the mission.

Information gain, and its oracle twin that knows the true gain, rank a frontier by what can be seen from it.
What completion time rewards is what the team will have explored soon after: a pocket next to the robot is
worth more than a hall behind it. So for robot i this expert copies the mission at the decision, gives robot
i the candidate, lets information gain decide for everyone else from there on, runs the copy for
``horizon_s`` of simulated time (to its next decision after that), and keeps the candidate whose copy explored
fastest (reachable coverage gained per second; a copy that completed counts the time it took, one that ended
otherwise the whole horizon). The rest of the decision in the copy skips the runner's second pass that ignores
stale claims. The copy shares the mission's future link draws and sensor noise: it is privileged, an expert to
imitate, never a planner to compare. On the event backend a copy costs a few milliseconds; each rollout costs
what ``horizon_s`` of the mission does.
"""

from __future__ import annotations

import copy

import numpy as np

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView, goal_at
from mjexplore.decision.selectors.infogain import InfoGainWeights, InformationGain


class RolloutExpert(GoalSelector):
    name = "rollout"
    uses_info_gain = True
    privileged = True
    needs_mission = True
    """It decides on the mission itself, so only a runner's mission can drive it (not the team env's actions)."""

    def __init__(self, candidates: int = 3, horizon_s: float = 60.0, weights: InfoGainWeights = InfoGainWeights()):
        if candidates < 1 or not 0 < horizon_s < float("inf"):
            raise ValueError(f"rollout: candidates >= 1 and horizon_s > 0, got {candidates}, {horizon_s}")
        self.candidates, self.horizon_s = int(candidates), float(horizon_s)
        self.base = InformationGain(weights)
        self._exp = None  # the mission (`mjexplore.mission.runner.Exploration`, a later stage: not imported)
        self.rollouts = 0

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        super().reset(n_robots, rng)
        self.base.reset(n_robots, rng)

    def bind_exploration(self, exp) -> None:
        self._exp = exp

    def choose(self, view: RobotView) -> Goal | None:
        if self._exp is None:
            raise RuntimeError("RolloutExpert simulates the mission ahead: the runner binds it (bind_exploration)")
        open_, utility = self.base.utilities(view)
        if open_.size == 0:
            return None
        ranked = open_[np.argsort(-utility, kind="stable")[: self.candidates]]
        if ranked.size == 1:
            return goal_at(view, int(ranked[0]))
        scores = [self._rollout(view.index, goal_at(view, int(k))) for k in ranked]
        return goal_at(view, int(ranked[int(np.argmax(scores))]))

    def _rollout(self, i: int, goal: Goal) -> float:
        """Reachable coverage gained per simulated second when robot i takes ``goal`` now."""
        exp = self._exp
        # The world is read-only; the copy decides with information gain, records nothing and films nothing.
        memo = {id(exp.world): exp.world, id(exp.selector): self.base, id(exp.tick_hooks): []}
        sim = copy.deepcopy(exp, memo)
        self.rollouts += 1
        start_s, start_cov = sim.sim.time_s, sim.explored_fraction()
        sim.set_goal(i, goal)
        for j in range(i + 1, exp.world.n_robots):  # the rest of this decision, as the runner would make it
            sim.set_goal(j, self.base.choose(sim.view(j)))
        sim.end_decision()
        end_s = start_s + self.horizon_s
        while not sim.done:
            sim.run_until_decision()
            if sim.done or sim.sim.time_s >= end_s:
                break
            sim.decide()
        elapsed = sim.sim.time_s - start_s
        if sim.termination_reason != "coverage":  # an early end (given up, time limit) is no quicker exploration
            elapsed = max(elapsed, self.horizon_s)
        return (sim.explored_fraction() - start_cov) / max(elapsed, 1e-6)
