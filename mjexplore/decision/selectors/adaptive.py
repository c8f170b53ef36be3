"""One planner in narrow space, another in open space, told apart by the robot's own map.

Why: on training maps (event world, 3 robots) the best classic planner depends on the kind of building. In rooms
and mazes MinPos, or information gain weighting distance and coordination twice, beats the default weights; in
open halls and game maps information gain with even weights beats both with full communication
(docs/imitation.md, "Which planner for which map" and "An expert for open and narrow maps"). A robot can tell the
two kinds from what it has mapped: the mean distance from its known free cells to the nearest wall it has seen
(about 1 m in corridors and small rooms, 2 m and more in halls), so the switch needs nothing privileged.
"""

from __future__ import annotations

import cv2
import numpy as np

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.decision.selectors.infogain import InfoGainWeights, InformationGain
from mjexplore.decision.selectors.minpos import MinPos
from mjexplore.mapping.cells import FREE, OCCUPIED


def wall_clearance_m(view: RobotView) -> float:
    """Mean distance (m) from the view's known free cells to the nearest known occupied cell (unknown cells count
    as no wall); 0 with no free cell, and large where no wall is known."""
    free = view.classes == FREE
    if not free.any():
        return 0.0
    not_wall = (view.classes != OCCUPIED).astype(np.uint8)
    if not_wall.all():
        return float(max(view.classes.shape) * view.frame.cell_size_m)
    dist = cv2.distanceTransform(not_wall, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return float(dist[free].mean()) * view.frame.cell_size_m


class AdaptivePlanner(GoalSelector):
    """Where `wall_clearance_m` is below ``threshold_m``: MinPos, or information gain with ``narrow_weights``;
    else information gain with ``weights``."""

    name = "adaptive"
    stateless = True
    uses_info_gain = True

    def __init__(self, threshold_m: float = 1.5, weights: InfoGainWeights = InfoGainWeights(1.0, 2.0, 2.0),
                 narrow_weights: InfoGainWeights | None = None):
        if not threshold_m >= 0:
            raise ValueError(f"threshold_m must be a distance >= 0, got {threshold_m}")
        self.threshold_m = threshold_m
        self.narrow = MinPos() if narrow_weights is None else InformationGain(narrow_weights)
        self.open = InformationGain(weights)

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        super().reset(n_robots, rng)
        self.narrow.reset(n_robots, rng)
        self.open.reset(n_robots, rng)

    def choose(self, view: RobotView) -> Goal | None:
        narrow = wall_clearance_m(view) < self.threshold_m
        return (self.narrow if narrow else self.open).choose(view)
