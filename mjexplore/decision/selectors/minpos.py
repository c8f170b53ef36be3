"""MinPos (Bautin, Simonin & Charpillet, 2012): go where you are the closest robot, or nearly so.

For robot i and frontier f, the rank is the number of teammates closer to f than i (path costs on i's
own map, from the teammates' last known positions). The robot takes the frontier of lowest rank, ties
broken by its own path cost. It spreads the team without negotiation and needs only positions.
"""

from __future__ import annotations

import numpy as np

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView, goal_at


class MinPos(GoalSelector):
    name = "minpos"
    stateless = True

    def choose(self, view: RobotView) -> Goal | None:
        open_ = self.open_frontiers(view)
        if open_.size == 0:
            return None
        mine = view.path_cost_m[open_]  # from the same search as the teammates' costs, so ranks compare
        # Only costs below mine matter, so the teammates' searches can stop at my largest cost.
        cap = float(mine.max(initial=0.0))
        known = [j for j in view.others() if np.isfinite(view.teammate_xy[j]).all()]
        if known:
            # A frontier has rank 0 when no teammate is nearer. The best frontier is the nearest of rank 0 when
            # there is one (usually): one search from all teammates, stopped at the first frontier in order of
            # my cost that none of them is nearer to. Else the ranks are counted.
            order = np.argsort(mine, kind="stable")  # equal costs in frontier order, as an argmin takes them
            k = view.first_unbeaten(view.teammate_xy[known], open_[order], mine[order])
            if k >= 0:
                return goal_at(view, int(open_[order[k]]))
        rank = np.zeros(open_.size, dtype=np.int64)
        for j in known:
            rank += view.costs_from(view.teammate_xy[j], cap)[open_] < mine
        best = np.lexsort((mine, rank))[0]
        return goal_at(view, int(open_[best]))
