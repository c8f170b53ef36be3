"""Waypoint controller: pure pursuit along a path to wheel commands, with goal and stuck detection."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjexplore.world.robot import RobotParams


@dataclass(frozen=True)
class ControllerConfig:
    """Path following of one robot."""

    lookahead_m: float = 0.5
    """Pure-pursuit lookahead distance along the path."""
    goal_tolerance_m: float = 0.35
    """The goal counts as reached within this distance."""
    cruise_speed_mps: float = 0.8
    """Target speed on straight path segments (capped by the robot's max speed)."""
    heading_gain: float = 2.5
    """Turn rate per radian of heading error."""
    turn_in_place_rad: float = 1.0
    """Heading errors larger than this stop the robot and turn it in place."""
    slow_down_m: float = 1.0
    """Start slowing down this far from the goal."""
    stuck_time_s: float = 6.0
    """No progress for this long means stuck."""
    stuck_progress_m: float = 0.3
    """Moving less than this from where the robot last made progress is no progress. Measured as
    displacement, not path length left, so replanning (which changes the path) does not hide a robot
    that is pinned or oscillating."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_positive

        require_positive(self, "lookahead_m", "goal_tolerance_m", "cruise_speed_mps", "heading_gain",
                         "turn_in_place_rad", "slow_down_m", "stuck_time_s", "stuck_progress_m")


class Status(enum.Enum):
    DRIVING = "driving"
    REACHED = "reached"
    STUCK = "stuck"
    IDLE = "idle"


@dataclass(frozen=True)
class Command:
    """One control decision: body twist, the wheel speeds that realise it, and the controller's status."""

    linear_mps: float
    angular_radps: float
    wheels_radps: tuple[float, float]
    status: Status


@njit(cache=True)
def _advance(p, seg, x, y, reach):
    """The segment index after skipping those whose end the robot at (x, y) has passed or come within reach of."""
    while seg < len(p) - 2:
        ax, ay, bx, by = p[seg, 0], p[seg, 1], p[seg + 1, 0], p[seg + 1, 1]
        abx, aby = bx - ax, by - ay
        t = ((x - ax) * abx + (y - ay) * aby) / max(abx * abx + aby * aby, 1e-12)
        if t >= 1.0 or np.sqrt((bx - x) ** 2 + (by - y) ** 2) < reach:
            seg += 1
        else:
            break
    return seg


@njit(cache=True)
def _lookahead(p, seg, x, y, lookahead):
    """The point ``lookahead`` along the path from the robot's projection on segment ``seg``."""
    if len(p) == 1:
        return p[0, 0], p[0, 1]
    ax, ay, bx, by = p[seg, 0], p[seg, 1], p[seg + 1, 0], p[seg + 1, 1]
    abx, aby = bx - ax, by - ay
    t = min(max(((x - ax) * abx + (y - ay) * aby) / max(abx * abx + aby * aby, 1e-12), 0.0), 1.0)
    cx, cy = ax + t * abx, ay + t * aby
    budget = lookahead
    for k in range(seg + 1, len(p)):
        dx, dy = p[k, 0] - cx, p[k, 1] - cy
        step = np.sqrt(dx * dx + dy * dy)
        if step >= budget:
            f = budget / max(step, 1e-12)
            return cx + dx * f, cy + dy * f
        budget -= step
        cx, cy = p[k, 0], p[k, 1]
    return p[-1, 0], p[-1, 1]


@njit(cache=True)
def _pursue(p, seg, x, y, yaw, to_goal, lookahead, cruise, gain, max_turn, turn_in_place, slow_down,
            speed_scale):
    """One pure-pursuit step: (segment index, forward speed, turn rate) for the robot at (x, y, yaw).

    ``cruise`` is already capped by the robot's top speed; ``speed_scale`` in (0, 1] slows it near walls.
    """
    seg = _advance(p, seg, x, y, lookahead * 0.5)
    tx, ty = _lookahead(p, seg, x, y, lookahead)
    err = (math.atan2(ty - y, tx - x) - yaw + math.pi) % (2 * math.pi) - math.pi
    turn = min(max(gain * err, -max_turn), max_turn)
    if abs(err) > turn_in_place:
        return seg, 0.0, turn
    speed = cruise
    speed *= max(0.0, math.cos(err)) ** 2  # slow down while the heading is off
    speed *= min(1.0, max(0.25, to_goal / slow_down)) * min(max(speed_scale, 0.1), 1.0)
    return seg, speed, turn


class WaypointController:
    """Follows a polyline of world waypoints (pure pursuit with turn-in-place for sharp corners)."""

    def __init__(self, robot: RobotParams, config: ControllerConfig = ControllerConfig()):
        self.robot = robot
        self.config = config
        self._path = np.zeros((0, 2))
        self._seg = 0
        self._anchor_xy: np.ndarray | None = None
        self._progress_time = 0.0

    @property
    def path(self) -> np.ndarray:
        return self._path

    @property
    def goal_xy(self) -> np.ndarray | None:
        return self._path[-1] if len(self._path) else None

    @property
    def progress_time_s(self) -> float:
        """When the robot last made progress (moved ``stuck_progress_m`` from the previous such point)."""
        return self._progress_time

    def heading_error(self, pose: np.ndarray) -> float:
        """Radians from the robot's heading to its pursuit point on the path (0 without a path)."""
        if len(self._path) == 0:
            return 0.0
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        seg = _advance(self._path, self._seg, x, y, self.config.lookahead_m * 0.5)
        tx, ty = _lookahead(self._path, seg, x, y, self.config.lookahead_m)
        return (math.atan2(ty - y, tx - x) - yaw + math.pi) % (2 * math.pi) - math.pi

    def set_path(self, waypoints_xy: np.ndarray, now_s: float, reset_progress: bool = True) -> None:
        """Start following ``waypoints_xy`` ((M, 2) world points, the last one the goal).

        A replan towards the same goal passes ``reset_progress=False`` so stuck detection carries on.
        """
        pts = np.asarray(waypoints_xy, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            raise ValueError("a path needs at least one waypoint")
        self._path = pts
        self._seg = 0
        if reset_progress or self._anchor_xy is None:
            self._anchor_xy = None
            self._progress_time = now_s

    def clear(self) -> None:
        self._path = np.zeros((0, 2))

    def command(self, pose: np.ndarray, now_s: float, speed_scale: float = 1.0) -> Command:
        """Wheel command for the robot at ``pose`` = (x, y, yaw) at time ``now_s``.

        ``speed_scale`` in (0, 1] lets the caller slow the robot where it is tight (near walls).
        """
        if len(self._path) == 0:
            return Command(0.0, 0.0, (0.0, 0.0), Status.IDLE)
        cfg = self.config
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        goal = self._path[-1]
        to_goal = math.hypot(goal[0] - x, goal[1] - y)
        if to_goal <= cfg.goal_tolerance_m:
            return Command(0.0, 0.0, (0.0, 0.0), Status.REACHED)
        self._seg, speed, turn = _pursue(self._path, self._seg, x, y, yaw, to_goal, cfg.lookahead_m,
                                         min(cfg.cruise_speed_mps, self.robot.max_speed_mps), cfg.heading_gain,
                                         self.robot.max_turn_rate_radps, cfg.turn_in_place_rad, cfg.slow_down_m,
                                         float(speed_scale))
        if self._anchor_xy is None or math.hypot(x - self._anchor_xy[0], y - self._anchor_xy[1]) >= cfg.stuck_progress_m:
            self._anchor_xy = np.array([x, y])
            self._progress_time = now_s
        elif now_s - self._progress_time > cfg.stuck_time_s:
            return Command(0.0, 0.0, (0.0, 0.0), Status.STUCK)
        wheels = self.robot.wheel_speeds(speed, turn)
        return Command(speed, turn, wheels, Status.DRIVING)
