"""Random frontier: the floor every planner must beat."""

from __future__ import annotations

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView, goal_at


class RandomFrontier(GoalSelector):
    name = "random"

    def choose(self, view: RobotView) -> Goal | None:
        open_ = self.open_frontiers(view)
        if open_.size == 0:
            return None
        return goal_at(view, int(self.rng.choice(open_)))
