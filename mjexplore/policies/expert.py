"""A classic planner acting in the team environment: its goals as the environment's pixel actions.

The expert decides as in `Exploration.decide` (one view per robot, each robot hearing the goals chosen
before it; without decide's retry that ignores stale claims). Its goals (world points on the robot's own
map) become the environment's actions: the allowed pixel whose frontier centre lies nearest each goal (a
robot with no goal stays where allowed). Demonstrations (`mjexplore.learning.demos`) and ``mjexplore bench
env`` drive the environment so.
"""

from __future__ import annotations

import numpy as np

from mjexplore.decision.selectors.base import GoalSelector
from mjexplore.errors import MjexploreError
from mjexplore.mapping.occupancy import free_truth
from mjexplore.planning.reach import nearest_index
from mjexplore.envs import TeamExploreEnv


def expert_action(env: TeamExploreEnv, selector: GoalSelector) -> np.ndarray:
    """(n,) pixel actions, all allowed by the current action mask, for the goals ``selector`` picks now."""
    exp = env.exp
    n = exp.world.n_robots
    if selector.needs_mission:
        raise MjexploreError(f"planner {selector.name!r} simulates the mission ahead: it labels DAgger's missions "
                             "(mjexplore train dagger), not the team environment's demonstrations")
    if selector.privileged:  # the team env's mission decides through the env, so it binds no selector's truth
        selector.bind_truth(free_truth(exp.world.grid, exp.frame))
    cand = env.candidates
    mask = env.action_mask() != 0  # int8 as handed out; bool to index with
    if selector.joint:
        goals = selector.choose_team([exp.view(i, selector=selector) for i in range(n)])
    else:
        goals = []
        for i in range(n):
            g = selector.choose(exp.view(i, selector=selector))
            goals.append(g)
            exp.tell_everyone(i, g)  # the next robots hear it (or that there is none), as in Exploration.decide
    action = goal_pixels(goals, cand, mask)
    for i in np.flatnonzero(action < 0):  # no goal, or none it may take: stay where allowed
        own = int(cand.robot_pixel[i])
        action[i] = own if mask[i, own] else int(np.flatnonzero(mask[i])[0])
    return action


def goal_pixels(goals, cand, mask: np.ndarray) -> np.ndarray:
    """(n,) int64 pixel of each robot's goal on the team's candidates ``cand``: the pixel allowed by ``mask[i]``
    (and not taken by an earlier robot) whose frontier centre lies nearest the goal; -1 for a robot with no goal
    or no such pixel."""
    pixels = np.array(list(cand.pixel_to_frontier), dtype=np.int64)
    centres = cand.frontier_xy[[cand.pixel_to_frontier[p] for p in pixels]] if pixels.size else np.zeros((0, 2))
    action = np.full(len(goals), -1, dtype=np.int64)
    taken: set[int] = set()
    for i, g in enumerate(goals):
        ok = mask[i, pixels] & ~np.isin(pixels, list(taken)) if pixels.size else np.zeros(0, dtype=bool)
        if g is None or not ok.any():
            continue
        action[i] = int(pixels[ok][nearest_index(centres[ok], g.xy)])  # distinct pixels: executed as given
        taken.add(int(action[i]))
    return action
