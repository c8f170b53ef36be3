"""What a learned planner may choose at a decision: frontier centres as pixels of its observation, and the rules
that turn chosen pixels into goals.

One home for the team's choices (`Candidates`, MR-SAC's view: every robot on the merged map) and one robot's
(`LocalCandidates`, a student's view: its own map), so the environments that train the networks and the planners
that run them build the very same observation, mask and goals.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mjexplore.decision.features import feature_layers
from mjexplore.decision.observation import N_MAP_LAYERS, Observation, build_observation
from mjexplore.decision.selectors.base import Goal, RobotView
from mjexplore.errors import MjexploreError
from mjexplore.mapping.frontiers import ROUGH_GAIN_RAYS, find_frontiers
from mjexplore.planning import build_costmap
from mjexplore.planning.reach import reachable_from_any, within_radius


class InvalidActionError(MjexploreError, ValueError):
    """An action outside the action mask (or a mask of the wrong shape)."""


@dataclass(frozen=True)
class Candidates:
    """The team's choices at a decision: frontiers and where they land in the observation."""

    obs: Observation
    frontier_xy: np.ndarray
    mask: np.ndarray
    """(n, S*S) bool (handed out as int8, see `mjexplore.envs.team.handed_out_mask`)."""
    pixel_to_frontier: dict[int, int]
    robot_pixel: np.ndarray
    """(n,) flat pixel of each robot."""


@dataclass(frozen=True)
class LocalCandidates:
    """What one robot may choose at a decision, from its own knowledge.

    Attributes:
        obs: its local observation; ``robot_px`` rows of teammates never heard of are (-1, -1).
        frontier_xy: (F, 2) float64 frontier centres of its own view (``exp.view(i).frontiers`` order).
        mask: (S*S,) bool allowed pixels (handed out in ``infos`` as int8).
        pixel_to_frontier: flat pixel -> index into ``frontier_xy`` (the largest frontier of a pixel).
        own_pixel: flat pixel of the robot itself.
        features: (5, S, S) float32 frontier feature layers (`mjexplore.decision.features`), when asked for.
    """

    obs: Observation
    frontier_xy: np.ndarray
    mask: np.ndarray
    pixel_to_frontier: dict[int, int]
    own_pixel: int
    features: np.ndarray | None = None


def drop_blacklisted(frontiers: list, blacklist, radius_m: float) -> list:
    """Frontiers farther than ``radius_m`` from every given-up goal in ``blacklist`` ((K, 2) world points)."""
    if len(blacklist) == 0 or not frontiers:
        return frontiers
    near = within_radius(np.array([f.centre_xy for f in frontiers]), blacklist, radius_m)
    return [f for f, bad in zip(frontiers, near) if not bad]


def frontier_pixels(obs: Observation, size: int) -> dict[int, int]:
    """Flat pixel -> index of the frontier drawn there; of several frontiers in one pixel, the first (largest)."""
    pixel_to_frontier: dict[int, int] = {}
    for k, px in enumerate((obs.frontier_px[:, 0] * size + obs.frontier_px[:, 1]).tolist()):
        pixel_to_frontier.setdefault(px, k)
    return pixel_to_frontier


def nearest_pixel(pixels: np.ndarray, a: int, size: int) -> int:
    """Of flat ``pixels`` (non-empty) of an S x S image, the one nearest pixel ``a``; of equals, the first listed."""
    px = np.asarray(pixels, dtype=np.int64)
    return int(px[np.argmin((px // size - a // size) ** 2 + (px % size - a % size) ** 2)])


def candidates_from_classes(
    classes: np.ndarray, frame, robot_xy: np.ndarray, costmap_config, snap_radius_m: float, min_size_cells: int,
    max_range_m: float, obs_size: int, blacklist=(), blacklist_radius_m: float = 1.0,
) -> Candidates:
    """The team's choices on a classified map: frontiers reachable by some robot, the observation, the mask.

    Shared by the environment (on the team map) and the ``mrsac`` planner (on the robots' merged views).
    """
    costmap = build_costmap(classes, frame, costmap_config)
    reachable = reachable_from_any(costmap, robot_xy, snap_radius_m)
    frontiers = find_frontiers(classes, frame, min_size_cells, reachable=reachable, max_range_m=max_range_m,
                               n_rays=ROUGH_GAIN_RAYS)
    frontiers = drop_blacklisted(frontiers, blacklist, blacklist_radius_m)
    fxy = np.array([f.centre_xy for f in frontiers], dtype=np.float64).reshape(-1, 2)
    obs = build_observation(classes, frame, fxy, robot_xy, obs_size)
    pixel_to_frontier = frontier_pixels(obs, obs_size)
    n = len(robot_xy)
    mask = np.zeros((n, obs_size * obs_size), dtype=bool)
    mask[:, list(pixel_to_frontier)] = True
    robot_pixel = obs.robot_px[:, 0] * obs_size + obs.robot_px[:, 1]
    if len(pixel_to_frontier) < n:
        mask[np.arange(n), robot_pixel] = True  # too few frontiers: a robot may stay where it is
    return Candidates(obs, fxy, mask, pixel_to_frontier, robot_pixel)


def without_given_up(cand: Candidates, blacklists, radius_m: float) -> Candidates:
    """``cand`` with each robot's mask row hiding the frontiers within ``radius_m`` of a goal it gave up on
    (``blacklists[i]``: (K, 2) world points); a robot left with nothing may stay."""
    mask = cand.mask.copy()
    for i, bl in enumerate(blacklists):
        if len(bl) == 0 or not len(cand.frontier_xy):
            continue
        near = within_radius(cand.frontier_xy, bl, radius_m)
        for px, k in cand.pixel_to_frontier.items():
            if near[k]:
                mask[i, px] = False
        if not mask[i].any():
            mask[i, cand.robot_pixel[i]] = True  # nothing left for this robot: it may stay
    return dataclasses.replace(cand, mask=mask)


def assign_goals(action: np.ndarray, cand: Candidates, obs_size: int) -> tuple[list[Goal | None], np.ndarray]:
    """Goals for allowed pixel actions (one per robot); returns them and the pixels actually executed.

    Goals are distinct: a robot whose frontier an earlier robot took goes to the nearest frontier no one took
    that its mask allows. A robot may keep its position (its own pixel) only while there are fewer frontiers
    than robots, and only as many robots as there are robots to spare: the others that asked to stay go to the
    nearest free frontier they may go to. Without that limit a deterministic policy that has every robot stay
    would leave the team idle, re-deciding the same thing, until the time limit.
    """
    n, s = len(action), obs_size
    frontier_px = list(cand.pixel_to_frontier)
    executed = np.asarray(action, dtype=np.int64).reshape(-1).copy()
    goals: list[Goal | None] = [None] * n
    taken: set[int] = set()

    def nearest_free(i: int, a: int) -> int | None:
        free = [p for p in frontier_px if p not in taken and cand.mask[i, p]]
        return nearest_pixel(free, a, s) if free else None

    def go(i: int, a: int) -> None:
        executed[i] = a
        taken.add(a)
        k = cand.pixel_to_frontier[a]
        goals[i] = Goal(tuple(map(float, cand.frontier_xy[k])), k)

    staying: list[int] = []
    for i in range(n):  # robots heading for a frontier claim it first, in robot order
        a = int(executed[i])
        staying_allowed = len(frontier_px) < n or not cand.mask[i, frontier_px].any()
        if a not in cand.pixel_to_frontier or (a == cand.robot_pixel[i] and staying_allowed):
            staying.append(i)
        elif a in taken:
            b = nearest_free(i, a)
            if b is None:
                executed[i] = cand.robot_pixel[i]  # nothing left for it: it stays
            else:
                go(i, b)
        else:
            go(i, a)
    spare = max(n - len(frontier_px), 0)
    for i in staying:
        b = nearest_free(i, int(cand.robot_pixel[i])) if spare <= 0 else None
        if b is None:
            spare -= 1
            executed[i] = cand.robot_pixel[i]
        else:
            go(i, b)
    return goals, executed


def allowed_action(a: int, allowed: np.ndarray, size: int, invalid_action: str, robot: int, where_mask: str) -> int:
    """Action ``a`` of robot ``robot`` if ``allowed`` ((S*S,) bool) allows it; otherwise the nearest allowed pixel
    (``invalid_action="nearest"``) or `InvalidActionError` naming the pixel and ``where_mask`` (``"raise"``)."""
    if 0 <= a < size * size and allowed[a]:
        return a
    if invalid_action == "raise":
        where = f"pixel {a}" + (f" (row {a // size}, col {a % size})" if 0 <= a < size * size else "")
        raise InvalidActionError(f"robot {robot}: action {where} is not a frontier centre {where_mask}")
    return nearest_pixel(np.flatnonzero(allowed), a, size)


def candidates_from_view(view: RobotView, size: int, features: bool = False, claim_radius_m: float = 2.0
                         ) -> LocalCandidates:
    """One robot's local observation and choices from what it knows (its `RobotView`): its own map and
    frontiers, teammates where it last heard of them. The parallel env and the student planner both use it.
    ``features`` adds the frontier feature layers (the view must then carry information gains; ``claim_radius_m``
    is the planner's claim radius they mark teammates' goals with)."""
    n, i = view.n_robots, view.index
    frontier_xy = view.centres_xy
    robot_xy = view.teammate_xy.copy()
    robot_xy[i] = view.pose[:2]  # its own position is current (teammate rows are refreshed at comm rounds only)
    heard = np.isfinite(robot_xy).all(axis=1)
    built = build_observation(view.classes, view.frame, frontier_xy, robot_xy[heard], size)
    layers = np.zeros((N_MAP_LAYERS + n, size, size), dtype=np.uint8)
    layers[:N_MAP_LAYERS] = built.layers[:N_MAP_LAYERS]
    layers[N_MAP_LAYERS + np.flatnonzero(heard)] = built.layers[N_MAP_LAYERS:]
    robot_px = np.full((n, 2), -1, dtype=np.int64)
    robot_px[heard] = built.robot_px
    obs = dataclasses.replace(built, layers=layers, robot_px=robot_px)

    pixel_to_frontier = frontier_pixels(obs, size)
    own_pixel = int(robot_px[i, 0] * size + robot_px[i, 1])
    mask = np.zeros(size * size, dtype=bool)
    mask[list(pixel_to_frontier)] = True
    if len(pixel_to_frontier) < n:
        mask[own_pixel] = True  # too few frontiers: the robot may stay where it is
    return LocalCandidates(obs, frontier_xy, mask, pixel_to_frontier, own_pixel,
                           feature_layers(view, obs, claim_radius_m) if features else None)


def local_goals(action, local: list[LocalCandidates], size: int, invalid_action: str
                ) -> tuple[list[Goal | None], np.ndarray]:
    """Each robot's goal for its own pixel action on its own candidates, and the pixels executed.

    Not made distinct: robots decide independently and may not know of each other. A pixel with no frontier
    (its own, when it may stay) is no goal: the robot stays.
    """
    executed = np.empty(len(action), dtype=np.int64)
    goals: list[Goal | None] = []
    for i, (a, cand) in enumerate(zip(action, local)):
        a = allowed_action(int(a), cand.mask, size, invalid_action, i,
                           f"of its own map allowed by infos['robot_{i}']['action_mask']")
        executed[i] = a
        k = cand.pixel_to_frontier.get(a)
        goals.append(None if k is None else Goal(tuple(map(float, cand.frontier_xy[k])), k))  # None: stay
    return goals, executed
