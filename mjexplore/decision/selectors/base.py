"""The goal-selector protocol shared by classic and learned planners, and what a robot knows when it decides."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mjexplore.mapping.frontiers import Frontier
from mjexplore.maps.grid import GridMap
from mjexplore.planning.costmap import CostmapConfig
from mjexplore.planning.reach import within_radius


@dataclass(frozen=True)
class Goal:
    """A goal handed to a robot: a world point, usually a frontier centre (``frontier`` indexes the view's list)."""

    xy: tuple[float, float]
    frontier: int | None = None


@dataclass(frozen=True)
class MapRules:
    """How the mission turns a map into choices: selectors that build their own candidates (from the team's merged
    map, say) build them as the mission does."""

    costmap: CostmapConfig
    snap_radius_m: float
    """How far a robot's position snaps to a traversable cell (`NavigatorConfig.snap_radius_m`)."""
    frontier_min_size_cells: int
    """Smaller frontier clusters are no choices (`ExploreConfig.frontier_min_size_cells`)."""
    blacklist_radius_m: float = 1.0
    """A robot's choices leave out frontiers this close to a goal it gave up on
    (`ExploreConfig.blacklist_radius_m`)."""


@dataclass(frozen=True)
class RobotView:
    """What robot ``index`` knows at a decision: its own map and pose, and what teammates last told it.

    Attributes:
        index: the robot deciding.
        time_s: simulation time.
        pose: (3,) float64 its (x, y, yaw).
        classes: (H, W) int8 of its map (`OccupancyMap.classes`).
        frame: the map's frame.
        frontiers: frontier clusters on its map whose centres it can reach, minus blacklisted ones.
        path_cost_m: (F,) float64 path cost from the robot to each frontier centre (``costs_from`` its pose).
        teammate_xy: (N, 2) float64 last known positions (its own row is exact; NaN if never heard from).
        teammate_goal_xy: (N, 2) float64 last known goals (NaN where none is known; its own row is NaN).
        costs_from: ``costs_from(xy, max_cost_m=inf)`` -> (F,) path costs from any world point to each frontier
            centre on this robot's map, inf beyond ``max_cost_m`` (MinPos ranks teammates with it); ``xy`` (K, 2)
            gives the costs from the nearest of K points, in one search. The explorer searches a 2x coarser
            costmap for these ranking costs.
        first_unbeaten: ``first_unbeaten(xy, frontiers, own_costs_m)`` -> int: the first of ``frontiers``
            (indices, in order of their non-decreasing ``own_costs_m``) whose ``costs_from(xy)`` is not below its
            own cost, or -1; the same answer as comparing `costs_from`'s, by a search that stops there.
        max_range_m: LiDAR range.
        rules: the mission's `MapRules` (None on views not made by a mission, e.g. replayed ones).
        given_up_xy: (K, 2) float64 goals this robot gave up on (``frontiers`` already leaves them out; selectors
            that build their own candidates leave them out with it).
    """

    index: int
    time_s: float
    pose: np.ndarray
    classes: np.ndarray
    frame: GridMap
    frontiers: list[Frontier]
    path_cost_m: np.ndarray
    teammate_xy: np.ndarray
    teammate_goal_xy: np.ndarray
    costs_from: Callable[..., np.ndarray]
    first_unbeaten: Callable[..., int]
    max_range_m: float
    rules: MapRules | None = None
    given_up_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def n_robots(self) -> int:
        return self.teammate_xy.shape[0]

    @property
    def centres_xy(self) -> np.ndarray:
        """(F, 2) float64 frontier centres."""
        return np.array([f.centre_xy for f in self.frontiers], dtype=np.float64).reshape(-1, 2)

    def others(self) -> np.ndarray:
        """Indices of the teammates."""
        return np.array([j for j in range(self.n_robots) if j != self.index], dtype=np.int64)

    def teammate_anchors(self) -> np.ndarray:
        """(K, 2) where teammates are expected to be: their known goal, else their last known position."""
        others = self.others()
        goals = self.teammate_goal_xy[others]
        pos = self.teammate_xy[others]
        anchors = np.where(np.isfinite(goals).all(axis=1, keepdims=True), goals, pos)
        return anchors[np.isfinite(anchors).all(axis=1)]

    def teammate_separation(self, xy: np.ndarray) -> np.ndarray | None:
        """(K,) distance from each of ``xy`` ((K, 2) world) to the nearest `teammate_anchors`, in LiDAR ranges and
        at most 1; None when no teammate is placed."""
        anchors = self.teammate_anchors()
        if not len(anchors):
            return None
        sep = np.linalg.norm(np.asarray(xy)[:, None, :] - anchors[None, :, :], axis=-1).min(axis=1)
        return np.minimum(sep / self.max_range_m, 1.0)

    def claimed(self, radius_m: float) -> np.ndarray:
        """(F,) bool: frontiers within ``radius_m`` of a goal that a teammate is known to pursue."""
        goals = self.teammate_goal_xy[self.others()]
        return within_radius(self.centres_xy, goals[np.isfinite(goals).all(axis=1)], radius_m, closed=False)


class GoalSelector(ABC):
    """Chooses exploration goals. Per-robot selectors implement `choose`; joint (centralized) ones
    set ``joint = True`` and implement `choose_team`.

    The runner calls `reset` at the start of an episode (recurrent policies keep state between decisions).
    A selector returns None for a robot to keep its position (fewer frontiers than robots, paper 3.3.3).
    """

    name: str = ""
    joint: bool = False
    claim_radius_m: float = 2.0
    """Frontiers this close to a teammate's known goal are taken (distinct goals per robot)."""
    uses_info_gain: bool = False
    """Whether `choose` reads ``Frontier.info_gain_m2``; the runner casts the gain rays only for those that do."""
    privileged: bool = False
    """Whether it sees the true map (`bind_truth`): a demonstrator to imitate, never a planner to compare."""
    needs_mission: bool = False
    """Whether it simulates the mission ahead (`bind_exploration`): a runner's mission must drive it."""
    stateless: bool = False
    """Whether a choice depends only on the view (and the bound truth, mission or students, whose state DAgger steps
    at every decision), not on earlier calls: such an expert may label a share of the decisions only (DAgger's
    ``label_fraction``)."""
    needs_students: bool = False
    """Whether it continues its simulated missions with the learners' own policy (`bind_students`): only DAgger,
    which trains them, can drive it."""
    rules_revision: int = 0
    """Counts changes to a learned planner's rules around its network (which choices it may make): the report runs
    a planner's rows again when its revision changes, as when its checkpoint does."""
    redecide_after_new_m2: float = math.inf
    """A robot whose scans since the last decision revealed this much area the team did not know then decides
    again, its goal not yet reached (DME-DRL cuts its moves short so)."""

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        self.rng = rng

    @abstractmethod
    def choose(self, view: RobotView) -> Goal | None:
        """The goal of ``view.index``, or None to stay."""

    def choose_after(self, view: RobotView, goals_before: Sequence[Goal | None]) -> Goal | None:
        """The goal of ``view.index`` once robots 0.. have just been given ``goals_before`` (a team labelled robot
        by robot) and ``view`` hears them. A selector that reads only the view chooses as `choose`; one that
        simulates the mission ahead starts from those goals."""
        return self.choose(view)

    def bind_truth(self, free: np.ndarray) -> None:
        """The true free cells of the episode's map ((H, W) bool on the robots' map frame), given at its start to a
        ``privileged`` selector."""

    def bind_exploration(self, exp) -> None:
        """The mission itself (`Exploration`), given at its start to a ``privileged`` selector that simulates it
        ahead (`RolloutExpert`)."""

    def bind_students(self, students) -> None:
        """The students DAgger trains and acts with (a `StudentPlanner`, a later stage: not imported), given at a
        mission's start to a selector that ``needs_students``; their recurrent state is the mission's."""

    def choose_team(self, views: Sequence[RobotView]) -> list[Goal | None]:
        return [self.choose(v) for v in views]

    def open_frontiers(self, view: RobotView) -> np.ndarray:
        """Indices of frontiers no teammate is known to pursue."""
        return np.flatnonzero(~view.claimed(self.claim_radius_m) & np.isfinite(view.path_cost_m))


def goal_at(view: RobotView, k: int) -> Goal:
    return Goal(tuple(map(float, view.frontiers[k].centre_xy)), int(k))
