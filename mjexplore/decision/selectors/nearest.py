"""Nearest frontier (Yamauchi 1998): each robot heads for the closest frontier by path cost."""

from __future__ import annotations

import numpy as np

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView, goal_at


class NearestFrontier(GoalSelector):
    name = "nearest"
    stateless = True

    def choose(self, view: RobotView) -> Goal | None:
        open_ = self.open_frontiers(view)
        if open_.size == 0:
            return None
        return goal_at(view, int(open_[np.argmin(view.path_cost_m[open_])]))
