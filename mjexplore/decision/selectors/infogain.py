"""Information gain with path cost and a coordination factor, after Colares & Chaimowicz (2016).

As the paper's section 5 describes it: each frontier's expected information gain (unknown area visible
from its centre) is traded against the path length to it, and a coordination factor pushes robots
apart. Here, for robot i and frontier f (all terms normalised to [0, 1] over the candidates)::

    U_i(f) = w_gain * IG(f) / max IG  -  w_dist * D_i(f) / max D  +  w_coord * C_i(f)  -  w_mate * L_i(f)
    C_i(f) = min(1, min_j |f - p_j| / R)
    L_i(f) = max(0, D_i(f) - min_j D_j(f)) / max D

where p_j is teammate j's known goal (or its last known position when no goal is known) and R the
LiDAR range: a frontier a teammate will see anyway is worth less. L is MinPos's idea made a cost: how much
nearer, by path, the nearest known teammate (from its last known position) is to the frontier. Its weight is 0
by default (the paper's planner); the coordination term only sees straight-line distances to where teammates
head, which walls make a poor guide in mazes and rooms, where MinPos beats information gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView, goal_at
from mjexplore.mapping.frontiers import GAIN_RAYS, visible_unknown_m2
from mjexplore.mapping.cells import OCCUPIED, UNKNOWN


@dataclass(frozen=True)
class InfoGainWeights:
    gain: float = 1.0
    distance: float = 1.0
    coordination: float = 0.5
    teammate: float = 0.0
    """Weight of the teammate-lead term L (0: the paper's planner, no extra search)."""


class InformationGain(GoalSelector):
    name = "infogain"
    stateless = True
    uses_info_gain = True

    def __init__(self, weights: InfoGainWeights = InfoGainWeights()):
        self.weights = weights

    def choose(self, view: RobotView) -> Goal | None:
        open_, utility = self.utilities(view)
        if open_.size == 0:
            return None
        return goal_at(view, int(open_[np.argmax(utility)]))

    def utilities(self, view: RobotView) -> tuple[np.ndarray, np.ndarray]:
        """The open frontiers (indices into the view's) and their utility U_i."""
        open_ = self.open_frontiers(view)
        if open_.size == 0:
            return open_, np.zeros(0)
        w = self.weights
        gain = self.gains_m2(view, open_)
        dist = view.path_cost_m[open_]
        utility = w.gain * gain / max(gain.max(), 1e-9) - w.distance * dist / max(dist.max(), 1e-9)
        sep = view.teammate_separation(view.centres_xy[open_])
        if sep is not None:
            utility = utility + w.coordination * sep
        if w.teammate:
            known = [j for j in view.others() if np.isfinite(view.teammate_xy[j]).all()]
            if known:
                # Beyond my largest cost no teammate is nearer than I am: the search stops there (inf: no lead).
                mate = view.costs_from(view.teammate_xy[known], float(dist.max()))[open_]
                utility = utility - w.teammate * np.maximum(dist - mate, 0.0) / max(dist.max(), 1e-9)
        return open_, utility

    def gains_m2(self, view: RobotView, frontiers: np.ndarray) -> np.ndarray:
        """(K,) the information gain of each of ``frontiers`` (indices into the view's)."""
        return np.array([view.frontiers[k].info_gain_m2 for k in frontiers])


class OracleInformationGain(InformationGain):
    """Information gain whose gain is the free area each frontier truly opens: the unknown cells that are free on
    the true map and in view of its centre through the true walls. A privileged demonstrator for imitation (a
    student cannot see it, but can learn what its own map predicts of it); it is no planner to compare."""

    name = "oracle"
    uses_info_gain = False
    privileged = True

    def __init__(self, weights: InfoGainWeights = InfoGainWeights()):
        super().__init__(weights)
        self._free: np.ndarray | None = None

    def bind_truth(self, free: np.ndarray) -> None:
        self._free = np.asarray(free, dtype=bool)

    def gains_m2(self, view: RobotView, frontiers: np.ndarray) -> np.ndarray:
        if self._free is None:
            raise RuntimeError("OracleInformationGain decides on the true map: the runner binds it (bind_truth)")
        seen_through = view.classes.copy()  # unknown cells as the truth has them: walls block, free is counted
        seen_through[(view.classes == UNKNOWN) & ~self._free] = OCCUPIED
        centres = np.array([view.frontiers[k].centre_cell for k in frontiers], dtype=np.int64)
        return visible_unknown_m2(seen_through, view.frame, centres, view.max_range_m, GAIN_RAYS)

