"""Goal selectors: one protocol (`GoalSelector`) for classic and learned planners; the classic ones by name.

The learned planners (`mjexplore.policies.planners`) sit on the same protocol one stage later, where their
networks are; `mjexplore.policies.registry` looks up every planner by name.
"""

from __future__ import annotations

from collections.abc import Callable

from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.decision.selectors.infogain import InformationGain
from mjexplore.decision.selectors.minpos import MinPos
from mjexplore.decision.selectors.nearest import NearestFrontier
from mjexplore.decision.selectors.random_frontier import RandomFrontier

CLASSIC: dict[str, Callable[..., GoalSelector]] = {
    "nearest": NearestFrontier,
    "infogain": InformationGain,
    "minpos": MinPos,
    "random": RandomFrontier,
}
"""The classic planners by name."""

__all__ = ["CLASSIC", "Goal", "GoalSelector", "InformationGain", "MinPos", "NearestFrontier", "RandomFrontier",
           "RobotView"]
