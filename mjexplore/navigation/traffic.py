"""Right of way between teammates: a short-range rule that keeps robots from pushing each other.

Teammates are invisible to the maps (the scan plane passes above them, so maps stay free of moving
obstacles), so path planning ignores them. Like a bumper ring or a short-range proximity sensor would,
each robot notices teammates within ``sense_m``: a robot with a moving teammate close ahead waits when
the teammate has priority (lower index), and backs off when they are nose to nose. Teammates that stand
still are not waited for (that could be forever): `blockers` hands them to the planner as obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from mjexplore.world.robot import RobotParams


@dataclass(frozen=True)
class TrafficConfig:
    sense_m: float = 1.0
    """Gap between two robots' bodies below which the rule acts."""
    blocker_range_m: float = 3.0
    """Teammates standing still within this distance are obstacles for the planner."""
    ahead_rad: float = 1.2
    """A teammate within this angle of the heading counts as ahead."""
    back_off_mps: float = 0.15
    """Reverse speed of the robot that gives way nose to nose."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_nonnegative, require_within

        require_nonnegative(self, "sense_m", "blocker_range_m", "back_off_mps")
        require_within(self, "ahead_rad", 0.0, float(np.pi))


_NOBODY = np.zeros((0, 2))
_NOBODY.setflags(write=False)


def give_way(poses: np.ndarray, wheels: np.ndarray, moving: np.ndarray, robot: RobotParams,
             config: TrafficConfig = TrafficConfig()) -> np.ndarray:
    """Wheel commands with the right-of-way rule applied.

    Args:
        poses: (N, 3) true (x, y, yaw) — what a proximity sensor measures at this range.
        wheels: (N, 2) wheel commands from the navigators.
        moving: (N,) bool, robots that are pursuing a goal.

    Returns:
        (N, 2) float64 adjusted wheel commands.
    """
    return right_of_way(poses, wheels, moving, robot, config)[0]


def right_of_way(poses: np.ndarray, wheels: np.ndarray, moving: np.ndarray, robot: RobotParams,
                 config: TrafficConfig = TrafficConfig()) -> tuple[np.ndarray, np.ndarray]:
    """`give_way`'s wheel commands, and (N,) int64 the teammate each robot gave way to (-1: none): the
    robots whose commands the rule overrode (their stuck time, their navigators' jam test)."""
    out = np.array(wheels, dtype=np.float64, copy=True)
    n = len(poses)
    yielded = np.full(n, -1, dtype=np.int64)
    if n < 2 or not _anyone_near(np.ascontiguousarray(poses[:, :2], dtype=np.float64), 2 * robot.body_radius_m,
                                 config.sense_m):
        return out, yielded  # nobody near anybody: the common case, decided in one compiled pass
    xy = poses[:, :2]
    delta = xy[None, :, :] - xy[:, None, :]  # [i, j] = j - i
    gap = np.sqrt((delta ** 2).sum(axis=-1)) - 2 * robot.body_radius_m
    np.fill_diagonal(gap, np.inf)
    bearing = np.arctan2(delta[..., 1], delta[..., 0]) - poses[:, 2:3]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    ahead = (np.abs(bearing) < config.ahead_rad) & (gap < config.sense_m)
    np.fill_diagonal(ahead, False)
    for i in range(n):
        if not moving[i]:
            continue
        for j in np.flatnonzero(ahead[i] & moving):
            if j > i:
                continue  # i has priority over j
            if ahead[j, i] and gap[i, j] < 0.5 * config.sense_m:
                out[i] = robot.wheel_speeds(-config.back_off_mps, 0.0)  # nose to nose: i gives way
            else:
                out[i] = 0.0
            yielded[i] = j
            break
    return out, yielded


@njit(cache=True)
def _anyone_near(xy, body_gap_m, sense_m):  # pragma: no cover - compiled
    """Whether any two robots' bodies are closer than ``sense_m`` (centres closer than ``body_gap_m + sense_m``,
    computed as `give_way` computes the gap)."""
    n = xy.shape[0]
    for i in range(n):
        for j in range(n):
            if i != j and np.sqrt((xy[j, 0] - xy[i, 0]) ** 2 + (xy[j, 1] - xy[i, 1]) ** 2) - body_gap_m < sense_m:
                return True
    return False


def blockers(poses: np.ndarray, moving: np.ndarray, sense_m: float) -> list[np.ndarray]:
    """For each robot i, the (K, 2) positions of its teammates that stand still within ``sense_m`` of it."""
    if moving.all():  # the common case: nobody stands still
        return [_NOBODY] * len(poses)
    xy = poses[:, :2]
    d2 = ((xy[None, :, :] - xy[:, None, :]) ** 2).sum(axis=-1)
    near = (d2 < sense_m * sense_m) & ~moving[None, :]
    np.fill_diagonal(near, False)
    return [xy[row] for row in near]
