"""Goal selectors: one protocol (`GoalSelector`) for classic and learned planners, looked up by name."""

from __future__ import annotations

from collections.abc import Callable

from mjexplore.errors import MjexploreError
from mjexplore.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.selectors.infogain import InformationGain
from mjexplore.selectors.minpos import MinPos
from mjexplore.selectors.nearest import NearestFrontier
from mjexplore.selectors.random_frontier import RandomFrontier


def _learned(class_name: str) -> Callable[..., GoalSelector]:
    """A factory that imports the learned planners (and torch, 1.5-2 s) only when one is made."""

    def make(**kwargs) -> GoalSelector:
        try:
            from mjexplore.selectors import learned
        except ModuleNotFoundError as exc:
            if exc.name != "torch":
                raise
            raise MjexploreError("the learned planners need PyTorch, which is not installed: "
                                 "pip install 'mjexplore[learn]'") from None
        return getattr(learned, class_name)(**kwargs)

    return make


_REGISTRY: dict[str, Callable[..., GoalSelector]] = {
    "nearest": NearestFrontier,
    "infogain": InformationGain,
    "minpos": MinPos,
    "random": RandomFrontier,
    "mrsac": _learned("MrSacPlanner"),  # a classic exploration does without torch
    "student": _learned("StudentPlanner"),
}
LEARNED = ("mrsac", "student")
"""Planners that take a ``checkpoint`` (by default the shipped one for the team size)."""


def register(name: str, factory: Callable[..., GoalSelector]) -> None:
    """Make a selector available by name (learned planners register themselves this way)."""
    _REGISTRY[name] = factory


def planner_names() -> list[str]:
    return sorted(_REGISTRY)


def make_selector(name: str, **kwargs) -> GoalSelector:
    """The selector called ``name``; ``"student=PATH"`` / ``"mrsac=PATH"`` name a learned planner's checkpoint
    (how sweeps pass checkpoints: ``--planners nearest student=runs/s6/best.pt``).

    Raises:
        MjexploreError: unknown name, listing the valid ones.
    """
    name, sep, checkpoint = name.partition("=")
    if sep:
        if name not in LEARNED:
            raise MjexploreError(f"planner {name!r} takes no checkpoint (only {', '.join(LEARNED)} do)")
        kwargs = {"checkpoint": checkpoint} | kwargs
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise MjexploreError(f"unknown planner {name!r}; valid planners: {', '.join(planner_names())}") from None
    return factory(**kwargs)


__all__ = ["Goal", "GoalSelector", "RobotView", "make_selector", "planner_names", "register"]
