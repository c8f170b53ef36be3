"""A reactive LiDAR wanderer: drives towards open space and away from walls.

It is the main job's driver until goal-directed navigation exists, and the benchmark's load: it needs
no map, only the latest scan, so it exercises physics + LiDAR exactly as a real controller would. The
whole team is steered in one compiled pass, so the load it adds is small next to what it exercises.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjexplore.sim.lidar import Scan
from mjexplore.world.robot import RobotParams


def wander_twists(scans: list[Scan], robot: RobotParams, safe_m: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    """(N,) linear m/s and (N,) angular rad/s from each robot's scan: forward while clear, turn to the open side."""
    r = np.stack([s.ranges_m for s in scans])
    valid = np.stack([s.valid for s in scans])
    a = np.stack([s.angles_rad for s in scans])
    max_r = np.array([s.max_range_m for s in scans])
    return _steer(r, valid, a, max_r, safe_m, robot.max_speed_mps, robot.max_turn_rate_radps)


@njit(cache=True)
def _steer(ranges, valid, angles, max_range, safe_m, max_speed, max_turn):
    n, b = ranges.shape
    speed, turn = np.zeros(n), np.zeros(n)
    front_half = np.radians(30.0)
    for i in range(n):
        clear_front, clear_all = np.inf, np.inf
        sx = sy = 0.0
        for k in range(b):
            a = np.arctan2(np.sin(np.float64(angles[i, k])), np.cos(np.float64(angles[i, k])))  # to (-pi, pi]
            r = np.float64(ranges[i, k]) if valid[i, k] else max_range[i]
            clear_all = min(clear_all, r)
            if abs(a) < front_half:
                clear_front = min(clear_front, r)
            if abs(a) < np.pi / 2:  # a range-weighted mean direction of the forward half: open space pulls
                w = min(r, 4.0 * safe_m) ** 2
                sx += w * np.cos(a)
                sy += w * np.sin(a)
        clearance = clear_front if np.isfinite(clear_front) else clear_all
        heading = np.arctan2(sy, sx)
        speed[i] = max_speed * min(max((clearance - 0.5 * safe_m) / safe_m, 0.0), 1.0)
        turn[i] = min(max(2.5 * heading, -max_turn), max_turn)
        if clearance < 0.5 * safe_m:  # boxed in: turn in place towards the open side
            turn[i] = max_turn if heading >= 0 else -max_turn
    return speed, turn


def wander_wheel_speeds(scans: list[Scan], robot: RobotParams) -> np.ndarray:
    """(N, 2) wheel speeds (rad/s) for every robot."""
    left, right = robot.wheel_speeds(*wander_twists(scans, robot))
    return np.column_stack([left, right])
